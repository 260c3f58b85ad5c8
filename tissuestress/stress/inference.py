"""Image-only stress inference: the R_{C,F} map, l*, ω*, C*(t), stress checks, calibrations.

The method of the paper's stress-inference section:

1. per frame t, the edge-length c.d.f. ``C(l, t)`` and the orientation fraction ``F(ω, t)``
   (:mod:`tissuestress.junctions.edges`);
2. the map ``R_{C(l),F(ω)}``: Pearson correlation **over the frames of a movie** between the
   series ``C(l, ·)`` and ``F(ω, ·)``, on a grid l ∈ (0, 1), ω ∈ [0°, 180°);
3. its maximiser ``(l*, ω*)`` and value ``R_max``; the stress proxy ``C*(t) = C(l*, t)``.

With a known stress series σ(t) (simulator, or a measurement), :func:`stress_correlations`
gives the curves ``R_{σ,C(l)}`` and ``R_{σ,F(ω)}`` and their maximisers, so that the image-only
l* can be checked against the stress-based one (paper: l* ≈ 0.61, ω* ≈ 120°, R > 0.9).

Uncertainty (all seeded, reproducible):

* ``l*``, ``ω*``, ``R_max``: percentile bootstrap over **frames** (frames resampled with
  replacement, the whole map recomputed for each resample as a weighted correlation);
* ``C*(t)``: percentile bootstrap over the **edges within each frame** at fixed l* (edges
  resampled with replacement and l re-normalised by the resample's mean length).

Calibrations (SI, "Modeling tissue stress as a function of edge length critical cumulative
distribution"): ``σ = m_exp e^{α C*}`` and ``σ = m_pow C*^β``, see :func:`fit_exponential`.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar
from scipy.special import ndtr, ndtri

from tissuestress.io import write_json
from tissuestress.junctions import edges as _edges
from tissuestress.junctions.defaults import DELTA_OMEGA
from tissuestress.stress import kernels
from tissuestress.stress import significance as _sig
from tissuestress.stress.defaults import (
    DETREND,
    MIN_EDGES,
    N_BOOT,
    N_SURROGATES,
    SEED,
    SURROGATE,
)

__all__ = [
    "InferenceWarning",
    "InferenceResult",
    "StressCorrelation",
    "Calibration",
    "infer",
    "DuplicateDropper",
    "correlation_map",
    "stress_correlations",
    "fit_exponential",
    "fit_power_law",
    "load_calibration",
    "interval",
    "INTERVAL_METHODS",
    "weighted_map_maxima",
]

MIN_FRAMES = 3
#: Elements of the weighted series per matrix product of :func:`weighted_map_maxima`.
_MAP_CHUNK = 1 << 20
#: Default detrending of the significance test (docs/inference.md, "Trends").
DEFAULT_DETREND = DETREND.default
#: Default surrogate construction of the significance test (docs/inference.md).
DEFAULT_SURROGATE = SURROGATE.default
#: Default interval construction (docs/inference.md, "Coverage"): ``"auto"`` is the
#: percentile interval for l* and ω* and the basic (Fisher-z) interval for R_max, the
#: constructions whose coverage was measured closest to nominal.
DEFAULT_INTERVAL = "auto"
#: Interval constructions per quantity under ``interval_method="auto"``.
AUTO_INTERVALS = {"l_star": "percentile", "omega_star": "percentile", "r_max": "basic"}
#: Edges longer than this many times their frame's median length are excluded.
MAX_LENGTH_RATIO = 20.0
#: Significance level of the verdict and of the warnings.
ALPHA = 0.05
#: Bootstrap interval constructions of :func:`interval`.
INTERVAL_METHODS = ("percentile", "basic", "bc", "bca")


class InferenceWarning(UserWarning):
    """The inference could run, but something is degenerate (short movie, constant series…)."""


def _warn(msgs: list, msg: str) -> None:
    msgs.append(msg)
    warnings.warn(msg, InferenceWarning, stacklevel=3)


# ----------------------------------------------------------------------------- correlation


def correlation_map(C, F) -> np.ndarray:
    """Pearson correlation over frames between every column of C and every column of F.

    ``R[i, j] = corr_t(C[t, i], F[t, j])``, the paper's ``R_{C(l_i), F(ω_j)}``.

    Parameters
    ----------
    C : array_like, shape (T, n_l)
        E.g. ``C(l, t)`` from :func:`tissuestress.junctions.edges.cumulative_length`.
    F : array_like, shape (T, n_ω)
        E.g. ``F(ω, t)`` from :func:`tissuestress.junctions.edges.orientation_fraction`, or a stress
        series ``σ(t)[:, None]``.

    Returns
    -------
    R : ndarray, shape (n_l, n_ω), float64 in [-1, 1]
        NaN where either series is constant over frames (zero variance) or holds NaN.

    Raises
    ------
    ValueError
        Not 2-D, different numbers of frames, or fewer than 3 frames (a correlation over fewer
        than 3 points is ±1 or undefined and carries no information).
    """
    C = np.asarray(C, dtype=np.float64)
    F = np.asarray(F, dtype=np.float64)
    if C.ndim == 1:
        C = C[:, None]
    if F.ndim == 1:
        F = F[:, None]
    if C.ndim != 2 or F.ndim != 2:
        raise ValueError(f"correlation_map needs 2-D (T, n) arrays, got shapes {C.shape}, {F.shape}")
    if C.shape[0] != F.shape[0]:
        raise ValueError(f"C has {C.shape[0]} frames but F has {F.shape[0]}")
    T = C.shape[0]
    if T < MIN_FRAMES:
        raise ValueError(
            f"the movie is too short for a correlation over frames: {T} frame(s), need at "
            f"least {MIN_FRAMES}"
        )
    Cc = C - C.mean(axis=0)
    Fc = F - F.mean(axis=0)
    sc = np.sqrt((Cc * Cc).sum(axis=0))
    sf = np.sqrt((Fc * Fc).sum(axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        R = (Cc.T @ Fc) / np.outer(sc, sf)
    # zero variance (up to round-off of the centring) -> undefined
    tol_c = 1e-12 * np.maximum(np.abs(C).max(axis=0, initial=0.0), 1e-300) * np.sqrt(T)
    tol_f = 1e-12 * np.maximum(np.abs(F).max(axis=0, initial=0.0), 1e-300) * np.sqrt(T)
    R[~(sc > tol_c), :] = np.nan
    R[:, ~(sf > tol_f)] = np.nan
    return np.clip(R, -1.0, 1.0)


def argmax_finite(R: np.ndarray):
    """Index of the largest finite value of R (flat), or None if none is finite."""
    flat = np.where(np.isfinite(R), R, -np.inf).ravel()
    k = int(np.argmax(flat))
    return None if not np.isfinite(flat[k]) else np.unravel_index(k, R.shape)


def boot_frame_maps(C: np.ndarray, F: np.ndarray, n_boot: int, rng):
    """Maximiser of the R map for ``n_boot`` resamples of the frames (with replacement).

    Resampling frames is a weighted Pearson correlation with multinomial weights w (Σw = T):
    :func:`weighted_map_maxima` keeps only each map's argmax (no (B, n_l, n_ω) array). Ties
    go to the first (smallest l, then ω) grid point, as in :func:`infer`.

    Returns
    -------
    i_l, i_w : (n_boot,) int64
        Grid indices of the maximum (-1 where the whole map is undefined).
    r : (n_boot,) float64
    """
    T = C.shape[0]
    picks = rng.integers(0, T, size=(n_boot, T))
    rows = np.repeat(np.arange(n_boot), T) * T
    W = np.bincount(rows + picks.ravel(), minlength=n_boot * T).reshape(n_boot, T) / T
    return weighted_map_maxima(C, F, W)


def jackknife_maps(C: np.ndarray, F: np.ndarray):
    """Maximiser of the R map with each frame left out in turn (T leave-one-out maps)."""
    T = C.shape[0]
    return weighted_map_maxima(C, F, (1.0 - np.eye(T)) / (T - 1))


def weighted_map_maxima(C: np.ndarray, F: np.ndarray, W: np.ndarray):
    """Maximiser of the weighted R_{C,F} map for every row of frame weights W.

    Row b of W weighs the frames; its map is the weighted Pearson correlation
    ``R_b[i, j] = cov_w(C[:, i], F[:, j]) / sqrt(var_w(C[:, i]) var_w(F[:, j]))``. A frame
    bootstrap is multinomial weights (a frame drawn k times has weight k / T), a jackknife
    ``(1 - I) / (T - 1)``. Only the maximum of each map is kept (no (B, n_l, n_ω) array): the
    weighted cross-products of a chunk of rows are one matrix product
    ``[w_1 Cc^T; …; w_b Cc^T] @ Fc`` of shape (b n_l, n_ω).

    Parameters
    ----------
    C : ndarray, shape (T, n_l)
        C(l, t) (fractions).
    F : ndarray, shape (T, n_ω)
        F(ω, t) (fractions).
    W : ndarray, shape (B, T)
        Non-negative frame weights, every row summing to 1.

    Returns
    -------
    i_l, i_w : ndarray of int64, shape (B,)
        Grid indices of each map's maximum, ties to the first (smallest l, then ω); -1 where
        the whole map is undefined (a zero weighted variance of every C or F column).
    r : ndarray of float64, shape (B,)
        The maximum (at most 1), NaN where undefined.
    """
    C = np.asarray(C, dtype=np.float64)
    F = np.asarray(F, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    # centred by the full-sample means (correlation is shift invariant; centring keeps the
    # raw-moment formulas well conditioned)
    Cc = C - C.mean(0)
    Fc = np.ascontiguousarray(F - F.mean(0))
    tol_c = 1e-20 * (np.abs(C).max(0, initial=0.0) ** 2 + 1e-300)
    tol_f = 1e-20 * (np.abs(F).max(0, initial=0.0) ** 2 + 1e-300)
    B, T = W.shape
    n_l, n_w = Cc.shape[1], Fc.shape[1]
    mc, mf = W @ Cc, W @ Fc
    vc = W @ (Cc * Cc) - mc * mc                        # (B, n_l) weighted variances
    vf = W @ (Fc * Fc) - mf * mf
    CcT = np.ascontiguousarray(Cc.T)
    bi = np.full(B, -1, np.int64)
    bj = np.full(B, -1, np.int64)
    br = np.full(B, np.nan)
    step = max(1, _MAP_CHUNK // max(1, n_l * T))
    for s0 in range(0, B, step):
        s1 = min(B, s0 + step)
        n = s1 - s0
        A = (W[s0:s1, None, :] * CcT[None, :, :]).reshape(n * n_l, T)
        S = (A @ Fc).reshape(n, n_l, n_w)
        S -= mc[s0:s1, :, None] * mf[s0:s1, None, :]
        okc, okf = vc[s0:s1] > tol_c, vf[s0:s1] > tol_f
        S /= np.sqrt(np.where(okc, vc[s0:s1], 1.0)[:, :, None]
                     * np.where(okf, vf[s0:s1], 1.0)[:, None, :])
        S[~(okc[:, :, None] & okf[:, None, :]) | np.isnan(S)] = -np.inf
        flat = S.reshape(n, n_l * n_w)
        k = flat.argmax(axis=1)
        best = flat[np.arange(n), k]
        good = best > -np.inf
        bi[s0:s1] = np.where(good, k // n_w, -1)
        bj[s0:s1] = np.where(good, k % n_w, -1)
        br[s0:s1] = np.where(good, np.minimum(best, 1.0), np.nan)
    return bi, bj, br


def interval(boot, estimate: float, ci: float = 0.95, method: str = "bca", jackknife=None,
             transform: str | None = None):
    """Bootstrap confidence interval of a statistic: percentile, basic, bias-corrected or BCa.

    The percentile interval of a maximum (R_max is the largest of thousands of correlations)
    is biased: the resamples' maxima sit above the sample's, which sits above the
    population's, so the interval can miss its own estimate. The ``"basic"`` interval
    reflects the replicates about the estimate, ``(2θ̂ - q_hi, 2θ̂ - q_lo)``: it assumes
    θ* - θ̂ is distributed like θ̂ - θ, so an upward bias of the resamples moves the interval
    down. The bias-corrected (``"bc"``) interval shifts the percentile levels by
    ``z0 = Φ⁻¹(P*(θ* < θ̂))`` (ties counted half); ``"bca"`` also corrects for skewness with
    the jackknife acceleration ``a = Σ d_i³ / (6 (Σ d_i²)^{3/2})``,
    ``d_i = mean(θ_(·)) - θ_(i)`` (Efron & Tibshirani, *An Introduction to the Bootstrap*,
    ch. 13-14). BC and BCa intervals are quantiles of the replicates, so they can never
    reach below the smallest one. Coverage on simulated movies: docs/inference.md.

    Parameters
    ----------
    boot : array_like, shape (B,)
        Bootstrap replicates θ* (NaN ignored).
    estimate : float
        The sample statistic θ̂.
    ci : float
        Coverage in (0, 1).
    method : {"percentile", "basic", "bc", "bca"}
    jackknife : array_like, shape (T,), optional
        Leave-one-out replicates θ_(i) for ``"bca"`` (without them "bca" is "bc").
    transform : {None, "fisher"}
        ``"fisher"``: compute the ``"basic"`` interval of ``atanh(θ)`` and map it back (for
        correlations: keeps the interval inside (-1, 1)); the other methods are unchanged by
        monotone transforms.

    Returns
    -------
    (low, high) : tuple of float
        NaN when there are no finite replicates.
    """

    if method not in INTERVAL_METHODS:
        raise ValueError(f"interval method must be one of {INTERVAL_METHODS}, got {method!r}")
    b = np.asarray(boot, dtype=np.float64)
    b = b[np.isfinite(b)]
    if b.size == 0 or not np.isfinite(estimate):
        return (np.nan, np.nan)
    a = (1.0 - ci) / 2.0
    if method == "percentile":
        return (float(np.quantile(b, a)), float(np.quantile(b, 1.0 - a)))
    if method == "basic":
        fwd, back = (lambda x: x), (lambda x: x)
        if transform == "fisher":
            lim = 1.0 - 1e-12
            fwd = lambda x: np.arctanh(np.clip(x, -lim, lim))  # noqa: E731
            back = np.tanh
        zb, ze = fwd(b), float(fwd(np.float64(estimate)))
        lo = 2.0 * ze - float(np.quantile(zb, 1.0 - a))
        hi = 2.0 * ze - float(np.quantile(zb, a))
        return (float(back(lo)), float(back(hi)))
    B = b.size
    frac = (np.count_nonzero(b < estimate) + 0.5 * np.count_nonzero(b == estimate)) / B
    frac = min(max(frac, 0.5 / B), 1.0 - 0.5 / B)
    z0 = float(ndtri(frac))
    acc = 0.0
    if method == "bca" and jackknife is not None:
        j = np.asarray(jackknife, dtype=np.float64)
        j = j[np.isfinite(j)]
        if j.size >= 3:
            d = j.mean() - j
            den = 6.0 * float((d * d).sum()) ** 1.5
            acc = float((d ** 3).sum()) / den if den > 0 else 0.0
    levels = []
    for z in (ndtri(a), ndtri(1.0 - a)):
        w = z0 + z
        den = 1.0 - acc * w
        levels.append(float(ndtr(z0 + w / den)) if den > 0 else (0.0 if z < 0 else 1.0))
    return (float(np.quantile(b, levels[0])), float(np.quantile(b, levels[1])))


# ----------------------------------------------------------------------------- C* bootstrap


def bootstrap_c_star(ea: _edges.EdgeArrays, l_star: float, n_boot: int = N_BOOT.default,
                     seed: int = SEED.default):
    """Within-frame edge bootstrap of C(l*, t).

    Parameters
    ----------
    ea : EdgeArrays
        Used edges (from :func:`tissuestress.junctions.edges.edge_arrays`).
    l_star : float
        Normalised length l* (dimensionless).
    n_boot : int
        Resamples per frame (>= 1).
    seed : int
        Non-negative seed.

    Returns
    -------
    samples : ndarray, shape (T, n_boot)
        C(l*) of each resample (fraction in [0, 1]): the edges of the frame are drawn with
        replacement and normalised by the resample's mean length.
    """
    if not np.isfinite(l_star):
        raise ValueError(f"l_star must be finite, got {l_star!r}")
    if int(n_boot) < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot!r}")
    seed = SEED.check(seed, "seed")
    idx = ea.index
    if idx.size > 1 and np.any(idx[1:] < idx[:-1]):
        order = np.argsort(idx, kind="stable")
        lengths = ea.length[order]
    else:  # already grouped by frame (the usual table order)
        lengths = ea.length
    offsets = np.zeros(ea.n_frames + 1, np.int64)
    np.cumsum(ea.n_edges, out=offsets[1:])
    return kernels.boot_cstar_kernel(np.ascontiguousarray(lengths, dtype=np.float64), offsets,
                              float(l_star), int(n_boot), int(seed))


# ----------------------------------------------------------------------------- results


def _f(x) -> float | None:
    """JSON-friendly float (None for NaN)."""
    x = float(x)
    return x if np.isfinite(x) else None


@dataclass(frozen=True, eq=False)
class StressCorrelation:
    """Correlations of a known stress series σ(t) with C(l, t) and F(ω, t).

    Attributes
    ----------
    name : str
        Name of the stress series (e.g. ``"sigma_xy"``).
    l_grid, omega_grid : ndarray
        The grids (l dimensionless, ω in degrees).
    r_sigma_c : ndarray, shape (n_l,)
        ``R_{σ,C(l)}`` (NaN where C(l, ·) is constant).
    r_sigma_f : ndarray, shape (n_ω,)
        ``R_{σ,F(ω)}``.
    l_star, r_c_max : float
        Maximiser of ``R_{σ,C(l)}`` and its value (paper: l* ≈ 0.61, R > 0.9).
    omega_star, r_f_max : float
        Maximiser of ``R_{σ,F(ω)}`` (degrees) and its value (paper: ω* ≈ 120°).
    r_sigma_c_star : float
        Correlation of σ with the image-only C*(t) (NaN when not given).
    n_frames : int
    """

    name: str
    l_grid: np.ndarray
    omega_grid: np.ndarray
    r_sigma_c: np.ndarray
    r_sigma_f: np.ndarray
    l_star: float
    r_c_max: float
    omega_star: float
    r_f_max: float
    r_sigma_c_star: float = np.nan
    n_frames: int = 0

    def to_dict(self, include_curves: bool = True) -> dict:
        """JSON-friendly dictionary (NaN as None)."""
        d = {"name": self.name, "l_star": _f(self.l_star), "r_c_max": _f(self.r_c_max),
             "omega_star": _f(self.omega_star), "r_f_max": _f(self.r_f_max),
             "r_sigma_c_star": _f(self.r_sigma_c_star), "n_frames": int(self.n_frames)}
        if include_curves:
            d["l_grid"] = self.l_grid.tolist()
            d["r_sigma_c"] = [_f(v) for v in self.r_sigma_c]
            d["omega_grid"] = self.omega_grid.tolist()
            d["r_sigma_f"] = [_f(v) for v in self.r_sigma_f]
        return d


@dataclass(frozen=True, eq=False)
class InferenceResult:
    """Result of :func:`infer`.

    Attributes
    ----------
    l_star : float
        Normalised length maximising ``R_{C(l),F(ω)}`` (NaN if undefined).
    omega_star : float
        Orientation (degrees) at the maximum.
    r_max : float
        ``R_{C(l*),F(ω*)}``.
    l_star_interval, omega_star_interval, r_max_interval : (float, float)
        Intervals from the bootstrap over frames (``params["interval_method"]``; by default
        percentile for l* and ω*, basic on the Fisher-z scale for R_max, see :func:`interval`
        and the coverage in docs/inference.md). The ω* interval is given as
        ``(ω* - a, ω* + b)`` around ω* on the circle and may leave [0, 180).
    c_star : ndarray, shape (T,)
        ``C*(t) = C(l*, t)`` for the used frames.
    c_star_interval : ndarray, shape (T, 2)
        Percentile interval of C*(t) from the within-frame edge bootstrap.
    r_map : ndarray, shape (n_l, n_ω)
        ``R_{C(l),F(ω)}`` (all NaN when the movie is too short).
    l_grid, omega_grid : ndarray
    cumulative : ndarray, shape (T, n_l)
        ``C(l, t)`` of the used frames.
    orientation : ndarray, shape (T, n_ω)
        ``F(ω, t)`` of the used frames.
    frames : DataFrame
        One row per frame with edges: ``frame, n_edges, mean_length, used, c_star, c_star_low,
        c_star_high`` and one column per given stress series.
    warnings : tuple of str
    params : dict
        The parameters of the call.
    stress : dict of str -> StressCorrelation
        Present when a stress series was given.
    p_value : float
        Significance of R_max against surrogates in which C and F are unrelated but keep
        their autocorrelation (:mod:`tissuestress.stress.significance`); NaN when the movie is too
        short to test or the test was skipped.
    significance : SignificanceResult or None
        The full test (statistic, surrogate maxima, detrending, ...).
    """

    l_star: float
    omega_star: float
    r_max: float
    l_star_interval: tuple
    omega_star_interval: tuple
    r_max_interval: tuple
    c_star: np.ndarray
    c_star_interval: np.ndarray
    r_map: np.ndarray
    l_grid: np.ndarray
    omega_grid: np.ndarray
    cumulative: np.ndarray
    orientation: np.ndarray
    frames: pd.DataFrame
    warnings: tuple = ()
    params: dict = field(default_factory=dict)
    stress: dict = field(default_factory=dict)
    p_value: float = np.nan
    significance: _sig.SignificanceResult | None = None

    @property
    def verdict(self) -> str:
        """One line for a person: is there a significant stress signal (at α = 0.05)?"""
        return verdict(self)

    @property
    def used_frames(self) -> np.ndarray:
        """Frame ids that entered the correlation (rows of ``cumulative``)."""
        return self.frames.loc[self.frames["used"], "frame"].to_numpy()

    def to_dict(self, include_maps: bool = False) -> dict:
        """JSON-friendly summary (NaN as None); ``include_maps`` adds the R map and grids.

        ``params`` holds the call's parameters and ``n_grid_outside_data``: the number of
        (l, ω) grid cells where R is undefined because C(l) or F(ω) is 0 or 1 in every frame
        (no edge that short, or none longer; no edge in that cone): cells outside the data,
        not a degenerate movie.
        """
        d = {
            "l_star": _f(self.l_star), "l_star_interval": [_f(v) for v in self.l_star_interval],
            "omega_star": _f(self.omega_star),
            "omega_star_interval": [_f(v) for v in self.omega_star_interval],
            "r_max": _f(self.r_max), "r_max_interval": [_f(v) for v in self.r_max_interval],
            "n_frames": int(len(self.frames)), "n_frames_used": int(self.frames["used"].sum()),
            "p_value": _f(self.p_value), "verdict": self.verdict,
            "significance": None if self.significance is None else self.significance.to_dict(),
            "params": self.params, "warnings": list(self.warnings),
            "stress": {k: v.to_dict(include_curves=include_maps) for k, v in self.stress.items()},
        }
        if include_maps:
            d["l_grid"] = self.l_grid.tolist()
            d["omega_grid"] = self.omega_grid.tolist()
            d["r_map"] = [[_f(v) for v in row] for row in self.r_map]
        return d


    @classmethod
    def from_dict(cls, d: dict, frames: pd.DataFrame, maps: dict) -> InferenceResult:
        """Rebuild a result from :meth:`to_dict` output, its per-frame table and its arrays.

        Parameters
        ----------
        d : dict
            :meth:`to_dict` output (``include_maps=False`` is enough); ``params`` may be
            given as ``d["params"]`` or ``d["parameters"]``.
        frames : DataFrame
            :attr:`frames` (extra columns and rows of frames without edges are dropped).
        maps : dict of str -> ndarray
            ``r_map, l_grid, omega_grid, cumulative, orientation`` and, per known stress
            ``name``, ``r_sigma_c_<name>`` and ``r_sigma_f_<name>``; optionally
            ``significance_null`` (the surrogate maxima of the significance test).
        """
        keep = [c for c in frames.columns if c in _FRAME_COLUMNS or c in d.get("stress", {})]
        fr = frames.loc[frames["mean_length"].notna(), keep].reset_index(drop=True)
        fr["used"] = fr["used"].astype(bool)
        used = fr["used"].to_numpy()
        nan = lambda v: np.nan if v is None else float(v)  # noqa: E731
        iv = lambda v: tuple(nan(x) for x in (v or (None, None)))  # noqa: E731
        stress = {}
        for name, sd in d.get("stress", {}).items():
            stress[name] = StressCorrelation(
                name=name, l_grid=maps["l_grid"], omega_grid=maps["omega_grid"],
                r_sigma_c=maps.get(f"r_sigma_c_{name}", np.full(maps["l_grid"].size, np.nan)),
                r_sigma_f=maps.get(f"r_sigma_f_{name}",
                                   np.full(maps["omega_grid"].size, np.nan)),
                l_star=nan(sd["l_star"]), r_c_max=nan(sd["r_c_max"]),
                omega_star=nan(sd["omega_star"]), r_f_max=nan(sd["r_f_max"]),
                r_sigma_c_star=nan(sd["r_sigma_c_star"]), n_frames=int(sd["n_frames"]))
        return cls(
            l_star=nan(d["l_star"]), omega_star=nan(d["omega_star"]), r_max=nan(d["r_max"]),
            l_star_interval=iv(d["l_star_interval"]),
            omega_star_interval=iv(d["omega_star_interval"]),
            r_max_interval=iv(d["r_max_interval"]),
            c_star=fr.loc[used, "c_star"].to_numpy(np.float64),
            c_star_interval=fr.loc[used, ["c_star_low", "c_star_high"]].to_numpy(np.float64),
            r_map=maps["r_map"], l_grid=maps["l_grid"], omega_grid=maps["omega_grid"],
            cumulative=maps["cumulative"], orientation=maps["orientation"], frames=fr,
            warnings=tuple(d.get("warnings", ())),
            params=dict(d.get("params", d.get("parameters", {}))), stress=stress,
            p_value=nan(d.get("p_value")),
            significance=None if not d.get("significance") else
            _sig.SignificanceResult.from_dict(d["significance"], maps.get("significance_null")))


#: Columns of :attr:`InferenceResult.frames` besides the stress columns.
_FRAME_COLUMNS = ("frame", "n_edges", "mean_length", "used", "c_star", "c_star_low",
                  "c_star_high")


# ----------------------------------------------------------------------------- infer


def _stress_columns(stress, frames: np.ndarray) -> dict[str, np.ndarray]:
    """Align a stress input to ``frames``; returns name -> (T,) float array (NaN if absent)."""
    if stress is None:
        return {}
    if isinstance(stress, pd.DataFrame):
        if "frame" in stress.columns:
            df = stress.set_index("frame")
        else:
            df = stress
        cols = [c for c in df.columns if pd.api.types.is_numeric_dtype(df[c])]
        if not cols:
            raise ValueError("the stress table has no numeric column besides 'frame'")
        if df.index.has_duplicates:
            raise ValueError("the stress table has duplicate frames")
        return {str(c): df[c].reindex(frames).to_numpy(np.float64) for c in cols}
    if isinstance(stress, pd.Series):
        if stress.index.has_duplicates:
            raise ValueError("the stress series has duplicate frames in its index")
        return {str(stress.name or "sigma"): stress.reindex(frames).to_numpy(np.float64)}
    if isinstance(stress, dict):
        out = {}
        for k, v in stress.items():
            out.update(_stress_columns(pd.Series(np.asarray(v, np.float64), name=k)
                                       if not isinstance(v, pd.Series) else v.rename(k), frames))
        return out
    arr = np.asarray(stress, dtype=np.float64).ravel()
    if arr.size != frames.size:
        raise ValueError(
            f"the stress series has {arr.size} values but the table has {frames.size} frames "
            "with edges; pass a Series indexed by frame to align a partial series"
        )
    return {"sigma": arr}


def _curve_max(r: np.ndarray, grid: np.ndarray):
    k = argmax_finite(r)
    if k is None:
        return np.nan, np.nan
    return float(grid[k[0]]), float(r[k[0]])


def _stress_corr(name, sigma, C, F, l_grid, omega_grid, c_star, msgs) -> StressCorrelation:
    ok = np.isfinite(sigma)
    nan_c = np.full(l_grid.size, np.nan)
    nan_f = np.full(omega_grid.size, np.nan)
    if ok.sum() < MIN_FRAMES:
        _warn(msgs, f"stress '{name}': {int(ok.sum())} frame(s) with a finite value, need "
              f"{MIN_FRAMES} for a correlation")
        return StressCorrelation(name, l_grid, omega_grid, nan_c, nan_f, np.nan, np.nan,
                                 np.nan, np.nan, np.nan, int(ok.sum()))
    s = sigma[ok]
    rc = correlation_map(s, C[ok])[0]
    rf = correlation_map(s, F[ok])[0]
    if not np.isfinite(rc).any() and not np.isfinite(rf).any():
        _warn(msgs, f"stress '{name}': no finite correlation (the stress or every C(l), F(ω) "
              "series is constant over frames)")
    l_s, r_c = _curve_max(rc, l_grid)
    w_s, r_f = _curve_max(rf, omega_grid)
    rcs = np.nan
    if c_star is not None and np.isfinite(c_star[ok]).sum() >= MIN_FRAMES:
        good = np.isfinite(c_star[ok])
        rcs = float(correlation_map(s[good], c_star[ok][good])[0, 0])
    return StressCorrelation(name, l_grid, omega_grid, rc, rf, l_s, r_c, w_s, r_f, rcs,
                             int(ok.sum()))


def stress_correlations(table: pd.DataFrame, stress, *, l_grid=None, omega_grid=None,
                        delta_omega: float = DELTA_OMEGA.default,
                        min_edges: int = MIN_EDGES.default, interior_only: bool = True,
                        c_star=None) -> dict:
    """Correlate a known stress series with C(l, t) and F(ω, t) (paper Fig. 4e and inset).

    Parameters
    ----------
    table : DataFrame
        Edge table.
    stress : array_like (T,), Series indexed by frame, dict of those, or DataFrame
        σ(t) in any unit. An array must have one value per frame with edges (sorted frame
        ids); a Series/DataFrame is aligned on the ``frame`` column or index. Every numeric
        column of a DataFrame (e.g. ``sigma_xy``, ``sigma_e_xy``) is a separate series.
    l_grid, omega_grid, delta_omega, min_edges, interior_only
        As in :func:`infer`.
    c_star : array_like (T,), optional
        An image-only C*(t) on the same frames, to report ``R_{σ,C*}``.

    Returns
    -------
    dict of str -> StressCorrelation
        One entry per stress series.
    """
    ea = _edges.edge_arrays(table, interior_only=interior_only)
    l_grid = _edges.as_grid(_edges.DEFAULT_L_GRID if l_grid is None else l_grid, "l_grid")
    omega_grid = np.mod(_edges.as_grid(_edges.DEFAULT_OMEGA_GRID if omega_grid is None
                                     else omega_grid, "omega_grid"), 180.0)
    msgs: list[str] = []
    cols = _stress_columns(stress, ea.frames)
    used = (ea.n_edges >= int(min_edges)) & (ea.mean_length > 0)
    C = _edges.cumulative(ea, l_grid)[used]
    F = _edges.orientation(ea, omega_grid, float(delta_omega))[used]
    cs = None if c_star is None else np.asarray(c_star, np.float64).ravel()
    if cs is not None and cs.size == ea.n_frames:
        cs = cs[used]
    elif cs is not None and cs.size != int(used.sum()):
        raise ValueError(f"c_star has {cs.size} values, expected {int(used.sum())} (used frames)")
    return {name: _stress_corr(name, sig[used], C, F, l_grid, omega_grid, cs, msgs)
            for name, sig in cols.items()}


def infer(table: pd.DataFrame, *, delta_omega: float = DELTA_OMEGA.default, l_grid=None,
          omega_grid=None, n_boot: int = N_BOOT.default, seed: int = SEED.default,
          min_edges: int = MIN_EDGES.default, stress=None, l_star: float | None = None,
          interior_only: bool = True, ci: float = 0.95,
          n_surrogates: int = N_SURROGATES.default, detrend: str = DETREND.default,
          surrogate: str = SURROGATE.default, interval_method: str = DEFAULT_INTERVAL,
          max_length_ratio: float = MAX_LENGTH_RATIO) -> InferenceResult:
    """Infer l*, ω*, R_max and the stress proxy C*(t) from an edge table (a movie).

    Parameters
    ----------
    table : DataFrame or tissuestress.junctions.edges.EdgeArrays
        Edge table (docs/data_model.md) of a movie; one ``frame`` value per time point. Or
        its used edges as arrays, already validated and with duplicate rows dropped (e.g.
        :func:`tissuestress.junctions.edges.edge_arrays_from_chunks` of a table on disk, with
        :class:`DuplicateDropper` as ``prepare``); their ``warnings`` are reported and
        ``interior_only`` is then ignored.
    delta_omega : float
        Cone half-width Δω of F(ω) in degrees (paper: 18°).
    l_grid : array_like, optional
        Normalised lengths for C(l); default 0.01, 0.02, …, 0.99 (the paper's l < 1).
    omega_grid : array_like, optional
        Orientations in degrees for F(ω); default 0°, 1°, …, 179°.
    n_boot : int
        Bootstrap resamples (frames for l*, ω*, R_max; edges within frames for C*). 0 skips
        the intervals (NaN).
    seed : int
        Seed; the same seed gives the same intervals.
    min_edges : int
        Frames with fewer used edges are excluded from the correlation (warned).
    stress : optional
        A known stress series (see :func:`stress_correlations`); adds ``R_{σ,C(l)}``,
        ``R_{σ,F(ω)}``, their maximisers and ``R_{σ,C*}`` to ``result.stress``.
    l_star : float, optional
        Use this l* (e.g. from a saved :class:`Calibration`) for C*(t) instead of the maximiser
        of the map; this also works for movies too short for a map (even one frame).
    interior_only : bool
        Use interior edges only (default).
    ci : float
        Coverage of the intervals.
    n_surrogates : int
        Surrogate maps for the significance test of R_max
        (:func:`tissuestress.stress.significance.max_correlation_test`); 0 skips the test
        (p = NaN).
    detrend : {"none", "diff", "linear", "smooth"}
        Detrending of the series in the significance test (default: first differences,
        chosen by the false-positive rate and power measured in docs/inference.md). The R
        map, l*, ω* and R_max themselves are always those of the raw series (the paper's).
    surrogate : {"aaft", "phase", "shift", "block"}
        Surrogate construction of the test (default: amplitude-adjusted Fourier surrogates).
    interval_method : {"auto", "percentile", "basic", "bc", "bca"}
        Construction of the frame-bootstrap intervals of l*, ω* and R_max (see
        :func:`interval`). ``"auto"`` (default): percentile for l* and ω*, basic (Fisher-z)
        for R_max, chosen by the coverage measured in docs/inference.md (the percentile
        interval of R_max covers the true maximum in 0-56 % of simulated movies, the basic
        one in 85-95 %).
    max_length_ratio : float
        Edges longer than this many times the median length of their frame are excluded
        (warned): one absurd length (a tracing error) would otherwise rescale every l of the
        frame through the mean. Real and simulated tissues stay below 5 (docs/inference.md).

    Returns
    -------
    InferenceResult

    Notes
    -----
    Degenerate inputs do not raise: NaN rows are dropped, exact duplicate rows dropped,
    absurd lengths excluded, frames with too few edges are excluded, constant series give NaN
    correlations (the maximiser is taken over finite values only) and a movie with fewer than
    3 usable frames gets per-frame statistics and an all-NaN map. Degenerate maxima (on the
    edge of the grid, C* = 0 or 1 in most frames, an interval covering most of the grid, an
    estimate outside its interval) and a movie too short to test are named. Every such case
    is listed in ``result.warnings`` and emitted as :class:`InferenceWarning`.

    Examples
    --------
    The sample movie is a simulated tissue under shear (paper: l* ≈ 0.61, ω* ≈ 120°):

    >>> from tissuestress.io import read_frames
    >>> from tissuestress.junctions import graph
    >>> table = graph.edge_table(read_frames("sample_data/movie.tif"))
    >>> res = infer(table, n_boot=50, n_surrogates=99)
    >>> res.l_star, res.omega_star, round(res.r_max, 2)
    (0.67, 118.0, 0.98)
    >>> res.verdict
    'stress signal (p ≤ 0.01, R_max = 0.98)'
    """
    _check_arguments(ci=ci, n_boot=n_boot, seed=seed, delta_omega=delta_omega,
                     min_edges=min_edges, n_surrogates=n_surrogates, detrend=detrend,
                     surrogate=surrogate, interval_method=interval_method,
                     max_length_ratio=max_length_ratio)
    n_boot, n_surrogates, seed, d = int(n_boot), int(n_surrogates), int(seed), float(delta_omega)
    msgs: list[str] = []
    ea = _usable_edges(table, interior_only, float(max_length_ratio), msgs)
    l_grid, omega_grid = _grids(l_grid, omega_grid)
    params = {"delta_omega": d, "n_boot": n_boot, "seed": seed, "min_edges": int(min_edges),
              "interior_only": bool(interior_only), "ci": float(ci),
              "n_surrogates": n_surrogates, "detrend": detrend, "surrogate": surrogate,
              "interval_method": interval_method, "max_length_ratio": float(max_length_ratio),
              "l_grid": [float(l_grid.min()), float(l_grid.max()), int(l_grid.size)],
              "omega_grid": [float(omega_grid.min()), float(omega_grid.max()),
                             int(omega_grid.size)],
              "l_star_given": None if l_star is None else float(l_star)}
    frames, used, sub = _frame_table(ea, min_edges, msgs)
    C = _edges.cumulative(sub, l_grid)
    F = _edges.orientation(sub, omega_grid, d)
    mx = _map_maximum(C, F, l_grid, omega_grid, l_star, params, msgs)
    nan2 = (np.nan, np.nan)
    ls_i = ws_i = r_i = nan2
    if np.isfinite(mx["r_max"]) and n_boot:
        ls_i, ws_i, r_i = _map_intervals(C, F, l_grid, omega_grid, mx, n_boot, seed, ci,
                                         interval_method, msgs)
    l_use = mx["l_star"] if l_star is None else float(l_star)
    c_star, c_int = _c_star_band(sub, l_use, n_boot, seed, ci)
    for name, vals in (("c_star", c_star), ("c_star_low", c_int[:, 0]),
                       ("c_star_high", c_int[:, 1])):
        col = np.full(len(frames), np.nan)
        col[used] = vals
        frames[name] = col
    test = _significance(C, F, mx["r_max"], sub, detrend=detrend,
                         surrogate=surrogate, n_surrogates=n_surrogates, seed=seed, msgs=msgs)
    if np.isfinite(mx["r_max"]) and l_star is None:
        _degenerate_warnings(mx["r_map"], l_grid, omega_grid, mx["l_star"], mx["omega_star"],
                             mx["r_max"], ls_i, ws_i, r_i, c_star, msgs)
    stress_out = _known_stress(stress, ea.frames, frames, used, C, F, l_grid, omega_grid,
                               c_star, msgs)
    return InferenceResult(
        l_star=l_use, omega_star=mx["omega_star"], r_max=mx["r_max"],
        l_star_interval=ls_i if l_star is None else nan2, omega_star_interval=ws_i,
        r_max_interval=r_i, c_star=c_star, c_star_interval=c_int, r_map=mx["r_map"],
        l_grid=l_grid, omega_grid=omega_grid, cumulative=C, orientation=F, frames=frames,
        warnings=tuple(msgs), params=params, stress=stress_out,
        p_value=np.nan if test is None else float(test.p_value), significance=test)


def _check_arguments(*, ci, n_boot, seed, delta_omega, min_edges, n_surrogates, detrend,
                     surrogate, interval_method, max_length_ratio) -> None:
    """Raise ValueError, naming the argument, for a value :func:`infer` cannot use (the
    parameters of the pipeline's options by their :mod:`tissuestress.stress.defaults` and
    :mod:`tissuestress.junctions.defaults` checks, those Options make)."""
    if not 0 < ci < 1:
        raise ValueError(f"ci must be in (0, 1), got {ci!r}")
    for param, name, value in ((N_BOOT, "n_boot", n_boot), (SEED, "seed", seed),
                                (DELTA_OMEGA, "delta_omega", delta_omega),
                                (MIN_EDGES, "min_edges", min_edges),
                                (N_SURROGATES, "n_surrogates", n_surrogates)):
        param.check(value, name)
    _sig.check_methods(detrend, surrogate)
    if interval_method not in INTERVAL_METHODS + ("auto",):
        raise ValueError(f"interval_method must be one of {INTERVAL_METHODS}, got "
                         f"{interval_method!r}")
    if not (max_length_ratio > 1):
        raise ValueError(f"max_length_ratio must be > 1, got {max_length_ratio!r}")


def _usable_edges(table, interior_only: bool, max_length_ratio: float,
                  msgs: list) -> _edges.EdgeArrays:
    """The edges :func:`infer` uses: validated, duplicates and absurd lengths dropped (warned)."""
    if isinstance(table, _edges.EdgeArrays):  # already validated (e.g. read in chunks)
        ea = table
    else:
        if isinstance(table, pd.DataFrame):
            table = _drop_duplicate_rows(table, msgs)
        ea = _edges.edge_arrays(table, interior_only=interior_only, warn=False)
    for m in ea.warnings:
        _warn(msgs, m)
    ea = _drop_absurd_lengths(ea, max_length_ratio, msgs)
    if ea.n_frames == 0:
        raise ValueError("the edge table has no usable edges (after dropping NaN rows and "
                         "non-interior edges)")
    return ea


def _grids(l_grid, omega_grid) -> tuple[np.ndarray, np.ndarray]:
    """The checked l grid (dimensionless) and ω grid (degrees, folded into [0, 180))."""
    l_grid = _edges.as_grid(_edges.DEFAULT_L_GRID if l_grid is None else l_grid, "l_grid")
    omega_grid = np.mod(_edges.as_grid(_edges.DEFAULT_OMEGA_GRID if omega_grid is None
                                     else omega_grid, "omega_grid"), 180.0)
    return l_grid, omega_grid


def _frame_table(ea: _edges.EdgeArrays, min_edges, msgs: list):
    """Per-frame table of every frame with edges, the (T,) used mask and the used edges."""
    few = ea.n_edges < int(min_edges)
    if few.any():
        _warn(msgs, f"{int(few.sum())} frame(s) with fewer than {min_edges} edges excluded: "
              f"{ea.frames[few][:20].tolist()}")
    inf_mean = ~few & ~np.isfinite(ea.mean_length)
    if inf_mean.any():
        _warn(msgs, f"{int(inf_mean.sum())} frame(s) whose mean edge length is not finite "
              f"(overflow) excluded: {ea.frames[inf_mean][:20].tolist()}")
    used = ~few & (ea.mean_length > 0) & np.isfinite(ea.mean_length)
    frames = pd.DataFrame({"frame": ea.frames, "n_edges": ea.n_edges,
                           "mean_length": ea.mean_length, "used": used})
    return frames, used, (ea if used.all() else _subset(ea, used))


def _map_maximum(C, F, l_grid, omega_grid, l_star, params: dict, msgs: list) -> dict:
    """The R_{C,F} map of (T, n_l) C and (T, n_ω) F, its maximiser and the map's warnings.

    Returns ``{"r_map", "l_star", "omega_star", "r_max", "index"}`` (NaN and ``None`` when the
    movie is too short or every series is constant); records ``n_grid_outside_data`` in
    ``params``.
    """
    T = C.shape[0]
    out = {"r_map": np.full((l_grid.size, omega_grid.size), np.nan), "l_star": np.nan,
           "omega_star": np.nan, "r_max": np.nan, "index": None}
    if T < MIN_FRAMES:
        _warn(msgs, f"the movie is too short for a correlation over frames ({T} usable "
              f"frame(s), need {MIN_FRAMES}): no R map, l* or ω*"
              + ("" if l_star is None else "; C* uses the given l*"))
        return out
    r_map = correlation_map(C, F)
    out["r_map"] = r_map
    k = argmax_finite(r_map)
    if k is None:
        _warn(msgs, "R_{C,F} is undefined everywhere: every C(l, t) or F(ω, t) series is "
              "constant over frames (no change to correlate)")
        return out
    # C(l) = 0 or 1 in every frame (no edge that short / none longer) or F(ω) = 0
    # or 1 everywhere is outside the data, not a degenerate movie: noted, not warned
    trivial_c = np.all((C == 0) | (C == 1), axis=0)
    trivial_f = np.all((F == 0) | (F == 1), axis=0)
    trivial = trivial_c[:, None] | trivial_f[None, :]
    n_other = int((~np.isfinite(r_map) & ~trivial).sum())
    params["n_grid_outside_data"] = int((~np.isfinite(r_map) & trivial).sum())
    if n_other:
        _warn(msgs, f"R_{{C,F}} undefined (a constant series) at {n_other} of "
              f"{r_map.size} grid points; the maximum is taken over the rest")
    out.update(l_star=float(l_grid[k[0]]), omega_star=float(omega_grid[k[1]]),
               r_max=float(r_map[k]), index=k)
    return out


def _map_intervals(C, F, l_grid, omega_grid, mx: dict, n_boot: int, seed: int, ci: float,
                   interval_method: str, msgs: list):
    """Frame-bootstrap intervals of l*, ω* (degrees, around ω* on the circle) and R_max."""
    ls, ws, rmax = mx["l_star"], mx["omega_star"], mx["r_max"]
    nan2 = (np.nan, np.nan)
    il, iw, rb = boot_frame_maps(C, F, n_boot, np.random.default_rng(seed))
    ok = il >= 0
    if ok.sum() < n_boot:
        _warn(msgs, f"{int(n_boot - ok.sum())} of {n_boot} frame resamples had no "
              "defined correlation")
    if not ok.any():
        return nan2, nan2, nan2
    im = ({k: interval_method for k in AUTO_INTERVALS}
          if interval_method != "auto" else AUTO_INTERVALS)
    need_jk = C.shape[0] > 3 and "bca" in im.values()
    jl, jw, jr = jackknife_maps(C, F) if need_jk else (None, None, None)
    jok = None if jl is None else jl >= 0
    dev = (omega_grid[iw[ok]] - ws + 90.0) % 180.0 - 90.0
    jdev = None if jl is None else (omega_grid[jw[jok]] - ws + 90.0) % 180 - 90
    ls_i = interval(l_grid[il[ok]], ls, ci, im["l_star"],
                    None if jl is None else l_grid[jl[jok]])
    d_i = interval(dev, 0.0, ci, im["omega_star"], jdev)
    r_i = interval(rb[ok], rmax, ci, im["r_max"], None if jl is None else jr[jok], "fisher")
    return ls_i, (ws + d_i[0], ws + d_i[1]), r_i


def _c_star_band(sub: _edges.EdgeArrays, l_use: float, n_boot: int, seed: int, ci: float):
    """C*(t) = C(l_use, t), (T,), and its (T, 2) edge-bootstrap percentile band (NaN if none)."""
    T = sub.n_frames
    c_star = np.full(T, np.nan)
    c_int = np.full((T, 2), np.nan)
    if not np.isfinite(l_use):
        return c_star, c_int
    c_star = _edges.cumulative(sub, np.array([l_use]))[:, 0]
    if n_boot:
        a = (1 - ci) / 2
        samples = bootstrap_c_star(sub, l_use, n_boot, seed)
        q = np.nanquantile if np.isnan(samples).any() else np.quantile
        c_int = np.column_stack([q(samples, a, axis=1), q(samples, 1 - a, axis=1)])
    return c_star, c_int


def _significance(C, F, r_max: float, sub: _edges.EdgeArrays, *, detrend: str, surrogate: str,
                  n_surrogates: int, seed: int, msgs: list):
    """The surrogate test of R_max (or None when skipped or the movie is too short)."""
    T = C.shape[0]
    test = None
    if n_surrogates and T >= MIN_FRAMES and np.isfinite(r_max):
        test = _sig.max_correlation_test(C, F, detrend=detrend, surrogate=surrogate,
                                         n_surrogates=n_surrogates, seed=seed)
        for m in test.warnings:
            _warn(msgs, m)
    elif n_surrogates and (T < max(MIN_FRAMES, _sig.MIN_TEST_FRAMES)):
        _warn(msgs, f"significance: the movie is too short to test ({T} usable frame(s), "
              f"need {_sig.MIN_TEST_FRAMES}): p = NaN")
    if test is not None and np.isfinite(test.p_value):
        _power_warning(T, float(np.median(sub.n_edges)), msgs)
    return test


def _known_stress(stress, frame_ids, frames: pd.DataFrame, used, C, F, l_grid, omega_grid,
                  c_star, msgs: list) -> dict:
    """Add each known stress series to ``frames`` and correlate it with C and F (by name)."""
    out = {}
    if stress is None:
        return out
    for name, sig in _stress_columns(stress, frame_ids).items():
        frames[name] = sig
        if C.shape[0] >= MIN_FRAMES:
            out[name] = _stress_corr(name, sig[used], C, F, l_grid, omega_grid, c_star, msgs)
        else:
            _warn(msgs, f"stress '{name}': the movie is too short for a correlation")
    return out


def verdict(result: InferenceResult, alpha: float = ALPHA) -> str:
    """One-line verdict on a movie: significant stress signal or not, with the p-value.

    Parameters
    ----------
    result : InferenceResult
    alpha : float
        Significance level.

    Returns
    -------
    str
        e.g. ``"stress signal (p ≤ 0.001, R_max = 0.99)"`` (p at its smallest possible value,
        1 / (n_surrogates + 1)),
        ``"no significant stress signal (p = 0.41; R ≥ 0.32 of frame-to-frame changes
        detectable at 80 % power)"``, ``"inconclusive: too short to detect R < 0.72 (...)"``
        (:func:`tissuestress.stress.significance.verdict_text`) or
        ``"not testable: movie too short (5 frames)"``.
    """
    p = result.p_value
    n = int(result.frames["used"].sum()) if len(result.frames) else 0
    if not np.isfinite(p):
        if result.significance is None and result.params.get("n_surrogates", 1) == 0:
            return "significance not tested (n_surrogates = 0)"
        if n < _sig.MIN_TEST_FRAMES:
            return f"not testable: movie too short ({n} usable frames, need " \
                   f"{_sig.MIN_TEST_FRAMES})"
        return "not testable: R_{C,F} undefined (constant series)"
    test = result.significance
    return _sig.verdict_text(p, min_r=_sig.min_detectable_r(test, alpha=alpha), alpha=alpha,
                             r_max=result.r_max, n_surrogates=0 if test is None else
                             test.n_surrogates, n_frames=n)


def _duplicate_mask(table: pd.DataFrame):
    """(len(table),) bool: exact duplicates of an earlier row (None when there are none)."""
    cols = [c for c in ("frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1") if c in table]
    if not {"x0", "y0", "x1", "y1"} <= set(cols) or len(table) == 0:
        return None
    geo = ~((table["x0"] == table["x1"]) & (table["y0"] == table["y1"])).to_numpy()
    if not geo.any():
        return None
    dup = np.zeros(len(table), bool)
    dup[geo] = table.loc[geo, cols].duplicated(keep="first").to_numpy()
    return dup if dup.any() else None


def _duplicates_message(n: int, frames: np.ndarray) -> str:
    return (f"dropped {int(n)} duplicated row(s) (the same edge twice in a frame; they would "
            f"narrow the intervals) in {frames.size} frame(s): {frames[:10].tolist()}")


def _drop_duplicate_rows(table: pd.DataFrame, msgs: list) -> pd.DataFrame:
    """Drop exact duplicates of an edge (same frame, cells and end points), warned.

    Rows whose end points coincide (x0, y0) == (x1, y1) are never called duplicates: hand-made
    tables without geometry repeat them legitimately.
    """
    dup = _duplicate_mask(table)
    if dup is None:
        return table
    fr = np.unique(table["frame"].to_numpy()[dup])
    _warn(msgs, _duplicates_message(int(dup.sum()), fr))
    return table.loc[~dup]


class DuplicateDropper:
    """``prepare`` for :func:`tissuestress.junctions.edges.edge_arrays_from_chunks`: drops the rows
    :func:`infer` drops as duplicates, chunk by chunk (chunks must hold whole frames).

    After the chunks are consumed, :attr:`message` is the warning :func:`infer` gives for
    the whole table (None when nothing was dropped); prepend it to the arrays' warnings.
    """

    def __init__(self):
        self.n = 0
        self.frames: list[np.ndarray] = []

    def __call__(self, chunk: pd.DataFrame) -> pd.DataFrame:
        dup = _duplicate_mask(chunk)
        if dup is None:
            return chunk
        self.n += int(dup.sum())
        self.frames.append(np.unique(chunk["frame"].to_numpy()[dup]))
        return chunk.loc[~dup]

    @property
    def message(self) -> str | None:
        """The warning about the rows dropped so far (None when there were none)."""
        if not self.n:
            return None
        return _duplicates_message(self.n, np.unique(np.concatenate(self.frames)))


def _drop_absurd_lengths(ea: _edges.EdgeArrays, ratio: float, msgs: list) -> _edges.EdgeArrays:
    """Exclude edges longer than ``ratio`` times their frame's median length (warned)."""
    if ea.length.size == 0:
        return ea
    med = frame_medians(ea)
    bad = np.empty(ea.length.size, bool)
    for s in range(0, bad.size, _edges.CHUNK):  # chunks: temporaries bounded on long movies
        m = med[ea.index[s:s + _edges.CHUNK]]
        # ratio * m overflows to inf for a median near the float maximum: no finite length
        # exceeds it, which is the right answer, so the overflow is not a warning
        with np.errstate(invalid="ignore", over="ignore"):
            bad[s:s + _edges.CHUNK] = (m > 0) & (ea.length[s:s + _edges.CHUNK] > ratio * m)
    if not bad.any():
        return ea
    fr = np.unique(ea.frames[ea.index[bad]])
    _warn(msgs, f"excluded {int(bad.sum())} edge(s) longer than {ratio:g} x their frame's median "
          f"length (largest {ea.length[bad].max():.3g}; a tracing or unit error?) in "
          f"{fr.size} frame(s): {fr[:10].tolist()}")
    keep = ~bad
    # per-frame counts and means of the kept edges as edge_arrays makes them; the warnings
    # stay those of ``ea`` (already reported; no frame loses its median edge)
    out = _edges.finish_arrays(ea.frames, ea.index[keep], ea.length[keep], ea.angle[keep],
                         ea.row[keep], [], False)
    return replace(out, warnings=ea.warnings)


def frame_medians(ea: _edges.EdgeArrays) -> np.ndarray:
    """(T,) median raw length of each frame (NaN for a frame without edges).

    Edges grouped by frame (the usual table order) are sorted a group of frames of about
    ``edges.CHUNK`` edges at a time (whole frames), so that the sort's
    temporaries stay bounded however long the movie; otherwise all at once. The values are
    the same either way.
    """
    T = ea.n_frames
    starts = np.zeros(T + 1, np.int64)
    np.cumsum(ea.n_edges, out=starts[1:])
    idx = ea.index
    grouped = idx.size < 2 or not np.any(idx[1:] < idx[:-1])
    cuts = [0, T]
    if grouped:  # frame boundaries every ~_CHUNK edges
        cuts = np.unique(np.r_[0, np.searchsorted(starts, np.arange(
            _edges.CHUNK, int(starts[-1]), _edges.CHUNK), side="right") - 1, T])
        cuts = [int(c) for c in cuts]
    med = np.full(T, np.nan)
    for f0, f1 in zip(cuts[:-1], cuts[1:], strict=True):
        if f1 <= f0:
            continue
        if grouped:
            s, e = int(starts[f0]), int(starts[f1])
            seg, sidx = ea.length[s:e], idx[s:e]
        else:
            s, seg, sidx = 0, ea.length, idx
        srt = seg[np.lexsort((seg, sidx))]
        n = ea.n_edges[f0:f1]
        lo = starts[f0:f1] - s + (n - 1) // 2
        hi = starts[f0:f1] - s + n // 2
        ok = n > 0
        med[f0:f1][ok] = 0.5 * srt[lo[ok]] + 0.5 * srt[hi[ok]]  # no overflow
    return med


def _power_warning(T: int, edges_per_frame: float, msgs: list) -> None:
    """Warn when the measured detection probability at this movie size is low."""
    pw = _sig.detection_probability(T, edges_per_frame)
    if np.isfinite(pw) and pw < 0.5:
        _warn(msgs, f"significance: low power: a movie of {T} frames x {edges_per_frame:.0f} "
              f"edges detects a simulated shear stress signal with probability about "
              f"{100 * pw:.0f} % (docs/inference.md, 'Power'); a large p-value means little")


def _degenerate_warnings(r_map, l_grid, omega_grid, ls, ws, rmax, ls_i, ws_i, r_i, c_star,
                         msgs) -> None:
    """Name the ways a maximum can be degenerate (see :func:`infer`)."""
    finite_l = np.flatnonzero(np.isfinite(r_map).any(axis=1))
    if finite_l.size and (ls in (l_grid[finite_l].min(), l_grid[finite_l].max())):
        where = "smallest" if ls == l_grid[finite_l].min() else "largest"
        _warn(msgs, f"degenerate maximum: l* = {ls:.2f} is the {where} l of the grid where R is "
              "defined (the maximum may lie outside the grid or on a constant C(l))")
    full_circle = omega_grid.size >= 2 and (np.ptp(np.sort(omega_grid))
                                            + np.min(np.diff(np.sort(omega_grid)))) >= 179.999
    if not full_circle and ws in (omega_grid.min(), omega_grid.max()):
        _warn(msgs, f"degenerate maximum: ω* = {ws:.0f}° is on the edge of the ω grid")
    cs = c_star[np.isfinite(c_star)]
    if cs.size:
        frac = float(np.mean((cs == 0) | (cs == 1)))
        if frac > 0.5:
            _warn(msgs, f"degenerate C*: C(l*) is 0 or 1 in {int(round(frac * cs.size))} of "
                  f"{cs.size} frames (l* below the shortest or above the longest edge)")
    span_l = float(np.ptp(l_grid))
    if all(np.isfinite(ls_i)) and span_l > 0 and (ls_i[1] - ls_i[0]) > 0.5 * span_l:
        _warn(msgs, f"l* is not determined: its interval [{ls_i[0]:.2f}, {ls_i[1]:.2f}] covers "
              "more than half of the l grid")
    if all(np.isfinite(ws_i)) and (ws_i[1] - ws_i[0]) > 90.0:
        _warn(msgs, f"ω* is not determined: its interval [{ws_i[0]:.0f}, {ws_i[1]:.0f}]° covers "
              "more than half of the circle")
    for name, est, iv in (("l*", ls, ls_i), ("R_max", rmax, r_i)):
        if all(np.isfinite(iv)) and not (iv[0] - 1e-12 <= est <= iv[1] + 1e-12):
            side = "above" if est > iv[1] else "below"
            _warn(msgs, f"{name} = {est:.3g} lies {side} its own interval [{iv[0]:.3g}, "
                  f"{iv[1]:.3g}]: the estimate is biased by the search over the grid")
    if all(np.isfinite(ws_i)) and not (ws_i[0] - 1e-9 <= ws <= ws_i[1] + 1e-9):
        _warn(msgs, f"ω* = {ws:.0f}° lies outside its own interval [{ws_i[0]:.0f}, "
              f"{ws_i[1]:.0f}]°")


def _subset(ea: _edges.EdgeArrays, keep_frames: np.ndarray) -> _edges.EdgeArrays:
    """EdgeArrays restricted to the frames where ``keep_frames`` (T,) is True."""
    new_pos = np.cumsum(keep_frames) - 1
    sel = keep_frames[ea.index]
    return _edges.EdgeArrays(
        frames=ea.frames[keep_frames], index=new_pos[ea.index[sel]].astype(np.int64),
        length=ea.length[sel], angle=ea.angle[sel], n_edges=ea.n_edges[keep_frames],
        mean_length=ea.mean_length[keep_frames], row=ea.row[sel], warnings=ea.warnings)


# ----------------------------------------------------------------------------- calibrations


@dataclass(frozen=True)
class Calibration:
    """A fitted stress calibration σ = m e^{α C*} (``"exponential"``) or σ = m C*^β (``"power"``).

    Attributes
    ----------
    model : {"exponential", "power"}
    exponent : float
        α (exponential) or β (power law), dimensionless.
    m : float
        Unit conversion factor, in the unit of σ (SI: ``m = <mean_t σ / mean_t g(C*)>``).
    mse : float
        Mean squared error of the fit, in σ units squared, over all fitted points.
    n_points, n_samples : int
        Points and samples (movies / simulations) used.
    l_star : float or None
        The l* at which C* was measured, so the calibration can be applied to a new movie with
        ``infer(..., l_star=cal.l_star)``.
    stress_name : str or None
        Which stress was fitted (e.g. ``"sigma_xy"``).
    """

    model: str
    exponent: float
    m: float
    mse: float
    n_points: int
    n_samples: int = 1
    l_star: float | None = None
    stress_name: str | None = None

    def predict(self, c_star) -> np.ndarray:
        """Stress predicted from C* (array_like of fractions) in the unit of the fitted σ."""
        c = np.asarray(c_star, dtype=np.float64)
        return self.m * _basis(self.model, c, self.exponent)

    def to_dict(self) -> dict:
        """JSON-friendly record (what :meth:`save` writes)."""
        return {"model": self.model, "exponent": float(self.exponent), "m": float(self.m),
                "mse": float(self.mse), "n_points": int(self.n_points),
                "n_samples": int(self.n_samples),
                "l_star": None if self.l_star is None else float(self.l_star),
                "stress_name": self.stress_name}

    @classmethod
    def from_dict(cls, d: dict) -> Calibration:
        """Rebuild from :meth:`to_dict` output (e.g. read from JSON)."""
        try:
            model = str(d["model"])
            if model not in ("exponential", "power"):
                raise ValueError(f"unknown calibration model {model!r}")
            return cls(model=model, exponent=float(d["exponent"]), m=float(d["m"]),
                       mse=float(d.get("mse", np.nan)), n_points=int(d.get("n_points", 0)),
                       n_samples=int(d.get("n_samples", 1)),
                       l_star=None if d.get("l_star") is None else float(d["l_star"]),
                       stress_name=d.get("stress_name"))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"not a calibration record: {exc}") from exc

    def save(self, path) -> Path:
        """Write as JSON (atomically)."""

        return write_json(self.to_dict(), path)


def load_calibration(path) -> Calibration:
    """Read a calibration written by :meth:`Calibration.save`."""
    return Calibration.from_dict(json.loads(Path(path).read_text()))


def _basis(model: str, c: np.ndarray, k: float) -> np.ndarray:
    if model == "exponential":
        return np.exp(k * c)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.power(c, k)


def _samples(c_star, sigma):
    """Normalise inputs to lists of (c, σ) float arrays, one per sample."""
    if isinstance(c_star, (list, tuple)) and len(c_star) and np.ndim(c_star[0]) == 1 and (
        isinstance(sigma, (list, tuple))
    ):
        cs = [np.asarray(c, np.float64).ravel() for c in c_star]
        ss = [np.asarray(s, np.float64).ravel() for s in sigma]
        if len(cs) != len(ss):
            raise ValueError(f"{len(cs)} C* samples but {len(ss)} stress samples")
    else:
        cs = [np.asarray(c_star, np.float64).ravel()]
        ss = [np.asarray(sigma, np.float64).ravel()]
    for i, (c, s) in enumerate(zip(cs, ss, strict=True)):
        if c.size != s.size:
            raise ValueError(f"sample {i}: C* has {c.size} values but σ has {s.size}")
    return cs, ss


def _fit(model: str, c_star, sigma, bounds, l_star, stress_name) -> Calibration:
    cs, ss = _samples(c_star, sigma)
    clean_c, clean_s = [], []
    for c, s in zip(cs, ss, strict=True):
        ok = np.isfinite(c) & np.isfinite(s)
        if model == "power":
            bad = ok & (c <= 0)
            if bad.any():
                warnings.warn(f"power-law calibration: {int(bad.sum())} point(s) with C* <= 0 "
                              "dropped (C*^β is undefined there)", InferenceWarning, stacklevel=3)
            ok &= c > 0
        if ok.sum():
            clean_c.append(c[ok])
            clean_s.append(s[ok])
    n = sum(c.size for c in clean_c)
    if n < 2:
        raise ValueError(f"{model} calibration needs at least 2 finite points, got {n}")
    allc = np.concatenate(clean_c)
    alls = np.concatenate(clean_s)
    if np.ptp(allc) == 0:
        raise ValueError("C* is constant: the calibration exponent is not identifiable")

    def m_of(k):
        # SI: m = < mean_t σ / mean_t g(C) >, ensemble average over samples
        return float(np.mean([s.mean() / _basis(model, c, k).mean()
                              for c, s in zip(clean_c, clean_s, strict=True)]))

    def mse_of(k):
        m = m_of(k)
        r = alls - m * _basis(model, allc, k)
        v = float(np.mean(r * r))
        return v if np.isfinite(v) else np.inf

    lo, hi = bounds
    grid = np.linspace(lo, hi, 801)
    vals = np.array([mse_of(k) for k in grid])
    if not np.isfinite(vals).any():
        raise ValueError(f"{model} calibration: the model overflows for every exponent in "
                         f"{bounds}")
    j = int(np.argmin(vals))

    a, b = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    if b > a:
        res = minimize_scalar(mse_of, bounds=(a, b), method="bounded",
                              options={"xatol": 1e-10 * max(1.0, abs(grid[j]))})
        k = float(res.x) if res.fun <= vals[j] else float(grid[j])
    else:
        k = float(grid[j])
    if j in (0, grid.size - 1):
        warnings.warn(f"{model} calibration: the best exponent {k:g} is at the bound of "
                      f"{bounds}; widen the bounds", InferenceWarning, stacklevel=3)
    return Calibration(model=model, exponent=k, m=m_of(k), mse=mse_of(k), n_points=int(n),
                       n_samples=len(clean_c), l_star=l_star, stress_name=stress_name)


def fit_exponential(c_star, sigma, *, bounds=(-100.0, 100.0), l_star: float | None = None,
                    stress_name: str | None = None) -> Calibration:
    """Fit σ = m_exp e^{α C*} (SI, "Modeling tissue stress as a function of … C*").

    As in the SI, α is the only free parameter: for a given α the conversion factor is
    ``m_exp = < mean_t σ / mean_t e^{α C*} >`` (mean over the frames of each sample, then over
    samples), and α minimises the mean squared error over all points.

    Parameters
    ----------
    c_star : array_like (T,) or list of arrays (one per sample)
        C*(t) values (fractions).
    sigma : array_like (T,) or list of arrays
        Stress at the same frames, any unit (sign allowed).
    bounds : (float, float)
        Search interval of α.
    l_star : float, optional
        Stored with the calibration (the l* of C*).
    stress_name : str, optional
        Stored with the calibration.

    Returns
    -------
    Calibration
    """
    return _fit("exponential", c_star, sigma, bounds, l_star, stress_name)


def fit_power_law(c_star, sigma, *, bounds=(-20.0, 20.0), l_star: float | None = None,
                  stress_name: str | None = None) -> Calibration:
    """Fit σ = m_pow C*^β (SI), with ``m_pow = < mean_t σ / mean_t C*^β >``.

    Points with C* <= 0 are dropped (warned). Parameters and return as in
    :func:`fit_exponential`; ``bounds`` is the search interval of β.
    """
    return _fit("power", c_star, sigma, bounds, l_star, stress_name)
