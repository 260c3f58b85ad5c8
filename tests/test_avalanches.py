"""Tests of tissuestress.avalanches on hand-made series and seeded synthetic samples."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tissuestress import avalanches as av

TAU = 1.36
CUTOFF = 100


# ----------------------------------------------------------------------------- segmentation
def _hand_made():
    # loading with three drops: steps 3->4 (0.5, 3 T1s), 6->7 and 7->8 (consecutive),
    # plus sub-threshold noise at 9->10
    sigma = np.array([0.0, 0.1, 0.2, 0.3, -0.2, -0.1, 0.0, -0.3, -0.4, -0.3, -0.3 - 1e-12, 0.0])
    gamma = 2e-3 * np.arange(sigma.size)
    n_t1 = np.array([0, 0, 0, 0, 3, 0, 0, 7, 2, 0, 0, 0])
    energy = np.linspace(1.0, 2.0, sigma.size)
    energy[4] -= 0.5
    G = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 1e-12, 1e-12, 0.1, 0.1, 0.1, 0.1])
    return gamma, sigma, n_t1, energy, G


def test_find_avalanches_hand_made_series():
    gamma, sigma, n_t1, energy, G = _hand_made()
    ev = av.find_avalanches(gamma, sigma, n_t1, energy, G=G, min_drop=1e-9)
    assert ev["step_before"].tolist() == [3, 6, 7]
    assert ev["step_after"].tolist() == [4, 7, 8]
    np.testing.assert_allclose(ev["drop"], [0.5, 0.3, 0.1])
    assert ev["size"].tolist() == [3, 7, 2]
    de = energy[[3, 6, 7]] - energy[[4, 7, 8]]
    np.testing.assert_allclose(ev["energy_drop"], de)
    assert ev["type"].tolist() == ["II", "I", "I"]
    np.testing.assert_allclose(ev["gamma_before"], gamma[[3, 6, 7]])


def test_find_avalanches_merge_rule():
    gamma, sigma, n_t1, energy, G = _hand_made()
    ev = av.find_avalanches(gamma, sigma, n_t1, energy, G=G, merge=True)
    assert ev["step_before"].tolist() == [3, 6]
    assert ev["step_after"].tolist() == [4, 8]
    np.testing.assert_allclose(ev["drop"], [0.5, 0.4])
    assert ev["size"].tolist() == [3, 9]
    assert ev["type"].tolist() == ["II", "I"]


def test_find_avalanches_threshold_and_missing_columns():
    gamma, sigma, *_ = _hand_made()
    ev = av.find_avalanches(gamma, sigma, min_drop=0.2)
    assert ev["step_before"].tolist() == [3, 6]
    assert ev["size"].isna().all() and ev["type"].isna().all() and ev["energy_drop"].isna().all()
    # the 1e-12 noise counts only when the threshold is below it
    ev0 = av.find_avalanches(gamma, sigma, min_drop=0.0)
    assert 9 in ev0["step_before"].tolist()
    none = av.find_avalanches(gamma, np.linspace(0, 1, gamma.size))
    assert len(none) == 0 and "type" in none.columns


def test_find_avalanches_errors():
    with pytest.raises(ValueError, match="increasing"):
        av.find_avalanches([0, 1, 1], [0, 1, 0])
    with pytest.raises(ValueError, match="length"):
        av.find_avalanches([0, 1, 2], [0, 1])
    with pytest.raises(ValueError, match="n_t1"):
        av.find_avalanches([0, 1, 2], [0, 1, 0], n_t1=[0, 1.5, 0])


def test_failure_states_pairs_cstar_with_next_size():
    gamma, sigma, n_t1, *_ = _hand_made()
    ev = av.find_avalanches(gamma, sigma, n_t1)
    c = np.arange(gamma.size) * 0.1
    fs = av.failure_states(ev, c)
    np.testing.assert_allclose(fs["c_star"], [0.3, 0.6, 0.7])
    assert fs["size"].tolist() == [3, 7, 2]


def test_t1_in_avalanches_assigns_steps_to_events():
    gamma, sigma, n_t1, *_ = _hand_made()
    t1 = pd.DataFrame(
        {
            "step": [2, 4, 4, 7, 8, 8, 11],
            "iteration": [5, 10, -1, 3, 0, 7, 2],
            "x": np.arange(7.0),
            "y": np.zeros(7),
        }
    )
    ev = av.find_avalanches(gamma, sigma, n_t1)  # events 3->4, 6->7, 7->8
    got = av.t1_in_avalanches(t1, ev)
    assert got.index.tolist() == [1, 3, 4, 5]
    assert got["avalanche"].tolist() == [0, 1, 2, 2]
    assert av.t1_in_avalanches(t1, ev, intra_only=False).index.tolist() == [1, 2, 3, 4, 5]
    merged = av.find_avalanches(gamma, sigma, n_t1, merge=True)  # 3->4, 6->8
    assert av.t1_in_avalanches(t1, merged)["avalanche"].tolist() == [0, 1, 1, 1]
    steps = pd.DataFrame({"step": np.arange(gamma.size), "gamma_box": 0.01 * np.arange(gamma.size)})
    with_tilt = av.t1_in_avalanches(t1, ev, steps=steps)
    np.testing.assert_allclose(with_tilt["gamma_box"], [0.04, 0.07, 0.08, 0.08])


def test_per_avalanche_tilt_column():
    # the same two-event geometry in two avalanches with different box tilts: each pair must
    # use its own avalanche's lattice
    lx = ly = 10.0
    rows = []
    for a, tilt in enumerate([0.3, -0.2]):
        rows += [(a, 0, 5.0, 9.8, tilt), (a, 5, (5.0 + 1.0 - tilt * ly) % lx, 0.4, tilt)]
    ev = pd.DataFrame(rows, columns=["avalanche", "iteration", "x", "y", "gamma_box"])
    f = av.propagation_field(ev, np.linspace(-2, 2, 9), [0, 10], box=(lx, ly, "gamma_box"))
    k = np.argwhere(f.counts[0] > 0)
    assert len(k) == 1 and f.counts[0][tuple(k[0])] == 2  # both land in the (1.25, 0.75) bin
    one = av.propagation_field(ev, np.linspace(-2, 2, 9), [0, 10], box=(lx, ly, 0.3))
    assert one.counts[0].max() == 1  # a single tilt puts the second pair elsewhere


# ----------------------------------------------------------------------------- power law
def _draw(tau, x_min, cutoff, n, seed):
    """Independent sampler: numpy choice over the explicit p.m.f."""
    s = np.arange(x_min, cutoff + 1)
    p = s**-tau
    return np.random.default_rng(seed).choice(s, size=n, p=p / p.sum())


def test_truncated_fit_recovers_exponent_and_untruncated_is_biased_high():
    covered, taus = 0, []
    for seed in range(20):
        s = _draw(TAU, 1, CUTOFF, 2000, seed)
        fit = av.fit_size_exponent(s)  # x_min by KS, cutoff = max observed
        taus.append(fit.tau)
        covered += fit.interval[0] <= TAU <= fit.interval[1]
        assert fit.cutoff <= CUTOFF and fit.x_min >= 1
        pure = av.fit_size_exponent(s, x_min=fit.x_min, cutoff=np.inf)
        assert pure.tau > TAU + 3 * pure.stderr  # biased high, beyond its own error bar
        assert pure.tau > fit.interval[1]
    assert covered >= 15  # nominal 95 % intervals, 20 seeds
    assert abs(np.median(taus) - TAU) < 0.02


def test_quantile_cutoff_excludes_a_tail_bump():
    # 95 % truncated power law on [1, 100] + 5 % system-spanning bump on [150, 400]
    covered = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        s = np.concatenate([_draw(TAU, 1, CUTOFF, 1900, 50 + seed), rng.integers(150, 401, 100)])
        fit = av.fit_size_exponent(s, cutoff="q0.95")
        assert fit.cutoff <= CUTOFF
        covered += fit.interval[0] <= TAU <= fit.interval[1]
    assert covered >= 5
    with pytest.raises(ValueError, match="quantile"):
        av.fit_size_exponent(s, cutoff="q2")


def test_fisher_error_matches_spread_of_estimates():
    taus, ses = [], []
    for seed in range(40):
        fit = av.fit_size_exponent(_draw(TAU, 1, CUTOFF, 1000, 100 + seed), x_min=1, cutoff=CUTOFF)
        taus.append(fit.tau)
        ses.append(fit.stderr)
    assert np.std(taus, ddof=1) == pytest.approx(np.mean(ses), rel=0.3)
    assert abs(np.mean(taus) - TAU) < 3 * np.mean(ses) / np.sqrt(40)


def test_mle_is_the_likelihood_maximum_against_brute_force():
    s = _draw(1.8, 2, 300, 3000, 7)
    fit = av.fit_size_exponent(s, x_min=2, cutoff=300)
    support = np.arange(2, 301)
    grid = np.linspace(1.5, 2.1, 6001)
    ll = [-t * np.log(s).sum() - s.size * np.log(np.sum(support**-t)) for t in grid]
    assert fit.tau == pytest.approx(grid[int(np.argmax(ll))], abs=2e-4)
    assert fit.log_likelihood == pytest.approx(max(ll), abs=1e-6 * abs(max(ll)))


def test_bootstrap_interval_is_seeded_and_close_to_fisher():
    s = _draw(TAU, 1, CUTOFF, 3000, 11)
    b1 = av.fit_size_exponent(s, x_min=1, interval="bootstrap", n_boot=200, seed=3)
    b2 = av.fit_size_exponent(s, x_min=1, interval="bootstrap", n_boot=200, seed=3)
    f = av.fit_size_exponent(s, x_min=1)
    assert b1.interval == b2.interval
    w_b, w_f = np.diff(b1.interval)[0], np.diff(f.interval)[0]
    assert w_b == pytest.approx(w_f, rel=0.25)


def test_ks_rule_finds_onset_of_power_law():
    # below S = 10 the sizes are uniform noise, above a truncated power law
    rng = np.random.default_rng(5)
    tail = _draw(1.5, 10, 1000, 4000, 6)
    head = rng.integers(1, 10, 4000)
    fit = av.fit_size_exponent(np.concatenate([head, tail]), min_tail=200)
    assert 8 <= fit.x_min <= 14
    assert fit.interval[0] - 0.03 <= 1.5 <= fit.interval[1] + 0.03


def test_power_law_pmf_and_sampler():
    s = np.arange(1, 101)
    p = av.power_law_pmf(s, TAU, 1, 100)
    assert p.sum() == pytest.approx(1.0, rel=1e-13)
    assert av.power_law_pmf([0, 101], TAU, 1, 100).tolist() == [0.0, 0.0]
    # Hurwitz normalisation for the untruncated law
    q = av.power_law_pmf(np.arange(3, 200001), 2.5, 3)
    assert q.sum() == pytest.approx(1.0, abs=1e-5)
    draws = av.sample_power_law(TAU, 1, 100, 200000, 1)
    freq = np.bincount(draws, minlength=101)[1:] / draws.size
    np.testing.assert_allclose(freq[:5], p[:5], rtol=0.02)


def test_fit_errors_and_degenerate_samples():
    with pytest.raises(ValueError, match="integers"):
        av.fit_size_exponent([1.5, 2, 3])
    with pytest.raises(ValueError, match="two sizes"):
        av.fit_size_exponent([0, 0, 1])
    with pytest.raises(ValueError, match="cutoff"):
        av.fit_size_exponent([1, 2, 3], cutoff=2.5)
    # two-point support: P(2)/P(1) = 2^-tau = 1/50 is the known MLE
    fit = av.fit_size_exponent([1] * 50 + [2], x_min=1, cutoff=2)
    assert fit.tau == pytest.approx(np.log2(50), abs=1e-6)
    # all samples at x_min: the MLE runs to the steep end of the bounds, with a warning
    with pytest.warns(UserWarning, match="edge"):
        fit = av.fit_size_exponent([1] * 50, x_min=1, cutoff=2)
    assert fit.tau > 5.9


def test_scaled_drops():
    d = np.array([0.1, 0.3, 0.2])
    np.testing.assert_allclose(av.scaled_drops(d), d / 0.2)
    assert av.scaled_drops(d).mean() == pytest.approx(1.0)
    with pytest.raises(ValueError):
        av.scaled_drops([0.1, 0.0])


# ----------------------------------------------------------------------------- propagation
@pytest.mark.parametrize("tilt", [0.0, 0.3, -0.5])
def test_minimum_image_is_the_shortest_image(tilt, rng):
    lx, ly = 20.0, 16.0
    dx = rng.uniform(-50, 50, 3000)
    dy = rng.uniform(-50, 50, 3000)
    mx, my = av.minimum_image(dx, dy, (lx, ly, tilt))
    n = np.arange(-6, 7)
    cx = dx[:, None, None] + n[None, :, None] * lx + n[None, None, :] * tilt * ly
    cy = dy[:, None, None] + n[None, None, :] * ly + 0 * n[None, :, None]
    best = np.min(cx**2 + cy**2, axis=(1, 2))
    np.testing.assert_allclose(mx**2 + my**2, best, rtol=1e-12, atol=1e-12)
    # the result is an image: (mx - dx, my - dy) is a lattice vector
    ky = (my - dy) / ly
    np.testing.assert_allclose(ky, np.round(ky), atol=1e-9)
    kx = (mx - dx - np.round(ky) * tilt * ly) / lx
    np.testing.assert_allclose(kx, np.round(kx), atol=1e-9)


def _reference_counts(events, x_edges, y_edges, dt_edges, box):
    lx, ly, tilt = box
    out = np.zeros((len(dt_edges) - 1, len(x_edges) - 1, len(y_edges) - 1), dtype=np.int64)
    n = np.arange(-3, 4)
    for _, g in events.groupby("avalanche"):
        t, x, y = (g[c].to_numpy(float) for c in ("iteration", "x", "y"))
        for i in range(len(g)):
            for j in range(len(g)):
                if i == j:
                    continue
                dt = t[j] - t[i]
                cx = x[j] - x[i] + n[:, None] * lx + n[None, :] * tilt * ly
                cy = y[j] - y[i] + n[None, :] * ly + 0 * n[:, None]
                k = np.argmin(cx**2 + cy**2)
                dx, dy = cx.ravel()[k], cy.ravel()[k]
                kt = np.searchsorted(dt_edges, dt, side="right") - 1
                kx = np.searchsorted(x_edges, dx, side="right") - 1
                ky = np.searchsorted(y_edges, dy, side="right") - 1
                if 0 <= kt < out.shape[0] and 0 <= kx < out.shape[1] and 0 <= ky < out.shape[2]:
                    out[kt, kx, ky] += 1
    return out


def test_pair_histogram_matches_numpy_reference(rng):
    box = (10.0, 8.0, 0.25)
    n = 120
    ev = pd.DataFrame(
        {
            "avalanche": rng.integers(0, 6, n),
            "iteration": rng.integers(0, 50, n),
            "x": rng.uniform(0, 10, n),
            "y": rng.uniform(0, 8, n),
        }
    )
    xe, ye = np.linspace(-5, 5, 11), np.linspace(-4, 4, 9)
    te = np.array([-20, -1, 0, 1, 10, 30, 50.0])  # negative lags too
    field = av.propagation_field(ev, (xe, ye), te, box=box)
    ref = _reference_counts(ev, xe, ye, te, box)
    np.testing.assert_array_equal(field.counts, ref)
    assert field.n_events == n
    np.testing.assert_allclose(field.phi, ref / n)


LAGS = np.array([25, 50, 75, 100, 150, 200])


def _drifting_events(n_aval, v, diff, seed, box_side=30.0):
    """Two-event avalanches: a trigger and one follower that either drifts along x at speed
    v (either sign) or diffuses along y with diffusivity diff, at a lag drawn from LAGS."""
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(0, box_side, (2, n_aval))
    t0 = rng.integers(0, 10_000, n_aval)
    lag = rng.choice(LAGS, n_aval)
    drift = rng.random(n_aval) < 0.5
    sign = rng.choice([-1.0, 1.0], n_aval)
    x1 = x0 + np.where(
        drift, sign * v * lag + rng.normal(0, 0.2, n_aval), rng.normal(0, 0.05, n_aval)
    )
    y1 = y0 + np.where(drift, rng.normal(0, 0.05, n_aval), rng.normal(0, np.sqrt(2 * diff * lag)))
    ev = pd.DataFrame(
        {
            "avalanche": np.repeat(np.arange(n_aval), 2),
            "iteration": np.column_stack([t0, t0 + lag]).ravel(),
            "x": np.column_stack([x0, x1]).ravel() % box_side,  # wrapped into the box
            "y": np.column_stack([y0, y1]).ravel() % box_side,
        }
    )
    return ev, box_side


def test_propagation_peaks_separate_linearly_with_known_drift():
    v, diff = 0.05, 0.01
    ev, side = _drifting_events(60000, v, diff, seed=4)
    r = (np.linspace(-12, 12, 97), np.linspace(-12, 12, 49))  # 0.25 and 0.5 bins, 0 an edge
    dt_edges = np.concatenate([LAGS - 5, [LAGS[-1] + 5]])
    field = av.propagation_field(ev, r, dt_edges, box=(side, side, 0.0))
    # the y-diffusers make a central phi_x component: locate the moving peaks beyond it
    prof = av.propagation_profiles(field, strip=0.3, x_exclude=0.5)
    tab = prof.table
    np.testing.assert_array_equal(tab["dt_lo"] + 5, LAGS)
    slope, icpt = np.polyfit(LAGS, tab["peak_separation"], 1)
    assert slope == pytest.approx(2 * v, rel=0.05)
    assert abs(icpt) < 0.5
    np.testing.assert_allclose(tab["peak_left"], -tab["peak_right"], atol=0.3)
    # diffusion along y: FWHM^2 = 8 ln2 * 2 D dt (+ bin and noise width)
    c = np.polyfit(LAGS, tab["fwhm_y"] ** 2, 1)[0]
    assert c == pytest.approx(8 * np.log(2) * 2 * diff, rel=0.15)
    assert np.allclose(prof.phi_x.sum(axis=1), 1.0) and np.allclose(prof.phi_y.sum(axis=1), 1.0)


def test_propagation_wraps_across_a_sheared_boundary():
    # trigger near the top edge, follower just across it: in a sheared box the follower's
    # raw position is offset by tilt * Ly in x
    lx = ly = 10.0
    tilt = 0.3
    ev = pd.DataFrame(
        {
            "avalanche": [0, 0],
            "iteration": [0, 5],
            "x": [5.0, 5.0 + 1.0 - tilt * ly + lx],
            "y": [9.8, 0.4],
        }
    )
    f = av.propagation_field(ev, np.linspace(-2, 2, 9), [0, 10], box=(lx, ly, tilt))
    k = np.argwhere(f.counts[0] > 0)
    assert len(k) == 1
    xc = 0.5 * (f.x_edges[1:] + f.x_edges[:-1])
    yc = 0.5 * (f.y_edges[1:] + f.y_edges[:-1])
    assert xc[k[0][0]] == pytest.approx(1.25) and yc[k[0][1]] == pytest.approx(0.75)


def test_propagation_input_errors():
    with pytest.raises(ValueError, match="columns"):
        av.propagation_field(pd.DataFrame({"x": [1.0]}), [0, 1], [0, 1])
    ev = pd.DataFrame({"avalanche": [0], "iteration": [0], "x": [0.0], "y": [0.0]})
    with pytest.raises(ValueError, match="increasing"):
        av.propagation_field(ev, [1, 0], [0, 1])
    with pytest.raises(ValueError, match="box"):
        av.propagation_field(ev, [0, 1], [0, 1], box=(1.0, -1.0, 0.0))


# ----------------------------------------------------------------------------- triggers
def test_trigger_edges_select_short_edges_near_135_and_shortening_rate(rng):
    n = 400
    ang = rng.uniform(0, 180, n)
    length = rng.uniform(0.05, 2.0, n)
    x0, y0 = rng.uniform(0, 10, (2, n))
    t = pd.DataFrame(
        {
            "frame": np.repeat([0, 1], n // 2),
            "length": length,
            "angle": ang,
            "x0": x0,
            "y0": y0,
            "x1": x0 + length * np.cos(np.deg2rad(ang)),
            "y1": y0 + length * np.sin(np.deg2rad(ang)),
            "interior": True,
        }
    )
    got = av.trigger_edges(t, max_length=0.4, tolerance=20)
    mean = t.groupby("frame")["length"].transform("mean")
    want = (t["length"] / mean <= 0.4) & (np.abs(t["angle"] - 135) <= 20)
    assert set(got.index) == set(t.index[want])
    # shortening rate equals the finite-difference strain derivative of the length
    dg = 1e-7
    dx = (t.x1 - t.x0) + dg * (t.y1 - t.y0)
    dy = t.y1 - t.y0
    fd = (np.hypot(dx, dy) - t.length) / (dg * t.length)
    np.testing.assert_allclose(got["shortening_rate"], fd[got.index], atol=1e-5)
    assert np.all(got["shortening_rate"] < -0.5 * np.sin(np.deg2rad(2 * 20)) + 1e-12)
    # the window wraps at 0/180: 135 +- 50 covers 175 deg (and 0..5), not 10 deg
    t2 = pd.DataFrame({"frame": [0, 0, 0], "length": [0.1, 0.1, 10.0], "angle": [175.0, 10.0, 0.0]})
    assert av.trigger_edges(t2, tolerance=50).index.tolist() == [0]


# ----------------------------------------------------------------------------- prediction
def test_p_large_given_cstar_recovers_known_probability():
    rng = np.random.default_rng(9)
    c = rng.uniform(0, 1, 20000)
    p_true = 0.05 + 0.6 * c
    sizes = np.where(rng.random(c.size) < p_true, 40, 3)
    tab = av.p_large_given_cstar(c, sizes, s_min=25, bins=np.linspace(0, 1, 6))
    want = 0.05 + 0.6 * tab["c_mid"]
    assert np.all((tab["p_lo"] <= want + 0.01) & (want - 0.01 <= tab["p_hi"]))
    assert tab["n"].sum() == c.size


def test_wilson_interval_known_values():
    tab = av.p_large_given_cstar([0.5] * 10, [1] * 10, bins=[0, 1])
    # k = 0 of n = 10: upper bound z^2 / (n + z^2)
    z2 = 1.959963984540054**2
    assert tab["p"][0] == 0 and tab["p_hi"][0] == pytest.approx(z2 / (10 + z2))
    assert tab["p_lo"][0] == pytest.approx(0.0, abs=1e-15)


# ----------------------------------------------------------------------------- hard cases
def test_fluid_solid_threshold_on_bimodal_moduli(rng):
    fluid = rng.normal(0, 1e-12, 700)  # numerical floor, either sign
    solid = 10 ** rng.normal(-2, 0.5, 300)
    g = rng.permutation(np.concatenate([fluid, solid]))
    thr = av.fluid_solid_threshold(g)
    assert 1e-9 < thr < 1e-4
    assert av.measured_solid_fraction(g) == pytest.approx(0.3)
    assert av.measured_solid_fraction(g, threshold=1.0) == pytest.approx(np.mean(solid > 1))
    # two point masses: the threshold is the geometric middle of the gap
    assert av.fluid_solid_threshold([1e-12] * 5 + [1e-2] * 3) == pytest.approx(1e-7)
    # unimodal (all solid, or all equal): the fallback threshold, so rho_solid = 1
    solid_only = 10 ** rng.normal(-1, 0.3, 500)
    assert av.fluid_solid_threshold(solid_only) == 1e-6
    assert av.measured_solid_fraction(solid_only) == 1.0
    assert av.fluid_solid_threshold([1e-3, 1e-3], fallback=1e-5) == 1e-5
    with pytest.raises(ValueError, match="two"):
        av.fluid_solid_threshold([np.nan, 1.0])


def test_types_with_missing_moduli_and_zero_t1_drops():
    gamma = np.arange(5) * 1e-3
    sigma = np.array([0.0, 0.2, 0.1, 0.3, 0.1])
    G = np.array([1.0, np.nan, 1.0, 1e-13, 1.0])
    ev = av.find_avalanches(gamma, sigma, n_t1=[0, 0, 0, 0, 0], G=G)
    assert ev["step_before"].tolist() == [1, 3]
    assert pd.isna(ev["type"][0]) and ev["type"][1] == "I"
    assert ev["size"].tolist() == [0, 0]  # a drop without T1s is kept, with S = 0
    # threshold from the moduli themselves (Otsu mid-gap): same types here
    auto = av.find_avalanches(gamma, sigma, G=G, solid_threshold=None)
    assert pd.isna(auto["type"][0]) and auto["type"][1] == "I"


def test_propagation_empty_and_singleton_avalanches():
    empty = pd.DataFrame({"avalanche": [], "iteration": [], "x": [], "y": []})
    f = av.propagation_field(empty, [-1, 0, 1], [0, 5])
    assert f.n_events == 0 and f.counts.sum() == 0
    single = pd.DataFrame(
        {"avalanche": [0, 1], "iteration": [3, 3], "x": [0.0, 0.1], "y": [0.0, 0]}
    )
    f = av.propagation_field(single, [-1, 0, 1], [0, 5])
    assert f.counts.sum() == 0  # pairs never cross avalanches
    prof = av.propagation_profiles(f)
    assert np.isnan(prof.table["fwhm_y"][0]) and np.isnan(prof.table["peak_separation"][0])


def test_p_large_handles_empty_bins():
    tab = av.p_large_given_cstar([0.1, 0.15, 0.9], [30, 1, 30], bins=[0, 0.5, 0.6, 1.0])
    assert tab["n"].tolist() == [2, 0, 1]
    assert tab["p"][0] == 0.5 and np.isnan(tab["p"][1]) and tab["p"][2] == 1.0


# ----------------------------------------------------------------------------- normal modes
def _rotation(k, angle, rng):
    a = rng.normal(size=(k, k))
    q, _ = np.linalg.qr(a)
    gen = (q - q.T) / 2  # antisymmetric generator
    w, v = np.linalg.eig(gen)
    return np.real(v @ np.diag(np.exp(angle * w)) @ np.linalg.inv(v))


def test_follow_modes_recovers_permuted_sign_flipped_modes(rng):
    n2, k, steps = 40, 6, 8
    basis, _ = np.linalg.qr(rng.normal(size=(n2, k)))
    lam0 = np.sort(rng.uniform(0.1, 2.0, k))
    vals, vecs, perms = [], [], []
    cur = basis.copy()
    for _ in range(steps):
        cur = cur @ _rotation(k, 0.02, rng)  # slow rotation inside the subspace
        perm = rng.permutation(k)
        signs = rng.choice([-1.0, 1.0], k)
        vecs.append(cur[:, perm] * signs)
        vals.append(lam0[perm])
        perms.append(perm)
    out = av.follow_modes(vals, vecs, n_track=3)
    for step, perm in enumerate(perms):
        rank0 = np.argsort(vals[0])[:3]  # starting columns of the 3 lowest modes
        got = out[out.step == step].sort_values("mode")
        want_idx = [int(np.flatnonzero(perm == perms[0][c])[0]) for c in rank0]
        assert got["index"].tolist() == want_idx
        np.testing.assert_allclose(got["eigenvalue"], lam0[perms[0][rank0]])
        assert np.all(got["overlap"] > 0.9)
    # a 45-degree mix of the two lowest modes: overlap 1/sqrt(2) with the start
    e = basis[:, :2]
    mixed = np.column_stack([(e[:, 0] + e[:, 1]) / np.sqrt(2), (e[:, 0] - e[:, 1]) / np.sqrt(2)])
    res = av.follow_modes([[0.1, 0.2], [0.15, 0.3]], [e, mixed], n_track=1)
    assert res.loc[1, "overlap"] == pytest.approx(1 / np.sqrt(2))
    with pytest.raises(ValueError, match="n_track"):
        av.follow_modes([[0.1]], [e[:, :1]], n_track=2)


def test_hurwitz_path_for_huge_supports():
    # supports beyond 2e6 integers use Hurwitz zeta differences and a numerical Fisher
    # information; they must agree with the directly summed support where both apply
    s = _draw(2.2, 1, 2000, 5000, 21)
    direct = av.fit_size_exponent(s, x_min=1, cutoff=1_000_000)
    huge = av.fit_size_exponent(s, x_min=1, cutoff=50_000_000)
    pure = av.fit_size_exponent(s, x_min=1, cutoff=np.inf)
    assert huge.tau == pytest.approx(direct.tau, abs=1e-5)
    assert pure.tau == pytest.approx(direct.tau, abs=1e-5)
    assert huge.stderr == pytest.approx(direct.stderr, rel=1e-4)
    assert pure.stderr == pytest.approx(direct.stderr, rel=1e-4)
