"""Significance of the maximum of the R_{C(l),F(ω)} map: is there a stress signal at all?

``R_max`` is the largest of thousands of correlations over a handful of frames, so it is large
even when C(l, ·) and F(ω, ·) are unrelated (20 independent random tissues give R_max ≈ 0.7).
This module tests it against the null hypothesis *C and F are unrelated, but each keeps its own
autocorrelation and trend*.

Method
------
1. **Detrending** (``detrend``). Every series (each column of C and F) is transformed the same
   way: ``"none"`` (raw), ``"diff"`` (first differences x[t+1] - x[t], T - 1 points),
   ``"linear"`` or ``"smooth"`` (least-squares residual from a polynomial of degree 1 or
   :data:`SMOOTH_DEGREE` in t). Any two drifting series correlate, so without detrending a
   movie that only grows or drifts looks like a signal (docs/inference.md measures it).
2. **Standardisation.** Columns are centred and scaled to unit norm; the map is then the
   matrix product ``R = Zc^T Zf``. Columns that are constant over frames (C(l) = 0 at l below
   the shortest edge, ...) are dropped: their correlations are undefined.
3. **Surrogates** of one of the two (standardised) series, the same transform for all its
   columns so that the structure across the grid is kept:

   * ``"aaft"`` (default): amplitude-adjusted Fourier transform surrogates — every column is
     mapped by rank onto a Gaussian series, that is phase-randomised (one random phase per
     frequency shared by all columns), and the column's own values are put back in the rank
     order of the result. Keeps every column's values exactly (so its mean, variance and
     skewness: C(l) near the ends of the grid is a few edges out of hundreds) and its
     autocorrelation approximately;
   * ``"phase"``: multivariate Fourier phase randomisation of the series themselves (the DC
     term kept, the Nyquist term's sign random). Keeps every column's periodogram exactly, but
     makes the surrogates Gaussian, which made the test liberal on real tissue statistics:
     6.0-6.8 % false positives at α = 0.05 on 500 no-signal movies, against 4.2-5.0 % for
     ``"aaft"`` (docs/inference.md);
   * ``"shift"``: circular time shifts by 1 … T-1 frames (at most T - 1 distinct surrogates);
   * ``"block"``: random permutation of blocks of ``block`` consecutive frames.
   With ``detrend="diff"`` the surrogates are made from the series before differencing
   (a linear trend removed) and then differenced, so that they share the end effects of the
   observed differences (phase-randomising the differences themselves is liberal on short
   movies: 5.9 % false positives at α = 0.05 on 20-frame no-signal movies, against 4.8 %).
   With ``"linear"`` / ``"smooth"`` the surrogates are projected off the trend and
   re-standardised (same degrees of freedom as the observed residuals).
4. **Statistic and p-value.** For every surrogate the whole map is recomputed and its maximum
   over the grid taken (so the search over the grid is paid for). The maps of ``b``
   surrogates are one matrix product ``Zc^T [S_1 | … | S_b]`` (BLAS); C and F are computed
   once. ``p = (1 + #{max_b >= max_obs}) / (1 + B)``.
5. **One pair of series** (``pair_correlation_test``: R(σ_FI, C*), R(σ, C*), ...) gets the same
   test on a 1 x 1 grid, two-sided: the correlation of the first differences against AAFT
   surrogates of the linearly detrended levels, differenced. Two independent trending series
   get a uniform p (a permutation test of the levels calls most of them significant).
6. **Power.** From the (1 - α) quantile q of the null and the spread of a correlation over the
   movie's length (Fisher z: sd 1 / sqrt(n - 3) over n differences, or the spread of the pair
   null itself), ``detectable_r`` is the smallest true correlation of the detrended series
   found with probability 80 %; ``verdict_text`` says "inconclusive: too short to detect
   R < x" instead of "no signal" when x exceeds :data:`INCONCLUSIVE_R`.

References for the surrogate constructions: Theiler, Eubank, Longtin, Galdrikian & Farmer,
"Testing for nonlinearity in time series: the method of surrogate data", Physica D 58, 77 (1992)
(phase randomisation, AAFT); Prichard & Theiler, "Generating surrogate data for time series with
several simultaneously measured variables", Phys. Rev. Lett. 73, 951 (1994) (shared phases).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr, ndtri

from tissuestress.stress.defaults import DETREND, N_SURROGATES, SEED, SURROGATE

__all__ = [
    "DETRENDS",
    "SURROGATES",
    "MIN_TEST_FRAMES",
    "SignificanceResult",
    "check_methods",
    "detrend_series",
    "standardise",
    "surrogate_series",
    "max_correlation_test",
    "ALPHA",
    "POWER",
    "INCONCLUSIVE_R",
    "PAIR_TEST",
    "PairTestResult",
    "pair_correlation_test",
    "fisher_spread",
    "detectable_r",
    "power_against",
    "min_detectable_r",
    "power_summary",
    "verdict_text",
    "wilson_interval",
]

#: Detrending variants (see the module docstring).
DETRENDS = DETREND.choices
#: Surrogate constructions.
SURROGATES = SURROGATE.choices
#: Polynomial degree of the ``"smooth"`` trend.
SMOOTH_DEGREE = 3
#: Fewest frames (before detrending) for which a p-value is computed; below it p = NaN.
MIN_TEST_FRAMES = 8
#: Surrogates per chunk of the batched matrix product (bounds the memory to a few MB).
_CHUNK = 64


def detrend_series(X, method: str = DETREND.default) -> np.ndarray:
    """Remove the trend of every column of a (T, n) series.

    Parameters
    ----------
    X : array_like, shape (T, n) or (T,)
        Series over frames (one column per grid point).
    method : {"none", "diff", "linear", "smooth"}
        ``"diff"``: first differences, shape (T - 1, n); ``"linear"`` / ``"smooth"``: residual
        of a least-squares polynomial in t of degree 1 / :data:`SMOOTH_DEGREE` (shape (T, n));
        ``"none"``: a float copy.

    Returns
    -------
    ndarray, float64, shape (T, n) or (T - 1, n)
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim == 1:
        X = X[:, None]
    DETREND.check(method, "detrend")
    if method == "none":
        return X.copy()
    if method == "diff":
        return np.diff(X, axis=0)
    Q = trend_basis(X.shape[0], method)
    return X - Q @ (Q.T @ X)


def trend_basis(T: int, method: str):
    """Orthonormal basis (T, d + 1) of the polynomials in t removed by ``method`` (or None)."""
    if method not in ("linear", "smooth"):
        return None
    deg = min(1 if method == "linear" else SMOOTH_DEGREE, max(T - 2, 0))
    # QR of a Legendre Vandermonde matrix on [-1, 1]: well conditioned
    t = np.linspace(-1.0, 1.0, T)
    Q, _ = np.linalg.qr(np.polynomial.legendre.legvander(t, deg))
    return Q


def standardise(X, rel_tol: float = 1e-10):
    """Centre every column and scale it to unit Euclidean norm.

    Parameters
    ----------
    X : array_like, shape (T, n)
    rel_tol : float
        A column is constant (dropped) when its centred norm is below ``rel_tol`` times its
        largest absolute value times sqrt(T) (round-off of the centring).

    Returns
    -------
    Z : ndarray, shape (T, m)
        The m non-constant, finite columns, centred, unit norm.
    keep : ndarray of bool, shape (n,)
        Which columns of X are in Z.
    """
    X = np.asarray(X, dtype=np.float64)
    T = X.shape[0]
    finite = np.all(np.isfinite(X), axis=0)
    Xc = X - np.where(finite, X, 0.0).mean(axis=0)
    s = np.sqrt((np.where(finite, Xc, 0.0) ** 2).sum(axis=0))
    scale = np.abs(np.where(finite, X, 0.0)).max(axis=0, initial=0.0)
    keep = finite & (s > rel_tol * np.maximum(scale, 1e-300) * np.sqrt(max(T, 1)))
    return np.ascontiguousarray(Xc[:, keep] / s[keep]), keep


def surrogate_series(Z, n: int, method: str = "aaft", rng=None, block: int | None = None):
    """Surrogates of a (T, m) multivariate series, the same transform for every column.

    Parameters
    ----------
    Z : ndarray, shape (T, m)
        Centred series (e.g. from :func:`standardise`).
    n : int
        Number of surrogates.
    method : {"aaft", "phase", "shift", "block"}
        See the module docstring. ``"shift"`` uses distinct shifts while n <= T - 1 and
        repeats them beyond.
    rng : numpy.random.Generator
    block : int, optional
        Block length of ``"block"`` (default max(2, round(T ** (1/3)))).

    Returns
    -------
    S : ndarray, shape (n, T, m)
        For ``"phase"`` every column keeps its periodogram (so its mean and norm); for
        ``"aaft"`` every column is a permutation of its values; ``"shift"`` and ``"block"``
        permute the frames.
    """
    Z = np.asarray(Z, dtype=np.float64)
    rng = np.random.default_rng() if rng is None else rng
    params = _surrogate_params(Z.shape[0], int(n), method, rng, block)
    return _apply_surrogates(Z, params, method)


def _surrogate_params(T: int, n: int, method: str, rng, block):
    """The random part of n surrogates: phase factors (n, K) or frame orders (n, T)."""
    SURROGATE.check(method, "surrogate")
    if method in ("phase", "aaft"):
        K = T // 2 + 1
        ph = rng.uniform(0.0, 2.0 * np.pi, size=(n, K))
        ph[:, 0] = 0.0
        if T % 2 == 0:  # the Nyquist coefficient of a real series is real: random sign
            ph[:, -1] = np.pi * rng.integers(0, 2, size=n)
        return np.exp(1j * ph)
    if method == "shift":
        if T < 2:
            return np.zeros((n, T), np.int64)
        shifts = np.resize(rng.permutation(np.arange(1, T)), n)
        return (np.arange(T)[None, :] + shifts[:, None]) % T
    # "block"
    b = max(2, int(round(T ** (1.0 / 3.0)))) if block is None else int(block)
    if b < 1:
        raise ValueError(f"block must be >= 1, got {block!r}")
    starts = np.arange(0, T, b)
    return np.array([np.concatenate([np.arange(s, min(s + b, T))
                                     for s in rng.permutation(starts)])
                     for _ in range(n)], dtype=np.int64).reshape(n, T)


def _apply_surrogates(Z: np.ndarray, params: np.ndarray, method: str) -> np.ndarray:
    """Surrogates (n, T, m) of Z from :func:`_surrogate_params` output."""
    ZT = np.ascontiguousarray(np.asarray(Z, dtype=np.float64).T)
    return np.ascontiguousarray(_surrogate_maker(ZT, method)(params).transpose(0, 2, 1))


def _surrogate_maker(ZT: np.ndarray, method: str):
    """A function ``params -> (b, m, T)`` surrogates of the (m, T) series ``ZT``.

    The work that does not depend on the random part (the spectrum, the ranks and sorted
    values of AAFT) is done once, here. Frames run along the last, contiguous axis, so the
    FFTs, sorts and the later differencing and matrix products stream through memory.
    """
    m, T = ZT.shape
    if method == "phase":
        spec = np.fft.rfft(ZT, axis=1)                                 # (m, K)
        return lambda p: np.fft.irfft(spec[None, :, :] * p[:, None, :], n=T, axis=2)
    if method == "aaft":
        ranks = np.argsort(np.argsort(ZT, axis=1, kind="stable"), axis=1, kind="stable")
        gauss = ndtri((ranks + 1.0) / (T + 1.0))        # Gaussian series with Z's ranks
        spec = np.fft.rfft(gauss, axis=1)
        srt = np.sort(ZT, axis=1)

        def aaft(p):
            ys = np.fft.irfft(spec[None, :, :] * p[:, None, :], n=T, axis=2)   # (b, m, T)
            # the k-th smallest value of Z goes where the surrogate has its k-th smallest
            order = np.argsort(ys, axis=2).reshape(-1, T)
            order += (np.arange(order.shape[0]) * T)[:, None]
            out = np.empty_like(ys)
            out.reshape(-1)[order.reshape(-1)] = np.broadcast_to(srt, ys.shape).reshape(-1)
            return out

        return aaft
    return lambda p: np.ascontiguousarray(ZT[:, p].transpose(1, 0, 2))


@dataclass(frozen=True, eq=False)
class SignificanceResult:
    """Result of :func:`max_correlation_test`.

    Attributes
    ----------
    p_value : float
        ``(1 + #{surrogate maxima >= observed}) / (1 + n_surrogates)``; NaN when the movie is
        too short or the map is undefined.
    statistic : float
        Observed maximum over the grid of R on the (detrended) series.
    l_index, omega_index : int
        Grid position of that maximum (-1 if undefined).
    null : ndarray, shape (n_surrogates,)
        Maximum over the grid of every surrogate map.
    n_frames : int
        Frames of the movie (before detrending).
    detrend, surrogate : str
    n_surrogates, seed : int
    warnings : tuple of str
    """

    p_value: float
    statistic: float
    l_index: int
    omega_index: int
    null: np.ndarray
    n_frames: int
    detrend: str
    surrogate: str
    n_surrogates: int
    seed: int
    warnings: tuple = field(default=())

    def null_quantile(self, q: float) -> float:
        """Quantile q of the surrogate maxima (NaN without surrogates)."""
        return float(np.quantile(self.null, q)) if self.null.size else float("nan")

    def to_dict(self) -> dict:
        """JSON-friendly summary (NaN as None)."""
        def f(x):
            x = float(x)
            return x if np.isfinite(x) else None

        return {"p_value": f(self.p_value), "statistic": f(self.statistic),
                "null_q50": f(self.null_quantile(0.5)), "null_q95": f(self.null_quantile(0.95)),
                "null_q99": f(self.null_quantile(0.99)), "n_frames": int(self.n_frames),
                "detrend": self.detrend, "surrogate": self.surrogate,
                "n_surrogates": int(self.n_surrogates), "seed": int(self.seed),
                "l_index": int(self.l_index), "omega_index": int(self.omega_index),
                "warnings": list(self.warnings)}

    @classmethod
    def from_dict(cls, d: dict, null=None) -> SignificanceResult:
        """Rebuild from :meth:`to_dict` output and, optionally, the surrogate maxima."""
        def f(x):
            return np.nan if x is None else float(x)

        return cls(p_value=f(d.get("p_value")), statistic=f(d.get("statistic")),
                   l_index=int(d.get("l_index", -1)), omega_index=int(d.get("omega_index", -1)),
                   null=np.zeros(0) if null is None else np.asarray(null, np.float64),
                   n_frames=int(d.get("n_frames", 0)), detrend=str(d.get("detrend", "")),
                   surrogate=str(d.get("surrogate", "")),
                   n_surrogates=int(d.get("n_surrogates", 0)), seed=int(d.get("seed", 0)),
                   warnings=tuple(d.get("warnings", ())))


def null_maxima(Zc: np.ndarray, S_source: np.ndarray, n: int, method: str, rng,
                block, Q=None, diff: bool = False) -> np.ndarray:
    """Max over the grid of Zc^T S_b for n surrogates S_b of S_source, in chunks.

    With a trend basis Q (T, d) the surrogates are projected onto the complement of the trend
    (where the detrended observed series live) and re-standardised, so that they have the
    same degrees of freedom as the observed residuals. With ``diff`` the source holds the
    series *before* differencing (T + 1 frames): every surrogate is differenced and
    re-standardised, so that it shares the end effects of the observed differences.

    Parameters
    ----------
    Zc : ndarray, shape (T, n_c)
        The fixed standardised series.
    S_source : ndarray, shape (T_s, m)
        The series the surrogates are made of (T_s = T, or T + 1 with ``diff``).
    n : int
        Number of surrogates.
    method : str
        One of :data:`SURROGATES`.
    rng : numpy.random.Generator
    block : int or None
        Block length of ``"block"``.
    Q : ndarray, shape (T, d), optional
        Orthonormal trend basis (:func:`trend_basis`).
    diff : bool
        Difference the surrogates (see above).

    Returns
    -------
    ndarray, shape (n,)
        The largest entry of each surrogate's (n_c, m) correlation map.
    """
    Tn, m = S_source.shape
    Zc = np.ascontiguousarray(Zc, dtype=np.float64)
    out = np.empty(n)
    params = _surrogate_params(Tn, n, method, rng, block)
    make = _surrogate_maker(np.ascontiguousarray(np.asarray(S_source, np.float64).T), method)
    for start in range(0, n, _CHUNK):
        b = min(_CHUNK, n - start)
        S = make(params[start:start + b])                             # (b, m, Tn)
        if diff:
            S = np.diff(S, axis=2)
        if Q is not None:
            S -= (S @ Q) @ Q.T
        if Q is not None or diff:
            S -= S.mean(axis=2, keepdims=True)
            nrm = np.sqrt(np.einsum("bmt,bmt->bm", S, S))[:, :, None]
            S /= np.where(nrm > 0, nrm, 1.0)
        # one GEMM for the chunk: (b*m, T) @ (T, n_c), then the maximum of each map
        R = S.reshape(b * m, S.shape[2]) @ Zc
        out[start:start + b] = R.reshape(b, -1).max(axis=1)
    return out


def check_methods(detrend: str, surrogate: str) -> None:
    """Raise ValueError unless ``detrend`` is in :data:`DETRENDS` and ``surrogate`` in
    :data:`SURROGATES` (the options of :func:`max_correlation_test`, also checked up front by
    :func:`tissuestress.stress.inference.infer`).

    Parameters
    ----------
    detrend : str
    surrogate : str
    """
    DETREND.check(detrend, "detrend")
    SURROGATE.check(surrogate, "surrogate")


def max_correlation_test(C, F, *, detrend: str = DETREND.default,
                         surrogate: str = SURROGATE.default,
                         n_surrogates: int = N_SURROGATES.default, seed: int = SEED.default,
                         block: int | None = None,
                         min_frames: int = MIN_TEST_FRAMES) -> SignificanceResult:
    """Test the maximum over the grid of the R_{C,F} map against unrelated series.

    Parameters
    ----------
    C : array_like, shape (T, n_l)
        C(l, t) (fractions), one column per l.
    F : array_like, shape (T, n_ω)
        F(ω, t) (fractions), one column per ω.
    detrend : {"none", "diff", "linear", "smooth"}
        Transform applied to every series before correlating (module docstring).
    surrogate : {"aaft", "phase", "shift", "block"}
        Construction of the null (default AAFT, chosen by the false-positive rates of
        docs/inference.md).
    n_surrogates : int
        Number of surrogate maps B (>= 1); the p-value resolution is 1 / (B + 1).
    seed : int
        Seed (>= 0); the same seed gives the same p-value.
    block : int, optional
        Block length for ``surrogate="block"``.
    min_frames : int
        Movies with fewer frames get p = NaN and a warning (never an exception).

    Returns
    -------
    SignificanceResult

    Notes
    -----
    The surrogates are made from whichever of the two (standardised, detrended) series has
    fewer non-constant columns; the null is symmetric in C and F.
    """
    check_methods(detrend, surrogate)
    n_surrogates = int(n_surrogates)
    if n_surrogates < 1:
        raise ValueError(f"n_surrogates must be >= 1, got {n_surrogates}")
    seed = SEED.check(seed, "seed")
    C = np.asarray(C, dtype=np.float64)
    F = np.asarray(F, dtype=np.float64)
    if C.ndim == 1:
        C = C[:, None]
    if F.ndim == 1:
        F = F[:, None]
    if C.ndim != 2 or F.ndim != 2 or C.shape[0] != F.shape[0]:
        raise ValueError(f"C and F must be (T, n) arrays with the same T, got {C.shape}, "
                         f"{F.shape}")
    T = C.shape[0]
    msgs: list[str] = []

    def empty(msg: str) -> SignificanceResult:
        msgs.append(msg)
        return SignificanceResult(np.nan, np.nan, -1, -1, np.zeros(0), T, detrend, surrogate,
                                  n_surrogates, int(seed), tuple(msgs))

    if T < max(int(min_frames), 3):
        return empty(f"significance: the movie is too short to test ({T} frame(s), need "
                     f"{max(int(min_frames), 3)}): p = NaN")
    Zc, kc = standardise(detrend_series(C, detrend))
    Zf, kf = standardise(detrend_series(F, detrend))
    if Zc.shape[1] == 0 or Zf.shape[1] == 0:
        return empty("significance: every C(l) or F(ω) series is constant over frames "
                     f"(after detrend={detrend!r}): p = NaN")
    R = Zc.T @ Zf
    k = int(np.argmax(R))
    i, j = np.unravel_index(k, R.shape)
    stat = float(min(R[i, j], 1.0))
    l_index = int(np.flatnonzero(kc)[i])
    w_index = int(np.flatnonzero(kf)[j])
    rng = np.random.default_rng(int(seed))
    if surrogate == "shift" and n_surrogates > Zc.shape[0] - 1:
        msgs.append(f"significance: only {Zc.shape[0] - 1} distinct circular shifts exist; "
                    f"{n_surrogates} requested (repeats; p >= 1/{Zc.shape[0]})")
    Q = trend_basis(Zc.shape[0], detrend)
    # surrogates of the series with fewer columns (less work); maps are symmetric in C, F
    fixed, (X, keep) = (Zc, (F, kf)) if Zf.shape[1] <= Zc.shape[1] else (Zf, (C, kc))
    if detrend == "diff":
        # surrogates of the (linearly detrended) levels, then differenced like the data
        src = detrend_series(X[:, keep], "linear")
        null = null_maxima(fixed, src, n_surrogates, surrogate, rng, block, None, diff=True)
    else:
        src = Zf if fixed is Zc else Zc
        null = null_maxima(fixed, src, n_surrogates, surrogate, rng, block, Q)
    null = np.minimum(null, 1.0)
    # ties within round-off count as exceedances (conservative)
    p = (1.0 + np.count_nonzero(null >= stat - 1e-12)) / (1.0 + n_surrogates)
    return SignificanceResult(float(p), stat, l_index, w_index, null, T, detrend, surrogate,
                              n_surrogates, int(seed), tuple(msgs))


def detection_probability(n_frames: int, edges_per_frame: float) -> float:
    """Measured probability that a simulator shear movie of this size gives p <= 0.05.

    The entry of :data:`POWER_TABLE` at the largest measured size not above the movie's
    (frames, then edges per frame; the smallest measured edge count when below all), measured
    by ``benchmarks/bench_significance.py --part power`` (docs/inference.md, "Power") with the
    default test. 0 below the smallest measured length; NaN when the table is empty.

    Parameters
    ----------
    n_frames : int
        Frames of the movie.
    edges_per_frame : float
        Typical (median) number of used edges per frame.

    Returns
    -------
    float in [0, 1] or NaN
    """
    if not POWER_TABLE:
        return float("nan")
    frames = sorted({k[0] for k in POWER_TABLE})
    edges = sorted({k[1] for k in POWER_TABLE})
    f = [v for v in frames if v <= n_frames]
    e = [v for v in edges if v <= edges_per_frame]
    if not f:
        return 0.0
    key = (f[-1], e[-1] if e else edges[0])
    return float(POWER_TABLE.get(key, float("nan")))


#: (frames, edges per frame) -> measured detection probability (p <= 0.05, default test) of
#: single-tissue simulator shear movies with 0.01 strain per frame and a different random
#: subset of the edges in every frame (measurement noise); ``benchmarks/bench_significance.py
#: --part power --tag windows`` and ``--tag windows_ref``, docs/inference.md "Power".
POWER_TABLE: dict = {
    (8, 30): 0.06, (10, 30): 0.06, (15, 30): 0.19, (20, 30): 0.23, (30, 30): 0.27,
    (50, 30): 0.59,
    (8, 100): 0.05, (10, 100): 0.12, (15, 100): 0.11, (20, 100): 0.20, (30, 100): 0.50,
    (50, 100): 0.66,
}

# ----------------------------------------------------------------------------- pairs and power
#
# One correlation between two per-frame series (R(σ_FI, C*), R(σ, C*), ...) gets the same
# trend-robust test as R_max: the correlation of their first differences against AAFT
# surrogates of one of them (made from its linearly detrended levels, then differenced), and
# a power statement from the same null: the smallest correlation of first differences that
# the test detects with 80 % probability at the movie's length.

#: Significance level of the verdicts and of the detectable correlation.
ALPHA = 0.05
#: Power at which the smallest detectable correlation is stated.
POWER = 0.8
#: A test that cannot detect a correlation of first differences below this value (at
#: :data:`POWER`) is too weak for "no signal": its verdict is "inconclusive".
INCONCLUSIVE_R = 0.5


@dataclass(frozen=True, eq=False)
class PairTestResult:
    """Result of :func:`pair_correlation_test`.

    Attributes
    ----------
    r : float
        Pearson correlation of the two series as given (levels; trends included), the
        number to report.
    r_diff : float
        Pearson correlation of their first differences: the statistic tested.
    p_value : float
        Two-sided: ``(1 + #{|surrogate r_diff| >= |r_diff|}) / (1 + n_surrogates)``; NaN when
        the series are too short or constant.
    null : ndarray, shape (n_surrogates,)
        r_diff of every surrogate (signed).
    min_detectable_r : float
        Smallest |correlation of first differences| detected (p <= ``alpha``) with
        probability ``power`` (:func:`detectable_r`); NaN without a null.
    n_frames : int
        Frames where both series are finite.
    n_surrogates, seed : int
    alpha, power : float
    warnings : tuple of str
    """

    r: float
    r_diff: float
    p_value: float
    null: np.ndarray
    min_detectable_r: float
    n_frames: int
    n_surrogates: int
    seed: int
    alpha: float = ALPHA
    power: float = POWER
    warnings: tuple = field(default=())

    def to_dict(self) -> dict:
        """JSON-friendly summary (NaN as None), without the null."""
        def f(x):
            x = float(x)
            return x if np.isfinite(x) else None

        return {"r": f(self.r), "r_diff": f(self.r_diff), "p_value": f(self.p_value),
                "test": PAIR_TEST, "min_detectable_r": f(self.min_detectable_r),
                "power": float(self.power), "alpha": float(self.alpha),
                "n_frames": int(self.n_frames), "n_surrogates": int(self.n_surrogates),
                "seed": int(self.seed), "warnings": list(self.warnings)}


#: How :func:`pair_correlation_test` tests (recorded beside its p-values).
PAIR_TEST = ("two-sided, correlation of first differences against AAFT surrogates of the "
             "linearly detrended levels (differenced)")


def fisher_spread(n: int) -> float:
    """Standard deviation of atanh(r) for a Pearson r over ``n`` independent points.

    Parameters
    ----------
    n : int
        Number of points (differences, for a differenced series).

    Returns
    -------
    float
        ``1 / sqrt(n - 3)``; NaN for n <= 3.
    """
    return 1.0 / np.sqrt(n - 3.0) if n > 3 else float("nan")


def detectable_r(threshold: float, spread: float, power: float = POWER) -> float:
    """Smallest true correlation whose estimate exceeds ``threshold`` with probability ``power``.

    On the Fisher scale an estimated correlation is about normal around atanh(ρ) with
    standard deviation ``spread``, whatever ρ, so the test "estimate >= threshold" has power
    ``Φ((atanh ρ - atanh threshold) / spread)`` against ρ; this inverts it.

    Parameters
    ----------
    threshold : float
        Critical value of the test (e.g. the 95 % quantile of the surrogate null), in (-1, 1).
    spread : float
        Standard deviation of atanh(estimate) (:func:`fisher_spread`, or measured).
    power : float
        Probability of detection, in (0, 1).

    Returns
    -------
    float
        ρ in (-1, 1); NaN when an input is not finite.
    """
    if not (np.isfinite(threshold) and np.isfinite(spread)):
        return float("nan")
    if not 0.0 < power < 1.0:
        raise ValueError(f"power must be in (0, 1), got {power!r}")
    t = float(np.clip(threshold, -1 + 1e-12, 1 - 1e-12))
    return float(np.tanh(np.arctanh(t) + ndtri(power) * spread))


def power_against(r: float, threshold: float, spread: float) -> float:
    """Probability that a test with critical value ``threshold`` detects a true correlation r.

    The inverse of :func:`detectable_r`: ``Φ((atanh r - atanh threshold) / spread)``.

    Parameters
    ----------
    r, threshold : float
        True correlation and critical value, in (-1, 1).
    spread : float
        Standard deviation of atanh(estimate).

    Returns
    -------
    float in [0, 1] (NaN when an input is not finite)
    """
    if not (np.isfinite(r) and np.isfinite(threshold) and np.isfinite(spread)) or spread <= 0:
        return float("nan")
    clip = lambda v: float(np.clip(v, -1 + 1e-12, 1 - 1e-12))  # noqa: E731
    return float(ndtr((np.arctanh(clip(r)) - np.arctanh(clip(threshold))) / spread))


def min_detectable_r(result: SignificanceResult, power: float = POWER,
                     alpha: float = ALPHA) -> float:
    """Smallest correlation of first differences that :func:`max_correlation_test` detects.

    The test rejects when the maximum over the grid reaches the (1 - α) quantile q of the
    surrogate maxima. If C(l, ·) and F(ω, ·) at one grid point have a true correlation ρ
    (of the detrended series), the maximum is at least their estimate, which is about normal
    around atanh ρ with sd 1 / sqrt(n - 3) on the Fisher scale (n: points after detrending,
    T - 1 for first differences); so the test detects ρ >= :func:`detectable_r`(q, ...) with
    probability at least ``power``: an upper bound of the smallest detectable ρ.

    Parameters
    ----------
    result : SignificanceResult
        With its surrogate maxima, or rebuilt from :meth:`SignificanceResult.to_dict`
        (without the null: NaN).
    power, alpha : float

    Returns
    -------
    float (NaN when the test was not run)
    """
    if result is None or not np.isfinite(result.statistic):
        return float("nan")
    n = int(result.n_frames) - (1 if result.detrend == "diff" else 0)
    if not result.null.size:
        return float("nan")
    return detectable_r(result.null_quantile(1.0 - alpha), fisher_spread(n), power)


def power_summary(result: SignificanceResult | None, power: float = POWER,
                  alpha: float = ALPHA) -> dict:
    """What the R_max test could have detected, JSON-friendly (for ``summary.json``).

    Parameters
    ----------
    result : SignificanceResult or None
    power, alpha : float

    Returns
    -------
    dict
        ``min_detectable_r`` (:func:`min_detectable_r`; None when not tested), ``power``,
        ``alpha``, ``statistic`` (what the correlation is of), ``inconclusive_above``
        (:data:`INCONCLUSIVE_R`).
    """
    r = min_detectable_r(result, power, alpha) if result is not None else float("nan")
    what = "correlation of first differences" if result is not None and \
        result.detrend == "diff" else ("correlation of the detrended series"
                                       if result is not None else None)
    return {"min_detectable_r": float(r) if np.isfinite(r) else None, "power": float(power),
            "alpha": float(alpha), "statistic": what,
            "inconclusive_above": float(INCONCLUSIVE_R)}


def verdict_text(p_value: float, *, min_r: float = float("nan"), r_max: float = float("nan"),
                 n_surrogates: int = 0, n_frames: int = 0, alpha: float = ALPHA,
                 what: str = "stress signal") -> str:
    """One line for a person from a p-value and the power of its test.

    Parameters
    ----------
    p_value : float
        NaN: the caller says why it was not tested.
    min_r : float
        Smallest detectable correlation of first differences (:func:`min_detectable_r`).
    r_max : float
        The correlation to quote when significant.
    n_surrogates : int
        p at 1 / (n_surrogates + 1) is written "p ≤ ...".
    n_frames : int
        Frames of the movie (quoted when inconclusive).
    alpha : float
    what : str
        The effect tested, e.g. ``"stress signal"``.

    Returns
    -------
    str
        ``"stress signal (p ≤ 0.001, R_max = 0.98)"``; ``"no significant stress signal
        (p = 0.41; R ≥ 0.32 of frame-to-frame changes detectable at 80 % power)"``; or, when
        ``min_r`` > :data:`INCONCLUSIVE_R` (or unknown), ``"inconclusive: too short to
        detect R < 0.72 (of frame-to-frame changes at 80 % power; p = 0.06, 51 frames)"``.
    """
    p = float(p_value)
    B = int(n_surrogates)
    ps = f"p ≤ {1.0 / (B + 1):.2g}" if B and p <= 1.0 / (B + 1) + 1e-12 else f"p = {p:.2g}"
    if p <= alpha:
        rs = f", R_max = {r_max:.2f}" if np.isfinite(r_max) else ""
        return f"{what} ({ps}{rs})"
    pw = f"{100 * POWER:.0f} %"
    if np.isfinite(min_r) and min_r <= INCONCLUSIVE_R:
        return (f"no significant {what} ({ps}; R ≥ {min_r:.2f} of frame-to-frame changes "
                f"detectable at {pw} power)")
    fr = f", {int(n_frames)} frames" if n_frames else ""
    if not np.isfinite(min_r):
        return f"inconclusive: power unknown ({ps}{fr})"
    return (f"inconclusive: too short to detect R < {min_r:.2f} (of frame-to-frame changes "
            f"at {pw} power; {ps}{fr})")


def pair_correlation_test(a, b, *, n_surrogates: int = N_SURROGATES.default,
                          seed: int = SEED.default,
                          min_frames: int = MIN_TEST_FRAMES, power: float = POWER,
                          alpha: float = ALPHA) -> PairTestResult:
    """Trend-robust significance and power of the correlation of two per-frame series.

    The test of :func:`max_correlation_test` (default options) for one pair: the statistic
    is the Pearson correlation of the first differences; the null is made of AAFT
    surrogates of the linearly detrended levels of ``b``, differenced; p is two-sided.
    Two series that only trend (or drift like random walks) get a uniform p, whereas a
    plain permutation test of the levels calls almost every such pair significant.

    Parameters
    ----------
    a, b : array_like, shape (T,)
        Per-frame series (any units); frames where either is NaN are dropped (their
        neighbours are then differenced across the gap).
    n_surrogates : int
        B >= 1; p resolution 1 / (B + 1).
    seed : int
        >= 0; the same seed gives the same p.
    min_frames : int
        Fewer finite frames: p = NaN and a warning.
    power, alpha : float
        For :attr:`PairTestResult.min_detectable_r`: ``detectable_r(q, s, power)`` with q the
        (1 - α) quantile of |null| and s the standard deviation of atanh(null), the spread of
        the statistic at this length and autocorrelation.

    Returns
    -------
    PairTestResult
    """
    n_surrogates = int(n_surrogates)
    if n_surrogates < 1:
        raise ValueError(f"n_surrogates must be >= 1, got {n_surrogates}")
    seed = SEED.check(seed, "seed")
    x = np.asarray(a, dtype=np.float64).ravel()
    y = np.asarray(b, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise ValueError(f"a and b must have the same length, got {x.size} and {y.size}")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    T = int(x.size)
    nan = float("nan")

    def empty(msg: str, r=nan) -> PairTestResult:
        return PairTestResult(r, nan, nan, np.zeros(0), nan, T, n_surrogates, int(seed),
                              alpha, power, (msg,))

    if T < max(int(min_frames), 4):
        return empty(f"pair test: too short to test ({T} frame(s) where both series are "
                     f"finite, need {max(int(min_frames), 4)}): p = NaN",
                     _pearson(x, y) if T >= 3 else nan)
    r = _pearson(x, y)
    zx, kx = standardise(np.diff(x)[:, None])
    zy, ky = standardise(np.diff(y)[:, None])
    if not (kx.all() and ky.all()):
        return empty("pair test: a series does not change over frames: p = NaN", r)
    stat = float(np.clip(zx[:, 0] @ zy[:, 0], -1.0, 1.0))
    rng = np.random.default_rng(int(seed))
    S = surrogate_series(detrend_series(y, "linear"), n_surrogates, "aaft", rng)  # (B, T, 1)
    S = np.diff(S[:, :, 0], axis=1)
    S -= S.mean(axis=1, keepdims=True)
    nrm = np.sqrt((S * S).sum(axis=1))
    null = np.clip(S @ zx[:, 0] / np.where(nrm > 0, nrm, 1.0), -1.0, 1.0)
    p = (1.0 + np.count_nonzero(np.abs(null) >= abs(stat) - 1e-12)) / (1.0 + n_surrogates)
    q = float(np.quantile(np.abs(null), 1.0 - alpha))
    spread = float(np.std(np.arctanh(np.clip(null, -1 + 1e-12, 1 - 1e-12))))
    return PairTestResult(r, stat, float(p), null, detectable_r(q, spread, power), T,
                          n_surrogates, int(seed), alpha, power, ())


def _pearson(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson r of two 1-D arrays (NaN when one is constant)."""
    xc, yc = x - x.mean(), y - y.mean()
    den = np.sqrt((xc * xc).sum() * (yc * yc).sum())
    return float(np.clip((xc * yc).sum() / den, -1.0, 1.0)) if den > 0 else float("nan")


def wilson_interval(k, n, confidence: float = 0.95):
    r"""Wilson score interval of a binomial proportion, element-wise.

    Parameters
    ----------
    k : array_like
        Successes; may be fractional (an effective count :math:`p\,n_{eff}` of weighted data).
    n : array_like, broadcastable with ``k``
        Trials (or the effective sample size). Where ``n == 0`` the interval is NaN.
    confidence : float, default 0.95
        Two-sided level, in (0, 1).

    Returns
    -------
    lo, hi : ndarray
        Interval bounds of :math:`k / n`, clipped to [0, 1]; the shape of ``k`` and ``n``
        broadcast together.
    """
    if not 0 < float(confidence) < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    z = float(ndtri(0.5 + float(confidence) / 2))
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        den = 1.0 + z * z / n
        centre = (p + z * z / (2 * n)) / den
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
