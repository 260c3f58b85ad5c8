"""The backtracking strain step of sim.shear (dgamma_min): smaller steps where an edge would flip."""

from __future__ import annotations

import numpy as np
import pytest

from tissuestress import sim
from tissuestress.sim.replay import step_start


@pytest.fixture(scope="module")
def start():
    return sim.random_state(25, seed=1, p0=3.72)


def test_backtracking_off_or_without_room_is_the_fixed_step_protocol(start):
    fixed = sim.shear(start, sim.ShearConfig(p0=3.72, gamma_max=0.4, dgamma=1e-2))
    same = sim.shear(start, sim.ShearConfig(p0=3.72, gamma_max=0.4, dgamma=1e-2,
                                             dgamma_min=1e-2))  # cannot halve
    np.testing.assert_array_equal(fixed.steps["sigma_xy"], same.steps["sigma_xy"])
    np.testing.assert_array_equal(fixed.final.positions, same.final.positions)


def test_backtracked_steps_approach_flips_without_the_affine_move_flipping(start):
    bt = sim.shear(start, sim.ShearConfig(p0=3.72, gamma_max=1.0, dgamma=1e-2,
                                       dgamma_min=1e-2 / 64, record_positions=True))
    g = bt.steps["gamma"].to_numpy()
    assert np.all(np.diff(g) > 0) and g[-1] == pytest.approx(1.0, abs=1e-12)
    grid = np.round(np.arange(0, 1.0 + 1e-9, 1e-2), 12)
    assert set(grid) <= set(np.round(g, 12))  # every nominal strain is still a recorded state
    assert len(g) > grid.size  # some steps were cut
    states = bt.states()
    dg = np.diff(g)
    checked = 0
    for k in range(1, len(states)):
        if dg[k - 1] >= 2 * 1e-2 / 64 * (1 - 1e-9):
            # an accepted step longer than the minimum: its affine part alone flips no edge
            assert _affine_keeps_topology(states[k - 1], dg[k - 1])
            checked += 1
    assert checked > 10
    with pytest.raises(ValueError, match="dgamma_min"):
        sim.ShearConfig(p0=3.72, gamma_max=0.1, dgamma=1e-2, dgamma_min=2e-2)


def _affine_keeps_topology(state, dg) -> bool:
    """The Delaunay neighbours of the affinely moved state are those of the state."""
    nxt = step_start(state, dg)
    t1 = sim.detect_t1(state, nxt)
    return int((t1["lost_i"] >= 0).sum()) == 0


def test_sweep_options_keep_the_ids_of_existing_runs_and_run(tmp_path):
    import json

    from tissuestress.sim import sweep

    base = {"p0": 3.8, "seed": 2, "n_cells": 16, "gamma_max": 0.02, "dgamma": 1e-2}
    rid = sweep.run_id(base)
    assert sweep.run_id({**base, "dgamma_min": None, "pre_p0": None}) == rid
    assert sweep.run_id({**base, "pre_p0": 3.0}) != rid
    assert sweep.run_id({**base, "dgamma_min": 5e-3}) != rid
    with pytest.raises(ValueError, match="dgamma_min"):
        sweep.normalise_params({**base, "dgamma_min": 0.1})
    table = sweep.run_sweep([{**base, "pre_p0": 3.0, "dgamma_min": 5e-3}], tmp_path,
                            backend="serial", progress=False)
    assert table["status"].tolist() == ["done"]
    rec = json.loads((tmp_path / table["run_id"][0] / "params.json").read_text())
    assert rec["run"]["pre_p0"] == 3.0 and rec["params"]["dgamma_min"] == 5e-3
    # a record written before the options existed still counts as done for the same run
    rec_old = dict(rec["run"])
    rec_old.pop("pre_p0")
    rec_old.pop("dgamma_min")
    assert sweep.identity(rec_old) == sweep.identity({**rec_old, "pre_p0": None,
                                                        "dgamma_min": None})
