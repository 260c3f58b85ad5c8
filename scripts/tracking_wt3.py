#!/usr/bin/env python3
"""T1 rate of the real ishihara_wt3 movie, certain and uncertain T1s apart, and a figure of
the T1 sites over the movie.

``track`` + the junction graphs (``graph.edge_table``) + ``t1_events`` on
``../shared/data/real/ishihara_wt3/skeleton_wt3.tif`` (102 frames of skeletons). The T1 rate
per cell per frame is the number of T1s whose site is interior (both junctions away from the
image border) divided by the cell-frames they could occur in (cells of frames 1 .. T-1); its
95 % interval is a moving-block bootstrap over frames (blocks of 10 frames, 2,000 draws;
the counts are autocorrelated in time). T1s marked ``uncertain`` (completed across a frame
whose linking collapsed) are counted apart. CPU time of ``track`` (``keep_labels=False``, as
``infer`` runs it), of the graphs and of ``t1_events`` from the edge table
(``time.process_time``, minimum of 3 interleaved runs; the machine is shared: upper bounds),
and the tracking stage (track + T1s) over the graphs.

Usage::

    python scripts/tracking_wt3.py     # ~1 CPU minute; writes benchmarks/results/
                                       # tracking_wt3.json and docs/tracking_wt3_t1_sites.png
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tissuestress import io  # noqa: E402
from tissuestress.junctions import graph, tracking  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MOVIE = REPO.parent / "shared" / "data" / "real" / "ishihara_wt3" / "skeleton_wt3.tif"


def block_bootstrap_rate(counts, cells, block=10, n_draws=2000, seed=0):
    """Ratio sum(counts) / sum(cells) and its 95 % moving-block bootstrap interval."""
    rng = np.random.default_rng(seed)
    n = counts.size
    starts = np.arange(n - block + 1)
    k = int(np.ceil(n / block))
    draws = np.empty(n_draws)
    for d in range(n_draws):
        idx = (rng.choice(starts, k)[:, None] + np.arange(block)).ravel()[:n]
        draws[d] = counts[idx].sum() / cells[idx].sum()
    return float(counts.sum() / cells.sum()), [float(v) for v in np.quantile(draws,
                                                                             [0.025, 0.975])]


def main():
    if not MOVIE.exists():
        print(f"{MOVIE} is absent")
        return 1
    labels = np.asarray(io.read_frames(MOVIE))  # skeletons read as labels
    tracking.track(labels[:3])  # compile
    graph.edge_table(labels[:2])
    best = [np.inf] * 3
    for _ in range(3):  # interleaved, minimum of 3 (the machine is shared)
        c0 = time.process_time()
        tr = tracking.track(labels, keep_labels=False)  # as infer runs it
        c1 = time.process_time()
        table = graph.edge_table(labels)
        c2 = time.process_time()
        t1 = tracking.t1_events(tr, edges=table)
        c3 = time.process_time()
        best = [min(b, v) for b, v in zip(best, (c1 - c0, c2 - c1, c3 - c2), strict=True)]
    T = len(labels)
    cells = tr.tracks.groupby("index").size().reindex(range(T), fill_value=0).to_numpy(float)
    inner = t1[t1["interior"]]
    out = {"frames": T, "cells_first_last": [int(cells[0]), int(cells[-1])],
           "track_ms_per_frame": 1e3 * best[0] / T, "graphs_ms_per_frame": 1e3 * best[1] / T,
           "t1_ms_per_frame": 1e3 * best[2] / T,
           "stage_over_graphs": (best[0] + best[2]) / best[1], "n_t1": int(len(t1)),
           "n_t1_interior": int(len(inner)), "n_compound": int(inner["compound"].sum()),
           "frames_flagged": int(tr.frame_quality["flagged"].sum()),
           "links": tr.to_dict()["links"]}
    for name, part in (("certain", inner[~inner["uncertain"]]),
                       ("uncertain", inner[inner["uncertain"]])):
        counts = tracking.t1_per_frame(part, tr.frames).astype(float)[1:]
        rate, ci = block_bootstrap_rate(counts, cells[1:])
        out[f"t1_{name}"] = {"n": int(len(part)), "rate_per_cell_per_frame": rate,
                             "interval_95": ci}
    io.write_json(out, REPO / "benchmarks" / "results" / "tracking_wt3.json")
    figure(labels[-1], inner, T, REPO / "docs" / "tracking_wt3_t1_sites.png")
    print(out)
    return 0


def figure(last, t1, T, dest):
    """T1 sites (new-junction midpoints) over the last frame's cell outlines, coloured by
    frame; uncertain ones as crosses."""
    h, w = last.shape
    edges = np.zeros(last.shape, bool)
    edges[:, 1:] |= last[:, 1:] != last[:, :-1]
    edges[1:, :] |= last[1:, :] != last[:-1, :]
    fig, ax = plt.subplots(figsize=(10, 10 * h / w + 0.8), constrained_layout=True)
    ax.imshow(edges, cmap="Greys", vmin=0, vmax=3, interpolation="nearest")
    sure = t1[~t1["uncertain"]]
    sc = ax.scatter(sure["x"], -sure["y"], c=sure["frame"], cmap="viridis", vmin=0, vmax=T - 1,
                    s=14, edgecolors="none", label=f"T1 ({len(sure)})")
    unc = t1[t1["uncertain"]]
    if len(unc):
        ax.scatter(unc["x"], -unc["y"], c="crimson", marker="x", s=20, lw=0.8,
                   label=f"uncertain T1 ({len(unc)})")
    fig.colorbar(sc, ax=ax, label="frame", shrink=0.6)
    ax.set(xlim=(0, w), ylim=(h, 0), xlabel="x (px)", ylabel="row (px)",
           title="ishihara_wt3: interior T1 sites over the movie (outlines: last frame)")
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(dest, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
