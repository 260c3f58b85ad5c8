"""Energy, analytic forces, edge tensions and the two stress measures of the Voronoi model.

Energy (paper, eq. energy_func; docs/physics.md, "Energy and forces")::

    eps = sum_i [ kappa_A (a_i - 1)^2 + (p_i - p0_i)^2 ]

with a_i, p_i the area and perimeter of Voronoi cell i (model units, A0 = 1).

Forces F_i = -d eps / d r_i by the chain rule through the circumcentres (Bi et al., PRX 2016,
SI): each cell's energy depends on its polygon vertices d_v = h_v - r_i (relative to its own
centre), each vertex h_v is the circumcentre of a Delaunay triangle of three centres.

Stresses (2 x 2, model units, energy per area; both use 1/A with A = Lx Ly the box area, which
equals the paper's 1/N for the default box with A0 = 1):

* **tension stress** (the paper's sigma, eq. def:stress) sigma_ab = (1/A) sum_i sum_v
  (d eps_i / d d_v)_a (d_v)_b, the derivative of eps when the Voronoi *vertices* are moved
  affinely; its xy part is (1/A) sum_edges T^x l^y with T_ij = 2[(p_i - p0) + (p_j - p0)] l_hat
  (eq. def:tension). Its diagonal also carries the area (pressure) term 2 kappa_A (a_i - 1) a_i.
* **energy stress** sigma^E_ab = (1/A) d eps / d F_ab at fixed fractional centre coordinates
  (centres and box deformed together by F); sigma^E_xy = (1/A) d eps / d gamma. It adds to the
  tension stress the non-affine motion of the vertices: (1/A) sum_triangles sum_k
  (d eps / d r_k)_a (r_k - h)_b.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tissuestress.sim.geometry import (
    INCIRCLE_TOL,
    Topology,
    Workspace,
    _check_topo,
    _circumcentres,
    _corner_offsets,
    triangulate,
)
from tissuestress.sim.state import State

__all__ = [
    "energy",
    "forces",
    "energy_and_forces",
    "tension_stress",
    "energy_stress",
    "cell_energies",
    "edge_tensions",
    "force_noise",
]


@njit(cache=True)
def _cell_gradients(
    off, u, ring_ptr, ring_tri, ring_corner, p0, kappa, dvert, areas, perims, g, check, tol
):  # fmt: skip
    """Per cell: vertices d_q relative to the centre, area, perimeter and g[q] = d eps_i / d d_q.

    Returns (energy, ok); with ``check``, ok is the local Delaunay test of
    :func:`~tissuestress.sim.geometry._edges_ok`, fused here. g first holds the unit vector of
    edge q -> q+1.
    """
    n = ring_ptr.shape[0] - 1
    en = 0.0
    ok = True
    for i in range(n):
        s = ring_ptr[i]
        e = ring_ptr[i + 1]
        for q in range(s, e):
            t = ring_tri[q]
            c = ring_corner[q]
            dvert[q, 0] = u[t, 0] - off[t, c, 0]
            dvert[q, 1] = u[t, 1] - off[t, c, 1]
        a = 0.0
        p = 0.0
        for q in range(s, e):
            qn = q + 1 if q + 1 < e else s
            a += dvert[q, 0] * dvert[qn, 1] - dvert[q, 1] * dvert[qn, 0]
            lx = dvert[qn, 0] - dvert[q, 0]
            ly = dvert[qn, 1] - dvert[q, 1]
            if check:
                t = ring_tri[q]
                c = ring_corner[q]
                k = c + 2 if c == 0 else c - 1
                ex = off[t, k, 0] - off[t, c, 0]
                ey = off[t, k, 1] - off[t, c, 1]
                if ly * ex - lx * ey < -tol * (ex * ex + ey * ey):
                    ok = False
            ln = np.sqrt(lx * lx + ly * ly)
            p += ln
            if ln > 0.0:  # zero-length edges (cocircular centres) contribute no gradient
                inv = 1.0 / ln
                g[q, 0] = lx * inv
                g[q, 1] = ly * inv
            else:
                g[q, 0] = 0.0
                g[q, 1] = 0.0
        a *= 0.5
        areas[i] = a
        perims[i] = p
        da = a - 1.0
        dp = p - p0[i]
        en += kappa * da * da + dp * dp
        ca = kappa * da  # d eps/dA = 2 ca; dA/dd_q = (y_{q+1} - y_{q-1}, x_{q-1} - x_{q+1}) / 2
        cp = 2.0 * dp  # d eps/dP; dP/dd_q = lhat_{q-1} - lhat_q
        px = g[e - 1, 0]
        py = g[e - 1, 1]
        for q in range(s, e):
            qn = q + 1 if q + 1 < e else s
            qp = q - 1 if q > s else e - 1
            cx = g[q, 0]
            cy = g[q, 1]
            g[q, 0] = ca * (dvert[qn, 1] - dvert[qp, 1]) + cp * (px - cx)
            g[q, 1] = ca * (dvert[qp, 0] - dvert[qn, 0]) + cp * (py - cy)
            px = cx
            py = cy
    return en, ok


@njit(cache=True)
def _accumulate(
    tri_cells, off, u, mb, mc, ring_ptr, ring_tri, ring_corner, dvert, g, gt, frc, stress,
    with_stress,
):  # fmt: skip
    """Forces (N, 2) and (if ``with_stress``) stress sums from vertex gradients.

    stress[0] = sum_cells sum_v g_v (x) d_v (vertices moved affinely: tension stress x A);
    stress[1] = sum_tri sum_k (d eps/d r_k) (x) (r_k - h) (non-affine vertex motion).
    """
    n = ring_ptr.shape[0] - 1
    frc[:, :] = 0.0
    gt[:, :] = 0.0
    stress[:, :, :] = 0.0
    for i in range(n):
        for q in range(ring_ptr[i], ring_ptr[i + 1]):
            t = ring_tri[q]
            gx = g[q, 0]
            gy = g[q, 1]
            gt[t, 0] += gx
            gt[t, 1] += gy
            frc[i, 0] += gx  # d_v = h_v - r_i: explicit -r_i
            frc[i, 1] += gy
            if not with_stress:
                continue
            stress[0, 0, 0] += gx * dvert[q, 0]
            stress[0, 0, 1] += gx * dvert[q, 1]
            stress[0, 1, 0] += gy * dvert[q, 0]
            stress[0, 1, 1] += gy * dvert[q, 1]
    for t in range(tri_cells.shape[0]):
        gx = gt[t, 0]
        gy = gt[t, 1]
        # d eps / d e1 = G^T mb, d eps / d e2 = G^T mc, corner 0 gets G - both
        b0 = gx * mb[t, 0, 0] + gy * mb[t, 1, 0]
        b1 = gx * mb[t, 0, 1] + gy * mb[t, 1, 1]
        c0 = gx * mc[t, 0, 0] + gy * mc[t, 1, 0]
        c1 = gx * mc[t, 0, 1] + gy * mc[t, 1, 1]
        a0 = gx - b0 - c0
        a1 = gy - b1 - c1
        k0 = tri_cells[t, 0]
        k1 = tri_cells[t, 1]
        k2 = tri_cells[t, 2]
        frc[k0, 0] -= a0
        frc[k0, 1] -= a1
        frc[k1, 0] -= b0
        frc[k1, 1] -= b1
        frc[k2, 0] -= c0
        frc[k2, 1] -= c1
        if not with_stress:
            continue
        # r_k - h with h = corner0 + u
        ux = u[t, 0]
        uy = u[t, 1]
        r1x = off[t, 1, 0] - ux
        r1y = off[t, 1, 1] - uy
        r2x = off[t, 2, 0] - ux
        r2y = off[t, 2, 1] - uy
        stress[1, 0, 0] += -a0 * ux + b0 * r1x + c0 * r2x
        stress[1, 0, 1] += -a0 * uy + b0 * r1y + c0 * r2y
        stress[1, 1, 0] += -a1 * ux + b1 * r1x + c1 * r2x
        stress[1, 1, 1] += -a1 * uy + b1 * r1y + c1 * r2y


@njit(cache=True)
def _evaluate(
    pos, vecs, tri_cells, tri_shift, ring_ptr, ring_tri, ring_corner, p0, kappa,
    off, u, mb, mc, dvert, g, gt, areas, perims, frc, stress, check, tol, with_stress,
):  # fmt: skip
    """One energy/force evaluation; returns (energy, topology_ok).

    ``check``: make the Delaunay test (else topology_ok only reports triangle orientation);
    ``with_stress``: fill the stress sums (the minimiser skips them).
    """
    _corner_offsets(pos, vecs, tri_cells, tri_shift, off)
    ok = _circumcentres(off, u, mb, mc, True)
    en, ok_edges = _cell_gradients(
        off, u, ring_ptr, ring_tri, ring_corner, p0, kappa, dvert, areas, perims, g, check, tol
    )
    ok = ok and ok_edges
    _accumulate(
        tri_cells,
        off,
        u,
        mb,
        mc,
        ring_ptr,
        ring_tri,
        ring_corner,
        dvert,
        g,
        gt,
        frc,
        stress,
        with_stress,
    )
    return en, ok


# ------------------------------------------------------------------ Python wrappers


def _p0_array(p0, n: int) -> np.ndarray:
    arr = np.asarray(p0, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"p0 must be a scalar or have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("p0 contains NaN or infinite values")
    if np.any(arr <= 0):
        raise ValueError(f"p0 must be > 0 (the preferred shape index P/sqrt(A); the paper "
                         f"uses 3.7 - 3.9), got {float(arr.min()):g}")
    return np.ascontiguousarray(arr)


def _kappa(kappa_a) -> float:
    k = float(kappa_a)
    if not (np.isfinite(k) and k >= 0):
        raise ValueError(f"kappa_a must be finite and >= 0, got {kappa_a}")
    return k


class Evaluator:
    """Repeated evaluations for one topology (used by the minimiser; internal).

    ``evaluate(pos, vecs)`` fills ``self.forces``/``self.stress`` and returns
    ``(energy, topology_ok)``.
    """

    def __init__(self, topo: Topology, p0, kappa_a, n: int):
        self.topo = topo
        self.ws = Workspace(topo)
        self.p0 = _p0_array(p0, n)
        self.kappa = _kappa(kappa_a)
        self.forces = np.zeros((n, 2))
        self.stress = np.zeros((2, 2, 2))

    def evaluate(self, pos, vecs, check=True, tol=INCIRCLE_TOL, with_stress=None):
        """Evaluate at ``pos`` (N, 2) with box vectors ``vecs``; stress sums are filled when
        ``with_stress`` (default: when not ``check``)."""
        t, w = self.topo, self.ws
        ws = (not check) if with_stress is None else bool(with_stress)
        return _evaluate(
            pos, vecs, t.tri_cells, t.tri_shift, t.ring_ptr, t.ring_tri, t.ring_corner,
            self.p0, self.kappa, w.off, w.u, w.mb, w.mc, w.dvert, w.g, w.gt, w.areas, w.perims,
            self.forces, self.stress, bool(check), float(tol), ws,
        )  # fmt: skip


def _evaluate_state(state: State, p0, kappa_a, topology):
    if not isinstance(state, State):
        raise ValueError(f"expected a sim.State, got {type(state).__name__}")
    topo = triangulate(state) if topology is None else topology
    _check_topo(state, topo)
    ev = Evaluator(topo, p0, kappa_a, state.n)
    en, _ = ev.evaluate(np.ascontiguousarray(state.positions), state.box_vectors, check=False)
    return float(en), ev


def energy(state: State, p0, kappa_a: float = 0.0, topology: Topology | None = None) -> float:
    """Total energy eps = sum_i kappa_A (a_i - 1)^2 + (p_i - p0)^2 (paper eq. energy_func).

    Parameters
    ----------
    state : State
    p0 : float or (N,) array
        Preferred shape index (scalar or per cell).
    kappa_a : float
        Rescaled area stiffness kappa_A >= 0 (the paper uses 0).
    topology : Topology, optional
        Reuse a triangulation (must be Delaunay for ``state``); default re-triangulates.

    Returns
    -------
    float
        Energy in units of K_P A0.
    """
    return _evaluate_state(state, p0, kappa_a, topology)[0]


def energy_and_forces(state: State, p0, kappa_a: float = 0.0, topology=None):
    """Energy (float) and forces (N, 2) = -d eps / d r_i in one evaluation."""
    en, ev = _evaluate_state(state, p0, kappa_a, topology)
    return en, ev.forces.copy()


def forces(state: State, p0, kappa_a: float = 0.0, topology: Topology | None = None) -> np.ndarray:
    """Forces on the cell centres, F_i = -d eps / d r_i; shape (N, 2), units K_P sqrt(A0).

    Analytic: the chain rule through the circumcentres (Bi et al. PRX 2016, SI), each cell's
    polygon taken relative to its own centre. Parameters as :func:`energy`.
    """
    return _evaluate_state(state, p0, kappa_a, topology)[1].forces.copy()


def tension_stress(state: State, p0, kappa_a: float = 0.0, topology=None) -> np.ndarray:
    """The paper's tension stress tensor (eq. def:stress), shape (2, 2).

    sigma_ab = (1/A) [ sum_edges T_ij^a l_ij^b + sum_i 2 kappa_A (a_i - 1) a_i delta_ab ], with
    T_ij = 2[(p_i - p0) + (p_j - p0)] l_hat_ij (eq. def:tension) and A = Lx Ly the box area
    (= N, the paper's normalisation, for the default box with A0 = 1). Equivalently (1/A) times
    the derivative of eps when the Voronoi vertices move affinely, so sigma_xy = (1/A)
    d eps / d gamma at fixed vertex topology and affinely moved vertices. Symmetric.
    """
    _, ev = _evaluate_state(state, p0, kappa_a, topology)
    return ev.stress[0] / state.area


def energy_stress(state: State, p0, kappa_a: float = 0.0, topology=None) -> np.ndarray:
    """Energy stress sigma^E_ab = (1/A) d eps / d F_ab at fixed fractional coordinates; (2, 2).

    The work-conjugate stress of the Voronoi model (docs/physics.md, "Energy stress"): centres
    and box deformed together by F = I + (d F); sigma^E_xy = (1/A) d eps / d gamma of the
    affine shear step.
    Not symmetric in general away from force balance.
    """
    _, ev = _evaluate_state(state, p0, kappa_a, topology)
    return (ev.stress[0] + ev.stress[1]) / state.area


def cell_energies(state: State, p0, kappa_a: float = 0.0, topology=None) -> np.ndarray:
    """Per-cell energies kappa_A (a_i - 1)^2 + (p_i - p0_i)^2; shape (N,)."""
    _, ev = _evaluate_state(state, p0, kappa_a, topology)
    p0a = ev.p0
    return ev.kappa * (ev.ws.areas - 1.0) ** 2 + (ev.ws.perims - p0a) ** 2


def edge_tensions(tess, p0) -> np.ndarray:
    """Edge tension magnitudes T_ij = 2[(p_i - p0_i) + (p_j - p0_j)] (eq. def:tension); (M,).

    Parameters
    ----------
    tess : Tessellation
    p0 : float or (N,) array
    """
    p0a = _p0_array(p0, tess.areas.shape[0])
    i, j = tess.edge_cells[:, 0], tess.edge_cells[:, 1]
    return 2.0 * ((tess.perimeters[i] - p0a[i]) + (tess.perimeters[j] - p0a[j]))


def force_noise(
    state: State,
    p0,
    kappa_a: float = 0.0,
    n_trials: int = 8,
    seed: int = 0,
    mode: str = "permute",
) -> float:
    """Round-off floor of the forces, K_P sqrt(A0): the largest change of any force component.

    ``mode="permute"`` relabels the cells at random (same positions, bit for bit; different
    triangle corner order and summation order): this is the evaluation round-off, the smallest
    max-|F| residual a minimiser can be asked to reach. ``mode="translate"`` moves all centres
    by a random rigid translation instead (the energy is invariant), which also re-rounds the
    positions themselves (~1 ulp of L) and so includes stiffness x ulp(L).

    Parameters
    ----------
    state : State
    p0 : float or (N,) array
    kappa_a : float
    n_trials : int
    seed : int
    mode : {"permute", "translate"}

    Returns
    -------
    float
    """
    if mode not in ("permute", "translate"):
        raise ValueError(f"mode must be 'permute' or 'translate', got {mode!r}")
    rng = np.random.default_rng(seed)
    p0a = _p0_array(p0, state.n)
    f0 = forces(state, p0a, kappa_a)
    worst = 0.0
    span = np.array([state.box.lx, state.box.ly])
    for _ in range(n_trials):
        if mode == "permute":
            perm = rng.permutation(state.n)
            moved = State(state.positions[perm], state.box, state.gamma)
            f1 = np.empty_like(f0)
            f1[perm] = forces(moved, p0a[perm], kappa_a)
        else:
            c = rng.uniform(0, 1, 2) * span
            moved = State(state.positions + c, state.box, state.gamma)
            f1 = forces(moved, p0a, kappa_a)
        worst = max(worst, float(np.abs(f1 - f0).max()))
    return worst
