"""Speed of force inference (tissuestress.stress.forces.infer), hyper-parameter choice included.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_forces.py           # a minute or two
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_forces.py --quick   # fewer repeats

For N = 100, 300, 1000 and 3000 cells (a minimised random Voronoi tissue, p0 = 3.75) it times,
as the minimum process CPU time over repeats on one core:

* ``graph.extract`` of the 20 px/cell rendered frame (the junction graph, for comparison:
  force inference runs on by default in ``tissuestress infer`` only if it costs less);
* ``forces.infer`` on that graph (assembly, the ABIC search with one sparse LU per
  evaluation, the condition estimate, the stress and its posterior standard deviation);
* ``forces.infer`` on that graph warm-started at its own mu (``start_mu``, as a tracked
  movie's next frame would be: three ABIC evaluations around it and the parabolic refinement
  instead of the whole grid);
* ``forces.infer`` on the exact periodic geometry (``sim.force_network``; every vertex
  balanced, so the ABIC runs to its lower end and the mu -> 0 limit is refined).

With ``--bfi PATH`` (a VDat graph of the published Bayesian force inference, e.g.
``../shared/data/real/ishihara_bfi_sample/VDat_sample.txt``) it also times that graph.

It prints a table and writes ``benchmarks/results/forces.json``. The target is a 1,000-cell
frame in at most 50 ms including the hyper-parameter choice.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress import sim
from tissuestress.io import bfi
from tissuestress.junctions import graph
from tissuestress.stress import forces


def best_cpu(fn, repeats):
    """Minimum process CPU time over repeats (s) and the last return value."""
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return min(ts), out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats, no N = 3000")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "forces.json"))
    p.add_argument("--bfi", default=None, help="also time this VDat graph")
    a = p.parse_args(argv)
    repeats = 2 if a.quick else 5
    sizes = (100, 300, 1000) if a.quick else (100, 300, 1000, 3000)
    warnings.simplefilter("ignore", forces.ForceWarning)
    rows = []
    # compile / warm up
    forces.infer(graph.extract(sim.render(sim.random_state(50, seed=0), px_per_cell=20)))
    for n in sizes:
        st = sim.random_state(n, seed=7, p0=3.75, pre_p0=3.0)
        img = sim.render(st, px_per_cell=20)
        t_graph, g = best_cpu(lambda img=img: graph.extract(img), repeats)
        t_img, r_img = best_cpu(lambda g=g: forces.infer(g), repeats)
        t_warm, _ = best_cpu(lambda g=g, m=r_img.mu: forces.infer(g, start_mu=m), repeats)
        net = sim.force_network(st)
        t_exact, r_ex = best_cpu(lambda net=net: forces.infer(net), repeats)
        row = {"n_cells": n, "image": list(img.shape), "graph_s": t_graph,
               "forces_image_s": t_img, "forces_image_warm_s": t_warm,
               "forces_exact_s": t_exact,
               "image_unknowns": int(r_img.n_tensions + r_img.n_pressures),
               "image_rows": int(r_img.n_rows), "image_abic_evaluations": len(r_img.abic_grid),
               "image_mu": r_img.mu, "exact_unknowns": int(r_ex.n_tensions + r_ex.n_pressures),
               "exact_abic_evaluations": len(r_ex.abic_grid)}
        rows.append(row)
        print(f"N={n:5d}  graph {1e3 * t_graph:7.1f} ms   forces(image) {1e3 * t_img:7.1f} ms "
              f"({row['image_unknowns']} unknowns, {row['image_abic_evaluations']} ABIC evals)"
              f"  warm {1e3 * t_warm:7.1f} ms   forces(exact) {1e3 * t_exact:7.1f} ms",
              flush=True)
    if a.bfi:
        vd = bfi.read_vdat(a.bfi)
        net = forces.network_from_vdat(vd)
        t_bfi, r_bfi = best_cpu(lambda: forces.infer(net), repeats)
        rows.append({"n_cells": len(vd.cells), "bfi_graph": str(a.bfi), "forces_exact_s": t_bfi,
                     "exact_abic_evaluations": len(r_bfi.abic_grid), "mu": r_bfi.mu})
        print(f"published graph {a.bfi}: {len(vd.cells)} cells, forces {1e3 * t_bfi:.1f} ms "
              f"({len(r_bfi.abic_grid)} ABIC evals, mu {r_bfi.mu:.4g})")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    res = {"rows": rows, "repeats": repeats, "load_average_1min": load,
           "machine": platform.platform(), "python": platform.python_version(),
           "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
           "note": "minimum process CPU time over repeats, one core; the machine was shared"}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1))
    print("\n| cells | graph (ms) | forces, image graph (ms) | warm-started (ms) | forces, exact "
          "geometry (ms) | ABIC evaluations |\n|---|---|---|---|---|---|")
    for r in rows:
        if "graph_s" not in r:
            continue
        print(f"| {r['n_cells']} | {1e3 * r['graph_s']:.1f} | {1e3 * r['forces_image_s']:.1f} "
              f"| {1e3 * r['forces_image_warm_s']:.1f} | {1e3 * r['forces_exact_s']:.1f} "
              f"| {r['image_abic_evaluations']} |")
    print(f"(load average {load:.1f}; written {a.out})")


if __name__ == "__main__":
    main()
