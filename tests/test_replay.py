"""Tests of tissuestress.sim.replay on a small sheared tissue (re-run of one strain step, triggers)."""

from __future__ import annotations

import numpy as np
import pytest

from tissuestress import sim
from tissuestress.sim import replay


@pytest.fixture(scope="module")
def loaded():
    """A 25-cell tissue sheared until its first stress drop: (pre-yield state, run)."""
    st = sim.random_state(25, seed=1, p0=3.72)
    run = sim.shear(st, sim.ShearConfig(p0=3.72, gamma_max=1.0, dgamma=1e-2, record_positions=True))
    s = run.steps["sigma_xy"].to_numpy()
    k = int(np.flatnonzero((s[:-1] - s[1:]) > 1e-9)[0])
    return run.states()[k], run, k


def test_trace_reproduces_the_recorded_step(loaded):
    state, run, k = loaded
    tr = replay.trace_avalanche(state, 3.72, dgamma=1e-2, n_samples=8)
    nxt = run.steps.iloc[k + 1]
    assert tr.converged and tr.n_iter == nxt["n_iter"]
    assert tr.sigma_after == pytest.approx(nxt["sigma_xy"], abs=1e-10)
    assert tr.sigma_before == pytest.approx(run.steps.iloc[k]["sigma_xy"], abs=1e-12)
    t = tr.table
    assert t["iteration"].iloc[0] == 0 and t["iteration"].iloc[-1] == tr.n_iter
    assert t["n_lost"].iloc[-1] == nxt["n_t1"]  # net lost pairs = the run's S
    assert np.all(np.diff(t["n_t1"]) >= 0) and t["n_t1"].iloc[-1] >= t["n_lost"].iloc[-1]
    assert t["sigma_xy"].iloc[-1] == pytest.approx(tr.sigma_after, abs=1e-10)
    # a truncated minimisation is the prefix of the full one (FIRE is deterministic)
    mid = int(t["iteration"].iloc[3])
    a, _ = sim.minimize(replay.step_start(state, 1e-2), 3.72, max_iter=mid, stall_window=None)
    b, _ = sim.minimize(replay.step_start(state, 1e-2), 3.72, max_iter=mid, stall_window=None)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert float(sim.tension_stress(a, 3.72)[0, 1]) == pytest.approx(t["sigma_xy"].iloc[3])


def test_triggers_flip_the_chosen_edge_and_count_lost_pairs(loaded):
    state, _, _ = loaded
    e = sim.edges(state)
    pairs = e.nsmallest(3, "length")[["cell_i", "cell_j"]]
    tab = replay.trigger_avalanches(state, 3.72, pairs=pairs)
    assert len(tab) == 3 and tab["flipped"].all()
    assert tab["converged"].all()
    # where the forced T1 stayed, at least that pair is lost
    assert (tab.loc[tab["stayed"], "size"] >= 1).all()
    # the push is just past the flip: at push / overshoot the pair still (or just) touches
    with pytest.raises(ValueError, match="do not share"):
        far = e[(e["cell_i"] == 0)]["cell_j"].to_numpy()
        other = next(j for j in range(1, state.n) if j not in far)
        replay.trigger_avalanches(state, 3.72, pairs=[(0, other)])
