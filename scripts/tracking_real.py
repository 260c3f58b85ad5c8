#!/usr/bin/env python3
"""T1 transitions, divisions and bursts on the real movies, and whether C* predicts T1s.

For each movie (``../shared/data/real``: the 102-frame ``ishihara_wt3`` skeleton movie and the
8-frame ``epitools_wingdisc`` label movie) the pipeline is run with tracking
(``pipeline.run``), then:

* T1s and divisions per frame (mean, sd, per 1,000 cells), reversals (a T1 whose exact reverse
  follows within 10 frames: the flicker rule's limit);
* orientation of the new junctions of T1s, of the lost ones, and of division axes: axial mean
  direction and the Rayleigh test on doubled angles;
* bursts (``tracking.bursts``, radius 1 and 2 median cell diameters, window 0 and 1 frame), their
  sizes against a null of the same sites with shuffled frames, and ``powerlaw.fit`` of the sizes;
* prediction: Spearman correlation between C*(t) and the number of T1s per cell completed in
  frames t+1 .. t+w (w = 1, 3, 5), raw and with a linear trend removed from both series, with
  a two-sided circular-shift permutation test (every shift of the T1 series by at least 2 w
  frames; the shift keeps each series' autocorrelation, so slow drifts do not make it
  significant by themselves).

Usage::

    python scripts/tracking_real.py            # ~1-2 CPU minutes; writes
                                               # benchmarks/results/tracking_real.json
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

REPO = Path(__file__).resolve().parents[1]
REAL = REPO.parent / "shared" / "data" / "real"


def axial_stats(angles_deg):
    """Axial mean direction (deg, [0, 180)), mean resultant length of doubled angles, and the
    Rayleigh p-value (Zar's approximation) for n axial angles."""
    a = np.radians(2.0 * np.asarray(angles_deg, float))
    n = a.size
    if n < 2:
        return {"n": int(n)}
    c, s = np.cos(a).mean(), np.sin(a).mean()
    r = float(np.hypot(c, s))
    z = n * r * r
    p = float(np.exp(np.sqrt(1 + 4 * n + 4 * (n * n - n * n * r * r)) - (1 + 2 * n)))
    return {"n": int(n), "mean_deg": float(np.degrees(np.arctan2(s, c)) / 2 % 180),
            "R": r, "rayleigh_z": float(z), "p": min(max(p, 0.0), 1.0)}


def circular_shift_test(x, y, min_shift, rng=None):
    """Spearman rho of (x, y) and its two-sided p over all circular shifts of y by
    min_shift .. n - min_shift."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = x.size
    rho = float(stats.spearmanr(x, y).statistic)
    shifts = range(min_shift, n - min_shift + 1)
    null = np.array([stats.spearmanr(x, np.roll(y, s)).statistic for s in shifts])
    p = float((np.sum(np.abs(null) >= abs(rho)) + 1) / (null.size + 1))
    return {"rho": rho, "p": p, "n": int(n), "n_shifts": int(null.size)}


def detrend(v):
    t = np.arange(v.size, dtype=float)
    ok = np.isfinite(v)
    k = np.polyfit(t[ok], v[ok], 1)
    return v - np.polyval(k, t)


def reversals(t1, window=10):
    """Fraction of T1s whose exact reverse (lost = its gained pair, gained = its lost pair)
    is completed within ``window`` frames after it."""
    key = {}
    for r in t1.itertuples():
        key.setdefault(((r.lost_i, r.lost_j), (r.gained_i, r.gained_j)), []).append(r.frame)
    n = 0
    for r in t1.itertuples():
        back = key.get(((r.gained_i, r.gained_j), (r.lost_i, r.lost_j)), [])
        if any(0 < f - r.frame <= window for f in back):
            n += 1
    return n / len(t1) if len(t1) else float("nan")


def analyse(path, name):
    from tissuestress.junctions import tracking
    from tissuestress.theory import powerlaw
    from tissuestress.workflow import pipeline

    c0 = time.process_time()
    res = pipeline.run(path, pipeline.Options(n_boot=0, figures=False))
    cpu = time.process_time() - c0
    fr, t1, div = res.frames, res.t1, res.divisions
    cells = fr["n_cells"].to_numpy(float)
    n_t1 = fr["n_t1"].to_numpy(float)
    n_div = fr["n_divisions"].to_numpy(float)
    per_k = 1000 * n_t1[1:] / cells[1:]
    out = {
        "movie": name, "frames": int(len(fr)), "cells_first": int(cells[0]),
        "cells_last": int(cells[-1]), "pipeline_cpu_s": cpu,
        "t1_total": int(len(t1)), "t1_interior": int(t1["interior"].sum()),
        "t1_per_frame_mean": float(n_t1[1:].mean()), "t1_per_frame_sd": float(n_t1[1:].std()),
        "t1_per_1000_cells_per_frame": float(per_k.mean()),
        "divisions_total": int(len(div)), "divisions_per_frame_mean": float(n_div[1:].mean()),
        "divisions_per_frame_sd": float(n_div[1:].std()),
        "divisions_interior": int((~div["border"]).sum()) if len(div) else 0,
        "t1_reversed_within_10_frames": reversals(t1),
        "tracking": res.summary["tracking"],
        "l_star": res.inference.l_star, "omega_star": res.inference.omega_star,
        "r_max": res.inference.r_max,
    }
    inner = t1[t1["interior"]]
    out["orientation_new_junction"] = axial_stats(inner["angle_gained"])
    out["orientation_lost_junction"] = axial_stats(inner["angle_lost"])
    if len(div):
        out["orientation_division_axis"] = axial_stats(div.loc[~div["border"], "angle"])
    hist, edges = np.histogram(inner["angle_gained"], bins=12, range=(0, 180))
    out["new_junction_histogram_15deg"] = hist.tolist()
    # bursts
    diam = 2 * np.sqrt(np.median(_cell_areas(path)) / np.pi)  # median cell diameter, px
    out["bursts"] = {}
    rng = np.random.default_rng(0)
    for k_diam, window in ((1, 0), (1, 1), (2, 1)):
        b = tracking.bursts(inner, radius=k_diam * diam, window=window)
        sizes = b["size"].to_numpy(int)
        rec = {"radius_px": float(k_diam * diam), "radius_diameters": k_diam, "window": window,
               "n": int(len(b)), "size_mean": float(sizes.mean()) if sizes.size else None,
               "size_max": int(sizes.max()) if sizes.size else None,
               "frac_t1_in_size_ge5": float(sizes[sizes >= 5].sum() / max(sizes.sum(), 1))}
        # null: the same sites with their frames shuffled among the T1s (no space-time
        # clustering beyond the density), 20 draws
        null_mean, null_frac, null_max = [], [], []
        for _ in range(20):
            sh = inner.assign(frame=rng.permutation(inner["frame"].to_numpy()))
            sh = sh.assign(frame_before=sh["frame"] - 1)
            ns = tracking.bursts(sh, radius=k_diam * diam, window=window)["size"].to_numpy(int)
            null_mean.append(ns.mean())
            null_max.append(ns.max())
            null_frac.append(ns[ns >= 5].sum() / max(ns.sum(), 1))
        rec["null_size_mean"] = [float(np.mean(null_mean)), float(np.std(null_mean))]
        rec["null_size_max"] = [float(np.mean(null_max)), float(np.std(null_max))]
        rec["null_frac_t1_in_size_ge5"] = [float(np.mean(null_frac)), float(np.std(null_frac))]
        if (sizes >= 2).sum() >= 30:  # power law with exponential cutoff (powerlaw.fit)
            fit = powerlaw.fit(sizes, x_min=1)
            rec["power_law_tau"] = fit.tau
            rec["power_law_interval"] = list(fit.tau_interval)
            rec["power_law_s_c"] = fit.s_c
            rec["power_law_ks"] = fit.ks
        out["bursts"][f"r{k_diam}_w{window}"] = rec
    # prediction
    if len(fr) > 20:
        c = fr["c_star"].to_numpy(float)
        rate = n_t1 / cells
        pred = {}
        for wdw in (1, 3, 5):
            fut = np.array([rate[t + 1 : t + 1 + wdw].sum() if t + wdw < len(rate) else np.nan
                            for t in range(len(rate))])
            ok = np.isfinite(fut) & np.isfinite(c)
            pred[f"w{wdw}"] = {
                "raw": circular_shift_test(c[ok], fut[ok], 2 * wdw),
                "detrended": circular_shift_test(detrend(c[ok]), detrend(fut[ok]), 2 * wdw),
            }
        # and the other way round: T1s before a frame vs C* at it (a consequence, not a cause)
        past = np.array([rate[max(0, t - 2) : t + 1].sum() for t in range(len(rate))])
        pred["past_w3"] = {"detrended": circular_shift_test(detrend(c), detrend(past), 6)}
        out["c_star_predicts_t1"] = pred
    return out


def _cell_areas(path):
    from tissuestress import io

    m = io.read_frames(path)
    f = m[0]
    a = np.bincount(f.ravel())[1:]
    return a[a > 0]


def main():
    movies = [(REAL / "ishihara_wt3" / "skeleton_wt3.tif", "ishihara_wt3"),
              (REAL / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif", "epitools_wingdisc")]
    results = []
    for path, name in movies:
        if not path.exists():
            print(f"{path}: absent, skipped")
            continue
        r = analyse(path, name)
        results.append(r)
        print(json.dumps(r, indent=1, default=float))
    out = REPO / "benchmarks" / "results" / "tracking_real.json"
    out.write_text(json.dumps(results, indent=1, default=float) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
