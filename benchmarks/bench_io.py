"""Big movies: peak memory and time per frame of the streaming reader, and frame parallelism.

Run from the repository root::

    # 1. the synthetic movie, once (about 0.4 GB on disk, ~6 min on 2 busy cores)
    python benchmarks/bench_io.py generate --out /tmp/ts_bench/movie.ome.tif
    # 2. the measurements (each in a fresh process, so that peak RSS is its own)
    python benchmarks/bench_io.py run --movie /tmp/ts_bench/movie.ome.tif
    # 3. delete the movie afterwards
    rm -r /tmp/ts_bench

``run`` prints a table and writes ``benchmarks/results/io.json``.

The movie: a Voronoi tessellation of a jittered triangular lattice (``--cells`` cells in the
``--size`` x ``--size`` window, labels touching, uint16 ids), moved from frame to frame by a
slow simple shear (up to 5 % over the movie) plus a smooth travelling sinusoidal jitter of
1.5 px, remapped with nearest-neighbour interpolation (``cv2.remap``), written as one OME-TIFF
series of zlib-compressed 512 x 512 tiles with PhysicalSizeX = 0.5 µm and TimeIncrement =
60 s (so the units path is exercised too).

Modes (``run`` runs each in a subprocess and reads its peak RSS, ``ru_maxrss``):

* ``stream-read``: iterate :func:`tissuestress.io.open_movie` (decode, validate, int32);
* ``stream-graph``: the same, plus :func:`tissuestress.junctions.graph.extract` and the frame's edge
  rows (``graph.to_table``), written to a Parquet file one frame at a time (memory flat);
* ``pipeline``: :func:`tissuestress.workflow.pipeline.run` on the streamed movie (default options
  ``--options '{"n_boot": 0, "figures": false, "min_edges": 10}'``, JSON, any
  :class:`~tissuestress.workflow.pipeline.Options` field): frames streamed; the edge table is kept in
  memory up to ``max_table_mb`` (default 512 MB), beyond that appended to a Parquet file and
  read back in chunks (``--save DIR``: the file goes in DIR and the bundle is saved into
  ``DIR/result``, timed);
* ``in-memory`` (small movies only): :func:`tissuestress.io.read_frames` then
  ``graph.edge_table``: the old way, the whole movie as int32 in memory;
* ``threads N`` / ``processes N``: ``stream-graph`` over the first ``--parallel-frames``
  frames with N threads in one process (numba kernels release the GIL) or N processes
  each reading its own chunk of frames (the Movie is pickled, the worker reopens the file);
  the speed-up is against the same frames with 1 thread.

Times are wall-clock (the machine is shared: 2 cores, other jobs running; the load average is
recorded) and CPU time of the process (``time.process_time``, all threads).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results" / "io.json"


# ----------------------------------------------------------------------------- the movie


def base_tessellation(size: int, n_cells: int, margin: int, seed: int) -> np.ndarray:
    """Voronoi labels (uint16, ids 1..) of a jittered triangular lattice on a padded square."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    side = size + 2 * margin
    a = np.sqrt(2.0 * size * size / n_cells / np.sqrt(3.0))  # lattice spacing
    pts = []
    for i, y in enumerate(np.arange(0.0, side, a * np.sqrt(3.0) / 2.0)):
        xs = np.arange((i % 2) * a / 2.0, side, a)
        pts.append(np.column_stack([np.full(xs.size, y), xs]))
    pts = np.concatenate(pts)
    pts += rng.normal(0.0, 0.25 * a, pts.shape)
    if len(pts) >= 65535:
        raise ValueError("too many cells for uint16 labels")
    tree = cKDTree(pts)
    out = np.empty((side, side), np.uint16)
    cols = np.arange(side, dtype=np.float32)
    for r0 in range(0, side, 256):  # in bands: bounded memory
        rows = np.arange(r0, min(r0 + 256, side), dtype=np.float32)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        _, idx = tree.query(np.column_stack([rr.ravel(), cc.ravel()]))
        out[r0:r0 + len(rows)] = (idx + 1).reshape(rr.shape)
    return out


def frame_at(base: np.ndarray, t: int, n_frames: int, size: int, margin: int) -> np.ndarray:
    """Frame t: the base tessellation sheared (up to 5 %) and jittered (1.5 px), nearest."""
    import cv2

    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    gamma = 0.05 * t / max(n_frames - 1, 1)
    phase = 2.0 * np.pi * t / 50.0
    mx = xx + margin + gamma * (yy - size / 2) + 1.5 * np.sin(2 * np.pi * yy / 700 + phase)
    my = yy + margin + 1.5 * np.sin(2 * np.pi * xx / 900 - phase)
    return cv2.remap(base, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_NEAREST)


def generate(args) -> None:
    import tifffile

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    margin = 64
    t0 = time.perf_counter()
    base = base_tessellation(args.size, args.cells, margin, args.seed)
    tile = 512

    def tiles():
        for t in range(args.frames):
            f = frame_at(base, t, args.frames, args.size, margin)
            for r in range(0, args.size, tile):
                for c in range(0, args.size, tile):
                    yield f[r:r + tile, c:c + tile]
            if t % 100 == 0:
                print(f"frame {t}/{args.frames}  {time.perf_counter() - t0:.0f} s", flush=True)

    tmp = out.with_name(out.name + ".part")
    tifffile.imwrite(
        tmp, tiles(), shape=(args.frames, args.size, args.size), dtype=np.uint16,
        tile=(tile, tile), compression="zlib", compressionargs={"level": 6}, ome=True,
        metadata={"axes": "TYX", "PhysicalSizeX": 0.5, "PhysicalSizeY": 0.5,
                  "TimeIncrement": 60.0, "TimeIncrementUnit": "s"})
    os.replace(tmp, out)
    print(f"wrote {out}: {args.frames} frames of {args.size}^2, "
          f"{out.stat().st_size / 1e6:.0f} MB, {time.perf_counter() - t0:.0f} s")


# ----------------------------------------------------------------------------- one mode


def _frame_rows(movie, i):
    from tissuestress.junctions import graph

    t = int(movie.frame_numbers[i])
    g = graph.extract(movie[i])
    return graph.to_table(g, frame=t, pixel_size=movie.pixel_size)


def _chunk_worker(chunk):
    """Process a chunk of frames (a pickled Movie) in a worker process; returns edge count."""
    n = 0
    for i in range(len(chunk)):
        n += len(_frame_rows(chunk, i))
    return n


DEFAULT_PIPELINE_OPTIONS = {"n_boot": 0, "figures": False, "min_edges": 10}


def measure(mode: str, path: str, n_frames: int | None, jobs: int,
            pipeline_options: dict | None = None, save: str | None = None) -> dict:
    """Run one mode in this process and return its numbers (peak RSS added by the caller)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from tissuestress import io
    from tissuestress.junctions import graph

    movie = io.open_movie(path)
    if n_frames:
        movie = movie[:n_frames]
    # compile the kernels outside the timing
    graph.extract(movie[0])
    t0, c0 = time.perf_counter(), time.process_time()
    rss_trace = []
    n_edges = 0
    if mode == "stream-read":
        for i, _frame in enumerate(movie):  # read, validated, int32; nothing else
            if i % max(len(movie) // 10, 1) == 0:
                rss_trace.append((i, _rss_now_mb()))
    elif mode == "stream-graph":
        out = Path(path).with_suffix(".edges.parquet")
        writer = None
        for i in range(len(movie)):
            tab = _frame_rows(movie, i)
            n_edges += len(tab)
            table = pa.Table.from_pandas(tab, preserve_index=False)
            if writer is None:
                writer = pq.ParquetWriter(out, table.schema)
            writer.write_table(table)
            if i % max(len(movie) // 10, 1) == 0:
                rss_trace.append((i, _rss_now_mb()))
        writer.close()
        out.unlink()
    elif mode == "pipeline":
        from tissuestress.workflow import pipeline

        step = max(len(movie) // 10, 1)

        def sample(fr):
            if fr.frame % step == 0:
                rss_trace.append((fr.frame, _rss_now_mb()))

        popts = {**DEFAULT_PIPELINE_OPTIONS, **(pipeline_options or {})}
        res = pipeline.run(movie, pipeline.Options(**popts), on_frame=sample,
                           spill_dir=save)
        rss_trace.append(("after inference", _rss_now_mb()))
        n_edges = res.n_edge_rows
        extra = {"pipeline_options": popts, "edge_table": res.summary.get("edge_table"),
                 "timings_s": res.summary.get("timings"), "warnings": res.warnings,
                 "l_star": res.inference.l_star, "r_max": res.inference.r_max,
                 "p_value": res.inference.p_value}
        if save:
            ts = time.perf_counter()
            res.save(Path(save) / "result")
            extra["save_s"] = time.perf_counter() - ts
            rss_trace.append(("after save", _rss_now_mb()))
    elif mode == "in-memory":
        arr = io.read_frames(path)
        table = graph.edge_table(arr[: len(movie)])
        n_edges = len(table)
    elif mode == "threads":
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(jobs) as ex:
            n_edges = sum(len(t) for t in ex.map(lambda i: _frame_rows(movie, i),
                                                 range(len(movie))))
    elif mode == "processes":
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        bounds = np.linspace(0, len(movie), jobs + 1).round().astype(int)
        chunks = [movie[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as ex:
            n_edges = sum(ex.map(_chunk_worker, chunks))
    else:
        raise ValueError(f"unknown mode {mode!r}")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if mode != "pipeline":
        extra = {}
    if mode == "processes":  # the workers' CPU time, not this process's
        ch = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = ch.ru_utime + ch.ru_stime
    return {"mode": mode, "jobs": jobs, "frames": len(movie), "shape": list(movie.shape[1:]),
            "wall_s": wall, "cpu_s": cpu, "ms_per_frame": 1e3 * wall / len(movie),
            "cpu_ms_per_frame": 1e3 * cpu / len(movie), "edges": n_edges,
            "edges_per_frame": n_edges / len(movie), "rss_trace_mb": rss_trace,
            "pixel_size_um": movie.info.pixel_size, "frame_interval_s": movie.info.frame_interval,
            "format": movie.info.format, **extra}


def _rss_now_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def one(args) -> None:
    res = measure(args.mode, args.movie, args.frames, args.jobs,
                  json.loads(args.options) if args.options else None, args.save)
    # ru_maxrss (kB) of this process and of its finished children (worker processes)
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    res["peak_rss_children_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e3
    print("RESULT " + json.dumps(res))


def _run_sub(mode, movie, frames, jobs=1, options=None, save=None) -> dict:
    cmd = [sys.executable, __file__, "one", mode, "--movie", str(movie), "--jobs", str(jobs)]
    if options:
        cmd += ["--options", options]
    if save:
        cmd += ["--save", save]
    if frames:
        cmd += ["--frames", str(frames)]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode:
        raise RuntimeError(f"{mode} failed:\n{p.stderr[-3000:]}")
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


def run(args) -> None:
    rows = []
    load0 = os.getloadavg()[0]
    movie = Path(args.movie)
    def show(r):
        print(f"{r['mode']:<13} jobs={r['jobs']} frames={r['frames']:>5} "
              f"peak RSS {r['peak_rss_mb']:7.0f} MB  {r['ms_per_frame']:7.1f} ms/frame "
              f"(CPU {r['cpu_ms_per_frame']:6.1f}, CPU/wall {r['cpu_s'] / r['wall_s']:.2f})  "
              f"edges/frame {r['edges_per_frame']:7.0f}"
              + (f"  speed-up {r['speedup']:.2f}x" if "speedup" in r else ""), flush=True)

    for mode in args.modes:
        if mode in ("threads", "processes"):
            base = next((r for r in rows if r["mode"] == "threads" and r["jobs"] == 1), None)
            if base is None:
                base = _run_sub("threads", movie, args.parallel_frames, 1)
                rows.append(base)
                show(base)
            for j in args.jobs_list:
                r = _run_sub(mode, movie, args.parallel_frames, j)
                r["speedup"] = base["wall_s"] / r["wall_s"]
                rows.append(r)
                show(r)
        else:
            rows.append(_run_sub(mode, movie, args.frames if mode != "in-memory"
                                 else args.in_memory_frames, options=args.options,
                                 save=args.save))
            show(rows[-1])
    load1 = os.getloadavg()[0]
    from tissuestress import io

    dest = RESULTS.with_name(args.json) if args.json else RESULTS
    out = {"movie": str(movie), "movie_mb": movie.stat().st_size / 1e6,
           "load_average_start_end": [load0, load1], "cpus": os.cpu_count(), "rows": rows}
    io.write_json(out, dest)  # atomic: a killed run leaves the old results
    print(f"load average {load0:.1f} -> {load1:.1f}; wrote {dest}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate")
    g.add_argument("--out", required=True)
    g.add_argument("--frames", type=int, default=1000)
    g.add_argument("--size", type=int, default=2048)
    g.add_argument("--cells", type=int, default=8000)
    g.add_argument("--seed", type=int, default=0)
    r = sub.add_parser("run")
    r.add_argument("--movie", required=True)
    r.add_argument("--frames", type=int, default=None, help="only the first N frames")
    r.add_argument("--modes", nargs="+", default=["stream-read", "stream-graph", "threads"])
    r.add_argument("--jobs-list", type=int, nargs="+", default=[2])
    r.add_argument("--parallel-frames", type=int, default=100)
    r.add_argument("--in-memory-frames", type=int, default=None)
    r.add_argument("--json", default=None, help="results file name in benchmarks/results/ "
                   "(default io.json)")
    o = sub.add_parser("one")
    o.add_argument("mode")
    o.add_argument("--movie", required=True)
    o.add_argument("--frames", type=int, default=None)
    o.add_argument("--jobs", type=int, default=1)
    for q in (r, o):
        q.add_argument("--options", default=None, help="pipeline mode: Options as JSON, "
                       f"over {json.dumps(DEFAULT_PIPELINE_OPTIONS)}")
        q.add_argument("--save", default=None, help="pipeline mode: spill the edge table in "
                       "this folder and save the result bundle into DIR/result (timed)")
    args = ap.parse_args(argv)
    {"generate": generate, "run": run, "one": one}[args.cmd](args)


if __name__ == "__main__":
    main()
