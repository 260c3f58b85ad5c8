"""One movie from pixels to a result bundle: read, junction graphs, inference, save.

This is the pipeline the ``tissuestress infer`` and ``tissuestress graph`` commands and the
napari plugin run; they only gather options, call :func:`run` (or :func:`graph_movie`) and show
what comes back. Stages, in order:

1. **read** (:func:`tissuestress.io.read_frames`): a movie file, a folder of frames, a list of
   frame files or an in-memory ``(T, H, W)`` label array; skeletons become labels. An edge table
   (``.parquet``/``.csv`` with the columns of ``docs/data_model.md``) skips stages 1 and 2.
2. **junction graph per frame** (:func:`graph_movie`, through
   :func:`tissuestress.junctions.graph.edge_table` and its ``on_frame`` hook): the edge table and one
   record per frame (:func:`process_frame`: cells, vertices, edges, merged vertices, why a
   frame is empty). Per-frame stages that need the graph itself run in :func:`process_frame`.
3. **inference** (:func:`tissuestress.stress.inference.infer`): C(l), F(ω), the R map, l*, ω*, C*(t)
   with intervals, and, when a ground-truth stress is known, R(σ, C*).
4. **the bundle** (:class:`MovieResult`): the edge table, a per-frame table (``frames.csv``), a
   JSON summary and the inference itself; :meth:`MovieResult.save` writes it atomically (the
   summary last, so a folder with ``summary.json`` is complete) and :meth:`MovieResult.load`
   reads it back, R map included, so figures can be remade without recomputing.

Lengths are in µm when the pixel size is known (from the file, or ``Options.pixel_size``),
else in pixels; time is in seconds when the frame interval is known (``frames.csv`` column
``time_s``), else in frames. ``summary.json`` records what was used under ``units``.
"""

from __future__ import annotations

import json
import math
import re
import time
import warnings
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import io
from tissuestress.io import atomic_path, edgefile
from tissuestress.io.edgefile import EdgeFile, EdgeWriter, table_nbytes
from tissuestress.junctions import edges, tracking
from tissuestress.junctions import graph as _graph
from tissuestress.report import figures as plots
from tissuestress.stress import forces as _forces
from tissuestress.stress import inference, stressmap
from tissuestress.stress import significance as _sig
from tissuestress.stress.stressmap import LocalCStar
from tissuestress.util.progress import progress_bar
from tissuestress.workflow.options import Options

__all__ = [
    "Options", "FrameResult", "MovieResult", "process_frame", "iter_frames", "frame_table",
    "graph_movie", "run", "run_iter", "from_graphs",
    "FIGURES", "TABLE_FILES",
]

#: Files of a saved result, besides the figures; ``summary.json`` is written last.
TABLE_FILES = ("edges.parquet", "frames.csv", "maps.npz", "summary.json")
#: The standard figures of a saved result (plus ``r_sigma_<name>.png`` per known stress).
FIGURES = ("r_map.png", "c_star.png", "c_of_l.png", "polar_first.png", "polar_last.png")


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
        (why a graph is empty, else ''); with ``Options.forces`` also :data:`FORCE_COLUMNS`.
    forces : tissuestress.stress.forces.ForceResult or None
        The frame's force inference (``Options.forces``; None when off or the graph is empty).
    """

    frame: int
    graph: object
    record: dict
    forces: object = None


#: Per-frame columns added by force inference (``Options.forces``), see :func:`process_frame`.
FORCE_COLUMNS = ("sigma_fi_xx", "sigma_fi_yy", "sigma_fi_xy", "sigma_fi_xy_std", "fi_mu",
                 "fi_residual", "fi_n_tensions", "fi_message")


def process_frame(t: int, graph, options: Options) -> FrameResult:
    """The per-frame stage: numbers of one frame's junction graph (one row of ``frames.csv``).

    Parameters
    ----------
    t : int
        Frame index.
    graph : tissuestress.junctions.graph.JunctionGraph
        Output of :func:`tissuestress.junctions.graph.extract` for frame ``t``.
    options : Options

    Returns
    -------
    FrameResult
    """
    record = {
        "frame": int(t), "n_cells": int(graph.n_cells), "n_vertices": int(graph.n_vertices),
        "n_graph_edges": int(graph.n_edges), "n_merged": int(graph.n_merged),
        "n_line_pixels": int(graph.n_line_pixels),
        "n_background_pixels": int(graph.n_background_pixels), "message": graph.message,
    }
    fres = None
    if options.forces:

        fres = _forces.infer(graph, warn=False) if graph.n_edges else None
        ps = float(options.length_scale)  # stress: mean tension per length unit
        st = fres.stress / ps if fres is not None else np.full((2, 2), np.nan)
        sd = fres.stress_std / ps if fres is not None else np.full((2, 2), np.nan)
        record.update({
            "sigma_fi_xx": float(st[0, 0]), "sigma_fi_yy": float(st[1, 1]),
            "sigma_fi_xy": float(st[0, 1]), "sigma_fi_xy_std": float(sd[0, 1]),
            "fi_mu": float(fres.mu) if fres is not None else float("nan"),
            "fi_residual": float(fres.residual) if fres is not None else float("nan"),
            "fi_n_tensions": int(fres.n_tensions) if fres is not None else 0,
            "fi_message": "; ".join(([fres.message] if fres is not None and fres.message
                                     else []) + (list(fres.warnings) if fres is not None
                                                 else ["no junctions"])),
        })
    return FrameResult(frame=int(t), graph=graph, record=record, forces=fres)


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
    """

    options = options or Options()
    numbers = getattr(movie, "frame_numbers", None)  # a Movie chunk keeps the file's numbers
    if int(options.threads) > 1:
        yield from _iter_frames_threaded(movie, options, progress, which, numbers)
        return
    for t, g in _graph.iter_graphs(movie, progress=progress, which=which,
                                   **options.extract_kwargs()):
        yield process_frame(t if numbers is None else int(numbers[t]), g, options)


def _iter_frames_threaded(movie, options: Options, progress: bool, which, numbers):
    """:func:`iter_frames` with ``options.threads`` worker threads: frames are read and their
    graphs extracted concurrently, at most ``2 * threads`` ahead, and yielded in order."""


    seq = _graph.frame_sequence(movie)
    order = range(len(seq)) if which is None else [int(t) for t in which]
    bad = [t for t in order if not 0 <= t < len(seq)]
    if bad:
        raise ValueError(f"frame index {bad[0]} out of range: the movie has {len(seq)} frames")
    if progress:

        order = progress_bar(order, desc="junction graph", unit="frame")
    kw = options.extract_kwargs()

    def work(t):
        g = _graph.extract(seq[t], **kw)
        return process_frame(t if numbers is None else int(numbers[t]), g, options)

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


# ----------------------------------------------------------------------------- the bundle


@dataclass(eq=False)
class MovieResult:
    """Everything one pipeline run produced for one movie.

    Attributes
    ----------
    name : str
        The movie's name (its result folder in a batch).
    table : pandas.DataFrame
        The edge table (``edges.parquet``). When it is kept on disk (a movie whose rows
        outgrew ``Options.max_table_mb``, or a big saved bundle loaded), each access reads
        the whole file (its memory, ~100 B a row, and a few seconds per million rows): use
        :meth:`iter_table` or :meth:`table_of` for parts, :attr:`edge_file` for the file.
    frames : pandas.DataFrame
        One row per frame (``frames.csv``): the graph numbers of :func:`process_frame` (for
        movies read from images) joined with the inference's per-frame columns (``n_edges``,
        ``mean_length``, ``used``, ``c_star``, ``c_star_low``, ``c_star_high`` and the known
        stress columns).
    inference : tissuestress.stress.inference.InferenceResult
    summary : dict
        The JSON record (``summary.json``): source, options, the inference numbers, warnings,
        versions, timings.
    stress : pandas.DataFrame or None
        The ground-truth stress table used (``frame`` + stress columns), if any.
    local : tissuestress.stress.stressmap.LocalCStar or None
        The stress map (local C* per window per frame, ``stress_map.parquet``), when
        ``options.map_window > 0`` and l* is defined.
    t1, divisions : pandas.DataFrame or None
        T1 transitions (``t1.parquet``, :func:`tissuestress.junctions.tracking.t1_events`) and cell
        divisions (``divisions.parquet``, :func:`tissuestress.junctions.tracking.divisions`) when the
        cells were tracked (``Options.track``); frames are movie indices, as in
        ``frames.csv``, and sites are in the units of the edge table.
    """

    name: str
    table: pd.DataFrame = field(repr=False)
    frames: pd.DataFrame
    inference: object
    summary: dict
    stress: pd.DataFrame | None = None
    options: Options = field(default_factory=Options)
    local: object = None
    t1: pd.DataFrame | None = None
    divisions: pd.DataFrame | None = None

    @property
    def warnings(self) -> list[str]:
        """Every warning of the run (inference and input)."""
        return list(self.summary.get("warnings", []))

    @property
    def edge_file(self):
        """The :class:`tissuestress.io.edgefile.EdgeFile` holding the edge table, or None when
        the table is in memory."""
        t = self.__dict__.get("_table")
        return t if _on_disk(t) else None

    @property
    def n_edge_rows(self) -> int:
        """Rows of the edge table (without reading it)."""
        return len(self.__dict__.get("_table"))

    def iter_table(self, columns=None):
        """The edge table in chunks of whole frames (the table itself when in memory).

        Parameters
        ----------
        columns : sequence of str, optional
            Only these columns (and ``frame``).

        Yields
        ------
        pandas.DataFrame
        """
        ef = self.edge_file
        if ef is not None:
            yield from ef.iter_chunks(columns)
            return
        t = self.__dict__.get("_table")
        yield t if columns is None else t[list(dict.fromkeys(["frame", *columns]))]

    def table_of(self, frames, columns=None) -> pd.DataFrame:
        """The edge-table rows of the given frame ids (reads only those from disk)."""
        ef = self.edge_file
        if ef is not None:
            return ef.read_frames(frames, columns)
        t = self.__dict__.get("_table")
        sel = t[t["frame"].isin(np.atleast_1d(frames))]
        return sel if columns is None else sel[list(columns)]

    def save(self, outdir, *, figures: bool | None = None) -> list[Path]:
        """Write the bundle into ``outdir`` atomically, file by file, ``summary.json`` last.

        A ``summary.json`` already in ``outdir`` (an earlier result) is removed first, and the
        files it listed that this bundle does not write are removed too, so that a
        ``summary.json`` in the folder always describes exactly the files beside it, even
        after an interrupted save. (A batch writes each movie's folder with
        :func:`tissuestress.io.atomic_dir` on top of this: all of it appears at once.)

        Parameters
        ----------
        outdir : path
            Created if missing; files of the same names are replaced, other files are left.
        figures : bool, optional
            Write the figures (default: ``options.figures``).

        Returns
        -------
        list of Path
            The files written, ``summary.json`` last.
        """


        out = Path(outdir)
        figures = self.options.figures if figures is None else figures
        old = out / "summary.json"
        if old.is_file():
            try:
                stale = json.loads(old.read_text()).get("outputs", [])
            except (OSError, ValueError):
                stale = []
            old.unlink()
            for name in stale:
                if isinstance(name, str) and Path(name).name == name and name != "summary.json":
                    (out / name).unlink(missing_ok=True)
        ef = self.edge_file
        written = [ef.place(out / "edges.parquet") if ef is not None
                   else io.write_table(self.table, out / "edges.parquet"),
                   io.write_table(self.frames, out / "frames.csv"),
                   _write_maps(self.inference, out / "maps.npz")]
        if self.local is not None:
            written.append(io.write_table(self.local.table, out / "stress_map.parquet"))
        if self.t1 is not None:
            written.append(io.write_table(self.t1, out / "t1.parquet"))
        if self.divisions is not None:
            written.append(io.write_table(self.divisions, out / "divisions.parquet"))
        names = []
        if figures:
            names = write_figures(self, out)
            written += [out / n for n in names]
        summary = dict(self.summary)
        summary["outputs"] = [p.name for p in written] + ["summary.json"]
        summary["output_bytes"] = {p.name: p.stat().st_size for p in written}
        self.summary = summary
        written.append(io.write_json(summary, out / "summary.json"))
        return written

    @classmethod
    def load(cls, outdir) -> MovieResult:
        """Read a bundle written by :meth:`save` (the inference rebuilt from its files).

        Raises
        ------
        FileNotFoundError
            ``outdir`` has no ``summary.json`` (not a finished result).
        """


        out = Path(outdir)
        if not (out / "summary.json").is_file():
            raise FileNotFoundError(f"{out}: no summary.json (not a finished tissuestress "
                                    "result)")
        summary = json.loads((out / "summary.json").read_text())
        options = Options.from_dict(summary.get("parameters", {}))
        table = _read_edges(out / "edges.parquet", options.max_table_mb)
        frames = io.read_table(out / "frames.csv")
        with np.load(out / "maps.npz", allow_pickle=False) as z:
            maps = {k: z[k] for k in z.files}
        res = inference.InferenceResult.from_dict(summary, frames, maps)
        stress = None
        names = list(summary.get("stress", {}))
        if names and set(names) <= set(frames.columns):
            stress = frames[["frame", *names]].copy()
        local = None
        if (out / "stress_map.parquet").is_file() and summary.get("stress_map"):

            local = LocalCStar.from_dict(summary["stress_map"],
                                         io.read_table(out / "stress_map.parquet"))
        extra = {k: io.read_table(out / f"{k}.parquet") for k in ("t1", "divisions")
                 if (out / f"{k}.parquet").is_file()}
        return cls(name=summary["name"], table=table, frames=frames, inference=res,
                   summary=summary, stress=stress, options=options, local=local, **extra)


def _table_get(self):
    t = self.__dict__.get("_table")
    return t.read() if _on_disk(t) else t


def _table_set(self, value):
    self.__dict__["_table"] = value


MovieResult.table = property(_table_get, _table_set, doc=(
    "The edge table (a DataFrame); read from disk on each access when it is kept there "
    "(:attr:`MovieResult.edge_file`)."))


def _read_edges(path: Path, max_table_mb):
    """A saved edge table: in memory, or as an :class:`~tissuestress.io.edgefile.EdgeFile`
    when it is larger than ``max_table_mb`` (and is a Parquet file)."""

    if path.suffix == ".parquet" and max_table_mb is not None:
        ef = EdgeFile(path)
        if ef.nbytes > 1e6 * float(max_table_mb):
            return ef
    return io.read_table(path)


def _write_maps(res, path: Path) -> Path:
    """The arrays of an InferenceResult that JSON would bloat (R map, C(l, t), F(ω, t))."""

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            curves = {}
            for name, sc in res.stress.items():
                curves[f"r_sigma_c_{name}"] = sc.r_sigma_c
                curves[f"r_sigma_f_{name}"] = sc.r_sigma_f
            if getattr(res, "significance", None) is not None:
                curves["significance_null"] = res.significance.null
            np.savez_compressed(fh, r_map=res.r_map, l_grid=res.l_grid,
                                omega_grid=res.omega_grid, cumulative=res.cumulative,
                                orientation=res.orientation, **curves)
    return path


def write_figures(result: MovieResult, out) -> list[str]:
    """Draw the standard figures of a result into ``out``; returns the file names written.

    Every figure of C*, σ or a map carries the movie's verdict (or the trend-robust test of
    its correlation) and greys what is not significant; maps are in the movie's length unit,
    in image orientation."""
    out = Path(out)
    res = result.inference
    axis = time_axis(result)  # x axis of the time plots
    written: list[str] = []
    unit = result.summary.get("length_unit")
    stress_tests = {k: v.get("r_sigma_c_star_test")
                    for k, v in (result.summary.get("stress") or {}).items()}
    fi_test = (result.summary.get("forces") or {}).get("r_sigma_fi_xy_c_star")

    def emit(fig, name):
        plots.save(fig, out / name)
        written.append(name)

    emit(plots.r_map(res), "r_map.png")
    emit(plots.c_star(res, stress=result.stress, time=axis, stress_tests=stress_tests),
         "c_star.png")
    emit(plots.c_of_l(res), "c_of_l.png")
    used = res.used_frames
    if used.size:  # only the rows of the frames drawn are read (from disk, if there)
        tab = result.table_of([int(used[0]), int(used[-1])])
        emit(plots.polar(tab, int(used[0])), "polar_first.png")
        emit(plots.polar(tab, int(used[-1])), "polar_last.png")
    for name, sc in res.stress.items():
        if np.isfinite(sc.r_sigma_c).any():
            emit(plots.stress_correlation(sc, test=stress_tests.get(name)),
                 f"r_sigma_{name}.png")
    if getattr(res, "significance", None) is not None and res.significance.null.size:
        emit(plots.significance(res), "significance.png")
    fr = result.frames
    if "sigma_fi_xy" in fr.columns and np.isfinite(fr["sigma_fi_xy"]).any():
        emit(plots.sigma_fi(fr, stress=result.stress, time=axis, test=fi_test,
                            p_value=res.p_value), "sigma_fi.png")
        last = _last_tension_frame(result)
        if last is not None:
            emit(plots.tension_map(result.table_of([last]), last, length_unit=unit,
                                   verdict=plots.test_text("R(σ_FI,xy, C*)", fi_test),
                                   p_value=(fi_test or {}).get("p_value")), "tension_map.png")
    if result.local is not None:
        emit(plots.stress_map(result.local, verdict=res.verdict, p_value=res.p_value,
                              length_unit=unit), "stress_map.png")
    if result.t1 is not None and "n_t1" in result.frames.columns:
        emit(plots.c_star_t1(res, result.frames, time=axis), "t1.png")
    return written


def _last_tension_frame(result: MovieResult):
    """Last frame id with a finite ``tension`` in the edge table (None if none), by chunks."""
    last = None
    ef = result.edge_file
    cols = ef.columns if ef is not None else result.__dict__["_table"].columns
    if "tension" not in cols:
        return None
    for chunk in result.iter_table(["tension"]):
        ok = chunk["tension"].notna().to_numpy()
        if ok.any():
            m = int(chunk["frame"].to_numpy()[ok].max())
            last = m if last is None else max(last, m)
    return last


def time_axis(result: MovieResult):
    """``(values, label)`` for the x axis of time plots: strain when known, else time (s, min
    or h by the movie's span) when the frame interval is known, else frames."""
    st = result.stress
    if st is not None and "gamma" in st.columns:
        return st.set_index("frame")["gamma"], r"shear strain $\gamma$"
    fr = result.frames
    if "time_s" in fr.columns and fr["time_s"].notna().any():
        t = fr.set_index("frame")["time_s"]
        span = float(t.max() - t.min())
        if span >= 2 * 3600:
            return t / 3600.0, "time (h)"
        if span >= 600:
            return t / 60.0, "time (min)"
        return t, "time (s)"
    return None


# ----------------------------------------------------------------------------- run


def _n_cells_table(table: pd.DataFrame) -> pd.Series:
    cells = pd.concat([table[["frame", "cell_i"]].rename(columns={"cell_i": "c"}),
                       table[["frame", "cell_j"]].rename(columns={"cell_j": "c"})])
    return cells.drop_duplicates().groupby("frame").size()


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
    info = None
    records = None
    input_kind = "movie"
    tracked_out = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if isinstance(source, pd.DataFrame):
            table, input_kind = source, "table"
        elif isinstance(source, (str, Path)) and io.is_edge_table(source):
            table, input_kind = io.read_table(source), "table"
        else:
            movie, opened = _open(source, options, frames)
            try:
                info = movie.info
                options = with_movie_units(options, movie)
                timings["open_s"] = time.perf_counter() - t0
                t1 = time.perf_counter()
                col = _Collector(options, spill=True, spill_dir=spill_dir,
                                 n_frames=len(movie))
                try:
                    for fr in iter_frames(movie, options, progress=progress):
                        col.add(fr)
                        yield fr
                    table, records = col.table(), col.record_table()
                except BaseException:  # failed or abandoned: no spill file left behind
                    col.discard()
                    raise
                timings["graph_s"] = time.perf_counter() - t1
                if options.track and _on_disk(table):
                    warnings.warn(_track_skipped(table, options), UserWarning,
                                  stacklevel=2)
                elif options.track:
                    t3 = time.perf_counter()
                    tracked_out = _track(movie, table)
                    timings["track_s"] = time.perf_counter() - t3
            finally:
                if opened:
                    movie.close()
        if input_kind == "table":
            io.check_edge_table(table, where=str(source) if not isinstance(
                source, pd.DataFrame) else "edge table")
        stress_df = None if stress is None else io.read_stress(stress)
        res, local = _infer(table, records, stress_df, options, timings)
    extra = _messages(caught)
    return _assemble(table, records, res, options, source=source, info=info, stress=stress,
                     stress_df=stress_df, name=name, input_kind=input_kind, timings=timings,
                     extra_warnings=extra, t0=t0, local=local, tracked=tracked_out)


def _infer(table, records, stress_df, options: Options, timings: dict):

    if len(table) == 0:
        why = ""
        if records is not None and len(records):
            why = f" ({records['message'].iloc[0]})"
        raise ValueError(f"no edges found in any frame{why}")
    t2 = time.perf_counter()
    sigma = None if stress_df is None else stress_df.drop(columns=["gamma"], errors="ignore")
    if _on_disk(table):
        source = _edge_arrays_on_disk(table)
    else:  # a long table: read a few frames at a time too, without copying its columns
        groups = frame_groups(table)
        source = table if groups is None else _edge_arrays_of_chunks(
            (table.iloc[a:b] for a, b in groups), len(table))
    res = inference.infer(source, stress=sigma, **options.infer_kwargs())
    timings["infer_s"] = time.perf_counter() - t2
    local = stress_map_table(table, res, options)
    if local is not None:
        timings["map_s"] = time.perf_counter() - t2 - timings["infer_s"]
    return res, local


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
    t0 = time.perf_counter()
    timings = dict(timings or {})
    tracked = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        movie_source = records is not None and isinstance(source, (str, Path, list, tuple))
        if options.track and movie_source and _on_disk(table):
            warnings.warn(_track_skipped(table, options), UserWarning, stacklevel=2)
        elif options.track and movie_source:
            # tracking is sequential over frames: it runs here, on the whole movie
            t3 = time.perf_counter()
            movie, opened = _open(source, options, None)
            try:
                tracked = _track(movie, table)
            finally:
                if opened:
                    movie.close()
            timings["track_s"] = time.perf_counter() - t3
        stress_df = None if stress is None else io.read_stress(stress)
        res, local = _infer(table, records, stress_df, options, timings)
    extra = list(extra_warnings) + _messages(caught)
    return _assemble(table, records, res, options, source=source, info=info, stress=stress,
                     stress_df=stress_df, name=name,
                     input_kind="movie" if records is not None else "table", timings=timings,
                     extra_warnings=extra, t0=t0 - sum(timings.values()), local=local,
                     tracked=tracked)


def _messages(caught) -> list[str]:
    """The messages of warnings caught during a run (``warnings.catch_warnings(record=True)``)
    that go into its report: all but deprecations."""
    return [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)]


def _assemble(table, records, res, options: Options, *, source, info, stress, stress_df, name,
              input_kind, timings, extra_warnings, t0, local=None,
              tracked=None) -> MovieResult:
    """The :class:`MovieResult` of an inference: per-frame table and summary (stage 4);
    ``tracked``: the output of the tracking stage (:func:`_track`), if it ran."""

    caught_msgs: list[str] = []
    for msg in extra_warnings:
        if msg not in res.warnings and msg not in caught_msgs:
            caught_msgs.append(msg)

    frames = res.frames
    if records is not None:
        frames = records.drop(columns=["message"]).merge(frames, on="frame", how="left")
        frames["used"] = frames["used"].fillna(False).astype(bool)
        frames["n_edges"] = frames["n_edges"].fillna(0).astype(np.int64)
        frames["message"] = records["message"].to_numpy()
    elif {"cell_i", "cell_j"} <= set(table.columns):
        frames = frames.copy()
        frames.insert(1, "n_cells", _n_cells_table(table).reindex(frames["frame"]).to_numpy())
    if stress_df is not None and "gamma" in stress_df.columns:
        g = stress_df.set_index("frame")["gamma"]
        frames.insert(1, "gamma", g.reindex(frames["frame"]).to_numpy())
    if options.frame_interval is not None:
        frames.insert(1, "time_s", frames["frame"].to_numpy() * float(options.frame_interval))
    t1_table = div_table = None
    if tracked is not None:
        t1_table, div_table, per_frame, track_summary = tracked
        for col_name in ("n_t1", "n_divisions"):
            frames[col_name] = per_frame[col_name].reindex(frames["frame"]).fillna(0).astype(
                np.int64).to_numpy()
    timings["total_s"] = time.perf_counter() - t0

    if name is None:
        name = _default_name(source)
    inf = res.to_dict(include_maps=False)
    inf_params = inf.pop("params")
    inf.pop("warnings")
    option_names = set(options.to_dict())
    summary = {
        "name": name,
        "source": _source_repr(source),
        "input": input_kind,
        "read": None if info is None else {
            "kind": info.kind, "reason": info.reason, "shape": list(info.shape),
            "format": info.format, "frames": [int(records["frame"].min()),
                                              int(records["frame"].max())]
            if records is not None and len(records) else None,
            "sampled_frames": list(info.sampled_frames), "notes": list(info.notes)},
        "units": _units(options, info),
        "stress_file": str(stress) if isinstance(stress, (str, Path)) else None,
        "n_frames": int(len(frames)),
        "n_frames_used": int(frames["used"].sum()),
        "edge_table": {"rows": int(len(table)), "on_disk": _on_disk(table)},
        "mean_edges_per_frame": float(res.frames["n_edges"].mean()),
        "length_unit": "pixel" if options.pixel_size is None else "µm",
        "time_unit": "frame" if options.frame_interval is None else "s",
        **inf,
        "parameters": {**options.to_dict(),
                       **{k: v for k, v in inf_params.items() if k not in option_names}},
        "warnings": list(res.warnings) + caught_msgs,
        "power": _sig.power_summary(res.significance),
        **({"forces": _forces_summary(frames, stress_df, options)} if options.forces else {}),
        "tracking": None if tracked is None else track_summary,
        "versions": io.versions(),
        "timings": timings,
    }
    for sname, st in summary["stress"].items():
        st["r_sigma_c_star_test"] = _stress_c_star_test(res, sname, options)
    if local is not None:
        summary["stress_map"] = local.to_dict()
    return MovieResult(name=name, table=table, frames=frames, inference=res, summary=summary,
                       stress=stress_df, options=options, local=local, t1=t1_table,
                       divisions=div_table)


def stress_map_table(table: pd.DataFrame, res, options: Options):
    """Local C* at the movie's l* (None when off, l* undefined or the view too small)."""

    if not options.map_window or not np.isfinite(res.l_star):
        return None
    try:
        if _on_disk(table):
            return _stress_map_on_disk(table, res.l_star, options)
        groups = frame_groups(table)
        if groups is not None:  # a long table: the windows' pairs a few frames at a time
            win = stressmap.make_windows(table, float(options.map_window),
                                         kind=options.map_kind)
            return _stress_map_chunks(lambda: (table.iloc[a:b] for a, b in groups), win,
                                      res.l_star, options)
        return stressmap.local_c_star(table, res.l_star, window=float(options.map_window),
                                      kind=options.map_kind, min_edges=int(options.min_edges))
    except ValueError as exc:
        warnings.warn(f"no stress map: {exc}", stressmap.StressMapWarning, stacklevel=2)
        return None


def _on_disk(table) -> bool:
    """The edge table is an :class:`tissuestress.io.edgefile.EdgeFile` (kept on disk)."""

    return isinstance(table, EdgeFile)


#: Columns the inference reads back from an edge table on disk (duplicates need the geometry).
_INFER_COLUMNS = ("frame", "length", "angle", "interior", "cell_i", "cell_j", "x0", "y0", "x1",
                  "y1")
#: Columns the stress map reads back from an edge table on disk.
_MAP_COLUMNS = ("frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1", "border", "length",
                "angle", "interior")


def _edge_arrays_on_disk(ef):
    """The inference's input from an edge table on disk, read in chunks of whole frames:
    exactly what :func:`tissuestress.stress.inference.infer` makes of the whole table (duplicate
    rows dropped and warned the same way), about 24 bytes per used edge."""
    cols = [c for c in _INFER_COLUMNS if c in ef.columns]
    return _edge_arrays_of_chunks(ef.iter_chunks(cols), ef.n_rows)


def _edge_arrays_of_chunks(chunks, n_rows: int):
    """What :func:`tissuestress.stress.inference.infer` makes of the concatenated ``chunks``
    (tables of whole frames): duplicates dropped and warned, edges as compact arrays."""


    drop = inference.DuplicateDropper()
    ea = edges.edge_arrays_from_chunks(chunks, n_rows, warn=False, prepare=drop)
    if drop.message:
        ea = replace(ea, warnings=(drop.message, *ea.warnings))
    return ea


def _stress_map_on_disk(ef, l_star: float, options: Options):
    """:func:`tissuestress.stress.stressmap.local_c_star` of an edge table on disk, a chunk of
    frames at a time (every number depends on one frame only, so the result is the same)."""

    cols = [c for c in _MAP_COLUMNS if c in ef.columns]
    sizes: list[float] = []
    ext = None
    for chunk in ef.iter_chunks(cols):  # pass 1: the windows (cell size, field of view)
        for _, tab in chunk.groupby("frame", sort=True):
            try:
                sizes.append(stressmap.estimate_cell_size(tab))
            except ValueError as exc:
                if "no frame with cells" not in str(exc):
                    raise
        try:
            e = stressmap.vertex_extent(chunk)
        except ValueError:
            continue
        ext = e if ext is None else (min(ext[0], e[0]), max(ext[1], e[1]),
                                     min(ext[2], e[2]), max(ext[3], e[3]))
    if not sizes or ext is None:
        raise ValueError("estimate_cell_size: no frame with cells and a non-zero extent")
    win = stressmap.make_windows(None, float(options.map_window), kind=options.map_kind,
                                 cell_size=float(np.median(sizes)), bounds=ext)
    return _stress_map_chunks(lambda: ef.iter_chunks(cols), win, l_star, options)


def frame_groups(table: pd.DataFrame, rows: int | None = None):
    """``[(start, stop), ...]`` row ranges of whole frames, about ``rows`` rows each
    (default :data:`tissuestress.io.edgefile.ROW_GROUP_ROWS`), for a table longer than 4 of them
    whose ``frame`` column is sorted; else None (the table is used whole)."""

    rows = int(rows or edgefile.ROW_GROUP_ROWS)
    if len(table) <= 4 * rows or "frame" not in table.columns:
        return None
    try:
        fr = pd.to_numeric(table["frame"]).to_numpy(np.float64)
    except (TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(fr)) and np.all(fr[1:] >= fr[:-1])):
        return None
    starts = np.flatnonzero(np.r_[True, fr[1:] != fr[:-1]])  # first row of each frame
    cuts = np.unique(starts[np.searchsorted(starts, np.arange(0, len(fr), rows),
                                            side="right") - 1])
    bounds = [*cuts.tolist(), len(fr)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _stress_map_chunks(chunks, win, l_star: float, options: Options):
    """:func:`tissuestress.stress.stressmap.local_c_star` on the windows ``win``, chunk by chunk
    (``chunks()``: an iterator of tables of whole frames, in frame order); the same table,
    numbers and warnings as one call on the whole table."""


    parts, others, first = [], [], None
    n_nan = 0
    zero_frames: list[int] = []
    for chunk in chunks():  # pass 2: local C* per window per frame
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", stressmap.StressMapWarning)
            try:
                lc = stressmap.local_c_star(chunk, l_star, window=win,
                                            min_edges=int(options.min_edges))
            except ValueError as exc:
                if "has no usable edges" in str(exc):
                    continue
                raise
        first = first or lc
        parts.append(lc.table)
        for m in lc.warnings:
            nan = re.match(r"dropped (\d+) row\(s\) with NaN/inf", m)
            zero = re.match(r"frame\(s\) \[(.*)\] have only zero-length edges", m)
            if nan:
                n_nan += int(nan.group(1))
            elif zero:
                zero_frames += [int(v) for v in zero.group(1).split(",")]
            elif "window-frames have fewer than" not in m and m not in others:
                others.append(m)
    if first is None:
        raise ValueError("local_c_star: the edge table has no usable edges")
    tab = pd.concat(parts, ignore_index=True)
    # the messages of edges.edge_arrays for the whole table, in its order
    msgs = others + ([f"dropped {n_nan} row(s) with NaN/inf frame, length or angle"]
                     if n_nan else [])
    if zero_frames:
        msgs.append(f"frame(s) {zero_frames} have only zero-length edges: normalised lengths "
                    "are undefined there")
    n_unused = int((~tab["used"].to_numpy(bool)).sum())
    if n_unused:  # the message local_c_star gives for the whole table
        msgs.append(f"{n_unused} of {len(tab)} window-frames have fewer than "
                    f"{int(options.min_edges)} edges (C* = NaN there); window side "
                    f"{win.size_cells:.3g} cells")
    for m in msgs:
        warnings.warn(m, stressmap.StressMapWarning, stacklevel=2)
    return stressmap.LocalCStar(table=tab, windows=win, l_star=first.l_star,
                                normalise=first.normalise, warnings=tuple(msgs),
                                params=dict(first.params))


def _track_skipped(ef, options: Options) -> str:
    """The warning of a tracking stage skipped because the edge table is on disk."""
    return (f"tracking skipped (no t1.parquet, divisions.parquet, n_t1/n_divisions): the edge "
            f"table ({ef.n_rows:,} rows, {ef.nbytes / 1e6:,.0f} MB) is larger than "
            f"max_table_mb = {options.max_table_mb:g} MB and is kept on disk, but T1 detection "
            f"needs all of it in memory and ~2.5x more (about {3.5 * ef.nbytes / 1e9:.1f} GB; "
            "docs/inputs.md); to track, run with max_table_mb=None (CLI: --max-table-mb inf) "
            "on a machine with that memory, or track chunks of frames with "
            "tissuestress.junctions.tracking.track and t1_events")


def _track(movie, table: pd.DataFrame):
    """Tracking stage: (t1, divisions, per-frame counts, summary), frames numbered as in
    ``frames.csv`` and the edge table.

    Frame numbers are taken from the file names of a folder of frames when they show a gap
    (``t_3`` missing between ``t_2`` and ``t_4``), so the tracker expects the longer motion.
    """

    T = len(movie)
    fnum = np.asarray(getattr(movie, "frame_numbers", np.arange(T)), dtype=np.int64)
    numbers = None
    files = list(getattr(movie.info, "files", None) or [])
    if len(files) == T > 1:
        try:
            f = tracking.frame_numbers(files)
            step = int(np.diff(f).min())
            if np.all(np.diff(f) % step == 0):
                numbers = (f - f[0]) // step
        except ValueError:
            numbers = None
    tracked = tracking.track(movie, frames=numbers, kind=movie.info.kind, keep_labels=False)
    edges = table.assign(frame=np.searchsorted(fnum, table["frame"].to_numpy(np.int64)))
    t1 = tracking.t1_events(tracked, edges=edges)
    div = tracking.divisions(tracked)
    fr = tracked.frames

    def renumber(v):  # tracker frame numbers -> the movie's frame numbers
        return fnum[np.searchsorted(fr, np.asarray(v, dtype=np.int64))]

    for c in ("frame", "frame_lost", "frame_before"):
        t1[c] = renumber(t1[c])
    div["frame"] = renumber(div["frame"])
    per_frame = pd.DataFrame({
        "n_t1": tracking.t1_per_frame(t1, fnum),
        "n_divisions": div.groupby("frame").size().reindex(fnum, fill_value=0).to_numpy(),
    }, index=fnum)
    summary = {
        **{k: v for k, v in tracked.to_dict().items() if k != "warnings"},
        "n_t1": int(len(t1)), "n_t1_interior": int(t1["interior"].sum()),
        "n_divisions": int(len(div)),
        "t1_rule": {k: t1.attrs.get(k) for k in ("persist", "max_delay")},
        "gaps": None if numbers is None or np.all(np.diff(numbers) == 1)
        else [int(v) for v in numbers],
    }
    for w in tracked.warnings:
        warnings.warn(w, UserWarning, stacklevel=2)
    return t1, div, per_frame, summary


def _forces_summary(frames: pd.DataFrame, stress_df, options: Options) -> dict:
    """Force-inference numbers of a movie: frames inferred, R(σ_FI,xy, C*) and, with a known
    stress, R(σ_FI,xy, σ), each with a 95 % bootstrap interval over frames and the p-value of
    the trend-robust test (first differences against AAFT surrogates, seeded)."""

    ok = np.isfinite(frames["sigma_fi_xy"].to_numpy(float))
    out = {"frames_inferred": int(ok.sum()), "units": _forces.UNITS,
           "median_mu": _num(np.nanmedian(frames["fi_mu"])) if ok.any() else None,
           "median_residual": _num(np.nanmedian(frames["fi_residual"])) if ok.any() else None}
    if "c_star" in frames.columns:
        out["r_sigma_fi_xy_c_star"] = _forces.series_correlation(
            frames["sigma_fi_xy"], frames["c_star"], seed=options.seed)
    if stress_df is not None:
        st = stress_df.set_index("frame")
        for c in st.columns:
            if c != "gamma" and pd.api.types.is_numeric_dtype(st[c]):
                out[f"r_sigma_fi_xy_{c}"] = _forces.series_correlation(
                    frames["sigma_fi_xy"], st[c].reindex(frames["frame"]), seed=options.seed)
    return out


def _stress_c_star_test(res, name: str, options: Options) -> dict:
    """R(σ, C*) of a known stress with the trend-robust test of
    :func:`tissuestress.stress.significance.pair_correlation_test` (the same as R_max's)."""
    fr = res.frames[res.frames["used"]]
    return _sig.pair_correlation_test(fr[name].to_numpy(float), fr["c_star"].to_numpy(float),
                                      n_surrogates=options.n_surrogates or 999,
                                      seed=options.seed).to_dict()


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _open(source, options: Options, frames):
    """The source as a lazy :class:`tissuestress.io.Movie` (and whether it was opened here)."""

    if isinstance(source, io.Movie):
        movie = source if frames is None else source._select(frames)
        return movie, False
    movie = io.open_movie(source, kind=options.kind, pixel_size=options.pixel_size,
                          frame_interval=options.frame_interval, frames=frames,
                          where="array" if isinstance(source, np.ndarray) else None)
    return movie, True


def _units(options: Options, info) -> dict:
    """The calibration used, for summary.json (what, in which unit, from where)."""
    if info is not None and hasattr(info, "units"):
        u = dict(info.units)
        if options.pixel_size is not None and info.pixel_size is None:
            u.update(pixel_size=options.pixel_size, length_unit="µm", pixel_size_from="given")
        if options.frame_interval is not None and info.frame_interval is None:
            u.update(frame_interval=options.frame_interval, time_unit="s",
                     frame_interval_from="given")
        return u
    return {"pixel_size": options.length_scale,
            "length_unit": "pixel" if options.pixel_size is None else "µm",
            "pixel_size_from": "given" if options.pixel_size is not None
            else "unknown: lengths in pixels (edge table input)",
            "frame_interval": options.frame_interval or 1.0,
            "time_unit": "frame" if options.frame_interval is None else "s",
            "frame_interval_from": "given" if options.frame_interval is not None
            else "unknown: time in frames"}


def _default_name(source) -> str:
    if isinstance(source, (list, tuple)) and source:
        return Path(source[0]).resolve().parent.name or "movie"
    if isinstance(source, (str, Path)):
        p = Path(source)
        return (p.resolve().name if p.is_dir() else p.stem) or "movie"
    return "movie"


def _source_repr(source):
    if isinstance(source, (list, tuple)):
        return [str(p) for p in source]
    if isinstance(source, (str, Path)):
        return str(source)
    if isinstance(source, pd.DataFrame):
        return "<edge table in memory>"
    info = getattr(source, "info", None)
    if info is not None and hasattr(info, "source"):
        return str(info.source)
    return f"<array {getattr(source, 'shape', '?')}>"
