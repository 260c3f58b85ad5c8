r"""Per-ensemble mechanics of sheared tissues, from the tables of a loaded sweep
(:func:`tissuestress.sim.sweep.load_sweep`); the analyses that read run folders (the recorded
states) are in :mod:`tissuestress.sim.reproduction`.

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
  pre-yield state (:func:`tissuestress.sim.reproduction.pre_yield_moduli` computes it for
  every event from stored centres);
  the exponent of type-II events by :func:`tissuestress.theory.powerlaw.fit` (power law with an
  exponential cutoff, joint MLE; :func:`size_exponent`); :math:`\bar S`,
  :math:`\overline{\Delta\sigma}`, :math:`\bar S_s` per p0 (:func:`avalanche_statistics`).
* **Structure of the recorded states** (C(l) and :math:`\theta` per state, from
  :func:`tissuestress.sim.reproduction.state_structure`): :math:`C^*` of failure states
  (:func:`failure_c_star`), :func:`theta_statistics`, the calibrations' exponents per p0
  (:func:`calibration_by_p0`).
* **The reproduction** (:mod:`tissuestress.sim.reproduction`): every number and table of
  docs/validation.md for one N, the propagation field and one avalanche replayed. The paper's
  values: :mod:`tissuestress.theory.paper`.
"""

from __future__ import annotations

import warnings as _w

import numpy as np
import pandas as pd

from tissuestress.sim.avalanches import find_avalanches
from tissuestress.sim.rigidity import (
    FIXED_THRESHOLD,
    FLOOR,
    SOLID_MIN,
    modulus_threshold,
)
from tissuestress.stress.inference import InferenceWarning, fit_exponential, fit_power_law
from tissuestress.stress.significance import wilson_interval
from tissuestress.theory import powerlaw, sgr
from tissuestress.theory.paper import PAPER

__all__ = [
    "FLOOR",
    "SOLID_MIN",
    "FIXED_THRESHOLD",
    "check_steps",
    "steady",
    "initial_slope",
    "start_up_modulus",
    "yield_stress",
    "solid_fraction",
    "modulus_pdf",
    "avalanche_events",
    "chi_ratio",
    "size_exponent",
    "avalanche_statistics",
    "failure_c_star",
    "theta_statistics",
    "calibration_by_p0",
    "inference_numbers",
    "crossing",
    "sgr_fit",
    "summarise",
    "COMPARED",
    "paper_comparison",
]


#: the quantities :func:`paper_comparison` compares (values and sources: :mod:`tissuestress.theory.paper`)
COMPARED = ("p0_star", "p0_yield_vanishes", "k", "tau", "l_star", "r_c_min", "omega_star")

_STEP_NEEDS = ("run_id", "p0", "gamma", "sigma_xy", "sigma_e_xy", "energy", "n_t1", "G")


def check_steps(steps: pd.DataFrame, need=_STEP_NEEDS) -> pd.DataFrame:
    """``steps`` (a sweep's steps table), or ValueError when it is not a non-empty DataFrame
    with the columns ``need``."""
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
    check_steps(steps, ("gamma",))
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
        check_steps(steps)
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
    check_steps(steps, ("run_id", "p0", "gamma", "sigma_xy", "sigma_e_xy"))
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
    check_steps(steps, ("run_id", "p0", "gamma", "G"))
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
    check_steps(steps, ("p0", "gamma", "G"))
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

    check_steps(steps)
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
    check_steps(steps, _STEP_NEEDS + ("n_cells",))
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


# ----------------------------------------------------------------- avalanches and structure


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
        p = ny / n if n else np.nan
        lo, hi = wilson_interval(ny, n, 0.95)
        sy = size[sel][y]
        rows.append({"theta_lo": edges[b], "theta_hi": edges[b + 1],
                     "theta_mid": float(np.median(theta[sel])) if n else np.nan,
                     "n_states": n, "n_yield": ny, "p_yield": float(p), "p_lo": float(lo),
                     "p_hi": float(hi), "S_mean": float(sy.mean()) if ny else np.nan,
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


# ----------------------------------------------------------------- stress inference numbers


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
    """l*, R and omega* of the mean curves and per run (from
    :func:`tissuestress.sim.reproduction.stress_inference`)."""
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
