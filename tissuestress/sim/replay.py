r"""Re-running one avalanche from a stored state: its course in time, and where it starts.

Two experiments of the paper on the simulator, from a force-balanced state :math:`S_i` of a
quasi-static run (the pre-yield state of an avalanche, e.g. from a sweep with stored centres):

* :func:`trace_avalanche` — the cumulative number of T1s and the shear stress *inside* the
  minimisation that relaxes one avalanche (paper, "Dynamics of tissue plasticity", Fig. b:
  "number of accumulated plastic rearrangements and tissue shear stress as the avalanche
  progresses"). The strain step :math:`S_i \to S_{i+1}` is redone (affine move
  :math:`\Delta r = \Delta\gamma\,y\,\hat x`, then FIRE at fixed strain); FIRE is deterministic,
  so the state after :math:`k` iterations is the result of the same minimisation stopped at
  ``max_iter = k``: the stress is read there for a grid of :math:`k`, and the T1 events with
  their iteration come from the full minimisation (``record_t1``).
* :func:`trigger_avalanches` — "by manually shrinking vanishing edges at various locations
  within the same configuration" (paper, Discussion): for each chosen edge (cells
  :math:`i, j`) the two cells are pulled apart along their separation, by the smallest
  displacement (bisection) that removes the :math:`i`-:math:`j` contact (a T1 at that edge),
  times ``overshoot``; the state is then minimised at the same strain and the avalanche size is
  the number of neighbour pairs lost against the starting state.

Time is the FIRE iteration (the paper's unit of time in the plasticity dynamics is not given).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from tissuestress.sim.energy import energy as sim_energy
from tissuestress.sim.energy import forces, tension_stress
from tissuestress.sim.fire import FireOptions, minimize
from tissuestress.sim.geometry import triangulate
from tissuestress.sim.shear import detect_t1
from tissuestress.sim.state import State

__all__ = ["AvalancheTrace", "trace_avalanche", "trigger_avalanches", "step_start"]


def step_start(state, dgamma: float):
    r"""The start of the next quasi-static step: affine move :math:`x \to x + \Delta\gamma\,y`
    with the box tilted by :math:`\Delta\gamma` (as :func:`tissuestress.sim.shear` does).

    Parameters
    ----------
    state : sim_State
    dgamma : float
        Strain step (> 0).

    Returns
    -------
    sim_State
    """

    if not (np.isfinite(dgamma) and dgamma > 0):
        raise ValueError(f"dgamma must be positive, got {dgamma!r}")
    moved = state.positions.copy()
    moved[:, 0] += dgamma * moved[:, 1]
    return State(moved, state.box, state.gamma + dgamma)


def _lost_pairs(before, after) -> int:

    t1 = detect_t1(before, after)
    return int((t1["lost_i"] >= 0).sum())


@dataclass(frozen=True)
class AvalancheTrace:
    r"""Result of :func:`trace_avalanche`.

    Attributes
    ----------
    table : DataFrame
        One row per sampled iteration: ``iteration``, ``sigma_xy`` (tension stress, K_P
        sqrt(A0)), ``energy``, ``residual`` (max |F|), ``n_t1`` (cumulative T1 events up to
        this iteration: the contacts the affine move already removed, at iteration 0, plus the
        T1s of the minimisation), ``n_lost`` (neighbour pairs lost against the pre-yield
        state, the net count; transient flips that heal are in ``n_t1`` only).
    n_affine : int
        Contacts removed by the affine move itself (before any relaxation).
    t1 : DataFrame
        The T1 events of the full minimisation (``iteration``, ``lost_i``, ``lost_j``, ``x``,
        ``y``, ...).
    n_iter : int
        Iterations of the full minimisation.
    converged : bool
    sigma_before, sigma_after : float
        Stress of the starting (force-balanced) state and of the relaxed state.
    """

    table: pd.DataFrame
    t1: pd.DataFrame
    n_iter: int
    n_affine: int
    converged: bool
    sigma_before: float
    sigma_after: float


def trace_avalanche(state, p0, kappa_a: float = 0.0, *, dgamma: float = 2e-3, fire=None,
                    n_samples: int = 40) -> AvalancheTrace:
    r"""Stress and cumulative T1 count along the minimisation of one strain step.

    Parameters
    ----------
    state : sim_State
        A force-balanced state (the pre-yield state of the avalanche).
    p0 : float
    kappa_a : float, default 0
    dgamma : float, default 2e-3
        The strain step of the run (paper 2e-3).
    fire : FireOptions, optional
        FIRE settings of the run (default ``FireOptions()``); stall detection is switched off,
        as in a shear step.
    n_samples : int, default 40
        Iterations at which the stress is read (evenly spaced in iteration, plus 0 and the end).

    Returns
    -------
    AvalancheTrace
    """

    if int(n_samples) < 2:
        raise ValueError(f"n_samples must be >= 2, got {n_samples}")
    start = step_start(state, dgamma)
    fire = (FireOptions() if fire is None else fire).replace(stall_window=None)
    final, info = minimize(start, p0, kappa_a, fire=fire, record_t1=True)
    n_iter = int(info.n_iter)
    t1 = (pd.concat(info.t1, ignore_index=True) if len(info.t1)
          else pd.DataFrame(columns=["iteration", "lost_i", "lost_j", "gained_i", "gained_j",
                                     "x", "y"]))
    its = np.unique(np.linspace(0, n_iter, int(n_samples)).round().astype(int))
    ev_it = np.sort(t1.loc[t1["lost_i"] >= 0, "iteration"].to_numpy(float))
    n_affine = _lost_pairs(state, start)  # edges carried through zero length by the affine move
    rows = []
    for k in its:
        if k == 0:
            st = start
        elif k >= n_iter:
            st = final
        else:
            st, _ = minimize(start, p0, kappa_a, fire=fire.replace(max_iter=int(k)))
        rows.append({"iteration": int(k),
                     "sigma_xy": float(tension_stress(st, p0, kappa_a)[0, 1]),
                     "energy": float(sim_energy(st, p0, kappa_a)),
                     "residual": float(np.abs(forces(st, p0, kappa_a)).max()),
                     "n_t1": n_affine + int(np.searchsorted(ev_it, k, side="right")),
                     "n_lost": _lost_pairs(state, st)})
    return AvalancheTrace(pd.DataFrame(rows), t1, n_iter, n_affine, bool(info.converged),
                          float(tension_stress(state, p0, kappa_a)[0, 1]),
                          float(tension_stress(final, p0, kappa_a)[0, 1]))


def _neighbours(state, i: int, j: int) -> bool:

    topo = triangulate(state)
    tri = topo.tri_cells
    has_i = np.any(tri == i, axis=1)
    has_j = np.any(tri == j, axis=1)
    return bool(np.any(has_i & has_j))


def _pulled(state, i: int, j: int, a: float):

    a_vec, b_vec = state.box_vectors
    d = state.positions[j] - state.positions[i]
    d = d - np.round(d[1] / b_vec[1]) * b_vec
    d = d - np.round(d[0] / a_vec[0]) * a_vec
    u = d / np.linalg.norm(d)
    pos = state.positions.copy()
    pos[i] -= 0.5 * a * u
    pos[j] += 0.5 * a * u
    return State(pos, state.box, state.gamma)


def trigger_avalanches(state, p0, kappa_a: float = 0.0, *, pairs, fire=None,
                       overshoot: float = 1.05, max_push: float = 1.0) -> pd.DataFrame:
    r"""Avalanches started by hand at chosen edges of one configuration.

    Parameters
    ----------
    state : sim_State
        A force-balanced state.
    p0 : float
    kappa_a : float, default 0
    pairs : DataFrame or array_like, shape (k, 2)
        Cells ``(cell_i, cell_j)`` sharing the edges to shrink (e.g. rows of
        :func:`tissuestress.sim.avalanches.trigger_edges` on ``sim_edges(state)``).
    fire : FireOptions, optional
        FIRE settings (stall detection off).
    overshoot : float, default 1.05
        Push ``overshoot`` times the smallest displacement that removes the contact.
    max_push : float, default 1.0
        Largest pull-apart displacement tried (units sqrt(A0)); beyond it the edge is reported
        as not flipped.

    Returns
    -------
    DataFrame
        One row per pair: ``cell_i``, ``cell_j``, ``push`` (displacement applied), ``flipped``
        (the contact was removed), ``size`` (neighbour pairs lost after relaxation, against
        ``state``; 0 when the perturbation healed), ``stayed`` (the i-j contact is still absent
        after relaxation), ``sigma_drop`` (:math:`\sigma_{before} - \sigma_{after}`),
        ``energy_drop``, ``n_iter``, ``converged``.
    """

    if isinstance(pairs, pd.DataFrame):
        ij = pairs[["cell_i", "cell_j"]].to_numpy(np.int64)
    else:
        ij = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if np.any(ij < 0) or np.any(ij >= state.n) or np.any(ij[:, 0] == ij[:, 1]):
        raise ValueError(f"pairs must hold two different cell indices in [0, {state.n})")
    if not overshoot >= 1.0:
        raise ValueError(f"overshoot must be >= 1, got {overshoot!r}")
    fire = (FireOptions() if fire is None else fire).replace(stall_window=None)
    sig0 = float(tension_stress(state, p0, kappa_a)[0, 1])
    e0 = float(sim_energy(state, p0, kappa_a))
    rows = []
    for i, j in ij:
        i, j = int(i), int(j)
        row = {"cell_i": i, "cell_j": j, "push": np.nan, "flipped": False, "size": 0,
               "stayed": False, "sigma_drop": 0.0, "energy_drop": 0.0, "n_iter": 0,
               "converged": True}
        if not _neighbours(state, i, j):
            raise ValueError(f"cells {i} and {j} do not share an edge")
        if _neighbours(_pulled(state, i, j, max_push), i, j):
            rows.append(row)
            continue
        lo, hi = 0.0, float(max_push)
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if _neighbours(_pulled(state, i, j, mid), i, j):
                lo = mid
            else:
                hi = mid
        push = hi * overshoot
        start = _pulled(state, i, j, push)
        final, info = minimize(start, p0, kappa_a, fire=fire)
        row.update({"push": push, "flipped": True, "size": _lost_pairs(state, final),
                    "stayed": not _neighbours(final, i, j),
                    "sigma_drop": sig0 - float(tension_stress(final, p0, kappa_a)[0, 1]),
                    "energy_drop": e0 - float(sim_energy(final, p0, kappa_a)),
                    "n_iter": int(info.n_iter), "converged": bool(info.converged)})
        rows.append(row)
    return pd.DataFrame(rows)
