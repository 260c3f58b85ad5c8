"""Periodic Lees-Edwards Delaunay/Voronoi geometry of cell centres.

The periodic Delaunay triangulation is stored as a *topology*: triangles of cell indices, each
corner carrying an integer lattice shift (n_a, n_b) so that corner k sits at
``r[cell_k] + n_a a + n_b b``. Geometry is always computed from *relative* vectors inside one
triangle (corner k minus corner 0), so no coordinate is ever the difference of two large
absolute numbers of size ~L; this keeps the round-off of forces at ~1e-15 at N = 400.

A topology stays valid while the centres move as long as every triangle is Delaunay (empty
circumcircle); :func:`delaunay_ok` tests that and only then is a full re-triangulation (scipy
qhull of the centres plus their periodic images, :func:`triangulate`) needed.

Voronoi vertices are the circumcentres of the Delaunay triangles; cell i is the polygon of the
circumcentres of the triangles around i, in counter-clockwise order (docs/physics.md, "Units and
box").
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd
from numba import njit
from scipy.spatial import Delaunay, QhullError

from tissuestress.sim.space import wrap
from tissuestress.sim.state import State

__all__ = [
    "Topology",
    "Tessellation",
    "triangulate",
    "tessellate",
    "delaunay_ok",
    "carry_topology",
    "detect_t1",
]

#: tolerance of the local Delaunay test, on cot(alpha) + cot(beta) >= -2 tol for the two angles
#: opposite each edge (cocircular points, e.g. the square lattice, give 0 and pass)
INCIRCLE_TOL = 1e-8

#: per-cell perturbation (in mean cell spacings) applied to the points handed to qhull only, the
#: same for every periodic image of a cell: it breaks cocircular degeneracies consistently across
#: images (symbolic perturbation), so that degenerate sets (square lattice) still give one
#: periodic triangulation; its effect on the test (~1e-10) is far below INCIRCLE_TOL
QHULL_JOGGLE = 1e-10


@dataclass(frozen=True, eq=False)
class Topology:
    """A periodic Delaunay triangulation (connectivity only; geometry follows the centres).

    Attributes
    ----------
    tri_cells : (T, 3) int64
        Cell index of each corner, counter-clockwise. T = 2N on the torus.
    tri_shift : (T, 3, 2) float64
        Lattice shift (n_a, n_b) of each corner's image (integers stored as floats).
    ring_ptr : (N + 1,) int64
        Cell i's triangles are ``ring_tri[ring_ptr[i]:ring_ptr[i + 1]]`` in counter-clockwise
        order around i, and i sits at corner ``ring_corner[...]`` of each.
    ring_tri, ring_corner : (3T,) int64
    """

    tri_cells: np.ndarray
    tri_shift: np.ndarray
    ring_ptr: np.ndarray
    ring_tri: np.ndarray
    ring_corner: np.ndarray

    @property
    def n_cells(self) -> int:
        """Number of cells N (rings of the topology)."""
        return self.ring_ptr.shape[0] - 1

    @cached_property
    def pair_keys(self) -> np.ndarray:
        """Sorted unique keys i * N + j (i < j) of the neighbour pairs; (E,) int64."""
        tc = self.tri_cells
        a = np.concatenate([tc[:, 0], tc[:, 1], tc[:, 2]])
        b = np.concatenate([tc[:, 1], tc[:, 2], tc[:, 0]])
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys = lo[lo != hi] * self.n_cells + hi[lo != hi]
        return np.unique(keys)

    def neighbour_pairs(self) -> np.ndarray:
        """Unique neighbour pairs (i, j), i < j, of the Delaunay graph; (E, 2) int64, sorted.

        Pairs are of cell ids (periodic images of the same pair are merged).
        """
        k = self.pair_keys
        return np.stack([k // self.n_cells, k % self.n_cells], axis=1)


@dataclass(frozen=True, eq=False)
class Tessellation:
    """The Voronoi tessellation of a :class:`~tissuestress.sim.State`.

    Attributes
    ----------
    topology : Topology
    vertices : (T, 2) float64
        Voronoi vertices (circumcentres of the Delaunay triangles), absolute model coordinates
        near the primary box (not wrapped).
    areas, perimeters : (N,) float64
        Cell areas a_i and perimeters p_i (model units; A0 = 1).
    neighbours : (E, 2) int64
        Unique neighbour pairs i < j.
    edge_cells : (M, 2) int64
        The two cells of each Voronoi edge (cell_i < cell_j; one row per edge).
    edge_start, edge_vector : (M, 2) float64
        Start vertex (absolute, placed next to cell_i's centre) and vector of each edge.
    polygon_ptr : (N + 1,) int64
        Cell i's polygon is ``polygon_vertices[polygon_ptr[i]:polygon_ptr[i + 1]]``.
    polygon_vertices : (3T, 2) float64
        Voronoi vertices of each cell, counter-clockwise, relative to the cell's centre.
    """

    topology: Topology
    vertices: np.ndarray
    areas: np.ndarray
    perimeters: np.ndarray
    neighbours: np.ndarray
    edge_cells: np.ndarray
    edge_start: np.ndarray
    edge_vector: np.ndarray
    polygon_ptr: np.ndarray
    polygon_vertices: np.ndarray


# ------------------------------------------------------------------ full triangulation (qhull)


def _images(pos, vecs, lx, ly, margin, jog=None):
    """Centres plus the periodic images that fall in the box enlarged by ``margin``.

    Returns (points, cell index, lattice shift); ``jog`` (N, 2), if given, is added to every
    image of each cell in the returned points.
    """
    tilt_x = abs(vecs[1, 0])
    nb_max = int(np.ceil(margin / ly)) + 1
    na_max = int(np.ceil((margin + nb_max * tilt_x) / lx)) + 1
    na, nb = np.meshgrid(np.arange(-na_max, na_max + 1), np.arange(-nb_max, nb_max + 1))
    shifts = np.stack([na.ravel(), nb.ravel()], axis=1)
    offs = shifts @ vecs  # (S, 2)
    pts = pos[None, :, :] + offs[:, None, :]  # (S, N, 2)
    keep = (
        (pts[..., 0] >= -margin)
        & (pts[..., 0] < lx + margin)
        & (pts[..., 1] >= -margin)
        & (pts[..., 1] < ly + margin)
    )
    s_idx, c_idx = np.nonzero(keep)
    out = pts[s_idx, c_idx]
    if jog is not None:
        out = out + jog[c_idx]
    return out, c_idx.astype(np.int64), shifts[s_idx].astype(np.int64)


def triangulate(state: State, margin: float | None = None) -> Topology:
    """Full periodic Delaunay triangulation of ``state`` (scipy qhull on centres + images).

    Parameters
    ----------
    state : State
    margin : float, optional
        Width (model units) of the layer of periodic images around the box. Default
        3 sqrt(A/N) (three mean cell spacings); doubled automatically until every kept triangle's
        circumcircle lies inside the imaged region, which makes the result exact.

    Returns
    -------
    Topology

    Raises
    ------
    ValueError
        If qhull drops centres (coincident or nearly coincident cells), the triangulation is
        not a valid torus triangulation, or it is not Delaunay for the exact centres (centres
        closer than the qhull perturbation, ~1e-10 cell spacings).
    """

    pos = np.ascontiguousarray(state.positions)
    n = pos.shape[0]
    vecs = state.box_vectors
    lx, ly = state.box.lx, state.box.ly
    spacing = np.sqrt(state.area / n)
    margin = 3.0 * spacing if margin is None else float(margin)
    max_margin = max(2.0 * max(lx, ly), 4.0 * margin)
    jog = QHULL_JOGGLE * spacing * np.random.default_rng(20061).uniform(-1.0, 1.0, (n, 2))
    while True:
        pts, cell, shift = _images(pos, vecs, lx, ly, margin, jog)
        try:
            dl = Delaunay(pts)
        except QhullError as exc:  # pragma: no cover - qhull failures are rare
            raise ValueError(f"qhull could not triangulate the centres: {exc}") from None
        simp = dl.simplices.astype(np.int64)
        if len(dl.coplanar):
            dropped = np.unique(cell[dl.coplanar[:, 0]])
            raise ValueError(
                f"cells {dropped.tolist()[:6]} coincide (or nearly) with other cells; "
                "qhull dropped them from the triangulation"
            )
        cells = cell[simp]  # (K, 3)
        shifts = shift[simp]  # (K, 3, 2)
        # canonical copy of each periodic triangle: its smallest (cell, shift) corner is unshifted
        big = 4 * (np.abs(shift).max() + 2)
        key = (cells * big + (shifts[..., 0] + big // 2)) * big + (shifts[..., 1] + big // 2)
        kmin = np.argmin(key, axis=1)
        rows = np.arange(len(simp))
        sel = np.all(shifts[rows, kmin] == 0, axis=1)
        simp, cells, shifts = simp[sel], cells[sel], shifts[sel]
        p = pts[simp]  # (T, 3, 2)
        # circumcircles must lie inside the imaged window for the triangles to be exact
        e1 = p[:, 1] - p[:, 0]
        e2 = p[:, 2] - p[:, 0]
        d = 2.0 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        b2 = (e1**2).sum(1)
        c2 = (e2**2).sum(1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ux = (e2[:, 1] * b2 - e1[:, 1] * c2) / d
            uy = (e1[:, 0] * c2 - e2[:, 0] * b2) / d
        h = p[:, 0] + np.stack([ux, uy], axis=1)
        rad = np.hypot(ux, uy)
        inside = (
            (h[:, 0] - rad >= -margin)
            & (h[:, 0] + rad <= lx + margin)
            & (h[:, 1] - rad >= -margin)
            & (h[:, 1] + rad <= ly + margin)
        )
        # a torus triangulation of n points has exactly 2n triangles; fewer means a triangle
        # reached beyond the imaged layer
        if np.all(np.isfinite(rad)) and np.all(inside) and len(simp) == 2 * n:
            break
        if margin >= max_margin:
            raise ValueError(
                f"could not build a periodic triangulation ({len(simp)} triangles, expected "
                f"2N = {2 * n}): centres are degenerate (coincident cells?)"
            )
        margin = min(2.0 * margin, max_margin)
    # counter-clockwise corners
    flip = d < 0
    if np.any(flip):
        cells[flip] = cells[flip][:, [0, 2, 1]]
        shifts[flip] = shifts[flip][:, [0, 2, 1]]
        p[flip] = p[flip][:, [0, 2, 1]]
    topo = _build_rings(cells, shifts, p, n)
    # qhull saw jogged points; the result must be Delaunay for the true ones (it is unless two
    # centres are closer than the jog, ~1e-10 spacings)
    if not delaunay_ok(state, topo):
        raise ValueError(
            "the triangulation is not Delaunay for the given centres: some centres nearly "
            "coincide (closer than ~1e-10 cell spacings)"
        )
    return topo


def _build_rings(cells, shifts, p, n) -> Topology:
    t = cells.shape[0]
    tri = np.repeat(np.arange(t, dtype=np.int64), 3)
    corner = np.tile(np.arange(3, dtype=np.int64), t)
    owner = cells.ravel()
    nxt = (corner + 1) % 3
    vec = p[tri, nxt] - p[tri, corner]
    ang = np.arctan2(vec[:, 1], vec[:, 0])
    order = np.lexsort((ang, owner))
    counts = np.bincount(owner, minlength=n)
    if np.any(counts < 3):
        bad = np.nonzero(counts < 3)[0]
        raise ValueError(f"cells {bad.tolist()[:6]} have fewer than 3 Delaunay neighbours")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    return Topology(
        tri_cells=np.ascontiguousarray(cells, dtype=np.int64),
        tri_shift=np.ascontiguousarray(shifts, dtype=np.float64),
        ring_ptr=ptr,
        ring_tri=np.ascontiguousarray(tri[order]),
        ring_corner=np.ascontiguousarray(corner[order]),
    )


def carry_topology(topo, pos_old, vecs_old, pos_new, vecs_new, deform=None) -> Topology:
    """Re-express a topology's lattice shifts for re-wrapped centres and/or a new box.

    Each corner image ``r_old[c] + S_old . V_old``, mapped by ``deform`` (2 x 2, acting on
    column vectors; identity by default), is the same image as ``r_new[c] + S_new . V_new``;
    this solves for the integer S_new. Used after wrapping centres into the box, after the
    affine shear step (``deform`` = [[1, dgamma], [0, 1]]) and when the tilt wraps.

    Parameters
    ----------
    topo : Topology
    pos_old, pos_new : (N, 2) float64
    vecs_old, vecs_new : (2, 2) float64
        Box vectors as rows.
    deform : (2, 2) array, optional

    Returns
    -------
    Topology
        Same triangles and rings, new ``tri_shift``.
    """
    cells = topo.tri_cells
    target = pos_old[cells] + topo.tri_shift @ vecs_old  # (T, 3, 2)
    if deform is not None:
        target = target @ np.asarray(deform, dtype=float).T
    rel = target - pos_new[cells]
    shift = np.linalg.solve(vecs_new.T, rel.reshape(-1, 2).T).T.reshape(rel.shape)
    rounded = np.round(shift)
    if np.max(np.abs(shift - rounded), initial=0.0) > 1e-6:
        raise ValueError("carry_topology: new centres are not images of the old ones")
    return Topology(
        tri_cells=topo.tri_cells,
        tri_shift=np.ascontiguousarray(rounded),
        ring_ptr=topo.ring_ptr,
        ring_tri=topo.ring_tri,
        ring_corner=topo.ring_corner,
    )


# ------------------------------------------------------------------ numba geometry kernels


@njit(cache=True)
def _corner_offsets(pos, vecs, tri_cells, tri_shift, off):
    """off[t, k] = position of corner k minus corner 0 of triangle t (k = 1, 2); (T, 3, 2)."""
    for t in range(tri_cells.shape[0]):
        c0 = tri_cells[t, 0]
        off[t, 0, 0] = 0.0
        off[t, 0, 1] = 0.0
        for k in range(1, 3):
            ck = tri_cells[t, k]
            da = tri_shift[t, k, 0] - tri_shift[t, 0, 0]
            db = tri_shift[t, k, 1] - tri_shift[t, 0, 1]
            off[t, k, 0] = (pos[ck, 0] - pos[c0, 0]) + da * vecs[0, 0] + db * vecs[1, 0]
            off[t, k, 1] = (pos[ck, 1] - pos[c0, 1]) + da * vecs[0, 1] + db * vecs[1, 1]


@njit(cache=True)
def _circumcentres(off, u, mb, mc, with_jac):
    """Circumcentre u (relative to corner 0) of each triangle, and its Jacobians.

    mb[t, d, a] = du_d / d(e1)_a and mc[t, d, a] = du_d / d(e2)_a, where e1, e2 are the
    vectors from corner 0 to corners 1, 2 (Bi et al. PRX 2016, SI: the chain rule through the
    circumcentres). Returns False if a triangle is degenerate or clockwise.
    """
    ok = True
    for t in range(off.shape[0]):
        bx = off[t, 1, 0]
        by = off[t, 1, 1]
        cx = off[t, 2, 0]
        cy = off[t, 2, 1]
        b2 = bx * bx + by * by
        c2 = cx * cx + cy * cy
        d = 2.0 * (bx * cy - by * cx)
        if not d > 0.0:
            ok = False
            d = 1e-300 if d == 0.0 else abs(d)
        inv = 1.0 / d
        ux = (cy * b2 - by * c2) * inv
        uy = (bx * c2 - cx * b2) * inv
        u[t, 0] = ux
        u[t, 1] = uy
        if with_jac:
            mb[t, 0, 0] = 2.0 * cy * (bx - ux) * inv
            mb[t, 0, 1] = (2.0 * by * cy - c2 + 2.0 * cx * ux) * inv
            mb[t, 1, 0] = (c2 - 2.0 * cx * bx - 2.0 * cy * uy) * inv
            mb[t, 1, 1] = -2.0 * cx * (by - uy) * inv
            mc[t, 0, 0] = -2.0 * by * (cx - ux) * inv
            mc[t, 0, 1] = (b2 - 2.0 * by * cy - 2.0 * bx * ux) * inv
            mc[t, 1, 0] = (2.0 * bx * cx - b2 + 2.0 * by * uy) * inv
            mc[t, 1, 1] = 2.0 * bx * (cy - uy) * inv
    return ok


@njit(cache=True)
def _edges_ok(off, dvert, ring_ptr, ring_tri, ring_corner, tol):
    """Local Delaunay test of every edge from the signed Voronoi edge lengths.

    For the Delaunay edge e = (i -> k) between consecutive triangles q, q+1 around cell i, the
    Voronoi edge d_q -> d_{q+1} lies on the bisector of e and its signed length along the
    counter-clockwise normal of e is (cot alpha + cot beta) |e| / 2, alpha and beta the angles
    opposite e. The edge is locally Delaunay iff alpha + beta <= pi, i.e. the signed length is
    >= 0; with every triangle counter-clockwise that makes the triangulation Delaunay. Fails when
    cot alpha + cot beta < -2 tol (cocircular points, signed length 0, pass).
    """
    n = ring_ptr.shape[0] - 1
    for i in range(n):
        s = ring_ptr[i]
        e = ring_ptr[i + 1]
        for q in range(s, e):
            qn = q + 1 if q + 1 < e else s
            t = ring_tri[q]
            c = ring_corner[q]
            k = c + 2 if c == 0 else c - 1
            ex = off[t, k, 0] - off[t, c, 0]
            ey = off[t, k, 1] - off[t, c, 1]
            sl = -(dvert[qn, 0] - dvert[q, 0]) * ey + (dvert[qn, 1] - dvert[q, 1]) * ex
            if sl < -tol * (ex * ex + ey * ey):
                return False
    return True


@njit(cache=True)
def _cell_polygons(off, u, ring_ptr, ring_tri, ring_corner, dvert, areas, perims):
    """Vertices of each cell relative to its own centre, its area and perimeter."""
    n = ring_ptr.shape[0] - 1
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
            q2 = q + 1 if q + 1 < e else s
            a += dvert[q, 0] * dvert[q2, 1] - dvert[q, 1] * dvert[q2, 0]
            lx = dvert[q2, 0] - dvert[q, 0]
            ly = dvert[q2, 1] - dvert[q, 1]
            p += np.sqrt(lx * lx + ly * ly)
        areas[i] = 0.5 * a
        perims[i] = p


class Workspace:
    """Preallocated arrays for repeated evaluations with one topology (internal)."""

    def __init__(self, topo: Topology):
        t = topo.tri_cells.shape[0]
        m = topo.ring_tri.shape[0]
        n = topo.n_cells
        self.off = np.zeros((t, 3, 2))
        self.u = np.zeros((t, 2))
        self.mb = np.zeros((t, 2, 2))
        self.mc = np.zeros((t, 2, 2))
        self.dvert = np.zeros((m, 2))
        self.g = np.zeros((m, 2))
        self.gt = np.zeros((t, 2))
        self.areas = np.zeros(n)
        self.perims = np.zeros(n)


def delaunay_ok(state: State, topo: Topology, tol: float = INCIRCLE_TOL) -> bool:
    """Whether ``topo`` is still a Delaunay triangulation of ``state`` (empty circumcircles).

    Parameters
    ----------
    state : State
    topo : Topology
        Must have been built for a state with the same cells and box (see :func:`triangulate`).
        Its lattice shifts refer to the positions it was built from; positions wrapped since
        then invalidate it.
    tol : float
        Relative in-circle tolerance.
    """
    _check_topo(state, topo)
    ws = Workspace(topo)
    pos = np.ascontiguousarray(state.positions)
    _corner_offsets(pos, state.box_vectors, topo.tri_cells, topo.tri_shift, ws.off)
    if not _circumcentres(ws.off, ws.u, ws.mb, ws.mc, False):
        return False
    _cell_polygons(
        ws.off, ws.u, topo.ring_ptr, topo.ring_tri, topo.ring_corner, ws.dvert, ws.areas, ws.perims
    )
    return bool(
        _edges_ok(ws.off, ws.dvert, topo.ring_ptr, topo.ring_tri, topo.ring_corner, float(tol))
    )


def _check_topo(state: State, topo: Topology):
    if not isinstance(topo, Topology):
        raise ValueError(f"expected a Topology, got {type(topo).__name__}")
    if topo.n_cells != state.n:
        raise ValueError(f"topology is for {topo.n_cells} cells, the state has {state.n}")


def tessellate(state: State, topology: Topology | None = None) -> Tessellation:
    """Voronoi tessellation of ``state``: vertices, areas, perimeters, neighbours, edges.

    Parameters
    ----------
    state : State
    topology : Topology, optional
        Reuse this triangulation instead of re-triangulating (no Delaunay check is made).

    Returns
    -------
    Tessellation
    """
    topo = triangulate(state) if topology is None else topology
    _check_topo(state, topo)
    ws = Workspace(topo)
    pos = np.ascontiguousarray(state.positions)
    vecs = state.box_vectors
    _corner_offsets(pos, vecs, topo.tri_cells, topo.tri_shift, ws.off)
    _circumcentres(ws.off, ws.u, ws.mb, ws.mc, False)
    _cell_polygons(
        ws.off, ws.u, topo.ring_ptr, topo.ring_tri, topo.ring_corner, ws.dvert, ws.areas, ws.perims
    )
    c0 = topo.tri_cells[:, 0]
    p0 = pos[c0] + topo.tri_shift[:, 0, :] @ vecs
    vertices = p0 + ws.u
    # edges: vertex q -> q+1 of cell i is shared with the corner (c + 2) of triangle q
    n = state.n
    ptr = topo.ring_ptr
    q = np.arange(topo.ring_tri.shape[0])
    owner = np.repeat(np.arange(n), np.diff(ptr))
    q_next = q + 1
    last = ptr[owner + 1] - 1
    q_next[q == last] = ptr[owner[q == last]]
    other = topo.tri_cells[topo.ring_tri, (topo.ring_corner + 2) % 3]
    keep = owner < other
    # self-neighbours (tiny boxes): keep one of the two copies
    same = owner == other
    if np.any(same):
        keep |= same & (q < q_next)
    start = pos[owner] + ws.dvert[q]
    vec = ws.dvert[q_next] - ws.dvert[q]
    return Tessellation(
        topology=topo,
        vertices=vertices,
        areas=ws.areas.copy(),
        perimeters=ws.perims.copy(),
        neighbours=topo.neighbour_pairs(),
        edge_cells=np.stack([owner[keep], other[keep]], axis=1).astype(np.int64),
        edge_start=start[keep],
        edge_vector=vec[keep],
        polygon_ptr=topo.ring_ptr,
        polygon_vertices=ws.dvert.copy(),
    )


# ------------------------------------------------------------------ T1 detection


def _min_image_mid(state: State, i, j):
    """Midpoints of cells i and j by the nearest Lees-Edwards image, wrapped into the box."""
    p = state.positions
    mid = p[i] + 0.5 * state.minimum_image(p[j] - p[i])
    return wrap(mid, state.box, state.gamma)


def _opposite(topo: Topology, i: int, j: int) -> list[int]:
    """Cells opposite the Delaunay edge (i, j): the third corners of its two triangles."""
    tc = topo.tri_cells
    out = []
    for c in range(3):
        a, b, o = tc[:, c], tc[:, (c + 1) % 3], tc[:, (c + 2) % 3]
        hit = ((a == i) & (b == j)) | ((a == j) & (b == i))
        out.extend(o[hit].tolist())
    return out


def neighbours_changed(topo_a: Topology, topo_b: Topology) -> bool:
    """Whether two triangulations of the same cells have different neighbour graphs."""
    return not np.array_equal(topo_a.pair_keys, topo_b.pair_keys)


def detect_t1(
    before: State,
    after: State,
    topo_before: Topology | None = None,
    topo_after: Topology | None = None,
) -> pd.DataFrame:
    """Neighbour changes between two states of the same cells: T1 transitions.

    A T1 removes the Delaunay edge (i, j) and adds (k, l), k and l being the cells opposite
    (i, j) before the flip. Each lost pair is matched to such a gained pair when there is one;
    unmatched lost (gained) pairs get -1 in the gained (lost) columns.

    Parameters
    ----------
    before, after : State
    topo_before, topo_after : Topology, optional
        Their triangulations (computed when not given).

    Returns
    -------
    DataFrame
        Columns lost_i, lost_j, gained_i, gained_j (cell ids, i < j) and x, y (model units:
        midpoint of the lost pair's centres, or of the gained pair when nothing was lost).
    """
    tb = triangulate(before) if topo_before is None else topo_before
    ta = triangulate(after) if topo_after is None else topo_after
    n = tb.n_cells
    kl = np.setdiff1d(tb.pair_keys, ta.pair_keys, assume_unique=True)
    kg = np.setdiff1d(ta.pair_keys, tb.pair_keys, assume_unique=True)
    lost = [(int(k // n), int(k % n)) for k in kl]
    gained = {(int(k // n), int(k % n)) for k in kg}
    rows = []
    for i, j in lost:
        match = (-1, -1)
        opp = _opposite(tb, i, j)
        if len(opp) == 2:
            cand = tuple(sorted(opp))
            if cand in gained:
                match = cand
                gained.discard(cand)
        rows.append((i, j, match[0], match[1]))
    rows.extend((-1, -1, k, m) for k, m in sorted(gained))
    df = pd.DataFrame(rows, columns=["lost_i", "lost_j", "gained_i", "gained_j"], dtype=np.int64)
    if len(df):
        use_lost = df["lost_i"].to_numpy() >= 0
        ci = np.where(use_lost, df["lost_i"], df["gained_i"])
        cj = np.where(use_lost, df["lost_j"], df["gained_j"])
        ref = np.where(use_lost[:, None], 0, 1)
        mid_b = _min_image_mid(before, ci, cj)
        mid_a = _min_image_mid(after, ci, cj)
        mid = np.where(ref == 0, mid_b, mid_a)
        df["x"], df["y"] = mid[:, 0], mid[:, 1]
    else:
        df["x"] = pd.Series(dtype=float)
        df["y"] = pd.Series(dtype=float)
    return df
