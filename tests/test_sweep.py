"""Tests for tissuestress.sim.sweep: run ids, grids, a tiny real sweep (serial and dask), resume."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest

from tissuestress import sim
from tissuestress.sim import sweep

TINY = {"p0": [3.70, 3.90], "seed": [1, 2], "n_cells": 36, "gamma_max": 0.06,
        "modulus_every": 10, "positions_every": 10}


# ----------------------------------------------------------------- parameters and ids


def test_normalise_fills_defaults_and_types():
    p = sweep.normalise_params({"p0": 3.8, "seed": np.int64(3)})
    assert set(p) == set(sweep.DEFAULTS)
    assert p["seed"] == 3 and isinstance(p["seed"], int)
    assert p["p0"] == 3.8 and p["modulus_every"] is None


@pytest.mark.parametrize("bad, word", [
    ({"seed": 0}, "p0"),
    ({"p0": 3.8, "gamma": 1.0}, "unknown"),
    ({"p0": 3.8, "dgamma": -1e-3}, "dgamma"),
    ({"p0": 3.8, "seed": 1.5}, "seed"),
    ({"p0": "x"}, "p0"),
    ({"p0": 3.8, "n_cells": 2}, "n_cells"),
    ({"p0": 3.8, "modulus_every": 0}, "modulus_every"),
    ({"p0": 3.8, "gamma_max": 1e-4}, "step"),
    ({"p0": float("nan")}, "finite"),
    ({"p0": 3.8, "pre_p0": "x"}, "pre_p0 must be a number"),
    ({"p0": 3.8, "dgamma_min": "x"}, "dgamma_min must be a number"),
    ({"p0": 3.8, "dgamma_min": 1e-2}, r"dgamma_min must be in \(0, dgamma\]"),
    ({"p0": 3.8, "dgamma_min": 0.0}, r"dgamma_min must be in \(0, dgamma\]"),
])
def test_normalise_rejects_bad_parameters(bad, word):
    with pytest.raises(ValueError, match=word):
        sweep.normalise_params(bad)


def test_run_id_is_deterministic_and_discriminating():
    a = sweep.run_id({"p0": 3.8, "seed": 1, "n_cells": 64})
    b = sweep.run_id({"n_cells": 64, "seed": 1, "p0": 3.80, "dgamma": 2e-3})  # default given
    assert a == b
    assert a.startswith("N64_p3.8000_s1_")
    others = {sweep.run_id({"p0": 3.8, "seed": 1, "n_cells": 64, k: v})
              for k, v in [("f_tol", 1e-10), ("gamma_max", 2.0), ("modulus_every", 5),
                           ("positions_every", 3), ("record_intra_t1", True)]}
    others |= {sweep.run_id({"p0": 3.8000001, "seed": 1, "n_cells": 64})}
    assert a not in others and len(others) == 6


def test_expand_grid_product_dedup_and_seed_major_order():
    runs = sweep.expand_grid({"p0": [3.9, 3.7], "seed": range(3), "n_cells": 16})
    assert len(runs) == 6
    assert [(r["seed"], r["p0"]) for r in runs] == [(s, p) for s in range(3) for p in (3.7, 3.9)]
    dup = sweep.expand_grid([{"p0": 3.7}, {"p0": 3.7, "seed": 0}, {"p0": 3.8}])
    assert len(dup) == 2
    assert sweep.expand_grid({"p0": 3.7})[0]["p0"] == 3.7  # a scalar is held fixed


@pytest.mark.parametrize("spec, seeds", [
    ("0-3", [0, 1, 2, 3]), ("4", [4]), ("0,5,7", [0, 5, 7]), (["0-1", "5"], [0, 1, 5]),
    ("2-2", [2]), (3, [3]),
])
def test_parse_seeds(spec, seeds):
    assert sweep.parse_seeds(spec) == seeds


@pytest.mark.parametrize("spec", ["3-1", "a", "1-x"])
def test_parse_seeds_rejects(spec):
    with pytest.raises(ValueError, match="seed"):
        sweep.parse_seeds(spec)


def test_bad_backend_and_empty_sweep(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        sweep.run_sweep({"p0": 3.7}, tmp_path, backend="threads")
    with pytest.raises(ValueError, match="no runs"):
        sweep.run_sweep([], tmp_path, backend="serial")
    with pytest.raises(FileNotFoundError):
        sweep.load_sweep(tmp_path / "absent")


# ----------------------------------------------------------------- a tiny real sweep


@pytest.fixture(scope="module")
def serial_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    table = sweep.run_sweep(TINY, out, backend="serial", progress=False)
    return out, table


def test_serial_sweep_writes_every_run(serial_sweep):
    out, table = serial_sweep
    assert list(table["status"]) == ["done"] * 4
    for rid in table["run_id"]:
        folder = out / rid
        for name in ("steps.parquet", "t1.parquet", "final.parquet", "params.json",
                     "positions.parquet"):
            assert (folder / name).is_file(), name
        assert not (folder / "error.json").exists()
        assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]
        rec = json.loads((folder / "params.json").read_text())
        assert rec["run_id"] == rid == sweep.run_id(rec["run"])
        assert rec["results"]["n_steps"] == 30
    runs, steps = sweep.load_sweep(out)
    assert len(runs) == 4 and len(steps) == 4 * 31
    assert set(steps.groupby("run_id").size()) == {31}
    assert {"run_id", "p0", "seed", "n_cells", "gamma", "sigma_xy", "sigma_e_xy"} <= set(steps)
    # G every 10 steps: states 0, 10, ..., 50
    g_steps = steps.loc[np.isfinite(steps["G"]), "step"]
    assert sorted(set(g_steps)) == [0, 10, 20, 30]


def test_stored_run_equals_a_direct_simulation(serial_sweep):
    """The sweep machinery adds nothing: the stored steps are those of a direct sim.shear."""
    out, _ = serial_sweep
    p = sweep.normalise_params({**TINY, "p0": 3.70, "seed": 2})
    run = sim.load_run(out / sweep.run_id(p))
    st, info = sim.minimize(sim.random_state(36, seed=2), 3.70, f_tol=p["f_tol"])
    assert info.converged
    res = sim.shear(st, sim.ShearConfig(p0=3.70, gamma_max=0.06, dgamma=2e-3, modulus_every=10,
                                        fire=sim.FireOptions(f_tol=p["f_tol"])))
    for col in ("gamma", "energy", "sigma_xy", "sigma_e_xy", "n_t1"):
        np.testing.assert_array_equal(run.steps[col].to_numpy(), res.steps[col].to_numpy())
    np.testing.assert_allclose(run.meta["results"]["G0"], sim.shear_modulus(st, 3.70),
                               rtol=1e-12)
    assert run.meta["run"] == p and run.params["seed"] == 2
    # positions every 10 steps, matching the recorded gammas
    assert run.positions.shape == (4, 36, 2)
    np.testing.assert_array_equal(run.position_steps, [0, 10, 20, 30])
    np.testing.assert_allclose([s.gamma for s in run.states()],
                               res.steps["gamma"].to_numpy()[::10])
    np.testing.assert_array_equal(run.positions[-1], res.final.positions)
    np.testing.assert_array_equal(run.final.positions, res.final.positions)


def test_resume_skips_finished_runs_without_recomputing(serial_sweep):
    out, table = serial_sweep
    mtimes = {rid: os.stat(out / rid / "steps.parquet").st_mtime_ns for rid in table["run_id"]}
    again = sweep.run_sweep(TINY, out, backend="serial", progress=False)
    assert list(again["status"]) == ["skipped"] * 4
    assert {rid: os.stat(out / rid / "steps.parquet").st_mtime_ns
            for rid in table["run_id"]} == mtimes


def test_resume_recomputes_a_run_whose_record_does_not_match(tmp_path, monkeypatch):
    grid = {"p0": [3.7, 3.9], "seed": 1, "n_cells": 16, "gamma_max": 0.01}
    sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    ids = [sweep.run_id(p) for p in sweep.expand_grid(grid)]
    # tamper with one record: it no longer matches its parameters
    pj = tmp_path / ids[0] / "params.json"
    rec = json.loads(pj.read_text())
    rec["run"]["f_tol"] = 1.0
    pj.write_text(json.dumps(rec))
    calls = []
    real = sweep.run_one
    monkeypatch.setattr(sweep, "run_one", lambda p, o: calls.append(p["p0"]) or real(p, o))
    t = sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    assert calls == [3.7]
    assert dict(zip(t["run_id"], t["status"], strict=True)) == {ids[0]: "done",
                                                                  ids[1]: "skipped"}
    assert sweep.load_sweep(tmp_path)[0]["f_tol"].tolist() == [1e-12, 1e-12]
    # resume=False recomputes everything
    calls.clear()
    sweep.run_sweep(grid, tmp_path, backend="serial", progress=False, resume=False)
    assert sorted(calls) == [3.7, 3.9]


def test_a_failed_run_is_recorded_and_the_rest_go_on(tmp_path, monkeypatch):
    grid = {"p0": [3.7, 3.9], "seed": 1, "n_cells": 16, "gamma_max": 0.01}
    real_shear = sweep.sim_shear

    def flaky(state, cfg, **k):
        if cfg.p0 == 3.9:
            raise RuntimeError("simulated crash")
        return real_shear(state, cfg, **k)

    monkeypatch.setattr(sweep, "sim_shear", flaky)
    t = sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    assert sorted(t["status"]) == ["done", "error"]
    bad = t.loc[t["status"] == "error", "run_id"].item()
    err = json.loads((tmp_path / bad / "error.json").read_text())
    assert "simulated crash" in err["error"] and "Traceback" in err["traceback"]
    assert not (tmp_path / bad / "params.json").exists()
    runs, _, errors = sweep.load_sweep(tmp_path, with_errors=True)
    assert len(runs) == 1 and errors["run_id"].tolist() == [bad]
    # the next sweep retries only the failed run and clears its error record
    monkeypatch.setattr(sweep, "sim_shear", real_shear)
    t2 = sweep.run_sweep(grid, tmp_path, backend="serial", progress=False)
    assert dict(zip(t2["run_id"], t2["status"], strict=True))[bad] == "done"
    assert sorted(t2["status"]) == ["done", "skipped"]
    assert not (tmp_path / bad / "error.json").exists()


def test_local_cluster_gives_identical_results(serial_sweep, tmp_path):
    pytest.importorskip("dask.distributed")
    out, _ = serial_sweep
    t = sweep.run_sweep(TINY, tmp_path, backend="dask", n_workers=2, progress=False)
    assert list(t["status"]) == ["done"] * 4
    runs_s, steps_s = sweep.load_sweep(out)
    runs_d, steps_d = sweep.load_sweep(tmp_path)
    pd.testing.assert_frame_equal(steps_s, steps_d)
    pd.testing.assert_series_equal(runs_s["G0"], runs_d["G0"])
    for rid in runs_s["run_id"]:
        a = sim.load_run(out / rid)
        b = sim.load_run(tmp_path / rid)
        pd.testing.assert_frame_equal(a.t1, b.t1)
        np.testing.assert_array_equal(a.positions, b.positions)


def test_cli_sweep_resumes_the_same_folder(serial_sweep, capsys):
    from tissuestress import cli

    out, _ = serial_sweep
    rc = cli.main(["sweep", "--p0", "3.7", "3.9", "--seeds", "1-2", "--n-cells", "36",
                   "--gamma-max", "0.06", "--modulus-every", "10", "--positions-every", "10",
                   "-o", str(out), "--serial", "--no-progress"])
    assert rc == 0
    assert "4 skipped" in capsys.readouterr().out
    rc = cli.main(["sweep", "--p0", "3.7", "--seeds", "x", "-o", str(out), "--serial"])
    assert rc == 2


def test_validate_report_on_a_tiny_sweep(serial_sweep, tmp_path):
    """The report runs end to end on a sweep too small for most fits (degenerate input)."""
    from tissuestress import cli

    out, _ = serial_sweep
    docs = tmp_path / "docs"
    summary = tmp_path / "validation.json"
    rc = cli.main(["validate", "--report-only", "--run-dir", str(out), "--p0", "3.7", "3.9",
                   "--seeds", "1-2", "--n-cells", "36", "--gamma-max", "0.06",
                   "--modulus-every", "10", "--positions-every", "10", "--gamma-ss", "0.02",
                   "--docs", str(docs), "--summary", str(summary)])
    assert rc == 0
    rec = json.loads(summary.read_text())
    assert rec["main"]["numbers"]["runs_per_p0"] == {"3.70": 2, "3.90": 2}
    text = (docs / "validation.md").read_text()
    assert "| l* | 0.61 |" in text  # the paper's value, from tissuestress.theory.paper
    for name in ("G0", "yield", "solid", "avalanches", "inference"):
        assert (docs / f"validation_{name}.png").read_bytes()[:4] == b"\x89PNG"
    # the report is remade from the summary alone
    (docs / "validation.md").unlink()
    rc = cli.main(["validate", "--from-json", "--docs", str(docs), "--summary", str(summary)])
    assert rc == 0 and (docs / "validation.md").read_text() == text
    # a grid with no finished run is refused with a clear message
    rc = cli.main(["validate", "--report-only", "--run-dir", str(out), "--p0", "3.5",
                   "--docs", str(docs), "--summary", str(summary)])
    assert rc == 2
