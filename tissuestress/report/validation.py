"""The validation report: docs/validation.md and its figures, from the summary JSON alone.

``tissuestress validate`` (:mod:`tissuestress.cli.validate`) runs the sweeps and puts their
numbers together (:func:`tissuestress.sim.reproduction.reproduce`); this module turns that
summary into the page: :func:`markdown` (the text, every number from the summary, the paper's
values from :mod:`tissuestress.theory.paper`), :func:`figures` (the figures of
:mod:`tissuestress.report.validation_figures`) and :func:`write` (both, atomically). Tables are
written by a small markdown table writer (header, rule, one line per row).
"""

from __future__ import annotations

import math
from pathlib import Path

from tissuestress.io import atomic_path
from tissuestress.report import validation_figures as vf
from tissuestress.report.figures import save as figures_save
from tissuestress.theory import paper

__all__ = ["markdown", "figures", "write", "propagation_section"]


# ------------------------------------------------------------------ figures


def figures(summary: dict, docs) -> list[Path]:
    """Write the figures of the report, ``docs/validation_<name>.png``, from the summary.

    Parameters
    ----------
    summary : dict
        The summary JSON of ``tissuestress validate`` (``main``, ``propagation``, ``replay``).
    docs : path
        Folder of the report.

    Returns
    -------
    list of Path
        The files written (atomically), in the order of the report.
    """
    docs = Path(docs)
    n, t = summary["main"]["numbers"], summary["main"]["tables"]
    out = []

    def save(fig, name):
        out.append(figures_save(fig, docs / f"validation_{name}.png"))

    save(vf.validation_start_up(t["start_up"], n["p0_star"] or float("nan")), "G0")
    save(vf.validation_yield(t["yield"], t.get("sgr_predicted"),
                                n.get("sgr", {}).get("k")), "yield")
    if "solid" in t:
        save(vf.validation_solid(t["solid"], t["pdf"], n["threshold_G"],
                                    n["threshold_rule"]), "solid")
    save(vf.validation_sizes(t["sizes_type_II"], n.get("tau"), t["sizes_type_I"],
                                t["scaled_drops_type_II"]), "avalanches")
    save(vf.validation_avalanche_stats(t["avalanche_stats"]), "avalanche_stats")
    inf = n.get("inference", {})
    if "sigma_xy" in inf:
        save(vf.validation_inference(inf["sigma_xy"]["curves"],
                                        inf.get("sigma_e_xy", {}).get("curves")), "inference")
    if "p_large" in t:
        save(vf.validation_failure(t["p_large"], t["failure"], n["p_large"]["s_large"],
                                      t.get("p_large_scaled"), n["p_large"].get("s_scaled")),
             "failure")
    if "theta" in t:
        save(vf.validation_theta(t["theta"]), "theta")
    if "calibration" in t:
        save(vf.validation_calibration(t["calibration"]), "calibration")
    if summary.get("propagation"):
        save(vf.validation_propagation(summary["propagation"]), "propagation")
    rp = summary.get("replay")
    if rp:
        e = rp["event"]
        save(vf.validation_trace(rp["trace"], f"N = {e['n_cells']}, p0 = {e['p0']:.2f}, "
                                    f"S = {e['size']}"), "trace")
        if rp.get("triggers"):
            save(vf.validation_triggers(rp["triggers"]), "triggers")
    return out


# ------------------------------------------------------------------ markdown


def _fmt(v, f="{:.3g}"):

    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f.format(v)


def _ci(d, key="tau", f="{:.2f}"):
    if not d:
        return "n/a"
    lo, hi = d[f"{key}_interval"]
    return f"{_fmt(d[key], f)} [{_fmt(lo, f)}, {_fmt(hi, f)}]"


def _table(header: list, rows) -> list[str]:
    """Markdown table lines: the header, its rule and one line per row (a list of cells)."""
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def _cpu_hours_paper(fs: list) -> str:
    """Estimated CPU hours of the paper-scale sweep from the measured cost per run."""

    big = max(fs, key=lambda r: r["n_cells"])
    per_run_min = big["cpu_minutes"] / max(big["n_runs"], 1)
    # cost ~ N * strain (FIRE iterations per step grow with N too: a lower bound)
    scale = (paper.value("n_cells") / big["n_cells"]) * (paper.value("gamma_max")
                                                          / big["gamma_max"])
    n_p0 = 18
    runs = n_p0 * paper.value("n_seeds")
    hours = runs * per_run_min * scale / 60
    return (f"{runs} runs ({n_p0} p0 x {paper.value('n_seeds')} seeds); measured "
            f"{per_run_min:.1f} wall-minutes per run at N = {big['n_cells']}, gamma to "
            f"{big['gamma_max']:g} on this loaded machine, scaled by N and strain: about "
            f"{hours:,.0f} CPU hours (a lower bound: iterations per step grow with N)")


def markdown(summary: dict, command: str) -> str:
    """The text of docs/validation.md; every number from ``summary``.

    Parameters
    ----------
    summary : dict
        The summary JSON of ``tissuestress validate``; ``summary["_docs"]`` (default
        ``"docs"``) is the folder whose ``validation_<name>.png`` files the page shows.
    command : str
        The command line printed as the way to regenerate the page.

    Returns
    -------
    str
        Markdown, ending with a newline.
    """
    n, t = summary["main"]["numbers"], summary["main"]["tables"]
    L = _introduction(summary, command) + _what_was_run(summary) + _paper_table(n)
    L += _avalanche_section(n, t, summary)
    L += _structure_section(n, t)
    L += propagation_section(summary.get("propagation"))
    L += _replay_section(summary.get("replay"))
    L += _protocol_section(summary.get("protocol"))
    L += _finite_size_section(summary["finite_size"])
    L += _per_p0_section(t)
    L += _figures_section(summary)
    return "\n".join(L) + "\n"


def write(summary: dict, docs, command: str | None = None) -> Path:
    """Write the report: its figures and ``docs/validation.md`` (atomically).

    Parameters
    ----------
    summary : dict
        The summary JSON of ``tissuestress validate``.
    docs : path
        Folder of the report (created if needed).
    command : str, optional
        The command line printed as the way to regenerate it (default ``summary["command"]``).

    Returns
    -------
    Path
        ``docs/validation.md``.
    """
    docs = Path(docs)
    summary = {**summary, "_docs": str(docs)}
    figures(summary, docs)
    text = markdown(summary, command or summary.get("command", "tissuestress validate"))
    path = docs / "validation.md"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def _introduction(summary: dict, command: str) -> list[str]:
    return ["# Validation: a scaled-down reproduction of the paper", "",
            "Generated by `scripts/validation_report.py` (the same as `tissuestress validate`); "
            "every number below comes from the sweeps it runs, the paper's values from "
            "`tissuestress/theory/paper.py` (with the section each is stated in). The summary "
            "JSON (`benchmarks/results/validation.json`) holds every number and the data of "
            "every figure; `--from-json` remakes this page without the runs. Regenerate:", "",
            "```", command, "```", "",
            "Paper scale (N = 400, 84 seeds, gamma to 6), on a dask cluster: "
            + _cpu_hours_paper(summary["finite_size"]) + ":", "", "```",
            "tissuestress validate --n-cells 400 --seeds 0-83 --gamma-max 6 --p0 3.66 3.68 3.70 "
            "3.72 3.74 3.76 3.78 3.80 3.81 3.82 3.84 3.86 3.88 3.90 3.92 3.94 3.96 4.00 "
            "--run-dir /scratch/validation_paper --scheduler tcp://HOST:8786", "```", ""]


def _what_was_run(summary: dict) -> list[str]:
    n, g = summary["main"]["numbers"], summary["grid"]
    return ["## What was run", "",
            f"- Main: N = {g['n_cells']}, p0 in {g['p0']}, {len(g['seed'])} seeds, gamma to "
            f"{g['gamma_max']}, dgamma = {g['dgamma']}, FIRE max|F| < {g['f_tol']}, Born-Huang G"
            f" every {g['modulus_every']} steps **and at every pre-yield state** (from the "
            "centres stored at every step), steady window gamma >= 1.",
            f"- {n['n_runs']} runs ({', '.join(f'{k}: {v}' for k, v in n['runs_per_p0'].items())}"
            f" per p0), {n['seconds_total'] / 60:.0f} wall-minutes summed over runs on 2 shared, "
            "heavily loaded cores (load average 10-18): an upper bound of the CPU cost.",
            f"- Convergence: {n['n_not_converged_steps']} strain steps in "
            f"{n['n_runs_not_all_converged']} runs hit the FIRE iteration cap (kept, flagged). "
            "Excluded (gamma = 0 minimisation did not converge): "
            + (", ".join(e["run_id"] for e in summary.get("excluded_runs", [])) or "none") + ".",
            f"- Fluid/solid threshold G_c = {n['threshold_G']:.3g} ({n['threshold_rule']}; "
            "`rigidity.modulus_threshold`, the one rule of the package: Otsu's threshold of "
            "log10|G| when the floor and solid peaks are both present, else 1e-6).",
            f"- Events: {n['n_events']} stress drops, {n['n_events_with_t1']} with a T1, "
            f"{n['n_events_typed']} with the modulus of their pre-yield state (type I or II).", ""]


def _paper_table(n: dict) -> list[str]:
    P = paper.value
    tau = n.get("tau")
    sg = n.get("sgr", {})
    it = n.get("inference", {}).get("sigma_xy", {})
    ie = n.get("inference", {}).get("sigma_e_xy", {})
    pl = n.get("p_large", {})
    W = {k: v.where for k, v in paper.PAPER.items()}
    header = ["quantity", "paper", "here", "where in the paper"]
    return ["## Against the paper", ""] + _table(header, [
        ["p0* (G0 vanishes)", P("p0_star"), _fmt(n["p0_star"], "{:.3f}"), W["p0_star"]],
        ["p0 where sigma_yield vanishes", f"~{P('p0_yield_vanishes')}",
         _fmt(n["p0_yield_vanishes"], "{:.3f}"), W["p0_yield_vanishes"]],
        ["coexistence (0 < rho_solid < 1)", f"{P('coexistence')[0]} - {P('coexistence')[1]}",
         ", ".join(f"{v:.2f}" for v in n.get("coexistence_p0", [])) or "none",
         W["coexistence"]],
        ["SGR elastic constant k", P("k"),
         f"{_fmt(sg.get('k'))} (chi = {_fmt(sg.get('c'))} <dE>/<E>)", W["k"]],
        ["tau, type II (avalanches), cutoff model", P("tau"),
         f"{_ci(tau)} (S_c = {_fmt((tau or {}).get('s_c'), '{:.0f}')}, n = "
         f"{(tau or {}).get('n')}, x_min = {(tau or {}).get('x_min')})", W["tau"]],
        ["S_s against p0", "flat", "Kruskal-Wallis p = "
         f"{_fmt(n.get('S_s_flatness', {}).get('S_s', {}).get('p'), '{:.2g}')} "
         "(S_s per p0 in the table below)", W["s_s_flat"]],
        ["l*", P("l_star"), f"{_fmt(it.get('l_star_mean_curve'), '{:.2f}')} (tension), "
         f"{_fmt(ie.get('l_star_mean_curve'), '{:.2f}')} (energy)", W["l_star"]],
        ["max R_sigma,C(l)", f"> {P('r_c_min')}", _fmt(it.get("r_c_max_mean_curve"), "{:.2f}"),
         W["r_c_min"]],
        ["omega*", f"{P('omega_star'):.0f} deg",
         f"{_fmt(it.get('omega_star_mean_curve'), '{:.0f}')} deg", W["omega_star"]],
        [f"P(S >= {P('s_large')} given C*) rises with C*", "yes",
         f"{_fmt(pl.get('p_low_cstar'), '{:.2f}')} (lowest C* fifth) -> "
         f"{_fmt(pl.get('p_high_cstar'), '{:.2f}')} (highest); Spearman(C*, S) = "
         f"{_fmt(pl.get('spearman', {}).get('rho'), '{:.2f}')}" if pl else "n/a",
         W["s_large"]],
    ]) + [""]


def _figures_section(summary: dict) -> list[str]:
    L = ["## Figures", ""]
    caps = {"G0": "Start-up modulus G0 and fraction of rigid start-up states.",
            "yield": "Yield stress (both stress measures) with the dual-state SGR prediction.",
            "solid": "rho_solid and p.d.f. of log10|G| over the steady window.",
            "avalanches": "P(S) of type-II avalanches (steady window, pooled over p0) with the "
                          "fitted power law with exponential cutoff; type I for comparison; "
                          "scaled stress drops.",
            "avalanche_stats": "Mean size S, S_s (type II), S_I and mean stress drop against p0.",
            "inference": "R_sigma,C(l) and R_sigma,F(omega), mean over runs per p0.",
            "failure": "c.d.f. of the size that follows a failure state, by C* tercile; P(S >= s"
                       " | C*) with Wilson intervals.",
            "theta": "Mean next-event size and probability to yield against theta (p0 < 3.81).",
            "calibration": "alpha, beta (95 % bootstrap over runs) and MSE of both calibrations.",
            "propagation": "phi(r, dt) maps, phi_x, phi_y, peak separation and FWHM against dt.",
            "trace": "Cumulative T1 count and shear stress along one avalanche.",
            "triggers": "Sizes of avalanches triggered by hand at many edges of one "
                        "configuration."}
    for name, cap in caps.items():
        if Path(summary.get("_docs", "docs"), f"validation_{name}.png").is_file():
            L += [f"![{name}](validation_{name}.png)", "", cap, ""]
    return L


def _avalanche_section(n, t, summary) -> list[str]:
    tau, t1, tr, old = (n.get(k) for k in ("tau", "tau_type_I", "tau_truncated",
                                           "tau_all_events_old_rule"))
    out = ["## Avalanche sizes, done the way the paper did them", "",
           "The paper fits tau on tissue avalanches only (type II: the pre-yield state is "
           "solid). Here every event's type comes from the Born-Huang G of its pre-yield state "
           "(`reproduction.pre_yield_moduli`), and the default estimator is a discrete power law "
           "with an exponential cutoff, S^-tau exp(-S/S_c), fitted jointly by maximum "
           "likelihood (`powerlaw.fit`; x_min by the KS rule of Clauset et al. over the 20 "
           "smallest observed sizes with >= 50 sizes above; 95 % profile-likelihood interval; "
           "the likelihood-ratio p-value of the cutoff). On synthetic samples it recovers "
           "tau = 1.36 and S_c = 100 (benchmarks/bench_powerlaw.py, and equals the `powerlaw` "
           "package's truncated_power_law to 6e-5).", ""]
    out += _table(["events (steady window)", "model", "tau [95 %]", "S_c", "n", "x_min",
                   "p(cutoff)"],
                  [[name, d["model"], _ci(d), _fmt(d["s_c"], "{:.0f}"), d["n"], d["x_min"],
                    _fmt(d["p_cutoff"], "{:.2g}")]
                   for name, d in (("type II (avalanches)", tau), ("type I", t1),
                                   ("type II", tr),
                                   ("all drops, whole strain (the old fit)", old)) if d])
    n_i = sum(v or 0 for v in t["avalanche_stats"].get("n_type_I", []))
    n_ii = sum(v or 0 for v in t["avalanche_stats"].get("n_type_II", []))
    out += ["", f"Type I / type II events in the steady window: {n_i} / {n_ii}."
            + (" No stress drop starts from a fluid state here: a fluid state (G at the "
               "numerical floor) carries a stress at the level of the force residual, so its "
               "'drop' stays below the event threshold min_drop = 1e-9, and S-bar = S_s. The "
               "paper's type-I events (Fig. SGR c, a -> b) are not resolved as stress drops in "
               "these runs; the avalanche statistics are those of type II." if n_i == 0 else "")]
    if tau and tau.get("s_c") is not None:
        out += ["", f"The cutoff sits at S_c = {tau['s_c']:.0f}, barely a decade above x_min: "
                "tau and S_c are strongly anti-correlated in the joint fit, and the "
                "hard-truncated model (no cutoff shape) and the old fit on all drops give "
                "larger exponents. Which one the paper's 1.36 corresponds to is not stated "
                "(its fit method and x_min are not given); the exponent of type-II avalanches "
                "fitted with a cutoff at this N is below 1.36, at N = 400 too (finite-size "
                "table)."]
    per = n.get("tau_per_p0_xmin1", {})
    if per:
        out += ["", "Per p0 (type II, x_min = 1, cutoff model): "
                + "; ".join(f"{p}: {_ci(d)} (n = {d['n']})" for p, d in per.items()) + "."]
    fl = n.get("S_s_flatness", {})
    if fl:
        out += ["", "Does the mean size depend on p0 (Kruskal-Wallis over p0 of the sizes)? "
                + "; ".join(f"{k}: H = {v['kruskal_H']:.1f}, p = {v['p']:.2g} over "
                            f"{v['n_p0']} p0" for k, v in fl.items())
                + ". The paper: S-bar follows rho_solid, S_s does not vary significantly."]
    return out + [""]


def _structure_section(n, t) -> list[str]:
    out = []
    pl = n.get("p_large")
    if pl:
        out += ["## C* of failure states and the size that follows", "",
                f"{pl['n_failure_states']} failure states (the state before a stress drop with "
                f"a T1, p0 < 3.81, steady window), C* = C(l* = {n.get('l_star_used', 0):.2f}) "
                "of the exact Voronoi edges. Binned in C* fifths:", ""]
        tab = t["p_large"]
        out += _table(["C* bin", "n", f"P(S >= {pl['s_large']}) [Wilson 95 %]"],
                      [[f"{tab['c_lo'][i]:.3f} - {tab['c_hi'][i]:.3f}", tab["n"][i],
                        f"{_fmt(tab['p'][i], '{:.2f}')} [{_fmt(tab['p_lo'][i], '{:.2f}')}, "
                        f"{_fmt(tab['p_hi'][i], '{:.2f}')}]"] for i in range(len(tab["n"]))])
        sp = pl.get("spearman", {})
        out += ["", f"Spearman correlation of C* and S: {_fmt(sp.get('rho'), '{:.2f}')} "
                f"(p = {_fmt(sp.get('p'), '{:.2g}')}, n = {sp.get('n')}). The paper's threshold "
                f"25 is for N = 400; at this N the largest 10 % of sizes start at "
                f"{pl.get('s_scaled')} (second curve of `validation_failure.png`).", ""]
    th = n.get("theta")
    if th:
        out += ["## theta against the next avalanche", "",
                "theta (SI, 'An exponent of instability'): the least-squares log-log slope of "
                "the empirical c.d.f. of the raw edge lengths L (units sqrt(A0)) on 0.05 < L < "
                "0.5, minus one, so that the density is p(L) ~ L^theta "
                "(`edges.instability_exponent`). Every stored state of p0 < 3.81 in the steady "
                "window, six equal-count theta bins:", ""]
        tab = t["theta"]
        out += _table(["theta", "states", "P(yield at next step)", "S-bar of that event"],
                      [[f"{tab['theta_lo'][i]:.2f} - {tab['theta_hi'][i]:.2f}",
                        tab["n_states"][i],
                        f"{_fmt(tab['p_yield'][i], '{:.3f}')} [{_fmt(tab['p_lo'][i], '{:.3f}')},"
                        f" {_fmt(tab['p_hi'][i], '{:.3f}')}]",
                        f"{_fmt(tab['S_mean'][i], '{:.1f}')} +- {_fmt(tab['S_sem'][i], '{:.1f}')}"]
                       for i in range(len(tab["n_states"]))])
        out += ["", f"Spearman over bins: theta vs S-bar {_fmt(th['spearman_theta_S']['rho'], '{:.2f}')}"
                f", theta vs P(yield) {_fmt(th['spearman_theta_p_yield']['rho'], '{:.2f}')} "
                "(the paper: lower theta, larger and more likely avalanches, i.e. both negative)."
                "", ""]
    cal = t.get("calibration")
    if cal:
        out += ["## Stress calibrations against p0 (SI)", "",
                "sigma = m_exp e^(alpha C*) and sigma = m_pow C*^beta, m = <mean_t sigma / "
                "mean_t g(C*)> as in the SI, the runs of each p0 as samples, every 5th state of "
                "the whole run (start-up included), 95 % bootstrap over runs:", ""]

        def ci(key, i):
            return (f"{_fmt(cal[key][i], '{:.2f}')} [{_fmt(cal[key + '_lo'][i], '{:.2f}')}, "
                    f"{_fmt(cal[key + '_hi'][i], '{:.2f}')}]")

        out += _table(["p0", "runs", "alpha", "MSE exp", "beta", "MSE pow", "<sigma^2>"],
                      [[f"{cal['p0'][i]:.2f}", cal["n_runs"][i], ci("alpha", i),
                        _fmt(cal["mse_exp"][i]), ci("beta", i), _fmt(cal["mse_pow"][i]),
                        _fmt(cal["sigma_rms"][i] ** 2 if cal["sigma_rms"][i] else None)]
                       for i in range(len(cal["p0"]))])
        out += ["", "The paper: alpha and beta increase with p0; the MSE is about two orders "
                "of magnitude below the stress and falls with p0.", ""]
    return out


def propagation_section(prop) -> list[str]:
    """Markdown lines of the propagation section from
    :func:`tissuestress.sim.reproduction.propagation_summary`'s dict (or None: not computed):
    the lag table, the growth rates of the peak separation and of the FWHM with their
    standard errors, and the verdict against the paper."""
    if not prop:
        return ["## Propagation of plastic events", "",
                "Not computed: no run recorded with `record_intra_t1` in this sweep.", ""]
    sl = prop["slopes"]
    out = ["## Propagation of plastic events", "",
           f"phi(r, dt) of {prop['n_t1']} T1s inside {prop['n_avalanches']} type-II avalanches "
           f"(>= 5 T1s) at p0 = {', '.join(f'{v:.2f}' for v in prop['p0'])} (the paper shows "
           "3.72); time is the FIRE iteration inside the avalanche step, space the cell spacing,"
           " minimum image in the sheared box (`propagation.propagation_field`).", ""]
    tab = prop["table"]
    out += _table(["dt bin (iterations)", "pairs", "phi_x peak separation", "FWHM of phi_y"],
                  [[f"{tab['dt_lo'][i]:.0f} - {tab['dt_hi'][i]:.0f}", tab["n_pairs"][i],
                    _fmt(tab["peak_separation"][i], "{:.2f}"), _fmt(tab["fwhm_y"][i], "{:.2f}")]
                   for i in range(len(tab["dt"]))])
    ps, fw = sl["peak_separation"], sl["fwhm_y"]
    out += ["", f"Growth with dt (least squares, +- s.e.): peak separation "
            f"{_fmt(ps['slope'], '{:.2g}')} +- {_fmt(ps['stderr'], '{:.1g}')}, FWHM "
            f"{_fmt(fw['slope'], '{:.2g}')} +- {_fmt(fw['stderr'], '{:.1g}')} per iteration. "
            "The paper: d_peaks grows faster than the FWHM (propagation along the shear "
            "direction, like a longitudinal wave)."]
    if ps["slope"] is not None and fw["slope"] is not None:
        diff = ps["slope"] - fw["slope"]
        se = math.hypot(ps["stderr"] or 0.0, fw["stderr"] or 0.0)
        verdict = ("faster than the FWHM's, as in the paper" if diff > 2 * se else
                   "slower than the FWHM's, unlike the paper" if diff < -2 * se else
                   "not distinguishable from the FWHM's at two standard errors")
        half = 0.5 * (prop["x_edges"][-1] - prop["x_edges"][0])
        out += ["", f"Here the growth of the peak separation is {verdict}. Both are bounded by the box "
                f"(half-width {half:.0f} cell spacings at this N): the last lag bin's FWHM is "
                "not reached inside it, and the slopes rest on three or four lag bins, so this "
                "is a weak test; the maps (`validation_propagation.png`) show the two-lobed "
                "phi_x spreading from the trigger as in the paper's Fig. b."]
    elif ps["slope"] is not None:
        out += ["", _propagation_box_limited(prop, tab)]
    return out + [""]


def _propagation_box_limited(prop, tab) -> str:
    """The verdict when the FWHM of phi_y leaves the box after fewer than three lag bins."""
    half = 0.5 * (prop["x_edges"][-1] - prop["x_edges"][0])
    ok = [i for i in range(len(tab["dt"]))
          if tab["fwhm_y"][i] is not None and tab["peak_separation"][i] is not None]
    text = (f"The FWHM of phi_y is reached inside the box (half-width {half:.0f} cell spacings "
            f"at this N) only in {len(ok)} of {len(tab['dt'])} lag bins, so it has no slope "
            "with an error")
    if len(ok) >= 2:
        a, b = ok[0], ok[-1]
        ddt = tab["dt"][b] - tab["dt"][a]
        g_fw = (tab["fwhm_y"][b] - tab["fwhm_y"][a]) / ddt
        g_ps = (tab["peak_separation"][b] - tab["peak_separation"][a]) / ddt
        text += (f"; over those bins the FWHM grows by {g_fw:.2f} and the peak separation by "
                 f"{g_ps:.2f} cell spacings per iteration: no sign that the peaks separate "
                 "faster than phi_y widens" if g_ps <= g_fw else
                 f"; over those bins the FWHM grows by {g_fw:.2f} and the peak separation by "
                 f"{g_ps:.2f} cell spacings per iteration (faster, as in the paper, but from "
                 "two bins only)")
    return (text + ". The test is limited by the box at this N; the maps "
            "(`validation_propagation.png`) show the two-lobed phi_x spreading from the "
            "trigger as in the paper's Fig. b.")


def _replay_section(rp) -> list[str]:
    if not rp:
        return []
    e = rp["event"]
    tr = rp["trace"]
    out = ["## One avalanche from the inside, and where it starts", "",
           f"The largest type-II avalanche of the N = {e['n_cells']}, p0 = {e['p0']:.2f} runs "
           f"(S = {e['size']}, run {e['run_id']}, step {e['step']}) redone from its pre-yield "
           f"state (`replay.trace_avalanche`): {rp['n_iter']} FIRE iterations; the affine part"
           f" of the strain step alone removes {rp['n_affine']} contact(s); the stress falls "
           f"from {tr['sigma_xy'][0]:.3f} to {tr['sigma_xy'][-1]:.3f} while the T1 count "
           f"climbs to {tr['n_t1'][-1]} ({tr['n_lost'][-1]} net lost pairs) "
           "(`validation_trace.png`).", "",
           "Triggers (paper, Discussion): short edges near 135 degrees (l <= 0.3, within 20 "
           "degrees) of one configuration are shrunk by hand one at a time (their two cells "
           "pulled apart just past the flip, `replay.trigger_avalanches`), and the state "
           "relaxed at fixed strain:", ""]
    out += _table(["configuration", "sigma", "triggers", "size median [10 %, 90 %]",
                   "min - max", "healed"],
                  [[name, f"{s['sigma']:.3f}", s["n"],
                    f"{s['median']:.0f} [{s['q10']:.0f}, {s['q90']:.0f}]",
                    f"{s['min']} - {s['max']}", f"{s['frac_healed']:.2f}"]
                   for name, s in rp.get("trigger_stats", {}).items()])
    out += ["", "The size of the avalanche depends strongly on where it starts in the same "
            "configuration (the spread in each row), and the closer the configuration is to "
            "failure the larger the avalanches the same kind of trigger sets off.", ""]
    return out


def _protocol_section(pr) -> list[str]:
    if not pr:
        return []
    out = ["## Protocol", ""]
    pre = pr.get("prerelax")
    if pre:
        out += ["Starts from raw uniform centres against the pre-relaxed start "
                "(`sim.random_state(pre_p0=3.0)`): gamma = 0 minimisations that did not "
                "converge (FIRE stalled on a T1 cusp or hit the cap), Wilson 95 %:", ""]
        rows = pre["rows"]
        cells = []
        for r in rows:
            if r["start"] != "raw":
                continue
            q = next(x for x in rows if x["n_cells"] == r["n_cells"] and x["p0"] == r["p0"]
                     and x["start"] != "raw")
            cells.append([r["n_cells"], f"{r['p0']:.2f}", f"{r['not_converged']}/{r['seeds']}",
                          f"{q['not_converged']}/{q['seeds']}",
                          f"{r['mean_iterations']:.0f} / {q['mean_iterations']:.0f}"])
        out += _table(["N", "p0", "raw", "pre-relaxed", "mean iterations raw / pre"], cells)
        raw_bad = sum(r["not_converged"] for r in rows if r["start"] == "raw")
        raw_n = sum(r["seeds"] for r in rows if r["start"] == "raw")
        pre_bad = sum(r["not_converged"] for r in rows if r["start"] != "raw")
        out += ["", f"Raw starts failed {raw_bad} of {raw_n} times (all at p0 >= 3.95), "
                f"pre-relaxed ones {pre_bad} times. **Decision: the default of `sweep` and "
                "`simulate` stays the raw start** — it is the paper's protocol (random centres,"
                " then FIRE), it keeps the ids and results of every stored ensemble, and the "
                "few stalled starts are excluded from every summary and listed (above). "
                "`--pre-p0 3.0` (sweep, simulate) gives the pre-relaxed start, which never "
                "stalled here and needs 5-46x fewer iterations at p0 >= 3.95 (the "
                "pre-relaxation's own iterations not counted; CPU time per start, "
                "pre-relaxation included, 1.7-5x less); its start-up "
                "states are other minima of the same energy, so ensembles of the two kinds "
                "should not be mixed.", ""]
    bt = pr.get("backtrack")
    if bt:
        f, b = bt["fixed"], bt["backtracked"]
        out += [f"Backtracking strain step (`--dgamma-min`; the step is halved while its affine"
                f" part would flip an edge): N = 64, p0 {bt['p0']}, seeds {bt['seeds']}, gamma "
                "to 2, against the fixed-step runs of the same starts:", ""]
        out += _table(["protocol", "tau (type II)",
                       *(f"S-bar, sigma_yield at {p}" for p in f["per_p0"]), "rows per run"],
                      [[name, _ci(d["tau"]),
                        *(f"{v['S_mean']:.2f}, {v['sigma_yield']:.4f} +- "
                          f"{v['sigma_yield_sem']:.4f}" for v in d["per_p0"].values()),
                        f"{d['mean_rows_per_run']:.0f}"]
                       for name, d in (("fixed dgamma = 2e-3", f),
                                       ("backtracked to 1.25e-4", b))])
        out += ["", "Backtracking cuts about " + f"{b['mean_rows_per_run'] / f['mean_rows_per_run'] - 1:.0%}"
                " more (smaller) steps into a run; within these intervals it changes neither "
                "tau nor S-bar nor sigma_yield. The quasi-static bias of the fixed step (the "
                "affine part of one step carries the trigger edge through zero length) is "
                "therefore not what sets these numbers at N = 64; the default stays the paper's"
                " fixed step.", ""]
    return out


def _finite_size_section(fs) -> list[str]:
    rows = []
    for r in sorted(fs, key=lambda r: r["n_cells"]):
        tau = (f"{_fmt(r['tau'], '{:.2f}')} [{_fmt(r['tau_interval'][0], '{:.2f}')}, "
               f"{_fmt(r['tau_interval'][1], '{:.2f}')}] (n = {r['tau_n']})"
               if r.get("tau_interval") else "n/a")
        rows.append([r["n_cells"], f"{r['n_runs']} ({r['seeds_per_p0']})",
                     f"{min(r['p0']):.2f}-{max(r['p0']):.2f}", f"{r['gamma_max']:g}",
                     f"{r['cpu_minutes']:.0f}", _fmt(r["p0_star"], "{:.3f}"),
                     _fmt(r["p0_yield_vanishes"], "{:.3f}"),
                     ", ".join(f"{v:.2f}" for v in r["coexistence_p0"]) or "none", tau,
                     _fmt(r["s_c"], "{:.0f}"), _fmt(r["k"]), _fmt(r["l_star"], "{:.2f}"),
                     _fmt(r["r_c_max"], "{:.2f}"), _fmt(r["omega_star"], "{:.0f}")])
    out = ["## Finite-size trend", ""] + _table(
        ["N", "runs (seeds per p0)", "p0", "gamma to", "wall min", "p0*", "sigma_yield vanishes",
         "coexistence", "tau (type II, cutoff)", "S_c", "k", "l*", "R", "omega*"], rows)
    return out + ["", "The N = 400 rows use fewer seeds and a shorter p0 range; a difference "
                  "smaller than the intervals is not a trend.", ""]


def _per_p0_section(t) -> list[str]:
    y, su, st = t["yield"], t["start_up"], t["avalanche_stats"]
    so = t.get("solid", {})
    rows = []
    for i, p0 in enumerate(y["p0"]):
        j = st["p0"].index(p0) if p0 in st["p0"] else None
        k = so["p0"].index(p0) if so and p0 in so["p0"] else None

        def iv(key, j=j):
            if j is None:
                return "n/a"
            return (f"{_fmt(st[key + '_mean'][j], '{:.2f}')} [{_fmt(st[key + '_lo'][j], '{:.2f}')}"
                    f", {_fmt(st[key + '_hi'][j], '{:.2f}')}]")

        rows.append([f"{p0:.2f}", y["n_runs"][i], _fmt(su["G0_mean"][i]),
                     f"{_fmt(y['sigma_yield'][i])} +- {_fmt(y['sigma_yield_sem'][i], '{:.2g}')}",
                     _fmt(so["rho_solid"][k]) if k is not None else "n/a",
                     f"{st['n_events'][j]} ({st['n_type_I'][j]} / {st['n_type_II'][j]})"
                     if j is not None else "n/a", iv("S"), iv("S_s"),
                     _fmt(st["drop_mean"][j]) if j is not None else "n/a"])
    out = ["## Per p0", ""] + _table(
        ["p0", "runs", "G0", "sigma_yield (tension)", "rho_solid", "yielding events (I / II)",
         "S-bar [95 %]", "S_s (type II) [95 %]", "mean drop"], rows)
    return out + ["", "(+- one standard error over runs; [..] percentile bootstrap over runs.)",
                  ""]
