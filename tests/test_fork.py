"""tissuestress.util.fork: a function run in a forked child gives what it gives here."""

from __future__ import annotations

import os
import time
import warnings

import numpy as np
import pytest

from tissuestress.util import fork

needs_fork = pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this system")


def _work(a, scale=1.0):
    warnings.warn("first", UserWarning, stacklevel=2)
    warnings.warn("second", RuntimeWarning, stacklevel=2)
    return np.cumsum(a) * scale, os.getpid()


@needs_fork
@pytest.mark.parametrize("use_fork", [True, False])
def test_result_and_warnings_as_here(use_fork):
    """The child's value is the serial one; its warnings come back in order, with their
    class; the child is another process (and is waited for)."""
    a = np.arange(1000.0)  # shared by the fork, not sent
    job = fork.start(_work, a, fork=use_fork, scale=2.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        value, pid = job.result()
    np.testing.assert_array_equal(value, np.cumsum(a) * 2.0)
    assert [(str(w.message), w.category) for w in caught] == [
        ("first", UserWarning), ("second", RuntimeWarning)]
    assert (pid != os.getpid()) is use_fork
    assert job.pid is None and job.cpu_s >= 0.0


def _fails():
    raise ValueError("bad frame 3")


@needs_fork
def test_exception_is_raised_by_result():
    job = fork.start(_fails, fork=True)
    with pytest.raises(ValueError, match="bad frame 3") as info:
        job.result()
    assert any("worker process" in n for n in getattr(info.value, "__notes__", []))


def _dies():
    os._exit(3)


@needs_fork
def test_a_child_dying_without_answer_is_said():
    with pytest.raises(RuntimeError, match="without an answer"):
        fork.start(_dies, fork=True).result()


def _sleeps():
    time.sleep(60)


@needs_fork
def test_cancel_stops_the_child():
    job = fork.start(_sleeps, fork=True)
    pid = job.pid
    job.cancel()
    assert job.pid is None
    with pytest.raises(ChildProcessError):  # reaped: no zombie left
        os.waitpid(pid, os.WNOHANG)


def test_environment_turns_it_off(monkeypatch):
    monkeypatch.setenv(fork.ENV, "0")
    assert not fork.enabled()
    _, pid = fork.start(_work, np.ones(3)).result()
    assert pid == os.getpid()
