"""Tests of tissuestress.sim.propagation: minimum image, pair histogram against numpy, known drifts."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tissuestress.sim import propagation as pr


# ----------------------------------------------------------------------------- propagation
@pytest.mark.parametrize("tilt", [0.0, 0.3, -0.5])
def test_minimum_image_is_the_shortest_image(tilt, rng):
    lx, ly = 20.0, 16.0
    dx = rng.uniform(-50, 50, 3000)
    dy = rng.uniform(-50, 50, 3000)
    mx, my = pr.minimum_image(dx, dy, (lx, ly, tilt))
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
    field = pr.propagation_field(ev, (xe, ye), te, box=box)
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
    field = pr.propagation_field(ev, r, dt_edges, box=(side, side, 0.0))
    # the y-diffusers make a central phi_x component: locate the moving peaks beyond it
    prof = pr.propagation_profiles(field, strip=0.3, x_exclude=0.5)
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
    f = pr.propagation_field(ev, np.linspace(-2, 2, 9), [0, 10], box=(lx, ly, tilt))
    k = np.argwhere(f.counts[0] > 0)
    assert len(k) == 1
    xc = 0.5 * (f.x_edges[1:] + f.x_edges[:-1])
    yc = 0.5 * (f.y_edges[1:] + f.y_edges[:-1])
    assert xc[k[0][0]] == pytest.approx(1.25) and yc[k[0][1]] == pytest.approx(0.75)


def test_propagation_input_errors():
    with pytest.raises(ValueError, match="columns"):
        pr.propagation_field(pd.DataFrame({"x": [1.0]}), [0, 1], [0, 1])
    ev = pd.DataFrame({"avalanche": [0], "iteration": [0], "x": [0.0], "y": [0.0]})
    with pytest.raises(ValueError, match="increasing"):
        pr.propagation_field(ev, [1, 0], [0, 1])
    with pytest.raises(ValueError, match="box"):
        pr.propagation_field(ev, [0, 1], [0, 1], box=(1.0, -1.0, 0.0))



def test_propagation_empty_and_singleton_avalanches():
    empty = pd.DataFrame({"avalanche": [], "iteration": [], "x": [], "y": []})
    f = pr.propagation_field(empty, [-1, 0, 1], [0, 5])
    assert f.n_events == 0 and f.counts.sum() == 0
    single = pd.DataFrame(
        {"avalanche": [0, 1], "iteration": [3, 3], "x": [0.0, 0.1], "y": [0.0, 0]}
    )
    f = pr.propagation_field(single, [-1, 0, 1], [0, 5])
    assert f.counts.sum() == 0  # pairs never cross avalanches
    prof = pr.propagation_profiles(f)
    assert np.isnan(prof.table["fwhm_y"][0]) and np.isnan(prof.table["peak_separation"][0])
