"""Fault test of the batch: kill a 20-movie run at random points, then ``--resume``.

The output folder starts with the results of an earlier run made with other options (stale:
``--resume`` must redo them all), or empty. A run is done once uninterrupted over a copy of the
stale output (the reference) while every *point* where a process can die with a visible
effect is counted: before and after each call of the pipeline, of every file writer, of every
rename and of every folder removal. Each trial forks a process that runs the same batch and
kills itself with SIGKILL or SIGINT (Ctrl-C) at one point drawn at random (seeded), or is
killed from outside after a random delay. Then:

* every movie folder the killed run left is complete and either equal to the reference (it
  finished) or, untouched, equal to the stale run: never a mix, never half a result;
* ``--resume`` skips exactly the finished ones and redoes every other one, after which all 20
  equal the reference and no temporary file or folder is left.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import random
import re
import shutil
import signal
import time

import pytest

from tests._batch_data import (
    FAST,
    assert_same_result,
    hidden_leftovers,
    infer,
    same_result,
    write_tables,
)
from tissuestress import io
from tissuestress.workflow import pipeline

N_MOVIES = 20
#: Options of the stale results the output starts with.
STALE = ("--delta-omega", "12")


class _Points:
    """Counts the points of a run; optionally kills the process at point ``kill_at``."""

    def __init__(self, kill_at: int | None = None, sig: int = signal.SIGKILL):
        self.n, self.kill_at, self.sig = 0, kill_at, sig

    def tick(self):
        self.n += 1
        if self.n == self.kill_at:
            os.kill(os.getpid(), self.sig)

    def wrap(self, fn):
        def wrapped(*a, **k):
            self.tick()
            out = fn(*a, **k)
            self.tick()
            return out

        return wrapped


def _install(points: _Points, setattr_=setattr) -> None:
    for mod, name in ((os, "rename"), (os, "replace"), (io, "write_table"),
                      (io, "write_json"), (pipeline, "run"), (shutil, "rmtree")):
        setattr_(mod, name, points.wrap(getattr(mod, name)))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """20 tiny movies, stale results, the uninterrupted results, the number of kill points."""
    root = tmp_path_factory.mktemp("faults")
    data = root / "data"
    write_tables(data, N_MOVIES)
    assert infer(data, "-o", root / "stale", *FAST, *STALE) == 0  # also compiles, imports
    shutil.copytree(root / "stale", root / "ref")
    points = _Points()
    mp_ = pytest.MonkeyPatch()
    try:
        _install(points, mp_.setattr)
        t0 = time.perf_counter()
        assert infer(data, "-o", root / "ref", *FAST, "--resume") == 0
        duration = time.perf_counter() - t0
    finally:
        mp_.undo()
    return {"data": data, "stale": root / "stale", "ref": root / "ref", "n_points": points.n,
            "duration": duration}


def _killed_run(data, out, kill_at, sig):  # the forked process
    _install(_Points(kill_at, sig))
    os._exit(infer(data, "-o", out, *FAST, "--resume"))


def _check_trial(ref, out, capsys, expected_codes, exitcode, stale=None):
    """The checks of one trial; returns how many movies the killed run had finished."""
    data, ref_dir = ref["data"], ref["ref"]
    assert exitcode in expected_codes, exitcode
    left = sorted(p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")) \
        if out.exists() else []
    finished = []
    for name in left:  # a finished result, or the untouched stale one: never a mix
        if same_result(out / name, ref_dir / name):
            finished.append(name)
        else:
            assert stale is not None, name
            assert_same_result(out / name, stale / name)
    capsys.readouterr()
    assert infer(data, "-o", out, *FAST, "--resume") == 0
    text = capsys.readouterr().out
    m = re.search(r"(\d+) done, (\d+) skipped", text)
    assert (int(m[1]), int(m[2])) == (N_MOVIES - len(finished), len(finished)), text
    for name in sorted(p.name for p in ref_dir.iterdir()
                       if p.is_dir() and not p.name.startswith(".")):
        assert_same_result(out / name, ref_dir / name)
    assert not hidden_leftovers(out)
    return len(finished)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kill_at_a_random_point_then_resume(reference, tmp_path, capsys, sig, seed):
    kill_at = random.Random(seed * 7919 + sig).randint(1, reference["n_points"])
    out = tmp_path / "out"
    shutil.copytree(reference["stale"], out)
    p = mp.get_context("fork").Process(target=_killed_run,
                                       args=(reference["data"], out, kill_at, sig))
    p.start()
    p.join(300)
    codes = (-signal.SIGKILL,) if sig == signal.SIGKILL else (130,)
    n_done = _check_trial(reference, out, capsys, codes, p.exitcode, stale=reference["stale"])
    print(f"kill point {kill_at}/{reference['n_points']} ({signal.Signals(sig).name}): "
          f"{n_done} of {N_MOVIES} movies finished before")


def _plain_run(data, out):
    os._exit(infer(data, "-o", out, *FAST))


@pytest.mark.parametrize("seed", [0, 1])
def test_kill_after_a_random_delay_then_resume(reference, tmp_path, capsys, seed):
    """SIGKILL from outside, into an empty output, at a moment drawn from the first 80 % of a
    run's duration."""
    out = tmp_path / "out"
    p = mp.get_context("fork").Process(target=_plain_run, args=(reference["data"], out))
    p.start()
    time.sleep(random.Random(seed).uniform(0.05, 0.8) * reference["duration"])
    os.kill(p.pid, signal.SIGKILL)
    p.join(60)
    _check_trial(reference, out, capsys, (-signal.SIGKILL, 0), p.exitcode)
