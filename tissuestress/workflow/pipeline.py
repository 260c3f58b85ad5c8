"""One movie from pixels to a result bundle: read, junction graphs, inference, save.

This is the pipeline the ``tissuestress infer`` and ``tissuestress graph`` commands and the
napari plugin run; they only gather options, call :func:`run` (or :func:`graph_movie`) and show
what comes back. Stages, in order:

1. **read** (:func:`tissuestress.io.read_frames`): a movie file, a folder of frames, a list of
   frame files or an in-memory ``(T, H, W)`` label array; skeletons become labels. An edge table
   (``.parquet``/``.csv`` with the columns of ``docs/data_model.md``) skips stages 1 and 2.
2. **junction graph per frame** (:func:`graph_movie`, through
   :func:`tissuestress.junctions.graph.edge_table` and its ``on_frame`` hook): the edge table and one
   record per frame (cells, vertices, edges, merged vertices, why a frame is empty). With
   ``Options.forces`` each graph also goes to the force inference, which runs in second
   processes meanwhile (:class:`tissuestress.workflow.frameforces.ForceJob`); its columns
   reach the tables at the end. :func:`process_frame` is the same per-frame step for one
   frame given its predecessor (notebooks, :func:`iter_frames`).
3. **inference** (:func:`tissuestress.stress.inference.infer`): C(l), F(ω), the R map, l*, ω*, C*(t)
   with intervals, and, when a ground-truth stress is known, R(σ, C*).
4. **the bundle** (:class:`MovieResult`, :mod:`tissuestress.workflow.result`): the edge table,
   a per-frame table (``frames.csv``), a JSON summary and the inference itself;
   :meth:`MovieResult.save` writes it atomically (the summary last, so a folder with
   ``summary.json`` is complete) and :meth:`MovieResult.load` reads it back, R map included,
   so figures can be remade without recomputing.

Every input takes one path after stage 2: the edge table, in memory or kept on disk, is an edge
store (:mod:`tissuestress.workflow.edgestore`) read in chunks of whole frames, and single
frames, movies, graphs made elsewhere (:func:`from_graphs`) and edge tables share one tail
(:func:`finish`: tracking, stage 3 in :mod:`tissuestress.workflow.stages`, stage 4).

Lengths are in µm when the pixel size is known (from the file, or ``Options.pixel_size``),
else in pixels; time is in seconds when the frame interval is known (``frames.csv`` column
``time_s``), else in frames. ``summary.json`` records what was used under ``units``.
"""

from __future__ import annotations

import time
import warnings
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import io
from tissuestress.io.edgefile import EdgeWriter, table_nbytes
from tissuestress.junctions import graph as _graph
from tissuestress.util.progress import progress_bar
from tissuestress.workflow import stages
from tissuestress.workflow.edgestore import MemoryEdges, as_edge_store, with_column
from tissuestress.workflow.frameforces import FORCE_COLUMNS, ChainStep, ForceJob
from tissuestress.workflow.options import Options
from tissuestress.workflow.result import (
    FIGURES,
    TABLE_FILES,
    MovieResult,
    RunInput,
    bundle,
    write_figures,
)

__all__ = [
    "Options", "open_movie", "FrameResult", "MovieResult", "process_frame",
    "iter_frames",
    "frame_table", "graph_movie", "with_movie_units", "run", "run_iter", "from_graphs", "finish",
    "messages", "write_figures", "FIGURES", "TABLE_FILES", "RECORD_COLUMNS", "FORCE_COLUMNS",
    "FORCES_ON_TABLE",
]


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What the pipeline keeps of one frame's junction graph.

    Attributes
    ----------
    frame : int
        Frame index t.
    graph : tissuestress.junctions.graph.JunctionGraph
        The graph itself (vertices in pixels).
    record : dict
        One row of the per-frame table: ``frame, n_cells, n_vertices, n_graph_edges`` (all
        junctions, border and background ones included; the inference's ``n_edges`` counts
        the interior ones it used), ``n_merged``, ``n_line_pixels``, ``n_background_pixels``
        (0-pixels assigned to cells as boundary lines / kept as background) and ``message``
        (why a graph is empty, else ''); with ``Options.forces`` also :data:`FORCE_COLUMNS`,
        except in the frames that :func:`run_iter` (and ``run``'s ``on_frame``) yield while
        the graphs are extracted, whose forces are not in yet.
    forces : tissuestress.stress.forces.ForceResult or None
        The frame's force inference (``Options.forces``; None when off, when the graph is
        empty, and in the frames :func:`run_iter` yields).
    """

    frame: int
    graph: object
    record: dict
    forces: object = None


def process_frame(t: int, graph, options: Options, previous=None) -> FrameResult:
    """The per-frame stage: numbers of one frame's junction graph (one row of ``frames.csv``).

    Parameters
    ----------
    t : int
        Frame index.
    graph : tissuestress.junctions.graph.JunctionGraph
        Output of :func:`tissuestress.junctions.graph.extract` for frame ``t``.
    options : Options
    previous : FrameResult, optional
        The previous frame's result. With force inference on, its tensions, carried to this
        frame's junctions by cell pair (:func:`tissuestress.stress.forces.carry_tensions`),
        are the prior mean when at least half of this frame's junctions have a cell pair of
        the previous frame (a tracked movie); its mu is the warm start of the ABIC search in
        any case (the search checks the bracket and falls back to the grid).

    Returns
    -------
    FrameResult
    """
    ff = None
    if options.forces:
        prev = (None, None) if previous is None else (previous.graph.edge_cells,
                                                     previous.forces)
        ff = ChainStep(options.length_scale, keep_results=True, previous=prev)(graph)
    return _frame_result(t, graph, options, ff)


def _frame_result(t: int, graph, options: Options, ff=None) -> FrameResult:
    """The :class:`FrameResult` of frame ``t``, with its force inference ``ff``
    (:class:`tissuestress.workflow.frameforces.FrameForces`: its record's columns and its
    result) when given."""
    record = {
        "frame": int(t), "n_cells": int(graph.n_cells), "n_vertices": int(graph.n_vertices),
        "n_graph_edges": int(graph.n_edges), "n_merged": int(graph.n_merged),
        "n_line_pixels": int(graph.n_line_pixels),
        "n_background_pixels": int(graph.n_background_pixels), "message": graph.message,
    }
    if ff is not None:
        record.update(ff.record)
    return FrameResult(frame=int(t), graph=graph, record=record,
                       forces=None if ff is None else ff.result)


#: Columns of the per-frame graph records (:attr:`FrameResult.record`).
RECORD_COLUMNS = ("frame", "n_cells", "n_vertices", "n_graph_edges", "n_merged",
                  "n_line_pixels", "n_background_pixels", "message")


def iter_frames(movie, options: Options | None = None, *, progress: bool = False,
                which=None):
    """Junction graph and per-frame stage of each frame, one frame at a time.

    Parameters
    ----------
    movie : (T, H, W) or (H, W) integer array, or a sequence of 2-D frames
        Label frames (as :func:`tissuestress.io.read_frames` returns them); a sequence is
        read one frame at a time.
    options : Options, optional
    progress : bool
        Show a progress bar.
    which : sequence of int, optional
        Only these frames, in this order (default: all).

    Yields
    ------
    FrameResult
        In frame order; ``table`` rows via :func:`frame_table`.

    Notes
    -----
    With ``options.forces`` the force inference runs in a second process while the graphs
    are extracted here (:class:`tissuestress.workflow.frameforces.ForceJob`: each frame's
    prior and warm start from the frame before it; where no tension can be carried at 60 %
    of the frames, the chain cut in two there, each part in its own process); a frame is
    yielded once its forces are in. Without ``os.fork`` (or with ``TISSUESTRESS_FORK=0``)
    the same chains run here, with the same answers.
    """
    options = options or Options()
    graphs, n = _frame_graphs(movie, options, progress, which)
    if not options.forces:
        for t, g in graphs:
            yield _frame_result(t, g, options)
        return
    yield from _with_forces(graphs, options, n)


def _frame_graphs(movie, options: Options, progress: bool, which):
    """(generator of ``(frame number, graph)`` in order, how many it yields): the graphs of
    :func:`iter_frames`, with ``options.threads`` threads if more than one; a Movie chunk
    keeps the file's frame numbers."""
    numbers = getattr(movie, "frame_numbers", None)
    seq = _graph.frame_sequence(movie)
    if int(options.threads) > 1:
        graphs = _threaded_graphs(seq, options, progress, which)
    else:
        graphs = _graph.iter_graphs(seq, progress=progress, which=which,
                                    **options.extract_kwargs())
    out = ((t if numbers is None else int(numbers[t]), g) for t, g in graphs)
    return out, (len(seq) if which is None else len(which))


def _with_forces(graphs, options: Options, n_frames: int):
    """The :class:`FrameResult` of each ``(t, graph)``, in order, with force inference run
    in second processes while the graphs are extracted here (:class:`ForceJob`)."""
    job = ForceJob(n_frames, options.length_scale, keep_results=True)
    pending: deque = deque()  # (t, graph) waiting for their forces, in frame order
    try:
        for t, g in graphs:
            job.put(g)  # waits while too many are outstanding
            pending.append((t, g))
            while pending:
                ok, ff = job.next(wait=False)
                if not ok:
                    break
                yield _frame_result(*pending.popleft(), options, ff)
        for ff in job.results():
            yield _frame_result(*pending.popleft(), options, ff)
    except BaseException:  # failed or abandoned: no process left running
        job.cancel()
        raise


def _threaded_graphs(seq, options: Options, progress: bool, which):
    """``(t, graph)`` of each frame of ``seq`` (:func:`tissuestress.junctions.graph.
    frame_sequence`), in order, with ``options.threads`` worker threads: frames are read and
    their graphs extracted concurrently, at most ``2 * threads`` ahead."""
    order = range(len(seq)) if which is None else [int(t) for t in which]
    bad = [t for t in order if not 0 <= t < len(seq)]
    if bad:
        raise ValueError(f"frame index {bad[0]} out of range: the movie has {len(seq)} frames")
    if progress:
        order = progress_bar(order, desc="junction graph", unit="frame")
    kw = options.extract_kwargs()

    def work(t):
        return t, _graph.extract(seq[t], **kw)

    n = int(options.threads)
    with ThreadPoolExecutor(n, thread_name_prefix="tissuestress-frame") as ex:
        pending: deque = deque()
        for t in order:
            pending.append(ex.submit(work, t))
            if len(pending) >= 2 * n:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def frame_table(fr: FrameResult, options: Options) -> pd.DataFrame:
    """The edge-table rows (``docs/data_model.md``) of one frame's result (with a ``tension``
    column, mean 1 per frame, when force inference ran)."""
    table = _graph.to_table(fr.graph, frame=fr.frame, pixel_size=options.length_scale)
    if fr.forces is not None:
        table["tension"] = fr.forces.tension
    elif options.forces:
        table["tension"] = np.full(len(table), np.nan)
    return table


class _Collector:
    """Gathers per-frame results into the edge table and the per-frame records.

    With ``spill`` the rows move to a Parquet file (:class:`tissuestress.io.edgefile.EdgeWriter`
    in ``spill_dir``) as soon as they outgrow ``options.max_table_mb``; :meth:`table` then
    gives an :class:`tissuestress.io.edgefile.EdgeFile`.
    """
    def __init__(self, options: Options, keep_graphs: bool = False, *, spill: bool = False,
                 spill_dir=None, n_frames: int | None = None):
        self.options, self.keep = options, keep_graphs
        self.parts: list[pd.DataFrame] = []
        self.records: list[dict] = []
        self.kept: list[FrameResult] = []
        self.limit = options.max_table_mb if spill else None
        self.spill_dir = spill_dir
        self.nbytes = 0
        self.writer = None
        self.n_frames = n_frames

    def add(self, fr: FrameResult) -> None:
        self.records.append(fr.record)
        if fr.graph.n_edges:
            part = frame_table(fr, self.options)
            if self.writer is not None:
                self.writer.write(part)
            else:
                self.parts.append(part)
                self.nbytes += table_nbytes(part)
                # the table so far, or the whole movie's as the frames so far predict it
                # (spilling from the start keeps the process small: freed memory is seldom
                # given back to the system)
                total = self.nbytes
                if self.n_frames:
                    total = max(total, self.nbytes / len(self.records) * self.n_frames)
                if self.limit is not None and total > 1e6 * float(self.limit):
                    self.writer = EdgeWriter(self.spill_dir)
                    for p in self.parts:
                        self.writer.write(p)
                    self.parts = []
        if self.keep:
            self.kept.append(fr)

    def table(self):
        if self.writer is not None:
            out = self.writer.close()
            self.writer = None
            if out is not None:
                return out
        return _graph.tables_concat(self.parts, pixel_size=self.options.length_scale)

    def discard(self) -> None:
        """A failed run: the spill file (if any) is removed."""
        if self.writer is not None:
            self.writer.discard()
            self.writer = None

    def record_table(self) -> pd.DataFrame:
        cols = list(RECORD_COLUMNS) + (list(FORCE_COLUMNS) if self.options.forces else [])
        return pd.DataFrame(self.records, columns=cols)


def graph_movie(movie, options: Options | None = None, *, on_frame: Callable | None = None,
                progress: bool = False, keep_graphs: bool = False):
    """Junction graphs of every frame of a label movie: the edge table and per-frame records.

    Parameters
    ----------
    movie : (T, H, W) or (H, W) integer array, or a sequence of 2-D frames
        Label frames (as :func:`tissuestress.io.read_frames` returns them).
    options : Options, optional
    on_frame : callable, optional
        Called as ``on_frame(frame_result)`` after each frame (a :class:`FrameResult`), in
        frame order: progress bars, live display.
    progress : bool
        Show a progress bar.
    keep_graphs : bool
        Also return the list of :class:`FrameResult` (graphs included; memory grows with T).

    Returns
    -------
    table : pandas.DataFrame
        The edge table (``docs/data_model.md``), lengths in pixels × ``pixel_size``.
    records : pandas.DataFrame
        One row per frame (:data:`RECORD_COLUMNS`), frames with empty graphs included.
    frame_results : list of FrameResult, only if ``keep_graphs``
    """
    options = with_movie_units(options or Options(), movie)
    col = _Collector(options, keep_graphs)
    for fr in iter_frames(movie, options, progress=progress):
        col.add(fr)
        if on_frame is not None:
            on_frame(fr)
    out = (col.table(), col.record_table())
    return (*out, col.kept) if keep_graphs else out


def with_movie_units(options: Options, movie) -> Options:
    """``options`` with the pixel size and frame interval of a :class:`tissuestress.io.Movie`
    filled in where the options leave them None (options given win; other inputs: as is)."""
    info = getattr(movie, "info", None)
    if info is None or not hasattr(info, "pixel_size"):
        return options
    return replace(
        options,
        pixel_size=options.pixel_size if options.pixel_size is not None else info.pixel_size,
        frame_interval=(options.frame_interval if options.frame_interval is not None
                        else info.frame_interval))


# ----------------------------------------------------------------------------- run


def run(source, options: Options | None = None, *, stress=None, name: str | None = None,
        on_frame: Callable | None = None, progress: bool = False,
        frames: range | slice | None = None, spill_dir=None) -> MovieResult:
    """Run the whole pipeline on one movie.

    The same as :func:`run_iter` consumed to the end, with ``on_frame`` called on each
    frame's :class:`FrameResult`.

    Parameters
    ----------
    source : path, list of paths, Movie, (T, H, W) array or pandas.DataFrame
        A movie file or folder of frames (anything :func:`tissuestress.io.open_movie`
        reads; frames are streamed, one in memory at a time), the frame files of one movie in
        order, an opened :class:`tissuestress.io.Movie`, a label movie in memory (numpy, zarr
        or dask array), or an edge table (a DataFrame, or a ``.parquet``/``.csv`` path with
        at least ``frame, length, angle``) used as is.
    options : Options, optional
    stress : path, DataFrame or None
        Ground-truth stress (``frame`` + ``sigma_xy`` and/or ``sigma_e_xy``, or any
        ``sigma*``/``stress*`` columns; see :func:`tissuestress.io.read_stress`).
    name : str, optional
        Name of the result (default: from the source).
    on_frame : callable, optional
        ``on_frame(FrameResult)`` after each frame's junction graph (progress in a GUI).
        With ``Options.forces`` its ``forces`` is None: the forces are inferred in second
        processes meanwhile and reach the result's tables at the end (:func:`iter_frames`
        yields each frame with its forces).
    progress : bool
        Show a progress bar over frames.
    frames : range or slice, optional
        Only these frames of the movie (a chunk of a long movie); the tables keep the file's
        frame numbers.
    spill_dir : path, optional
        Where the edge rows go when they outgrow ``options.max_table_mb`` (a hidden folder
        made inside it, removed with the result; default the system temporary folder). On
        the file system of the output, :meth:`MovieResult.save` links the file instead of
        copying it.

    Returns
    -------
    MovieResult

    Raises
    ------
    ValueError
        Unreadable or invalid input (named in the message), no edges in any frame.

    Examples
    --------
    >>> res = run("sample_data/movie.tif", Options(n_boot=50, n_surrogates=99))
    >>> res.summary["n_frames"], res.inference.l_star, round(res.inference.r_max, 2)
    (76, 0.67, 0.98)
    """
    gen = run_iter(source, options, stress=stress, name=name, progress=progress,
                   frames=frames, spill_dir=spill_dir)
    while True:
        try:
            fr = next(gen)
        except StopIteration as stop:
            return stop.value
        if on_frame is not None:
            on_frame(fr)


def run_iter(source, options: Options | None = None, *, stress=None, name: str | None = None,
             progress: bool = False, frames: range | slice | None = None, spill_dir=None):
    """The pipeline as a generator: yields each frame's :class:`FrameResult`, returns the
    :class:`MovieResult` (``StopIteration.value``; napari workers and GUIs use this form).

    Parameters are those of :func:`run`. An edge-table source yields nothing.
    """
    options = options or Options()
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    if isinstance(source, pd.DataFrame) or (isinstance(source, (str, Path))
                                            and io.is_edge_table(source)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            store = _edge_table_input(source)
        return finish(store, RunInput(source, stress=stress, name=name), options,
                      timings=timings, t0=t0, extra_warnings=messages(caught))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with _movie(source, options, frames) as movie:
            options = with_movie_units(options, movie)
            timings["open_s"] = time.perf_counter() - t0
            # the cells are followed in a second process while the graphs are extracted
            cells = stages.start_cells(lambda: _movie(source, options, frames), options,
                                       fork_ok=_reopenable(source))
            try:
                store, records, forces = yield from _graph_stage(movie, options, progress,
                                                                 spill_dir, timings)
            except BaseException:
                if cells is not None:
                    cells.cancel()
                raise
            run_input = RunInput(source, movie.info, records, stress, name)
            return finish(store, run_input, options, timings=timings, t0=t0,
                          extra_warnings=messages(caught), open_movie=lambda: nullcontext(movie),
                          cells=cells, forces=forces, progress=progress)


def _reopenable(source) -> bool:
    """True when a second process may open ``source`` on its own: a path, a list of paths,
    or a numpy array (shared by the fork); not an opened Movie (its file is shared) nor a
    dask or zarr array (their thread pools do not survive a fork)."""
    return isinstance(source, (str, Path, list, tuple, np.ndarray))


def _edge_table_input(source) -> MemoryEdges:
    """An edge-table source (a DataFrame or a table file), read and checked."""
    table = source if isinstance(source, pd.DataFrame) else io.read_table(source)
    io.check_edge_table(table, where="edge table" if isinstance(source, pd.DataFrame)
                        else str(source))
    return MemoryEdges(table)


def _graph_stage(movie, options: Options, progress: bool, spill_dir, timings: dict):
    """Stage 2 as a generator (yields each :class:`FrameResult`): returns the edge store (in
    memory, or on disk when it outgrows ``options.max_table_mb``), the per-frame records and,
    with ``options.forces``, the :class:`tissuestress.workflow.frameforces.ForceJob` that
    infers the frames' forces in second processes meanwhile (the store's ``tension`` column
    and the records' force columns are NaN until :func:`finish` takes its answers; the frames
    yielded have neither ``forces`` nor force columns in their records); ``graph_s`` is added
    to ``timings``."""
    t1 = time.perf_counter()
    col = _Collector(options, spill=True, spill_dir=spill_dir, n_frames=len(movie))
    graphs, n = _frame_graphs(movie, options, progress, None)
    job = ForceJob(n, options.length_scale) if options.forces else None
    try:
        for t, g in graphs:
            if job is not None:
                job.put(g)
            fr = _frame_result(t, g, options)
            col.add(fr)
            yield fr
        out = as_edge_store(col.table()), col.record_table(), job
    except BaseException:  # failed or abandoned: no spill file, no process left behind
        col.discard()
        if job is not None:
            job.cancel()
        raise
    timings["graph_s"] = time.perf_counter() - t1
    return out


def _attach_forces(store, records: pd.DataFrame, job, timings: dict, progress: bool = False):
    """The store and records with the answers of a :class:`ForceJob` (waits for them): the
    ``tension`` column (one per junction, frames in order; NaN for a frame whose inference
    has none) and the records' :data:`FORCE_COLUMNS`. ``forces_wait_s`` is added to
    ``timings``: the seconds waited here."""
    t = time.perf_counter()
    answers = job.results(progress=progress)
    timings["forces_wait_s"] = time.perf_counter() - t
    records = records.copy()
    for c in FORCE_COLUMNS:
        records[c] = [ff.record[c] for ff in answers]
    # one tension per junction; a frame without junctions has none (and no tension array)
    parts = [ff.tension for ff in answers if ff.tension is not None]
    tension = np.concatenate(parts) if parts else np.zeros(0)
    return with_column(store, "tension", tension), records


#: The warning of ``Options.forces`` on an edge-table input (:func:`finish`).
FORCES_ON_TABLE = ("force inference skipped: an edge table holds no junction graph (vertices, "
                   "cells); run --forces on the images")


def finish(store, run: RunInput, options: Options, *, timings: dict, t0: float,
           extra_warnings=(), open_movie: Callable | None = None,
           cells=None, forces=None, progress: bool = False) -> MovieResult:
    """The tail every input shares: tracking (movies), stage 3 (inference, stress map) and
    stage 4 (the bundle), with the warnings of the whole run. An edge-table input (no
    ``run.records``) gets no force inference, whatever ``options.forces`` says (warned).

    Parameters
    ----------
    store : tissuestress.workflow.edgestore.MemoryEdges or tissuestress.io.edgefile.EdgeFile
        The edge table, in memory or on disk (:func:`tissuestress.workflow.edgestore.
        as_edge_store` of a DataFrame).
    run : tissuestress.workflow.result.RunInput
        Source, reader's record, per-frame graph records, known stress, name.
    options : Options
    timings : dict
        Seconds per stage so far; the tail's are added.
    t0 : float
        ``time.perf_counter()`` at the start of the run (for ``total_s``).
    extra_warnings : sequence of str
        Warnings of the stages before (reading, graphs).
    open_movie : callable, optional
        ``open_movie()`` -> context manager of the movie, for tracking; None: not tracked
        (an edge table).
    cells : tissuestress.util.fork.Forked, optional
        The cells being followed in a second process (:func:`tissuestress.workflow.stages.
        start_cells`): the T1s are then found in a second process while this one infers.
        The result is the same as without (the tests compare both paths).
    forces : tissuestress.workflow.frameforces.ForceJob, optional
        The frames' force inference, running in second processes: its answers are waited
        for after the inference (the store's ``tension`` column and the records' force
        columns are filled in then).
    progress : bool
        A progress bar over the frames whose forces are still due when they are waited for.

    Returns
    -------
    MovieResult
    """
    if options.forces and run.records is None:  # an edge table: no junction graph
        extra_warnings = [*extra_warnings, FORCES_ON_TABLE]
        options = replace(options, forces=False)
    job = None
    caught_forces: list = []
    try:
        with warnings.catch_warnings(record=True) as caught_track:
            warnings.simplefilter("always")
            job = stages.start_tracking(open_movie, store, options, cells=cells)
            cells = None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            stress_df = None if run.stress is None else io.read_stress(run.stress)
            res, local = stages.infer_edges(store, run.records, stress_df, options, timings)
        if forces is not None:
            with warnings.catch_warnings(record=True) as caught_forces:
                warnings.simplefilter("always")
                store, records = _attach_forces(store, run.records, forces, timings, progress)
                forces = None
            run = replace(run, records=records)
        with warnings.catch_warnings(record=True) as caught_events:
            warnings.simplefilter("always")
            tracked = None if job is None else job.result(timings)
            job = None
    finally:  # failed: no process left running
        for j in (cells, job, forces):
            if j is not None:
                j.cancel()
    # the warnings in the order of the serial run: forces, tracking, then the inference
    caught = [*caught_forces, *caught_track, *caught_events, *caught]
    return bundle(store, run, res, options, timings=timings, t0=t0, stress_df=stress_df,
                  local=local, tracked=tracked,
                  extra_warnings=[*extra_warnings, *messages(caught)])


def from_graphs(table: pd.DataFrame, records: pd.DataFrame | None,
                options: Options | None = None, *, source=None, info=None, stress=None,
                name: str | None = None, timings: dict | None = None,
                extra_warnings=()) -> MovieResult:
    """Stages 3 and 4 on junction graphs computed elsewhere (e.g. frame chunks on workers).

    With ``options.track`` and a movie ``source`` (a path or list of frame files), the cells
    are tracked here over the whole movie (tracking is sequential), as :func:`run` does.

    Parameters
    ----------
    table : pandas.DataFrame or tissuestress.io.edgefile.EdgeFile
        The movie's edge table (the chunks' tables concatenated in frame order), or the
        chunks' rows in one Parquet file (a long movie; tracking is then skipped, warned).
    records : pandas.DataFrame or None
        The per-frame graph records (:data:`RECORD_COLUMNS`), or None for an edge-table input.
    options : Options, optional
    source, info, stress, name
        As in :func:`run` (``info``: the reader's record of the movie, if it was read).
    timings : dict, optional
        Timings so far (e.g. ``graph_s``); ``infer_s`` and ``total_s`` are added.
    extra_warnings : sequence of str
        Warnings raised while the graphs were made (reported with the inference's).

    Returns
    -------
    MovieResult
        The same as :func:`run` on the whole movie (timings aside).
    """
    options = options or Options()
    timings = dict(timings or {})
    movie_source = records is not None and isinstance(source, (str, Path, list, tuple))
    return finish(as_edge_store(table), RunInput(source, info, records, stress, name), options,
                  timings=timings, t0=time.perf_counter() - sum(timings.values()),
                  extra_warnings=extra_warnings,
                  open_movie=(lambda: _movie(source, options)) if movie_source else None)


def messages(caught) -> list[str]:
    """The messages of warnings caught during a run (``warnings.catch_warnings(record=True)``)
    that go into its report: all but deprecations."""
    return [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)]


def open_movie(source, options: Options, frames=None) -> io.Movie:
    """``io.open_movie`` with the reading options of ``options`` (kind, pixel size, frame
    interval, max_pixels): the one place a run opens its movie.

    Parameters
    ----------
    source : path, list of paths or (T, H, W) array
    options : Options
    frames : range or slice, optional
        The frames to read (default all).

    Returns
    -------
    io.Movie
        Lazy and open: close it (or use it in a ``with``).
    """
    return io.open_movie(source, kind=options.kind, pixel_size=options.pixel_size,
                         frame_interval=options.frame_interval, frames=frames,
                         max_pixels=options.max_pixels,
                         where="array" if isinstance(source, np.ndarray) else None)


@contextmanager
def _movie(source, options: Options, frames=None):
    """The source as a lazy :class:`tissuestress.io.Movie`, closed at the end if opened here
    (an opened Movie given as the source is left open)."""
    if isinstance(source, io.Movie):
        yield source if frames is None else source.select(frames)
        return
    movie = open_movie(source, options, frames)
    try:
        yield movie
    finally:
        movie.close()
