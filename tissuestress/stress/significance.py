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

References for the surrogate constructions: Theiler, Eubank, Longtin, Galdrikian & Farmer,
"Testing for nonlinearity in time series: the method of surrogate data", Physica D 58, 77 (1992)
(phase randomisation, AAFT); Prichard & Theiler, "Generating surrogate data for time series with
several simultaneously measured variables", Phys. Rev. Lett. 73, 951 (1994) (shared phases).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtri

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
]

#: Detrending variants (see the module docstring).
DETRENDS = ("none", "diff", "linear", "smooth")
#: Surrogate constructions.
SURROGATES = ("phase", "aaft", "shift", "block")
#: Polynomial degree of the ``"smooth"`` trend.
SMOOTH_DEGREE = 3
#: Fewest frames (before detrending) for which a p-value is computed; below it p = NaN.
MIN_TEST_FRAMES = 8
#: Surrogates per chunk of the batched matrix product (bounds the memory to a few MB).
_CHUNK = 64


def detrend_series(X, method: str = "diff") -> np.ndarray:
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
    if method not in DETRENDS:
        raise ValueError(f"detrend must be one of {DETRENDS}, got {method!r}")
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
    if method == "block":
        b = max(2, int(round(T ** (1.0 / 3.0)))) if block is None else int(block)
        if b < 1:
            raise ValueError(f"block must be >= 1, got {block!r}")
        starts = np.arange(0, T, b)
        return np.array([np.concatenate([np.arange(s, min(s + b, T))
                                         for s in rng.permutation(starts)])
                         for _ in range(n)], dtype=np.int64).reshape(n, T)
    raise ValueError(f"surrogate must be one of {SURROGATES}, got {method!r}")


def _apply_surrogates(Z: np.ndarray, params: np.ndarray, method: str) -> np.ndarray:
    """Surrogates (n, T, m) of Z from :func:`_surrogate_params` output."""
    if method == "phase":
        spec = np.fft.rfft(Z, axis=0)                                  # (K, m)
        return np.fft.irfft(spec[None, :, :] * params[:, :, None], n=Z.shape[0], axis=1)
    if method == "aaft":

        T = Z.shape[0]
        ranks = np.argsort(np.argsort(Z, axis=0, kind="stable"), axis=0, kind="stable")
        gauss = ndtri((ranks + 1.0) / (T + 1.0))        # Gaussian series with Z's ranks
        spec = np.fft.rfft(gauss, axis=0)
        ys = np.fft.irfft(spec[None, :, :] * params[:, :, None], n=T, axis=1)
        # the k-th smallest value of Z goes where the surrogate has its k-th smallest value
        out = np.empty_like(ys)
        np.put_along_axis(out, np.argsort(ys, axis=1),
                          np.broadcast_to(np.sort(Z, axis=0), ys.shape), axis=1)
        return out
    return Z[params]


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
    """
    Tn, m = S_source.shape
    ZcT = np.ascontiguousarray(Zc.T)
    T = ZcT.shape[1]
    out = np.empty(n)
    params = _surrogate_params(Tn, n, method, rng, block)
    for start in range(0, n, _CHUNK):
        b = min(_CHUNK, n - start)
        S = _apply_surrogates(S_source, params[start:start + b], method)   # (b, Tn, m)
        if diff:
            S = np.diff(S, axis=1)
        if Q is not None:
            S -= np.einsum("td,bdm->btm", Q, np.einsum("td,btm->bdm", Q, S))
        if Q is not None or diff:
            S -= S.mean(axis=1, keepdims=True)
            nrm = np.sqrt((S * S).sum(axis=1, keepdims=True))
            S /= np.where(nrm > 0, nrm, 1.0)
        # one GEMM for the chunk: (n_c, T) @ (T, b*m)
        R = ZcT @ np.ascontiguousarray(S.transpose(1, 0, 2)).reshape(T, b * m)
        out[start:start + b] = R.reshape(ZcT.shape[0], b, m).max(axis=(0, 2))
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
    if detrend not in DETRENDS:
        raise ValueError(f"detrend must be one of {DETRENDS}, got {detrend!r}")
    if surrogate not in SURROGATES:
        raise ValueError(f"surrogate must be one of {SURROGATES}, got {surrogate!r}")


def max_correlation_test(C, F, *, detrend: str = "diff", surrogate: str = "aaft",
                         n_surrogates: int = 999, seed: int = 0, block: int | None = None,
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
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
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
