"""Avalanche-size fits on synthetic samples: accuracy, coverage and speed, against `powerlaw`.

Samples (n = 4000 each, seeds 0 .. SEEDS-1) from the two cutoff kinds of a finite system:

* ``exp``: P(S) ~ S^-1.36 exp(-S/100) on S >= 1 (a smooth cutoff, the default model);
* ``hard``: P(S) ~ S^-1.36 on 1 <= S <= 100 (a hard truncation).

Fits (tissuestress.theory.powerlaw.fit unless said otherwise):

* ``cutoff, x_min=1`` and ``cutoff, KS x_min`` -- the default model (joint MLE of tau and S_c,
  profile-likelihood 95 % interval);
* ``truncated, x_min=1`` and ``truncated, KS x_min`` -- the hard-truncated model with x_max the
  largest size (the old default of avalanches.fit_size_exponent was ``truncated, KS x_min``);
* ``powerlaw: truncated_power_law, x_min=1`` -- the same model as ``cutoff`` fitted by the
  `powerlaw` package (Alstott, Bullmore & Plenz, PLoS ONE 9, e85777, 2014), ``discrete=True``;
* ``powerlaw: truncated_power_law, its x_min`` -- with the package's own x_min (KS of the pure
  power law);
* ``powerlaw: power_law, x_min=1`` -- no cutoff at all.

Per (sample kind, fit): mean and standard deviation of tau over seeds, the fraction of 95 %
intervals containing 1.36 (our fits; the package gives no interval for tau of the truncated
law), the mean S_c, and the median CPU time per fit (`time.process_time`, one thread; the
machine is shared, so times are upper bounds). Writes benchmarks/results/powerlaw.json.

Usage::

    python benchmarks/bench_powerlaw.py [--seeds 10] [--n 4000]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from tissuestress import io
from tissuestress.theory import powerlaw as pl

TAU, S_C = 1.36, 100
OUT = Path(__file__).resolve().parent / "results" / "powerlaw.json"


def _timed(fn):
    t = time.process_time()
    out = fn()
    return out, time.process_time() - t


def _ours(kind_fit):
    model, xm = kind_fit

    def run(s):
        f = pl.fit(s, model=model, x_min=xm)
        return {"tau": f.tau, "lo": f.tau_interval[0], "hi": f.tau_interval[1],
                "s_c": f.s_c, "x_min": f.x_min}

    return run


def _package(which, own_xmin):
    import powerlaw

    def run(s):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kw = {} if own_xmin else {"xmin": 1}
            f = powerlaw.Fit(s, discrete=True, verbose=False, **kw)
            d = getattr(f, which)
            s_c = 1.0 / d.Lambda if which == "truncated_power_law" and d.Lambda > 0 else np.inf
            return {"tau": float(d.alpha), "lo": np.nan, "hi": np.nan, "s_c": float(s_c),
                    "x_min": float(f.xmin)}

    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    try:
        import powerlaw  # noqa: F401

        have_pkg = True
    except ImportError:
        have_pkg = False
        print("the powerlaw package is not installed (pip install powerlaw): its rows are "
              "skipped")
    fits = {"cutoff, x_min=1": _ours(("cutoff", 1)), "cutoff, KS x_min": _ours(("cutoff", None)),
            "truncated, x_min=1": _ours(("truncated", 1)),
            "truncated, KS x_min": _ours(("truncated", None))}
    if have_pkg:
        fits.update({
            "powerlaw: truncated_power_law, x_min=1": _package("truncated_power_law", False),
            "powerlaw: truncated_power_law, its x_min": _package("truncated_power_law", True),
            "powerlaw: power_law, x_min=1": _package("power_law", False)})
    samples = {
        "exp": [pl.sample(TAU, 1, args.n, s_c=S_C, rng=seed) for seed in range(args.seeds)],
        "hard": [pl.sample(TAU, 1, args.n, x_max=S_C, rng=seed) for seed in range(args.seeds)],
    }
    rows, agree = [], []
    for kind, group in samples.items():
        for name, fn in fits.items():
            res, secs = zip(*[_timed(lambda s=s, f=fn: f(s)) for s in group], strict=True)
            tau = np.array([r["tau"] for r in res])
            lo = np.array([r["lo"] for r in res])
            hi = np.array([r["hi"] for r in res])
            cov = float(np.mean((lo <= TAU) & (TAU <= hi))) if np.isfinite(lo).all() else None
            rows.append({"samples": kind, "fit": name, "tau_mean": float(tau.mean()),
                         "tau_sd": float(tau.std(ddof=1)), "coverage_95": cov,
                         "s_c_mean": float(np.mean([r["s_c"] for r in res])),
                         "x_min_median": float(np.median([r["x_min"] for r in res])),
                         "cpu_s_median": float(np.median(secs)),
                         "tau_per_seed": [float(v) for v in tau]})
        if have_pkg:
            ours = next(r for r in rows if r["samples"] == kind and r["fit"] == "cutoff, x_min=1")
            pkg = next(r for r in rows if r["samples"] == kind
                       and r["fit"] == "powerlaw: truncated_power_law, x_min=1")
            agree.append({"samples": kind, "max_abs_tau_difference": float(np.max(np.abs(
                np.array(ours["tau_per_seed"]) - np.array(pkg["tau_per_seed"]))))})
    print(f"truth tau = {TAU}, S_c = {S_C}; n = {args.n} per sample, {args.seeds} seeds; "
          "CPU s per fit (median, shared machine)")
    print(f"{'samples':7s} {'fit':42s} {'tau mean':>8s} {'sd':>6s} {'cover':>6s} "
          f"{'S_c':>8s} {'x_min':>5s} {'CPU s':>6s}")
    for r in rows:
        cov = "-" if r["coverage_95"] is None else f"{r['coverage_95']:.2f}"
        print(f"{r['samples']:7s} {r['fit']:42s} {r['tau_mean']:8.3f} {r['tau_sd']:6.3f} "
              f"{cov:>6s} {r['s_c_mean']:8.1f} {r['x_min_median']:5.0f} "
              f"{r['cpu_s_median']:6.3f}")
    for a in agree:
        print(f"{a['samples']}: |tau(ours, cutoff, x_min=1) - tau(powerlaw, truncated_power_law)|"
              f" <= {a['max_abs_tau_difference']:.2e} over seeds")
    io.write_json({"truth": {"tau": TAU, "s_c": S_C}, "n": args.n, "seeds": args.seeds,
                   "timer": "process_time (CPU s)", "load_average": list(os.getloadavg()),
                   "rows": rows, "agreement_with_powerlaw": agree, "versions": io.versions()},
                  args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
