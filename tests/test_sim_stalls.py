"""FIRE from raw random centres: reported stalls converge, or stop honestly at a T1 cusp."""

from __future__ import annotations

import numpy as np
import pytest

from tests._helpers import max_force
from tissuestress import sim
from tissuestress.sim.fire import STALL_WINDOW, is_stalled


@pytest.mark.parametrize("n, seed, p0", [(25, 0, 3.75), (64, 3, 3.70), (64, 3, 4.00)])
def test_reported_cases_converge(n, seed, p0):
    out, info = sim.minimize(sim.random_state(n, seed=seed), p0)
    assert info.converged and info.reason == "converged"
    assert max_force(out, p0) < 1e-12 * (1 + 1e-3)


def test_regression_gamma0_minimisations_converge():
    # raw uniform centres -> FIRE at gamma = 0; seeds 7 and 9 at N = 25 are known cusp stalls
    # (tested below); every case here must reach max|F| < 1e-12 at the default settings
    for n in (25, 36, 64):
        for p0 in (3.70, 3.75, 4.00):
            for seed in range(4):
                out, info = sim.minimize(sim.random_state(n, seed=seed), p0)
                assert info.converged, (n, p0, seed, info)
                assert max_force(out, p0) < 1e-12 * (1 + 1e-3), (n, p0, seed)


def test_t1_cusp_stall_is_reported_honestly():
    p0 = 3.7
    out, info = sim.minimize(sim.random_state(25, seed=9), p0)
    assert not info.converged and info.reason == "stalled_t1"
    assert info.n_iter < 10 * STALL_WINDOW  # stopped early, not at the 100 000 cap
    true_res = max_force(out, p0)
    assert info.residual == pytest.approx(true_res, rel=1e-9)
    assert true_res > 1.0  # far from force balance
    # it sits on a neighbour change: one Voronoi edge of (almost) zero length
    assert sim.edges(out)["length"].min() < 1e-3
    # and on a cusp: the energy rises on both sides along the force direction although the
    # force there is large (the perimeter is not differentiable at a four-fold vertex)
    x = np.array(out.positions)
    d = sim.forces(out, p0)
    d /= np.linalg.norm(d)
    e0 = sim.energy(out, p0)
    for t in (-2e-5, 2e-5):
        assert sim.energy(sim.State(x + t * d, out.box, 0.0), p0) > e0
    # restarting FIRE from there (fresh dt and velocities) does not leave the cusp either
    _, info2 = sim.minimize(out, p0)
    assert not info2.converged and info2.reason == "stalled_t1"


def test_stall_detector_on_synthetic_histories():
    w = STALL_WINDOW
    # re-triangulation every iteration, no progress -> stalled
    flat = [(i, 10.0) for i in range(1, 2 * w)]
    assert is_stalled(flat)
    # same frequency but the best residual keeps falling -> not stalled
    falling = [(i, 10.0 * 0.999**i) for i in range(1, 2 * w)]
    assert not is_stalled(falling)
    # no progress but re-triangulation rare (slow honest convergence) -> not stalled
    rare = [(i, 10.0) for i in range(1, 2 * w, 10)]
    assert not is_stalled(rare)
    # too early to judge
    assert not is_stalled([(i, 10.0) for i in range(1, w - 1)])


@pytest.mark.parametrize("n, seed, p0", [(25, 9, 3.70), (25, 7, 4.00), (25, 7, 3.85)])
def test_pre_relaxation_avoids_the_cusp(n, seed, p0):
    # the same uniform centres that stall above converge after a pre-relaxation at p0 = 3.0
    _, raw_info = sim.minimize(sim.random_state(n, seed=seed), p0, max_iter=3 * STALL_WINDOW)
    assert not raw_info.converged
    st = sim.random_state(n, seed=seed, p0=p0, pre_p0=3.0)
    assert max_force(st, p0) < 1e-12 * (1 + 1e-3)
    assert sim.edges(st)["length"].min() > 0


def test_pre_relaxation_regression_and_validation():
    for n in (25, 49):
        for p0 in (3.70, 3.75, 4.00):
            for seed in range(6, 10):
                st = sim.random_state(n, seed=seed, p0=p0, pre_p0=3.0)
                assert max_force(st, p0) < 1e-12 * (1 + 1e-3), (n, p0, seed)
    with pytest.raises(ValueError, match="pre_p0"):
        sim.random_state(25, seed=0, p0=3.7, pre_p0=-1.0)


def test_stall_detection_can_be_disabled():
    st = sim.random_state(25, seed=9)
    out, info = sim.minimize(st, 3.7, max_iter=3000, stall_window=None)
    assert not info.converged and info.reason == "max_iter" and info.n_iter == 3000
    assert info.residual == pytest.approx(max_force(out, 3.7), rel=1e-9)
    with pytest.raises(ValueError, match="stall_window"):
        sim.minimize(st, 3.7, stall_window=-1)
