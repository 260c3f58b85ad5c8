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

With ``--spreads`` it runs only the sweep of the tensions' spread instead (docs/forces.md,
"Tension spread and r"). For each ``t_spread`` (tensions uniform in ``1 +- t_spread``) and
each seed of ``--seed0 .. --seed0 + --seeds - 1`` it scores the four kinds (confluent and
colony, straight and curved)

* on the exact geometry, and for straight kinds also with Gaussian vertex noise of 0.1 px
  per coordinate at 25 px per cell (ABIC's mu, and almost no prior, mu 1e-4), and
* with their best label front end (``extract(arcs=True)``, plus ``forces.infer_grouped``
  on colonies) at the ``--spread-px`` scales: with ABIC's mu, scored on every junction and
  on those of at least 0.25 cell spacings only, and with mu fixed at 0.01.

Besides r it records the truth's standard deviation ``s`` and the RMS error ``e`` of the
tensions (both scaled to mean 1), the r ``s / sqrt(s^2 + e^2)`` of an error independent of
the truth, the regression slope of inferred on true tensions, and the fraction of tensions
the generator softened. Rows are merged into ``--out`` (default
``benchmarks/results/forces_known_spread.json``; rows of the same kind, spread, seed and
input are replaced), so that the sweep can be run in parts; each run redraws the figure
``--spread-figure`` (default docs/forces_spread.png) from all rows:

    OPENBLAS_NUM_THREADS=1 python scripts/forces_known_tension.py --spreads 0.1,0.2 \
        --spread-px 25,50 --seed0 10 --seeds 3
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import matplotlib
import numpy as np
from scipy.stats import kendalltau

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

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
#: The fixed mu of the spread sweep's second inference (ABIC's own choice varies with the
#: spread: about 0.1 at t_spread 0.1, 0.01 at 0.5).
SPREAD_MU = 0.01
#: Shortest junction (cell spacings) of the spread sweep's score on long junctions only.
SPREAD_LONG = 0.25
#: Vertex noise of the spread sweep's straight exact networks: SD per coordinate (px at
#: 25 px per cell; median displacement 0.12 px, about the label front end's 0.11 px).
SPREAD_VERTEX_NOISE = 0.1
#: Almost no prior (the least-squares limit) for the vertex-noise rows.
SPREAD_WEAK_MU = 1e-4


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


def scored(t, g, fr, edge_cells=None, min_length=0.0):
    """Score on the junctions with both ends balanced (all of them in a colony) and a chord
    of at least ``min_length`` px."""
    net = forces.network(g)
    inner = net.balanced[np.asarray(g.edges)].all(axis=1)
    if min_length > 0:
        inner &= net.length >= min_length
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


def spread_tissues(n, n_colony, seed, t_spread):
    """(kind, KnownTissue, or the generator's message if no draw balanced) for the four
    kinds of one seed at one spread of the tensions."""
    out = []
    for curved in (False, True):
        try:
            t = kt.known_tissue(n, seed, t_spread=t_spread, curved=curved)
        except RuntimeError as err:
            t = str(err)
        out.append((f"confluent {'curved' if curved else 'straight'}", t))
    try:
        col = kt.known_colony(n_colony, seed, t_spread=t_spread)
        cur = kt.known_colony(n_colony, col.seed, t_spread=t_spread, curved=True,
                              max_attempts=1)
    except RuntimeError as err:
        col = cur = str(err)
    out.insert(1, ("colony straight", col))
    out.append(("colony curved", cur))
    return out


def with_prediction(sc):
    """Score plus ``r_indep = s / sqrt(s^2 + e^2)``, the r of an error of RMS ``e`` (the
    score's ``rms``) independent of truths of standard deviation ``s`` (``sd_truth``), and
    the regression of the inferred tensions on the truth: ``slope`` k and the residual's
    standard deviation ``sigma`` (so that ``r = k s / sqrt(k^2 s^2 + sigma^2)``)."""
    s, e, r, si = sc["sd_truth"], sc["rms"], sc["r"], sc["sd_inferred"]
    return {**sc, "r_indep": float(s / np.hypot(s, e)), "slope": float(r * si / s),
            "sigma": float(si * np.sqrt(max(1.0 - r * r, 0.0)))}


def noisy_network(net, sd, seed):
    """A straight network with every vertex moved by N(0, sd^2) per coordinate (length
    units), chords and end tangents recomputed."""
    dv = np.random.default_rng(seed).normal(0.0, sd, net.vertices.shape)
    d = net.edge_vector + dv[net.edges[:, 1]] - dv[net.edges[:, 0]]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    return replace(net, vertices=net.vertices + dv, edge_vector=d,
                   end_tangents=np.stack([u, -u], axis=1))


def run_spread(name, t, seed, t_spread, pxs):
    """Rows of one tissue of the spread sweep: the exact geometry and the best label front
    end (arcs; one prior mean per group on a colony) at each scale of ``pxs``."""
    base = {"tissue": name, "seed": int(seed), "t_spread": float(t_spread)}
    if isinstance(t, str):
        return [{**base, "input": "generator", "error": t}]
    colony = t.medium >= 0
    infer = forces.infer_grouped if colony else forces.infer
    lng = np.hypot(*t.network.edge_vector.T)
    base.update(seed_used=int(t.seed), softened=float(np.mean(t.softened)),
                t_min=float(t.tension.min()), t_max=float(t.tension.max()),
                min_length=float(lng.min()), short=float(np.mean(lng < 0.25)))
    fr = infer(t.network, warn=False)
    rows = [{**base, "input": "exact", **with_prediction(kt.score(t, fr.tension)),
             "mu": fr.mu}]
    if not t.network.curved.any():  # a fixed geometric error, with ABIC and almost no prior
        noisy = noisy_network(t.network, SPREAD_VERTEX_NOISE / 25, seed)
        for mu in (None, SPREAD_WEAK_MU):
            fr = infer(noisy, mu=mu, warn=False)
            rows.append({**base, "input": f"exact, vertex noise {SPREAD_VERTEX_NOISE:g} px at "
                         f"25 px{'' if mu is None else f', mu {mu:g}'}",
                         **with_prediction(kt.score(t, fr.tension)), "mu": fr.mu})
    for px in pxs:
        g = graph.extract(kt.render_labels(t, px), free_edges=colony, arcs=True)
        inp = f"labels {px:g} px, arcs" + (GROUPED if colony else "")
        fr = infer(g, warn=False)
        rows.append({**base, "input": inp, **with_prediction(scored(t, g, fr))})
        rows.append({**base, "input": inp + f", junctions >= {SPREAD_LONG:g} cell",
                     **with_prediction(scored(t, g, fr, min_length=SPREAD_LONG * px))})
        rows.append({**base, "input": inp + f", mu {SPREAD_MU:g}", **with_prediction(
            scored(t, g, infer(g, mu=SPREAD_MU, warn=False)))})
    return rows


def _med(sel, key):
    v = [x.get(key, np.nan) for x in sel]
    return float(np.nanmedian(v)) if np.isfinite(v).any() else float("nan")


def spread_table(rows, ref_spread=0.3):
    """Markdown table of the spread sweep: per kind, input and spread the truth's SD s,
    r (median [min, max] over seeds), Spearman, relative RMS, RMS error e, the regression's
    slope k and residual SD sigma, ABIC's mu, the r predicted from this row's e and from
    the e at ``ref_spread`` (same kind and input), and the fraction of tensions softened
    (medians over seeds)."""
    out = ["| tissue | input | t_spread | s | r, median [min, max] | Spearman | rel. RMS | e | "
           f"k | σ | μ | s/√(s²+e²) | same, e at {ref_spread:g} | softened |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    ok = [r for r in rows if "error" not in r]
    for name in dict.fromkeys(r["tissue"] for r in rows):
        for inp in dict.fromkeys(r["input"] for r in ok):
            ref = [x for x in ok if x["tissue"] == name and x["input"] == inp
                   and abs(x["t_spread"] - ref_spread) < 1e-9]
            e0 = _med(ref, "rms") if ref else float("nan")
            for ts in sorted({r["t_spread"] for r in rows}):
                sel = [x for x in rows if x["tissue"] == name and x["t_spread"] == ts]
                bad = [x for x in sel if "error" in x]
                sel = [x for x in sel if x.get("input") == inp]
                if not sel:
                    if bad and inp == "exact":
                        out.append(f"| {name} | generator | {ts:g} | no balanced draw "
                                   f"({len(bad)} seeds) |" + " |" * 10)
                    continue
                s = _med(sel, "sd_truth")
                out.append(f"| {name} | {inp} | {ts:g} | {s:.3f} | "
                           f"{_fmt([x['r'] for x in sel])} | {_med(sel, 'spearman'):.3f} | "
                           f"{_med(sel, 'rel_rms'):.2f} | {_med(sel, 'rms'):.3f} | "
                           f"{_med(sel, 'slope'):.2f} | {_med(sel, 'sigma'):.3f} | "
                           f"{_med(sel, 'mu'):.2g} | "
                           f"{_med(sel, 'r_indep'):.3f} | {s / np.hypot(s, e0):.3f} | "
                           f"{100 * _med(sel, 'softened'):.1f} % |")
    return "\n".join(out)


def spread_trends(rows):
    """Kendall's tau (and its two-sided p-value) of r and of the RMS error e against the
    spread, over every seed's row of each kind and input: does r, does e rise with it?"""
    out = ["| tissue | input | τ(r, t_spread) | p | τ(e, t_spread) | p |",
           "|---|---|---|---|---|---|"]
    ok = [r for r in rows if "error" not in r and np.isfinite(r.get("r", np.nan))]
    trends = []
    for name in dict.fromkeys(r["tissue"] for r in ok):
        for inp in dict.fromkeys(r["input"] for r in ok):
            sel = [x for x in ok if x["tissue"] == name and x["input"] == inp]
            if len({x["t_spread"] for x in sel}) < 3 or inp == "exact" or not all(
                    np.isfinite(x["rms"]) for x in sel):
                continue
            ts = [x["t_spread"] for x in sel]
            tr, pr = kendalltau(ts, [x["r"] for x in sel])
            te, pe = kendalltau(ts, [x["rms"] for x in sel])
            trends.append({"tissue": name, "input": inp, "tau_r": float(tr), "p_r": float(pr),
                           "tau_e": float(te), "p_e": float(pe), "n": len(sel)})
            out.append(f"| {name} | {inp} | {tr:+.2f} | {pr:.2g} | {te:+.2f} | {pe:.2g} |")
    return trends, "\n".join(out)


def spread_figure(rows, path, ref_spread=0.3):
    """r against the truth's SD s for the four kinds (ABIC, best front end; each seed a dot,
    the median a line) at each scale, with the r of an error fixed at its ``ref_spread``
    value (``s / sqrt(s^2 + e^2)``, dashed) and the 0.9 floor."""
    ok = [r for r in rows if "error" not in r]
    names = list(dict.fromkeys(r["tissue"] for r in ok))
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.2), sharey=True)
    grid = np.linspace(0.03, 0.36, 100)
    for ax, name in zip(np.atleast_1d(axes), names, strict=True):
        inputs = [i for i in dict.fromkeys(r["input"] for r in ok if r["tissue"] == name)
                  if i.startswith("labels") and "mu" not in i and ">=" not in i]
        for k, inp in enumerate(inputs):
            sel = [x for x in ok if x["tissue"] == name and x["input"] == inp]
            spreads = sorted({x["t_spread"] for x in sel})
            s = [_med([x for x in sel if x["t_spread"] == ts], "sd_truth") for ts in spreads]
            r = [_med([x for x in sel if x["t_spread"] == ts], "r") for ts in spreads]
            ax.plot([x["sd_truth"] for x in sel], [x["r"] for x in sel], ".", color=f"C{k}",
                    alpha=0.4)
            ax.plot(s, r, "-o", color=f"C{k}", label=inp.split(",")[0].replace("labels ", ""))
            e0 = _med([x for x in sel if abs(x["t_spread"] - ref_spread) < 1e-9], "rms")
            ax.plot(grid, grid / np.hypot(grid, e0), "--", color=f"C{k}", lw=1)
        ax.axhline(0.9, color="0.5", lw=0.8)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("s, SD of the true tensions (mean 1)")
        ax.set_ylim(0.4, 1.0)
    np.atleast_1d(axes)[0].set_ylabel("Pearson r")
    np.atleast_1d(axes)[0].legend(fontsize=8, loc="lower right",
                                  title=f"dashed: e fixed at t_spread {ref_spread:g}",
                                  title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sweep(a):
    """The spread sweep (``--spreads``): run, merge into ``--out``, print the table."""
    spreads = [float(x) for x in a.spreads.split(",")]
    pxs = [float(x) for x in a.spread_px.split(",")]
    if any(not 0 < x < 1 for x in spreads) or any(x <= 0 for x in pxs):
        raise SystemExit("--spreads must be in (0, 1) and --spread-px positive")
    out = Path(a.out or ROOT / "benchmarks" / "results" / "forces_known_spread.json")
    old = json.loads(out.read_text()) if out.exists() else {"rows": [], "cpu_s": {}}
    if old["rows"] and (old.get("n_side"), old.get("colony_cells")) != (a.n, a.colony):
        sys.exit(f"{out} holds rows of --n {old.get('n_side')} --colony "
                 f"{old.get('colony_cells')}; this run's --n {a.n} --colony {a.colony} would "
                 f"mix tissue sizes: give --out another file")
    t0 = time.process_time()
    rows = []
    for ts in spreads:
        for seed in range(a.seed0, a.seed0 + a.seeds):
            t1 = time.process_time()
            for name, t in spread_tissues(a.n, a.colony, seed, ts):
                rows += run_spread(name, t, seed, ts, pxs)
            print(f"t_spread {ts:g} seed {seed} done ({time.process_time() - t1:.0f} s CPU)",
                  flush=True)
    key = {(r["tissue"], r["seed"], r["t_spread"], r["input"]) for r in rows}
    new = [r for r in old["rows"] if (r["tissue"], r["seed"], r["t_spread"], r["input"])
           not in key and not (r["input"] == "generator" and r["t_spread"] in spreads
                               and r["seed"] in range(a.seed0, a.seed0 + a.seeds))] + rows
    cpu = {**old.get("cpu_s", {}), ",".join(f"{x:g}" for x in spreads):
           time.process_time() - t0}
    tab = spread_table(new)
    trends, trend_tab = spread_trends(new)
    print(tab)
    print(trend_tab)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"rows": new, "table": tab, "trends": trends,
                               "trend_table": trend_tab, "n_side": a.n,
                               "colony_cells": a.colony, "cpu_s": cpu}, indent=1))
    tmp.replace(out)
    print(f"written {out}")
    if a.spread_figure:
        spread_figure(new, a.spread_figure)
        print(f"written {a.spread_figure}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--n", type=int, default=12, help="confluent: cells per side (even)")
    p.add_argument("--colony", type=int, default=150, help="colony: cells wanted")
    p.add_argument("--seed0", type=int, default=0, help="first seed")
    p.add_argument("--spreads", default=None,
                   help="comma-separated t_spread values: run only the spread sweep")
    p.add_argument("--spread-px", default="25,50",
                   help="px per cell of the spread sweep (comma-separated)")
    p.add_argument("--spread-figure", default=str(ROOT / "docs" / "forces_spread.png"),
                   help="figure of the spread sweep ('' for none)")
    p.add_argument("--out", default=None, help="JSON written (default "
                   "benchmarks/results/forces_known.json, forces_known_spread.json with "
                   "--spreads)")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    if a.spreads:
        return sweep(a)
    t0 = time.process_time()
    rows = []
    for seed in range(a.seed0, a.seed0 + a.seeds):
        for name, t in tissues(a.n, a.colony, seed):
            rows += run_tissue(name, t, seed)
            print(f"{name} seed {seed} done ({time.process_time() - t0:.0f} s CPU)", flush=True)
    tab = table(rows)
    print(tab)
    out = Path(a.out or ROOT / "benchmarks" / "results" / "forces_known.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"rows": rows, "table": tab, "n_side": a.n,
                               "colony_cells": a.colony, "seeds": a.seeds,
                               "cpu_s": time.process_time() - t0}, indent=1))
    tmp.replace(out)
    print(f"written {out}")


if __name__ == "__main__":
    main()
