"""Speed of cell tracking and T1 detection on a 102-frame movie of 1,500 cells.

Run from the repository root::

    python benchmarks/bench_tracking.py            # synthetic + real movie, 3 repeats
    python benchmarks/bench_tracking.py --quick    # one repeat, synthetic only

The synthetic movie: 1,680 random Voronoi seeds over a 440 x 1084 field of view and a 30 px
margin, so that about 1,500 cells are in view (the size and
density of the real WT3 movie's last frame, ~300 px per cell), rendered by nearest seed for
102 frames while the seeds follow a smooth flow (a shear of 0.3 px per frame per 100 px plus
a uniform drift of 2 px per frame) and a random walk of 0.3 px; label ids are scrambled in
every frame. The real movie: ``../shared/data/real/ishihara_wt3`` (102 frames, 870 -> 1,500
cells, skeletons converted to labels first, not timed). Times are CPU seconds
(``time.process_time``) of one process, minimum over repeats, for

* ``track``: :func:`tissuestress.junctions.tracking.track`;
* ``t1 (graphs)``: :func:`tissuestress.junctions.tracking.t1_events` including the junction graphs of
  every frame (standalone use);
* ``t1 (edge table)``: the same from an edge table already made by the pipeline
  (``edges=``), as ``tissuestress infer`` runs it.

Prints a table and writes ``benchmarks/results/tracking_speed.json``. The machine is shared
(2 cores, many users): the numbers are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress import io
from tissuestress.junctions import graph, tracking

REAL = ROOT.parent / "shared" / "data" / "real"


def synthetic_movie(n_cells=1680, shape=(440, 1084), n_frames=102, seed=0):
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    h, w = shape
    pad = 30.0
    pts = np.column_stack([rng.uniform(-pad, h + pad, n_cells),
                           rng.uniform(-pad, w + pad, n_cells)])
    rr, cc = np.mgrid[0:h, 0:w]
    pix = np.column_stack([rr.ravel(), cc.ravel()])
    movie = np.zeros((n_frames, h, w), np.int32)
    for t in range(n_frames):
        _, idx = cKDTree(pts).query(pix)
        lab = (idx + 1).reshape(shape)
        perm = rng.permutation(n_cells) + 1
        movie[t] = perm[lab - 1]
        pts[:, 1] += 2.0 + 0.003 * (pts[:, 0] - h / 2)
        pts += rng.normal(0, 0.3, pts.shape)
        pts[:, 1] = np.mod(pts[:, 1] + pad, w + 2 * pad) - pad  # recycle cells that left
    return movie


def cpu(fn, repeats):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def bench(name, movie, repeats):
    tracking.track(movie[:3])  # compile
    t_track, tr = cpu(lambda: tracking.track(movie), repeats)
    t_t1g, t1 = cpu(lambda: tracking.t1_events(tr), repeats)
    table = graph.edge_table(movie)
    t_t1e, _ = cpu(lambda: tracking.t1_events(tr, edges=table), repeats)
    cells = [int(len(np.unique(f))) - int((f == 0).any()) for f in movie[[0, -1]]]
    return {"movie": name, "frames": int(len(movie)), "shape": list(movie.shape[1:]),
            "cells_first_last": cells, "track_s": t_track, "t1_with_graphs_s": t_t1g,
            "t1_from_edge_table_s": t_t1e, "track_plus_t1_s": t_track + t_t1g,
            "n_tracks": tr.n_tracks, "n_t1": int(len(t1)),
            "links": tr.to_dict()["links"]}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    repeats = 1 if a.quick else 3
    rows = [bench("synthetic 1500 cells", synthetic_movie(), repeats)]
    wt3 = REAL / "ishihara_wt3" / "skeleton_wt3.tif"
    if wt3.exists() and not a.quick:
        rows.append(bench("ishihara_wt3 (real)", io.read_frames(wt3), repeats))
    print(f"{'movie':24s} {'frames':>6s} {'cells':>11s} {'track':>7s} {'T1+graphs':>10s} "
          f"{'T1 (table)':>10s} {'total':>7s}   (CPU s, min of {repeats})")
    for r in rows:
        c = r["cells_first_last"]
        print(f"{r['movie']:24s} {r['frames']:6d} {c[0]:5d}-{c[1]:5d} {r['track_s']:7.2f} "
              f"{r['t1_with_graphs_s']:10.2f} {r['t1_from_edge_table_s']:10.2f} "
              f"{r['track_plus_t1_s']:7.2f}")
    out = ROOT / "benchmarks" / "results" / "tracking_speed.json"
    out.write_text(json.dumps({
        "rows": rows, "repeats": repeats, "machine": platform.processor() or platform.machine(),
        "load_average": os.getloadavg(), "python": platform.python_version(),
    }, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
