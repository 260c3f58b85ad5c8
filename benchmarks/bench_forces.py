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

The speed section (``benchmarks/results/forces_speed.json``, a second table) times
``forces.infer`` per frame against cells, cold and warm-started from a mu 0.044 decades away
(the median frame-to-frame change on WT3), on the rendered tissues above, on the published
VDat sample (``--bfi``) and on the WT3 skeleton movie (the shared real data, every
``--wt3-step``-th frame, when ``TISSUESTRESS_REAL_DATA`` holds it; warm = each frame started
from the previous sampled frame's mu, as a movie runs). For each frame it compares with the
search as it was before the sparse LDL^T / warm-bracket change (``reference_search``: the same
grid, then parabolic refinement to 0.002 decades, warm start +-0.5 decades; on the same
factors, so only the search differs) and with the exact ABIC minimiser (bounded Brent to
1e-9 decades): mu ratios and the Pearson r of the tensions, and the factorisations per frame.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress import sim
from tissuestress.io import bfi
from tissuestress.junctions import graph
from tissuestress.stress import abic, forces


def best_cpu(fn, repeats):
    """Minimum process CPU time over repeats (s) and the last return value."""
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return min(ts), out


def reference_search(post, lo, hi, start=None, step=3.5, xatol=0.002, tol=abic.ABIC_TOL):
    """The ABIC search as it was before this change (abic.search of the previous version):
    warm start from start +- 0.5 decades, else a grid of ``step`` decades and both ends, then
    parabolic refinement of the grid's bracket until a step is below ``xatol``."""
    if start is not None:
        near = np.clip(float(start) + np.array([-0.5, 0.0, 0.5]), lo, hi)
        f = np.array([post.abic(z) for z in near])
        if f[1] < f[0] and f[1] < f[2]:
            z = _reference_refine(post, near, f, xatol)
            if post.abic(lo) - post.abic(z) >= tol:
                return z, ""
    zs = np.arange(math.ceil(lo / step), math.floor(hi / step) + 1) * step
    zs = np.unique(np.r_[lo, hi, zs[(zs > lo + step / 3) & (zs < hi - step / 3)]])
    f = np.array([post.abic(z) for z in zs])
    i = int(np.argmin(f))
    if i == 0:
        return float(lo), "lower"
    if i == zs.size - 1:
        return float(hi), "upper"
    z = _reference_refine(post, zs[i - 1:i + 2], f[i - 1:i + 2], xatol)
    if f[0] - post.abic(z) < tol:
        return float(lo), "lower"
    return z, ""


def _reference_refine(post, z3, f3, xatol, max_iter=20):
    a, b, c = (float(v) for v in z3)
    fa, fb, fc = (float(v) for v in f3)
    for _ in range(max_iter):
        num = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
        den = (b - a) * (fb - fc) - (b - c) * (fb - fa)
        u = b - 0.5 * num / den if den != 0 else math.nan
        margin = 0.1 * (c - a)
        if not (a + margin < u < c - margin):
            u = b + 0.381966 * ((c - b) if c - b > b - a else (a - b))
        if abs(u - b) < xatol:
            break
        fu = post.abic(u)
        if fu < fb:
            if u < b:
                c, fc = b, fb
            else:
                a, fa = b, fb
            b, fb = u, fu
        elif u < b:
            a, fa = u, fu
        else:
            c, fc = u, fu
        if c - a < 2 * xatol:
            break
    return b


def _tensions_at(post, z, edge):
    """Tension part of the estimate at log10 mu = z (the mu -> 0 limit at the lower end)."""
    x = post.limit() if edge == "lower" else post.mode(z)[0]
    return x[:post.K]


def compare(source, fr, start=None):
    """mu and tensions of a result against the reference search and the exact minimiser.

    The reference runs on a Posterior of the same rows (same factors); ``start`` is log10 of
    the warm start given to both."""
    net = source if isinstance(source, forces.Network) else forces.network(source)
    sysm = forces.assemble(net, 0.0)
    post = abic.Posterior(sysm.A, sysm.n_t)
    lo, hi = (math.log10(v) for v in forces.MU_RANGE)
    z_ref, e_ref = reference_search(post, lo, hi, start=start)
    n_ref = len(set(post.cache) | {0.0})  # + the factor at mu = 1 for the condition number
    out = {"mu_ratio_reference": fr.mu / 10.0 ** z_ref, "edge_reference": e_ref,
           "reference_factorisations": n_ref}
    t_new = fr.tension[sysm.t_edges]
    ok = np.isfinite(t_new)
    t_ref = _tensions_at(post, z_ref, e_ref)
    out["r_reference"] = float(np.corrcoef(t_new[ok], t_ref[ok])[0, 1])
    if fr.abic_edge == "" and e_ref == "":
        zt = minimize_scalar(post.abic, bounds=(z_ref - 0.3, z_ref + 0.3), method="bounded",
                             options=dict(xatol=1e-9)).x
        out["mu_ratio_exact"] = fr.mu / 10.0 ** zt
        out["mu_ratio_reference_exact"] = 10.0 ** (z_ref - zt)
        out["r_exact"] = float(np.corrcoef(t_new[ok], _tensions_at(post, zt, "")[ok])[0, 1])
    return out


def speed_row(name, n_cells, source, repeats, start_shift=0.044, start=None):
    """Cold and warm CPU ms of forces.infer on one frame, with the comparisons of
    :func:`compare`; warm from ``start`` (mu) or the cold mu shifted by ``start_shift``
    decades."""
    t_cold, r_cold = best_cpu(lambda: forces.infer(source, warn=False), repeats)
    mu0 = start if start is not None else r_cold.mu * 10.0 ** start_shift
    t_warm, r_warm = best_cpu(lambda: forces.infer(source, warn=False, start_mu=mu0), repeats)
    row = {"name": name, "n_cells": int(n_cells), "cold_ms": 1e3 * t_cold,
           "warm_ms": 1e3 * t_warm, "cold_ms_per_1000_cells": 1e6 * t_cold / n_cells,
           "warm_ms_per_1000_cells": 1e6 * t_warm / n_cells,
           "cold_factorisations": len(r_cold.abic_grid),  # one per mu, mu = 1 included
           "warm_factorisations": len(r_warm.abic_grid), "mu": r_cold.mu,
           "edge": r_cold.abic_edge, "unknowns": int(r_cold.n_tensions + r_cold.n_pressures)}
    row.update({f"cold_{k}": v for k, v in compare(source, r_cold).items()})
    row.update({f"warm_{k}": v for k, v in compare(source, r_warm,
                                                   start=math.log10(mu0)).items()})
    return row


def wt3_rows(path, step, repeats):
    """Speed rows of every ``step``-th frame of the WT3 skeleton movie, warm-started from the
    previous sampled frame's mu (the untracked movie's labels change from frame to frame, so
    no tensions are carried, only mu)."""
    from tissuestress.io import read_frames
    from tissuestress.workflow.options import Options
    movie = read_frames(path)
    kw = Options(forces=True).extract_kwargs()
    rows, prev_mu = [], None
    for t in range(0, movie.shape[0], step):
        g = graph.extract(movie[t], **kw)
        row = speed_row(f"wt3 frame {t}", g.n_cells, g, repeats,
                        start=prev_mu if prev_mu is not None else None)
        if prev_mu is None:  # the first frame has no previous one: warm = cold
            row["warm_ms"], row["warm_ms_per_1000_cells"] = row["cold_ms"], row[
                "cold_ms_per_1000_cells"]
        prev_mu = row["mu"]
        rows.append(row)
        print(f"  {row['name']}: {row['n_cells']} cells, cold {row['cold_ms']:.1f} ms, warm "
              f"{row['warm_ms']:.1f} ms", flush=True)
    return rows


def speed_section(a, sims):
    """The speed table (module docstring) and forces_speed.json."""
    repeats = 2 if a.quick else 3
    rows = [speed_row(f"rendered {n} cells", n, g, repeats) for n, g in sims]
    if a.bfi:
        vd = bfi.read_vdat(a.bfi)
        rows.append(speed_row("published VDat sample", len(vd.cells),
                              forces.network_from_vdat(vd), repeats))
    real = os.environ.get("TISSUESTRESS_REAL_DATA")
    wt3 = Path(real) / "ishihara_wt3" / "skeleton_wt3.tif" if real else None
    if wt3 is not None and wt3.exists():
        rows += wt3_rows(wt3, a.wt3_step, 1)
    out = Path(a.out).with_name("forces_speed.json")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    res = {"rows": rows, "summary": _speed_summary(rows), "load_average_1min": load,
           "machine": platform.platform(), "python": platform.python_version(),
           "date": time.strftime("%Y-%m-%d"),
           "note": "minimum process CPU time over repeats (WT3: one run), one core; the "
                   "machine was shared, so times are upper bounds; factorisations: one per "
                   "mu evaluated, the one at mu = 1 for the condition number included"}
    out.write_text(json.dumps(res, indent=1))
    print("\n| frame | cells | cold ms | warm ms | cold / warm ms per 1,000 cells | "
          "factorisations cold / warm | mu / reference | mu / exact | r vs reference |\n"
          "|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} | {r['n_cells']} | {r['cold_ms']:.1f} | {r['warm_ms']:.1f} | "
              f"{r['cold_ms_per_1000_cells']:.1f} / {r['warm_ms_per_1000_cells']:.1f} | "
              f"{r['cold_factorisations']} / {r['warm_factorisations']} | "
              f"{r['cold_mu_ratio_reference']:.4f} | {r.get('cold_mu_ratio_exact', 1.0):.4f} | "
              f"{r['cold_r_reference']:.7f} |")
    print(json.dumps(res["summary"], indent=1))
    print(f"(written {out})")


def _speed_summary(rows):
    def col(key, which=None):
        v = [r[key] for r in rows if key in r and (which is None or which(r))]
        return v

    wt3 = lambda r: r["name"].startswith("wt3")  # noqa: E731
    out = {}
    for key in ("cold_ms_per_1000_cells", "warm_ms_per_1000_cells", "cold_factorisations",
                "warm_factorisations"):
        for label, which in (("wt3", wt3), ("rendered", lambda r: r["name"].startswith(
                "rendered"))):
            v = col(key, which)
            if v:
                out[f"{label}_{key}_median"] = float(np.median(v))
                out[f"{label}_{key}_max"] = float(np.max(v))
    for key in ("cold_mu_ratio_reference", "warm_mu_ratio_reference", "cold_mu_ratio_exact",
                "warm_mu_ratio_exact", "cold_mu_ratio_reference_exact"):
        v = np.abs(np.log(col(key))) if col(key) else None
        if v is not None:
            out[f"{key}_max_abs_log"] = float(v.max())
            out[f"{key}_max_percent"] = float(100 * (math.exp(v.max()) - 1))
    for key in ("cold_r_reference", "warm_r_reference", "cold_r_exact", "warm_r_exact"):
        if col(key):
            out[f"{key}_min"] = float(np.min(col(key)))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats, no N = 3000")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "forces.json"))
    p.add_argument("--bfi", default=None, help="also time this VDat graph")
    p.add_argument("--wt3-step", type=int, default=5, help="every n-th WT3 frame (speed table)")
    p.add_argument("--speed-only", action="store_true", help="only the speed table")
    a = p.parse_args(argv)
    repeats = 2 if a.quick else 5
    sizes = (100, 300, 1000) if a.quick else (100, 300, 1000, 3000)
    warnings.simplefilter("ignore", forces.ForceWarning)
    rows = []
    # compile / warm up
    forces.infer(graph.extract(sim.render(sim.random_state(50, seed=0), px_per_cell=20)))
    if a.speed_only:
        sims = [(n, graph.extract(sim.render(sim.random_state(n, seed=7, p0=3.75, pre_p0=3.0),
                                             px_per_cell=20))) for n in sizes]
        speed_section(a, sims)
        return
    sims = []
    for n in sizes:
        st = sim.random_state(n, seed=7, p0=3.75, pre_p0=3.0)
        img = sim.render(st, px_per_cell=20)
        t_graph, g = best_cpu(lambda img=img: graph.extract(img), repeats)
        sims.append((n, g))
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
    speed_section(a, sims)


if __name__ == "__main__":
    main()
