"""Two protocol questions, measured: pre-relaxed starts, and the backtracking step.

1. ``prerelax``: how often does the gamma = 0 minimisation from raw uniform centres stall (FIRE
   ends on a T1 cusp, ``reason="stalled_t1"``, or hits the iteration cap), against the
   pre-relaxed start of ``sim.random_state(pre_p0=3.0)``? Seeds 0 .. S-1 at N = 64 and a few
   at N = 400, p0 in 3.75 .. 4.0; counts with Wilson 95 % intervals and the mean iterations.
2. ``backtrack``: tau (type II), S, S_s and sigma_yield of the backtracked sweep
   (``--dgamma-min``) against the fixed-step runs of the same seeds (the main validation sweep:
   same initial states), from two sweep folders.

Writes benchmarks/results/protocol.json (the parts that were run). Usage::

    python scripts/protocol_study.py prerelax [--seeds 40]
    python scripts/protocol_study.py backtrack --fixed RUN_DIR --backtracked RUN_DIR2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from tissuestress.stress.significance import wilson_interval  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "benchmarks" / "results" / "protocol.json"


def proportion(k, n):
    """k / n with its 95 % Wilson interval, as three floats."""
    lo, hi = wilson_interval(k, n, 0.95)
    return k / n, float(lo), float(hi)


def prerelax(seeds: int, seeds_400: int) -> list[dict]:
    from tissuestress import sim

    rows = []
    for n, ns in ((64, seeds), (400, seeds_400)):
        for p0 in (3.75, 3.85, 3.95, 4.0):
            for kind in ("raw", "pre_p0=3.0"):
                stalled = capped = 0
                its, cpu = [], 0.0
                for seed in range(ns):
                    t = time.process_time()
                    start = (sim.random_state(n, seed=seed) if kind == "raw"
                             else sim.random_state(n, seed=seed, p0=3.0))
                    _, info = sim.minimize(start, p0)
                    its.append(info.n_iter)
                    cpu += time.process_time() - t
                    if not info.converged:
                        if getattr(info, "reason", "") == "stalled_t1":
                            stalled += 1
                        else:
                            capped += 1
                bad = stalled + capped
                p, lo, hi = proportion(bad, ns)
                rows.append({"n_cells": n, "p0": p0, "start": kind, "seeds": ns,
                             "not_converged": bad, "stalled_t1": stalled, "max_iter": capped,
                             "fraction": p, "fraction_lo": lo, "fraction_hi": hi,
                             "mean_iterations": float(np.mean(its)),
                             "cpu_s_per_start": cpu / ns})
                r = rows[-1]
                print(f"N={n} p0={p0:.2f} {kind:11s} not converged {bad}/{ns} "
                      f"({p:.3f} [{lo:.3f}, {hi:.3f}]), mean iterations "
                      f"{r['mean_iterations']:.0f}, {r['cpu_s_per_start']:.2f} CPU s",
                      flush=True)
    return rows


def _summary(run_dir, seeds, p0s, gamma_ss: float = 1.0) -> dict:
    from tissuestress.sim import mechanics as mech
    from tissuestress.sim import reproduction, sweep
    from tissuestress.sim import rigidity as mech_rigidity

    runs, steps = sweep.load_sweep(run_dir)
    runs = runs[(runs["n_cells"] == 64) & runs["seed"].isin(seeds) & runs["p0"].isin(p0s)]
    if "init_converged" in runs:
        runs = runs[runs["init_converged"].astype(bool)]
    steps = steps[steps["run_id"].isin(set(runs["run_id"]))]
    steps = reproduction.pre_yield_moduli(run_dir, runs, steps)
    ev = mech.avalanche_events(steps, threshold=mech_rigidity.FIXED_THRESHOLD)
    ss = ev[ev["gamma_before"] >= gamma_ss]
    out = {"n_runs": int(len(runs)), "runs": sorted(runs["run_id"])}
    fit = mech.size_exponent(ss)
    out["tau"] = fit.to_dict() if fit is not None else None
    stats = mech.avalanche_statistics(ev, gamma_ss)
    y = mech.yield_stress(steps, gamma_ss)
    out["per_p0"] = {f"{p:.2f}": {"S_mean": float(stats.loc[p, "S_mean"]),
                                  "S_interval": [float(stats.loc[p, "S_lo"]),
                                                 float(stats.loc[p, "S_hi"])],
                                  "S_s_mean": float(stats.loc[p, "S_s_mean"]),
                                  "n_events": int(stats.loc[p, "n_events"]),
                                  "sigma_yield": float(y.loc[p, "sigma_yield"]),
                                  "sigma_yield_sem": float(y.loc[p, "sigma_yield_sem"]),
                                  "n_states": int(y.loc[p, "n_states"])}
                     for p in stats.index}
    out["mean_rows_per_run"] = float(steps.groupby("run_id").size().mean())
    out["cpu_s_per_run"] = float(runs["seconds"].mean())
    return out


def backtrack(fixed, backtracked) -> dict:
    from tissuestress.sim import sweep

    runs_b, _ = sweep.load_sweep(backtracked)
    seeds = sorted(int(s) for s in runs_b["seed"].unique())
    p0s = sorted(float(p) for p in runs_b["p0"].unique())
    common = set(seeds)
    runs_f, _ = sweep.load_sweep(fixed)
    runs_f = runs_f[(runs_f["n_cells"] == 64) & runs_f["p0"].isin(p0s)]
    common &= set(int(s) for s in runs_f["seed"].unique())
    common = sorted(common)
    res = {"seeds": common, "p0": p0s,
           "fixed": _summary(fixed, common, p0s),
           "backtracked": _summary(backtracked, common, p0s)}
    for name in ("fixed", "backtracked"):
        t = res[name]["tau"]
        print(f"{name:12s} tau = {t['tau']:.3f} [{t['tau_interval'][0]:.3f}, "
              f"{t['tau_interval'][1]:.3f}] (n = {t['n']}, x_min = {t['x_min']}); "
              f"rows/run {res[name]['mean_rows_per_run']:.0f}")
        for p, r in res[name]["per_p0"].items():
            print(f"   p0 {p}: S = {r['S_mean']:.2f} {r['S_interval']}, S_s = {r['S_s_mean']:.2f}"
                  f", sigma_yield = {r['sigma_yield']:.4f} +- {r['sigma_yield_sem']:.4f}")
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=["prerelax", "backtrack"])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--seeds-400", type=int, default=6)
    ap.add_argument("--fixed", default=None)
    ap.add_argument("--backtracked", default=None)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    from tissuestress import io

    out = Path(args.out)
    rec = json.loads(out.read_text()) if out.is_file() else {}
    if args.part == "prerelax":
        rec["prerelax"] = {"rows": prerelax(args.seeds, args.seeds_400),
                           "load_average": list(os.getloadavg())}
    else:
        if not (args.fixed and args.backtracked):
            print("backtrack needs --fixed and --backtracked sweep folders", file=sys.stderr)
            return 2
        rec["backtrack"] = backtrack(args.fixed, args.backtracked)
    rec["versions"] = io.versions()
    io.write_json(rec, out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
