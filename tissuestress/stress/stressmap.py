"""Stress maps: C* in windows of the tissue, and the simulator's local tension stress.

C*(t) = C(l*, t) is one number per frame. Here the same statistic is computed in windows of a
chosen size, per frame, at the movie's l* (or a calibration's):

    C*_w(t) = fraction of the used edges of window w in frame t with l = L / <L> <= l*

Method
------
1. **Windows** (:func:`make_windows`). A square grid of side ``a`` (table units) tiling the
   field of view, centred on it so that every window lies inside (``bounds``, default the
   extent of the table's vertices). ``kind="square"``: an edge belongs to the window holding
   its midpoint. ``kind="gaussian"``: every edge has weight
   ``w = exp(-|m - c|^2 / (2 s^2))`` in the window centred at ``c`` (m its midpoint), with
   ``s = a / (2 sqrt(pi))`` so that the Gaussian's effective area ``(sum w)^2 / sum w^2 = 4 pi
   s^2`` equals the square's ``a^2``; weights beyond 4 s are dropped. Window sizes are given in
   **cells**, ``a = size * cell_size``; the cell size (sqrt of the mean cell area, table units)
   is estimated from the table when not given (:func:`estimate_cell_size`).
2. **Normalisation.** ``normalise="window"`` (default): l = L / (weighted) mean length of the
   window's own edges, insensitive to cell size varying across the tissue. ``"frame"``:
   l = L / mean length of all used edges of the frame, as in the movie's C*(t), so that a
   window's C* is the movie's C* restricted to it. The defaults (Gaussian windows, window
   normalisation) were chosen on the calibration seeds of docs/stress_benchmark.md.
3. **Uncertainty.** The Wilson score interval of a binomial proportion with ``n`` the window's
   number of edges (Gaussian: the effective number ``(sum w)^2 / sum w^2``), at coverage
   ``ci``. It treats edges as independent and, with ``normalise="window"``, ignores the
   uncertainty of the window's mean length; an edge bootstrap that re-normalises every
   resample is narrower (the count and the threshold move together), so the interval is
   conservative there (tests).

Ground truth (:func:`local_tension_stress`): the simulator's tension stress restricted to a
window, ``sigma_ab(w) = (1/A_w) sum_{edges in w} T_e l_e^a l_e^b / |l_e|`` with the edge
tension magnitude ``T_e`` (the ``tension`` column of ``sim.edges``, eq. def:tension) and
``A_w = a^2``; for Gaussian windows ``sum_e w_e (...) / (2 pi s^2)``. Summed over a periodic
box it is the tissue's tension stress without the (diagonal) area term, exactly.

Per cell (:func:`cell_values`, :func:`cell_image`): each cell takes the value of the window
whose centre is nearest to its centroid (the mean midpoint of its edges), for colouring cells
by local C* (napari).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from tissuestress.junctions import edges as _edges
from tissuestress.stress.defaults import MAP_KIND, MAP_WINDOW, MIN_EDGES
from tissuestress.stress.significance import wilson_interval

__all__ = [
    "Windows",
    "LocalCStar",
    "StressMapWarning",
    "estimate_cell_size",
    "vertex_extent",
    "make_windows",
    "local_c_star",
    "local_tension_stress",
    "cell_values",
    "cell_image",
]

KINDS = MAP_KIND.choices
NORMALISE = ("frame", "window")
#: Gaussian weights beyond this many standard deviations are dropped.
CUTOFF = 4.0
#: Edges per block of the window search of :func:`window_pairs` (bounds its temporaries).
_PAIR_BLOCK = 1 << 16


class StressMapWarning(UserWarning):
    """A stress map could be computed, but part of it is degenerate (empty windows, ...)."""


def _warn(msgs: list, msg: str) -> None:
    msgs.append(msg)
    warnings.warn(msg, StressMapWarning, stacklevel=3)


# ----------------------------------------------------------------------------- windows


@dataclass(frozen=True)
class Windows:
    """A square grid of windows over a field of view (table units).

    Attributes
    ----------
    kind : {"square", "gaussian"}
    size : float
        Side ``a`` of a square window (the equal-area side of a Gaussian one), table units.
    x0, y0 : float
        Lower-left corner of the grid.
    nx, ny : int
        Windows along x and y; window ``k = iy * nx + ix`` is centred at
        ``(x0 + (ix + 1/2) a, y0 + (iy + 1/2) a)``.
    cell_size : float
        The cell size (table units) that ``size_cells`` refers to.
    """

    kind: str
    size: float
    x0: float
    y0: float
    nx: int
    ny: int
    cell_size: float = 1.0

    @property
    def n(self) -> int:
        """Number of windows nx * ny."""
        return self.nx * self.ny

    @property
    def size_cells(self) -> float:
        """Window side in cells, ``size / cell_size``."""
        return self.size / self.cell_size

    @property
    def sigma(self) -> float:
        """Standard deviation ``a / (2 sqrt(pi))`` of a Gaussian window, table units."""
        return self.size / (2.0 * math.sqrt(math.pi))

    @property
    def area(self) -> float:
        """Window area ``a^2`` (the Gaussian's effective area), table units squared."""
        return self.size * self.size

    def centres(self) -> np.ndarray:
        """Window centres, shape (n, 2), row k = window k."""
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny))
        return np.column_stack([self.x0 + (ix.ravel() + 0.5) * self.size,
                                self.y0 + (iy.ravel() + 0.5) * self.size])

    def locate(self, x, y) -> np.ndarray:
        """Square window holding each point ``(x, y)``; -1 outside the grid. Shape of x."""
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        with np.errstate(invalid="ignore"):
            ix = np.floor((x - self.x0) / self.size)
            iy = np.floor((y - self.y0) / self.size)
        ok = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        k = np.where(ok, iy * self.nx + ix, -1)
        return np.nan_to_num(k, nan=-1).astype(np.int64)

    def nearest(self, x, y) -> np.ndarray:
        """Window whose centre is nearest to each point (clipped to the grid). Shape of x."""
        ix = np.clip(np.floor((np.asarray(x, float) - self.x0) / self.size), 0, self.nx - 1)
        iy = np.clip(np.floor((np.asarray(y, float) - self.y0) / self.size), 0, self.ny - 1)
        return (iy * self.nx + ix).astype(np.int64)

    def to_dict(self) -> dict:
        """JSON-friendly dictionary (``size_cells`` included for readers)."""
        return {"kind": self.kind, "size": self.size, "size_cells": self.size_cells,
                "x0": self.x0, "y0": self.y0, "nx": self.nx, "ny": self.ny,
                "cell_size": self.cell_size}

    @classmethod
    def from_dict(cls, d: dict) -> Windows:
        """Rebuild from :meth:`to_dict` output."""
        try:
            return cls(kind=str(d["kind"]), size=float(d["size"]), x0=float(d["x0"]),
                       y0=float(d["y0"]), nx=int(d["nx"]), ny=int(d["ny"]),
                       cell_size=float(d.get("cell_size", 1.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a stress-map window record: {exc}") from exc


def vertex_extent(table: pd.DataFrame) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` of the finite vertices ``x0, y0, x1, y1`` of an edge table
    (its units); ValueError when there is none."""
    x = np.concatenate([table["x0"].to_numpy(float), table["x1"].to_numpy(float)])
    y = np.concatenate([table["y0"].to_numpy(float), table["y1"].to_numpy(float)])
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        raise ValueError("the edge table has no finite vertex coordinates (x0, y0, x1, y1)")
    return float(x[ok].min()), float(x[ok].max()), float(y[ok].min()), float(y[ok].max())


def _need(table, cols, what):
    if not isinstance(table, pd.DataFrame):
        raise ValueError(f"{what} needs an edge table (pandas DataFrame), got "
                         f"{type(table).__name__}")
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise ValueError(f"{what}: the edge table lacks column(s) {missing} "
                         "(see docs/data_model.md)")


def estimate_cell_size(table: pd.DataFrame) -> float:
    """Cell size sqrt(mean cell area) of an edge table, in its units.

    Per frame: the area of the bounding box of the vertices divided by the number of distinct
    cells, a cell with an edge on the image border (``border`` column) counting 1/2 (it is cut
    by the border); the median over frames.

    Parameters
    ----------
    table : DataFrame
        Edge table with ``frame, cell_i, cell_j, x0, y0, x1, y1`` (and optionally ``border``).

    Returns
    -------
    float
        Table units (pixels for an image table, sqrt(A0) for the simulator).
    """
    _need(table, ["frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1"], "estimate_cell_size")
    if len(table) == 0:
        raise ValueError("estimate_cell_size: the edge table is empty")
    out = []
    for _, tab in table.groupby("frame", sort=True):
        x_lo, x_hi, y_lo, y_hi = vertex_extent(tab)
        cells = np.concatenate([tab["cell_i"].to_numpy(), tab["cell_j"].to_numpy()])
        ids = np.unique(cells)
        n = float(ids.size)
        if "border" in tab.columns:
            b = tab["border"].to_numpy(bool)
            cut = np.unique(np.concatenate([tab["cell_i"].to_numpy()[b],
                                            tab["cell_j"].to_numpy()[b]]))
            n -= 0.5 * cut.size
        area = (x_hi - x_lo) * (y_hi - y_lo)
        if n > 0 and area > 0:
            out.append(math.sqrt(area / n))
    if not out:
        raise ValueError("estimate_cell_size: no frame with cells and a non-zero extent")
    return float(np.median(out))


def make_windows(table: pd.DataFrame | None, size: float, *, kind: str = "square",
                 cell_size: float | None = None, bounds=None) -> Windows:
    """A grid of windows of ``size`` cells over a field of view.

    Parameters
    ----------
    table : DataFrame or None
        Edge table, for the default ``bounds`` and ``cell_size`` (may be None when both are
        given).
    size : float
        Window side in cells (> 0); Gaussian windows have the same effective area.
    kind : {"square", "gaussian"}
    cell_size : float, optional
        sqrt(mean cell area) in table units; default :func:`estimate_cell_size`.
    bounds : (xmin, xmax, ymin, ymax), optional
        Field of view in table units; default the extent of the table's vertices. The grid
        has ``floor(width / a)`` x ``floor(height / a)`` windows, centred in it.

    Returns
    -------
    Windows

    Raises
    ------
    ValueError
        Unknown kind, size <= 0, or a window larger than the field of view.
    """
    MAP_KIND.check(kind, "kind")
    size = float(size)
    if not (math.isfinite(size) and size > 0):
        raise ValueError(f"the window size must be a positive number of cells, got {size!r}")
    if cell_size is None or bounds is None:
        if table is None:
            raise ValueError("make_windows needs a table unless cell_size and bounds are given")
        _need(table, ["x0", "y0", "x1", "y1"], "make_windows")
    cs = estimate_cell_size(table) if cell_size is None else float(cell_size)
    if not (math.isfinite(cs) and cs > 0):
        raise ValueError(f"cell_size must be a positive length, got {cell_size!r}")
    b = vertex_extent(table) if bounds is None else tuple(float(v) for v in bounds)
    if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[1] <= b[0] or b[3] <= b[2]:
        raise ValueError(f"bounds must be (xmin, xmax, ymin, ymax) with min < max, got {bounds}")
    a = size * cs
    # a relative 1e-9 of slack: a side that is n windows up to round-off holds n of them
    nx = int(math.floor((b[1] - b[0]) / a * (1 + 1e-9)))
    ny = int(math.floor((b[3] - b[2]) / a * (1 + 1e-9)))
    if nx < 1 or ny < 1:
        raise ValueError(
            f"a window of {size:g} cells ({a:.4g} table units) does not fit in the field of "
            f"view {b[1] - b[0]:.4g} x {b[3] - b[2]:.4g}"
        )
    x0 = b[0] + max(0.0, 0.5 * ((b[1] - b[0]) - nx * a))
    y0 = b[2] + max(0.0, 0.5 * ((b[3] - b[2]) - ny * a))
    return Windows(kind=kind, size=a, x0=x0, y0=y0, nx=nx, ny=ny, cell_size=cs)


# ----------------------------------------------------------------------------- weights


def _midpoints(table: pd.DataFrame, rows: np.ndarray) -> np.ndarray:
    x = 0.5 * (table["x0"].to_numpy(float)[rows] + table["x1"].to_numpy(float)[rows])
    y = 0.5 * (table["y0"].to_numpy(float)[rows] + table["y1"].to_numpy(float)[rows])
    return np.column_stack([x, y])


def window_pairs(win: Windows, mid: np.ndarray):
    """(edge, window, weight) triples of every edge with a window; arrays of equal length.

    Parameters
    ----------
    win : Windows
    mid : ndarray, shape (E, 2)
        Edge midpoints (table units); rows with a non-finite coordinate get no window.

    Returns
    -------
    e, k : ndarray of int64, shape (P,)
        Row of ``mid`` and window index of every pair, grouped by edge.
    w : ndarray of float64, shape (P,)
        Weight: 1 for square windows (the one window holding the midpoint); for Gaussian
        windows ``exp(-d^2 / 2 s^2)`` for every window centre within ``CUTOFF * s`` of the
        midpoint (d its distance).

    Notes
    -----
    The windows are a regular grid, so the centres near a midpoint are found by arithmetic:
    in grid units (window side 1) a centre within ``rho = CUTOFF * s / a`` lies at most
    ``floor(rho)`` windows before and ``floor(rho) + 1`` after the window below-left of the
    midpoint, per axis; those candidates are tested by distance, ``2**16`` edges at a time.
    """
    if win.kind == "square":
        k = win.locate(mid[:, 0], mid[:, 1])
        e = np.flatnonzero(k >= 0)
        return e, k[e], np.ones(e.size)
    a = win.size
    rho = CUTOFF * win.sigma / a
    idx = np.flatnonzero(np.all(np.isfinite(mid), axis=1))
    # candidate offsets per axis (a superset: round-off only adds candidates tested below)
    off = np.arange(-math.floor(rho + 1e-9), math.floor(1.0 + rho + 1e-9) + 1)
    es, ks, ds = [], [], []
    for b0 in range(0, idx.size, _PAIR_BLOCK):
        rows = idx[b0:b0 + _PAIR_BLOCK]
        gx = (mid[rows, 0] - win.x0) / a - 0.5      # grid units: centre of window i at i
        gy = (mid[rows, 1] - win.y0) / a - 0.5
        ix = np.floor(gx).astype(np.int64)[:, None] + off                  # (n, o)
        iy = np.floor(gy).astype(np.int64)[:, None] + off
        d2 = (gy[:, None] - iy)[:, :, None] ** 2 + (gx[:, None] - ix)[:, None, :] ** 2
        hit = ((d2 <= rho * rho) & ((iy >= 0) & (iy < win.ny))[:, :, None]
               & ((ix >= 0) & (ix < win.nx))[:, None, :])
        r, j, i = np.nonzero(hit)
        es.append(rows[r])
        ks.append(iy[r, j] * win.nx + ix[r, i])
        ds.append(d2[r, j, i])
    if not es:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    d2 = np.concatenate(ds) * (a * a)
    return (np.concatenate(es), np.concatenate(ks),
            np.exp(-0.5 * d2 / (win.sigma * win.sigma)))


# ----------------------------------------------------------------------------- local C*


@dataclass(frozen=True, eq=False)
class LocalCStar:
    """Result of :func:`local_c_star`.

    Attributes
    ----------
    table : DataFrame
        One row per window per frame: ``frame, window, ix, iy, x, y`` (window centre, table
        units), ``n_edges`` (edges in the window; Gaussian: effective number), ``c_star``,
        ``c_star_low, c_star_high`` (Wilson interval), ``used`` (``n_edges >= min_edges``;
        ``c_star`` is NaN otherwise).
    windows : Windows
    l_star : float
    normalise : str
    warnings : tuple of str
    params : dict
    """

    table: pd.DataFrame
    windows: Windows
    l_star: float
    normalise: str
    warnings: tuple = ()
    params: dict = field(default_factory=dict)

    @property
    def frames(self) -> np.ndarray:
        """Frame ids of the table, sorted."""
        return np.unique(self.table["frame"].to_numpy())

    def grid(self, frame=None, column: str = "c_star") -> np.ndarray:
        """``column`` of one frame as an (ny, nx) array, row 0 at the **top** (largest y).

        ``frame=None`` gives the mean over frames (NaN-aware). Ready for ``imshow``.
        """
        tab = self.table if frame is None else self.table[self.table["frame"] == frame]
        if frame is not None and tab.empty:
            raise ValueError(f"frame {frame} is not in the stress map")
        g = tab.groupby("window")[column].mean() if frame is None else tab.set_index(
            "window")[column]
        out = np.full(self.windows.n, np.nan)
        out[g.index.to_numpy()] = g.to_numpy()
        return out.reshape(self.windows.ny, self.windows.nx)[::-1]

    def series(self, column: str = "c_star") -> pd.DataFrame:
        """``column`` as a (frames x windows) DataFrame."""
        return self.table.pivot(index="frame", columns="window", values=column)

    def to_dict(self) -> dict:
        """JSON-friendly summary (no per-window table)."""
        return {"l_star": float(self.l_star), "normalise": self.normalise,
                "windows": self.windows.to_dict(), "n_frames": int(self.frames.size),
                "n_rows": int(len(self.table)), "n_used": int(self.table["used"].sum()),
                "warnings": list(self.warnings), "params": self.params}

    @classmethod
    def from_dict(cls, d: dict, table: pd.DataFrame) -> LocalCStar:
        """Rebuild from :meth:`to_dict` output and the per-window table (e.g. read back)."""
        if not isinstance(d, dict) or "windows" not in d or "l_star" not in d:
            raise ValueError("not a stress-map record (needs 'windows' and 'l_star')")
        _need(table, ["frame", "window", "c_star", "used"], "LocalCStar.from_dict")
        return cls(table=table, windows=Windows.from_dict(d["windows"]),
                   l_star=float(d["l_star"]), normalise=str(d.get("normalise", "frame")),
                   warnings=tuple(d.get("warnings", ())), params=dict(d.get("params", {})))


def local_c_star(table: pd.DataFrame, l_star: float, *, window=MAP_WINDOW.default,
                 kind: str = MAP_KIND.default,
                 cell_size: float | None = None, bounds=None, normalise: str = "window",
                 min_edges: int = MIN_EDGES.default, interior_only: bool = True,
                 ci: float = 0.95) -> LocalCStar:
    """C* = C(l*) in windows of the tissue, per frame (a stress map).

    Parameters
    ----------
    table : DataFrame
        Edge table of a movie (docs/data_model.md): ``frame, length, angle, x0, y0, x1, y1``
        (and ``interior``, ``cell_i``, ``cell_j`` for the default cell size).
    l_star : float
        Normalised critical length, e.g. ``infer(table).l_star`` or a calibration's.
    window : float or Windows
        Window side in cells (see :func:`make_windows`), or a ready grid (then ``kind``,
        ``cell_size`` and ``bounds`` are ignored): pass the same :class:`Windows` to
        :func:`local_tension_stress` to compare with the truth.
    kind : {"gaussian", "square"}
        Window shape (default Gaussian: it tracks the local stress better than a square of
        the same effective area, docs/stress_benchmark.md).
    cell_size : float, optional
        sqrt(mean cell area), table units; default estimated from the table.
    bounds : (xmin, xmax, ymin, ymax), optional
        Field of view; default the extent of the vertices.
    normalise : {"window", "frame"}
        Normalise lengths by the window's own mean length (default) or by the frame's mean,
        as the movie's C*. The window's own mean makes a region of larger or smaller cells
        (e.g. a different p0) read like the rest at the same stress, and tracks the local
        stress at least as well (docs/stress_benchmark.md).
    min_edges : int
        Windows with fewer edges (effective number for Gaussian ones) get NaN (``used`` False).
    interior_only : bool
        Use interior edges only (default), as :func:`tissuestress.stress.inference.infer`.
    ci : float
        Coverage of the Wilson intervals.

    Returns
    -------
    LocalCStar

    Raises
    ------
    ValueError
        Missing columns, non-finite l*, bad options, or no usable edge.
    """

    _need(table, ["frame", "length", "angle", "x0", "y0", "x1", "y1"], "local_c_star")
    l_star = float(l_star)
    if not math.isfinite(l_star):
        raise ValueError(f"l_star must be finite, got {l_star!r} (did infer find no l*?)")
    if normalise not in NORMALISE:
        raise ValueError(f"normalise must be one of {NORMALISE}, got {normalise!r}")
    if not 0 < ci < 1:
        raise ValueError(f"ci must be in (0, 1), got {ci!r}")
    win = window if isinstance(window, Windows) else make_windows(
        table, window, kind=kind, cell_size=cell_size, bounds=bounds)
    ea = _edges.edge_arrays(table, interior_only=interior_only, warn=False)
    msgs: list[str] = []
    for m in ea.warnings:
        _warn(msgs, m)
    if ea.row.size == 0:
        raise ValueError("local_c_star: the edge table has no usable edges")
    mid = _midpoints(table, ea.row)
    e, k, w = window_pairs(win, mid)
    T, W = ea.n_frames, win.n
    g = ea.index[e] * W + k
    L = ea.length[e]
    sw = np.bincount(g, w, T * W)
    sw2 = np.bincount(g, w * w, T * W)
    if normalise == "frame":
        with np.errstate(invalid="ignore", divide="ignore"):
            lnorm = L / ea.mean_length[ea.index[e]]
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            wmean = np.bincount(g, w * L, T * W) / sw
            lnorm = L / wmean[g]
    short = np.bincount(g, w * (lnorm <= l_star), T * W)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = short / sw
        n = np.where(sw2 > 0, sw * sw / sw2, 0.0)
    used = n >= int(min_edges)
    c[~used] = np.nan
    lo, hi = wilson_interval(c * n, n, ci)
    cen = win.centres()
    kk = np.tile(np.arange(W), T)
    out = pd.DataFrame({
        "frame": np.repeat(ea.frames, W), "window": kk, "ix": kk % win.nx, "iy": kk // win.nx,
        "x": cen[kk, 0], "y": cen[kk, 1], "n_edges": n, "c_star": c, "c_star_low": lo,
        "c_star_high": hi, "used": used,
    })
    n_unused = int((~used).sum())
    if n_unused:
        _warn(msgs, f"{n_unused} of {used.size} window-frames have fewer than {min_edges} "
              f"edges (C* = NaN there); window side {win.size_cells:.3g} cells")
    params = {"kind": win.kind, "size_cells": win.size_cells, "min_edges": int(min_edges),
              "interior_only": bool(interior_only), "ci": float(ci)}
    return LocalCStar(table=out, windows=win, l_star=l_star, normalise=normalise,
                      warnings=tuple(msgs), params=params)


# ----------------------------------------------------------------------------- ground truth


def local_tension_stress(table: pd.DataFrame, windows: Windows) -> pd.DataFrame:
    """The simulator's tension stress in windows, per frame (ground truth of a stress map).

    ``sigma_ab(w) = (1/A_w) sum_{e in w} T_e d_a d_b / |d|`` over the edges whose midpoint is
    in square window w (d the edge vector ``(x1 - x0, y1 - y0)``, ``T_e`` the ``tension``
    column), ``A_w = a^2``; Gaussian windows weight edge e by ``exp(-|m_e - c_w|^2 / 2 s^2)``
    and divide by ``2 pi s^2``. All rows with a finite tension are used (the simulator's
    edges are all interior).

    Parameters
    ----------
    table : DataFrame
        Edge table with ``frame, x0, y0, x1, y1, tension`` (``sim.edges(states, p0=...)``),
        coordinates in the units of ``windows``.
    windows : Windows

    Returns
    -------
    DataFrame
        ``frame, window, sigma_xy, sigma_xx, sigma_yy, n_edges`` (stress in tension units per
        table length unit; 0 in a window without edges).
    """
    _need(table, ["frame", "x0", "y0", "x1", "y1", "tension"], "local_tension_stress")
    if not isinstance(windows, Windows):
        raise ValueError(f"windows must be a stressmap.Windows, got {type(windows).__name__}")
    ten = table["tension"].to_numpy(float)
    rows = np.flatnonzero(np.isfinite(ten))
    if rows.size == 0:
        raise ValueError("local_tension_stress: no finite tension (pass p0 to sim.edges)")
    frames, fi = np.unique(table["frame"].to_numpy()[rows], return_inverse=True)
    dx = table["x1"].to_numpy(float)[rows] - table["x0"].to_numpy(float)[rows]
    dy = table["y1"].to_numpy(float)[rows] - table["y0"].to_numpy(float)[rows]
    ln = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(ln > 0, ten[rows] / ln, 0.0)
    e, k, w = window_pairs(windows, _midpoints(table, rows))
    T, W = frames.size, windows.n
    g = fi[e] * W + k
    norm_area = windows.area if windows.kind == "square" else 2 * math.pi * windows.sigma ** 2
    out = {"frame": np.repeat(frames, W), "window": np.tile(np.arange(W), T)}
    for name, comp in (("sigma_xy", dx * dy), ("sigma_xx", dx * dx), ("sigma_yy", dy * dy)):
        out[name] = np.bincount(g, w * f[e] * comp[e], T * W) / norm_area
    out["n_edges"] = np.bincount(g, w, T * W)
    return pd.DataFrame(out)


# ----------------------------------------------------------------------------- per cell


def cell_values(table: pd.DataFrame, local: LocalCStar, column: str = "c_star") -> pd.DataFrame:
    """Each cell's value of the window nearest to its centroid, per frame.

    Parameters
    ----------
    table : DataFrame
        The edge table the map was made from (all rows, border edges included, give the cell
        centroids: the mean midpoint of each cell's edges).
    local : LocalCStar
    column : str
        Column of ``local.table`` to give the cells.

    Returns
    -------
    DataFrame
        ``frame, cell, x, y, window, <column>`` (one row per cell per frame).
    """
    _need(table, ["frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1"], "cell_values")
    if column not in local.table.columns:
        raise ValueError(f"column {column!r} is not in the stress map table")
    rows = np.arange(len(table))
    mid = _midpoints(table, rows)
    fr = table["frame"].to_numpy()
    both = pd.DataFrame({
        "frame": np.concatenate([fr, fr]),
        "cell": np.concatenate([table["cell_i"].to_numpy(), table["cell_j"].to_numpy()]),
        "x": np.concatenate([mid[:, 0], mid[:, 0]]), "y": np.concatenate([mid[:, 1], mid[:, 1]]),
    })
    cells = both.groupby(["frame", "cell"], sort=True)[["x", "y"]].mean().reset_index()
    cells["window"] = local.windows.nearest(cells["x"].to_numpy(), cells["y"].to_numpy())
    val = local.table.set_index(["frame", "window"])[column]
    key = pd.MultiIndex.from_arrays([cells["frame"], cells["window"]])
    cells[column] = val.reindex(key).to_numpy()
    return cells


def cell_image(labels, cells: pd.DataFrame, column: str = "c_star") -> np.ndarray:
    """A float image of each pixel's cell value (e.g. local C*), for display.

    Parameters
    ----------
    labels : (H, W) or (T, H, W) int array
        The label movie the edge table was made from (frame t = index t).
    cells : DataFrame
        :func:`cell_values` output (``frame, cell, <column>``).
    column : str

    Returns
    -------
    (H, W) or (T, H, W) float32, NaN on 0-pixels and cells without a value.
    """
    lab = np.asarray(labels)
    single = lab.ndim == 2
    if single:
        lab = lab[None]
    if lab.ndim != 3 or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be an integer (H, W) or (T, H, W) array, got "
                         f"{lab.dtype} {lab.shape}")
    if column not in cells.columns:
        raise ValueError(f"column {column!r} is not in the cell table")
    out = np.full(lab.shape, np.nan, np.float32)
    for t in range(lab.shape[0]):
        sub = cells[cells["frame"] == t]
        if sub.empty:
            continue
        order = np.argsort(sub["cell"].to_numpy(np.int64), kind="stable")
        ids = sub["cell"].to_numpy(np.int64)[order]
        vals = sub[column].to_numpy(np.float32)[order]
        pos = np.minimum(np.searchsorted(ids, lab[t]), ids.size - 1)
        hit = (ids[pos] == lab[t]) & (lab[t] > 0)
        out[t][hit] = vals[pos[hit]]
    return out[0] if single else out
