"""Infer tissue stress from segmented movies: C(l), F(ω), the R_{C,F} map, l*, ω* and C*(t).

Each PATH is one of:

* a movie file (TIFF stack, .npy/.npz, Zarr, or a single 2-D label/skeleton image);
* an edge table (.parquet or .csv with the columns of docs/data_model.md), used as is;
* a folder of frames: image/array files that are all single frames (2-D, or 2-D RGB) of one
  shape, read in natural order (t_2 before t_10);
* a folder of movies: a folder that holds sub-folders or Zarr arrays, or whose files are stacks
  (3-D non-RGB) or have different shapes. Each file and each sub-folder is then its own movie.
  A folder holding a single movie file is that movie.

Every movie gets its own result folder OUTDIR/<name>/ with edges.parquet, frames.csv,
summary.json and figures (r_map.png, c_star.png, c_of_l.png, polar_first.png, polar_last.png).
All files are written atomically and summary.json last, so --resume skips exactly the movies
that finished. A known stress next to a movie (stress.csv in a frames folder or in a folder
holding one movie, or <movie>.stress.csv / <movie>_stress.csv beside a movie file; columns
frame, sigma_xy and optionally sigma_e_xy) adds R_{σ,C*} and the stress-based l* to the
report. One bad movie is reported and the others go on; the exit code is 1 if any failed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

HELP = "infer l*, ω*, R_max and the stress proxy C*(t) from segmented movies (batch)"

IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp")
ARRAY_SUFFIXES = (".npy", ".npz")
TABLE_SUFFIXES = (".parquet", ".csv")
#: Stress columns read from stress.csv (tension stress, energy stress), in this order.
STRESS_COLUMNS = ("sigma_xy", "sigma_e_xy")
FIGURES = ("r_map.png", "c_star.png", "c_of_l.png", "polar_first.png", "polar_last.png")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter  # keep the list above
    parser.add_argument("paths", nargs="+", metavar="PATH",
                        help="movie file, edge table, folder of frames or folder of movies")
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                        help="result folder (one sub-folder per movie)")
    parser.add_argument("--pixel-size", type=float, default=1.0,
                        help="pixel size (e.g. µm); lengths are reported in its unit")
    parser.add_argument("--delta-omega", type=float, default=18.0,
                        help="cone half-width Δω of F(ω) in degrees (paper: 18)")
    parser.add_argument("--n-boot", type=int, default=200,
                        help="bootstrap resamples for the intervals (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--min-edges", type=int, default=10,
                        help="frames with fewer interior edges are excluded")
    parser.add_argument("--jobs", type=int, default=1,
                        help="movies processed in parallel (processes)")
    parser.add_argument("--resume", action="store_true",
                        help="skip movies whose summary.json already exists")
    parser.add_argument("--no-refine", action="store_true",
                        help="no sub-pixel vertex refinement (faster)")
    parser.add_argument("--kind", choices=("auto", "labels", "skeleton"), default="auto",
                        help="how to read pixel values (default: decide per movie)")
    parser.add_argument("--one-movie", action="store_true",
                        help="the PATHs are the frames of one movie, in the order given")
    parser.add_argument("--no-figures", action="store_true", help="write tables only")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


# ----------------------------------------------------------------------------- discovery


@dataclass
class MovieSpec:
    """One unit of work: a movie (or edge table) and where its result goes."""

    name: str
    source: list[str]          # one path, or the frame files of a movie
    kind: str                  # "movie" (file, folder of frames, or file list) or "table"
    stress: str | None = None  # path of a stress.csv
    outdir: str = ""


def _natural_key(p: Path):
    from ..io import natural_key

    return natural_key(p)


def _frame_shape(path: Path):
    """Cheap shape of an image/array file without reading its pixels (None if unknown)."""
    suffix = path.suffix.lower()
    try:
        if suffix in (".tif", ".tiff"):
            import tifffile

            with tifffile.TiffFile(path) as tf:
                return tuple(tf.series[0].shape)
        if suffix == ".npy":
            import numpy as np

            return tuple(np.load(path, mmap_mode="r", allow_pickle=False).shape)
        if suffix in (".png", ".jpg", ".jpeg", ".bmp"):
            from PIL import Image

            with Image.open(path) as im:
                w, h = im.size
                bands = len(im.getbands())
                return (h, w) if bands == 1 else (h, w, bands)
    except Exception:  # unreadable: let the reader report it
        return None
    return None


def _is_single_frame(shape) -> bool:
    if shape is None:
        return False
    return len(shape) == 2 or (len(shape) == 3 and shape[-1] in (3, 4) and shape[-2] > 4)


def _is_zarr(p: Path) -> bool:
    return p.suffix.lower() == ".zarr" or (p.is_dir() and ((p / ".zarray").exists()
                                                             or (p / "zarr.json").exists()))


def _is_edge_table(p: Path) -> bool:
    if p.suffix.lower() not in TABLE_SUFFIXES or p.name.lower().endswith("stress.csv"):
        return False
    try:
        if p.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            cols = set(pq.read_schema(p).names)
        else:
            with open(p, encoding="utf-8", errors="replace") as fh:
                cols = {c.strip() for c in fh.readline().split(",")}
    except Exception:
        return False
    return {"frame", "length", "angle"} <= cols


def _stress_for_file(p: Path) -> str | None:
    for cand in (p.with_name(p.stem + ".stress.csv"), p.with_name(p.stem + "_stress.csv")):
        if cand.is_file():
            return str(cand)
    return None


def classify_folder(folder: Path) -> tuple[str, list[Path]]:
    """Decide what a folder holds: ``("frames", files)`` or ``("movies", entries)``.

    A folder of movies holds sub-folders or Zarr arrays, or files that are stacks (3-D,
    not RGB) or of different shapes; otherwise its image/array files are the frames of one
    movie. Edge tables (.parquet/.csv with frame, length and angle columns) are movies.
    """
    entries = sorted((p for p in folder.iterdir() if not p.name.startswith(".")),
                     key=_natural_key)
    subdirs = [p for p in entries if p.is_dir()]
    files = [p for p in entries if p.is_file()
             and p.suffix.lower() in IMAGE_SUFFIXES + ARRAY_SUFFIXES]
    tables = [p for p in entries if p.is_file() and _is_edge_table(p)]
    if subdirs or tables:
        return "movies", subdirs + files + tables
    if not files:
        raise ValueError(f"{folder}: holds no image, array or edge-table files")
    shapes = [_frame_shape(p) for p in files]
    if len(files) == 1:
        return "movies", files
    if all(_is_single_frame(s) for s in shapes) and len(set(shapes)) == 1:
        return "frames", files
    return "movies", files


def discover(paths: list[str], outdir: Path, one_movie: bool = False) -> list[MovieSpec]:
    """Turn the command-line PATHs into movie specifications (see the module docstring)."""
    specs: list[MovieSpec] = []
    if one_movie:
        files = [Path(p) for p in paths]
        missing = [str(p) for p in files if not p.is_file()]
        if missing:
            raise ValueError(f"--one-movie: not files: {missing}")
        parent = files[0].resolve().parent
        stress = parent / "stress.csv"
        specs.append(MovieSpec(parent.name or "movie", [str(p) for p in files], "movie",
                               str(stress) if stress.is_file() else None))
    else:
        for raw in paths:
            p = Path(raw)
            if not p.exists():
                raise ValueError(f"{p}: no such file or folder")
            specs.extend(_specs_for(p))
    # unique result names
    seen: dict[str, int] = {}
    for s in specs:
        base = "".join(c if c.isalnum() or c in "-_." else "_" for c in s.name) or "movie"
        n = seen.get(base, 0)
        seen[base] = n + 1
        s.name = base if n == 0 else f"{base}_{n + 1}"
        s.outdir = str(outdir / s.name)
    return specs


def _specs_for(p: Path) -> list[MovieSpec]:
    if p.is_file():
        if _is_edge_table(p):
            return [MovieSpec(p.stem, [str(p)], "table", _stress_for_file(p))]
        return [MovieSpec(p.stem, [str(p)], "movie", _stress_for_file(p))]
    if _is_zarr(p):
        return [MovieSpec(p.stem, [str(p)], "movie", None)]
    kind, entries = classify_folder(p)
    own_stress = p / "stress.csv"
    own = str(own_stress) if own_stress.is_file() else None
    if kind == "frames":
        return [MovieSpec(p.resolve().name, [str(p)], "movie", own)]
    out = []
    single = len(entries) == 1
    for e in entries:
        if e.is_dir() and not _is_zarr(e):
            sub_kind, _ = classify_folder(e)
            if sub_kind == "movies":  # nested folder of movies
                out.extend(_specs_for(e))
                continue
            st = e / "stress.csv"
            out.append(MovieSpec(e.name, [str(e)], "movie", str(st) if st.is_file() else None))
        else:
            st = _stress_for_file(e) or (own if single else None)
            out.append(MovieSpec(e.stem, [str(e)], "table" if _is_edge_table(e) else "movie",
                                 st))
    return out


# ----------------------------------------------------------------------------- one movie


@dataclass
class Options:
    pixel_size: float = 1.0
    delta_omega: float = 18.0
    n_boot: int = 200
    seed: int = 0
    min_edges: int = 10
    refine: bool = True
    kind: str = "auto"
    figures: bool = True
    progress: bool = True
    extra: dict = field(default_factory=dict)


def read_stress(path: str):
    """Read a ground-truth stress table: ``frame`` and the stress columns to correlate.

    The columns used are ``sigma_xy`` (tension stress) and ``sigma_e_xy`` (energy stress)
    when present; other columns (gamma, energy, ...) are ignored. Without either, every
    numeric column whose name starts with ``sigma`` or ``stress`` is used.
    """
    import pandas as pd

    df = pd.read_csv(path)
    if "frame" not in df.columns:
        raise ValueError(f"{path}: a stress table needs a 'frame' column")
    numeric = [c for c in df.columns if c != "frame" and pd.api.types.is_numeric_dtype(df[c])]
    cols = [c for c in STRESS_COLUMNS if c in numeric]
    if not cols:  # no standard column: any numeric column named sigma* / stress*
        cols = [c for c in numeric if str(c).lower().startswith(("sigma", "stress"))]
    if not cols:
        raise ValueError(f"{path}: no stress column (expected sigma_xy and/or sigma_e_xy)")
    return df[["frame"] + cols]


def _n_cells(movie):
    import numpy as np

    out = np.empty(len(movie), np.int64)
    for t, f in enumerate(movie):  # one pass per frame (not per cell)
        flat = f.ravel()
        if flat.size and int(flat.max()) <= 4 * flat.size:
            out[t] = np.count_nonzero(np.bincount(flat)[1:])
        else:  # sparse, large label ids
            u = np.unique(flat)
            out[t] = int((u != 0).sum())
    return out


def process_movie(spec: MovieSpec, opts: Options) -> dict:
    """Run the whole pipeline for one movie and write its result folder; returns the summary."""
    import warnings

    import numpy as np
    import pandas as pd

    from .. import inference, io

    t0 = time.perf_counter()
    timings = {}
    out = Path(spec.outdir)
    caught_msgs: list[str] = []
    info = None
    n_cells = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if spec.kind == "table":
            table = io.read_table(spec.source[0])
        else:
            src = spec.source if len(spec.source) > 1 else spec.source[0]
            movie, info = io.read_frames(src, kind=opts.kind, return_info=True)
            timings["read_s"] = time.perf_counter() - t0
            from .. import graph

            t1 = time.perf_counter()
            table = graph.edge_table(movie, pixel_size=opts.pixel_size, refine=opts.refine,
                                     progress=opts.progress)
            timings["graph_s"] = time.perf_counter() - t1
            n_cells = pd.Series(_n_cells(movie), index=np.arange(len(movie)))
        stress = read_stress(spec.stress) if spec.stress else None
        t2 = time.perf_counter()
        if len(table) == 0:
            raise ValueError("no edges found in any frame")
        res = inference.infer(table, delta_omega=opts.delta_omega, n_boot=opts.n_boot,
                              seed=opts.seed, min_edges=opts.min_edges, stress=stress)
        timings["infer_s"] = time.perf_counter() - t2
    for w in caught:
        msg = str(w.message)
        if msg not in res.warnings and msg not in caught_msgs and not issubclass(
                w.category, DeprecationWarning):
            caught_msgs.append(msg)

    frames = res.frames.copy()
    if n_cells is not None:
        frames.insert(1, "n_cells", n_cells.reindex(frames["frame"]).to_numpy())
    else:
        if {"cell_i", "cell_j"} <= set(table.columns):
            cells = pd.concat([table[["frame", "cell_i"]].rename(columns={"cell_i": "c"}),
                               table[["frame", "cell_j"]].rename(columns={"cell_j": "c"})])
            nc = cells.drop_duplicates().groupby("frame").size()
            frames.insert(1, "n_cells", nc.reindex(frames["frame"]).to_numpy())
    io.write_table(table, out / "edges.parquet")
    io.write_table(frames, out / "frames.csv")

    t3 = time.perf_counter()
    figures = []
    if opts.figures:
        figures = _write_figures(res, table, stress, out)
    timings["figures_s"] = time.perf_counter() - t3
    timings["total_s"] = time.perf_counter() - t0

    summary = {
        "name": spec.name,
        "source": spec.source if len(spec.source) > 1 else spec.source[0],
        "input": spec.kind,
        "read": None if info is None else {"kind": info.kind, "reason": info.reason,
                                           "shape": list(info.shape)},
        "stress_file": spec.stress,
        "n_frames": int(len(frames)),
        "n_frames_used": int(frames["used"].sum()),
        "mean_edges_per_frame": float(frames["n_edges"].mean()),
        "length_unit": "pixel" if opts.pixel_size == 1.0 else f"pixel_size={opts.pixel_size}",
        **res.to_dict(include_maps=False),
        "r_sigma_c_star": {k: v.r_sigma_c_star for k, v in res.stress.items()},
        "parameters": {k: v for k, v in asdict(opts).items() if k not in ("extra", "progress")},
        "versions": io.versions(),
        "timings": timings,
        "outputs": ["edges.parquet", "frames.csv", *figures],
    }
    summary["warnings"] = list(res.warnings) + caught_msgs
    io.write_json(summary, out / "summary.json")  # last: marks the movie as finished
    return summary


def _write_figures(res, table, stress, out: Path) -> list[str]:
    import numpy as np

    from .. import plots

    written = []

    def emit(fig, name):
        plots.save(fig, out / name)
        written.append(name)

    emit(plots.r_map(res), "r_map.png")
    sig = None
    label = r"$\sigma$"
    if res.stress:
        name = next(iter(res.stress))
        sig = res.frames.loc[res.frames["used"], name].to_numpy()
        label = name
    emit(plots.c_star(res, stress=sig, stress_label=label), "c_star.png")
    emit(plots.c_of_l(res), "c_of_l.png")
    used = res.used_frames
    if used.size:
        emit(plots.polar(table, int(used[0])), "polar_first.png")
        emit(plots.polar(table, int(used[-1])), "polar_last.png")
    for name, sc in res.stress.items():
        if np.isfinite(sc.r_sigma_c).any():
            emit(plots.stress_correlation(sc), f"r_sigma_{name}.png")
    return written


def _run_one(spec: MovieSpec, opts: Options) -> tuple[MovieSpec, dict | None, str | None]:
    try:
        return spec, process_movie(spec, opts), None
    except Exception as exc:  # one bad movie must not stop the batch
        return spec, None, f"{type(exc).__name__}: {exc}"


# ----------------------------------------------------------------------------- printing


def _fmt(x, spec=".2f"):
    return "—" if x is None else format(x, spec)


def _interval(iv, spec=".2f"):
    if not iv or iv[0] is None:
        return ""
    return f" [{format(iv[0], spec)}, {format(iv[1], spec)}]"


def print_summary(results, failed, skipped, outdir, elapsed, stream=None) -> None:
    """One screen: a line per movie, stress checks, warnings counts, failures."""
    stream = sys.stdout if stream is None else stream
    p = lambda *a: print(*a, file=stream)  # noqa: E731
    p(f"\ntissuestress infer: {len(results)} done, {len(skipped)} skipped (--resume), "
      f"{len(failed)} failed, {elapsed:.1f} s -> {outdir}")
    if results:
        p(f"{'movie':<22} {'frames':>6} {'edges/fr':>8}  {'l*':<18} {'ω* (deg)':<18} "
          f"{'R_max':<18}")
        for s in results:
            p(f"{s['name'][:22]:<22} {s['n_frames_used']:>6} {s['mean_edges_per_frame']:>8.0f}  "
              f"{(_fmt(s['l_star']) + _interval(s['l_star_interval'])):<18} "
              f"{(_fmt(s['omega_star'], '.0f') + _interval(s['omega_star_interval'], '.0f')):<18} "
              f"{(_fmt(s['r_max']) + _interval(s['r_max_interval'])):<18}")
            for name, st in s.get("stress", {}).items():
                p(f"{'':<22}   {name}: R(σ,C*) = {_fmt(st['r_sigma_c_star'])}; stress-based "
                  f"l* = {_fmt(st['l_star'])} (R = {_fmt(st['r_c_max'])}), ω* = "
                  f"{_fmt(st['omega_star'], '.0f')} (R = {_fmt(st['r_f_max'])})")
            if s["warnings"]:
                p(f"{'':<22}   {len(s['warnings'])} warning(s), e.g.: {s['warnings'][0][:90]}")
    singles = [s["name"] for s in results if s["n_frames"] == 1]
    if len(singles) >= 3:
        p(f"note: {len(singles)} movies have a single frame ({', '.join(singles[:4])}…); if "
          "they are the frames of one movie, pass them with --one-movie or put them in a "
          "folder of their own")
    for spec, err in failed:
        p(f"FAILED {spec.name}: {err}")


# ----------------------------------------------------------------------------- entry point


def run(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if not (args.pixel_size > 0):
        raise ValueError(f"--pixel-size must be > 0, got {args.pixel_size}")
    outdir = Path(args.output)
    specs = discover(args.paths, outdir, one_movie=args.one_movie)
    if not specs:
        raise ValueError("no movie found in the given paths")
    opts = Options(pixel_size=args.pixel_size, delta_omega=args.delta_omega, n_boot=args.n_boot,
                   seed=args.seed, min_edges=args.min_edges, refine=not args.no_refine,
                   kind=args.kind, figures=not args.no_figures,
                   progress=not args.quiet and args.jobs == 1)
    skipped = [s for s in specs if args.resume and (Path(s.outdir) / "summary.json").exists()]
    todo = [s for s in specs if s not in skipped]
    t0 = time.perf_counter()
    results, failed = [], []
    if args.jobs == 1 or len(todo) <= 1:
        for s in todo:
            if opts.progress:
                print(f"{s.name}: {s.source[0] if len(s.source) == 1 else s.source[0] + ' …'}",
                      file=sys.stderr)
            _collect(_run_one(s, opts), results, failed)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        workers = min(args.jobs, len(todo), os.cpu_count() or 1)
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(_run_one, s, opts) for s in todo]
            for f in as_completed(futs):
                _collect(f.result(), results, failed)
    order = {s.name: i for i, s in enumerate(specs)}
    results.sort(key=lambda s: order.get(s["name"], 0))
    print_summary(results, failed, skipped, outdir, time.perf_counter() - t0)
    return 1 if failed else 0


def _collect(item, results, failed):
    spec, summary, err = item
    if err is None:
        results.append(summary)
    else:
        failed.append((spec, err))
