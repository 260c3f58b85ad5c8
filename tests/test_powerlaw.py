"""Tests of tissuestress.theory.powerlaw: both models on seeded synthetic samples, known answers."""

from __future__ import annotations

import numpy as np
import pytest

from tissuestress.theory import powerlaw as pl

TAU = 1.36
S_C = 100


def _draw(tau, x_min, n, seed, *, s_c=np.inf, x_max=None):
    """Independent sampler: numpy choice over the explicit p.m.f. on a long finite support."""
    top = x_max if x_max is not None else int(60 * s_c)
    s = np.arange(x_min, top + 1, dtype=float)
    p = s**-tau * np.exp(-s / s_c)
    return np.random.default_rng(seed).choice(s.astype(int), size=n, p=p / p.sum())


# ----------------------------------------------------------------------------- normaliser
@pytest.mark.parametrize(
    "tau, s_c, x_min",
    [(1.36, 100.0, 1), (0.5, 30.0, 1), (2.5, 1e4, 3), (1.36, 1e7, 1), (1.0, 50.0, 5),
     (2.0, 5.0, 1), (-0.5, 20.0, 2), (3.0, np.inf, 2)],
)  # fmt: skip
def test_log_normaliser_against_mpmath(tau, s_c, x_min):
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 30
    if np.isfinite(s_c):
        z = mpmath.polylog(tau, mpmath.e ** (-1 / mpmath.mpf(s_c)))
        z -= sum(mpmath.mpf(s) ** -tau * mpmath.e ** (-mpmath.mpf(s) / s_c) for s in range(1, x_min))
    else:
        z = mpmath.zeta(tau, x_min)
    ref = float(mpmath.log(z))
    assert pl.log_normaliser(tau, x_min, s_c=s_c) == pytest.approx(ref, abs=1e-11)


def test_pmf_sums_to_one_and_matches_truncated_sum():
    s = np.arange(1, 20001)
    assert pl.pmf(s, TAU, 1, s_c=S_C).sum() == pytest.approx(1.0, abs=1e-12)
    p = pl.pmf(np.arange(1, 101), TAU, 1, x_max=100)
    assert p.sum() == pytest.approx(1.0, rel=1e-13)
    np.testing.assert_allclose(p, np.arange(1, 101) ** -TAU / np.sum(np.arange(1, 101) ** -TAU))
    assert pl.pmf([0, 101, 2.5], TAU, 1, x_max=100).tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="normalisable"):
        pl.pmf([1, 2], 0.9)
    with pytest.raises(ValueError, match="not both"):
        pl.pmf([1], TAU, s_c=10, x_max=20)


def test_sampler_frequencies_match_pmf():
    draws = pl.sample(TAU, 1, 200_000, s_c=S_C, rng=1)
    freq = np.bincount(draws, minlength=11)[1:11] / draws.size
    want = pl.pmf(np.arange(1, 11), TAU, 1, s_c=S_C)
    assert np.all(np.abs(freq - want) < 4 * np.sqrt(want / draws.size))  # binomial, 4 sigma
    assert draws.min() >= 1
    with pytest.raises(ValueError, match="finite support"):
        pl.sample(2.0, 1, 10)


# ----------------------------------------------------------------------------- cutoff model
def test_cutoff_fit_recovers_tau_and_s_c_over_seeds():
    # the case: n = 4000 from S^-1.36 e^(-S/100), several seeds, x_min by the KS rule
    taus, covered, covered_sc = [], 0, 0
    for seed in range(4):
        s = _draw(TAU, 1, 4000, seed, s_c=S_C)
        fit = pl.fit(s)
        assert fit.model == "cutoff" and fit.x_min_rule == "ks"
        taus.append(fit.tau)
        covered += fit.tau_interval[0] <= TAU <= fit.tau_interval[1]
        covered_sc += fit.s_c_interval[0] <= S_C <= fit.s_c_interval[1]
        assert fit.p_cutoff < 1e-6  # the cutoff is significant
    assert covered >= 3 and covered_sc >= 3  # nominal 95 %, 4 seeds
    assert abs(np.mean(taus) - TAU) < 0.04


def test_cutoff_interval_width_matches_spread_of_estimates():
    taus, widths = [], []
    for seed in range(30):
        fit = pl.fit(_draw(TAU, 1, 2000, 100 + seed, s_c=S_C), x_min=1)
        taus.append(fit.tau)
        widths.append(np.diff(fit.tau_interval)[0])
    # a 95 % interval is +- 1.96 standard deviations of the estimator
    assert np.mean(widths) / (2 * 1.96) == pytest.approx(np.std(taus, ddof=1), rel=0.35)
    assert abs(np.mean(taus) - TAU) < 3 * np.std(taus, ddof=1) / np.sqrt(30)


def test_cutoff_mle_is_the_joint_likelihood_maximum_against_a_grid():
    s = _draw(1.1, 2, 3000, 7, s_c=40).astype(float)
    fit = pl.fit(s, x_min=2)
    grid_t = np.linspace(fit.tau - 0.02, fit.tau + 0.02, 41)
    grid_l = np.linspace(max(fit.lam - 0.002, 0), fit.lam + 0.002, 41)
    support = np.arange(2, 3000, dtype=float)
    best = -np.inf
    for t in grid_t:
        for lam in grid_l:
            ll = -t * np.log(s).sum() - lam * s.sum() - s.size * np.log(
                np.sum(support**-t * np.exp(-lam * support)))
            best = max(best, ll)
    assert fit.log_likelihood >= best - 1e-6
    assert fit.log_likelihood == pytest.approx(best, abs=0.02)


def test_no_cutoff_pure_power_law_gives_lambda_zero_or_huge_s_c():
    s = _draw(2.2, 1, 4000, 3, x_max=10**6)
    fit = pl.fit(s, x_min=1)
    assert fit.tau_interval[0] <= 2.2 <= fit.tau_interval[1]
    assert fit.p_cutoff > 0.01  # no significant cutoff
    assert fit.s_c_interval[1] == np.inf


def test_cutoff_model_allows_tau_below_one():
    s = _draw(0.7, 1, 4000, 11, s_c=30)
    fit = pl.fit(s, x_min=1)
    assert fit.tau_interval[0] <= 0.7 <= fit.tau_interval[1]
    assert fit.s_c_interval[0] <= 30 <= fit.s_c_interval[1]
    assert fit.p_cutoff < 1e-6  # against the best normalisable pure power law (tau > 1)


def test_bootstrap_interval_is_seeded_and_close_to_profile():
    s = _draw(TAU, 1, 2000, 13, s_c=S_C)
    b1 = pl.fit(s, x_min=1, interval="bootstrap", n_boot=40, seed=3)
    b2 = pl.fit(s, x_min=1, interval="bootstrap", n_boot=40, seed=3)
    prof = pl.fit(s, x_min=1)
    assert b1.tau_interval == b2.tau_interval
    assert np.diff(b1.tau_interval)[0] == pytest.approx(np.diff(prof.tau_interval)[0], rel=0.4)


def test_ks_rule_finds_onset_of_power_law():
    # below S = 10 the sizes are uniform noise, above a power law with a cutoff
    rng = np.random.default_rng(5)
    tail = _draw(1.5, 10, 4000, 6, s_c=300)
    head = rng.integers(1, 10, 4000)
    fit = pl.fit(np.concatenate([head, tail]), min_tail=200)
    assert 8 <= fit.x_min <= 14
    assert fit.tau_interval[0] - 0.05 <= 1.5 <= fit.tau_interval[1] + 0.05


# ----------------------------------------------------------------------------- truncated model
def test_truncated_fit_recovers_exponent_and_untruncated_is_biased_high():
    covered, taus = 0, []
    for seed in range(10):
        s = _draw(TAU, 1, 2000, seed, x_max=S_C)
        fit = pl.fit(s, model="truncated")  # x_min by KS, x_max = largest size
        taus.append(fit.tau)
        covered += fit.tau_interval[0] <= TAU <= fit.tau_interval[1]
        assert fit.s_c <= S_C
        pure = pl.fit(s, model="truncated", x_min=fit.x_min, x_max=np.inf)
        assert pure.tau > fit.tau_interval[1]  # biased high, beyond the interval
    assert covered >= 8
    assert abs(np.median(taus) - TAU) < 0.03


def test_truncated_fit_is_biased_on_a_smooth_cutoff():
    # the reason the default changed: a hard bound at the largest size on S^-1.36 e^(-S/100)
    high = [pl.fit(_draw(TAU, 1, 4000, seed, s_c=S_C), model="truncated", x_min=1)
            for seed in range(3)]
    assert all(f.tau_interval[0] > TAU for f in high)


def test_fisher_and_profile_intervals_agree_for_the_truncated_model():
    s = _draw(TAU, 1, 3000, 17, x_max=S_C)
    f = pl.fit(s, model="truncated", x_min=1, x_max=S_C, interval="fisher")
    p = pl.fit(s, model="truncated", x_min=1, x_max=S_C)
    assert f.tau == pytest.approx(p.tau, abs=1e-8)
    np.testing.assert_allclose(f.tau_interval, p.tau_interval, atol=3e-3)


def test_truncated_quantile_bound_excludes_a_tail_bump():
    covered = 0
    for seed in range(5):
        rng = np.random.default_rng(seed)
        s = np.concatenate([_draw(TAU, 1, 1900, 50 + seed, x_max=S_C),
                            rng.integers(150, 401, 100)])
        fit = pl.fit(s, model="truncated", x_max="q0.95")
        assert fit.s_c <= S_C
        covered += fit.tau_interval[0] <= TAU <= fit.tau_interval[1]
    assert covered >= 4
    with pytest.raises(ValueError, match="quantile"):
        pl.fit(s, model="truncated", x_max="q2")


def test_hurwitz_path_for_huge_supports():
    s = _draw(2.2, 1, 5000, 21, x_max=2000)
    direct = pl.fit(s, model="truncated", x_min=1, x_max=1_000_000, interval="fisher")
    huge = pl.fit(s, model="truncated", x_min=1, x_max=50_000_000, interval="fisher")
    pure = pl.fit(s, model="truncated", x_min=1, x_max=np.inf, interval="fisher")
    assert huge.tau == pytest.approx(direct.tau, abs=1e-5)
    assert pure.tau == pytest.approx(direct.tau, abs=1e-5)
    np.testing.assert_allclose(pure.tau_interval, direct.tau_interval, atol=1e-4)


# ----------------------------------------------------------------------------- errors
def test_fit_errors_and_degenerate_samples():
    with pytest.raises(ValueError, match="integers"):
        pl.fit([1.5, 2, 3] * 5)
    with pytest.raises(ValueError, match="at least 10"):
        pl.fit([0, 0, 1, 2, 3])
    with pytest.raises(ValueError, match="x_max"):
        pl.fit(np.arange(1, 30), x_max=10)
    with pytest.raises(ValueError, match="fisher"):
        pl.fit(np.arange(1, 30), interval="fisher")
    with pytest.raises(ValueError, match="model"):
        pl.fit(np.arange(1, 30), model="lognormal")
    # two-point support: P(2)/P(1) = 2^-tau = 1/50 is the known MLE
    fit = pl.fit([1] * 50 + [2], model="truncated", x_min=1, x_max=2, interval="fisher")
    assert fit.tau == pytest.approx(np.log2(50), abs=1e-6)
    # all samples at one value: no two distinct sizes
    with pytest.raises(ValueError, match="distinct"):
        pl.fit([3] * 50, x_min=3)


def test_result_round_trips_to_json_friendly_dict():
    fit = pl.fit(_draw(2.2, 1, 500, 1, x_max=10**5), x_min=1)
    d = fit.to_dict()
    assert d["model"] == "cutoff" and d["x_min"] == 1
    assert d["s_c_interval"][1] is None or d["s_c_interval"][1] > 0
    np.testing.assert_allclose(fit.pmf(np.arange(1, 5)),
                               pl.pmf(np.arange(1, 5), fit.tau, 1, s_c=fit.s_c))


def test_cutoff_mle_equals_the_powerlaw_package():
    """Independent implementation: powerlaw.Fit(...).truncated_power_law (Alstott et al. 2014)."""
    package = pytest.importorskip("powerlaw")
    s = _draw(TAU, 1, 3000, 29, s_c=S_C)
    ours = pl.fit(s, x_min=1)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = package.Fit(s, discrete=True, xmin=1, verbose=False).truncated_power_law
    assert ours.tau == pytest.approx(theirs.alpha, abs=2e-4)
    assert ours.lam == pytest.approx(theirs.Lambda, rel=2e-3)
