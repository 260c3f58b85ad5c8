"""Tests of tissuestress.theory.sgr against analytic limits and independent quadrature."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, optimize, special

from tissuestress.theory import sgr

K_PAPER = 0.0386


# ----------------------------------------------------------------------------- references
def _w(l, a):
    """w(l) = int_0^l exp(a t^2) dt via erfi (independent of the module's Dawson form)."""
    y = np.sqrt(a) * l
    if y < 25:
        return np.sqrt(np.pi / (4 * a)) * special.erfi(y)
    return np.exp(a * l * l) / (2 * a * l) * (1 + 1 / (2 * y * y) + 3 / (4 * y**4))


def _quad(f, lo, hi, breaks):
    pts = [lo, *[b for b in breaks if lo < b < hi], hi]
    return sum(
        integrate.quad(f, p, q, limit=400, epsabs=0, epsrel=1e-11)[0]
        for p, q in zip(pts[:-1], pts[1:], strict=True)
    )


def _reference_standard_sigma(gd, x, k=1.0):
    """Standard SGR stress by scipy.quad, with G(z) = x z^-x gamma(x, z) (closed form)."""
    a = k / (2 * x)

    def g(l):
        z = _w(l, a) / gd
        if z < 1e-12:
            return 1.0
        return x * z**-x * special.gamma(x) * special.gammainc(x, z)

    l_max = np.sqrt(80.0 / (x * a)) + 10 * gd
    breaks = [gd * f for f in (0.1, 1, 10, 100)] + [0.1, 1, 3, 10]
    i0 = _quad(g, 0, l_max, breaks)
    i1 = _quad(lambda l: l * g(l), 0, l_max, breaks)
    return k * i1 / i0


def _mp_trap_survival(z, chi, kappa):
    """ln G_Gamma by mpmath quadrature, in a form without endpoint power singularities.

    z <= 1: u = v^(1/chi), G = chi^(kappa-1)/Gamma(kappa) int_0^1 (-ln v/chi)^(kappa-1)
    exp(-z v^(1/chi)) dv.  z > 1: t = z u = s^(1/chi), G = chi^(kappa-1)/Gamma(kappa) z^-chi
    int_0^(z^chi) (ln z - ln(s)/chi)^(kappa-1) exp(-s^(1/chi)) ds.
    """
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 30
    z, chi = mp.mpf(z), mp.mpf(chi)
    pre = (kappa - 1) * mp.log(chi) - mp.loggamma(kappa)
    if z <= 1:
        f = lambda v: (-mp.log(v) / chi) ** (kappa - 1) * mp.exp(-z * v ** (1 / chi))  # noqa: E731
        return float(pre + mp.log(mp.quad(f, [0, 1])))

    def f(s):
        return (mp.log(z) - mp.log(s) / chi) ** (kappa - 1) * mp.exp(-(s ** (1 / chi)))

    top = z**chi
    pts = [0] + [p for p in (mp.mpf(1), mp.mpf(10) ** chi, mp.mpf(60) ** chi) if p < top] + [top]
    if top > mp.mpf(300) ** chi:
        pts = pts[:-1] + [mp.mpf(300) ** chi]  # exp(-300) beyond: negligible
    return float(pre - chi * mp.log(z) + mp.log(mp.quad(f, pts)))


# ----------------------------------------------------------------------------- trap survival
@pytest.mark.parametrize("kappa", [1, 2, 3])
@pytest.mark.parametrize("chi", [0.2, 0.9, 1.0, 1.7, 4.0])
def test_trap_survival_matches_mpmath_across_switch(kappa, chi):
    z_a = sgr.z_switch(chi, kappa)
    zs = np.array([1e-9, 0.3, 3.0, 30.0, 0.999 * z_a, 1.001 * z_a, 2 * z_a, 1e4, 1e12])
    got = sgr.log_trap_survival(np.log(zs), chi, kappa)
    want = np.array([_mp_trap_survival(z, chi, kappa) for z in zs])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-11)


def test_trap_survival_kappa1_is_incomplete_gamma():
    x = 0.63
    z = np.logspace(-6, 3, 40)
    want = np.log(x * z**-x * special.gamma(x) * special.gammainc(x, z))
    # absolute error of ln G = relative error of G
    np.testing.assert_allclose(sgr.log_trap_survival(np.log(z), x, 1), want, rtol=1e-11, atol=1e-14)


def test_trap_survival_zero_and_monotone():
    lz = np.concatenate([[-np.inf], np.linspace(-30, 30, 400)])
    g = sgr.log_trap_survival(lz, 0.7, 2)
    assert g[0] == pytest.approx(0.0, abs=1e-14)
    assert np.all(np.diff(g) < 0)


def test_trap_survival_asymptotic_form_no_cancellation():
    # where the paper's alternating series loses all digits (z >> 30) the value must follow
    # chi^2 Gamma(chi) z^-chi (ln z - psi(chi)) for kappa = 2
    chi = 0.8
    z = np.array([50.0, 1e3, 1e8, 1e100])
    want = (
        np.log(chi**2 * special.gamma(chi))
        - chi * np.log(z)
        + np.log(np.log(z) - special.digamma(chi))
    )
    np.testing.assert_allclose(sgr.log_trap_survival(np.log(z), chi, 2), want, rtol=1e-12)


# ----------------------------------------------------------------------------- standard SGR
@pytest.mark.parametrize("x", [0.5, 1.5, 2.5])
@pytest.mark.parametrize("gd", [1e-1, 1e-2, 1e-3])
def test_standard_flow_curve_matches_independent_quadrature(x, gd):
    assert sgr.flow_curve(gd, x) == pytest.approx(_reference_standard_sigma(gd, x), rel=1e-7)


def test_standard_flow_curve_k_scaling():
    # sigma(gd; x, k) = sqrt(k) sigma(gd sqrt(k); x, 1): rescale l -> l sqrt(k)
    gd = np.logspace(-6, -1, 4)
    k = 0.04
    np.testing.assert_allclose(
        sgr.flow_curve(gd, 0.7, k=k), np.sqrt(k) * sgr.flow_curve(gd * np.sqrt(k), 0.7), rtol=1e-10
    )


def _reference_yield_stress(x, k=1.0):
    a = k / (2 * x)
    l_max = np.sqrt(80.0 / (x * a))
    f0 = lambda l: _w(l, a) ** -x  # noqa: E731
    i0 = integrate.quad(f0, 0, 1, limit=400)[0] + integrate.quad(f0, 1, l_max, limit=400)[0]
    i1 = integrate.quad(lambda l: l * f0(l), 0, l_max, limit=400, points=[1, 3])[0]
    return k * i1 / i0


@pytest.mark.parametrize("x", [0.2, 0.5, 0.8])
def test_standard_yield_stress_matches_quadrature(x):
    assert sgr.standard_yield_stress(x) == pytest.approx(_reference_yield_stress(x), rel=1e-7)


def test_yield_stress_regime_plateau_x_below_1():
    x = 0.5
    sy = sgr.standard_yield_stress(x)
    gd = np.array([1e-6, 1e-8, 1e-10, 1e-12, 1e-14])
    s = sgr.flow_curve(gd, x)
    dev = s - sy
    assert np.all(dev > 0) and np.all(np.diff(dev) < 0)
    # the approach is a power law gd^(1-x) for kappa = 1 (no log corrections)
    slope = np.diff(np.log(dev)) / np.diff(np.log(gd))
    np.testing.assert_allclose(slope, 1 - x, atol=0.01)
    assert s[-1] == pytest.approx(sy, rel=1e-6)


def test_yield_stress_vanishes_linearly_at_glass_point():
    eps = np.array([4e-3, 2e-3, 1e-3])
    ratio = sgr.standard_yield_stress(1 - eps) / eps
    assert np.all(np.abs(np.diff(ratio)) / ratio[1:] < 0.01)
    assert np.all(sgr.standard_yield_stress([1.0, 1.3, 3.0]) == 0)


@pytest.mark.parametrize("x", [1.3, 1.5, 1.8])
def test_power_law_fluid_regime(x):
    gd = np.array([1e-12, 1e-11])
    s = sgr.flow_curve(gd, x)
    slope = np.diff(np.log(s))[0] / np.diff(np.log(gd))[0]
    assert slope == pytest.approx(x - 1, abs=2e-3)


@pytest.mark.parametrize("x", [2.5, 4.0])
def test_newtonian_regime_and_viscosity(x):
    gd = np.array([1e-9, 1e-8])
    s = sgr.flow_curve(gd, x)
    slope = np.diff(np.log(s))[0] / np.diff(np.log(gd))[0]
    assert slope == pytest.approx(1.0, abs=1e-3)
    # eta = k <tau^2>/<tau> with <e^{nE/x}> = x/(x - n) for rho = e^-E
    assert s[0] / gd[0] == pytest.approx((x - 1) / (x - 2), rel=1e-3)


# ----------------------------------------------------------------------------- dual-state limits
def test_solid_fraction_is_one_below_chi_1_and_finite_rate_approaches_it():
    chi = np.array([0.3, 0.7, 0.95, 1.0])
    np.testing.assert_array_equal(sgr.solid_fraction(chi, 0.6), 1.0)
    gd = np.logspace(-2, -14, 7)
    for c in (0.5, 0.9):
        p = sgr.steady_state(gd, c, 0.6, K_PAPER).solid_fraction
        assert np.all(np.diff(p) > 0) and p[-1] > 0.999
        # P_fluid ~ gd^(1 - chi) / ln(1/gd): log-slope of the fluid fraction in gd
        slope = np.log((1 - p[-1]) / (1 - p[-2])) / np.log(gd[-1] / gd[-2])
        assert 1 - c < slope < 1 - c + 0.1


@pytest.mark.parametrize("kappa", [1, 2, 3])
@pytest.mark.parametrize("chi", [2.0, 3.0])
def test_solid_fraction_limit_above_chi_1(chi, kappa):
    f0 = 0.4
    A = (chi / (chi - 1)) ** kappa
    want = (1 - f0) * A / (f0 + (1 - f0) * A)
    assert sgr.solid_fraction(chi, f0, kappa) == pytest.approx(want, rel=1e-14)
    finite = sgr.steady_state(1e-10, chi, f0, K_PAPER, kappa).solid_fraction[0]
    assert finite == pytest.approx(want, rel=1e-7)


def test_solid_fraction_slow_convergence_near_chi_1():
    chi, f0 = 1.2, 0.3
    lim = sgr.solid_fraction(chi, f0)
    gd = np.logspace(-4, -14, 6)
    p = sgr.steady_state(gd, chi, f0, K_PAPER).solid_fraction
    dev = p - lim
    assert np.all(dev < 0) and np.all(np.diff(np.abs(dev)) < 0)
    assert abs(dev[-1]) < 0.05 * abs(dev[0])


def test_f0_inverts_solid_fraction(rng):
    chi = rng.uniform(1.01, 6.0, 200)
    f0 = rng.uniform(0.0, 0.99, 200)
    for kappa in (1, 2):
        rho = sgr.solid_fraction(chi, f0, kappa)
        np.testing.assert_allclose(sgr.f0_from_solid_fraction(rho, chi, kappa), f0, atol=1e-12)
    assert np.isnan(sgr.f0_from_solid_fraction(0.8, 0.9))
    assert sgr.f0_from_solid_fraction(1.0, 0.9) == 0.0
    assert sgr.f0_from_solid_fraction(0.0, 1.5) == pytest.approx(1.0)


def test_yield_stress_independent_of_f0_below_chi_1():
    chi = np.array([0.3, 0.6, 0.9])
    base = sgr.yield_stress(chi, 0.0, K_PAPER)
    assert np.all(base > 0)
    for f0 in (0.2, 0.7, 0.99):
        np.testing.assert_array_equal(sgr.yield_stress(chi, f0, K_PAPER), base)
    assert np.all(sgr.yield_stress([1.0, 1.5, 3.0], 0.3, K_PAPER) == 0)
    # at finite rates the f0 dependence exists but dies out with gd
    gaps = [
        abs(
            sgr.yield_stress(0.6, 0.7, K_PAPER, gamma_dot=g)
            - sgr.yield_stress(0.6, 0.0, K_PAPER, gamma_dot=g)
        )
        for g in (1e-3, 1e-7, 1e-11)
    ]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-3 * gaps[0]


def test_solid_stress_scaling_with_k_and_x0():
    chi = np.array([0.4, 0.8])
    s = sgr.solid_stress(chi, 1.0)
    np.testing.assert_allclose(sgr.solid_stress(chi, K_PAPER), np.sqrt(K_PAPER) * s, rtol=1e-13)
    np.testing.assert_allclose(sgr.solid_stress(chi, 1.0, x0=2.0), np.sqrt(2.0) * s, rtol=1e-13)
    # the dual-state limit is the same S(chi) as standard SGR at x = chi (kappa drops out)
    np.testing.assert_allclose(s, sgr.standard_yield_stress(chi), rtol=1e-14)


@pytest.mark.parametrize("chi", [0.5, 0.8])
def test_dual_stress_matches_log_asymptotic_quadrature(chi):
    # for kappa = 2, gd -> 0: sigma0 = k int l w^-chi (L + ln w - psi) / int w^-chi (...),
    # L = ln(1/gd); exact up to O(gd^(1-chi)). Independent scipy.quad computation.
    k = K_PAPER
    a = k / (2 * chi)
    psi = special.digamma(chi)
    gd = 1e-12
    lam = np.log(1 / gd)
    l_max = np.sqrt(120.0 / (chi * a))
    f0 = lambda l: _w(l, a) ** -chi * (lam + np.log(_w(l, a)) - psi)  # noqa: E731
    i0 = _quad(f0, 0, l_max, [1e-6, 1e-3, 1, 3, 10, 30])
    i1 = _quad(lambda l: l * f0(l), 0, l_max, [1e-3, 1, 3, 10, 30])
    want = k * i1 / i0
    got = sgr.steady_state(gd, chi, 0.0, k, 2).sigma[0]
    assert got == pytest.approx(want, rel=5 * gd ** (1 - chi) + 1e-8)


@pytest.mark.parametrize("chi", [0.5, 0.99, 1.0, 1.01, 1.5, 2.5])
@pytest.mark.parametrize("f0", [0.0, 0.4])
def test_stability_across_rates(chi, f0):
    gd = np.logspace(-2, -14, 13)
    st = sgr.steady_state(gd, chi, f0, K_PAPER, 2)
    assert np.all(np.isfinite(st.sigma)) and np.all(st.sigma > 0)
    assert np.all((st.solid_fraction >= 0) & (st.solid_fraction <= 1))
    assert np.all(np.isfinite(st.log_I0_delta + st.log_I0_gamma + st.log_I1_gamma))
    # fluid traps: I0_delta -> gd / Gamma0
    np.testing.assert_allclose(st.log_I0_delta[-6:], np.log(gd[-6:]), atol=1e-8)
    if f0 == 0.0:
        assert np.all(np.diff(st.sigma) < 0)  # monotone in gd
    else:
        assert np.all(np.diff(st.solid_fraction) > -1e-15)


def test_convergence_to_analytic_limit_is_logarithmic():
    # sigma(L) for kappa = 2 is (p L + q)/(L + r) up to O(gd^(1-chi)); its L -> inf value p
    # must be the analytic limit solid_stress(chi).
    chi = 0.5
    gd = np.array([1e-10, 1e-12, 1e-14])
    s = sgr.steady_state(gd, chi, 0.0, K_PAPER, 2).sigma
    lam = np.log(1 / gd)
    # s (L + r) = p L + q  ->  linear in (p, q, r)
    M = np.column_stack([lam, np.ones(3), -s])
    p, q, r = np.linalg.solve(M, s * lam)
    limit = sgr.solid_stress(chi, K_PAPER)
    assert p == pytest.approx(limit, rel=1e-4)
    assert abs(s[-1] - limit) / limit > 0.03  # reading it off gd = 1e-14 would be wrong


def test_dual_newtonian_viscosity():
    chi, f0, kappa = 3.0, 0.3, 2
    gd = 1e-10
    tau1 = (chi / (chi - 1)) ** kappa
    tau2 = (chi / (chi - 2)) ** kappa
    eta = (1 - f0) * K_PAPER * tau2 / (f0 + (1 - f0) * tau1)
    s = sgr.dual_flow_curve(gd, chi, f0, K_PAPER, kappa)
    assert s / gd == pytest.approx(eta, rel=1e-6)


def test_quadrature_converged(monkeypatch):
    gd = np.array([1e-2, 1e-8, 1e-14])
    args = (0.7, 0.2, K_PAPER, 2)
    base = sgr.steady_state(gd, *args)
    monkeypatch.setattr(sgr, "PANEL_WIDTH", 0.125)
    fine = sgr.steady_state(gd, *args)
    np.testing.assert_allclose(fine.sigma, base.sigma, rtol=1e-11)
    np.testing.assert_allclose(fine.solid_fraction, base.solid_fraction, rtol=1e-11)


def test_extreme_parameters_finite():
    for chi, k, gd in [(0.03, 1e-4, 1e-300), (12.0, 1e3, 1e-14), (0.5, K_PAPER, 50.0)]:
        st = sgr.steady_state(gd, chi, 0.5, k, 2)
        assert np.isfinite(st.sigma[0]) and st.sigma[0] > 0
        assert 0 < st.solid_fraction[0] <= 1


# ----------------------------------------------------------------------------- fitting k
def test_fit_elastic_constant_recovers_k(rng):
    chi = np.linspace(0.3, 1.2, 12)
    rho = np.clip(1.2 - 0.5 * chi, 0, 1)
    truth = sgr.predicted_yield_stress(chi, rho, K_PAPER)
    noisy = truth + rng.normal(0, 0.002, chi.size)
    k = sgr.fit_elastic_constant(chi, rho, noisy)

    # brute-force least squares as an independent check of the closed form
    def sse(lk):
        return np.sum((noisy - sgr.predicted_yield_stress(chi, rho, np.exp(lk))) ** 2)

    res = optimize.minimize_scalar(
        sse, bounds=(np.log(1e-4), np.log(1.0)), method="bounded", options={"xatol": 1e-10}
    )
    assert k == pytest.approx(np.exp(res.x), rel=1e-6)
    assert k == pytest.approx(K_PAPER, rel=0.1)
    assert sgr.fit_elastic_constant(chi, rho, truth) == pytest.approx(K_PAPER, rel=1e-12)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="gamma_dot"):
        sgr.flow_curve([1e-3, -1.0], 0.5)
    with pytest.raises(ValueError, match="kappa"):
        sgr.steady_state(1e-3, 0.5, 0.1, 1.0, kappa=2.5)
    with pytest.raises(ValueError, match="f0"):
        sgr.steady_state(1e-3, 0.5, 1.0, 1.0)
    with pytest.raises(ValueError, match="chi"):
        sgr.solid_fraction(0.0, 0.3)
    with pytest.raises(ValueError, match="rho_solid"):
        sgr.f0_from_solid_fraction(1.5, 2.0)
    with pytest.raises(ValueError, match="undetermined"):
        sgr.fit_elastic_constant([1.5, 2.0], [0.5, 0.4], [0.01, 0.0])


def test_solid_stress_small_and_near_one_limits():
    # chi -> 0: S(chi) -> sqrt(2/(pi chi)), so sigma0 -> sqrt(2 k x0 / pi), deviation ~ chi
    k = K_PAPER
    dev = sgr.solid_stress(np.array([1e-3, 1e-4]), k) / np.sqrt(2 * k / np.pi) - 1
    assert abs(dev[1]) < 1e-4 and dev[0] / dev[1] == pytest.approx(10, rel=0.1)
    # chi -> 1-: int W^-chi ~ 1/(1-chi), so sigma0 ~ sqrt(k) (1-chi) int_0^inf lam / W(lam)
    w = lambda lam: np.sqrt(np.pi / 2) * special.erfi(lam / np.sqrt(2))  # noqa: E731
    slope = (
        integrate.quad(lambda lam: lam / w(lam), 0, 1)[0]
        + integrate.quad(lambda lam: lam / w(lam), 1, 40, limit=200)[0]
    )
    eps = 1e-7
    assert sgr.solid_stress(1 - eps, k) / eps == pytest.approx(np.sqrt(k) * slope, rel=1e-5)


def test_marginal_noise_levels_x1_and_x2():
    # x = 1: I0 ~ (gd)(L + c), I1 -> k gd int l/w dl, so 1/sigma is linear in L = ln(1/gd)
    # with slope 1 / int_0^inf lam/W(lam) dlam (k = 1)
    w = lambda lam: np.sqrt(np.pi / 2) * special.erfi(lam / np.sqrt(2))  # noqa: E731
    a1 = (
        integrate.quad(lambda lam: lam / w(lam), 0, 1)[0]
        + integrate.quad(lambda lam: lam / w(lam), 1, 40, limit=200)[0]
    )
    gd = np.array([1e-50, 1e-100, 1e-300])
    lam = np.log(1 / gd)
    s1 = sgr.flow_curve(gd, 1.0)
    np.testing.assert_allclose(np.diff(lam) / np.diff(1 / s1), a1, rtol=1e-6)
    # x = 2: I0 -> 2 gd, I1 ~ 2 k gd^2 L, so sigma / (gd L) -> k with O(1/L) corrections
    r = sgr.flow_curve(gd, 2.0) / (gd * lam)
    assert np.all(np.diff(np.abs(r - 1)) < 0) and abs(r[-1] - 1) < 1e-3


def test_random_parameters_k_scaling_identity(rng):
    # l -> l sqrt(k) maps the model at (gd, k) onto (gd sqrt(k), k = 1):
    # sigma(gd; k) = sqrt(k) sigma(gd sqrt(k); 1), P_solid(gd; k) = P_solid(gd sqrt(k); 1)
    for _ in range(25):
        chi = float(np.exp(rng.uniform(np.log(0.05), np.log(5.0))))
        f0 = float(rng.uniform(0, 0.99))
        k = float(np.exp(rng.uniform(np.log(1e-3), np.log(10.0))))
        gd = float(np.exp(rng.uniform(np.log(1e-14), np.log(1.0))))
        kappa = int(rng.integers(1, 4))
        a = sgr.steady_state(gd, chi, f0, k, kappa)
        b = sgr.steady_state(gd * np.sqrt(k), chi, f0, 1.0, kappa)
        assert np.isfinite(a.sigma[0]) and a.sigma[0] > 0 and 0 <= a.solid_fraction[0] <= 1
        assert a.sigma[0] == pytest.approx(np.sqrt(k) * b.sigma[0], rel=1e-9)
        assert a.solid_fraction[0] == pytest.approx(b.solid_fraction[0], rel=1e-9, abs=1e-14)
