"""Quasi-static Lees-Edwards shear, T1 detection and simulator edge tables.

Protocol (paper, Methods; docs/physics.md "Shear step"): each step applies the affine move
Delta r_i = dgamma y_i x together with the box tilt (centres keep their fractional
coordinates), wraps the tilt back into range (re-imaging the centres), and minimises with FIRE.
T1 transitions are the changes of the Delaunay neighbour graph between consecutive minimised
states (pairs lost and pairs gained).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from tissuestress.sim.energy import Evaluator, edge_tensions
from tissuestress.sim.fire import FireOptions, minimize
from tissuestress.sim.geometry import (
    carry_topology,
    delaunay_ok,
    detect_t1,
    neighbours_changed,
    tessellate,
)
from tissuestress.sim.modulus import shear_modulus
from tissuestress.sim.runs import ShearResult
from tissuestress.sim.state import State
from tissuestress.util.progress import progress_bar

__all__ = ["ShearResult", "shear", "plan_steps", "MAX_STEPS", "detect_t1", "edges", "EDGE_COLUMNS", "STEP_COLUMNS"]

#: the edge-table columns of docs/data_model.md, plus the simulator's ``tension``
EDGE_COLUMNS = [
    "frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1", "length", "angle", "interior", "tension",
]  # fmt: skip

#: columns of :attr:`ShearResult.steps`
STEP_COLUMNS = [
    "step", "gamma", "gamma_box", "energy", "sigma_xy", "sigma_e_xy", "sigma_xx", "sigma_yy",
    "n_iter", "residual", "converged", "n_retriangulations", "n_t1", "n_gained", "G",
]  # fmt: skip

T1_COLUMNS = [
    "step", "iteration", "lost_i", "lost_j", "gained_i", "gained_j", "x", "y",
]  # fmt: skip


# ------------------------------------------------------------------ edge tables


def edges(states, p0=None, frame: int | None = None) -> pd.DataFrame:
    """Edge table of exact Voronoi geometry, with the columns of docs/data_model.md.

    Parameters
    ----------
    states : State or sequence of State
        One state (one frame) or a movie of states (frames 0, 1, ...).
    p0 : float or (N,) array, optional
        Preferred shape index, for the ``tension`` column (eq. def:tension, the magnitude
        2[(p_i - p0) + (p_j - p0)]); NaN when not given.
    frame : int, optional
        Frame index of the first state (default 0).

    Returns
    -------
    DataFrame
        One row per Voronoi edge per frame: frame, cell_i < cell_j (cell indices), x0, y0, x1,
        y1 (model units, y up; vertices placed next to cell_i's centre, so they can lie slightly
        outside the box), length, angle (degrees in [0, 180), counter-clockwise from +x),
        interior (all True: a periodic tissue has no border), tension.
    """
    if isinstance(states, State):
        states = [states]
    start = 0 if frame is None else int(frame)
    parts = []
    for k, st in enumerate(states):
        if not isinstance(st, State):
            raise ValueError(f"edges: item {k} is a {type(st).__name__}, not a sim.State")
        tess = tessellate(st)
        ci, cj = tess.edge_cells[:, 0], tess.edge_cells[:, 1]
        keep = ci != cj
        p = tess.edge_start[keep]
        v = tess.edge_vector[keep]
        ang = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 180.0
        ang[ang >= 180.0] = 0.0
        ten = edge_tensions(tess, p0)[keep] if p0 is not None else np.full(keep.sum(), np.nan)
        parts.append(
            pd.DataFrame(
                {
                    "frame": np.full(keep.sum(), start + k, dtype=np.int64),
                    "cell_i": ci[keep].astype(np.int64),
                    "cell_j": cj[keep].astype(np.int64),
                    "x0": p[:, 0],
                    "y0": p[:, 1],
                    "x1": p[:, 0] + v[:, 0],
                    "y1": p[:, 1] + v[:, 1],
                    "length": np.hypot(v[:, 0], v[:, 1]),
                    "angle": ang,
                    "interior": np.ones(keep.sum(), dtype=bool),
                    "tension": ten,
                }
            )
        )
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in EDGE_COLUMNS})
    return pd.concat(parts, ignore_index=True)[EDGE_COLUMNS]


# ------------------------------------------------------------------ the shear protocol




def _observe(state, topo, p0, kappa_a):
    ev = Evaluator(topo, p0, kappa_a, state.n)
    en, _ = ev.evaluate(np.ascontiguousarray(state.positions), state.box_vectors, check=False)
    st = ev.stress[0] / state.area
    se = (ev.stress[0] + ev.stress[1]) / state.area
    return float(en), st, se


#: Largest number of strain steps :func:`shear` plans unless told otherwise (each step is a
#: FIRE minimisation: 10^6 steps of N = 400 take days).
MAX_STEPS = 1_000_000


def plan_steps(gamma_max: float, dgamma: float, *, modulus_every: int | None = None,
               max_steps: int | None = None) -> int:
    """The number of strain steps of a shear to ``gamma_max`` in steps of ``dgamma``.

    Parameters
    ----------
    gamma_max : float
        Strain to apply (> 0, finite).
    dgamma : float
        Strain step (> 0, finite).
    modulus_every : int, optional
        Checked: >= 1.
    max_steps : int, optional
        Largest plan accepted (default :data:`MAX_STEPS`).

    Returns
    -------
    int
        ``round(gamma_max / dgamma)``.

    Raises
    ------
    ValueError
        Non-positive or non-finite strains, less than one step, or more than ``max_steps``
        steps (a typo such as ``gamma_max=1e6`` would otherwise run for ever).
    """
    if not (np.isfinite(gamma_max) and gamma_max > 0):
        raise ValueError(f"gamma_max must be positive, got {gamma_max}")
    if not (np.isfinite(dgamma) and dgamma > 0):
        raise ValueError(f"dgamma must be positive, got {dgamma}")
    if modulus_every is not None and int(modulus_every) < 1:
        raise ValueError(f"modulus_every must be >= 1, got {modulus_every}")
    n_steps = int(round(gamma_max / dgamma))
    if n_steps < 1:
        raise ValueError(f"gamma_max = {gamma_max} is less than one step dgamma = {dgamma}")
    limit = MAX_STEPS if max_steps is None else int(max_steps)
    if n_steps > limit:
        raise ValueError(
            f"gamma_max = {gamma_max:g} in steps of dgamma = {dgamma:g} is {n_steps:.3g} "
            f"steps, more than max_steps = {limit:g} (each step is a minimisation); shear "
            "less, take larger steps, or raise max_steps")
    return n_steps


def shear(
    state: State,
    p0,
    kappa_a: float = 0.0,
    *,
    gamma_max: float,
    dgamma: float = 2e-3,
    fire: FireOptions | None = None,
    modulus_every: int | None = None,
    record_intra_t1: bool = False,
    record_positions: bool = False,
    callback=None,
    progress: bool = False,
    predictor: bool = False,
    max_steps: int | None = None,
    dgamma_min: float | None = None,
    **fire_kw,
) -> ShearResult:
    """Quasi-static simple shear from ``state.gamma`` to ``state.gamma + gamma_max``.

    Parameters
    ----------
    state : State
        Initial state; it is minimised first (step 0).
    p0 : float or (N,) array
    kappa_a : float
        Area stiffness kappa_A >= 0.
    gamma_max : float
        Strain to apply (> 0; keyword).
    dgamma : float
        Strain step (paper: 2e-3).
    fire : FireOptions, optional
        FIRE settings of every minimisation (default ``FireOptions()``), with
        ``stall_window=None``: an avalanche step legitimately re-triangulates on most
        iterations for a long time, so a shear step only stops at convergence or ``max_iter``.
    modulus_every : int, optional
        Compute the Born-Huang shear modulus G every this many steps (needs
        :mod:`tissuestress.sim.modulus`).
    record_intra_t1 : bool
        Record T1s inside each minimisation (at re-triangulations) with their FIRE iteration.
    record_positions : bool
        Keep the centres of every step, (S, N, 2).
    callback : callable, optional
        ``callback(step, state, row)`` after each step (``row`` a dict of the step's columns);
        return True to stop early.
    progress : bool
        Show a tqdm bar with gamma, sigma_xy and iterations.
    predictor : bool
        Start each minimisation from the affine move *plus* the previous step's non-affine
        relaxation (linear extrapolation along the elastic branch). Off by default: it is not
        the paper's protocol and near an instability it can start in another basin; see
        docs/simulator_speed.md for what it saves.
    max_steps : int, optional
        Refuse plans of more steps than this (default :data:`MAX_STEPS`); see
        :func:`plan_steps`.
    dgamma_min : float, optional
        Backtracking strain step: when the affine part of a step would carry an edge
        through zero length (the carried Delaunay topology is no longer valid after the affine
        move), the step is halved, down to ``dgamma_min``, and the strain is applied in these
        smaller sub-steps, each minimised and recorded as its own row (``gamma`` is then not
        evenly spaced; ``step`` counts rows). The instability is approached more closely than
        with a fixed ``dgamma``. None (default): the paper's fixed step.
    **fire_kw
        Fields of :class:`~tissuestress.sim.FireOptions` (``f_tol``, ``max_iter``, ...)
        overriding ``fire``.

    Returns
    -------
    ShearResult
    """
    if not isinstance(state, State):
        raise ValueError(f"expected a sim.State, got {type(state).__name__}")
    n_steps = plan_steps(gamma_max, dgamma, modulus_every=modulus_every, max_steps=max_steps)
    if dgamma_min is not None and not (np.isfinite(dgamma_min) and 0 < dgamma_min <= dgamma):
        raise ValueError(f"dgamma_min must be in (0, dgamma], got {dgamma_min!r}")
    gmod = shear_modulus if modulus_every is not None else None
    # an avalanche step legitimately re-triangulates on most iterations for a long time:
    # never cut a shear step short with minimize's T1-stall detector (it only stops at
    # max_iter, reported as not converged)
    opts = FireOptions.resolve(fire, **fire_kw).replace(stall_window=None)
    mkw = dict(fire=opts, record_t1=record_intra_t1)
    params = dict(
        n_cells=state.n, box=[state.box.lx, state.box.ly], gamma0=state.gamma,
        p0=np.asarray(p0).tolist(), kappa_a=kappa_a, gamma_max=gamma_max, dgamma=dgamma,
        n_steps=n_steps, modulus_every=modulus_every, record_intra_t1=record_intra_t1,
        predictor=predictor, fire=opts.to_dict(), dgamma_min=dgamma_min,
    )  # fmt: skip
    gamma0 = state.gamma
    rows, t1_parts, pos_rec = [], [], []

    bar = None
    if progress:

        bar = progress_bar(None, total=n_steps, desc="shear", unit="step")

    cur, info = minimize(state, p0, kappa_a, **mkw)
    topo = info.topology

    def record(step, st, inf, n_lost, n_gained):
        en, stt, se = _observe(st, inf.topology, p0, kappa_a)
        g = np.nan
        if gmod is not None and step % int(modulus_every) == 0:
            g = float(gmod(st, p0, kappa_a=kappa_a))
        row = dict(
            step=step, gamma=st.gamma, gamma_box=st.gamma_box, energy=en, sigma_xy=stt[0, 1],
            sigma_e_xy=se[0, 1], sigma_xx=stt[0, 0], sigma_yy=stt[1, 1], n_iter=inf.n_iter,
            residual=inf.residual, converged=inf.converged,
            n_retriangulations=inf.n_retriangulations, n_t1=n_lost, n_gained=n_gained, G=g,
        )  # fmt: skip
        rows.append(row)
        if record_positions:
            pos_rec.append(st.positions.copy())
        for ev in inf.t1:
            df = ev.copy()
            df.insert(0, "step", step)
            t1_parts.append(df)
        return row

    record(0, cur, info, 0, 0)
    u_prev, dg_prev = None, dgamma
    def affine(dg, g_target):
        moved = cur.positions.copy()
        moved[:, 0] += dg * moved[:, 1]
        nxt = State(moved, cur.box, g_target)
        deform = np.array([[1.0, dg], [0.0, 1.0]])
        try:
            carried = carry_topology(
                topo, cur.positions, cur.box_vectors, nxt.positions, nxt.box_vectors, deform
            )
        except ValueError:
            carried = None
        return nxt, carried

    try:
        k, nominal = 0, 1
        while nominal <= n_steps:
            k += 1
            g_new = gamma0 + nominal * dgamma
            dg = g_new - cur.gamma
            nxt, carried = affine(dg, g_new)
            full = True
            if dgamma_min is not None:
                # backtrack: halve the step while its affine part alone flips an edge
                while dg / 2 >= dgamma_min * (1 - 1e-9) and (
                    carried is None or not delaunay_ok(nxt, carried)
                ):
                    dg, full = dg / 2, False
                    nxt, carried = affine(dg, cur.gamma + dg)
            if full:
                nominal += 1
            if predictor and u_prev is not None:
                # start from the affine move plus the previous step's non-affine displacement
                raw = nxt.positions + u_prev * (dg / dg_prev)
                guess = State(raw, nxt.box, nxt.gamma)
                if carried is not None:
                    carried = carry_topology(
                        carried, raw, nxt.box_vectors, guess.positions, guess.box_vectors
                    )
                start = guess
            else:
                start = nxt
            new, info = minimize(start, p0, kappa_a, topology=carried, **mkw)
            if predictor:
                u_prev, dg_prev = new.minimum_image(new.positions - nxt.positions), dg
            n_lost = n_gained = 0
            if neighbours_changed(topo, info.topology):
                t1 = detect_t1(cur, new, topo, info.topology)
                n_lost = int((t1["lost_i"] >= 0).sum())
                n_gained = int((t1["gained_i"] >= 0).sum())
                t1.insert(0, "iteration", -1)
                t1.insert(0, "step", k)
                t1_parts.append(t1)
            row = record(k, new, info, n_lost, n_gained)
            cur, topo = new, info.topology
            if bar is not None and full:
                bar.update(1)
                bar.set_postfix(
                    gamma=f"{cur.gamma:.3f}", sigma=f"{row['sigma_xy']:+.4f}", it=info.n_iter
                )
            if callback is not None and callback(k, cur, row):
                break
    finally:
        if bar is not None:
            bar.close()
    steps = pd.DataFrame(rows, columns=STEP_COLUMNS)
    if t1_parts:
        t1_df = pd.concat(t1_parts, ignore_index=True)[T1_COLUMNS]
    else:
        t1_df = pd.DataFrame({c: pd.Series(dtype=float) for c in T1_COLUMNS})
    return ShearResult(
        steps=steps,
        t1=t1_df,
        positions=np.stack(pos_rec) if record_positions else None,
        final=cur,
        params=params,
    )
