#!/usr/bin/env python3
"""Force inference against the simulator's ground truth, beside C*.

For fresh seeds (not used elsewhere in the project) a minimised random Voronoi tissue is
sheared quasi-statically (``sim.shear``); every ``--every``-th step is a frame. Per frame:

* **exact geometry**: ``forces.infer(sim.force_network(state))`` (periodic, every vertex
  balanced);
* **image**: ``sim.render(state, px_per_cell)`` -> ``graph.extract`` -> ``forces.infer``;
* the truth: ``sim.edge_tensions`` (T_ij = 2[(p_i - p0) + (p_j - p0)], normalised to mean 1 over
  the same junctions), the tension stress ``sigma_xy`` and the energy stress ``sigma_e_xy``.

Reported per movie: Pearson r and median relative error of the inferred tensions against the
truth (pooled over frames; image junctions matched to the truth by their cell pair), Pearson
R over frames of sigma_FI,xy(t) with sigma_xy(t) and sigma_e_xy(t), the same for C*(t)
(``inference.infer`` on the image edge table), and CPU time per frame. Writes
``benchmarks/results/forces_sim.json`` and ``docs/forces_sim.png``.

Usage::

    OPENBLAS_NUM_THREADS=1 python scripts/forces_sim_report.py            # 3 seeds, ~10 min
    OPENBLAS_NUM_THREADS=1 python scripts/forces_sim_report.py --quick    # 1 small movie
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress import sim
from tissuestress.junctions import graph
from tissuestress.stress import forces, inference


def pearson(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return float("nan")
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def pearson_ci(a, b, seed=0, n_boot=500):
    """Pearson r with a percentile bootstrap 95 % interval over frames."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    rng = np.random.default_rng(seed)
    rs = []
    for _ in range(n_boot):
        k = rng.integers(0, a.size, a.size)
        if np.std(a[k]) > 0 and np.std(b[k]) > 0:
            rs.append(np.corrcoef(a[k], b[k])[0, 1])
    lo, hi = np.percentile(rs, [2.5, 97.5]) if rs else (np.nan, np.nan)
    return pearson(a, b), float(lo), float(hi)


def true_tension_map(state, p0):
    tess = sim.tessellate(state)
    t = sim.edge_tensions(tess, p0)
    return {(int(i), int(j)): float(v) for (i, j), v in zip(tess.edge_cells, t, strict=True)}


def run_movie(n, p0, seed, gamma_max, dgamma, every, px):
    st = sim.random_state(n, seed=seed, p0=p0, pre_p0=3.0)
    t0 = time.process_time()
    res = sim.shear(st, sim.ShearConfig(p0=p0, gamma_max=gamma_max, dgamma=dgamma,
                                      record_positions=True))
    t_sim = time.process_time() - t0
    steps = res.steps
    box = (res.final.box.lx, res.final.box.ly)
    idx = np.arange(0, len(steps), every)
    rows, tens = [], {"exact": ([], []), "image": ([], [])}
    frames, cpu = [], {"render": 0.0, "graph": 0.0, "forces_image": 0.0, "forces_exact": 0.0}
    for f, s in enumerate(idx):
        state = sim.State(res.positions[s], box, float(steps["gamma"].iloc[s]))
        truth = true_tension_map(state, p0)
        c0 = time.process_time()
        net = sim.force_network(state)
        fe = forces.infer(net, warn=False)
        c1 = time.process_time()
        img = sim.render(state, px_per_cell=px)
        c2 = time.process_time()
        g = graph.extract(img)
        c3 = time.process_time()
        fi = forces.infer(g, warn=False)
        c4 = time.process_time()
        cpu["forces_exact"] += c1 - c0
        cpu["render"] += c2 - c1
        cpu["graph"] += c3 - c2
        cpu["forces_image"] += c4 - c3
        # tensions against the truth
        pairs = np.sort(np.column_stack([net.left, net.right]), axis=1)
        tt = np.array([truth.get((int(a), int(b)), np.nan) for a, b in pairs])
        ok = np.isfinite(fe.tension) & np.isfinite(tt)
        tens["exact"][0].append(fe.tension[ok])
        tens["exact"][1].append(tt[ok] / tt[ok].mean())
        cells = g.edge_cells - 1
        ti = np.array([truth.get((int(a), int(b)), np.nan) for a, b in cells])
        ok = np.isfinite(fi.tension) & np.isfinite(ti)
        if ok.sum() > 2:
            tens["image"][0].append(fi.tension[ok])
            tens["image"][1].append(ti[ok] / ti[ok].mean())
        t_all = np.array(list(truth.values()))
        rows.append({"frame": f, "step": int(s), "gamma": float(steps["gamma"].iloc[s]),
                     "sigma_xy": float(steps["sigma_xy"].iloc[s]),
                     "sigma_e_xy": float(steps["sigma_e_xy"].iloc[s]),
                     "mean_true_tension": float(t_all.mean()),
                     "sigma_fi_exact_xy": fe.sigma_xy, "sigma_fi_image_xy": fi.sigma_xy,
                     "sigma_fi_image_xy_std": float(fi.stress_std[0, 1]),
                     "mu_image": fi.mu, "residual_image": fi.residual,
                     "residual_exact": fe.residual})
        frames.append(g.table(frame=f))
    df = pd.DataFrame(rows)
    table = pd.concat(frames, ignore_index=True)
    c5 = time.process_time()
    inf = inference.infer(table, stress=df[["frame", "sigma_xy", "sigma_e_xy"]], n_boot=0)
    t_inf = time.process_time() - c5
    df["c_star"] = inf.frames.set_index("frame").reindex(df["frame"])["c_star"].to_numpy()
    out = {"n_cells": n, "p0": p0, "seed": seed, "gamma_max": gamma_max, "dgamma": dgamma,
           "every": every, "px_per_cell": px, "n_frames": len(df), "sim_cpu_s": t_sim,
           "l_star": inf.l_star}
    for k, (a, b) in tens.items():
        a, b = np.concatenate(a), np.concatenate(b)
        out[f"tension_{k}_pearson"] = pearson(a, b)
        out[f"tension_{k}_median_rel_err"] = float(np.median(np.abs(a - b) / np.abs(b)))
        out[f"tension_{k}_n"] = int(a.size)
    for est in ("sigma_fi_exact_xy", "sigma_fi_image_xy", "c_star"):
        for truth in ("sigma_xy", "sigma_e_xy"):
            r, lo, hi = pearson_ci(df[est], df[truth], seed=seed)
            out[f"R_{est}_{truth}"] = [r, lo, hi]
    # sigma_FI is in units of the mean tension: in model units it is sigma_FI * mean T
    df["sigma_fi_exact_xy_model"] = df["sigma_fi_exact_xy"] * df["mean_true_tension"]
    out["R_sigma_fi_exact_model_sigma_xy"] = pearson(df["sigma_fi_exact_xy_model"],
                                                     df["sigma_xy"])
    nf = len(df)
    out["cpu_per_frame_ms"] = {k: 1e3 * v / nf for k, v in cpu.items()}
    out["cpu_per_frame_ms"]["c_star_inference"] = 1e3 * t_inf / nf
    return out, df


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--seeds", type=int, nargs="*", default=[101, 102, 103])
    p.add_argument("--n-cells", type=int, default=400)
    p.add_argument("--p0", type=float, default=3.75)
    p.add_argument("--gamma-max", type=float, default=1.5)
    p.add_argument("--dgamma", type=float, default=2e-3)
    p.add_argument("--every", type=int, default=10)
    p.add_argument("--px", type=float, default=20)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "forces_sim.json"))
    p.add_argument("--figure", default=str(ROOT / "docs" / "forces_sim.png"))
    a = p.parse_args(argv)
    if a.quick:
        a.seeds, a.n_cells, a.gamma_max = a.seeds[:1], 100, 0.5
    warnings.simplefilter("ignore")
    movies, dfs = [], []
    for s in a.seeds:
        t0 = time.perf_counter()
        out, df = run_movie(a.n_cells, a.p0, s, a.gamma_max, a.dgamma, a.every, a.px)
        out["wall_s"] = time.perf_counter() - t0
        movies.append(out)
        dfs.append(df.assign(seed=s))
        print(json.dumps(out), flush=True)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"movies": movies, "argv": sys.argv[1:]}, indent=1))
    pd.concat(dfs).to_csv(Path(a.out).with_suffix(".csv"), index=False)
    _figure(dfs[0], movies[0], a.figure)
    print(f"written {a.out}, {a.figure}")


def _figure(df, m, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    z = lambda s: (s - s.mean()) / s.std()  # noqa: E731
    g = df["gamma"]
    ax[0].plot(g, z(df["sigma_xy"]), "k-", lw=2, label=r"true $\sigma_{xy}$ (tension)")
    ax[0].plot(g, z(df["sigma_e_xy"]), "0.6", lw=2, label=r"true $\sigma^E_{xy}$ (energy)")
    ax[0].plot(g, z(df["sigma_fi_exact_xy"]), "C0-", label=r"$\sigma_{FI,xy}$ exact geometry")
    ax[0].plot(g, z(df["sigma_fi_image_xy"]), "C1-", label=r"$\sigma_{FI,xy}$ 20 px/cell image")
    ax[0].plot(g, z(df["c_star"]), "C2--", label=r"$C^*$ (image)")
    ax[0].set_xlabel(r"shear strain $\gamma$")
    ax[0].set_ylabel("z-score over the movie")
    ax[0].legend(fontsize=7)
    ax[0].set_title(f"N = {m['n_cells']}, p0 = {m['p0']}, seed {m['seed']}", fontsize=9)
    ax[1].plot(df["sigma_xy"], df["sigma_fi_image_xy"], "C1.", label="image")
    ax[1].plot(df["sigma_xy"], df["sigma_fi_exact_xy"], "C0.", label="exact")
    ax[1].set_xlabel(r"true $\sigma_{xy}$ (model units)")
    ax[1].set_ylabel(r"$\sigma_{FI,xy}$ (mean tension / length)")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
