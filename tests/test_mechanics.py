"""Tests for tissuestress.sim.mechanics: synthetic run tables with known answers, one tiny real run."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tissuestress.sim import mechanics as mech
from tissuestress.sim import reproduction, rigidity
from tissuestress.theory import sgr


def _run(run_id, p0, gamma, sigma, *, sigma_e=None, energy=None, n_t1=None, G=None, n=100):
    k = len(gamma)
    return pd.DataFrame({
        "run_id": run_id, "p0": p0, "seed": 0, "n_cells": n,
        "step": np.arange(k), "gamma": np.asarray(gamma, float),
        "sigma_xy": np.asarray(sigma, float),
        "sigma_e_xy": np.asarray(sigma if sigma_e is None else sigma_e, float),
        "energy": np.zeros(k) if energy is None else np.asarray(energy, float),
        "n_t1": np.zeros(k, int) if n_t1 is None else np.asarray(n_t1, int),
        "G": np.full(k, np.nan) if G is None else np.asarray(G, float),
    })


# ----------------------------------------------------------------- start-up modulus


def test_initial_slope_stops_at_the_first_t1():
    g = np.arange(0, 0.05, 2e-3)
    s = 0.3 * g + 0.01
    s[6:] -= 0.5  # a big drop at step 6 (with a T1) must not enter the fit
    t1 = np.zeros(g.size, int)
    t1[6] = 3
    assert mech.initial_slope(g, s, t1, gamma_fit=0.02) == pytest.approx(0.3, rel=1e-10)
    # without n_t1 the drop (inside the window) spoils the slope
    assert abs(mech.initial_slope(g, s, None, gamma_fit=0.02) - 0.3) > 0.1
    # a T1 in the very first step leaves one state: no slope
    t1[:] = 0
    t1[1] = 1
    assert np.isnan(mech.initial_slope(g, s, t1))
    with pytest.raises(ValueError, match="gamma_fit"):
        mech.initial_slope(g, s, gamma_fit=0)
    with pytest.raises(ValueError, match="length"):
        mech.initial_slope(g, s[:-1])


def test_start_up_modulus_means_and_rigid_fraction():
    runs = pd.DataFrame({"run_id": ["a", "b", "c", "d"], "p0": [3.7, 3.7, 3.9, 3.9],
                         "G0": [0.2, 0.4, 3e-11, 0.01]})
    g = np.arange(0, 0.03, 2e-3)
    steps = pd.concat([_run("a", 3.7, g, 0.1 * g, sigma_e=0.2 * g),
                       _run("b", 3.7, g, 0.3 * g, sigma_e=0.4 * g),
                       _run("c", 3.9, g, 0 * g), _run("d", 3.9, g, 0.01 * g)])
    t = mech.start_up_modulus(runs, steps)
    assert t.loc[3.7, "G0_mean"] == pytest.approx(0.3)
    assert t.loc[3.7, "G0_sem"] == pytest.approx(np.std([0.2, 0.4], ddof=1) / np.sqrt(2))
    assert t.loc[3.7, "solid_fraction_0"] == 1.0 and t.loc[3.9, "solid_fraction_0"] == 0.5
    assert t.loc[3.7, "slope_e_mean"] == pytest.approx(0.3)
    assert t.loc[3.7, "slope_t_mean"] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="G0"):
        mech.start_up_modulus(runs.drop(columns="G0"))


# ----------------------------------------------------------------- yield stress


def test_yield_stress_averages_the_steady_window_per_run_then_over_runs():
    g = np.round(np.arange(0, 2.0001, 0.01), 10)
    # start-up values (gamma < 1) are huge: they must be excluded
    s1 = np.where(g < 1, 100.0, 0.2 + 0.05 * np.sin(2 * np.pi * 4 * g))
    s2 = np.where(g < 1, 100.0, 0.4)
    steps = pd.concat([_run("a", 3.8, g, s1, sigma_e=2 * s1), _run("b", 3.8, g, s2,
                                                                    sigma_e=2 * s2)])
    t = mech.yield_stress(steps, gamma_ss=1.0)
    m1 = s1[g >= 1].mean()
    assert t.loc[3.8, "sigma_yield"] == pytest.approx((m1 + 0.4) / 2, rel=1e-12)
    assert t.loc[3.8, "sigma_e_yield"] == pytest.approx(m1 + 0.4, rel=1e-12)
    assert t.loc[3.8, "sigma_yield_sem"] == pytest.approx(abs(m1 - 0.4) / 2, rel=1e-9)
    assert t.loc[3.8, "n_runs"] == 2 and t.loc[3.8, "n_states"] == 2 * 101
    with pytest.raises(ValueError, match="gamma_ss"):
        mech.yield_stress(steps, gamma_ss=5.0)
    with pytest.raises(ValueError, match="empty"):
        mech.yield_stress(steps.iloc[:0])
    with pytest.raises(ValueError, match="lacks"):
        mech.yield_stress(steps.drop(columns="sigma_e_xy"))


# ----------------------------------------------------------------- solid fraction, p.d.f.(G)


def _bimodal(rng, n_fluid, n_solid):
    fluid = rng.normal(0, 3e-11, n_fluid)  # the numerical floor, either sign
    solid = 10 ** rng.uniform(-2.5, -0.5, n_solid)
    return fluid, solid


def test_threshold_lies_between_the_peaks(rng):
    fluid, solid = _bimodal(rng, 300, 200)
    thr, rule = rigidity.modulus_threshold(np.concatenate([fluid, solid, [np.nan]]))
    assert rule == "otsu"
    assert np.abs(fluid).max() < thr < solid.min()
    # only solid states: no floor peak, the fixed threshold
    assert rigidity.modulus_threshold(solid) == (rigidity.FIXED_THRESHOLD, "fixed")
    assert rigidity.modulus_threshold(fluid) == (rigidity.FIXED_THRESHOLD, "fixed")


def test_solid_fraction_known_answer(rng):
    g = np.round(np.arange(0, 2.0001, 0.1), 10)  # 21 states, 11 with gamma >= 1
    fluid, solid = _bimodal(rng, 40, 40)
    G_a = np.full(g.size, np.nan)
    G_a[g >= 1] = np.r_[solid[:8], fluid[:3]]  # 8 / 11 solid
    G_b = np.full(g.size, np.nan)
    G_b[g >= 1] = np.r_[solid[8:10], fluid[3:11], -0.5]  # 2 / 11 solid, one unstable
    G_b[0] = 1.0  # before the window: ignored
    steps = pd.concat([_run("a", 3.9, g, g, G=G_a), _run("b", 3.9, g, g, G=G_b),
                       _run("c", 3.7, g, g, G=np.where(g >= 1, 0.1, np.nan))])
    t = mech.solid_fraction(steps, gamma_ss=1.0)
    assert t.loc[3.9, "rho_solid"] == pytest.approx(10 / 22)
    assert t.loc[3.9, "rho_solid_sem"] == pytest.approx(
        np.std([8 / 11, 2 / 11], ddof=1) / np.sqrt(2))
    assert t.loc[3.9, "n_unstable"] == 1 and t.loc[3.9, "n_states"] == 22
    assert t.loc[3.7, "rho_solid"] == 1.0
    assert t["rule"].iloc[0] == "otsu"
    # a given threshold is used as given
    assert mech.solid_fraction(steps, threshold=0.5).loc[3.7, "rho_solid"] == 0.0
    with pytest.raises(ValueError, match="modulus"):
        mech.solid_fraction(steps.assign(G=np.nan))


def test_modulus_pdf_is_normalised_and_bimodal(rng):
    g = np.arange(400) * 0.01
    fluid, solid = _bimodal(rng, 200, 200)
    G = np.r_[fluid, solid]
    pdf = mech.modulus_pdf(_run("a", 3.9, g, g, G=G), gamma_ss=0.0)
    w = pdf["log10_G_hi"] - pdf["log10_G_lo"]
    assert np.sum(pdf["density"] * w) == pytest.approx(1.0)
    assert pdf["count"].sum() == 400
    lo = pdf[pdf["log10_G_hi"] <= -9]["count"].sum()
    hi = pdf[pdf["log10_G_lo"] >= -3]["count"].sum()
    assert lo == 200 and hi == 200  # two peaks, nothing in between
    with pytest.raises(ValueError, match="increasing"):
        mech.modulus_pdf(_run("a", 3.9, g, g, G=G), bins=[1.0, 0.0])


# ----------------------------------------------------------------- avalanches and chi


def _sawtooth():
    """Stress rises by 0.01 per step and drops at steps 10, 20, 30 (sizes 2, 5, 0)."""
    n = 41
    g = np.arange(n) * 0.05
    s = np.zeros(n)
    e = np.zeros(n)
    t1 = np.zeros(n, int)
    for i in range(1, n):
        s[i] = s[i - 1] + 0.01
        e[i] = e[i - 1] + 0.5
    drops = {10: (0.05, 2, 3.0), 20: (0.04, 5, 1.0), 30: (0.03, 0, 0.7)}
    for i, (ds, size, de) in drops.items():
        s[i:] -= 0.01 + ds  # state i is below state i-1 by ds
        e[i:] -= 0.5 + de
        t1[i] = size
    return g, s, e, t1


def test_avalanche_events_and_chi_ratio_known_answer():
    g, s, e, t1 = _sawtooth()
    G = np.where(np.arange(g.size) % 2 == 0, 0.1, 1e-12)  # even states solid
    steps = _run("a", 3.8, g, s, energy=e + 100.0, n_t1=t1, G=G, n=50)
    ev = mech.avalanche_events(steps, threshold=1e-6)
    assert ev["step_before"].tolist() == [9, 19, 29]
    np.testing.assert_allclose(ev["drop"], [0.05, 0.04, 0.03])
    assert ev["size"].tolist() == [2, 5, 0]
    np.testing.assert_allclose(ev["energy_drop"], [3.0, 1.0, 0.7])
    assert ev["type"].tolist() == ["I", "I", "I"]  # the pre-yield states are odd: fluid
    # steady window gamma >= 0.9: events before states 19 and 29 (the size-0 one excluded)
    chi = mech.chi_ratio(steps, gamma_ss=0.9, threshold=1e-6)
    st = steps[(steps["gamma"] >= 0.9 - 1e-12) & (np.arange(g.size) % 2 == 0)]
    e_solid = np.mean(st["energy"] / 50)
    assert chi.loc[3.8, "n_events"] == 1
    assert chi.loc[3.8, "mean_dE"] == pytest.approx(1.0)
    assert chi.loc[3.8, "mean_E_solid"] == pytest.approx(e_solid)
    assert chi.loc[3.8, "ratio"] == pytest.approx(1.0 / e_solid)
    # no solid state: ratio undefined
    fl = mech.chi_ratio(steps.assign(G=1e-12), gamma_ss=0.9, threshold=1e-6)
    assert np.isnan(fl.loc[3.8, "ratio"]) and fl.loc[3.8, "n_solid_states"] == 0
    with pytest.raises(ValueError, match="stress"):
        mech.avalanche_events(steps, stress="sigma_yy")


def test_size_exponent_fits_type_ii_only():
    from tissuestress.theory import powerlaw

    rng = np.random.default_rng(7)
    aval = powerlaw.sample(1.4, 1, 3000, s_c=80, rng=rng)  # type II: power law with cutoff
    fluid = rng.integers(1, 4, 3000)  # type I: small, not a power law
    ev = pd.DataFrame({"size": pd.array(np.r_[aval, fluid, 0, 0], dtype="Int64"),
                       "type": ["II"] * 3000 + ["I"] * 3000 + ["II", np.nan]})
    fit = mech.size_exponent(ev, x_min=1)
    assert fit.n == 3000 and fit.model == "cutoff"
    assert fit.tau_interval[0] <= 1.4 <= fit.tau_interval[1]
    pooled = mech.size_exponent(ev, types=None, x_min=1)
    assert pooled.n == 6000 and pooled.tau > fit.tau_interval[1]  # type I biases tau up
    tiny = pd.DataFrame({"size": pd.array([1, 1, 0], dtype="Int64"), "type": ["II"] * 3})
    assert mech.size_exponent(tiny) is None
    with pytest.raises(ValueError, match="types"):
        mech.size_exponent(ev, types=("III",))


# ----------------------------------------------------------------- transition points, SGR


def test_crossing_linear_interpolation():
    x = [3.7, 3.8, 3.9, 4.0]
    assert mech.crossing(x, [1.0, 1.0, 0.0, 0.0], 0.5) == pytest.approx(3.85)
    assert mech.crossing(x[::-1], [0.0, 0.0, 1.0, 1.0], 0.5) == pytest.approx(3.85)  # unsorted
    assert np.isnan(mech.crossing(x, [1.0, 1.0, 1.0, 1.0], 0.5))
    # NaN points are dropped: the line joins (3.7, 0.3) and (3.9, 0.1)
    assert mech.crossing(x, [0.3, np.nan, 0.1, 0.0], 0.2) == pytest.approx(3.8)


def test_sgr_fit_recovers_scale_and_elastic_constant():
    ratio = np.array([2.0, 2.5, 3.0, 4.0, 6.0, 9.0])
    rho = np.array([1.0, 1.0, 1.0, 0.9, 0.5, 0.1])
    c_true, k_true = 0.1, 0.05
    sig = sgr.predicted_yield_stress(c_true * ratio, rho, k_true)
    fit = mech.sgr_fit(ratio, rho, sig, scales=np.linspace(0.05, 0.2, 151))
    assert fit["c"] == pytest.approx(c_true, abs=1e-3)
    assert fit["k"] == pytest.approx(k_true, rel=0.05)
    np.testing.assert_allclose(fit["predicted"], sig, atol=0.05 * sig.max())
    # NaN points are skipped, not fitted
    fit2 = mech.sgr_fit(np.r_[ratio, np.nan], np.r_[rho, 0.0], np.r_[sig, 0.0],
                        scales=np.linspace(0.05, 0.2, 151))
    assert not fit2["used"][-1] and np.isnan(fit2["chi"][-1])
    with pytest.raises(ValueError, match="two"):
        mech.sgr_fit([1.0], [1.0], [0.1])


# ----------------------------------------------------------------- one tiny real run


def test_energy_stress_start_up_slope_equals_born_huang_G(tmp_path):
    """Born-Huang G is d sigma^E / d gamma: the start-up slope of a solid state matches G0."""
    from tissuestress.sim import sweep

    grid = {"p0": 3.70, "seed": 1, "n_cells": 36, "gamma_max": 0.01, "dgamma": 1e-3}
    sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    runs, steps = sweep.load_sweep(tmp_path)
    t = mech.start_up_modulus(runs, steps, gamma_fit=0.004)
    g0 = t.loc[3.70, "G0_mean"]
    assert g0 > 0.05  # solid
    assert t.loc[3.70, "slope_e_mean"] == pytest.approx(g0, rel=0.05)
    # the tension stress is not the work-conjugate stress: its slope differs
    assert abs(t.loc[3.70, "slope_t_mean"] - g0) > 0.1 * g0


def test_stress_inference_matches_a_direct_pearson_computation(tmp_path):
    """R_{sigma,C(l)} of a stored run equals corrcoef(sigma, C(l)) built by hand from sim.edges."""
    from tissuestress import sim
    from tissuestress.sim import sweep

    grid = {"p0": 3.75, "seed": 2, "n_cells": 36, "gamma_max": 0.06, "positions_every": 3}
    sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    runs, _ = sweep.load_sweep(tmp_path)
    l_grid = np.array([0.3, 0.5, 0.61, 0.8])
    per_run, curves = reproduction.stress_inference(tmp_path, runs, l_grid=l_grid)
    assert set(per_run["stress"]) == {"sigma_xy", "sigma_e_xy"}
    run = sim.load_run(tmp_path / runs["run_id"].iloc[0])
    C = []
    for state in run.states():
        e = sim.edges(state)
        ln = e["length"].to_numpy() / e["length"].mean()
        C.append([np.mean(ln <= lv) for lv in l_grid])
    C = np.array(C)
    sig = run.steps.set_index("step").loc[run.position_steps, "sigma_xy"].to_numpy()
    direct = [np.corrcoef(sig, C[:, j])[0, 1] for j in range(l_grid.size)]
    np.testing.assert_allclose(curves[(3.75, "sigma_xy")]["r_sigma_c"][0], direct, atol=1e-10)
    assert per_run["n_frames"].iloc[0] == 11


def test_paper_comparison_table():
    t = mech.paper_comparison(p0_star=3.85, tau=1.5)
    assert "Results" in t.loc["tau", "where"]
    assert t.loc["p0_star", "difference"] == pytest.approx(0.04)
    assert t.loc["tau", "relative"] == pytest.approx((1.5 - 1.36) / 1.36)
    assert np.isnan(t.loc["k", "ours"]) and t.loc["k", "paper"] == 0.0386
    with pytest.raises(ValueError, match="unknown"):
        mech.paper_comparison(p_star=3.8)


def test_otsu_threshold_on_bimodal_moduli(rng):
    fluid = rng.normal(0, 1e-12, 700)  # numerical floor, either sign
    solid = 10 ** rng.normal(-2, 0.5, 300)
    g = rng.permutation(np.concatenate([fluid, solid]))
    thr = rigidity.otsu_threshold(g)
    assert 1e-9 < thr < 1e-4
    assert np.mean(g > thr) == pytest.approx(0.3)
    assert rigidity.modulus_threshold(g) == (thr, "otsu")
    # two point masses: the threshold is the geometric middle of the gap
    assert rigidity.otsu_threshold([1e-12] * 5 + [1e-2] * 3) == pytest.approx(1e-7)
    # unimodal (all solid, or all equal): the fallback threshold, so rho_solid = 1
    solid_only = 10 ** rng.normal(-1, 0.3, 500)
    assert rigidity.otsu_threshold(solid_only) == rigidity.FIXED_THRESHOLD
    assert rigidity.modulus_threshold(solid_only) == (rigidity.FIXED_THRESHOLD, "fixed")
    assert rigidity.otsu_threshold([1e-3, 1e-3], fallback=1e-5) == 1e-5
    with pytest.raises(ValueError, match="two"):
        rigidity.otsu_threshold([np.nan, 1.0])


# ----------------------------------------------------------------- recorded states, avalanches


def test_pre_yield_moduli_equal_the_inline_modulus_and_structure_matches_edges(tmp_path):
    """G recomputed from the stored centres = the shear run's own G at those states; C(l) and
    theta of the structure cache = edges.cumulative_length / instability_exponent by hand."""
    from tissuestress import sim
    from tissuestress.junctions import edges
    from tissuestress.sim import sweep

    grid = {"p0": 3.72, "seed": 1, "n_cells": 25, "gamma_max": 1.0, "dgamma": 1e-2,
            "modulus_every": 1, "positions_every": 1}
    sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    runs, steps = sweep.load_sweep(tmp_path)
    filled = reproduction.pre_yield_moduli(tmp_path, runs, steps)
    pre = filled[np.isfinite(filled["G_pre_yield"])]
    assert len(pre) >= 1  # the run yields at least once
    np.testing.assert_allclose(pre["G_pre_yield"], pre["G"], rtol=1e-10, atol=1e-13)
    again = reproduction.pre_yield_moduli(tmp_path, runs, steps)  # from the cache
    np.testing.assert_array_equal(again["G_pre_yield"].to_numpy(), filled["G_pre_yield"])
    rid = runs["run_id"].iloc[0]
    st = reproduction.state_structure(tmp_path, runs)
    run = sim.load_run(tmp_path / rid)
    k = 7
    table = sim.edges(run.states()[k])
    np.testing.assert_allclose(st[rid]["c"][k], edges.cumulative_length(table, st["l_grid"])[0],
                               atol=1e-7)
    assert st[rid]["theta"][k] == pytest.approx(
        edges.instability_exponent(table["length"], (0.05, 0.5), n_boot=0)[0])
    # the event types use the pre-yield moduli
    ev = mech.avalanche_events(filled, threshold=rigidity.FIXED_THRESHOLD)
    assert ev["type"].notna().all()
    fc = mech.failure_c_star(ev, st, 0.61)
    j = int(np.argmin(np.abs(st["l_grid"] - 0.61)))
    np.testing.assert_allclose(fc["c_star"], st[rid]["c"][fc["step"].to_numpy(), j])


def _events(rng, runs=6, per=40):
    rows = []
    for r in range(runs):
        for p0 in (3.7, 3.9):
            size = rng.integers(1, 30, per)
            rows.append(pd.DataFrame({
                "run_id": f"r{r}_{p0}", "p0": p0, "gamma_before": rng.uniform(0, 2, per),
                "step_before": np.arange(per), "size": pd.array(size, dtype="Int64"),
                "drop": 0.01 * size, "type": np.where(np.arange(per) % 4 == 0, "I", "II")}))
    return pd.concat(rows, ignore_index=True)


def test_avalanche_statistics_known_means_and_run_bootstrap(rng):
    ev = _events(rng)
    tab = mech.avalanche_statistics(ev, gamma_ss=1.0, n_boot=200)
    for p0 in (3.7, 3.9):
        e = ev[(ev["p0"] == p0) & (ev["gamma_before"] >= 1.0)]
        s = e["size"].to_numpy(float)
        assert tab.loc[p0, "S_mean"] == pytest.approx(s.mean())
        assert tab.loc[p0, "drop_mean"] == pytest.approx(e["drop"].mean())
        assert tab.loc[p0, "S_s_mean"] == pytest.approx(s[e["type"] == "II"].mean())
        assert tab.loc[p0, "n_type_I"] + tab.loc[p0, "n_type_II"] == len(e)
        assert tab.loc[p0, "S_lo"] < tab.loc[p0, "S_mean"] < tab.loc[p0, "S_hi"]
    again = mech.avalanche_statistics(ev, gamma_ss=1.0, n_boot=200)
    pd.testing.assert_frame_equal(tab, again)  # seeded


def test_theta_statistics_counts_states_and_yields():
    # one run, 10 states: theta = 0..9; the states 2, 5, 8 are followed by events of size 4, 0, 6
    structure = {"l_grid": np.array([0.5]),
                 "r0": {"step": np.arange(10), "gamma": np.linspace(1, 2, 10),
                        "c": np.zeros((10, 1), np.float32), "theta": np.arange(10.0)}}
    ev = pd.DataFrame({"run_id": "r0", "step_before": [2, 5, 8],
                       "size": pd.array([4, 0, 6], dtype="Int64")})
    tab = mech.theta_statistics(None, ev, structure, gamma_ss=1.0, bins=[0, 5, 10])
    assert tab["n_states"].tolist() == [5, 5]
    assert tab["n_yield"].tolist() == [1, 1]  # the size-0 drop is not a yield
    assert tab["S_mean"].tolist() == [4.0, 6.0]
    assert tab["p_yield"].tolist() == [0.2, 0.2]


def test_calibration_by_p0_recovers_a_known_exponential():
    # sigma = 0.1 exp(3 C*) exactly in three runs: alpha = 3, MSE = 0
    rng = np.random.default_rng(4)
    structure, parts = {"l_grid": np.array([0.61])}, []
    for r in range(3):
        c = rng.uniform(0.1, 0.4, 50)
        structure[f"r{r}"] = {"step": np.arange(50), "gamma": np.linspace(0, 1, 50),
                              "c": c[:, None].astype(np.float32), "theta": np.zeros(50)}
        parts.append(_run(f"r{r}", 3.7, np.linspace(0, 1, 50),
                          0.1 * np.exp(3 * c.astype(np.float32).astype(float))))
    tab = mech.calibration_by_p0(pd.concat(parts), structure, 0.61, every=1, n_boot=10)
    assert tab.loc[3.7, "alpha"] == pytest.approx(3.0, abs=1e-4)
    assert tab.loc[3.7, "mse_exp"] < 1e-12
    assert tab.loc[3.7, "mse_pow"] > tab.loc[3.7, "mse_exp"]
    assert tab.loc[3.7, "n_runs"] == 3
