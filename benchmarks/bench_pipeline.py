"""The main job's cost per stage against its junction graphs, its peak memory and its cold start.

Run from the repository root::

    python benchmarks/bench_pipeline.py                 # WT3, simulated movie, cold start: a table
    python benchmarks/bench_pipeline.py --tree OTHER    # the same on another checkout (before/after)
    python benchmarks/bench_pipeline.py --quick         # sample_data only
    python benchmarks/bench_pipeline.py --compile-costs # each kernel's compile CPU, into the file

    python benchmarks/bench_pipeline.py --movies wt3 && \\
        python benchmarks/bench_pipeline.py --movies sim1024 --merge   # the same in two parts

Every run is a separate ``python -m tissuestress`` process, as a user would start it:

* ``graph`` and ``infer`` (defaults, and ``--forces``) on the real 102-frame WT3 skeleton movie
  (``shared/data/real/ishihara_wt3``, skipped when absent), each after one warm-up run so that
  the numba kernels are loaded from the on-disk cache: wall time, CPU time of the process and
  its worker processes, peak resident memory (``ru_maxrss``), and the pipeline's own stage timings
  (``summary.json`` ``timings``: open, graph, track, infer (significance and bootstraps
  included), map);
* the same on a simulated 100-frame 1024² label movie (``bench_io.py generate``, ~2,000
  cells), and ``infer`` with its worker processes off (``TISSUESTRESS_FORK=0``: the serial
  path, at the same load); every run records the 1-minute load average before it;
* where the memory goes: the resident size each library adds when imported, and the
  package's data stage by stage (``tracemalloc``) in one serial ``infer`` of WT3;
* the cold start of the README's first command, ``tissuestress infer sample_data/ -o OUT``,
  from a fresh copy of the package (no ``__pycache__``: Python byte code and numba's cache
  both empty; ``NUMBA_CACHE_DIR`` set to a new folder), then the same command warm.

The machine is shared (2 cores, other jobs): times are upper bounds; the ratios measured in
one run (infer / graph) are what to compare. Writes ``benchmarks/results/pipeline[_TAG].json``
and prints one table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _real_data() -> Path:
    """``$TISSUESTRESS_REAL_DATA``, else the first ``shared/data/real`` beside a parent."""
    if "TISSUESTRESS_REAL_DATA" in os.environ:
        return Path(os.environ["TISSUESTRESS_REAL_DATA"])
    for up in ROOT.parents:
        if (up / "shared" / "data" / "real").is_dir():
            return up / "shared" / "data" / "real"
    return ROOT.parent / "shared" / "data" / "real"


WT3 = _real_data() / "ishihara_wt3" / "skeleton_wt3.tif"


#: What each measured process runs: the command, then at exit its own rusage and its
#: children's (the forked workers it waited for) into ``$TS_BENCH_RUSAGE``.
_ENTRY = """
import atexit, json, os, resource, sys, time
def _report():
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(os.environ["TS_BENCH_RUSAGE"], "w") as fh:
        json.dump({"cpu_main": s.ru_utime + s.ru_stime, "cpu_children": c.ru_utime + c.ru_stime,
                   "rss_main": s.ru_maxrss, "rss_children": c.ru_maxrss}, fh)
atexit.register(_report)
if os.environ.get("TS_BENCH_CPU_CLOCK"):
    time.perf_counter = time.process_time
from tissuestress.cli import main
sys.exit(main(sys.argv[1:]))
"""


def run_cli(args, tree: Path, env_extra=None, cwd=None, cpu_clock: bool = False) -> dict:
    """Run ``python -m tissuestress ARGS`` with ``tree`` first on the path.

    With ``cpu_clock`` the child's ``time.perf_counter`` is its CPU clock
    (``time.process_time``), so that the stage timings it records are CPU seconds (a
    forked worker's are its own CPU seconds).

    Returns wall seconds, CPU seconds of the command (``cpu_s``: the process and every
    worker process it waited for, user + system), of the process alone (``cpu_main_s``) and
    of its workers (``cpu_children_s``), peak RSS (MB) of the process (``peak_rss_mb``) and of
    its largest worker (``peak_rss_children_mb``; a forked worker shares its parent's pages
    until it writes them, so the two do not add up), and the 1-minute load average before
    the run (``load_1min``).
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree), str(tree / "plugins")])
    env.update(env_extra or {})
    if cpu_clock:
        env["TS_BENCH_CPU_CLOCK"] = "1"
    with tempfile.TemporaryDirectory(prefix="ts_ru_") as tmp:
        env["TS_BENCH_RUSAGE"] = str(Path(tmp) / "rusage.json")
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", _ENTRY, *map(str, args)], env=env,
                           cwd=cwd or tree, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"tissuestress {' '.join(map(str, args))} failed:\n"
                               f"{p.stderr[-2000:]}")
        info = json.loads(Path(env["TS_BENCH_RUSAGE"]).read_text())
    return {"wall_s": wall, "cpu_s": info["cpu_main"] + info["cpu_children"],
            "cpu_main_s": info["cpu_main"], "cpu_children_s": info["cpu_children"],
            "peak_rss_mb": info["rss_main"] / 1024.0,
            "peak_rss_children_mb": info["rss_children"] / 1024.0, "load_1min": load}


def summary_timings(outdir: Path) -> dict:
    """The ``timings`` of the one result folder under ``outdir``."""
    (s,) = list(Path(outdir).glob("*/summary.json"))
    return json.loads(s.read_text())["timings"]


def fresh_copy(tree: Path, dest: Path) -> Path:
    """A copy of the package, its sample data and pyproject, without any ``__pycache__``."""
    ign = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    shutil.copytree(tree / "tissuestress", dest / "tissuestress", ignore=ign)
    shutil.copytree(tree / "sample_data", dest / "sample_data")
    if (tree / "plugins").is_dir():
        shutil.copytree(tree / "plugins", dest / "plugins", ignore=ign)
    return dest


#: What the child of :func:`kernel_compile_costs` runs: numba's one-time set-up (a trivial
#: kernel), then each kernel of an ``infer`` run with the signature the run calls it with,
#: in the order a first run compiles them; a listener on numba's compile events splits each
#: kernel's CPU time into its own code and what it compiles for its calls (the package's
#: helper functions, numba's implementations of numpy functions and builtins).
_COMPILE_SCRIPT = """
import json, sys, time
c = time.process_time()
import numpy as np
from numba import njit
from numba.core import event, sigutils
out = {"import numba": time.process_time() - c}
c = time.process_time()
njit(lambda x: x + 1)(1)
out["numba set-up (first compile)"] = time.process_time() - c
parts = {}
class Split(event.Listener):
    stack = []
    def on_start(self, e):
        self.stack.append([time.process_time(), 0.0])
    def on_end(self, e):
        t0, inner = self.stack.pop()
        dt = time.process_time() - t0
        if self.stack:
            self.stack[-1][1] += dt
            if len(self.stack) == 1:
                mod = e.data["dispatcher"].py_func.__module__
                key = "helpers" if mod.startswith("tissuestress") else "numba overloads"
                top[key] = top.get(key, 0.0) + dt
event.register("numba:compile", Split())
from tissuestress.junctions import graph_kernels as G, tracking_kernels as T
from tissuestress.cli import infer
from tissuestress.stress import kernels as S
from tissuestress.workflow import stages
E = "Array(int64, 1, 'C', readonly=True)"
event_kernels = getattr(T, "EVENT_KERNELS", (
    (T.ids_of_labels, f"({E}, {E}, {E}, {E}, {E}, int64)"),
    (T.key_then_longest, "(int64[::1], int64[::1], int64[::1], float64[::1])")))
todo = [(G.find_corners, "(int32[:, ::1],)"),
        (G.trace_paths, "(int32[:, ::1], int64[::1], int64[::1], boolean, int64)")]
todo += list(infer.TRACKING_KERNELS) + [(S.boot_cstar_kernel, S.BOOT_CSTAR_SIGNATURE)]
todo += list(getattr(stages, "T1_KERNELS", ())) + [(G.fill_lines, "(int32[:, ::1], int64)")]
large = [(d, sig) for d, sig in [*getattr(T, "LARGE_FRAME_KERNELS", ()), *event_kernels]
         if all(d is not e for e, _ in todo)]
todo += large
for d, sig in todo:
    name = d.py_func.__module__.split(".")[-1] + "." + d.py_func.__name__
    top = parts[name] = {}
    c = time.process_time()
    d.compile(tuple(sigutils.normalize_signature(sig)[0]))
    out[name] = time.process_time() - c
    top["own code"] = out[name] - sum(top.values())
names = [d.py_func.__module__.split(".")[-1] + "." + d.py_func.__name__ for d, _ in large]
print(json.dumps({"total": out, "parts": parts, "large": names}))
"""


def import_cost(tree: Path) -> dict:
    """CPU seconds and resident memory (MB) of ``import tissuestress.cli`` in a new process:
    the floor under every command's time and peak memory."""
    code = ("import time, resource, json; c = time.process_time(); import tissuestress.cli; "
            "print(json.dumps({'cpu_s': time.process_time() - c, 'rss_mb': "
            "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), str(tree / "plugins")]))
    best = None
    for _ in range(3):
        p = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree, capture_output=True,
                           text=True, check=True)
        r = json.loads(p.stdout.strip().splitlines()[-1])
        best = r if best is None or r["cpu_s"] < best["cpu_s"] else best
    print(f"  import tissuestress.cli: {best['cpu_s']:.2f} CPU s, {best['rss_mb']:.0f} MB",
          flush=True)
    return best


def kernel_compile_costs(tree: Path) -> dict:
    """CPU seconds to compile each numba kernel of an ``infer`` run, from an empty cache.

    In order, in one fresh process: importing numba, numba's one-time set-up, then every
    kernel (helpers called by a kernel, and numba's implementations of the numpy functions it
    calls, are counted in the first kernel that calls them; ``fill_lines`` runs on skeleton
    and line inputs only; the last ones, ``knn_grid`` and ``median_at``, on frames of more
    than ``tracking.KERNEL_MIN_CELLS`` cells only, ``ids_of_labels`` and ``key_then_longest``
    on movies of more than ``tracking.KERNEL_MIN_ROWS`` junctions only).

    Returns
    -------
    (costs, large, parts) : dict, dict, dict
        ``{step: CPU s}`` up to ``fill_lines``; the same for the last ones; per kernel, its
        time split into ``own code``, ``helpers`` (the package's) and ``numba overloads``.
    """
    with tempfile.TemporaryDirectory(prefix="ts_kc_") as tmp:
        copy = fresh_copy(tree, Path(tmp) / "tree")
        env = dict(os.environ, PYTHONPATH=str(copy), NUMBA_CACHE_DIR=str(Path(tmp) / "nc"))
        p = subprocess.run([sys.executable, "-c", _COMPILE_SCRIPT], env=env, cwd=copy,
                           capture_output=True, text=True)
    if p.returncode:
        return {"error": p.stderr[-1000:]}, {}, {}
    res = json.loads(p.stdout.strip().splitlines()[-1])
    out = res["total"]
    large = {k: out.pop(k) for k in res["large"]}
    print("  compile CPU s: " + ", ".join(f"{k} {v:.2f}" for k, v in out.items()), flush=True)
    print("  large movies only: " + ", ".join(f"{k} {v:.2f}" for k, v in large.items()))
    sample = sum(v for k, v in list(out.items())[2:] if k != "graph_kernels.fill_lines")
    print(f"  compile CPU s of a sample_data run's kernels: {sample:.2f}", flush=True)
    return out, large, res["parts"]


def compile_entries(tree: Path) -> dict:
    """The result file's entries of :func:`kernel_compile_costs`."""
    costs, large, parts = kernel_compile_costs(tree)
    return {"kernel_compile_cpu_s": costs, "kernel_compile_large_movies_cpu_s": large,
            "kernel_compile_parts_cpu_s": parts}


def movie_runs(tree: Path, movie: Path, repeats: int, forces: bool = True) -> dict:
    """graph / infer / infer --forces on one movie: warm-up, then the best of ``repeats``
    (least wall time); ``infer_serial`` is ``infer`` with its second process off
    (``TISSUESTRESS_FORK=0``): the serial path at the same load."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="ts_bench_") as tmp:
        tmp = Path(tmp)
        cases = {
            "graph": (["graph", movie, "-o", tmp / "g.parquet", "--force", "--quiet"], {}),
            "infer": (["infer", movie, "-o", tmp / "i", "--force", "--quiet"], {}),
            "infer_serial": (["infer", movie, "-o", tmp / "s", "--force", "--quiet"],
                             {"TISSUESTRESS_FORK": "0"}),
        }
        if forces:
            cases["infer_forces"] = (["infer", movie, "-o", tmp / "f", "--forces", "--force",
                                      "--quiet"], {})
        for name, (args, env) in cases.items():
            run_cli(args, tree, env)  # warm: numba cache, file cache
            best = None
            for _ in range(repeats):
                r = run_cli(args, tree, env)
                if name != "graph":
                    r["stages"] = summary_timings(args[3])
                if best is None or r["wall_s"] < best["wall_s"]:
                    best = r
            out[name] = best
            print(f"  {name:13s} wall {best['wall_s']:6.2f} s  cpu {best['cpu_s']:6.2f} s "
                  f"(main {best['cpu_main_s']:.2f})  peak {best['peak_rss_mb']:5.0f} MB "
                  f"(worker {best['peak_rss_children_mb']:.0f})  load "
                  f"{best['load_1min']:.1f}", flush=True)
        for name, flag in (("stages_cpu", []), ("stages_cpu_forces", ["--forces"])):
            if flag and not forces:
                continue
            args = cases["infer"][0]
            run_cli(args[:4] + flag + args[4:], tree, cpu_clock=True)
            t = summary_timings(tmp / "i")
            out[name] = {k: v for k, v in t.items() if k.endswith("_s")}
            print(f"  {name}: " + ", ".join(f"{k} {v:.2f}" for k, v in out[name].items()),
                  flush=True)
    g = out["graph"]
    for key in ("infer", "infer_serial", "infer_forces"):
        if key in out:
            tag = key.replace("infer_", "")
            out[f"ratio_{tag}_graph_cpu"] = out[key]["cpu_s"] / g["cpu_s"]
            out[f"ratio_{tag}_graph_wall"] = out[key]["wall_s"] / g["wall_s"]
    return out


#: The simulated movie: 100 frames of 1024 x 1024 px, about 2,000 cells (6,000 edges) per
#: frame, sheared 5 % (``benchmarks/bench_io.py generate``), kept between runs.
SIM_MOVIE = Path(tempfile.gettempdir()) / "ts_bench" / "pipeline_sim_100x1024.ome.tif"


def sim_movie(path: Path = SIM_MOVIE) -> Path:
    """The simulated 100-frame 1024² label movie (made once by ``bench_io.py generate``)."""
    if not path.exists():
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_io.py"), "generate",
                        "--out", str(path), "--frames", "100", "--size", "1024", "--cells",
                        "2000"], check=True)
    return path


#: What the child of :func:`memory_profile` runs: the imports, then ``pipeline.run`` (serial)
#: with each stage wrapped to record the traced Python/numpy memory it holds and its peak
#: (``tracemalloc``), the resident size, and the largest allocation sites it leaves held.
_MEMORY_SCRIPT = """
import json, os, resource, sys, tempfile, tracemalloc
def rss_now():
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
def peak():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
base = {"rss_mb": rss_now()}
import numpy, scipy, pandas, pyarrow, numba, cv2, matplotlib, skimage, tifffile  # noqa
base["third_party_rss_mb"] = rss_now()
import tissuestress.cli
from tissuestress.workflow import pipeline, stages, result
out = {"python_rss_mb": base["rss_mb"], "third_party_rss_mb": base["third_party_rss_mb"],
       "imports_rss_mb": rss_now(), "stages": []}
tracemalloc.start(8)
def mark(name, held_top=False):
    cur, pk = tracemalloc.get_traced_memory()
    row = {"stage": name, "traced_mb": cur / 1e6, "traced_peak_mb": pk / 1e6,
           "rss_mb": rss_now(), "peak_rss_mb": peak()}
    if held_top:
        snap = tracemalloc.take_snapshot().filter_traces(
            [tracemalloc.Filter(False, tracemalloc.__file__)])
        row["held"] = [{"where": str(st.traceback[0]), "mb": st.size / 1e6}
                       for st in snap.statistics("lineno")[:8]]
    out["stages"].append(row)
    tracemalloc.reset_peak()
def wrap(mod, name, label):
    f = getattr(mod, name)
    def g(*a, **k):
        mark(label, held_top=True)
        return f(*a, **k)
    setattr(mod, name, g)
# each mark ends the stage before it: taken when the next stage is called
wrap(stages, "start_tracking", "graph stage (edge table built)")
wrap(stages, "infer_edges", "tracking (cells, T1s, divisions)")
wrap(pipeline, "bundle", "inference + stress map")
res = pipeline.run(sys.argv[1], pipeline.Options())
mark("bundle (frames table, summary)", held_top=True)
with tempfile.TemporaryDirectory() as d:
    res.save(d)
mark("save (tables + figures)")
out["peak_rss_mb"] = peak()
print(json.dumps(out))
"""


def memory_profile(tree: Path, movie: Path) -> dict:
    """Where the memory of an ``infer`` run goes, stage by stage, in one process (the serial
    path, ``TISSUESTRESS_FORK=0``): the resident size of Python, of the third-party
    libraries and of the package's imports, then per stage the memory the package's own
    data holds (``tracemalloc``: numpy arrays and Python objects), its peak, the resident
    size and the allocation sites holding the most."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), str(tree / "plugins")]),
               TISSUESTRESS_FORK="0")
    p = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, str(movie)], env=env, cwd=tree,
                       capture_output=True, text=True)
    if p.returncode:
        return {"error": p.stderr[-1500:]}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    print(f"  memory: python {out['python_rss_mb']:.0f} MB, + libraries "
          f"{out['third_party_rss_mb']:.0f} MB, + package {out['imports_rss_mb']:.0f} MB; "
          f"peak {out['peak_rss_mb']:.0f} MB", flush=True)
    for r in out["stages"]:
        print(f"    {r['stage']:38s} held {r['traced_mb']:6.1f} MB  peak {r['traced_peak_mb']:6.1f}"
              f" MB  rss {r['rss_mb']:5.0f} MB", flush=True)
    return out


def cold_start(tree: Path) -> dict:
    """README's first command from a fresh copy: cold (empty caches), then warm."""
    with tempfile.TemporaryDirectory(prefix="ts_cold_") as tmp:
        tmp = Path(tmp)
        copy = fresh_copy(tree, tmp / "tree")
        env = {"NUMBA_CACHE_DIR": str(tmp / "numba_cache")}
        args = ["infer", "sample_data/", "-o", tmp / "report", "--force", "--quiet"]
        cold = run_cli(args, copy, env)
        warm = run_cli(args, copy, env)
    print(f"  cold start    wall {cold['wall_s']:6.2f} s  cpu {cold['cpu_s']:6.2f} s; warm "
          f"{warm['wall_s']:.2f} s", flush=True)
    return {"cold": cold, "warm": warm}


#: The libraries an ``infer`` run imports, in the order they are charged (a library's own
#: dependencies not yet loaded count in it: numba brings llvmlite, pandas brings dateutil).
LIBRARIES = ("numpy", "scipy.sparse", "scipy.ndimage", "scipy.optimize", "scipy.stats",
             "pandas", "pyarrow.parquet", "numba", "cv2", "skimage.segmentation", "tifffile",
             "matplotlib.figure", "matplotlib.backends.backend_agg", "tqdm", "tissuestress.cli")

_LIBRARY_SCRIPT = """
import importlib, json, os, sys, time
def rss():
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
out = {"python": {"rss_mb": rss(), "cpu_s": time.process_time()}}
for name in sys.argv[1:]:
    r, c = rss(), time.process_time()
    importlib.import_module(name)
    out[name] = {"rss_mb": rss() - r, "cpu_s": time.process_time() - c}
print(json.dumps(out))
"""


def library_costs(tree: Path) -> dict:
    """Resident MB and CPU seconds each library adds when imported in a new process, in the
    order of :data:`LIBRARIES` (``tissuestress.cli`` last: the package's own share)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), str(tree / "plugins")]))
    p = subprocess.run([sys.executable, "-c", _LIBRARY_SCRIPT, *LIBRARIES], env=env, cwd=tree,
                       capture_output=True, text=True)
    if p.returncode:
        return {"error": p.stderr[-1000:]}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    print("  import MB: " + ", ".join(f"{k} {v['rss_mb']:.0f}" for k, v in out.items()),
          flush=True)
    return out


def _row(name, r, graph=None):
    ratio = "" if graph is None else (f"{r['wall_s'] / graph['wall_s']:5.2f} "
                                      f"{r['cpu_s'] / graph['cpu_s']:5.2f}")
    return (f"{name:22s} {r['wall_s']:7.2f} {r['cpu_s']:7.2f} {r['cpu_main_s']:7.2f} "
            f"{r['cpu_children_s']:7.2f} {r['peak_rss_mb']:6.0f} {r['peak_rss_children_mb']:6.0f}"
            f" {r['load_1min']:5.1f}  {ratio}")


def print_table(res: dict) -> None:
    """The whole-movie runs and the cold start as one table (wall and CPU seconds)."""
    print("\n" + f"{'run':22s} {'wall s':>7s} {'CPU s':>7s} {'main':>7s} {'workers':>7s} "
          f"{'RSS MB':>6s} {'worker':>6s} {'load':>5s}  {'/ graph (wall CPU)'}")
    for key, label in (("wt3", "WT3"), ("sim1024", "sim 100x1024²")):
        m = res.get(key)
        if not m:
            continue
        for case in ("graph", "infer", "infer_serial", "infer_forces"):
            if case in m:
                print(_row(f"{label} {case}", m[case], None if case == "graph" else m["graph"]))
    c = res.get("cold_start")
    if c:
        print(_row("cold start sample_data", c["cold"]))
        print(_row("warm sample_data", c["warm"]))


def machine() -> dict:
    """Where and when: CPU, cores, load, Python and package versions, UTC date."""
    info = {"date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", type=Path, default=ROOT, help="checkout to measure")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="the cold start only")
    ap.add_argument("--movies", nargs="*", default=["wt3", "sim1024"],
                    choices=["wt3", "sim1024"], help="whole movies to run (default both)")
    ap.add_argument("--no-forces", action="store_true", help="skip infer --forces")
    ap.add_argument("--tag", default="", help="suffix of the result file")
    ap.add_argument("--compile-costs", action="store_true", help="only the kernels' compile "
                    "costs (kernel_compile_cpu_s), written into the result file beside its "
                    "other entries")
    ap.add_argument("--merge", action="store_true", help="keep the movies of the result file "
                    "that this run does not measure (e.g. WT3 and the simulated movie run "
                    "as two commands)")
    args = ap.parse_args(argv)
    tree = args.tree.resolve()
    dest = ROOT / "benchmarks" / "results" / f"pipeline{'_' + args.tag if args.tag else ''}.json"
    if args.compile_costs:
        res = json.loads(dest.read_text()) if dest.exists() else {}
        res.update(compile_entries(tree))
        res["kernel_compile_machine"] = {**machine(), "tree": str(tree)}
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(json.dumps(res, indent=1))
        print(f"wrote {dest}")
        return res
    res = {"machine": machine(), "tree": str(tree)}
    print(f"tree {tree}", flush=True)
    res["import"] = import_cost(tree)
    res["import_libraries"] = library_costs(tree)
    res["cold_start"] = cold_start(tree)
    if (tree / "tissuestress" / "junctions").is_dir():  # the layered package
        res.update(compile_entries(tree))
    movies = [] if args.quick else args.movies
    if "wt3" in movies and WT3.exists():
        print(f"WT3 ({WT3.name})", flush=True)
        res["wt3"] = movie_runs(tree, WT3, args.repeats, forces=not args.no_forces)
        res["memory_wt3"] = memory_profile(tree, WT3)
    elif "wt3" in movies:
        print(f"skipped WT3: {WT3} not found", flush=True)
    if "sim1024" in movies:
        sim = sim_movie()
        print(f"simulated movie ({sim.name})", flush=True)
        res["sim1024"] = movie_runs(tree, sim, args.repeats, forces=not args.no_forces)
    res["machine"]["load_avg_1min_end"] = os.getloadavg()[0]
    dest.parent.mkdir(parents=True, exist_ok=True)
    if args.merge and dest.exists():
        old = json.loads(dest.read_text())
        res = {**{k: v for k, v in old.items() if k in ("wt3", "memory_wt3", "sim1024")},
               **res}
    dest.write_text(json.dumps(res, indent=1))
    print_table(res)
    print(f"wrote {dest}")
    return res


if __name__ == "__main__":
    main()
