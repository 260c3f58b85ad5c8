r"""Per-ensemble mechanics of sheared tissues, from a loaded sweep (:func:`sweep.load_sweep`).

Inputs are the two tables of :func:`tissuestress.sim.sweep.load_sweep`: ``runs`` (one row per
run, with ``p0``, ``seed``, ``G0``, ...) and ``steps`` (one row per minimised state, with
``run_id``, ``p0``, ``gamma``, ``energy``, ``sigma_xy`` (tension stress, the paper's
:math:`\sigma`), ``sigma_e_xy`` (energy stress), ``n_t1``, ``G`` (NaN where not computed)).
Outputs are DataFrames indexed by ``p0``. Definitions (paper main text and Methods;
docs/physics.md, "Yield stress and the paper's numbers"):

* **Start-up modulus** :math:`G_0(p_0)`: the Born-Huang :math:`G` of the minimised
  :math:`\gamma = 0` state (paper Fig. SGR a, top), averaged over seeds; also the initial
  slope :math:`\partial\sigma/\partial\gamma` of both stress measures over the first steps
  before the first T1 (the paper's definition :math:`G_0 = \lim_{\gamma\to0}
  \partial\sigma/\partial\gamma`; for the energy stress it equals the Born-Huang G, for the
  tension stress it need not).
* **Yield stress** :math:`\sigma_{yield}(p_0)` (main text Eq. ``yield``): the mean stress over
  the steady window :math:`\gamma \ge \gamma_{ss}` (default 1), per run, then mean and
  standard error over runs; for both stress measures.
* **Solid fraction** :math:`\rho_{solid}(p_0)`: fraction of states in the steady window with
  :math:`G > G_c`. Rule for :math:`G_c`: Otsu's threshold of :math:`\log_{10}|G|` pooled over
  *all* states of the sweep (:func:`otsu_threshold`), used when
  the pooled sample has both a floor peak (some :math:`|G| < 10^{-8}`) and a solid peak (some
  :math:`G > 10^{-4}`); otherwise the fixed :math:`G_c = 10^{-6}` (between the numerical floor
  ~1e-11 and the smallest solid moduli ~1e-3). States with :math:`G < -10^{-8}` (not minima)
  count as not solid and are reported.
* :math:`\chi \propto \langle\Delta E\rangle/\langle E\rangle` (main text Eq. ``chi``): we
  compute ``ratio`` = (mean total energy released per stress drop with at least one T1 in the
  steady window, :math:`\Delta E = \varepsilon_{before} - \varepsilon_{after}`) / (mean energy
  per cell :math:`\varepsilon/N` of the solid states in the steady window). The paper does not
  give the proportionality constant; :func:`sgr_fit` fits it together with :math:`k`.
* **Avalanches**: :func:`tissuestress.sim.avalanches.find_avalanches` on the tension stress of each
  run (one event per dropping step), sizes S = T1 count, type I / II from the modulus of the
  pre-yield state (:func:`pre_yield_moduli` computes it for every event from stored centres);
  the exponent of type-II events by :func:`tissuestress.theory.powerlaw.fit` (power law with an
  exponential cutoff, joint MLE; :func:`size_exponent`); :math:`\bar S`,
  :math:`\overline{\Delta\sigma}`, :math:`\bar S_s` per p0 (:func:`avalanche_statistics`).
* **Structure of the recorded states** (:func:`state_structure`): C(l) and :math:`\theta` per
  state; :math:`C^*` of failure states (:func:`failure_c_star`), :func:`theta_statistics`,
  the calibrations' exponents per p0 (:func:`calibration_by_p0`).
* **The reproduction**: :func:`reproduce` (every number and table of docs/validation.md for one
  N), :func:`propagation_summary` (:math:`\phi(\mathbf r, \Delta t)`), :func:`replay_summary`
  (one avalanche traced, triggers). The paper's values: :mod:`tissuestress.theory.paper`.
"""

from __future__ import annotations

import warnings as _w
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats
from scipy import stats as _st

from tissuestress import io
from tissuestress.io import atomic_path
from tissuestress.junctions import edges
from tissuestress.sim.avalanches import (
    find_avalanches,
    p_large_given_cstar,
    scaled_drops,
    t1_in_avalanches,
    trigger_edges,
    wilson_interval,
)
from tissuestress.sim.energy import tension_stress
from tissuestress.sim.fire import FireOptions
from tissuestress.sim.modulus import shear_modulus
from tissuestress.sim.propagation import propagation_field, propagation_profiles
from tissuestress.sim.replay import trace_avalanche, trigger_avalanches
from tissuestress.sim.rigidity import (
    FIXED_THRESHOLD,
    FLOOR,
    SOLID_MIN,
    modulus_threshold,
)
from tissuestress.sim.runs import load_run
from tissuestress.sim.shear import edges as sim_edges
from tissuestress.sim.state import State as sim_State
from tissuestress.stress import inference
from tissuestress.stress.inference import InferenceWarning, fit_exponential, fit_power_law
from tissuestress.theory import paper, powerlaw, sgr
from tissuestress.theory.paper import PAPER

__all__ = [
    "FLOOR",
    "SOLID_MIN",
    "FIXED_THRESHOLD",
    "steady",
    "initial_slope",
    "start_up_modulus",
    "yield_stress",
    "solid_fraction",
    "modulus_pdf",
    "avalanche_events",
    "chi_ratio",
    "size_exponent",
    "pre_yield_moduli",
    "state_structure",
    "avalanche_statistics",
    "failure_c_star",
    "theta_statistics",
    "calibration_by_p0",
    "inference_numbers",
    "reproduce",
    "propagation_summary",
    "replay_summary",
    "crossing",
    "sgr_fit",
    "stress_inference",
    "summarise",
    "COMPARED",
    "paper_comparison",
]


#: the quantities :func:`paper_comparison` compares (values and sources: :mod:`tissuestress.theory.paper`)
COMPARED = ("p0_star", "p0_yield_vanishes", "k", "tau", "l_star", "r_c_min", "omega_star")

_STEP_NEEDS = ("run_id", "p0", "gamma", "sigma_xy", "sigma_e_xy", "energy", "n_t1", "G")


def _check_steps(steps: pd.DataFrame, need=_STEP_NEEDS) -> pd.DataFrame:
    if not isinstance(steps, pd.DataFrame):
        raise ValueError(f"steps must be a DataFrame, got {type(steps).__name__}")
    missing = [c for c in need if c not in steps.columns]
    if missing:
        raise ValueError(f"steps table lacks column(s) {missing} (use sweep.load_sweep)")
    if steps.empty:
        raise ValueError("the steps table is empty (no finished runs?)")
    return steps


def _mean_sem(values) -> tuple[float, float, int]:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.nan, np.nan, 0
    sem = float(np.std(v, ddof=1) / np.sqrt(v.size)) if v.size > 1 else np.nan
    return float(np.mean(v)), sem, int(v.size)


def steady(steps: pd.DataFrame, gamma_ss: float = 1.0) -> pd.DataFrame:
    """The states of the steady-shear window, accumulated strain ``gamma >= gamma_ss``."""
    _check_steps(steps, ("gamma",))
    if not np.isfinite(gamma_ss) or gamma_ss < 0:
        raise ValueError(f"gamma_ss must be finite and >= 0, got {gamma_ss}")
    return steps[steps["gamma"] >= gamma_ss - 1e-12]


def initial_slope(gamma, sigma, n_t1=None, gamma_fit: float = 0.02) -> float:
    r"""Start-up slope :math:`\partial\sigma/\partial\gamma` by least squares over the first states.

    Uses the states with :math:`\gamma - \gamma_0 \le` ``gamma_fit`` up to (not including) the
    first step with a T1 (a plastic event ends the elastic branch).

    Parameters
    ----------
    gamma, sigma : array_like, shape (n,)
        Strain and stress of consecutive states (units: stress per unit strain is K_P).
    n_t1 : array_like of int, shape (n,), optional
        T1 count of the step that produced each state.
    gamma_fit : float
        Strain window of the fit.

    Returns
    -------
    float
        The slope (K_P), NaN when fewer than two states are usable.
    """
    g = np.asarray(gamma, float).ravel()
    s = np.asarray(sigma, float).ravel()
    if g.size != s.size:
        raise ValueError(f"gamma and sigma differ in length ({g.size} vs {s.size})")
    if not gamma_fit > 0:
        raise ValueError(f"gamma_fit must be positive, got {gamma_fit}")
    keep = (g - g[0]) <= gamma_fit + 1e-12
    if n_t1 is not None:
        t = np.asarray(n_t1).ravel()
        if t.size != g.size:
            raise ValueError("n_t1 must have the length of gamma")
        first = np.flatnonzero(t[1:] > 0)
        if first.size:
            keep[first[0] + 1:] = False
    keep &= np.isfinite(s)
    if keep.sum() < 2:
        return np.nan
    return float(np.polyfit(g[keep], s[keep], 1)[0])


def start_up_modulus(runs: pd.DataFrame, steps: pd.DataFrame | None = None, *,
                     threshold: float | None = None, gamma_fit: float = 0.02) -> pd.DataFrame:
    r"""Start-up shear modulus :math:`G_0(p_0)` (paper Fig. SGR a, top).

    Parameters
    ----------
    runs : DataFrame
        From :func:`sweep.load_sweep` (columns ``p0``, ``G0``).
    steps : DataFrame, optional
        With it, also the initial slopes of both stresses (:func:`initial_slope`).
    threshold : float, optional
        Solid if :math:`G_0 >` threshold (default :data:`FIXED_THRESHOLD`).
    gamma_fit : float

    Returns
    -------
    DataFrame indexed by p0
        ``n_runs``, ``G0_mean``, ``G0_sem``, ``G0_median``, ``solid_fraction_0`` (fraction of
        runs whose :math:`G_0 >` threshold); with ``steps``: ``slope_e_mean``, ``slope_e_sem``
        (energy stress) and ``slope_t_mean``, ``slope_t_sem`` (tension stress).
    """
    if "G0" not in runs.columns or "p0" not in runs.columns:
        raise ValueError("runs table needs columns p0 and G0 (use sweep.load_sweep)")
    thr = FIXED_THRESHOLD if threshold is None else float(threshold)
    rows = []
    slopes = {}
    if steps is not None:
        _check_steps(steps)
        for rid, st in steps.groupby("run_id", sort=False):
            st = st.sort_values("gamma")
            slopes[rid] = (
                initial_slope(st["gamma"], st["sigma_e_xy"], st["n_t1"], gamma_fit),
                initial_slope(st["gamma"], st["sigma_xy"], st["n_t1"], gamma_fit),
            )
    for p0, grp in runs.groupby("p0"):
        g0 = grp["G0"].to_numpy(float)
        m, se, n = _mean_sem(g0)
        row = {"p0": p0, "n_runs": n, "G0_mean": m, "G0_sem": se,
               "G0_median": float(np.nanmedian(g0)) if n else np.nan,
               "solid_fraction_0": float(np.mean(g0[np.isfinite(g0)] > thr)) if n else np.nan}
        if steps is not None:
            se_, st_ = zip(*[slopes.get(r, (np.nan, np.nan)) for r in grp["run_id"]],
                           strict=True)
            row["slope_e_mean"], row["slope_e_sem"], _ = _mean_sem(se_)
            row["slope_t_mean"], row["slope_t_sem"], _ = _mean_sem(st_)
        rows.append(row)
    return pd.DataFrame(rows).set_index("p0")


def yield_stress(steps: pd.DataFrame, gamma_ss: float = 1.0) -> pd.DataFrame:
    r"""Steady-state yield stress :math:`\sigma_{yield}(p_0)`, both stress measures.

    Each run's mean stress over :math:`\gamma \ge \gamma_{ss}`, then mean and standard error
    over the runs of each p0 (runs are independent; states within a run are not).

    Returns
    -------
    DataFrame indexed by p0
        ``n_runs``, ``n_states``, ``sigma_yield`` and ``sigma_yield_sem`` (tension stress),
        ``sigma_e_yield`` and ``sigma_e_yield_sem`` (energy stress), units K_P sqrt(A0).
    """
    _check_steps(steps, ("run_id", "p0", "gamma", "sigma_xy", "sigma_e_xy"))
    st = steady(steps, gamma_ss)
    if st.empty:
        raise ValueError(f"no state with gamma >= gamma_ss = {gamma_ss}")
    per_run = st.groupby(["p0", "run_id"])[["sigma_xy", "sigma_e_xy"]].mean()
    n_states = st.groupby("p0").size()
    rows = []
    for p0, grp in per_run.groupby(level="p0"):
        t, t_se, n = _mean_sem(grp["sigma_xy"])
        e, e_se, _ = _mean_sem(grp["sigma_e_xy"])
        rows.append({"p0": p0, "n_runs": n, "n_states": int(n_states[p0]), "sigma_yield": t,
                     "sigma_yield_sem": t_se, "sigma_e_yield": e, "sigma_e_yield_sem": e_se})
    return pd.DataFrame(rows).set_index("p0")






def solid_fraction(steps: pd.DataFrame, threshold: float | None = None,
                   gamma_ss: float = 1.0) -> pd.DataFrame:
    r"""Solid fraction :math:`\rho_{solid}(p_0)` of the steady-state states (paper Fig. SGR b).

    Parameters
    ----------
    steps : DataFrame
        Needs ``G`` on some states (``modulus_every`` in the sweep).
    threshold : float, optional
        :math:`G_c`; default :func:`modulus_threshold` of all moduli in ``steps`` (pooled over
        p0, so one threshold for the whole sweep).
    gamma_ss : float

    Returns
    -------
    DataFrame indexed by p0
        ``n_states`` (with G), ``rho_solid`` (pooled fraction), ``rho_solid_sem`` (standard
        error over runs of the per-run fraction), ``n_unstable`` (G < -1e-8), ``threshold``,
        ``rule``.
    """
    _check_steps(steps, ("run_id", "p0", "gamma", "G"))
    if threshold is None:
        thr, rule = modulus_threshold(steps["G"])
    else:
        thr, rule = float(threshold), "given"
    st = steady(steps, gamma_ss)
    st = st[np.isfinite(st["G"].to_numpy(float))]
    if st.empty:
        raise ValueError("no state with a shear modulus in the steady window "
                         "(run the sweep with modulus_every)")
    solid = st["G"].to_numpy(float) > thr
    st = st.assign(_solid=solid, _unstable=st["G"].to_numpy(float) < -FLOOR)
    rows = []
    for p0, grp in st.groupby("p0"):
        per_run = grp.groupby("run_id")["_solid"].mean()
        _, sem, _ = _mean_sem(per_run)
        rows.append({"p0": p0, "n_states": len(grp), "rho_solid": float(grp["_solid"].mean()),
                     "rho_solid_sem": sem, "n_unstable": int(grp["_unstable"].sum()),
                     "threshold": thr, "rule": rule})
    return pd.DataFrame(rows).set_index("p0")


def modulus_pdf(steps: pd.DataFrame, bins=None, gamma_ss: float = 1.0) -> pd.DataFrame:
    r"""p.d.f. of :math:`\log_{10}|G|` per p0 over the steady window (paper Fig. SGR b).

    Parameters
    ----------
    bins : array_like, optional
        Edges in :math:`\log_{10}|G|` (default -14 .. 1 in steps of 0.25).

    Returns
    -------
    DataFrame
        Columns ``p0``, ``log10_G_lo``, ``log10_G_hi``, ``density`` (per unit
        :math:`\log_{10}G`, integrating to 1 per p0), ``count``.
    """
    _check_steps(steps, ("p0", "gamma", "G"))
    edges = np.arange(-14.0, 1.0001, 0.25) if bins is None else np.asarray(bins, float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError("bins must be an increasing 1-D array of at least two edges")
    st = steady(steps, gamma_ss)
    st = st[np.isfinite(st["G"].to_numpy(float))]
    rows = []
    for p0, grp in st.groupby("p0"):
        lg = np.log10(np.maximum(np.abs(grp["G"].to_numpy(float)), 1e-300))
        lg = np.clip(lg, edges[0], edges[-1])
        cnt, _ = np.histogram(lg, edges)
        dens = cnt / (cnt.sum() * np.diff(edges)) if cnt.sum() else cnt * np.nan
        rows.append(pd.DataFrame({"p0": p0, "log10_G_lo": edges[:-1], "log10_G_hi": edges[1:],
                                  "density": dens, "count": cnt}))
    if not rows:
        raise ValueError("no state with a shear modulus in the steady window")
    return pd.concat(rows, ignore_index=True)


def avalanche_events(steps: pd.DataFrame, gamma_ss: float = 0.0, *, stress: str = "sigma_xy",
                     min_drop: float = 1e-9, threshold: float | None = None) -> pd.DataFrame:
    """Stress-drop events of every run (:func:`tissuestress.sim.avalanches.find_avalanches`).

    Parameters
    ----------
    steps : DataFrame
    gamma_ss : float
        Keep events whose pre-yield state has ``gamma >= gamma_ss`` (default: all).
    stress : {"sigma_xy", "sigma_e_xy"}
        Stress series whose drops define events (default the paper's tension stress).
    min_drop : float
        Noise threshold on the drop (stress units).
    threshold : float, optional
        :math:`G_c` for the event type (default :func:`modulus_threshold` of the sweep).

    The type of an event needs :math:`G` at its pre-yield state: the column ``G_pre_yield``
    (from :func:`pre_yield_moduli`) is used where finite, else ``G``.

    Returns
    -------
    DataFrame
        The event table of ``find_avalanches`` plus ``run_id``, ``p0``, ``n_cells``.
    """

    _check_steps(steps)
    if stress not in ("sigma_xy", "sigma_e_xy"):
        raise ValueError(f"stress must be 'sigma_xy' or 'sigma_e_xy', got {stress!r}")
    thr = modulus_threshold(steps["G"])[0] if threshold is None else float(threshold)
    parts = []
    for rid, st in steps.groupby("run_id", sort=False):
        st = st.sort_values("gamma")
        if len(st) < 2:
            continue
        g = st["G"].to_numpy(float)
        if "G_pre_yield" in st.columns:
            pre = st["G_pre_yield"].to_numpy(float)
            g = np.where(np.isfinite(pre), pre, g)
        ev = find_avalanches(st["gamma"].to_numpy(), st[stress].to_numpy(),
                             st["n_t1"].to_numpy(), st["energy"].to_numpy(), min_drop=min_drop,
                             G=g, solid_threshold=thr)
        ev = ev[ev["gamma_before"] >= gamma_ss - 1e-12]
        ev.insert(0, "p0", st["p0"].iloc[0])
        ev.insert(0, "run_id", rid)
        if "n_cells" in st.columns:
            ev["n_cells"] = st["n_cells"].iloc[0]
        parts.append(ev)
    if not parts:
        raise ValueError("no run with at least two states")
    return pd.concat(parts, ignore_index=True)


def chi_ratio(steps: pd.DataFrame, gamma_ss: float = 1.0, threshold: float | None = None,
              events: pd.DataFrame | None = None) -> pd.DataFrame:
    r"""The ratio :math:`\langle\Delta E\rangle/\langle E\rangle` behind :math:`\chi` (Eq. ``chi``).

    :math:`\langle\Delta E\rangle`: mean total energy released by the stress drops with at
    least one T1 whose pre-yield state is in the steady window. :math:`\langle E\rangle`: mean
    energy per cell (:math:`\varepsilon/N`) of the steady-window states that are solid
    (:math:`G > G_c`). Energies in units :math:`K_P A_0`.

    Parameters
    ----------
    steps : DataFrame
        Needs ``n_cells`` (as from ``load_sweep``).
    gamma_ss, threshold
        As in :func:`solid_fraction`.
    events : DataFrame, optional
        From :func:`avalanche_events` (computed if not given).

    Returns
    -------
    DataFrame indexed by p0
        ``n_events``, ``mean_dE``, ``n_solid_states``, ``mean_E_solid``, ``ratio`` (NaN
        without events or without solid states).
    """
    _check_steps(steps, _STEP_NEEDS + ("n_cells",))
    thr = modulus_threshold(steps["G"])[0] if threshold is None else float(threshold)
    if events is None:
        events = avalanche_events(steps, gamma_ss, threshold=thr)
    ev = events[(events["gamma_before"] >= gamma_ss - 1e-12)
                & (events["size"].fillna(0).astype(int) >= 1)]
    st = steady(steps, gamma_ss)
    st = st[np.isfinite(st["G"].to_numpy(float)) & (st["G"].to_numpy(float) > thr)]
    rows = []
    for p0 in sorted(steps["p0"].unique()):
        e = ev[ev["p0"] == p0]["energy_drop"].to_numpy(float)
        s = st[st["p0"] == p0]
        e_cell = (s["energy"] / s["n_cells"]).to_numpy(float)
        de = float(np.mean(e)) if e.size else np.nan
        em = float(np.mean(e_cell)) if e_cell.size else np.nan
        ratio = de / em if (e.size and e_cell.size and em > 0) else np.nan
        rows.append({"p0": p0, "n_events": int(e.size), "mean_dE": de,
                     "n_solid_states": int(e_cell.size), "mean_E_solid": em, "ratio": ratio})
    return pd.DataFrame(rows).set_index("p0")


def size_exponent(events: pd.DataFrame, *, types=("II",), **fit_kw):
    r"""Avalanche-size exponent of pooled events (:func:`tissuestress.theory.powerlaw.fit`).

    The paper fits :math:`\tau` on tissue avalanches only (type II: the pre-yield state is
    solid); events without a type (no modulus at the pre-yield state) are left out then.

    Parameters
    ----------
    events : DataFrame
        Event table (:func:`avalanche_events`) with ``size`` and ``type``.
    types : sequence of {"I", "II"} or None, default ("II",)
        Event types to pool; None pools every event, typed or not.
    **fit_kw
        Passed to :func:`tissuestress.theory.powerlaw.fit` (default: the cutoff model, x_min by the
        KS rule with ``min_tail = min(50, max(10, n // 3))``).

    Returns
    -------
    PowerLawFit or None
        None when fewer than 10 sizes >= 1 (or fewer than two distinct) are left.
    """

    ev = events
    if types is not None:
        bad = sorted(set(types) - {"I", "II"})
        if bad:
            raise ValueError(f"types must be among 'I', 'II', got {bad}")
        ev = ev[ev["type"].isin(list(types))]
    s = ev["size"].dropna().to_numpy(dtype=np.int64)
    s = s[s >= 1]
    if s.size < 10 or np.unique(s).size < 2:
        return None
    kw = {"min_tail": min(50, max(10, s.size // 3))}
    kw.update(fit_kw)
    try:
        return powerlaw.fit(s, **kw)
    except ValueError:
        return None


def crossing(x, y, level: float) -> float:
    """First x where the piecewise-linear y(x) falls from above ``level`` to at or below it.

    Used for :math:`p_0^*` (where the fraction of rigid start-up states crosses 1/2) and for
    the p0 where the yield stress vanishes. NaN when y never crosses.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError("x and y must be 1-D arrays of equal length")
    o = np.argsort(x)
    x, y = x[o], y[o]
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    for i in range(x.size - 1):
        if y[i] > level >= y[i + 1]:
            return float(x[i] + (level - y[i]) * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))
    return np.nan


def sgr_fit(ratio, rho_solid, sigma_yield, *, scales=None) -> dict:
    r"""Fit the dual-state SGR prediction :math:`\sigma_{yield} = \rho_{solid}\sigma_0(\chi)`.

    :math:`\chi = c\,\langle\Delta E\rangle/\langle E\rangle` with the unstated constant
    :math:`c` scanned on a log grid; for each :math:`c` the elastic constant :math:`k` is the
    closed-form least-squares value (:func:`tissuestress.theory.sgr.fit_elastic_constant`); the pair
    with the smallest squared error is returned. State points with NaN are skipped.

    Parameters
    ----------
    ratio, rho_solid, sigma_yield : array_like, shape (n,)
        Per p0.
    scales : array_like, optional
        Values of c to scan (default ``logspace(-3, 2, 251)``).

    Returns
    -------
    dict
        ``c``, ``k``, ``sse``, ``chi`` (per point, NaN where skipped), ``predicted`` (per
        point), ``used`` (bool mask).
    """

    r = np.asarray(ratio, float)
    rho = np.asarray(rho_solid, float)
    sig = np.asarray(sigma_yield, float)
    if not (r.shape == rho.shape == sig.shape) or r.ndim != 1:
        raise ValueError("ratio, rho_solid and sigma_yield must be 1-D and of equal length")
    used = np.isfinite(r) & (r > 0) & np.isfinite(rho) & np.isfinite(sig)
    if used.sum() < 2:
        raise ValueError("need at least two state points with a finite ratio, rho and sigma")
    cs = np.logspace(-3, 2, 251) if scales is None else np.asarray(scales, float)
    best = None
    for c in cs:
        chi = c * r[used]
        try:
            k = sgr.fit_elastic_constant(chi, np.clip(rho[used], 0, 1), sig[used])
        except ValueError:
            continue
        pred = sgr.predicted_yield_stress(chi, np.clip(rho[used], 0, 1), k)
        sse = float(np.sum((pred - sig[used]) ** 2))
        if best is None or sse < best[0]:
            best = (sse, float(c), float(k))
    if best is None:
        raise ValueError("no scale c gives chi < 1 at a point with rho_solid > 0")
    sse, c, k = best
    chi_all = np.where(used, c * r, np.nan)
    pred_all = np.full(r.shape, np.nan)
    pred_all[used] = sgr.predicted_yield_stress(chi_all[used], np.clip(rho[used], 0, 1), k)
    return {"c": c, "k": k, "sse": sse, "chi": chi_all, "predicted": pred_all, "used": used}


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


# ----------------------------------------------------------------- recorded states of a sweep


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
    :func:`avalanche_events` uses). The result is cached as ``pre_yield_G.parquet`` in the run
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


    _check_steps(steps, ("run_id", "step", stress))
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


def _cluster_interval(values, groups, stat=np.mean, n_boot: int = 400, seed: int = 0,
                      confidence: float = 0.95) -> tuple[float, float, float]:
    """stat of values with a percentile bootstrap over groups (runs): (value, lo, hi)."""
    v = np.asarray(values, float)
    g = np.asarray(groups)
    if v.size == 0:
        return np.nan, np.nan, np.nan
    est = float(stat(v))
    uniq, inv = np.unique(g, return_inverse=True)
    if uniq.size < 2:
        return est, np.nan, np.nan
    members = [np.flatnonzero(inv == i) for i in range(uniq.size)]
    rng = np.random.default_rng(seed)
    boot = np.empty(int(n_boot))
    for b in range(boot.size):
        pick = rng.integers(0, uniq.size, uniq.size)
        boot[b] = stat(v[np.concatenate([members[i] for i in pick])])
    lo, hi = np.quantile(boot, [0.5 - confidence / 2, 0.5 + confidence / 2])
    return est, float(lo), float(hi)


def avalanche_statistics(events: pd.DataFrame, gamma_ss: float = 1.0, *, n_boot: int = 400,
                         seed: int = 0) -> pd.DataFrame:
    r"""Mean yielding size :math:`\bar S`, stress drop :math:`\overline{\Delta\sigma}` and mean
    avalanche size :math:`\bar S_s` per p0 (paper Fig. "Avalanches statistics" a).

    Yielding events are the stress drops with at least one T1 whose pre-yield state is in the
    steady window; :math:`\bar S` and :math:`\overline{\Delta\sigma}` average all of them,
    :math:`\bar S_s` only the tissue avalanches (type II, solid pre-yield state), and
    :math:`\bar S_I` the type-I events. Intervals are percentile bootstraps over runs (events
    of one run are not independent), seeded.

    Parameters
    ----------
    events : DataFrame
        From :func:`avalanche_events` (with ``run_id``, ``p0``, ``size``, ``drop``, ``type``).
    gamma_ss : float
    n_boot, seed : int

    Returns
    -------
    DataFrame indexed by p0
        ``n_events``, ``n_type_I``, ``n_type_II``, ``n_untyped``, ``n_no_t1`` (drops without a
        T1, left out), ``S_mean`` (+ ``_lo``, ``_hi``), ``drop_mean`` (+ ``_lo``, ``_hi``),
        ``S_s_mean`` (type II, + ``_lo``, ``_hi``), ``S_I_mean``, ``frac_type_II``.
    """
    ev = events[events["gamma_before"] >= gamma_ss - 1e-12]
    size = ev["size"].astype("Float64").to_numpy(dtype=float, na_value=np.nan)
    rows = []
    for p0 in sorted(ev["p0"].unique()):
        sel = (ev["p0"] == p0).to_numpy()
        yes = sel & (size >= 1)
        e = ev[yes]
        t = e["type"].to_numpy(dtype=object)
        s = size[yes]
        two = np.array([x == "II" for x in t], dtype=bool)
        one = np.array([x == "I" for x in t], dtype=bool)
        row = {"p0": float(p0), "n_events": int(yes.sum()), "n_type_I": int(one.sum()),
               "n_type_II": int(two.sum()), "n_untyped": int((~one & ~two).sum()),
               "n_no_t1": int((sel & ~(size >= 1)).sum())}
        for name, vals, grp in (("S", s, e["run_id"]), ("drop", e["drop"].to_numpy(float),
                                                       e["run_id"]),
                                ("S_s", s[two], e["run_id"].to_numpy()[two]),
                                ("S_I", s[one], e["run_id"].to_numpy()[one])):
            m, lo, hi = _cluster_interval(vals, grp, n_boot=n_boot, seed=seed)
            row[f"{name}_mean"], row[f"{name}_lo"], row[f"{name}_hi"] = m, lo, hi
        row["frac_type_II"] = row["n_type_II"] / max(row["n_type_II"] + row["n_type_I"], 1)
        rows.append(row)
    if not rows:
        cols = ["n_events", "n_type_I", "n_type_II", "n_untyped", "n_no_t1"] + [
            f"{k}_{s}" for k in ("S", "drop", "S_s", "S_I") for s in ("mean", "lo", "hi")]
        return pd.DataFrame(columns=["p0", *cols, "frac_type_II"]).set_index("p0")
    return pd.DataFrame(rows).set_index("p0")


def failure_c_star(events: pd.DataFrame, structure: dict, l_star: float) -> pd.DataFrame:
    r""":math:`C^* = C(l^*)` of every failure state with the size of the event that follows.

    A failure state is the state just before a stress drop ("states that are about to yield,
    indicated by having a stress drop in the next strain step", paper). :math:`l^*` is taken
    at the nearest point of the structure's ``l_grid``.

    Parameters
    ----------
    events : DataFrame
        From :func:`avalanche_events` (``run_id``, ``step_before``, ``size``, ``type``, ``p0``).
    structure : dict
        From :func:`state_structure`.
    l_star : float

    Returns
    -------
    DataFrame
        ``run_id``, ``p0``, ``step``, ``gamma``, ``c_star``, ``theta``, ``size``, ``type``;
        events whose failure state is not stored are left out.
    """
    grid = structure["l_grid"]
    j = int(np.argmin(np.abs(grid - l_star)))
    parts = []
    for rid, ev in events.groupby("run_id", sort=False):
        rec = structure.get(rid)
        if rec is None:
            continue
        k = np.searchsorted(rec["step"], ev["step_before"].to_numpy(np.int64))
        k = np.clip(k, 0, rec["step"].size - 1)
        ok = rec["step"][k] == ev["step_before"].to_numpy(np.int64)
        e = ev[ok]
        parts.append(pd.DataFrame({
            "run_id": rid, "p0": e["p0"].to_numpy(float),
            "step": e["step_before"].to_numpy(np.int64), "gamma": rec["gamma"][k[ok]],
            "c_star": rec["c"][k[ok], j].astype(float), "theta": rec["theta"][k[ok]],
            "size": e["size"].to_numpy(), "type": e["type"].to_numpy()}))
    if not parts:
        return pd.DataFrame(columns=["run_id", "p0", "step", "gamma", "c_star", "theta", "size",
                                     "type"])
    return pd.concat(parts, ignore_index=True)


def theta_statistics(steps: pd.DataFrame, events: pd.DataFrame, structure: dict, *,
                     gamma_ss: float = 1.0, bins=6, s_min: int = 1) -> pd.DataFrame:
    r"""Mean size of the next yielding event and probability to yield against :math:`\theta`
    (SI, "An exponent of instability", Fig. b and inset).

    Every stored state in the steady window is binned by its :math:`\theta`
    (:func:`state_structure`); in each bin :math:`P_{yield}` is the fraction of states whose
    next strain step is a stress drop with at least ``s_min`` T1s (Wilson 95 % interval), and
    :math:`\bar S` the mean size of those events.

    Parameters
    ----------
    steps, events : DataFrame
        The sweep's steps and :func:`avalanche_events`.
    structure : dict
        From :func:`state_structure`.
    gamma_ss : float
    bins : int or array_like
        Equal-count bins (quantiles of :math:`\theta`) or explicit edges.
    s_min : int

    Returns
    -------
    DataFrame
        Per bin: ``theta_lo``, ``theta_hi``, ``theta_mid`` (median), ``n_states``, ``n_yield``,
        ``p_yield``, ``p_lo``, ``p_hi``, ``S_mean``, ``S_sem``.
    """

    th, nxt = [], []
    for rid, ev in events.groupby("run_id", sort=False):
        rec = structure.get(rid)
        if rec is None:
            continue
        keep = (rec["gamma"] >= gamma_ss - 1e-12) & rec.get("regular", True)
        size_after = pd.Series(ev["size"].astype("Float64").to_numpy(dtype=float,
                                                                      na_value=np.nan),
                               index=ev["step_before"].to_numpy(np.int64))
        s = size_after.reindex(rec["step"][keep]).to_numpy(float)
        th.append(rec["theta"][keep])
        nxt.append(np.nan_to_num(s, nan=0.0))
    # runs with no event at all still contribute their states
    for rid, rec in structure.items():
        if rid == "l_grid" or rid in set(events["run_id"]):
            continue
        keep = (rec["gamma"] >= gamma_ss - 1e-12) & rec.get("regular", True)
        th.append(rec["theta"][keep])
        nxt.append(np.zeros(int(keep.sum())))
    if not th:
        raise ValueError("no stored state in the steady window")
    theta, size = np.concatenate(th), np.concatenate(nxt)
    ok = np.isfinite(theta)
    theta, size = theta[ok], size[ok]
    cols = ["theta_lo", "theta_hi", "theta_mid", "n_states", "n_yield", "p_yield", "p_lo",
            "p_hi", "S_mean", "S_sem"]
    if theta.size < 2:
        return pd.DataFrame(columns=cols)
    if np.ndim(bins) == 0:
        edges = np.unique(np.quantile(theta, np.linspace(0, 1, int(bins) + 1)))
    else:
        edges = np.asarray(bins, float)
    k = np.clip(np.searchsorted(edges, theta, side="right") - 1, 0, edges.size - 2)
    rows = []
    for b in range(edges.size - 1):
        sel = k == b
        y = size[sel] >= s_min
        n, ny = int(sel.sum()), int(y.sum())
        p, lo, hi = wilson_interval(np.array([ny]), np.array([n]), 0.95)
        sy = size[sel][y]
        rows.append({"theta_lo": edges[b], "theta_hi": edges[b + 1],
                     "theta_mid": float(np.median(theta[sel])) if n else np.nan,
                     "n_states": n, "n_yield": ny, "p_yield": float(p[0]), "p_lo": float(lo[0]),
                     "p_hi": float(hi[0]), "S_mean": float(sy.mean()) if ny else np.nan,
                     "S_sem": float(sy.std(ddof=1) / np.sqrt(ny)) if ny > 1 else np.nan})
    return pd.DataFrame(rows)


def calibration_by_p0(steps: pd.DataFrame, structure: dict, l_star: float, *,
                      stress: str = "sigma_xy", gamma_min: float = 0.0, every: int = 5,
                      n_boot: int = 40, seed: int = 0) -> pd.DataFrame:
    r"""Exponents :math:`\alpha`, :math:`\beta` of both stress calibrations and their MSE per p0
    (SI, "Modeling tissue stress as a function of ... C*", Fig. d-f).

    For each p0 the runs are the samples of :func:`tissuestress.stress.inference.fit_exponential`
    (:math:`\sigma = m_{exp}e^{\alpha C^*}`) and :func:`~tissuestress.stress.inference.fit_power_law`
    (:math:`\sigma = m_{pow}C^{*\beta}`), with :math:`m = \langle\bar\sigma/\overline{g(C^*)}
    \rangle` as in the SI, on every ``every``-th stored state with :math:`\gamma \ge`
    ``gamma_min``. Intervals: percentile bootstrap over runs (``n_boot`` resamples, seeded).

    Returns
    -------
    DataFrame indexed by p0
        ``n_runs``, ``n_points``, ``alpha``, ``alpha_lo``, ``alpha_hi``, ``mse_exp``, ``beta``,
        ``beta_lo``, ``beta_hi``, ``mse_pow``, ``sigma_rms`` (root mean square stress, the
        scale of the MSE).
    """


    grid = structure["l_grid"]
    j = int(np.argmin(np.abs(grid - l_star)))
    per_p0: dict = {}
    for rid, st in steps.groupby("run_id", sort=False):
        rec = structure.get(rid)
        if rec is None:
            continue
        keep = np.flatnonzero((rec["gamma"] >= gamma_min - 1e-12)
                              & rec.get("regular", True))[::every]
        sig = st.set_index("step")[stress].reindex(rec["step"][keep]).to_numpy(float)
        per_p0.setdefault(float(st["p0"].iloc[0]), []).append(
            (rec["c"][keep, j].astype(float), sig))
    rows = []
    rng = np.random.default_rng(seed)
    for p0 in sorted(per_p0):
        samples = per_p0[p0]
        cs, ss = [c for c, _ in samples], [s for _, s in samples]
        row = {"p0": p0, "n_runs": len(samples), "n_points": int(sum(c.size for c in cs)),
               "sigma_rms": float(np.sqrt(np.nanmean(np.concatenate(ss) ** 2)))}
        for name, fn in (("alpha", fit_exponential), ("beta", fit_power_law)):
            mse_key = "mse_exp" if name == "alpha" else "mse_pow"
            with _w.catch_warnings():
                _w.simplefilter("ignore", InferenceWarning)
                try:
                    cal = fn(cs, ss, stress_name=stress)
                except ValueError:
                    row.update({name: np.nan, f"{name}_lo": np.nan, f"{name}_hi": np.nan,
                                mse_key: np.nan})
                    continue
                boots = []
                for _ in range(int(n_boot) if len(samples) > 1 else 0):
                    pick = rng.integers(0, len(samples), len(samples))
                    try:
                        boots.append(fn([cs[i] for i in pick], [ss[i] for i in pick]).exponent)
                    except ValueError:
                        pass
            lo, hi = (np.quantile(boots, [0.025, 0.975]) if len(boots) > 2
                      else (np.nan, np.nan))
            row.update({name: cal.exponent, f"{name}_lo": float(lo), f"{name}_hi": float(hi),
                        mse_key: cal.mse})
        rows.append(row)
    if not rows:
        return pd.DataFrame(columns=["p0", "n_runs", "n_points", "sigma_rms"]).set_index("p0")
    return pd.DataFrame(rows).set_index("p0")


def summarise(runs: pd.DataFrame, steps: pd.DataFrame, *, gamma_ss: float = 1.0,
              threshold: float | None = None) -> dict:
    """All per-p0 summaries of a loaded sweep in one call.

    Returns
    -------
    dict
        ``threshold``, ``rule``, ``start_up`` (:func:`start_up_modulus`), ``yield``
        (:func:`yield_stress`), ``solid`` (:func:`solid_fraction`), ``pdf``
        (:func:`modulus_pdf`), ``events`` (:func:`avalanche_events` over the whole strain),
        ``chi`` (:func:`chi_ratio`), ``avalanche_stats`` (:func:`avalanche_statistics`),
        ``tau`` (:func:`size_exponent` of the type-II events of the steady window, or None) and
        ``tau_type_I`` (the same fit on the type-I events, reported separately).
    """
    if threshold is None:
        thr, rule = modulus_threshold(steps["G"])
    else:
        thr, rule = float(threshold), "given"
    events = avalanche_events(steps, 0.0, threshold=thr)
    ss = events[events["gamma_before"] >= gamma_ss - 1e-12]
    out = {
        "threshold": thr,
        "rule": rule,
        "start_up": start_up_modulus(runs, steps),
        "yield": yield_stress(steps, gamma_ss),
        "events": events,
        "chi": chi_ratio(steps, gamma_ss, thr, events),
        "avalanche_stats": avalanche_statistics(events, gamma_ss),
        "tau": size_exponent(ss, types=("II",)),
        "tau_type_I": size_exponent(ss, types=("I",)),
    }
    if np.isfinite(steps["G"].to_numpy(float)).any():
        out["solid"] = solid_fraction(steps, thr, gamma_ss).assign(rule=rule)
        out["pdf"] = modulus_pdf(steps, gamma_ss=gamma_ss)
    return out


# ----------------------------------------------------------------- the paper's reproduction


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


def _mean_curves(curves: dict, name: str):
    rows = {p: c for (p, n), c in curves.items() if n == name}
    if not rows:
        return None
    allc = np.vstack([c["r_sigma_c"] for c in rows.values()])
    allf = np.vstack([c["r_sigma_f"] for c in rows.values()])
    c0 = next(iter(rows.values()))

    def nanmean(a):
        cnt = np.isfinite(a).sum(0)
        return np.where(cnt > 0, np.where(np.isfinite(a), a, 0).sum(0) / np.maximum(cnt, 1),
                        np.nan)

    return (c0["l_grid"], nanmean(allc), c0["omega_grid"], nanmean(allf),
            {p: (nanmean(c["r_sigma_c"]), nanmean(c["r_sigma_f"])) for p, c in rows.items()})


def inference_numbers(per_run: pd.DataFrame, curves: dict) -> dict:
    """l*, R and omega* of the mean curves and per run (from :func:`stress_inference`)."""
    out = {}
    for name in ("sigma_xy", "sigma_e_xy"):
        sub = per_run[per_run["stress"] == name] if len(per_run) else per_run
        mc = _mean_curves(curves, name)
        if not len(sub) or mc is None:
            continue
        lg, rc, og, rf, per_p0 = mc
        if not (np.isfinite(rc).any() and np.isfinite(rf).any()):
            continue
        ic, jf = int(np.nanargmax(rc)), int(np.nanargmax(rf))
        near = lg[rc >= rc[ic] - 0.02]
        out[name] = {
            "pooled_p0": sorted(float(v) for v in sub["p0"].unique()),
            "n_runs": int(sub["run_id"].nunique()),
            "l_star_mean_curve": float(lg[ic]), "r_c_max_mean_curve": float(rc[ic]),
            "omega_star_mean_curve": float(og[jf]), "r_f_max_mean_curve": float(rf[jf]),
            "l_within_0.02_of_max": [float(near.min()), float(near.max())],
            "l_star_runs_median": float(sub["l_star"].median()),
            "l_star_runs_iqr": [float(sub["l_star"].quantile(q)) for q in (0.25, 0.75)],
            "r_c_max_runs_median": float(sub["r_c_max"].median()),
            "frac_runs_r_above_0.9": float(np.mean(sub["r_c_max"] > 0.9)),
            "omega_star_runs_median": float(sub["omega_star"].median()),
            "curves": {"l_grid": [float(v) for v in lg], "omega_grid": [float(v) for v in og],
                       "per_p0": {f"{p:.2f}": {"r_sigma_c": [None if not np.isfinite(v) else
                                                             float(v) for v in c],
                                               "r_sigma_f": [None if not np.isfinite(v) else
                                                             float(v) for v in f]}
                                  for p, (c, f) in sorted(per_p0.items())}},
        }
    return out


def _fit_dict(fit) -> dict | None:
    return None if fit is None else fit.to_dict()


def reproduce(outdir, runs: pd.DataFrame, steps: pd.DataFrame, *, gamma_ss: float = 1.0,
              inference_p0_max: float = 3.85, s_large: int | None = None,
              detail: bool = True, infer_every: int = 10, structure_every: int = 5) -> dict:
    r"""Every number and table of docs/validation.md for one N, from a loaded sweep.

    Steps: the event types from the moduli of every pre-yield state (:func:`pre_yield_moduli`);
    :func:`summarise` (G0, sigma_yield, rho_solid, chi, avalanche statistics, tau of type II
    and type I); the dual-state SGR fit; R_sigma,C(l) and R_sigma,F(omega) (:func:`stress_inference`,
    whole runs and the steady window); and with ``detail``: C(l) and theta of every stored
    state (:func:`state_structure`), :math:`C^*` of failure states with
    :math:`P(S \ge s_{large} | C^*)` (:func:`tissuestress.sim.avalanches.p_large_given_cstar`),
    :func:`theta_statistics` for p0 < p0* (the SI's solid regime) and :func:`calibration_by_p0`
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
    y, su = s["yield"], s["start_up"]
    p0s = y.index.to_numpy(float)
    rho = s["solid"]["rho_solid"].reindex(p0s).to_numpy(float) if "solid" in s else None
    chi = s["chi"]["ratio"].reindex(p0s).to_numpy(float)
    fit = None
    if rho is not None:
        try:
            fit = sgr_fit(chi, rho, y["sigma_yield"].to_numpy(float))
        except ValueError as exc:
            fit = {"error": str(exc)}
    inf_runs = runs[runs["p0"] <= inference_p0_max + 1e-9]
    stored = 1
    if "positions_every" in runs and runs["positions_every"].notna().any():
        stored = max(1, int(runs["positions_every"].max()))
    infer_every = max(1, int(infer_every) // stored)  # strides in stored states
    structure_every = max(1, int(structure_every) // stored)
    per_run, curves = stress_inference(outdir, inf_runs, every=infer_every)
    per_run_ss, curves_ss = stress_inference(outdir, inf_runs, gamma_min=gamma_ss,
                                             every=infer_every)
    ev = s["events"]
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
    ss = ev[ev["gamma_before"] >= gamma_ss - 1e-12]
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
    n["inference"] = inference_numbers(per_run, curves)
    n["inference_steady"] = inference_numbers(per_run_ss, curves_ss)
    pos = (y["sigma_yield"] > 0.05 * y["sigma_yield"].max()).to_numpy()
    n["energy_over_tension_yield"] = float(
        np.median((y["sigma_e_yield"] / y["sigma_yield"]).to_numpy()[pos]))
    st = s["avalanche_stats"]
    n["S_s_flatness"] = _flatness(st, ss)
    sizes_ii = ss.loc[ss["type"] == "II", "size"].dropna().to_numpy(np.int64)
    sizes_i = ss.loc[ss["type"] == "I", "size"].dropna().to_numpy(np.int64)
    drops_ii = ss.loc[(ss["type"] == "II") & (ss["drop"] > 0), "drop"].to_numpy(float)
    t = {"start_up": _records(su), "yield": _records(y), "chi": _records(s["chi"]),
         "avalanche_stats": _records(st),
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
    if detail:
        pre = {rid: g["step_before"].to_numpy(np.int64) for rid, g in ev.groupby("run_id")}
        structure = state_structure(outdir, runs, every=structure_every, include=pre)
        it = n["inference"].get("sigma_xy", {})
        l_star = it.get("l_star_mean_curve", float(paper.value("l_star")))
        n["l_star_used"] = l_star
        fc = failure_c_star(ss, structure, l_star)
        fc = fc[fc["size"].fillna(0).astype(int) >= 1]
        solid = fc[fc["p0"] < float(paper.value("p0_star")) - 1e-9]
        if len(solid) >= 10:
            tab = p_large_given_cstar(solid["c_star"], solid["size"].astype(float), s_large,
                                      bins=np.quantile(solid["c_star"], np.linspace(0, 1, 6)))
            t["p_large"] = _records(tab, index=False)
            lo = tab.iloc[0]
            hi = tab.iloc[-1]
            n["p_large"] = {"s_large": s_large, "n_failure_states": int(len(solid)),
                            "p_low_cstar": float(lo["p"]), "p_high_cstar": float(hi["p"]),
                            "spearman": _spearman(solid["c_star"], solid["size"])}
            # the paper's 25 is for N = 400; also the size reached by the largest 10 % here
            s_scaled = max(2, int(round(np.quantile(solid["size"].astype(float), 0.9))))
            tab2 = p_large_given_cstar(solid["c_star"], solid["size"].astype(float), s_scaled,
                                       bins=np.quantile(solid["c_star"], np.linspace(0, 1, 6)))
            t["p_large_scaled"] = _records(tab2, index=False)
            n["p_large"]["s_scaled"] = s_scaled
        t["failure"] = _records(fc[["p0", "c_star", "theta", "size", "type"]], index=False)
        ths = {rid: rec for rid, rec in structure.items() if rid == "l_grid" or (
            rid in set(runs.loc[runs["p0"] < float(paper.value("theta_p0_max")) - 1e-9,
                                "run_id"]))}
        if len(ths) > 1:
            ev_solid = ev[ev["run_id"].isin(set(ths))]
            th = theta_statistics(steps, ev_solid, ths, gamma_ss=gamma_ss, bins=6)
        if len(ths) > 1 and len(th) >= 3:
            t["theta"] = _records(th, index=False)
            n["theta"] = {"spearman_theta_S": _spearman(th["theta_mid"], th["S_mean"]),
                          "spearman_theta_p_yield": _spearman(th["theta_mid"], th["p_yield"])}
        plastic = set(p0s[(y["sigma_yield"] > 0.05 * y["sigma_yield"].max()).to_numpy()])
        cal = calibration_by_p0(steps[steps["p0"].isin(plastic)], structure, l_star, every=1)
        if len(cal):
            t["calibration"] = _records(cal)
    return {"numbers": n, "tables": t}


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

        r = _st.linregress(tab["dt"][ok], tab[col][ok])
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


def paper_comparison(**ours) -> pd.DataFrame:
    """Table of our values beside the paper's (:data:`tissuestress.theory.paper.PAPER`).

    Parameters
    ----------
    **ours : float
        Any of :data:`COMPARED` (``p0_star``, ``p0_yield_vanishes``, ``k``, ``tau``,
        ``l_star``, ``r_c_min`` (our max R_sigma,C), ``omega_star``) with our value (None or
        NaN: not measured).

    Returns
    -------
    DataFrame
        Index the quantity; columns ``paper``, ``ours``, ``difference`` (ours - paper),
        ``relative`` (difference / paper) and ``where`` (the paper's section).
    """

    unknown = sorted(set(ours) - set(COMPARED))
    if unknown:
        raise ValueError(f"unknown quantities {unknown}; known: {list(COMPARED)}")
    rows = []
    for key in COMPARED:
        ref = float(PAPER[key].value)
        v = ours.get(key)
        v = np.nan if v is None else float(v)
        rows.append({"quantity": key, "paper": ref, "ours": v, "difference": v - ref,
                     "relative": (v - ref) / ref, "where": PAPER[key].where})
    return pd.DataFrame(rows).set_index("quantity")
