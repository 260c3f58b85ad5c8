"""Where label inputs lose the known tensions: front end or identifiability of the crop.

Run from the repository root (about a minute)::

    OPENBLAS_NUM_THREADS=1 python scripts/forces_label_diagnosis.py

For known-tension tissues (``sim.known_tension``, 36 cells, straight and curved) rendered
to labels at 25 px per cell, it infers the tensions (a) from ``graph.extract`` as it is,
(b) with every balanced vertex moved to the true vertex (matched by its three cells) and
chords as directions, (c) as (b) with the vertices next to a junction cut by the image
border unbalanced too (a cut junction's chord is not its length, so the pressure term there
is wrong). It prints r against the truth on all junctions and on those with both ends
balanced. (d) It tiles the periodic render 3 x 3 (each connected piece of a label its own
cell), infers on the whole and scores the junctions of cells whose centroid is in the
central tile: the same front end without the crop's free border. It writes
``benchmarks/results/forces_label_diagnosis.json``.
"""

from __future__ import annotations

import json
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from skimage.measure import label as connected_pieces
from skimage.measure import regionprops

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress.junctions import graph  # noqa: E402
from tissuestress.sim import known_tension as kt  # noqa: E402
from tissuestress.stress import forces  # noqa: E402


def _vertex_cells(edges, cells, nv):
    out = [set() for _ in range(nv)]
    for (a, b), (c1, c2) in zip(edges, cells, strict=True):
        out[a] |= {int(c1), int(c2)}
        out[b] |= {int(c1), int(c2)}
    return [frozenset(s) for s in out]


def true_vertices(t, g, px):
    """The graph with each vertex of three cells moved to the true vertex (pixels)."""
    net = t.network
    tk = _vertex_cells(net.edges, np.c_[net.left, net.right] + 1, net.vertices.shape[0])
    tv = {k: net.vertices[i] * px for i, k in enumerate(tk) if len(k) == 3}
    gk = _vertex_cells(g.edges, g.edge_cells, g.vertices.shape[0])
    V = np.array(g.vertices, float)
    box = t.box * px
    hits = [(i, tv[k]) for i, k in enumerate(gk) if k in tv]
    d = np.array([V[i] - p for i, p in hits])
    off = np.median(d, axis=0)
    dd = d - off
    dd -= np.round(dd / box) * box
    off = off + np.median(dd, axis=0)
    V2, err = V.copy(), []
    for i, p in hits:
        w = V[i] - (p + off)
        w -= np.round(w / box) * box
        if np.hypot(*w) < 3.0:
            V2[i] = V[i] - w
            err.append(float(np.hypot(*w)))
    return replace(g, vertices=V2, end_tangents=None, curved=None), err


def tiled_score(t, px):
    """r on the central tile of a 3 x 3 tiling of the periodic render (d)."""
    lab = kt.render_labels(t, px)
    h, w = lab.shape
    big0 = np.tile(lab, (3, 3))
    big = connected_pieces(big0, background=0, connectivity=1)
    orig = np.zeros(big.max() + 1, np.int64)
    orig[big.ravel()] = big0.ravel()
    inside = np.zeros(big.max() + 1, bool)
    for rp in regionprops(big):
        y, x = rp.centroid
        inside[rp.label] = h <= y < 2 * h and w <= x < 2 * w
    g = graph.extract(big)
    fr = forces.infer(g, warn=False)
    ec = np.asarray(g.edge_cells)
    return kt.score(t, np.where(inside[ec].all(axis=1), fr.tension, np.nan), orig[ec])["r"]


def scores(t, g, net, fr):
    inner = net.balanced[g.edges[:, 0]] & net.balanced[g.edges[:, 1]]
    return (kt.score(t, fr.tension, g.edge_cells)["r"],
            kt.score(t, np.where(inner, fr.tension, np.nan), g.edge_cells)["r"])


def main():
    warnings.simplefilter("ignore")
    rows = []
    for curved in (False, True):
        for seed in range(3):
            t = kt.known_tissue(6, seed, curved=curved)
            g = graph.extract(kt.render_labels(t, 25))
            gt, err = true_vertices(t, g, 25)
            row = {"curved": curved, "seed": seed, "vertex_error_median_px": float(np.median(err))}
            net = forces.network(g)
            row["image"] = scores(t, g, net, forces.infer(net, warn=False))
            nt = forces.network(gt)
            row["true_vertices"] = scores(t, g, nt, forces.infer(nt, warn=False))
            vb = np.asarray(g.vertex_border, bool) | np.asarray(g.vertex_background, bool)
            bal = nt.balanced.copy()
            bal[g.edges[vb[g.edges[:, 0]] | vb[g.edges[:, 1]]].ravel()] = False
            nt2 = replace(nt, balanced=bal)
            f2 = forces.infer(nt2, warn=False)
            row["true_vertices_no_cut"] = scores(t, g, nt2, f2)
            row["no_cut_mu"], row["no_cut_nullity"] = float(f2.mu), int(f2.nullity)
            row["tiled"] = {px: tiled_score(t, px) for px in (10, 25, 50, 100)}
            rows.append(row)
            print(f"curved={curved:d} seed={seed}: vertex error {row['vertex_error_median_px']:.2f}"
                  f" px; r all / both ends balanced: image {row['image'][0]:.3f} / "
                  f"{row['image'][1]:.3f}, true vertices {row['true_vertices'][0]:.3f} / "
                  f"{row['true_vertices'][1]:.3f}, + cut-junction vertices unbalanced "
                  f"{row['true_vertices_no_cut'][0]:.3f} / {row['true_vertices_no_cut'][1]:.3f}"
                  f" (mu {f2.mu:.2g}, nullity {f2.nullity}); tiled, central tile: "
                  + ", ".join(f"{k} px {v:.3f}" for k, v in row["tiled"].items()), flush=True)
    out = ROOT / "benchmarks" / "results" / "forces_label_diagnosis.json"
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(rows, indent=1))
    tmp.replace(out)


if __name__ == "__main__":
    main()
