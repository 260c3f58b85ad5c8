"""Tissues in exact force balance with prescribed junction tensions: the known-tension
benchmark of force inference.

Straight tissues are a vertex model with fixed, heterogeneous line tensions and area
elasticity, ``U = sum_e T_e |d_e| + K sum_c (A_c - A0_c)^2``, relaxed (L-BFGS, then
Levenberg-Marquardt on the vertex forces themselves) to round-off on a periodic box; the
pressures are ``P_c = -2 K (A_c - A0_c)``. Curved tissues turn every junction of a balanced
straight tissue into the circular arc that carries its pressure difference by curvature
(Young-Laplace, ``kappa = dP / T``) with the same forces on its two vertices: the arc tension
is ``sqrt(T'^2 + (dP l / 2)^2)`` and its end tangents are rotated by ``asin(dP l / (2 T))``,
so the vertices stay balanced exactly. Both render to label images at a chosen scale
(:func:`render_labels`), so that the image front end and force inference can be scored
against the truth (:func:`score`).

The forces here are computed cell by cell (each cell's polygon walked counter-clockwise,
``dA/dr_k = J (r_{k+1} - r_{k-1}) / 2``), independently of the edge-by-edge assembly in
:mod:`tissuestress.stress.forces`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.sparse import coo_matrix, identity
from scipy.sparse.linalg import spsolve
from scipy.stats import spearmanr
from skimage.draw import line as draw_line
from skimage.draw import polygon as fill_polygon
from skimage.morphology import skeletonize

from tissuestress.sim.geometry import tessellate
from tissuestress.sim.lattice import hexagonal_lattice
from tissuestress.sim.state import State
from tissuestress.stress.forces import Network

__all__ = ["KnownTissue", "known_tissue", "known_colony", "known_series", "render_labels",
           "render_skeleton", "score"]


def _j(d):
    return np.stack([d[..., 1], -d[..., 0]], axis=-1)


@dataclass(frozen=True, eq=False)
class KnownTissue:
    """A periodic tissue in exact force balance with known tensions and pressures.

    Attributes
    ----------
    network : tissuestress.stress.forces.Network
        Its exact force-inference network (periodic; arcs flagged ``curved`` with their end
        tangents).
    tension : (E,) float64
        True tension of each junction of ``network`` (dimensionless, mean about 1).
    pressure : (C,) float64
        True pressure of each cell (tension per length unit).
    curvature : (E,) float64
        Signed curvature of each junction (centre on the left of ``v0 -> v1`` for > 0; 0
        for straight ones), per length unit.
    box : (2,) float64
        Periodic box (length units; the mean cell area is 1).
    ring, ring_shift, ring_ptr : arrays
        Each cell's vertices counter-clockwise (indices into ``network.vertices``), the
        lattice shift of each ring step, and the cell offsets into ``ring``.
    residual : float
        Largest vertex force of the relaxed straight tissue (round-off when balanced).
    seed : int
        The seed of the accepted draw.
    medium : int
        Index of the medium around a colony among the network's cells (pressure 0, label 0
        in :func:`render_labels`); -1 for a confluent periodic tissue.
    softened : (E,) bool or None
        Junctions whose (straight) tension the softening of collapsing junctions changed
        from the draw (lowered, or raised as a neighbour); None where not recorded.
    """

    network: Network
    tension: np.ndarray
    pressure: np.ndarray
    curvature: np.ndarray
    box: np.ndarray
    ring: np.ndarray
    ring_shift: np.ndarray
    ring_ptr: np.ndarray
    residual: float
    seed: int = 0
    medium: int = -1
    softened: np.ndarray | None = None

    @property
    def labels(self) -> np.ndarray:
        """(C,) int64 label of each network cell in :func:`render_labels` (cell index + 1;
        0 for the medium of a colony)."""
        lab = np.arange(self.network.cell_ids.size, dtype=np.int64) + 1
        if self.medium >= 0:
            lab[self.medium] = 0
        return lab


class _Topology:
    """Rings of a periodic Voronoi tessellation, vertex positions free."""

    def __init__(self, n, seed, jitter):
        hexa = hexagonal_lattice(n, n)
        rng = np.random.default_rng(seed)
        st = State(hexa.positions + jitter * rng.standard_normal(hexa.positions.shape),
                   hexa.box, 0.0)
        tess = tessellate(st)
        topo = tess.topology
        self.box = np.array([hexa.box.lx, hexa.box.ly], dtype=np.float64)
        self.n_cells = topo.n_cells
        self.ptr = np.asarray(topo.ring_ptr, np.int64)
        self.ring = np.asarray(topo.ring_tri, np.int64)
        cnt = np.diff(self.ptr)
        cell = np.repeat(np.arange(self.n_cells), cnt)
        k = np.arange(self.ptr[-1]) - self.ptr[cell]
        self.cell = cell
        self.nxt = self.ptr[cell] + (k + 1) % cnt[cell]
        self.prv = self.ptr[cell] + (k - 1) % cnt[cell]
        self.r0 = np.asarray(tess.vertices, dtype=np.float64)
        d_true = tess.polygon_vertices[self.nxt] - tess.polygon_vertices
        self.shift = d_true - (self.r0[self.ring[self.nxt]] - self.r0[self.ring])
        other = topo.tri_cells[self.ring, (topo.ring_corner + 2) % 3]
        keep = cell < other
        self.edges = np.column_stack([self.ring[keep], self.ring[self.nxt][keep]])
        self.left, self.right = cell[keep], other[keep].astype(np.int64)
        self.edge_shift = self.shift[keep]

    def ring_vectors(self, r):
        return r[self.ring[self.nxt]] - r[self.ring] + self.shift

    def areas(self, r):
        d = self.ring_vectors(r)
        cs = np.cumsum(d, axis=0)
        start = np.repeat(cs[self.ptr[:-1]] - d[self.ptr[:-1]], np.diff(self.ptr), axis=0)
        q = cs - start            # unwrapped ring position of the next vertex
        p = q - d                 # ... and of this one (the first at 0)
        cr = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        return 0.5 * np.bincount(self.cell, weights=cr, minlength=self.n_cells)

    def chords(self, r):
        return r[self.edges[:, 1]] - r[self.edges[:, 0]] + self.edge_shift

    def vertex_forces(self, r, T, P):
        """-dU/dr with U = sum_e T_e |d_e| - sum_c P_c A_c (cell by cell)."""
        f = np.zeros_like(r)
        d = self.chords(r)
        u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        np.add.at(f, self.edges[:, 0], T[:, None] * u)
        np.add.at(f, self.edges[:, 1], -T[:, None] * u)
        dr = self.ring_vectors(r)
        np.add.at(f, self.ring, P[self.cell][:, None] * 0.5 * _j(dr + dr[self.prv]))
        return f

    def jacobian(self, r, T, A0, K):
        """Sparse (2V, 2V) derivative of :meth:`vertex_forces` with ``P = -2 K (A - A0)``
        with respect to the positions (minus the Hessian of U)."""
        nv = r.shape[0]
        d = self.chords(r)
        lng = np.hypot(d[:, 0], d[:, 1])
        u = d / lng[:, None]
        m = (np.eye(2)[None] - u[:, :, None] * u[:, None, :]) * (T / lng)[:, None, None]
        a, b = self.edges[:, 0], self.edges[:, 1]
        blocks = [(a, a, -m), (a, b, m), (b, a, m), (b, b, -m)]
        P = -2.0 * K * (self.areas(r) - A0)
        dr = self.ring_vectors(r)
        g = 0.5 * _j(dr + dr[self.prv])                       # dA_c / dr_k
        half_j = 0.5 * np.array([[0.0, 1.0], [-1.0, 0.0]])    # d J(x) / dx / 2
        pj = P[self.cell][:, None, None] * half_j[None]
        blocks += [(self.ring, self.ring[self.nxt], pj), (self.ring, self.ring[self.prv], -pj)]
        cnt = np.diff(self.ptr)
        k = np.repeat(np.arange(self.ptr[-1]), cnt[self.cell])          # ring entry k ...
        off = np.arange(k.size) - np.repeat(np.cumsum(cnt[self.cell]) - cnt[self.cell],
                                            cnt[self.cell])
        mm = self.ptr[self.cell[k]] + off                                 # ... and m, same cell
        blocks.append((self.ring[k], self.ring[mm],
                       -2.0 * K * g[k][:, :, None] * g[mm][:, None, :]))
        rows, cols, vals = [], [], []
        for i, j, v in blocks:
            for p in (0, 1):
                for q in (0, 1):
                    rows.append(2 * i + p)
                    cols.append(2 * j + q)
                    vals.append(v[:, p, q])
        return coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(2 * nv, 2 * nv)).tocsc()

    def relax(self, T, A0, K=1.0, start=None):
        """Positions minimising U = sum T |d| + K sum (A - A0)^2 from ``start`` (default the
        Voronoi vertices): L-BFGS, then Newton steps on the vertex forces with the analytic
        sparse Jacobian; (r, P, max |force|), max |force| inf if a junction collapsed."""

        def energy(z):
            r = z.reshape(-1, 2)
            d = self.chords(r)
            a = self.areas(r)
            u = float(np.sum(T * np.hypot(d[:, 0], d[:, 1])) + K * np.sum((a - A0) ** 2))
            return u, -self.vertex_forces(r, T, -2.0 * K * (a - A0)).ravel()

        def fun(r):
            return self.vertex_forces(r, T, -2.0 * K * (self.areas(r) - A0)).ravel()

        z0 = (self.r0 if start is None else np.asarray(start, np.float64)).ravel()
        r = minimize(energy, z0, jac=True, method="L-BFGS-B",
                     options=dict(maxiter=20000, gtol=1e-11, ftol=1e-16)).x.reshape(-1, 2)
        f = fun(r)
        if not np.isfinite(f).all() or np.hypot(*self.chords(r).T).min() < 1e-6:
            return r, np.full(self.n_cells, np.nan), float("inf")  # a junction collapsed
        for _ in range(8):  # Newton on the forces (a tiny ridge for the rigid motions)
            jac = self.jacobian(r, T, A0, K)
            ridge = 1e-12 * float(np.abs(jac.diagonal()).mean())
            step = spsolve((jac - ridge * identity(jac.shape[0], format="csc")).tocsc(), -f)
            r_new = r + step.reshape(-1, 2)
            f_new = fun(r_new)
            if not np.isfinite(f_new).all() or np.abs(f_new).max() >= np.abs(f).max():
                break
            r, f = r_new, f_new
            if np.abs(f).max() < 1e-14:
                break
        return r, -2.0 * K * (self.areas(r) - A0), float(np.abs(f).max())


def known_tissue(n: int = 6, seed: int = 0, *, t_spread: float = 0.3,
                 a_spread: float = 0.2, jitter: float = 0.2, curved: bool = False,
                 max_attempts: int = 20, soften: int = 12) -> KnownTissue:
    """A periodic tissue of ``n x n`` cells in exact force balance with prescribed tensions.

    Parameters
    ----------
    n : int
        Cells per side (even, >= 2; n^2 cells).
    seed : int
        Seed of the cell positions, tensions and target areas.
    t_spread : float
        Tensions uniform in ``[1 - t_spread, 1 + t_spread]`` (0 <= t_spread < 1).
    a_spread : float
        Target areas uniform within ``+-a_spread`` of the mean (pressure heterogeneity).
    jitter : float
        Disorder of the starting Voronoi tessellation (cell spacing units).
    curved : bool
        Turn every junction into the arc that carries its pressure difference (module
        docstring); the tensions are then the arc tensions.
    max_attempts : int
        With fixed tensions a junction can collapse during relaxation (a T1 the fixed
        topology cannot make). The tension of every junction that ends shorter than 0.1
        (cell spacing 1) is lowered by 0.1 (not below ``1 - t_spread``), those of the
        junctions next to it raised by 0.05 (not above ``1 + t_spread``), and the tissue is
        relaxed again from the start, up to ``soften`` times; a draw that still collapses
        is rejected and the next seed (``seed + 7919 k``) is tried.
    soften : int
        Rounds of lowering the tensions of collapsing junctions (0: reject at once).

    Returns
    -------
    KnownTissue
        Relaxed to a largest vertex force below 1e-10 with every junction longer than 0.1
        (cell spacing 1); ``seed`` holds the seed used. Its tensions are the drawn ones,
        except those lowered to stop a collapse (all within ``1 +- t_spread``), flagged in
        ``softened``.

    Raises
    ------
    RuntimeError
        No draw converged.
    """
    if not (0 <= t_spread < 1):
        raise ValueError(f"t_spread must be in [0, 1), got {t_spread}")
    for attempt in range(max_attempts):
        used = seed + 7919 * attempt
        topo = _Topology(n, used, jitter)
        T, A0 = _draw(topo, used, t_spread, a_spread)
        drawn = T.copy()
        r, P, res = _relax_softening(topo, T, A0, 1.0 - t_spread, soften,
                                     t_range=2 * t_spread)
        if res < 1e-10:
            break
    else:
        raise RuntimeError(f"known_tissue: no balanced tissue without a collapsing junction in "
                           f"{max_attempts} attempts from seed {seed}; lower t_spread")
    return _tissue(topo, r, T, P, res, curved, used, softened=T != drawn)


def _draw(topo, seed, t_spread, a_spread):
    """Tensions uniform in 1 +- t_spread and target areas within +-a_spread of the mean."""
    rng = np.random.default_rng(seed + 100)
    T = 1.0 + t_spread * rng.uniform(-1, 1, topo.edges.shape[0])
    a = topo.areas(topo.r0)
    A0 = a.mean() * (1.0 + a_spread * rng.uniform(-1, 1, topo.n_cells))
    A0 *= a.sum() / A0.sum()
    return T, A0


def _relax_softening(topo, T, A0, t_min, rounds, min_length=0.1, K=1.0, t_range=0.6):
    """Relax; while junctions end shorter than ``min_length``, lower their tensions by 0.1
    (not below ``t_min``, a scalar or per junction), raise those of the junctions sharing a
    vertex with them by 0.05 (not above ``t_min + t_range``) and relax again. Returns
    (r, P, residual), residual inf if it still collapses."""
    t_min = np.broadcast_to(t_min, T.shape)
    for _ in range(rounds + 1):
        r, P, res = topo.relax(T, A0, K)
        lng = np.hypot(*topo.chords(r).T)
        short = ~np.isfinite(lng) | (lng < min_length)
        if res < 1e-10 and not short.any():
            return r, P, res
        at_v = np.zeros(r.shape[0], bool)
        at_v[topo.edges[short].ravel()] = True
        nb = at_v[topo.edges].any(axis=1) & ~short
        T[short] = np.maximum(T[short] - 0.1, t_min[short])
        T[nb] = np.minimum(T[nb] + 0.05, t_min[nb] + t_range)
    return r, P, float("inf")


def _tissue(topo, r, T, P, res, curved, used, softened=None) -> KnownTissue:
    """The KnownTissue of relaxed positions (arcs if ``curved``); a colony's medium is the
    extra cell ``topo.n_cells`` at pressure 0; ``softened`` as in :class:`KnownTissue`."""
    medium = getattr(topo, "medium", -1)
    if medium >= 0:
        P = np.append(P, 0.0)
    d = topo.chords(r)
    lng = np.hypot(d[:, 0], d[:, 1])
    c = d / lng[:, None]
    tang = np.stack([c, -c], axis=1)
    kappa = np.zeros(lng.size)
    if curved:
        jn = _j(c)  # right normal
        half = 0.5 * (P[topo.left] - P[topo.right]) * lng
        Tc = np.hypot(T, half)
        tang = np.stack([(T[:, None] * c + half[:, None] * jn) / Tc[:, None],
                         (-T[:, None] * c + half[:, None] * jn) / Tc[:, None]], axis=1)
        kappa = (P[topo.left] - P[topo.right]) / Tc
        T = Tc
    area, closed, ids = topo.areas(r), np.ones(topo.n_cells, bool), np.arange(topo.n_cells)
    if medium >= 0:  # label ids as an image graph has them: cells 1..C, the medium 0
        area, closed, ids = np.append(area, np.nan), np.append(closed, False), np.append(ids + 1, 0)
    net = Network(
        vertices=r, edges=topo.edges, edge_vector=d, end_tangents=tang,
        curved=np.full(lng.size, bool(curved)), left=topo.left, right=topo.right,
        balanced=np.ones(r.shape[0], bool), cell_ids=ids,
        cell_area=area, cell_closed=closed, periodic=medium < 0)
    return KnownTissue(network=net, tension=T, pressure=P, curvature=kappa, box=topo.box,
                       ring=topo.ring, ring_shift=topo.shift, ring_ptr=topo.ptr, residual=res,
                       seed=used, medium=medium, softened=softened)


class _Colony(_Topology):
    """A cluster of the cells of a periodic :class:`_Topology` against a medium (the extra
    cell ``n_cells``, pressure 0): vertices of at least two cluster cells, one junction per
    stretch of a cell's outline against the medium, no periodic shifts.

    Raises ValueError when the cluster's outline is not a clean free edge (a cell with fewer
    than three vertices, a junction from a vertex to itself or two junctions on one pair of
    vertices)."""

    def __init__(self, topo: _Topology, members: np.ndarray, margin: float):
        inside = np.zeros(topo.n_cells, bool)
        inside[members] = True
        if (np.abs(topo.shift[inside[topo.cell]]) > 1e-9).any():
            raise ValueError("colony crosses the periodic box")
        n_in = np.bincount(topo.ring[inside[topo.cell]], minlength=topo.r0.shape[0])
        kept = n_in >= 2
        new_id = np.cumsum(kept) - 1
        cid = np.cumsum(inside) - 1
        nc = int(inside.sum())
        other = np.full(topo.ring.size, -1, np.int64)  # the cell across ring step k -> nxt
        e_of = {}
        for k in range(topo.ring.size):
            e_of[(int(topo.ring[k]), int(topo.ring[topo.nxt[k]]))] = int(topo.cell[k])
        for k in range(topo.ring.size):
            other[k] = e_of.get((int(topo.ring[topo.nxt[k]]), int(topo.ring[k])), -1)
        ring, ptr, edges, left, right = [], [0], [], [], []
        for c in np.flatnonzero(inside):
            ks = [k for k in range(topo.ptr[c], topo.ptr[c + 1]) if kept[topo.ring[k]]]
            if len(ks) < 3:
                raise ValueError("a colony cell with fewer than three vertices")
            for i, k in enumerate(ks):
                k2 = ks[(i + 1) % len(ks)]
                a, b = int(new_id[topo.ring[k]]), int(new_id[topo.ring[k2]])
                direct = topo.nxt[k] == k2
                nb = other[k] if direct else -1
                if nb >= 0 and inside[nb]:
                    if c < nb:
                        edges.append((a, b))
                        left.append(cid[c])
                        right.append(cid[nb])
                else:  # against the medium
                    edges.append((a, b))
                    left.append(cid[c])
                    right.append(nc)
                ring.append(a)
            ptr.append(len(ring))
        self.edges = np.asarray(edges, np.int64)
        key = np.sort(self.edges, axis=1)
        if (key[:, 0] == key[:, 1]).any() or np.unique(key, axis=0).shape[0] < key.shape[0]:
            raise ValueError("colony outline is not a clean free edge")
        r0 = topo.r0[kept]
        lo = r0.min(axis=0) - margin
        self.r0 = r0 - lo
        self.box = r0.max(axis=0) - lo + margin
        self.n_cells, self.medium = nc, nc
        self.ring, self.ptr = np.asarray(ring, np.int64), np.asarray(ptr, np.int64)
        cnt = np.diff(self.ptr)
        self.cell = np.repeat(np.arange(nc), cnt)
        k = np.arange(self.ptr[-1]) - self.ptr[self.cell]
        self.nxt = self.ptr[self.cell] + (k + 1) % cnt[self.cell]
        self.prv = self.ptr[self.cell] + (k - 1) % cnt[self.cell]
        self.shift = np.zeros((self.ring.size, 2))
        self.left, self.right = np.asarray(left, np.int64), np.asarray(right, np.int64)
        self.edge_shift = np.zeros((self.edges.shape[0], 2))


def _cluster(topo: _Topology, n_cells: int) -> np.ndarray:
    """The ``n_cells`` cells nearest the box centre, without holes or cells held by fewer
    than two cluster neighbours."""
    d = topo.ring_vectors(topo.r0)
    cs = np.cumsum(d, axis=0)
    start = np.repeat(cs[topo.ptr[:-1]] - d[topo.ptr[:-1]], np.diff(topo.ptr), axis=0)
    pts = topo.r0[topo.ring[topo.ptr[topo.cell]]] + cs - start
    centre = np.column_stack([np.bincount(topo.cell, pts[:, i]) for i in (0, 1)])
    centre /= np.diff(topo.ptr)[:, None]
    dist = np.hypot(*(centre - topo.box / 2).T)
    inside = np.zeros(topo.n_cells, bool)
    inside[np.argsort(dist)[:n_cells]] = True
    a, b = topo.left, topo.right
    for _ in range(20):
        n_nb = np.bincount(a[inside[b]], minlength=topo.n_cells) + np.bincount(
            b[inside[a]], minlength=topo.n_cells)
        deg = np.bincount(a, minlength=topo.n_cells) + np.bincount(b, minlength=topo.n_cells)
        new = (inside & (n_nb >= 2)) | (~inside & (n_nb == deg))
        if (new == inside).all():
            break
        inside = new
    return np.flatnonzero(inside)


def known_colony(n_cells: int = 150, seed: int = 0, *, boundary_tension: float = 1.0,
                 t_spread: float = 0.3, a_spread: float = 0.2, jitter: float = 0.2,
                 curved: bool = False, max_attempts: int = 20, soften: int = 12,
                 margin: float = 1.0, area_stiffness: float = 20.0) -> KnownTissue:
    """A colony (a cluster of cells against a medium at pressure 0) in exact force balance
    with prescribed tensions, one per junction, the free edge included.

    The cells nearest the centre of a periodic Voronoi tessellation form the colony; each
    stretch of a cell's outline against the outside becomes one junction with the medium.
    Interior tensions are uniform in ``1 +- t_spread``, free-edge tensions in
    ``boundary_tension +- t_spread``; the vertex model ``U = sum T |d| + sum (A - A0)^2`` is
    relaxed as in :func:`known_tissue` (collapsing junctions softened the same way), with
    ``U = sum T |d| + area_stiffness sum (A - A0)^2``: nothing outside holds a colony, so
    the areas resist its tensions alone (cells about ``Per / (4 area_stiffness)`` below
    their target area, pressures about ``Per / 2`` above the medium's). With
    ``curved`` every junction, the free edge included, becomes its Young-Laplace arc.

    Parameters
    ----------
    n_cells : int
        Cells wanted (>= 7; holes filled and loosely held cells dropped, so the colony has
        about this many).
    seed, t_spread, a_spread, jitter, curved, max_attempts, soften
        As for :func:`known_tissue`.
    boundary_tension : float
        Mean tension of the junctions against the medium (> t_spread).
    margin : float
        Medium around the colony in the rendered box (cell spacings).
    area_stiffness : float
        Area modulus of the cells (tension per length unit over area).

    Returns
    -------
    KnownTissue
        Non-periodic network, every vertex balanced (the free edge's vertices with the
        medium as their third cell); ``medium`` the medium's cell index; ``box`` the extent
        of the colony plus ``margin`` (vertices from ``margin`` on).

    Raises
    ------
    ValueError
        Invalid parameters.
    RuntimeError
        No draw converged with a clean free edge.
    """
    if not (0 <= t_spread < 1) or boundary_tension <= t_spread:
        raise ValueError(f"need 0 <= t_spread < 1 and boundary_tension > t_spread, got "
                         f"{t_spread}, {boundary_tension}")
    if int(n_cells) != n_cells or n_cells < 7:
        raise ValueError(f"n_cells must be an integer >= 7, got {n_cells}")
    side = 2 * int(np.ceil(0.5 * (2.0 * np.sqrt(n_cells / np.pi) + 4)))
    for attempt in range(max_attempts):
        used = seed + 7919 * attempt
        full = _Topology(side, used, jitter)
        try:
            topo = _Colony(full, _cluster(full, int(n_cells)), margin)
        except ValueError:
            continue
        T, A0 = _draw(topo, used, t_spread, a_spread)
        free = topo.right == topo.medium
        T[free] += boundary_tension - 1.0
        t_min = np.where(free, boundary_tension, 1.0) - t_spread
        drawn = T.copy()
        r, P, res = _relax_softening(topo, T, A0, t_min, soften, K=area_stiffness,
                                     t_range=2 * t_spread)
        if res < 1e-10:
            return _tissue(topo, r, T, P, res, curved, used, softened=T != drawn)
    raise RuntimeError(f"known_colony: no balanced colony in {max_attempts} attempts from "
                       f"seed {seed}; lower t_spread")


def known_series(n: int = 6, seed: int = 0, frames: int = 10, *, drift: float = 0.05,
                 t_spread: float = 0.3, a_spread: float = 0.2, jitter: float = 0.2,
                 curved: bool = False) -> list:
    """A movie of balanced tissues with slowly changing tensions (same cells and junctions).

    Frame 0 is :func:`known_tissue`; each next frame adds ``N(0, drift^2)`` to every tension
    (a draw whose relaxation collapses a junction is drawn again, up to 10 times)
    (kept in [0.3, 2]) and is relaxed from the previous positions (every junction stays
    longer than 0.01).

    Parameters
    ----------
    n, seed, t_spread, a_spread, jitter, curved
        As for :func:`known_tissue`.
    frames : int
        Number of frames (>= 1).
    drift : float
        Standard deviation of the change of each tension per frame.

    Returns
    -------
    list of KnownTissue

    Raises
    ------
    RuntimeError
        Ten draws of a frame collapsed a junction (lower ``drift``).
    """
    first = known_tissue(n, seed, t_spread=t_spread, a_spread=a_spread, jitter=jitter)
    topo = _Topology(n, first.seed, jitter)
    rng = np.random.default_rng(first.seed + 200)
    T = first.tension.copy()
    A0 = _draw(topo, first.seed, t_spread, a_spread)[1]  # the first frame's target areas
    r = first.network.vertices
    out = [_tissue(topo, r, T, first.pressure, first.residual, curved, first.seed,
                   softened=first.softened)]
    for k in range(1, frames):
        for _ in range(10):  # a draw that collapses a junction is drawn again
            Tk = np.clip(T + drift * rng.standard_normal(T.size), 0.3, 2.0)
            rk, P, res = topo.relax(Tk, A0, start=r)
            if res < 1e-10 and np.hypot(*topo.chords(rk).T).min() > 0.01:
                break
        else:
            raise RuntimeError(f"known_series: frame {k} did not relax in 10 draws")
        T, r = Tk, rk
        out.append(_tissue(topo, r, T, P, res, curved, first.seed))
    return out


def _cell_outline(t: KnownTissue, c: int, step: float):
    """Unwrapped outline (k, 2) of cell c, arcs sampled every ``step`` length units."""
    net = t.network
    lo, hi = t.ring_ptr[c], t.ring_ptr[c + 1]
    ring = t.ring[lo:hi]
    r = net.vertices
    key = {(int(a), int(b)): k for k, (a, b) in enumerate(net.edges)}
    pts = []
    p = r[ring[0]].copy()
    for k in range(ring.size):
        a, b = int(ring[k]), int(ring[(k + 1) % ring.size])
        q = p + (r[b] - r[a] + t.ring_shift[lo + k])
        e = key.get((a, b))
        sign = 1.0
        if e is None:
            e, sign = key[(b, a)], -1.0
        kap = sign * t.curvature[e]
        pts.append(_arc_points(p, q, kap, step))
        p = q
    return np.vstack(pts)


def _arc_points(p, q, kappa, step):
    """Points from p (included) towards q (excluded) along the arc of signed curvature kappa
    (centre on the left of p -> q for kappa > 0)."""
    d = q - p
    L = float(np.hypot(*d))
    n = max(int(np.ceil(L / step)), 1)
    s = np.arange(n) / n
    line = p + s[:, None] * d
    if abs(kappa) < 1e-12:
        return line
    R = 1.0 / kappa
    # sagitta profile of the circle through p and q, bulging to the right for kappa > 0
    x = (s - 0.5) * L
    h = np.sign(R) * (np.sqrt(R * R - x * x) - np.sqrt(max(R * R - L * L / 4, 0.0)))
    right = np.array([d[1], -d[0]]) / L
    return line + h[:, None] * right


def _shifts(t: KnownTissue):
    """Periodic copies drawn into the box (one for a colony)."""
    return [(0, 0)] if t.medium >= 0 else [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]


def render_labels(t: KnownTissue, px_per_cell: float) -> np.ndarray:
    """Label image of the box, cell ``c`` as label ``c + 1``, touching labels (a periodic
    tissue fills the box; a colony's medium is 0).

    ``px_per_cell`` is the square root of the mean cell area in pixels. Pixel ``(row, col)``
    covers ``x = col / s .. (col + 1) / s`` and ``y = box_y - (row + 1) / s .. box_y - row /
    s`` (s = px_per_cell, the mean cell area being 1).

    Returns
    -------
    (H, W) int32
    """
    s = float(px_per_cell)
    W, H = int(round(t.box[0] * s)), int(round(t.box[1] * s))
    out = np.zeros((H, W), np.int32)
    for c in range(t.ring_ptr.size - 1):
        o = _cell_outline(t, c, step=0.5 / s)
        for dx, dy in _shifts(t):
            x = (o[:, 0] + dx * t.box[0]) * s - 0.5
            y = (t.box[1] - (o[:, 1] + dy * t.box[1])) * s - 0.5
            rr, cc = fill_polygon(y, x, shape=(H, W))
            out[rr, cc] = c + 1
    return out


def render_skeleton(t: KnownTissue, px_per_cell: float) -> np.ndarray:
    """Skeleton image of the junctions (as drawn by a tracing tool): every junction's arc
    drawn as 8-connected pixel lines, thinned to 1 px (``skimage.morphology.skeletonize``).

    Same pixel geometry as :func:`render_labels`.

    Returns
    -------
    (H, W) bool
    """
    s = float(px_per_cell)
    W, H = int(round(t.box[0] * s)), int(round(t.box[1] * s))
    out = np.zeros((H, W), bool)
    net = t.network
    for e in range(net.n_edges):
        p = net.vertices[net.edges[e, 0]]
        pts = np.vstack([_arc_points(p, p + net.edge_vector[e], t.curvature[e], 0.5 / s),
                         p + net.edge_vector[e]])
        for dx, dy in _shifts(t):
            x = np.round((pts[:, 0] + dx * t.box[0]) * s - 0.5).astype(np.int64)
            y = np.round((t.box[1] - (pts[:, 1] + dy * t.box[1])) * s - 0.5).astype(np.int64)
            for k in range(x.size - 1):
                rr, cc = draw_line(y[k], x[k], y[k + 1], x[k + 1])
                ok = (rr >= 0) & (rr < H) & (cc >= 0) & (cc < W)
                out[rr[ok], cc[ok]] = True
    return skeletonize(out)


def score(t: KnownTissue, tension, edge_cells=None) -> dict:
    """Inferred tensions against the truth, matched by the pair of cells of each junction.

    Parameters
    ----------
    t : KnownTissue
    tension : (E',) array_like
        Inferred tensions (NaN: not inferred).
    edge_cells : (E', 2) array_like, optional
        The two cells of each inferred junction, as **labels** of :func:`render_labels`
        (``t.labels``: cell + 1, the medium 0); default: the junctions of ``t.network`` in
        order.

    Returns
    -------
    dict
        ``r`` (Pearson), ``spearman``, ``rel_rms`` (RMS of the difference over the RMS
        spread of the truth, both scaled to mean 1 on the matched junctions), ``rms`` (that
        RMS difference itself), ``sd_truth`` (that spread: the standard deviation of the
        truth scaled to mean 1; ``rel_rms = rms / sd_truth``) and ``sd_inferred`` (the same
        of the inferred tensions), ``n`` matched junctions with a finite tension,
        ``n_truth``.
    """
    x = np.asarray(tension, dtype=np.float64)
    net = t.network
    if edge_cells is None:
        truth = t.tension
    else:
        pairs = {}
        lab = t.labels
        for k, (a, b) in enumerate(zip(lab[net.left], lab[net.right], strict=True)):
            pairs.setdefault((min(a, b), max(a, b)), []).append(k)
        idx = np.full(x.size, -1)
        for k, (a, b) in enumerate(np.asarray(edge_cells)):
            hit = pairs.get((min(a, b), max(a, b)), [])
            if len(hit) == 1:
                idx[k] = hit[0]
        x = np.where(idx >= 0, x, np.nan)
        truth = np.where(idx >= 0, t.tension[np.maximum(idx, 0)], np.nan)
    ok = np.isfinite(x) & np.isfinite(truth)
    out = {"r": float("nan"), "spearman": float("nan"), "rel_rms": float("nan"),
           "rms": float("nan"), "sd_truth": float("nan"), "sd_inferred": float("nan"),
           "n": int(ok.sum()), "n_truth": int(net.n_edges)}
    if ok.sum() < 3:
        return out
    a, b = x[ok] / x[ok].mean(), truth[ok] / truth[ok].mean()
    rms, sd = float(np.sqrt(np.mean((a - b) ** 2))), float(np.std(b))
    out.update(r=float(np.corrcoef(a, b)[0, 1]), spearman=float(spearmanr(a, b)[0]),
               rel_rms=rms / sd, rms=rms, sd_truth=sd, sd_inferred=float(np.std(a)))
    return out
