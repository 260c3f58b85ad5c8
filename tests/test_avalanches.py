"""Tests of tissuestress.sim.avalanches on hand-made series and seeded synthetic samples."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tissuestress.sim import avalanches as av
from tissuestress.sim import propagation as pr
from tissuestress.sim import rigidity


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
    f = pr.propagation_field(ev, np.linspace(-2, 2, 9), [0, 10], box=(lx, ly, "gamma_box"))
    k = np.argwhere(f.counts[0] > 0)
    assert len(k) == 1 and f.counts[0][tuple(k[0])] == 2  # both land in the (1.25, 0.75) bin
    one = pr.propagation_field(ev, np.linspace(-2, 2, 9), [0, 10], box=(lx, ly, 0.3))
    assert one.counts[0].max() == 1  # a single tilt puts the second pair elsewhere


def test_scaled_drops():
    d = np.array([0.1, 0.3, 0.2])
    np.testing.assert_allclose(av.scaled_drops(d), d / 0.2)
    assert av.scaled_drops(d).mean() == pytest.approx(1.0)
    with pytest.raises(ValueError):
        av.scaled_drops([0.1, 0.0])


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
def test_types_with_missing_moduli_and_zero_t1_drops():
    gamma = np.arange(5) * 1e-3
    sigma = np.array([0.0, 0.2, 0.1, 0.3, 0.1])
    G = np.array([1.0, np.nan, 1.0, 1e-13, 1.0])
    ev = av.find_avalanches(gamma, sigma, n_t1=[0, 0, 0, 0, 0], G=G)
    assert ev["step_before"].tolist() == [1, 3]
    assert pd.isna(ev["type"][0]) and ev["type"][1] == "I"
    assert ev["size"].tolist() == [0, 0]  # a drop without T1s is kept, with S = 0
    # the default threshold is the package's one rule (mechanics.modulus_threshold)
    auto = av.find_avalanches(gamma, sigma, G=G)
    assert pd.isna(auto["type"][0]) and auto["type"][1] == "I"
    # a solid G just above the fixed threshold and a fluid one below: only the rule decides
    thr = rigidity.FIXED_THRESHOLD
    ev = av.find_avalanches(gamma, sigma, G=[1.0, 2 * thr, 1.0, thr / 2, 1.0])
    assert ev["type"].tolist() == ["II", "I"]


def test_p_large_handles_empty_bins():
    tab = av.p_large_given_cstar([0.1, 0.15, 0.9], [30, 1, 30], bins=[0, 0.5, 0.6, 1.0])
    assert tab["n"].tolist() == [2, 0, 1]
    assert tab["p"][0] == 0.5 and np.isnan(tab["p"][1]) and tab["p"][2] == 1.0
