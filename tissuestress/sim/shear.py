"""Quasi-static Lees-Edwards shear, T1 detection and simulator edge tables.

Protocol (paper, Methods; docs/physics.md "Shear step"): each step applies the affine move
Delta r_i = dgamma y_i x together with the box tilt (centres keep their fractional
coordinates), wraps the tilt back into range (re-imaging the centres), and minimises with FIRE.
T1 transitions are the changes of the Delaunay neighbour graph between consecutive minimised
states (pairs lost and pairs gained).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field, fields
from numbers import Integral, Real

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

__all__ = ["ShearResult", "ShearConfig", "shear", "plan_steps", "machine_memory", "MAX_STEPS",
           "P0_MAX", "DGAMMA_MAX", "MAX_UNCONVERGED", "MAX_HOURS", "detect_t1", "edges",
           "EDGE_COLUMNS", "STEP_COLUMNS"]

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


#: Largest number of strain steps :func:`shear` plans unless told otherwise (each step is a
#: FIRE minimisation: 10^6 steps of N = 400 take days).
MAX_STEPS = 1_000_000
#: Largest strain step: one step moves a centre by up to ``dgamma`` box heights, and the tilt
#: wraps at 1/2 (Lees-Edwards); a larger step is no longer quasi-static.
DGAMMA_MAX = 0.5
#: Largest preferred shape index at which the model is known to relax. Measured (N = 16,
#: seeds 0 and 1, FIRE 2.0, 5000 iterations): p0 <= 4.2 converged to 1e-12 at every step;
#: from p0 = 4.3 on, one seed stalled at every step with residual forces of 1-100 (and at
#: p0 = 5 and 6 both did). The paper's range is 3.66-4.0.
P0_MAX = 4.2
#: A shear stops after this many consecutive minimisations that do not converge.
MAX_UNCONVERGED = 5
#: Default time limit of a shear's estimate, in hours.
MAX_HOURS = 24.0
#: Cost model of :meth:`ShearConfig.estimate` (upper-side values measured on a shared 2-core
#: machine, docs/simulator_speed.md: 46 us per FIRE iteration at N = 400, 300-700 iterations
#: per step; a minimised state holds ~3.5 kB per cell with its tessellation and topology).
BYTES_BASE = 300e6
BYTES_PER_CELL = 4096
BYTES_PER_STEP = 200
SECONDS_PER_CELL_ITERATION = 2.5e-7
ITERATIONS_PER_STEP = 500
SECONDS_PER_EIGH_FLOP = 1e-9


def plan_steps(gamma_max: float, dgamma: float, *, modulus_every: int | None = None,
               max_steps: int | None = None) -> int:
    """The number of strain steps of a shear to ``gamma_max`` in steps of ``dgamma``.

    Parameters
    ----------
    gamma_max : float
        Strain to apply (> 0, finite).
    dgamma : float
        Strain step (0 < dgamma <= :data:`DGAMMA_MAX`).
    modulus_every : int, optional
        Checked: an integer >= 1.
    max_steps : int, optional
        Largest plan accepted (default :data:`MAX_STEPS`).

    Returns
    -------
    int
        ``round(gamma_max / dgamma)``.

    Raises
    ------
    ValueError
        Non-numeric, non-positive or non-finite strains, a step above :data:`DGAMMA_MAX`, less
        than one step, or more than ``max_steps`` steps (a typo such as ``gamma_max=1e6``
        would otherwise run for ever). The ratio is bounded before it becomes an int, so
        ``gamma_max=1e308`` is refused, not an OverflowError.
    """
    gamma_max = _real(gamma_max, "gamma_max")
    dgamma = _real(dgamma, "dgamma")
    if not (np.isfinite(gamma_max) and gamma_max > 0):
        raise ValueError(f"gamma_max must be positive and finite, got {gamma_max}")
    if not (np.isfinite(dgamma) and 0 < dgamma <= DGAMMA_MAX):
        raise ValueError(f"dgamma must be in (0, {DGAMMA_MAX:g}], got {dgamma} (a step moves "
                         "cells by up to dgamma box heights)")
    if modulus_every is not None:
        _count(modulus_every, "modulus_every")
    limit = MAX_STEPS if max_steps is None else _count(max_steps, "max_steps")
    ratio = gamma_max / dgamma  # a float: inf when the strains overflow
    if not ratio <= limit + 0.5:
        many = f"{ratio:.3g}" if np.isfinite(ratio) else "more than 1e308"
        raise ValueError(
            f"gamma_max = {gamma_max:g} in steps of dgamma = {dgamma:g} is {many} "
            f"steps, more than max_steps = {limit:g} (each step is a minimisation); shear "
            "less, take larger steps, or raise max_steps")
    n_steps = int(round(ratio))
    if n_steps < 1:
        raise ValueError(f"gamma_max = {gamma_max} is less than one step dgamma = {dgamma}")
    return n_steps


def _real(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def _count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if int(value) < 1:
        raise ValueError(f"{name} must be >= 1, got {value!r}")
    return int(value)


def _limit(value, name: str) -> None:
    if value is not None and not (_real(value, name) > 0 and not np.isnan(value)):
        raise ValueError(f"{name} must be > 0 (or None: no limit), got {value!r}")


def machine_memory() -> int | None:
    """Physical memory of this machine in bytes (None where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


@dataclass(frozen=True, eq=False)
class ShearConfig:
    """What a quasi-static shear does: the model, the strain plan, FIRE, what is recorded,
    and the limits it runs within. Frozen; validated on construction.

    Attributes
    ----------
    p0 : float or (N,) array
        Preferred shape index (dimensionless), one value or one per cell; finite, > 0 and at
        most :data:`P0_MAX` unless ``force`` (above it the model does not relax).
    gamma_max : float
        Strain to apply (> 0, finite).
    dgamma : float
        Strain step (paper: 2e-3; at most :data:`DGAMMA_MAX`).
    kappa_a : float
        Area stiffness kappa_A >= 0 (units of K_P A0).
    fire : FireOptions
        FIRE settings of every minimisation; :func:`shear` sets ``stall_window=None`` (an
        avalanche step legitimately re-triangulates on most iterations for a long time, so a
        shear step only stops at convergence or ``max_iter``).
    dgamma_min : float, optional
        Backtracking strain step: when the affine part of a step would carry an edge through
        zero length (the carried Delaunay topology is no longer valid after the affine move),
        the step is halved, down to ``dgamma_min``, and the strain is applied in these smaller
        sub-steps, each minimised and recorded as its own row (``gamma`` is then not evenly
        spaced; ``step`` counts rows). None (default): the paper's fixed step.
    modulus_every : int, optional
        Compute the Born-Huang shear modulus G every this many steps (a dense 2N x 2N
        eigendecomposition each time).
    record_intra_t1 : bool
        Record T1s inside each minimisation (at re-triangulations) with their FIRE iteration.
    record_positions : bool
        Keep the centres of every step, (S, N, 2).
    predictor : bool
        Start each minimisation from the affine move *plus* the previous step's non-affine
        relaxation. Off by default: it is not the paper's protocol and near an instability it
        can start in another basin (docs/simulator_speed.md).
    max_steps : int
        Refuse plans of more steps than this (:func:`plan_steps`).
    max_unconverged : int or None
        Stop after this many consecutive minimisations that do not converge (the reason is
        ``result.params["stopped"]``); None: never stop.
    max_memory_gb : float, optional
        Refuse a run whose estimated memory (:meth:`estimate`) is above this many GB; None:
        above the machine's physical memory.
    max_hours : float or None
        Refuse a run whose estimated CPU time is above this many hours; None: no limit.
    force : bool
        Run even when p0 is above :data:`P0_MAX` or the estimate is above the limits.
    """

    p0: float | np.ndarray
    gamma_max: float
    dgamma: float = 2e-3
    kappa_a: float = 0.0
    fire: FireOptions = field(default_factory=FireOptions)
    dgamma_min: float | None = None
    modulus_every: int | None = None
    record_intra_t1: bool = False
    record_positions: bool = False
    predictor: bool = False
    max_steps: int = MAX_STEPS
    max_unconverged: int | None = MAX_UNCONVERGED
    max_memory_gb: float | None = None
    max_hours: float | None = MAX_HOURS
    force: bool = False

    def __post_init__(self):
        object.__setattr__(self, "p0", _check_p0(self.p0, bool(self.force)))
        kappa_a = _real(self.kappa_a, "kappa_a")
        if not (np.isfinite(kappa_a) and kappa_a >= 0):
            raise ValueError(f"kappa_a must be >= 0 and finite, got {self.kappa_a!r}")
        object.__setattr__(self, "kappa_a", kappa_a)
        if not isinstance(self.fire, FireOptions):
            raise ValueError(f"fire must be a sim.FireOptions, got {type(self.fire).__name__}")
        plan_steps(self.gamma_max, self.dgamma, modulus_every=self.modulus_every,
                   max_steps=self.max_steps)
        dmin = self.dgamma_min
        if dmin is not None and not (_real(dmin, "dgamma_min") > 0 and dmin <= self.dgamma):
            raise ValueError(f"dgamma_min must be in (0, dgamma], got {dmin!r}")
        for name in ("record_intra_t1", "record_positions", "predictor", "force"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.max_unconverged is not None:
            _count(self.max_unconverged, "max_unconverged")
        _limit(self.max_memory_gb, "max_memory_gb")
        _limit(self.max_hours, "max_hours")

    @property
    def n_steps(self) -> int:
        """Nominal number of strain steps, ``round(gamma_max / dgamma)``."""
        return plan_steps(self.gamma_max, self.dgamma, max_steps=self.max_steps)

    def replace(self, **changes) -> ShearConfig:
        """A copy with some fields changed (validated again)."""
        unknown = sorted(set(changes) - {f.name for f in fields(self)})
        if unknown:
            raise ValueError(f"unknown shear option(s) {unknown}; the options are "
                             f"{[f.name for f in fields(self)]}")
        return dataclasses.replace(self, **changes)

    def estimate(self, n_cells: int) -> dict:
        """Upper-side estimate of a shear of ``n_cells`` cells, before it starts.

        Returns
        -------
        dict
            ``memory_bytes`` (peak resident memory, bytes) and ``seconds`` (CPU time at
            :data:`ITERATIONS_PER_STEP` FIRE iterations per step; a step that does not converge
            takes up to ``fire.max_iter``).
        """
        n = _count(n_cells, "n_cells")
        s = self.n_steps + 1
        mem = BYTES_BASE + BYTES_PER_CELL * n + BYTES_PER_STEP * s
        if self.record_positions:
            mem += 2 * 16 * n * s  # the copies, then np.stack of them
        secs = SECONDS_PER_CELL_ITERATION * n * ITERATIONS_PER_STEP * s
        if self.modulus_every is not None:
            mem += 3 * 8 * (2 * n) ** 2  # the dense Hessian, its eigenvectors, workspace
            n_mod = s // int(self.modulus_every) + 1
            secs += n_mod * (SECONDS_PER_EIGH_FLOP * (2 * n) ** 3
                             + 4 * n * n * SECONDS_PER_CELL_ITERATION)
        return {"memory_bytes": float(mem), "seconds": float(secs)}

    def check_resources(self, n_cells: int) -> dict:
        """:meth:`estimate`, refused (ValueError) above the limits unless ``force``."""
        est = self.estimate(n_cells)
        mem_gb, hours = est["memory_bytes"] / 1e9, est["seconds"] / 3600
        machine = machine_memory()
        limit = self.max_memory_gb
        if limit is None and machine is not None:
            limit = machine / 1e9
        what = f"{int(n_cells):,} cells x {self.n_steps:,} steps"
        if not self.force and limit is not None and mem_gb > limit:
            where = "this machine's memory" if self.max_memory_gb is None else "max_memory_gb"
            raise ValueError(
                f"a shear of {what} needs about {mem_gb:.3g} GB, more than {where} "
                f"({limit:.3g} GB); use fewer cells or steps, or force=True to try anyway")
        if not self.force and self.max_hours is not None and hours > self.max_hours:
            raise ValueError(
                f"a shear of {what} takes about {hours:.3g} h of CPU, more than max_hours = "
                f"{self.max_hours:g}; use fewer cells or steps, raise max_hours, or "
                "force=True")
        return est


def _check_p0(p0, force: bool):
    """p0 as a float or a read-only float array; ValueError outside the model's domain."""
    try:
        if isinstance(p0, str | bytes):
            raise TypeError(p0)
        arr = np.array(p0, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"p0 must be a number or an array of numbers, got {p0!r}") from None
    if arr.ndim > 1 or arr.size == 0:
        raise ValueError(f"p0 must be a number or a 1-D array (one per cell), got shape "
                         f"{arr.shape}")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"p0 must be > 0 and finite (the preferred shape index; the paper "
                         f"uses 3.66-4.0), got {p0!r}")
    top = float(arr.max())
    if top > P0_MAX and not force:
        raise ValueError(
            f"p0 = {top:g} is above {P0_MAX:g}, where the Voronoi model often does not relax "
            "(FIRE stalls with residual forces of order 1 and every step runs to max_iter); "
            f"the paper's range is 3.66-4.0. Pass force=True to try anyway (the run stops "
            f"after {MAX_UNCONVERGED} steps in a row that do not converge)")
    if arr.ndim == 0:
        return float(arr)
    arr.setflags(write=False)
    return arr


def _observe(state, topo, p0, kappa_a):
    ev = Evaluator(topo, p0, kappa_a, state.n)
    en, _ = ev.evaluate(np.ascontiguousarray(state.positions), state.box_vectors, check=False)
    st = ev.stress[0] / state.area
    se = (ev.stress[0] + ev.stress[1]) / state.area
    return float(en), st, se


class _Recorder:
    """The tables of one shear as they grow: step rows, T1 events, recorded centres."""

    def __init__(self, cfg: ShearConfig):
        self.cfg = cfg
        self.rows: list[dict] = []
        self.t1: list[pd.DataFrame] = []
        self.positions: list[np.ndarray] = []
        self.unconverged = 0  # consecutive minimisations that did not converge

    def record(self, step: int, st: State, inf, n_lost: int, n_gained: int) -> dict:
        """Append the row of a minimised state (and its intra-minimisation T1s)."""
        cfg = self.cfg
        en, stt, se = _observe(st, inf.topology, cfg.p0, cfg.kappa_a)
        g = np.nan
        if cfg.modulus_every is not None and step % int(cfg.modulus_every) == 0:
            g = float(shear_modulus(st, cfg.p0, kappa_a=cfg.kappa_a))
        row = dict(
            step=step, gamma=st.gamma, gamma_box=st.gamma_box, energy=en, sigma_xy=stt[0, 1],
            sigma_e_xy=se[0, 1], sigma_xx=stt[0, 0], sigma_yy=stt[1, 1], n_iter=inf.n_iter,
            residual=inf.residual, converged=inf.converged,
            n_retriangulations=inf.n_retriangulations, n_t1=n_lost, n_gained=n_gained, G=g,
        )  # fmt: skip
        self.rows.append(row)
        self.unconverged = 0 if inf.converged else self.unconverged + 1
        if cfg.record_positions:
            self.positions.append(st.positions.copy())
        for ev in inf.t1:
            df = ev.copy()
            df.insert(0, "step", step)
            self.t1.append(df)
        return row

    def between_steps(self, step: int, old: State, new: State, topo_old, topo_new):
        """Record the T1s between two minimised states; returns (pairs lost, pairs gained)."""
        if not neighbours_changed(topo_old, topo_new):
            return 0, 0
        t1 = detect_t1(old, new, topo_old, topo_new)
        t1.insert(0, "iteration", -1)
        t1.insert(0, "step", step)
        self.t1.append(t1)
        return int((t1["lost_i"] >= 0).sum()), int((t1["gained_i"] >= 0).sum())

    def stop_reason(self, n_steps: int) -> str | None:
        """Why the shear must stop now (``max_unconverged`` reached), or None."""
        k = self.cfg.max_unconverged
        if k is None or self.unconverged < k:
            return None
        last, fire = self.rows[-1], self.cfg.fire
        p0 = np.asarray(self.cfg.p0)
        where = f"p0 = {float(p0):g}" if p0.ndim == 0 else f"p0 up to {p0.max():g}"
        return (f"stopped at step {last['step']} of {n_steps} (gamma = {last['gamma']:.4g}): "
                f"{k} minimisations in a row did not converge (last residual "
                f"{last['residual']:.2g} > f_tol = {fire.f_tol:g} after {last['n_iter']} "
                f"iterations): the tissue does not relax at {where}")

    def result(self, final: State, params: dict) -> ShearResult:
        """The :class:`ShearResult` of what was recorded."""
        steps = pd.DataFrame(self.rows, columns=STEP_COLUMNS)
        if self.t1:
            t1_df = pd.concat(self.t1, ignore_index=True)[T1_COLUMNS]
        else:
            t1_df = pd.DataFrame({c: pd.Series(dtype=float) for c in T1_COLUMNS})
        positions = np.stack(self.positions) if self.cfg.record_positions else None
        return ShearResult(steps=steps, t1=t1_df, positions=positions, final=final,
                           params=params)


def _affine(cur: State, topo, dg: float, g_target: float):
    """The affine move of ``cur`` by ``dg`` (new state at strain ``g_target``) and the
    topology carried through it (None when it cannot be carried)."""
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


def _next_step(cfg: ShearConfig, cur: State, topo, g_new: float):
    """The affine move towards strain ``g_new``, halved while it flips an edge
    (``dgamma_min``): returns (moved state, carried topology, strain step, full step?)."""
    dg = g_new - cur.gamma
    nxt, carried = _affine(cur, topo, dg, g_new)
    full = True
    if cfg.dgamma_min is not None:
        while dg / 2 >= cfg.dgamma_min * (1 - 1e-9) and (
            carried is None or not delaunay_ok(nxt, carried)
        ):
            dg, full = dg / 2, False
            nxt, carried = _affine(cur, topo, dg, cur.gamma + dg)
    return nxt, carried, dg, full


def _predicted(nxt: State, carried, u_prev, scale: float):
    """The affine state plus the previous step's non-affine displacement (``predictor``)."""
    raw = nxt.positions + u_prev * scale
    guess = State(raw, nxt.box, nxt.gamma)
    if carried is not None:
        carried = carry_topology(carried, raw, nxt.box_vectors, guess.positions,
                                 guess.box_vectors)
    return guess, carried


def _params(cfg: ShearConfig, state: State, n_steps: int, opts: FireOptions) -> dict:
    return dict(
        n_cells=state.n, box=[state.box.lx, state.box.ly], gamma0=state.gamma,
        p0=np.asarray(cfg.p0).tolist(), kappa_a=cfg.kappa_a, gamma_max=cfg.gamma_max,
        dgamma=cfg.dgamma, n_steps=n_steps, modulus_every=cfg.modulus_every,
        record_intra_t1=cfg.record_intra_t1, predictor=cfg.predictor, fire=opts.to_dict(),
        dgamma_min=cfg.dgamma_min,
    )  # fmt: skip


def shear(state: State, config: ShearConfig, *, callback=None,
          progress: bool = False) -> ShearResult:
    """Quasi-static simple shear from ``state.gamma`` to ``state.gamma + config.gamma_max``.

    Parameters
    ----------
    state : State
        Initial state of N cells; it is minimised first (step 0).
    config : ShearConfig
        The model (p0, kappa_a), the strain plan, FIRE, what to record and the limits.
        Before anything runs, :meth:`ShearConfig.check_resources` refuses a run beyond the
        memory or time limits (unless ``config.force``).
    callback : callable, optional
        ``callback(step, state, row)`` after each step (``row`` a dict of the step's columns);
        return True to stop early.
    progress : bool
        Show a tqdm bar with gamma, sigma_xy and iterations.

    Returns
    -------
    ShearResult
        ``steps`` has one row per minimised state (S rows), ``positions`` is (S, N, 2) with
        ``record_positions``. After ``config.max_unconverged`` minimisations in a row that do
        not converge the run stops early and ``params["stopped"]`` says why.

    Raises
    ------
    ValueError
        Not a State or a ShearConfig; a per-cell p0 of another length than N; an estimate
        above the limits.

    Examples
    --------
    >>> from tissuestress import sim
    >>> st = sim.random_state(16, seed=0)
    >>> res = sim.shear(st, sim.ShearConfig(p0=3.7, gamma_max=0.004, dgamma=2e-3))
    >>> res.steps["step"].tolist(), bool(res.steps["converged"].all())
    ([0, 1, 2], True)
    >>> round(float(res.steps["gamma"].iloc[-1]), 6)
    0.004
    """
    if not isinstance(state, State):
        raise ValueError(f"expected a sim.State, got {type(state).__name__}")
    if not isinstance(config, ShearConfig):
        raise ValueError(f"config must be a sim.ShearConfig, got {type(config).__name__}")
    cfg = config
    if np.ndim(cfg.p0) == 1 and len(cfg.p0) != state.n:
        raise ValueError(f"p0 has {len(cfg.p0)} values for {state.n} cells")
    n_steps = cfg.n_steps
    cfg.check_resources(state.n)
    # never cut a shear step short with minimize's T1-stall detector (it only stops at
    # max_iter, reported as not converged)
    opts = cfg.fire.replace(stall_window=None)
    mkw = dict(fire=opts, record_t1=cfg.record_intra_t1)
    params = _params(cfg, state, n_steps, opts)
    rec = _Recorder(cfg)
    bar = progress_bar(None, total=n_steps, desc="shear", unit="step") if progress else None
    cur, info = minimize(state, cfg.p0, cfg.kappa_a, **mkw)
    topo = info.topology
    rec.record(0, cur, info, 0, 0)
    u_prev, dg_prev = None, cfg.dgamma
    try:
        k, nominal = 0, 1
        while nominal <= n_steps and not rec.stop_reason(n_steps):
            k += 1
            nxt, carried, dg, full = _next_step(cfg, cur, topo, state.gamma + nominal * cfg.dgamma)
            nominal += full
            start = nxt
            if cfg.predictor and u_prev is not None:
                start, carried = _predicted(nxt, carried, u_prev, dg / dg_prev)
            new, info = minimize(start, cfg.p0, cfg.kappa_a, topology=carried, **mkw)
            if cfg.predictor:
                u_prev, dg_prev = new.minimum_image(new.positions - nxt.positions), dg
            n_lost, n_gained = rec.between_steps(k, cur, new, topo, info.topology)
            row = rec.record(k, new, info, n_lost, n_gained)
            cur, topo = new, info.topology
            if bar is not None and full:
                bar.update(1)
                bar.set_postfix(gamma=f"{cur.gamma:.3f}", sigma=f"{row['sigma_xy']:+.4f}",
                                it=info.n_iter)
            if callback is not None and callback(k, cur, row):
                break
    finally:
        if bar is not None:
            bar.close()
    stopped = rec.stop_reason(n_steps)
    if stopped:
        params["stopped"] = stopped
    return rec.result(cur, params)
