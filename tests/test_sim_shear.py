"""Quasi-static shear protocol, T1 detection, results on disk and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tissuestress import sim
from tissuestress.sim.shear import (
    P0_MAX,
    STEP_COLUMNS,
    T1_COLUMNS,
    ShearConfig,
    machine_memory,
    plan_steps,
)


def _common_neighbours(state, a, b):
    nb = sim.tessellate(state).neighbours
    of = lambda k: set(nb[nb[:, 0] == k, 1]) | set(nb[nb[:, 1] == k, 0])  # noqa: E731
    return sorted(of(a) & of(b))


def test_t1_detection_on_a_constructed_four_cell_swap():
    hexa = sim.hexagonal_lattice(6, 6)
    a = 2 * 6 + 2  # row 2, column 2
    b = a + 1  # its right-hand neighbour in the same row
    c, d = _common_neighbours(hexa, a, b)
    pos = hexa.positions.copy()
    s = np.sqrt(2 / np.sqrt(3))
    # pull a, b apart along x and push c, d together along y: edge (a, b) -> edge (c, d)
    pos[a, 0] -= 0.2 * s
    pos[b, 0] += 0.2 * s
    sign = np.sign(pos[c, 1] - pos[d, 1])
    pos[c, 1] -= sign * 0.2 * s
    pos[d, 1] += sign * 0.2 * s
    after = sim.State(pos, hexa.box)
    t1 = sim.detect_t1(hexa, after)
    assert len(t1) == 1
    row = t1.iloc[0]
    assert (row.lost_i, row.lost_j) == tuple(sorted((a, b)))
    assert (row.gained_i, row.gained_j) == tuple(sorted((c, d)))
    mid = 0.5 * (hexa.positions[a] + hexa.positions[b])
    assert np.allclose([row.x, row.y], mid)
    # and back: the reverse swap
    back = sim.detect_t1(after, hexa)
    assert (back.iloc[0].lost_i, back.iloc[0].lost_j) == tuple(sorted((c, d)))
    assert len(sim.detect_t1(hexa, hexa)) == 0


@pytest.fixture(scope="module")
def short_run():
    st = sim.random_state(36, seed=0, p0=3.7)
    return sim.shear(st, sim.ShearConfig(p0=3.7, gamma_max=0.6, dgamma=1e-2,
                                         record_positions=True, record_intra_t1=True))


def test_shear_table_and_protocol(short_run):
    res = short_run
    steps = res.steps
    assert list(steps.columns) == STEP_COLUMNS
    assert list(res.t1.columns) == T1_COLUMNS
    assert len(steps) == 61 and steps.step.tolist() == list(range(61))
    np.testing.assert_allclose(steps.gamma, np.arange(61) * 1e-2, atol=1e-12)
    assert steps.converged.all() and (steps.residual < 1e-12).all()
    assert res.positions.shape == (61, 36, 2)
    assert np.isnan(steps.G).all()
    # every recorded state reproduces its energy and stresses
    for k in (0, 30, 60):
        st = res.states()[k]
        assert sim.energy(st, 3.7) == pytest.approx(steps.energy[k], rel=1e-12)
        assert sim.tension_stress(st, 3.7)[0, 1] == pytest.approx(steps.sigma_xy[k], abs=1e-14)
        assert sim.energy_stress(st, 3.7)[0, 1] == pytest.approx(steps.sigma_e_xy[k], abs=1e-14)
    # n_t1 counts the between-step lost pairs
    between = res.t1[res.t1.iteration == -1]
    counts = between.groupby("step").apply(lambda g: (g.lost_i >= 0).sum(), include_groups=False)
    for step, n in counts.items():
        assert steps.n_t1[step] == n
    assert steps.n_t1.sum() > 0


def test_energy_stress_is_the_strain_derivative_along_the_path(short_run):
    # quasi-static path at force balance: d eps / d gamma = A sigma^E (the relaxation does no
    # first-order work), tested with centred differences where no T1 happened nearby
    steps = short_run.steps
    e, se, n_t1 = steps.energy.to_numpy(), steps.sigma_e_xy.to_numpy(), steps.n_t1.to_numpy()
    area = short_run.final.area
    dg = 1e-2
    checked = 0
    for k in range(1, len(steps) - 1):
        if n_t1[k] or n_t1[k + 1]:
            continue
        fd = (e[k + 1] - e[k - 1]) / (2 * dg) / area
        curvature = abs(se[k + 1] - 2 * se[k] + se[k - 1]) + 1e-4 * abs(se[k])
        assert abs(fd - se[k]) < 2 * curvature + 1e-6
        checked += 1
    assert checked > 20


def test_tension_stress_differs_from_energy_stress(short_run):
    s = short_run.steps.iloc[5:]
    assert np.abs(s.sigma_xy - s.sigma_e_xy).max() > 1e-3


def test_intra_minimisation_t1_recorded(short_run):
    intra = short_run.t1[short_run.t1.iteration >= 0]
    assert len(intra) > 0
    # every between-step neighbour change shows up during that step's minimisation
    between = short_run.t1[short_run.t1.iteration == -1]
    assert set(between.step) <= set(intra.step)


def test_save_and_load_run_round_trip(short_run, tmp_path):
    """The run folder is read back by sim.load_run as the same ShearResult, bit for bit."""
    out = short_run.save(tmp_path / "run")
    rec = json.loads((out / "params.json").read_text())
    assert rec["format"] == "tissuestress.sim.run" and rec["format_version"] == 1
    assert rec["params"]["dgamma"] == 1e-2 and "numba" in rec["versions"]
    assert not [p for p in out.iterdir() if p.suffix in (".npy", ".npz", ".tmp")]
    back = sim.load_run(out)
    pd.testing.assert_frame_equal(back.steps, short_run.steps)
    pd.testing.assert_frame_equal(back.t1, short_run.t1)
    np.testing.assert_array_equal(back.positions, short_run.positions)
    np.testing.assert_array_equal(back.position_steps, np.arange(61))
    np.testing.assert_array_equal(back.final.positions, short_run.final.positions)
    assert back.final.gamma == short_run.final.gamma and back.final.box == short_run.final.box
    assert back.params == json.loads(json.dumps(short_run.params))
    assert back.meta["versions"] == rec["versions"]
    for a, b in zip(back.states(), short_run.states(), strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.gamma == b.gamma
    # every 20th state only; then no positions at all
    sub = sim.load_run(short_run.save(tmp_path / "sub", positions_every=20, extra={"k": 1}))
    np.testing.assert_array_equal(sub.position_steps, [0, 20, 40, 60])
    np.testing.assert_array_equal(sub.positions, short_run.positions[::20])
    assert [s.gamma for s in sub.states()] == list(short_run.steps.gamma[::20])
    assert sub.meta["k"] == 1
    none = sim.load_run(short_run.save(tmp_path / "sub", positions_every=None))
    assert none.positions is None and none.position_steps is None
    np.testing.assert_array_equal(none.final.positions, short_run.final.positions)


def test_load_run_errors(short_run, tmp_path):
    with pytest.raises(FileNotFoundError, match="params.json"):
        sim.load_run(tmp_path)
    (tmp_path / "params.json").write_text(json.dumps({"params": {}}))
    with pytest.raises(ValueError, match="not a simulator run"):
        sim.load_run(tmp_path)
    with pytest.raises(ValueError, match="reserved"):
        short_run.save(tmp_path / "x", extra={"params": 1})


def test_callback_can_stop_early():
    st = sim.random_state(16, seed=3, p0=3.7)
    res = sim.shear(st, sim.ShearConfig(p0=3.7, gamma_max=0.1, dgamma=1e-2),
                    callback=lambda k, s, row: k >= 3)
    assert len(res.steps) == 4 and res.final.gamma == pytest.approx(0.03)


def test_shear_validation():
    st = sim.random_state(16, seed=3)
    with pytest.raises(ValueError, match="gamma_max"):
        sim.ShearConfig(p0=3.7, gamma_max=-1.0)
    with pytest.raises(ValueError, match="dgamma"):
        sim.ShearConfig(p0=3.7, gamma_max=0.1, dgamma=0.0)
    with pytest.raises(ValueError, match="ShearConfig"):
        sim.shear(st, 3.7)
    with pytest.raises(ValueError, match="2 values for 16 cells"):
        sim.shear(st, sim.ShearConfig(p0=[3.7, 3.8], gamma_max=0.1))


def test_large_strain_to_gamma_six():
    """N = 64 to gamma = 6 with coarse steps: tilt stays in range, invariance, finite output."""
    st = sim.random_state(64, seed=11, p0=3.75, f_tol=1e-10)
    res = sim.shear(st, sim.ShearConfig(p0=3.75, gamma_max=6.0, dgamma=0.05,
                                         fire=sim.FireOptions(f_tol=1e-10)))
    steps = res.steps
    assert res.final.gamma == pytest.approx(6.0, abs=1e-12)
    assert steps.gamma_box.between(-0.5, 0.5).all()
    assert np.isfinite(steps[["energy", "sigma_xy", "sigma_e_xy"]].to_numpy()).all()
    assert steps.converged.all()
    assert steps.n_t1.sum() > 10  # plastic flow
    # the state at gamma = 6 is the same tissue as at gamma = 0 tilt-wise (gamma_box = 0)
    assert abs(res.final.gamma_box) < 1e-9
    again = sim.State(res.final.positions, None, 0.0)
    assert sim.energy(again, 3.75) == pytest.approx(steps.energy.iloc[-1], rel=1e-12)


def test_cli_simulate(tmp_path):
    from tissuestress.cli import main

    out = tmp_path / "run"
    code = main(
        ["simulate", "--n-cells", "25", "--p0", "3.7", "--gamma-max", "0.02", "--dgamma",
         "0.01", "--seed", "1", "--no-progress", "--save-positions", "-o", str(out)]
    )  # fmt: skip
    assert code == 0
    steps = pd.read_parquet(out / "steps.parquet")
    assert len(steps) == 3 and steps.converged.all()
    run = sim.load_run(out)
    assert run.positions.shape == (3, 25, 2)
    pd.testing.assert_frame_equal(run.steps, steps)
    assert run.params["seed"] == 1 and run.params["n_cells"] == 25
    assert main(["simulate", "--p0", "3.7", "--n-cells", "2", "-o", str(out)]) == 2


def test_cli_simulate_render_then_infer_reports_r_sigma_c_star(tmp_path):
    """simulate --render writes stress.csv (one row per rendered frame), so that infer on the
    simulator's own folder reports R(sigma, C*) for both stresses, equal to the Pearson
    correlation of the stored stress with the reported C*(t)."""
    from tissuestress.cli import main

    run = tmp_path / "run"
    code = main(["simulate", "--n-cells", "36", "--p0", "3.7", "--gamma-max", "0.24",
                 "--dgamma", "0.01", "--seed", "3", "--render", "12", "--render-every", "2",
                 "--no-progress", "-o", str(run)])  # fmt: skip
    assert code == 0
    truth = pd.read_csv(run / "stress.csv")
    steps = pd.read_parquet(run / "steps.parquet")
    assert list(truth.columns) == ["frame", "gamma", "sigma_xy", "sigma_e_xy"]
    assert truth["frame"].tolist() == list(range(13))  # steps 0, 2, ..., 24
    for col in ("gamma", "sigma_xy", "sigma_e_xy"):
        np.testing.assert_array_equal(truth[col], steps[col].to_numpy()[::2])
    import tifffile

    assert tifffile.imread(run / "movie.tif").shape[0] == 13
    assert not (run / "positions.parquet").exists()  # rendered, but not asked to be saved
    out = tmp_path / "report"
    assert main(["infer", str(run), "-o", str(out)]) == 0
    (summary,) = out.glob("*/summary.json")
    rec = json.loads(summary.read_text())
    frames = pd.read_csv(summary.parent / "frames.csv")
    for name in ("sigma_xy", "sigma_e_xy"):
        r = rec["stress"][name]["r_sigma_c_star"]
        assert r is not None and np.isfinite(r)
        direct = np.corrcoef(truth[name], frames["c_star"])[0, 1]
        assert r == pytest.approx(direct, abs=1e-9)


def test_a_shear_that_does_not_relax_stops_after_max_unconverged_steps():
    """FIRE capped at 5 iterations converges nowhere: the run stops after K such minimisations
    (step 0 included) and says why; without the limit it runs every step."""
    st = sim.random_state(16, seed=0)
    cfg = ShearConfig(p0=3.7, gamma_max=0.1, dgamma=1e-2, fire=sim.FireOptions(max_iter=5),
                      max_unconverged=3)
    res = sim.shear(st, cfg)
    assert len(res.steps) == 3 and not res.steps["converged"].any()
    assert "3 minimisations in a row did not converge" in res.params["stopped"]
    assert "p0 = 3.7" in res.params["stopped"]
    full = sim.shear(st, cfg.replace(max_unconverged=None))
    assert len(full.steps) == 11 and "stopped" not in full.params
    # a converging run is never stopped, and its steps equal the unlimited run's
    ok = sim.shear(st, ShearConfig(p0=3.7, gamma_max=0.03, dgamma=1e-2, max_unconverged=1))
    assert ok.steps["converged"].all() and "stopped" not in ok.params


def test_shear_config_domain():
    """p0 above P0_MAX is refused unless forced; strain plans are bounded before int()."""
    with pytest.raises(ValueError, match="does not relax"):
        ShearConfig(p0=4.5, gamma_max=0.1)
    with pytest.raises(ValueError, match="does not relax"):
        ShearConfig(p0=np.r_[3.7, P0_MAX + 0.1], gamma_max=0.1)
    assert ShearConfig(p0=4.5, gamma_max=0.1, force=True).p0 == 4.5
    for bad in (float("nan"), float("inf"), -1.0, 0.0, "3.7", None, [[3.7]]):
        with pytest.raises(ValueError, match="p0"):
            ShearConfig(p0=bad, gamma_max=0.1)
    with pytest.raises(ValueError, match="more than 1e308 steps"):
        plan_steps(1e308, 1e-300)
    with pytest.raises(ValueError, match="more than max_steps"):
        ShearConfig(p0=3.7, gamma_max=1e308)
    with pytest.raises(ValueError, match="dgamma must be in"):
        ShearConfig(p0=3.7, gamma_max=1.0, dgamma=0.6)
    with pytest.raises(ValueError, match="max_unconverged must be >= 1"):
        ShearConfig(p0=3.7, gamma_max=0.1, max_unconverged=0)
    with pytest.raises(ValueError, match="record_positions must be True or False"):
        ShearConfig(p0=3.7, gamma_max=0.1, record_positions="yes")
    with pytest.raises(ValueError, match="unknown shear option"):
        ShearConfig(p0=3.7, gamma_max=0.1).replace(f_tol=1e-9)
    cfg = ShearConfig(p0=3.7, gamma_max=0.1, dgamma=1e-2)
    with pytest.raises(AttributeError):
        cfg.p0 = 3.8  # frozen


def test_shear_estimate_scales_and_refuses_beyond_the_machine():
    """Memory grows linearly in N (quadratically with the modulus), time as N x steps; a run
    beyond the machine's memory is refused before it starts, unless forced."""
    cfg = ShearConfig(p0=3.7, gamma_max=1.0)
    a, b = cfg.estimate(1000), cfg.estimate(2000)
    assert b["seconds"] == pytest.approx(2 * a["seconds"])
    per_cell = (b["memory_bytes"] - a["memory_bytes"]) / 1000
    assert 1e3 < per_cell < 1e5
    g = cfg.replace(modulus_every=1)
    assert g.estimate(2000)["memory_bytes"] - b["memory_bytes"] > 3 * 8 * 4000**2 - 1
    machine = machine_memory()
    if machine is not None:
        n = int(2 * machine / 4096)
        with pytest.raises(ValueError, match="this machine's memory"):
            cfg.replace(max_hours=None).check_resources(n)
        assert cfg.replace(force=True).check_resources(n)["memory_bytes"] > machine
    with pytest.raises(ValueError, match="more than max_memory_gb"):
        cfg.replace(max_memory_gb=0.01).check_resources(100)
