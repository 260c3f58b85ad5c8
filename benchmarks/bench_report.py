"""Power of the verdicts against the number of frames and the noise, and the false-positive
rate of the pair test, for docs/inference.md ("What a verdict could have detected").

Parts (``--part``):

``power``
    The bundled sample movie (sample_data/: a simulator shear movie, 76 frames, ~330 interior
    edges per frame, its exact stress σ_xy) as windows of T consecutive frames, with
    measurement noise modelled as a different random subset of E edges in every frame (the
    noise of C(l) and F(ω) grows as 1 / sqrt(E)). Per (T, E): the R_max test's detection
    rate (p <= 0.05) and median smallest detectable correlation of first differences at 80 %
    power (``significance.min_detectable_r``), the share of "inconclusive" verdicts, and the
    same for the pair test of R(σ, C*) (``significance.pair_correlation_test``).
``fpr``
    Rate of p < 0.05 of the pair test on independent trending series (a trend of random
    slope, linear or saturating, plus a random walk and white noise; 20-102 frames), 2,000
    pairs per design, with a binomial 95 % interval; and of a permutation test of the levels
    on the same pairs.

Each part prints a table and writes ``benchmarks/results/report_<part>.json``. CPU times are
upper bounds on a shared machine.

Usage::

    python benchmarks/bench_report.py --part power
    python benchmarks/bench_report.py --part fpr --pairs 2000
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from tissuestress import io
from tissuestress.junctions import edges as E
from tissuestress.stress import inference, significance
from tissuestress.workflow import pipeline

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
ALPHA = significance.ALPHA


def _save(name: str, payload: dict) -> Path:
    payload = {**payload, "load_average": list(os.getloadavg()), "cpu_count": os.cpu_count(),
               "argv": sys.argv}
    RESULTS.mkdir(parents=True, exist_ok=True)
    return io.write_json(payload, RESULTS / f"report_{name}.json")


def _rate(k: int, n: int) -> dict:
    ci = binomtest(k, n).proportion_ci(0.95) if n else None
    return {"rate": k / n if n else float("nan"), "k": int(k), "n": int(n),
            "ci95": [ci.low, ci.high] if ci else [None, None]}


def sample_movie():
    """Edge table and exact σ_xy of the sample movie (graphs of its 76 frames)."""
    movie = io.read_frames(ROOT / "sample_data" / "movie.tif")
    table, _ = pipeline.graph_movie(movie, pipeline.Options())
    stress = pd.read_csv(ROOT / "sample_data" / "stress.csv").set_index("frame")["sigma_xy"]
    return table, stress


def noisy_cf(table: pd.DataFrame, n_edges: int | None, rng):
    """C(l, t), F(ω, t) (default grids) from a random n_edges interior edges of every frame."""
    ea = E.edge_arrays(table, warn=False)
    tab = pd.DataFrame({"frame": np.repeat(ea.frames, ea.n_edges), "length": ea.length,
                        "angle": ea.angle, "interior": True})
    if n_edges is not None:
        key = pd.Series(rng.random(len(tab))).groupby(tab["frame"].to_numpy()).rank()
        tab = tab[key.to_numpy() <= n_edges]
    sub = E.edge_arrays(tab, warn=False)
    return (E.cumulative(sub, E.DEFAULT_L_GRID), E.orientation(sub, E.DEFAULT_OMEGA_GRID, 18.0),
            sub.frames)


def _window_tests(C, F, sigma, B: int, seed: int) -> dict:
    """The R_max test and the pair test of R(σ, C*) on one window."""
    R = inference.correlation_map(C, F)
    k = np.unravel_index(np.nanargmax(R), R.shape)
    test = significance.max_correlation_test(C, F, n_surrogates=B, seed=seed)
    mr = significance.min_detectable_r(test)
    verdict = significance.verdict_text(test.p_value, min_r=mr, n_surrogates=B)
    pair = significance.pair_correlation_test(sigma, C[:, k[0]], n_surrogates=B, seed=seed)
    return {"p": test.p_value, "min_r": mr, "inconclusive": verdict.startswith("inconclusive"),
            "pair_p": pair.p_value, "pair_min_r": pair.min_detectable_r, "pair_r": pair.r}


def part_power(args) -> None:
    table, stress = sample_movie()
    rng = np.random.default_rng(0)
    rows = []
    print(f"sample movie windows, {args.n_surrogates} surrogates, {args.windows} windows/cell")
    print(f"{'E':>5} {'T':>4} {'R_max det.':>10} {'min R':>6} {'inconcl.':>8} "
          f"{'R(σ,C*) det.':>12} {'min R':>6} {'cpu s':>6}")
    for n_edges in args.edges:
        for T in args.frames:
            t0 = time.process_time()
            res = []
            for w in range(args.windows):
                C, F, frames = noisy_cf(table, None if n_edges == 0 else n_edges, rng)
                s0 = int(rng.integers(0, C.shape[0] - T + 1))
                sl = slice(s0, s0 + T)
                sig = stress.reindex(frames).to_numpy(float)[sl]
                res.append(_window_tests(C[sl], F[sl], sig, args.n_surrogates, w))
            row = {"edges_per_frame": n_edges or "all", "frames": T, "windows": len(res),
                   "r_max_detection": _rate(sum(r["p"] <= ALPHA for r in res), len(res)),
                   "median_min_detectable_r": float(np.median([r["min_r"] for r in res])),
                   "inconclusive": float(np.mean([r["inconclusive"] for r in res])),
                   "pair_detection": _rate(sum(r["pair_p"] <= ALPHA for r in res), len(res)),
                   "pair_median_min_detectable_r": float(np.median(
                       [r["pair_min_r"] for r in res])),
                   "pair_median_r": float(np.median([r["pair_r"] for r in res])),
                   "cpu_s": time.process_time() - t0}
            rows.append(row)
            print(f"{str(row['edges_per_frame']):>5} {T:>4} "
                  f"{100 * row['r_max_detection']['rate']:>9.0f}% "
                  f"{row['median_min_detectable_r']:>6.2f} {100 * row['inconclusive']:>7.0f}% "
                  f"{100 * row['pair_detection']['rate']:>11.0f}% "
                  f"{row['pair_median_min_detectable_r']:>6.2f} {row['cpu_s']:>6.1f}",
                  flush=True)
    _save("power", {"alpha": ALPHA, "power": significance.POWER,
                    "n_surrogates": args.n_surrogates, "rows": rows,
                    "movie": "sample_data/movie.tif (simulator, 76 frames)"})


def trending_series(T: int, rng, kind: str) -> np.ndarray:
    """As tests/test_significance.py: a trend of random slope + random walk + white noise."""
    t = np.linspace(0.0, 1.0, T)
    shape = {"linear": t, "saturating": 1.0 - np.exp(-3.0 * t)}[kind]
    return rng.normal(0, 3) * shape + np.cumsum(rng.normal(0, 0.1, T)) + rng.normal(0, 0.2, T)


def part_fpr(args) -> None:
    out = {"alpha": ALPHA, "n_surrogates": args.n_surrogates, "rows": []}
    print(f"{'design':<11} {'pair test p<0.05':>18} {'95 % interval':>16} {'permutation':>12}")
    for kind in ("linear", "saturating"):
        rng = np.random.default_rng(args.seed)
        k = kp = 0
        for i in range(args.pairs):
            T = int(rng.integers(20, 103))
            a, b = trending_series(T, rng, kind), trending_series(T, rng, kind)
            k += significance.pair_correlation_test(a, b, n_surrogates=args.n_surrogates,
                                                    seed=i).p_value < ALPHA
            r = abs(np.corrcoef(a, b)[0, 1])
            perm = [abs(np.corrcoef(a, rng.permutation(b))[0, 1]) for _ in range(99)]
            kp += (1 + sum(v >= r for v in perm)) / 100 < ALPHA
        row = {"design": kind, "pair_test": _rate(k, args.pairs),
               "permutation_of_levels": _rate(kp, args.pairs)}
        out["rows"].append(row)
        ci = row["pair_test"]["ci95"]
        print(f"{kind:<11} {100 * k / args.pairs:>17.1f}% [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"
              f" {100 * kp / args.pairs:>11.1f}%", flush=True)
    _save("fpr", out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", required=True, choices=("power", "fpr"))
    ap.add_argument("--frames", type=int, nargs="+", default=[10, 20, 30, 50, 76])
    ap.add_argument("--edges", type=int, nargs="+", default=[0, 100, 30],
                    help="edges kept per frame (0: all)")
    ap.add_argument("--windows", type=int, default=24)
    ap.add_argument("--n-surrogates", type=int, default=199)
    ap.add_argument("--pairs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        {"power": part_power, "fpr": part_fpr}[args.part](args)
    print(json.dumps({"written": str(RESULTS / f"report_{args.part}.json")}))


if __name__ == "__main__":
    main()
