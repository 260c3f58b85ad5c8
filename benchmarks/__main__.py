"""Speed against error, stage by stage: ``python -m benchmarks`` writes docs/performance.md.

Run from the repository root::

    python -m benchmarks            # every stage, about 5 CPU minutes on 2 shared cores
    python -m benchmarks --quick    # smaller cases (a smoke run, ~2 minutes)
    python -m benchmarks --stages graph inference
    python -m benchmarks --from-results   # rewrite the page from the last results

The peers (skan, laptrack) come with ``pip install -e ".[bench]"``; a peer that does not
import is left out of the tables.

Each stage is measured on data whose answer is known, its cost and its error side by side:

* **graphs**: Voronoi tissues rendered at 8-40 pixels per cell (``tests/_helpers.py``);
  CPU ms per frame of ``graph.edge_table`` against the median relative length error and the
  median angle error of the matched edges. Peer: skan (``find_boundaries`` + ``Skeleton`` +
  ``summarize``) on the same frames, time only (its branches are not cell-cell edges);
* **inference**: the sample movie (simulated shear with its true stress), its first 10, 20,
  40 and all 76 frames: CPU ms of ``inference.infer`` (defaults: 200 bootstraps, 999
  surrogates) against the error of l* (distance to the stress-based l* of the whole movie) and
  the p-value;
* **forces**: force-balanced vertex-model networks with known tensions at 20 px per cell and
  0-1 px of vertex noise (``tests/_force_networks.py``), label images of balanced 150-cell
  colonies with a free edge, straight and curved, at 10-100 px per cell
  (``sim.known_tension``; graph extraction included), and rendered Voronoi frames
  (``scripts/forces_sim_report.py``): CPU ms of ``forces.infer`` against the Pearson r of the
  tensions. The published Bayesian force inference is not a package here: not measured;
* **tracking**: rendered shear movies with scrambled label ids (``scripts/tracking_accuracy.py``):
  CPU ms per frame of ``tracking.track`` against T1 recall and against the fraction of true
  cell links kept (the same cell in consecutive frames has one track id). Peer: laptrack
  (centroid linking, the same link score), when it imports;
* **simulator**: quasi-static shear at several FIRE force tolerances (``benchmarks/bench_sim.py``):
  µs per FIRE iteration against the stress error relative to the tightest tolerance.

Times are CPU seconds of this process (``time.process_time``) on a shared machine: upper
bounds. Writes ``benchmarks/results/performance.json``, ``docs/performance.md`` and
``docs/performance.png``; the whole-movie table comes from ``benchmarks/bench_pipeline.py``
(``benchmarks/results/pipeline.json``) when it has been run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "scripts", ROOT / "benchmarks", ROOT / "tests"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import bench_pipeline  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

from tests._helpers import angle_error, match_edges, render_voronoi  # noqa: E402
from tissuestress import __version__, io, sim  # noqa: E402
from tissuestress.junctions import graph, tracking  # noqa: E402
from tissuestress.stress import inference  # noqa: E402
from tissuestress.stress.significance import wilson_interval  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "performance.json"
DOC = ROOT / "docs" / "performance.md"
FIG = ROOT / "docs" / "performance.png"
STAGES = ("graph", "inference", "forces", "tracking", "simulator")


def best_cpu(fn, repeats: int):
    """Least CPU seconds of ``fn()`` over ``repeats`` calls, and its last result."""
    best, out = np.inf, None
    for _ in range(max(1, repeats)):
        c = time.process_time()
        out = fn()
        best = min(best, time.process_time() - c)
    return best, out


def stage_graph(quick: bool) -> list[dict]:
    """Junction graphs at 8-40 px per cell: ms per frame vs length and angle errors; skan."""
    rows = []
    seeds = (0,) if quick else (0, 1)
    for px in (8, 10, 20, 40):
        n_cells = 200 if px <= 20 else 100
        Rs = [render_voronoi(n_cells, px, seed=s) for s in seeds]
        graph.edge_table(Rs[0].labels)  # compiled / loaded before timing
        rel, ang, ms = [], [], []
        for R in Rs:
            t, table = best_cpu(lambda R=R: graph.edge_table(R.labels), 2 if quick else 3)
            m = match_edges(R, table, min_length=2.0)
            f = m["found"]
            rel.append(np.median(np.abs(m["length"][f] / m["true_length"][f] - 1)))
            l5 = f & (m["true_length"] >= 5)
            ang.append(np.median(angle_error(m["angle"][l5], m["true_angle"][l5])))
            ms.append(1e3 * t)
        rows.append({"tool": "tissuestress", "px_per_cell": px, "cells": n_cells,
                     "image": "x".join(map(str, Rs[0].labels.shape)),
                     "ms_per_frame": float(np.mean(ms)), "rel_length_error": float(np.mean(rel)),
                     "angle_error_deg": float(np.mean(ang))})
        rows.extend(_skan_row(Rs[0], px, n_cells))
    return rows


def _skan_row(R, px, n_cells) -> list[dict]:
    """skan's skeleton analysis of the same frame (time only), or nothing without skan."""
    try:
        import skan
        from skimage.segmentation import find_boundaries
    except ImportError:
        return []

    def run():
        return skan.summarize(skan.Skeleton(find_boundaries(R.labels)), separator="_")

    run()  # compile skan's numba code
    t, _ = best_cpu(run, 2)
    return [{"tool": f"skan {skan.__version__}", "px_per_cell": px, "cells": n_cells,
             "image": "x".join(map(str, R.labels.shape)), "ms_per_frame": 1e3 * t,
             "rel_length_error": np.nan, "angle_error_deg": np.nan}]


def stage_inference(quick: bool) -> list[dict]:
    """infer on the first T frames of the sample movie: ms vs l* error and p."""
    movie = io.read_frames(ROOT / "sample_data" / "movie.tif")
    stress = io.read_stress(ROOT / "sample_data" / "stress.csv")
    table = graph.edge_table(movie)
    sig = stress.drop(columns=["gamma"], errors="ignore")
    ref = inference.infer(table, stress=sig, n_boot=0, n_surrogates=0)
    l_true = float(ref.stress["sigma_xy"].l_star)  # the l whose C(l) follows the stress best
    rows = []
    for T in ((20, 76) if quick else (10, 20, 40, 76)):
        sub = table[table["frame"] < T]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t, res = best_cpu(lambda sub=sub: inference.infer(sub), 1 if quick else 2)
        lo, hi = res.l_star_interval
        rows.append({"frames": T, "edges_per_frame": float(len(sub) / T), "ms": 1e3 * t,
                     "l_star": res.l_star, "l_star_stress": l_true,
                     "l_star_error": abs(res.l_star - l_true), "l_star_ci_width": hi - lo,
                     "p_value": res.p_value})
    return rows


def stage_forces(quick: bool) -> list[dict]:
    """Force inference where tensions are known: ms per network vs tension r.

    Balanced vertex-model networks (``tests/_force_networks.py``: fixed random tensions and
    area elasticity relaxed to round-off, 36 cells) at 20 px per cell with Gaussian vertex
    noise of s pixels (a segmentation error); and, for contrast, rendered Voronoi frames,
    whose model tensions are not balanced at the vertices (r near 0, docs/forces.md).
    """
    from _force_networks import balanced_periodic

    from tissuestress.stress import forces

    rows = []
    nets = []
    for seed in range(3, 16):  # seeds whose relaxation converges to round-off, in order
        topo, r, T, _, res = balanced_periodic(6, seed, t_spread=0.2, a_spread=0.2, jitter=0.2)
        if res <= 1e-9:
            nets.append((topo, r, T / T.mean(), np.random.default_rng(seed)))
        if len(nets) == (2 if quick else 4):
            break
    for s in (0.0, 0.25, 0.5, 1.0):
        rs, ms = [], []
        for topo, r, tn, rng in nets:
            net = topo.network(r + rng.standard_normal(r.shape) * s / 20.0)
            t, fr = best_cpu(lambda net=net: forces.infer(net, merge_length=0, warn=False), 2)
            rs.append(np.corrcoef(fr.tension, tn)[0, 1])
            ms.append(1e3 * t)
        rows.append({"tool": "tissuestress", "case": f"balanced, noise {s:g} px",
                     "noise_px": s, "cells": 36, "networks": len(nets),
                     "ms_per_frame": float(np.mean(ms)), "tension_r": float(np.mean(rs))})
    rows += _known_tension_rows(quick)
    if not quick:
        import forces_sim_report as fsr

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out, _ = fsr.run_movie(n=200, p0=3.75, seed=101, gamma_max=0.2, dgamma=0.01,
                                   every=4, px=20)
        rows.append({"tool": "tissuestress", "case": "Voronoi render, 20 px/cell",
                     "noise_px": np.nan, "cells": out["n_cells"], "networks": out["n_frames"],
                     "ms_per_frame": out["cpu_per_frame_ms"]["forces_image"],
                     "tension_r": out["tension_image_pearson"]})
    return rows


def _known_tension_rows(quick: bool) -> list[dict]:
    """Label images of balanced colonies with prescribed tensions (``sim.known_tension``,
    150 cells, straight and curved junctions, a free edge against the medium): graph
    extraction with free edges plus force inference, ms per image against tension r (the
    defaults; ``scripts/forces_known_tension.py`` has the other front ends)."""
    import forces_known_tension as fkt

    from tissuestress.junctions import graph
    from tissuestress.sim import known_tension as kt
    from tissuestress.stress import forces

    rows = []
    straight = kt.known_colony(150, 0)
    for name, t in (("straight", straight),
                    ("curved", kt.known_colony(150, straight.seed, curved=True, max_attempts=1))):
        for px in (10, 25) if quick else (10, 25, 50, 100):
            lab = kt.render_labels(t, px)

            def run(lab=lab):
                g = graph.extract(lab, free_edges=True)
                return g, forces.infer(g, warn=False)

            sec, (g, fr) = best_cpu(run, 2)
            rows.append({"tool": "tissuestress", "case": f"colony {name}, labels {px} px/cell",
                         "noise_px": np.nan, "px_per_cell": px, "cells": int(t.pressure.size) - int(t.medium >= 0),
                         "networks": 1, "ms_per_frame": 1e3 * sec,
                         "tension_r": fkt.scored(t, g, fr)["r"]})
    return rows


def stage_tracking(quick: bool) -> list[dict]:
    """Tracking of scrambled-id renders: ms per frame vs T1 recall and link recall; laptrack."""
    import tracking_accuracy as ta

    a = ta.parse_args(["--n-cells", "100" if quick else "200", "--gamma-max",
                       "0.3" if quick else "0.6", "--dgamma", "2e-3", "--every", "5"])
    with tempfile.TemporaryDirectory(prefix="ts_perf_") as tmp:
        pos, steps = ta.shear_run(a, Path(tmp))
    idx = np.arange(0, len(steps), a.every)
    box = (float(np.sqrt(a.n_cells)),) * 2
    states = [sim.State(pos[k], box, float(steps["gamma"].iloc[k])) for k in idx]
    rows = []
    for px in ((12,) if quick else (8, 12, 20)):
        truth_t1 = sim.simulated_t1(states, px)
        rng = np.random.default_rng(1000 + px)
        movie = sim.render_movie(states, px, jitter=0.5, seed=rng)
        scr, truth = sim.scrambled_ids(movie, rng)
        t, (tr, pairs) = best_cpu(lambda scr=scr: _track(scr), 1)
        det = tracking.t1_events(tr, pairs=pairs)
        h, w = movie.shape[1:]
        sc = ta.score(sim.t1_in_true_ids(det, tr, truth), truth_t1, set(), h, w, px, 0.5, 2, 10,
                      t, a)[-1]
        tk = tr.tracks
        links = _link_recall(tk["frame"].to_numpy(), tk["label"].to_numpy(),
                             tk["id"].to_numpy(), truth, tk["index"].to_numpy())
        rows.append({"tool": "tissuestress", "px_per_cell": px, "frames": len(states),
                     "cells": a.n_cells, "ms_per_frame": 1e3 * t / len(states),
                     "t1_recall": sc["recall"], "t1_precision": sc["precision"],
                     "n_true_t1": sc["n_true"], "n_detected_t1": sc["n_detected"],
                     "t1_recall_ci": _with_interval(sc["recall"], sc["n_true"]),
                     "t1_precision_ci": _with_interval(sc["precision"], sc["n_detected"]),
                     "link_recall": links})
        rows.extend(_laptrack_row(scr, truth, px, a.n_cells))
    return rows


def _with_interval(p: float, n: int) -> str:
    """``p`` with its 95 % Wilson interval over ``n`` trials, as the table shows it."""
    if not n or not np.isfinite(p):
        return "–"
    lo, hi = wilson_interval(p * n, n)
    return f"{p:.2f} [{float(lo):.2f}, {float(hi):.2f}]"


def _track(movie):
    tr = tracking.track(movie)
    return tr, tracking.neighbour_pairs(tr)


def _link_recall(frame_index, labels, ids, truth, index=None) -> float:
    """Fraction of true cells present in consecutive frames that keep one track id."""
    index = frame_index if index is None else index
    true = np.array([truth[i][lab] for i, lab in zip(index, labels, strict=True)])
    df = pd.DataFrame({"t": index, "true": true, "id": ids})
    # a cell cut by the image border is several pieces: only cells seen whole count
    df = df[~df.duplicated(["t", "true"], keep=False) & (df["true"] > 0)]
    nxt = df.assign(t=df["t"] - 1)
    m = df.merge(nxt, on=["t", "true"], suffixes=("", "_next"))
    return float((m["id"] == m["id_next"]).mean()) if len(m) else float("nan")


def _laptrack_row(movie, truth, px, n_cells) -> list[dict]:
    """laptrack's centroid linking of the same movie: ms per frame and link recall."""
    try:
        import laptrack
        from laptrack import LapTrack
    except ImportError:
        return []
    from scipy import ndimage

    def run():
        parts = []
        for t, f in enumerate(movie):
            lab = np.unique(f[f > 0])
            cy, cx = np.array(ndimage.center_of_mass(np.ones_like(f), f, lab)).T
            parts.append(pd.DataFrame({"frame": t, "label": lab, "y": cy, "x": cx}))
        df = pd.concat(parts, ignore_index=True)
        lt = LapTrack(cutoff=(0.6 * px) ** 2, splitting_cutoff=False, merging_cutoff=False,
                      gap_closing_cutoff=False)
        track_df, _, _ = lt.predict_dataframe(df, ["y", "x"], only_coordinate_cols=False)
        return track_df

    t, tdf = best_cpu(run, 1)
    links = _link_recall(tdf["frame"].to_numpy(), tdf["label"].to_numpy(),
                         tdf["track_id"].to_numpy(), truth)
    return [{"tool": f"laptrack {laptrack.__version__}", "px_per_cell": px,
             "frames": len(movie), "cells": n_cells, "ms_per_frame": 1e3 * t / len(movie),
             "t1_recall": np.nan, "t1_precision": np.nan, "n_true_t1": np.nan,
             "link_recall": links}]


def stage_simulator(quick: bool) -> list[dict]:
    """FIRE at several force tolerances: µs per iteration vs stress error."""
    import bench_sim

    tols = (1e-6, 1e-8, 1e-10, 1e-12) if quick else (1e-6, 1e-8, 1e-10, 1e-12, 1e-14)
    n, gamma, dg = (64, 0.1, 2e-3) if quick else (100, 0.3, 2e-3)
    out = bench_sim.bench_grid(n, gamma, 3.7, f_tols=tols, dgammas=(dg,))
    n_steps = int(round(gamma / dg))
    rows = []
    for r in out["rows"]:
        iters = r["mean_iter"] * n_steps
        rows.append({"cells": n, "f_tol": r["f_tol"], "us_per_iteration": 1e6 * r["cpu_s"] / iters,
                     "mean_iterations_per_step": r["mean_iter"], "cpu_s": r["cpu_s"],
                     "rms_sigma_error": r["rms_sigma_on_grid"],
                     "t1_minus_reference": r["t1_minus_ref"]})
    return rows


# ----------------------------------------------------------------------------- report


def figure(res: dict, path: Path) -> None:
    """Cost against error, one panel per stage (log cost axis); peers as open markers."""
    panels = [
        ("graph", "ms_per_frame", "rel_length_error", "ms per frame", "median rel. length error",
         "px_per_cell", "{:g} px"),
        ("inference", "ms", "l_star_error", "ms per movie", "|l* - l*_σ|", "frames", "{:d} fr"),
        ("forces", "ms_per_frame", "tension_r", "ms per network", "tension r (higher is better)",
         "noise_px", "{:g} px"),
        ("tracking", "ms_per_frame", "link_recall", "ms per frame",
         "links kept, T1 recall (higher is better)", "px_per_cell", "{:g} px"),
        ("simulator", "us_per_iteration", "rms_sigma_error", "µs per FIRE iteration",
         "rms σ_xy error", "f_tol", "{:.0e}"),
    ]
    panels = [p for p in panels if res.get(p[0])]
    if not panels:
        return
    fig, axes = plt.subplots(1, len(panels), figsize=(3.3 * len(panels), 3.2),
                             layout="constrained", squeeze=False)
    for ax, (stage, xc, yc, xl, yl, lab, fmt) in zip(axes[0], panels, strict=True):
        df = pd.DataFrame(res[stage])
        if stage == "forces" and "noise_px" in df:  # colony images and Voronoi renders apart
            case = df["case"].astype(str)
            vor = df[case.str.startswith("Voronoi")]
            for k, kind in enumerate(("straight", "curved")):
                col = df[case.str.startswith(f"colony {kind}")]
                ax.plot(col[xc], col[yc], "s-" if k == 0 else "D-", color=f"C{k + 1}",
                        label=f"colony labels, {kind}")
                for x, yy, v in zip(col[xc], col[yc], col["px_per_cell"], strict=True):
                    ax.annotate(f"{v:g} px/cell", (x, yy), fontsize=6, xytext=(3, -8),
                                textcoords="offset points")
            df = df[np.isfinite(df["noise_px"].to_numpy(float))]
            ax.plot(vor[xc], vor[yc], "kx", label="Voronoi renders (unbalanced)")
        if stage == "tracking" and "t1_recall" in df:  # T1 recall: ours only, labelled
            own = df[df["tool"] == "tissuestress"]
            rec = own["t1_recall"].to_numpy(float)
            n = own["n_true_t1"].to_numpy(float)
            lo, hi = wilson_interval(rec * n, n)
            ax.errorbar(own[xc], rec, yerr=[rec - lo, hi - rec], fmt="^-", color="C2",
                        capsize=2, label="T1 recall (95 % CI)")
            for x, yy, v in zip(own[xc], own["t1_recall"], own[lab], strict=True):
                ax.annotate(fmt.format(v), (x, yy), fontsize=7, xytext=(3, -9),
                            textcoords="offset points")
            lab = None
        tools = df["tool"].unique() if "tool" in df else ["tissuestress"]
        for tool in tools:
            d = df[df["tool"] == tool] if "tool" in df else df
            own = tool == "tissuestress"
            y = d[yc].to_numpy(float)
            if not np.isfinite(y).any():  # a peer measured for time only
                for x in d[xc]:
                    ax.axvline(x, color="0.6", ls=":", lw=1)
                ax.plot([], [], color="0.6", ls=":", label=f"{tool} (time only)")
                continue
            ax.plot(d[xc], y, "o-" if own else "s--", mfc=None if own else "none",
                    label=tool if stage != "tracking" else f"{tool}: links kept")
            if own and lab is not None:
                for x, yy, v in zip(d[xc], y, d[lab], strict=True):
                    ax.annotate(fmt.format(v), (x, yy), fontsize=7, xytext=(3, 3),
                                textcoords="offset points")
        x = df[xc].to_numpy(float)
        if np.nanmax(x) > 20 * np.nanmin(x):  # log only where the costs span decades
            ax.set_xscale("log")
        yv = df[yc].to_numpy(float)
        yv = yv[np.isfinite(yv) & (yv > 0)]
        if stage in ("graph", "simulator") and yv.size and yv.max() > 20 * yv.min():
            ax.set_yscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(stage)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _md(df: pd.DataFrame, cols: dict) -> list[str]:
    """A markdown table of ``df``'s columns ``cols`` (name -> (header, format))."""
    heads = [h for h, _ in cols.values()]
    out = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for _, r in df.iterrows():
        cells = []
        for c, (_, f) in cols.items():
            v = r.get(c)
            cells.append("–" if v is None or (isinstance(v, float) and not np.isfinite(v))
                         else f.format(v))
        out.append("| " + " | ".join(cells) + " |")
    return out


#: The whole-movie results: (label, file) in the order they are shown.
PIPELINE_RUNS = (("before", "pipeline_before.json"),
                 ("before the second process", "pipeline_before_speed.json"),
                 ("now", "pipeline.json"))
#: The movies of bench_pipeline.py, as the tables name them.
PIPELINE_MOVIES = (("wt3", "WT3"), ("sim1024", "sim 100×1024²"))


def _pipeline_runs() -> dict:
    base = ROOT / "benchmarks" / "results"
    runs = {k: base / f for k, f in PIPELINE_RUNS}
    return {k: json.loads(p.read_text()) for k, p in runs.items() if p.exists()}


def _wc(r: dict | None) -> str:
    """``wall (CPU; main process's CPU)`` seconds of one command, ``–`` when not run."""
    if not r:
        return "–"
    main = r.get("cpu_main_s")
    own = f"; main {main:.2f}" if main is not None and r.get("cpu_children_s") else ""
    return f"{r['wall_s']:.2f} ({r['cpu_s']:.2f}{own})"


def _ratio(r: dict | None, g: dict) -> str:
    return "–" if not r else f"{r['wall_s'] / g['wall_s']:.2f} ({r['cpu_s'] / g['cpu_s']:.2f})"


def _movie_row(label: str, w: dict) -> str:
    """One row of the whole-movie table: a movie of one run."""
    g, i, f = w["graph"], w["infer"], w.get("infer_forces")
    serial = w.get("infer_serial")
    rss = f"{i['peak_rss_mb']:.0f}"
    if i.get("peak_rss_children_mb"):
        rss += f" ({i['peak_rss_children_mb']:.0f})"
    load = i.get("load_1min")
    return (f"| {label} | {_wc(g)} | {_wc(i)} | {_ratio(i, g)} | {_ratio(serial, g)} | "
            f"{_wc(f)} | {_ratio(f, g)} | {rss} | {'–' if load is None else f'{load:.1f}'} |")


def _pipeline_lines() -> list[str]:
    """The whole-movie tables of bench_pipeline.py (before / now when both were run)."""
    runs = _pipeline_runs()
    if not runs:
        return ["Not measured in this run: `python benchmarks/bench_pipeline.py` makes it."]
    lines = ["Seconds wall (CPU: the process and the worker processes it forked; main: the "
             "process alone, the critical path when the second core is free); ratios to "
             "`graph` on the same movie in the same run; *serial* is `infer` with its second "
             "process off (`TISSUESTRESS_FORK=0`). Peak RSS of the process (of its largest "
             "worker: a forked worker shares its parent's pages until it writes them).", "",
             "| run, movie | graph | infer | infer / graph | serial / graph | infer --forces "
             "| forces / graph | peak RSS infer MB (worker) | load |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k, r in runs.items():
        for key, name in PIPELINE_MOVIES:
            if r.get(key):
                lines.append(_movie_row(f"{k} ({r['machine']['date']}), {name}", r[key]))
    lines += ["", "| run | cold start wall (CPU) | of which workers CPU | warm wall (CPU) |",
              "|---|---|---|---|"]
    for k, r in runs.items():
        c = r["cold_start"]
        lines.append(f"| {k} | {_wc(c['cold'])} | {c['cold'].get('cpu_children_s', 0):.2f} | "
                     f"{_wc(c['warm'])} |")
    lines += ["", "The cold start is `tissuestress infer sample_data/ -o OUT` from a fresh copy "
              "of the package with empty Python and numba caches; the CPU of the background "
              "compiling process is in it when the command had reaped it at exit (it has, "
              "when it finished first). Wall times on this shared machine depend on the load "
              "(last column).",
              "", "Stage CPU seconds inside one `infer` on WT3 (the pipeline's own timings "
              "on the process's CPU clock, `bench_pipeline.py` `stages_cpu`; tracking's in "
              "its worker processes when forked, beside the main process's wait for them; "
              "the rest of a command is imports, figures, the HTML report and writing):", "",
              "| run | graph | track | wait for tracking (wall) | infer (R map, bootstraps, "
              "significance) | stress map | total | with --forces: graph stage (+ wait for "
              "the forces, wall) |",
              "|---|---|---|---|---|---|---|---|"]
    for k, r in runs.items():
        st, sf = ((r.get("wt3") or {}).get(n) for n in ("stages_cpu", "stages_cpu_forces"))
        wait = (((r.get("wt3") or {}).get("infer") or {}).get("stages") or {}).get(
            "track_wait_s")
        if st:
            lines.append(f"| {k} | {st['graph_s']:.2f} | {st.get('track_s', 0):.2f} | "
                         f"{'–' if wait is None else f'{wait:.2f}'} | "
                         f"{st['infer_s']:.2f} | {st.get('map_s', 0):.2f} | "
                         f"{st['total_s']:.2f} | {_forces_stage(sf, r.get('wt3'))} |")
    lines += ["", "Until commit 2c5789b (2026-12-24 04:47 UTC) the force inference ran frame "
              "by frame inside the graph stage (its column is graph + forces); since then it "
              "runs in forked processes (two on an untracked movie such as WT3, one on a "
              "tracked movie) while the graphs are extracted and the movie inferred "
              "(`workflow.frameforces`), and the main process waits only for what is left "
              "(the figure in brackets)."]
    lines += _floor_lines(runs.get("now"))
    lines += _cold_lines(runs)
    lines += _memory_lines(runs.get("now"))
    return lines


def _forces_stage(sf: dict | None, movie: dict | None) -> str:
    """The graph stage of ``infer --forces`` (CPU s), with the main process's wait for the
    forces (wall s, from the run's own timings)."""
    if not sf:
        return "–"
    wait = (((movie or {}).get("infer_forces") or {}).get("stages") or {}).get("forces_wait_s")
    return f"{sf['graph_s']:.2f}" + ("" if wait is None else f" (+{wait:.2f})")


def _memory_lines(r: dict | None) -> list[str]:
    """Where the peak memory goes: the imports by library, then the data per stage."""
    libs, mem = (r or {}).get("import_libraries"), (r or {}).get("memory_wt3")
    out = []
    if libs and "error" not in libs:
        out += ["", "### Memory", "", "Resident MB each library adds to a new process, "
                "imported in this order (`bench_pipeline.py` `import_libraries`; a library's "
                "dependencies count in the first that loads them):", "",
                "| import | MB | CPU s |", "|---|---|---|"]
        out += [f"| {k} | {v['rss_mb']:.0f} | {v['cpu_s']:.2f} |" for k, v in libs.items()]
        out.append(f"| total | {sum(v['rss_mb'] for v in libs.values()):.0f} | "
                   f"{sum(v['cpu_s'] for v in libs.values()):.2f} |")
    if mem and "error" not in mem:
        out += ["", "One `infer` of WT3 in one process (the serial path), stage by stage "
                "(`memory_wt3`): the memory the package's data holds at the end of each "
                "stage and its peak during it (`tracemalloc`: numpy arrays and Python "
                "objects), and the resident size (which also holds numba's loaded kernels, "
                "memory freed but kept by the allocator, and tracemalloc's own records). "
                "In a forked run the tracking stage and its peak are in the worker "
                "processes, not in the main one.", "",
                "| stage | held MB | peak MB | resident MB |", "|---|---|---|---|",
                f"| imports | – | – | {mem['imports_rss_mb']:.0f} |"]
        out += [f"| {s['stage']} | {s['traced_mb']:.0f} | {s['traced_peak_mb']:.0f} | "
                f"{s['rss_mb']:.0f} |" for s in mem["stages"]]
    return out


def _floor_lines(r: dict | None) -> list[str]:
    """The main job's floors against this run's numbers: met or not."""
    w = (r or {}).get("wt3")
    if not w:
        return []
    st = w["stages_cpu"]
    cold = r["cold_start"]["cold"]
    rows = []
    for key, name in PIPELINE_MOVIES:
        m = r.get(key)
        if not m:
            continue
        load = m["infer"].get("load_1min")
        for clock in ("wall", "cpu"):
            gm = m["graph"][f"{clock}_s"]
            where = (f"wall at load {load:.1f}" if clock == "wall" and load is not None
                     else clock)
            rows.append((f"infer ≤ 1.5 × graph ({where}, {name})",
                         m["infer"][f"{clock}_s"] / gm, 1.5, "{:.2f} ×"))
            if "infer_forces" in m:
                rows.append((f"infer --forces ≤ 2 × graph ({where}, {name})",
                             m["infer_forces"][f"{clock}_s"] / gm, 2.0, "{:.2f} ×"))
    rows += [
            ("R map + bootstraps + significance < 1 s (WT3)", st["infer_s"], 1.0, "{:.2f} s"),
            ("stress map < 0.5 s (WT3)", st.get("map_s", float("nan")), 0.5, "{:.2f} s"),
            ("peak memory < 300 MB (infer, WT3, main process)", w["infer"]["peak_rss_mb"], 300,
             "{:.0f} MB"),
            (f"cold start ≤ 5 s (wall at load {cold.get('load_1min', float('nan')):.1f}, "
             "sample_data)", cold["wall_s"], 5.0, "{:.1f} s"),
            ("cold start ≤ 5 s (CPU of the main process)", cold.get("cpu_main_s",
                                                                   cold["cpu_s"]), 5.0,
             "{:.1f} s")]
    out = ["", "### Floors", "", "A wall-time floor measured under load (other jobs on the "
           "2 cores) says little: `graph`'s wall time grows with the load as much as "
           "`infer`'s; a quiet machine decides. The CPU floors count the worker processes "
           "too: running on two cores does not lower them.", "",
           "| floor | now | met |", "|---|---|---|"]
    for name, v, lim, f in rows:
        out.append(f"| {name} | {f.format(v)} | {'yes' if v <= lim else 'no'} |")
    return out


def _cold_lines(runs: dict) -> list[str]:
    """Import floor and per-kernel compile cost (bench_pipeline.py ``import`` and
    ``kernel_compile_cpu_s``)."""
    out = []
    for k, r in runs.items():
        if "import" in r:
            out.append(f"* {k}: `import tissuestress.cli` takes {r['import']['cpu_s']:.2f} CPU s "
                       f"and {r['import']['rss_mb']:.0f} MB resident.")
    now = runs.get("now", {}).get("kernel_compile_cpu_s")
    if now and "error" not in now:
        out = ["", "### Cold start", "",
               "CPU seconds to compile each numba kernel of an `infer` run from an empty "
               "cache, in order, in one process (`bench_pipeline.py` "
               "`kernel_compile_cpu_s`; a kernel's helpers count in the first kernel that "
               "calls them). On a first run they compile on both cores: `trace_paths` and "
               "the bootstrap kernel in the main process while a background process compiles "
               "`find_corners`, then the kernels that follow the cells (`tracking.track` "
               "waits for them), then `was_settled` and `gain_runs`; the other T1 kernels "
               "in the main process after its graphs. The kernels of large movies only "
               "(`knn_grid` and `median_at`: frames of 500 cells or more; `ids_of_labels` "
               "and `key_then_longest`: 100,000 junction rows or more) are listed apart: "
               "smaller movies take numpy paths with the same results and do not compile "
               "them."
               , "", "| step | CPU s |", "|---|---|"] + [
            f"| {n} | {v:.2f} |" for n, v in now.items()] + [""] + out
        large = runs.get("now", {}).get("kernel_compile_large_movies_cpu_s") or {}
        if large:
            out += ["", "Large movies only, CPU s: " + ", ".join(
                f"{n} {v:.2f}" for n, v in large.items()) + "."]
        imp = runs.get("now", {}).get("import", {})
        main_path = sum(v for n, v in now.items() if n.startswith(("import numba", "numba set",
                                                                     "graph_kernels"))
                        and n != "graph_kernels.fill_lines")
        total = sum(v for n, v in now.items() if n != "graph_kernels.fill_lines")
        compiling = total - now.get("import numba", 0.0)  # numba's import is in the import's
        out += ["", "What stands between a first run and 5 s, measured above: the package's "
                f"import ({imp.get('cpu_s', float('nan')):.1f} CPU s, every subpackage "
                "imported at the top, all of it used by `infer`: the libraries are most of "
                f"it), the kernels ({total:.1f} CPU s in all, {main_path:.1f} s of them for "
                "numba's set-up and the junction-graph kernels, and "
                f"{now.get('graph_kernels.fill_lines', 0):.1f} s more for `fill_lines` on "
                "skeleton and line inputs), then the run itself (the warm column). Two cores "
                "share the compiling, so the wall time of a first run is at least the "
                "import plus half of the compile time and the warm run's CPU after its "
                f"import: {_cold_bound(runs.get('now', {}), compiling):.1f} s here. "
                "Reaching 5 s would take compiling the kernels ahead of time at "
                "installation (numba's AOT compiler is deprecated; a build step would be "
                "needed), shipping them as compiled code, or numpy paths for small movies "
                "beside the cell-overlap, assignment and T1 kernels (about 6 CPU s of "
                "compiling; two implementations of each to keep identical)."]
    return out


def _cold_bound(r: dict, compile_cpu: float) -> float:
    """Least wall time of a first run on two cores: the import, then half of the compiling
    and of the warm run's CPU after its own import."""
    imp = (r.get("import") or {}).get("cpu_s", float("nan"))
    warm = ((r.get("cold_start") or {}).get("warm") or {}).get("cpu_s", float("nan"))
    return imp + (compile_cpu + warm - imp) / 2


def write_doc(res: dict, path: Path) -> None:
    """docs/performance.md from the results of this run (and bench_pipeline's, if any)."""
    m = res["machine"]
    dates = res.get("stage_dates") or {}
    older = sorted({d for d in dates.values() if d != m["date"]})
    when = m["date"] if not older else (
        f"{m['date']} (stages measured on: "
        + ", ".join(f"{st} {d}" for st, d in dates.items()) + ")")
    L = ["# Performance: speed against error", "",
         f"Made by `python -m benchmarks` ({'quick' if res['quick'] else 'full'} run) on "
         f"{when}: tissuestress {res['version']}, Python {m['python']}, "
         f"{m.get('cpu', 'unknown CPU')} ({m['cpus']} cores shared with other jobs; 1-min "
         f"load {m['load_avg_1min']:.1f} at the start). Times are CPU time of the measuring "
         "process (`time.process_time`), the best of the repeats (the whole-movie runs of `bench_pipeline.py`: the repeat with the least wall time): upper bounds on a busy "
         "machine. Every stage is measured on data with a known answer; the error columns "
         "are that answer's.", "", "![cost against error](performance.png)", "",
         "## The whole movie (WT3: 102 frames, ~3,600 edges per frame; simulated: 100 "
         "frames of 1024², ~6,000 edges per frame)", ""]
    L += _pipeline_lines()
    sections = {
        "graph": ("Junction graphs (rendered Voronoi tissues)", {
            "tool": ("tool", "{}"), "px_per_cell": ("px per cell", "{:g}"),
            "image": ("image", "{}"), "ms_per_frame": ("ms per frame", "{:.1f}"),
            "rel_length_error": ("median rel. length error", "{:.3f}"),
            "angle_error_deg": ("median angle error (°)", "{:.2f}")}),
        "inference": ("Inference (sample movie, true stress known)", {
            "frames": ("frames", "{:.0f}"), "edges_per_frame": ("edges per frame", "{:.0f}"),
            "ms": ("ms", "{:.0f}"), "l_star": ("l*", "{:.3f}"),
            "l_star_stress": ("l*_σ (whole movie)", "{:.3f}"),
            "l_star_error": ("l* error", "{:.3f}"), "l_star_ci_width": ("l* CI width", "{:.3f}"),
            "p_value": ("p", "{:.3f}")}),
        "forces": ("Force inference (tensions known)", {
            "case": ("case", "{}"), "cells": ("cells", "{:.0f}"),
            "networks": ("networks / images / frames", "{:.0f}"),
            "ms_per_frame": ("ms per network", "{:.1f}"), "tension_r": ("tension r", "{:.3f}")}),
        "tracking": ("Tracking (rendered shear movies, scrambled ids)", {
            "tool": ("tool", "{}"), "px_per_cell": ("px per cell", "{:g}"),
            "cells": ("cells", "{:.0f}"), "frames": ("frames", "{:.0f}"),
            "ms_per_frame": ("ms per frame", "{:.1f}"), "link_recall": ("links kept", "{:.3f}"),
            "t1_recall_ci": ("T1 recall [95 % CI]", "{}"),
            "t1_precision_ci": ("T1 precision [95 % CI]", "{}"),
            "n_true_t1": ("true T1s", "{:.0f}"), "n_detected_t1": ("T1s found", "{:.0f}")}),
        "simulator": ("Simulator (quasi-static shear, FIRE)", {
            "cells": ("cells", "{:.0f}"), "f_tol": ("force tolerance", "{:.0e}"),
            "us_per_iteration": ("µs per iteration", "{:.1f}"),
            "mean_iterations_per_step": ("iterations per step", "{:.0f}"),
            "rms_sigma_error": ("rms σ_xy error", "{:.2e}"),
            "t1_minus_reference": ("T1s − reference", "{:+.0f}")}),
    }
    for k, (title, cols) in sections.items():
        if res.get(k):
            L += ["", f"## {title}", ""] + _md(pd.DataFrame(res[k]), cols)
    L += ["", "## Notes", "",
          "* Peers: skan is timed on the same frames (`find_boundaries` + `Skeleton` + "
          "`summarize`); its branches are pixel paths, not cell-cell edges, so it has no "
          "error column. laptrack links the cell centroids (no gap closing, no splitting) "
          "and is scored by the same link criterion; T1s need the cell-cell contacts, which "
          "it does not give. The published Bayesian force inference is not installable here "
          "and was not measured.",
          "* The inference error is the distance of l* to the stress-based l* of the whole "
          "movie (the l whose C(l, t) correlates best with the true σ_xy(t)); p is the "
          "significance of R_max against autocorrelation-keeping surrogates.",
          "* The simulator's error is the rms difference of σ_xy over the strain grid from "
          "the run at the tightest tolerance (`benchmarks/bench_sim.py` `bench_grid`).",
          "* Every command's CPU includes the package import (see *Cold start*): the "
          "layered package imports all its subpackages at the top, the earlier one imported "
          "each command's modules when it ran, so `graph` costs more now and the ratios "
          "infer / graph of the two runs are not measured against the same base.",
          "* Floors stay here, never in timed tests. Raw numbers: "
          "`benchmarks/results/performance.json`; the whole-movie tables from "
          "`benchmarks/results/pipeline.json`, `pipeline_before.json` and "
          "`pipeline_before_speed.json`."]
    path.write_text("\n".join(L) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller cases")
    ap.add_argument("--stages", nargs="+", choices=STAGES, default=list(STAGES))
    ap.add_argument("--from-results", action="store_true",
                    help="rewrite the doc and figure from the last results, measuring nothing")
    args = ap.parse_args(argv)
    if args.from_results:
        res = json.loads(RESULTS.read_text())
        figure(res, FIG)
        write_doc(res, DOC)
        print(f"wrote {DOC}, {FIG} from {RESULTS}")
        return 0
    res = {"machine": bench_pipeline.machine(), "version": __version__, "quick": args.quick,
           "stage_dates": {}}
    if set(args.stages) != set(STAGES) and RESULTS.exists():  # keep the stages not re-run
        old = json.loads(RESULTS.read_text())
        if bool(old.get("quick")) == bool(args.quick):
            dates = old.get("stage_dates") or {}
            for st in STAGES:
                if st not in args.stages and old.get(st):
                    res[st] = old[st]
                    res["stage_dates"][st] = dates.get(st, old["machine"]["date"])
    funcs = {"graph": stage_graph, "inference": stage_inference, "forces": stage_forces,
             "tracking": stage_tracking, "simulator": stage_simulator}
    for st in args.stages:
        c = time.process_time()
        print(f"{st} ...", flush=True)
        res[st] = funcs[st](args.quick)
        res["stage_dates"][st] = res["machine"]["date"]
        print(pd.DataFrame(res[st]).to_string(index=False), flush=True)
        print(f"  ({time.process_time() - c:.0f} CPU s)", flush=True)
    io.write_json(res, RESULTS)
    figure(res, FIG)
    write_doc(res, DOC)
    print(f"wrote {RESULTS}, {DOC}, {FIG}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
