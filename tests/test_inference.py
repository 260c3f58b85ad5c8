"""Tests of tissuestress.stress.inference: R map, l*, ω*, C*, bootstrap, stress checks, calibrations."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from tests._helpers import stress_table as synthetic_movie
from tests._helpers import table
from tissuestress.junctions import edges as E
from tissuestress.stress import inference as I


def two_population_movie(k, N=50, a=0.3, b=1.5):
    """Frame t: k[t] short edges (length a, at 135°) and N - k[t] long ones (b, at 45°).

    Known answer: C(l, t) = F(ω, t) = k[t]/N for a/mean_t <= l < b/mean_t and ω within 18° of
    135°, so R_{C,F} = 1 there.
    """
    fr, L, A = [], [], []
    for t, kt in enumerate(k):
        fr += [t] * N
        L += [a] * kt + [b] * (N - kt)
        A += [135.0] * kt + [45.0] * (N - kt)
    return table(fr, L, A)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", I.InferenceWarning)
        yield


# ----------------------------------------------------------------------- correlation_map


def test_correlation_map_matches_numpy_corrcoef(rng):
    C = rng.random((23, 7))
    F = rng.random((23, 5)) + C[:, :5] * 0.5
    R = I.correlation_map(C, F)
    ref = np.corrcoef(C.T, F.T)[:7, 7:]
    np.testing.assert_allclose(R, ref, atol=1e-12)


def test_correlation_map_constant_series_is_nan():
    rng = np.random.default_rng(0)
    C = rng.random((10, 3))
    C[:, 1] = 0.7  # constant over frames
    F = rng.random((10, 2))
    F[:, 0] = 0.0
    R = I.correlation_map(C, F)
    assert np.isnan(R[1]).all() and np.isnan(R[:, 0]).all()
    assert np.isfinite(R[[0, 2], 1]).all()


def test_correlation_map_refuses_short_movies():
    with pytest.raises(ValueError, match="too short"):
        I.correlation_map(np.ones((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="frames"):
        I.correlation_map(np.ones((5, 3)), np.ones((4, 3)))


# --------------------------------------------------------------------------- infer


def test_infer_known_answer_two_populations():
    k = [5, 9, 14, 20, 11, 7, 25, 16]
    res = I.infer(two_population_movie(k), n_boot=50)
    assert res.r_max == pytest.approx(1.0, abs=1e-12)
    assert abs(((res.omega_star - 135 + 90) % 180) - 90) <= 18
    N, a, b = 50, 0.3, 1.5
    means = np.array([(kt * a + (N - kt) * b) / N for kt in k])
    lo, hi = (a / means).max(), (b / means).min()
    assert lo <= res.l_star < hi
    np.testing.assert_allclose(res.c_star, np.array(k) / N)
    # every frame resample also has R = 1 somewhere in the plateau
    assert res.r_max_interval[0] == pytest.approx(1.0, abs=1e-9)
    assert res.frames["n_edges"].tolist() == [N] * len(k)


def test_infer_synthetic_recovers_stress_based_l_star():
    tab, sigma = synthetic_movie()
    res = I.infer(tab, stress=sigma, n_boot=100)
    sc = res.stress["sigma"]
    assert res.r_max > 0.9 and sc.r_c_max > 0.9 and sc.r_f_max > 0.8
    assert abs(res.l_star - sc.l_star) <= 0.1
    assert abs(((sc.omega_star - 135 + 90) % 180) - 90) < 15
    assert sc.r_sigma_c_star > 0.9
    assert res.l_star_interval[0] <= res.l_star <= res.l_star_interval[1]
    lo, hi = res.omega_star_interval
    assert lo <= res.omega_star <= hi
    band = res.frames[["c_star_low", "c_star", "c_star_high"]].to_numpy()
    assert (band[:, 0] <= band[:, 1] + 1e-12).all() and (band[:, 1] <= band[:, 2] + 1e-12).all()
    # the stress-based curve via the public helper agrees with the one inside infer
    sc2 = I.stress_correlations(tab, sigma)["sigma"]
    np.testing.assert_allclose(sc2.r_sigma_c, sc.r_sigma_c, equal_nan=True)


def test_stress_alignment_by_frame_and_two_columns():
    tab, sigma = synthetic_movie(T=20)
    tab["frame"] += 100
    st = pd.DataFrame({"frame": np.arange(20)[::-1] + 100, "sigma_xy": sigma[::-1],
                       "sigma_e_xy": 2 * sigma[::-1] + 1})
    res = I.infer(tab, stress=st, n_boot=0)
    a, b = res.stress["sigma_xy"], res.stress["sigma_e_xy"]
    # an affine transform of σ leaves every correlation unchanged
    np.testing.assert_allclose(a.r_sigma_c, b.r_sigma_c, equal_nan=True, atol=1e-12)
    np.testing.assert_allclose(res.frames["sigma_xy"], sigma)
    with pytest.raises(ValueError, match="values"):
        I.infer(tab, stress=sigma[:5], n_boot=0)


def test_bootstrap_is_reproducible_with_seed():
    tab, _ = synthetic_movie(T=25, E_per=200)
    r1 = I.infer(tab, n_boot=60, seed=3)
    r2 = I.infer(tab, n_boot=60, seed=3)
    r3 = I.infer(tab, n_boot=60, seed=4)
    assert r1.l_star_interval == r2.l_star_interval
    assert r1.r_max_interval == r2.r_max_interval
    np.testing.assert_array_equal(r1.c_star_interval, r2.c_star_interval)
    assert not np.array_equal(r1.c_star_interval, r3.c_star_interval)


def test_frame_bootstrap_equals_explicit_resampling(rng):
    C = rng.random((15, 6))
    F = rng.random((15, 4)) + 0.8 * C[:, :4]
    il, iw, r = I.boot_frame_maps(C, F, 12, np.random.default_rng(9))
    picks = np.random.default_rng(9).integers(0, 15, size=(12, 15))
    for b in range(12):
        R = np.corrcoef(C[picks[b]].T, F[picks[b]].T)[:6, 6:]
        k = np.unravel_index(np.nanargmax(R), R.shape)
        assert (il[b], iw[b]) == k
        assert r[b] == pytest.approx(R[k], abs=1e-10)


def test_edge_bootstrap_matches_binomial_reference():
    # one frame, n edges: half of length 1, half of length 3, l* = 0.6. A resample with k short
    # edges has mean (k + 3(n - k))/n; short edges have l <= 0.6 iff k <= 2n/3, long ones never.
    n = 30
    tab = table([0] * n, [1.0] * 15 + [3.0] * 15, [0.0] * n)
    ea = E.edge_arrays(tab)
    s = I.bootstrap_c_star(ea, 0.6, n_boot=20000, seed=1)[0]
    from scipy.stats import binom
    ks = np.arange(n + 1)
    pk = binom.pmf(ks, n, 0.5)
    vals = np.where(ks <= 2 * n / 3, ks / n, 0.0)
    assert s.mean() == pytest.approx((pk * vals).sum(), abs=0.004)
    assert s.std() == pytest.approx(np.sqrt((pk * vals**2).sum() - (pk * vals).sum() ** 2),
                                    rel=0.03)
    assert (s == 0).mean() == pytest.approx(pk[ks > 2 * n / 3].sum(), abs=0.004)


def test_edge_bootstrap_agrees_with_numpy_bootstrap():
    rng = np.random.default_rng(2)
    L = rng.gamma(3.0, 1.0, 300)
    ea = E.edge_arrays(table([0] * 300, L, [0.0] * 300))
    s = I.bootstrap_c_star(ea, 0.6, n_boot=4000, seed=0)[0]
    idx = rng.integers(0, 300, size=(4000, 300))
    R = L[idx]
    ref = ((R / R.mean(1, keepdims=True)) <= 0.6).mean(1)
    assert s.mean() == pytest.approx(ref.mean(), abs=0.002)
    assert s.std() == pytest.approx(ref.std(), rel=0.08)
    # frames get independent streams: a frame's samples do not depend on the other frames
    ea2 = E.edge_arrays(table([0] * 300 + [1] * 10, np.r_[L, np.ones(10)], [0.0] * 310))
    np.testing.assert_array_equal(I.bootstrap_c_star(ea2, 0.6, 4000, 0)[0], s)


def test_bootstrap_c_star_validates():
    ea = E.edge_arrays(table([0, 0], [1, 2], [0, 0]))
    with pytest.raises(ValueError, match="n_boot"):
        I.bootstrap_c_star(ea, 0.5, n_boot=0)
    with pytest.raises(ValueError, match="l_star"):
        I.bootstrap_c_star(ea, np.nan)


# ------------------------------------------------------------------------ degenerate


def test_constant_movie_is_warned_and_nan():
    tab = two_population_movie([10] * 6)
    with pytest.warns(I.InferenceWarning, match="undefined everywhere"):
        with warnings.catch_warnings():
            warnings.simplefilter("default", I.InferenceWarning)
            res = I.infer(tab, n_boot=20)
    assert np.isnan(res.l_star) and np.isnan(res.r_max) and np.isnan(res.r_map).all()
    assert np.isnan(res.c_star).all()
    assert any("constant" in w for w in res.warnings)
    json.dumps(res.to_dict(include_maps=True), allow_nan=False)


def test_short_movie_gives_per_frame_stats_and_refuses_map():
    tab = two_population_movie([5, 9])
    res = I.infer(tab, n_boot=20)
    assert any("too short" in w for w in res.warnings)
    assert np.isnan(res.r_map).all() and np.isnan(res.l_star)
    assert res.frames["n_edges"].tolist() == [50, 50]
    np.testing.assert_allclose(res.frames["mean_length"], [(5 * .3 + 45 * 1.5) / 50,
                                                           (9 * .3 + 41 * 1.5) / 50])
    # a known l* (e.g. from a calibration) still gives C*, even for one frame
    one = I.infer(two_population_movie([5]), l_star=0.5, n_boot=20)
    assert one.c_star[0] == pytest.approx(5 / 50)
    assert one.c_star_interval[0, 0] <= 0.1 <= one.c_star_interval[0, 1]


def test_frames_with_few_edges_and_nan_rows_are_excluded():
    tab = two_population_movie([5, 9, 14, 20, 11])
    tab = pd.concat([tab, table([7, 7], [1.0, 2.0], [0.0, 10.0]),
                     table([2], [np.nan], [3.0])], ignore_index=True)
    res = I.infer(tab, n_boot=0, min_edges=10)
    assert any("fewer than 10 edges" in w for w in res.warnings)
    assert any("NaN" in w for w in res.warnings)
    row = res.frames.set_index("frame").loc[7]
    assert not row["used"] and np.isnan(row["c_star"])
    assert res.r_max == pytest.approx(1.0)
    assert len(res.c_star) == 5


def test_isotropic_fluid_like_movie_runs():
    # no stress signal at all: the map exists, is bounded and intervals are wide
    rng = np.random.default_rng(5)
    T, n = 30, 200
    tab = table(np.repeat(np.arange(T), n), rng.gamma(5, 0.2, T * n), rng.uniform(0, 180, T * n))
    res = I.infer(tab, n_boot=50)
    # the map is the Pearson correlation over frames of C(l) and F(omega), cell by cell
    # undefined exactly where C(l) does not change over frames (no edge that short)
    constant_c = np.ptp(res.cumulative, axis=0) == 0
    np.testing.assert_array_equal(~np.isfinite(res.r_map), np.repeat(
        constant_c[:, None], res.omega_grid.size, axis=1))
    cells = np.argwhere(np.isfinite(res.r_map))
    for i, j in cells[:: len(cells) // 5]:
        direct = np.corrcoef(res.cumulative[:, i], res.orientation[:, j])[0, 1]
        assert res.r_map[i, j] == pytest.approx(direct, abs=1e-12)
    # a large R_max by chance (a maximum over 99 x 180 cells), not called significant
    assert res.p_value > 0.05 and not res.verdict.startswith("stress signal")
    assert res.l_star_interval[1] - res.l_star_interval[0] > 0.1


def test_invalid_parameters():
    tab = two_population_movie([5, 9, 14])
    for kw, msg in [({"delta_omega": 0}, "delta_omega"), ({"n_boot": -1}, "n_boot"),
                    ({"ci": 1.5}, "ci"), ({"seed": -2}, "seed")]:
        with pytest.raises(ValueError, match=msg):
            I.infer(tab, **kw)
    with pytest.raises(ValueError, match="no usable edges"):
        I.infer(tab.assign(interior=False))


def test_to_dict_is_json_and_complete():
    tab, sigma = synthetic_movie(T=12, E_per=100)
    res = I.infer(tab, stress=sigma, n_boot=10)
    d = json.loads(json.dumps(res.to_dict(include_maps=True), allow_nan=False))
    assert d["l_star"] == pytest.approx(res.l_star)
    assert len(d["r_map"]) == res.l_grid.size and len(d["r_map"][0]) == res.omega_grid.size
    assert "sigma" in d["stress"]


# ---------------------------------------------------------------------- calibrations


def test_fit_exponential_exact_and_noisy():
    c = np.linspace(0.1, 0.4, 30)
    cal = I.fit_exponential(c, 2.0 * np.exp(3.0 * c))
    assert cal.exponent == pytest.approx(3.0, abs=1e-5)
    assert cal.m == pytest.approx(2.0, rel=1e-5)
    assert cal.mse < 1e-12
    rng = np.random.default_rng(0)
    noisy = 2.0 * np.exp(3.0 * c) + 0.01 * rng.standard_normal(c.size)
    cal = I.fit_exponential(c, noisy)
    assert abs(cal.exponent - 3.0) < 0.3
    assert cal.mse == pytest.approx(np.mean((noisy - cal.predict(c)) ** 2))


def test_fit_power_law_and_negative_stress():
    c = np.linspace(0.05, 0.5, 25)
    cal = I.fit_power_law(c, -0.5 * c**1.7)
    assert cal.exponent == pytest.approx(1.7, abs=1e-5)
    assert cal.m == pytest.approx(-0.5, rel=1e-5)
    with pytest.warns(I.InferenceWarning, match="C\\* <= 0"):
        with warnings.catch_warnings():
            warnings.simplefilter("default", I.InferenceWarning)
            I.fit_power_law(np.r_[0.0, c], np.r_[0.0, c**2])


def test_multi_sample_m_is_the_si_ensemble_average():
    rng = np.random.default_rng(1)
    cs = [rng.uniform(0.1, 0.4, 20) for _ in range(3)]
    ss = [m * np.exp(2.5 * c) for m, c in zip([1.0, 1.2, 0.8], cs, strict=True)]
    cal = I.fit_exponential(cs, ss)
    expect_m = np.mean([s.mean() / np.exp(cal.exponent * c).mean()
                        for c, s in zip(cs, ss, strict=True)])
    assert cal.m == pytest.approx(expect_m, rel=1e-12)
    assert cal.n_samples == 3 and cal.n_points == 60


def test_calibration_roundtrip_and_apply_to_new_movie(tmp_path):
    tab, sigma = synthetic_movie(T=30)
    sigma = sigma + 2.0  # e^{αC} keeps one sign: calibrate a positive stress
    res = I.infer(tab, n_boot=0)
    cal = I.fit_exponential(res.c_star, sigma, l_star=res.l_star, stress_name="sigma")
    path = cal.save(tmp_path / "cal.json")
    cal2 = I.load_calibration(path)
    assert cal2 == cal
    new, sigma_new = synthetic_movie(T=30, seed=1)
    res_new = I.infer(new, l_star=cal2.l_star, n_boot=0)
    pred = cal2.predict(res_new.c_star)
    sigma_new = sigma_new + 2.0
    assert np.corrcoef(pred, sigma_new)[0, 1] > 0.9
    # the transferred calibration predicts the new movie about as well as it fits its own
    assert np.mean((pred - sigma_new) ** 2) < 3 * cal.mse + 0.05
    with pytest.raises(ValueError, match="calibration"):
        I.Calibration.from_dict({"model": "cubic", "exponent": 1, "m": 1})


def test_calibration_degenerate():
    with pytest.raises(ValueError, match="constant"):
        I.fit_exponential([0.2, 0.2, 0.2], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="at least 2"):
        I.fit_exponential([0.2, np.nan], [1.0, 2.0])


# ------------------------------------------------------------------------------ plots


def test_plots_draw_normal_and_degenerate_results(tmp_path):
    from matplotlib.figure import Figure

    from tissuestress.report import figures as plots

    tab, sigma = synthetic_movie(T=12, E_per=100)
    good = I.infer(tab, stress=sigma, n_boot=10)
    short = I.infer(two_population_movie([5, 9]), n_boot=5)  # no map, l* = NaN
    for res in (good, short):
        for fig in (plots.r_map(res), plots.c_star(res), plots.c_of_l(res)):
            assert isinstance(fig, Figure) and fig.axes
    # the map shows R itself (omega sorted), with (omega*, l*) marked; an undefined one says so
    ax = plots.r_map(good).axes[0]
    shown = np.ma.filled(ax.collections[0].get_array(), np.nan)
    np.testing.assert_array_equal(np.ravel(shown),
                                  good.r_map[:, np.argsort(good.omega_grid)].ravel())
    x, y = ax.lines[0].get_data()
    assert (x[0], y[0]) == (good.omega_star, good.l_star)
    assert "undefined" in plots.r_map(short).axes[0].texts[0].get_text()
    fig = Figure()
    ax = fig.add_subplot()
    assert plots.c_star(good, ax, stress=sigma) is fig
    fig = plots.polar(tab, 3)
    assert fig.axes[0].name == "polar"
    fig = plots.stress_correlation(good.stress["sigma"])
    path = plots.save(fig, tmp_path / "sc.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    # the null distribution: one bar per bin, the observed maximum marked
    fig = plots.significance(good)
    ax = fig.axes[0]
    assert sum(p.get_height() for p in ax.patches) == good.significance.n_surrogates
    assert ax.lines[0].get_xdata()[0] == pytest.approx(good.significance.statistic)
    assert not plots.significance(short).axes[0].axison  # nothing to show: a message


def test_round_off_constant_series_is_nan_not_spurious_correlation():
    T = 12
    C = np.column_stack([np.where(np.arange(T) % 2, 0.1 + 0.2, 0.3), np.linspace(0, 1, T)])
    F = np.linspace(0, 1, T)[:, None] ** 2
    R = I.correlation_map(C, F)
    assert np.isnan(R[0, 0])  # 0.1 + 0.2 != 0.3 only by round-off
    assert R[1, 0] == pytest.approx(np.corrcoef(C[:, 1], F[:, 0])[0, 1])


def test_edge_bootstrap_of_identical_edges_is_exact():
    ea = E.edge_arrays(table([0] * 7 + [1] * 4, [2.5] * 7 + [1e-9] * 4, [0.0] * 11))
    below = I.bootstrap_c_star(ea, 0.999, n_boot=50, seed=3)
    at = I.bootstrap_c_star(ea, 1.0, n_boot=50, seed=3)
    assert (below == 0).all() and (at == 1).all()


# ------------------------------------------------------------------------ significance


def geometric_movie(T=12, n=300, seed=0):
    """Edge table with real end points (x0..y1 consistent with length and angle)."""
    rng = np.random.default_rng(seed)
    L = rng.gamma(6, 1 / 6, T * n)
    A = rng.uniform(0, 180, T * n)
    x0, y0 = rng.uniform(0, 100, (2, T * n))
    tab = table(np.repeat(np.arange(T), n), L, A)
    tab["x0"], tab["y0"] = x0, y0
    tab["x1"] = x0 + L * np.cos(np.radians(A))
    tab["y1"] = y0 + L * np.sin(np.radians(A))
    return tab


def test_infer_reports_p_value_and_verdict():
    tab, _ = synthetic_movie(T=40)
    res = I.infer(tab, n_boot=0, n_surrogates=199)
    assert res.p_value == pytest.approx(1 / 200)
    assert res.params["detrend"] == "diff" and res.significance.detrend == "diff"
    # without detrending the test's statistic is the movie's own R_max (the same map)
    raw = I.infer(tab, n_boot=0, n_surrogates=199, detrend="none")
    assert raw.significance.statistic == pytest.approx(raw.r_max, abs=1e-12)
    assert (raw.l_grid[raw.significance.l_index], raw.omega_grid[raw.significance.omega_index]) \
        == (raw.l_star, raw.omega_star)
    assert res.verdict.startswith("stress signal (p ≤ 0.005")
    d = res.to_dict()
    assert d["p_value"] == pytest.approx(1 / 200) and d["verdict"] == res.verdict
    assert d["significance"]["detrend"] == I.DEFAULT_DETREND
    json.dumps(d, allow_nan=False)
    # no signal: independent frames of random edges
    rng = np.random.default_rng(5)
    noise = table(np.repeat(np.arange(30), 200), rng.gamma(5, 0.2, 6000),
                  rng.uniform(0, 180, 6000))
    r0 = I.infer(noise, n_boot=0, n_surrogates=199)
    # 30 frames cannot show a correlation of frame-to-frame changes below ~0.8: not "no signal"
    assert r0.p_value > 0.05 and r0.verdict.startswith("inconclusive: too short to detect R < ")
    # the test is skipped on request
    assert np.isnan(I.infer(tab, n_boot=0, n_surrogates=0).p_value)


def test_short_movie_gets_nan_p_value_and_a_warning_not_an_exception():
    for k in ([5, 9, 14, 20, 11], [5, 9], [5]):
        res = I.infer(two_population_movie(k), n_boot=20)
        assert np.isnan(res.p_value)
        assert any("too short to test" in w for w in res.warnings) or len(k) < 3
        assert "too short" in res.verdict


def test_sample_data_is_significant():
    from pathlib import Path

    from tissuestress import io
    from tissuestress.junctions import graph
    movie = io.read_frames(Path(__file__).resolve().parents[1] / "sample_data")
    res = I.infer(graph.edge_table(movie), n_boot=0)
    assert res.p_value < 0.01


# ------------------------------------------------------------------------ intervals


def test_bias_corrected_interval_undoes_a_known_bias():
    # replicates ~ N(θ̂ + b, s²): BC gives θ̂ - b ± 1.96 s; the percentile interval θ̂ + b ± 1.96 s
    rng = np.random.default_rng(0)
    est, b, s = 1.0, 0.1, 0.2
    boot = est + b + s * rng.standard_normal(200_000)
    lo, hi = I.interval(boot, est, 0.95, "bc")
    assert lo == pytest.approx(est - b - 1.96 * s, abs=0.01)
    assert hi == pytest.approx(est - b + 1.96 * s, abs=0.01)
    lo, hi = I.interval(boot, est, 0.95, "percentile")
    assert lo == pytest.approx(est + b - 1.96 * s, abs=0.01)
    lo, hi = I.interval(boot, est, 0.95, "basic")  # reflection: the same as BC here
    assert lo == pytest.approx(est - b - 1.96 * s, abs=0.01)
    assert hi == pytest.approx(est - b + 1.96 * s, abs=0.01)
    # on the Fisher scale a correlation's basic interval stays inside (-1, 1)
    r = np.tanh(np.arctanh(0.95) + 0.2 + 0.3 * rng.standard_normal(100_000))
    lo, hi = I.interval(r, 0.95, 0.95, "basic", transform="fisher")
    assert -1 < lo < hi < 1
    assert np.arctanh(lo) == pytest.approx(np.arctanh(0.95) - 0.2 - 1.96 * 0.3, abs=0.01)
    # unbiased, symmetric replicates and no acceleration: all three coincide
    sym = est + s * rng.standard_normal(200_000)
    p = I.interval(sym, est, 0.9, "percentile")
    np.testing.assert_allclose(I.interval(sym, est, 0.9, "bc"), p, atol=0.005)
    np.testing.assert_allclose(I.interval(sym, est, 0.9, "bca", np.zeros(10)), p, atol=0.005)
    assert np.isnan(I.interval([np.nan], 0.0)).all()


def test_bca_matches_scipy_bootstrap_for_a_skewed_mean():
    from scipy.stats import bootstrap
    rng = np.random.default_rng(1)
    x = rng.exponential(1.0, 40)
    B = 40_000
    boot = x[rng.integers(0, x.size, (B, x.size))].mean(1)
    jack = (x.sum() - x) / (x.size - 1)
    mine = I.interval(boot, x.mean(), 0.95, "bca", jack)
    ref = bootstrap((x,), np.mean, n_resamples=B, method="BCa", confidence_level=0.95,
                    random_state=2).confidence_interval
    assert mine[0] == pytest.approx(ref.low, abs=0.02)
    assert mine[1] == pytest.approx(ref.high, abs=0.03)
    # skewed to the right: BCa moves both ends up relative to the percentile interval
    pct = I.interval(boot, x.mean(), 0.95, "percentile")
    assert mine[0] > pct[0] and mine[1] > pct[1]


def test_jackknife_maps_equal_leave_one_out(rng):
    C = rng.random((9, 5))
    F = rng.random((9, 4)) + 0.5 * C[:, :4]
    il, iw, r = I.jackknife_maps(C, F)
    for t in range(9):
        keep = np.arange(9) != t
        R = np.corrcoef(C[keep].T, F[keep].T)[:5, 5:]
        k = np.unravel_index(np.nanargmax(R), R.shape)
        assert (il[t], iw[t]) == k and r[t] == pytest.approx(R[k], abs=1e-10)


# ------------------------------------------------------------------------ degenerate maxima


def test_degenerate_maxima_are_named():
    # no signal at all: the maximum is pure search, its interval spans the grid
    rng = np.random.default_rng(3)
    T, n = 12, 40
    noise = table(np.repeat(np.arange(T), n), rng.gamma(5, 0.2, T * n),
                  rng.uniform(0, 180, T * n))
    res = I.infer(noise, n_boot=100, n_surrogates=99)
    msgs = " | ".join(res.warnings)
    assert "not determined" in msgs
    # a grid that stops below the plateau: l* is on the edge of the grid
    tab, _ = synthetic_movie(T=30)
    res = I.infer(tab, n_boot=0, n_surrogates=0, l_grid=np.linspace(0.05, 0.25, 21))
    assert any("degenerate maximum: l* = 0.25 is the largest" in w for w in res.warnings)
    # l* below the shortest edge in most frames: C* = 0 there
    k = [0, 0, 0, 0, 0, 0, 5, 9, 14, 20]
    res = I.infer(two_population_movie(k), n_boot=0, n_surrogates=0)
    assert any("C(l*) is 0 or 1 in 6 of 10 frames" in w for w in res.warnings)
    # an ω grid that stops short of the signal at 135°; the full circle has no edge
    res = I.infer(tab, n_boot=0, n_surrogates=0, omega_grid=np.arange(90, 121, 1.0))
    assert res.omega_star == 120 and any("ω* = 120° is on the edge" in w for w in res.warnings)
    res = I.infer(tab, n_boot=0, n_surrogates=0)
    assert not any("ω grid" in w or "degenerate" in w for w in res.warnings)


def test_estimate_outside_its_interval_is_named():
    # every frame resample of this movie has a larger maximum than the movie itself
    rng = np.random.default_rng(4)
    T, n = 10, 30
    noise = table(np.repeat(np.arange(T), n), rng.gamma(5, 0.2, T * n),
                  rng.uniform(0, 180, T * n))
    res = I.infer(noise, n_boot=200, n_surrogates=0, interval_method="percentile")
    lo, hi = res.r_max_interval
    inside = lo <= res.r_max <= hi
    assert inside != any("R_max" in w and "its own interval" in w for w in res.warnings)
    assert not inside  # the percentile interval of a maximum misses it here


# ------------------------------------------------------------------------ distorting input


def test_duplicated_rows_are_dropped_and_named():
    tab = geometric_movie()
    ref = I.infer(tab, n_boot=50, n_surrogates=0)
    dup = pd.concat([tab, tab.iloc[::3]], ignore_index=True)
    res = I.infer(dup, n_boot=50, n_surrogates=0)
    assert any("duplicated row" in w for w in res.warnings)
    np.testing.assert_allclose(res.c_star_interval, ref.c_star_interval)
    assert res.l_star == ref.l_star and res.r_max == ref.r_max
    # rows without geometry (x0 == x1, y0 == y1) are never called duplicates
    k = [5, 9, 14, 20, 11, 7, 25, 16]
    res = I.infer(two_population_movie(k), n_boot=0, n_surrogates=0)
    assert not any("duplicated" in w for w in res.warnings)


# a length near the float maximum overflows the median and the length cut: no RuntimeWarning
@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_one_absurd_length_does_not_move_the_estimate():
    tab, _ = synthetic_movie(T=30)
    ref = I.infer(tab, n_boot=0, n_surrogates=0)
    bad = tab.copy()
    bad.loc[bad.index[5], "length"] = 1e6
    res = I.infer(bad, n_boot=0, n_surrogates=0)
    assert any("longer than 20 x" in w and "1e+06" in w for w in res.warnings)
    assert res.l_star == ref.l_star and res.r_max == pytest.approx(ref.r_max, abs=0.01)
    assert res.frames["n_edges"].iloc[0] == ref.frames["n_edges"].iloc[0] - 1
    # lengths whose sum overflows: the frame's mean is infinite, the frame is excluded
    huge = tab.copy()
    huge.loc[huge["frame"] == 3, "length"] = 1e308
    res = I.infer(huge, n_boot=0, n_surrogates=0)
    assert any("not finite" in w for w in res.warnings)
    assert not res.frames.set_index("frame").loc[3, "used"]
    with pytest.raises(ValueError, match="max_length_ratio"):
        I.infer(tab, max_length_ratio=1.0)


def test_new_parameters_are_validated():
    tab = two_population_movie([5, 9, 14])
    for kw, msg in [({"n_surrogates": -1}, "n_surrogates"), ({"detrend": "x"}, "detrend"),
                    ({"surrogate": "x"}, "surrogate"), ({"interval_method": "x"}, "interval")]:
        with pytest.raises(ValueError, match=msg):
            I.infer(tab, **kw)


def test_infer_names_a_bad_test_option_as_the_test_does():
    """infer checks detrend / surrogate up front, with the significance test's own message."""
    from tissuestress.stress import significance as S

    tab = two_population_movie([5, 9, 14])
    x = np.random.default_rng(0).random((10, 2))
    for kw in ({"detrend": "loess"}, {"surrogate": "bootstrap"}):
        with pytest.raises(ValueError) as ref:
            S.max_correlation_test(x, x, **kw)
        with pytest.raises(ValueError) as got:
            I.infer(tab, n_surrogates=0, **kw)  # even when the test is skipped
        assert str(got.value) == str(ref.value)
        assert repr(next(iter(kw.values()))) in str(got.value)


def test_default_intervals_are_percentile_for_the_location_and_basic_for_r_max():
    tab, _ = synthetic_movie(T=25, E_per=200)
    res = I.infer(tab, n_boot=80, seed=5, n_surrogates=0)
    assert res.params["interval_method"] == "auto"
    # the same resamples, by hand
    il, iw, rb = I.boot_frame_maps(res.cumulative, res.orientation, 80,
                                    np.random.default_rng(5))
    lb = res.l_grid[il]
    assert res.l_star_interval == pytest.approx((np.quantile(lb, 0.025), np.quantile(lb, 0.975)))
    z, z0 = np.arctanh(np.minimum(rb, 1 - 1e-12)), np.arctanh(res.r_max)
    lo, hi = np.tanh(2 * z0 - np.quantile(z, 0.975)), np.tanh(2 * z0 - np.quantile(z, 0.025))
    assert res.r_max_interval == pytest.approx((lo, hi))
    # the resamples' maxima sit above the movie's: the basic interval is moved down
    assert np.median(rb) > res.r_max and hi < np.quantile(rb, 0.975)
