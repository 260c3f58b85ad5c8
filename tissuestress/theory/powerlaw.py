r"""Discrete power laws for avalanche sizes: maximum-likelihood fits, p.m.f., sampling.

Two models of the sizes :math:`S \in \{x_{min}, x_{min}+1, \dots\}` (integers, e.g. the number
of T1 transitions of an avalanche, or of a T1 burst in a movie):

* ``"cutoff"`` (the default) — a power law with an exponential cutoff, the form of a finite
  system whose largest avalanches are set by its size (:math:`S_c \propto N^{d_f/d}`, paper,
  Discussion):

  .. math:: P(S) = \frac{S^{-\tau} e^{-S/S_c}}{Z(\tau, \lambda)}, \quad \lambda = 1/S_c \ge 0,
     \quad Z = \sum_{s \ge x_{min}} s^{-\tau} e^{-\lambda s}.

  :math:`\tau` and :math:`\lambda` are fitted jointly by maximum likelihood. The negative
  log-likelihood :math:`\tau\sum\ln S_i + \lambda\sum S_i + n\ln Z` is jointly convex in
  :math:`(\tau, \lambda)` (``ln Z`` is a log-sum-exp of functions linear in both), so the
  optimum is unique: the profile :math:`\min_\tau` is minimised over :math:`\lambda` (both 1-D
  convex problems). :math:`\lambda = 0` (no cutoff) is allowed when :math:`\tau > 1`.
  ``Z`` is summed directly up to :math:`M = x_{min} + 256` (or the largest size) and the tail
  :math:`s \ge M` by Euler-Maclaurin, :math:`\int_M^\infty f + f(M)/2 - f'(M)/12` with
  :math:`\int_M^\infty s^{-\tau}e^{-\lambda s}ds = \lambda^{\tau-1}\Gamma(1-\tau, \lambda M)`
  (the upper incomplete gamma function, by downward recurrence for negative first argument).
* ``"truncated"`` — a hard-truncated power law :math:`S^{-\tau}/Z` on
  :math:`x_{min} \le S \le x_{max}` (:math:`Z` by direct sums or Hurwitz zeta), with
  :math:`x_{max}` the largest size (the MLE of the upper bound), a quantile, or given.
  A smooth cutoff fitted with this model biases :math:`\tau` high (the benchmark
  ``benchmarks/bench_powerlaw.py`` measures by how much).

Rules stated once:

* **x_min** — given, or ``rule="ks"`` (Clauset, Shalizi & Newman, SIAM Rev. 51, 661, 2009): the
  observed size with at least ``min_tail`` samples at or above it that minimises the
  Kolmogorov-Smirnov distance between the data and the model fitted above it (candidates: the
  observed values, at most ``max_candidates``); ``rule="min"``: the smallest observed size.
* **Intervals** — ``interval="profile"`` (default): the profile-likelihood interval,
  :math:`2[\ell_{max} - \max_{\lambda}\ell(\tau,\lambda)] \le \chi^2_{1}(c)`, and likewise for
  :math:`S_c` (upper end ``inf`` when :math:`\lambda = 0` is inside); ``"bootstrap"``:
  percentile interval of ``n_boot`` seeded refits on resamples with :math:`x_{min}` held;
  ``"fisher"`` (truncated model): :math:`\hat\tau \pm z/\sqrt{n\,\mathrm{Var}(\ln S)}`.
  The intervals are conditional on :math:`x_{min}`.
* **Is the cutoff real** — ``p_cutoff``: the likelihood-ratio test of :math:`\lambda = 0`
  against :math:`\lambda > 0` (a boundary null, so the reference distribution is
  :math:`\tfrac12\chi^2_0 + \tfrac12\chi^2_1`, Self & Liang 1987); the null is the best
  normalisable pure power law (:math:`\tau > 1`).

Every fit takes a plain array of sizes (integers >= 1); sizes below ``x_min`` (and above
``x_max`` for the truncated model) are not used and are counted in ``n_total``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, special, stats

__all__ = ["PowerLawFit", "fit", "pmf", "sample", "log_normaliser", "MODELS"]

MODELS = ("cutoff", "truncated")

_HEAD = 256  # terms summed directly before the Euler-Maclaurin tail
_DIRECT_SUM_MAX = 2_000_000  # truncated model: direct sum below this support size
_TAU_BOUNDS = (-1.0, 6.0)
_LAM_MAX = 2.0  # 1/S_c above this is not a power law with a cutoff any more


# ----------------------------------------------------------------------------- result


@dataclass(frozen=True)
class PowerLawFit:
    r"""Result of :func:`fit`.

    Attributes
    ----------
    model : {"cutoff", "truncated"}
    tau : float
        Exponent of :math:`P(S) \propto S^{-\tau}` (the paper writes :math:`\tau = -1.36` for the
        slope; here the exponent is positive, 1.36).
    tau_interval : (float, float)
        Confidence interval of ``tau`` at level ``confidence``.
    s_c : float
        ``"cutoff"``: the cutoff size :math:`S_c = 1/\lambda` (``inf`` when :math:`\lambda = 0`);
        ``"truncated"``: the hard upper bound :math:`x_{max}`.
    s_c_interval : (float, float)
        Interval of :math:`S_c` (``"cutoff"``; NaN for ``"truncated"``).
    x_min : int
        Smallest size used.
    x_min_rule : str
        ``"given"``, ``"ks"`` or ``"min"``.
    n : int
        Sizes in the support (used in the fit).
    n_total : int
        All sizes given (>= 1).
    ks : float
        Kolmogorov-Smirnov distance between the data in the support and the fitted model.
    log_likelihood : float
    p_cutoff : float
        ``"cutoff"``: p-value of the likelihood-ratio test of no cutoff (:math:`\lambda = 0`);
        small means the cutoff is significant. NaN for ``"truncated"``.
    interval : str
        ``"profile"``, ``"bootstrap"`` or ``"fisher"``.
    confidence : float
    warnings : tuple of str
        Degenerate situations (an estimate at a search bound, a tiny sample, ...).
    """

    model: str
    tau: float
    tau_interval: tuple[float, float]
    s_c: float
    s_c_interval: tuple[float, float]
    x_min: int
    x_min_rule: str
    n: int
    n_total: int
    ks: float
    log_likelihood: float
    p_cutoff: float
    interval: str
    confidence: float
    warnings: tuple[str, ...] = field(default=())

    @property
    def lam(self) -> float:
        r""":math:`\lambda = 1/S_c` of the cutoff model (0 without cutoff; NaN if truncated)."""
        if self.model != "cutoff":
            return np.nan
        return 0.0 if not np.isfinite(self.s_c) else 1.0 / self.s_c

    def pmf(self, s) -> np.ndarray:
        """The fitted p.m.f. at integer sizes ``s`` (0 outside the support)."""
        if self.model == "cutoff":
            return pmf(s, self.tau, self.x_min, s_c=self.s_c)
        return pmf(s, self.tau, self.x_min, x_max=self.s_c)

    def to_dict(self) -> dict:
        """JSON-friendly dict (``inf`` written as None)."""

        def num(v):
            v = float(v)
            return v if np.isfinite(v) else None

        return {
            "model": self.model, "tau": num(self.tau),
            "tau_interval": [num(v) for v in self.tau_interval], "s_c": num(self.s_c),
            "s_c_interval": [num(v) for v in self.s_c_interval], "x_min": int(self.x_min),
            "x_min_rule": self.x_min_rule, "n": int(self.n), "n_total": int(self.n_total),
            "ks": num(self.ks), "log_likelihood": num(self.log_likelihood),
            "p_cutoff": num(self.p_cutoff), "interval": self.interval,
            "confidence": float(self.confidence), "warnings": list(self.warnings),
        }  # fmt: skip


# ----------------------------------------------------------------------------- normalisers


def _lse(a: np.ndarray) -> float:
    """log(sum(exp(a))) (scipy's logsumexp has ~0.2 ms of overhead per call)."""
    m = float(a.max())
    if not np.isfinite(m):
        return m
    return m + math.log(float(np.exp(a - m).sum()))


def _logaddexp(a: float, b: float) -> float:
    if a < b:
        a, b = b, a
    if b == -np.inf:
        return a
    return a + math.log1p(math.exp(b - a))


def _log_upper_gamma(a: float, x: float) -> float:
    r""":math:`\ln\Gamma(a, x)` for real ``a`` and ``x > 0`` (downward recurrence for a <= 0)."""
    if a > 0:
        q = special.gammaincc(a, x)
        if q > 0:
            return float(special.gammaln(a) + math.log(q))
        # deep tail: Gamma(a, x) ~ x^(a-1) e^-x (1 + (a-1)/x + ...)
        return float((a - 1) * math.log(x) - x + math.log1p((a - 1) / x))
    n = math.ceil(-a) if a < 0 else 0
    b = a + n  # in [0, 1)
    g = special.exp1(x) if b == 0 else math.exp(special.gammaln(b)) * special.gammaincc(b, x)
    for k in range(n):  # Gamma(c, x) = (Gamma(c + 1, x) - x^c e^-x) / c, c = b - 1 - k
        c = b - 1 - k
        g = (g - math.exp(c * math.log(x) - x)) / c
    return float(math.log(g)) if g > 0 else -np.inf


class _CutoffSupport:
    """ln Z(tau, lam) on x_min..inf (direct head, Euler-Maclaurin tail)."""

    def __init__(self, x_min: int, s_max: int):
        self.x_min = int(x_min)
        self.m = max(int(s_max) + 1, self.x_min + _HEAD)
        self.s = np.arange(self.x_min, self.m, dtype=float)
        self.log_s = np.log(self.s)
        self.log_m = math.log(self.m)

    def log_z(self, tau: float, lam: float) -> float:
        if lam < 0:
            return np.inf
        head = _lse(-tau * self.log_s - lam * self.s)
        m = float(self.m)
        log_fm = -tau * self.log_m - lam * m
        if lam * m > 700:
            return float(head)
        if lam == 0.0:
            if tau <= 1.0:
                return np.inf
            log_int = (1.0 - tau) * self.log_m - math.log(tau - 1.0)
        else:
            log_int = (tau - 1.0) * math.log(lam) + _log_upper_gamma(1.0 - tau, lam * m)
        # Euler-Maclaurin: sum_{s>=M} f = int_M^inf f + f(M)/2 - f'(M)/12, f' = -f (tau/s + lam)
        corr = math.log(0.5 + (tau / m + lam) / 12.0) + log_fm
        tail = _logaddexp(log_int, corr)
        return float(_logaddexp(head, tail))

    def pmf_on(self, tau: float, lam: float, s: np.ndarray) -> np.ndarray:
        lz = self.log_z(tau, lam)
        return np.exp(-tau * np.log(s) - lam * s - lz)


class _TruncatedSupport:
    """ln Z(tau) and moments of ln S on x_min..x_max (direct sum or Hurwitz zeta)."""

    def __init__(self, x_min: int, x_max: float):
        self.x_min, self.x_max = int(x_min), float(x_max)
        self.direct = np.isfinite(x_max) and x_max - x_min < _DIRECT_SUM_MAX
        if self.direct:
            self.log_s = np.log(np.arange(self.x_min, int(x_max) + 1, dtype=float))

    def log_z(self, tau: float) -> float:
        if self.direct:
            return float(_lse(-tau * self.log_s))
        if tau <= 1.0:
            return np.inf
        z = special.zeta(tau, self.x_min)
        if np.isfinite(self.x_max):
            z = z - special.zeta(tau, self.x_max + 1)
        return float(np.log(z))

    def var_log_s(self, tau: float) -> float:
        if self.direct:
            w = np.exp(-tau * self.log_s - self.log_z(tau))
            m = np.sum(w * self.log_s)
            return float(np.sum(w * (self.log_s - m) ** 2))
        h = 1e-3
        return (self.log_z(tau + h) - 2 * self.log_z(tau) + self.log_z(tau - h)) / h**2


def log_normaliser(tau: float, x_min: int = 1, *, s_c: float = np.inf,
                   x_max: float = np.inf) -> float:
    r""":math:`\ln Z` of the discrete power law on ``x_min..x_max`` with cutoff ``s_c``.

    :math:`Z = \sum_{s=x_{min}}^{x_{max}} s^{-\tau} e^{-s/S_c}`; exactly one of ``s_c`` and
    ``x_max`` may be finite (both infinite: the Hurwitz zeta :math:`\zeta(\tau, x_{min})`).

    Parameters
    ----------
    tau : float
        Exponent.
    x_min : int, default 1
    s_c : float, default inf
        Exponential cutoff size (> 0).
    x_max : float, default inf
        Hard upper bound (integer).

    Returns
    -------
    float
        ``inf`` when the sum diverges (:math:`\tau \le 1` without a cutoff).
    """
    x_min, lam, x_max = _check_law(tau, x_min, s_c, x_max)
    if np.isfinite(x_max):
        return _TruncatedSupport(x_min, x_max).log_z(float(tau))
    return _CutoffSupport(x_min, x_min).log_z(float(tau), lam)


def _check_law(tau, x_min, s_c, x_max):
    if not np.isfinite(tau):
        raise ValueError(f"tau must be finite, got {tau!r}")
    if int(x_min) != x_min or x_min < 1:
        raise ValueError(f"x_min must be an integer >= 1, got {x_min!r}")
    s_c, x_max = float(s_c), float(x_max)
    if not s_c > 0:
        raise ValueError(f"s_c must be > 0 (inf for no cutoff), got {s_c!r}")
    if np.isfinite(s_c) and np.isfinite(x_max):
        raise ValueError("give either an exponential cutoff s_c or a hard bound x_max, not both")
    if np.isfinite(x_max) and (x_max != round(x_max) or x_max < x_min):
        raise ValueError(f"x_max must be an integer >= x_min, got {x_max!r}")
    return int(x_min), (0.0 if not np.isfinite(s_c) else 1.0 / s_c), x_max


def pmf(s, tau: float, x_min: int = 1, *, s_c: float = np.inf,
        x_max: float = np.inf) -> np.ndarray:
    r"""Discrete power-law p.m.f. :math:`s^{-\tau}e^{-s/S_c}/Z` on ``x_min..x_max``.

    Parameters
    ----------
    s : array_like of int
        Sizes; the p.m.f. is 0 outside the support.
    tau : float
        Exponent (> 1 when there is neither cutoff nor bound).
    x_min : int, default 1
    s_c : float, default inf
        Exponential cutoff size.
    x_max : float, default inf
        Hard upper bound.

    Returns
    -------
    ndarray
        Probabilities, the shape of ``s``.
    """
    x_min, lam, x_max = _check_law(tau, x_min, s_c, x_max)
    s = np.asarray(s, dtype=float)
    lz = log_normaliser(tau, x_min, s_c=s_c, x_max=x_max)
    if not np.isfinite(lz):
        raise ValueError(f"the law is not normalisable (tau = {tau} <= 1 without a cutoff)")
    inside = (s >= x_min) & (s <= x_max) & (s == np.round(s))
    safe = np.where(inside, s, 1.0)
    out = np.exp(-tau * np.log(safe) - lam * safe - lz)
    return np.where(inside, out, 0.0)


def sample(tau: float, x_min: int, size: int, *, s_c: float = np.inf, x_max: float = np.inf,
           rng=None) -> np.ndarray:
    r"""Draw integers from the discrete power law (inverse c.d.f. on a finite support).

    The support is ``x_min..x_max``, or, with an exponential cutoff, ``x_min`` up to where the
    remaining tail mass is below 1e-12 (at most 2e6 values).

    Parameters
    ----------
    tau : float
    x_min : int
    size : int
        Number of draws.
    s_c : float, default inf
        Exponential cutoff size (needed unless ``x_max`` is finite).
    x_max : float, default inf
        Hard upper bound.
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    ndarray of int64, shape (size,)
    """
    x_min, lam, x_max = _check_law(tau, x_min, s_c, x_max)
    if np.isfinite(x_max):
        top = int(x_max)
    elif lam > 0:
        top = x_min + 64
        lz = log_normaliser(tau, x_min, s_c=s_c)
        while top < x_min + _DIRECT_SUM_MAX:
            tail = _CutoffSupport(top + 1, top + 1).log_z(tau, lam)
            if tail - lz < math.log(1e-12):
                break
            top *= 2
    else:
        raise ValueError("sampling needs a finite support: give s_c or x_max")
    if top - x_min >= _DIRECT_SUM_MAX:
        raise ValueError("the support is too large to sample (more than 2e6 values)")
    rng = np.random.default_rng(rng)
    support = np.arange(x_min, top + 1)
    w = np.exp(-tau * np.log(support) - lam * support - (-tau * math.log(x_min) - lam * x_min))
    cdf = np.cumsum(w)
    idx = np.searchsorted(cdf, rng.random(int(size)) * cdf[-1], side="right")
    return support[np.minimum(idx, support.size - 1)].astype(np.int64)


# ----------------------------------------------------------------------------- cutoff model


class _CutoffLikelihood:
    def __init__(self, vals: np.ndarray, x_min: int):
        self.n = vals.size
        self.sum_log = float(np.sum(np.log(vals)))
        self.sum_s = float(np.sum(vals))
        self.sup = _CutoffSupport(x_min, int(vals.max()))

    def nll(self, tau: float, lam: float) -> float:
        lz = self.sup.log_z(tau, lam)
        if not np.isfinite(lz):
            return np.inf
        return tau * self.sum_log + lam * self.sum_s + self.n * lz

    def tau_at(self, lam: float) -> tuple[float, float]:
        """min over tau of nll(tau, lam) -> (tau, nll)."""
        lo = _TAU_BOUNDS[0] if lam > 0 else 1.0 + 1e-9
        res = optimize.minimize_scalar(lambda t: self.nll(t, lam), bounds=(lo, _TAU_BOUNDS[1]),
                                       method="bounded", options={"xatol": 1e-8})
        return float(res.x), float(res.fun)

    def lam_at(self, tau: float) -> tuple[float, float]:
        """min over lam >= 0 of nll(tau, lam) -> (lam, nll)."""
        res = optimize.minimize_scalar(lambda v: self.nll(tau, v), bounds=(0.0, _LAM_MAX),
                                       method="bounded", options={"xatol": 1e-12})
        lam, val = float(res.x), float(res.fun)
        v0 = self.nll(tau, 0.0)
        if v0 <= val:
            return 0.0, v0
        return lam, val

    def mle(self) -> tuple[float, float, float]:
        r"""(tau, lam, nll) at the joint maximum of the likelihood.

        The profile :math:`\min_\tau` (bounded Brent) is minimised over :math:`\lambda`
        (bounded Brent, convex), and compared with :math:`\lambda = 0`.
        """
        res = optimize.minimize_scalar(lambda v: self.tau_at(v)[1], bounds=(0.0, _LAM_MAX),
                                       method="bounded", options={"xatol": 1e-12})
        lam = float(res.x)
        tau, val = self.tau_at(lam)
        tau0, val0 = self.tau_at(0.0)
        if val0 <= val:
            return tau0, 0.0, val0
        return tau, lam, val


def _profile_interval(f, x_hat, f_min, level, lo_bound, hi_bound, step):
    """Where f(x) - f_min crosses level on both sides of x_hat (f convex), clipped to bounds."""
    out = []
    for sign, bound in ((-1.0, lo_bound), (1.0, hi_bound)):
        a, d = x_hat, step
        b = x_hat + sign * d
        while True:
            if (sign < 0 and b <= bound) or (sign > 0 and b >= bound):
                b = bound
                if f(b) - f_min < level:
                    out.append(bound)
                    break
            if f(b) - f_min >= level:
                g = lambda x: f(x) - f_min - level  # noqa: E731
                out.append(float(optimize.brentq(g, min(a, b), max(a, b), xtol=1e-10)))
                break
            a, d = b, d * 2
            b = x_hat + sign * d
    return out[0], out[1]


def _ks_distance(vals: np.ndarray, model_pmf) -> float:
    v = np.sort(vals)
    u = np.unique(v)
    support = np.arange(int(v[0]), int(v[-1]) + 1)
    p = model_pmf(support)
    cdf = np.cumsum(p)
    k = (u - support[0]).astype(np.int64)
    model = cdf[k]
    model_before = model - p[k]
    emp = np.searchsorted(v, u, side="right") / v.size
    emp_before = np.searchsorted(v, u, side="left") / v.size
    return float(max(np.max(np.abs(emp - model)), np.max(np.abs(emp_before - model_before))))


def _fit_cutoff(vals, x_min, interval, confidence, n_boot, seed):
    lik = _CutoffLikelihood(vals, x_min)
    tau, lam, nll = lik.mle()
    notes = []
    level = 0.5 * stats.chi2.ppf(confidence, 1)
    if interval == "none":
        t_lo = t_hi = l_lo = l_hi = np.nan
    elif interval == "profile":
        step = max(0.02, 2.0 / math.sqrt(vals.size))
        t_lo, t_hi = _profile_interval(lambda t: lik.lam_at(t)[1], tau, nll, level,
                                       _TAU_BOUNDS[0], _TAU_BOUNDS[1], step)
        l_step = max(lam * 0.2, 1e-4)
        l_lo, l_hi = _profile_interval(lambda v: lik.tau_at(v)[1], lam, nll, level, 0.0,
                                       _LAM_MAX, l_step)
    else:
        rng = np.random.default_rng(seed)
        taus, lams = np.empty(int(n_boot)), np.empty(int(n_boot))
        for b in range(taus.size):
            pick = vals[rng.integers(0, vals.size, vals.size)]
            taus[b], lams[b], _ = _CutoffLikelihood(pick, x_min).mle()
        q = [0.5 - confidence / 2, 0.5 + confidence / 2]
        t_lo, t_hi = (float(v) for v in np.quantile(taus, q))
        l_lo, l_hi = (float(v) for v in np.quantile(lams, q))
    if min(tau - _TAU_BOUNDS[0], _TAU_BOUNDS[1] - tau) < 1e-6:
        notes.append(f"tau = {tau:.4g} is at the edge of the search range {_TAU_BOUNDS}")
    if _LAM_MAX - lam < 1e-6:
        notes.append("the cutoff is at the smallest S_c searched (no power-law range)")
    # likelihood-ratio test of lambda = 0 (boundary null: 1/2 chi2_0 + 1/2 chi2_1)
    p_cut = np.nan
    if lam == 0.0:
        p_cut = 1.0
    else:
        _, nll0 = lik.tau_at(0.0)
        if np.isfinite(nll0):
            lr = max(2.0 * (nll0 - nll), 0.0)
            p_cut = float(0.5 * stats.chi2.sf(lr, 1))
    s_c = np.inf if lam == 0 else 1.0 / lam
    with np.errstate(divide="ignore"):
        s_lo = np.inf if l_hi == 0 else 1.0 / l_hi
        s_hi = np.inf if l_lo == 0 else 1.0 / l_lo
    ks = _ks_distance(vals, lambda s: lik.sup.pmf_on(tau, lam, s.astype(float)))
    return dict(tau=tau, tau_interval=(t_lo, t_hi), s_c=s_c, s_c_interval=(s_lo, s_hi),
                ks=ks, log_likelihood=-nll, p_cutoff=p_cut, notes=notes)


# ----------------------------------------------------------------------------- truncated model


def _fit_truncated(vals, x_min, x_max, interval, confidence, n_boot, seed):
    sup = _TruncatedSupport(x_min, x_max)
    lo = _TAU_BOUNDS[0] if sup.direct else 1.0 + 1e-6
    bounds = (lo, _TAU_BOUNDS[1])
    n = vals.size
    logs = np.log(vals)

    def mle(sum_log):
        res = optimize.minimize_scalar(lambda t: t * sum_log + n * sup.log_z(t), bounds=bounds,
                                       method="bounded", options={"xatol": 1e-10})
        return float(res.x), -float(res.fun)

    tau, ll = mle(float(logs.sum()))
    notes = []
    if min(tau - bounds[0], bounds[1] - tau) < 1e-6:
        notes.append(f"tau = {tau:.4g} is at the edge of the search range {bounds}")
    if interval == "none":
        t_lo = t_hi = np.nan
    elif interval == "fisher":
        se = 1.0 / math.sqrt(n * sup.var_log_s(tau))
        z = stats.norm.ppf(0.5 + confidence / 2)
        t_lo, t_hi = tau - z * se, tau + z * se
    elif interval == "profile":
        level = 0.5 * stats.chi2.ppf(confidence, 1)
        sl = float(logs.sum())

        def nll(t):
            return t * sl + n * sup.log_z(t)

        t_lo, t_hi = _profile_interval(nll, tau, -ll, level, bounds[0], bounds[1],
                                       max(0.02, 2.0 / math.sqrt(n)))
    else:
        rng = np.random.default_rng(seed)
        boots = np.array([mle(float(logs[rng.integers(0, n, n)].sum()))[0]
                          for _ in range(int(n_boot))])
        t_lo, t_hi = (float(v) for v in np.quantile(boots, [0.5 - confidence / 2,
                                                            0.5 + confidence / 2]))
    lz = sup.log_z(tau)

    def model_pmf(s):
        return np.where(s <= x_max, np.exp(-tau * np.log(s) - lz), 0.0)

    ks = _ks_distance(vals, model_pmf)
    return dict(tau=tau, tau_interval=(float(t_lo), float(t_hi)), s_c=float(x_max),
                s_c_interval=(np.nan, np.nan), ks=ks, log_likelihood=ll, p_cutoff=np.nan,
                notes=notes)


# ----------------------------------------------------------------------------- the fit


def _sizes(sizes) -> np.ndarray:
    try:
        s = np.asarray(sizes, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError("sizes must be a 1-D array of integers") from None
    if not np.all(np.isfinite(s)):
        raise ValueError("sizes must be finite")
    if np.any(s != np.round(s)):
        raise ValueError("sizes must be integers (e.g. T1 counts)")
    return s[s >= 1].astype(np.int64)


def _x_max_of(positive: np.ndarray, x_max) -> float:
    top = float(positive.max())
    if x_max is None:
        return top
    if isinstance(x_max, str):
        try:
            q = float(x_max[1:]) if x_max.startswith("q") else np.nan
        except ValueError:
            q = np.nan
        if not 0 < q <= 1:
            raise ValueError(f"x_max quantile must look like 'q0.99', got {x_max!r}")
        return float(np.floor(np.quantile(positive, q, method="inverted_cdf")))
    c = float(x_max)
    if not (c == np.inf or (np.isfinite(c) and c == round(c) and c >= 1)):
        raise ValueError(f"x_max must be a positive integer, a quantile 'qP' or inf, got "
                         f"{x_max!r}")
    return c


def fit(
    sizes,
    *,
    model: str = "cutoff",
    x_min: int | None = None,
    rule: str = "ks",
    min_tail: int = 50,
    max_candidates: int = 20,
    x_max=None,
    interval: str | None = None,
    confidence: float = 0.95,
    n_boot: int = 200,
    seed: int = 0,
) -> PowerLawFit:
    r"""Maximum-likelihood fit of a discrete power law to sizes (see the module docstring).

    Parameters
    ----------
    sizes : array_like of int, shape (n,)
        Avalanche sizes (number of T1s, >= 1; zeros and negative values are ignored).
    model : {"cutoff", "truncated"}, default "cutoff"
        :math:`S^{-\tau}e^{-S/S_c}` (joint MLE of :math:`\tau, S_c`) or a hard-truncated
        :math:`S^{-\tau}` on ``[x_min, x_max]``.
    x_min : int, optional
        Smallest size fitted; default chosen by ``rule``.
    rule : {"ks", "min"}, default "ks"
        The x_min rule when ``x_min`` is not given.
    min_tail : int, default 50
        ``"ks"``: at least this many sizes (or all, if fewer) at or above a candidate x_min.
    max_candidates : int, default 20
        ``"ks"``: the smallest observed values tried as x_min.
    x_max : int, str or None
        ``"truncated"`` only: the upper bound (None: the largest size; ``"q0.95"``: that
        quantile; an integer; ``inf``: untruncated, biased high with a finite-size cutoff).
    interval : {"profile", "bootstrap", "fisher"}, optional
        Default ``"profile"``; ``"fisher"`` only for the truncated model.
    confidence : float, default 0.95
    n_boot : int, default 200
        Resamples for ``interval="bootstrap"``.
    seed : int, default 0
        Seed of the bootstrap.

    Returns
    -------
    PowerLawFit

    Raises
    ------
    ValueError
        Fewer than 10 sizes >= 1, or fewer than two distinct values in the support, or an
        invalid option.

    Examples
    --------
    5000 sizes drawn with τ = 1.5 and a cutoff at 200; the fit recovers both:

    >>> sizes = sample(1.5, 1, 5000, s_c=200.0, rng=0)
    >>> f = fit(sizes, x_min=1)
    >>> round(f.tau, 2), round(f.s_c), f.n
    (1.5, 203, 5000)
    >>> f.tau_interval[0] < 1.5 < f.tau_interval[1]
    True
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    interval = "profile" if interval is None else interval
    if interval not in ("profile", "bootstrap", "fisher"):
        raise ValueError(f"interval must be 'profile', 'bootstrap' or 'fisher', got "
                         f"{interval!r}")
    if interval == "fisher" and model == "cutoff":
        raise ValueError("interval='fisher' is for model='truncated'; use 'profile' or "
                         "'bootstrap'")
    if rule not in ("ks", "min"):
        raise ValueError(f"rule must be 'ks' or 'min', got {rule!r}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if x_max is not None and model != "truncated":
        raise ValueError("x_max is a bound of the truncated model; the cutoff model fits S_c")
    positive = _sizes(sizes)
    if positive.size < 10:
        raise ValueError(f"need at least 10 sizes >= 1 to fit a power law, got {positive.size}")
    top = _x_max_of(positive, x_max) if model == "truncated" else np.inf

    def fit_at(xm: int, interval_kind: str):
        vals = positive[(positive >= xm) & (positive <= top)].astype(float)
        if vals.size < 2 or np.unique(vals).size < 2:
            raise ValueError(f"fewer than two distinct sizes in [{xm}, {top}]")
        if model == "cutoff":
            return vals, _fit_cutoff(vals, xm, interval_kind, confidence, n_boot, seed)
        return vals, _fit_truncated(vals, xm, top, interval_kind, confidence, n_boot, seed)

    if x_min is not None:
        if int(x_min) != x_min or x_min < 1 or x_min > top:
            raise ValueError(f"x_min must be an integer in [1, {top}], got {x_min!r}")
        xm, how = int(x_min), "given"
    elif rule == "min":
        xm, how = int(positive.min()), "min"
    else:
        inside = np.sort(positive[positive <= top])
        cands = np.unique(inside)
        n_tail = inside.size - np.searchsorted(inside, cands, side="left")
        cands = cands[(n_tail >= min(min_tail, inside.size)) & (cands < inside[-1])]
        cands = cands[:int(max_candidates)]
        best = None
        for c in cands:
            try:
                _, r = fit_at(int(c), "none")
            except ValueError:
                continue
            if best is None or r["ks"] < best[0]:
                best = (r["ks"], int(c))
        if best is None:
            raise ValueError("no x_min candidate with two distinct sizes above it")
        xm, how = best[1], "ks"
    vals, r = fit_at(xm, interval)
    notes = list(r["notes"])
    if vals.size < 50:
        notes.append(f"only {vals.size} sizes in the fit: the interval is rough")
    for msg in notes:
        warnings.warn(msg, stacklevel=2)
    return PowerLawFit(model=model, tau=r["tau"], tau_interval=tuple(r["tau_interval"]),
                       s_c=r["s_c"], s_c_interval=tuple(r["s_c_interval"]), x_min=xm,
                       x_min_rule=how, n=int(vals.size), n_total=int(positive.size),
                       ks=r["ks"], log_likelihood=r["log_likelihood"], p_cutoff=r["p_cutoff"],
                       interval=interval, confidence=float(confidence), warnings=tuple(notes))
