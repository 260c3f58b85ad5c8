r"""Tissue avalanches: the yielding events of a quasi-static shear run, and their predictors.

* :func:`find_avalanches` — the *event table* of a trajectory: one row per stress drop, with
  size :math:`S` (number of T1s), :math:`\Delta\sigma`, :math:`\Delta E`, the pre-yield
  modulus and the type (paper, "Statistics of tissue avalanches"): type ``"I"`` when the
  pre-yield state is fluid, type ``"II"`` — a *tissue avalanche* — when it is solid. The
  fluid/solid rule is :func:`tissuestress.sim.rigidity.modulus_threshold` (one rule for the
  package). The table's columns are documented in docs/data_model.md ("The event table").
* :func:`scaled_drops` — :math:`\Delta\sigma/\langle\Delta\sigma\rangle`.
* :func:`t1_in_avalanches` — simulator T1 events labelled by the event they belong to (the input
  of :mod:`tissuestress.sim.propagation`).
* :func:`failure_states`, :func:`p_large_given_cstar` — :math:`C^*` of failure states and
  :math:`P(S \ge 25 \mid C^*)` with Wilson intervals.
* :func:`trigger_edges` — short edges near the most susceptible orientation :math:`3\pi/4`
  (normalised lengths from :mod:`tissuestress.sim.edges`).

Size distributions are fitted by :func:`tissuestress.theory.powerlaw.fit` (plain arrays of sizes);
the propagation field :math:`\phi(\mathbf r, \Delta t)` is :mod:`tissuestress.sim.propagation`.
All functions take numpy arrays / pandas tables and return tables.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from tissuestress.junctions.edges import edge_arrays
from tissuestress.sim.rigidity import modulus_threshold
from tissuestress.stress.significance import wilson_interval

__all__ = [
    "EVENT_COLUMNS",
    "find_avalanches",
    "scaled_drops",
    "trigger_edges",
    "failure_states",
    "t1_in_avalanches",
    "p_large_given_cstar",
    "SUSCEPTIBLE_ANGLE",
]

#: degrees: delta L / L = (delta gamma / 2) sin(2 phi) is most negative there
SUSCEPTIBLE_ANGLE = 135.0

#: columns of the event table of :func:`find_avalanches` (docs/data_model.md)
EVENT_COLUMNS = [
    "event", "step_before", "step_after", "gamma_before", "gamma_after", "sigma_before",
    "sigma_after", "drop", "size", "energy_drop", "G_before", "type",
]  # fmt: skip


# ----------------------------------------------------------------------------- helpers
def _vector(value, name: str, n: int | None = None, *, allow_nan: bool = False) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric 1-D array") from None
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if n is not None and a.size != n:
        raise ValueError(f"{name} has length {a.size}, expected {n}")
    if not allow_nan and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


# ----------------------------------------------------------------------------- segmentation
def find_avalanches(
    gamma,
    sigma,
    n_t1=None,
    energy=None,
    *,
    min_drop: float = 1e-9,
    G=None,
    solid_threshold: float | None = None,
    merge: bool = False,
) -> pd.DataFrame:
    r"""Yielding events of a quasi-static shear trajectory.

    State ``i`` is the force-balanced configuration after strain step ``i``. Step
    ``i -> i+1`` *drops* when :math:`\sigma_i - \sigma_{i+1} >` ``min_drop``. With
    ``merge=False`` (default) each dropping step is one event (in a quasi-static protocol an
    avalanche completes within one minimisation); with ``merge=True`` a run of consecutive
    dropping steps ``i .. j`` is one event from state ``i`` to state ``j+1``. State ``i`` (the
    last state before the drop) is the *pre-yield* or *failure* state.

    Parameters
    ----------
    gamma : array_like, shape (n,)
        Accumulated strain of each state, strictly increasing.
    sigma : array_like, shape (n,)
        Shear stress of each state (any stress measure, same units throughout).
    n_t1 : array_like of int, shape (n,), optional
        ``n_t1[i]`` = number of T1 transitions in the step that produced state ``i``
        (``n_t1[0]`` is ignored). Gives the size :math:`S`.
    energy : array_like, shape (n,), optional
        Energy of each state; gives :math:`\Delta E = E_{before} - E_{after}`.
    min_drop : float, default 1e-9
        Noise threshold on :math:`\Delta\sigma` (stress units); set it above the stress noise of
        the minimiser.
    G : array_like, shape (n,), optional
        Shear modulus of each state (K_P), NaN where not computed. The event is type ``"I"``
        when the pre-yield state is fluid (:math:`G \le` ``solid_threshold``) and ``"II"`` (a
        tissue avalanche) when solid; NaN when ``G`` is not given or is NaN at the pre-yield
        state (compute G at every pre-yield state: ``sim.ShearConfig(..., modulus_every=...)``
        or :func:`tissuestress.sim.reproduction.pre_yield_moduli`).
    solid_threshold : float, optional
        Threshold :math:`G_c` between the fluid (numerical floor) and solid peaks; default
        :func:`tissuestress.sim.rigidity.modulus_threshold` of ``G`` (pass the threshold of a whole
        ensemble to classify its runs alike).
    merge : bool, default False
        Merge consecutive dropping steps into one event.

    Returns
    -------
    pandas.DataFrame
        The event table, columns :data:`EVENT_COLUMNS`: ``event``, ``step_before``,
        ``step_after``, ``gamma_before``, ``gamma_after``, ``sigma_before``, ``sigma_after``,
        ``drop`` (:math:`\Delta\sigma > 0`), ``size`` (Int64, NA without ``n_t1``),
        ``energy_drop`` (NaN without ``energy``), ``G_before`` (NaN without ``G``), ``type``
        (``"I"``, ``"II"`` or NaN).
    """
    gamma = _vector(gamma, "gamma")
    n = gamma.size
    sigma = _vector(sigma, "sigma", n)
    if n < 2:
        raise ValueError("need at least two states to find a stress drop")
    if np.any(np.diff(gamma) <= 0):
        raise ValueError("gamma must be strictly increasing")
    md = float(min_drop)
    if not np.isfinite(md) or md < 0:
        raise ValueError(f"min_drop must be finite and >= 0, got {min_drop!r}")
    t1 = None
    if n_t1 is not None:
        t1 = _vector(n_t1, "n_t1", n)
        if np.any(t1 < 0) or np.any(t1 != np.round(t1)):
            raise ValueError("n_t1 must hold non-negative integers")
        t1 = t1.astype(np.int64)
    en = None if energy is None else _vector(energy, "energy", n)
    g = None if G is None else _vector(G, "G", n, allow_nan=True)

    dropping = (sigma[:-1] - sigma[1:]) > md
    idx = np.flatnonzero(dropping)
    if merge and idx.size:
        breaks = np.flatnonzero(np.diff(idx) > 1)
        first = np.concatenate([[idx[0]], idx[breaks + 1]])
        last = np.concatenate([idx[breaks], [idx[-1]]])
    else:
        first, last = idx, idx
    before, after = first, last + 1

    out = pd.DataFrame(
        {
            "event": np.arange(before.size, dtype=np.int64),
            "step_before": before.astype(np.int64),
            "step_after": after.astype(np.int64),
            "gamma_before": gamma[before],
            "gamma_after": gamma[after],
            "sigma_before": sigma[before],
            "sigma_after": sigma[after],
            "drop": sigma[before] - sigma[after],
        }
    )
    if t1 is not None:
        csum = np.concatenate([[0], np.cumsum(t1[1:])])  # csum[j] = T1s in steps 1..j
        out["size"] = pd.array(csum[after] - csum[before], dtype="Int64")
    else:
        out["size"] = pd.array([pd.NA] * before.size, dtype="Int64")
    out["energy_drop"] = en[before] - en[after] if en is not None else np.nan
    if g is not None:
        if solid_threshold is None:
            thr = modulus_threshold(g)[0]
        else:
            thr = float(solid_threshold)
        gb = g[before]
        out["G_before"] = gb
        kind = np.where(gb > thr, "II", "I").astype(object)
        kind[np.isnan(gb)] = np.nan
        out["type"] = kind
    else:
        out["G_before"] = np.nan
        out["type"] = pd.Series([np.nan] * before.size, dtype=object)
    return out


def failure_states(events: pd.DataFrame, c_star) -> pd.DataFrame:
    r"""Pair each event's pre-yield state with a per-state observable (e.g. :math:`C^*`).

    Parameters
    ----------
    events : DataFrame
        From :func:`find_avalanches`.
    c_star : array_like, shape (n_states,)
        Observable of every state of the trajectory, indexed like ``gamma``.

    Returns
    -------
    DataFrame
        Columns ``step`` (pre-yield state), ``c_star`` and ``size`` of the event that follows.
    """
    c = _vector(c_star, "c_star", allow_nan=True)
    steps = events["step_before"].to_numpy(dtype=np.int64)
    if steps.size and steps.max() >= c.size:
        raise ValueError("c_star is shorter than the trajectory the events came from")
    return pd.DataFrame({"step": steps, "c_star": c[steps], "size": events["size"].to_numpy()})


def t1_in_avalanches(
    t1: pd.DataFrame, events: pd.DataFrame, *, steps: pd.DataFrame | None = None, intra_only=True
):
    r"""T1 events inside avalanches, labelled by event (the input of :func:`propagation_field`).

    A T1 recorded at strain step ``k`` (the minimisation that produced state ``k``) belongs to
    the event with ``step_before < k <= step_after``.

    Parameters
    ----------
    t1 : DataFrame
        T1 events with columns ``step``, ``iteration`` (minimiser iteration, -1 when only
        detected between states), ``x``, ``y`` — e.g. ``ShearResult.t1`` of the simulator run
        with ``record_intra_t1=True``.
    events : DataFrame
        From :func:`find_avalanches` (optionally filtered, e.g. to type ``"II"``).
    steps : DataFrame, optional
        Per-step table with ``step`` and ``gamma_box`` (``ShearResult.steps``): adds the box
        tilt of each T1's step as column ``gamma_box``, for ``box=(L, L, "gamma_box")`` in
        :func:`propagation_field`.
    intra_only : bool, default True
        Keep only events with a minimiser iteration (``iteration >= 0``).

    Returns
    -------
    DataFrame
        The selected T1 rows with an added ``avalanche`` column (the event id).
    """
    need = {"step", "iteration", "x", "y"}
    if not isinstance(t1, pd.DataFrame) or not need <= set(t1.columns):
        raise ValueError(f"t1 must be a DataFrame with columns {sorted(need)}")
    before = events["step_before"].to_numpy(dtype=np.int64)
    after = events["step_after"].to_numpy(dtype=np.int64)
    order = np.argsort(after, kind="stable")
    before, after, ids = before[order], after[order], events["event"].to_numpy()[order]
    step = t1["step"].to_numpy(dtype=np.int64)
    k = np.searchsorted(after, step, side="left")  # first event ending at or after step
    ok = k < after.size
    ok[ok] &= step[ok] > before[k[ok]]
    if intra_only:
        ok &= t1["iteration"].to_numpy(dtype=float) >= 0
    out = t1.loc[ok].copy()
    out["avalanche"] = ids[k[ok]]
    if steps is not None:
        if not {"step", "gamma_box"} <= set(steps.columns):
            raise ValueError("steps must have columns 'step' and 'gamma_box'")
        tilt = pd.Series(steps["gamma_box"].to_numpy(float), index=steps["step"].to_numpy())
        out["gamma_box"] = tilt.reindex(out["step"].to_numpy()).to_numpy()
    return out


def scaled_drops(drops) -> np.ndarray:
    r"""Stress drops scaled by their mean, :math:`\Delta\sigma/\langle\Delta\sigma\rangle`.

    Parameters
    ----------
    drops : array_like, shape (n,)
        Positive stress drops (e.g. ``events["drop"]``).

    Returns
    -------
    ndarray, shape (n,)
        Dimensionless drops with mean 1.
    """
    d = _vector(drops, "drops")
    if d.size == 0:
        raise ValueError("drops is empty")
    if np.any(d <= 0):
        raise ValueError("stress drops must be > 0")
    return d / d.mean()


# ----------------------------------------------------------------------------- triggers
def trigger_edges(
    edge_table: pd.DataFrame,
    *,
    max_length: float = 0.3,
    angle: float = SUSCEPTIBLE_ANGLE,
    tolerance: float = 15.0,
    interior_only: bool = True,
) -> pd.DataFrame:
    r"""Candidate triggers: short edges near the most susceptible orientation.

    Under a small simple shear :math:`x \to x + \delta\gamma\,y` an edge of length :math:`L`
    and orientation :math:`\phi` changes by :math:`\delta L = \tfrac12\,\delta\gamma\,L
    \sin 2\phi` (the paper writes :math:`\dot\gamma L\sin2\phi`), most negative at
    :math:`\phi = 135^\circ = 3\pi/4`. Edges with normalised length
    :math:`l = L/\langle L\rangle_{frame} \le` ``max_length`` and :math:`|\phi - 135^\circ|
    \le` ``tolerance`` (mod 180°) are returned.

    Parameters
    ----------
    edge_table : DataFrame
        Edge table (docs/data_model.md): needs ``frame``, ``length``, ``angle``
        (degrees, [0, 180)); ``interior`` is used when present.
    max_length : float, default 0.3
        Threshold on the per-frame normalised length.
    angle : float, default 135
        Susceptible orientation in degrees.
    tolerance : float, default 15
        Half-width of the orientation window in degrees.
    interior_only : bool, default True
        Use (and normalise over) interior edges only.

    Returns
    -------
    DataFrame
        The selected rows, with added columns ``l`` (normalised length), ``angle_offset``
        (signed, degrees, in [-90, 90)) and ``shortening_rate`` :math:`=\tfrac12\sin2\phi =
        (\delta L/L)/\delta\gamma`.
    """

    if not (max_length > 0 and 0 <= tolerance <= 90):
        raise ValueError("need max_length > 0 and 0 <= tolerance <= 90")
    ea = edge_arrays(edge_table, interior_only=interior_only)
    l = ea.l
    ang = ea.angle
    offset = (ang - angle + 90.0) % 180.0 - 90.0
    keep = (l <= max_length) & (np.abs(offset) <= tolerance)
    out = edge_table.iloc[ea.row[keep]].copy()
    out["l"] = l[keep]
    out["angle_offset"] = offset[keep]
    out["shortening_rate"] = 0.5 * np.sin(2 * np.deg2rad(ang[keep]))
    return out


# ----------------------------------------------------------------------------- prediction
def _bin_edges(value, name: str) -> np.ndarray:
    e = np.asarray(value, dtype=float)
    if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise ValueError(f"{name} must be a strictly increasing 1-D array of >= 2 bin edges")
    return e


def p_large_given_cstar(
    c_star, next_size, s_min: int = 25, bins=5, *, confidence: float = 0.95
) -> pd.DataFrame:
    r""":math:`P(S \ge s_{min} \mid C^*)` over failure states, binned in :math:`C^*`.

    Parameters
    ----------
    c_star : array_like, shape (n,)
        :math:`C^*` of each failure state (the state before a stress drop).
    next_size : array_like, shape (n,)
        Size :math:`S` of the avalanche that follows each failure state.
    s_min : int, default 25
        Size threshold (the paper's 25).
    bins : int or array_like, default 5
        Number of equal-width bins over the observed :math:`C^*` range, or bin edges.
    confidence : float, default 0.95
        Level of the Wilson score interval.

    Returns
    -------
    DataFrame
        Per bin: ``c_lo``, ``c_hi``, ``c_mid``, ``n``, ``n_large``, ``p``, ``p_lo``, ``p_hi``.
    """
    c = _vector(c_star, "c_star")
    s = _vector(next_size, "next_size", c.size)
    if c.size == 0:
        raise ValueError("no failure states")
    if np.ndim(bins) == 0:
        nb = int(bins)
        if nb < 1:
            raise ValueError("bins must be >= 1")
        lo, hi = c.min(), c.max()
        if hi == lo:
            hi = lo + 1e-12
        edges = np.linspace(lo, hi, nb + 1)
    else:
        edges = _bin_edges(bins, "bins")
    k = np.clip(np.searchsorted(edges, c, side="right") - 1, 0, edges.size - 2)
    inside = (c >= edges[0]) & (c <= edges[-1])
    n = np.bincount(k[inside], minlength=edges.size - 1).astype(float)
    big = np.bincount(k[inside], weights=(s[inside] >= s_min), minlength=edges.size - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = big / n
    p_lo, p_hi = wilson_interval(big, n, confidence)
    return pd.DataFrame(
        {
            "c_lo": edges[:-1],
            "c_hi": edges[1:],
            "c_mid": 0.5 * (edges[:-1] + edges[1:]),
            "n": n.astype(np.int64),
            "n_large": big.astype(np.int64),
            "p": p,
            "p_lo": p_lo,
            "p_hi": p_hi,
        }
    )
