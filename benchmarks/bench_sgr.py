"""Speed of the SGR flow curves and of the propagation field.

Rows:

* ``flow_curve``: standard SGR sigma(gamma_dot; x) on a grid of ``--rates`` shear rates
  log-spaced over [1e-14, 1e-2], for x = 0.5, 1.5, 2.5;
* ``dual_flow_curve``: the dual-state model (kappa = 2, k = 0.0386, f0 = 0.3) on the same grid
  for chi = 0.5, 1.5;
* ``yield_stress``: the analytic gamma_dot -> 0 limit on 50 values of chi in (0, 1);
* (the avalanche-size power-law fits moved to ``benchmarks/bench_powerlaw.py``);
* ``propagation_field``: 200 avalanches of 200 T1 events each (8e6 ordered pairs) in a
  sheared 20 x 20 box, 80 x 80 spatial bins, 10 lag bins.

The machine is shared, so every time is the minimum over ``--repeats`` runs (the first call,
which includes numba compilation / imports, is excluded). Prints a table and writes
``benchmarks/results/sgr.json``.

Usage::

    python benchmarks/bench_sgr.py [--repeats 5] [--rates 50]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import io
from tissuestress.sim import propagation
from tissuestress.theory import sgr

HERE = Path(__file__).resolve().parent


def _best(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rates", type=int, default=50, help="number of shear rates in the grid")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "sgr.json")
    args = ap.parse_args(argv)

    gd = np.logspace(-14, -2, args.rates)
    rows = []
    for x in (0.5, 1.5, 2.5):
        t = _best(lambda x=x: sgr.flow_curve(gd, x), args.repeats)
        rows.append({"case": f"flow_curve x={x}", "n": gd.size, "seconds": t})
    for chi in (0.5, 1.5):
        t = _best(lambda c=chi: sgr.dual_flow_curve(gd, c, 0.3, 0.0386, 2), args.repeats)
        rows.append({"case": f"dual_flow_curve chi={chi}", "n": gd.size, "seconds": t})
    chis = np.linspace(0.02, 0.98, 50)
    t = _best(lambda: sgr.yield_stress(chis, 0.3, 0.0386), args.repeats)
    rows.append({"case": "yield_stress limit", "n": chis.size, "seconds": t})

    # the power-law fits are benchmarked in benchmarks/bench_powerlaw.py
    rng = np.random.default_rng(0)
    n_av, per = 200, 200
    events = pd.DataFrame(
        {
            "avalanche": np.repeat(np.arange(n_av), per),
            "iteration": rng.integers(0, 2000, n_av * per),
            "x": rng.uniform(0, 20, n_av * per),
            "y": rng.uniform(0, 20, n_av * per),
        }
    )
    r_bins, dt_bins = np.linspace(-10, 10, 81), np.linspace(0, 2000, 11)
    t = _best(
        lambda: propagation.propagation_field(events, r_bins, dt_bins, box=(20, 20, 0.3)),
        args.repeats,
    )
    rows.append({"case": "propagation_field 8e6 pairs", "n": n_av * per * (per - 1), "seconds": t})

    print(f"{'case':38s} {'n':>6s} {'seconds (min)':>14s}  per item")
    for r in rows:
        extra = (
            f"  tau={r['tau']:.4f} [{r['interval'][0]:.4f}, {r['interval'][1]:.4f}]"
            if "tau" in r
            else ""
        )
        print(
            f"{r['case']:38s} {r['n']:6d} {r['seconds']:14.4f}  {r['seconds'] / r['n']:.2e}{extra}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.write_json(
        {
            "benchmark": "sgr",
            "repeats": args.repeats,
            "timing": "minimum over repeats, shared 2-core machine (noisy)",
            "rows": rows,
            "versions": io.versions(),
        },
        args.out,
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
