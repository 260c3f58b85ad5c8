"""Force-balanced test networks with known tensions and pressures (for tests/test_forces*.py).

The forces here are computed cell by cell (each cell's polygon walked counter-clockwise,
dA/dr_k = J (p_{k+1} - p_{k-1}) / 2), independently of the edge-by-edge assembly in
``tissuestress.stress.forces``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from tissuestress import sim
from tissuestress.stress import forces


def _j(d):
    return np.stack([d[..., 1], -d[..., 0]], axis=-1)


class PeriodicTopology:
    """Rings of a periodic Voronoi tessellation with vertex positions as free variables."""

    def __init__(self, n=6, seed=0, jitter=0.15):
        hexa = sim.hexagonal_lattice(n, n)
        rng = np.random.default_rng(seed)
        st = sim.State(hexa.positions + jitter * rng.standard_normal(hexa.positions.shape),
                       hexa.box, 0.0)
        tess = sim.tessellate(st)
        topo = tess.topology
        self.net0 = sim.force_network(st)
        self.r0 = np.asarray(tess.vertices, dtype=float)
        ptr = topo.ring_ptr
        self.ptr = ptr
        self.ring = topo.ring_tri.astype(np.int64)
        cnt = np.diff(ptr)
        cell = np.repeat(np.arange(topo.n_cells), cnt)
        k = np.arange(ptr[-1]) - ptr[cell]
        self.nxt = ptr[cell] + (k + 1) % cnt[cell]
        self.prv = ptr[cell] + (k - 1) % cnt[cell]
        self.cell = cell
        d_true = tess.polygon_vertices[self.nxt] - tess.polygon_vertices
        # lattice shift of each ring step (constant while vertices move)
        self.shift = d_true - (self.r0[self.ring[self.nxt]] - self.r0[self.ring])
        self.n_cells = topo.n_cells
        e = self.net0.edges
        # edge shift: d_e = r[v1] - r[v0] + s_e
        self.edge_shift = self.net0.edge_vector - (self.r0[e[:, 1]] - self.r0[e[:, 0]])

    def ring_vectors(self, r):
        return r[self.ring[self.nxt]] - r[self.ring] + self.shift

    def areas(self, r):
        d = self.ring_vectors(r)
        # unwrapped polygon: cumulative sums of the ring steps from the first vertex
        area = np.zeros(self.n_cells)
        for c in range(self.n_cells):
            s = slice(self.ptr[c], self.ptr[c + 1])
            p = np.vstack([[0.0, 0.0], np.cumsum(d[s], axis=0)[:-1]])
            q = np.roll(p, -1, axis=0)
            area[c] = 0.5 * np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1])
        return area

    def vertex_forces(self, r, T, P):
        """Force on every vertex, -dU/dr with U = sum_e T_e |d_e| - sum_c P_c A_c."""
        f = np.zeros_like(r)
        e = self.net0.edges
        d = r[e[:, 1]] - r[e[:, 0]] + self.edge_shift
        u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        np.add.at(f, e[:, 0], T[:, None] * u)
        np.add.at(f, e[:, 1], -T[:, None] * u)
        dr = self.ring_vectors(r)
        # dA_c / dr_k = J(p_{k+1} - p_{k-1}) / 2 = J(d_k + d_{k-1}) / 2
        grad = 0.5 * _j(dr + dr[self.prv])
        np.add.at(f, self.ring, P[self.cell][:, None] * grad)
        return f

    def network(self, r, curved=None, tangents=None):
        e = self.net0.edges
        d = r[e[:, 1]] - r[e[:, 0]] + self.edge_shift
        u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        tang = np.stack([u, -u], axis=1) if tangents is None else tangents
        cv = np.zeros(len(e), bool) if curved is None else curved
        n0 = self.net0
        return forces.Network(
            vertices=r, edges=e, edge_vector=d, end_tangents=tang, curved=cv, left=n0.left,
            right=n0.right, balanced=np.ones(len(r), bool), cell_ids=n0.cell_ids,
            cell_area=self.areas(r), cell_closed=np.ones(self.n_cells, bool), periodic=True,
        )

    def relax(self, T, A0, K=1.0, noise=None):
        """Vertex positions minimising U = sum T |d| + K sum (A - A0)^2 (a vertex model with
        fixed line tensions), polished so that every vertex force is ``noise`` (default 0) to
        round-off; returns (r, P, max residual) with P = -2 K (A - A0)."""
        from scipy.optimize import minimize

        target = np.zeros_like(self.r0) if noise is None else noise
        e = self.net0.edges

        def energy(z):
            r = z.reshape(-1, 2)
            d = r[e[:, 1]] - r[e[:, 0]] + self.edge_shift
            a = self.areas(r)
            u = float(np.sum(T * np.hypot(d[:, 0], d[:, 1])) + K * np.sum((a - A0) ** 2))
            f = self.vertex_forces(r, T, -2.0 * K * (a - A0)) - target
            return u + float(np.sum(target * r)), -f.ravel()

        z = minimize(energy, self.r0.ravel(), jac=True, method="L-BFGS-B",
                     options=dict(maxiter=20000, gtol=1e-11, ftol=1e-16)).x

        def fun(z):
            r = z.reshape(-1, 2)
            return (self.vertex_forces(r, T, -2.0 * K * (self.areas(r) - A0)) - target).ravel()

        sol = least_squares(fun, z, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                            max_nfev=50)
        r = sol.x.reshape(-1, 2)
        return r, -2.0 * K * (self.areas(r) - A0), float(np.abs(fun(sol.x)).max())


def balanced_periodic(n=4, seed=0, t_spread=0.3, a_spread=0.3, noise=0.0, jitter=0.3,
                      gaussian=False):
    """A periodic network in force balance (to round-off, or up to Gaussian vertex forces of
    standard deviation ``noise``) with known random T (mean ~1) and pressures P.

    ``gaussian``: T ~ N(1, t_spread^2) (the force-inference prior) instead of uniform in
    [1 - t_spread, 1 + t_spread]. Returns (topology, positions, T, P, largest residual)."""
    topo = PeriodicTopology(n, seed, jitter=jitter)
    rng = np.random.default_rng(seed + 100)
    if gaussian:
        T = 1.0 + t_spread * rng.standard_normal(topo.net0.n_edges)
    else:
        T = 1.0 + t_spread * rng.uniform(-1, 1, topo.net0.n_edges)
    a = topo.areas(topo.r0)
    A0 = a.mean() * (1.0 + a_spread * rng.uniform(-1, 1, topo.n_cells))
    A0 *= a.sum() / A0.sum()
    f = None
    if noise > 0:
        f = noise * rng.standard_normal(topo.r0.shape)
        f -= f.mean(axis=0)  # the forces on a periodic network sum to zero identically
    r, P, res = topo.relax(T, A0, noise=f)
    return topo, r, T, P, res
