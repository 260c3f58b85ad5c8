"""Force inference: junction tensions, cell pressures and the stress tensor of one frame.

Bayesian force inference (Ishihara & Sugimura, J. Theor. Biol. 313, 201, 2012; Ishihara et
al., Eur. Phys. J. E 36, 9859, 2013) on one junction graph, with the hyper-parameter chosen by
minimising Akaike's Bayesian information criterion (ABIC, empirical Bayes). Everything is
sparse linear algebra (a sparse LDL^T factor in numba, :mod:`tissuestress.stress.kernels`,
ordered by SuperLU's minimum degree); no QR of a dense matrix.

Model
-----
Unknowns ``x = (T, P)``: one tension ``T_e`` per junction and one pressure ``P_c`` per cell.
At every *balanced* vertex (all regions around it are cells: not on the image border, not
next to background or a hole) the forces balance,

    sum_e T_e t_e + sum_e (P_left(e) - P_right(e)) J d_e / 2 = 0,

``t_e`` the unit direction of junction e at the vertex pointing into the junction (the local
tangent for a curved junction, the chord otherwise), ``d_e`` the chord from this vertex to the
other end, ``J (dx, dy) = (dy, -dx)`` (the pressure load of a straight junction is carried half
by each end; this is minus the derivative of ``sum_c P_c A_c`` with respect to the vertex). A
**curved** junction carries its pressure load by its curvature instead (Young-Laplace), so its
pressure term is left out of the vertex balance and the junction gets its own balance, the
normal component of the arc's equilibrium,

    -T_e (t_e(v0) + t_e(v1)) . n_e + (P_left - P_right) |d_e| = 0,   n_e = J d_e / |d_e|.

Writing these rows as ``A x = 0`` (2 per balanced vertex, 1 per curved junction), the
likelihood is ``A x = eps``, ``eps ~ N(0, s^2 I_N)``; the prior is ``T_e ~ N(1, w^2)``
(tensions positive around a common mean, Ishihara & Sugimura's prior) with a flat prior on
pressures. With ``mu = s^2 / w^2`` the posterior mode minimises
``S(x) = |A x|^2 + mu |T - 1|^2``, i.e. solves ``(A^T A + mu B^T B) x = mu B^T 1`` (``B``
picks the tensions). Integrating ``x`` out gives the marginal likelihood, and ABIC
(:mod:`tissuestress.stress.abic`, derived there for more rows than unknowns and fewer):

    ABIC(mu) = n_d log(2 pi S(mu) / n_d) + n_d - K log mu + log det(A^T A + mu B^T B) + 4,

with ``K`` tensions, ``M`` unknowns, ``r = rank(A)`` and ``n_d = r + K - M`` the noise's
degrees of freedom (Ishihara & Sugimura's ``N + K - M`` when the ``N`` rows are independent;
with dependent rows, e.g. a periodic network, or more rows than unknowns, e.g. arc rows, the
row count made ABIC fall without bound as mu -> 0). ABIC is bounded at both ends of
(0, inf); it is minimised over ``log10 mu`` (a grid of 3.5 decades through mu = 1 over the
whole range, then parabolic interpolation from the best point's bracket to 5e-4 decades;
warm-started from a previous frame's mu, a bracket of +-0.05 decades walked downhill, with
the grid as the fallback). ``log det`` comes from the pivots of the sparse LDL^T factor;
``r`` from the slope of ``log det`` at mu -> 0 (``ForceResult.rank``, ``nullity``;
:func:`tension_null_space` gives the undetermined tension patterns). If ABIC is lowest at the
lower end of the range, the estimate is the mu -> 0 limit of the normalised mode: the exactly
balanced solution closest to the prior mean if the rows have a null space, else the
least-squares balance with mean tension 1 (a warning either way); at the upper end, the mode
there, with a warning that the prior dominates. A constant pressure on a connected set of
cells leaves every row unchanged (each row holds pressure differences only), so one pressure
per connected component is pinned (this changes ``log det`` by a constant); pressures are
reported with mean 0 per component.

Units
-----
Tensions are scaled to mean 1 over the inferred junctions (the method fixes only ratios), so
tensions are in units of the mean tension; pressures are in mean tension per length unit of
the graph (pixels for image graphs), with mean 0 per connected set of cells (force inference
gives pressure differences only). The stress is in mean tension per length unit.

Stress
------
Batchelor's stress of the cells whose pressure, area and every junction tension are known:
per cell ``sigma_c = (1/A_c) [sum_{e of c} T_e d_e (x) d_e / (2 |d_e|) - P_c A_c I]`` (each cell
carries half of each of its junctions), and the tissue stress is the area-weighted mean,
``sigma = (1/A) [sum_e T_e d_e (x) d_e / |d_e| - sum_c P_c A_c I]`` with junctions between two
such cells counted once and those on the edge of that region counted half. Its isotropic part
inherits the pressure gauge (mean 0); the deviatoric part and ``sigma_xy`` do not depend on it.
Coordinates are y up (docs/data_model.md).

Hard cases
----------
* Four-fold vertices: a vertex with four junctions has one balance like any other.
  Junctions whose chord is at most ``merge_length`` (default 0: only junctions of zero
  length, e.g. the paired vertices of a four-fold vertex in an exact tessellation) are
  contracted: their two end vertices become one balanced vertex (if both were balanced) with
  the union of the other junctions, each keeping its measured direction; the contracted
  junction gets no tension (NaN) and its tiny pressure load is dropped.
* Border cells (image border or background/holes): vertices there have no balance; junctions
  with one balanced end are unknowns constrained by that end only, junctions with no balanced
  end are not inferred (NaN). Cells appear through the rows they enter; open cells (not
  enclosed by junctions) have no area and stay out of the stress.
* Too few balanced vertices (``min_vertices``) or fewer rows than pressure unknowns: every
  output is NaN and ``message`` says why.
* Ill-conditioned systems (the 1-norm condition number of the scaled posterior precision
  above ``cond_max``, e.g. a checkerboard pressure on a square lattice, which exerts no force
  on any vertex): a warning, ``ill_conditioned`` set, pressures and the diagonal of the
  stress NaN, and the tensions (and ``sigma_xy``) kept from a ridge on the pressures (1e-8 of
  their mean diagonal, else 1e-4; tensions are regularised by the prior); if even that is
  ill-conditioned, everything is NaN.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import LinearOperator, onenormest

from tissuestress.io.bfi import VDat
from tissuestress.junctions.graph import JunctionGraph
from tissuestress.stress import abic
from tissuestress.stress import significance as _significance
from tissuestress.stress.defaults import N_SURROGATES, SEED

__all__ = [
    "ForceWarning",
    "Network",
    "ForceResult",
    "network",
    "infer",
    "abic_curve",
    "tension_null_space",
    "carry_tensions",
    "free_edge_groups",
    "infer_grouped",
    "batchelor_stress",
    "published_stress",
    "network_from_vdat",
    "series_correlation",
    "UNITS",
]

#: The units of the outputs (force inference fixes only ratios of forces).
UNITS = ("tension: mean inferred tension of the frame (mean 1); pressure: mean tension per "
         "length unit, mean 0 per connected set of cells; stress: mean tension per length "
         "unit, isotropic part up to the pressure gauge")

#: Default search range of the hyper-parameter mu = s^2 / w^2 (dimensionless).
MU_RANGE = (1e-10, 1e4)
#: Largest accepted 1-norm condition number of the Jacobi-scaled posterior precision.
COND_MAX = 1e10


class ForceWarning(UserWarning):
    """Force inference ran, but something is degenerate or poorly determined."""


# ----------------------------------------------------------------------------- the network


@dataclass(frozen=True, eq=False)
class Network:
    """The minimal geometry force inference needs (built by :func:`network` or
    :func:`tissuestress.sim.force_network` for a simulator state, or by hand).

    Attributes
    ----------
    vertices : (V, 2) float64
        Vertex positions (y up); used only for polygon areas of closed cells when no areas
        are given.
    edges : (E, 2) int64
        End vertices ``(v0, v1)`` of each junction.
    edge_vector : (E, 2) float64
        Chord ``d = r(v1) - r(v0)`` (given explicitly so that periodic networks work).
    end_tangents : (E, 2, 2) float64
        Unit direction at ``v0`` and at ``v1``, each pointing into the junction.
    curved : (E,) bool
        Junctions whose pressure load is carried by curvature (they get their own row).
    left, right : (E,) int64
        Index into ``cell_ids`` of the cell on the left / right when walking from ``v0`` to
        ``v1`` (-1: unknown).
    balanced : (V,) bool
        Vertices with a force balance (surrounded by cells only).
    cell_ids : (C,) int64
        Label id of each cell (cell index for the simulator).
    cell_area : (C,) float64
        Area of each cell (NaN: unknown, e.g. an open cell on the tissue border).
    cell_closed : (C,) bool
        The cell is enclosed by junctions of the network (its Batchelor stress is defined).
    periodic : bool
        A periodic network (every vertex balanced; the stress area is the box area).
    """

    vertices: np.ndarray
    edges: np.ndarray
    edge_vector: np.ndarray
    end_tangents: np.ndarray
    curved: np.ndarray
    left: np.ndarray
    right: np.ndarray
    balanced: np.ndarray
    cell_ids: np.ndarray
    cell_area: np.ndarray
    cell_closed: np.ndarray
    periodic: bool = False

    @property
    def n_edges(self) -> int:
        """Number of junctions E."""
        return int(self.edges.shape[0])

    @property
    def n_vertices(self) -> int:
        """Number of vertices V."""
        return int(self.vertices.shape[0])

    @property
    def length(self) -> np.ndarray:
        """(E,) chord length |d|."""
        return np.hypot(self.edge_vector[:, 0], self.edge_vector[:, 1])


def _unit(d):
    n = np.hypot(d[:, 0], d[:, 1])
    return d / np.where(n > 0, n, 1.0)[:, None]


def sides_from_angles(edges, cells2, tangents, nv):
    """Left / right cell (label ids) of every edge from the angular order at its vertices.

    At a vertex the sector between an edge end and the next end counter-clockwise is the cell
    shared by the two edges; walking from that vertex along the first edge, it is on the left.
    Returns (left, right) label arrays, -1 where no vertex decides.
    """
    ne = edges.shape[0]
    vert = np.concatenate([edges[:, 0], edges[:, 1]])
    eid = np.concatenate([np.arange(ne), np.arange(ne)])
    end = np.concatenate([np.zeros(ne, np.int64), np.ones(ne, np.int64)])
    t = np.concatenate([tangents[:, 0], tangents[:, 1]])
    ang = np.arctan2(t[:, 1], t[:, 0])
    order = np.lexsort((ang, vert))
    vs = vert[order]
    cnt = np.bincount(vs, minlength=nv)
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    pos = np.arange(order.size)
    grp0 = start[vs]
    succ = order[grp0 + (pos - grp0 + 1) % cnt[vs]]
    me = order
    a, b = cells2[eid[me], 0], cells2[eid[me], 1]
    c, d = cells2[eid[succ], 0], cells2[eid[succ], 1]
    a_in = (a == c) | (a == d)
    b_in = (b == c) | (b == d)
    common = np.where(a_in & ~b_in, a, np.where(b_in & ~a_in, b, -1))
    common[eid[succ] == eid[me]] = -1
    # end 0: common is the left cell; end 1: common is the right cell
    left = np.full(ne, -1, np.int64)
    right = np.full(ne, -1, np.int64)
    e_me, end_me = eid[me], end[me]
    ok = common >= 0
    other = np.where(common == a, b, a)
    m0 = ok & (end_me == 0)
    m1 = ok & (end_me == 1)
    left[e_me[m1]] = other[m1]
    right[e_me[m1]] = common[m1]
    left[e_me[m0]] = common[m0]  # end 0 wins where both decide (they agree in a planar graph)
    right[e_me[m0]] = other[m0]
    return left, right


def network(graph, *, cell_area=None) -> Network:
    """The force-inference network of a :class:`tissuestress.junctions.graph.JunctionGraph`.

    Parameters
    ----------
    graph : JunctionGraph
        One frame's graph (pixels, y up). Its ``end_tangents`` (refined graphs) give the
        junction directions at the vertices; without them the chords are used.
    cell_area : dict or (L,) array, optional
        Cell areas by label id (a dict ``{label: area}`` or an array indexed by label, e.g.
        ``np.bincount(labels.ravel())``), in squared graph units. Default: the polygon area of
        every cell enclosed by junctions (open cells: NaN).

    Returns
    -------
    Network
    """

    if not isinstance(graph, JunctionGraph):
        raise ValueError(f"network: expected a graph.JunctionGraph, got {type(graph).__name__}")
    e = np.asarray(graph.edges, dtype=np.int64)
    v = np.asarray(graph.vertices, dtype=np.float64)
    d = v[e[:, 1]] - v[e[:, 0]] if e.size else np.zeros((0, 2))
    if graph.end_tangents is not None:
        tang = np.asarray(graph.end_tangents, dtype=np.float64)
        curved = np.asarray(graph.curved, dtype=bool)
    else:
        u = _unit(d)
        tang = np.stack([u, -u], axis=1)
        curved = np.zeros(e.shape[0], dtype=bool)
    cells2 = np.asarray(graph.edge_cells, dtype=np.int64)
    ids, inv = np.unique(cells2.ravel(), return_inverse=True)
    cidx = inv.reshape(-1, 2)
    nv = v.shape[0]
    left_l, right_l = sides_from_angles(e, cidx, tang, nv)
    # a vertex on the image border or next to background has no balance
    vb = np.asarray(graph.vertex_border, bool) | np.asarray(graph.vertex_background, bool)
    deg = np.bincount(e.ravel(), minlength=nv)
    balanced = ~vb & (deg >= 3)
    # closed cells: each of its vertices carries exactly two of its edges
    nc = ids.size
    key = np.concatenate([cidx[:, 0] * nv + e[:, 0], cidx[:, 0] * nv + e[:, 1],
                          cidx[:, 1] * nv + e[:, 0], cidx[:, 1] * nv + e[:, 1]])
    uk, kc = np.unique(key, return_counts=True)
    bad = np.zeros(nc, dtype=bool)
    bad[(uk[kc != 2] // nv)] = True
    bad[uk[deg[uk % nv] < 3] // nv] = True  # a cell with an open end (vertex of degree < 3)
    closed = ~bad & (np.bincount(cidx.ravel(), minlength=nc) >= 3) & (ids > 0)  # 0: medium
    # a vertex on the image border or background makes the cell open there
    touch = np.concatenate([cidx[vb[e[:, 0]] | vb[e[:, 1]], 0],
                            cidx[vb[e[:, 0]] | vb[e[:, 1]], 1]])
    closed[touch] = False
    if cell_area is None:
        area = _polygon_area(v, e, left_l, right_l, nc)
        area[~closed] = np.nan
    else:
        area = _areas_by_label(cell_area, ids)
    return Network(
        vertices=v, edges=e, edge_vector=d, end_tangents=tang, curved=curved, left=left_l,
        right=right_l, balanced=balanced, cell_ids=ids.astype(np.int64), cell_area=area,
        cell_closed=closed, periodic=False,
    )


def _areas_by_label(cell_area, ids):
    if isinstance(cell_area, dict):
        return np.array([float(cell_area.get(int(i), np.nan)) for i in ids])
    arr = np.asarray(cell_area, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"cell_area must be a dict or a 1-D array indexed by label, got shape "
                         f"{arr.shape}")
    out = np.full(ids.size, np.nan)
    ok = ids < arr.size
    out[ok] = arr[ids[ok]]
    return out


def _polygon_area(v, e, left, right, nc):
    """Shoelace area of every cell from its edges (meaningful for closed cells only)."""
    if e.shape[0] == 0:
        return np.full(nc, np.nan)
    ref = v.mean(axis=0)
    p0 = v[e[:, 0]] - ref
    p1 = v[e[:, 1]] - ref
    cr = 0.5 * (p0[:, 0] * p1[:, 1] - p1[:, 0] * p0[:, 1])
    area = np.zeros(nc)
    ok_l = left >= 0
    ok_r = right >= 0
    np.add.at(area, left[ok_l], cr[ok_l])
    np.add.at(area, right[ok_r], -cr[ok_r])
    return area




def network_from_vdat(vdat: VDat) -> Network:
    """The force-inference network of a published Bayesian-force-inference vertex graph
    (:func:`tissuestress.io.bfi.read_vdat`), with the same rows as the published code.

    Vertices flagged ``Ext`` have no balance; every junction is straight (chords); the side
    of each junction comes from the counter-clockwise cell loops; cell areas are the loops'
    shoelace areas (open ``Ext`` cells closed by their chord, as the published loader does,
    but not ``cell_closed``).

    Parameters
    ----------
    vdat : tissuestress.io.bfi.VDat

    Returns
    -------
    Network
        ``cell_ids`` are the VDat cell ids, edges in VDat order.

    Raises
    ------
    ValueError
        A cell loop step that is no junction of the graph.
    """
    e = vdat.edges
    ne = e.shape[0]
    key = {(int(a), int(b)): i for i, (a, b) in enumerate(e)}
    left = np.full(ne, -1, np.int64)
    right = np.full(ne, -1, np.int64)
    for c, loop in enumerate(vdat.cells):
        steps = list(zip(loop[:-1], loop[1:], strict=True))
        if not vdat.cell_ext[c]:
            steps.append((loop[-1], loop[0]))
        for a, b in steps:
            if (a, b) in key:
                left[key[(a, b)]] = c
            elif (b, a) in key:
                right[key[(b, a)]] = c
            else:
                raise ValueError(f"network_from_vdat: cell {c} steps from vertex {a} to {b}, "
                                 f"which no edge joins")
    v = vdat.vertices
    d = v[e[:, 1]] - v[e[:, 0]]
    u = _unit(d)
    return Network(
        vertices=v, edges=e, edge_vector=d, end_tangents=np.stack([u, -u], axis=1),
        curved=np.zeros(ne, dtype=bool), left=left, right=right, balanced=~vdat.vertex_ext,
        cell_ids=np.arange(len(vdat.cells), dtype=np.int64), cell_area=vdat.cell_area,
        cell_closed=~vdat.cell_ext, periodic=False,
    )


def published_stress(net: Network, tension, pressure) -> np.ndarray:
    """The tissue stress in the published notebook's convention (beside
    :func:`batchelor_stress`): every junction with a tension counted in full and every cell
    with an area and a pressure (open border cells included),
    ``sigma = (1/sum_c A_c) [sum_e T_e d_e (x) d_e / |d_e| - sum_c P_c A_c I]``.

    Ours counts only cells enclosed by junctions with all their tensions known, and a
    junction on the edge of that region half (each cell carries half of each of its
    junctions), so it is the area-weighted mean of per-cell stresses. The published sum
    puts the full tension of border junctions on an area that includes open border cells
    (closed by a chord), so the two differ by the border's share: of order (border
    junctions / all junctions) of the deviatoric part.

    Parameters
    ----------
    net : Network
    tension : (E,) float64
        Aligned with ``net.edges`` (NaN: left out).
    pressure : (C,) float64
        Aligned with ``net.cell_ids`` (NaN: left out).

    Returns
    -------
    (2, 2) float64
        Mean tension per length unit (y up); NaN if no cell has an area and a pressure.
    """
    t = np.asarray(tension, dtype=np.float64)
    p = np.asarray(pressure, dtype=np.float64)
    d = net.edge_vector
    lng = net.length
    ok = np.isfinite(t) & (lng > 0)
    w = t[ok] / lng[ok]
    tsum = np.einsum("e,ei,ej->ij", w, d[ok], d[ok])
    a = net.cell_area
    cells = np.isfinite(a) & np.isfinite(p)
    if not cells.any():
        return np.full((2, 2), np.nan)
    area = float(np.abs(a[cells]).sum())
    return (tsum - float(np.sum(p[cells] * a[cells])) * np.eye(2)) / area


# ----------------------------------------------------------------------------- the result


@dataclass(frozen=True, eq=False)
class ForceResult:
    """Result of :func:`infer` for one frame.

    Attributes
    ----------
    tension : (E,) float64
        Tension of every junction, aligned with the input's edges, in units of the mean
        inferred tension (mean 1); NaN where not inferred (no balanced end, contracted short
        junction, degenerate frame).
    pressure : (C,) float64
        Pressure of each cell in ``cell_ids``, mean tension per length unit, mean 0 per
        connected set of cells; NaN where not inferred.
    cell_ids : (C,) int64
        Label id of each cell (all cells of the input's edges).
    stress : (2, 2) float64
        Batchelor stress tensor (y up), mean tension per length unit (module docstring).
    stress_std : (2, 2) float64
        Posterior standard deviation of ``stress`` (Gaussian posterior at the chosen mu, with
        the fitted noise variance; the normalisation to mean tension 1 is propagated to first
        order). The pressure gauge is not an uncertainty and is not included. NaN when ABIC
        is lowest at the upper end of the mu range (``abic_edge == 'upper'``): there the
        posterior is as narrow as the range's end makes it (about s / sqrt(mu_max), s the
        fitted noise), however well the data fix the tensions.
    cell_stress : (C, 2, 2) float64
        Batchelor stress of each cell (NaN for cells without area, pressure or tensions).
    stress_area : float
        Area of the cells in the stress (squared length units).
    mu : float
        Hyper-parameter mu = s^2 / w^2 at the ABIC minimum (or as given).
    abic : float
        ABIC at ``mu`` (up to a constant).
    residual : float
        Root-mean-square force imbalance per row ``sqrt(|A x|^2 / N)``, mean tension units.
    condition : float
        1-norm condition number estimate of the Jacobi-scaled posterior precision
        ``A^T A + B^T B`` at unit prior weight (gauge pinned): large when pressure
        combinations are not determined by the balance (the tensions always are, through
        the prior).
    ill_conditioned : bool
    n_rows, n_balanced, n_tensions, n_pressures, n_merged : int
        Rows of A, balanced vertices, inferred tensions and pressures, contracted junctions.
    abic_grid : (G, 2) float64
        ``(log10 mu, ABIC)`` of every evaluation (sorted by mu).
    message : str
        Why everything is NaN ('' otherwise).
    warnings : tuple of str
    rank : int
        Rank of the balance rows (independent rows; the ABIC's noise degrees of freedom are
        ``rank + n_tensions - unknowns``).
    nullity : int
        Dimension of the null space of the rows: exactly balanced force patterns the rows
        cannot tell apart (the prior decides between them); 0 means the rows alone fix the
        tensions up to their scale only if the data are balanced (see
        :func:`tension_null_space` for the patterns).
    abic_edge : str
        '' (interior ABIC minimum), 'lower' (ABIC lowest at the lower end of the range: the
        mu -> 0 limit was returned) or 'upper' (the prior dominates).
    """

    tension: np.ndarray
    pressure: np.ndarray
    cell_ids: np.ndarray
    stress: np.ndarray
    stress_std: np.ndarray
    cell_stress: np.ndarray
    stress_area: float
    mu: float
    abic: float
    residual: float
    condition: float
    ill_conditioned: bool
    n_rows: int
    n_balanced: int
    n_tensions: int
    n_pressures: int
    n_merged: int
    abic_grid: np.ndarray
    message: str = ""
    warnings: tuple = field(default_factory=tuple)
    rank: int = 0
    nullity: int = 0
    abic_edge: str = ""

    @property
    def ok(self) -> bool:
        """Tensions were inferred (``message`` is empty)."""
        return self.message == ""

    @property
    def sigma_xx(self) -> float:
        """``stress[0, 0]``."""
        return float(self.stress[0, 0])

    @property
    def sigma_yy(self) -> float:
        """``stress[1, 1]``."""
        return float(self.stress[1, 1])

    @property
    def sigma_xy(self) -> float:
        """``stress[0, 1]``."""
        return float(self.stress[0, 1])

    def to_dict(self) -> dict:
        """JSON-friendly summary (no per-edge arrays; NaN as None)."""
        return {
            "sigma_xx": _f(self.stress[0, 0]), "sigma_yy": _f(self.stress[1, 1]),
            "sigma_xy": _f(self.stress[0, 1]), "sigma_xy_std": _f(self.stress_std[0, 1]),
            "stress_area": _f(self.stress_area), "mu": _f(self.mu), "abic": _f(self.abic),
            "residual": _f(self.residual), "condition": _f(self.condition),
            "ill_conditioned": bool(self.ill_conditioned), "n_rows": int(self.n_rows),
            "n_balanced": int(self.n_balanced), "n_tensions": int(self.n_tensions),
            "n_pressures": int(self.n_pressures), "n_merged": int(self.n_merged),
            "rank": int(self.rank), "nullity": int(self.nullity),
            "abic_edge": self.abic_edge, "message": self.message,
            "warnings": list(self.warnings),
        }


def _f(x):
    x = float(x)
    return None if not math.isfinite(x) else x


def _nan_result(ne, cell_ids, message, n_merged=0, n_balanced=0, warns=()):
    nc = len(cell_ids)
    nan22 = np.full((2, 2), np.nan)
    return ForceResult(
        tension=np.full(ne, np.nan), pressure=np.full(nc, np.nan),
        cell_ids=np.asarray(cell_ids, np.int64), stress=nan22, stress_std=nan22.copy(),
        cell_stress=np.full((nc, 2, 2), np.nan), stress_area=float("nan"), mu=float("nan"),
        abic=float("nan"), residual=float("nan"), condition=float("nan"),
        ill_conditioned=False, n_rows=0, n_balanced=int(n_balanced), n_tensions=0,
        n_pressures=0, n_merged=int(n_merged), abic_grid=np.zeros((0, 2)), message=message,
        warnings=tuple(warns),
    )


# ----------------------------------------------------------------------------- assembly


@dataclass
class _System:
    A: object            # (N, M) csr, columns: tensions then pinned-gauge pressures
    n_t: int             # tension columns
    t_edges: np.ndarray  # edge index of each tension column
    p_cells: np.ndarray  # cell index of each pressure column (all inferred cells)
    p_col: np.ndarray    # column of each inferred cell (-1: pinned)
    p_comp: np.ndarray   # component of each inferred cell
    scale: float         # pressure columns hold P * scale
    n_balanced: int
    n_merged: int


def _merge(net: Network, merge_length):
    """Contract short junctions: vertex map, kept edges, the balance flag of merged vertices."""

    nv = net.n_vertices
    short = net.length <= merge_length
    if not short.any():
        return np.arange(nv), ~short, net.balanced, 0
    e = net.edges[short]
    g = coo_matrix((np.ones(e.shape[0]), (e[:, 0], e[:, 1])), shape=(nv, nv))
    _, comp = connected_components(g, directed=False)
    nb = np.bincount(comp, weights=(~net.balanced).astype(float))
    bal = nb[comp] == 0  # a merged vertex is balanced only if all its members were
    bal_c = np.zeros(comp.max() + 1, dtype=bool)
    bal_c[comp] = bal
    return comp, ~short, bal_c, int(short.sum())


def assemble(net: Network, merge_length: float):

    comp, keep, bal_c, n_merged = _merge(net, merge_length)
    e = comp[net.edges]
    keep = keep & (e[:, 0] != e[:, 1])
    eb = bal_c[e] & keep[:, None]          # (E, 2) end is at a balanced vertex
    used = eb.any(axis=1)                  # edges with a tension unknown
    vrow = np.full(bal_c.size, -1, np.int64)
    vb = np.flatnonzero(bal_c & (np.bincount(e[keep].ravel(), minlength=bal_c.size) > 0))
    vrow[vb] = np.arange(vb.size)
    n_v = vb.size
    d = net.edge_vector
    lng = net.length
    jd = np.column_stack([d[:, 1], -d[:, 0]])
    curved = net.curved & used & (net.left >= 0) & (net.right >= 0)
    t_edges = np.flatnonzero(used)
    tcol = np.full(net.n_edges, -1, np.int64)
    tcol[t_edges] = np.arange(t_edges.size)
    rows, cols, vals, pcell = [], [], [], []  # pressure entries use cell index, fixed later
    prow, pval = [], []
    for k in (0, 1):
        m = eb[:, k]
        r = 2 * vrow[e[m, k]]
        tk = net.end_tangents[m, k]
        c = tcol[m]
        rows += [r, r + 1]
        cols += [c, c]
        vals += [tk[:, 0], tk[:, 1]]
        ms = m & ~net.curved & (net.left >= 0) & (net.right >= 0)
        r = 2 * vrow[e[ms, k]]
        half = 0.5 * jd[ms]
        for cells, sgn in ((net.left[ms], 1.0), (net.right[ms], -1.0)):
            prow += [r, r + 1]
            pcell += [cells, cells]
            pval += [sgn * half[:, 0], sgn * half[:, 1]]
    # arc rows of curved junctions
    ci = np.flatnonzero(curved)
    r_arc = 2 * n_v + np.arange(ci.size)
    nrm = jd[ci] / np.maximum(lng[ci], 1e-300)[:, None]
    tsum = net.end_tangents[ci, 0] + net.end_tangents[ci, 1]
    rows.append(r_arc)
    cols.append(tcol[ci])
    vals.append(-np.sum(tsum * nrm, axis=1))
    prow += [r_arc, r_arc]
    pcell += [net.left[ci], net.right[ci]]
    pval += [lng[ci], -lng[ci]]
    n_rows = 2 * n_v + ci.size
    prow = np.concatenate(prow) if prow else np.zeros(0, np.int64)
    pcell = np.concatenate(pcell) if pcell else np.zeros(0, np.int64)
    pval = np.concatenate(pval) if pval else np.zeros(0)
    # inferred cells and their gauge components (cells linked by a pressure difference)
    nc = net.cell_ids.size
    cells_in = np.unique(pcell)
    link = np.concatenate([np.flatnonzero(eb.any(axis=1) & ~net.curved & (net.left >= 0)
                                          & (net.right >= 0)), ci])
    g = coo_matrix((np.ones(link.size), (net.left[link], net.right[link])), shape=(nc, nc))
    _, ccomp = connected_components(g, directed=False)
    pc = ccomp[cells_in]
    _, first = np.unique(pc, return_index=True)
    pinned = np.zeros(cells_in.size, dtype=bool)
    pinned[first] = True
    p_col = np.full(cells_in.size, -1, np.int64)
    p_col[~pinned] = t_edges.size + np.arange((~pinned).sum())
    col_of_cell = np.full(nc, -1, np.int64)
    col_of_cell[cells_in] = p_col
    scale = float(np.median(lng[used])) if used.any() else 1.0
    scale = scale if scale > 0 else 1.0
    pc_col = col_of_cell[pcell]
    keep_p = pc_col >= 0
    rows = np.concatenate(rows + [prow[keep_p]])
    cols = np.concatenate(cols + [pc_col[keep_p]])
    vals = np.concatenate(vals + [pval[keep_p] / scale])
    m_cols = t_edges.size + int((~pinned).sum())
    A = coo_matrix((vals, (rows, cols)), shape=(n_rows, m_cols)).tocsr()
    A.sum_duplicates()
    return _System(A=A, n_t=t_edges.size, t_edges=t_edges, p_cells=cells_in, p_col=p_col,
                   p_comp=pc, scale=scale, n_balanced=n_v, n_merged=n_merged)


# ----------------------------------------------------------------------------- ABIC


def abic_curve(source, log10_mu, *, merge_length=None) -> np.ndarray:
    """ABIC (up to a constant) of a frame at the given hyper-parameters.

    Parameters
    ----------
    source : JunctionGraph or Network
        As for :func:`infer`.
    log10_mu : (G,) array_like
        log10 of mu = s^2 / w^2.
    merge_length : float, optional
        As for :func:`infer`.

    Returns
    -------
    (G,) float64
        ABIC(mu), comparable within one frame only.
    """
    net = _as_network(source)
    ml = _merge_length(net, merge_length)
    sysm = assemble(net, ml)
    post = abic.Posterior(sysm.A, sysm.n_t)
    return np.array([post.abic(float(z)) for z in np.atleast_1d(log10_mu)])


def carry_tensions(prev_cells, prev_tension, cells) -> np.ndarray:
    """A previous frame's tensions on this frame's junctions, matched by their pair of cells
    (the prior of :func:`infer` in a tracked movie).

    Parameters
    ----------
    prev_cells : (E0, 2) array_like
        The two cell ids of each junction of the previous frame (tracked ids, e.g.
        ``JunctionGraph.edge_cells`` of a tracked label movie).
    prev_tension : (E0,) array_like
        Its inferred tensions.
    cells : (E, 2) array_like
        The two cell ids of each junction of this frame.

    Returns
    -------
    (E,) float64
        The previous tension of the junction with the same cell pair (the mean if several),
        NaN for new junctions (after a T1, a division, a cell entering the view).
    """
    a = np.sort(np.asarray(prev_cells, np.int64).reshape(-1, 2), axis=1)
    t = np.asarray(prev_tension, np.float64)
    if t.shape != (a.shape[0],):
        raise ValueError(f"prev_tension must be ({a.shape[0]},) like prev_cells, got {t.shape}")
    b = np.sort(np.asarray(cells, np.int64).reshape(-1, 2), axis=1)
    ok = np.isfinite(t)
    ka, kb = _pair_keys(a[ok], b)
    keys, inv = np.unique(ka, return_inverse=True)
    mean = (np.bincount(inv.ravel(), t[ok], len(keys))
            / np.maximum(np.bincount(inv.ravel(), minlength=len(keys)), 1))
    out = np.full(b.shape[0], np.nan)
    if len(keys) and len(b):  # look each pair up among the sorted unique previous pairs
        pos = np.minimum(np.searchsorted(keys, kb), len(keys) - 1)
        hit = keys[pos] == kb
        out[hit] = mean[pos[hit]]
    return out


def free_edge_groups(source) -> np.ndarray:
    """(E,) int64 group of every junction: 1 on a colony's free edge (one of its cells has
    label id 0, the medium), 0 elsewhere.

    Parameters
    ----------
    source : JunctionGraph or Network
        As for :func:`infer` (a graph from ``extract(..., free_edges=True)``).
    """
    net = _as_network(source)
    ids = net.cell_ids
    med = [(side >= 0) & (ids[np.maximum(side, 0)] == 0) for side in (net.left, net.right)]
    return (med[0] | med[1]).astype(np.int64)


def infer_grouped(source, groups=None, *, rounds: int = 8, tol: float = 1e-3,
                  **kwargs) -> ForceResult:
    """Force inference with one prior mean per group of junctions (empirical Bayes).

    :func:`infer`'s prior is ``T_e ~ N(1, w^2)`` for every junction. A colony's free edge
    usually has a tension unlike the interior's, and one prior mean for both then pulls
    the two groups together: on known-tension colonies with free-edge tensions 1.5 times
    the interior's, exact curved geometry gives r = 0.81-0.85 against the truth. Here the
    frame is inferred, each group's mean tension is taken as that group's prior mean
    (``prior_tension``; ABIC still chooses the width), and the frame is inferred again,
    until the ratios of the group means change by less than ``tol`` or ``rounds`` times;
    the same colonies then give r = 0.97-0.99 (the iteration converges geometrically: on
    a 100-cell curved colony r = 0.89, 0.94, 0.97, 0.98 after 1, 2, 4, 8 rounds).

    Parameters
    ----------
    source : JunctionGraph or Network
        As for :func:`infer`.
    groups : (E,) array_like of int, optional
        Group of each junction (aligned with the edges; negative: the default prior mean
        1). Default :func:`free_edge_groups` (free edge / interior).
    rounds : int
        Most re-inferences with the group means (>= 0; 0 is :func:`infer`).
    tol : float
        Stop when no group's mean (relative to the overall mean) changes by more than this
        fraction.
    **kwargs
        Passed to :func:`infer` (not ``prior_tension``).

    Returns
    -------
    ForceResult
        Of the last inference; tensions mean 1 as always.
    """
    if "prior_tension" in kwargs:
        raise ValueError("infer_grouped sets prior_tension itself; use infer for a given prior")
    if int(rounds) != rounds or rounds < 0:
        raise ValueError(f"rounds must be an integer >= 0, got {rounds}")
    g = free_edge_groups(source) if groups is None else np.asarray(groups, np.int64)
    fr = infer(source, **kwargs)
    if g.shape != fr.tension.shape:
        raise ValueError(f"groups must have one entry per junction ({fr.tension.size}), got "
                         f"shape {g.shape}")
    last = None
    for _ in range(int(rounds)):
        prior = np.full(g.size, np.nan)
        for k in np.unique(g[g >= 0]):
            tk = fr.tension[g == k]
            m = np.nanmean(tk) if np.isfinite(tk).any() else 0
            if m > 0:
                prior[g == k] = m
        if np.unique(prior[np.isfinite(prior)]).size < 2:
            break  # one group: the uniform prior already is its mean
        prior /= np.nanmean(prior)
        if last is not None and np.nanmax(np.abs(prior / last - 1.0)) < tol:
            break
        fr, last = infer(source, prior_tension=prior, **kwargs), prior
    return fr


def _pair_keys(*pair_sets: np.ndarray) -> list[np.ndarray]:
    """Sortable keys of (n, 2) int pairs, one array per set, equal exactly for equal pairs
    across the sets: ``(i - lo) * span + (j - lo)`` in int64 when the ids' range allows it
    (labels always do), else a structured view of the two ids (slower, never colliding)."""
    ps = [np.ascontiguousarray(p, np.int64).reshape(-1, 2) for p in pair_sets]
    allp = [p for p in ps if p.size]
    if not allp:
        return [np.zeros(0, np.int64) for _ in ps]
    lo = min(int(p.min()) for p in allp)
    span = max(int(p.max()) for p in allp) - lo + 1
    if span <= 3_000_000_000:  # span**2 below 2**63
        return [(p[:, 0] - lo) * span + (p[:, 1] - lo) for p in ps]
    return [p.view([("i", np.int64), ("j", np.int64)]).ravel() for p in ps]


def tension_null_space(source, *, merge_length=None, max_dim: int = 200):
    """Tension patterns that the balance rows of a frame cannot tell apart.

    Parameters
    ----------
    source : JunctionGraph or Network
        As for :func:`infer`.
    merge_length : float, optional
        As for :func:`infer`.
    max_dim : int
        Largest null-space dimension for which the basis is computed.

    Returns
    -------
    (E, k) float64 or None
        Orthonormal basis (columns) of the tension part of the null space of the rows,
        aligned with the input's edges (NaN rows: junctions without a tension unknown);
        ``k = 0`` when the rows determine every tension pattern; None above ``max_dim``.
        Any combination of the columns can be added to the tensions (with matching
        pressures) without changing the force balance.
    """
    net = _as_network(source)
    sysm = assemble(net, _merge_length(net, merge_length))
    post = abic.Posterior(sysm.A, sysm.n_t)
    basis = post.tension_null_space(max_dim=max_dim)
    if basis is None:
        return None
    out = np.full((net.n_edges, basis.shape[1]), np.nan)
    out[sysm.t_edges] = basis
    return out


# ----------------------------------------------------------------------------- stress


def batchelor_stress(net: Network, tension, pressure):
    """Batchelor stress of every cell and of the tissue (module docstring, "Stress").

    Parameters
    ----------
    net : Network
    tension : (E,) float64
        Junction tensions aligned with ``net.edges`` (NaN: unknown).
    pressure : (C,) float64
        Pressures aligned with ``net.cell_ids`` (NaN: unknown).

    Returns
    -------
    cell_stress : (C, 2, 2) float64
        NaN for cells without area, pressure or a tension of one of their junctions, and for
        cells not enclosed by junctions.
    stress : (2, 2) float64
        Area-weighted mean of the defined cell stresses (NaN if none).
    area : float
        Their total area.
    """
    nc = net.cell_ids.size
    d = net.edge_vector
    lng = net.length
    w = np.where(lng > 0, 0.5 / np.where(lng > 0, lng, 1.0), 0.0)
    t = np.asarray(tension, dtype=np.float64)
    t_eff = np.where(lng > 0, t, 0.0)
    t_eff = np.where(np.isnan(t) & (lng == 0), 0.0, t_eff)
    dd = np.stack([d[:, 0] * d[:, 0], d[:, 0] * d[:, 1], d[:, 1] * d[:, 1]], axis=1)
    contrib = (t_eff * w)[:, None] * dd
    acc = np.zeros((nc, 3))
    bad = np.zeros(nc, dtype=bool)
    for side in (net.left, net.right):
        ok = side >= 0
        np.add.at(acc, side[ok], np.nan_to_num(contrib[ok], nan=0.0))
        np.logical_or.at(bad, side[ok], ~np.isfinite(contrib[ok]).all(axis=1))
    a = net.cell_area
    p = np.asarray(pressure, dtype=np.float64)
    good = net.cell_closed & np.isfinite(a) & (a > 0) & np.isfinite(p) & ~bad
    cs = np.full((nc, 2, 2), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        cs[:, 0, 0] = acc[:, 0] / a - p
        cs[:, 0, 1] = cs[:, 1, 0] = acc[:, 1] / a
        cs[:, 1, 1] = acc[:, 2] / a - p
    cs[~good] = np.nan
    if not good.any():
        return cs, np.full((2, 2), np.nan), float("nan")
    area = float(a[good].sum())
    st = np.einsum("c,cij->ij", a[good], cs[good]) / area
    return cs, st, area


# ----------------------------------------------------------------------------- infer


def _as_network(source, cell_area=None) -> Network:

    if isinstance(source, Network):
        return source
    if isinstance(source, JunctionGraph):
        return network(source, cell_area=cell_area)
    hint = (" (for a simulator state, pass sim.force_network(state))"
            if type(source).__name__ == "State" else "")
    raise ValueError(
        f"forces.infer: expected a graph.JunctionGraph or a forces.Network, got "
        f"{type(source).__name__}{hint}"
    )


def _merge_length(net, merge_length):
    if merge_length is None:
        return 0.0
    ml = float(merge_length)
    if not (math.isfinite(ml) and ml >= 0):
        raise ValueError(f"merge_length must be a finite number >= 0, got {merge_length}")
    return ml


def infer(
    source,
    *,
    mu: float | None = None,
    merge_length: float | None = None,
    cell_area=None,
    min_vertices: int = 3,
    mu_range: tuple[float, float] = MU_RANGE,
    cond_max: float = COND_MAX,
    warn: bool = True,
    start_mu: float | None = None,
    prior_tension=None,
) -> ForceResult:
    """Bayesian force inference on one frame (see the module docstring for the method).

    Parameters
    ----------
    source : JunctionGraph or Network
        A junction graph (pixels, y up; :func:`tissuestress.junctions.graph.extract`) or a
        :class:`Network` (a simulator state's exact periodic geometry:
        :func:`tissuestress.sim.force_network`).
    mu : float, optional
        Fix the hyper-parameter mu = s^2 / w^2 (noise variance over prior variance of the
        tensions) instead of minimising the ABIC.
    merge_length : float, optional
        Junctions with a chord at most this long (graph length units) are contracted into a
        four-fold (or higher) vertex and get no tension. Default 0: only zero-length
        junctions (merging real short junctions changes the tensions around them).
    cell_area : dict or array, optional
        Cell areas by label for the stress (see :func:`network`).
    min_vertices : int
        Fewer balanced vertices give an all-NaN result with a ``message``.
    mu_range : (float, float)
        Search range of mu for the ABIC minimum.
    cond_max : float
        Condition number above which the system is called ill-conditioned.
    warn : bool
        Also issue :class:`ForceWarning` for every entry of ``result.warnings``.
    start_mu : float, optional
        Warm start of the ABIC search (e.g. the previous frame's mu): a bracket of +-0.05
        decades around it is walked downhill to the nearest minimum, which is kept if ABIC
        is lower there than at both ends of ``mu_range``; otherwise the whole grid
        (:func:`tissuestress.stress.abic.search`). It need not come from a tracked movie:
        any previous frame of the same tissue is a good start.
    prior_tension : (E,) array_like, optional
        Prior mean of each junction's tension, aligned with the input's edges (e.g. the
        previous frame's result carried over by :func:`carry_tensions`); scaled to mean 1
        over the finite positive entries, NaN entries get the default prior mean 1. The prior
        width is still chosen by ABIC.

    Returns
    -------
    ForceResult
        Tensions aligned with the input's edges (mean 1), pressures (mean 0 per connected set
        of cells) with their ``cell_ids``, the Batchelor stress (2, 2) and per-cell stresses,
        mu, ABIC, residual, condition number.

    Raises
    ------
    ValueError
        A source of the wrong type, or invalid parameters.

    Examples
    --------
    A regular hexagonal tissue (exact periodic geometry from the simulator): every tension is
    the mean, every pressure the same; the 2 x 16 balance rows leave 16 balanced patterns
    that the prior (tensions close to uniform) decides between.

    >>> import numpy as np
    >>> from tissuestress import sim
    >>> from tissuestress.stress import forces
    >>> net = sim.force_network(sim.hexagonal_lattice(4, 4))
    >>> fr = forces.infer(net, warn=False)
    >>> fr.n_tensions, bool(np.allclose(fr.tension, 1.0)), bool(np.allclose(fr.pressure, 0.0))
    (48, True, True)
    >>> fr.rank, fr.nullity, fr.abic_edge
    (47, 16, 'upper')
    """
    net = _as_network(source, cell_area=cell_area)
    if not (len(mu_range) == 2 and 0 < mu_range[0] < mu_range[1] < np.inf):
        raise ValueError(f"mu_range must be (lo, hi) with 0 < lo < hi, got {mu_range}")
    if mu is not None and not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be a finite number > 0, got {mu}")
    if int(min_vertices) != min_vertices or min_vertices < 1:
        raise ValueError(f"min_vertices must be an integer >= 1, got {min_vertices}")
    ne = net.n_edges
    warns: list[str] = []

    def _warn(msg):
        warns.append(msg)
        if warn:
            warnings.warn(msg, ForceWarning, stacklevel=3)

    if ne == 0:
        return _nan_result(0, net.cell_ids, "no junctions")
    sysm = assemble(net, _merge_length(net, merge_length))
    nb = sysm.n_balanced
    if nb < min_vertices:
        return _nan_result(ne, net.cell_ids, f"{nb} balanced vertice(s) (surrounded by cells "
                           f"only), fewer than min_vertices={min_vertices}", sysm.n_merged, nb)
    N, M = sysm.A.shape
    n_p = M - sysm.n_t
    if N <= n_p:
        return _nan_result(ne, net.cell_ids, f"{N} balance rows for {n_p} free pressures: too "
                           f"few cells with balanced vertices", sysm.n_merged, nb)
    sol = _solve(sysm, mu, mu_range, cond_max, start_mu,
                 _prior_mean(prior_tension, ne, sysm.t_edges))
    if sol.post is None:
        _warn(f"force inference: ill-conditioned even with a ridge on the pressures "
              f"(condition {sol.cond:.3g} > {cond_max:.3g}); no result")
        r = _nan_result(ne, net.cell_ids, "ill-conditioned system", sysm.n_merged, nb, warns)
        return replace(r, ill_conditioned=True, condition=sol.cond)
    for msg in _solution_messages(sol, mu_range, cond_max):
        _warn(msg)
    return _package(net, sysm, sol, warns, _warn)


@dataclass
class _Solution:
    post: object          # abic.Posterior (None: no usable factor)
    x: np.ndarray         # mode (or the mu -> 0 limit), tensions then pinned pressures
    S: float              # |A x|^2 + mu |T - 1|^2 at x
    lu: object            # factor used for the posterior covariance
    log_mu: float
    edge: str             # '', 'lower', 'upper' (ABIC minimum at that end of the range)
    cond: float
    ill: bool             # pressures not determined (solved with a ridge)


def _prior_mean(prior_tension, ne, t_edges):
    """Prior mean of each tension unknown: the given tensions scaled to mean 1 where finite,
    1 elsewhere (None: all 1)."""
    if prior_tension is None:
        return None
    pt = np.asarray(prior_tension, dtype=np.float64)
    if pt.shape != (ne,):
        raise ValueError(f"prior_tension must hold one tension per edge ({ne},), got shape "
                         f"{pt.shape}")
    m = pt[t_edges]
    ok = np.isfinite(m) & (m > 0)
    if not ok.any():
        return None
    return np.where(ok, m / m[ok].mean(), 1.0)


def _solve(sysm, mu, mu_range, cond_max, start_mu=None, prior_mean=None) -> _Solution:
    """Factor, check the conditioning, choose mu (ABIC) and the estimate (module docstring)."""
    lo, hi = math.log10(mu_range[0]), math.log10(mu_range[1])
    cond = float("inf")
    for ridge in (0.0, 1e-8, 1e-4):
        try:
            post = abic.Posterior(sysm.A, sysm.n_t, ridge=ridge, prior_mean=prior_mean)
            # conditioning at unit prior weight: the tensions are regularised by the prior
            # for any mu > 0, so what can be undetermined are pressure combinations
            _, _, lu1 = post.mode(0.0)
            cond = _condition(post.matrix(1.0), lu1, post)
        except RuntimeError:  # exactly singular factor
            cond = float("inf")
            continue
        if cond > cond_max:
            continue
        if mu is not None:
            best, edge = math.log10(mu), ""
        else:
            start = None if start_mu is None else math.log10(start_mu)
            best, edge = abic.search(post, lo, hi, start=start)
        if edge == "lower":
            x = post.limit()
            lu = post.mode(lo)[2]  # posterior covariance at the end of the range
            S = float(np.sum((sysm.A @ x) ** 2))
        else:
            x, S, lu = post.mode(best)
        return _Solution(post, x, S, lu, best, edge, cond, ridge > 0)
    return _Solution(None, np.zeros(0), float("nan"), None, float("nan"), "", cond, True)


def _solution_messages(sol, mu_range, cond_max):
    post = sol.post
    if sol.ill:
        yield (f"force inference: the balance equations do not determine the pressures "
               f"(condition number above {cond_max:.3g} without a ridge, e.g. a pressure "
               f"pattern that exerts no force on any vertex); pressures set to NaN, tensions "
               f"kept")
    if sol.edge == "lower":
        what = (f"the {post.nullity} exactly balanced pattern(s) closest to the prior mean"
                if post.nullity else "the least-squares balance with mean tension 1")
        yield (f"force inference: ABIC is lowest at the lower end mu = {mu_range[0]:.3g} of "
               f"the search range (monotone there: the balance is better than any prior "
               f"width); the mu -> 0 limit is returned, {what}")
    elif sol.edge == "upper":
        mean = ("uniform" if post.uniform_prior
                else "the prior tensions given, e.g. the previous frame's")
        yield (f"force inference: ABIC is lowest at the upper end mu = {mu_range[1]:.3g} of "
               f"the search range: the prior dominates, tensions are close to the prior mean "
               f"({mean}) and the geometry adds little force information; no posterior s.d. "
               f"of the stress is given (at the end of the range it measures the range, not "
               f"the data)")
    if abs(post.nullity_slope - post.nullity) > 0.1:
        yield (f"force inference: the balance rows are nearly rank-deficient (null-space "
               f"count {post.nullity_slope:.2f} is not an integer): some tension patterns are "
               f"barely determined")


def _package(net, sysm, sol, warns, _warn) -> ForceResult:
    """Normalise the estimate and compute the stresses (module docstring, Units)."""
    ne = net.n_edges
    x, post = sol.x, sol.post
    N = sysm.A.shape[0]
    t = x[:sysm.n_t]
    tmean = float(t.mean())
    if not (np.isfinite(tmean) and tmean > 0):
        return _nan_result(ne, net.cell_ids, "mean inferred tension is not positive",
                           sysm.n_merged, sysm.n_balanced, warns)
    tension = np.full(ne, np.nan)
    tension[sysm.t_edges] = t / tmean
    p_all = np.zeros(sysm.p_cells.size)
    free = sysm.p_col >= 0
    p_all[free] = x[sysm.p_col[free]]
    cnt = np.bincount(sysm.p_comp)
    p_all -= (np.bincount(sysm.p_comp, weights=p_all) / np.maximum(cnt, 1))[sysm.p_comp]
    pressure = np.full(net.cell_ids.size, np.nan)
    if not sol.ill:
        pressure[sysm.p_cells] = p_all / sysm.scale / tmean
    residual = float(np.linalg.norm(sysm.A @ (x / tmean)) / math.sqrt(N))
    neg = int((t < 0).sum())
    if neg:
        _warn(f"force inference: {neg} of {t.size} inferred tensions are negative")
    if sol.ill:  # the deviatoric part needs no pressure; the isotropic part does
        cs, st, area = batchelor_stress(net, tension, np.where(
            np.isin(np.arange(net.cell_ids.size), sysm.p_cells), 0.0, np.nan))
    else:
        cs, st, area = batchelor_stress(net, tension, pressure)
    # no s.d. at the range's upper end: there it measures the end, not the data
    st_std = (np.full((2, 2), np.nan) if sol.edge == "upper"
              else _stress_std(net, sysm, post, sol.lu, x, sol.S, tmean, cs))
    if sol.ill:
        cs[:, 0, 0] = cs[:, 1, 1] = np.nan
        st[0, 0] = st[1, 1] = st_std[0, 0] = st_std[1, 1] = np.nan
    return ForceResult(
        tension=tension, pressure=pressure, cell_ids=net.cell_ids.copy(), stress=st,
        stress_std=st_std, cell_stress=cs, stress_area=area, mu=10.0 ** sol.log_mu,
        abic=post.abic(sol.log_mu), residual=residual, condition=sol.cond,
        ill_conditioned=sol.ill, n_rows=N, n_balanced=sysm.n_balanced, n_tensions=sysm.n_t,
        n_pressures=int(np.isfinite(pressure).sum()), n_merged=sysm.n_merged,
        abic_grid=post.grid(), message="", warnings=tuple(warns), rank=post.rank,
        nullity=post.nullity, abic_edge=sol.edge,
    )


def _condition(H, lu, post):
    """1-norm condition estimate of the Jacobi-scaled H: its 1-norm exactly (the largest
    absolute column sum) times Hager/Higham's estimate of the 1-norm of its inverse
    (scipy.onenormest, both columns of each step in one solve)."""

    dg = H.diagonal()
    if not np.all(dg > 0):
        return float("inf")
    s = 1.0 / np.sqrt(dg)
    n = H.shape[0]

    def mm(v):
        v = np.asarray(v, dtype=np.float64)
        return s.reshape((-1,) + (1,) * (v.ndim - 1)) * post.solve(
            lu, s.reshape((-1,) + (1,) * (v.ndim - 1)) * v)

    inv = LinearOperator((n, n), matvec=mm, rmatvec=mm, matmat=mm, rmatmat=mm,
                         dtype=np.float64)
    if n <= 4:  # onenormest needs n > t = 2 columns; small systems exactly
        dense = s[:, None] * H.toarray() * s[None, :]
        return float(np.linalg.cond(dense, 1))
    norm1 = (s * (abs(H).T @ s)).max()  # the scaled matrix's largest absolute column sum
    c = float(norm1 * onenormest(inv))
    return c if np.isfinite(c) else float("inf")


def _stress_std(net, sysm, post, lu, x, S, tmean, cell_stress):
    """Posterior standard deviation of the junction part of the three stress components.

    Linear in the unnormalised tensions t: sigma = (g . t) / mean(t); its gradient
    (g - sigma / K) / mean(t) is pushed through the posterior covariance s^2 H^-1 (one solve
    per component, s^2 = S / (r + K - M), r the rank of A). ``cell_stress``:
    :func:`batchelor_stress` of the normalised tensions and the pressures (its defined cells
    are the ones averaged).
    """
    out = np.full((2, 2), np.nan)
    mask = np.isfinite(cell_stress[:, 0, 1])
    if not mask.any():
        return out
    area = float(net.cell_area[mask].sum())
    d = net.edge_vector
    lng = net.length
    w_edge = np.zeros(net.n_edges)
    for side in (net.left, net.right):
        ok = side >= 0
        w_edge[ok] += 0.5 * mask[side[ok]]
    w_edge = np.where(lng > 0, w_edge / np.where(lng > 0, lng, 1.0), 0.0) / area
    te = sysm.t_edges
    s2 = S / max(post.n_data, 1)
    t = x[:sysm.n_t]
    comps = {(0, 1): d[:, 0] * d[:, 1], (0, 0): d[:, 0] ** 2, (1, 1): d[:, 1] ** 2}
    grad = np.zeros((post.M, len(comps)))
    for k, dd in enumerate(comps.values()):
        g = (w_edge * dd)[te]
        sig = float(g @ t) / tmean
        grad[:sysm.n_t, k] = (g - sig / sysm.n_t) / tmean
    var = np.einsum("ik,ik->k", grad, post.solve(lu, grad))  # one solve, three columns
    for k, (i, j) in enumerate(comps):
        out[i, j] = math.sqrt(max(s2 * float(var[k]), 0.0))
    out[1, 0] = out[0, 1]
    return out


def series_correlation(a, b, *, seed: int = SEED.default, n_boot: int = 1000,
                       n_surrogates: int = N_SURROGATES.default) -> dict:
    """Pearson correlation over frames of two series, with its uncertainty and significance.

    Parameters
    ----------
    a, b : (T,) array_like
        Two per-frame series (e.g. sigma_FI,xy(t) and C*(t)); frames where either is NaN are
        dropped.
    seed : int
        Seed of the bootstrap and the surrogates.
    n_boot : int
        Bootstrap resamples of frames (95 % percentile interval of r).
    n_surrogates : int
        Surrogates of the significance test
        (:func:`tissuestress.stress.significance.pair_correlation_test`: the correlation of
        the first differences against AAFT surrogates, two-sided; robust to trends and
        autocorrelation, which make a permutation test of the levels call almost any two
        drifting series significant).

    Returns
    -------
    dict
        ``r``, ``interval`` [lo, hi], ``p_value``, ``n_frames``, and from the test ``r_diff``
        (correlation of the first differences), ``min_detectable_r`` (the smallest
        correlation of first differences detected at 80 % power), ``test`` (its
        description); None values when fewer than 3 frames or a constant series.
    """
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    out = {"r": None, "interval": [None, None], "p_value": None, "n_frames": int(x.size),
           "r_diff": None, "min_detectable_r": None, "test": _significance.PAIR_TEST}
    if x.size < 3 or np.std(x) == 0 or np.std(y) == 0:
        return out
    r = float(np.corrcoef(x, y)[0, 1])
    rng = np.random.default_rng(seed)
    k = rng.integers(0, x.size, (n_boot, x.size))
    xb, yb = x[k], y[k]
    xb = xb - xb.mean(axis=1, keepdims=True)
    yb = yb - yb.mean(axis=1, keepdims=True)
    den = np.sqrt((xb * xb).sum(1) * (yb * yb).sum(1))
    rb = np.where(den > 0, (xb * yb).sum(1) / np.where(den > 0, den, 1.0), np.nan)
    lo, hi = np.nanpercentile(rb, [2.5, 97.5])
    test = _significance.pair_correlation_test(x, y, n_surrogates=n_surrogates, seed=seed)
    d = test.to_dict()
    out.update(r=r, interval=[float(lo), float(hi)], p_value=d["p_value"], r_diff=d["r_diff"],
               min_detectable_r=d["min_detectable_r"])
    return out
