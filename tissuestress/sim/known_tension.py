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
from scipy.optimize import least_squares, minimize
from scipy.stats import spearmanr
from skimage.draw import polygon as fill_polygon

from tissuestress.sim.geometry import tessellate
from tissuestress.sim.lattice import hexagonal_lattice
from tissuestress.sim.state import State
from tissuestress.stress.forces import Network

__all__ = ["KnownTissue", "known_tissue", "known_series", "render_labels", "score"]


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

    def relax(self, T, A0, K=1.0, start=None):
        """Positions minimising U = sum T |d| + K sum (A - A0)^2 from ``start`` (default the
        Voronoi vertices); (r, P, max |force|)."""

        def energy(z):
            r = z.reshape(-1, 2)
            d = self.chords(r)
            a = self.areas(r)
            u = float(np.sum(T * np.hypot(d[:, 0], d[:, 1])) + K * np.sum((a - A0) ** 2))
            return u, -self.vertex_forces(r, T, -2.0 * K * (a - A0)).ravel()

        z0 = (self.r0 if start is None else np.asarray(start, np.float64)).ravel()
        z = minimize(energy, z0, jac=True, method="L-BFGS-B",
                     options=dict(maxiter=20000, gtol=1e-11, ftol=1e-16)).x

        def fun(z):
            r = z.reshape(-1, 2)
            return self.vertex_forces(r, T, -2.0 * K * (self.areas(r) - A0)).ravel()

        if not np.isfinite(fun(z)).all():  # a junction collapsed: reject this draw
            r = z.reshape(-1, 2)
            return r, np.full(self.n_cells, np.nan), float("inf")
        sol = least_squares(fun, z, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                            max_nfev=100)
        r = sol.x.reshape(-1, 2)
        return r, -2.0 * K * (self.areas(r) - A0), float(np.abs(fun(sol.x)).max())


def known_tissue(n: int = 6, seed: int = 0, *, t_spread: float = 0.3,
                 a_spread: float = 0.2, jitter: float = 0.2, curved: bool = False,
                 max_attempts: int = 20) -> KnownTissue:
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
        topology cannot make); such draws are rejected and the next seed (``seed + 7919 k``)
        is tried.

    Returns
    -------
    KnownTissue
        Relaxed to a largest vertex force below 1e-10 with every junction longer than 0.05
        (cell spacing 1); ``seed`` holds the seed used.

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
        rng = np.random.default_rng(used + 100)
        T = 1.0 + t_spread * rng.uniform(-1, 1, topo.edges.shape[0])
        a = topo.areas(topo.r0)
        A0 = a.mean() * (1.0 + a_spread * rng.uniform(-1, 1, topo.n_cells))
        A0 *= a.sum() / A0.sum()
        r, P, res = topo.relax(T, A0)
        shortest = float(np.hypot(*topo.chords(r).T).min())
        if res < 1e-10 and shortest > 0.05:  # res is inf for a collapsed junction
            break
    else:
        raise RuntimeError(f"known_tissue: no balanced tissue without a collapsing junction in "
                           f"{max_attempts} attempts from seed {seed}; lower t_spread")
    return _tissue(topo, r, T, P, res, curved, used)


def _tissue(topo, r, T, P, res, curved, used) -> KnownTissue:
    """The KnownTissue of relaxed positions (arcs if ``curved``)."""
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
    net = Network(
        vertices=r, edges=topo.edges, edge_vector=d, end_tangents=tang,
        curved=np.full(lng.size, bool(curved)), left=topo.left, right=topo.right,
        balanced=np.ones(r.shape[0], bool), cell_ids=np.arange(topo.n_cells),
        cell_area=topo.areas(r), cell_closed=np.ones(topo.n_cells, bool), periodic=True)
    return KnownTissue(network=net, tension=T, pressure=P, curvature=kappa, box=topo.box,
                       ring=topo.ring, ring_shift=topo.shift, ring_ptr=topo.ptr, residual=res,
                       seed=used)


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
    a = topo.areas(topo.r0)
    A0 = a.mean() * (1.0 + a_spread * np.random.default_rng(first.seed + 100).uniform(
        -1, 1, topo.n_cells))
    A0 *= a.sum() / A0.sum()
    r = first.network.vertices
    out = [_tissue(topo, r, T, first.pressure, first.residual, curved, first.seed)]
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


def render_labels(t: KnownTissue, px_per_cell: float) -> np.ndarray:
    """Label image of the periodic box, cell ``c`` as label ``c + 1``, touching labels.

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
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                x = (o[:, 0] + dx * t.box[0]) * s - 0.5
                y = (t.box[1] - (o[:, 1] + dy * t.box[1])) * s - 0.5
                rr, cc = fill_polygon(y, x, shape=(H, W))
                out[rr, cc] = c + 1
    return out


def score(t: KnownTissue, tension, edge_cells=None) -> dict:
    """Inferred tensions against the truth, matched by the pair of cells of each junction.

    Parameters
    ----------
    t : KnownTissue
    tension : (E',) array_like
        Inferred tensions (NaN: not inferred).
    edge_cells : (E', 2) array_like, optional
        The two cells of each inferred junction, as **labels** of :func:`render_labels`
        (cell + 1); default: the junctions of ``t.network`` in order.

    Returns
    -------
    dict
        ``r`` (Pearson), ``spearman``, ``rel_rms`` (RMS of the difference over the RMS
        spread of the truth, both scaled to mean 1 on the matched junctions), ``n``
        matched junctions with a finite tension, ``n_truth``.
    """
    x = np.asarray(tension, dtype=np.float64)
    net = t.network
    if edge_cells is None:
        truth = t.tension
    else:
        pairs = {}
        for k, (a, b) in enumerate(zip(net.left, net.right, strict=True)):
            pairs.setdefault((min(a, b) + 1, max(a, b) + 1), []).append(k)
        idx = np.full(x.size, -1)
        for k, (a, b) in enumerate(np.asarray(edge_cells)):
            hit = pairs.get((min(a, b), max(a, b)), [])
            if len(hit) == 1:
                idx[k] = hit[0]
        x = np.where(idx >= 0, x, np.nan)
        truth = np.where(idx >= 0, t.tension[np.maximum(idx, 0)], np.nan)
    ok = np.isfinite(x) & np.isfinite(truth)
    out = {"r": float("nan"), "spearman": float("nan"), "rel_rms": float("nan"),
           "n": int(ok.sum()), "n_truth": int(net.n_edges)}
    if ok.sum() < 3:
        return out
    a, b = x[ok] / x[ok].mean(), truth[ok] / truth[ok].mean()
    out.update(r=float(np.corrcoef(a, b)[0, 1]), spearman=float(spearmanr(a, b)[0]),
               rel_rms=float(np.sqrt(np.mean((a - b) ** 2)) / np.std(b)))
    return out
