"""Force inference against known tensions: the table of docs/forces.md.

For straight and curved (Young-Laplace) periodic tissues of 36 cells in exact force balance
(tissuestress.sim.known_tension, five seeds each, tensions uniform in [0.7, 1.3], target
areas within +-20 %), it scores the tensions inferred

* on the exact geometry (``known_tissue(...).network``), and
* from label images at 10, 25, 50 and 100 px per cell (``render_labels``, then
  ``junctions.graph.extract`` with its defaults and ``stress.forces.infer``),

against the truth (Pearson r, Spearman, RMS difference over the truth's spread, junctions
matched by cell pair). It prints a markdown table and writes
``benchmarks/results/forces_known.json``.

    python scripts/forces_known_tension.py [--seeds 5] [--n 6]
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

from tissuestress.junctions import graph  # noqa: E402
from tissuestress.sim import known_tension as kt  # noqa: E402
from tissuestress.stress import forces  # noqa: E402

PX = (10, 25, 50, 100)


def run(n, seeds):
    rows = []
    for curved in (False, True):
        for seed in range(seeds):
            t = kt.known_tissue(n, seed, curved=curved)
            fr = forces.infer(t.network, warn=False)
            rows.append({"kind": "curved" if curved else "straight", "seed": t.seed,
                         "input": "exact", "abic_edge": fr.abic_edge, "mu": fr.mu,
                         **kt.score(t, fr.tension)})
            for px in PX:
                lab = kt.render_labels(t, px)
                g = graph.extract(lab)
                fr = forces.infer(g, warn=False)
                rows.append({"kind": "curved" if curved else "straight", "seed": t.seed,
                             "input": f"labels {px} px/cell", "abic_edge": fr.abic_edge,
                             "mu": fr.mu, "n_curved": int(g.curved.sum()),
                             **kt.score(t, fr.tension, g.edge_cells)})
            print(f"{rows[-1]['kind']} seed {t.seed} done", flush=True)
    return rows


def table(rows):
    out = ["| tissue | input | median r | worst r | median Spearman | median rel. RMS |",
           "|---|---|---|---|---|---|"]
    for kind in ("straight", "curved"):
        for inp in ["exact"] + [f"labels {px} px/cell" for px in PX]:
            sel = [r for r in rows if r["kind"] == kind and r["input"] == inp]
            r = np.array([x["r"] for x in sel])
            out.append(f"| {kind} | {inp} | {np.nanmedian(r):.3f} | {np.nanmin(r):.3f} | "
                       f"{np.nanmedian([x['spearman'] for x in sel]):.3f} | "
                       f"{np.nanmedian([x['rel_rms'] for x in sel]):.2f} |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--n", type=int, default=6, help="cells per side (even)")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "forces_known.json"))
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    t0 = time.process_time()
    rows = run(a.n, a.seeds)
    tab = table(rows)
    print(tab)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"rows": rows, "table": tab, "n_cells": a.n * a.n,
                                       "cpu_s": time.process_time() - t0}, indent=1))
    print(f"written {a.out}")


if __name__ == "__main__":
    main()
