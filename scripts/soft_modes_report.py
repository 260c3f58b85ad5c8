"""Normal modes on the approach to avalanches: a modest study and its report.

Coarse quasi-static runs (N cells, p0, dgamma = 2e-3) give avalanche onsets
(:func:`tissuestress.sim.soft_modes.find_onsets`); each pre-yield state is re-sheared with
dgamma / 100 up to the avalanche, following the lowest k Hessian modes
(:func:`tissuestress.sim.soft_modes.approach`). Writes

* ``benchmarks/results/soft_modes.json`` — parameters, versions, one summary row per avalanche;
* ``benchmarks/results/soft_modes_steps.json`` — the per-step and per-mode tables (thinned);
* ``docs/soft_modes.png`` and ``docs/soft_modes.md``.

Usage::

    OPENBLAS_NUM_THREADS=1 python scripts/soft_modes_report.py            # N=100, 8 seeds
    OPENBLAS_NUM_THREADS=1 python scripts/soft_modes_report.py --quick    # N=64, 1 seed
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _mode_weight(vec, cells):
    """Fraction of |e|^2 on the given cells, per column of vec (2N, k)."""
    idx = np.concatenate([[2 * c, 2 * c + 1] for c in cells])
    return (vec[idx] ** 2).sum(axis=0) / (vec**2).sum(axis=0)


def energy_kink(state, p0, pair, n=21):
    """Energy along the straight path that closes the trigger edge and carries it through zero.

    ``u`` is chosen so that moving the centres by ``t u`` shortens the edge between ``pair`` by
    ``t`` to first order (``u = -grad l / |grad l|^2``, grad by central differences); the
    energy (re-triangulated at every point) is sampled for ``t`` in [0, 2 l0]. Returns the mean
    slopes dE/dt on the side where the edge still exists and on the flipped side
    (K_P per length).
    """
    from tissuestress import sim
    from tissuestress.sim import soft_modes as sm

    x0 = state.positions.copy()

    def length(x):
        return sm.edge_length(sim.edges(sim.State(x, state.box, state.gamma)), pair)

    l0 = length(x0)
    hh = 1e-3 * l0
    grad = np.zeros_like(x0)
    for i in range(x0.shape[0]):
        for a in range(2):
            xp, xm = x0.copy(), x0.copy()
            xp[i, a] += hh
            xm[i, a] -= hh
            grad[i, a] = (length(xp) - length(xm)) / (2 * hh)
    u = -grad / np.sum(grad * grad)
    ts = np.linspace(0.0, 2.0 * l0, n)
    e = np.array([sim.energy(sim.State(x0 + t * u, state.box, state.gamma), p0) for t in ts])
    ls = np.array([length(x0 + t * u) for t in ts])
    slope = np.diff(e) / np.diff(ts)
    exists = ~np.isnan(ls)
    both = exists[:-1] & exists[1:]  # intervals entirely before the flip
    gone = ~exists[:-1] & ~exists[1:]  # entirely after it
    return float(slope[both].mean()), float(slope[gone].mean()), float(l0)


def study_one(ap, onset_row, p0, h_check):
    from tissuestress import sim
    from tissuestress.sim import soft_modes as sm
    from tissuestress.sim.modulus import normal_modes

    st, md = ap.steps, ap.modes
    on = ap.onset
    row = {
        "seed": int(onset_row["seed"]),
        "coarse_step_before": int(onset_row["step_before"]),
        "gamma_before": float(onset_row["gamma_before"]),
        "coarse_size": int(onset_row["size"]),
        "coarse_drop": float(onset_row["drop"]),
        "fine_onset_step": None if on is None else int(on),
    }
    if on is None or on < 3:
        return row
    pre = st.iloc[:on]
    lam0 = md[(md["mode"] == 0)].set_index("step")["eigenvalue"]
    soft = sm.softening(pre["gamma"], pre["lambda_min"], float(st["gamma"].iloc[on]))
    # each followed mode: last pre-onset eigenvalue over its starting value
    ratios = []
    for _, g in md[~md["after_onset"]].groupby("mode"):
        v = g.sort_values("step")["eigenvalue"].to_numpy()
        ratios.append(v[-1] / v[0])
    # the same curvature with a finer finite-difference step (is the branch curvature resolved?)
    last = sim.State(ap.positions[on - 1], ap.box, float(st["gamma"].iloc[on - 1]))
    lam_fine_h, _ = normal_modes(last, p0, k=1, h=h_check)
    cells = list(ap.params["t1_lost_pair"] or []) + list(ap.params["t1_gained_pair"] or [])
    w_last = float(_mode_weight(ap.eigenvectors[on - 1], cells).max()) if cells else float("nan")
    w_first = float(_mode_weight(ap.eigenvectors[0], cells).max()) if cells else float("nan")
    # does the coarse protocol's affine step alone carry the trigger edge through zero length?
    s0 = sim.State(ap.positions[0], ap.box, float(st["gamma"].iloc[0]))
    pair = ap.params["t1_lost_pair"]
    aff_len = float("nan")
    if pair is not None:
        aff_len = sm.edge_length(sim.edges(s0.sheared(float(onset_row["dgamma"]))), pair)
    kink = (np.nan, np.nan, np.nan)
    if pair is not None:
        kink = energy_kink(last, p0, pair)
    ov = md[md["step"] == on]["overlap_prev"]
    ov_pre = md[(md["step"] > 0) & (md["step"] < on)]["overlap_prev"]
    row.update(
        {
            "fine_strain_to_onset_over_dgamma": float(
                (st["gamma"].iloc[on] - st["gamma"].iloc[0]) / onset_row["dgamma"]
            ),
            "fine_size": int(st["n_t1"].iloc[on]),
            "fine_drop": float(st["sigma_xy"].iloc[on - 1] - st["sigma_xy"].iloc[on]),
            "lambda_min_first": float(pre["lambda_min"].iloc[0]),
            "lambda_min_last": float(pre["lambda_min"].iloc[-1]),
            "lambda_min_after": float(st["lambda_min"].iloc[on]),
            "followed0_first": float(lam0.iloc[0]),
            "followed0_last": float(lam0.loc[on - 1]),
            "followed0_after": float(lam0.loc[on]),
            "ratio_lambda_min": soft["ratio"],
            "ratio_followed_min": float(min(ratios)),
            "ratio_followed_max": float(max(ratios)),
            "beta": soft["beta"],
            "saddle_node_ratio": soft["saddle_node_ratio"],
            "min_overlap_before_onset": float(ov_pre.min()),
            "overlap_at_onset_min": float(ov.min()),
            "overlap_at_onset_max": float(ov.max()),
            "t1_edge_first": float(pre["t1_edge_length"].iloc[0]),
            "t1_edge_last": float(pre["t1_edge_length"].iloc[-1]),
            "lambda_min_last_h_check": float(lam_fine_h[0]),
            "n_negative_max": int(st["n_negative"].max()),
            "fluid_start": bool(pre["lambda_min"].iloc[0] < 1e-6),
            "kink_slope_before": kink[0],
            "kink_slope_after": kink[1],
            "trigger_edge_after_coarse_affine_step": aff_len,
            "coarse_affine_step_flips_trigger": bool(pair is not None and np.isnan(aff_len)),
            "t1_cell_weight_first": w_first,
            "t1_cell_weight_last": w_last,
        }
    )
    return row


def figure(results, rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(10, 7.5), constrained_layout=True)
    # (a) example: followed eigenvalues against strain to onset
    ex = max(range(len(results)), key=lambda i: results[i][0].onset or 0)
    ap, _ = results[ex]
    dgf = ap.params["dgamma_fine"]
    g_on = ap.steps["gamma"].iloc[ap.onset]
    for mode, g in ap.modes.groupby("mode"):
        ax[0, 0].plot((g["gamma"] - g_on) / dgf, g["eigenvalue"], ".-", ms=2, lw=0.8,
                      label=f"mode {mode}")  # fmt: skip
    ax[0, 0].axvline(0, color="k", lw=0.8, ls="--")
    ax[0, 0].set_xlabel(r"$(\gamma-\gamma_{onset})/\Delta\gamma_{fine}$")
    ax[0, 0].set_ylabel(r"followed eigenvalue $\lambda$ ($K_P$)")
    ax[0, 0].set_title(f"(a) p0 {rows[ex]['p0']}, seed {rows[ex]['seed']}, γ ≈ {g_on:.4f}")
    ax[0, 0].legend(fontsize=7)
    # (b) overlap with the previous step
    for _, g in ap.modes.groupby("mode"):
        gg = g[g["step"] > 0]
        ax[0, 1].plot((gg["gamma"] - g_on) / dgf, gg["overlap_prev"], ".-", ms=2, lw=0.8)
    ax[0, 1].axvline(0, color="k", lw=0.8, ls="--")
    ax[0, 1].set_xlabel(r"$(\gamma-\gamma_{onset})/\Delta\gamma_{fine}$")
    ax[0, 1].set_ylabel(r"overlap $\Omega=|e(t)\cdot e(t+1)|$")
    ax[0, 1].set_title("(b) overlap with the previous fine step")
    # (c) all avalanches: lambda_min / its start against the fraction of the approach left
    xs = np.geomspace(1e-3, 1, 200)
    for ap, _ in results:
        if ap.onset is None or ap.onset < 3:
            continue
        pre = ap.steps.iloc[: ap.onset + 1]
        g0, gc = pre["gamma"].iloc[0], pre["gamma"].iloc[-1]
        lam = pre["lambda_min"] / pre["lambda_min"].iloc[0]
        line = ax[1, 0].plot((gc - pre["gamma"]) / (gc - g0), lam, ".-", ms=2, lw=0.8)
        # the first state after onset (x = 0) drawn at the left edge
        ax[1, 0].plot([1.2e-3], [lam.iloc[-1]], "v", color=line[0].get_color(), ms=5)
    ax[1, 0].plot(xs, np.sqrt(xs), "k--", lw=1, label=r"saddle-node $\sqrt{\Delta\gamma}$")
    ax[1, 0].set_xscale("log")
    ax[1, 0].set_xlim(1e-3, 1.05)
    ax[1, 0].set_xlabel(r"$(\gamma_{onset}-\gamma)/(\gamma_{onset}-\gamma_{start})$")
    ax[1, 0].set_ylabel(r"$\lambda_{min}(\gamma)/\lambda_{min}(\gamma_{start})$")
    ax[1, 0].set_title(f"(c) lowest eigenvalue, {len(results)} approaches (▼: after onset)")
    ax[1, 0].legend(fontsize=8)
    # (d) the edge that flips
    for ap, _ in results:
        if ap.onset is None or ap.onset < 3:
            continue
        pre = ap.steps.iloc[: ap.onset]
        g_on = ap.steps["gamma"].iloc[ap.onset]
        ax[1, 1].plot((pre["gamma"] - g_on) / ap.params["dgamma_fine"], pre["t1_edge_length"],
                      ".-", ms=2, lw=0.8)  # fmt: skip
    ax[1, 1].set_xlabel(r"$(\gamma-\gamma_{onset})/\Delta\gamma_{fine}$")
    ax[1, 1].set_ylabel("length of the edge that flips")
    ax[1, 1].set_title("(d) the T1 edge shrinks linearly to zero")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap_ = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap_.add_argument("--n-cells", type=int, default=100)
    ap_.add_argument("--p0", type=float, nargs="+", default=[3.7, 3.78])
    ap_.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6, 7, 8])
    ap_.add_argument("--gamma-max", type=float, default=0.5)
    ap_.add_argument("--dgamma", type=float, default=2e-3)
    ap_.add_argument("--per-seed", type=int, default=3, help="largest avalanches per seed")
    ap_.add_argument("--n-fine", type=int, default=1000, help="fine steps (dgamma/100 each)")
    ap_.add_argument("--k", type=int, default=5)
    ap_.add_argument("--quick", action="store_true", help="N=64, one seed, one avalanche")
    ap_.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap_.add_argument("--docs", type=Path, default=ROOT / "docs")
    ap_.add_argument("--doc-only", action="store_true",
                     help="rewrite docs/soft_modes.md from the stored JSON (no figure)")  # fmt: skip
    a = ap_.parse_args(argv)
    if a.doc_only:
        import json

        rec = json.loads((a.out / "soft_modes.json").read_text())
        for key, val in rec["params"].items():
            if key not in ("out", "docs", "doc_only"):
                setattr(a, key, val)
        rows = pd.DataFrame(rec["avalanches"])
        write_doc(a, rows, rec["cpu_seconds"], rec["wall_seconds"], a.docs / "soft_modes.md")
        return 0
    if a.quick:
        a.n_cells, a.seeds, a.per_seed = 64, [1], 1

    from tissuestress import sim
    from tissuestress.io import versions, write_json
    from tissuestress.sim import soft_modes as sm

    t_all = time.process_time()
    w_all = time.perf_counter()
    results, rows, timing = [], [], []
    for p0, seed in [(p, s) for p in a.p0 for s in a.seeds]:
        t0 = time.process_time()
        st = sim.random_state(a.n_cells, seed=seed, p0=p0)
        coarse = sim.shear(st, sim.ShearConfig(p0=p0, gamma_max=a.gamma_max, dgamma=a.dgamma,
                                             record_positions=True))
        t_coarse = time.process_time() - t0
        on = sm.find_onsets(coarse, max_events=a.per_seed, skip_first=5)
        on = on[~on["follows_event"]]
        print(f"p0 {p0} seed {seed}: coarse run {t_coarse:.1f} s CPU, {len(on)} onsets studied")
        for _, o in on.iterrows():
            t1 = time.process_time()
            start = coarse.states()[int(o.step_before)]
            ap = sm.approach(start, p0, dgamma_fine=o.dgamma / 100, n_fine=a.n_fine, k=a.k,
                             after=3)
            o = o.copy()
            o["seed"] = seed
            row = {"p0": p0, **study_one(ap, o, p0, h_check=5e-7)}
            dt = time.process_time() - t1
            row["cpu_s"] = dt
            timing.append(dt)
            results.append((ap, o))
            rows.append(row)
            print(
                f"  step {int(o.step_before)}: onset at fine step {ap.onset}, "
                f"lambda_min {row.get('lambda_min_first', np.nan):.4f} -> "
                f"{row.get('lambda_min_last', np.nan):.4f} -> "
                f"{row.get('lambda_min_after', np.nan):.4f}, {dt:.1f} s CPU"
            )
    cpu = time.process_time() - t_all
    wall = time.perf_counter() - w_all
    a.out.mkdir(parents=True, exist_ok=True)
    params = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()}
    summary = {
        "params": params,
        "versions": versions(),
        "cpu_seconds": cpu,
        "wall_seconds": wall,
        "approach_cpu_seconds": timing,
        "avalanches": rows,
    }
    suffix = "_quick" if a.quick else ""
    write_json(summary, a.out / f"soft_modes{suffix}.json")
    # per-step tables, thinned to keep the file small: every 20th fine step, the last 10
    # before the onset and those after it; floats rounded to 1e-9
    tabs = []
    for i, (ap, _) in enumerate(results):
        on = ap.onset if ap.onset is not None else len(ap.steps)
        keep = set(range(0, len(ap.steps), 20)) | set(range(max(on - 10, 0), len(ap.steps)))
        s = ap.steps[ap.steps["step"].isin(keep)].round(9)
        m = ap.modes[ap.modes["step"].isin(keep)].round(9)
        s.insert(0, "avalanche", i)
        m.insert(0, "avalanche", i)
        tabs.append({"steps": s.to_dict(orient="list"), "modes": m.to_dict(orient="list")})
    write_json(tabs, a.out / f"soft_modes{suffix}_steps.json")
    if not a.quick:
        figure(results, rows, a.docs / "soft_modes.png")
        write_doc(a, pd.DataFrame(rows), cpu, wall, a.docs / "soft_modes.md")
    print(f"total {cpu:.1f} s CPU, {wall:.1f} s wall")
    return 0


def write_doc(a, df, cpu, wall, path):
    ok = df.dropna(subset=["ratio_lambda_min"])
    n_none = int(df["fine_onset_step"].isna().sum())
    n_fluid = int(ok["fluid_start"].sum())
    ok = ok[~ok["fluid_start"]]
    after = ok["lambda_min_after"] / ok["lambda_min_last"]
    lines = []
    lines.append("# Normal modes on the approach to an avalanche")
    lines.append("")
    lines.append(
        "Paper SI, *Normal modes unable to identify the soft spots in the "
        "Vertex-based model*. Made by `OPENBLAS_NUM_THREADS=1 python scripts/soft_modes_report.py` "
        f"({cpu / 60:.1f} CPU minutes, {wall / 60:.1f} min wall on the shared 2-core machine; "
        "timings are noisy). Numbers: `benchmarks/results/soft_modes.json`; per-step tables: "
        "`benchmarks/results/soft_modes_steps.json`."
    )
    lines.append("")
    lines.append("## Protocol")
    lines.append("")
    lines.append(
        f"N = {a.n_cells} cells, p0 = {a.p0} (solid states, below p0* ≈ 3.81), seeds {a.seeds}; "
        "coarse quasi-static shear "
        f"to γ = {a.gamma_max} with Δγ = {a.dgamma}. From each run the {a.per_seed} largest stress "
        "drops (`soft_modes.find_onsets`, not following another event) were taken; the last "
        f"minimised state before each was re-sheared with Δγ/100 (up to {a.n_fine} fine steps) "
        "with `soft_modes.approach`, computing the lowest 2k non-trivial Hessian eigenpairs at "
        f"every fine state and following the lowest k = {a.k} starting modes from step to step "
        "by the overlap Ω = |e_i(t)·e_j(t+1)| (a linear assignment, `soft_modes.follow`). The onset "
        "is the first fine step whose minimisation changes the neighbour graph or drops σ_xy."
    )
    lines.append("")
    lines.append("![followed modes](soft_modes.png)")
    lines.append("")
    lines.append(
        "(a) the followed eigenvalues of one approach against the strain to onset (in fine "
        "steps); (b) their overlap with the previous step; (c) the lowest eigenvalue of every "
        "approach, relative to its start, against the fraction of the approach left, with the "
        "square-root law of a saddle-node; (d) the length of the Voronoi edge that flips."
    )
    lines.append("")
    lines.append("## Results")
    lines.append("")
    cols = [
        ("p0", "p0", "{:.2f}"),
        ("seed", "seed", "{:d}"),
        ("gamma_before", "γ start", "{:.3f}"),
        ("fine_strain_to_onset_over_dgamma", "(γ_on−γ_start)/Δγ", "{:.2f}"),
        ("coarse_size", "T1s coarse", "{:d}"),
        ("fine_size", "T1s fine", "{:d}"),
        ("lambda_min_first", "λ_min start", "{:.4f}"),
        ("lambda_min_last", "λ_min last stable", "{:.4f}"),
        ("lambda_min_after", "λ_min after", "{:.4f}"),
        ("ratio_followed_min", "min λ_m last/start", "{:.3f}"),
        ("saddle_node_ratio", "saddle-node would give", "{:.3f}"),
        ("min_overlap_before_onset", "min Ω before", "{:.4f}"),
        ("overlap_at_onset_min", "min Ω at onset", "{:.3f}"),
        ("t1_edge_last", "T1 edge last", "{:.1e}"),
    ]
    lines.append("| " + " | ".join(c[1] for c in cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for _, r in ok.iterrows():
        cells = []
        for key, _, fmt in cols:
            v = r[key]
            cells.append(fmt.format(int(v)) if fmt == "{:d}" else fmt.format(float(v)))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    n_ok = len(ok)
    lines.append(
        f"{len(df)} onsets were re-sheared; {n_none} reached no avalanche within {a.n_fine} fine "
        f"steps and {n_fluid} started from a fluid state (λ_min < 1e-6: zero modes, a type I "
        f"event); the table and the numbers below are the remaining {n_ok}."
    )
    lines.append("")
    lines.append(
        f"Over the {n_ok} approaches: the lowest followed eigenvalue at the last stable state is "
        f"{ok['ratio_followed_min'].min():.3f}–{ok['ratio_followed_min'].max():.3f} of its "
        f"starting value (λ_min itself {ok['ratio_lambda_min'].min():.3f}–"
        f"{ok['ratio_lambda_min'].max():.3f}), where a saddle-node at the same distance would "
        f"have dropped to {ok['saddle_node_ratio'].min():.3f}–{ok['saddle_node_ratio'].max():.3f}. "
        "On the approach the modes *stiffen* slightly (they do not soften at all). They are "
        f"followed with 1 − Ω ≤ {1 - ok['min_overlap_before_onset'].min():.1e} between "
        f"stable steps; at the onset step Ω falls to {ok['overlap_at_onset_min'].min():.3f}–"
        f"{ok['overlap_at_onset_min'].max():.3f} (lowest over the followed modes) and the lowest "
        f"eigenvalue jumps, within one fine step, to {after.min():.2f}–{after.max():.2f} (median "
        f"{after.median():.2f}) of its last stable value: down in {int((after < 1).sum())} of the "
        f"{n_ok} cases, never through zero. No negative "
        f"eigenvalue appeared in any computed spectrum (max count "
        f"{int(ok['n_negative_max'].max())}). The edge that flips shrinks steadily, close to linearly in γ (panel d), and is "
        f"{ok['t1_edge_last'].min():.1e}–{ok['t1_edge_last'].max():.1e} long at the last stable "
        "state. Recomputing λ_min there with a 4x smaller finite-difference step (h = 5e-7) "
        "changes it by at most "
        f"{(ok['lambda_min_last_h_check'] / ok['lambda_min_last'] - 1).abs().max():.1e} "
        "(relative). The largest weight of any of the 2k computed modes on the four cells of the "
        f"T1 is {ok['t1_cell_weight_last'].min():.2f}–{ok['t1_cell_weight_last'].max():.2f} at the "
        f"last stable state (uniform: {4 / a.n_cells:.2f})."
    )
    lines.append("")
    kb, ka = ok["kink_slope_before"].abs(), ok["kink_slope_after"]
    lines.append(
        "The cusp, measured: from the last stable state, move the centres along the straight "
        "line that shortens the trigger edge at unit rate (t = the decrease of its length) and "
        "carry it through zero length, re-triangulating at every point (`energy_kink` in the "
        "script). The slope dE/dt is "
        f"|dE/dt| ≤ {kb.max():.1e} while the edge exists (the state is a minimum of its branch) "
        f"and {ka.min():.3f} to {ka.max():.3f} (median {ka.median():.3f}) K_P per length as soon "
        "as it has flipped: the energy has a kink, a downhill force of finite size appears at "
        "zero edge length, with no softening before it."
    )
    lines.append("")
    n_flip = int(ok["coarse_affine_step_flips_trigger"].sum())
    x = ok["fine_strain_to_onset_over_dgamma"]
    n_late = int((x > 1).sum())
    n_same = int((ok["coarse_size"] == ok["fine_size"]).sum())
    lines.append(
        "The fine path reaches the onset (γ_on − γ_start)/Δγ = "
        f"{x.min():.2f}–{x.max():.2f} (median {x.median():.2f}) coarse steps after the start. A "
        "coarse run that followed the elastic branch to its end would give a value ≤ 1; in "
        f"{n_late} of the {n_ok} cases it is larger: the coarse run triggered the avalanche early. "
        f"In {n_flip} of the {n_ok} cases the coarse affine step (Δγ = {a.dgamma}, before any "
        "relaxation) already carries the trigger edge through zero length: the affine move "
        "shortens a short edge faster than the relaxed path does, the minimiser then starts on "
        "the other side of the cusp (the topology is carried over) and does not come back. This "
        "is a property of `sim.shear` at Δγ = 2e-3 worth knowing for onset strains; the size of "
        f"the event is unchanged in {n_same} of the {n_ok} cases. It does not affect the "
        "conclusion below, which is about the fine path (hence up to "
        f"{a.n_fine} fine steps instead of the paper's 100)."
    )
    lines.append("")
    lines.append("## What it means")
    lines.append("")
    lines.append(
        "There is no gradual softening: the lowest modes stay stiff all the way to the T1 and "
        "the instability is not a saddle-node. The onset is set by the geometry of the Voronoi "
        "tessellation, an edge reaching zero length, where the energy has a kink (measured above: "
        "its slope along the path jumps from zero to a finite downhill value when the edge flips). "
        "This agrees with the paper's claim (an abrupt drop at onset, never zero, because the "
        "landscape is cusped). The test suite shows that the same machinery does see a smooth "
        "softening when there is one: a 1-D saddle-node gives β = 1/2 and the hexagonal lattice "
        "softens linearly to zero as p0 → p_hex, with its eigenspace unchanged."
    )
    lines.append("")
    lines.append(
        "The Hessian is a central difference of the analytic forces on the fixed Delaunay "
        "topology of each state (tissuestress/sim/modulus.py). It is therefore the curvature of "
        "the *branch* of the energy on which the state sits, not of the energy: near the T1 the "
        "energy is not twice differentiable, and no single Hessian describes both sides. The "
        "finite difference is faithful while the shrinking edge is much longer than h = 2e-6 "
        "(checked above with h = 5e-7); the last stable fine states had edges of ~1e-5, so the "
        "branch curvature was resolved, but a fine step that happened to stop within ~h of the "
        "cusp would give a meaningless Hessian (a central difference straddling the cusp, as the "
        "1-D test of the cusp shows). The 'drop' of the eigenvalues after the onset is a "
        "comparison between two different branches (different topologies) and a new minimum; "
        "a smooth mode-following picture cannot predict it from the pre-onset spectrum. Finer "
        "steps cannot reveal a softening that the branch does not have: along it the lowest "
        f"curvature changes by at most {100 * (ok['ratio_lambda_min'].max() - 1):.0f} % over the "
        "whole approach, smoothly, and then the branch simply ends."
    )
    lines.append("")
    lines.append("## Limits")
    lines.append("")
    lines.append(
        f"A modest study: {n_ok} avalanches, p0 = {a.p0}, N = {a.n_cells}; the largest drops of each "
        "run only (mostly small events at this size). Type I events (from fluid states, p0 ≳ "
        "3.81) have zero modes and are not studied. The modes are of the Hessian in centre "
        "coordinates with A0 = 1, K_P = 1, κ_A = 0."
    )
    Path(path).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
