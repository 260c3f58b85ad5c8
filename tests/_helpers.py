"""Shared test helpers: synthetic label movies, hand-made edge tables, simulator residuals.

Import as ``from tests._helpers import ...`` (the tests and benchmarks/bench_graph.py do).

* **Label movies.** :func:`nearest_labels` (nearest-centre labels of given centres),
  :func:`voronoi_movie` (jittered centres under simple shear, one frame per strain),
  :func:`render_voronoi` (a *periodic* Voronoi tessellation with its exact edges, for the
  front-end accuracy tests) with :func:`match_edges`, :func:`angle_error`, :func:`ks_distance`.
* **Edge tables** (docs/data_model.md columns): :func:`table` (given lengths and angles),
  :func:`stress_table` (a short ~135 degree population that follows a known stress).
* **Simulator.** :func:`max_force` (max_i |F_i|, the residual FIRE stops on).

Periodic Voronoi conventions (:func:`render_voronoi`): N points in a periodic square box of
side ``L = sqrt(N)`` (mean cell area 1), so *pixels per cell diameter* ``s`` (pixels per
sqrt(mean cell area)) is pixels per model unit. The image is one period,
``H = W = round(L s)`` pixels; pixel ``(r, c)`` is centred at model point
``X = (c + 0.5) / s, Y = L - (r + 0.5) / s`` (y up), i.e. at graph coordinates
``x = c, y = -r``. Cell ``k`` (0-based point index) gets label ``k + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats
from scipy.spatial import Voronoi, cKDTree


@dataclass(frozen=True, eq=False)
class Rendered:
    """A rendered periodic Voronoi tessellation and its exact edges in graph coordinates.

    Attributes
    ----------
    labels : (H, W) int32
    points : (N, 2) model coordinates
    scale : float, pixels per model unit (= pixels per cell diameter)
    edges : (M, 4) float64, exact edges ``x0, y0, x1, y1`` in graph pixels (x = column,
        y = -row), only those lying entirely inside the image
    cells : (M, 2) int64, labels of the two cells of each exact edge, smaller first
    """

    labels: np.ndarray
    points: np.ndarray
    scale: float
    edges: np.ndarray
    cells: np.ndarray

    @property
    def length(self) -> np.ndarray:
        d = self.edges[:, 2:] - self.edges[:, :2]
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def angle(self) -> np.ndarray:
        d = self.edges[:, 2:] - self.edges[:, :2]
        return np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180.0

    def interior_mask(self, margin: float = 1.5) -> np.ndarray:
        """Exact edges whose both ends lie at least ``margin`` px inside the image."""
        h, w = self.labels.shape
        x = self.edges[:, [0, 2]]
        y = -self.edges[:, [1, 3]]  # row coordinate
        lo = -0.5 + margin
        return (
            (x >= lo).all(1) & (x <= w - 0.5 - margin).all(1)
            & (y >= lo).all(1) & (y <= h - 0.5 - margin).all(1)
        )


def render_voronoi(n_cells: int, px_per_cell: float, seed: int = 0, points=None) -> Rendered:
    """Render a periodic Voronoi tessellation of random points by nearest-centre assignment.

    Parameters
    ----------
    n_cells : int
        Number of cells N (box side sqrt(N)).
    px_per_cell : float
        Pixels per cell diameter (per sqrt of the mean cell area); the image side is
        ``round(sqrt(N) * px_per_cell)`` and the exact scale is adjusted to it.
    seed : int
        Seed of the uniform random points (ignored when ``points`` is given).
    points : (N, 2) array, optional
        Model coordinates in ``[0, sqrt(N))^2``.
    """
    box = np.sqrt(n_cells)
    if points is None:
        points = np.random.default_rng(seed).uniform(0.0, box, size=(n_cells, 2))
    points = np.asarray(points, dtype=float) % box
    size = int(round(box * px_per_cell))
    scale = size / box
    centres = (np.arange(size) + 0.5) / scale
    xx, yy = np.meshgrid(centres, box - centres)  # rows: Y decreasing downwards
    tree = cKDTree(points, boxsize=box)
    _, idx = tree.query(np.column_stack([xx.ravel(), yy.ravel()]))
    labels = (idx.reshape(size, size) + 1).astype(np.int32)

    shifts = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=float) * box
    tiled = (points[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    vor = Voronoi(tiled)
    rp = vor.ridge_points
    rv = np.array(vor.ridge_vertices)
    finite = (rv >= 0).all(1)
    rp, rv = rp[finite], rv[finite]
    a = vor.vertices[rv[:, 0]]
    b = vor.vertices[rv[:, 1]]
    inside = ((a >= 0) & (a <= box)).all(1) & ((b >= 0) & (b <= box)).all(1)
    a, b, rp = a[inside], b[inside], rp[inside]
    cells = np.sort(rp % n_cells, axis=1) + 1
    keep = cells[:, 0] != cells[:, 1]
    a, b, cells = a[keep], b[keep], cells[keep]

    def to_graph(p):
        return np.column_stack([p[:, 0] * scale - 0.5, p[:, 1] * scale - size + 0.5])

    edges = np.hstack([to_graph(a), to_graph(b)])
    return Rendered(labels=labels, points=points, scale=scale, edges=edges,
                    cells=cells.astype(np.int64))


def match_edges(rendered: Rendered, table, margin: float = 1.5, min_length: float = 0.0):
    """Match extracted edges one to one to exact interior edges.

    An exact edge is matched to the extracted edge with the same cell pair whose midpoint is
    nearest (each extracted edge used at most once, pairs taken in order of distance).

    Returns
    -------
    dict with arrays over the exact interior edges longer than ``min_length``:
    ``true_length``, ``true_angle``, ``found`` (bool), ``length`` and ``angle`` of the match
    (NaN where not found).
    """
    sel = rendered.interior_mask(margin) & (rendered.length > min_length)
    te = rendered.edges[sel]
    tc = rendered.cells[sel]
    tmid = 0.5 * (te[:, :2] + te[:, 2:])
    ext = np.column_stack([table["x0"], table["y0"], table["x1"], table["y1"]])
    emid = 0.5 * (ext[:, :2] + ext[:, 2:])
    ecells = np.column_stack([table["cell_i"], table["cell_j"]])
    bykey: dict[tuple[int, int], list[int]] = {}
    for k, (i, j) in enumerate(ecells):
        bykey.setdefault((int(i), int(j)), []).append(k)
    cand = []
    for t, (i, j) in enumerate(tc):
        for k in bykey.get((int(i), int(j)), []):
            cand.append((float(np.hypot(*(tmid[t] - emid[k]))), t, k))
    cand.sort()
    match = np.full(len(te), -1)
    used = np.zeros(len(ext), dtype=bool)
    for dist, t, k in cand:
        if match[t] < 0 and not used[k] and dist < 0.5 * np.hypot(*(te[t, 2:] - te[t, :2])) + 2:
            match[t] = k
            used[k] = True
    found = match >= 0
    length = np.full(len(te), np.nan)
    angle = np.full(len(te), np.nan)
    length[found] = np.asarray(table["length"])[match[found]]
    angle[found] = np.asarray(table["angle"])[match[found]]
    d = te[:, 2:] - te[:, :2]
    return {
        "true_length": np.hypot(d[:, 0], d[:, 1]),
        "true_angle": np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180.0,
        "found": found,
        "length": length,
        "angle": angle,
    }


def angle_error(a, b):
    """Smallest difference between undirected orientations in degrees, in [0, 90]."""
    d = np.abs(np.asarray(a) - np.asarray(b)) % 180.0
    return np.minimum(d, 180.0 - d)


def ks_distance(x, y) -> float:
    """Kolmogorov distance between the empirical c.d.f.s of two samples (``scipy.stats.ks_2samp``
    statistic)."""
    return float(stats.ks_2samp(np.asarray(x, float), np.asarray(y, float)).statistic)


# ----------------------------------------------------------------------------- label movies


def nearest_labels(centres, shape) -> np.ndarray:
    """Nearest-centre label image; centres in graph coordinates (x = column, y = -row).

    Returns (H, W) int32 with label k + 1 for centre k (every pixel labelled, no boundaries).
    """
    rr, cc = np.indices(shape)
    _, idx = cKDTree(np.asarray(centres, float)).query(np.column_stack([cc.ravel(),
                                                                        -rr.ravel()]))
    return (idx.reshape(shape) + 1).astype(np.int32)


def voronoi_movie(n_frames=4, shape=(96, 112), n_cells=45, shear=0.08, seed=1) -> np.ndarray:
    """(T, H, W) int32 labels 1..n: nearest-centre Voronoi of jittered centres, sheared in t.

    Centres on a jittered square grid covering the image; frame t moves every centre by
    ``shear * t * (row - H/2)`` along the columns (simple shear, strain ``shear * t``); every
    pixel belongs to a cell (gapless labels, no boundary pixels).
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    side = int(np.ceil(np.sqrt(n_cells)))
    gy, gx = np.meshgrid((np.arange(side) + 0.5) * h / side, (np.arange(side) + 0.5) * w / side,
                         indexing="ij")
    centres = np.column_stack([gy.ravel(), gx.ravel()])[:n_cells]
    centres += rng.uniform(-0.3, 0.3, centres.shape) * np.array([h, w]) / side
    frames = []
    for t in range(n_frames):
        c = centres.copy()
        c[:, 1] += shear * t * (c[:, 0] - h / 2)
        frames.append(nearest_labels(np.column_stack([c[:, 1], -c[:, 0]]), shape))
    return np.stack(frames)


# ----------------------------------------------------------------------------- edge tables


def table(frames, lengths, angles, interior=None) -> pd.DataFrame:
    """Edge table with the given frame ids, lengths and angles (degrees); other columns dummy."""
    n = len(frames)
    return pd.DataFrame({
        "frame": np.asarray(frames, np.int64), "cell_i": np.zeros(n, np.int64),
        "cell_j": np.ones(n, np.int64), "x0": 0.0, "y0": 0.0, "x1": 0.0, "y1": 0.0,
        "length": np.asarray(lengths, float), "angle": np.asarray(angles, float),
        "interior": np.ones(n, bool) if interior is None else np.asarray(interior, bool),
    })  # fmt: skip


def stress_table(T=40, E_per=400, seed=0, noise=0.05):
    """Random edges whose short, ~135 degree population grows with a known stress sigma(t).

    Returns ``(table, sigma)``: the edge table (T frames of E_per edges) and sigma (T,).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(T)
    sigma = np.sin(2 * np.pi * t / T * 1.5) + noise * rng.standard_normal(T)
    p = 0.1 + 0.3 * (sigma - sigma.min()) / np.ptp(sigma)
    fr, L, A = [], [], []
    for i in range(T):
        short = rng.random(E_per) < p[i]
        A.append(np.where(short, rng.normal(135, 8, E_per), rng.uniform(0, 180, E_per)) % 180)
        L.append(np.where(short, rng.uniform(0.05, 0.5, E_per), 1.2 * rng.gamma(8, 1 / 8, E_per)))
        fr.append(np.full(E_per, i))
    return table(np.concatenate(fr), np.concatenate(L), np.concatenate(A)), sigma


# ----------------------------------------------------------------------------- simulator


def max_force(state, p0, kappa_a=0.0) -> float:
    """max_i |F_i| of a simulator state (the residual of ``sim.minimize``'s default criterion)."""
    from tissuestress import sim

    return float(np.hypot(*sim.forces(state, p0, kappa_a).T).max())
