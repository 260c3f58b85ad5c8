r"""Soft Glassy Rheology (SGR): the standard model and the paper's dual-state model.

Mesoscopic elements of elastic constant :math:`k` carry a local strain :math:`l` and sit in
traps of depth :math:`E` drawn from :math:`\rho(E)`. Under a steady shear rate
:math:`\dot\gamma` the distribution :math:`P(E, l)` obeys (paper Eq. ``Sto_DE``, Sollich 1998)

.. math::

    \partial_t P = -\dot\gamma\,\partial_l P
                   - \Gamma_0 e^{-(E - k l^2/2)/x} P + \Gamma(t)\,\rho(E)\,\delta(l),

whose steady state is (SI Eq. ``ss_sol``)

.. math::

    P(E, l) \propto \rho(E)\,\exp\!\big(-z(l)\,e^{-E/x}\big),\qquad
    z(l) = \frac{\Gamma_0}{\dot\gamma}\int_0^l e^{k l'^2/(2x)}\,dl'.

Writing :math:`G_\rho(z) = \int dE\,\rho(E)\exp(-z e^{-E/x})` the macroscopic stress is
:math:`\sigma = \langle k l\rangle = k\int l\,G_\rho\,dl / \int G_\rho\,dl`.

Conventions (see ``docs/sgr.md``)
---------------------------------
* Standard SGR: :math:`\rho(E) = e^{-E}` (glass temperature :math:`x_g = 1`), default
  :math:`k = 1`, :math:`\Gamma_0 = 1`.
* Dual state (paper Eq. ``rho_E``): :math:`\rho(E) = f_0\,\delta(E) + (1 - f_0)
  E^{\kappa-1}e^{-E/x_0}/(\Gamma(\kappa)x_0^\kappa)`. :math:`x_0` is the **scale** of the
  Gamma law as written (its mean is :math:`\kappa x_0`); energies are in units of
  :math:`x_0` unless ``x0`` is given, so :math:`x = \chi x_0`. Fluid (:math:`E = 0`)
  elements carry no stress (the paper's :math:`I_{1\delta} \approx 0`).
* The standard model is the special case :math:`\kappa = 1`, :math:`f_0 = 0`,
  :math:`x_0 = 1`, :math:`\chi = x`.

Numerics
--------
Everything is computed in logarithms. :math:`z(l)` uses the Dawson function,
:math:`\int_0^l e^{a t^2}dt = e^{a l^2} D(\sqrt a\,l)/\sqrt a`, so it never overflows. The
trap survival :math:`G_\Gamma(z)` uses a series of *positive* terms for
:math:`z \le z_a` (no cancellation, unlike the paper's alternating series) and the exact
large-:math:`z` form :math:`G_\Gamma \simeq \chi^\kappa z^{-\chi} \int_0^\infty
(\ln z - \ln t)^{\kappa-1} t^{\chi-1}e^{-t}dt/\Gamma(\kappa)` beyond, whose error is
:math:`O(e^{-z})`. The :math:`l` integrals are Gauss-Legendre panels in :math:`\ln l` from far
below :math:`\dot\gamma/\Gamma_0` to beyond the Gaussian decay, combined with log-sum-exp.
The :math:`\dot\gamma \to 0` limits are analytic (never read off a small :math:`\dot\gamma`).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from scipy import special

__all__ = [
    "SteadyState",
    "steady_state",
    "flow_curve",
    "dual_flow_curve",
    "standard_yield_stress",
    "solid_stress",
    "yield_stress",
    "solid_fraction",
    "f0_from_solid_fraction",
    "predicted_yield_stress",
    "fit_elastic_constant",
    "log_trap_survival",
]

# Gauss-Legendre panels in s = ln l: width and nodes per panel (convergence checked in tests).
PANEL_WIDTH = 0.25
_PANEL_NODES = 12
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_PANEL_NODES)


# ---------------------------------------------------------------------------- validation
def _positive_scalar(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _kappa(kappa) -> int:
    try:
        kf = float(kappa)
    except (TypeError, ValueError):
        raise ValueError(f"kappa must be a positive integer, got {kappa!r}") from None
    if not np.isfinite(kf) or kf < 1 or kf != round(kf) or kf > 12:
        raise ValueError(f"kappa must be an integer in [1, 12], got {kappa!r}")
    return int(round(kf))


def _array(value, name: str, *, lo=None, hi=None, lo_open=False, hi_open=False) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    if lo is not None and (np.any(a <= lo) if lo_open else np.any(a < lo)):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and (np.any(a >= hi) if hi_open else np.any(a > hi)):
        raise ValueError(f"{name} must be {'<' if hi_open else '<='} {hi}")
    return a


# ---------------------------------------------------------------------------- special functions
def _bell(y: list[np.ndarray], order: int) -> list[np.ndarray]:
    """Complete Bell polynomials B_0..B_order of the sequence y[0]=y_1, y[1]=y_2, ...

    Recursion B_{n+1} = sum_i C(n, i) B_{n-i} y_{i+1}.
    """
    out = [np.ones_like(y[0]) if y else np.ones(1)]
    for n in range(order):
        out.append(sum(comb(n, i) * out[n - i] * y[i] for i in range(n + 1)))
    return out


def z_switch(chi: float, kappa: int) -> float:
    """z beyond which the large-z form of G_Gamma is exact to ~1e-15 relative."""
    s = chi + kappa
    return 40.0 + 2.0 * s + 8.0 * np.sqrt(s)


def _log_series_terms(chi: float, kappa: int, n_max: int) -> np.ndarray:
    r"""log of the positive moments m_n = \int_0^1 (-ln u)^{kappa-1} u^{chi-1} (1-u)^n du."""
    n = np.arange(n_max + 1, dtype=float)
    log_beta = special.gammaln(chi) + special.gammaln(n + 1) - special.gammaln(chi + n + 1)
    if kappa == 1:
        return log_beta
    # y_m = (-1)^m d^m/dchi^m ln B(chi, n+1) > 0
    y = []
    for m in range(1, kappa):
        y.append(
            (-1) ** m * (special.polygamma(m - 1, chi) - special.polygamma(m - 1, chi + n + 1))
        )
    bell = _bell(y, kappa - 1)[kappa - 1]
    return log_beta + np.log(bell)


def _asymptotic_poly_coeffs(chi: float, kappa: int) -> np.ndarray:
    r"""c_j such that Gamma(chi) sum_j c_j L^j equals
    \int_0^\infty (L - ln t)^{kappa-1} t^{chi-1} e^{-t} dt."""
    psis = [np.atleast_1d(special.polygamma(m, chi)) for m in range(max(kappa - 1, 1))]
    bell = _bell(psis, kappa - 1)  # Gamma^{(j)}(chi) / Gamma(chi) = B_j(psi_0, psi_1, ...)
    coeffs = np.zeros(kappa)
    for j in range(kappa):
        coeffs[kappa - 1 - j] = comb(kappa - 1, j) * (-1) ** j * float(bell[j][0])
    return coeffs  # coeffs[p] multiplies L**p


def _logsumexp_rows(terms: np.ndarray) -> np.ndarray:
    """log sum_j exp(terms[i, j]) per row (rows have a finite entry)."""
    m = np.max(terms, axis=1)
    return m + np.log(np.sum(np.exp(terms - m[:, None]), axis=1))


def _log_poisson_series(lz: np.ndarray, log_m: np.ndarray, lgam: np.ndarray) -> np.ndarray:
    """ln( e^{-z} sum_n z^n / n! m_n ) for z = exp(lz), lz finite or -inf."""
    n = np.arange(log_m.size, dtype=float)
    with np.errstate(invalid="ignore"):
        terms = n[None, :] * lz[:, None] - lgam[None, : log_m.size] + log_m[None, :]
    terms[:, 0] = log_m[0]  # z^0 = 1, also at z = 0
    terms[np.isnan(terms)] = -np.inf
    return -np.exp(lz) + _logsumexp_rows(terms)


def log_trap_survival(log_z, chi, kappa=2) -> np.ndarray:
    r"""Logarithm of the Gamma-trap survival function :math:`G_\Gamma(z)`.

    .. math::

        G_\Gamma(z) = \int_0^\infty dE\,\frac{E^{\kappa-1}e^{-E/x_0}}{\Gamma(\kappa)x_0^\kappa}
                      e^{-z e^{-E/x}}
                    = \frac{\chi^\kappa}{\Gamma(\kappa)}\int_0^1 (-\ln u)^{\kappa-1}
                      u^{\chi-1} e^{-zu}\,du,\qquad \chi = x/x_0

    (SI, substitution :math:`u = e^{-E/x}`). For :math:`z \le z_a` it is evaluated as
    :math:`\frac{\chi^\kappa}{\Gamma(\kappa)} e^{-z}\sum_n \frac{z^n}{n!} m_n` with positive
    moments :math:`m_n = B(\chi, n+1)\,\mathcal B_{\kappa-1}(y_1,\dots)` (complete Bell
    polynomial of :math:`y_m = (-\partial_\chi)^m \ln B(\chi, n+1)`); beyond, by
    :math:`\frac{\chi^\kappa}{\Gamma(\kappa)}\Gamma(\chi) z^{-\chi}\sum_j c_j (\ln z)^j`
    (for :math:`\kappa = 2`: :math:`\chi^2\Gamma(\chi) z^{-\chi}(\ln z - \psi(\chi))`), exact up
    to :math:`O(e^{-z})`. With :math:`\kappa = 1` this is the standard-SGR
    :math:`G(z) = x z^{-x}\gamma(x, z)`.

    Parameters
    ----------
    log_z : array_like
        :math:`\ln z`, any shape (z dimensionless, z >= 0; use -inf for z = 0).
    chi : float
        :math:`\chi = x/x_0 > 0`.
    kappa : int, default 2
        Shape of the Gamma law (integer >= 1).

    Returns
    -------
    ndarray
        :math:`\ln G_\Gamma(z)`, same shape as ``log_z``; 0 at z = 0, decreasing.
    """
    chi = _positive_scalar(chi, "chi")
    kappa = _kappa(kappa)
    lz = np.asarray(log_z, dtype=float)
    if np.any(np.isnan(lz)) or np.any(lz == np.inf):
        raise ValueError("log_z must be finite or -inf")
    out = np.empty_like(lz)
    z_a = z_switch(chi, kappa)
    big = lz > np.log(z_a)
    prefactor = kappa * np.log(chi) - special.gammaln(kappa)
    if np.any(~big):
        n_max = int(np.ceil(z_a + 15.0 * np.sqrt(z_a) + 50.0))
        log_m = _log_series_terms(chi, kappa, n_max)
        lgam = special.gammaln(np.arange(n_max + 1, dtype=float) + 1.0)
        # z <= 1 needs ~40 terms (z^n/n! < 1e-40 beyond), larger z all n_max
        for group, n_terms in ((~big & (lz <= 0.0), 40), (~big & (lz > 0.0), n_max + 1)):
            if np.any(group):
                out[group] = prefactor + _log_poisson_series(lz[group], log_m[:n_terms], lgam)
    if np.any(big):
        L = lz[big]
        coeffs = _asymptotic_poly_coeffs(chi, kappa)
        poly = np.polynomial.polynomial.polyval(L, coeffs)
        out[big] = prefactor + special.gammaln(chi) - chi * L + np.log(poly)
    return out


def _log_w(l: np.ndarray, a: float) -> np.ndarray:
    r"""ln of w(l) = \int_0^l e^{a t^2} dt = e^{a l^2} D(\sqrt a l)/\sqrt a (Dawson D)."""
    y = np.sqrt(a) * l
    return a * l * l + np.log(special.dawsn(y)) - 0.5 * np.log(a)


def _panels(s_lo: float, s_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [s_lo, s_hi] in panels aligned to integers/4."""
    lo = np.floor(s_lo / PANEL_WIDTH) * PANEL_WIDTH
    n = int(np.ceil((s_hi - lo) / PANEL_WIDTH))
    starts = lo + PANEL_WIDTH * np.arange(n)
    nodes = starts[:, None] + 0.5 * PANEL_WIDTH * (_GL_X[None, :] + 1.0)
    weights = np.broadcast_to(0.5 * PANEL_WIDTH * _GL_W, nodes.shape)
    return nodes.ravel(), weights.ravel().copy()


# ---------------------------------------------------------------------------- steady state
@dataclass(frozen=True)
class SteadyState:
    r"""Steady state of the dual-state SGR model on a grid of shear rates.

    Attributes
    ----------
    gamma_dot : ndarray, shape (n,)
        Shear rates :math:`\dot\gamma` (units of :math:`\Gamma_0`).
    sigma : ndarray, shape (n,)
        Steady stress :math:`\sigma = (1-f_0) I_{1\Gamma} / (f_0 I_{0\delta} +
        (1-f_0) I_{0\Gamma})` (SI Eq. ``stress solution``), units of :math:`k` times strain.
    solid_fraction : ndarray, shape (n,)
        :math:`1 - P` with :math:`P = f_0 I_{0\delta}/(f_0 I_{0\delta} + (1-f_0)I_{0\Gamma})`
        (SI Eq. ``fraction_and_f0``).
    log_I0_delta, log_I0_gamma, log_I1_gamma : ndarray, shape (n,)
        Logarithms of :math:`\int G_\delta\,dl`, :math:`\int G_\Gamma\,dl` and
        :math:`k\int l\,G_\Gamma\,dl`.
    """

    gamma_dot: np.ndarray
    sigma: np.ndarray
    solid_fraction: np.ndarray
    log_I0_delta: np.ndarray
    log_I0_gamma: np.ndarray
    log_I1_gamma: np.ndarray


def _log_integrals(gd: float, chi: float, k: float, kappa: int, x0: float, gamma0: float):
    """(log I0_delta, log I0_gamma, log I1_gamma) at one shear rate."""
    x = chi * x0
    a = k / (2.0 * x)
    lam = np.log(gamma0 / gd)  # Lambda = ln(Gamma0 / gamma_dot)
    s_lo = min(-lam, -0.5 * np.log(a)) - 40.0
    al2_max = (90.0 + 2.0 * abs(lam)) / min(chi, 1.0) + 10.0 * kappa + max(0.0, -lam)
    s_hi = 0.5 * np.log(al2_max / a)
    s, wq = _panels(s_lo, s_hi)
    l = np.exp(s)
    log_z = lam + _log_w(l, a)
    log_w_l = np.log(wq) + s  # dl = l ds
    with np.errstate(over="ignore"):
        log_g_delta = -np.exp(log_z)
    log_g_gamma = log_trap_survival(log_z, chi, kappa)
    i0d, i0g, i1g = _logsumexp_rows(
        np.vstack([log_w_l + log_g_delta, log_w_l + log_g_gamma, log_w_l + s + log_g_gamma])
    )
    i1g += np.log(k)
    return i0d, i0g, i1g


def steady_state(gamma_dot, chi, f0, k, kappa=2, *, x0=1.0, Gamma0=1.0) -> SteadyState:
    r"""Steady state of the dual-state SGR model at finite shear rates.

    Integrals of the SI: :math:`I_{0\delta} = \int G_\delta(z(l))\,dl` with
    :math:`G_\delta = e^{-z}`, :math:`I_{0\Gamma} = \int G_\Gamma\,dl`,
    :math:`I_{1\Gamma} = k\int l\,G_\Gamma\,dl`, with the exact :math:`z(l)` (no small-l
    approximation).

    Parameters
    ----------
    gamma_dot : array_like, shape (n,)
        Shear rates, > 0 (units of :math:`\Gamma_0`). Stable from 1e2 down to 1e-300.
    chi : float
        Noise over trap scale, :math:`\chi = x/x_0 > 0`.
    f0 : float
        Probability that a yielded element lands in a fluid (:math:`E = 0`) trap, in [0, 1).
    k : float
        Elastic constant of an element (> 0), in units of :math:`x_0` per strain squared.
    kappa : int, default 2
        Shape of the Gamma law of solid traps.
    x0 : float, default 1
        Scale of the Gamma law (its mean is :math:`\kappa x_0`); :math:`x = \chi x_0`.
    Gamma0 : float, default 1
        Attempt rate.

    Returns
    -------
    SteadyState
    """
    gd = _array(gamma_dot, "gamma_dot", lo=0.0, lo_open=True)
    scalar = gd.ndim == 0
    gd = np.atleast_1d(gd).ravel()
    chi = _positive_scalar(chi, "chi")
    k = _positive_scalar(k, "k")
    x0 = _positive_scalar(x0, "x0")
    gamma0 = _positive_scalar(Gamma0, "Gamma0")
    kappa = _kappa(kappa)
    f0 = float(f0)
    if not (0.0 <= f0 < 1.0):
        raise ValueError(f"f0 must be in [0, 1), got {f0!r}")
    rows = np.array([_log_integrals(g, chi, k, kappa, x0, gamma0) for g in gd])
    i0d, i0g, i1g = rows[:, 0], rows[:, 1], rows[:, 2]
    log_fluid = np.log(f0) + i0d if f0 > 0 else np.full_like(i0d, -np.inf)
    log_solid = np.log1p(-f0) + i0g
    log_den = np.logaddexp(log_fluid, log_solid)
    sigma = np.exp(np.log1p(-f0) + i1g - log_den)
    solid = np.exp(log_solid - log_den)
    if scalar:
        sigma, solid = sigma[:1], solid[:1]
    return SteadyState(gd, sigma, solid, i0d, i0g, i1g)


def dual_flow_curve(gamma_dot, chi, f0, k, kappa=2, *, x0=1.0, Gamma0=1.0) -> np.ndarray:
    r"""Steady stress :math:`\sigma(\dot\gamma;\chi, f_0, k, \kappa)` of the dual-state model.

    See :func:`steady_state`; returns its ``sigma`` with the shape of ``gamma_dot``.
    """
    shape = np.shape(gamma_dot)
    return steady_state(gamma_dot, chi, f0, k, kappa, x0=x0, Gamma0=Gamma0).sigma.reshape(shape)


def flow_curve(gamma_dot, x, *, k=1.0, Gamma0=1.0) -> np.ndarray:
    r"""Standard SGR steady flow curve :math:`\sigma(\dot\gamma; x)` (Sollich 1998).

    Trap distribution :math:`\rho(E) = e^{-E}` (:math:`x_g = 1`), so
    :math:`G(z) = x z^{-x}\gamma(x, z)` and
    :math:`\sigma = k\int l\,G(z(l))\,dl/\int G(z(l))\,dl`. Regimes as
    :math:`\dot\gamma \to 0`: a yield stress (:func:`standard_yield_stress`) for
    :math:`x < 1`, power-law fluid :math:`\sigma \propto \dot\gamma^{x-1}` for
    :math:`1 < x < 2`, Newtonian :math:`\sigma \propto \dot\gamma` for :math:`x > 2`.

    Parameters
    ----------
    gamma_dot : array_like
        Shear rates > 0 (units of :math:`\Gamma_0`).
    x : float
        Effective noise temperature > 0 (units of :math:`x_g`).
    k : float, default 1
        Element elastic constant.
    Gamma0 : float, default 1
        Attempt rate.

    Returns
    -------
    ndarray
        :math:`\sigma`, same shape as ``gamma_dot``.
    """
    shape = np.shape(gamma_dot)
    st = steady_state(gamma_dot, x, 0.0, k, 1, x0=1.0, Gamma0=Gamma0)
    return st.sigma.reshape(shape)


# ---------------------------------------------------------------------------- gamma_dot -> 0
def _stress_ratio_integrals(chi: np.ndarray) -> np.ndarray:
    r"""S(chi) = \int_0^\infty lam W^{-chi} dlam / \int_0^\infty W^{-chi} dlam for chi < 1.

    W(lam) = \int_0^lam e^{t^2/2} dt = sqrt(2) e^{lam^2/2} D(lam/sqrt 2).
    """
    out = np.empty_like(chi)
    for i, c in enumerate(chi):
        lam2_max = 2.0 * 100.0 / c + 20.0
        s, wq = _panels(-60.0, 0.5 * np.log(lam2_max))
        lam = np.exp(s)
        y = lam / np.sqrt(2.0)
        log_ratio = 0.5 * lam * lam + np.log(special.dawsn(y) / y)  # ln(W / lam)
        log_w_pow = -c * (s + log_ratio)  # ln W^{-c}
        # numerator: \int lam W^{-c} dlam = \int lam^2 W^{-c} ds
        num = special.logsumexp(np.log(wq) + 2.0 * s + log_w_pow)
        # denominator: 1/(1-c) (the lam^{-c} part on [0, 1]) + \int_0^1 lam^{-c}((W/lam)^{-c}-1)
        #              + \int_1^\infty W^{-c}
        inner = s < 0.0
        corr = np.where(
            inner,
            np.exp((1.0 - c) * s) * np.expm1(-c * log_ratio),
            np.exp(s + log_w_pow),
        )
        den = 1.0 / (1.0 - c) + np.sum(wq * corr)
        out[i] = np.exp(num) / den
    return out


def standard_yield_stress(x, *, k=1.0) -> np.ndarray:
    r"""Yield stress of standard SGR, :math:`\lim_{\dot\gamma\to 0}\sigma`, analytic.

    For :math:`x < 1`, :math:`G(z) \to \Gamma(x+1) z^{-x}` at every :math:`l > 0` and

    .. math::

        \sigma_y = k\,\frac{\int_0^\infty l\,w(l)^{-x}dl}{\int_0^\infty w(l)^{-x}dl}
                 = \sqrt{k x}\,S(x),\qquad w(l) = \int_0^l e^{k t^2/(2x)}dt,

    :math:`S(x) = \int \lambda W^{-x}d\lambda / \int W^{-x}d\lambda`,
    :math:`W(\lambda) = \int_0^\lambda e^{t^2/2}dt`. The finite-rate stress approaches it as
    :math:`\dot\gamma^{1-x}`; :math:`\sigma_y \propto (1-x)` as :math:`x \to 1^-` and
    :math:`\sigma_y = 0` for :math:`x \ge 1`.

    Parameters
    ----------
    x : array_like
        Noise temperature(s) > 0 (units of :math:`x_g`).
    k : float, default 1
        Element elastic constant.

    Returns
    -------
    ndarray
        :math:`\sigma_y`, shape of ``x``.
    """
    return solid_stress(x, k, x0=1.0)


def solid_stress(chi, k, *, x0=1.0) -> np.ndarray:
    r"""Stress of solid elements, :math:`\sigma_0 = \lim_{\dot\gamma\to0} I_{1\Gamma}/I_{0\Gamma}`.

    For :math:`\chi < 1` the large-:math:`z` form
    :math:`G_\Gamma \propto z^{-\chi}(\ln z)^{\kappa-1}`
    holds at every :math:`l > 0` and the logarithm tends to
    :math:`\ln(\Gamma_0/\dot\gamma)` uniformly, so
    :math:`\sigma_0 = \sqrt{k x}\,S(\chi)` with :math:`x = \chi x_0` (see
    :func:`standard_yield_stress`), independent of :math:`\kappa` and :math:`f_0`. For
    :math:`\kappa > 1` the approach is only logarithmic, :math:`O(1/\ln(1/\dot\gamma))`.
    For :math:`\chi \ge 1` :math:`I_{0\Gamma} \sim \dot\gamma` while
    :math:`I_{1\Gamma} = o(\dot\gamma)`, so :math:`\sigma_0 = 0`.

    Parameters
    ----------
    chi : array_like
        :math:`\chi = x/x_0 > 0`.
    k : float
        Element elastic constant > 0.
    x0 : float, default 1
        Scale of the Gamma law (energy unit).

    Returns
    -------
    ndarray
        :math:`\sigma_0(\chi)`, shape of ``chi``.
    """
    chi = _array(chi, "chi", lo=0.0, lo_open=True)
    k = _positive_scalar(k, "k")
    x0 = _positive_scalar(x0, "x0")
    flat = np.atleast_1d(chi).ravel()
    out = np.zeros_like(flat)
    glassy = flat < 1.0
    if np.any(glassy):
        c = flat[glassy]
        out[glassy] = np.sqrt(k * c * x0) * _stress_ratio_integrals(c)
    return out.reshape(chi.shape)


def _solid_fraction_limit(chi: np.ndarray, f0: np.ndarray, kappa: int) -> np.ndarray:
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        log_ratio = kappa * (np.log(chi) - np.log(chi - 1.0))  # ln <tau_solid> / tau_fluid
        # P_solid = (1-f0) A / (f0 + (1-f0) A), computed as 1 / (1 + f0/((1-f0) A))
        lf = np.log(f0) - np.log1p(-f0) - log_ratio
        p = np.where(chi > 1.0, special.expit(-lf), 1.0)
    return np.where(f0 >= 1.0, 0.0, np.where(f0 <= 0.0, 1.0, p))


def solid_fraction(chi, f0, kappa=2) -> np.ndarray:
    r"""Fraction of time elements spend in solid traps, :math:`\dot\gamma \to 0` limit.

    From SI Eq. ``fraction_and_f0``, :math:`P_{solid} = 1 - f_0 I_{0\delta}/(f_0 I_{0\delta}
    + (1-f_0) I_{0\Gamma})` with :math:`I_{0\delta} \to \dot\gamma/\Gamma_0`. For
    :math:`\chi > 1`, :math:`I_{0\Gamma} \to (\dot\gamma/\Gamma_0)\int_0^\infty G_\Gamma dz
    = (\dot\gamma/\Gamma_0)(\chi/(\chi-1))^\kappa` (the mean trap lifetime), so

    .. math::

        P_{solid} = \frac{(1-f_0)A}{f_0 + (1-f_0)A},\qquad A = \Big(\frac{\chi}{\chi-1}\Big)^\kappa;

    for :math:`\chi \le 1`, :math:`I_{0\Gamma} \gg \dot\gamma` and :math:`P_{solid} = 1`
    (for :math:`f_0 < 1`). At :math:`\chi` just above 1 the finite-rate value approaches this
    limit only as :math:`\dot\gamma^{\chi-1}`.

    Parameters
    ----------
    chi : array_like
        :math:`\chi > 0`.
    f0 : array_like
        Fluid-trap probability in [0, 1]; broadcast against ``chi``.
    kappa : int, default 2

    Returns
    -------
    ndarray
        :math:`P_{solid}` in [0, 1], broadcast shape.
    """
    chi = _array(chi, "chi", lo=0.0, lo_open=True)
    f0 = _array(f0, "f0", lo=0.0, hi=1.0)
    kappa = _kappa(kappa)
    chi, f0 = np.broadcast_arrays(chi, f0)
    return _solid_fraction_limit(chi, f0, kappa)


def f0_from_solid_fraction(rho_solid, chi, kappa=2) -> np.ndarray:
    r"""Invert :func:`solid_fraction`: the :math:`f_0` giving a measured :math:`\rho_{solid}`.

    .. math:: f_0 = \frac{(1-\rho)A}{\rho + (1-\rho)A},\qquad A = (\chi/(\chi-1))^\kappa.

    Defined for :math:`\chi > 1`; for :math:`\chi \le 1` every :math:`f_0 < 1` gives
    :math:`\rho_{solid} = 1`, so the result is NaN unless ``rho_solid == 1`` (then 0).

    Parameters
    ----------
    rho_solid : array_like
        Solid fraction(s) in [0, 1].
    chi : array_like
        :math:`\chi > 0`, broadcast against ``rho_solid``.
    kappa : int, default 2

    Returns
    -------
    ndarray
        :math:`f_0` in [0, 1] (NaN where undefined).
    """
    rho = _array(rho_solid, "rho_solid", lo=0.0, hi=1.0)
    chi = _array(chi, "chi", lo=0.0, lo_open=True)
    kappa = _kappa(kappa)
    rho, chi = np.broadcast_arrays(rho, chi)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        A = np.exp(kappa * (np.log(chi) - np.log(chi - 1.0)))
        f0 = (1.0 - rho) * A / (rho + (1.0 - rho) * A)
        f0 = np.where(np.isinf(A), 0.0, f0)
    glassy = chi <= 1.0
    return np.where(glassy, np.where(rho >= 1.0, 0.0, np.nan), f0)


def yield_stress(chi, f0, k, kappa=2, *, x0=1.0, gamma_dot=None, Gamma0=1.0) -> np.ndarray:
    r"""Dual-state yield stress :math:`\sigma_y = (1 - P)\,\sigma_0` (SI Eq. ``yield_stress_sol``).

    With ``gamma_dot=None`` the analytic :math:`\dot\gamma \to 0` limit:
    :math:`\sigma_y = \sigma_0(\chi)` (:func:`solid_stress`) for :math:`\chi < 1` — independent
    of :math:`f_0` (< 1) and :math:`\kappa` — and 0 for :math:`\chi \ge 1`. With a finite
    ``gamma_dot`` the steady stress at that rate (:func:`steady_state`), where :math:`f_0` and
    :math:`\kappa` enter through corrections :math:`O(\dot\gamma^{1-\chi})` and
    :math:`O(1/\ln(1/\dot\gamma))`.

    Parameters
    ----------
    chi : array_like
        :math:`\chi = x/x_0 > 0`.
    f0 : array_like
        Fluid-trap probability in [0, 1], broadcast against ``chi``.
    k : float
        Element elastic constant (> 0).
    kappa : int, default 2
    x0 : float, default 1
        Gamma-law scale (energy unit), :math:`x = \chi x_0`.
    gamma_dot : float, optional
        Evaluate at this finite shear rate instead of the limit.
    Gamma0 : float, default 1

    Returns
    -------
    ndarray
        :math:`\sigma_y`, broadcast shape of ``chi`` and ``f0``.
    """
    chi = _array(chi, "chi", lo=0.0, lo_open=True)
    f0 = _array(f0, "f0", lo=0.0, hi=1.0)
    kappa = _kappa(kappa)
    chi, f0 = np.broadcast_arrays(chi, f0)
    if gamma_dot is None:
        sigma0 = solid_stress(chi, k, x0=x0)
        return np.where(f0 >= 1.0, 0.0, sigma0)
    gd = _positive_scalar(gamma_dot, "gamma_dot")
    out = np.empty(chi.shape)
    for idx in np.ndindex(chi.shape):
        if f0[idx] >= 1.0:
            out[idx] = 0.0
            continue
        st = steady_state(gd, chi[idx], f0[idx], k, kappa, x0=x0, Gamma0=Gamma0)
        out[idx] = st.sigma[0]
    return out


def predicted_yield_stress(chi, rho_solid, k, *, x0=1.0) -> np.ndarray:
    r"""Paper's prediction :math:`\sigma_{yield}(p_0) = \rho_{solid}(p_0)\,\sigma_0(\chi(p_0))`.

    SI Eq. ``yield_stress_sol`` with :math:`1 - P` replaced by the solid fraction
    :math:`\rho_{solid}` measured in simulation and :math:`\chi(p_0) \propto \langle\Delta
    E\rangle/\langle E\rangle` (main-text Eq. ``chi``); :math:`\sigma_0` from
    :func:`solid_stress`. Note that in the strict :math:`\dot\gamma\to0` limit of the model
    :math:`\rho_{solid} = 1` wherever :math:`\sigma_0 > 0` (see ``docs/sgr.md``).

    Parameters
    ----------
    chi : array_like
        :math:`\chi` per state point (> 0).
    rho_solid : array_like
        Measured solid fraction per state point, in [0, 1].
    k : float
        Element elastic constant.
    x0 : float, default 1

    Returns
    -------
    ndarray
        Predicted yield stress, broadcast shape.
    """
    chi = _array(chi, "chi", lo=0.0, lo_open=True)
    rho = _array(rho_solid, "rho_solid", lo=0.0, hi=1.0)
    chi, rho = np.broadcast_arrays(chi, rho)
    return rho * solid_stress(chi, k, x0=x0)


def fit_elastic_constant(chi, rho_solid, sigma_yield_measured, *, x0=1.0, weights=None) -> float:
    r"""Least-squares elastic constant :math:`k` of :func:`predicted_yield_stress`.

    Minimises :math:`\sum_i w_i(\sigma_i - \rho_i\sigma_0(\chi_i; k))^2`. Because
    :math:`\sigma_0 = \sqrt{k\chi x_0}S(\chi)` the model is linear in :math:`\sqrt k`:
    with :math:`m_i = \rho_i\sqrt{\chi_i x_0}S(\chi_i)`,
    :math:`\sqrt k = \sum w_i m_i \sigma_i / \sum w_i m_i^2`. The paper reports
    :math:`k \approx 0.0386`.

    Parameters
    ----------
    chi, rho_solid, sigma_yield_measured : array_like, shape (n,)
        Per state point (e.g. per :math:`p_0`): :math:`\chi`, :math:`\rho_{solid}` and the
        measured yield stress.
    x0 : float, default 1
    weights : array_like, shape (n,), optional
        Non-negative weights (e.g. inverse variances).

    Returns
    -------
    float
        Fitted :math:`k` (> 0).
    """
    chi = _array(chi, "chi", lo=0.0, lo_open=True).ravel()
    rho = _array(rho_solid, "rho_solid", lo=0.0, hi=1.0).ravel()
    sig = _array(sigma_yield_measured, "sigma_yield_measured").ravel()
    if not (chi.size == rho.size == sig.size) or chi.size == 0:
        raise ValueError("chi, rho_solid and sigma_yield_measured must be non-empty, same length")
    w = np.ones_like(chi) if weights is None else _array(weights, "weights", lo=0.0).ravel()
    if w.size != chi.size:
        raise ValueError("weights must have the same length as chi")
    m = predicted_yield_stress(chi, rho, 1.0, x0=x0)  # model at k = 1
    den = np.sum(w * m * m)
    if den <= 0:
        raise ValueError("no state point with chi < 1 and rho_solid > 0: k is undetermined")
    sqrt_k = np.sum(w * m * sig) / den
    if sqrt_k <= 0:
        raise ValueError("the measured yield stresses are not positive where the model is")
    return float(sqrt_k**2)
