r"""The paper's reproduction from a sweep folder: the analyses that read run folders.

:mod:`tissuestress.sim.mechanics` computes its statistics from the two tables of a loaded sweep
(:func:`tissuestress.sim.sweep.load_sweep`); this module reads what only the run folders hold,
the stored cell centres of every recorded state (:func:`tissuestress.sim.load_run`), and puts
the report together:

* :func:`stress_inference`: R_{σ,C(l)} and R_{σ,F(ω)} of each run from its recorded states;
* :func:`pre_yield_moduli`: the Born-Huang G of every pre-yield state (the event types),
  cached per run;
* :func:`state_structure`: C(l) and θ of every recorded state, cached per run;
* :func:`reproduce`: every number and table of docs/validation.md for one N;
* :func:`propagation_summary`: the propagation field φ(r, Δt) of the T1s inside avalanches;
* :func:`replay_summary`: one avalanche re-run and avalanches triggered by hand;
* :func:`validation_summary`: all of them for the finished runs of a sweep folder, the summary
  JSON of ``tissuestress validate``.

Results are JSON-friendly dicts (tables as ``{column: list}``, NaN as None), the input of
:mod:`tissuestress.report.validation`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from tissuestress import io
from tissuestress.io import atomic_path
from tissuestress.junctions import edges
from tissuestress.sim.avalanches import (
    p_large_given_cstar,
    scaled_drops,
    t1_in_avalanches,
    trigger_edges,
)
from tissuestress.sim.energy import tension_stress
from tissuestress.sim.fire import FireOptions
from tissuestress.sim.mechanics import (
    avalanche_events,
    calibration_by_p0,
    check_steps,
    crossing,
    failure_c_star,
    inference_numbers,
    sgr_fit,
    size_exponent,
    summarise,
    theta_statistics,
)
from tissuestress.sim.modulus import shear_modulus
from tissuestress.sim.propagation import propagation_field, propagation_profiles
from tissuestress.sim.replay import trace_avalanche, trigger_avalanches
from tissuestress.sim.runs import load_run
from tissuestress.sim.shear import edges as sim_edges
from tissuestress.sim.state import State as sim_State
from tissuestress.sim.sweep import expand_grid, load_sweep, run_id
from tissuestress.stress import inference
from tissuestress.theory import paper

__all__ = [
    "stress_inference",
    "pre_yield_moduli",
    "state_structure",
    "reproduce",
    "propagation_summary",
    "replay_summary",
    "validation_summary",
]


def stress_inference(outdir, runs: pd.DataFrame, *, stress=("sigma_xy", "sigma_e_xy"),
                     gamma_min: float = 0.0, every: int = 1,
                     **corr_kw) -> tuple[pd.DataFrame, dict]:
    r"""R_{σ,C(l)} and R_{σ,F(ω)} of each run from its recorded states (paper Fig. 4e).

    For every run with stored positions the states are rebuilt, their exact edge tables made
    by :func:`tissuestress.sim.edges`, and correlated with the run's stress series at those
    states by :func:`tissuestress.stress.inference.stress_correlations` (correlation over strain).

    Parameters
    ----------
    outdir : path
        Sweep folder.
    runs : DataFrame
        Rows of ``load_sweep``'s runs table to use (e.g. one p0).
    stress : sequence of str
        Stress columns of the steps table.
    gamma_min : float
        Use only the recorded states with ``gamma >= gamma_min`` (e.g. the steady window).
    every : int, default 1
        Use every ``every``-th recorded state (runs stored at every step are correlated over
        every 10th state in the report, as the sweeps of the first report stored them).
    **corr_kw
        Passed to ``stress_correlations`` (``l_grid``, ``omega_grid``, ``delta_omega``).

    Returns
    -------
    per_run : DataFrame
        ``run_id``, ``p0``, ``stress``, ``l_star``, ``r_c_max``, ``omega_star``, ``r_f_max``,
        ``n_frames``.
    curves : dict
        ``(p0, stress) -> {"l_grid", "r_sigma_c" (runs x n_l), "omega_grid", "r_sigma_f"}``.
    """

    rows, curves = [], {}
    for _, r in runs.iterrows():
        run = load_run(Path(outdir) / r["run_id"])
        if run.positions is None:
            continue
        all_states = run.states()
        keep = np.array([s.gamma >= gamma_min - 1e-12 for s in all_states])
        keep &= (np.arange(keep.size) % int(every)) == 0
        if keep.sum() < 3:
            continue
        states = [s for s, k in zip(all_states, keep, strict=True) if k]
        table = sim_edges(states)
        st = run.steps.set_index("step").loc[run.position_steps[keep], list(stress)]
        st.index = np.arange(len(states))
        res = inference.stress_correlations(table, st.reset_index(drop=True), **corr_kw)
        for name, sc in res.items():
            rows.append({"run_id": r["run_id"], "p0": r["p0"], "stress": name,
                         "l_star": sc.l_star, "r_c_max": sc.r_c_max,
                         "omega_star": sc.omega_star, "r_f_max": sc.r_f_max,
                         "n_frames": sc.n_frames})
            c = curves.setdefault((r["p0"], name), {"l_grid": sc.l_grid, "r_sigma_c": [],
                                                    "omega_grid": sc.omega_grid,
                                                    "r_sigma_f": []})
            c["r_sigma_c"].append(sc.r_sigma_c)
            c["r_sigma_f"].append(sc.r_sigma_f)
    for c in curves.values():
        c["r_sigma_c"] = np.vstack(c["r_sigma_c"])
        c["r_sigma_f"] = np.vstack(c["r_sigma_f"])
    return pd.DataFrame(rows), curves


def _run_states(run, rows) -> list:
    """sim_State of the stored positions at row indices ``rows`` of a loaded run (ShearResult)."""

    gam = run.steps.set_index("step")["gamma"]
    return [sim_State(run.positions[k], run.final.box, float(gam.loc[run.position_steps[k]]))
            for k in rows]


def _position_rows(run, steps_wanted) -> np.ndarray:
    """Row of ``run.positions`` of each wanted step (-1 where not stored)."""
    if run.positions is None:
        return np.full(len(steps_wanted), -1, dtype=np.int64)
    ps = np.asarray(run.position_steps, dtype=np.int64)
    w = np.asarray(steps_wanted, dtype=np.int64)
    k = np.clip(np.searchsorted(ps, w), 0, max(ps.size - 1, 0))
    return np.where(ps[k] == w, k, -1)


def pre_yield_moduli(outdir, runs: pd.DataFrame, steps: pd.DataFrame, *,
                     stress: str = "sigma_xy", min_drop: float = 1e-9,
                     cache: bool = True) -> pd.DataFrame:
    r"""Born-Huang :math:`G` of every pre-yield state, from the stored centres of each run.

    The type of a yielding event (I: fluid pre-yield state, II: solid, a tissue avalanche) needs
    :math:`G` at the state just before the stress drop; a sweep that computed :math:`G` only
    every ``modulus_every`` steps has it for few events. For each run with centres stored at
    those states (``positions_every = 1``), :func:`tissuestress.sim.shear_modulus` is computed
    at every state ``i`` with :math:`\sigma_i - \sigma_{i+1} >` ``min_drop`` (the same states
    :func:`~tissuestress.sim.mechanics.avalanche_events` uses). The result is cached as ``pre_yield_G.parquet`` in the run
    folder (recomputed when the set of states differs).

    Parameters
    ----------
    outdir : path
        Sweep folder.
    runs, steps : DataFrame
        From :func:`tissuestress.sim.sweep.load_sweep` (or a selection).
    stress : {"sigma_xy", "sigma_e_xy"}
    min_drop : float
    cache : bool

    Returns
    -------
    DataFrame
        ``steps`` with a column ``G_pre_yield`` (K_P; NaN except at pre-yield states whose
        centres were stored).
    """

    check_steps(steps, ("run_id", "step", stress))
    out = steps.copy()
    out["G_pre_yield"] = np.nan
    p0_of = dict(zip(runs["run_id"], runs["p0"], strict=True))
    ka_of = dict(zip(runs["run_id"], runs.get("kappa_a", pd.Series(0.0, index=runs.index)),
                     strict=True))
    for rid, st in out.groupby("run_id", sort=False):
        if rid not in p0_of:
            continue
        st = st.sort_values("step")
        sig = st[stress].to_numpy(float)
        pre = st["step"].to_numpy(np.int64)[:-1][(sig[:-1] - sig[1:]) > min_drop]
        folder = Path(outdir) / rid
        cfile = folder / "pre_yield_G.parquet"
        got = None
        if cache and cfile.is_file():
            c = io.read_table(cfile)
            if np.array_equal(c["step"].to_numpy(np.int64), pre):
                got = c["G"].to_numpy(float)
        if got is None:
            run = load_run(folder)
            rows = _position_rows(run, pre)
            got = np.full(pre.size, np.nan)
            ok = np.flatnonzero(rows >= 0)
            for j, state in zip(ok, _run_states(run, rows[ok]), strict=True):
                got[j] = float(shear_modulus(state, p0_of[rid], kappa_a=float(ka_of[rid])))
            if cache:
                io.write_table(pd.DataFrame({"step": pre, "G": got}), cfile)
        idx = st.index[np.isin(st["step"].to_numpy(np.int64), pre)]
        out.loc[idx, "G_pre_yield"] = got
    return out


def state_structure(outdir, runs: pd.DataFrame, *, l_grid=None, theta_range=(0.05, 0.5),
                    every: int = 1, include=None, cache: bool = True) -> dict:
    r"""C(l) and the instability exponent :math:`\theta` of every stored state of each run.

    For each stored state the exact Voronoi edge table (:func:`tissuestress.sim.edges`) gives
    :math:`C(l)` on ``l_grid`` (:func:`tissuestress.junctions.edges.cumulative_length`) and
    :math:`\theta` (:func:`tissuestress.junctions.edges.instability_exponent`: the log-log slope of the
    c.d.f. of the raw lengths on :math:`0.05 < L < 0.5`, minus one, so that the density is
    :math:`p(L) \propto L^\theta`; SI "An exponent of instability"). Cached per run as
    ``structure.npz``.

    Parameters
    ----------
    outdir : path
    runs : DataFrame
    l_grid : array_like, optional
        Default :data:`tissuestress.junctions.edges.DEFAULT_L_GRID` (0.01 .. 0.99).
    theta_range : (float, float)
    every : int, default 1
        Every ``every``-th stored state ...
    include : dict, optional
        ... plus, per run id, these steps (e.g. the pre-yield states of its events).
    cache : bool

    Returns
    -------
    dict
        ``run_id -> {"step" (S,), "gamma" (S,), "c" (S, n_l) float32, "theta" (S,),
        "regular" (S,) bool}`` (sorted by step; ``regular``: on the every-th grid, an unbiased
        sample of states) and the key ``"l_grid"``.
    """

    grid = edges.DEFAULT_L_GRID if l_grid is None else np.asarray(l_grid, float)
    out = {"l_grid": grid}
    for rid in runs["run_id"]:
        folder = Path(outdir) / rid
        cfile = folder / "structure.npz"
        run = None
        want = None
        if cache and cfile.is_file():
            with np.load(cfile) as z:
                if np.array_equal(z["l_grid"], grid) and tuple(z["theta_range"]) == tuple(
                        theta_range):
                    rec = {k: z[k] for k in ("step", "gamma", "c", "theta")}
                    run = load_run(folder)
                    if run.positions is not None:
                        want = _wanted_steps(run, every, (include or {}).get(rid))
                        if np.isin(want, rec["step"]).all():
                            sel = np.isin(rec["step"], want)
                            out[rid] = {k: v[sel] for k, v in rec.items()}
                            out[rid]["regular"] = _regular(run, out[rid]["step"], every)
                            continue
        run = load_run(folder) if run is None else run
        if run.positions is None:
            continue
        want = _wanted_steps(run, every, (include or {}).get(rid)) if want is None else want
        rows = np.flatnonzero(np.isin(run.position_steps, want))
        states = _run_states(run, rows)
        c = np.empty((len(states), grid.size), dtype=np.float32)
        theta = np.empty(len(states))
        for k0 in range(0, len(states), 100):
            chunk = states[k0:k0 + 100]
            table = sim_edges(chunk)
            c[k0:k0 + len(chunk)] = edges.cumulative_length(table, grid)
            for f, sub in table.groupby("frame"):
                theta[k0 + int(f)] = edges.instability_exponent(
                    sub["length"].to_numpy(), theta_range, n_boot=0)[0]
        rec = {"step": np.asarray(run.position_steps, np.int64)[rows],
               "gamma": np.array([st.gamma for st in states], float), "c": c, "theta": theta}
        if cache:
            with atomic_path(cfile) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, l_grid=grid, theta_range=np.asarray(theta_range, float), **rec)
        rec["regular"] = _regular(run, rec["step"], every)
        out[rid] = rec
    return out


def _regular(run, steps, every: int) -> np.ndarray:
    """True for the states on the every-th grid of the stored states (not the extra ones)."""
    ps = np.asarray(run.position_steps, np.int64)
    grid = ps[(np.arange(ps.size) % int(every)) == 0]
    return np.isin(np.asarray(steps, np.int64), grid)


def _wanted_steps(run, every: int, extra) -> np.ndarray:
    ps = np.asarray(run.position_steps, np.int64)
    want = ps[(np.arange(ps.size) % int(every)) == 0]
    if extra is not None:
        want = np.union1d(want, np.intersect1d(ps, np.asarray(extra, np.int64)))
    return want


def _records(df: pd.DataFrame, index: bool = True) -> dict:
    """DataFrame -> {column: list} (index as a column), JSON-friendly (NaN -> None)."""
    d = df.reset_index() if index else df
    out = {}
    for c in d.columns:
        v = d[c].to_numpy()
        if v.dtype.kind in "fc":
            out[str(c)] = [None if not np.isfinite(x) else float(x) for x in v]
        elif v.dtype.kind in "iub":
            out[str(c)] = [int(x) for x in v]
        else:
            out[str(c)] = [None if (isinstance(x, float) and np.isnan(x)) or x is pd.NA else
                           (x if isinstance(x, str) else (int(x) if isinstance(x, (int, np.integer))
                                                          else float(x))) for x in v]
    return out


def _fit_dict(fit) -> dict | None:
    return None if fit is None else fit.to_dict()


def reproduce(outdir, runs: pd.DataFrame, steps: pd.DataFrame, *, gamma_ss: float = 1.0,
              inference_p0_max: float = 3.85, s_large: int | None = None,
              detail: bool = True, infer_every: int = 10, structure_every: int = 5) -> dict:
    r"""Every number and table of docs/validation.md for one N, from a loaded sweep.

    Steps: the event types from the moduli of every pre-yield state (:func:`pre_yield_moduli`);
    :func:`~tissuestress.sim.mechanics.summarise` (G0, sigma_yield, rho_solid, chi, avalanche statistics, tau of type II
    and type I); the dual-state SGR fit; R_sigma,C(l) and R_sigma,F(omega) (:func:`stress_inference`,
    whole runs and the steady window); and with ``detail``: C(l) and theta of every stored
    state (:func:`state_structure`), :math:`C^*` of failure states with
    :math:`P(S \ge s_{large} | C^*)` (:func:`tissuestress.sim.avalanches.p_large_given_cstar`),
    :func:`~tissuestress.sim.mechanics.theta_statistics` for p0 < p0* (the SI's solid regime) and :func:`~tissuestress.sim.mechanics.calibration_by_p0`
    (the p0 whose yield stress exceeds 5 % of its maximum: the plastic regime).

    Parameters
    ----------
    outdir : path
        Sweep folder (runs with stored centres are needed for the structural parts).
    runs, steps : DataFrame
        One N (from :func:`tissuestress.sim.sweep.load_sweep`, filtered).
    gamma_ss : float
    inference_p0_max : float
        Pool the R curves over p0 up to this.
    s_large : int, optional
        Size threshold of :math:`P(S \ge s_{large} | C^*)` (default the paper's 25).
    detail : bool
    infer_every, structure_every : int
        Strain steps between the states used for the R curves, and for theta and the
        calibrations (the pre-yield states are always included in the structure).

    Returns
    -------
    dict
        JSON-friendly: ``numbers`` (headline numbers) and ``tables`` (the per-p0 tables and the
        data of every figure, as ``{column: list}``).
    """

    s_large = int(paper.value("s_large")) if s_large is None else int(s_large)
    steps = pre_yield_moduli(outdir, runs, steps)
    s = summarise(runs, steps, gamma_ss=gamma_ss)
    y = s["yield"]
    p0s = y.index.to_numpy(float)
    rho = s["solid"]["rho_solid"].reindex(p0s).to_numpy(float) if "solid" in s else None
    fit = None
    if rho is not None:
        try:
            fit = sgr_fit(s["chi"]["ratio"].reindex(p0s).to_numpy(float), rho,
                          y["sigma_yield"].to_numpy(float))
        except ValueError as exc:
            fit = {"error": str(exc)}
    inf_runs = runs[runs["p0"] <= inference_p0_max + 1e-9]
    stored = 1
    if "positions_every" in runs and runs["positions_every"].notna().any():
        stored = max(1, int(runs["positions_every"].max()))
    infer_every = max(1, int(infer_every) // stored)  # strides in stored states
    structure_every = max(1, int(structure_every) // stored)
    ev = s["events"]
    ss = ev[ev["gamma_before"] >= gamma_ss - 1e-12]
    inferred = {
        "inference": inference_numbers(*stress_inference(outdir, inf_runs, every=infer_every)),
        "inference_steady": inference_numbers(*stress_inference(
            outdir, inf_runs, gamma_min=gamma_ss, every=infer_every))}
    n = _headline_numbers(runs, s, ss, rho, fit, inferred)
    t = _summary_tables(s, ss, fit, p0s)
    if detail:
        pre = {rid: g["step_before"].to_numpy(np.int64) for rid, g in ev.groupby("run_id")}
        structure = state_structure(outdir, runs, every=structure_every, include=pre)
        l_star = n["inference"].get("sigma_xy", {}).get("l_star_mean_curve",
                                                        float(paper.value("l_star")))
        n["l_star_used"] = l_star
        _failure_tables(ss, structure, l_star, s_large, n, t)
        _theta_tables(runs, steps, ev, structure, gamma_ss, n, t)
        plastic = set(p0s[(y["sigma_yield"] > 0.05 * y["sigma_yield"].max()).to_numpy()])
        cal = calibration_by_p0(steps[steps["p0"].isin(plastic)], structure, l_star, every=1)
        if len(cal):
            t["calibration"] = _records(cal)
    return {"numbers": n, "tables": t}


def _headline_numbers(runs: pd.DataFrame, s: dict, ss: pd.DataFrame, rho, fit,
                      inferred: dict) -> dict:
    """The numbers of :func:`reproduce` from the runs table, ``s`` (the output of
    :func:`~tissuestress.sim.mechanics.summarise`), the steady window's events ``ss``,
    rho_solid (per p0, or None), the SGR fit and the inference numbers: counts, crossings,
    tau fits, flatness."""
    y, su, ev = s["yield"], s["start_up"], s["events"]
    p0s = y.index.to_numpy(float)
    n = {
        "n_cells": int(runs["n_cells"].iloc[0]),
        "n_runs": int(len(runs)),
        "runs_per_p0": {f"{p:.2f}": int(k) for p, k in runs.groupby("p0").size().items()},
        "threshold_G": s["threshold"], "threshold_rule": s["rule"],
        "p0_star": crossing(su.index, su["solid_fraction_0"], 0.5),
        "p0_yield_vanishes": crossing(p0s, y["sigma_yield"] / y["sigma_yield"].max(), 0.05),
        "p0_yield_vanishes_energy": crossing(p0s, y["sigma_e_yield"] / y["sigma_e_yield"].max(),
                                             0.05),
        "n_not_converged_steps": int(runs["n_not_converged"].sum()),
        "n_runs_not_all_converged": int((~runs["all_converged"].astype(bool)).sum()),
        "seconds_total": float(runs["seconds"].sum()),
        "seconds_per_run_median": float(runs["seconds"].median()),
        "n_events": int(len(ev)),
        "n_events_with_t1": int((ev["size"].fillna(0) >= 1).sum()),
        "n_events_typed": int(ev["type"].notna().sum()),
    }
    if rho is not None:
        n["coexistence_p0"] = [float(v) for v in p0s[(rho > 0) & (rho < 1)]]
    n["tau"] = _fit_dict(s["tau"])
    n["tau_type_I"] = _fit_dict(s["tau_type_I"])
    n["tau_truncated"] = _fit_dict(size_exponent(ss, model="truncated", interval="fisher"))
    n["tau_all_events_old_rule"] = _fit_dict(size_exponent(ev, types=None, model="truncated",
                                                           interval="fisher"))
    per_p0_tau = {}
    for p0, g in ss.groupby("p0"):
        f = size_exponent(g, x_min=1)
        if f is not None:
            per_p0_tau[f"{p0:.2f}"] = f.to_dict()
    n["tau_per_p0_xmin1"] = per_p0_tau
    if fit is not None and "error" not in fit:
        n["sgr"] = {"c": fit["c"], "k": fit["k"], "sse": fit["sse"]}
    elif fit is not None:
        n["sgr"] = fit
    n.update(inferred)
    pos = (y["sigma_yield"] > 0.05 * y["sigma_yield"].max()).to_numpy()
    n["energy_over_tension_yield"] = float(
        np.median((y["sigma_e_yield"] / y["sigma_yield"]).to_numpy()[pos]))
    n["S_s_flatness"] = _flatness(s["avalanche_stats"], ss)
    return n


def _summary_tables(s: dict, ss: pd.DataFrame, fit, p0s: np.ndarray) -> dict:
    """The per-p0 tables and size samples of :func:`reproduce` (``{column: list}``)."""
    sizes_ii = ss.loc[ss["type"] == "II", "size"].dropna().to_numpy(np.int64)
    sizes_i = ss.loc[ss["type"] == "I", "size"].dropna().to_numpy(np.int64)
    drops_ii = ss.loc[(ss["type"] == "II") & (ss["drop"] > 0), "drop"].to_numpy(float)
    t = {"start_up": _records(s["start_up"]), "yield": _records(s["yield"]),
         "chi": _records(s["chi"]), "avalanche_stats": _records(s["avalanche_stats"]),
         "sizes_type_II": [int(v) for v in sizes_ii[sizes_ii >= 1]],
         "sizes_type_I": [int(v) for v in sizes_i[sizes_i >= 1]],
         "scaled_drops_type_II": ([float(v) for v in scaled_drops(drops_ii)]
                                  if drops_ii.size else [])}
    if "solid" in s:
        t["solid"] = _records(s["solid"])
        t["pdf"] = _records(s["pdf"], index=False)
    if fit is not None and "error" not in fit:
        t["sgr_predicted"] = {"p0": [float(v) for v in p0s],
                              "sigma": [None if not np.isfinite(v) else float(v)
                                        for v in fit["predicted"]]}
    return t


def _failure_tables(ss: pd.DataFrame, structure: dict, l_star: float, s_large: int,
                    n: dict, t: dict) -> None:
    """C* of the failure states and P(S >= s_large | C*) of the solid regime, into n and t."""
    fc = failure_c_star(ss, structure, l_star)
    fc = fc[fc["size"].fillna(0).astype(int) >= 1]
    solid = fc[fc["p0"] < float(paper.value("p0_star")) - 1e-9]
    if len(solid) >= 10:
        bins = np.quantile(solid["c_star"], np.linspace(0, 1, 6))
        tab = p_large_given_cstar(solid["c_star"], solid["size"].astype(float), s_large,
                                  bins=bins)
        t["p_large"] = _records(tab, index=False)
        n["p_large"] = {"s_large": s_large, "n_failure_states": int(len(solid)),
                        "p_low_cstar": float(tab.iloc[0]["p"]),
                        "p_high_cstar": float(tab.iloc[-1]["p"]),
                        "spearman": _spearman(solid["c_star"], solid["size"])}
        # the paper's 25 is for N = 400; also the size reached by the largest 10 % here
        s_scaled = max(2, int(round(np.quantile(solid["size"].astype(float), 0.9))))
        tab2 = p_large_given_cstar(solid["c_star"], solid["size"].astype(float), s_scaled,
                                   bins=bins)
        t["p_large_scaled"] = _records(tab2, index=False)
        n["p_large"]["s_scaled"] = s_scaled
    t["failure"] = _records(fc[["p0", "c_star", "theta", "size", "type"]], index=False)


def _theta_tables(runs: pd.DataFrame, steps: pd.DataFrame, ev: pd.DataFrame, structure: dict,
                  gamma_ss: float, n: dict, t: dict) -> None:
    """theta against the next avalanche for the runs of p0 below the SI's bound, into n and t."""
    solid_runs = set(runs.loc[runs["p0"] < float(paper.value("theta_p0_max")) - 1e-9, "run_id"])
    ths = {rid: rec for rid, rec in structure.items() if rid == "l_grid" or rid in solid_runs}
    if len(ths) <= 1:
        return
    th = theta_statistics(steps, ev[ev["run_id"].isin(set(ths))], ths, gamma_ss=gamma_ss, bins=6)
    if len(th) >= 3:
        t["theta"] = _records(th, index=False)
        n["theta"] = {"spearman_theta_S": _spearman(th["theta_mid"], th["S_mean"]),
                      "spearman_theta_p_yield": _spearman(th["theta_mid"], th["p_yield"])}


def propagation_summary(outdir, runs: pd.DataFrame, events: pd.DataFrame, *,
                        n_dt: int = 4, bin_width: float = 1.0, strip: float = 1.0,
                        x_exclude: float = 0.5, min_size: int = 5) -> dict | None:
    r"""The propagation field :math:`\phi(\mathbf r, \Delta t)` of the T1s inside the type-II
    avalanches of runs recorded with ``record_intra_t1`` (paper Fig. propagation).

    Pairs of T1s of one avalanche (at least ``min_size`` T1s) are binned in
    :math:`\Delta x, \Delta y` (``bin_width`` cell spacings, minimum image in the sheared box)
    and in :math:`\Delta t` (FIRE iterations; ``n_dt`` bins of equal pair count up to the
    90 % quantile of the lags); :func:`tissuestress.sim.propagation.propagation_profiles` gives
    :math:`\phi_x`, :math:`\phi_y` (strips :math:`|y|, |x| \le` ``strip``), the
    :math:`\phi_x` peak separation and the FWHM of :math:`\phi_y`. The growth rates are
    least-squares slopes against :math:`\Delta t` with their standard errors.

    Returns
    -------
    dict or None
        JSON-friendly (``phi``, edges, ``phi_x``, ``phi_y``, ``x``, ``y``, ``table``,
        ``n_avalanches``, ``n_t1``, ``slopes``); None without intra-minimisation T1s.
    """

    parts, box = [], None
    for rid in runs["run_id"]:
        run = load_run(Path(outdir) / rid)
        if not run.params.get("record_intra_t1"):
            continue
        ev = events[(events["run_id"] == rid) & (events["type"] == "II")
                    & (events["size"].fillna(0).astype(int) >= min_size)]
        if ev.empty:
            continue
        t1 = t1_in_avalanches(run.t1, ev, steps=run.steps)
        t1 = t1[t1["lost_i"] >= 0]
        t1["avalanche"] = rid + ":" + t1["avalanche"].astype(str)
        parts.append(t1)
        box = (run.final.box.lx, run.final.box.ly)
    if not parts:
        return None
    t1 = pd.concat(parts, ignore_index=True)
    t1["iteration"] = t1["iteration"] - t1.groupby("avalanche")["iteration"].transform("min")
    lags = []
    for _, g in t1.groupby("avalanche"):
        it = np.sort(g["iteration"].to_numpy(float))
        if it.size > 1:
            d = it[None, :] - it[:, None]
            lags.append(d[d > 0])
    lags = np.concatenate(lags) if lags else np.array([1.0])
    top = float(np.quantile(lags, 0.9))
    dt_edges = np.unique(np.r_[0.5, np.quantile(lags[lags <= top], np.linspace(0, 1, n_dt + 1))
                               [1:]])
    half = 0.5 * min(box)
    r_edges = np.arange(-half, half + 1e-9, bin_width)
    if r_edges.size % 2 == 0:  # an odd number of edges puts 0 in the middle of a bin
        r_edges = np.linspace(-half, half, r_edges.size + 1)
    field = propagation_field(t1, r_edges, dt_edges, box=(box[0], box[1], "gamma_box"))
    prof = propagation_profiles(field, strip=strip, x_exclude=x_exclude)
    tab = prof.table

    def slope(col):
        ok = np.isfinite(tab[col].to_numpy(float))
        if ok.sum() < 3:
            return {"slope": None, "stderr": None}

        r = stats.linregress(tab["dt"][ok], tab[col][ok])
        return {"slope": float(r.slope), "stderr": float(r.stderr)}

    return {"phi": field.phi.tolist(), "dt_edges": [float(v) for v in field.dt_edges],
            "x_edges": [float(v) for v in field.x_edges],
            "y_edges": [float(v) for v in field.y_edges],
            "phi_x": np.nan_to_num(prof.phi_x).tolist(),
            "phi_y": np.nan_to_num(prof.phi_y).tolist(),
            "x": [float(v) for v in prof.x], "y": [float(v) for v in prof.y],
            "table": _records(tab, index=False),
            "n_avalanches": int(t1["avalanche"].nunique()), "n_t1": int(len(t1)),
            "p0": sorted(float(v) for v in runs["p0"].unique()),
            "slopes": {"peak_separation": slope("peak_separation"), "fwhm_y": slope("fwhm_y")}}


def replay_summary(outdir, runs: pd.DataFrame, events: pd.DataFrame, *, n_samples: int = 40,
                   before=(0, 20, 40), max_triggers: int = 30) -> dict | None:
    r"""One avalanche re-run (:func:`tissuestress.sim.replay.trace_avalanche`) and avalanches
    triggered at many edges of one configuration (:func:`tissuestress.sim.replay.trigger_avalanches`).

    The avalanche is the largest type-II event among ``runs``; its pre-yield state is traced.
    Triggers: the short edges near 135 degrees (:func:`tissuestress.sim.avalanches.trigger_edges`,
    :math:`l \le 0.3`, within 20 degrees; at most ``max_triggers``) of the pre-yield state and of
    the states ``before`` steps earlier, each shrunk by hand in turn.

    Returns
    -------
    dict or None
        ``event`` (run, step, size, p0), ``trace`` (table), ``n_affine``, ``n_iter``,
        ``triggers`` (table with ``state`` = steps before the failure), ``trigger_stats``.
    """

    ev = events[(events["type"] == "II") & events["run_id"].isin(set(runs["run_id"]))]
    ev = ev[ev["size"].notna()]
    if ev.empty:
        return None
    best = ev.loc[ev["size"].astype(int).idxmax()]
    run = load_run(Path(outdir) / best["run_id"])
    if run.positions is None:
        return None
    states = dict(zip(run.position_steps, run.states(), strict=True))
    k = int(best["step_before"])
    if k not in states:
        return None
    p0 = float(best["p0"])
    ka = float(run.params.get("kappa_a", 0.0))
    fire = FireOptions(**run.params["fire"]) if "fire" in run.params else None
    dg = float(run.params.get("dgamma", 2e-3))
    tr = trace_avalanche(states[k], p0, ka, dgamma=dg, fire=fire, n_samples=n_samples)
    rows = []
    for back in before:
        if k - back not in states:
            continue
        st = states[k - back]
        cand = trigger_edges(sim_edges(st), max_length=0.3, tolerance=20.0)
        cand = cand.nsmallest(max_triggers, "l")
        tg = trigger_avalanches(st, p0, ka, pairs=cand, fire=fire)
        tg["l"] = cand["l"].to_numpy()
        tg["angle"] = cand["angle"].to_numpy()
        tg["state"] = f"{back} steps before failure"
        tg["sigma_state"] = float(tension_stress(st, p0, ka)[0, 1])
        rows.append(tg)
    trig = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    stats_ = {}
    for name, g in (trig.groupby("state", sort=False) if len(trig) else []):
        s = g["size"].to_numpy(float)
        stats_[name] = {"n": int(s.size), "median": float(np.median(s)), "min": int(s.min()),
                        "max": int(s.max()), "q10": float(np.quantile(s, 0.1)),
                        "q90": float(np.quantile(s, 0.9)),
                        "frac_healed": float(np.mean(g["size"] == 0)),
                        "sigma": float(g["sigma_state"].iloc[0])}
    return {"event": {"run_id": str(best["run_id"]), "step": k, "size": int(best["size"]),
                      "p0": p0, "n_cells": int(run.params.get("n_cells", 0))},
            "trace": _records(tr.table, index=False), "n_affine": int(tr.n_affine),
            "n_iter": int(tr.n_iter), "converged": bool(tr.converged),
            "triggers": _records(trig[["state", "cell_i", "cell_j", "l", "angle", "push",
                                       "size", "stayed", "sigma_drop", "energy_drop"]],
                                 index=False) if len(trig) else {},
            "trigger_stats": stats_}


def _spearman(a, b) -> dict:

    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return {"rho": None, "p": None, "n": int(ok.sum())}
    r = stats.spearmanr(a[ok], b[ok])
    return {"rho": float(r.statistic), "p": float(r.pvalue), "n": int(ok.sum())}


def _flatness(stats_table: pd.DataFrame, events: pd.DataFrame) -> dict:
    """Does the mean size vary with p0? Kruskal-Wallis over p0 of the sizes, S and S_s."""

    out = {}
    for name, sel in (("S", events["size"].fillna(0).astype(int) >= 1),
                      ("S_s", (events["type"] == "II") & (events["size"].fillna(0).astype(int)
                                                           >= 1))):
        groups = [g["size"].astype(float).to_numpy() for _, g in events[sel].groupby("p0")
                  if len(g) >= 5]
        if len(groups) >= 2:
            h = stats.kruskal(*groups)
            out[name] = {"kruskal_H": float(h.statistic), "p": float(h.pvalue),
                         "n_p0": len(groups)}
    return out


# ----------------------------------------------------------------- the summary of validate


def validation_summary(run_dir, grid: dict, others=(), *, gamma_ss: float = 1.0,
                       inference_p0_max: float = 3.85, protocol: dict | None = None) -> dict:
    """The summary JSON of ``tissuestress validate`` from the finished runs of a sweep folder.

    Parameters
    ----------
    run_dir : path
        Sweep folder (:func:`tissuestress.sim.sweep.run_sweep`).
    grid : dict
        Parameter grid of the main N (:func:`tissuestress.sim.sweep.expand_grid`).
    others : sequence of dict
        Grids of other N, for the finite-size table (each needs two p0 at least).
    gamma_ss, inference_p0_max : float
        As in :func:`reproduce`.
    protocol : dict, optional
        Results of scripts/protocol_study.py, passed through.

    Returns
    -------
    dict
        ``main`` (:func:`reproduce` of the main grid), ``finite_size`` (one row per N),
        ``excluded_runs`` (runs whose gamma = 0 minimisation did not converge),
        ``propagation`` and ``replay`` (on the largest N that has what they need, or None),
        ``protocol``, ``grid`` and ``others``.

    Raises
    ------
    ValueError
        No finished run in ``run_dir``, or none of the main grid.
    """
    runs_all, steps_all = load_sweep(run_dir)
    if runs_all.empty:
        raise ValueError(f"{run_dir}: no finished runs")
    runs, steps, bad = _select(runs_all, steps_all, grid)
    if runs.empty:
        seeds = list(grid["seed"])
        raise ValueError(f"{run_dir}: no finished run of the main grid (N = {grid['n_cells']}, "
                         f"{len(seeds)} seed(s) from {min(seeds)} to {max(seeds)})")
    main = reproduce(run_dir, runs, steps, gamma_ss=gamma_ss, inference_p0_max=inference_p0_max)
    excluded = _excluded(bad)
    fs = [_finite_size_row(main["numbers"], grid)]
    extra = {}
    for g in others:
        r2, s2, b2 = _select(runs_all, steps_all, g)
        excluded += _excluded(b2)
        if len(r2) and r2["p0"].nunique() >= 2:
            other = reproduce(run_dir, r2, s2, gamma_ss=gamma_ss,
                              inference_p0_max=inference_p0_max, detail=False)
            fs.append(_finite_size_row(other["numbers"], g))
            extra[g["n_cells"]] = (r2, s2)
    # propagation and the replays on the largest N that has what they need
    prop = replay = None
    for n_cells in sorted(extra, reverse=True) + [grid["n_cells"]]:
        r2, s2 = extra.get(n_cells, (runs, steps))
        s2 = pre_yield_moduli(run_dir, r2, s2)
        ev = avalanche_events(s2, threshold=main["numbers"]["threshold_G"])
        if prop is None:
            sel = r2[r2["p0"] <= float(paper.value("p0_star")) + 1e-9]
            prop = propagation_summary(run_dir, sel, ev)
        if replay is None:
            near = r2[abs(r2["p0"] - r2["p0"].min()) < 1e-9]
            replay = replay_summary(run_dir, near, ev)
    return {"main": main, "finite_size": fs, "excluded_runs": excluded, "propagation": prop,
            "replay": replay, "protocol": protocol, "grid": grid, "others": list(others)}


def _select(runs, steps, grid):
    """The finished runs in ``grid`` minus those whose start did not converge, their steps,
    and the runs left out."""
    want = {run_id(p) for p in expand_grid(grid)}
    runs = runs[runs["run_id"].isin(want)]
    bad = runs[~runs["init_converged"].astype(bool)] if "init_converged" in runs else runs[:0]
    runs = runs[~runs["run_id"].isin(set(bad["run_id"]))]
    return runs, steps[steps["run_id"].isin(set(runs["run_id"]))], bad


def _excluded(bad: pd.DataFrame) -> list[dict]:
    return [{"run_id": r["run_id"], "init_residual": float(r["init_residual"])}
            for _, r in bad.iterrows()]


def _finite_size_row(n: dict, grid: dict) -> dict:
    """One row of the finite-size table from the numbers of :func:`reproduce`."""
    it = n.get("inference", {}).get("sigma_xy", {})
    tau = n.get("tau") or {}
    return {"n_cells": n["n_cells"], "n_runs": n["n_runs"],
            "seeds_per_p0": max(n["runs_per_p0"].values()), "p0": grid["p0"],
            "gamma_max": grid["gamma_max"], "cpu_minutes": n["seconds_total"] / 60,
            "p0_star": n["p0_star"], "p0_yield_vanishes": n["p0_yield_vanishes"],
            "coexistence_p0": n.get("coexistence_p0", []), "tau": tau.get("tau"),
            "tau_interval": tau.get("tau_interval"), "s_c": tau.get("s_c"),
            "tau_n": tau.get("n"), "tau_x_min": tau.get("x_min"),
            "k": n.get("sgr", {}).get("k"), "l_star": it.get("l_star_mean_curve"),
            "r_c_max": it.get("r_c_max_mean_curve"),
            "omega_star": it.get("omega_star_mean_curve")}
