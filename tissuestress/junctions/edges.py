"""Per-frame statistics of edge tables: normalised lengths, C(l), F(ω), polar histograms, θ.

Every function here takes an *edge table* (docs/data_model.md): a DataFrame with at least the
columns ``frame``, ``length`` and ``angle`` (degrees, orientation of the undirected edge) and,
normally, ``interior``. Only interior rows are used unless ``interior_only=False``; rows with
NaN length or angle are dropped with a warning.

Definitions (paper, stress-inference section; docs/physics.md, "Image-side definitions"):

* normalised length ``l = L / mean_t(L)``, the mean taken over the used edges of the frame;
* ``C(l, t)`` = fraction of the frame's edges with ``l_e <= l`` (the empirical c.d.f.);
* ``F(ω, t) = N(ω - Δω, ω + Δω) / N_edges``: fraction of edges whose orientation θ lies in the
  **closed** cone ``|θ - ω|_180 <= Δω``, where ``|·|_180`` is the distance on the circle of
  period 180° (so the cone around ω = 5° also holds edges at 170°–180°);
* the instability exponent θ of the SI ("An exponent of instability"): a power-law fit of the
  c.d.f. of the raw lengths L on ``0.05 < L < 0.5``.

All statistics are vectorised over frames and edges (``np.bincount`` over (frame, grid bin)
pairs): no Python loop over edges or frames.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from tissuestress.junctions.defaults import DELTA_OMEGA

__all__ = [
    "EdgeArrays",
    "EdgeTableWarning",
    "edge_arrays",
    "edge_arrays_from_chunks",
    "normalised_lengths",
    "cumulative_length",
    "orientation_fraction",
    "polar_histogram",
    "instability_exponent",
    "DEFAULT_L_GRID",
    "DEFAULT_OMEGA_GRID",
]

#: Default grid of normalised lengths, l in (0, 1) (paper: "we only focus on the range l < 1").
DEFAULT_L_GRID = np.round(np.arange(0.01, 1.0, 0.01), 10)
#: Default grid of orientations in degrees, ω in [0, 180), 1° steps.
DEFAULT_OMEGA_GRID = np.arange(0.0, 180.0, 1.0)

REQUIRED_COLUMNS = ("frame", "length", "angle")


class EdgeTableWarning(UserWarning):
    """Something in an edge table was dropped or could not be used."""


@dataclass(frozen=True)
class EdgeArrays:
    """The used edges of a table as flat arrays, grouped by frame position.

    Attributes
    ----------
    frames : ndarray, shape (T,), int64
        Sorted distinct frame ids that have at least one used edge.
    index : ndarray, shape (E,), int64 (int32 from :func:`edge_arrays_from_chunks`)
        Position in ``frames`` of each used edge.
    length : ndarray, shape (E,), float64
        Raw edge length L (units of the table).
    angle : ndarray, shape (E,), float64
        Orientation in degrees, wrapped into [0, 180).
    n_edges : ndarray, shape (T,), int64
        Used edges per frame.
    mean_length : ndarray, shape (T,), float64
        Mean raw length per frame.
    row : ndarray, shape (E,), int64 (int32 from :func:`edge_arrays_from_chunks`)
        Positional row of each used edge in the input table.
    warnings : tuple of str
        What was dropped and why.
    """

    frames: np.ndarray
    index: np.ndarray
    length: np.ndarray
    angle: np.ndarray
    n_edges: np.ndarray
    mean_length: np.ndarray
    row: np.ndarray
    warnings: tuple = ()

    @property
    def n_frames(self) -> int:
        """Number of frames T (rows of the per-frame arrays)."""
        return int(self.frames.size)

    @property
    def l(self) -> np.ndarray:  # noqa: E743 - the paper's symbol
        """Normalised lengths l = L / mean_t(L), shape (E,)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.length / self.mean_length[self.index]


def _warn(msgs: list[str], msg: str, warn: bool) -> None:
    msgs.append(msg)
    if warn:
        warnings.warn(msg, EdgeTableWarning, stacklevel=3)


def edge_arrays(table: pd.DataFrame, *, interior_only: bool = True, warn: bool = True) -> EdgeArrays:
    """Validate an edge table and return its used edges as flat arrays.

    Parameters
    ----------
    table : DataFrame
        Edge table with columns ``frame``, ``length``, ``angle`` (degrees) and optionally
        ``interior`` (bool).
    interior_only : bool
        Use only rows with ``interior == True`` (ignored, with a note, when the column is
        absent).
    warn : bool
        Emit :class:`EdgeTableWarning` for dropped rows (the messages are also returned in
        ``EdgeArrays.warnings``).

    Returns
    -------
    EdgeArrays

    Raises
    ------
    ValueError
        Not a DataFrame, a required column missing, non-numeric columns, negative lengths.
    """
    frame, length, angle = _numeric_columns(table)
    msgs: list[str] = []
    keep, bad, no_interior = _kept_rows(table, frame, length, angle, interior_only)
    if no_interior:
        msgs.append("edge table has no 'interior' column: all rows are used")
    if bad.any():
        _warn(msgs, f"dropped {int(bad.sum())} row(s) with NaN/inf frame, length or angle", warn)
    if keep.any() and (length[keep] < 0).any():
        raise ValueError(f"edge table has {int((length[keep] < 0).sum())} negative length(s)")
    if keep.any() and not np.all(frame[keep] == np.round(frame[keep])):
        raise ValueError("edge table column 'frame' must hold integer frame indices")
    row = np.flatnonzero(keep)
    fr = frame[row].astype(np.int64)
    frames, index = np.unique(fr, return_inverse=True)
    index = index.astype(np.int64).ravel()
    length = length[row]
    angle = np.mod(angle[row], 180.0)
    angle[angle >= 180.0] = 0.0  # np.mod(-1e-17, 180) rounds to 180.0
    return finish_arrays(frames, index, length, angle, row, msgs, warn)


def finish_arrays(frames, index, length, angle, row, msgs, warn) -> EdgeArrays:
    """Per-frame counts and mean lengths of the kept rows, and the EdgeArrays."""
    T = frames.size
    n_edges = np.bincount(index, minlength=T).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_length = np.bincount(index, weights=length, minlength=T) / n_edges
    zero = np.flatnonzero(mean_length <= 0)
    if zero.size:
        _warn(msgs, f"frame(s) {frames[zero].tolist()} have only zero-length edges: "
              "normalised lengths are undefined there", warn)
    return EdgeArrays(frames=frames, index=index, length=length, angle=angle, n_edges=n_edges,
                      mean_length=mean_length, row=row, warnings=tuple(msgs))


def _numeric_columns(table) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (N,) float64 ``frame``, ``length`` and ``angle`` of an edge table (checked)."""
    if not isinstance(table, pd.DataFrame):
        raise ValueError(f"an edge table must be a pandas DataFrame, got {type(table).__name__}")
    missing = [c for c in REQUIRED_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(
            f"edge table lacks column(s) {missing}; required: {list(REQUIRED_COLUMNS)} "
            "(see docs/data_model.md)"
        )
    try:
        return tuple(pd.to_numeric(table[c]).to_numpy(dtype=np.float64)
                     for c in ("frame", "length", "angle"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"edge table columns frame/length/angle must be numeric ({exc})") from exc


def _kept_rows(table, frame, length, angle, interior_only: bool):
    """(N,) bool rows used (interior when asked, finite), (N,) bool rows dropped as NaN/inf,
    and whether the ``interior`` column was asked for but is missing."""
    keep = np.ones(len(table), dtype=bool)
    no_interior = False
    if interior_only:
        if "interior" in table.columns:
            interior = table["interior"].to_numpy()
            keep &= pd.notna(interior) & (interior == True)  # noqa: E712 - object columns too
        else:
            no_interior = True
    bad = keep & ~(np.isfinite(frame) & np.isfinite(length) & np.isfinite(angle))
    return keep & ~bad, bad, no_interior


def edge_arrays_from_chunks(chunks, n_rows: int, *, interior_only: bool = True,
                            warn: bool = True, prepare=None) -> EdgeArrays:
    """:func:`edge_arrays` of a table given in chunks, keeping only the used edges' numbers.

    The result equals ``edge_arrays(pd.concat(chunks, ignore_index=True))`` exactly (the same
    values, sums in the same order, the same warnings) except for dtypes: ``index`` and
    ``row`` are int32 when they fit. Memory: 24 bytes per row (32 while building when the
    chunks' frames are not in increasing order), plus one chunk; the table itself is never
    whole in memory.

    Parameters
    ----------
    chunks : iterable of DataFrame
        Consecutive pieces of an edge table (at least ``frame``, ``length``, ``angle`` and
        normally ``interior``), e.g. :meth:`tissuestress.io.edgefile.EdgeFile.iter_chunks`.
    n_rows : int
        Total rows of the chunks (an upper bound is enough): the arrays are allocated once.
    interior_only, warn
        As in :func:`edge_arrays`.
    prepare : callable, optional
        ``prepare(chunk) -> chunk`` applied to each chunk first (e.g. dropping duplicate
        rows); ``row`` then counts positions in the prepared chunks.

    Returns
    -------
    EdgeArrays

    Raises
    ------
    ValueError
        As :func:`edge_arrays`, or more rows than ``n_rows``.
    """
    n_rows = int(n_rows)
    length = np.empty(n_rows)
    angle = np.empty(n_rows)
    small = np.int32 if n_rows < 2**31 else np.int64
    row = np.empty(n_rows, small)
    index = np.empty(n_rows, small)  # frame positions while chunks come in frame order
    seen: list[np.ndarray] = []
    fv = None  # frame ids of the rows, once the chunks are out of order
    n_frames_seen = 0
    msgs: list[str] = []
    n_used = n_bad = n_neg = n_seen = 0
    no_interior = False
    for chunk in chunks:
        if prepare is not None:
            chunk = prepare(chunk)
        frame, ln, an = _numeric_columns(chunk)
        keep, bad, missing_interior = _kept_rows(chunk, frame, ln, an, interior_only)
        no_interior |= missing_interior
        n_bad += int(bad.sum())
        n_neg += int((ln[keep] < 0).sum())
        if keep.any() and not np.all(frame[keep] == np.round(frame[keep])):
            raise ValueError("edge table column 'frame' must hold integer frame indices")
        r = np.flatnonzero(keep)
        k = r.size
        if n_used + k > n_rows:
            raise ValueError(f"the chunks hold more than n_rows = {n_rows} rows")
        s = slice(n_used, n_used + k)
        fr = frame[r].astype(np.int64)
        u, inv = np.unique(fr, return_inverse=True)
        if fv is None and u.size and seen and u[0] <= seen[-1][-1]:  # out of order
            fv = np.empty(n_rows, np.int64)
            fv[:n_used] = np.concatenate(seen)[index[:n_used]]
        if fv is None:
            index[s] = inv.ravel() + n_frames_seen
        else:
            fv[s] = fr
        if u.size:
            seen.append(u)
            n_frames_seen += u.size
        length[s] = ln[r]
        a = np.mod(an[r], 180.0)
        a[a >= 180.0] = 0.0  # np.mod(-1e-17, 180) rounds to 180.0
        angle[s] = a
        row[s] = r + n_seen
        n_used += k
        n_seen += len(chunk)
    if no_interior:
        msgs.append("edge table has no 'interior' column: all rows are used")
    if n_bad:
        _warn(msgs, f"dropped {n_bad} row(s) with NaN/inf frame, length or angle", warn)
    if n_neg:
        raise ValueError(f"edge table has {n_neg} negative length(s)")
    frames = np.unique(np.concatenate(seen)) if seen else np.zeros(0, np.int64)
    if fv is not None:
        for s in range(0, n_used, CHUNK):
            e = min(s + CHUNK, n_used)
            index[s:e] = np.searchsorted(frames, fv[s:e])
        del fv
    index, length, angle, row = index[:n_used], length[:n_used], angle[:n_used], row[:n_used]
    return finish_arrays(frames, index, length, angle, row, msgs, warn)


def _as_arrays(table, interior_only: bool) -> EdgeArrays:
    if isinstance(table, EdgeArrays):
        return table
    return edge_arrays(table, interior_only=interior_only)


def as_grid(values, name: str) -> np.ndarray:
    g = np.asarray(values, dtype=np.float64).ravel()
    if g.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(g)):
        raise ValueError(f"{name} contains NaN or inf")
    return g


#: Edges handled at once by the vectorised counts (bounds their temporary arrays to a few
#: hundred MB however long the movie is).
CHUNK = 1 << 22


def _counts_leq(index: np.ndarray, values: np.ndarray, n_frames: int, queries: np.ndarray,
                strict: bool = False, scale: np.ndarray | None = None) -> np.ndarray:
    """Per-frame counts of values <= q (or < q if ``strict``) for every query q.

    Parameters
    ----------
    index : (E,) int frame position of each value
    values : (E,) float
    n_frames : int
    queries : (Q,) float, any order
    scale : (T,) float, optional
        Divide each value by the ``scale`` of its frame first (normalised lengths); values
        that become NaN are not counted.

    Returns
    -------
    counts : (T, Q) int64

    Notes
    -----
    Works on chunks of :data:`CHUNK` edges, in any order of ``index``, so that its
    temporary arrays do not grow with the movie.
    """
    order = np.argsort(queries, kind="stable")
    q = queries[order]
    nq = q.size
    hist = np.zeros(n_frames * (nq + 1), dtype=np.int64)
    for s in range(0, index.size, CHUNK):
        idx, v = index[s:s + CHUNK], values[s:s + CHUNK]
        if scale is not None:
            with np.errstate(invalid="ignore", divide="ignore"):
                v = v / scale[idx]
            ok = np.isfinite(v)
            if not ok.all():
                idx, v = idx[ok], v[ok]
        # first k with q[k] >= v (v <= q[k] for all k >= b) or q[k] > v for strict
        b = np.searchsorted(q, v, side="right" if strict else "left")
        hist += np.bincount(idx.astype(np.int64) * (nq + 1) + b, minlength=hist.size)
    cum = np.cumsum(hist.reshape(n_frames, nq + 1), axis=1)[:, :nq]
    out = np.empty_like(cum)
    out[:, order] = cum
    return out


def normalised_lengths(table: pd.DataFrame, *, interior_only: bool = True) -> pd.Series:
    """Normalised edge lengths l = L / mean L, the mean taken per frame.

    Parameters
    ----------
    table : DataFrame
        Edge table (docs/data_model.md).
    interior_only : bool
        Use (and normalise by) interior edges only.

    Returns
    -------
    l : Series, float64, indexed like the used rows of ``table``
        Dimensionless. NaN in a frame whose edges all have zero length.
    """
    ea = _as_arrays(table, interior_only)
    return pd.Series(ea.l, index=table.index[ea.row], name="l")


def cumulative_length(table: pd.DataFrame, l_grid=None, *, interior_only: bool = True,
                      return_frames: bool = False):
    """Edge-length cumulative distribution C(l, t) on a grid of normalised lengths.

    ``C(l, t)`` is the fraction of the used edges of frame t with ``L / mean_t(L) <= l``
    (the paper's C(l), evaluated for every frame).

    Parameters
    ----------
    table : DataFrame or EdgeArrays
        Edge table.
    l_grid : array_like, shape (n_l,), optional
        Normalised lengths (dimensionless); default :data:`DEFAULT_L_GRID` (0.01 … 0.99).
    interior_only : bool
        Use interior edges only.
    return_frames : bool
        Also return the frame ids of the rows.

    Returns
    -------
    C : ndarray, shape (T, n_l), float64 in [0, 1]
        Rows follow the sorted frame ids that have used edges.
    frames : ndarray, shape (T,), only if ``return_frames``
    """
    ea = _as_arrays(table, interior_only)
    grid = as_grid(DEFAULT_L_GRID if l_grid is None else l_grid, "l_grid")
    C = cumulative(ea, grid)
    return (C, ea.frames) if return_frames else C


def cumulative(ea: EdgeArrays, grid: np.ndarray) -> np.ndarray:
    if ea.n_frames == 0:
        return np.zeros((0, grid.size))
    counts = _counts_leq(ea.index, ea.length, ea.n_frames, grid, scale=ea.mean_length)
    with np.errstate(invalid="ignore", divide="ignore"):
        C = counts / ea.n_edges[:, None]
    C[~(ea.mean_length > 0)] = np.nan
    return C


def orientation_fraction(table: pd.DataFrame, omega_grid=None,
                         delta_omega: float = DELTA_OMEGA.default, *,
                         interior_only: bool = True, return_frames: bool = False):
    """Fraction F(ω, t) of edges oriented within ±Δω of ω (periodic in 180°).

    ``F(ω, t) = N(ω - Δω, ω + Δω) / N_edges`` (paper, stress-inference section), with the
    **closed** cone ``|θ - ω|_180 <= Δω`` and ``|·|_180`` the distance modulo 180°.

    Parameters
    ----------
    table : DataFrame or EdgeArrays
        Edge table; ``angle`` in degrees.
    omega_grid : array_like, shape (n_ω,), optional
        Cone axes in degrees (taken modulo 180); default 0°, 1°, …, 179°.
    delta_omega : float
        Cone half-width Δω in degrees, ``0 <= Δω``; the paper uses 18° = π/10. For Δω >= 90°
        every edge is inside and F = 1.
    interior_only : bool
        Use interior edges only.
    return_frames : bool
        Also return the frame ids of the rows.

    Returns
    -------
    F : ndarray, shape (T, n_ω), float64 in [0, 1]
    frames : ndarray, shape (T,), only if ``return_frames``
    """
    ea = _as_arrays(table, interior_only)
    grid = np.mod(as_grid(DEFAULT_OMEGA_GRID if omega_grid is None else omega_grid, "omega_grid"),
                  180.0)
    d = float(delta_omega)
    if not np.isfinite(d) or d < 0:
        raise ValueError(f"delta_omega must be a finite angle >= 0 degrees, got {delta_omega!r}")
    F = orientation(ea, grid, d)
    return (F, ea.frames) if return_frames else F


def orientation(ea: EdgeArrays, grid: np.ndarray, d: float) -> np.ndarray:
    T = ea.n_frames
    if T == 0:
        return np.zeros((0, grid.size))
    if d >= 90.0:
        return np.ones((T, grid.size))
    a = grid - d
    b = grid + d
    lo_wrap = a < 0          # cone crosses 0°: [a + 180, 180) ∪ [0, b]
    hi_wrap = b >= 180.0     # cone crosses 180°: [a, 180) ∪ [0, b - 180]
    lo_q = np.where(lo_wrap, a + 180.0, a)
    hi_q = np.where(hi_wrap, b - 180.0, b)
    n = ea.n_edges[:, None]
    le_hi = _counts_leq(ea.index, ea.angle, T, hi_q)                 # #(θ <= hi)
    lt_lo = _counts_leq(ea.index, ea.angle, T, lo_q, strict=True)    # #(θ < lo)
    wrap = lo_wrap | hi_wrap
    counts = np.where(wrap[None, :], le_hi + (n - lt_lo), le_hi - lt_lo)
    return counts / n


def polar_histogram(table: pd.DataFrame, frame: int, l_bins=None, omega_bins=None, *,
                    interior_only: bool = True, density: bool = False):
    """2-D histogram of one frame's edge vectors: normalised length × orientation.

    This is the paper's "polar distribution of cell edge vectors" (Fig. 4a,b): radial
    coordinate l = L / mean L, azimuth the orientation ω in [0°, 180°).

    Parameters
    ----------
    table : DataFrame
        Edge table.
    frame : int
        Frame id (value of the ``frame`` column).
    l_bins : array_like or int, optional
        Bin edges in l (default 0 … 3 in 30 bins) or a number of bins on [0, 3].
    omega_bins : array_like or int, optional
        Bin edges in degrees (default 0 … 180 in 36 bins of 5°) or a number of bins.
    interior_only : bool
        Use interior edges only.
    density : bool
        Return fractions of the frame's edges (sum 1 over bins in range) instead of counts.

    Returns
    -------
    hist : ndarray, shape (len(l_bins) - 1, len(omega_bins) - 1)
        Counts (or fractions); edges beyond the last l bin are not counted.
    l_bins : ndarray
    omega_bins : ndarray
    """
    ea = _as_arrays(table, interior_only)
    l_bins = np.linspace(0.0, 3.0, 31) if l_bins is None else l_bins
    omega_bins = np.linspace(0.0, 180.0, 37) if omega_bins is None else omega_bins
    if np.isscalar(l_bins):
        l_bins = np.linspace(0.0, 3.0, int(l_bins) + 1)
    if np.isscalar(omega_bins):
        omega_bins = np.linspace(0.0, 180.0, int(omega_bins) + 1)
    l_bins = as_grid(l_bins, "l_bins")
    omega_bins = as_grid(omega_bins, "omega_bins")
    if np.any(np.diff(l_bins) <= 0) or np.any(np.diff(omega_bins) <= 0):
        raise ValueError("l_bins and omega_bins must be strictly increasing bin edges")
    pos = np.searchsorted(ea.frames, int(frame))
    if pos >= ea.n_frames or ea.frames[pos] != int(frame):
        raise ValueError(f"frame {frame} has no used edges (frames present: "
                         f"{ea.frames[:10].tolist()}{' …' if ea.n_frames > 10 else ''})")
    sel = ea.index == pos
    hist, _, _ = np.histogram2d(ea.l[sel], ea.angle[sel], bins=[l_bins, omega_bins])
    if density:
        hist = hist / max(int(sel.sum()), 1)
    return hist, l_bins, omega_bins


def instability_exponent(lengths, l_range=(0.05, 0.5), *, normalise: bool = False,
                         n_boot: int = 200, seed: int = 0, ci: float = 0.95):
    """Instability exponent θ from a power-law fit of the c.d.f. of edge lengths.

    Following the SI ("An exponent of instability"), the empirical c.d.f. of the **raw** edge
    lengths L (simulation units, lengths in units of sqrt(A0) with mean cell area A0 = 1) is
    fitted by a power law on ``l_range = (0.05, 0.5)``. The exponent is reported in the
    elastoplastic convention of the main text, density ``p(L) ∝ L^θ``, so that
    ``c.d.f.(L) ∝ L^(θ + 1)``: θ is the log-log slope of the c.d.f. minus one.

    Parameters
    ----------
    lengths : array_like, shape (E,)
        Edge lengths of one state. For image data convert pixels to units of
        sqrt(mean cell area) first, or pass ``normalise=True`` to fit ``l = L / mean L``
        instead (then ``l_range`` is in units of the mean edge length; not the SI's choice).
    l_range : (float, float)
        Open fit interval ``lo < L < hi``.
    normalise : bool
        Divide lengths by their mean before fitting.
    n_boot : int
        Bootstrap resamples of the edges for the interval (0 for none).
    seed : int
        Seed of the bootstrap.
    ci : float
        Coverage of the percentile interval.

    Returns
    -------
    theta : float
        NaN when fewer than 3 distinct lengths fall in the interval.
    interval : (float, float)
        Percentile bootstrap interval of θ (NaN, NaN if ``n_boot == 0`` or undefined).
    """
    L = np.asarray(lengths, dtype=np.float64).ravel()
    L = L[np.isfinite(L)]
    lo, hi = (float(v) for v in l_range)
    if not (0 < lo < hi):
        raise ValueError(f"l_range must satisfy 0 < lo < hi, got {l_range!r}")
    if not 0 < ci < 1:
        raise ValueError(f"ci must be in (0, 1), got {ci!r}")
    if L.size and normalise:
        m = L.mean()
        L = L / m if m > 0 else L * np.nan
    theta = float(_theta_rows(np.sort(L)[None, :], lo, hi)[0]) if L.size else np.nan
    if n_boot <= 0 or not np.isfinite(theta):
        return theta, (np.nan, np.nan)
    rng = np.random.default_rng(seed)
    boot = np.sort(L[rng.integers(0, L.size, size=(int(n_boot), L.size))], axis=1)
    th = _theta_rows(boot, lo, hi)
    th = th[np.isfinite(th)]
    if th.size == 0:
        return theta, (np.nan, np.nan)
    a = (1 - ci) / 2
    return theta, (float(np.quantile(th, a)), float(np.quantile(th, 1 - a)))


def _theta_rows(sorted_rows: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Least-squares slope of log c.d.f. vs log L on (lo, hi), minus one, for each row.

    ``sorted_rows`` has shape (B, n), each row sorted ascending. The empirical c.d.f. at an
    order statistic is #(L <= L_k) / n, so tied values share the top rank of their run.
    """
    B, n = sorted_rows.shape
    pos = np.broadcast_to(np.arange(1, n + 1, dtype=np.float64), (B, n))
    run_end = np.ones((B, n), dtype=bool)
    run_end[:, :-1] = np.diff(sorted_rows, axis=1) != 0
    # rank of each element = rank of the end of its run of equal values
    ranks = np.flip(np.minimum.accumulate(np.flip(np.where(run_end, pos, np.inf), 1), 1), 1)
    mask = (sorted_rows > lo) & (sorted_rows < hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(mask, np.log(np.where(mask, sorted_rows, 1.0)), 0.0)
        y = np.where(mask, np.log(ranks / n), 0.0)
    k = mask.sum(1).astype(np.float64)
    sx, sy = x.sum(1), y.sum(1)
    sxx, sxy = (x * x).sum(1), (x * y).sum(1)
    den = k * sxx - sx * sx
    n_distinct = (mask & run_end).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (k * sxy - sx * sy) / den
    slope[(k < 3) | (n_distinct < 2) | ~(den > 0)] = np.nan
    return slope - 1.0
