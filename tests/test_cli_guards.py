"""Values that can only fail or silently distort are refused up front: the
simulator's inputs, simulate's output folder, and the CLI's refusal before any work."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from tissuestress import cli, sim

SMALL = {"--n-cells": "16", "--gamma-max": "0.01", "--dgamma": "0.005"}
TINY = (*[x for kv in SMALL.items() for x in kv], "--no-progress")


def simulate(*args) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cli.main(["simulate", *map(str, args)])


@pytest.fixture
def no_simulation(monkeypatch):
    """Any minimisation or shear fails the test: the refusal must come before them."""
    def boom(*a, **k):
        raise AssertionError("the simulation ran before the options were checked")

    monkeypatch.setattr(sim, "minimize", boom)
    monkeypatch.setattr(sim, "random_state", boom)
    monkeypatch.setattr(sim, "shear", boom)


@pytest.mark.parametrize("flags, words", [
    (("--render", "0.5"), "--render 0.5: PX must be a number >= 1"),
    (("--p0", "-1"), "--p0 must be > 0"),
    (("--gamma-max", "1e6"), "more than --max-steps"),
    (("--gamma-max", "0.001"), "less than one step"),
    (("--modulus-every", "0"), "--modulus-every must be >= 1"),
    (("--render-every", "0", "--render", "5"), "--render-every must be >= 1"),
])
def test_options_that_can_only_fail_are_refused_before_the_run(
        tmp_path, capsys, no_simulation, flags, words):
    extra = dict(zip(flags[::2], flags[1::2], strict=True))
    args = {**SMALL, **extra}
    argv = [x for kv in args.items() for x in kv] + ["--no-progress"]
    if "--p0" not in extra:
        argv += ["--p0", "3.8"]
    assert simulate(*argv, "-o", tmp_path / "run") == 2
    err = capsys.readouterr().err
    assert words in err, err
    assert not (tmp_path / "run").exists()


def test_library_refuses_p0_not_positive():
    st = sim.random_state(16, seed=0)
    for p0 in (-1.0, 0.0):
        with pytest.raises(ValueError, match="p0 must be > 0"):
            sim.energy(st, p0)


def test_shear_refuses_an_absurd_plan_before_minimising(monkeypatch):
    st = sim.random_state(16, seed=0)
    import importlib

    shear_module = importlib.import_module("tissuestress.sim.shear")

    def boom(*a, **k):
        raise AssertionError("minimised before the plan was checked")

    monkeypatch.setattr(shear_module, "minimize", boom)
    with pytest.raises(ValueError, match=r"5e\+08 steps, more than max_steps"):
        sim.ShearConfig(p0=3.8, gamma_max=1e6)
    # a plan within max_steps but beyond the time limit: refused by shear before it minimises
    long = sim.ShearConfig(p0=3.8, gamma_max=1e3, max_steps=10**6, max_hours=0.1)
    est = long.estimate(st.n)["seconds"] / 3600
    assert est > 0.1
    with pytest.raises(ValueError, match=f"about {est:.3g} h of CPU, more than max_hours = 0.1"):
        sim.shear(st, long)
    from tissuestress.sim.shear import plan_steps

    assert plan_steps(1e6, 2e-3, max_steps=10**9) == 500_000_000  # on request


def test_state_far_from_the_box_is_refused_not_wrapped_to_the_origin():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 10, (100, 2))
    far = pos.copy()
    far[:5] += 1e17  # used to come out as (0, 0): every such cell at the origin
    with pytest.raises(ValueError, match="box lengths"):
        sim.State(far)
    near = pos.copy()
    near[:5] += 1e4 * 10  # 10^4 box lengths away: still wrapped exactly
    st = sim.State(near)
    np.testing.assert_allclose(st.positions[:5], pos[:5], atol=1e-9)


def test_simulate_into_a_used_folder_leaves_no_stale_files(tmp_path, capsys):
    out = tmp_path / "run"
    assert simulate(*TINY, "--p0", "3.8", "--render", "4", "-o", out) == 0
    assert (out / "movie.tif").is_file() and (out / "stress.csv").is_file()
    assert simulate(*TINY, "--p0", "3.9", "-o", out) == 2  # an earlier run: not unasked
    assert "--force" in capsys.readouterr().err
    assert simulate(*TINY, "--p0", "3.9", "-o", out, "--force") == 0
    files = sorted(p.name for p in out.iterdir())
    assert "movie.tif" not in files and "stress.csv" not in files  # not the old run's
    params = json.loads((out / "params.json").read_text())
    assert params["params"]["p0"] == 3.9
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    # a folder of other things is never replaced
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    assert simulate(*TINY, "--p0", "3.8", "-o", other, "--force") == 2
    assert "not an earlier simulate run" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "keep"
