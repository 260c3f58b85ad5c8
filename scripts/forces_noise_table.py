#!/usr/bin/env python3
"""Force inference where it should work: exactly force-balanced networks, with vertex noise.

Periodic networks (16 and 36 cells, jittered hexagonal start) are relaxed as a vertex model with
fixed random line tensions (T ~ U(0.7, 1.3) for 16 cells, U(0.8, 1.2) for 36) and area
elasticity (the helper of
``tests/_force_networks.py``), so every vertex is balanced with known T and P. The network is
scaled to ``--px`` pixels per cell diameter and every vertex is displaced by Gaussian noise of
standard deviation ``s`` pixels (a segmentation error); ``forces.infer`` then gets the noisy
geometry. Reported: Pearson r and median relative error of the tensions, Pearson r of the
pressures, and the error of sigma_xy relative to the largest deviatoric stress component,
over the seeds (of 16) whose relaxation converged to round-off (mean [min, max]).

    OPENBLAS_NUM_THREADS=1 python scripts/forces_noise_table.py     # ~3 min

Writes ``benchmarks/results/forces_noise.json``.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _force_networks import balanced_periodic  # noqa: E402

from tissuestress.stress import forces

#: network size (cells per side of the periodic hexagonal start) -> relaxation parameters
SIZES = {4: dict(t_spread=0.3, a_spread=0.3, jitter=0.3),
         6: dict(t_spread=0.2, a_spread=0.2, jitter=0.2)}


def main(px=20.0, noises=(0.0, 0.1, 0.25, 0.5, 1.0), seeds=range(16)):
    warnings.simplefilter("ignore")
    result = {}
    for n, kw in SIZES.items():
        print(f"\n{n * n} cells per network")
        result[f"{n * n}_cells"] = {"relaxation": kw, "table": table(n, kw, px, noises, seeds)}
    path = ROOT / "benchmarks" / "results" / "forces_noise.json"
    path.write_text(json.dumps({"px_per_cell": px, **result}, indent=1))
    print(f"written {path}")


def table(n, kw, px, noises, seeds):
    rows = {s: [] for s in noises}
    for seed in seeds:
        topo, r, T, P, res = balanced_periodic(n, seed, **kw)
        if res > 1e-9:
            continue
        scale = px  # cell diameter sqrt(A0) = 1 -> px pixels
        truth = forces.batchelor_stress(topo.network(r), T / T.mean(),
                                        (P - P.mean()) / T.mean())[1]
        rng = np.random.default_rng(seed)
        for s in noises:
            rr = r + rng.standard_normal(r.shape) * s / scale
            fr = forces.infer(topo.network(rr), merge_length=0, warn=False)
            tn = T / T.mean()
            rows[s].append({
                "seed": seed, "tension_r": float(np.corrcoef(fr.tension, tn)[0, 1]),
                "tension_med_rel_err": float(np.median(np.abs(fr.tension - tn) / tn)),
                "pressure_r": float(np.corrcoef(fr.pressure, P)[0, 1]),
                "sigma_xy_rel_err": float(abs(fr.sigma_xy - truth[0, 1])
                                          / np.abs(truth - np.trace(truth) / 2 * np.eye(2))
                                          .max()),
                "mu": fr.mu})
    out = {}
    print("| vertex noise (px, 20 px/cell) | tension r | tension median rel. error | "
          "pressure r | sigma_xy error / deviatoric scale | n |\n|---|---|---|---|---|---|")
    for s in noises:
        v = rows[s]
        agg = {k: [float(np.mean([x[k] for x in v])), float(np.min([x[k] for x in v])),
                   float(np.max([x[k] for x in v]))]
               for k in ("tension_r", "tension_med_rel_err", "pressure_r", "sigma_xy_rel_err")}
        out[str(s)] = {"n": len(v), **agg, "rows": v}
        cells = [f"{agg[k][0]:.3g} [{agg[k][1]:.3g}, {agg[k][2]:.3g}]" for k in
                 ("tension_r", "tension_med_rel_err", "pressure_r", "sigma_xy_rel_err")]
        print(f"| {s} | " + " | ".join(cells) + f" | {len(v)} |")
    return out


if __name__ == "__main__":
    main()
