#!/usr/bin/env python3
"""T1 detection on simulator renders with scrambled label ids: recall and precision.

A random N-cell tissue is sheared quasi-statically (``sim.shear``, numba core); every
``--every``-th strain step is rendered (``sim.render``) at several scales and segmentation-noise
levels (``jitter``: every pixel's sample point displaced by a Gaussian of that many pixels,
giving ragged boundaries like a real segmentation). Each frame is split into connected
components (the periodic box wraps cells across the image border; the image is treated as a
field of view) and its label ids are scrambled. ``tracking.track`` + ``tracking.t1_events`` run on
that; the true T1s are the Delaunay neighbour exchanges between consecutive rendered states
(``sim.simulated_t1``), written to ``t1.parquet`` in the output folder. A detected T1 is
correct when its four cells (mapped back to simulator cells) match a true one whose frame lies
within ``--tolerance`` frames of the detected four-fold phase (``frame_lost .. frame``). Only T1s whose site lies at least one cell diameter inside the
image count (on both sides). Steps with a system-spanning avalanche (more than ``--big`` true
T1s between two frames) are reported separately: cells jump by up to several diameters there.

Usage::

    python scripts/tracking_accuracy.py -o /tmp/track_acc            # ~10 CPU minutes
    python scripts/tracking_accuracy.py --px 12 20 --jitter 0 1 --n-cells 200   # quick

Writes ``accuracy.csv`` and ``t1.parquet`` (ground truth) to the output folder and prints a table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", default="/tmp/tracking_accuracy")
    p.add_argument("--n-cells", type=int, default=400)
    p.add_argument("--p0", type=float, default=3.75)
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--gamma-max", type=float, default=1.0)
    p.add_argument("--dgamma", type=float, default=2e-3)
    p.add_argument("--every", type=int, default=5)
    p.add_argument("--px", type=float, nargs="+", default=[8, 12, 20])
    p.add_argument("--jitter", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    p.add_argument("--tolerance", type=int, default=2)
    p.add_argument("--big", type=int, default=10)
    p.add_argument("--persist", type=int, nargs="+", default=[2, 3],
                   help="flicker-rule lengths to evaluate")
    p.add_argument("--max-delay", type=int, nargs="+", default=[5, 10],
                   help="largest four-fold phases (frames) to evaluate")
    return p.parse_args(argv)


def shear_run(a, cache: Path):
    from tissuestress import sim

    f = cache / "positions.npy"
    if f.exists():
        pos = np.load(f)
        steps = pd.read_parquet(cache / "steps.parquet")
        return pos, steps
    st = sim.random_state(a.n_cells, seed=a.seed, p0=a.p0)
    res = sim.shear(st, sim.ShearConfig(p0=a.p0, gamma_max=a.gamma_max, dgamma=a.dgamma,
                                     record_positions=True))
    res.save(cache)
    return res.positions, res.steps


def main(argv=None):
    from tissuestress import io, sim
    from tissuestress.junctions import tracking

    a = parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.process_time()
    pos, steps = shear_run(a, out)
    sim_s = time.process_time() - t0
    idx = np.arange(0, len(steps), a.every)
    box = (float(np.sqrt(a.n_cells)),) * 2
    states = [sim.State(pos[k], box, float(steps["gamma"].iloc[k])) for k in idx]
    n_true_step = pd.Series(0, index=range(len(idx)))
    rows = []
    truth_written = False
    for px in a.px:
        truth_t1 = sim.simulated_t1(states, px)
        if not truth_written:
            io.write_table(truth_t1, out / "t1.parquet")
            truth_written = True
        n_true_step = truth_t1.groupby("frame").size().reindex(range(len(idx)), fill_value=0)
        big_frames = set(n_true_step.index[n_true_step > a.big])
        for jit in a.jitter:
            rng = np.random.default_rng(1000 + int(px * 10) + int(jit * 100))
            movie = sim.render_movie(states, px, jitter=jit, seed=rng)
            scr, truth = sim.scrambled_ids(movie, rng)
            c0 = time.process_time()
            tr = tracking.track(scr)
            pairs = tracking.neighbour_pairs(tr)
            cpu = time.process_time() - c0
            h, w = movie.shape[1:]
            for persist in a.persist:
                for delay in a.max_delay:
                    det = tracking.t1_events(tr, pairs=pairs, persist=persist, max_delay=delay)
                    det_t = sim.t1_in_true_ids(det, tr, truth)
                    rows.extend(score(det_t, truth_t1, big_frames, h, w, px, jit, persist,
                                      delay, cpu, a))
            print(pd.DataFrame(rows[-3 * len(a.persist) * len(a.max_delay):]).to_string(
                index=False), flush=True)
    df = pd.DataFrame(rows)
    io.write_table(df, out / "accuracy.csv")
    io.write_json({"args": vars(a), "n_frames": int(len(idx)), "simulate_cpu_s": sim_s,
                   "n_true_t1": int(n_true_step.sum()),
                   "avalanche_frames": int((n_true_step > a.big).sum())},
                  out / "accuracy.json")
    print(df.to_string(index=False))
    return 0


def score(det_t, truth_t1, big_frames, h, w, px, jit, persist, delay, cpu, a):
    """Recall / precision rows for quiet frames, avalanche frames and all frames."""
    from tissuestress.junctions import tracking

    rows = []
    margin = px

    def inside(df):
        return ((df["x"] > margin) & (df["x"] < w - margin) & (-df["y"] > margin)
                & (-df["y"] < h - margin)).to_numpy()

    for part in ("small", "avalanche", "all"):
        def sel(df, part=part):
            big = df["frame"].isin(big_frames).to_numpy()
            m = inside(df)
            return m & (~big if part == "small" else big if part == "avalanche"
                        else np.ones_like(m))

        tt, dd = truth_t1[sel(truth_t1)], det_t[sel(det_t)]
        r = tracking.match_t1(dd, tt, tolerance=a.tolerance)
        rows.append({"px_per_cell": px, "jitter_px": jit, "persist": persist,
                     "max_delay": delay, "frames": part,
                     "n_true": r["n_true"], "n_detected": r["n_detected"],
                     "recall": r["recall"], "precision": r["precision"], "cpu_s": cpu})
    return rows


if __name__ == "__main__":
    sys.exit(main())
