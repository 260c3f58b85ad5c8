"""Initial states: hexagonal and square lattices, random centres.

All lattices have mean cell area 1 (A0 = 1, model units).
"""

from __future__ import annotations

import numpy as np

from tissuestress.sim.fire import FireOptions, minimize
from tissuestress.sim.space import minimum_image
from tissuestress.sim.state import State

__all__ = ["hexagonal_lattice", "square_lattice", "random_state", "P_HEX"]

#: perimeter of a regular hexagon of unit area, 2 sqrt(2 sqrt 3) ~ 3.7224
P_HEX = 2.0 * np.sqrt(2.0 * np.sqrt(3.0))


def hexagonal_lattice(nx: int, ny: int, gamma: float = 0.0) -> State:
    """Triangular lattice of centres (hexagonal Voronoi cells of unit area) in an exact box.

    Rows run along x (one lattice vector is (s, 0), s = sqrt(2/sqrt 3) the centre spacing);
    odd rows are shifted by s/2. The box is rectangular, Lx = nx s, Ly = ny s sqrt(3)/2, so the
    lattice is exactly periodic.

    Parameters
    ----------
    nx : int
        Cells per row (>= 2).
    ny : int
        Number of rows, even (>= 2).
    gamma : float
        Accumulated strain of the returned state (centres at their sheared fractional
        positions are *not* moved: pass 0 and use ``State.sheared`` for an affine shear).

    Returns
    -------
    State
        N = nx ny cells, box area N.
    """
    nx, ny = int(nx), int(ny)
    if nx < 2 or ny < 2 or ny % 2:
        raise ValueError(f"hexagonal_lattice needs nx >= 2 and an even ny >= 2, got {nx}, {ny}")
    s = np.sqrt(2.0 / np.sqrt(3.0))
    h = s * np.sqrt(3.0) / 2.0
    jj, ii = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    x = (ii + 0.5 * (jj % 2) + 0.25) * s
    y = (jj + 0.5) * h
    pos = np.stack([x.ravel(), y.ravel()], axis=1)
    return State(pos, (nx * s, ny * h), gamma)


def square_lattice(n: int, gamma: float = 0.0) -> State:
    """n x n square lattice of unit spacing in the square box L = n (cocircular centres).

    Every four neighbouring centres are cocircular, so the Delaunay triangulation is degenerate
    and each Voronoi vertex is shared by two triangles (zero-length Voronoi edges): a hard case.
    """
    n = int(n)
    if n < 2:
        raise ValueError(f"square_lattice needs n >= 2, got {n}")
    jj, ii = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pos = np.stack([ii.ravel() + 0.5, jj.ravel() + 0.5], axis=1).astype(float)
    return State(pos, float(n), gamma)


def random_state(
    n: int,
    seed: int | None = None,
    p0=None,
    kappa_a: float = 0.0,
    box=None,
    min_dist: float = 0.0,
    pre_p0: float | None = None,
    *,
    fire=None,
    **fire_kw,
) -> State:
    """Uniformly random centres (seeded) in the default square box L = sqrt(n), at gamma = 0.

    Parameters
    ----------
    n : int
        Number of cells (>= 4).
    seed : int, optional
        Seed of ``numpy.random.default_rng``.
    p0 : float or (N,) array, optional
        If given, the random state is minimised with FIRE at this p0 (the paper's initial
        states, Methods); otherwise the raw random centres are returned.
    kappa_a : float
        Area stiffness for the minimisation.
    box : optional
        As for :class:`State`.
    min_dist : float
        Reject-and-redraw centres closer than this to an earlier one (0: pure Poisson).
    pre_p0 : float, optional
        If given (with ``p0``), the uniform random centres are first minimised at this shape
        index (e.g. 3.0: positive line tensions) and then fully minimised at ``p0``. From raw
        centres FIRE at p0 ~> 3.7 can stop on a T1 cusp of the energy (a four-fold vertex where
        the perimeter is not differentiable and the energy rises on both sides; ``minimize``
        reports ``reason="stalled_t1"``); at small p0 such cusps are ridges, not valleys, so the
        pre-relaxed state avoids them. The centres are still drawn uniformly; the final state is
        a force-balanced state at ``p0`` (not the same one as without pre-relaxation). Default
        None: no pre-relaxation (the bundled sample data and sweeps use that).
    fire : FireOptions, optional
        Settings of the minimisation(s) (default ``FireOptions()``).
    **fire_kw
        Fields of :class:`~tissuestress.sim.FireOptions` (e.g. ``f_tol``, ``max_iter``)
        overriding ``fire``.

    Returns
    -------
    State
        If minimised, the minimiser's state (check ``minimize`` yourself to see its info).
    """
    n = int(n)
    if n < 4:
        raise ValueError(f"random_state needs n >= 4, got {n}")
    rng = np.random.default_rng(seed)
    st = State(np.zeros((n, 2)) + 0.5, box)  # only to resolve the box
    lx, ly = st.box.lx, st.box.ly
    pos = rng.uniform(0.0, 1.0, (n, 2)) * [lx, ly]
    if min_dist > 0:
        for i in range(1, n):
            for _ in range(1000):
                d = minimum_image(pos[:i] - pos[i], st.box, 0.0)
                if np.min(np.hypot(d[:, 0], d[:, 1])) >= min_dist:
                    break
                pos[i] = rng.uniform(0.0, 1.0, 2) * [lx, ly]
    state = State(pos, st.box, 0.0)
    if p0 is None:
        return state

    opts = FireOptions.resolve(fire, **fire_kw)
    if pre_p0 is not None:
        if not (np.isfinite(pre_p0) and pre_p0 > 0):
            raise ValueError(f"pre_p0 must be a positive number, got {pre_p0}")
        state, _ = minimize(state, float(pre_p0), kappa_a, fire=opts)
    out, _ = minimize(state, p0, kappa_a, fire=opts)
    return out
