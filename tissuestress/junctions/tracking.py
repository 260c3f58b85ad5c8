r"""Cells followed through a movie: tracking, T1 transitions, divisions and T1 bursts.

:func:`track` gives every cell of a label movie one id for its whole life (per-frame
segmentations whose ids are unrelated between frames are the normal input);
:func:`t1_events` finds T1 transitions (neighbour exchanges) from the junction graphs of the
tracked frames; :func:`divisions` lists cell divisions; :func:`bursts` groups T1s that follow
one another in space and time into events with the columns of the simulator's avalanche table
(:func:`tissuestress.sim.avalanches.find_avalanches`), so the same size statistics run on both.

Tracking (frame ``t - 1`` -> frame ``t``)
-----------------------------------------
1. **Overlap with predicted motion.** Each cell of frame ``t - 1`` is moved by the *local
   drift* of the previous step (the median displacement over itself and its 6 nearest
   neighbours among the cells linked then; zero at the first step; scaled by the frame
   interval across a gap) and its pixels are compared with frame ``t``. Each overlapping pair
   is a candidate link weighted by its intersection over union ``IoU`` *within the common
   field of view* (a cell counts only its pixels that stay inside the image under the move, so
   a cell entering or leaving through the border keeps a high IoU); pairs with
   ``IoU >= min_iou`` are candidates. When this leaves more than half of the interior cells
   without a confident link (``IoU < 1/2``), the whole field may have jumped: the frame pair
   is registered by the peak of the cross-correlation of the two cell-boundary maps
   (:func:`phase_shift`, as :func:`skimage.registration.phase_cross_correlation` without
   normalisation), and if that one shift for all cells
   is under 0.45 median cell diameters and gives more confident links, it replaces the local
   drift. (A tissue is nearly periodic: a shift of about a cell diameter registers it onto
   itself shifted by one cell, hence the limit; a jump by a whole lattice vector cannot be
   told from no motion in the images.)
2. **Assignment, then refinement.** A pair with ``IoU > 1/2`` is linked outright (neither
   cell can have another candidate above 1/2); the other links, maximising the summed IoU
   (each cell linked at most once, or not at all), are chosen by scipy's sparse assignment
   solver (:func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching` on the augmented
   "no-link" problem). The cells without a confident link (``IoU < 0.5``) are then moved by
   the local drift *of this step*, measured on the confident links, and compared again (at
   most two such passes, each visiting only those cells' bounding boxes); the assignment is
   solved again. This follows smooth flows: the affine drift of a sheared simulator box, a
   tissue drifting through the field of view; not the irregular jumps of a system-spanning
   avalanche (docs/tracking.md).
3. **Gap closing.** Cells of frame ``t`` still unlinked are compared in the same way with the
   cells last seen ``2 .. max_gap + 1`` frames earlier that lost their link (a cell merged with
   a neighbour or missed by the segmentation for up to ``max_gap`` frames keeps its id).
4. **Divisions.** A cell ``m`` of frame ``t - 1`` divides when two cells of frame ``t``, each
   unlinked or linked to ``m``, lie mostly inside it (``>= 50 %`` of each one's area overlaps
   the moved ``m``), each covers ``>= 20 %`` of ``m``, together they cover ``>= 60 %`` of ``m``
   and their summed area is 0.6 - 1.6 times ``m``'s. Both daughters get new ids whose
   ``parent`` is ``m``; ``m``'s track ends.
5. **Far moves.** Remaining unlinked cells are linked by centroid distance to the predicted
   position (at most ``max_distance``, default one median cell diameter; area ratio 1/2 to 2),
   again by the assignment solver.
6. Everything else ends a track (the cell left the field of view when it touched the image
   border in its last frame, else it vanished: extrusion, or a segmentation loss longer than
   ``max_gap``) or starts one (entered through the border, or appeared).
7. **Confidence.** Each cell's link gets a confidence (the IoU of an overlap link, 1/2 for a
   gap closing, 0 for a far move or a new track); a frame in which more than ``max_unsure``
   of the interior cells have confidence < 1/2 is flagged (``Tracked.frame_quality``) and the
   T1s across it are ``uncertain``.

The image is a field of view: nothing is periodic. In a simulator render the periodic box
wraps cells across the image border; a cell crossing the border leaves on one side and a new
track enters on the other (split the render's labels into connected components first, as
``scripts/tracking_accuracy.py`` does, so that the two pieces of a wrapped cell are two cells).

T1 transitions
--------------
Neighbour pairs (cells sharing at least one junction of
:func:`tissuestress.junctions.graph.extract`) of every frame, in track ids, go through the rules
of :mod:`tissuestress.junctions.t1_rules`: a *settled loss* of a contact ``(i, j)`` is paired
with the next *settled gain* of ``(k, l)`` (it lasts ``persist`` = 3 frames and its junction
reaches ``min_length`` = 1.5 px) within ``max_delay`` = 60 frames, while at least 3 of the 4
flank contacts ``i-k, i-l, j-k, j-l`` hold in every frame between (a four-fold vertex may last
tens of frames in an image; a *compound* T1 has lost one flank contact to a neighbouring
exchange); one T1 per exchange unless the reverse happened in between. Daughters born
meanwhile are named by their mother, so a division neither hides nor fakes a T1. The site
``(x, y)`` is the midpoint of the new junction (image coordinates of ``docs/data_model.md``:
x = column, y = -row, pixels).

Bursts
------
T1s closer than ``radius`` in space and at most ``window`` frames apart in time are linked;
the connected groups (single linkage) are the bursts, numbered in order of their first frame.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import fft as sfft
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, min_weight_full_bipartite_matching
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

from tissuestress import io
from tissuestress.io.defaults import KIND
from tissuestress.junctions import graph, t1_rules
from tissuestress.junctions import tracking_kernels as K
from tissuestress.util import jit

__all__ = [
    "Tracked",
    "overlap_links",
    "track",
    "t1_events",
    "divisions",
    "bursts",
    "neighbour_pairs",
    "frame_numbers",
    "phase_shift",
    "t1_per_frame",
    "match_t1",
    "T1_COLUMNS",
    "TRACK_COLUMNS",
    "DIVISION_COLUMNS",
    "BURST_COLUMNS",
]

#: columns of :attr:`Tracked.tracks`
TRACK_COLUMNS = (
    "frame", "index", "id", "parent", "label", "x", "y", "area", "border", "link", "confidence",
)  # fmt: skip
#: columns of :func:`t1_events`
T1_COLUMNS = (
    "frame", "lost_i", "lost_j", "gained_i", "gained_j", "x", "y", "frame_lost", "frame_before",
    "angle_lost", "angle_gained", "interior", "compound", "uncertain",
)  # fmt: skip
#: columns of :func:`divisions`
DIVISION_COLUMNS = (
    "frame", "mother", "daughter_1", "daughter_2", "x", "y", "angle", "area_mother",
    "area_ratio", "border",
)  # fmt: skip
#: columns of :func:`bursts` (those of ``avalanches.find_avalanches`` first)
BURST_COLUMNS = (
    "event", "step_before", "step_after", "gamma_before", "gamma_after", "sigma_before",
    "sigma_after", "drop", "size", "energy_drop", "G_before", "type", "frame_first",
    "frame_last", "x", "y", "extent", "n_cells",
)  # fmt: skip

#: Fewest junction rows for which :func:`neighbour_pairs` maps and orders them with its numba
#: kernels (``ids_of_labels``, ``key_then_longest``: about 7x faster than numpy's binary
#: search and ``lexsort``, the same result); below, numpy's are a few ms and a first run
#: does not compile the kernels (about 1 s of CPU).
KERNEL_MIN_ROWS = 100_000
#: Fewest cells in a frame for which :func:`track` finds each cell's nearest cells and their
#: median drift with numba kernels (``knn_grid``, ``median_at``); below, numpy and a k-d
#: tree give the same result in about a millisecond, and a first run does not compile them.
KERNEL_MIN_CELLS = 500

#: cells of the current frame a previous cell may overlap (more: the ones met later in raster
#: order are dropped, whatever their size)
_SLOTS = 32
#: pairs per cell first collected for a few cells (all of them are kept: a cell that fills
#: these is counted again, in its bounding box)
_MANY_SLOTS = 64
#: most overlap passes per frame (each with the drift measured by the previous one)
_MAX_PASSES = 3
#: a frame whose first pass leaves more than this fraction of the interior cells without a
#: confident link is tried again with one shift for all cells (the whole pattern's, from phase
#: correlation), when that shift is under _JUMP_MAX cell diameters
_JUMP_UNSURE = 0.5
_JUMP_MAX = 0.45

LINKS = ("new", "overlap", "gap", "division", "distance")
_NEW, _OVERLAP, _GAP, _DIVISION, _DISTANCE = range(5)


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class Tracked:
    """Result of :func:`track`.

    Attributes
    ----------
    labels : (T, H, W) int32 or None
        The movie with every cell's pixels set to its track id (ids ``1, 2, ...`` in order of
        first appearance; 0 stays background/boundary); None from ``track(...,
        keep_labels=False)``.
    tracks : DataFrame
        One row per cell per frame, columns :data:`TRACK_COLUMNS`: ``frame`` (frame number),
        ``index`` (position in the movie, 0-based), ``id`` (track id), ``parent`` (the mother's
        track id for a daughter of a division, else 0; constant along a track), ``label`` (the
        cell's id in the input frame), ``x``, ``y`` (centroid, pixels, x = column, y = -row),
        ``area`` (pixels), ``border`` (the cell touches the image border), ``link`` (how the
        cell was linked to its previous frame: one of :data:`LINKS`), ``confidence`` (of that
        link, in [0, 1]: the field-of-view IoU of an overlap link, 1/2 for a gap closing, 0 for
        a far move or a new track, NaN for a daughter and in the first frame).
    lineage : DataFrame
        One row per track: ``id, parent, first_frame, last_frame, n_frames, origin, fate``.
        ``origin``: ``"start"`` (in the first frame), ``"division"``, ``"entered"`` (first seen
        touching the border), ``"appeared"``. ``fate``: ``"end"`` (alive in the last frame),
        ``"divided"``, ``"left"`` (last seen touching the border), ``"vanished"`` (disappeared
        inside the image: extrusion or a segmentation loss).
    frames : (T,) int64
        Frame number of each movie index (``0 .. T-1`` unless given, e.g. from file names).
    division_events : DataFrame
        ``index, frame, mother, daughter_1, daughter_2`` for every division (unfiltered; see
        :func:`divisions`).
    params : dict
        Parameters of the call.
    warnings : tuple of str
    frame_quality : DataFrame or None
        One row per movie frame: ``index``, ``frame``, ``confidence`` (median link confidence
        of the interior cells, i.e. those not touching the image border, in [0, 1]),
        ``unsure`` (fraction of them with confidence < 1/2), ``n_interior``, ``flagged``
        (``unsure > max_unsure``: the linking collapsed, T1s across this frame are marked
        ``uncertain``); NaN confidences in the first frame. None when not measured.
    """

    labels: np.ndarray
    tracks: pd.DataFrame
    lineage: pd.DataFrame
    frames: np.ndarray
    division_events: pd.DataFrame
    params: dict = field(default_factory=dict)
    warnings: tuple = ()
    frame_quality: pd.DataFrame | None = None

    @property
    def n_tracks(self) -> int:
        """Number of distinct track ids."""
        return int(len(self.lineage))

    def to_dict(self) -> dict:
        """JSON-friendly summary: counts of tracks, origins, fates, links."""
        lin, tr = self.lineage, self.tracks
        return {
            "n_frames": int(len(self.frames)),
            "n_tracks": self.n_tracks,
            "origin": {k: int(v) for k, v in lin["origin"].value_counts().items()},
            "fate": {k: int(v) for k, v in lin["fate"].value_counts().items()},
            "links": {k: int(v) for k, v in tr["link"].value_counts().items()},
            "n_divisions": int(len(self.division_events)),
            "params": self.params,
            "warnings": list(self.warnings),
        }


# ----------------------------------------------------------------------------- helpers


def frame_numbers(files) -> np.ndarray:
    """Frame numbers from frame file names: the last integer in each name.

    Parameters
    ----------
    files : sequence of str or path
        Frame files in movie order (e.g. ``MovieInfo.files`` of :func:`io.open_movie`).

    Returns
    -------
    (T,) int64
        ``t_0.tif, t_1.tif, t_3.tif`` give ``[0, 1, 3]`` (frame 2 is missing: a gap).

    Raises
    ------
    ValueError
        A name without an integer, or numbers that do not increase strictly.
    """
    out = []
    for f in files:
        found = re.findall(r"\d+", Path(f).stem)
        if not found:
            raise ValueError(f"frame file {Path(f).name!r} has no frame number in its name")
        out.append(int(found[-1]))
    arr = np.asarray(out, dtype=np.int64)
    if arr.size > 1 and np.any(np.diff(arr) <= 0):
        raise ValueError(
            f"frame numbers from the file names do not increase: {arr[:10].tolist()}..."
        )
    return arr


def _as_movie(movie, kind: str):

    if isinstance(movie, Tracked):
        if movie.labels is None:
            raise ValueError("this Tracked has no labels (tracked with keep_labels=False): "
                             "pass the movie itself")
        return movie.labels
    if isinstance(movie, io.Movie):  # lazy: frames are read (and validated) one at a time
        return movie
    arr = np.asarray(movie)
    if arr.ndim == 2:
        raise ValueError(f"track needs a (T, H, W) movie, got one frame of shape {arr.shape}")
    if arr.dtype == object:
        raise ValueError("movie: object arrays are not images")
    return io.open_movie(arr, kind=kind, where="movie")  # frames validated one at a time


def frame_numbers_arg(frames, n: int) -> np.ndarray:
    if frames is None:
        return np.arange(n, dtype=np.int64)
    f = np.asarray(frames)
    if f.ndim != 1 or f.size != n:
        raise ValueError(f"frames must give one frame number per movie frame ({n}), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise ValueError("frames must be integers")
    f = f.astype(np.int64)
    if n > 1 and np.any(np.diff(f) <= 0):
        raise ValueError("frames must increase strictly")
    return f


def _densify(frame):
    """Dense relabelling: (LUT-able int frame, lut from its values to 1..n, raw ids (n+1,)
    with raw[0] = 0)."""
    frame = np.ascontiguousarray(frame)
    hi = int(frame.max()) if frame.size else 0
    if hi <= 4 * frame.size + 1024 and (frame.min() if frame.size else 0) >= 0:
        lut, raw = K.label_lut(frame, hi)
        return frame, lut, raw
    u, inv = np.unique(frame, return_inverse=True)
    if u[0] == 0:
        dense = inv.reshape(frame.shape).astype(np.int32)
        raw = u[1:]
    else:
        dense = (inv.reshape(frame.shape) + 1).astype(np.int32)
        raw = u
    lut = np.arange(raw.size + 1, dtype=np.int32)
    return np.ascontiguousarray(dense), lut, np.concatenate([[0], raw]).astype(np.int64)


@dataclass
class _Frame:
    index: int
    frame: int
    dense: np.ndarray
    raw: np.ndarray  # (n+1,)
    area: np.ndarray
    r: np.ndarray  # centroid row (n+1,)
    c: np.ndarray  # centroid column
    border: np.ndarray
    tid: np.ndarray | None = None  # (n+1,) track id of each dense label
    knn: np.ndarray | None = None  # (n, k) nearest cells of each cell (itself first)
    box: np.ndarray | None = None  # (4, n+1) bounding boxes r0, r1, c0, c1 (raw_moments)
    disp: np.ndarray | None = None  # (n+1, 2) displacement (dr, dc) since the previous frame
    drift: np.ndarray | None = None  # (n+1, 2) _local_drift of this frame, cached
    rate: float = 1.0  # frames between this and the previous observed frame
    runs: tuple | None = None  # run-length code of ``dense`` (raw_moments)

    @property
    def n(self) -> int:
        return self.area.size - 1


def _frame_state(frame, index, number) -> _Frame:
    """The per-frame quantities of one label frame (computed once, kept in the history)."""
    frame = np.ascontiguousarray(frame)
    hi = int(frame.max()) if frame.size else 0
    if hi <= frame.size // 4 + 1024 and (frame.min() if frame.size else 0) >= 0:
        # one pass for the moments; the dense frame is the input itself when its ids are
        # already 1..n (every value present), else one LUT pass
        lut, raw, area, sr, sc, border, box, runs = K.raw_moments(frame, hi)
        n = raw.size - 1
        if n == hi and frame.dtype == np.int32:
            dense = frame
        else:
            dense = K.apply_lut(frame, lut)
        a = np.maximum(area, 1)
        return _Frame(index, number, dense, raw, area, sr / a, sc / a, border, box=box,
                      runs=runs)
    values, lut, raw = _densify(frame)  # ids far above the pixel count
    n = raw.size - 1
    dense = values if values.dtype == np.int32 and np.array_equal(lut, np.arange(n + 1)) \
        else K.apply_lut(values, lut)
    _, _, area, sr, sc, border, box, runs = K.raw_moments(dense, n)  # dense: lut the identity
    a = np.maximum(area, 1)
    return _Frame(index, number, dense, raw, area, sr / a, sc / a, border, box=box, runs=runs)


def _local_drift(st: _Frame) -> np.ndarray:
    """(n+1, 2) per-cell predicted displacement per frame: the median over the 7 nearest cells
    (itself included) with a displacement measured at the last step; zero without any.
    Cached on ``st`` (its ``disp`` is final once the next frame asks)."""
    if st.drift is not None:
        return st.drift
    st.drift = np.zeros((st.n + 1, 2))
    if st.disp is not None:
        ok = np.flatnonzero(np.isfinite(st.disp[:, 0]))
        ok = ok[ok > 0]
        if ok.size:
            st.drift = _median_field(st, ok, st.disp[ok], 7) / max(st.rate, 1.0)
    return st.drift


def _knn(st: _Frame, k: int) -> np.ndarray:
    """(n, k) dense labels of the k nearest cells of every cell 1..n (itself first), cached."""
    if st.knn is None or st.knn.shape[1] < min(k, st.n):
        knn = K.knn_grid if st.n >= KERNEL_MIN_CELLS else knn_exact
        st.knn = knn(st.r[1:], st.c[1:], min(k, st.n)) + 1
    return st.knn[:, :k]


def knn_exact(r: np.ndarray, c: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` nearest points of every point among the points ``(r, c)`` ((n,) float
    arrays, finite), equal squared distances ``dr ** 2 + dc ** 2`` ordered by index: the
    result of :func:`tissuestress.junctions.tracking_kernels.knn_grid`, from a k-d tree's
    ``k + 8`` nearest candidates sorted exactly (a row whose ties may reach past its
    candidates is sorted against every point). Returns an (n, k) int64 array, ``k <= n``."""
    n = r.size
    if n == 0:
        return np.empty((0, k), np.int64)
    kk = min(n, k + 8)
    pts = np.column_stack([r, c])
    cand = np.asarray(cKDTree(pts).query(pts, k=kk)[1], np.int64).reshape(n, kk)
    d = (r[:, None] - r[cand]) ** 2 + (c[:, None] - c[cand]) ** 2
    o = np.lexsort((cand, d), axis=1)
    cand, d = np.take_along_axis(cand, o, 1), np.take_along_axis(d, o, 1)
    out = np.ascontiguousarray(cand[:, :k])
    if kk < n:  # the tree's distances may differ from d by rounding: a margin of 1e-9
        for i in np.flatnonzero(~(d[:, k - 1] < d[:, -1] * (1.0 - 1e-9))):
            di = (r[i] - r) ** 2 + (c[i] - c) ** 2
            out[i] = np.lexsort((np.arange(n), di))[:k]
    return out


def median_exact(knn, cells, where, d, n):
    """:func:`tissuestress.junctions.tracking_kernels.median_at` in numpy (the same result):
    per dense label of ``cells``, the median of the values ``d`` ((m, 2), finite) measured
    at the dense labels ``where`` among its neighbours ``knn[cells - 1]`` ((n, k)). Returns
    ((n + 1, 2) medians, zero outside ``cells``; (cells.size,) counts of measured
    neighbours)."""
    values = np.zeros((n + 1, 2))
    valid = np.zeros(n + 1, bool)
    values[where] = d
    valid[where] = True
    nb = knn[cells - 1]
    ok = valid[nb]
    cnt = ok.sum(axis=1)
    out = np.zeros((n + 1, 2))
    rows = np.flatnonzero(cnt)
    q = cnt[rows]
    for dd in range(2):
        v = values[nb[rows], dd]
        v = np.take_along_axis(v, np.lexsort((v, ~ok[rows]), axis=1), 1)  # valid, ascending
        hi = np.take_along_axis(v, (q // 2)[:, None], 1)[:, 0]
        lo = np.take_along_axis(v, np.maximum(q // 2 - 1, 0)[:, None], 1)[:, 0]
        out[cells[rows], dd] = np.where(q % 2 == 1, hi, 0.5 * (lo + hi))
    return out, cnt.astype(np.int64)


def _median_field(st: _Frame, where: np.ndarray, d: np.ndarray, k: int = 7,
                  cells: np.ndarray | None = None) -> np.ndarray:
    """(n+1, 2): for every cell of ``st`` (or only the dense labels ``cells``; zero for the
    others), the median of the displacements ``d`` measured at cells ``where`` among its k
    nearest cells (itself included); a cell with none of them measured takes the median over
    the k nearest measured cells."""
    if st.n == 0 or where.size == 0:
        return np.zeros((st.n + 1, 2))
    cells = np.arange(1, st.n + 1) if cells is None else cells
    median = K.median_at if st.n >= KERNEL_MIN_CELLS else median_exact
    out, cnt = median(_knn(st, k), cells, where, np.ascontiguousarray(d, float), st.n)
    far = cells[cnt == 0]
    if far.size:
        kk = min(k, where.size)
        tree = cKDTree(np.column_stack([st.r[where], st.c[where]]))
        _, idx = tree.query(np.column_stack([st.r[far], st.c[far]]), k=kk)
        out[far] = np.median(d[np.asarray(idx).reshape(far.size, kk)], axis=1)
    return out


def _union_max(p, q, nb):
    """Union of two candidate lists (a, b, overlap, iou), keeping a pair's larger IoU."""
    a, b, ov, iou = (np.concatenate([x, y]) for x, y in zip(p, q, strict=True))
    code, ov, iou = K.best_per_pair(a, b, nb, ov, iou.astype(float))
    return code // (nb + 1), code % (nb + 1), ov, iou


def overlap_links(a, b, iou, min_iou):
    """Overlap links chosen by max-weight assignment on IoU >= min_iou: (a, b, iou).

    Parameters
    ----------
    a, b : (K,) int arrays
        Candidate pairs: previous-frame and current-frame cell indices.
    iou : (K,) float array
        Their intersection over union, in [0, 1].
    min_iou : float
        Candidates below it are not linked.

    Returns
    -------
    a, b, iou : arrays of the chosen links, each cell in at most one link.

    A pair with IoU > 1/2 is linked outright when those pairs are one-to-one (under one shift
    each cell then has no other candidate above 1/2); the solver runs on the candidates left
    between the other cells. Candidates merged from different shifts can give a cell two
    pairs above 1/2: then the solver decides among all of them."""
    cand = iou >= min_iou
    a, b, iou = a[cand], b[cand], iou[cand]
    sure = iou > 0.5
    if not sure.any():
        chosen = max_weight_links(a, b, iou)
        return a[chosen], b[chosen], iou[chosen]
    hi = int(max(a.max(), b.max())) + 1
    na = np.bincount(a[sure], minlength=hi)
    nb = np.bincount(b[sure], minlength=hi)
    if na.max() > 1 or nb.max() > 1:  # not one-to-one
        chosen = max_weight_links(a, b, iou)
        return a[chosen], b[chosen], iou[chosen]
    rest = np.flatnonzero((na[a] == 0) & (nb[b] == 0))
    chosen = rest[max_weight_links(a[rest], b[rest], iou[rest])]
    keep = np.concatenate([np.flatnonzero(sure), chosen])
    return a[keep], b[keep], iou[keep]


def _overlaps(prev: _Frame, cur: _Frame, shift: np.ndarray, active=None):
    """Candidate pairs between shifted prev cells and cur cells: (a, b, overlap, iou).

    ``iou`` is the intersection over union within the common field of view: a previous cell
    counts only its pixels that stay inside the image when moved, a current cell only its
    pixels that were inside the image before the move (by the shift of the previous cell it
    overlaps most), so a cell entering or leaving through the border keeps a high IoU.
    Only the ``active`` prev cells are compared when given.
    """

    sr = np.rint(shift[:, 0]).astype(np.int64)
    sc = np.rint(shift[:, 1]).astype(np.int64)
    if active is None:
        active = np.ones(prev.n + 1, dtype=bool)
    cells = np.flatnonzero(active[1:]) + 1
    outside = None
    h, w = prev.dense.shape
    if cells.size < prev.n // 3:  # a few cells: all their pairs, sorted by (a, b)
        a, b, ov, outside = K.overlap_runs_table(prev.runs, cur.runs, h, w, sr, sc, active,
                                                 cur.n, _MANY_SLOTS, True)
        if a.size and np.bincount(a).max() >= _MANY_SLOTS:  # maybe truncated: by the boxes
            a, b, ov, outside = K.overlap_boxes(prev.dense, cur.dense, sr, sc, cells,
                                                prev.box, cur.n, 0)
    else:
        a, b, ov, outside = K.overlap_runs_table(prev.runs, cur.runs, h, w, sr, sc, active,
                                                 cur.n, _SLOTS, False)  # one signature
    if a.size == 0:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0)
    if sr.any() or sc.any():
        if outside is None:
            outside = K.outside_in_boxes(prev.dense, sr, sc, prev.box, prev.n)
        # each current cell moved back by the shift of its largest overlap
        iou = K.view_iou(a, b, ov, prev.area - outside, cur.dense, cur.area, cur.box, sr, sc)
    else:
        iou = ov / np.maximum(prev.area[a] + cur.area[b] - ov, 1)
    return a, b, ov, iou


def max_weight_links(a, b, w):
    """Max-weight bipartite matching of candidate links (a_k, b_k, weight_k in (0, 1]).

    The augmented assignment problem (every row and column may stay unmatched) is solved in
    one call of scipy's sparse solver
    :func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching`: rows are the ``a``
    cells plus one "unmatched" row per ``b`` cell, columns the ``b`` cells plus one
    "unmatched" column per ``a`` cell. A link costs ``1 - w``, leaving a cell unmatched 1/2,
    so the optimum maximises the summed weight of the chosen links. Returns the indices of
    the chosen candidates.
    """

    if a.size == 0:
        return np.zeros(0, np.int64)
    alone = (np.bincount(a)[a] == 1) & (np.bincount(b)[b] == 1)  # always linked: no other
    # candidate
    if alone.all():
        return np.arange(a.size)
    rest = np.flatnonzero(~alone)
    return np.sort(np.concatenate([np.flatnonzero(alone),
                                   rest[_solve_links(a[rest], b[rest], w[rest])]]))


def _solve_links(a, b, w):
    """:func:`max_weight_links` by the sparse solver."""
    # all costs are offset by 1 (every full matching has na + nb edges, so the optimum is
    # unchanged) because the sparse solver takes stored zeros for missing edges; the CSR
    # arrays are those scipy's COO conversion gave (columns sorted in each row)
    data, indices, indptr, ia, ib, na, nb = K.assignment_csr(a, b, np.asarray(w, float))
    g = csr_matrix((data, indices, indptr), shape=(na + nb, na + nb))
    r, c = min_weight_full_bipartite_matching(g)
    sel = (r < na) & (c < nb)
    code = ia.astype(np.int64) * nb + ib
    order = np.argsort(code)
    pos = np.searchsorted(code, r[sel].astype(np.int64) * nb + c[sel], sorter=order)
    return np.sort(order[pos])


# ----------------------------------------------------------------------------- track


def track(
    movie,
    *,
    frames=None,
    kind: str = KIND.default,
    min_iou: float = 0.2,
    max_distance: float | None = None,
    max_gap: int = 1,
    predict: bool = True,
    detect_divisions: bool = True,
    progress: bool = False,
    keep_labels: bool = True,
    max_unsure: float = 0.15,
) -> Tracked:
    """Follow every cell of a label movie from frame to frame (method: module docstring).

    Parameters
    ----------
    movie : (T, H, W) array or tissuestress.io.Movie
        Label movie (ids need not agree between frames) or binary skeleton movie
        (:func:`tissuestress.io.as_label_movie`); a lazy Movie is read frame by frame.
    frames : (T,) array of int, optional
        Frame number of each frame, strictly increasing (``0, 1, 3``: frame 2 is missing;
        :func:`frame_numbers` reads them from file names). Default ``0 .. T-1``.
    kind : {"auto", "labels", "skeleton"}
        How to read pixel values (see :func:`tissuestress.io.as_label_movie`).
    min_iou : float
        Smallest intersection over union of an overlap link, in (0, 1).
    max_distance : float, optional
        Largest centroid distance (pixels, from the predicted position) of a far-move link;
        default one median cell diameter ``2 sqrt(median area / pi)``.
    max_gap : int
        Frames a cell may be missing and still keep its id (0 disables gap closing).
    predict : bool
        Move cells by the local drift of their neighbours before comparing frames.
    detect_divisions : bool
        Detect divisions (else a daughter is linked to its mother or starts a new track).
    progress : bool
        Show a tqdm progress bar.
    keep_labels : bool
        Keep the relabelled movie (``Tracked.labels``, T x H x W int32). False: ``labels``
        is None; T1s from an edge table (``t1_events(tracked, edges=...)``) still work.
    max_unsure : float
        A frame is flagged (``Tracked.frame_quality``; its T1s ``uncertain``) when more than
        this fraction of its interior cells (not touching the image border) have a link
        confidence below 1/2, in (0, 1). On the simulator benchmark (docs/tracking.md) quiet
        frames have at most 1.4 % such cells, system-spanning avalanches 6 - 76 %.

    Returns
    -------
    Tracked

    Raises
    ------
    ValueError
        Not a movie, bad ``frames``, or parameters out of range.
    """
    _check_track_args(min_iou, max_gap, max_distance, max_unsure)
    labels_in = _as_movie(movie, kind)
    T = labels_in.shape[0]
    fr = frame_numbers_arg(frames, T)
    run = _Run(min_iou=min_iou, max_distance=max_distance, max_gap=int(max_gap),
               predict=predict, detect_divisions=detect_divisions)
    out = np.zeros(labels_in.shape, dtype=np.int32) if keep_labels else None
    # a first run of tissuestress infer compiles these in its background process: load them
    # from its cache rather than compile them a second time here (no wait otherwise)
    jit.wait_background([d for d, _ in K.FOLLOW_KERNELS])
    for t in tqdm(range(T), desc="tracking", unit="frame", disable=not progress):
        cur = _frame_state(labels_in[t], t, int(fr[t]))
        _step(run, cur)
        if out is not None:
            out[t] = K.apply_lut(cur.dense, cur.tid.astype(np.int32)) if cur.n else 0
    tracks = _tracks_table(run.rows, run.parent_of)
    quality = _frame_quality(tracks, fr, max_unsure)
    params = dict(min_iou=min_iou, max_distance=max_distance, max_gap=int(max_gap),
                  predict=predict, detect_divisions=detect_divisions, kind=kind,
                  max_unsure=max_unsure)
    return Tracked(labels=out, tracks=tracks, lineage=_lineage(tracks, run.parent_of,
                                                               run.div_rows, fr),
                   frames=fr, division_events=pd.DataFrame(run.div_rows, columns=[
                       "index", "frame", "mother", "daughter_1", "daughter_2"]),
                   params=params, warnings=_track_messages(tracks, quality, max_unsure),
                   frame_quality=quality)


def _track_messages(tracks, quality, max_unsure) -> tuple:
    msgs = []
    if len(tracks) and (tracks["link"] == "distance").mean() > 0.05:
        msgs.append(
            f"{(tracks['link'] == 'distance').mean():.0%} of links are by centroid distance: "
            "cells move far between frames (or the segmentation changes much); check the "
            "frame interval"
        )
    if quality["flagged"].any():
        msgs.append(f"link confidence collapsed in {int(quality['flagged'].sum())} frame(s) "
                    f"(more than {max_unsure:.0%} of the interior cells linked with "
                    "confidence < 1/2): their T1s are marked uncertain")
    return tuple(msgs)


def _check_track_args(min_iou, max_gap, max_distance, max_unsure):
    if not 0 < min_iou < 1:
        raise ValueError(f"min_iou must be in (0, 1), got {min_iou}")
    if int(max_gap) != max_gap or max_gap < 0:
        raise ValueError(f"max_gap must be an integer >= 0, got {max_gap}")
    if max_distance is not None and not (np.isfinite(max_distance) and max_distance > 0):
        raise ValueError(f"max_distance must be a positive number of pixels, got {max_distance}")
    if not 0 < max_unsure < 1:
        raise ValueError(f"max_unsure must be in (0, 1), got {max_unsure}")


@dataclass
class _Run:
    """State of a tracking run carried from frame to frame."""

    min_iou: float
    max_distance: float | None
    max_gap: int
    predict: bool
    detect_divisions: bool
    rows: list = field(default_factory=list)  # per frame: arrays for the tracks table
    parent_of: dict = field(default_factory=dict)
    div_rows: list = field(default_factory=list)
    next_id: int = 1
    history: list = field(default_factory=list)  # previous _Frame's, most recent last
    lost: dict = field(default_factory=dict)  # track id -> (history position, dense label)


def _step(run: _Run, cur: _Frame) -> None:
    """Link frame ``cur`` to the run's previous frames; fills ``cur.tid``, ``cur.disp`` and
    appends its rows to the tracks table."""
    n = cur.n
    tid = np.zeros(n + 1, dtype=np.int64)
    link = np.zeros(n + 1, dtype=np.int8)
    conf = np.zeros(n + 1)
    cur.disp = np.full((n + 1, 2), np.nan)
    if run.history and n > 0:
        prev = run.history[-1]
        cur.rate = float(cur.frame - prev.frame)
        a, b, ov, drift, (la, lb, liou) = _overlap_stage(run, prev, cur)
        matched_prev = np.zeros(prev.n + 1, dtype=bool)
        matched_prev[la] = True
        tid[lb], link[lb], conf[lb] = prev.tid[la], _OVERLAP, liou
        if run.lost and run.max_gap > 0:
            _close_gaps(run.history, run.lost, cur, tid, link, cur.frame, run.min_iou,
                        run.predict)
        divided = _divisions_here(run, prev, cur, (a, b, ov), tid, link, matched_prev) \
            if run.detect_divisions else set()
        _far_moves(run, prev, cur, drift, matched_prev, tid, link)
        conf[link == _GAP] = 0.5
        conf[link == _DIVISION] = np.nan
        conf[link == _DISTANCE] = 0.0
        linked = np.flatnonzero((tid > 0) & (link != _DIVISION))
        pos = _last_positions(run.history, tid[linked])
        cur.disp[linked] = np.column_stack([cur.r[linked], cur.c[linked]]) - pos
        _remember_lost(run, prev, tid, matched_prev, divided)
    new = np.flatnonzero(tid == 0)[1:] if n else np.zeros(0, np.int64)
    new = new[cur.area[new] > 0]
    tid[new] = np.arange(run.next_id, run.next_id + new.size)
    run.next_id += new.size
    link[new] = _NEW
    cur.tid = tid
    k = np.arange(1, n + 1)
    first = not run.history
    run.rows.append((
        np.full(n, cur.frame), np.full(n, cur.index), tid[k], cur.raw[k], cur.c[k], -cur.r[k],
        cur.area[k], cur.border[k], link[k], np.full(n, np.nan) if first else conf[k],
    ))
    run.history.append(cur)
    # keep only what gap closing and the previous-position lookup need
    keep_from = max(0, len(run.history) - (run.max_gap + 2))
    if keep_from:
        run.history = run.history[keep_from:]
        run.lost = {p: (h - keep_from, d) for p, (h, d) in run.lost.items()
                    if h - keep_from >= 0}
    run.lost = {p: v for p, v in run.lost.items()
                if len(run.history) - 1 - v[0] <= run.max_gap}


def _overlap_stage(run: _Run, prev: _Frame, cur: _Frame):
    """Overlap candidates and links (module docstring, steps 1-2): ``(a, b, ov, drift,
    (la, lb, liou))``. Refinement passes run while some cell of ``prev`` lacks a confident
    link and the last pass added confident links."""
    drift = _local_drift(prev) * cur.rate if run.predict else np.zeros((prev.n + 1, 2))
    a, b, ov, iou = _overlaps(prev, cur, drift)
    la, lb, liou = overlap_links(a, b, iou, run.min_iou)
    if not run.predict:
        return a, b, ov, drift, (la, lb, liou)
    if _unsure_fraction(prev, la, liou) > _JUMP_UNSURE:  # a jump of the whole field?
        g = _global_shift(prev, cur)
        if np.hypot(*g) <= _JUMP_MAX * 2.0 * np.sqrt(np.median(prev.area[1:]) / np.pi):
            drift2 = np.broadcast_to(g, drift.shape).copy()
            a2, b2, ov2, iou2 = _overlaps(prev, cur, drift2)
            l2 = overlap_links(a2, b2, iou2, run.min_iou)
            if (l2[2] >= 0.5).sum() > (liou >= 0.5).sum():
                a, b, ov, iou, drift, (la, lb, liou) = a2, b2, ov2, iou2, drift2, l2
    cands = (a, b, ov, iou)
    for _ in range(_MAX_PASSES - 1):
        conf = liou >= 0.5
        active = np.ones(prev.n + 1, dtype=bool)
        active[la[conf]] = False
        active[0] = False
        active &= prev.area > 0
        if not conf.any() or not active.any():
            break
        d = np.column_stack([cur.r[lb[conf]] - prev.r[la[conf]],
                             cur.c[lb[conf]] - prev.c[la[conf]]])
        drift = _median_field(prev, la[conf], d, cells=np.flatnonzero(active))
        new = _overlaps(prev, cur, drift, active)
        keep = ~active[a]  # divisions look at each cell's overlaps under its last drift
        a, b, ov = (np.concatenate([a[keep], new[0]]), np.concatenate([b[keep], new[1]]),
                    np.concatenate([ov[keep], new[2]]))
        redo = active[cands[0]]  # candidates of the cells moved again
        cands = tuple(np.concatenate([x[~redo], y]) for x, y in
                      zip(cands, _union_max(tuple(x[redo] for x in cands), new, cur.n),
                          strict=True))
        n_before = int(conf.sum())
        la, lb, liou = overlap_links(cands[0], cands[1], cands[3], run.min_iou)
        if int((liou >= 0.5).sum()) <= n_before:
            break
    return a, b, ov, drift, (la, lb, liou)


def _unsure_fraction(prev: _Frame, la, liou) -> float:
    """Fraction of the interior cells of ``prev`` without a confident link (IoU >= 1/2)."""
    inner = (prev.area > 0) & ~prev.border
    inner[0] = False
    sure = np.zeros(prev.n + 1, bool)
    sure[la[liou >= 0.5]] = True
    n = int(inner.sum())
    return float((inner & ~sure).sum() / n) if n else 0.0


def _global_shift(prev: _Frame, cur: _Frame) -> np.ndarray:
    """(2,) displacement (rows, columns) of the whole pattern from ``prev`` to ``cur``: phase
    correlation of their cell-boundary maps (:func:`phase_shift`), whole pixels."""
    ea, eb = _edges(prev.dense), _edges(cur.dense)
    return -phase_shift(ea, eb)


def phase_shift(ref: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """(2,) shift (rows, columns; whole pixels, float) registering ``moving`` onto ``ref``
    ((H, W) float32 each): the peak of their cross-correlation, unnormalised, through real
    FFTs (:mod:`scipy.fft`); the result of scikit-image's
    ``phase_cross_correlation(ref, moving, normalization=None)[0]`` at half the cost (it
    also computes an error estimate)."""
    shape = ref.shape
    cc = sfft.irfft2(sfft.rfft2(ref) * sfft.rfft2(moving).conj(), s=shape)
    peak = np.unravel_index(int(np.argmax(np.abs(cc))), shape)
    shift = np.array(peak, dtype=float)
    mid = np.fix(np.array(shape) / 2)
    shift[shift > mid] -= np.array(shape, dtype=float)[shift > mid]
    return shift


def _edges(dense):
    """(H, W) float32: 1 or 2 where a pixel differs from its left / upper neighbour."""
    e = np.zeros(dense.shape, np.float32)
    e[:, 1:] += dense[:, 1:] != dense[:, :-1]
    e[1:, :] += dense[1:, :] != dense[:-1, :]
    return e


def _divisions_here(run, prev, cur, cand, tid, link, matched_prev) -> set:
    """Divisions between ``prev`` and ``cur`` (module docstring, step 4), in place; returns
    the mothers' track ids."""
    a, b, ov = cand
    inside = ov / np.maximum(cur.area[b], 1)
    cover = ov / np.maximum(prev.area[a], 1)
    okd = (inside >= 0.5) & (cover >= 0.2) & ((tid[b] == 0) | (tid[b] == prev.tid[a]))
    mothers: set = set()
    if not okd.any():
        return mothers
    da, db, dov = a[okd], b[okd], ov[okd]
    order = np.lexsort((-dov, da))
    da, db, dov = da[order], db[order], dov[order]
    starts = np.flatnonzero(np.r_[True, da[1:] != da[:-1]])
    counts = np.diff(np.r_[starts, da.size])
    used_b = np.zeros(cur.n + 1, dtype=bool)
    for s in starts[counts >= 2]:
        m, b1, b2 = da[s], db[s], db[s + 1]
        am = prev.area[m]
        if used_b[b1] or used_b[b2] or dov[s] + dov[s + 1] < 0.6 * am:
            continue
        if not 0.6 <= (cur.area[b1] + cur.area[b2]) / am <= 1.6:
            continue
        mother = int(prev.tid[m])
        for bb in (b1, b2):  # the mother's own link (to a daughter) is undone
            tid[bb] = run.next_id
            run.parent_of[run.next_id] = mother
            link[bb] = _DIVISION
            run.next_id += 1
            used_b[bb] = True
        matched_prev[m] = True
        mothers.add(mother)
        run.div_rows.append((cur.index, cur.frame, mother, int(tid[b1]), int(tid[b2])))
    return mothers


def _far_moves(run, prev, cur, drift, matched_prev, tid, link) -> None:
    """Remaining cells linked by centroid distance (module docstring, step 5), in place."""
    free_prev = np.flatnonzero(~matched_prev)
    free_prev = free_prev[(free_prev > 0) & (prev.area[free_prev] > 0)]
    free_prev = free_prev[~np.isin(prev.tid[free_prev], tid)]
    free_cur = np.flatnonzero(tid == 0)
    free_cur = free_cur[(free_cur > 0) & (cur.area[free_cur] > 0)]
    if free_prev.size and free_cur.size:
        dmax = run.max_distance
        if dmax is None:
            dmax = 2.0 * np.sqrt(np.median(prev.area[1:]) / np.pi)
        _link_by_distance(prev, cur, drift, free_prev, free_cur, tid, link, dmax)


def _remember_lost(run, prev, tid, matched_prev, divided) -> None:
    """Tracks of ``prev`` without a link this frame wait for gap closing."""
    alive = set(tid[tid > 0].tolist())
    for d in np.flatnonzero(~matched_prev)[1:] if prev.n else []:
        pid = int(prev.tid[d])
        if pid and pid not in alive and pid not in divided:
            run.lost[pid] = (len(run.history) - 1, int(d))
    for pid in list(run.lost):
        if pid in alive or pid in divided:
            del run.lost[pid]


def _frame_quality(tracks: pd.DataFrame, fr: np.ndarray, max_unsure: float) -> pd.DataFrame:
    """Per movie index (frame numbers ``fr``): link confidence of the interior cells and the
    collapse flag (a frame without cells has NaN confidence and is not flagged)."""
    cols = ["index", "frame", "confidence", "unsure", "n_interior", "flagged"]
    idx = np.arange(len(fr))
    inner = tracks[~tracks["border"].to_numpy(bool) & tracks["confidence"].notna()]
    g = inner.assign(low=inner["confidence"] < 0.5).groupby("index")
    med = g["confidence"].median().reindex(idx).to_numpy(float)
    unsure = g["low"].mean().reindex(idx).to_numpy(float)
    n_in = g.size().reindex(idx, fill_value=0).to_numpy(np.int64)
    flagged = np.isfinite(unsure) & (unsure > max_unsure)
    return pd.DataFrame({"index": idx, "frame": np.asarray(fr, np.int64), "confidence": med,
                         "unsure": unsure, "n_interior": n_in, "flagged": flagged},
                        columns=cols)


def _last_positions(history: list[_Frame], ids: np.ndarray) -> np.ndarray:
    """(len(ids), 2) centroid (row, col) of each track id in the most recent frame of
    ``history`` that holds it (NaN if none)."""
    out = np.full((ids.size, 2), np.nan)
    todo = np.ones(ids.size, dtype=bool)
    for st in reversed(history):
        if not todo.any():
            break
        order = np.argsort(st.tid)
        pos = np.searchsorted(st.tid, ids, sorter=order)
        pos = np.minimum(pos, st.tid.size - 1)
        hit = todo & (st.tid[order[pos]] == ids) & (ids > 0)
        d = order[pos[hit]]
        out[hit, 0] = st.r[d]
        out[hit, 1] = st.c[d]
        todo &= ~hit
    return out


def _close_gaps(history, lost, cur, tid, link, frame_now, min_iou, predict):
    """Link unlinked cells of ``cur`` to tracks lost in earlier frames (in place)."""
    by_h: dict[int, list[int]] = {}
    for h, d in lost.values():  # h: position in history of the frame the track was last seen
        by_h.setdefault(h, []).append(d)
    for h in sorted(by_h, reverse=True):
        old = history[h]
        free = np.flatnonzero(tid == 0)
        free = free[free > 0]
        if free.size == 0:
            return
        steps = frame_now - old.frame
        drift = _local_drift(old) * steps if predict else np.zeros((old.n + 1, 2))
        want = np.zeros(old.n + 1, dtype=bool)
        want[by_h[h]] = True
        a, b, ov, iou = _overlaps(old, cur, drift, want)
        free_b = np.zeros(cur.n + 1, dtype=bool)
        free_b[free] = True
        sel = free_b[b]
        la, lb, _ = overlap_links(a[sel], b[sel], iou[sel], max(min_iou, 0.3))
        tid[lb] = old.tid[la]
        link[lb] = _GAP


def _link_by_distance(prev, cur, drift, free_prev, free_cur, tid, link, dmax):

    pr = prev.r[free_prev] + drift[free_prev, 0]
    pc = prev.c[free_prev] + drift[free_prev, 1]
    tree = cKDTree(np.column_stack([cur.r[free_cur], cur.c[free_cur]]))
    hits = tree.query_ball_point(np.column_stack([pr, pc]), r=dmax)
    ca, cb, w = [], [], []
    for i, lst in enumerate(hits):
        for j in lst:
            aa, bb = free_prev[i], free_cur[j]
            ratio = cur.area[bb] / max(prev.area[aa], 1)
            if not 0.5 <= ratio <= 2.0:
                continue
            d = np.hypot(cur.r[bb] - pr[i], cur.c[bb] - pc[i])
            ca.append(aa)
            cb.append(bb)
            w.append(1.0 - d / dmax + 1e-9)
    if not ca:
        return
    ca, cb, w = np.asarray(ca), np.asarray(cb), np.asarray(w)
    chosen = max_weight_links(ca, cb, w)
    tid[cb[chosen]] = prev.tid[ca[chosen]]
    link[cb[chosen]] = _DISTANCE


def _tracks_table(rows, parent_of) -> pd.DataFrame:
    if rows:
        cols = [np.concatenate([r[k] for r in rows]) for k in range(10)]
    else:
        cols = [np.zeros(0)] * 10
    ids = cols[2].astype(np.int64)
    par = pd.Series(parent_of, dtype=np.int64).reindex(ids).fillna(0).to_numpy(np.int64)
    df = pd.DataFrame({
        "frame": cols[0].astype(np.int64), "index": cols[1].astype(np.int64), "id": ids,
        "parent": par, "label": cols[3].astype(np.int64), "x": cols[4].astype(float),
        "y": cols[5].astype(float), "area": cols[6].astype(np.int64),
        "border": cols[7].astype(bool),
        "link": pd.Categorical.from_codes(cols[8].astype(np.int8), categories=list(LINKS)),
        "confidence": cols[9].astype(float),
    }, columns=list(TRACK_COLUMNS))
    return df


def _lineage(tracks: pd.DataFrame, parent_of, div_rows, fr) -> pd.DataFrame:
    cols = ["id", "parent", "first_frame", "last_frame", "n_frames", "origin", "fate"]
    if tracks.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in cols})
    g = tracks.groupby("id", sort=True)
    first = g["index"].idxmin()
    last = g["index"].idxmax()
    ids = first.index.to_numpy()
    t0 = tracks.loc[first.to_numpy()]
    t1 = tracks.loc[last.to_numpy()]
    mothers = {r[2] for r in div_rows}
    parent = np.array([parent_of.get(int(i), 0) for i in ids], dtype=np.int64)
    i0 = t0["index"].to_numpy()
    origin = np.where(parent > 0, "division",
                      np.where(i0 == 0, "start",
                               np.where(t0["border"].to_numpy(), "entered", "appeared")))
    i1 = t1["index"].to_numpy()
    ismother = np.isin(ids, list(mothers))
    fate = np.where(ismother, "divided",
                    np.where(i1 == len(fr) - 1, "end",
                             np.where(t1["border"].to_numpy(), "left", "vanished")))
    return pd.DataFrame({
        "id": ids, "parent": parent, "first_frame": t0["frame"].to_numpy(),
        "last_frame": t1["frame"].to_numpy(), "n_frames": g.size().to_numpy(),
        "origin": origin, "fate": fate,
    }, columns=cols)


# ----------------------------------------------------------------------------- neighbours


def neighbour_pairs(tracked, *, edges: pd.DataFrame | None = None, **extract_kwargs):
    """Neighbour pairs of every frame: cells sharing at least one junction.

    Parameters
    ----------
    tracked : Tracked or (T, H, W) array of int
        A tracked movie (or any label movie whose ids are to be used as they are).
    edges : DataFrame, optional
        An edge table (docs/data_model.md) already computed on the *input* movie of
        :func:`track` (``frame`` = movie index, cell ids = input labels); its cell ids are
        mapped to track ids with ``tracked.tracks``. Saves extracting the graphs again.
        Default: :func:`tissuestress.junctions.graph.edge_table` of ``tracked.labels``.
    **extract_kwargs
        Passed to :func:`tissuestress.junctions.graph.edge_table` when ``edges`` is not given.

    Returns
    -------
    DataFrame
        One row per pair per frame: ``index`` (movie index), ``cell_i < cell_j`` (track ids),
        ``x``, ``y`` (midpoint of their longest junction, pixels), ``angle`` (its orientation,
        degrees in [0, 180)), ``length`` (summed chord length of their junctions, pixels),
        ``interior`` (every junction of the pair is interior).
    """

    labels = tracked.labels if isinstance(tracked, Tracked) else np.asarray(tracked)
    if labels is None and edges is None:
        raise ValueError("neighbour_pairs: this Tracked has no labels (keep_labels=False); "
                         "pass edges= (the edge table of the input movie)")
    if labels is not None and labels.ndim != 3:
        raise ValueError(f"neighbour_pairs needs a (T, H, W) movie, got shape {labels.shape}")
    if edges is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # frames without edges: no pairs
            edges = graph.edge_table(labels, **extract_kwargs)
        ci = edges["cell_i"].to_numpy(np.int64)
        cj = edges["cell_j"].to_numpy(np.int64)
        idx = edges["frame"].to_numpy(np.int64)
    else:
        need = {"frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1", "length", "angle"}
        if not need <= set(edges.columns):
            raise ValueError(f"edges must be an edge table with columns {sorted(need)}")
        if not isinstance(tracked, Tracked):
            raise ValueError("edges= needs the Tracked result of track() to map the input ids")
        idx = edges["frame"].to_numpy(np.int64)
        a, b = _track_ids(tracked.tracks, idx, edges["cell_i"].to_numpy(np.int64),
                          edges["cell_j"].to_numpy(np.int64))
        ci, cj = np.minimum(a, b), np.maximum(a, b)
    inter = edges["interior"].to_numpy(bool) if "interior" in edges else np.ones(len(edges), bool)
    mx = 0.5 * (edges["x0"].to_numpy(float) + edges["x1"].to_numpy(float))
    my = 0.5 * (edges["y0"].to_numpy(float) + edges["y1"].to_numpy(float))
    ln = edges["length"].to_numpy(float)
    ang = edges["angle"].to_numpy(float)
    ok = (ci > 0) & (cj > 0) & (ci != cj)
    return _pairs_table(idx[ok], ci[ok], cj[ok], mx[ok], my[ok], ang[ok], ln[ok], inter[ok])


def _track_ids(tr: pd.DataFrame, idx, *labels) -> list:
    """Track ids of the input ``labels`` at movie indices ``idx`` (one array per argument;
    0 where ``tr`` has no such row): per-index lookup tables for many rows
    (:data:`KERNEL_MIN_ROWS`) of small labels, else a binary search of (index, label) keys
    (the same ids: a tracks table has one row per index and label)."""
    t_idx, t_lbl = tr["index"].to_numpy(np.int64), tr["label"].to_numpy(np.int64)
    t_id = tr["id"].to_numpy(np.int64)
    both = (np.concatenate([t_lbl, *labels, idx, t_idx]) if idx.size >= KERNEL_MIN_ROWS
            else np.zeros(0, np.int64))  # the lookup tables only for many rows
    if both.size and 0 <= both.min() and both.max() < 1 << 24:
        hi = int(max(t_lbl.max(initial=0), *(x.max(initial=0) for x in labels)))
        ro = [_read_only(x) for x in (idx, t_idx, t_lbl, t_id)]  # one signature to compile
        return [K.ids_of_labels(ro[0], _read_only(x), *ro[1:], hi) for x in labels]
    key_t = t_idx * (1 << 32) + t_lbl
    order = np.argsort(key_t)
    ks = key_t[order]
    ids_sorted = t_id[order]
    out = []
    for lbl in labels:
        key = idx * (1 << 32) + lbl
        p = np.minimum(np.searchsorted(ks, key), max(ks.size - 1, 0))
        ok = ks.size > 0
        hit = (ks[p] == key) if ok else np.zeros(key.size, bool)
        out.append(np.where(hit, ids_sorted[p] if ok else 0, 0))
    return out


def _read_only(x: np.ndarray) -> np.ndarray:
    """A read-only C-contiguous view of ``x`` (a copy only when not contiguous), as the
    columns of a table often are: the kernels they go to then have one signature."""
    v = np.ascontiguousarray(x).view()
    v.flags.writeable = False
    return v


def _pairs_table(idx, ci, cj, mx, my, ang, ln, inter) -> pd.DataFrame:
    """One row per (index, cell_i, cell_j) of the junction rows given: the longest junction's
    midpoint and angle (the first of equally long ones), the summed length, all interior."""
    kk = int(max(ci.max(), cj.max())) + 1 if ci.size else 1
    code = ci * kk + cj
    if ci.size >= max(KERNEL_MIN_ROWS, 1) and idx.min() >= 0 and ci.min() >= 0 \
            and max(int(idx.max()), kk) < 1 << 22:
        # the order of lexsort((-ln, code, idx)) by counting sorts of (index, i, j) and an
        # insertion sort of each pair's few junctions
        o = K.key_then_longest(idx, ci, cj, np.asarray(ln, float))
    else:
        o = np.lexsort((-ln, code, idx))  # longest first within a pair (NaN lengths last)
    idx, code = idx[o], code[o]
    start = np.flatnonzero(np.r_[True, (idx[1:] != idx[:-1]) | (code[1:] != code[:-1])]) \
        if idx.size else np.zeros(0, np.int64)
    lo = ln[o]
    return pd.DataFrame({
        "index": idx[start], "cell_i": code[start] // kk, "cell_j": code[start] % kk,
        "x": _first_valid(mx[o], start), "y": _first_valid(my[o], start),
        "angle": _first_valid(ang[o], start),
        "length": np.add.reduceat(np.nan_to_num(lo), start) if start.size else lo[:0],
        "interior": np.logical_and.reduceat(inter[o], start) if start.size else inter[:0]})


def _first_valid(values, start):
    """Per group (rows ``start[g] ..`` up to the next start): its first non-NaN value (NaN
    when none), as pandas' ``groupby.first``."""
    out = values[start].copy() if start.size else values[:0].copy()
    bad = np.flatnonzero(np.isnan(out))
    ends = np.r_[start[1:], values.size] if start.size else start
    for g in bad:
        seg = values[start[g]:ends[g]]
        ok = np.flatnonzero(~np.isnan(seg))
        if ok.size:
            out[g] = seg[ok[0]]
    return out


def t1_events(
    tracked,
    *,
    edges: pd.DataFrame | None = None,
    pairs: pd.DataFrame | None = None,
    persist: int = 3,
    max_delay: int = 60,
    min_length: float = 1.5,
    min_flanks: int = 3,
    **extract_kwargs,
) -> pd.DataFrame:
    """T1 transitions (neighbour exchanges) of a tracked movie (rules:
    :mod:`tissuestress.junctions.t1_rules`).

    Parameters
    ----------
    tracked : Tracked
        From :func:`track`. (A plain ``(T, H, W)`` label movie whose ids already follow the
        cells is tracked first.)
    edges : DataFrame, optional
        Edge table of the *input* movie (see :func:`neighbour_pairs`), to avoid extracting
        the junction graphs again.
    pairs : DataFrame, optional
        Output of :func:`neighbour_pairs` (overrides ``edges``).
    persist : int
        Frames a new contact must last to count (and a lost one must be back to cancel the
        loss): the flicker rule (1 accepts every change).
    max_delay : int
        Largest number of movie frames between the loss of the old contact and the gain of
        the new one (a four-fold vertex lasting that long).
    min_length : float
        Length (pixels) the new junction must reach in its first 30 frames.
    min_flanks : int
        Flank contacts (of the four ``i-k, i-l, j-k, j-l``) that must hold from the loss to
        the gain: 3 accepts compound T1s, 4 only plain ones.
    **extract_kwargs
        Passed to :func:`tissuestress.junctions.graph.edge_table` when the graphs are
        extracted here.

    Returns
    -------
    DataFrame
        One row per T1, columns :data:`T1_COLUMNS`: ``frame`` (frame number where the new
        contact first exists), ``lost_i < lost_j`` (track ids of the cells that stop
        touching), ``gained_i < gained_j`` (the cells that start), ``x``, ``y`` (midpoint of
        the new junction, pixels, x = column, y = -row), ``frame_lost`` (first frame without
        the old contact), ``frame_before`` (last frame with it), ``angle_lost``,
        ``angle_gained`` (orientation of the old junction at ``frame_before`` and of the new
        one at ``frame``, degrees in [0, 180), counter-clockwise, y up), ``interior`` (both
        junctions touch neither the image border nor background), ``compound`` (only three
        flank contacts held), ``uncertain`` (a frame of ``frame_before + 1 .. frame`` has
        collapsed link confidence: ``Tracked.frame_quality``). Cells are named by their ids
        at ``frame_before`` (a daughter born meanwhile by its mother). ``attrs``:
        ``n_gained`` (settled gains), the rule parameters and
        ``uncertain_frames`` (frame numbers).
    """
    for name, v, lo in (("persist", persist, 1), ("max_delay", max_delay, 0),
                        ("min_flanks", min_flanks, 3)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v}")
    if min_flanks > 4:
        raise ValueError(f"min_flanks must be 3 or 4, got {min_flanks}")
    if not (np.isfinite(min_length) and min_length >= 0):
        raise ValueError(f"min_length must be a number of pixels >= 0, got {min_length}")
    if not isinstance(tracked, Tracked):
        tracked = track(tracked)
    if pairs is None:
        pairs = neighbour_pairs(tracked, edges=edges, **extract_kwargs)
    fr = tracked.frames
    cf = t1_rules.ContactFrames(pairs, tracked.tracks, len(fr))
    ev = t1_rules.exchanges(cf, persist=int(persist), max_delay=int(max_delay),
                            min_length=float(min_length), min_flanks=int(min_flanks))
    flagged = np.zeros(len(fr), bool)
    if tracked.frame_quality is not None and len(tracked.frame_quality):
        flagged = tracked.frame_quality["flagged"].to_numpy(bool)
    out = _t1_table(cf, ev, fr, flagged)
    out.attrs.update(n_gained=ev.attrs["n_gained"], persist=int(persist), max_delay=int(max_delay),
                     min_length=float(min_length), min_flanks=int(min_flanks),
                     uncertain_frames=[int(f) for f in fr[flagged]])
    return out


def _t1_table(cf, ev, fr, flagged) -> pd.DataFrame:
    """The T1 table (:data:`T1_COLUMNS`) of the exchanges ``ev`` (movie indices, ids)."""
    cum = np.r_[0, np.cumsum(flagged)]
    e = ev[list(t1_rules.EXCHANGE_COLUMNS)].to_numpy(np.int64).reshape(-1, 7)
    # a writable copy: pandas may hand out a read-only array, a second numba specialisation
    io_, in_ = K.exchange_rows(np.array(e[:, :6], order="C"), cf.codes_flat, cf.ptr,
                               cf.lens_flat, cf.first, cf.cptr, cf.cidx, cf.K)
    if (io_ < 0).any() or (in_ < 0).any():  # -1 would read the last row silently
        raise RuntimeError("a T1's old or new junction is missing from the contact table")
    old, new = cf.geo_flat[io_], cf.geo_flat[in_]
    u, v = e[:, 0], e[:, 1]
    out = pd.DataFrame({
        "frame": fr[v], "lost_i": e[:, 2], "lost_j": e[:, 3], "gained_i": e[:, 4],
        "gained_j": e[:, 5], "x": new[:, 0], "y": new[:, 1], "frame_lost": fr[u],
        "frame_before": fr[u - 1], "angle_lost": old[:, 2], "angle_gained": new[:, 2],
        "interior": (old[:, 4] > 0.5) & (new[:, 4] > 0.5), "compound": e[:, 6] < 4,
        "uncertain": cum[v + 1] > cum[u]}, columns=list(T1_COLUMNS))
    out = out.astype({"frame": np.int64, "lost_i": np.int64, "lost_j": np.int64,
                      "gained_i": np.int64, "gained_j": np.int64, "x": float, "y": float,
                      "frame_lost": np.int64, "frame_before": np.int64, "angle_lost": float,
                      "angle_gained": float, "interior": bool, "compound": bool,
                      "uncertain": bool})
    return out.sort_values(["frame", "lost_i", "lost_j"], kind="stable").reset_index(drop=True)


def t1_per_frame(t1: pd.DataFrame, frames) -> np.ndarray:
    """Number of T1s completed at each frame (``t1["frame"]``), aligned to ``frames``.

    Parameters
    ----------
    t1 : DataFrame
        From :func:`t1_events`.
    frames : (T,) array of int
        Frame numbers (e.g. ``Tracked.frames``).

    Returns
    -------
    (T,) int64
    """
    frames = np.asarray(frames, dtype=np.int64)
    f = t1["frame"].to_numpy(np.int64)
    pos = np.searchsorted(frames, f)
    ok = (pos < frames.size) & (frames[np.minimum(pos, frames.size - 1)] == f)
    return np.bincount(pos[ok], minlength=frames.size).astype(np.int64)


# ----------------------------------------------------------------------------- divisions


def divisions(tracked: Tracked, *, min_frames: int = 2) -> pd.DataFrame:
    """Cell divisions of a tracked movie.

    Flicker rule: a division counts only when both daughters are followed for at least
    ``min_frames`` observed frames (or until the end of the movie); a cell that a segmentation
    error splits for one frame is not a division.

    Parameters
    ----------
    tracked : Tracked
        From :func:`track`.
    min_frames : int
        Smallest daughter lifetime in observed frames (1 keeps every detected division).

    Returns
    -------
    DataFrame
        One row per division, columns :data:`DIVISION_COLUMNS`: ``frame`` (first frame of the
        daughters), ``mother``, ``daughter_1``, ``daughter_2`` (track ids), ``x``, ``y`` (the
        mother's centroid in its last frame, pixels, x = column, y = -row), ``angle`` (the
        division axis: orientation of the line joining the daughters' centroids in their first
        frame, degrees in [0, 180), counter-clockwise, y up; the new junction is roughly
        perpendicular), ``area_mother`` (pixels), ``area_ratio`` (smaller / larger daughter),
        ``border`` (the mother or a daughter touches the image border).
    """
    if not isinstance(tracked, Tracked):
        raise ValueError("divisions needs the Tracked result of track()")
    if int(min_frames) != min_frames or min_frames < 1:
        raise ValueError(f"min_frames must be an integer >= 1, got {min_frames}")
    ev = tracked.division_events
    tr = tracked.tracks
    cols = list(DIVISION_COLUMNS)
    if ev.empty:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in cols}).astype(
            {"frame": np.int64, "mother": np.int64, "daughter_1": np.int64,
             "daughter_2": np.int64, "border": bool})
    lin = tracked.lineage.set_index("id")
    last_frame = tracked.frames[-1]
    first_rows = tr.sort_values("index").drop_duplicates("id", keep="first").set_index("id")
    last_rows = tr.sort_values("index").drop_duplicates("id", keep="last").set_index("id")
    out = []
    for r in ev.itertuples(index=False):
        d1, d2, m = r.daughter_1, r.daughter_2, r.mother
        ok = all(lin.at[d, "n_frames"] >= min_frames or lin.at[d, "last_frame"] == last_frame
                 for d in (d1, d2))
        if not ok:
            continue
        a, b, mm = first_rows.loc[d1], first_rows.loc[d2], last_rows.loc[m]
        ang = float(np.degrees(np.arctan2(b.y - a.y, b.x - a.x)) % 180.0)
        out.append((int(r.frame), int(m), int(d1), int(d2), float(mm.x), float(mm.y),
                    ang if ang < 180.0 else 0.0, int(mm.area),
                    float(min(a.area, b.area) / max(a.area, b.area)),
                    bool(mm.border or a.border or b.border)))
    return pd.DataFrame(out, columns=cols).astype(
        {"frame": np.int64, "mother": np.int64, "daughter_1": np.int64, "daughter_2": np.int64,
         "border": bool})


# ----------------------------------------------------------------------------- bursts


def bursts(
    t1: pd.DataFrame,
    radius: float,
    *,
    window: int = 1,
    frames=None,
    c_star=None,
) -> pd.DataFrame:
    """Group T1s that follow one another in space and time into bursts.

    Two T1s are linked when their sites are at most ``radius`` apart and their frames at most
    ``window`` apart; bursts are the connected groups (single linkage). The table has the
    columns of :func:`tissuestress.sim.avalanches.find_avalanches` first, so the avalanche size
    statistics (``powerlaw.fit(bursts["size"])``,
    ``avalanches.failure_states(bursts, c_star)``) run on real movies as on the simulator.

    Parameters
    ----------
    t1 : DataFrame
        From :func:`t1_events` (columns ``frame``, ``frame_before``, ``x``, ``y``,
        ``lost_i, lost_j, gained_i, gained_j``), or the simulator's T1 table with ``step``
        instead of ``frame``.
    radius : float
        Linking distance, in the units of ``x``, ``y`` (pixels for :func:`t1_events`); a
        natural choice is 1 - 2 cell diameters. ``numpy.inf`` links all T1s within the
        window (with ``window=0``: one event per frame, like the simulator's avalanches).
    window : int
        Largest frame difference of linked T1s (0: same frame only).
    frames : (T,) array of int, optional
        Frame numbers of the movie (``Tracked.frames``) to express ``step_before`` and
        ``step_after`` as movie indices; default: frame numbers are the indices.
    c_star : (T,) array, optional
        C*(t) per movie index, filling ``sigma_before``/``sigma_after`` (and ``drop``).

    Returns
    -------
    DataFrame
        One row per burst, columns :data:`BURST_COLUMNS`: ``event``, ``step_before`` (movie
        index of the last frame before the burst, i.e. with the first burst contact still
        present), ``step_after`` (index of its last T1's frame), ``gamma_before``,
        ``gamma_after`` (NaN: no strain in a movie), ``sigma_before``, ``sigma_after``,
        ``drop`` (C* at those frames and their difference, NaN without ``c_star``), ``size``
        (number of T1s, Int64), ``energy_drop``, ``G_before``, ``type`` (NaN), then
        ``frame_first``, ``frame_last`` (frame numbers), ``x``, ``y`` (mean site),
        ``extent`` (largest distance of a site from the mean, same units), ``n_cells``
        (distinct cells involved).
    """

    if not isinstance(t1, pd.DataFrame):
        raise ValueError("t1 must be a DataFrame from t1_events")
    fcol = "frame" if "frame" in t1.columns else "step"
    need = {fcol, "x", "y"}
    if not need <= set(t1.columns):
        raise ValueError(f"t1 must have columns {sorted(need)}")
    r = float(radius)
    if not r > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if int(window) != window or window < 0:
        raise ValueError(f"window must be an integer >= 0, got {window}")
    f = t1[fcol].to_numpy(np.int64)
    fb = t1["frame_before"].to_numpy(np.int64) if "frame_before" in t1 else f - 1
    x = t1["x"].to_numpy(float)
    y = t1["y"].to_numpy(float)
    comp = _burst_components(f, x, y, r, int(window))
    df = pd.DataFrame({"c": comp, "f": f, "fb": fb, "x": x, "y": y})
    g = df.groupby("c")
    first, last, before = g["f"].min(), g["f"].max(), g["fb"].min()
    mx, my, size = g["x"].mean(), g["y"].mean(), g.size()
    df["dx"] = df["x"] - mx.reindex(df["c"]).to_numpy()
    df["dy"] = df["y"] - my.reindex(df["c"]).to_numpy()
    extent = np.hypot(df["dx"], df["dy"]).groupby(df["c"]).max()
    cells_cols = [c for c in ("lost_i", "lost_j", "gained_i", "gained_j") if c in t1]
    if cells_cols:
        melt = pd.DataFrame({"c": np.repeat(comp, len(cells_cols)),
                             "cell": t1[cells_cols].to_numpy().ravel()})
        n_cells = melt[melt["cell"] >= 0].groupby("c")["cell"].nunique()
    else:
        n_cells = pd.Series(0, index=size.index)
    order = np.lexsort((mx.to_numpy(), first.to_numpy()))
    sb, sa = (v.to_numpy()[order] if frames is None else
              np.searchsorted(np.asarray(frames, dtype=np.int64), v.to_numpy()[order])
              for v in (before, last))
    sig_b, sig_a = (_at(c_star, v) for v in (sb, sa))
    nan = np.full(sb.size, np.nan)
    return pd.DataFrame({
        "event": np.arange(sb.size, dtype=np.int64), "step_before": sb, "step_after": sa,
        "gamma_before": nan, "gamma_after": nan, "sigma_before": sig_b, "sigma_after": sig_a,
        "drop": sig_b - sig_a, "size": pd.array(size.to_numpy()[order], dtype="Int64"),
        "energy_drop": nan, "G_before": nan,
        "type": pd.Series([np.nan] * sb.size, dtype=object),
        "frame_first": first.to_numpy()[order], "frame_last": last.to_numpy()[order],
        "x": mx.to_numpy()[order], "y": my.to_numpy()[order],
        "extent": extent.to_numpy()[order],
        "n_cells": n_cells.reindex(size.index).fillna(0).to_numpy(np.int64)[order],
    }, columns=list(BURST_COLUMNS))


def _at(series, idx) -> np.ndarray:
    """``series[idx]`` (NaN out of range, or everywhere without a series)."""
    if series is None:
        return np.full(len(idx), np.nan)
    cs = np.asarray(series, dtype=float)
    ok = (idx >= 0) & (idx < cs.size)
    return np.where(ok, cs[np.clip(idx, 0, max(cs.size - 1, 0))], np.nan)


def _burst_components(f, x, y, r, window) -> np.ndarray:
    """Connected groups of T1s linked when at most ``r`` apart and ``window`` frames."""
    n = f.size
    if n == 0:
        return np.zeros(0, np.int64)
    if np.isfinite(r):
        pts = np.column_stack([x / r, y / r, f / (window if window > 0 else 1e-6)])
        pr = cKDTree(pts).query_pairs(np.sqrt(2.0) + 1e-9, output_type="ndarray")
    else:
        tpts = (f / (window if window > 0 else 1e-6))[:, None]
        pr = cKDTree(tpts).query_pairs(1.0 + 1e-9, output_type="ndarray")
    if pr.size:
        dd = np.hypot(x[pr[:, 0]] - x[pr[:, 1]], y[pr[:, 0]] - y[pr[:, 1]])
        pr = pr[(dd <= r) & (np.abs(f[pr[:, 0]] - f[pr[:, 1]]) <= window)]
    g = coo_matrix((np.ones(len(pr)), (pr[:, 0], pr[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1]


# ----------------------------------------------------------------------------- scoring


def match_t1(detected: pd.DataFrame, truth: pd.DataFrame, *, tolerance: int = 1) -> dict:
    """Match detected T1s to true ones (same id space): recall and precision.

    A detected T1 matches a true one when both name the same lost pair and the same gained pair
    (unordered) and the true ``frame`` lies within ``tolerance`` frames of the detected
    exchange: of its ``frame`` or, when the detected table has ``frame_lost``, of the interval
    ``frame_lost .. frame`` (the four-fold phase, during which the true exchange happened).
    Each true T1 is matched at most once (closest first).

    Parameters
    ----------
    detected, truth : DataFrame
        Columns ``frame, lost_i, lost_j, gained_i, gained_j`` (e.g. :func:`t1_events` with
        ids mapped to the simulator's cells, and the simulator's T1s between rendered frames).
    tolerance : int
        Largest frame difference of a match.

    Returns
    -------
    dict
        ``n_true``, ``n_detected``, ``n_matched``, ``recall`` (matched / true), ``precision``
        (matched / detected; NaN when nothing was detected), ``found`` ((n_true,) bool),
        ``matched`` ((n_detected,) bool).
    """
    def keys(df):
        a = np.sort(df[["lost_i", "lost_j"]].to_numpy(np.int64), axis=1)
        b = np.sort(df[["gained_i", "gained_j"]].to_numpy(np.int64), axis=1)
        return [tuple(v) for v in np.column_stack([a, b])], df["frame"].to_numpy(np.int64)

    kd, fd = keys(detected)
    lo = detected["frame_lost"].to_numpy(np.int64) if "frame_lost" in detected else fd
    kt, ft = keys(truth)
    by_key: dict = {}
    for i, k in enumerate(kt):
        by_key.setdefault(k, []).append(i)
    found = np.zeros(len(kt), bool)
    matched = np.zeros(len(kd), bool)
    cand = []
    for i, k in enumerate(kd):
        for j in by_key.get(k, ()):
            d = max(0, int(lo[i]) - int(ft[j]), int(ft[j]) - int(fd[i]))
            if d <= tolerance:
                cand.append((d, i, j))
    for _, i, j in sorted(cand):
        if not matched[i] and not found[j]:
            matched[i] = found[j] = True
    nt, nd, nm = len(kt), len(kd), int(found.sum())
    return {"n_true": nt, "n_detected": nd, "n_matched": nm,
            "recall": nm / nt if nt else np.nan, "precision": nm / nd if nd else np.nan,
            "found": found, "matched": matched}


