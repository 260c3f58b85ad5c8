"""Tests of tissuestress.junctions.edges: C(l), F(ω) (with the 0°/180° wrap), polar histograms, θ."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from tests._helpers import table
from tissuestress.junctions import edges as E


def random_table(rng, T=7, E_max=40):
    frames, L, A = [], [], []
    for t in range(T):
        n = int(rng.integers(1, E_max))
        frames += [t * 3 + 1] * n  # non-contiguous frame ids
        L += list(rng.gamma(3.0, 1.0, n))
        A += list(rng.uniform(0, 180, n))
    return table(frames, L, A)


# ------------------------------------------------------------- brute-force references


def ref_cumulative(tab, grid):
    out = []
    for _, g in tab[tab.interior].groupby("frame"):
        l = g.length.to_numpy() / g.length.mean()
        out.append([(l <= x).mean() for x in grid])
    return np.array(out)


def ref_orientation(tab, grid, d):
    out = []
    for _, g in tab[tab.interior].groupby("frame"):
        a = g.angle.to_numpy() % 180
        dist = np.abs((a[:, None] - np.asarray(grid)[None, :] + 90.0) % 180.0 - 90.0)
        out.append((dist <= d).mean(axis=0))
    return np.array(out)


# ------------------------------------------------------------------------ hand-made


def test_cumulative_hand_made_closed_at_grid_values():
    tab = table([0, 0, 0, 0, 1, 1], [1, 2, 3, 2, 1, 1], [0, 0, 0, 0, 0, 0])
    # frame 0: mean 2 -> l = .5, 1, 1.5, 1 ; frame 1: l = 1, 1
    C, frames = E.cumulative_length(tab, [0.25, 0.5, 0.99, 1.0, 1.5, 2.0], return_frames=True)
    np.testing.assert_array_equal(frames, [0, 1])
    np.testing.assert_allclose(C[0], [0, 0.25, 0.25, 0.75, 1, 1])
    np.testing.assert_allclose(C[1], [0, 0, 0, 1, 1, 1])


def test_normalised_lengths_have_unit_mean_per_frame(rng):
    tab = random_table(rng)
    l = E.normalised_lengths(tab)
    means = l.groupby(tab.loc[l.index, "frame"]).mean()
    np.testing.assert_allclose(means.to_numpy(), 1.0, rtol=1e-12)


def test_orientation_wraps_at_0_and_180():
    # edges at 175 and 5 degrees are 10 degrees apart on the 180-periodic circle
    tab = table([0] * 4, [1] * 4, [175.0, 5.0, 90.0, 179.999])
    F = E.orientation_fraction(tab, [0.0, 180.0, 170.0, 10.0, 90.0], delta_omega=10.0)
    np.testing.assert_allclose(F[0], [0.75, 0.75, 0.5, 0.25, 0.25])


def test_orientation_cone_is_closed():
    tab = table([0] * 4, [1] * 4, [28.0, 28.000001, 172.0, 171.999999])
    F = E.orientation_fraction(tab, [10.0], delta_omega=18.0)
    # 28 is at distance 18 (inside, closed); 172 is at distance 18 across 0 (inside)
    assert F[0, 0] == pytest.approx(0.5)


def test_orientation_limits_of_delta():
    tab = table([0] * 3, [1] * 3, [0.0, 60.0, 120.0])
    np.testing.assert_allclose(E.orientation_fraction(tab, [0, 60, 30], delta_omega=0.0)[0],
                               [1 / 3, 1 / 3, 0])
    np.testing.assert_allclose(E.orientation_fraction(tab, [0, 45], delta_omega=90.0)[0], [1, 1])
    with pytest.raises(ValueError, match="delta_omega"):
        E.orientation_fraction(tab, [0], delta_omega=-1)


def test_angle_180_is_0_and_negative_angles_wrap():
    tab = table([0, 0], [1, 1], [180.0, -10.0])
    F = E.orientation_fraction(tab, [0.0, 170.0], delta_omega=0.5)
    np.testing.assert_allclose(F[0], [0.5, 0.5])


@pytest.mark.parametrize("d", [0.0, 5.0, 18.0, 45.0, 89.9])
def test_against_brute_force(rng, d):
    tab = random_table(rng)
    grid = np.concatenate([np.arange(0, 180, 7.0), [179.5, 0.25]])
    np.testing.assert_allclose(E.orientation_fraction(tab, grid, d), ref_orientation(tab, grid, d))
    lg = np.linspace(0.01, 2.5, 37)
    np.testing.assert_allclose(E.cumulative_length(tab, lg), ref_cumulative(tab, lg))


def test_chunked_counts_equal_one_pass(rng, monkeypatch):
    """Counting in chunks smaller than a frame (frames split across chunks) changes nothing."""
    tab = random_table(rng, T=9, E_max=60).sample(frac=1.0, random_state=3)  # frames interleaved
    lg = np.linspace(0.01, 2.5, 23)
    grid = np.arange(0, 180, 11.0)
    C1, F1 = E.cumulative_length(tab, lg), E.orientation_fraction(tab, grid, 12.0)
    monkeypatch.setattr(E, "CHUNK", 7)
    np.testing.assert_array_equal(E.cumulative_length(tab, lg), C1)
    np.testing.assert_array_equal(E.orientation_fraction(tab, grid, 12.0), F1)
    np.testing.assert_allclose(C1, ref_cumulative(tab, lg))


def test_interior_only_and_nan_rows_dropped():
    tab = table([0, 0, 0, 0], [1, 3, np.nan, 100], [0, 90, 10, 45],
                interior=[True, True, True, False])
    with pytest.warns(E.EdgeTableWarning, match="NaN"):
        ea = E.edge_arrays(tab)
    assert ea.n_edges.tolist() == [2]
    assert ea.mean_length.tolist() == [2.0]
    ea_all = E.edge_arrays(tab.dropna(), interior_only=False)
    assert ea_all.n_edges.tolist() == [3]


def test_bad_tables_raise_clear_errors():
    with pytest.raises(ValueError, match="lacks column"):
        E.cumulative_length(pd.DataFrame({"frame": [0], "length": [1.0]}))
    with pytest.raises(ValueError, match="DataFrame"):
        E.cumulative_length(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="negative"):
        E.cumulative_length(table([0], [-1.0], [0.0]))
    with pytest.raises(ValueError, match="integer"):
        E.cumulative_length(table([0], [1.0], [0.0]).assign(frame=[0.5]))


def test_degenerate_geometry_tiny_zero_and_equal_edges():
    # tiny edges: normalisation is scale free
    tab = table([0, 0, 0, 1, 1, 1], [1e-12, 2e-12, 3e-12, 1, 2, 3], [0, 1, 2, 3, 4, 5])
    C = E.cumulative_length(tab, [0.5, 1.0])
    np.testing.assert_allclose(C[0], C[1])
    # all edges of a frame equal: C is a step at l = 1
    tab = table([0] * 5, [2.0] * 5, [0] * 5)
    np.testing.assert_allclose(E.cumulative_length(tab, [0.999, 1.0]), [[0.0, 1.0]])
    # a frame of zero-length edges: undefined, not a crash
    tab = table([0, 0, 1, 1], [0, 0, 1, 2], [0, 0, 0, 0])
    with pytest.warns(E.EdgeTableWarning, match="zero-length"):
        C = E.cumulative_length(tab, [0.5, 1.0])
    assert np.isnan(C[0]).all() and np.isfinite(C[1]).all()


def test_empty_after_filtering():
    tab = table([0, 1], [1, 1], [0, 0], interior=[False, False])
    assert E.cumulative_length(tab, [0.5]).shape == (0, 1)
    assert E.orientation_fraction(tab, [0.0]).shape == (0, 1)


def test_polar_histogram_counts():
    tab = table([0, 0, 0, 0, 1], [1, 1, 2, 4, 1], [10, 100, 170, 50, 0])
    # frame 0: mean 2 -> l = .5, .5, 1, 2
    H, lb, wb = E.polar_histogram(tab, 0, l_bins=[0, 0.75, 1.5, 3], omega_bins=[0, 90, 180])
    np.testing.assert_array_equal(H, [[1, 1], [0, 1], [1, 0]])
    Hd, _, _ = E.polar_histogram(tab, 0, l_bins=4, omega_bins=6, density=True)
    assert Hd.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="frame 5"):
        E.polar_histogram(tab, 5)


# ----------------------------------------------------------------- instability exponent


@pytest.mark.parametrize(("theta", "tol"), [(0.0, 0.05), (0.6, 0.08), (2.0, 0.3)])
def test_instability_exponent_recovers_power_law(theta, tol):
    rng = np.random.default_rng(7)
    # p(L) ∝ L^θ on [0, 1]: c.d.f. L^(θ+1); inverse-transform sampling
    L = rng.random(20000) ** (1.0 / (theta + 1.0))
    th, (lo, hi) = E.instability_exponent(L, (0.05, 0.5), n_boot=100, seed=1)
    # spread of the estimator at n = 20000 (20 repeats): 0.012, 0.018, 0.08 for θ = 0, 0.6, 2
    assert abs(th - theta) < tol
    assert lo < th < hi
    assert lo - 0.05 < theta < hi + 0.05
    assert hi - lo < 0.5


def test_instability_exponent_is_reproducible_and_range_dependent():
    rng = np.random.default_rng(3)
    L = rng.gamma(4.0, 0.15, 3000)
    a = E.instability_exponent(L, n_boot=50, seed=5)
    b = E.instability_exponent(L, n_boot=50, seed=5)
    assert a == b
    c = E.instability_exponent(L, (0.2, 0.5), n_boot=0)
    assert np.isnan(c[1][0]) and c[0] != a[0]  # a gamma c.d.f. is not a power law: range matters


def test_instability_exponent_degenerate():
    # fewer than 3 points in range, or a single distinct value: NaN, not a crash
    assert np.isnan(E.instability_exponent([0.1, 0.2, 0.9, 1.0])[0])
    assert np.isnan(E.instability_exponent([0.3] * 10)[0])
    assert np.isnan(E.instability_exponent([])[0])
    with pytest.raises(ValueError, match="l_range"):
        E.instability_exponent([0.1, 0.2], l_range=(0.5, 0.1))
    # ties: c.d.f. is right-continuous, so tied values share the top rank
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        th, _ = E.instability_exponent([0.1, 0.1, 0.2, 0.2, 0.4, 0.4, 0.8, 0.8], n_boot=0)
    # c.d.f. at 0.1, 0.2, 0.4 is 2/8, 4/8, 6/8 -> slope of log c.d.f. vs log L
    x, y = np.log([0.1, 0.2, 0.4]), np.log([0.25, 0.5, 0.75])
    assert th == pytest.approx(np.polyfit(x, y, 1)[0] - 1.0)
