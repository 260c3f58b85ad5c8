#!/usr/bin/env python3
"""Force inference on the real movies of ../shared/data/real.

1. ``forsys_in_vivo/exp_1.tif`` against ForSys's 30 inferred stresses (``exp_1.csv``). The CSV
   has no positions: ``scripts/forsys_exp1_positions.py`` (run once with ForSys installed
   elsewhere) wrote the end points of the 30 ForSys edges; here each is matched to the
   tissuestress junction whose two end vertices are nearest (cost: the sum of the two end
   point distances, best orientation; one-to-one by the Hungarian algorithm,
   ``scipy.optimize.linear_sum_assignment``). Pearson and Spearman r with bootstrap
   intervals, median relative difference; for the default (end tangents at curved
   junctions) and for chords only.
2. The wing movies (``ishihara_wt3/skeleton_wt3.tif``, ``epitools_wingdisc`` 8 frames):
   ``pipeline.run(..., Options(forces=True))``: sigma_FI(t) next to C*(t), their correlation
   over frames with interval and permutation p-value, CPU per frame.

Writes ``benchmarks/results/forces_real.json``, ``docs/forces_exp1.png`` and
``docs/forces_wings.png``. About a minute on one core::

    OPENBLAS_NUM_THREADS=1 python scripts/forces_real_report.py
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
REAL = Path(os.environ.get("TISSUESTRESS_REAL_DATA", ROOT.parent / "shared" / "data" / "real"))

from tissuestress import io
from tissuestress.junctions import graph
from tissuestress.stress import forces
from tissuestress.workflow import pipeline


def boot_r(a, b, seed=0, n=2000, rank=False):
    from scipy.stats import rankdata

    a, b = np.asarray(a, float), np.asarray(b, float)
    if rank:
        a, b = rankdata(a), rankdata(b)
    r = float(np.corrcoef(a, b)[0, 1])
    rng = np.random.default_rng(seed)
    rs = []
    for _ in range(n):
        k = rng.integers(0, a.size, a.size)
        x, y = (rankdata(a[k]), rankdata(b[k])) if rank else (a[k], b[k])
        if np.std(x) > 0 and np.std(y) > 0:
            rs.append(np.corrcoef(x, y)[0, 1])
    lo, hi = np.percentile(rs, [2.5, 97.5])
    return [r, float(lo), float(hi)]


def match_forsys(g, pos):
    """Rows of ``pos['edges']`` -> graph edge index, and the matching distance (px)."""
    from scipy.optimize import linear_sum_assignment

    fe = pos["edges"]
    a = np.array([[e["x0"], -e["y0"]] for e in fe])  # ForSys y = row; ours y = -row
    b = np.array([[e["x1"], -e["y1"]] for e in fe])
    v0 = g.vertices[g.edges[:, 0]]
    v1 = g.vertices[g.edges[:, 1]]
    d = lambda p, q: np.hypot(*(p[:, None, :] - q[None, :, :]).transpose(2, 0, 1))  # noqa: E731
    cost = np.minimum(d(a, v0) + d(b, v1), d(a, v1) + d(b, v0))
    rows, cols = linear_sum_assignment(cost)
    return cols[np.argsort(rows)], cost[rows, cols][np.argsort(rows)]


def exp1_report(out):
    pos = json.loads((ROOT / "benchmarks" / "results" / "forsys_exp1_positions.json")
                     .read_text())
    ref = pd.read_csv(REAL / "forsys_in_vivo" / "exp_1.csv")["stress"].to_numpy()
    lab = io.read_frames(REAL / "forsys_in_vivo" / "exp_1.tif")[0]
    g = graph.extract(lab)
    idx, dist = match_forsys(g, pos)
    res = {"n_forsys": int(ref.size), "n_graph_edges": int(g.n_edges),
           "n_curved": int(g.curved.sum()), "match_distance_px": {
               "median": float(np.median(dist)), "max": float(dist.max())},
           "forsys_cpu_s": pos.get("forsys_cpu_s")}
    variants = {"end tangents (default)": g,
                "chords only": replace(g, end_tangents=None, curved=None)}
    fig_data = {}
    for name, gg in variants.items():
        t0 = time.process_time()
        fr = forces.infer(gg, warn=False)
        cpu = time.process_time() - t0
        ours = fr.tension[idx]
        ok = np.isfinite(ours)
        # both are scaled to mean 1 over their own edges: rescale ours to the matched mean
        ours_s = ours / np.nanmean(ours) * ref[ok].mean()
        res[name] = {"inferred_of_30": int(ok.sum()), "cpu_s": cpu, "mu": fr.mu,
                     "pearson": boot_r(ours[ok], ref[ok]),
                     "spearman": boot_r(ours[ok], ref[ok], rank=True),
                     "median_rel_diff": float(np.median(np.abs(ours_s[ok] - ref[ok])
                                                        / ref[ok])),
                     "negative_tensions": int((fr.tension < 0).sum())}
        fig_data[name] = (ours_s, fr)
    out["exp_1"] = res
    _exp1_figure(g, idx, ref, fig_data)
    return res


def _exp1_figure(g, idx, ref, fig_data):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(1, 2, figsize=(10, 5))
    fr = fig_data["end tangents (default)"][1]
    segs = np.stack([g.vertices[g.edges[:, 0]], g.vertices[g.edges[:, 1]]], axis=1)
    ok = np.isfinite(fr.tension)
    lc = LineCollection(segs[ok], cmap="magma", linewidths=3)
    lc.set_array(fr.tension[ok])
    ax[0].add_collection(lc)
    ax[0].add_collection(LineCollection(segs[~ok], colors="0.7", linewidths=1.5))
    ax[0].autoscale()
    ax[0].set_aspect("equal")
    fig.colorbar(lc, ax=ax[0], label="tissuestress tension (mean 1)")
    ax[0].set_title("exp_1: inferred tensions (grey: no balanced end)", fontsize=9)
    for name, (ours_s, _) in fig_data.items():
        ax[1].plot(ref, ours_s, "o", label=name, alpha=0.8)
    lim = [0.3, 2.0]
    ax[1].plot(lim, lim, "k-", lw=0.8)
    ax[1].set_xlabel("ForSys 1.1.6 stress (exp_1.csv)")
    ax[1].set_ylabel("tissuestress tension (same edges, same mean)")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "forces_exp1.png", dpi=100)


def movie_report(name, path, out):
    t0 = time.process_time()
    res = pipeline.run(path, pipeline.Options(forces=True, n_boot=200, figures=False),
                       name=name)
    cpu = time.process_time() - t0
    fr = res.frames
    s = res.summary["forces"]
    rec = {"frames": int(len(fr)), "cells_per_frame": float(fr["n_cells"].mean()),
           "cpu_s_total": cpu, "cpu_ms_per_frame": 1e3 * cpu / len(fr),
           "r_sigma_fi_xy_c_star": s.get("r_sigma_fi_xy_c_star"),
           "median_mu": s["median_mu"], "median_residual": s["median_residual"],
           "l_star": res.inference.l_star, "r_max": res.inference.r_max}
    dev = 0.5 * (fr["sigma_fi_xx"] - fr["sigma_fi_yy"])
    rec["r_sigma_fi_dev_c_star"] = forces.series_correlation(dev, fr["c_star"])
    rec["sigma_fi_xy_mean_over_std"] = float(fr["sigma_fi_xy"].mean()
                                             / fr["sigma_fi_xy"].std())
    rec["sigma_fi_xy_std_median"] = float(fr["sigma_fi_xy_std"].median())
    out[name] = rec
    return rec, fr


def main():
    warnings.simplefilter("ignore")
    out = {}
    print(json.dumps(exp1_report(out), indent=1), flush=True)
    movies = {"ishihara_wt3": REAL / "ishihara_wt3" / "skeleton_wt3.tif",
              "epitools_8frames": REAL / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif"}
    frames = {}
    for name, path in movies.items():
        rec, fr = movie_report(name, path, out)
        frames[name] = fr
        print(name, json.dumps(rec), flush=True)
    (ROOT / "benchmarks" / "results" / "forces_real.json").write_text(json.dumps(out, indent=1))
    _wings_figure(frames)


def _wings_figure(frames):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frames), figsize=(11, 3.8))
    for ax, (name, fr) in zip(np.atleast_1d(axes), frames.items(), strict=True):
        t = fr["frame"]
        xy, sd = fr["sigma_fi_xy"], fr["sigma_fi_xy_std"]
        ax.plot(t, xy, "C0-", label=r"$\sigma_{FI,xy}$")
        ax.fill_between(t, xy - 2 * sd, xy + 2 * sd, color="C0", alpha=0.2, lw=0)
        ax.plot(t, 0.5 * (fr["sigma_fi_xx"] - fr["sigma_fi_yy"]), "C3-",
                label=r"$(\sigma_{FI,xx}-\sigma_{FI,yy})/2$")
        ax.set_xlabel("frame")
        ax.set_ylabel("mean tension / pixel")
        a2 = ax.twinx()
        a2.plot(t, fr["c_star"], "k--", label="C*")
        a2.set_ylabel("C*")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = a2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=7)
        ax.set_title(name, fontsize=9)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "forces_wings.png", dpi=100)


if __name__ == "__main__":
    main()
