"""numba's on-disk cache: filled by a second process, then loaded (not compiled) here."""

from __future__ import annotations

import importlib.util
import os
import sys
import textwrap

import numpy as np
import pytest

from tests._helpers import voronoi_movie
from tissuestress.cli import infer
from tissuestress.junctions import graph, tracking, tracking_kernels
from tissuestress.util import fork, jit
from tissuestress.workflow import pipeline, stages

KERNEL = textwrap.dedent('''
    import numpy as np
    from numba import njit


    @njit(cache=True, nogil=True)
    def weighted_sum(a, w):
        s = 0.0
        for i in range(a.shape[0]):
            s += a[i] * w
        return s
''')


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def kernel_module(tmp_path, monkeypatch):
    """``make(source)``: the source written and loaded as a module of its own (an empty numba
    cache beside it), removed from ``sys.modules`` after the test."""
    monkeypatch.syspath_prepend(str(tmp_path))
    names = []

    def make(source):
        name = f"ts_jit_probe{len(names)}"
        path = tmp_path / f"{name}.py"
        path.write_text(source)
        names.append(name)
        return _load(path, name)

    try:
        yield make
    finally:
        for name in names:
            sys.modules.pop(name, None)


@pytest.fixture
def probe_kernel(kernel_module):
    """``weighted_sum`` of :data:`KERNEL`, in a module of its own with an empty cache."""
    return kernel_module(KERNEL).weighted_sum


def test_background_compile_fills_the_cache_that_the_call_then_loads(probe_kernel):
    k = probe_kernel
    assert jit.will_compile(k)
    proc = jit.precompile_in_background([(k, "(float64[::1], float64)")])
    assert proc is not None and proc.wait(timeout=300) == 0
    assert not jit.will_compile(k)
    assert k(np.arange(4.0), 0.5) == 3.0
    st = k.stats
    assert sum(st.cache_hits.values()) == 1 and not st.cache_misses  # loaded, not compiled
    # everything cached: no process
    assert jit.precompile_in_background([(k, "(float64[::1], float64)")]) is None


def test_compile_kernels_reports_bad_specs(tmp_path):
    path = tmp_path / "ts_jit_probe2.py"
    path.write_text(KERNEL)
    bad = [f"ts_jit_probe2|{path}|no_such_kernel|(float64[::1], float64)",
           f"ts_jit_probe2|{path}|weighted_sum|(not a type)"]
    try:
        failed = jit.compile_kernels(bad)
    finally:
        sys.modules.pop("ts_jit_probe2", None)
    assert len(failed) == 2
    assert "no_such_kernel" in failed[0] and "AttributeError" in failed[0]


SLOW_KERNEL = KERNEL.replace("weighted_sum", "slow_sum")


def test_compile_split_waits_for_the_background_then_loads(kernel_module):
    """One kernel compiled here, the other in the background: compile_split returns once the
    background one is cached, and both calls then load (no compile in this process)."""
    mod = kernel_module(KERNEL + SLOW_KERNEL.split("from numba import njit", 1)[1])
    here = [(mod.weighted_sum, "(float64[::1], float64)")]
    there = [(mod.slow_sum, "(float64[::1], float64)")]
    assert jit.will_compile(mod.weighted_sum, mod.slow_sum)
    proc = jit.compile_split(here, there, wait_for=there)
    assert proc is not None
    assert not jit.will_compile(mod.slow_sum)  # cached by the other process
    assert mod.slow_sum(np.arange(4.0), 2.0) == 12.0
    assert not mod.slow_sum.stats.cache_misses
    assert sum(mod.slow_sum.stats.cache_hits.values()) == 1
    assert mod.weighted_sum(np.arange(4.0), 0.5) == 3.0
    assert proc.wait(timeout=300) == 0
    # nothing left to do: no process, and waiting returns at once
    assert jit.compile_split(here, there, wait_for=there) is None
    assert jit.wait_background([mod.slow_sum])


def _specialised_by(kernels, run) -> list[str]:
    """Names of the kernels (compiled ahead with their listed signatures) to which ``run()``
    adds a specialisation: each would compile again on a first run. Other tests in the same
    process may have added specialisations of their own before; only new ones count."""
    assert not jit.compile_here(kernels)
    before = {d.py_func.__name__: set(d.signatures) for d, _ in kernels}
    run()
    return [d.py_func.__name__ for d, _ in kernels if set(d.signatures) != before[d.py_func.__name__]]


def test_infer_precompiles_the_signatures_the_graphs_call():
    """The junction-graph kernels compiled ahead by ``tissuestress infer`` have the types the
    extraction then calls them with, a read-only frame included (as a memory map gives it)."""
    frame = voronoi_movie(n_frames=1, shape=(120, 120), n_cells=40, seed=2)[0]
    frame.flags.writeable = False
    kernels = [*infer.GRAPH_KERNELS_HERE, *infer.GRAPH_KERNELS_THERE]
    assert _specialised_by(kernels, lambda: graph.extract(frame)) == []


def _tracked_run(seed):
    movie = voronoi_movie(n_frames=8, shape=(160, 160), n_cells=70, shear=0.08, seed=seed)
    res = pipeline.run(movie, pipeline.Options(n_boot=0, n_surrogates=49))
    assert res.t1 is not None


def test_t1_kernel_signatures_are_those_the_t1_search_calls(monkeypatch):
    """The T1 kernels compiled ahead have the types t1_events calls them with."""
    monkeypatch.setenv(fork.ENV, "0")
    assert _specialised_by(stages.T1_KERNELS, lambda: _tracked_run(4)) == []


def test_tracking_kernel_signatures_are_those_tracking_calls(monkeypatch):
    """The tracking kernels compiled ahead have the types the tracking calls them with."""
    monkeypatch.setenv(fork.ENV, "0")
    assert _specialised_by(infer.TRACKING_KERNELS, lambda: _tracked_run(5)) == []


def test_large_frame_kernel_signatures_are_those_tracking_calls(monkeypatch):
    """The nearest-cell kernels of frames of many cells (listed for the compile-cost
    benchmark) have the types the tracking calls them with (forced on a small movie)."""
    monkeypatch.setenv(fork.ENV, "0")
    monkeypatch.setattr(tracking, "KERNEL_MIN_CELLS", 0)  # small frames: the kernels anyway
    assert _specialised_by(tracking_kernels.LARGE_FRAME_KERNELS, lambda: _tracked_run(7)) == []


def test_event_kernel_signatures_are_those_neighbour_pairs_calls(monkeypatch):
    """The kernels between the cells and the T1 search, compiled ahead by ``tissuestress
    infer``, have the types the tracking stage calls them with (read-only table columns)."""
    monkeypatch.setenv(fork.ENV, "0")
    monkeypatch.setattr(tracking, "KERNEL_MIN_ROWS", 0)  # small movie: the kernels anyway
    assert _specialised_by(tracking_kernels.EVENT_KERNELS, lambda: _tracked_run(6)) == []


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this system")
def test_a_forked_worker_waits_for_the_background_compile(probe_kernel):
    """A process forked after the background compile started (it cannot wait for that
    process itself: not its child) waits until the kernel is cached, then loads it."""
    k = probe_kernel
    proc = jit.precompile_in_background([(k, "(float64[::1], float64)")])
    assert proc is not None

    def worker():
        ready = jit.wait_background([k])
        value = k(np.arange(4.0), 0.5)
        return ready, value, dict(k.stats.cache_hits), dict(k.stats.cache_misses)

    ready, value, hits, misses = fork.start(worker, fork=True).result()
    assert ready and value == 3.0 and sum(hits.values()) == 1 and not misses
    assert proc.wait(timeout=300) == 0


def test_an_edge_table_run_precompiles_no_tracking_kernel():
    """Edge tables are never tracked: a first run on tables only compiles the bootstrap
    kernel in the background, not the kernels that follow cells or find T1s."""
    opts = pipeline.Options()
    there, here = infer.later_kernels(opts, movies=False)
    names = {d.py_func.__name__ for d, _ in [*there, *here]}
    assert names == {"boot_cstar_kernel"}
    there, _ = infer.later_kernels(opts, movies=True)
    assert {d for d, _ in infer.TRACKING_KERNELS} <= {d for d, _ in there}


@pytest.mark.skipif(not os.path.exists(f"/proc/{os.getpid()}/stat"), reason="needs /proc")
def test_a_reused_pid_is_not_the_background_process():
    """The background compile is known by its pid and its start time: a process that now has
    the pid but started at another time is not it (a wait for it would hang 300 s)."""
    me = os.getpid()
    start = jit.process_start_time(me)
    assert start is not None and jit.process_running(me, start)
    assert not jit.process_running(me, str(int(start) - 1))
    assert jit.process_running(me)  # without a start time: any process with the pid
