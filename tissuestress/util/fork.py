"""Work on the second core: a function run in a forked copy of the process, its result
fetched later.

A run of ``tissuestress infer`` has stages that do not need each other's results for a while:
the cells can be followed through the movie while its junction graphs are extracted, the T1s
found while the movie's stress is inferred, half of the figures drawn while the other half is
(after the tables are written). :func:`start` runs such a stage in a child made by ``os.fork``: the
child starts at once (no new interpreter, no imports: it is a copy of this process, the
arrays it reads shared copy-on-write), computes, sends its result back through a pipe
(pickled) and exits; :meth:`Forked.result` returns it, re-raising the child's exception and
re-issuing its warnings, in their order, as if the function had run here. Threads would not
do: the stages are Python code that holds the interpreter lock.

Where ``os.fork`` is missing (Windows), or when the environment variable
``TISSUESTRESS_FORK=0`` is set, :func:`start` runs the function at once in this process and
:meth:`Forked.result` gives the same answer (the serial path, also what the tests compare
with). Files a function writes in the child (figures) are written as they would be here.
"""

from __future__ import annotations

import gc
import os
import pickle
import signal
import sys
import time
import traceback
import warnings

__all__ = ["Forked", "start", "enabled", "ENV"]

#: Environment variable: ``0`` (or ``no``, ``false``, ``off``) runs every stage in this process.
ENV = "TISSUESTRESS_FORK"


def enabled() -> bool:
    """True when stages may run in forked children (``os.fork`` exists and ``$TISSUESTRESS_FORK``
    does not turn it off)."""
    off = os.environ.get(ENV, "1").strip().lower() in ("0", "no", "false", "off")
    return hasattr(os, "fork") and not off


class Forked:
    """A function running in a forked child (or run at once, serially); see :func:`start`.

    Attributes
    ----------
    pid : int or None
        The child's process id (None on the serial path, or once it has been waited for).
    cpu_s : float or None
        CPU seconds the function took (in the child, or here on the serial path), known
        after :meth:`result`.
    """

    def __init__(self, fn, args, kwargs, fork: bool):
        self.pid = None
        self.cpu_s = None
        self._fd = None
        self._done = None  # (ok, value, warnings, cpu_s) once known
        if not fork:
            self._done = _call(fn, args, kwargs)
            self.cpu_s = self._done[3]
            return
        r, w = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: compute, send, leave without running the parent's exit code
            os.close(r)
            code = 0
            try:
                signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends the child at once
                # the collector skips what the child inherits: scanning it would write to
                # (and so copy) every page the child shares with the parent
                gc.freeze()
                out = _call(fn, args, kwargs)
                try:
                    data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
                except Exception as exc:  # noqa: BLE001 - an unpicklable result: say so
                    data = pickle.dumps((False, RuntimeError(f"result cannot be sent: {exc}"),
                                         [], out[3]))
                with os.fdopen(w, "wb") as fh:
                    fh.write(data)
            except BaseException:  # noqa: BLE001 - never return into the parent's code
                code = 1
            finally:
                os._exit(code)
        os.close(w)
        self.pid, self._fd = pid, r

    def result(self):
        """The function's return value (waits for the child).

        Raises
        ------
        Exception
            What the function raised (with the child's traceback in its message's notes), or
            ``RuntimeError`` when the child died without an answer (killed, out of memory).
        """
        if self._done is None:
            self._done = self._receive()
        ok, value, caught, self.cpu_s = self._done
        for message, category in caught:
            warnings.warn(message, category, stacklevel=2)
        self._done = (ok, value, [], self.cpu_s)  # warnings are issued once
        if not ok:
            raise value
        return value

    def _receive(self):
        with os.fdopen(self._fd, "rb") as fh:
            data = fh.read()
        self._fd = None
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        if not data:
            return (False, RuntimeError(f"a worker process ended without an answer (exit "
                                        f"status {status})"), [], None)
        return pickle.loads(data)

    def cancel(self) -> None:
        """Stop the child (if still running) and forget its result."""
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self.pid, 0)
            self.pid = None
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._done = (True, None, [], self.cpu_s)

    def __del__(self):  # a result never fetched: no zombie left behind
        try:
            self.cancel()
        except Exception:  # noqa: BLE001 - interpreter shutting down
            pass


def _call(fn, args, kwargs):
    """``(ok, value or exception, [(message, category)], cpu seconds)`` of ``fn(*args, **kw)``,
    its warnings recorded (every one: the caller decides which to keep)."""
    c = time.process_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            value, ok = fn(*args, **kwargs), True
        except Exception as exc:  # noqa: BLE001 - re-raised by Forked.result
            exc.add_note("(in a worker process)\n" + traceback.format_exc())
            value, ok = exc, False
    return ok, value, [(w.message, w.category) for w in caught], time.process_time() - c


def start(fn, *args, fork: bool | None = None, **kwargs) -> Forked:
    """Run ``fn(*args, **kwargs)`` in a forked child; fetch it with :meth:`Forked.result`.

    Parameters
    ----------
    fn : callable
        Any function: the child is a copy of this process, so closures and open arrays
        need not be picklable; its result (and exception) must be.
    *args, **kwargs
        Its arguments.
    fork : bool, optional
        False: run now, here. Default :func:`enabled`.

    Returns
    -------
    Forked
        Call :meth:`Forked.result` (or :meth:`Forked.cancel`) exactly once.

    Notes
    -----
    The child must not use what cannot be shared across a fork: an open file it would read
    with the parent (a file offset is shared: open it again in the child), a connection, a
    GUI.
    """
    return Forked(fn, args, kwargs, enabled() if fork is None else bool(fork))
