#!/usr/bin/env python3
"""How much do the images of a simulator avalanche say about which cell is which?

On the avalanche frames of the tracking benchmark (``benchmarks/bench_tracking.py``: steps with
more than 10 simulator T1s; N = 100, p0 = 3.72, 16 px per cell, seeds 1-15, ids scrambled) every
interior cell (one connected component in both frames, touching the border in neither) is
linked from frame t-1 to frame t by assignment (scipy's ``linear_sum_assignment``) on the
squared distance, in cell diameters D = 16 px, between its centroid moved by a predicted
displacement and the centroids of all cells of frame t (no link beyond 1.6 D). Predictors:

* **oracle** ones, which know the true displacements: zero motion; the best affine fit of all
  true displacements; the median of the true displacements of the 6 nearest interior cells
  (leave-one-out, *local oracle*); the exact displacement (a check: every link right);
* **realistic** ones, started from the tracker's own links (``tracking.track``), its
  confident links (IoU >= 1/2) kept: the unconfident cells re-linked by the median move of
  their 6 nearest confident neighbours, iterated 3 times with the re-links of residual < 0.35 D
  added to the anchors (*free relink*); the same with a graph term (beta = 1 x the fraction of
  the cell's linked neighbours whose images do not touch the candidate: cells keep their
  neighbours except at T1s); the whole frame re-linked by the leave-one-out neighbour median,
  iterated 4 times, with an area term 4 (log area ratio)^2 (cells keep their size).

Also per frame: the fraction of interior cells whose set of neighbours is the same in both
frames (what a graph matching could hold on to), and per interior true T1 of those frames: the
largest move of its four cells, and whether all four are linked right by the local oracle and
by the tracker (a T1 needs all four).

Usage::

    python scripts/tracking_ambiguity.py --cache /work/scratch/tracking   # ~10 CPU seconds
    # writes benchmarks/results/tracking_ambiguity.json and prints the tables
    python scripts/tracking_ambiguity.py --cache ... --first-seed 16 --seeds 5 \
        -o benchmarks/results/tracking_ambiguity_fresh.json              # fresh seeds
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage as ndi
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_tracking import BIG, PX, movie_of  # noqa: E402

from tissuestress import io  # noqa: E402
from tissuestress.junctions import tracking  # noqa: E402

D = float(PX)
GATE = 1.6
NO_LINK = 2.0  # cost of leaving a cell unlinked (squared diameters)


def cells(frame, truth):
    """Components of a frame: true id, centroid (row, col), area, border flag, neighbour
    lists (component indices, 4-connected contact)."""
    lab = np.arange(1, int(frame.max()) + 1)
    ones = np.ones_like(frame)
    border = np.zeros(lab.size + 1, bool)
    for edge in (frame[0], frame[-1], frame[:, 0], frame[:, -1]):
        border[edge] = True
    a = np.concatenate([frame[:, 1:].ravel(), frame[1:, :].ravel()])
    b = np.concatenate([frame[:, :-1].ravel(), frame[:-1, :].ravel()])
    m = (a != b) & (a > 0) & (b > 0)
    nbrs = [set() for _ in lab]
    for p, q in np.unique(np.sort(np.column_stack([a[m], b[m]]), 1), axis=0):
        nbrs[p - 1].add(q - 1)
        nbrs[q - 1].add(p - 1)
    return {"lab": lab, "true": np.asarray(truth)[lab], "area": ndi.sum(ones, frame, lab),
            "com": np.array(ndi.center_of_mass(ones, frame, lab)), "border": border[1:],
            "nbrs": nbrs}


def assign(cost, d2):
    """Min-cost assignment, links beyond the gate forbidden, each cell free to stay unlinked
    at cost NO_LINK (a forced assignment cascades: a border fragment with no partner of its
    size pushes its neighbours off theirs): (n_a,) index or -1."""
    c = np.where(d2 > GATE ** 2, 1e6, cost)
    n = c.shape[0]
    full = np.hstack([c, np.where(np.eye(n, dtype=bool), NO_LINK, 1e6)])
    r, k = linear_sum_assignment(full)
    out = np.full(n, -1)
    ok = (k < c.shape[1]) & (full[r, k] < 1e5)
    out[r[ok]] = k[ok]
    return out


def d2_of(pa, pb):
    return ((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1) / D ** 2


def relink_free(A, B, init, conf, beta=0.0, k=6, iters=3):
    """Realistic: unconfident cells re-linked by their confident neighbours' median move
    (plus ``beta`` x the graph term), iterated (module docstring)."""
    pa, pb, link = A["com"], B["com"], init.copy()
    anchor = conf & (link >= 0)
    for _ in range(iters):
        free_a = np.flatnonzero(~anchor)
        if free_a.size == 0 or anchor.sum() == 0:
            break
        kk = int(min(k, anchor.sum()))
        _, nn = cKDTree(pa[anchor]).query(pa[free_a], k=kk)
        pred = np.median((pb[link[anchor]] - pa[anchor])[nn.reshape(free_a.size, kk)], axis=1)
        taken = np.zeros(len(pb), bool)
        taken[link[anchor]] = True
        free_b = np.flatnonzero(~taken)
        d2 = d2_of(pa[free_a] + pred, pb[free_b])
        cost = d2.copy()
        if beta:
            for q, a in enumerate(free_a):
                img = [link[x] for x in A["nbrs"][a] if link[x] >= 0]
                for p, b in enumerate(free_b):
                    if img:
                        cost[q, p] += beta * sum(y not in B["nbrs"][b] for y in img) / len(img)
        got = assign(cost, d2)
        link[free_a] = np.where(got >= 0, free_b[np.maximum(got, 0)], -1)
        res = np.sqrt(d2[np.arange(free_a.size), np.maximum(got, 0)])
        anchor[free_a[(got >= 0) & (res < 0.35)]] = True
    return link


def relink_area(A, B, init, conf, lam=4.0, k=7, iters=4):
    """Realistic: every cell re-linked by its neighbours' leave-one-out median move, with
    an area term, iterated (module docstring)."""
    pa, pb, link = A["com"], B["com"], init.copy()
    use = conf & (link >= 0)
    _, nn = cKDTree(pa).query(pa, k=k + 1)
    area = lam * (np.log(A["area"])[:, None] - np.log(B["area"])[None, :]) ** 2
    for _ in range(iters):
        disp = np.where(use[:, None], pb[np.maximum(link, 0)] - pa, np.nan)
        nb = disp[nn[:, 1:]]
        have = np.isfinite(nb[:, :, 0]).any(1)
        pred = np.zeros_like(pa)
        pred[have] = np.nanmedian(nb[have], axis=1)
        pred[~have] = np.nanmedian(disp, 0) if use.any() else 0.0
        d2 = d2_of(pa + pred, pb)
        link = assign(d2 + area, d2)
        res = np.hypot(*(pb[np.maximum(link, 0)] - pa - pred).T) / D
        use = (link >= 0) & (res < 0.5)
    return link


def tracker_links(tr, t, A, B):
    """The tracker's link of every component of frame t-1 (index into B or -1) and whether
    it is confident (IoU >= 1/2)."""
    tk = tr.tracks
    ra = tk[tk["index"] == t - 1].set_index("label")
    rb = tk[tk["index"] == t].set_index("label")
    id2b = {i: k for k, i in enumerate(rb.loc[B["lab"], "id"].to_numpy())}
    init = np.array([id2b.get(i, -1) for i in ra.loc[A["lab"], "id"].to_numpy()])
    confb = rb.loc[B["lab"], "confidence"].to_numpy()
    return init, (init >= 0) & (confb[np.maximum(init, 0)] >= 0.5)


def frame_study(A, B, tr, t):
    """(per-frame row, {true id: (move in D, local oracle right, tracker right)})."""
    ua, ca = np.unique(A["true"], return_counts=True)
    ub, cb = np.unique(B["true"], return_counts=True)
    ia = {v: i for i, v in enumerate(A["true"])}
    ib = {v: i for i, v in enumerate(B["true"])}
    sel = np.array([ia[v] for v in np.intersect1d(ua[ca == 1], ub[cb == 1])
                    if not A["border"][ia[v]] and not B["border"][ib[v]]])
    tb = np.array([ib[A["true"][i]] for i in sel])
    disp = B["com"][tb] - A["com"][sel]
    _, nn = cKDTree(A["com"][sel]).query(A["com"][sel], k=7)
    loo = np.median(disp[nn[:, 1:]], axis=1)
    X = np.column_stack([A["com"][sel], np.ones(sel.size)])
    aff = X @ np.linalg.lstsq(X, disp, rcond=None)[0]
    init, conf = tracker_links(tr, t, A, B)
    right = {"tracker": init[sel] == tb}
    for name, pred in (("zero", 0 * disp), ("affine_oracle", aff), ("local_oracle", loo),
                       ("exact", disp)):
        d2 = d2_of(A["com"][sel] + pred, B["com"])
        right[name] = assign(d2, d2) == tb
    for name, link in (("free_relink", relink_free(A, B, init, conf)),
                       ("free_relink_graph", relink_free(A, B, init, conf, beta=1.0)),
                       ("relink", relink_area(A, B, init, conf, lam=0.0)),
                       ("relink_area", relink_area(A, B, init, conf))):
        right[name] = link[sel] == tb
    row = {"cells": int(sel.size), **{k: int(v.sum()) for k, v in right.items()}}
    tn = {v: {A["true"][x] for x in A["nbrs"][i]} for i, v in enumerate(A["true"])}
    tm = {v: {B["true"][x] for x in B["nbrs"][i]} for i, v in enumerate(B["true"])}
    row["neighbours_kept"] = float(np.mean([tn[A["true"][i]] == tm[A["true"][i]] for i in sel]))
    per_cell = {A["true"][i]: (float(np.hypot(*disp[q]) / D),
                               {k: bool(v[q]) for k, v in right.items()})
                for q, i in enumerate(sel)}
    return row, per_cell


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cache", type=Path, default=ROOT / "benchmarks" / "cache" / "tracking")
    p.add_argument("--seeds", type=int, default=15, help="number of seeds")
    p.add_argument("--first-seed", type=int, default=1, help="seeds FIRST..FIRST+SEEDS-1")
    p.add_argument("-o", "--out", type=Path,
                   default=ROOT / "benchmarks" / "results" / "tracking_ambiguity.json")
    a = p.parse_args(argv)
    frames, t1s = [], []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        movie, truth, truth_t1 = movie_of(seed, a.cache, False)
        n = truth_t1.groupby("frame").size()
        big = n.index[n > BIG].tolist()
        if not big:
            continue
        tr = tracking.track(movie, keep_labels=False)
        h, w = movie.shape[1:]
        for t in big:
            A, B = cells(movie[t - 1], truth[t - 1]), cells(movie[t], truth[t])
            row, per_cell = frame_study(A, B, tr, t)
            frames.append({"seed": seed, "step": int(t), "n_t1": int(n[t]), **row})
            tt = truth_t1[truth_t1["frame"] == t]
            inside = (tt.x > PX) & (tt.x < w - PX) & (-tt.y > PX) & (-tt.y < h - PX)
            for e in tt[inside].itertuples():
                q = [per_cell.get(c) for c in (e.lost_i, e.lost_j, e.gained_i, e.gained_j)]
                t1s.append({"seed": seed, "step": int(t), "measured": None not in q,
                            **({} if None in q else {
                                "max_move": max(x[0] for x in q),
                                **{k: all(x[1][k] for x in q) for k in q[0][1]}})})
    f, e = pd.DataFrame(frames), pd.DataFrame(t1s)
    m = e[e["measured"]].merge(f[["seed", "step", "cells", "local_oracle"]].rename(
        columns={"local_oracle": "local_oracle_links"}), on=["seed", "step"])
    cols = ["tracker", "zero", "affine_oracle", "local_oracle", "exact", "free_relink",
            "free_relink_graph", "relink", "relink_area"]
    out = {
        "frames": f.to_dict("records"),
        "links_right": {c: int(f[c].sum()) for c in cols} | {"cells": int(f["cells"].sum())},
        "t1": {"interior": int(len(e)), "all_four_measured": int(len(m)),
               "max_move_over_1D": float((m["max_move"] > 1).mean()),
               "max_move_over_half_D": float((m["max_move"] > 0.5).mean()),
               "all_four_right": {c: float(m[c].mean()) for c in cols},
               "in_frames_local_oracle_below_90pct": float(
                   (m["local_oracle_links"] < 0.9 * m["cells"]).mean())},
    }
    pd.set_option("display.width", 200)
    print(f.to_string(index=False))
    print("links right of", out["links_right"]["cells"], out["links_right"])
    print("avalanche T1s:", out["t1"])
    io.write_json(out, a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
