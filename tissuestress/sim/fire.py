"""FIRE energy minimisation of the Voronoi model (Bitzek et al., PRL 97, 170201, 2006).

Constants of the original paper: N_min = 5, f_inc = 1.1, f_dec = 0.5, alpha_start = 0.1,
f_alpha = 0.99, dt_max = 10 dt0 (docs/physics.md, "Minimisation"). ``algorithm="fire2"`` selects
FIRE 2.0 (Guenole et al., Comput. Mater. Sci. 175, 109584, 2020): no dt decrease during the
first N_delay = 20 steps, dt_min = 0.02 dt0, and half a step back-tracked on uphill motion.
Both use unit masses and the semi-implicit Euler integrator (v += dt F; mix; x += dt v).

The whole loop runs in one numba kernel; it returns to Python only to re-triangulate when the
empty-circumcircle test fails (:mod:`.geometry`), so the Delaunay topology is reused between
force evaluations.

Stopping: ``criterion="max"`` stops when max_i |F_i| < f_tol (the paper's Methods);
``"mean"`` when mean_i |F_i| < f_tol (the paper's published code). A run that hits
``max_iter`` is reported ``converged=False`` with the residual it reached.

The settings of a minimisation are one frozen :class:`FireOptions`, passed unchanged through
:func:`minimize`, :func:`~tissuestress.sim.shear`, :func:`~tissuestress.sim.random_state`, the
sweeps (:mod:`tissuestress.sim.sweep`) and the ``simulate``/``sweep`` commands.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from tissuestress.sim.energy import Evaluator, _evaluate
from tissuestress.sim.geometry import (
    INCIRCLE_TOL,
    Topology,
    carry_topology,
    detect_t1,
    neighbours_changed,
    triangulate,
)
from tissuestress.sim.state import State

__all__ = ["FireOptions", "MinimizeInfo", "minimize", "DT0"]

#: default initial FIRE time step (unit masses, model units); chosen by benchmarks/bench_sim.py
#: (0.03 is ~10 % faster in most runs but was 2.4x slower in one; see docs/simulator_speed.md)
DT0 = 0.02

# status codes of the kernel
_CONVERGED, _MAX_ITER, _RETRIANGULATE = 0, 1, 2

#: stall detection at a T1 cusp: over the last STALL_WINDOW iterations, at least
#: STALL_RETRI_FRACTION of them re-triangulated and the best residual fell by less than
#: STALL_PROGRESS (relative). Such a run sits on a four-fold vertex where the force is
#: discontinuous (a Voronoi edge of length ~0 flips back and forth) and stops as "stalled_t1".
STALL_WINDOW = 2000
STALL_RETRI_FRACTION = 0.5
STALL_PROGRESS = 0.01


@dataclass(frozen=True)
class FireOptions:
    """Settings of the FIRE minimiser; frozen, validated on construction.

    Every function that minimises takes ``fire=FireOptions(...)``; the same names are also
    accepted as keyword arguments there (``minimize(state, p0, f_tol=1e-10)``), which override
    the fields of ``fire`` (see :meth:`resolve`).

    Attributes
    ----------
    f_tol : float
        Stop when the residual (see ``criterion``) is below this, K_P sqrt(A0) (> 0). The force
        round-off floor at N = 400 is ~1e-15 (see :func:`~tissuestress.sim.force_noise`).
    max_iter : int
        Iteration cap (>= 0); reaching it gives ``converged=False``.
    criterion : {"max", "mean"}
        max_i |F_i| (paper's Methods) or mean_i |F_i| (paper's published code).
    algorithm : {"fire2", "fire"}
        FIRE 2.0 (Guenole 2020; the default, 4-13 % fewer iterations per strain step than
        FIRE in benchmarks/bench_sim.py, docs/simulator_speed.md) or FIRE (Bitzek 2006).
    dt0 : float
        Initial time step (unit masses, > 0).
    dt_max : float or None
        Largest time step; None: 10 dt0.
    max_step : float
        Largest displacement of any centre in one iteration, in mean cell spacings
        sqrt(A/N) (> 0; the whole move is scaled down; it only acts far from a minimum, e.g.
        from random centres, and keeps FIRE from blowing up there).
    stall_window : int or None
        Stop with ``reason="stalled_t1"`` when, over this many iterations, at least half
        re-triangulated and the best residual fell by less than 1 % (FIRE zigzagging across a
        T1 cusp of the energy, where the force is discontinuous). None or 0 disables it (such
        runs go on to ``max_iter``; a few of them slide off the cusp after ~1e5 iterations and
        converge). :func:`~tissuestress.sim.shear` always disables it for its strain steps.
        To avoid the cusps from raw random centres use ``random_state(..., pre_p0=3.0)``.
    """

    f_tol: float = field(default=1e-12, metadata={"help": "FIRE stops when the residual force "
                                                  "is below this"})
    max_iter: int = field(default=100_000, metadata={"help": "FIRE iteration cap per "
                                                     "minimisation"})
    criterion: str = field(default="max", metadata={
        "choices": ("max", "mean"),
        "help": "residual: max |F_i| or mean |F_i| (the paper's code)"})
    algorithm: str = field(default="fire2", metadata={
        "choices": ("fire2", "fire"), "help": "FIRE 2.0 or FIRE (Bitzek 2006)"})
    dt0: float = field(default=DT0, metadata={"help": "initial FIRE time step"})
    dt_max: float | None = field(default=None, metadata={"help": "largest FIRE time step "
                                                         "(default 10 x dt0)"})
    max_step: float = field(default=0.1, metadata={"help": "largest move of a centre per "
                                                   "iteration, in cell spacings"})
    stall_window: int | None = field(default=STALL_WINDOW, metadata={
        "help": "stop a minimisation stalled on a T1 cusp after this many iterations "
                "(0: never; shear steps never stop early)"})

    def __post_init__(self):
        def num(name, kind):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise ValueError(f"{name} must be a number, got {v!r}")
            if kind is int and v != int(v):
                raise ValueError(f"{name} must be an integer, got {v!r}")
            object.__setattr__(self, name, kind(v))
            return kind(v)

        f_tol = num("f_tol", float)
        if not (f_tol > 0 and np.isfinite(f_tol)):
            raise ValueError(f"f_tol must be positive, got {f_tol}")
        if num("max_iter", int) < 0:
            raise ValueError(f"max_iter must be >= 0, got {self.max_iter}")
        if self.criterion not in ("max", "mean"):
            raise ValueError(f"criterion must be 'max' or 'mean', got {self.criterion!r}")
        if self.algorithm not in ("fire", "fire2"):
            raise ValueError(f"algorithm must be 'fire' or 'fire2', got {self.algorithm!r}")
        dt0 = num("dt0", float)
        if not (dt0 > 0 and np.isfinite(dt0)):
            raise ValueError(f"dt0 must be positive, got {dt0}")
        if self.dt_max is not None:
            dt_max = num("dt_max", float)
            if not (dt_max > 0 and np.isfinite(dt_max)):
                raise ValueError(f"dt_max must be positive or None, got {dt_max}")
        max_step = num("max_step", float)
        if not (max_step > 0 and np.isfinite(max_step)):
            raise ValueError(f"max_step must be positive, got {max_step}")
        if self.stall_window is not None and num("stall_window", int) < 0:
            raise ValueError(f"stall_window must be >= 0 or None, got {self.stall_window}")

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """The option names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes) -> FireOptions:
        """A copy with some fields changed (unknown names: ValueError listing the known ones)."""
        unknown = sorted(set(changes) - set(self.fields()))
        if unknown:
            raise ValueError(
                f"unknown FIRE option(s) {unknown}; the options are {list(self.fields())}"
            )
        return dataclasses.replace(self, **changes) if changes else self

    @classmethod
    def resolve(cls, fire: FireOptions | None = None, **overrides) -> FireOptions:
        """``fire`` (default ``FireOptions()``) with keyword ``overrides`` applied."""
        if fire is None:
            fire = cls()
        elif not isinstance(fire, FireOptions):
            raise ValueError(f"fire must be a sim.FireOptions, got {type(fire).__name__}")
        return fire.replace(**overrides)

    def to_dict(self) -> dict:
        """The options as a plain dict (JSON-ready)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class MinimizeInfo:
    """What a minimisation did.

    Attributes
    ----------
    converged : bool
        The residual fell below ``f_tol`` (never True at the iteration cap).
    n_iter : int
        FIRE iterations (= force evaluations after the first).
    residual : float
        Final value of the stopping measure (max or mean |F_i|, K_P sqrt(A0)).
    best_residual : float
        Smallest residual seen during the run (the achieved floor when not converged).
    energy : float
        Final energy.
    n_retriangulations : int
        Full re-triangulations done because the Delaunay test failed.
    reason : str
        "converged", "max_iter", or "stalled_t1": FIRE oscillated across a neighbour change
        (re-triangulating on most iterations without lowering the residual, see
        ``STALL_WINDOW``); the state sits on a cusp of the energy (a Voronoi edge of length ~0,
        force discontinuous there) and is not a force-balanced state.
    criterion : str
    f_tol : float
    t1 : list of DataFrame
        Intra-minimisation neighbour changes (only if ``record_t1``), one table per
        re-triangulation that changed the graph: columns iteration and those of
        :func:`~tissuestress.sim.detect_t1`.
    """

    converged: bool
    n_iter: int
    residual: float
    best_residual: float
    energy: float
    n_retriangulations: int
    reason: str
    criterion: str
    f_tol: float
    t1: list = field(default_factory=list, repr=False)
    topology: Topology | None = field(default=None, repr=False)


@njit(cache=True)
def _residual(frc, use_max):
    n = frc.shape[0]
    acc = 0.0
    for i in range(n):
        f = np.sqrt(frc[i, 0] ** 2 + frc[i, 1] ** 2)
        if use_max:
            if f > acc:
                acc = f
        else:
            acc += f
    return acc if use_max else acc / n


@njit(cache=True)
def _fire_kernel(
    pos, vel, vecs, tri_cells, tri_shift, ring_ptr, ring_tri, ring_corner, p0, kappa,
    off, u, mb, mc, dvert, g, gt, areas, perims, frc, stress,
    fs, params, f_tol, use_max, max_iter, it0, fire2,
):  # fmt: skip
    """FIRE iterations from (pos, vel, frc); returns (status, iteration, residual, energy).

    ``fs`` = [dt, alpha, n_pos, n_iter_total, best_residual, energy] is updated in place so a
    run can resume after a re-triangulation. ``frc`` must hold the forces at ``pos``.
    params = [dt_max, dt_min, n_min, f_inc, f_dec, alpha_start, f_alpha, n_delay, tol].
    """
    dt = fs[0]
    alpha = fs[1]
    n_pos = fs[2]
    en = fs[5]
    dt_max, dt_min, n_min, f_inc, f_dec = params[0], params[1], params[2], params[3], params[4]
    alpha_start, f_alpha, n_delay, tol = params[5], params[6], params[7], params[8]
    max_step = params[9]
    n = pos.shape[0]
    it = it0
    res = _residual(frc, use_max)
    while True:
        if res < fs[4]:
            fs[4] = res
        if res < f_tol:
            fs[0], fs[1], fs[2], fs[5] = dt, alpha, n_pos, en
            return 0, it, res, en
        if it >= max_iter:
            fs[0], fs[1], fs[2], fs[5] = dt, alpha, n_pos, en
            return 1, it, res, en
        pw = 0.0
        for i in range(n):
            pw += frc[i, 0] * vel[i, 0] + frc[i, 1] * vel[i, 1]
        if pw > 0.0:
            n_pos += 1
            if n_pos > n_min:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        else:
            n_pos = 0
            if (not fire2) or it >= n_delay:
                dt = max(dt * f_dec, dt_min)
                alpha = alpha_start
            if fire2:
                for i in range(n):
                    pos[i, 0] -= 0.5 * dt * vel[i, 0]
                    pos[i, 1] -= 0.5 * dt * vel[i, 1]
            vel[:, :] = 0.0
        # semi-implicit Euler with FIRE velocity mixing
        vn = 0.0
        fn = 0.0
        for i in range(n):
            vel[i, 0] += dt * frc[i, 0]
            vel[i, 1] += dt * frc[i, 1]
            vn += vel[i, 0] ** 2 + vel[i, 1] ** 2
            fn += frc[i, 0] ** 2 + frc[i, 1] ** 2
        vn = np.sqrt(vn)
        fn = np.sqrt(fn)
        mix = alpha * vn / fn if fn > 0.0 else 0.0
        vmax2 = 0.0
        for i in range(n):
            vel[i, 0] = (1.0 - alpha) * vel[i, 0] + mix * frc[i, 0]
            vel[i, 1] = (1.0 - alpha) * vel[i, 1] + mix * frc[i, 1]
            v2 = vel[i, 0] ** 2 + vel[i, 1] ** 2
            if v2 > vmax2:
                vmax2 = v2
        # no centre moves more than max_step in one iteration (far from a minimum only)
        step = dt
        if dt * np.sqrt(vmax2) > max_step:
            step = max_step / np.sqrt(vmax2)
        for i in range(n):
            pos[i, 0] += step * vel[i, 0]
            pos[i, 1] += step * vel[i, 1]
        it += 1
        en, ok = _evaluate(
            pos, vecs, tri_cells, tri_shift, ring_ptr, ring_tri, ring_corner, p0, kappa,
            off, u, mb, mc, dvert, g, gt, areas, perims, frc, stress, True, tol, False,
        )  # fmt: skip
        if not ok:
            fs[0], fs[1], fs[2], fs[5] = dt, alpha, n_pos, en
            return 2, it, res, en
        res = _residual(frc, use_max)


def is_stalled(hist, window=STALL_WINDOW):
    """True if the last ``window`` iterations re-triangulated often without progress.

    ``hist`` lists (iteration, best residual so far) at each re-triangulation.
    """
    it_now, best_now = hist[-1]
    if it_now < window:
        return False
    start = it_now - window
    k = len(hist) - 1
    while k > 0 and hist[k - 1][0] >= start:
        k -= 1
    if len(hist) - k < STALL_RETRI_FRACTION * window or k == 0:
        return False
    best_then = hist[k - 1][1]  # best residual at (just before) the window's start
    return best_now > (1.0 - STALL_PROGRESS) * best_then


def minimize(
    state: State,
    p0,
    kappa_a: float = 0.0,
    *,
    fire: FireOptions | None = None,
    record_t1: bool = False,
    topology: Topology | None = None,
    **fire_kw,
) -> tuple[State, MinimizeInfo]:
    """Minimise the energy over the cell centres with FIRE at fixed box and strain.

    Parameters
    ----------
    state : State
        Starting centres (box and gamma are kept).
    p0 : float or (N,) array
        Preferred shape index.
    kappa_a : float
        Area stiffness kappa_A >= 0.
    fire : FireOptions, optional
        Tolerance, iteration cap, stopping criterion, algorithm, time steps, stall detection
        (default ``FireOptions()``: max |F_i| < 1e-12, FIRE 2.0).
    record_t1 : bool
        Record neighbour changes at every re-triangulation with their iteration index.
    topology : Topology, optional
        A triangulation of ``state`` to start from (checked; rebuilt if not Delaunay).
    **fire_kw
        Fields of :class:`FireOptions` (``f_tol``, ``max_iter``, ``criterion``,
        ``algorithm``, ``dt0``, ``dt_max``, ``max_step``, ``stall_window``) overriding
        ``fire``.

    Returns
    -------
    state : State
        The final state (wrapped centres).
    info : MinimizeInfo
    """
    if not isinstance(state, State):
        raise ValueError(f"expected a sim.State, got {type(state).__name__}")
    opts = FireOptions.resolve(fire, **fire_kw)
    f_tol, max_iter, criterion, dt0 = opts.f_tol, opts.max_iter, opts.criterion, opts.dt0
    stall_window = opts.stall_window
    params, fire2 = _kernel_parameters(opts, state)
    vecs = state.box_vectors
    pos = np.array(state.positions, dtype=np.float64)
    vel = np.zeros_like(pos)
    topo = triangulate(state) if topology is None else topology
    n_retri = 0
    ev = Evaluator(topo, p0, kappa_a, state.n)
    en, ok = ev.evaluate(pos, vecs)
    events = []
    if not ok:
        topo = _retriangulated(state, topo, record_t1, 0, events, keep_empty=True)
        n_retri += 1
        ev = Evaluator(topo, ev.p0, ev.kappa, state.n)
        en, ok = ev.evaluate(pos, vecs)
    fs = np.array([dt0, 0.1, 0.0, 0.0, np.inf, en])
    it = 0
    stalled = False
    hist = []  # (iteration, best residual) at each re-triangulation, for stall detection
    while True:
        w = ev.ws
        t = ev.topo
        status, it, res, en = _fire_kernel(
            pos, vel, vecs, t.tri_cells, t.tri_shift, t.ring_ptr, t.ring_tri, t.ring_corner,
            ev.p0, ev.kappa, w.off, w.u, w.mb, w.mc, w.dvert, w.g, w.gt, w.areas, w.perims,
            ev.forces, ev.stress, fs, params, float(f_tol), criterion == "max", int(max_iter),
            int(it), fire2,
        )  # fmt: skip
        if status != _RETRIANGULATE:
            break
        hist.append((it, fs[4]))
        if stall_window and is_stalled(hist, int(stall_window)):
            stalled = True
            status = _MAX_ITER
        if not np.all(np.isfinite(pos)):
            raise ValueError("FIRE diverged (non-finite positions); try a smaller dt0")
        cur = State(pos, state.box, state.gamma)
        topo = _retriangulated(cur, topo, record_t1, it, events)
        n_retri += 1
        pos = np.array(cur.positions)
        ev = Evaluator(topo, ev.p0, ev.kappa, state.n)
        en, _ = ev.evaluate(pos, vecs, check=False)
        fs[5] = en
        if stalled:
            res = float(_residual(ev.forces, criterion == "max"))
            break
    final = State(pos, state.box, state.gamma)
    # wrapping changes the lattice shifts of the corners: carry the topology over
    final_topo = carry_topology(topo, pos, vecs, final.positions, vecs)
    info = MinimizeInfo(
        converged=status == _CONVERGED,
        n_iter=int(it),
        residual=float(res),
        best_residual=float(min(fs[4], res)),
        energy=float(en),
        n_retriangulations=n_retri,
        reason="converged" if status == _CONVERGED else ("stalled_t1" if stalled else "max_iter"),
        criterion=criterion,
        f_tol=float(f_tol),
        t1=events,
        topology=final_topo,
    )
    return final, info


def _kernel_parameters(opts: FireOptions, state: State) -> tuple[np.ndarray, bool]:
    """The parameter vector of :func:`_fire_kernel` for these options (time steps, FIRE
    constants, the largest step in units of the cell spacing) and whether it is FIRE 2.0."""
    dt0 = opts.dt0
    dt_max = 10.0 * dt0 if opts.dt_max is None else opts.dt_max
    fire2 = opts.algorithm == "fire2"
    spacing = np.sqrt(state.area / state.n)
    params = np.array(
        [dt_max, 0.02 * dt0 if fire2 else 0.0, 5, 1.1, 0.5, 0.1, 0.99, 20 if fire2 else 0,
         INCIRCLE_TOL, opts.max_step * spacing]
    )  # fmt: skip
    return params, fire2


def _retriangulated(cur: State, topo: Topology, record_t1: bool, iteration: int, events: list,
                    keep_empty: bool = False) -> Topology:
    """The Delaunay topology of ``cur``; with ``record_t1``, the neighbour changes from
    ``topo`` are appended to ``events`` with their ``iteration`` (an empty table too when
    ``keep_empty``)."""
    new_topo = triangulate(cur)
    if record_t1 and neighbours_changed(topo, new_topo):
        df = detect_t1(cur, cur, topo, new_topo)
        if keep_empty or len(df):
            df.insert(0, "iteration", iteration)
            events.append(df)
    return new_topo
