"""Label images to junction graphs: vertices, cell-cell edges and the edge table.

The front end of tissuestress. :func:`extract` turns ONE 2-D label frame into a
:class:`JunctionGraph`; :func:`edge_table` runs it over a movie and returns the edge table of
``docs/data_model.md``.

Coordinates
-----------
Pixel ``(r, c)`` is centred at ``x = c``, ``y = -r`` (x = column, y points up, docs/physics.md,
"Image-side definitions"), so pixel corners sit at half-integers. Angles are degrees in
``[0, 180)``, counter-clockwise from +x.

Method
------
1. **Boundary lines.** 0-valued pixels are either *background* or *boundary line*. A 0-pixel
   is background when it lies in the morphological opening of the 0-set by a
   ``(2 w + 1)``-pixel square, ``w = max_line_width`` (default 3): it belongs to a 0-region
   that is at least ``2 w + 1`` pixels wide somewhere. Every other 0-pixel is a line pixel
   (lines 1 to ``w`` pixels wide, 4- or 8-connected, including skeleton-derived lines) and is
   given to a neighbouring cell by rounds of propagation from the cells (most frequent label
   among the already-assigned 4-neighbours, else diagonal neighbours; ties between the two
   sides of a symmetric line are broken by a pixel hash, so the filled boundary runs along the
   middle of the line on average, without a systematic half-pixel shift). The corner test
   below then "looks through" the lines. Touching-label images (no 0-pixels) skip this step.
2. **Vertices (corner test).** A pixel corner (grid point) is a vertex when its 2x2 window
   holds three or more distinct labels, counting background (0) and the outside of the image
   as labels. This puts vertices on half-integer positions without skeletonising.
3. **Edges.** From every vertex, each crack (pixel side) that separates two different cells is
   followed through grid points holding only those two labels until the next vertex: that
   path is one edge, shared by exactly two cells; two cells sharing several junctions give
   several edges. Diagonal (checkerboard) grid points are resolved by keeping the smaller
   label's diagonal connected. Closed boundaries without a vertex (a cell enclosed by one
   other cell) are not edges.
4. **Refinement (optional, default on).** A total-least-squares line is fitted to the crack
   midpoints of every edge (the boundary samples between its two cells). If that line passes
   within 1 px of both end corners the edge is straight and offers the line to both its
   vertices; otherwise (a curved junction, whose ends lie about 2/3 of its sagitta off) it
   offers each vertex the line through its 10 cracks nearest to that vertex (the local
   tangent). Each vertex moves to the point minimising the sample-weighted squared distances
   to the lines offered by its incident edges (at least two lines with at least three samples each; a weak pull to the corner
   position regularises nearly parallel lines; a move larger than ``max_shift`` is rejected;
   vertices on the image border stay on it).
   The sums for the fits are gathered while tracing, so refinement costs almost nothing.
5. **Merging.** Edges whose chord (after refinement) is at most ``merge_distance`` are
   contracted: their end vertices become one vertex (refined again from all its remaining
   edges, or at the mean corner position without refinement), counted in ``n_merged``. A
   pixelated 4-fold vertex is usually two 3-label corners one crack apart; refinement puts
   both on nearly the same point, so the default 0.5 px merges it while a true 1-px edge
   survives. Without refinement the default is 1 px (every one-crack edge). A 2x2 window
   with four labels is a 4-fold vertex directly.
6. **Polish (optional, off by default).** With ``polish=True`` the final vertices are fitted
   jointly: a few Gauss-Seidel sweeps of Gauss-Newton steps minimise the squared distances of
   every edge's crack midpoints to the straight chord between its two vertices.

Flags: an edge touches the *border* when an end vertex's window reaches outside the image, the
*background* when it holds a background pixel; ``interior`` is neither. A path has only its
two cells along its interior, so end vertices decide.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from tissuestress.io.movies import skeleton_to_labels
from tissuestress.junctions import graph_kernels as K
from tissuestress.junctions.defaults import MAX_LINE_WIDTH, MERGE_DISTANCE, POLISH, REFINE
from tissuestress.util.jit import will_compile
from tissuestress.util.progress import progress_bar

__all__ = ["JunctionGraph", "extract", "iter_graphs", "edge_table", "to_table", "tables_concat",
           "TABLE_COLUMNS", "SkeletonTrace", "trace_skeleton", "fit_arcs", "fit_arc", "skeleton_graph"]

TABLE_COLUMNS = (
    "frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1", "length", "angle", "interior",
    "border", "background", "v0", "v1", "contour_length",
)

#: Mean over uniformly distributed orientations of (crack-midpoint polyline length / true
#: length) for a digital straight line, 4/pi * (sin 45deg + (sqrt 2 - 1)(1 - cos 45deg)).
_CONTOUR_BIAS = 4.0 / np.pi * (np.sqrt(0.5) + (np.sqrt(2.0) - 1.0) * (1.0 - np.sqrt(0.5)))


@dataclass(frozen=True, eq=False)
class JunctionGraph:
    """The junction graph of one label frame (see the module docstring for the method).

    Attributes
    ----------
    vertices : (V, 2) float64
        Vertex positions ``(x, y)`` in pixels, x = column, y = -row.
    vertex_degree : (V,) int64
        Number of incident edges (3 at an ordinary interior vertex, 4 at a four-fold one;
        1 or 2 where cells meet the background or the image border).
    vertex_border, vertex_background : (V,) bool
        The vertex touches the image border / a background region.
    edges : (E, 2) int64
        End-vertex indices of each edge, ``v0 < v1``.
    edge_cells : (E, 2) int64
        Label ids of the two cells sharing the edge, ``cell_i < cell_j``.
    border, background, interior : (E,) bool
        Edge touches the image border / a background region / neither.
    contour_length : (E,) float64
        Length of the pixel boundary path in pixels, staircase-corrected (the crack-midpoint
        polyline divided by its orientation-averaged bias 1.0548; the residual error of a
        straight edge is between -5.2 % and +2.6 % depending on its angle).
    n_cells : int
        Distinct positive labels in the frame (cells cut by the border included).
    n_merged : int
        Vertices made by merging two or more pixel-corner vertices (4-fold vertices and
        vertex clusters joined by edges no longer than ``merge_distance``).
    n_line_pixels, n_background_pixels : int
        0-valued pixels assigned to cells as boundary lines / kept as background.
    refined : bool
        Whether sub-pixel refinement was applied.
    message : str
        Why the graph is empty ('' when it is not).
    curved : (E,) bool or None
        The edge was found curved during refinement (its least-squares line misses an end
        corner by more than 1 px, see :func:`extract`); ``None`` without refinement.
    end_tangents : (E, 2, 2) float64 or None
        Unit direction of each edge at its ends, pointing into the edge:
        ``end_tangents[k, 0]`` at vertex ``edges[k, 0]``, ``end_tangents[k, 1]`` at
        ``edges[k, 1]`` (y up). The chord direction for a straight edge; for a curved one the
        direction of the line fitted to its 10 cracks nearest to that end (the local tangent,
        the direction of the junction at the vertex). ``None`` without refinement (use the
        chord).
    """

    vertices: np.ndarray
    vertex_degree: np.ndarray
    vertex_border: np.ndarray
    vertex_background: np.ndarray
    edges: np.ndarray
    edge_cells: np.ndarray
    border: np.ndarray
    background: np.ndarray
    interior: np.ndarray
    contour_length: np.ndarray
    n_cells: int
    n_merged: int
    n_line_pixels: int = 0
    n_background_pixels: int = 0
    refined: bool = False
    message: str = ""
    curved: np.ndarray | None = None
    end_tangents: np.ndarray | None = None

    @property
    def n_vertices(self) -> int:
        """Number of vertices V."""
        return int(self.vertices.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of edges E."""
        return int(self.edges.shape[0])

    @property
    def length(self) -> np.ndarray:
        """(E,) float64 chord length ``|v1 - v0|`` in pixels."""
        d = self.vertices[self.edges[:, 1]] - self.vertices[self.edges[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def angle(self) -> np.ndarray:
        """(E,) float64 edge orientation in degrees, ``[0, 180)``, CCW from +x, y up."""
        d = self.vertices[self.edges[:, 1]] - self.vertices[self.edges[:, 0]]
        return _angle_deg(d[:, 0], d[:, 1])

    def table(self, frame: int = 0, pixel_size: float = 1.0):
        """This graph's rows of the edge table; see :func:`to_table`."""
        return to_table(self, frame=frame, pixel_size=pixel_size)


def _angle_deg(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    a = np.degrees(np.arctan2(dy, dx)) % 180.0
    return np.where(a >= 180.0, a - 180.0, a)


def _empty_graph(n_cells: int, message: str, n_line: int = 0, n_bg: int = 0) -> JunctionGraph:
    z = np.zeros(0, dtype=bool)
    return JunctionGraph(
        vertices=np.zeros((0, 2)), vertex_degree=np.zeros(0, np.int64), vertex_border=z,
        vertex_background=z, edges=np.zeros((0, 2), np.int64),
        edge_cells=np.zeros((0, 2), np.int64), border=z, background=z, interior=z,
        contour_length=np.zeros(0), n_cells=n_cells, n_merged=0, n_line_pixels=n_line,
        n_background_pixels=n_bg, refined=False, message=message,
    )


# ----------------------------------------------------------------------------- validation


def _as_label_frame(frame) -> tuple[np.ndarray, int, int]:
    """Validate one label frame; return it C-contiguous and writable as int32 (int64 if ids
    need it) with its smallest and largest label."""
    arr = np.asarray(frame)
    if arr.dtype == object:
        raise ValueError("extract: an object array is not a label image")
    if arr.ndim == 3:
        raise ValueError(
            f"extract takes one 2-D label frame, got shape {arr.shape}; use edge_table for movies"
        )
    if arr.ndim != 2:
        raise ValueError(f"extract takes one 2-D label frame, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"extract: the frame holds no pixels (shape {arr.shape})")
    if arr.dtype == bool:
        arr = arr.view(np.uint8)
    if np.issubdtype(arr.dtype, np.floating):
        if not np.isfinite(arr).all():
            raise ValueError("extract: the frame contains NaN or infinite values")
        if not np.all(arr == np.round(arr)):
            raise ValueError("extract: float frame with non-integer values is not a label image")
        if arr.size and np.abs(arr).max() > 2.0**53:
            raise ValueError(
                f"extract: float label {arr.max():.6g} is beyond 2**53, where floats cannot "
                "hold every integer (neighbouring ids merge, ids near 2**63 overflow); store "
                "the labels as integers")
    elif not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"extract: unsupported dtype {arr.dtype}; expected integer labels")
    lo, hi = arr.min(), arr.max()
    if lo < 0:
        raise ValueError(f"extract: negative labels (min {lo}); labels must be >= 0")
    if hi > np.iinfo(np.int64).max:
        raise ValueError("extract: label ids above 2**63 - 1 are not supported")
    dtype = np.int32 if hi <= np.iinfo(np.int32).max else np.int64
    # writable too: a read-only frame (a memory map, a pandas or dask array) would compile a
    # second specialisation of every kernel
    return np.require(arr, dtype=dtype, requirements=["C", "W"]), int(lo), int(hi)


def count_cells(lab: np.ndarray, lo: int, hi: int) -> int:
    """Distinct positive labels of a non-negative label frame (ids up to ``hi``)."""
    if hi <= 0:
        return 0
    if hi <= 8 * lab.size + 1024:
        return int(np.count_nonzero(np.bincount(lab.ravel())[1:]))
    u = np.unique(lab)
    return int((u > 0).sum())


def components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of ``n`` nodes joined by the pairs ``(a[k], b[k])``.

    Returns the component id of each node, ``0 .. n_components - 1``, numbered in order of
    the smallest node of each component (scipy.sparse.csgraph labels them in that order).
    """
    if a.size == 0:
        return np.arange(n, dtype=np.int64)

    adj = coo_matrix((np.ones(a.size, np.int8), (a, b)), shape=(n, n))
    _, comp = connected_components(adj, directed=False)
    return comp.astype(np.int64)


# ----------------------------------------------------------------------------- extract


def extract(
    frame,
    *,
    refine: bool = REFINE.default,
    merge_distance: float | None = MERGE_DISTANCE.default,
    min_cells: int = 3,
    max_line_width: int = MAX_LINE_WIDTH.default,
    max_shift: float = 2.0,
    polish: bool = POLISH.default,
    free_edges: bool = False,
    arcs: bool = False,
) -> JunctionGraph:
    """Junction graph of one 2-D label frame.

    Parameters
    ----------
    frame : (H, W) array of int (or bool, or integer-valued float)
        Cell labels ``> 0``; ``0`` is background or a boundary line between cells. Label ids
        need not be consecutive (uint32 and int64 ids are fine).
    refine : bool
        Move vertices to the least-squares intersection of lines fitted to the boundary
        pixels of their edges (sub-pixel accuracy; see module docstring, step 5).
    merge_distance : float or None
        Edges whose chord is no longer than this, in pixels, are contracted and their end
        vertices merged (4-fold vertices, vertex clusters). The chord is measured after
        refinement when ``refine`` is on. ``None``: 0.5 px with refinement (a pixelated 4-fold
        vertex, two 3-label corners one crack apart, refines to nearly one point, while a true
        1-px edge keeps its length), 1 px without (every one-crack edge is contracted).
        ``0`` merges only coincident vertices.
    min_cells : int
        Frames with fewer distinct cells give an empty graph and a ``message``.
    max_line_width : int
        Widest 0-valued boundary line, in pixels (w). A 0-pixel is background when it lies in
        a (2w + 1) x (2w + 1) square of 0-pixels (the opening of the 0-set); so 0-regions
        narrower than 2w + 1 px everywhere count as lines. The margin is needed because the
        junction of three w-px lines is wider than w.
    max_shift : float
        Largest accepted refinement move of a vertex, in pixels.
    polish : bool
        After refinement, fit the vertices jointly so that every edge's boundary samples lie
        as close as possible to the straight chord between its two vertices (a few
        Gauss-Seidel sweeps of Gauss-Newton steps). About 3 % smaller length errors and a
        closer C(l) on Voronoi tessellations for roughly 50 % more time; off by default.
        It assumes straight edges: on curved junctions it moves vertices off them.
    free_edges : bool
        A colony's free edge: the boundaries between a cell and the background (the
        0-pixels that are not boundary lines: the medium around a colony, or a hole) are
        traced as junctions with ``edge_cells`` ``(0, c)`` (flagged ``background``), and
        their vertices are not flagged ``vertex_background``, so that force inference
        balances them with one tension per free-edge junction (all background is one
        medium, one pressure). Vertices on the image border stay unbalanced. By default
        those boundaries are not junctions and their vertices are flagged.
    arcs : bool
        Decide each junction's shape by :func:`fit_arc` on its crack midpoints between its
        final vertices (a circular arc where the evidence test keeps it, with the arc's end
        tangents; the chord otherwise) instead of the end-corner test of refinement
        (``curved`` and ``end_tangents`` replaced; needs ``refine``). The vertices of curved
        junctions are first moved to where the circles (and lines) fitted to the
        boundaries of their junctions meet (median error 0.23-0.24 px against 0.37-0.40 px
        from refinement on curved colonies at 50 px per cell).

    Returns
    -------
    JunctionGraph

    Raises
    ------
    ValueError
        A 3-D array ("use edge_table for movies"), negative labels, NaN, non-integer floats,
        or invalid parameters.

    Examples
    --------
    The first frame of the sample movie, 121 cells of a rendered simulation:

    >>> from tissuestress.io import read_frames
    >>> g = extract(read_frames("sample_data/movie.tif")[0])
    >>> g.n_cells, g.n_edges, int(g.interior.sum())
    (121, 381, 328)
    >>> int(g.vertex_degree.sum()) == 2 * g.n_edges  # every edge has two end vertices
    True
    """
    lab, lo, hi = _as_label_frame(frame)
    _check_extract_arguments(merge_distance, max_line_width, max_shift)
    n_cells = count_cells(lab, lo, hi)
    if n_cells == 0:
        return _empty_graph(0, "no cells: every pixel is 0")
    if n_cells < min_cells:
        return _empty_graph(n_cells, f"{n_cells} cell(s), fewer than min_cells={min_cells}")

    n_line = n_bg = 0
    if lo == 0:
        lab, n_line, n_bg = K.fill_lines(lab, int(max_line_width))
        n_line, n_bg = int(n_line), int(n_bg)
    medium = 0
    if free_edges and n_bg:  # the background as one more cell while tracing
        medium = int(hi) + 1
        if medium > np.iinfo(lab.dtype).max:  # 2**31 - 1 in use: int32 would wrap it
            lab = lab.astype(np.int64)
        lab = np.where(lab == 0, medium, lab)
    gi, gj, _nlab, flags = K.find_corners(lab)
    if gi.size == 0:
        return _empty_graph(n_cells, "no vertex: no pixel corner where three labels meet",
                            n_line, n_bg)
    raw = np.column_stack([gj - 0.5, 0.5 - gi]).astype(np.float64)
    tr = _trace(lab, gi, gj, raw, refine, polish or (arcs and refine))
    if merge_distance is None:
        merge_distance = 0.5 if refine else 1.0
    pos, vb, vg, n_merged = _merge_vertices(raw, flags, tr, refine, merge_distance, max_shift)
    if tr.e.shape[0] == 0:
        return _empty_graph(n_cells, "no cell-cell edge between two vertices", n_line, n_bg)
    if medium:
        tr.ecell = np.sort(np.where(tr.ecell == medium, 0, tr.ecell), axis=1)
    g = _assemble(lab, pos, vb, vg, tr, refine, polish, max_shift, n_cells, n_merged,
                  n_line, n_bg)
    return _label_arcs(g, tr, max_shift) if arcs and refine else g


def _label_arcs(g: JunctionGraph, tr: _Traced, max_shift: float = 2.0,
                rounds: int = 2) -> JunctionGraph:
    """``g`` with every junction's shape from :func:`fit_arc` on its crack midpoints, and
    the vertices of curved junctions moved to where the fitted boundaries meet.

    Refinement's lines (whole-edge lines for junctions that pass its end-corner test,
    10-crack end windows otherwise) put a vertex between curved junctions 0.3-0.4 px off
    (known-tension curved colonies). Here each junction offers its vertices a model of its
    whole boundary: the circle fitted freely to its crack midpoints where :func:`fit_arc`
    keeps an arc or the circle beats the line by ``_MEET_BAR``, else its
    total-least-squares line. A vertex with such a curved junction moves to the point
    nearest to its junctions' models (least squares, weighted by samples; border vertices
    and moves above ``max_shift`` px are not taken), and the arcs are fitted again through
    the new vertices, ``rounds`` times in all. Vertices of straight junctions only keep
    refinement's position.
    """
    ne = g.n_edges
    pts = [tr.mids[tr.coff[i]:tr.coff[i + 1]] for i in tr.eidx]
    pos = np.array(g.vertices, np.float64)
    fixed = np.asarray(g.vertex_border, bool)
    models = [_boundary_model(p) for p in pts]
    for _ in range(rounds):
        curved = np.array([fit_arc(pts[k], pos[g.edges[k, 0]], pos[g.edges[k, 1]],
                                   noise_scaled=True)[2] for k in range(ne)], bool)
        pos = _meet(pos, g.edges, models, curved, fixed, max_shift)
    tang = np.zeros((ne, 2, 2))
    for k in range(ne):
        _, tang[k], curved[k], _ = fit_arc(pts[k], pos[g.edges[k, 0]], pos[g.edges[k, 1]],
                                           noise_scaled=True)
    return replace(g, vertices=pos, curved=curved, end_tangents=tang)


#: Evidence bar of a circle over a line for moving a vertex (drop of the squared residual
#: over n + 2 samples): a quarter of :func:`fit_arc`'s, because a circle that is nearly the
#: line costs little there while a missed curvature puts the line 2/3 of the sagitta off
#: the vertex. On 150-cell curved colonies at 25 px per cell, r = 0.854 / 0.828 (two seeds)
#: with fit_arc's bar, 0.877 / 0.865 with this one; straight colonies are unchanged.
_MEET_BAR = 1.0 / 16.0


#: Variance (px^2) of the position of a digitised boundary about the true one (uniform
#: quantisation over one pixel): the scale the evidence bars were set against.
_DIGITISATION_VAR = 1.0 / 12.0


def _noise_factor(rss, dof):
    """How much noisier than digitisation the residual ``rss`` with ``dof`` degrees of
    freedom is (at least 1): jittered boundaries raise the evidence bars with it."""
    return max(1.0, rss / max(dof, 1) / _DIGITISATION_VAR)


def _boundary_model(p):
    """(normal, offset, centre, radius, n, evident) of the samples ``p`` (n, 2): the
    total-least-squares line, the least-squares circle (algebraic fit, then Gauss-Newton on
    the distances; centre None when there is none) and whether the circle beats the line by
    ``_MEET_BAR * (n + 2)`` px^2."""
    n = p.shape[0]
    if n < 3:
        return None
    m = p.mean(axis=0)
    q = p - m
    w, v = np.linalg.eigh(q.T @ q)
    normal = v[:, 0]
    a = np.column_stack([q, np.ones(n)])
    sol, *_ = np.linalg.lstsq(a, -(q * q).sum(axis=1), rcond=None)
    c = -0.5 * sol[:2]
    rad2 = c @ c - sol[2]
    if not rad2 > 0:
        return normal, float(normal @ m), None, np.inf, n, False
    R = float(np.sqrt(rad2))
    for _ in range(5):  # geometric fit: residuals |p - c| - R
        d = q - c
        dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)
        jac = np.column_stack([-d / dist[:, None], -np.ones(n)])
        step = np.linalg.lstsq(jac, R - dist, rcond=None)[0]
        c, R = c + step[:2], R + float(step[2])
    rss_line = float(w[0])
    rss_circle = float(np.sum((np.hypot(*(q - c).T) - R) ** 2))
    evident = bool(rss_line - rss_circle > _MEET_BAR * (n + 2) * _noise_factor(rss_circle, n - 3))
    return normal, float(normal @ m), c + m, R, n, evident


def _meet(pos, edges, models, curved, fixed, max_shift, reg=0.1, iters=4):
    """Move every vertex with a curved junction (``curved`` or an evident circle) to the
    least-squares meeting point of its junctions' boundary models (circles for curved
    junctions, lines for the others)."""
    out = pos.copy()
    inc = [[] for _ in range(pos.shape[0])]
    for k, (a, b) in enumerate(edges):
        inc[a].append(k)
        inc[b].append(k)
    curved = curved | np.array([m is not None and m[5] for m in models])
    for v in np.flatnonzero(np.bincount(edges[curved].ravel(), minlength=pos.shape[0])):
        ks = [k for k in inc[v] if models[k] is not None]
        if fixed[v] or len(ks) < 2:
            continue
        p = pos[v].copy()
        for _ in range(iters):
            rows, res, wts = [], [], []
            for k in ks:
                normal, off, c, R, n, _ev = models[k]
                if curved[k] and c is not None and np.isfinite(R):
                    d = p - c
                    dist = float(np.hypot(*d))
                    rows.append(d / dist)
                    res.append(dist - abs(R))
                else:
                    rows.append(normal)
                    res.append(float(normal @ p) - off)
                wts.append(n)
            jac, r, w = np.array(rows), np.array(res), np.array(wts, float)
            h = (jac * w[:, None]).T @ jac + reg * np.eye(2)
            grad = (jac * w[:, None]).T @ r + reg * (p - pos[v])
            p = p - np.linalg.solve(h, grad)
        if np.hypot(*(p - pos[v])) <= max_shift and np.isfinite(p).all():
            out[v] = p
    return out


def _check_extract_arguments(merge_distance, max_line_width, max_shift) -> None:
    """Raise ValueError, naming the argument, for a value :func:`extract` cannot use."""
    if merge_distance is not None and not (np.isfinite(merge_distance) and merge_distance >= 0):
        raise ValueError(f"merge_distance must be a finite number >= 0, got {merge_distance}")
    if int(max_line_width) != max_line_width or max_line_width < 0:
        raise ValueError(f"max_line_width must be an integer >= 0, got {max_line_width}")
    if not max_shift > 0:
        raise ValueError(f"max_shift must be > 0, got {max_shift}")


@dataclass(eq=False)
class _Traced:
    """The traced edges of one frame while :func:`extract` refines, merges and renumbers.

    ``e`` (E, 2) vertex ids, ``ecell`` (E, 2) cell labels, ``nsteps`` / ``nturns`` (E,) cracks
    and turns along the path, ``eidx`` (E,) row of each edge in the kernel's output (for its
    crack midpoints ``mids`` with offsets ``coff``), ``lines`` / ``ends`` the boundary lines
    and end directions of :func:`_edge_lines` (None without refinement).
    """

    e: np.ndarray
    ecell: np.ndarray
    nsteps: np.ndarray
    nturns: np.ndarray
    eidx: np.ndarray
    coff: np.ndarray
    mids: np.ndarray
    lines: tuple | None
    ends: tuple | None

    def keep(self, mask: np.ndarray) -> None:
        """Keep the edges where ``mask`` (E,) is True."""
        self.e, self.ecell = self.e[mask], self.ecell[mask]
        self.nsteps, self.nturns, self.eidx = self.nsteps[mask], self.nturns[mask], self.eidx[mask]
        if self.lines is not None:
            self.lines = tuple(x[mask] for x in self.lines)
            self.ends = tuple(x[mask] for x in self.ends)


def _trace(lab, gi, gj, raw, refine: bool, want_mids: bool) -> _Traced:
    """Trace the edges between the corners ``(gi, gj)`` (raw positions ``raw`` (V, 2), px),
    with their crack midpoints if ``refine and want_mids``."""
    ev, ecell, nsteps, nturns, sums, coff, mids, head, tail = K.trace_edges(
        lab, gi, gj, bool(refine and want_mids), _END_WINDOW)
    lines = ends = None
    if refine:
        lines, ends = _edge_lines(nsteps, sums, head, tail, raw[ev[:, 0]], raw[ev[:, 1]])
    tr = _Traced(ev, ecell, nsteps, nturns, np.arange(ev.shape[0]), coff, mids, lines, ends)
    tr.keep(ev[:, 0] != ev[:, 1])  # a boundary path from a vertex back to itself is no edge
    return tr


def _merge_vertices(raw, flags, tr: _Traced, refine: bool, merge_distance: float,
                    max_shift: float):
    """Refine, merge the vertices joined by edges no longer than ``merge_distance`` (px),
    refine the merged ones and drop the vertices without an edge; renumbers ``tr.e``.

    Returns the (V, 2) positions, the (V,) border and background flags and ``n_merged``.
    """
    on_border = (flags & 1) > 0  # corners on the image border stay there
    pos1 = _refine(raw, tr.e, tr.lines, max_shift, on_border) if refine else raw
    d = pos1[tr.e[:, 1]] - pos1[tr.e[:, 0]]
    short = np.hypot(d[:, 0], d[:, 1]) <= merge_distance
    nv_raw = raw.shape[0]
    comp = components(nv_raw, tr.e[short, 0], tr.e[short, 1])
    nc = int(comp.max()) + 1
    size = np.bincount(comp, minlength=nc)
    if nc == nv_raw:
        pos = pos1.copy()
    else:
        pos = np.column_stack([
            np.bincount(comp, raw[:, 0], nc), np.bincount(comp, raw[:, 1], nc)
        ]) / size[:, None]
    vb = np.bincount(comp, (flags & 1).astype(float), nc) > 0
    vg = np.bincount(comp, (flags & 2).astype(float), nc) > 0
    tr.e = comp[tr.e]
    tr.keep(tr.e[:, 0] != tr.e[:, 1])
    if refine and nc < nv_raw:
        pos = _refine(pos, tr.e, tr.lines, max_shift, vb)
    # drop vertices without any cell-cell edge and renumber
    used = np.zeros(nc, dtype=bool)
    used[tr.e.ravel()] = True
    n_merged = int(((size >= 2) & used).sum())
    tr.e = (np.cumsum(used) - 1)[tr.e]
    return pos[used], vb[used], vg[used], n_merged


def _assemble(lab, pos, vb, vg, tr: _Traced, refine: bool, polish: bool, max_shift: float,
              n_cells: int, n_merged: int, n_line: int, n_bg: int) -> JunctionGraph:
    """The JunctionGraph of the merged vertices ``pos`` (V, 2) and edges ``tr`` (polished,
    clipped to the image, with flags, contour lengths and end tangents)."""
    e = tr.e
    swap = e[:, 0] > e[:, 1]
    e[swap] = e[swap][:, ::-1]
    if refine:
        curved, t0, t1 = tr.ends
        t0, t1 = np.where(swap[:, None], t1, t0), np.where(swap[:, None], t0, t1)
    degree = np.bincount(e.ravel(), minlength=pos.shape[0]).astype(np.int64)
    if refine and polish:
        pos = _polish(pos, e, tr.eidx, tr.coff, tr.mids, max_shift, vb)
    if refine:  # a refined vertex never leaves the image rectangle
        h, w = lab.shape
        pos[:, 0] = np.clip(pos[:, 0], -0.5, w - 0.5)
        pos[:, 1] = np.clip(pos[:, 1], -(h - 0.5), 0.5)

    border = vb[e[:, 0]] | vb[e[:, 1]]
    background = vg[e[:, 0]] | vg[e[:, 1]] | (tr.ecell[:, 0] == 0)  # 0: a free edge's medium
    contour = (tr.nsteps - tr.nturns * (1.0 - np.sqrt(0.5))) / _CONTOUR_BIAS
    tangents = None
    if refine:  # straight edges: the chord of the final vertices
        chord = pos[e[:, 1]] - pos[e[:, 0]]
        chord = chord / np.maximum(np.hypot(chord[:, 0], chord[:, 1]), 1e-300)[:, None]
        t0 = np.where(curved[:, None], t0, chord)
        t1 = np.where(curved[:, None], t1, -chord)
        tangents = np.ascontiguousarray(np.stack([t0, t1], axis=1))
    return JunctionGraph(
        vertices=pos, vertex_degree=degree, vertex_border=vb, vertex_background=vg,
        edges=np.ascontiguousarray(e, dtype=np.int64), edge_cells=tr.ecell, border=border,
        background=background, interior=~(border | background), contour_length=contour,
        n_cells=n_cells, n_merged=n_merged, n_line_pixels=n_line, n_background_pixels=n_bg,
        refined=bool(refine), message="", curved=curved if refine else None,
        end_tangents=tangents,
    )


def _polish(pos, e, eidx, coff, mids, max_shift, fixed, sweeps=3):
    """Straight-edge polygon fit of the vertices (see :func:`_graph_kernels.polish_vertices`);
    a vertex that would end further than ``max_shift`` from its start, or is ``fixed``, keeps
    its start."""

    n = coff[eidx + 1] - coff[eidx]
    new_off = np.zeros(len(eidx) + 1, dtype=np.int64)
    np.cumsum(n, out=new_off[1:])
    take = np.repeat(coff[eidx] - new_off[:-1], n) + np.arange(new_off[-1])
    m = np.ascontiguousarray(mids[take])
    inc = np.concatenate([e[:, 0], e[:, 1]])
    order = np.argsort(inc, kind="stable")
    vedge = (order % len(e)).astype(np.int64)
    voff = np.zeros(pos.shape[0] + 1, dtype=np.int64)
    np.cumsum(np.bincount(inc, minlength=pos.shape[0]), out=voff[1:])
    out = K.polish_vertices(np.ascontiguousarray(pos), np.ascontiguousarray(e), new_off, m,
                            voff, vedge, sweeps, 0.1, 0.5)
    moved = (np.hypot(*(out - pos).T) > max_shift) | fixed
    out[moved] = pos[moved]
    return out


#: Cracks at each end of an edge used for the local boundary direction of a curved edge.
_END_WINDOW = 10
#: An edge is treated as curved when its least-squares line passes further than this (px) from
#: one of its two end corners: a straight digitised edge, even a ragged one from a filled
#: boundary line, keeps its ends within about 0.7 px of its line; an arc of sagitta s puts
#: them about 2 s / 3 away.
_STRAIGHT_END = 1.0


def _tls(s, n, ref):
    """Total-least-squares line of sums ``s`` (E, 5) of ``n`` points relative to ``ref``.

    Returns unit normals (E, 2), offsets (E,) with ``normal . p = offset`` on the line, and
    the mean squared distance of the points to the line (the minor eigenvalue)."""
    n = np.maximum(n, 1).astype(np.float64)
    mx = s[:, 0] / n
    my = s[:, 1] / n
    cxx = s[:, 2] / n - mx * mx
    cxy = s[:, 3] / n - mx * my
    cyy = s[:, 4] / n - my * my
    theta = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)  # direction of the major axis
    normal = np.column_stack([-np.sin(theta), np.cos(theta)])
    offset = normal[:, 0] * (ref[:, 0] + mx) + normal[:, 1] * (ref[:, 1] + my)
    lam = 0.5 * (cxx + cyy) - np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
    return normal, offset, np.maximum(lam, 0.0)


def _edge_lines(nsteps, sums, head, tail, ref, end, min_samples=3):
    """The boundary line each edge offers to its start and to its end vertex, and its end
    directions (one set of line fits for both).

    A straight edge (its least-squares line passes within ``_STRAIGHT_END`` of both end
    corners ``ref`` and ``end``) offers its whole-edge line to both ends, weighted by its
    number of samples; a curved edge offers, at each end, the line through its
    ``_END_WINDOW`` cracks nearest to that end (the local tangent). Lines from fewer than
    ``min_samples`` cracks get weight 0.

    Returns
    -------
    lines : tuple
        ``(normal0, offset0, weight0, normal1, offset1, weight1)`` for the start / end vertex.
    ends : tuple
        ``(curved, t0, t1)``: (E,) bool, the edge is not straight and its end windows hold at
        least ``min_samples`` cracks; and (E, 2) unit directions of the end-window lines at
        the start / end vertex, each oriented from that vertex towards the centroid of those
        cracks (into the edge). The directions are only meaningful where ``curved``.
    """
    n_all, c_all, _ = _tls(sums, nsteps, ref)
    k = np.minimum(nsteps, _END_WINDOW)
    n_h, c_h, _ = _tls(head, k, ref)
    n_t, c_t, _ = _tls(tail, k, ref)
    d0 = np.abs(np.sum(n_all * ref, axis=1) - c_all)
    d1 = np.abs(np.sum(n_all * end, axis=1) - c_all)
    straight = (d0 <= _STRAIGHT_END) & (d1 <= _STRAIGHT_END)
    w_all = nsteps * (nsteps >= min_samples)
    w_end = k * (k >= min_samples)
    n0 = np.where(straight[:, None], n_all, n_h)
    c0 = np.where(straight, c_all, c_h)
    n1 = np.where(straight[:, None], n_all, n_t)
    c1 = np.where(straight, c_all, c_t)
    w = np.where(straight, w_all, w_end).astype(np.float64)

    curved = ~straight & (k >= min_samples)
    kk = np.maximum(k, 1).astype(np.float64)[:, None]
    out = []
    for nrm, win, vert in ((n_h, head, ref), (n_t, tail, end)):
        t = np.column_stack([nrm[:, 1], -nrm[:, 0]])  # along the fitted line
        towards = ref + win[:, :2] / kk - vert  # vertex -> centroid of the end window
        sgn = np.where(np.sum(t * towards, axis=1) < 0, -1.0, 1.0)
        out.append(t * sgn[:, None])
    return (n0, c0, w, n1, c1, w), (curved, out[0], out[1])


def _refine(pos, e, lines, max_shift, fixed, reg=0.1):
    """Least-squares intersection of the incident edge lines at every vertex.

    Minimises ``sum_k w_k (n_k . p - c_k)^2 + reg |p - p_corner|^2`` over the lines that the
    incident edges offer to this vertex (see :func:`_edge_lines`), ``w_k`` their numbers of
    boundary samples (the variance of a fitted line's position at its end falls like
    1 / samples). Vertices with fewer than two lines, ``fixed`` ones (on the image border) and
    moves longer than ``max_shift`` keep their position.
    """
    n0, c0, w0, n1, c1, w1 = lines
    nv = pos.shape[0]
    a = np.concatenate([e[:, 0], e[:, 1]])
    ww = np.concatenate([w0, w1])
    nx = np.concatenate([n0[:, 0], n1[:, 0]])
    ny = np.concatenate([n0[:, 1], n1[:, 1]])
    c = np.concatenate([c0, c1])
    axx = np.bincount(a, ww * nx * nx, nv) + reg
    axy = np.bincount(a, ww * nx * ny, nv)
    ayy = np.bincount(a, ww * ny * ny, nv) + reg
    bx = np.bincount(a, ww * nx * c, nv) + reg * pos[:, 0]
    by = np.bincount(a, ww * ny * c, nv) + reg * pos[:, 1]
    nlines = np.bincount(a, (ww > 0).astype(float), nv)
    det = axx * ayy - axy * axy
    with np.errstate(divide="ignore", invalid="ignore"):
        px = (ayy * bx - axy * by) / det
        py = (axx * by - axy * bx) / det
    shift = np.hypot(px - pos[:, 0], py - pos[:, 1])
    good = (nlines >= 2) & np.isfinite(px) & np.isfinite(py) & (shift <= max_shift) & ~fixed
    out = pos.copy()
    out[good, 0] = px[good]
    out[good, 1] = py[good]
    return out


# ----------------------------------------------------------------------------- tables


def _check_pixel_size(pixel_size) -> None:
    """Refuse a pixel size that would write zero, NaN, infinite or mirrored lengths."""
    ok = isinstance(pixel_size, (int, float, np.integer, np.floating)) and not isinstance(
        pixel_size, bool)
    if not (ok and np.isfinite(pixel_size) and pixel_size > 0):
        raise ValueError(f"pixel_size must be a finite number > 0, got {pixel_size!r}")


def to_table(graph: JunctionGraph, frame: int = 0, pixel_size: float = 1.0):
    """Edge-table rows (docs/data_model.md) of one graph.

    Parameters
    ----------
    graph : JunctionGraph
    frame : int
        Value of the ``frame`` column.
    pixel_size : float
        Physical size of a pixel; coordinates, ``length`` and ``contour_length`` are
        multiplied by it.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`TABLE_COLUMNS`: ``frame, cell_i, cell_j, x0, y0, x1, y1, length,
        angle, interior, border, background, v0, v1, contour_length``.
    """

    _check_pixel_size(pixel_size)
    v = graph.vertices * pixel_size
    e = graph.edges
    p0 = v[e[:, 0]]
    p1 = v[e[:, 1]]
    dx = p1[:, 0] - p0[:, 0]
    dy = p1[:, 1] - p0[:, 1]
    n = e.shape[0]
    return pd.DataFrame({
        "frame": np.full(n, frame, dtype=np.int64),
        "cell_i": graph.edge_cells[:, 0].astype(np.int64),
        "cell_j": graph.edge_cells[:, 1].astype(np.int64),
        "x0": p0[:, 0], "y0": p0[:, 1], "x1": p1[:, 0], "y1": p1[:, 1],
        "length": np.hypot(dx, dy),
        "angle": _angle_deg(dx, dy),
        "interior": graph.interior.astype(bool),
        "border": graph.border.astype(bool),
        "background": graph.background.astype(bool),
        "v0": e[:, 0].astype(np.int64), "v1": e[:, 1].astype(np.int64),
        "contour_length": graph.contour_length * pixel_size,
    }, columns=list(TABLE_COLUMNS))


def frame_sequence(frames):
    if isinstance(frames, Sequence):  # lists, tuples, lazy movies (io.Movie): frame by frame
        return frames
    arr = np.asarray(frames)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3:
        raise ValueError(
            f"edge_table expects a (T, H, W) movie or one (H, W) frame, got shape {arr.shape}"
        )
    return arr


def iter_graphs(frames, *, refine: bool = REFINE.default, progress: bool = False, which=None,
                **extract_kwargs):
    """Junction graphs of a movie, one frame at a time: yields ``(t, JunctionGraph)``.

    Parameters
    ----------
    frames : (T, H, W) or (H, W) array, or a sequence of 2-D frames
        Label frames; a sequence is read one frame at a time (frames can be lazy).
    refine : bool
        Sub-pixel vertex refinement (see :func:`extract`).
    progress : bool
        Show a progress bar over frames (at most one line every 10 s off a terminal).
    which : sequence of int, optional
        Only these frame indices, in this order (default: all).
    **extract_kwargs
        Passed to :func:`extract`.

    Yields
    ------
    t : int
        Frame index.
    graph : JunctionGraph
    """
    seq = frame_sequence(frames)
    order = list(range(len(seq))) if which is None else [int(t) for t in which]
    bad = [t for t in order if not 0 <= t < len(seq)]
    if bad:
        raise ValueError(f"frame index {bad[0]} out of range: the movie has {len(seq)} frames")
    if not progress or not order:
        for t in order:
            yield t, extract(seq[t], refine=refine, **extract_kwargs)
        return

    if will_compile(K.find_corners, K.trace_paths):
        print("tissuestress: compiling the junction-graph kernels (first run after "
              "installation only; a few seconds)", file=sys.stderr)
    # the first frame (which may compile) runs before the bar starts, so its ETA is honest
    first = extract(seq[order[0]], refine=refine, **extract_kwargs)
    bar = progress_bar(order[1:], desc="junction graph", unit="frame", initial=1,
                       total=len(order))
    yield order[0], first
    for t in bar:
        yield t, extract(seq[t], refine=refine, **extract_kwargs)


def edge_table(
    frames,
    *,
    pixel_size: float = 1.0,
    refine: bool = REFINE.default,
    progress: bool = False,
    on_frame=None,
    **extract_kwargs,
):
    """Edge table of a label movie: one row per edge per frame.

    Parameters
    ----------
    frames : (T, H, W) or (H, W) array, or a sequence of 2-D frames
        Label frames (a 2-D array is one frame, T = 1).
    pixel_size : float
        Physical size of a pixel (e.g. micrometres); coordinates and lengths are multiplied by
        it. Default 1: pixels.
    refine : bool
        Sub-pixel vertex refinement (see :func:`extract`).
    progress : bool
        Show a tqdm progress bar over frames (on a terminal; elsewhere, e.g. a log file, at
        most one line every 10 s).
    on_frame : callable, optional
        Called as ``on_frame(t, graph)`` with each frame's :class:`JunctionGraph` right after
        it is extracted, in frame order (progress in a GUI, per-frame analyses that need the
        graph itself; see :mod:`tissuestress.workflow.pipeline`).
    **extract_kwargs
        Passed to :func:`extract` (``merge_distance``, ``min_cells``, ``max_line_width``,
        ``max_shift``, ``polish``).

    Returns
    -------
    pandas.DataFrame
        Columns ``frame, cell_i, cell_j, x0, y0, x1, y1, length, angle, interior, border,
        background, v0, v1, contour_length`` (docs/data_model.md). Frames whose graph is empty
        contribute no rows and a ``UserWarning`` saying why.
    """
    _check_pixel_size(pixel_size)
    parts = []
    for t, g in iter_graphs(frames, refine=refine, progress=progress, **extract_kwargs):
        if on_frame is not None:
            on_frame(t, g)
        if g.n_edges == 0:
            warnings.warn(f"frame {t}: no edges ({g.message})", UserWarning, stacklevel=2)
            continue
        parts.append(to_table(g, frame=t, pixel_size=pixel_size))
    return tables_concat(parts, pixel_size=pixel_size)


def tables_concat(parts, pixel_size: float = 1.0):
    """One edge table from per-frame tables (an empty table with all columns if none)."""

    parts = [p for p in parts if len(p)]
    if not parts:
        return to_table(_empty_graph(0, ""), frame=0, pixel_size=pixel_size)
    return pd.concat(parts, ignore_index=True)


# ----------------------------------------------------------------------------- skeletons

#: 8-neighbour offsets (dr, dc) in circular order (N, NE, E, SE, S, SW, W, NW).
_RING = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))


@dataclass(frozen=True, eq=False)
class SkeletonTrace:
    """The lines of a 1-px skeleton as a graph of pixels (:func:`trace_skeleton`).

    Attributes
    ----------
    nodes : (V, 2) int64
        ``(row, col)`` of every vertex pixel: a line pixel of crossing number >= 3 (three or
        more separate runs of line pixels around it) or a line end on the image border.
    edges : (E, 2) int64
        End nodes of each junction (``v0 < v1``).
    paths : tuple of (n_k, 2) int64 arrays
        The line pixels of each junction from ``nodes[edges[k, 0]]`` to
        ``nodes[edges[k, 1]]``, ends included (8-connected steps).
    edge_cells : (E, 2) int64
        Labels of the cells on its two sides (``labels``), smaller first.
    labels : (H, W) int32
        Cells (:func:`tissuestress.io.skeleton_to_labels`), 0 on lines and outside.
    node_border, node_background : (V,) bool
        The node is on the image border / next to the outside (label 0 off the lines).
    n_pruned : int
        Spurs removed (line ends inside the image) and junctions whose two sides could not
        be told apart.
    """

    nodes: np.ndarray
    edges: np.ndarray
    paths: tuple
    edge_cells: np.ndarray
    labels: np.ndarray
    node_border: np.ndarray
    node_background: np.ndarray
    n_pruned: int


def _ring_stack(sk):
    p = np.pad(sk, 1)
    h, w = sk.shape
    return np.stack([p[1 + dr:1 + dr + h, 1 + dc:1 + dc + w] for dr, dc in _RING])


def _walk(start, first, sk, is_node, shape):
    """Follow line pixels from node ``start`` through ``first`` to the next node."""
    path = [start, first]
    seen = {start, first}
    cur, prev = first, start
    h, w = shape
    while not is_node[cur]:
        cand = []
        for dr, dc in _RING:
            q = (cur[0] + dr, cur[1] + dc)
            if 0 <= q[0] < h and 0 <= q[1] < w and sk[q] and q not in seen:
                cand.append(q)
        if not cand:
            return None  # a loop or a dead end without a node
        nodes = [q for q in cand if is_node[q]]
        if nodes:
            nxt = min(nodes, key=lambda q: abs(q[0] - cur[0]) + abs(q[1] - cur[1]))
        else:
            far = [q for q in cand if max(abs(q[0] - prev[0]), abs(q[1] - prev[1])) > 1]
            pool = far or cand
            nxt = min(pool, key=lambda q: abs(q[0] - cur[0]) + abs(q[1] - cur[1]))
        path.append(nxt)
        seen.add(nxt)
        prev, cur = cur, nxt
    return path


def _sides(path, labels):
    """Majority label on the left and on the right of a pixel path (y up), -1 if none."""
    p = np.asarray(path)
    h, w = labels.shape
    votes = ({}, {})
    n = len(p)
    idx = range(n) if n <= 3 else range(1, n - 1)
    for k in idx:
        t = p[min(k + 1, n - 1)] - p[max(k - 1, 0)]
        tx, ty = t[1], -t[0]
        for dr, dc in _RING[::2]:
            r, c = p[k, 0] + dr, p[k, 1] + dc
            if not (0 <= r < h and 0 <= c < w):
                continue
            lab = int(labels[r, c])
            cr = tx * (-dr) - ty * dc
            if cr == 0:
                continue
            side = votes[0] if cr > 0 else votes[1]
            side[lab] = side.get(lab, 0) + 1
    out = []
    for v in votes:
        v = {k: c for k, c in v.items() if k > 0} or v
        out.append(max(v, key=v.get) if v else -1)
    return out


def trace_skeleton(skeleton, *, free_edges: bool = False) -> SkeletonTrace:
    """Vertices and junctions of a 1-px skeleton where the image puts them.

    Vertices are the line pixels of crossing number >= 3 (the published force inference's
    vertex rule; two adjacent such pixels are two vertices joined by a 1-px junction) and
    line ends on the image border; junctions are traced along the line pixels between them.
    Spurs (line ends inside the image) are removed, a vertex left with two junctions joins
    them. The cells on the two sides of each junction come from the 4-connected regions
    between the lines.

    Parameters
    ----------
    skeleton : (H, W) array
        Non-zero on junction lines (1 px wide, 8-connected).
    free_edges : bool
        Keep the junctions between a cell and the outside (label 0, the medium around a
        colony) as junctions with ``edge_cells`` ``(0, c)``; by default they are dropped.

    Returns
    -------
    SkeletonTrace
    """
    sk = np.asarray(skeleton) != 0
    if sk.ndim != 2:
        raise ValueError(f"trace_skeleton expects one 2-D frame, got shape {sk.shape}")
    labels = skeleton_to_labels(sk)
    ring = _ring_stack(sk)
    cn = np.sum(~ring & np.roll(ring, -1, axis=0), axis=0)
    nb = ring.sum(axis=0)
    h, w = sk.shape
    edge_px = np.zeros_like(sk)
    edge_px[[0, -1], :] = True
    edge_px[:, [0, -1]] = True
    is_node = sk & ((cn >= 3) | ((nb <= 1) & edge_px))
    spur = sk & (nb <= 1) & ~edge_px
    is_node |= spur
    rc = np.argwhere(is_node)
    index = {tuple(p): i for i, p in enumerate(rc)}
    done = set()
    edges, paths = [], []
    for i, p in enumerate(map(tuple, rc)):
        for dr, dc in _RING:
            q = (p[0] + dr, p[1] + dc)
            if not (0 <= q[0] < h and 0 <= q[1] < w and sk[q]) or (p, q) in done:
                continue
            path = _walk(p, q, sk, is_node, (h, w))
            if path is None:
                continue
            done.add((p, q))
            done.add((path[-1], path[-2]))
            j = index[path[-1]]
            if j == i:
                continue
            edges.append((i, j))
            paths.append(path)
    return _finish_trace(rc, edges, paths, labels, sk, spur, edge_px, free_edges)


def _finish_trace(rc, edges, paths, labels, sk, spur, edge_px, free_edges=False):
    """Drop spurs, join vertices left with two junctions, find the cells of each side."""
    nv = rc.shape[0]
    alive = [True] * len(edges)
    is_spur = spur[rc[:, 0], rc[:, 1]] if nv else np.zeros(0, bool)
    n_pruned = 0
    for k, (a, b) in enumerate(edges):
        if is_spur[a] or is_spur[b]:
            alive[k] = False
            n_pruned += 1
    edges, paths = _join_degree_two(nv, [e for e, a in zip(edges, alive, strict=True) if a],
                                    [p for p, a in zip(paths, alive, strict=True) if a])
    cells, keep = [], []
    for k, path in enumerate(paths):
        left, right = _sides(path, labels)
        low = -1 if free_edges else 0  # 0: the outside (a cell only as the medium)
        if left == right or left <= low or right <= low:
            n_pruned += 1
            continue
        keep.append(k)
        cells.append(sorted((left, right)))
    edges = [edges[k] for k in keep]
    paths = [paths[k] for k in keep]
    used = np.unique(np.asarray(edges, np.int64).reshape(-1))
    remap = np.full(nv, -1, np.int64)
    remap[used] = np.arange(used.size)
    e = remap[np.asarray(edges, np.int64).reshape(-1, 2)]
    flip = e[:, 0] > e[:, 1]
    e[flip] = e[flip][:, ::-1]
    paths = tuple(np.asarray(p[::-1] if f else p, np.int64) for p, f in zip(paths, flip, strict=True))
    nodes = rc[used]
    bg = np.zeros(used.size, bool)
    for i, (r, c) in enumerate(nodes):
        win = labels[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
        bg[i] = bool(((win == 0) & ~sk[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]).any())
    return SkeletonTrace(nodes=nodes, edges=e, paths=paths,
                         edge_cells=np.asarray(cells, np.int64).reshape(-1, 2), labels=labels,
                         node_border=edge_px[nodes[:, 0], nodes[:, 1]] if used.size
                         else np.zeros(0, bool), node_background=bg, n_pruned=n_pruned)


def _join_degree_two(nv, edges, paths):
    """Join the two junctions of every vertex with exactly two (after spur removal)."""
    edges = [list(e) for e in edges]
    paths = [list(p) for p in paths]
    while True:
        deg = np.bincount(np.asarray(edges, np.int64).reshape(-1), minlength=nv)
        two = np.flatnonzero(deg == 2)
        if not two.size:
            return [tuple(e) for e in edges], paths
        v = int(two[0])
        k1, k2 = [k for k, e in enumerate(edges) if v in e][:2]
        if k1 == k2 or set(edges[k1]) == set(edges[k2]):
            return [tuple(e) for e in edges], paths  # a closed loop: leave it
        p1 = paths[k1] if edges[k1][1] == v else paths[k1][::-1]
        a = edges[k1][0] if edges[k1][1] == v else edges[k1][1]
        p2 = paths[k2] if edges[k2][0] == v else paths[k2][::-1]
        b = edges[k2][1] if edges[k2][0] == v else edges[k2][0]
        edges[k1] = [a, b]
        paths[k1] = p1 + p2[1:]
        del edges[k2], paths[k2]


def fit_arcs(trace: SkeletonTrace, *, min_pixels: int = 4):
    """Circular arc through the two end vertices of every junction, fitted to its pixels.

    The arc's signed curvature ``kappa`` (centre on the left of the chord v0 -> v1, y up,
    for kappa > 0) minimises the squared distances of the junction's pixel centres to the
    circle through both ends (a parabola start, then Gauss-Newton on the exact distances).
    The arc is kept only where the pixels give evidence for it: the drop ``D`` of the summed
    squared distance from the chord to the arc must exceed what digitisation alone gives a
    straight line. The staircase of a digital line is not independent noise (a plain BIC
    test calls half of all digital straight lines curved), so the null distribution of ``D``
    was simulated on 2,000 digital straight lines of random angle and offset: its 99th
    percentile is about ``n / 4`` px^2 for ``n`` pixels off the ends (19, 40, 72, 141 / 12
    px^2 for n in 4-10, 10-20, 20-40, 40-80), and the test is ``D > (n + 2) / 4``. Arcs
    with a sagitta of 1 px pass it for n >= 9 (90 % of them), of 0.5 px mostly not (the
    digitisation limit).

    Parameters
    ----------
    trace : SkeletonTrace
    min_pixels : int
        Junctions with fewer pixels off their ends stay straight.

    Returns
    -------
    curvature : (E,) float64
        Signed curvature (1/px) of the fitted arc (0 for straight junctions).
    end_tangents : (E, 2, 2) float64
        Unit directions at v0 and v1 pointing into the junction (the arc's tangents; the
        chord for straight junctions).
    curved : (E,) bool
        The arc was kept.
    rms : (E,) float64
        Root-mean-square distance (px) of the pixels to the kept model.
    """
    ne = trace.edges.shape[0]
    kap = np.zeros(ne)
    curved = np.zeros(ne, bool)
    rms = np.zeros(ne)
    tang = np.zeros((ne, 2, 2))
    for k, path in enumerate(trace.paths):
        xy = np.column_stack([path[:, 1], -path[:, 0]]).astype(np.float64)
        kap[k], tang[k], curved[k], rms[k] = fit_arc(xy[1:-1], xy[0], xy[-1],
                                                     min_pixels=min_pixels)
    return kap, tang, curved, rms


def fit_arc(points, a, b, *, min_pixels: int = 4, bar: float = 0.25,
            noise_scaled: bool = False):
    """The circular arc through ``a`` and ``b`` nearest to ``points``, kept by evidence.

    Parameters
    ----------
    points : (n, 2) float64
        Boundary samples between the two ends (pixel centres of a skeleton line, or crack
        midpoints of a label boundary), graph units (px, y up).
    a, b : (2,) float64
        The junction's two end vertices.
    min_pixels : int
        Fewer samples keep the chord.
    bar : float
        The arc is kept when the drop of the summed squared distance from the chord to the
        arc exceeds ``bar * (n + 2)`` px^2 (1/4: :func:`fit_arcs`' test, from simulated
        digital straight lines).
    noise_scaled : bool
        Raise the bar by the arc residual's variance over that of digitisation (1/12 px^2)
        where it is larger (jittered boundaries); off for :func:`fit_arcs`.

    Returns
    -------
    kappa : float
        Signed curvature (1/px; centre on the left of a -> b for > 0), 0 when the chord is
        kept.
    tangents : (2, 2) float64
        Unit directions at ``a`` and at ``b`` pointing into the junction.
    curved : bool
        The arc was kept (``bar``).
    rms : float
        Root-mean-square distance (px) of the samples to the kept model.
    """
    d = np.asarray(b, np.float64) - np.asarray(a, np.float64)
    L = float(np.hypot(*d))
    u = d / max(L, 1e-300)
    nl = np.array([-u[1], u[0]])
    q = np.asarray(points, np.float64).reshape(-1, 2) - 0.5 * (np.asarray(a) + np.asarray(b))
    x, y = q @ u, q @ nl
    rss0 = float(np.sum(y * y))
    kk, rss1 = _arc_curvature(x, y, L) if x.size >= min_pixels and L > 0 else (0.0, rss0)
    n = max(x.size, 1)
    keep = bool(x.size >= min_pixels and L > 0
                and rss0 - rss1 > bar * (n + 2) * (_noise_factor(rss1, n - 1)
                                                    if noise_scaled else 1.0))
    phi = float(np.arcsin(np.clip(kk * L / 2.0, -1.0, 1.0))) if keep else 0.0
    c, s = np.cos(phi), np.sin(phi)
    tang = np.stack([c * u - s * nl,       # R(-phi) u
                     -(c * u + s * nl)])   # R(+phi) (-u)
    return (kk if keep else 0.0), tang, keep, float(np.sqrt((rss1 if keep else rss0) / n))


def _arc_curvature(x, y, L, iters=3):
    """Signed curvature of the circle through (-L/2, 0), (L/2, 0) nearest (least squares of
    the distances) to the points (x, y); returns (kappa, residual sum of squares)."""
    g = 0.5 * (0.25 * L * L - x * x)  # y of the arc ~ -kappa g (centre on the left: y < 0)
    kk = -float(np.sum(y * g) / max(float(np.sum(g * g)), 1e-300))
    lim = 1.999 / L

    def res(kv):
        if abs(kv) < 1e-12:
            return y.copy()
        s = np.sign(kv) * np.sqrt(max(1.0 / kv ** 2 - 0.25 * L * L, 0.0))
        return np.hypot(x, y - s) - 1.0 / abs(kv)

    kk = float(np.clip(kk, -lim, lim))
    for _ in range(iters):
        r = res(kk)
        h = 1e-6 * max(abs(kk), 1.0 / L)
        jac = (res(kk + h) - r) / h
        den = float(jac @ jac)
        if den <= 0:
            break
        kk = float(np.clip(kk - float(jac @ r) / den, -lim, lim))
    r = res(kk)
    return kk, float(r @ r)


def skeleton_graph(skeleton, *, arcs: bool = False, free_edges: bool = False) -> JunctionGraph:
    """The junction graph of a 1-px skeleton with vertices on its branch pixels and junctions
    traced along its lines (:func:`trace_skeleton`), with arcs fitted where the pixels ask for
    them (:func:`fit_arcs`).

    Parameters
    ----------
    skeleton : (H, W) array
        Non-zero on junction lines.
    arcs : bool
        Fit arcs (``curved``, ``end_tangents`` from the arcs); without (the default, as the
        published force inference), every junction is its chord.
    free_edges : bool
        A colony's free edge: junctions between a cell and the outside are kept (cell 0 is
        the medium) and their vertices are not flagged ``vertex_background``, so force
        inference balances them with one tension per boundary junction.

    Returns
    -------
    JunctionGraph
        Vertices at pixel centres (x = column, y = -row); ``contour_length`` the length of
        the traced pixel path (8-connected steps); ``refined`` True when arcs were fitted.
    """
    tr = trace_skeleton(skeleton, free_edges=free_edges)
    sk = np.asarray(skeleton) != 0
    n_cells = int(tr.labels.max())
    if tr.edges.shape[0] == 0:
        return _empty_graph(n_cells, "no junctions traced in the skeleton", int(sk.sum()))
    v = np.column_stack([tr.nodes[:, 1], -tr.nodes[:, 0]]).astype(np.float64)
    e = tr.edges
    deg = np.bincount(e.ravel(), minlength=v.shape[0]).astype(np.int64)
    border = tr.node_border[e].any(axis=1)
    background = tr.node_background[e].any(axis=1) & ~free_edges
    steps = [np.hypot(*np.diff(p, axis=0).T).sum() for p in tr.paths]
    curved = tangents = None
    if arcs:
        _, tangents, curved, _ = fit_arcs(tr)
    return JunctionGraph(
        vertices=v, vertex_degree=deg, vertex_border=tr.node_border,
        vertex_background=tr.node_background & ~free_edges, edges=e,
        edge_cells=tr.edge_cells,
        border=border, background=background, interior=~(border | background),
        contour_length=np.asarray(steps, np.float64), n_cells=n_cells, n_merged=0,
        n_line_pixels=int(sk.sum()), n_background_pixels=int(((tr.labels == 0) & ~sk).sum()),
        refined=bool(arcs), message="", curved=curved, end_tangents=tangents,
    )
