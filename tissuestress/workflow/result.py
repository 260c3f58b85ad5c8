"""The result bundle of one movie: :class:`MovieResult`, how it is made, saved and loaded.

:func:`bundle` is stage 4 of the pipeline: the per-frame table (``frames.csv``: the graph
records joined with the inference's per-frame columns) and the JSON summary (``summary.json``)
of an inference, whatever the input was. :meth:`MovieResult.save` writes the bundle atomically
(the summary last, so a folder with ``summary.json`` is complete) and :meth:`MovieResult.load`
reads it back, R map included, so figures can be remade without recomputing
(:func:`write_figures`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import io
from tissuestress.io import atomic_path
from tissuestress.io.edgefile import EdgeFile
from tissuestress.report import figures as plots
from tissuestress.stress import inference, significance
from tissuestress.stress.defaults import N_SURROGATES
from tissuestress.stress.stressmap import LocalCStar
from tissuestress.util import fork
from tissuestress.workflow.edgestore import MemoryEdges, as_edge_store
from tissuestress.workflow.options import Options
from tissuestress.workflow.stages import forces_summary, forces_warnings

__all__ = ["MovieResult", "RunInput", "bundle", "write_figures", "figure_jobs", "time_axis",
           "FIGURES",
           "TABLE_FILES"]

#: Files of a saved result, besides the figures; ``summary.json`` is written last.
TABLE_FILES = ("edges.parquet", "frames.csv", "maps.npz", "summary.json")
#: The standard figures of a saved result (plus ``r_sigma_<name>.png`` per known stress).
FIGURES = ("r_map.png", "c_star.png", "c_of_l.png", "polar_first.png", "polar_last.png")


@dataclass(eq=False)
class MovieResult:
    """Everything one pipeline run produced for one movie.

    Attributes
    ----------
    name : str
        The movie's name (its result folder in a batch).
    edges : tissuestress.workflow.edgestore.MemoryEdges or tissuestress.io.edgefile.EdgeFile
        The edge table (``edges.parquet``) behind one interface, in memory or kept on disk (a
        movie whose rows outgrew ``Options.max_table_mb``, or a big saved bundle loaded); a
        DataFrame given here is wrapped. :attr:`table` is it as a DataFrame (from disk: the
        whole file read on each access, ~100 B a row); :meth:`iter_table` and
        :meth:`table_of` read parts.
    frames : pandas.DataFrame
        One row per frame (``frames.csv``): the graph numbers of each frame (for movies read
        from images; :data:`tissuestress.workflow.pipeline.RECORD_COLUMNS`, and the
        :data:`~tissuestress.workflow.frameforces.FORCE_COLUMNS` with forces) joined with the inference's per-frame columns (``n_edges``,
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
    edges: MemoryEdges | EdgeFile = field(repr=False)
    frames: pd.DataFrame
    inference: object
    summary: dict
    stress: pd.DataFrame | None = None
    options: Options = field(default_factory=Options)
    local: object = None
    t1: pd.DataFrame | None = None
    divisions: pd.DataFrame | None = None

    def __post_init__(self):
        self.edges = as_edge_store(self.edges)

    @property
    def table(self) -> pd.DataFrame:
        """The edge table as a DataFrame (read from disk on each access when it is kept
        there: :attr:`edge_file`)."""
        return self.edges.read()

    @property
    def warnings(self) -> list[str]:
        """Every warning of the run (inference and input)."""
        return list(self.summary.get("warnings", []))

    @property
    def edge_file(self) -> EdgeFile | None:
        """The :class:`tissuestress.io.edgefile.EdgeFile` holding the edge table, or None when
        the table is in memory."""
        return self.edges if self.edges.on_disk else None

    @property
    def n_edge_rows(self) -> int:
        """Rows of the edge table (without reading it)."""
        return len(self.edges)

    def iter_table(self, columns=None):
        """The edge table in chunks of whole frames.

        Parameters
        ----------
        columns : sequence of str, optional
            Only these columns (and ``frame``).

        Yields
        ------
        pandas.DataFrame
        """
        yield from self.edges.iter_chunks(columns)

    def table_of(self, frames, columns=None) -> pd.DataFrame:
        """The edge-table rows of the given frame ids (reads only those from disk)."""
        return self.edges.read_frames(frames, columns)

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
        written = self._write_tables(out)
        if figures:
            written += [out / n for n in write_figures(self, out)]
        summary = dict(self.summary)
        summary["outputs"] = [p.name for p in written] + ["summary.json"]
        summary["output_bytes"] = {p.name: p.stat().st_size for p in written}
        self.summary = summary
        written.append(io.write_json(summary, out / "summary.json"))
        return written

    def _write_tables(self, out: Path) -> list[Path]:
        """The table files of the bundle (all but the figures and ``summary.json``)."""
        written = [self.edges.place(out / "edges.parquet"),
                   io.write_table(self.frames, out / "frames.csv"),
                   _write_maps(self.inference, out / "maps.npz")]
        if self.local is not None:
            written.append(io.write_table(self.local.table, out / "stress_map.parquet"))
        if self.t1 is not None:
            written.append(io.write_table(self.t1, out / "t1.parquet"))
        if self.divisions is not None:
            written.append(io.write_table(self.divisions, out / "divisions.parquet"))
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
        store = _read_edges(out / "edges.parquet", options.max_table_mb)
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
        return cls(name=summary["name"], edges=store, frames=frames, inference=res,
                   summary=summary, stress=stress, options=options, local=local, **extra)


def _read_edges(path: Path, max_table_mb):
    """A saved edge table: in memory, or as an :class:`~tissuestress.io.edgefile.EdgeFile`
    when it is larger than ``max_table_mb`` (and is a Parquet file)."""
    if path.suffix == ".parquet" and max_table_mb is not None:
        ef = EdgeFile(path)
        if ef.nbytes > 1e6 * float(max_table_mb):
            return ef
    return MemoryEdges(io.read_table(path))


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
    in image orientation. Every other figure (:func:`figure_jobs`) is drawn in a forked
    child (:mod:`tissuestress.util.fork`) while this process draws the rest: the same files
    (serial when forking is off, or when the edge table is on disk and would be read by
    both)."""
    out = Path(out)
    jobs = figure_jobs(result)
    child = None
    if len(jobs) > 1 and fork.enabled() and not result.edges.on_disk:
        child = fork.start(_draw, jobs[0::2], out)
    try:
        _draw(jobs[1::2] if child is not None else jobs, out)
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    if child is not None:
        child.result()
    return [name for name, _ in jobs]


def _draw(jobs, out: Path) -> None:
    for name, make in jobs:
        plots.save(make(), out / name)


def figure_jobs(result: MovieResult) -> list:
    """The standard figures of a result: ``(file name, draw())`` pairs, ``draw() -> Figure``,
    in the order they are listed in ``summary.json``."""
    res = result.inference
    axis = time_axis(result)  # x axis of the time plots
    unit = result.summary.get("length_unit")
    stress_tests = {k: v.get("r_sigma_c_star_test")
                    for k, v in (result.summary.get("stress") or {}).items()}
    fi_test = (result.summary.get("forces") or {}).get("r_sigma_fi_xy_c_star")
    jobs = [("r_map.png", lambda: plots.r_map(res)),
            ("c_star.png", lambda: plots.c_star(res, stress=result.stress, time=axis,
                                                stress_tests=stress_tests)),
            ("c_of_l.png", lambda: plots.c_of_l(res))]
    used = res.used_frames
    if used.size:  # only the rows of the frames drawn are read (from disk, if there)
        first, last = int(used[0]), int(used[-1])
        tab = result.table_of([first, last])
        jobs += [("polar_first.png", lambda: plots.polar(tab, first)),
                 ("polar_last.png", lambda: plots.polar(tab, last))]
    for name, sc in res.stress.items():
        if np.isfinite(sc.r_sigma_c).any():
            jobs.append((f"r_sigma_{name}.png", lambda sc=sc, name=name:
                         plots.stress_correlation(sc, test=stress_tests.get(name))))
    if getattr(res, "significance", None) is not None and res.significance.null.size:
        jobs.append(("significance.png", lambda: plots.significance(res)))
    fr = result.frames
    if "sigma_fi_xy" in fr.columns and np.isfinite(fr["sigma_fi_xy"]).any():
        jobs.append(("sigma_fi.png", lambda: plots.sigma_fi(
            fr, stress=result.stress, time=axis, test=fi_test, p_value=res.p_value)))
        lt = _last_tension_frame(result)
        if lt is not None:
            jobs.append(("tension_map.png", lambda: plots.tension_map(
                result.table_of([lt]), lt, length_unit=unit,
                verdict=plots.test_text("R(σ_FI,xy, C*)", fi_test),
                p_value=(fi_test or {}).get("p_value"))))
    if result.local is not None:
        jobs.append(("stress_map.png", lambda: plots.stress_map(
            result.local, verdict=res.verdict, p_value=res.p_value, length_unit=unit)))
    if result.t1 is not None and "n_t1" in result.frames.columns:
        jobs.append(("t1.png", lambda: plots.c_star_t1(res, result.frames, time=axis)))
    return jobs


def _last_tension_frame(result: MovieResult):
    """Last frame id with a finite ``tension`` in the edge table (None if none), by chunks."""
    if "tension" not in result.edges.columns:
        return None
    last = None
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


# ----------------------------------------------------------------------------- stage 4


@dataclass(frozen=True)
class RunInput:
    """What a run's summary records of its input.

    Attributes
    ----------
    source : path, list of paths, Movie, array or DataFrame
        The source as given to the run.
    info : tissuestress.io.MovieInfo or None
        The reader's record of the movie (None for an edge table).
    records : pandas.DataFrame or None
        The per-frame graph records (:data:`tissuestress.workflow.pipeline.RECORD_COLUMNS`);
        None for an edge-table input.
    stress : path, DataFrame or None
        The known stress as given.
    name : str or None
        Name of the result (None: from the source).
    """

    source: object
    info: object = None
    records: pd.DataFrame | None = None
    stress: object = None
    name: str | None = None

    @property
    def kind(self) -> str:
        """``"movie"`` (junction graphs were made) or ``"table"`` (an edge table given)."""
        return "movie" if self.records is not None else "table"


def bundle(store, run: RunInput, res, options: Options, *, timings: dict, t0: float,
           stress_df=None, local=None, tracked=None, extra_warnings=()) -> MovieResult:
    """Stage 4: the :class:`MovieResult` of an inference, the same for every input.

    Parameters
    ----------
    store : edge store (:mod:`tissuestress.workflow.edgestore`)
    run : RunInput
    res : tissuestress.stress.inference.InferenceResult
    options : Options
    timings : dict
        Seconds per stage; ``total_s`` (since ``t0``, a ``time.perf_counter()``) is added.
    stress_df : pandas.DataFrame, optional
        The known stress read.
    local : tissuestress.stress.stressmap.LocalCStar, optional
    tracked : tuple, optional
        The output of :func:`tissuestress.workflow.stages.track_cells`.
    extra_warnings : sequence of str
        Warnings of the run besides the inference's (reported once each, after them).

    Returns
    -------
    MovieResult
    """
    msgs: list[str] = []
    for msg in extra_warnings:
        if msg not in res.warnings and msg not in msgs:
            msgs.append(msg)
    frames = _frames_table(store, run.records, res, stress_df, options, tracked)
    timings["total_s"] = time.perf_counter() - t0
    summary = _summary(store, run, res, frames, options, stress_df=stress_df, local=local,
                       tracked=tracked, warnings=msgs, timings=timings)
    t1, div = (None, None) if tracked is None else tracked[:2]
    return MovieResult(name=summary["name"], edges=store, frames=frames, inference=res,
                       summary=summary, stress=stress_df, options=options, local=local,
                       t1=t1, divisions=div)


def _frames_table(store, records, res, stress_df, options: Options, tracked) -> pd.DataFrame:
    """``frames.csv``: the graph records (movies; cells per frame of an edge table) joined
    with the inference's per-frame columns, strain, time and T1/division counts."""
    frames = res.frames
    if records is not None:
        frames = records.drop(columns=["message"]).merge(frames, on="frame", how="left")
        frames["used"] = frames["used"].fillna(False).astype(bool)
        frames["n_edges"] = frames["n_edges"].fillna(0).astype(np.int64)
        frames["message"] = records["message"].to_numpy()
    elif {"cell_i", "cell_j"} <= set(store.columns):
        frames = frames.copy()
        frames.insert(1, "n_cells", _n_cells(store).reindex(frames["frame"]).to_numpy())
    if stress_df is not None and "gamma" in stress_df.columns:
        g = stress_df.set_index("frame")["gamma"]
        frames.insert(1, "gamma", g.reindex(frames["frame"]).to_numpy())
    if options.frame_interval is not None:
        frames.insert(1, "time_s", frames["frame"].to_numpy() * float(options.frame_interval))
    if tracked is not None:
        per_frame = tracked[2]
        for col_name in ("n_t1", "n_divisions"):
            frames[col_name] = per_frame[col_name].reindex(frames["frame"]).fillna(0).astype(
                np.int64).to_numpy()
    return frames


def _n_cells(store) -> pd.Series:
    """Distinct cells per frame of an edge table (index ``frame``), a chunk at a time."""
    parts = []
    for chunk in store.iter_chunks(["cell_i", "cell_j"]):
        cells = pd.concat([chunk[["frame", "cell_i"]].rename(columns={"cell_i": "c"}),
                           chunk[["frame", "cell_j"]].rename(columns={"cell_j": "c"})])
        parts.append(cells.drop_duplicates().groupby("frame").size())
    return pd.concat(parts)


def _summary(store, run: RunInput, res, frames, options: Options, *, stress_df, local,
             tracked, warnings, timings) -> dict:
    """``summary.json``: source, units, the inference's numbers, every parameter, warnings,
    force and tracking numbers, versions, timings."""
    info, records = run.info, run.records
    inf = res.to_dict(include_maps=False)
    inf_params = inf.pop("params")
    inf.pop("warnings")
    option_names = set(options.to_dict())
    forces = forces_summary(frames, stress_df, options) if options.forces else None
    summary = {
        "name": run.name if run.name is not None else _default_name(run.source),
        "source": _source_repr(run.source),
        "input": run.kind,
        "read": None if info is None else {
            "kind": info.kind, "reason": info.reason, "shape": list(info.shape),
            "format": info.format, "frames": [int(records["frame"].min()),
                                              int(records["frame"].max())]
            if records is not None and len(records) else None,
            "sampled_frames": list(info.sampled_frames), "notes": list(info.notes)},
        "units": _units(options, info),
        "stress_file": str(run.stress) if isinstance(run.stress, (str, Path)) else None,
        "n_frames": int(len(frames)),
        "n_frames_used": int(frames["used"].sum()),
        "edge_table": {"rows": int(len(store)), "on_disk": bool(store.on_disk)},
        "mean_edges_per_frame": float(res.frames["n_edges"].mean()),
        "length_unit": "pixel" if options.pixel_size is None else "µm",
        "time_unit": "frame" if options.frame_interval is None else "s",
        **inf,
        "parameters": {**options.to_dict(),
                       **{k: v for k, v in inf_params.items() if k not in option_names}},
        "warnings": list(res.warnings) + list(warnings) + (
            forces_warnings(forces) if forces else []),
        "power": significance.power_summary(res.significance),
        **({"forces": forces} if forces is not None else {}),
        "tracking": None if tracked is None else tracked[3],
        "versions": io.versions(),
        "timings": timings,
    }
    for sname, st in summary["stress"].items():
        st["r_sigma_c_star_test"] = _stress_c_star_test(res, sname, options)
    if local is not None:
        summary["stress_map"] = local.to_dict()
    return summary


def _stress_c_star_test(res, name: str, options: Options) -> dict:
    """R(σ, C*) of a known stress with the trend-robust test of
    :func:`tissuestress.stress.significance.pair_correlation_test` (the same as R_max's; run
    with the default number of surrogates when the options skip the test of R_max)."""
    fr = res.frames[res.frames["used"]]
    return significance.pair_correlation_test(
        fr[name].to_numpy(float), fr["c_star"].to_numpy(float),
        n_surrogates=options.n_surrogates or N_SURROGATES.default, seed=options.seed).to_dict()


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
