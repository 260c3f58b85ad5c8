"""Numba's on-disk cache: tell whether the first call of a kernel will compile it, and fill
the cache in a second process while the first one works.

Every kernel is ``@njit(cache=True)``: its first call after installation compiles it (seconds)
and stores the machine code beside the source (``__pycache__``); later runs load it. Progress
bars use :func:`will_compile` to say so instead of showing a first frame that looks stuck.
:func:`precompile_in_background` starts a second Python process on the kernels a run will
need later (tracking, bootstraps): on a first run they compile on the second core
while the first one imports, reads and extracts the junction graphs, and the run then loads
them from the cache (``benchmarks/bench_pipeline.py`` measures the cold start).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import subprocess
import sys
import time

from numba.core import sigutils

__all__ = ["will_compile", "precompile_in_background", "compile_kernels", "compile_here",
           "compile_split", "wait_background", "in_background", "process_running",
           "process_start_time"]


def will_compile(*dispatchers) -> bool:
    """True when some of these numba dispatchers have no entry in the on-disk cache yet.

    Parameters
    ----------
    *dispatchers : numba CPUDispatcher
        Functions decorated with ``@njit(cache=True)``.

    Returns
    -------
    bool
        False when every one is compiled in this process or indexed in its cache file (a
        stale index, after an edit of the source, still counts as cached), or when numba's
        internals cannot be inspected.
    """
    for d in dispatchers:
        if getattr(d, "signatures", None):
            continue  # already compiled in this process
        try:
            index = d._cache._cache_file._index_path
        except AttributeError:  # not a caching dispatcher, or numba internals changed
            return False
        if not os.path.exists(index):
            return True
    return False


def precompile_in_background(kernels):
    """Compile the uncached ones of ``kernels`` into numba's on-disk cache, in a new process.

    The process loads each kernel's module from its file, without the package (kernel
    modules import only numpy and numba), so that it starts compiling within a second.

    Parameters
    ----------
    kernels : sequence of (dispatcher, signature)
        numba ``@njit(cache=True)`` dispatchers and the signature each will be called with,
        as numba writes it (``"(int32[:, ::1], int64)"``), in the order they will be needed.

    Returns
    -------
    subprocess.Popen or None
        The compiling process (its output discarded; it exits when done), or None when every
        kernel is cached already. A kernel the run reaches before the process has cached it
        compiles in the run as it would have anyway: numba writes its cache atomically.
    """
    kernels = [(d, sig) for d, sig in kernels if will_compile(d)]
    if not kernels:
        return None
    todo = [_spec(d, sig) for d, sig in kernels]
    # this file's own code, run as a script: compile_kernels without importing the package
    code = ("import sys; exec(compile(open(sys.argv[1]).read(), sys.argv[1], 'exec')); "
            "sys.exit(1 if compile_kernels(sys.argv[2:]) else 0)")
    proc = subprocess.Popen([sys.executable, "-c", code, __file__, *todo],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _BACKGROUND[:] = [proc.pid, [d for d, _ in kernels], process_start_time(proc.pid)]
    return proc


#: ``[pid, dispatchers, start time]`` of the last background compile (:func:`wait_background`).
_BACKGROUND: list = []


def _stat_fields(pid: int) -> list[str] | None:
    """The fields of ``/proc/PID/stat`` after the command name (state first), or None."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def process_start_time(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot, from ``/proc``, as a string), or
    None (no such process, or no ``/proc``)."""
    f = _stat_fields(pid)
    return f[19] if f is not None and len(f) > 19 else None


def process_running(pid: int, start: str | None = None) -> bool:
    """True while process ``pid`` runs (not ended, not a zombie), whoever its parent is, and,
    given its ``start`` time, is still that process (not a new one with its reused pid)."""
    f = _stat_fields(pid)
    if f is not None:
        return f[0] not in ("Z", "X") and (start is None or (len(f) > 19 and f[19] == start))
    try:  # no /proc (macOS) or gone
        os.kill(pid, 0)
    except OSError:
        return False
    return True


def in_background(dispatcher) -> bool:
    """True when the last background compile (:func:`precompile_in_background`) is running
    and has this dispatcher to cache."""
    return bool(_BACKGROUND) and any(dispatcher is d for d in _BACKGROUND[1]) and process_running(
        _BACKGROUND[0], _BACKGROUND[2]) and will_compile(dispatcher)


def wait_background(dispatchers, timeout: float = 300.0) -> bool:
    """Wait while the last background compile (:func:`precompile_in_background`, started by
    this process or, before a fork, by its parent) is running and has some of these
    dispatchers still to cache: a forked worker then loads them instead of compiling them a
    second time.

    Returns
    -------
    bool
        True when none of ``dispatchers`` will compile now.
    """
    if not _BACKGROUND:
        return not will_compile(*dispatchers)
    pid, mine, start = _BACKGROUND
    todo = [d for d in dispatchers if any(d is m for m in mine)]
    end = time.monotonic() + float(timeout)
    while will_compile(*todo) and process_running(pid, start) and time.monotonic() < end:
        time.sleep(0.02)
    return not will_compile(*dispatchers)


def _spec(dispatcher, signature: str) -> str:
    """``module|file|function|signature`` of a dispatcher, for :func:`compile_kernels`."""
    f = dispatcher.py_func
    return "|".join([f.__module__, f.__code__.co_filename, f.__qualname__, signature])


def compile_kernels(specs) -> list[str]:
    """Compile kernels given as ``"module|file|function|signature"`` (cached on disk).

    A module not imported yet is loaded from its file under its own name (so that numba's
    cache entries are those the package will look up) without importing its package.

    Parameters
    ----------
    specs : sequence of str
        E.g. ``"pkg.kernels|/path/pkg/kernels.py|label_lut|(int32[:, ::1], int64)"``.

    Returns
    -------
    list of str
        The specs that failed to compile (bad module, name or signature), with the reason.
    """
    failed = []
    for spec in specs:
        try:
            mod, path, name, sig = spec.split("|", 3)
            if mod not in sys.modules:
                loader = importlib.util.spec_from_file_location(mod, path)
                module = importlib.util.module_from_spec(loader)
                sys.modules[mod] = module
                loader.loader.exec_module(module)
            # the cache is keyed by the signature as passed: a tuple of types, as a call does
            args, _ = sigutils.normalize_signature(sig)
            getattr(sys.modules[mod], name).compile(tuple(args))
        except Exception as exc:  # noqa: BLE001 - a background helper: report, go on
            failed.append(f"{spec}: {type(exc).__name__}: {exc}")
    return failed


def compile_here(kernels) -> list[str]:
    """Compile (or load from the cache) ``kernels`` in this process now, with the signatures
    given: the first call then finds them ready.

    Parameters
    ----------
    kernels : sequence of (dispatcher, signature)
        As for :func:`precompile_in_background`.

    Returns
    -------
    list of str
        The ones that failed (see :func:`compile_kernels`); they compile on first call.
    """
    return compile_kernels([_spec(d, sig) for d, sig in kernels])


def compile_split(here, there, wait_for=None):
    """Compile the kernels of a first run on two cores: ``there`` in a background process
    (:func:`precompile_in_background`, in order), ``here`` in this process meanwhile, then
    wait until the background has cached ``wait_for`` (the first of ``there`` that this
    process needs next). Nothing is done for kernels already cached.

    Parameters
    ----------
    here, there, wait_for : sequences of (dispatcher, signature)

    Returns
    -------
    subprocess.Popen or None
        The background process (None when everything of ``there`` is cached).
    """
    proc = precompile_in_background(there)
    if any(will_compile(d) for d, _ in here):
        compile_here(here)
    if proc is not None and wait_for:
        wait_background([d for d, _ in wait_for], timeout=120.0)
    return proc
