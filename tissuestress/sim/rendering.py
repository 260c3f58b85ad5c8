"""Draw simulator states as labelled images (ground-truth segmentations).

A pixel gets the label ``i + 1`` of the cell whose centre (or periodic image of it) is
nearest to the pixel's sample point: the Voronoi tessellation by definition. The periodic,
sheared plane is drawn over the axis-aligned rectangle ``[0, Lx) x [0, Ly)``, which tiles the
plane under the Lees-Edwards lattice ``a = (Lx, 0)``, ``b = (g Ly, Ly)`` for any tilt g, so every
cell's area appears exactly once (cells crossing the rectangle's sides appear in pieces).

Conventions
-----------
* **Scale.** ``px_per_cell`` is pixels per cell diameter, the diameter being sqrt(A0) with
  ``A0 = Lx Ly / N`` the mean cell area (the junction-graph front end uses the same "pixels per
  sqrt(mean area)"). The pixel is square, of side ``s = Lx / W`` with
  ``W = round(Lx px_per_cell / sqrt(A0))``, so the box width is a whole number of pixels (the
  effective pixels-per-cell differs from the requested one by less than 1/(2W) relative);
  ``H = round(Ly / s)``, exact for a square box.
* **y up.** Row 0 is the top of the box: pixel (row r, column c) samples the model point
  ``x = (c + 1/2) s``, ``y = (H - r - 1/2) s``. With the image front end's convention
  x = column, y = -row (docs/data_model.md), an edge has the same orientation in the image as
  in the model. :func:`to_image_coords` maps model points to that image frame.
* **Boundaries.** ``boundary_width = w > 0`` sets to 0 every pixel whose sample point lies
  within ``w s / 2`` of the boundary of its cell (distance to the nearest bisector of the
  8 nearest other centres), giving lines of width ~w pixels centred on the exact Voronoi
  edges; then any remaining pair of touching pixels of different cells (4-neighbours for
  w < 2, 8-neighbours for w >= 2, only possible with jitter) is split by zeroing one of them,
  so boundary lines always separate cells.
* **Jitter.** ``jitter = j > 0`` displaces every sample point by an independent Gaussian of
  standard deviation ``j`` pixels before assignment: labels change only near boundaries, which
  become ragged like a real segmentation.
* **A real movie's defects** (:mod:`tissuestress.sim.imaging`, applied after drawing, in this
  order): ``fov`` crops a field of view inside the tissue (so cells are cut by the image
  border), ``warp`` wobbles the boundaries smoothly, ``merge`` removes a fraction of the
  boundaries (merged cells), ``split`` cuts a fraction of the cells in two.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from tissuestress.sim import imaging
from tissuestress.sim.state import State

__all__ = ["render", "render_movie", "pixel_size", "image_shape", "to_image_coords"]


def _as_state(state):
    """A :class:`~tissuestress.sim.State` from a State or any object with ``positions``,
    ``box`` and ``gamma`` (checked by the State constructor)."""

    if isinstance(state, State):
        return state
    if not hasattr(state, "positions"):
        raise ValueError(
            f"expected a sim.State (or an object with positions, box, gamma), got "
            f"{type(state).__name__}"
        )
    return State(state.positions, getattr(state, "box", None), getattr(state, "gamma", 0.0))


def _geometry(state, px_per_cell):
    st = _as_state(state)
    px = float(px_per_cell)
    if not (math.isfinite(px) and px >= 1):
        raise ValueError(f"px_per_cell must be a number >= 1, got {px_per_cell}")
    lx, ly = st.box.lx, st.box.ly
    n = st.n
    a0 = lx * ly / n
    w = max(1, round(lx * px / math.sqrt(a0)))
    s = lx / w
    h = max(1, round(ly / s))
    if h * w > 200_000_000:
        raise ValueError(f"image of {h} x {w} pixels is too large; lower px_per_cell")
    return st, lx, ly, st.gamma_box, n, s, h, w


def pixel_size(state, px_per_cell: float = 20) -> float:
    """Side ``s`` of one pixel in model length units (sqrt(A0) = 1 for the default box).

    Parameters
    ----------
    state : sim.State (or any object with ``positions``, ``box``, ``gamma``)
    px_per_cell : float
        Requested pixels per cell diameter sqrt(A0) (>= 1).

    Returns
    -------
    float
    """
    return _geometry(state, px_per_cell)[5]


def image_shape(state, px_per_cell: float = 20) -> tuple[int, int]:
    """``(H, W)`` of :func:`render`'s image for this state and scale."""
    g = _geometry(state, px_per_cell)
    return g[6], g[7]


def to_image_coords(points, state, px_per_cell: float = 20) -> np.ndarray:
    """Map model points to the image frame of the front end: ``x = column``, ``y = -row``.

    Parameters
    ----------
    points : (..., 2) array_like
        Model coordinates (inside the rectangle [0, Lx) x [0, Ly) to land on the image).
    state, px_per_cell
        As for :func:`render`.

    Returns
    -------
    (..., 2) float64
        ``(column, -row)`` in pixels, pixel centres at integer columns/rows.
    """
    _, _, _, _, _, s, h, _ = _geometry(state, px_per_cell)
    p = np.asarray(points, dtype=np.float64)
    col = p[..., 0] / s - 0.5
    row = h - 0.5 - p[..., 1] / s
    return np.stack([col, -row], axis=-1)


def _images(pos, lx, ly, g, layers=2):
    n = pos.shape[0]
    shifts = [(i, j) for j in range(-layers, layers + 1) for i in range(-layers - 1, layers + 2)]
    pts = np.concatenate([pos + [i * lx + j * g * ly, j * ly] for i, j in shifts])
    return pts, np.tile(np.arange(n), len(shifts))


def _boundary_distance(xy, pts, origin, k=9):
    """Distance of each sample point to the boundary of the Voronoi cell containing it."""

    tree = cKDTree(pts)
    d, idx = tree.query(xy, k=k)
    c1 = pts[idx[:, 0]]
    d1sq = d[:, 0] ** 2
    best = np.full(xy.shape[0], np.inf)
    for m in range(1, k):
        cj = pts[idx[:, m]]
        sep = np.hypot(*(cj - c1).T)
        other = origin[idx[:, m]] != origin[idx[:, 0]]
        with np.errstate(divide="ignore", invalid="ignore"):
            dist = (d[:, m] ** 2 - d1sq) / (2.0 * sep)
        best = np.where(other & (sep > 0) & (dist < best), dist, best)
    return origin[idx[:, 0]], best


def _separate(lab, diagonal):
    """Zero one pixel of every touching pair of different non-zero labels (in place)."""
    h, w = lab.shape
    for dr, dc in [(0, 1), (1, 0)] + ([(1, 1), (1, -1)] if diagonal else []):
        a = lab[0 : h - dr, max(0, -dc) : w - max(0, dc)]
        b = lab[dr:h, max(0, dc) : w - max(0, -dc)]
        clash = (a != b) & (a > 0) & (b > 0)
        if clash.any():
            big_a = clash & (a > b)  # zero the pixel with the larger label (deterministic)
            big_b = clash & (b > a)
            a[big_a] = 0
            b[big_b] = 0
    return lab


def render(
    state,
    px_per_cell: float = 20,
    *,
    boundary_width: float = 0,
    jitter: float = 0.0,
    seed=None,
    supersample: int = 1,
    fov=None,
    warp: float = 0.0,
    warp_correlation: float = 3.0,
    merge: float = 0.0,
    split: float = 0.0,
) -> np.ndarray:
    """Labelled image of a state's periodic Voronoi tessellation.

    Parameters
    ----------
    state : sim.State (or any object with ``positions``, ``box``, ``gamma``)
    px_per_cell : float
        Pixels per cell diameter sqrt(A0), A0 = Lx Ly / N (>= 1; >= 10 keeps every cell
        visible in practice). See the module docstring for the exact pixel size.
    boundary_width : float
        Width in pixels of 0-valued boundary lines centred on the Voronoi edges; 0 (default)
        gives touching labels.
    jitter : float
        Standard deviation, in pixels, of a random displacement of every sample point
        (ragged boundaries); 0 for the exact tessellation.
    seed : int or numpy Generator, optional
        Random seed of the jitter.
    supersample : int
        Sample points per pixel side (1 to 8); with boundary_width = 0 the pixel takes the
        majority label of its ``supersample^2`` samples, ties going to the label at the pixel
        centre. Hard labels cannot carry area fractions, so this changes per-cell pixel
        areas very little (measured: mean |error| 1.40 px at supersample 1, 1.39 - 1.43 at 2 - 5,
        N = 100, 20 px per cell); it only smooths where a boundary crosses a pixel. Boundary
        lines are always decided at the pixel centre.
    fov : float or ((int, int), (int, int)), optional
        Field of view: about this many cells in a centred square window
        (:func:`tissuestress.sim.imaging.centred_window`), or ``((row, col), (height,
        width))`` in pixels; default the whole box.
    warp, warp_correlation : float
        Smooth boundary jitter of r.m.s. ``warp`` pixels over ``warp_correlation`` pixels
        (:func:`tissuestress.sim.imaging.warp_boundaries`); 0: none.
    merge : float
        Fraction of the cell-cell boundaries missed (:func:`~tissuestress.sim.imaging.
        merge_boundaries`); 0: none.
    split : float
        Fraction of the cells cut in two by a spurious boundary
        (:func:`~tissuestress.sim.imaging.split_cells`); 0: none.

    Returns
    -------
    (H, W) int32 (int64 if splits need larger labels)
        ``labels[r, c] = i + 1`` for cell i, 0 on boundary lines; row 0 is the top of the box
        (of the field of view with ``fov``). Merged cells keep the smallest label of their
        group; split-off halves get labels above N.

    Raises
    ------
    ValueError
        On invalid arguments (a state that is not a valid :class:`~tissuestress.sim.State`).
    """
    rng = np.random.default_rng(seed)
    lab = _draw(state, px_per_cell, boundary_width, jitter, rng, supersample)
    if fov is None and not (warp or merge or split):
        return lab

    if fov is not None:
        if np.ndim(fov) == 0:
            origin, shape = imaging.centred_window(lab.shape, px_per_cell, float(fov))
        else:
            origin, shape = fov
        lab = imaging.crop(lab, origin, shape)
    return imaging.degrade(lab, warp=warp, warp_correlation=warp_correlation, merge=merge,
                           split=split, line_width=math.ceil(float(boundary_width)), seed=rng)


def _draw(state, px_per_cell, boundary_width, jitter, rng, supersample) -> np.ndarray:
    """The clean render (see :func:`render`)."""

    st, lx, ly, g, n, s, h, w = _geometry(state, px_per_cell)
    boundary_width = float(boundary_width)
    jitter = float(jitter)
    if not (math.isfinite(boundary_width) and boundary_width >= 0):
        raise ValueError(f"boundary_width must be >= 0 pixels, got {boundary_width}")
    if not (math.isfinite(jitter) and jitter >= 0):
        raise ValueError(f"jitter must be >= 0 pixels, got {jitter}")
    ss = int(supersample)
    if ss != supersample or not 1 <= ss <= 8:
        raise ValueError(f"supersample must be an integer from 1 to 8, got {supersample}")
    if n > np.iinfo(np.int32).max - 1:
        raise ValueError("too many cells for int32 labels")
    # State positions are wrapped into [0, Lx) x [0, Ly) (sim.space.wrap)
    pts, origin = _images(np.array(st.positions), lx, ly, g)
    rows, cols = np.mgrid[0:h, 0:w]
    centre = np.column_stack([((cols + 0.5) * s).ravel(), ((h - rows - 0.5) * s).ravel()])
    jit = rng.normal(0.0, jitter * s, centre.shape) if jitter > 0 else None
    if boundary_width > 0:
        xy = centre + jit if jit is not None else centre
        cell, dist = _boundary_distance(xy, pts, origin)
        lab = (cell + 1).astype(np.int32)
        lab[dist <= 0.5 * boundary_width * s] = 0
        lab = lab.reshape(h, w)
        return _separate(lab, diagonal=boundary_width >= 2)
    tree = cKDTree(pts)
    if ss == 1:
        xy = centre + jit if jit is not None else centre
        return (origin[tree.query(xy)[1]] + 1).astype(np.int32).reshape(h, w)
    off = (np.arange(ss) + 0.5) / ss - 0.5  # sub-sample offsets in pixel units
    ox, oy = np.meshgrid(off, -off)
    sub = centre[:, None, :] + s * np.stack([ox.ravel(), oy.ravel()], axis=-1)[None]
    if jit is not None:
        sub = sub + rng.normal(0.0, jitter * s, sub.shape)
    lab = origin[tree.query(sub.reshape(-1, 2))[1]].reshape(-1, ss * ss) + 1
    mid = origin[tree.query(centre + jit if jit is not None else centre)[1]] + 1
    # votes per sample: how many samples share its label, + 1/2 for the pixel-centre label
    votes = (lab[:, :, None] == lab[:, None, :]).sum(axis=2) + 0.5 * (lab == mid[:, None])
    best = lab[np.arange(lab.shape[0]), np.argmax(votes, axis=1)]
    return best.astype(np.int32).reshape(h, w)


def render_movie(states, px_per_cell: float = 20, *, seed=None, **kwargs) -> np.ndarray:
    """Render a sequence of states of one tissue into a ``(T, H, W)`` int32 label movie.

    Parameters
    ----------
    states : iterable of sim.State
        Same N and box in every frame (so the image shape is fixed).
    px_per_cell : float
        As for :func:`render`.
    seed : int, optional
        Seeds one random generator shared by all frames (independent jitter per frame).
    **kwargs
        Passed to :func:`render` (``boundary_width``, ``jitter``, ``supersample``, ``fov``,
        ``warp``, ``warp_correlation``, ``merge``, ``split``): every frame gets its own
        errors.

    Returns
    -------
    (T, H, W) int32 (int64 if any frame's splits need it)
    """
    rng = np.random.default_rng(seed)
    frames = []
    for t, st in enumerate(states):
        im = render(st, px_per_cell, seed=rng, **kwargs)
        if frames and im.shape != frames[0].shape:
            raise ValueError(
                f"frame {t} renders to {im.shape}, frame 0 to {frames[0].shape}: all states "
                "must share N and the box"
            )
        frames.append(im)
    if not frames:
        raise ValueError("render_movie needs at least one state")
    dtype = np.result_type(*[f.dtype for f in frames])
    return np.stack([f.astype(dtype, copy=False) for f in frames])
