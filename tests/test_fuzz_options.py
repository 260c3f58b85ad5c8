"""Fuzz: the doors of units, command-line options and simulator options. Each case ends in a
clear error or a correct result, checked against an independent computation, inside a child
process with a memory limit and a deadline (tests/fuzzing.py)."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import tifffile
from fuzzing import CHILD_MEMORY, CLI_LOOP, ROOT, assert_clean, run_child
from test_fuzz_readers import label_movie

UNITS_CHILD = """
    import json, math
    from hypothesis import HealthCheck, Phase, given, settings, strategies as st
    from tissuestress.io import parse_quantity
    from tissuestress.io.formats import QUANTITY_RANGE
    FACTOR = {"length": {"": 1.0, "um": 1.0, "µm": 1.0, "nm": 1e-3, "mm": 1e3},
              "time": {"": 1.0, "s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0}}
    bad = []
    n = {"ok": 0, "refused": 0}

    def check(text, kind, expect):
        try:
            got = parse_quantity(text, kind)
        except ValueError as exc:
            n["refused"] += 1
            if expect is not None:
                bad.append([text, kind, "refused a valid value", str(exc)])
            elif repr(text) not in str(exc) and str(text) not in str(exc):
                bad.append([text, kind, "message without the input", str(exc)])
            return
        except Exception as exc:
            bad.append([text, kind, type(exc).__name__, str(exc)])
            return
        n["ok"] += 1
        if expect is None or not math.isclose(got, expect, rel_tol=1e-12):
            bad.append([text, kind, "wrong value", got, expect])

    @settings(max_examples=300, deadline=None, database=None, derandomize=True,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(kind=st.sampled_from(["length", "time"]),
           value=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                           st.floats(1e-8, 1e10)),
           unit=st.sampled_from(["", "um", "µm", "nm", "mm", "s", "ms", "min", "h", "parsec",
                                 "  ", "m s"]),
           space=st.booleans())
    def numbers(kind, value, unit, space):
        text = f"{value!r}{' ' if space else ''}{unit}"
        factor = FACTOR[kind].get(unit.strip())
        lo, hi = QUANTITY_RANGE[kind]
        expect = None
        if factor is not None and math.isfinite(value) and value > 0:
            v = value * factor
            expect = v if lo <= v <= hi else None
        check(text, kind, expect)

    @settings(max_examples=150, deadline=None, database=None, derandomize=True,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(kind=st.sampled_from(["length", "time"]), text=st.text(max_size=12))
    def garbage(kind, text):
        try:
            float(text)
            return  # numbers are the other case's
        except ValueError:
            pass
        check(text, kind, None) if not any(c.isdigit() for c in text) else None

    numbers()
    garbage()
    print(json.dumps({"n": n, "bad": bad[:5], "n_bad": len(bad)}))
"""


def test_units_are_parsed_exactly_or_refused_with_the_input_named():
    """Hypothesis: numbers (NaN, inf, 1e308, subnormals) with known, unknown or no units:
    the value in µm or s equals value x the unit's factor when it lies in the plausible
    range, else a ValueError that quotes the input."""
    res = run_child(UNITS_CHILD, timeout=90)
    assert_clean(res)
    got = res["data"]
    assert got is not None, res["err"][-3000:]
    assert got["n_bad"] == 0, got["bad"]
    assert got["n"]["ok"] > 10 and got["n"]["refused"] > 30, got


#: name: (argv after the command, the words of the clear error)
CLI_CASES = {
    "jobs 0": (["infer", "{data}", "-o", "{out}/a", "--jobs", "0"], "--jobs must be >= 1"),
    "pixel-size huge": (["infer", "{data}", "-o", "{out}/b", "--pixel-size", "1e308"],
                        "outside the plausible"),
    "pixel-size unit": (["infer", "{data}", "-o", "{out}/c", "--pixel-size", "3 parsec"],
                        "unknown length unit"),
    "frame-interval inf": (["infer", "{data}", "-o", "{out}/d", "--frame-interval", "inf"],
                           "'inf' must be a finite number > 0"),
    "max-pixels 0": (["infer", "{data}", "-o", "{out}/e", "--max-pixels", "0"],
                     "--max-pixels must be an integer >= 1"),
    "scheduler garbage": (["infer", "{data}", "-o", "{out}/f", "--scheduler", "garbage"],
                          "--scheduler garbage: not a scheduler address"),
    "scheduler-timeout 0": (["infer", "{data}", "-o", "{out}/g", "--scheduler",
                             "tcp://127.0.0.1:9", "--scheduler-timeout", "0"],
                            "--scheduler-timeout must be > 0"),
    "chunk-frames 0": (["infer", "{data}", "-o", "{out}/h", "--scheduler", "tcp://127.0.0.1:9",
                        "--chunk-frames", "0"], "--chunk-frames must be >= 1"),
    "sim p0 4.5": (["simulate", "--n-cells", "16", "--p0", "4.5", "-o", "{out}/s1"],
                   "where the Voronoi model often does not relax"),
    "sim gamma 1e308": (["simulate", "--n-cells", "16", "--p0", "3.7", "--gamma-max", "1e308",
                         "-o", "{out}/s2"], "more than 1e308 steps"),
    "sim dgamma 1e-300": (["simulate", "--n-cells", "16", "--p0", "3.7", "--gamma-max", "1e10",
                           "--dgamma", "1e-300", "-o", "{out}/s3"], "more than --max-steps"),
    "sim 1e7 cells": (["simulate", "--n-cells", "10000000", "--p0", "3.7", "-o", "{out}/s4"],
                      "GB, more than this machine's memory"),
    "sim max-hours": (["simulate", "--n-cells", "400", "--p0", "3.7", "--gamma-max", "100",
                       "--max-hours", "0.01", "-o", "{out}/s5"], "more than --max-hours 0.01"),
    "sim nan p0": (["simulate", "--p0", "nan", "-o", "{out}/s6"], "--p0 must be > 0"),
    "sim max-unconverged -1": (["simulate", "--n-cells", "16", "--p0", "3.7",
                                "--max-unconverged", "-1", "-o", "{out}/s7"],
                               "--max-unconverged must be >= 0"),
}


def test_cli_options_at_their_extremes_are_refused_before_any_work(tmp_path):
    """Each extreme option of infer and simulate: exit 2 and a one-line error in the command
    line's words, at once (all 15 cases together within the child's deadline: nothing is
    minimised, allocated or waited for; 1e7 cells would need ~40 GB)."""
    data = tmp_path / "data.npy"
    np.save(data, np.kron(np.arange(1, 17).reshape(4, 4), np.ones((16, 16), int)))
    cases = {k: [a.format(data=data, out=tmp_path) for a in argv]
             for k, (argv, _) in CLI_CASES.items()}
    res = run_child(CLI_LOOP.format(cases=cases), timeout=120)
    assert_clean(res)
    got = res["data"]
    assert got is not None, res["err"][-3000:]
    for name, (_, words) in CLI_CASES.items():
        rc, err = got[name]
        assert rc == 2 and words in err, (name, rc, err)
        assert err.count("\n") == 1, (name, err)  # one line
    assert not any(p.name.startswith("s") for p in tmp_path.iterdir())  # no run folder


SIM_CHILD = """
    import json, math
    import numpy as np
    from hypothesis import HealthCheck, Phase, given, settings, strategies as st
    from tissuestress import sim
    from tissuestress.sim.shear import DGAMMA_MAX, MAX_STEPS, P0_MAX
    bad = []
    n = {"ok": 0, "refused": 0}
    finite = st.floats(allow_nan=True, allow_infinity=True)

    @settings(max_examples=400, deadline=None, database=None, derandomize=True,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(p0=st.one_of(finite, st.floats(0.1, 6.0)), gamma=st.one_of(finite, st.floats(1e-4, 10)),
           dgamma=st.one_of(finite, st.floats(1e-6, 1.0)), n_cells=st.integers(-5, 10**9),
           kappa=st.one_of(finite, st.floats(0, 10)))
    def config(p0, gamma, dgamma, n_cells, kappa):
        valid = (math.isfinite(p0) and 0 < p0 <= P0_MAX and math.isfinite(gamma) and gamma > 0
                 and math.isfinite(dgamma) and 0 < dgamma <= DGAMMA_MAX
                 and math.isfinite(kappa) and kappa >= 0
                 and gamma / dgamma <= MAX_STEPS + 0.5 and round(gamma / dgamma) >= 1)
        try:
            cfg = sim.ShearConfig(p0=p0, gamma_max=gamma, dgamma=dgamma, kappa_a=kappa)
        except ValueError:
            n["refused"] += 1
            if valid:
                bad.append(["refused", p0, gamma, dgamma, kappa])
            return
        except Exception as exc:
            bad.append([type(exc).__name__, str(exc), p0, gamma, dgamma])
            return
        n["ok"] += 1
        if not valid or cfg.n_steps != round(gamma / dgamma):
            bad.append(["accepted", p0, gamma, dgamma, kappa])
        try:
            est = cfg.check_resources(n_cells)
            if not (n_cells >= 1 and est["seconds"] <= cfg.max_hours * 3600):
                bad.append(["resources accepted", n_cells, est])
        except ValueError:
            pass
        except Exception as exc:
            bad.append([type(exc).__name__, str(exc), n_cells])

    config()
    print(json.dumps({"n": n, "bad": bad[:5], "n_bad": len(bad)}))
"""


def test_simulator_options_are_validated_before_any_int_conversion():
    """Hypothesis over p0, strains (NaN, inf, 1e308, subnormal steps), kappa_A and N: a
    ShearConfig is made exactly when the plan is valid (n_steps = round(gamma/dgamma)), its
    resource check never raises anything but ValueError, and no OverflowError escapes."""
    res = run_child(SIM_CHILD, timeout=90)
    assert_clean(res)
    got = res["data"]
    assert got is not None, res["err"][-3000:]
    assert got["n_bad"] == 0, got["bad"]
    assert got["n"]["ok"] > 20 and got["n"]["refused"] > 100, got


def test_simulate_that_does_not_relax_stops_and_exits_non_zero(tmp_path):
    """FIRE capped at 5 iterations converges nowhere: simulate stops after 2 such steps, keeps
    what it ran, says why and exits 1."""
    out = tmp_path / "run"
    res = run_child(argv=["simulate", "--n-cells", "16", "--p0", "3.7", "--gamma-max", "0.1",
                          "--dgamma", "0.01", "--max-iter", "5", "--max-unconverged", "2",
                          "--no-progress", "-o", out], timeout=120)
    assert_clean(res)
    assert res["rc"] == 1, res["err"][-2000:]
    assert "2 minimisations in a row did not converge" in res["err"]
    assert "--max-iter" in res["err"] and "p0 = 3.7" in res["err"]
    params = json.loads((out / "params.json").read_text())["params"]
    assert params["stopped"].startswith("stopped at step 1 of 10")


def test_ctrl_c_during_a_jobs_batch_exits_130_without_a_traceback(tmp_path):
    """SIGINT while two worker processes run movies: exit 130, 'interrupted', no thread
    traceback (the pool's manager thread used to die with InvalidStateError)."""
    data = tmp_path / "data"
    data.mkdir()
    for i in range(12):
        tifffile.imwrite(data / f"m{i:02d}.tif", label_movie(t=6, size=96, n=40, seed=i))
    out = tmp_path / "out"
    env = {"PYTHONPATH": f"{ROOT}:{ROOT / 'plugins'}"}

    def limits():
        resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY, CHILD_MEMORY))

    proc = subprocess.Popen([sys.executable, "-m", "tissuestress", "infer", str(data), "-o",
                             str(out), "--jobs", "2", "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **env},
                            preexec_fn=limits)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (
            out.is_dir() and any((p / "summary.json").is_file() for p in out.iterdir())):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    try:
        stdout, stderr = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("no exit within 60 s of Ctrl-C")
    if proc.returncode == 0:
        pytest.skip("the batch finished before Ctrl-C arrived")
    assert proc.returncode == 130, stderr[-2000:]
    assert_clean({"out": stdout, "err": stderr})
    assert "interrupted" in stderr + stdout
