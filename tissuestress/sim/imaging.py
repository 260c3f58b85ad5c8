"""Imaging and segmentation-error models on label images (for benchmark movies).

A real movie is not the simulator's periodic box drawn perfectly: it is a window into a larger
tissue, segmented with errors. These pure functions turn a clean label image (e.g. from
:func:`tissuestress.sim.render`) into such a movie, so that the error of a stress estimate can
be measured for given imaging conditions (docs/stress_benchmark.md). Every function takes a
label image (``(H, W)`` int, cells > 0, 0 = boundary line or background) and returns a new one;
none modifies its input; random ones take a ``seed`` (an int, a ``numpy.random.Generator`` or
None) and are reproducible for a given seed.

Models
------
* :func:`crop` — a field of view inside the tissue (cells cut by the window become border
  cells, as in a real image); :func:`centred_window` sizes it by the number of cells in view.
* :func:`warp_boundaries` — boundary jitter: the image is resampled (nearest label) through a
  smooth random displacement field of given r.m.s. amplitude and correlation length, in pixels,
  so boundaries wobble coherently along their length like a real segmentation's, instead of the
  pixel-independent noise of ``render(jitter=...)``.
* :func:`merge_boundaries` — missed boundaries: a given fraction of the cell-cell contacts
  (adjacent label pairs) is removed, the two cells getting one label (chains of removed contacts
  merge several cells); 0-valued boundary lines between merged cells are filled.
* :func:`split_cells` — spurious boundaries: a given fraction of the cells is cut in two by a
  straight line through its pixel centroid at a uniformly random orientation.
* :func:`drop_frame`, :func:`duplicate_frame` — a movie with one frame missing or shown twice,
  with the index of the true frame each output frame shows.
* :func:`degrade` — warp, merge and split in that order, in one call (what ``render``'s options
  use); :func:`degrade_movie` the same per frame with independent random streams.

Adjacency (:func:`adjacent_pairs`): two labels are neighbours when two of their pixels face each
other along a row or a column either directly or across a run of at most ``max_gap`` 0-pixels
(a boundary line up to ``max_gap`` pixels wide).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = [
    "adjacent_pairs",
    "crop",
    "centred_window",
    "warp_boundaries",
    "merge_boundaries",
    "split_cells",
    "drop_frame",
    "duplicate_frame",
    "degrade",
    "degrade_movie",
]


def _labels2d(labels, name="labels") -> np.ndarray:
    arr = np.asarray(labels)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be one 2-D label image (H, W), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} holds no pixels (shape {arr.shape})")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must hold integer labels, got dtype {arr.dtype}")
    if arr.min() < 0:
        raise ValueError(f"{name} has negative labels (min {arr.min()}); labels must be >= 0")
    return arr


def _fraction(x, name) -> float:
    f = float(x)
    if not (math.isfinite(f) and 0.0 <= f <= 1.0):
        raise ValueError(f"{name} must be a fraction in [0, 1], got {x!r}")
    return f


def _gap(max_gap) -> int:
    g = int(max_gap)
    if g != max_gap or g < 0:
        raise ValueError(f"max_gap must be an integer >= 0 (pixels), got {max_gap!r}")
    return g


# ----------------------------------------------------------------------------- adjacency


def _facing(lab: np.ndarray, max_gap: int):
    """Pairs of facing pixels (a, b, gap, axis, row, col of a) along rows and columns.

    Yields, for every gap g in 0..max_gap and both axes, the label arrays of pixels that face
    each other across exactly g 0-pixels (both non-zero, different or not).
    """
    h, w = lab.shape
    for axis in (0, 1):
        n = h if axis == 0 else w
        for g in range(max_gap + 1):
            if g + 1 >= n:
                break
            if axis == 0:
                a, b = lab[: h - g - 1, :], lab[g + 1 :, :]
                mids = [lab[k : h - g - 1 + k, :] for k in range(1, g + 1)]
            else:
                a, b = lab[:, : w - g - 1], lab[:, g + 1 :]
                mids = [lab[:, k : w - g - 1 + k] for k in range(1, g + 1)]
            ok = (a > 0) & (b > 0)
            for m in mids:
                ok &= m == 0
            yield a, b, ok, g, axis


def adjacent_pairs(labels, max_gap: int = 3) -> np.ndarray:
    """The pairs of neighbouring cells of a label image.

    Parameters
    ----------
    labels : (H, W) int array
        Cells > 0; 0 = boundary line or background.
    max_gap : int
        Widest 0-valued boundary line (pixels) across which two labels still touch; 0: only
        directly touching labels.

    Returns
    -------
    (P, 2) int64
        Unique pairs ``(i, j)`` with ``0 < i < j``, sorted.
    """
    lab = _labels2d(labels)
    g = _gap(max_gap)
    if g and not (lab == 0).any():
        g = 0  # touching labels: no line to look across
    keys = []
    for a, b, ok, _, _ in _facing(lab, g):
        sel = ok & (a != b)
        if sel.any():
            lo = np.minimum(a[sel], b[sel]).astype(np.int64)
            hi = np.maximum(a[sel], b[sel]).astype(np.int64)
            keys.append(np.stack([lo, hi], axis=1))
    if not keys:
        return np.zeros((0, 2), np.int64)
    return np.unique(np.concatenate(keys), axis=0)


# ----------------------------------------------------------------------------- field of view


def crop(labels, origin, shape) -> np.ndarray:
    """A field of view: the rectangle of ``shape`` pixels at ``origin`` of an image or movie.

    Parameters
    ----------
    labels : (H, W) or (T, H, W) array
    origin : (int, int)
        Row and column of the window's top-left pixel.
    shape : (int, int)
        Height and width of the window, pixels (>= 1).

    Returns
    -------
    (h, w) or (T, h, w) array, a copy (same dtype). Cells cut by the window's sides keep their
    labels; the junction-graph front end marks their edges as touching the image border.

    Raises
    ------
    ValueError
        If the window does not lie inside the image.
    """
    arr = np.asarray(labels)
    if arr.ndim not in (2, 3):
        raise ValueError(f"crop needs an (H, W) image or (T, H, W) movie, got shape {arr.shape}")
    r0, c0 = (int(v) for v in origin)
    h, w = (int(v) for v in shape)
    H, W = arr.shape[-2:]
    if h < 1 or w < 1:
        raise ValueError(f"the window shape must be at least 1 x 1 pixels, got {shape}")
    if r0 < 0 or c0 < 0 or r0 + h > H or c0 + w > W:
        raise ValueError(
            f"window rows {r0}..{r0 + h - 1}, columns {c0}..{c0 + w - 1} do not fit in the "
            f"{H} x {W} image"
        )
    return arr[..., r0 : r0 + h, c0 : c0 + w].copy()


def centred_window(image_shape, px_per_cell: float, n_cells: float):
    """Origin and shape of a square window holding about ``n_cells`` cells, centred.

    Parameters
    ----------
    image_shape : (int, int)
        ``(H, W)`` of the full image, pixels.
    px_per_cell : float
        Pixels per cell diameter sqrt(mean cell area).
    n_cells : float
        Cells in view: the window's side is ``round(sqrt(n_cells) * px_per_cell)`` pixels.

    Returns
    -------
    origin : (int, int)
    shape : (int, int)

    Raises
    ------
    ValueError
        If that window is larger than the image.
    """
    H, W = (int(v) for v in image_shape)
    px, n = float(px_per_cell), float(n_cells)
    if not (px > 0 and n > 0 and math.isfinite(px) and math.isfinite(n)):
        raise ValueError(f"px_per_cell and n_cells must be positive, got {px_per_cell}, {n_cells}")
    side = max(1, round(math.sqrt(n) * px))
    if side > min(H, W):
        raise ValueError(
            f"a window of {n_cells:g} cells ({side} px at {px:g} px per cell) does not fit in "
            f"the {H} x {W} image"
        )
    return ((H - side) // 2, (W - side) // 2), (side, side)


# ----------------------------------------------------------------------------- jitter


def warp_boundaries(labels, amplitude: float, correlation: float = 3.0, seed=None) -> np.ndarray:
    """Boundary jitter: resample the labels through a smooth random displacement field.

    Pixel ``p`` takes the label at ``p + d(p)`` (nearest pixel; outside the image: the nearest
    edge pixel), ``d`` a Gaussian random field: white noise smoothed by a Gaussian of standard
    deviation ``correlation`` pixels, scaled so that each component has r.m.s. ``amplitude /
    sqrt(2)`` (so ``sqrt(<|d|^2>) = amplitude``). A boundary then moves by about
    ``amplitude / sqrt(2)`` r.m.s. along its normal, coherently over ~``correlation`` pixels.

    Parameters
    ----------
    labels : (H, W) int array
    amplitude : float
        R.m.s. length of the displacement, pixels (>= 0; 0 returns a copy).
    correlation : float
        Correlation length of the field, pixels (> 0). Keep ``amplitude / correlation`` below
        about 1 so that the map stays one-to-one: then no label appears or vanishes except
        cells smaller than the amplitude, and 1-px boundary lines stay closed in practice.
    seed : int, Generator or None

    Returns
    -------
    (H, W) array of the input dtype; its labels are a subset of the input's.
    """

    lab = _labels2d(labels)
    amp, cor = float(amplitude), float(correlation)
    if not (math.isfinite(amp) and amp >= 0):
        raise ValueError(f"amplitude must be >= 0 pixels, got {amplitude!r}")
    if not (math.isfinite(cor) and cor > 0):
        raise ValueError(f"correlation must be > 0 pixels, got {correlation!r}")
    if amp == 0:
        return lab.copy()
    rng = np.random.default_rng(seed)
    h, w = lab.shape
    d = np.empty((2, h, w))
    for k in range(2):
        f = ndimage.gaussian_filter(rng.standard_normal((h, w)), cor, mode="wrap")
        d[k] = f * (amp / math.sqrt(2.0) / max(float(np.sqrt(np.mean(f * f))), 1e-300))
    rows, cols = np.mgrid[0:h, 0:w]
    coords = np.stack([rows + d[0], cols + d[1]])
    return ndimage.map_coordinates(lab, coords, order=0, mode="nearest").astype(lab.dtype)


# ----------------------------------------------------------------------------- merges


def merge_boundaries(labels, fraction: float, seed=None, max_gap: int = 3,
                     return_pairs: bool = False):
    """Missed boundaries: remove a random ``fraction`` of the cell-cell contacts.

    Each neighbouring pair (:func:`adjacent_pairs`) is removed independently with probability
    ``fraction``; the cells of every connected group of removed contacts get the group's
    smallest label (scipy.sparse.csgraph connected components). 0-pixel runs of at most
    ``max_gap`` pixels along a row or column between two pixels of one merged group, i.e. the
    boundary line that was missed, are filled with its label.

    Parameters
    ----------
    labels : (H, W) int array
    fraction : float
        Fraction of contacts removed, in [0, 1].
    seed : int, Generator or None
    max_gap : int
        Widest boundary line, pixels (as in :func:`adjacent_pairs`).
    return_pairs : bool
        Also return the removed pairs.

    Returns
    -------
    merged : (H, W) array of the input dtype
    pairs : (M, 2) int64, only with ``return_pairs``
        The removed contacts ``(i, j)``, ``i < j``.
    """

    lab = _labels2d(labels)
    f = _fraction(fraction, "fraction")
    g = _gap(max_gap)
    rng = np.random.default_rng(seed)
    pairs = adjacent_pairs(lab, g)
    chosen = pairs[rng.random(len(pairs)) < f] if f > 0 else pairs[:0]
    out = lab.copy()
    if len(chosen):
        ids, inv = np.unique(chosen.ravel(), return_inverse=True)
        k = ids.size
        e = inv.reshape(-1, 2)
        adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(k, k))
        _, comp = connected_components(adj, directed=False)
        root = np.full(comp.max() + 1, np.iinfo(np.int64).max, np.int64)
        np.minimum.at(root, comp, ids)
        new_of = root[comp]  # new label of ids[m]
        pos = np.searchsorted(ids, out)
        pos = np.minimum(pos, k - 1)
        hit = (ids[pos] == out) & (out > 0)
        out[hit] = new_of[pos[hit]].astype(out.dtype)
        if g > 0 and (out == 0).any():
            sizes = np.bincount(comp)
            merged_ids = np.unique(root[np.flatnonzero(sizes >= 2)])
            _fill_gaps(out, merged_ids, g)
    return (out, chosen) if return_pairs else out


def _fill_gaps(lab: np.ndarray, ids: np.ndarray, max_gap: int) -> None:
    """Fill (in place) 0-runs of <= max_gap pixels between two pixels of the same label in ids.

    Repeated until nothing changes (a fill along columns can close a run along a row)."""
    for _ in range(4 * max_gap + 4):
        fills = []
        for a, b, ok, g, axis in _facing(lab, max_gap):
            if g == 0:
                continue
            sel = ok & (a == b) & np.isin(a, ids)
            if not sel.any():
                continue
            r, c = np.nonzero(sel)
            for k in range(1, g + 1):
                fills.append((r + k, c, a[sel]) if axis == 0 else (r, c + k, a[sel]))
        if not fills:
            return
        for r, c, v in fills:
            lab[r, c] = v


# ----------------------------------------------------------------------------- splits


def split_cells(labels, fraction: float, seed=None, line_width: int = 0, min_area: int = 16,
                return_cells: bool = False):
    """Spurious boundaries: cut a random ``fraction`` of the cells in two.

    Each cell of at least ``min_area`` pixels is chosen independently with probability
    ``fraction`` and cut by the straight line through its pixel centroid at a uniformly random
    orientation: its pixels on the positive side of the line get a new label (the image's
    largest label + 1, + 2, ...). With ``line_width = w > 0`` the pixels within ``w / 2`` of
    the line are set to 0 (a boundary line, as drawn by ``render(boundary_width=w)``).

    Parameters
    ----------
    labels : (H, W) int array
    fraction : float
        Fraction of the (large enough) cells cut, in [0, 1].
    seed : int, Generator or None
    line_width : int
        Width of the new boundary line, pixels; 0 for touching labels.
    min_area : int
        Cells with fewer pixels are never cut.
    return_cells : bool
        Also return the labels that were cut.

    Returns
    -------
    split : (H, W) array (the input dtype, widened if the new labels need it)
    cut : (K,) int64, only with ``return_cells``
        Labels of the cells that were cut (the new labels are ``max + 1 ... max + K`` in
        this order).
    """

    lab = _labels2d(labels)
    f = _fraction(fraction, "fraction")
    lw = int(line_width)
    if lw != line_width or lw < 0:
        raise ValueError(f"line_width must be an integer >= 0 (pixels), got {line_width!r}")
    rng = np.random.default_rng(seed)
    ids = np.unique(lab)
    ids = ids[ids > 0]
    area = ndimage.sum_labels(np.ones(lab.shape), lab, ids) if ids.size else np.zeros(0)
    pick = (area >= int(min_area)) & (rng.random(ids.size) < f)
    theta = rng.uniform(0.0, np.pi, ids.size)
    cut = ids[pick].astype(np.int64)
    top = int(ids.max()) if ids.size else 0
    need = top + cut.size
    dtype = lab.dtype
    if need > np.iinfo(dtype).max:
        dtype = np.int64
    out = lab.astype(dtype, copy=True)
    if not cut.size:
        return (out, cut) if return_cells else out
    flat = lab.ravel()
    where = np.flatnonzero(np.isin(flat, cut))
    order = np.argsort(flat[where], kind="stable")
    where = where[order]
    starts = np.searchsorted(flat[where], cut)
    ends = np.searchsorted(flat[where], cut, side="right")
    w = lab.shape[1]
    view = out.ravel()
    for k, th in enumerate(theta[pick]):
        px = where[starts[k] : ends[k]]
        r, c = px // w, px % w
        nr, nc = math.cos(th), math.sin(th)  # line normal in (row, col)
        s = (r - r.mean()) * nr + (c - c.mean()) * nc
        view[px[s > 0]] = top + 1 + k
        if lw > 0:
            view[px[np.abs(s) <= 0.5 * lw]] = 0
    return (out, cut) if return_cells else out


# ----------------------------------------------------------------------------- frames


def _movie(movie) -> np.ndarray:
    arr = np.asarray(movie)
    if arr.ndim != 3:
        raise ValueError(f"expected a (T, H, W) movie, got shape {arr.shape}")
    return arr


def drop_frame(movie, t: int):
    """The movie without frame ``t`` (a frame lost in acquisition).

    Parameters
    ----------
    movie : (T, H, W) array, T >= 2
    t : int
        Index of the dropped frame (negative counts from the end).

    Returns
    -------
    movie : (T - 1, H, W) array
    source : (T - 1,) int64
        ``source[k]`` is the index of the input frame shown as output frame k.
    """
    arr = _movie(movie)
    T = arr.shape[0]
    if T < 2:
        raise ValueError("drop_frame needs a movie of at least 2 frames")
    t = int(t)
    if not -T <= t < T:
        raise ValueError(f"frame {t} is not in a movie of {T} frames")
    t %= T
    src = np.delete(np.arange(T, dtype=np.int64), t)
    return arr[src], src


def duplicate_frame(movie, t: int):
    """The movie with frame ``t`` shown twice (a frame saved twice; later frames shift by one).

    Parameters
    ----------
    movie : (T, H, W) array
    t : int
        Index of the duplicated frame (negative counts from the end).

    Returns
    -------
    movie : (T + 1, H, W) array
    source : (T + 1,) int64
        Index of the input frame shown as each output frame.
    """
    arr = _movie(movie)
    T = arr.shape[0]
    t = int(t)
    if not -T <= t < T:
        raise ValueError(f"frame {t} is not in a movie of {T} frames")
    t %= T
    src = np.insert(np.arange(T, dtype=np.int64), t + 1, t)
    return arr[src], src


# ----------------------------------------------------------------------------- all at once


def degrade(labels, *, warp: float = 0.0, warp_correlation: float = 3.0, merge: float = 0.0,
            split: float = 0.0, line_width: int = 0, seed=None) -> np.ndarray:
    """Apply :func:`warp_boundaries`, :func:`merge_boundaries` and :func:`split_cells`, in order.

    Parameters
    ----------
    labels : (H, W) int array
    warp : float
        R.m.s. boundary displacement, pixels (0: none).
    warp_correlation : float
        Its correlation length, pixels.
    merge : float
        Fraction of contacts missed (0: none).
    split : float
        Fraction of cells cut in two (0: none).
    line_width : int
        Width of the boundary lines of the image (0 for touching labels): the width of the
        lines drawn by splits, and merges fill lines up to ``max(line_width, 1) + 2`` pixels.
    seed : int, Generator or None
        One generator drives the three steps in turn.

    Returns
    -------
    (H, W) int array
    """
    rng = np.random.default_rng(seed)
    out = _labels2d(labels)
    if warp > 0:
        out = warp_boundaries(out, warp, warp_correlation, rng)
    if merge > 0:
        out = merge_boundaries(out, merge, rng, max_gap=max(int(line_width), 1) + 2)
    if split > 0:
        out = split_cells(out, split, rng, line_width=line_width)
    return out if out is not labels else out.copy()


def degrade_movie(movie, *, seed=None, **kwargs) -> np.ndarray:
    """:func:`degrade` every frame of a ``(T, H, W)`` movie, each with its own random stream.

    The streams are spawned from ``seed`` (``numpy.random.SeedSequence``), so frame t's errors
    do not depend on the other frames. Returns a ``(T, H, W)`` array (dtype widened to int64 if
    the frames' dtypes differ after splits).
    """
    arr = _movie(movie)
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(
        seed if not isinstance(seed, np.random.Generator) else seed.integers(2**63))
    kids = ss.spawn(arr.shape[0])
    frames = [degrade(arr[t], seed=np.random.default_rng(kids[t]), **kwargs)
              for t in range(arr.shape[0])]
    dtype = np.result_type(*[f.dtype for f in frames])
    return np.stack([f.astype(dtype, copy=False) for f in frames])
