"""Scaled-down reproduction of the paper's mechanics and inference results -> a report.

Runs (or resumes) a sweep of quasi-static shear simulations over p0 x seeds into RUN_DIR (see
`tissuestress sweep`), then computes from it: the start-up modulus G0(p0), the yield stress
sigma_yield(p0) (tension and energy stress) with the dual-state SGR prediction (k fitted),
the solid fraction rho_solid(p0) and p.d.f.(G), the avalanche-size distribution with its
exponent tau, and the stress-inference curves R_{sigma,C(l)} and R_{sigma,F(omega)} with l*
and omega* on the exact geometry of the recorded states. It writes figures
(DOCS/validation_*.png), the markdown report (DOCS/validation.md) and a summary JSON, each
number beside the paper's value.

Default: the machine-sized run of docs/validation.md. For the paper's scale on a cluster:
  tissuestress validate --n-cells 400 --seeds 0-83 --gamma-max 6 --scheduler tcp://HOST:8786
"""

from __future__ import annotations

import argparse

HELP = "scaled-down reproduction of the paper (sweep + report with figures)"

#: the paper's values (main text, Methods; PHYSICS.md)
PAPER = {
    "p0_star": 3.81,
    "p0_yield_vanishes": 4.0,
    "k": 0.0386,
    "tau": 1.36,
    "l_star": 0.61,
    "omega_star": 120.0,
    "r_min": 0.9,
    "n_cells": 400,
    "n_seeds": 84,
    "gamma_max": 6.0,
    "dgamma": 2e-3,
    "f_tol": 1e-14,
}

DEFAULT_P0 = [3.70, 3.75, 3.80, 3.85, 3.90, 3.95, 4.00]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run-dir", default="validation_run/sweep",
                        help="sweep folder (resumable; keep it outside the repository)")
    parser.add_argument("--docs", default="docs", help="folder for validation.md and figures")
    parser.add_argument("--summary", default="benchmarks/results/validation.json",
                        help="summary JSON to write")
    parser.add_argument("--p0", type=float, nargs="+", default=DEFAULT_P0)
    parser.add_argument("--seeds", nargs="+", default=["0-15"])
    parser.add_argument("--n-cells", type=int, default=64)
    parser.add_argument("--gamma-max", type=float, default=2.0)
    parser.add_argument("--dgamma", type=float, default=2e-3)
    parser.add_argument("--f-tol", type=float, default=1e-12)
    parser.add_argument("--modulus-every", type=int, default=20)
    parser.add_argument("--positions-every", type=int, default=10)
    parser.add_argument("--gamma-ss", type=float, default=1.0,
                        help="start of the steady-shear window (default 1)")
    parser.add_argument("--inference-p0-max", type=float, default=3.85,
                        help="pool R_sigma,C(l) over p0 up to this (default 3.85)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS")
    parser.add_argument("--serial", action="store_true")
    parser.add_argument("--report-only", action="store_true",
                        help="no new runs: report on the finished runs in RUN_DIR")
    parser.add_argument("--compare-n-cells", type=int, nargs="*", default=[],
                        help="also sweep these N (seeds --compare-seeds) for a finite-size table")
    parser.add_argument("--compare-seeds", nargs="+", default=["0-7"])
    parser.add_argument("--command", default=None,
                        help="command line to print in the report as the way to regenerate it")


def _grid(args, n_cells=None, seeds=None) -> dict:
    from ..sweep import parse_seeds

    return {"p0": list(args.p0), "seed": parse_seeds(seeds or args.seeds),
            "n_cells": n_cells or args.n_cells,
            "gamma_max": args.gamma_max, "dgamma": args.dgamma, "f_tol": args.f_tol,
            "modulus_every": args.modulus_every, "positions_every": args.positions_every}


def _select(runs, steps, grid):
    """The finished runs of RUN_DIR in ``grid`` (others ignored), minus the excluded ones.

    A run whose gamma = 0 minimisation hit the iteration cap starts from a non-equilibrium
    state (its G0 is meaningless): it is excluded from every summary and listed.
    """
    from ..sweep import expand_grid, run_id

    want = {run_id(p) for p in expand_grid(grid)}
    runs = runs[runs["run_id"].isin(want)]
    bad = runs[~runs["init_converged"].astype(bool)] if "init_converged" in runs else runs[:0]
    runs = runs[~runs["run_id"].isin(set(bad["run_id"]))]
    return runs, steps[steps["run_id"].isin(set(runs["run_id"]))], bad


def _finite_size_row(n_cells, numbers) -> dict:
    it = numbers.get("inference", {}).get("sigma_xy", {})
    tau, tau1 = numbers.get("tau") or {}, numbers.get("tau_xmin1") or {}
    return {"n_cells": n_cells, "n_runs": numbers["n_runs"],
            "seeds_per_p0": max(numbers["runs_per_p0"].values()),
            "cpu_minutes": numbers["seconds_total"] / 60,
            "p0_star": numbers["p0_star"], "p0_yield_vanishes": numbers["p0_yield_vanishes"],
            "coexistence_p0": numbers.get("coexistence_p0", []),
            "tau": tau.get("tau"), "tau_interval": tau.get("interval"),
            "tau_xmin": tau.get("x_min"), "size_cutoff": tau.get("cutoff"),
            "tau_xmin1": tau1.get("tau"), "k": numbers.get("sgr", {}).get("k"),
            "l_star": it.get("l_star_mean_curve"), "r_c_max": it.get("r_c_max_mean_curve"),
            "omega_star": it.get("omega_star_mean_curve")}


def analyse(run_dir, runs, steps, *, gamma_ss=1.0, inference_p0_max=3.85) -> dict:
    """Every number of the report, from a loaded sweep (see :mod:`tissuestress.mechanics`).

    Returns
    -------
    dict
        ``summary`` (the tables of :func:`mechanics.summarise`), ``sgr`` (fit), ``inference``
        (per-run table and curves), ``numbers`` (the headline numbers, JSON-friendly).
    """
    import numpy as np

    from .. import mechanics as mech

    s = mech.summarise(runs, steps, gamma_ss=gamma_ss)
    p0s = s["yield"].index.to_numpy(float)
    y = s["yield"]
    rho = s["solid"]["rho_solid"].reindex(p0s).to_numpy(float) if "solid" in s else None
    chi = s["chi"]["ratio"].reindex(p0s).to_numpy(float)
    sgr_fit = None
    if rho is not None:
        try:
            sgr_fit = mech.sgr_fit(chi, rho, y["sigma_yield"].to_numpy(float))
        except ValueError as exc:
            sgr_fit = {"error": str(exc)}
    inf_runs = runs[runs["p0"] <= inference_p0_max + 1e-9]
    per_run, curves = mech.stress_inference(run_dir, inf_runs)
    per_run_ss, curves_ss = mech.stress_inference(run_dir, inf_runs, gamma_min=gamma_ss)

    su = s["start_up"]
    numbers = {
        "n_runs": int(len(runs)),
        "runs_per_p0": {f"{p:.2f}": int(n) for p, n in runs.groupby("p0").size().items()},
        "threshold_G": s["threshold"],
        "threshold_rule": s["rule"],
        "p0_star": mech.crossing(su.index, su["solid_fraction_0"], 0.5),
        "p0_yield_vanishes": mech.crossing(p0s, y["sigma_yield"] / y["sigma_yield"].max(), 0.05),
        "p0_yield_vanishes_energy": mech.crossing(
            p0s, y["sigma_e_yield"] / y["sigma_e_yield"].max(), 0.05),
        "n_not_converged_steps": int(runs["n_not_converged"].sum()),
        "n_runs_not_all_converged": int((~runs["all_converged"].astype(bool)).sum()),
        "n_init_not_converged": int((~runs["init_converged"].astype(bool)).sum())
        if "init_converged" in runs else None,
        "seconds_total": float(runs["seconds"].sum()),
        "seconds_per_run_median": float(runs["seconds"].median()),
    }
    if rho is not None:
        coex = p0s[(rho > 0) & (rho < 1)]
        numbers["coexistence_p0"] = [float(v) for v in coex]
    tau = s["tau"]
    if tau is not None:
        numbers["tau"] = {"tau": tau.tau, "interval": list(tau.interval), "x_min": tau.x_min,
                          "cutoff": tau.cutoff, "n": tau.n, "ks": tau.ks}
    ev = s["events"]
    numbers["n_events"] = int(len(ev))
    numbers["n_events_with_t1"] = int((ev["size"].fillna(0) >= 1).sum())
    if sgr_fit is not None and "error" not in sgr_fit:
        numbers["sgr"] = {"c": sgr_fit["c"], "k": sgr_fit["k"], "sse": sgr_fit["sse"]}
    elif sgr_fit is not None:
        numbers["sgr"] = sgr_fit
    numbers["inference"] = _inference_numbers(per_run, curves)
    numbers["inference_steady"] = _inference_numbers(per_run_ss, curves_ss)
    pos = (y["sigma_yield"] > 0.05 * y["sigma_yield"].max()).to_numpy()
    numbers["energy_over_tension_yield"] = float(
        np.median((y["sigma_e_yield"] / y["sigma_yield"]).to_numpy()[pos]))
    tau1 = mech.size_exponent(s["events"], x_min=1)
    if tau1 is not None:
        numbers["tau_xmin1"] = {"tau": tau1.tau, "interval": list(tau1.interval),
                                "n": tau1.n, "ks": tau1.ks}
    return {"summary": s, "sgr": sgr_fit, "inference": (per_run, curves), "numbers": numbers}


def _nanmean(a):
    """Mean over runs (axis 0) ignoring NaN; NaN where a column has no value, silently."""
    import numpy as np

    a = np.asarray(a, float)
    cnt = np.isfinite(a).sum(0)
    tot = np.where(np.isfinite(a), a, 0.0).sum(0)
    return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


def _inference_numbers(per_run, curves) -> dict:
    import numpy as np

    inf = {}
    for name in ("sigma_xy", "sigma_e_xy"):
        sub = per_run[per_run["stress"] == name] if len(per_run) else per_run
        if not len(sub):
            continue
        allc = np.vstack([c["r_sigma_c"] for (p, n), c in curves.items() if n == name])
        allf = np.vstack([c["r_sigma_f"] for (p, n), c in curves.items() if n == name])
        lg = next(c["l_grid"] for (p, n), c in curves.items() if n == name)
        og = next(c["omega_grid"] for (p, n), c in curves.items() if n == name)
        mc, mf = _nanmean(allc), _nanmean(allf)
        if not (np.isfinite(mc).any() and np.isfinite(mf).any()):
            continue
        ic, jf = int(np.nanargmax(mc)), int(np.nanargmax(mf))
        near = lg[mc >= mc[ic] - 0.02]
        inf[name] = {
            "pooled_p0": sorted(float(v) for v in sub["p0"].unique()),
            "n_runs": int(sub["run_id"].nunique()),
            "l_star_mean_curve": float(lg[ic]), "r_c_max_mean_curve": float(mc[ic]),
            "omega_star_mean_curve": float(og[jf]), "r_f_max_mean_curve": float(mf[jf]),
            "l_within_0.02_of_max": [float(near.min()), float(near.max())],
            "l_star_runs_median": float(sub["l_star"].median()),
            "l_star_runs_iqr": [float(sub["l_star"].quantile(q)) for q in (0.25, 0.75)],
            "r_c_max_runs_median": float(sub["r_c_max"].median()),
            "frac_runs_r_above_0.9": float(np.mean(sub["r_c_max"] > 0.9)),
            "omega_star_runs_median": float(sub["omega_star"].median()),
            "per_p0": {f"{p:.2f}": {"l_star_median": float(g["l_star"].median()),
                                     "r_c_max_median": float(g["r_c_max"].median()),
                                     "omega_star_median": float(g["omega_star"].median())}
                       for p, g in sub.groupby("p0")},
        }
    return inf


# ------------------------------------------------------------------ figures


def _fig(ncols=1, w=5.0, h=3.8):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h), layout="constrained")
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def figures(res: dict, docs) -> list:
    """Write validation_*.png into ``docs``; returns the paths."""
    from pathlib import Path

    import numpy as np

    from .. import avalanches
    from ..plots import save

    docs = Path(docs)
    s, n = res["summary"], res["numbers"]
    out = []

    # G0(p0)
    fig, (a, b) = _fig(2)
    su = s["start_up"]
    p = su.index.to_numpy(float)
    a.errorbar(p, su["G0_mean"], su["G0_sem"], marker="o", label="Born-Huang $G_0$")
    if "slope_e_mean" in su:
        a.errorbar(p, su["slope_e_mean"], su["slope_e_sem"], marker="s", ls="--",
                   label=r"start-up slope of $\sigma^E_{xy}$")
        a.errorbar(p, su["slope_t_mean"], su["slope_t_sem"], marker="^", ls=":",
                   label=r"start-up slope of $\sigma_{xy}$ (tension)")
    a.axvline(3.81, color="gray", lw=0.8, ls="--")
    a.text(3.812, a.get_ylim()[1] * 0.9, "paper $p_0^*$", fontsize=8, color="gray")
    a.set_xlabel("$p_0$")
    a.set_ylabel("start-up modulus ($K_P$)")
    a.legend(fontsize=8)
    b.plot(p, su["solid_fraction_0"], "o-")
    b.set_xlabel("$p_0$")
    b.set_ylabel(r"fraction of $\gamma=0$ states with $G_0 > G_c$")
    b.axhline(0.5, color="gray", lw=0.5)
    if np.isfinite(n["p0_star"]):
        b.axvline(n["p0_star"], color="C3", lw=1, label=f"ours {n['p0_star']:.3f}")
    b.axvline(3.81, color="gray", ls="--", lw=1, label="paper 3.81")
    b.legend(fontsize=8)
    out.append(save(fig, docs / "validation_G0.png"))

    # sigma_yield + SGR
    fig, (a,) = _fig(1, 5.5)
    y = s["yield"]
    p = y.index.to_numpy(float)
    a.errorbar(p, y["sigma_yield"], y["sigma_yield_sem"], marker="o",
               label=r"tension stress $\sigma_{xy}$ (paper's $\sigma$)")
    a.errorbar(p, y["sigma_e_yield"], y["sigma_e_yield_sem"], marker="s", ls="--",
               label=r"energy stress $\sigma^E_{xy}$")
    fit = res["sgr"]
    if fit is not None and "error" not in fit:
        ok = np.isfinite(fit["predicted"])
        a.plot(p[ok], fit["predicted"][ok], "k-", lw=2, alpha=0.6,
               label=rf"dual-state SGR, $k={fit['k']:.3g}$, $\chi={fit['c']:.3g}\,"
                     r"\langle\Delta E\rangle/\langle E\rangle$")
    a.axhline(0, color="gray", lw=0.5)
    a.set_xlabel("$p_0$")
    a.set_ylabel(r"$\sigma_{yield}$ ($K_P\sqrt{A_0}$)")
    a.legend(fontsize=8)
    out.append(save(fig, docs / "validation_yield.png"))

    # rho_solid and pdf(G)
    if "solid" in s:
        fig, (a, b) = _fig(2)
        so = s["solid"]
        a.errorbar(so.index, so["rho_solid"], so["rho_solid_sem"], marker="o")
        a.axvspan(3.81, 4.0, color="gray", alpha=0.15, label="paper: coexistence")
        a.set_xlabel("$p_0$")
        a.set_ylabel(r"$\rho_{solid}$ (steady window)")
        a.set_ylim(-0.05, 1.05)
        a.legend(fontsize=8)
        pdf = s["pdf"]
        for i, (p0, g) in enumerate(pdf.groupby("p0")):
            c = 0.5 * (g["log10_G_lo"] + g["log10_G_hi"])
            b.plot(c, g["density"] + 0 * i, drawstyle="steps-mid", label=f"{p0:.2f}")
        b.axvline(np.log10(s["threshold"]), color="k", ls="--", lw=1,
                  label=f"$G_c$ ({s['rule']})")
        b.set_xlabel(r"$\log_{10}|G|$")
        b.set_ylabel("p.d.f.")
        b.legend(fontsize=7, ncol=2, title="$p_0$", title_fontsize=7)
        out.append(save(fig, docs / "validation_solid.png"))

    # avalanche sizes
    fig, (a, b) = _fig(2)
    ev = s["events"]
    sizes = ev["size"].dropna().to_numpy(np.int64)
    sizes = sizes[sizes >= 1]
    if sizes.size:
        smax = int(sizes.max())
        bins = np.unique(np.round(np.logspace(0, np.log10(smax + 1), 15)).astype(int))
        cnt, e = np.histogram(sizes, bins=np.r_[bins, smax + 1] if bins[-1] <= smax else bins)
        w = np.diff(e)
        cent = np.sqrt(e[:-1] * np.maximum(e[1:] - 1, e[:-1]))
        ok = cnt > 0
        a.loglog(cent[ok], cnt[ok] / (w[ok] * sizes.size), "o", label=f"{sizes.size} events")
        tau = s["tau"]
        if tau is not None:
            ss = np.arange(tau.x_min, int(tau.cutoff) + 1)
            frac = np.mean((sizes >= tau.x_min) & (sizes <= tau.cutoff))
            pm = avalanches.power_law_pmf(ss, tau.tau, tau.x_min, tau.cutoff) * frac
            a.loglog(ss, pm, "k-", label=rf"truncated fit $\tau={tau.tau:.2f}$")
        ss = np.arange(1, smax + 1)
        ref = ss ** -1.36
        a.loglog(ss, ref / ref.sum() * np.mean(sizes <= smax), "C3--", lw=1,
                 label=r"paper $\tau=1.36$")
        a.set_xlabel("avalanche size $S$ (T1s)")
        a.set_ylabel("$P(S)$")
        a.legend(fontsize=8)
    drops = ev.loc[ev["drop"] > 0, "drop"].to_numpy(float)
    if drops.size > 1:
        sc = avalanches.scaled_drops(drops)
        b.hist(np.log10(sc), bins=30, density=True)
        b.set_xlabel(r"$\log_{10}(\Delta\sigma/\langle\Delta\sigma\rangle)$")
        b.set_ylabel("p.d.f.")
    out.append(save(fig, docs / "validation_avalanches.png"))

    # R_sigma,C(l) and R_sigma,F(omega)
    per_run, curves = res["inference"]
    if curves:
        fig, (a, b) = _fig(2)
        for name, ls in (("sigma_xy", "-"), ("sigma_e_xy", "--")):
            for i, p0 in enumerate(sorted({p for p, nm in curves if nm == name})):
                c = curves[(p0, name)]
                lab = f"{p0:.2f}" if name == "sigma_xy" else None
                a.plot(c["l_grid"], _nanmean(c["r_sigma_c"]), ls, color=f"C{i}", label=lab)
                b.plot(c["omega_grid"], _nanmean(c["r_sigma_f"]), ls, color=f"C{i}",
                       label=lab)
        a.axvline(0.61, color="gray", ls=":", label="paper $l^*$")
        b.axvline(120, color="gray", ls=":", label=r"paper $\omega^*$")
        a.set_xlabel("$l$")
        a.set_ylabel(r"$R_{\sigma,C(l)}$ (mean over runs)")
        b.set_xlabel(r"$\omega$ (deg)")
        b.set_ylabel(r"$R_{\sigma,F(\omega)}$")
        a.legend(fontsize=7, title="$p_0$ (solid: tension, dashed: energy)", title_fontsize=7)
        b.legend(fontsize=7)
        out.append(save(fig, docs / "validation_inference.png"))
    return out


# ------------------------------------------------------------------ markdown


def _fmt(v, f="{:.3g}"):
    import numpy as np

    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    return f.format(v)


def report(res: dict, params: dict, command: str, paper_command: str) -> str:
    """The markdown of docs/validation.md."""
    s, n = res["summary"], res["numbers"]
    P = PAPER
    lines = ["# Validation: a scaled-down reproduction of the paper", "",
             "Generated by `scripts/validation_report.py` (the same as `tissuestress validate`)"
             " from the sweep it runs; every number below comes from that sweep. Regenerate:",
             "", "```", command, "```", "",
             "Paper scale (N = 400, 84 seeds, gamma_max = 6), on a dask cluster:", "", "```",
             paper_command, "```", ""]
    lines += ["## What was run", "",
              f"- N = {params['n_cells']} cells, p0 in {params['p0']}, seeds {params['seeds']},"
              f" gamma_max = {params['gamma_max']}, dgamma = {params['dgamma']}, FIRE max|F| <"
              f" {params['f_tol']}, Born-Huang G every {params['modulus_every']} steps, centres"
              f" stored every {params['positions_every']} steps; steady window gamma >="
              f" {params['gamma_ss']}.",
              f"- {n['n_runs']} runs ({', '.join(f'{k}: {v}' for k, v in n['runs_per_p0'].items())}"
              f" per p0), {n['seconds_total'] / 60:.1f} CPU-minutes in total, median"
              f" {n['seconds_per_run_median']:.0f} s per run (2 shared cores, noisy).",
              f"- Cost of regenerating everything on this page: "
              f"{sum(r['cpu_minutes'] for r in n.get('finite_size', [])) or n['seconds_total'] / 60:.0f}"
              " CPU-minutes summed over runs (all N), i.e. about half that in wall time with two "
              "workers; measured while other jobs shared the two cores, so an upper estimate. "
              "Fewer seeds (e.g. `--seeds 0-7`, no `--compare-n-cells`) scale it down "
              "proportionally.",
              f"- Convergence: {n['n_not_converged_steps']} strain steps in "
              f"{n['n_runs_not_all_converged']} runs hit the FIRE iteration cap without reaching"
              " the tolerance (kept, flagged in steps.parquet). Excluded: "
              + (", ".join(f"{e['run_id']} (gamma = 0 minimisation stopped at max|F| = "
                           f"{e['init_residual']:.3g})" for e in n.get("excluded_runs", []))
                 or "none") + ".",
              f"- Fluid/solid threshold G_c = {n['threshold_G']:.3g} ({n['threshold_rule']}: "
              "Otsu's threshold of log10|G| over all states of the sweep when both the floor "
              "peak and the solid peak are present, else 1e-6).", ""]
    tau = n.get("tau")
    sg = n.get("sgr", {})
    inf = n.get("inference", {})
    it = inf.get("sigma_xy", {})
    ie = inf.get("sigma_e_xy", {})
    lines += ["## Against the paper", "",
              "| quantity | paper (N = 400, 84 seeds, gamma to 6) | here | |",
              "|---|---|---|---|",
              f"| p0* where G0 vanishes (half the gamma = 0 states rigid) | {P['p0_star']} |"
              f" {_fmt(n['p0_star'], '{:.3f}')} | Fig. `validation_G0.png` |",
              f"| p0 where sigma_yield vanishes (< 5 % of its maximum) | ~{P['p0_yield_vanishes']}"
              f" | {_fmt(n['p0_yield_vanishes'], '{:.3f}')} (tension), "
              f"{_fmt(n['p0_yield_vanishes_energy'], '{:.3f}')} (energy) |"
              " `validation_yield.png` |",
              f"| p0 with solid-fluid coexistence (0 < rho_solid < 1) | 3.81 - 4.0 |"
              f" {', '.join(f'{v:.2f}' for v in n.get('coexistence_p0', [])) or 'none'} |"
              " `validation_solid.png` |",
              f"| SGR elastic constant k | {P['k']} | {_fmt(sg.get('k'))} (with chi = "
              f"{_fmt(sg.get('c'))} x <dE>/<E>) | `validation_yield.png` |",
              f"| avalanche exponent tau | {P['tau']} | "
              + (f"{tau['tau']:.2f} [{tau['interval'][0]:.2f}, {tau['interval'][1]:.2f}] "
                 f"(n = {tau['n']}, S in [{tau['x_min']}, {tau['cutoff']:.0f}])"
                 if tau else "n/a") + " | `validation_avalanches.png` |",
              f"| l* maximising R_sigma,C(l) | {P['l_star']} | "
              f"{_fmt(it.get('l_star_mean_curve'), '{:.2f}')} (tension), "
              f"{_fmt(ie.get('l_star_mean_curve'), '{:.2f}')} (energy); per-run median "
              f"{_fmt(it.get('l_star_runs_median'), '{:.2f}')} | `validation_inference.png` |",
              f"| max R_sigma,C(l) | > {P['r_min']} | "
              f"{_fmt(it.get('r_c_max_mean_curve'), '{:.2f}')} (mean curve, tension), per-run "
              f"median {_fmt(it.get('r_c_max_runs_median'), '{:.2f}')}; energy "
              f"{_fmt(ie.get('r_c_max_mean_curve'), '{:.2f}')} | |",
              f"| omega* maximising R_sigma,F(omega) | {P['omega_star']:.0f} deg | "
              f"{_fmt(it.get('omega_star_mean_curve'), '{:.0f}')} deg (tension), "
              f"{_fmt(ie.get('omega_star_mean_curve'), '{:.0f}')} deg (energy) | |", ""]
    fs = n.get("finite_size", [])
    if len(fs) > 1:
        lines += ["## Finite-size trend", "",
                  "The same protocol at other N (fewer seeds), to see which way the numbers move"
                  " toward the paper's N = 400:", "",
                  "| N | runs (max per p0) | CPU min | p0* | sigma_yield vanishes | coexistence p0 |"
                  " tau (KS x_min) | size cutoff | tau (x_min = 1) | k | l* | R | omega* |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sorted(fs, key=lambda r: r["n_cells"]):
            lines.append(
                f"| {r['n_cells']} | {r['n_runs']} ({r['seeds_per_p0']}) | "
                f"{r['cpu_minutes']:.0f} | "
                f"{_fmt(r['p0_star'], '{:.3f}')} | {_fmt(r['p0_yield_vanishes'], '{:.3f}')} | "
                f"{', '.join(f'{v:.2f}' for v in r['coexistence_p0']) or 'none'} | "
                f"{_fmt(r['tau'], '{:.2f}')} | {_fmt(r['size_cutoff'], '{:.0f}')} | "
                f"{_fmt(r['tau_xmin1'], '{:.2f}')} | {_fmt(r['k'])} | "
                f"{_fmt(r['l_star'], '{:.2f}')} | {_fmt(r['r_c_max'], '{:.2f}')} | "
                f"{_fmt(r['omega_star'], '{:.0f}')} |")
        lines += [""]
    lines += _discussion(n, params)
    # per-p0 table
    y, su, chi = s["yield"], s["start_up"], s["chi"]
    so = s.get("solid")
    lines += ["## Per p0", "",
              "| p0 | runs | G0 (Born-Huang) | slope of sigma^E | sigma_yield (tension) |"
              " sigma_yield (energy) | rho_solid | <dE>/<E> | events with T1 |",
              "|---|---|---|---|---|---|---|---|---|"]
    for p0 in y.index:
        lines.append(
            f"| {p0:.2f} | {int(su.loc[p0, 'n_runs'])} | {su.loc[p0, 'G0_mean']:.3g} +- "
            f"{_fmt(su.loc[p0, 'G0_sem'], '{:.2g}')} | {_fmt(su.loc[p0].get('slope_e_mean'))} |"
            f" {y.loc[p0, 'sigma_yield']:.3g} +- {_fmt(y.loc[p0, 'sigma_yield_sem'], '{:.2g}')}"
            f" | {y.loc[p0, 'sigma_e_yield']:.3g} +- "
            f"{_fmt(y.loc[p0, 'sigma_e_yield_sem'], '{:.2g}')} | "
            f"{_fmt(so.loc[p0, 'rho_solid'] if so is not None and p0 in so.index else None)} | "
            f"{_fmt(chi.loc[p0, 'ratio'] if p0 in chi.index else None)} | "
            f"{int(chi.loc[p0, 'n_events']) if p0 in chi.index else 0} |")
    lines += ["", "(+- one standard error over runs; a run's states are correlated, runs are "
              "not.)", ""]
    lines += ["## Figures", ""]
    for name, cap in (("G0", "Start-up modulus: Born-Huang G of the minimised gamma = 0 state and"
                       " the start-up slopes of both stresses (left); fraction of rigid "
                       "start-up states (right)."),
                      ("yield", "Steady-state yield stress (mean over gamma >= gamma_ss) for "
                       "both stress measures, with the dual-state SGR prediction "
                       "rho_solid * sigma_0(chi) fitted to the tension stress."),
                      ("solid", "Solid fraction of steady-state states and p.d.f. of log10|G| "
                       "(fluid peak at the numerical floor, solid peak at finite G)."),
                      ("avalanches", "Avalanche sizes (pooled over all p0 and the whole strain)"
                       " with the truncated power-law fit, and stress drops scaled by their "
                       "mean."),
                      ("inference", "R_sigma,C(l) and R_sigma,F(omega): correlation over strain"
                       " between the stress and C(l), F(omega) of the exact Voronoi edges of the"
                       " recorded states, mean over runs per p0.")):
        lines += [f"![{name}](validation_{name}.png)", "", cap, ""]
    return "\n".join(lines) + "\n"


def _discussion(n: dict, params: dict) -> list[str]:
    """Why the numbers differ from the paper's (text conditioned on the numbers)."""
    import numpy as np

    P = PAPER
    N = params["n_cells"]
    n_seeds = max(n["runs_per_p0"].values()) if n["runs_per_p0"] else 0
    out = ["## Differences and why", "",
           f"This run is {P['n_cells'] / N:.1f}x smaller in N, has {n_seeds} instead of "
           f"{P['n_seeds']} seeds per p0, a p0 grid of 0.05 instead of 0.02, strain to "
           f"{params['gamma_max']} instead of {P['gamma_max']:.0f} (so a steady window of "
           f"{params['gamma_max'] - params['gamma_ss']:.1f} strain units instead of about 5) and "
           f"a FIRE tolerance of {params['f_tol']} instead of {P['f_tol']}.", ""]
    ps = n.get("p0_star", np.nan)
    if np.isfinite(ps):
        out.append(
            f"- **p0\\*** = {ps:.3f} against {P['p0_star']}: the crossing is read from the "
            f"fraction of rigid gamma = 0 states, which with {n_seeds} seeds per p0 moves in "
            f"steps of {1 / max(n_seeds, 1):.2f} and is interpolated on a 0.05 grid; "
            f"at N = {N} the rigidity transition is also broadened by sample-to-sample "
            "fluctuations (finite size). Agreement within the grid spacing is all this run can "
            "show.")
    py = n.get("p0_yield_vanishes", np.nan)
    if np.isfinite(py):
        out.append(
            f"- **sigma_yield vanishes** at {py:.3f} (5 % of its maximum) against ~4.0: the "
            "yield stress survives well above p0\\*, the paper's main claim, reproduced with "
            "both stress measures. The energy stress is larger than the tension stress by "
            f"a factor ~{n['energy_over_tension_yield']:.2f} (median over p0; they are "
            "different tensors, PHYSICS.md); the paper's sigma is the "
            "tension stress.")
    coex = n.get("coexistence_p0", [])
    if coex:
        out.append(
            f"- **Coexistence** (0 < rho_solid < 1) at p0 = {', '.join(f'{v:.2f}' for v in coex)}"
            " against 3.81 - 4.0 in the paper"
            + (" (the same range on our 0.05 grid, with rho_solid = 1 below it)."
               if min(coex) <= P["p0_star"] + 0.05 else
               f". rho_solid is sampled every {params['modulus_every']} strain steps over a "
               f"steady window of only {params['gamma_max'] - params['gamma_ss']:.1f}; at p0 "
               "just above p0\\* a small, short-sheared tissue may not yet have visited its "
               "fluid states. Which of N, strain or sampling moves the onset is not decided by "
               "this run; the paper-scale command above decides it."))
    sg = n.get("sgr", {})
    if "k" in sg:
        out.append(
            f"- **k** = {sg['k']:.3g} against {P['k']}: not comparable number for number. The "
            "paper writes chi = x/x0 *proportional to* <dE>/<E> without the constant, so we fit "
            f"that constant (c = {sg['c']:.3g}) together with k: c is set mainly by where chi "
            "reaches 1 (sigma_0 = 0, so sigma_yield vanishes), k by the amplitude "
            "(sigma_0 = sqrt(k chi x0) S(chi)). With a different chi scale or a different "
            "<dE> (per event or per cell) the fitted k changes, and the paper's chi(p0) is not "
            "published, so its k cannot be re-derived. What is reproduced is the shape: "
            "sigma_yield(p0) = rho_solid sigma_0(chi(p0)) with p0-independent k follows the "
            "measured curve, including its vanishing where chi reaches 1 and rho_solid -> 0. "
            "Our <dE> is the total energy released by a stress drop with at least one T1, "
            "<E> the mean energy per cell of solid states (mechanics.chi_ratio).")
    tau = n.get("tau")
    if tau:
        inside = tau["interval"][0] <= P["tau"] <= tau["interval"][1]
        out.append(
            f"- **tau** = {tau['tau']:.2f} [{tau['interval'][0]:.2f}, {tau['interval'][1]:.2f}] "
            f"against {P['tau']} ({'inside' if inside else 'outside'} the 95 % interval): "
            f"{tau['n']} avalanches with S in [{tau['x_min']}, {tau['cutoff']:.0f}] (x_min by "
            "the KS rule, cutoff the largest size). At N = "
            f"{N} the size cutoff is ~{tau['cutoff']:.0f} against ~100 at N = 400, so the "
            "power-law range is about one decade and the fitted exponent is sensitive to "
            "x_min; the paper's 1.36 is the better-sampled number."
            + (f" With x_min = 1 the fit gives {n['tau_xmin1']['tau']:.2f} "
               f"[{n['tau_xmin1']['interval'][0]:.2f}, {n['tau_xmin1']['interval'][1]:.2f}] "
               f"(n = {n['tau_xmin1']['n']})."
               if n.get("tau_xmin1") and tau["x_min"] != 1 else ""))
    it = n.get("inference", {}).get("sigma_xy", {})
    if it:
        out.append(
            f"- **l\\*** = {it['l_star_mean_curve']:.2f} (R = {it['r_c_max_mean_curve']:.2f}) "
            f"and **omega\\*** = {it['omega_star_mean_curve']:.0f} deg against 0.61 (R > 0.9) "
            f"and 120 deg, pooled over p0 <= {max(it['pooled_p0']):.2f} ({it['n_runs']} runs; "
            f"per-run l\\* interquartile range {it['l_star_runs_iqr'][0]:.2f} - "
            f"{it['l_star_runs_iqr'][1]:.2f}). R_sigma,C(l) is flat near its maximum "
            f"(within 0.02 of it for l = {it['l_within_0.02_of_max'][0]:.2f} - "
            f"{it['l_within_0.02_of_max'][1]:.2f}), so l\\* moves with sampling; "
            "the correlation over strain here includes the start-up transient (gamma < 1), "
            "where stress and C(l) both rise.")
    iss = n.get("inference_steady", {}).get("sigma_xy", {})
    if iss:
        out.append(
            f"- Over the steady window only (gamma >= {params['gamma_ss']}): l\\* = "
            f"{iss['l_star_mean_curve']:.2f}, R = {iss['r_c_max_mean_curve']:.2f} (mean curve),"
            f" per-run median R = {iss['r_c_max_runs_median']:.2f}, omega\\* = "
            f"{iss['omega_star_mean_curve']:.0f} deg: C(l) follows the steady-state loading and "
            "unloading too, not only the start-up rise.")
    fs = sorted(n.get("finite_size", []), key=lambda r: r["n_cells"])
    if len(fs) > 1:
        a, b = fs[0], fs[-1]

        def arrow(key, f="{:.2f}"):
            return f"{_fmt(a[key], f)} -> {_fmt(b[key], f)}"

        out.append(
            f"- **Finite size** (table above), N = {a['n_cells']} -> {b['n_cells']}: l\\* "
            f"{arrow('l_star')}, R {arrow('r_c_max')}, avalanche-size cutoff "
            f"{arrow('size_cutoff', '{:.0f}')}, tau (KS x_min) {arrow('tau')}, p0\\* "
            f"{arrow('p0_star', '{:.3f}')}, sigma_yield vanishing at "
            f"{arrow('p0_yield_vanishes', '{:.3f}')}. The larger N has fewer seeds "
            f"({b['seeds_per_p0']} against {a['seeds_per_p0']} per p0), so a change smaller "
            "than the seed-to-seed scatter is not a trend; two sizes do not make an "
            "extrapolation to N = 400.")
    return out + [""]


def run(args: argparse.Namespace) -> int:
    import shlex
    import sys
    from pathlib import Path

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")

    from .. import io
    from ..sweep import load_sweep, run_sweep

    grid = _grid(args)
    others = [_grid(args, n, args.compare_seeds) for n in args.compare_n_cells
              if n != args.n_cells]
    if not args.report_only:
        for g in [grid, *others]:
            table = run_sweep(g, args.run_dir, backend="serial" if args.serial else "dask",
                              scheduler=args.scheduler, n_workers=args.workers, progress=True)
            n_err = int((table["status"] == "error").sum())
            if n_err:
                print(f"{n_err} runs failed (see error.json in {args.run_dir}); reporting the "
                      "rest", file=sys.stderr)
    runs_all, steps_all = load_sweep(args.run_dir)
    if runs_all.empty:
        raise ValueError(f"{args.run_dir}: no finished runs")
    runs, steps, bad = _select(runs_all, steps_all, grid)
    if runs.empty:
        raise ValueError(f"{args.run_dir}: no finished run of this grid")
    res = analyse(args.run_dir, runs, steps, gamma_ss=args.gamma_ss,
                  inference_p0_max=args.inference_p0_max)
    excluded = [{"run_id": r["run_id"], "init_residual": float(r["init_residual"])}
                for _, r in bad.iterrows()]
    fs = [_finite_size_row(args.n_cells, res["numbers"])]
    for g in others:
        r2, s2, b2 = _select(runs_all, steps_all, g)
        excluded += [{"run_id": r["run_id"], "init_residual": float(r["init_residual"])}
                     for _, r in b2.iterrows()]
        if len(r2) and r2["p0"].nunique() >= 2:
            n2 = analyse(args.run_dir, r2, s2, gamma_ss=args.gamma_ss,
                         inference_p0_max=args.inference_p0_max)["numbers"]
            fs.append(_finite_size_row(g["n_cells"], n2))
    res["numbers"]["excluded_runs"] = excluded
    res["numbers"]["finite_size"] = fs
    docs = Path(args.docs)
    figures(res, docs)
    params = {**grid, "seeds": " ".join(args.seeds), "gamma_ss": args.gamma_ss}
    command = args.command or "tissuestress validate " + " ".join(
        shlex.quote(a) for a in sys.argv[2:])
    paper = ("tissuestress validate --n-cells 400 --seeds 0-83 --gamma-max 6 "
             "--p0 3.66 3.68 3.70 3.72 3.74 3.76 3.78 3.80 3.81 3.82 3.84 3.86 3.88 3.90 "
             "3.92 3.94 3.96 3.98 4.00 --modulus-every 20 --positions-every 10 "
             "--run-dir /scratch/validation_paper --scheduler tcp://HOST:8786")
    text = report(res, params, command, paper)
    with io.atomic_path(docs / "validation.md") as tmp:
        tmp.write_text(text)
    from .. import mechanics

    n = res["numbers"]
    it = n.get("inference", {}).get("sigma_xy", {})
    comp = mechanics.paper_comparison(
        p0_star=n.get("p0_star"), p0_yield_vanishes=n.get("p0_yield_vanishes"),
        k=n.get("sgr", {}).get("k"), tau=(n.get("tau") or {}).get("tau"),
        l_star=it.get("l_star_mean_curve"), r_c_max=it.get("r_c_max_mean_curve"),
        omega_star=it.get("omega_star_mean_curve"))
    n["comparison"] = {q: {k: (None if not np.isfinite(v) else float(v)) for k, v in r.items()}
                       for q, r in comp.iterrows()}
    io.write_json({"params": params, "paper": PAPER, "numbers": n,
                   "versions": io.versions()}, args.summary)
    print(f"wrote {docs / 'validation.md'}, figures and {args.summary}")
    return 0
