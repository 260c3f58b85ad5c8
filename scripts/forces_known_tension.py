"""Force inference against known tensions: the table of docs/forces.md.

Tissues in exact force balance with prescribed tensions (tissuestress.sim.known_tension,
tensions uniform in [0.7, 1.3], target areas within +-20 %), straight (vertex model) and
curved (Young-Laplace arcs), each as

* a **confluent** periodic tissue of ``--n`` x ``--n`` cells rendered as one image (a crop:
  cells cut by the image border; scored on the junctions with both ends balanced), and
* a **colony** of about ``--colony`` cells against a medium (label 0; inferred with
  ``extract(free_edges=True)``, every junction scored, the free edge included), with
  free-edge tensions like the interior's (mean 1) and 1.5 times higher.

For each it scores the tensions inferred

* on the exact geometry (the generator's network),
* from label images at 10, 25, 50 and 100 px per cell with the label front end
  (``junctions.graph.extract``), by default and with per-junction arcs (``arcs=True``),
* from label images at 25 px per cell with boundary jitter (``sim.imaging.warp_boundaries``,
  0.5 and 1 px r.m.s., correlation 3 px), and
* from skeleton images (``render_skeleton`` -> ``skeleton_graph``, chords and arcs) at 25
  and 50 px per cell, and
* for colonies, also with one prior mean per group (free edge / interior;
  ``forces.infer_grouped``) on the exact geometry and the arc front end at 25-100 px,

against the truth (Pearson r, Spearman, RMS difference over the truth's spread, junctions
matched by cell pair), over ``--seeds`` seeds, with the nullity of the rows (tension
patterns the balance cannot see). It prints a markdown table (median and [min, max] over
seeds) and writes ``benchmarks/results/forces_known.json``.

    OPENBLAS_NUM_THREADS=1 python scripts/forces_known_tension.py [--seeds 3] [--n 12]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress.io import skeleton_to_labels  # noqa: E402
from tissuestress.junctions import graph  # noqa: E402
from tissuestress.sim import imaging  # noqa: E402
from tissuestress.sim import known_tension as kt  # noqa: E402
from tissuestress.stress import forces  # noqa: E402

PX = (10, 25, 50, 100)
NOISE = (0.5, 1.0)
SKELETON_PX = (25, 50)
#: Mean free-edge tension of the second pair of colonies (interior tensions have mean 1).
FREE_EDGE_TENSION = 1.5
GROUPED = ", free-edge prior"


def tissues(n, n_colony, seed):
    """(tissue name, KnownTissue) for the four kinds of one seed."""
    out = []
    for curved in (False, True):
        kind = "curved" if curved else "straight"
        out.append((f"confluent {kind}", kt.known_tissue(n, seed, curved=curved)))
    col = kt.known_colony(n_colony, seed)
    out.insert(1, ("colony straight", col))
    out.append(("colony curved", kt.known_colony(n_colony, col.seed, curved=True,
                                                 max_attempts=1)))
    hi = kt.known_colony(n_colony, seed, boundary_tension=FREE_EDGE_TENSION)
    out.append(("colony straight, free edge 1.5", hi))
    out.append(("colony curved, free edge 1.5", kt.known_colony(
        n_colony, hi.seed, boundary_tension=FREE_EDGE_TENSION, curved=True, max_attempts=1)))
    return out


def scored(t, g, fr, edge_cells=None):
    """Score on the junctions with both ends balanced (all of them in a colony)."""
    net = forces.network(g)
    inner = net.balanced[np.asarray(g.edges)].all(axis=1)
    ec = g.edge_cells if edge_cells is None else edge_cells
    sc = kt.score(t, np.where(inner, fr.tension, np.nan), ec)
    return {**sc, "mu": fr.mu, "abic_edge": fr.abic_edge, "nullity": fr.nullity,
            "rank": fr.rank, "n_curved": int(np.sum(g.curved)) if g.curved is not None else 0}


def skeleton_cells(t, sk, px):
    """The skeleton graph's cell labels mapped to the rendered labels (majority overlap)."""
    own = skeleton_to_labels(sk)
    truth = kt.render_labels(t, px)
    key = own.astype(np.int64) * (truth.max() + 1) + truth
    cnt = np.bincount(key.ravel())
    best = np.zeros(own.max() + 1, np.int64)
    best_n = np.zeros(own.max() + 1, np.int64)
    for k in np.flatnonzero(cnt):
        o, tr = divmod(int(k), int(truth.max()) + 1)
        if o > 0 and tr > 0 and cnt[k] > best_n[o]:
            best[o], best_n[o] = tr, cnt[k]
    return best


def run_tissue(name, t, seed):
    """Every input of one tissue (rows of the JSON)."""
    colony = t.medium >= 0
    rows = []

    def add(inp, sc):
        rows.append({"tissue": name, "seed": int(seed), "input": inp, **sc})

    for grouped in (False, True) if colony else (False,):
        fr = (forces.infer_grouped if grouped else forces.infer)(t.network, warn=False)
        add("exact" + GROUPED * grouped, {**kt.score(t, fr.tension), "mu": fr.mu,
                                          "abic_edge": fr.abic_edge, "nullity": fr.nullity,
                                          "rank": fr.rank})
    for px in PX:
        lab = kt.render_labels(t, px)
        for arcs in (False, True):
            g = graph.extract(lab, free_edges=colony, arcs=arcs)
            add(f"labels {px} px{', arcs' if arcs else ''}",
                scored(t, g, forces.infer(g, warn=False)))
        if colony and px > 10:
            add(f"labels {px} px, arcs{GROUPED}", scored(t, g, forces.infer_grouped(
                g, warn=False)))
        if px == 25:
            for amp in NOISE:
                noisy = imaging.warp_boundaries(lab, amp, 3.0, seed=seed)
                for arcs in (False, True):
                    g = graph.extract(noisy, free_edges=colony, arcs=arcs)
                    add(f"labels 25 px, jitter {amp} px{', arcs' if arcs else ''}",
                        scored(t, g, forces.infer(g, warn=False)))
    for px in SKELETON_PX:
        sk = kt.render_skeleton(t, px)
        cells = skeleton_cells(t, sk, px)
        for arcs in (False, True):
            g = graph.skeleton_graph(sk, arcs=arcs, free_edges=colony)
            add(f"skeleton {px} px{', arcs' if arcs else ''}",
                scored(t, g, forces.infer(g, warn=False), cells[np.asarray(g.edge_cells)]))
    return rows


def _fmt(v, f=".3f"):
    v = np.asarray(v, float)
    if not np.isfinite(v).any():
        return "NaN"
    return (f"{np.nanmedian(v):{f}} [{np.nanmin(v):{f}}, {np.nanmax(v):{f}}]")


def table(rows):
    out = ["| tissue | input | r, median [min, max] | Spearman | rel. RMS | junctions scored | "
           "nullity |", "|---|---|---|---|---|---|---|"]
    names = list(dict.fromkeys(r["tissue"] for r in rows))
    inputs = list(dict.fromkeys(r["input"] for r in rows))
    for name in names:
        for inp in inputs:
            sel = [r for r in rows if r["tissue"] == name and r["input"] == inp]
            if not sel:
                continue
            out.append(f"| {name} | {inp} | {_fmt([x['r'] for x in sel])} | "
                       f"{np.nanmedian([x['spearman'] for x in sel]):.3f} | "
                       f"{np.nanmedian([x['rel_rms'] for x in sel]):.2f} | "
                       f"{int(np.median([x['n'] for x in sel]))} | "
                       f"{int(np.median([x['nullity'] for x in sel]))} |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--n", type=int, default=12, help="confluent: cells per side (even)")
    p.add_argument("--colony", type=int, default=150, help="colony: cells wanted")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "forces_known.json"))
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    t0 = time.process_time()
    rows = []
    for seed in range(a.seeds):
        for name, t in tissues(a.n, a.colony, seed):
            rows += run_tissue(name, t, seed)
            print(f"{name} seed {seed} done ({time.process_time() - t0:.0f} s CPU)", flush=True)
    tab = table(rows)
    print(tab)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"rows": rows, "table": tab, "n_side": a.n,
                               "colony_cells": a.colony, "seeds": a.seeds,
                               "cpu_s": time.process_time() - t0}, indent=1))
    tmp.replace(out)
    print(f"written {out}")


if __name__ == "__main__":
    main()
