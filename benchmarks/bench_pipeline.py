"""The main job's cost per stage against its junction graphs, its peak memory and its cold start.

Run from the repository root::

    python benchmarks/bench_pipeline.py                 # WT3 (shared data) + sample_data cold start
    python benchmarks/bench_pipeline.py --tree OTHER    # the same on another checkout (before/after)
    python benchmarks/bench_pipeline.py --quick         # sample_data only

Every run is a separate ``python -m tissuestress`` process, as a user would start it:

* ``graph`` and ``infer`` (defaults, and ``--forces``) on the real 102-frame WT3 skeleton movie
  (``shared/data/real/ishihara_wt3``, skipped when absent), each after one warm-up run so that
  the numba kernels are loaded from the on-disk cache: wall time, CPU time of the process and
  its children, peak resident memory (``ru_maxrss``), and the pipeline's own stage timings
  (``summary.json`` ``timings``: open, graph, track, infer (significance and bootstraps
  included), map);
* the cold start of the README's first command, ``tissuestress infer sample_data/ -o OUT``,
  from a fresh copy of the package (no ``__pycache__``: Python byte code and numba's cache
  both empty; ``NUMBA_CACHE_DIR`` set to a new folder), then the same command warm.

The machine is shared (2 cores, other jobs): times are upper bounds; the ratios measured in
one run (infer / graph) are what to compare. Writes ``benchmarks/results/pipeline[_TAG].json``.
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


def run_cli(args, tree: Path, env_extra=None, cwd=None, cpu_clock: bool = False) -> dict:
    """Run ``python -m tissuestress ARGS`` with ``tree`` first on the path.

    With ``cpu_clock`` the child's ``time.perf_counter`` is its CPU clock
    (``time.process_time``), so that the stage timings it records are CPU seconds.

    Returns wall seconds, CPU seconds (user + system of the child), peak RSS (MB) of the
    child, and the return code.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree), str(tree / "plugins")])
    env.update(env_extra or {})
    t0 = time.perf_counter()
    # one child per measurement: ru_maxrss of RUSAGE_CHILDREN is the largest child so far,
    # so each measurement runs in its own grandchild through a tiny wrapper
    wrapper = ("import resource, subprocess, sys, json; r = subprocess.run(sys.argv[1:]); "
               "u = resource.getrusage(resource.RUSAGE_CHILDREN); "
               "print(json.dumps({'rc': r.returncode, 'rss': u.ru_maxrss, "
               "'cpu': u.ru_utime + u.ru_stime}), file=sys.stderr)")
    cmd = ["-m", "tissuestress"]
    if cpu_clock:
        cmd = ["-c", "import sys, time; time.perf_counter = time.process_time; "
               "from tissuestress.cli import main; sys.exit(main(sys.argv[1:]))"]
    p = subprocess.run([sys.executable, "-c", wrapper, sys.executable, *cmd,
                        *map(str, args)], env=env, cwd=cwd or tree, capture_output=True,
                       text=True)
    wall = time.perf_counter() - t0
    info = json.loads(p.stderr.strip().splitlines()[-1])
    if info["rc"] != 0:
        raise RuntimeError(f"tissuestress {' '.join(map(str, args))} failed:\n{p.stderr[-2000:]}")
    return {"wall_s": wall, "cpu_s": info["cpu"], "peak_rss_mb": info["rss"] / 1024.0}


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
#: kernel), then each kernel of an ``infer`` run with the signature the run calls it with.
_COMPILE_SCRIPT = """
import json, sys, time
c = time.process_time()
import numpy as np
from numba import njit
from numba.core import sigutils
out = {"import numba": time.process_time() - c}
c = time.process_time()
njit(lambda x: x + 1)(1)
out["numba set-up (first compile)"] = time.process_time() - c
from tissuestress.junctions import graph_kernels as G
from tissuestress.cli import infer
from tissuestress.stress import kernels as S
todo = [(G.find_corners, "(int32[:, ::1],)"),
        (G.trace_paths, "(int32[:, ::1], int64[::1], int64[::1], boolean, int64)")]
todo += list(infer.TRACKING_KERNELS) + [(S.boot_cstar_kernel, S.BOOT_CSTAR_SIGNATURE),
                                        (G.fill_lines, "(int32[:, ::1], int64)")]
for d, sig in todo:
    c = time.process_time()
    d.compile(tuple(sigutils.normalize_signature(sig)[0]))
    out[d.py_func.__module__.split(".")[-1] + "." + d.py_func.__name__] = \
        time.process_time() - c
print(json.dumps(out))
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
    kernel (``fill_lines``, last, is for skeleton and line inputs only; helpers called by a
    kernel are counted in the first kernel that calls them).
    """
    with tempfile.TemporaryDirectory(prefix="ts_kc_") as tmp:
        copy = fresh_copy(tree, Path(tmp) / "tree")
        env = dict(os.environ, PYTHONPATH=str(copy), NUMBA_CACHE_DIR=str(Path(tmp) / "nc"))
        p = subprocess.run([sys.executable, "-c", _COMPILE_SCRIPT], env=env, cwd=copy,
                           capture_output=True, text=True)
    if p.returncode:
        return {"error": p.stderr[-1000:]}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    print("  compile CPU s: " + ", ".join(f"{k} {v:.2f}" for k, v in out.items()), flush=True)
    return out


def movie_runs(tree: Path, movie: Path, repeats: int) -> dict:
    """graph / infer / infer --forces on one movie: warm-up, then the best of ``repeats``."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="ts_bench_") as tmp:
        tmp = Path(tmp)
        cases = {
            "graph": ["graph", movie, "-o", tmp / "g.parquet", "--force", "--quiet"],
            "infer": ["infer", movie, "-o", tmp / "i", "--force", "--quiet"],
            "infer_forces": ["infer", movie, "-o", tmp / "f", "--forces", "--force", "--quiet"],
        }
        for name, args in cases.items():
            run_cli(args, tree)  # warm: numba cache, file cache
            best = None
            for _ in range(repeats):
                r = run_cli(args, tree)
                if name != "graph":
                    r["stages"] = summary_timings(tmp / ("i" if name == "infer" else "f"))
                if best is None or r["wall_s"] < best["wall_s"]:
                    best = r
            out[name] = best
            print(f"  {name:13s} wall {best['wall_s']:6.2f} s  cpu {best['cpu_s']:6.2f} s  "
                  f"peak {best['peak_rss_mb']:5.0f} MB  {best.get('stages', '')}", flush=True)
        for name, flag in (("stages_cpu", []), ("stages_cpu_forces", ["--forces"])):
            run_cli(cases["infer"][:4] + flag + cases["infer"][4:], tree, cpu_clock=True)
            t = summary_timings(tmp / "i")
            out[name] = {k: v for k, v in t.items() if k.endswith("_s")}
            print(f"  {name}: {out[name]}", flush=True)
    g = out["graph"]["cpu_s"]
    out["ratio_infer_graph_cpu"] = out["infer"]["cpu_s"] / g
    out["ratio_forces_graph_cpu"] = out["infer_forces"]["cpu_s"] / g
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
    ap.add_argument("--tag", default="", help="suffix of the result file")
    args = ap.parse_args(argv)
    tree = args.tree.resolve()
    res = {"machine": machine(), "tree": str(tree)}
    print(f"tree {tree}", flush=True)
    res["import"] = import_cost(tree)
    res["cold_start"] = cold_start(tree)
    if (tree / "tissuestress" / "junctions").is_dir():  # the layered package
        res["kernel_compile_cpu_s"] = kernel_compile_costs(tree)
    if not args.quick and WT3.exists():
        print(f"WT3 ({WT3.name})", flush=True)
        res["wt3"] = movie_runs(tree, WT3, args.repeats)
    elif not args.quick:
        print(f"skipped WT3: {WT3} not found", flush=True)
    dest = ROOT / "benchmarks" / "results" / f"pipeline{'_' + args.tag if args.tag else ''}.json"
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(json.dumps(res, indent=1))
    print(f"wrote {dest}")
    return res


if __name__ == "__main__":
    main()
