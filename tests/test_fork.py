"""tissuestress.util.fork: a function run in a forked child gives what it gives here."""

from __future__ import annotations

import multiprocessing
import os
import pickle
import threading
import time
import warnings

import numba
import numpy as np
import pytest
from numba.core.compiler_lock import global_compiler_lock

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


class _RunningSum:
    """A stateful step: each answer depends on every item before it."""

    def __init__(self):
        self.total = 0.0

    def __call__(self, item):
        if isinstance(item, str) and item == "warn":
            warnings.warn("item warns", RuntimeWarning, stacklevel=2)
            return self.total, os.getpid()
        if isinstance(item, str) and item == "bad":
            raise ValueError("bad item")
        if isinstance(item, str) and item == "die":
            os._exit(4)
        if isinstance(item, str) and item == "unpicklable":
            return lambda: None, os.getpid()
        self.total += float(np.sum(item))
        return self.total, os.getpid()


@needs_fork
@pytest.mark.parametrize("use_fork", [True, False])
def test_stream_answers_in_order_with_state(use_fork):
    """A stream gives the running sums in order (the child keeps the step's state), the
    same forked and serial, with warnings re-issued at their item; poll never waits and
    close returns what is left."""
    rng = np.random.default_rng(3)
    items = [rng.standard_normal(50) for _ in range(40)]
    expect = np.cumsum([np.sum(a) for a in items])
    st = fork.Stream(_RunningSum(), fork=use_fork)
    got, pids = [], set()
    for a in items[:20]:
        st.put(a)
        for total, pid in st.poll():
            got.append(total)
            pids.add(pid)
    st.put("warn")
    for a in items[20:]:
        st.put(a)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rest = st.close()
    got += [total for total, _ in rest]
    pids |= {pid for _, pid in rest}
    assert st.in_flight == 0
    expect = np.r_[expect[:20], expect[19], expect[20:]]  # "warn" answers the sum so far
    np.testing.assert_allclose(got, expect, rtol=1e-12)
    assert [str(w.message) for w in caught] == ["item warns"]
    assert (os.getpid() not in pids) is use_fork and len(pids) == 1


@needs_fork
@pytest.mark.parametrize("use_fork", [True, False])
def test_stream_failure_is_raised_at_its_item(use_fork):
    """Answers before a failing item come back; the failure is raised where its answer
    would have been, with the child's traceback in its notes when forked."""
    st = fork.Stream(_RunningSum(), fork=use_fork)
    for item in (np.ones(3), np.ones(2), "bad", np.ones(4)):
        st.put(item)
    assert st.get()[0] == 3.0 and st.get()[0] == 5.0
    with pytest.raises(ValueError, match="bad item") as info:
        st.get()
    if use_fork:
        assert any("worker process" in n for n in getattr(info.value, "__notes__", []))
    with pytest.raises(RuntimeError, match="no answer is due"):
        st.get()


@needs_fork
def test_stream_child_dying_or_unpicklable_answer_is_said():
    st = fork.Stream(_RunningSum(), fork=True)
    st.put(np.ones(2))
    st.put("die")
    assert st.get()[0] == 2.0
    with pytest.raises(RuntimeError, match="without an answer"):
        st.get()
    st = fork.Stream(_RunningSum(), fork=True)
    st.put("unpicklable")
    with pytest.raises(RuntimeError, match="cannot be sent"):
        st.get()


@needs_fork
def test_stream_cancel_stops_the_child():
    st = fork.Stream(_RunningSum(), fork=True)
    for _ in range(5):
        st.put(np.ones(1000))
    pid = st.pid
    st.cancel()
    assert st.in_flight == 0 and st.pid is None
    with pytest.raises(ChildProcessError):  # ended and waited for: no such child left
        os.waitpid(pid, os.WNOHANG)


def _stream_in_child(q):
    st = fork.Stream(_RunningSum())
    for k in range(4):
        st.put(np.full(3, float(k)))
    q.put([total for total, _ in st.close()])


@needs_fork
def test_stream_runs_inside_a_daemonic_process():
    """dask's worker processes are daemonic, and multiprocessing refuses children there; a
    Stream forks on its own and works inside one."""
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_stream_in_child, args=(q,), daemon=True)
    p.start()
    got = q.get(timeout=60)
    p.join()
    assert got == [0.0, 3.0, 9.0, 18.0] and p.exitcode == 0


def _compile_and_run(x):
    """Compiles a new numba function (needs numba's compiler lock) and runs it."""
    return numba.njit(lambda a: a * 2 + 1)(x)


@needs_fork
def test_stream_forks_while_another_thread_holds_numba_compiler_lock():
    """A thread holding numba's compiler lock (compiling, or loading a kernel) while a
    stream forks: the fork waits for the lock, so the child does not inherit it held and
    can compile (before, the child waited for it forever)."""
    held = threading.Event()

    def hold():
        with global_compiler_lock:
            held.set()
            time.sleep(0.5)

    th = threading.Thread(target=hold)
    th.start()
    held.wait()
    st = fork.Stream(_compile_and_run, fork=True)
    th.join()
    st.put(20)
    answer = []
    getter = threading.Thread(target=lambda: answer.append(st.get()), daemon=True)
    getter.start()
    getter.join(timeout=60)
    if not answer:
        st.cancel()
    assert answer == [41]
    st.close()


@needs_fork
@pytest.mark.parametrize("use_fork", [True, False])
def test_stream_refuses_an_unpicklable_item_and_keeps_its_count(use_fork):
    st = fork.Stream(_RunningSum(), fork=use_fork)
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
        st.put(lambda: None)
    assert st.in_flight == 0
    st.put(np.ones(2))
    assert [a for a, _ in st.close()] == [2.0]
