"""The stages after the junction graphs, on any edge table: inference, stress map, tracking.

Every input (a movie, frames of a movie graphed on workers, an edge table) reaches these stages
as an edge store (:mod:`tissuestress.workflow.edgestore`: in memory or on disk, one interface),
read in chunks of whole frames, so that each stage has one code path and the numbers are the
same however the table is kept:

* :func:`infer_edges`: :func:`tissuestress.stress.inference.infer` on the edges, read a chunk
  at a time (duplicate rows dropped and warned as for the whole table), and the stress map;
* :func:`stress_map`: :func:`tissuestress.stress.stressmap.local_c_star` at the movie's l*, in
  two passes over the chunks (the windows, then local C* per window per frame);
* :func:`track_cells`: cells followed through the movie, T1s and divisions (it needs the
  whole table in memory: skipped, warned, when the table is on disk);
* :func:`forces_summary`: the movie's numbers of force inference; :func:`forces_warnings`:
  its warnings.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd

from tissuestress.junctions import edges, tracking, tracking_kernels
from tissuestress.stress import forces as _forces
from tissuestress.stress import inference, stressmap
from tissuestress.util import fork as _fork
from tissuestress.util import jit
from tissuestress.workflow.options import Options

__all__ = ["INFER_COLUMNS", "MAP_COLUMNS", "edge_arrays", "infer_edges", "stress_map",
           "track_cells", "start_cells", "start_tracking", "TrackingJob", "forces_summary",
           "forces_warnings",
           "T1_KERNELS"]

#: The T1 kernels of the tracking stage (:func:`tissuestress.junctions.tracking.t1_events`)
#: with the signatures it calls them with. On a first run of ``tissuestress infer`` two small
#: ones (``was_settled``, ``gain_runs``) compile in the background process after the cells'
#: kernels (:func:`tissuestress.cli.infer.later_kernels`); the others compile in this process
#: after the graphs (:func:`start_tracking`); the forked process finding the T1s then loads
#: them all.
T1_KERNELS = (
    (tracking_kernels.loss_candidates,
     "(int64[::1], int64, int64[::1], int64[::1], int64, int64)"),
    (tracking_kernels.scan_losses,
     "(int64[:, ::1], int64[:, ::1], boolean[:, ::1], int64, int64, int64, int64, int64, "
     "int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], "
     "int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], int64)"),
    (tracking_kernels.was_settled,
     "(int64[::1], int64, int64, int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], "
     "int64[::1], int64)"),
    (tracking_kernels.gain_runs,
     "(int64[::1], int64[::1], float64[::1], int64, int64, int64[::1], int64[::1], "
     "float64[::1], int64[::1], int64[::1], int64[::1], int64)"),
    (tracking_kernels.exchange_rows,
     "(int64[:, ::1], int64[::1], int64[::1], float64[::1], int64[::1], int64[::1], "
     "int64[::1], int64)"),
)

#: Columns the inference reads of an edge table (duplicates need the geometry).
INFER_COLUMNS = ("frame", "length", "angle", "interior", "cell_i", "cell_j", "x0", "y0", "x1",
                 "y1")
#: Columns the stress map reads of an edge table.
MAP_COLUMNS = ("frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1", "border", "length",
               "angle", "interior")
#: Columns :func:`tissuestress.stress.stressmap.local_c_star` needs.
MAP_REQUIRED = ("frame", "length", "angle", "x0", "y0", "x1", "y1")


def edge_arrays(store) -> edges.EdgeArrays:
    """The inference's input from an edge store, read in chunks of whole frames: exactly what
    :func:`tissuestress.stress.inference.infer` makes of the whole table (duplicate rows
    dropped and warned the same way), about 24 bytes per used edge.

    Parameters
    ----------
    store : tissuestress.workflow.edgestore.MemoryEdges or tissuestress.io.edgefile.EdgeFile

    Returns
    -------
    tissuestress.junctions.edges.EdgeArrays
    """
    cols = [c for c in INFER_COLUMNS if c in store.columns]
    drop = inference.DuplicateDropper()
    ea = edges.edge_arrays_from_chunks(store.iter_chunks(cols), store.n_rows, warn=False,
                                       prepare=drop)
    if drop.message:
        ea = replace(ea, warnings=(drop.message, *ea.warnings))
    return ea


def infer_edges(store, records, stress_df, options: Options, timings: dict):
    """Stage 3: the inference and the stress map of an edge store.

    Parameters
    ----------
    store : edge store
    records : pandas.DataFrame or None
        Per-frame graph records (for the message of a movie without edges).
    stress_df : pandas.DataFrame or None
        Known stress (``frame`` + columns; ``gamma`` is not a stress).
    options : tissuestress.workflow.options.Options
    timings : dict
        ``infer_s`` (and ``map_s``) are added, in seconds.

    Returns
    -------
    (tissuestress.stress.inference.InferenceResult, LocalCStar or None)

    Raises
    ------
    ValueError
        No edge in any frame.
    """
    if len(store) == 0:
        why = ""
        if records is not None and len(records):
            why = f" ({records['message'].iloc[0]})"
        raise ValueError(f"no edges found in any frame{why}")
    t2 = time.perf_counter()
    sigma = None if stress_df is None else stress_df.drop(columns=["gamma"], errors="ignore")
    res = inference.infer(edge_arrays(store), stress=sigma, **options.infer_kwargs())
    timings["infer_s"] = time.perf_counter() - t2
    local = stress_map(store, res.l_star, options)
    if local is not None:
        timings["map_s"] = time.perf_counter() - t2 - timings["infer_s"]
    return res, local


def stress_map(store, l_star: float, options: Options):
    """Local C* at the movie's l* (:func:`tissuestress.stress.stressmap.local_c_star`), a
    chunk of frames at a time: every number depends on one frame only, so the table, numbers
    and warnings are those of one call on the whole table.

    Returns
    -------
    tissuestress.stress.stressmap.LocalCStar or None
        None when the map is off (``options.map_window == 0``), l* is undefined, or the map
        cannot be made (warned as ``no stress map: ...``: columns missing, the view smaller
        than a window).
    """
    if not options.map_window or not np.isfinite(l_star):
        return None
    try:
        missing = [c for c in MAP_REQUIRED if c not in store.columns]
        if missing:
            raise ValueError(f"local_c_star: the edge table lacks column(s) {missing} (see "
                             "docs/data_model.md)")
        cols = [c for c in MAP_COLUMNS if c in store.columns]
        win = _map_windows(store, cols, options)
        return _stress_map_chunks(lambda: store.iter_chunks(cols), win, l_star, options)
    except ValueError as exc:
        warnings.warn(f"no stress map: {exc}", stressmap.StressMapWarning, stacklevel=2)
        return None


def _map_windows(store, cols, options: Options) -> stressmap.Windows:
    """Pass 1 of the stress map: the windows (median cell size over frames, the field of
    view of all vertices), as :func:`tissuestress.stress.stressmap.make_windows` makes them
    of the whole table."""
    sizes: list[float] = []
    ext = None
    for chunk in store.iter_chunks(cols):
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
    return stressmap.make_windows(None, float(options.map_window), kind=options.map_kind,
                                  cell_size=float(np.median(sizes)), bounds=ext)


def _stress_map_chunks(chunks, win, l_star: float, options: Options):
    """Pass 2 of the stress map: :func:`tissuestress.stress.stressmap.local_c_star` on the
    windows ``win``, chunk by chunk (``chunks()``: an iterator of tables of whole frames, in
    frame order); the same table, numbers and warnings as one call on the whole table."""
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


def track_cells(open_movie, store, options: Options, timings: dict):
    """The tracking stage: cells followed through the movie, T1 transitions and divisions.

    Parameters
    ----------
    open_movie : callable or None
        ``open_movie()`` -> a context manager giving the :class:`tissuestress.io.Movie`
        (called only when tracking runs); None: no movie (an edge-table input).
    store : edge store
        The movie's edge table; tracking needs all of it in memory, so a table on disk skips
        the stage (warned, with what it would take).
    options : tissuestress.workflow.options.Options
    timings : dict
        ``track_s`` is added (seconds).

    Returns
    -------
    (t1, divisions, per_frame, summary) or None
        Frames numbered as in ``frames.csv`` and the edge table; None when not tracked.
    """
    job = start_tracking(open_movie, store, options, fork=False)
    return None if job is None else job.result(timings)


class TrackingJob:
    """The tracking stage under way (:func:`start_tracking`): the cells followed in one
    forked child (:func:`start_cells`, from before the graphs) and the T1s and divisions
    found in another (after them, while this process infers).

    Call :meth:`result` (or :meth:`cancel`) once.
    """

    def __init__(self, job: _fork.Forked, t_start: float | None):
        self.job, self.t_start = job, t_start

    def result(self, timings: dict):
        """``(t1, divisions, per_frame, summary)`` as :func:`track_cells` gives them (its
        warnings issued here); ``track_s`` (seconds the tracking itself took, in the
        children: cells, then events) and, when forked, ``track_wait_s`` (seconds this
        process waited for it) are added to ``timings``."""
        t = time.perf_counter()
        out, seconds = self.job.result()
        timings["track_s"] = seconds
        if self.t_start is not None:
            timings["track_wait_s"] = time.perf_counter() - t
        return out

    def cancel(self) -> None:
        """Stop the children (a failed or abandoned run)."""
        self.job.cancel()


def start_cells(open_movie, options: Options, *, fork_ok: bool = True):
    """Follow the cells of a movie (the first half of tracking, which needs no edges) in a
    forked child, started before the junction graphs so that both run at once.

    Parameters
    ----------
    open_movie : callable or None
        ``open_movie()`` -> a context manager giving a :class:`tissuestress.io.Movie` opened
        afresh (the child reads its own frames: an open file is not shared across a fork).
    options : Options
    fork_ok : bool
        False: nothing to start (the movie cannot be opened again, e.g. a Movie object).

    Returns
    -------
    tissuestress.util.fork.Forked or None
        None when tracking is off, forking is off (:func:`tissuestress.util.fork.enabled`)
        or not allowed; pass it to :func:`start_tracking`.
    """
    if not (options.track and open_movie is not None and fork_ok and _fork.enabled()):
        return None
    return _fork.start(_follow_opened, open_movie)


def start_tracking(open_movie, store, options: Options, *, cells=None, fork: bool | None = None):
    """Start the tracking stage (:func:`track_cells`) after the graphs: the T1s and divisions
    are found in a forked child while the caller goes on; fetch with
    :meth:`TrackingJob.result`.

    Parameters
    ----------
    open_movie, store, options
        As in :func:`track_cells`.
    cells : tissuestress.util.fork.Forked, optional
        The cells already being followed (:func:`start_cells`); else they are followed here
        (or in the child).
    fork : bool, optional
        False: run the whole stage now, in this process (the serial path); True: in a forked
        child. Default: in a child when ``cells`` is given (the child then needs no movie),
        else here.

    Returns
    -------
    TrackingJob or None
        None when not tracked (tracking off, no movie, or the table on disk: warned).
    """
    if not options.track or open_movie is None or store.on_disk:
        if cells is not None:
            cells.cancel()
        if options.track and open_movie is not None:
            warnings.warn(_track_skipped(store, options), UserWarning, stacklevel=2)
        return None
    t0 = time.perf_counter()
    use_fork = (cells is not None and _fork.enabled()) if fork is None else bool(fork)
    if use_fork:  # a first run: the T1 kernels no background process compiles, here, once,
        # while the cells are still being followed in the other process
        jit.compile_here([(d, sig) for d, sig in T1_KERNELS
                          if jit.will_compile(d) and not jit.in_background(d)])
    followed = cells.result() if cells is not None else None  # its warnings issued here
    job = _fork.start(_track_job, open_movie, store, followed, fork=use_fork)
    return TrackingJob(job, t0 if use_fork else None)


def _track_job(open_movie, store, followed):
    """(tracking stage's output, seconds it took): the cells (unless ``followed``), then the
    T1s and divisions."""
    if followed is None:
        followed = _follow_opened(open_movie)
    cells, seconds = followed  # seconds the cells took, wherever they were followed
    jit.wait_background([d for d, _ in T1_KERNELS])  # a first run: compiled elsewhere
    t = time.perf_counter()
    out = _events(*cells, store.read())
    return out, seconds + time.perf_counter() - t


def _follow_opened(open_movie):
    """(:func:`_follow` of the opened movie, seconds it took)."""
    t = time.perf_counter()
    with open_movie() as movie:
        out = _follow(movie)
    return out, time.perf_counter() - t


def _track_skipped(ef, options: Options) -> str:
    """The warning of a tracking stage skipped because the edge table is on disk."""
    return (f"tracking skipped (no t1.parquet, divisions.parquet, n_t1/n_divisions): the edge "
            f"table ({ef.n_rows:,} rows, {ef.nbytes / 1e6:,.0f} MB) is larger than "
            f"max_table_mb = {options.max_table_mb:g} MB and is kept on disk, but T1 detection "
            f"needs all of it in memory and ~2.5x more (about {3.5 * ef.nbytes / 1e9:.1f} GB; "
            "docs/inputs.md); to track, run with max_table_mb=None (CLI: --max-table-mb inf) "
            "on a machine with that memory, or track chunks of frames with "
            "tissuestress.junctions.tracking.track and t1_events")


def _follow(movie):
    """First half of the tracking stage (no edges needed): ``(tracked, numbers, fnum)``, the
    :class:`tissuestress.junctions.tracking.Tracked` cells, the tracker's frame numbers (None:
    consecutive) and the movie's frame numbers.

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
    return tracked, numbers, fnum


def _events(tracked, numbers, fnum, table: pd.DataFrame):
    """Second half of the tracking stage: (t1, divisions, per-frame counts, summary), frames
    numbered as in ``frames.csv`` and the edge table."""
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
        "n_t1_uncertain": int(t1["uncertain"].sum()),
        "frames_uncertain": int(tracked.frame_quality["flagged"].sum()),
        "t1_rule": {k: t1.attrs.get(k) for k in ("persist", "max_delay", "min_length",
                                                 "min_flanks")},
        "gaps": None if numbers is None or np.all(np.diff(numbers) == 1)
        else [int(v) for v in numbers],
    }
    for w in tracked.warnings:
        warnings.warn(w, UserWarning, stacklevel=2)
    return t1, div, per_frame, summary


def forces_summary(frames: pd.DataFrame, stress_df, options: Options) -> dict:
    """Force-inference numbers of a movie: frames inferred, median mu and residual, the
    frames whose prior and mu search start afresh (``fresh_start_frames``: the
    ``fi_chain_start`` frames, :class:`tissuestress.workflow.frameforces.ForceJob`),
    R(σ_FI,xy, C*) and, with a known
    stress, R(σ_FI,xy, σ), each with a 95 % bootstrap interval over frames and the p-value of
    the trend-robust test (first differences against AAFT surrogates, seeded)."""
    ok = np.isfinite(frames["sigma_fi_xy"].to_numpy(float))
    numbers = frames["frame"].to_numpy()
    out = {"frames_inferred": int(ok.sum()), "units": _forces.UNITS,
           "median_mu": _num(np.nanmedian(frames["fi_mu"])) if ok.any() else None,
           "median_residual": _num(np.nanmedian(frames["fi_residual"])) if ok.any() else None,
           # the frames whose prior and mu search start afresh (each other frame's come from
           # the frame before it)
           "fresh_start_frames": ([int(f) for f in numbers[frames["fi_chain_start"]
                                                           .to_numpy(bool)]]
                                  if "fi_chain_start" in frames else None)}
    if "fi_abic_edge" in frames:  # frames where an end rule of the mu search applied
        edge = frames["fi_abic_edge"].to_numpy(object)  # read back from csv: NaN for ""
        for end in ("upper", "lower"):
            out[f"{end}_end_frames"] = [int(f) for f in numbers[edge == end]]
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


def forces_warnings(summary: dict) -> list[str]:
    """Movie-level warnings of :func:`forces_summary`'s numbers: the frames where ABIC was
    lowest at the upper end of the mu range (the prior dominates, no posterior s.d.)."""
    upper = summary.get("upper_end_frames") or []
    if not upper:
        return []
    shown = ", ".join(str(f) for f in upper[:8]) + (", ..." if len(upper) > 8 else "")
    return [f"force inference: no sigma_fi_xy_std in {len(upper)} of "
            f"{summary['frames_inferred']} frames, mu at the upper end ({shown}): their "
            f"tensions stay close to the prior mean (the previous frame's, in a tracked movie; "
            f"forces.upper_end_frames, docs/forces.md)"]


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None
