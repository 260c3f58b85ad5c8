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

:class:`Stream` is the same for a stage that follows another one frame by frame (force inference
of each junction graph as the graphs come): a forked child applies one function to the items
sent to it, in order, and keeps its state between them; the results come back in the same
order, fetched whenever the caller has a moment (:meth:`Stream.poll`).

Where ``os.fork`` is missing (Windows), or when the environment variable
``TISSUESTRESS_FORK=0`` is set, :func:`start` runs the function at once in this process and
:meth:`Forked.result` gives the same answer (the serial path, also what the tests compare
with). Files a function writes in the child (figures) are written as they would be here.
"""

from __future__ import annotations

import collections
import gc
import multiprocessing
import os
import pickle
import queue
import signal
import sys
import threading
import time
import traceback
import warnings

from numba.core.compiler_lock import global_compiler_lock

__all__ = ["Forked", "Stream", "start", "enabled", "ENV"]

#: Environment variable: ``0`` (or ``no``, ``false``, ``off``) runs every stage in this process.
ENV = "TISSUESTRESS_FORK"


def enabled() -> bool:
    """True when stages may run in forked children (``os.fork`` exists and ``$TISSUESTRESS_FORK``
    does not turn it off)."""
    off = os.environ.get(ENV, "1").strip().lower() in ("0", "no", "false", "off")
    return hasattr(os, "fork") and not off


#: Held while a child is forked and its pipe ends are sorted out, so that no other thread of
#: this process forks meanwhile (its child would keep this child's pipe ends open).
_FORK_LOCK = threading.RLock()


def _fork() -> int:
    """``os.fork()`` with numba's compiler lock held, so that no other thread holds it at
    the fork: a child that inherited it held (another thread compiling, or loading a kernel
    from the cache) would wait for it forever. Released in both processes (in the child, the
    one thread is the copy of the one that took it). Call with ``_FORK_LOCK`` held."""
    sys.stdout.flush()
    sys.stderr.flush()
    global_compiler_lock.acquire()
    try:
        return os.fork()
    finally:
        global_compiler_lock.release()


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
        with _FORK_LOCK:
            r, w = os.pipe()
            pid = _fork()
            if pid != 0:
                os.close(w)
        if pid == 0:  # the child: compute, send, leave without running the parent's exit code
            os.close(r)
            code = 0
            try:
                _child_start()
                _, data = _packed(_call(fn, args, kwargs))
                with os.fdopen(w, "wb") as fh:
                    fh.write(data)
            except BaseException:  # noqa: BLE001 - never return into the parent's code
                code = 1
            finally:
                os._exit(code)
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
            return (False, _no_answer(status), [], None)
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


class Stream:
    """``fn`` applied to a stream of items, in order, in one forked child (or here, serially).

    The child keeps whatever state ``fn`` keeps between calls (it is called on every item in
    the order of :meth:`put`, in one process), so a stateful ``fn`` (e.g. one that starts each
    item from the previous item's answer) gives the same answers as the serial path. The
    caller sends items without waiting (:meth:`put`: a thread here writes them to the child's
    pipe); another thread takes the answers off the child's pipe as they come, so the child
    never waits for the caller; the caller takes them, in order, when it has a moment
    (:meth:`poll`), one by one (:meth:`get`) or all at the end (:meth:`close`). A call that
    raises ends the stream: its exception (with the child's traceback in its notes) is raised
    where its answer would have been returned. Warnings are re-issued here with each answer,
    as if ``fn`` had run here. The child is made by ``os.fork`` as in :func:`start` (so it
    also works in a daemonic process, e.g. a dask worker, where ``multiprocessing`` may not
    start children). Every fork here waits until no other thread holds numba's compiler
    lock, and no other thread of this process forks while a child's pipes are made.

    Parameters
    ----------
    fn : callable
        ``fn(item) -> answer``; items and answers must be picklable (the child is a copy of
        this process, so ``fn`` itself need not be).
    fork : bool, optional
        False: every :meth:`put` calls ``fn`` at once, here. Default :func:`enabled`.

    Attributes
    ----------
    cpu_s : float
        CPU seconds of the calls whose answers have been taken.
    in_flight : int
        Items sent whose answers have not been taken yet.
    """

    def __init__(self, fn, fork: bool | None = None):
        self.cpu_s = 0.0
        self.in_flight = 0
        self._fn = fn
        self._ready: collections.deque = collections.deque()  # serial path: answers
        self.pid = None
        if not (enabled() if fork is None else bool(fork)):
            return
        with _FORK_LOCK:
            items_r, items_w = multiprocessing.Pipe(duplex=False)
            answers_r, answers_w = multiprocessing.Pipe(duplex=False)
            pid = _fork()
            if pid != 0:
                items_r.close()
                answers_w.close()
        if pid == 0:  # the child: never returns into the caller's code
            code = 0
            try:
                items_w.close()
                answers_r.close()
                _stream_loop(fn, items_r, answers_w)
            except BaseException:  # noqa: BLE001 - a broken pipe, Ctrl-C: just end
                code = 1
            finally:
                os._exit(code)
        self.pid = pid
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()  # items to write; None: done
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()  # answers read; None: ended
        self._threads = [
            threading.Thread(target=_send, args=(items_w, self._outbox), daemon=True,
                             name="tissuestress-stream-writer"),
            threading.Thread(target=_receive, args=(answers_r, self._inbox), daemon=True,
                             name="tissuestress-stream-reader")]
        for th in self._threads:
            th.start()

    def put(self, item) -> None:
        """Send one item (returns at once; serially: ``fn(item)`` runs now). An item that
        cannot be pickled raises here and is not sent (serially too)."""
        if self.pid is None:
            pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)  # as the forked path would
            self._ready.append(_call(self._fn, (item,), {}))
        else:
            self._outbox.put(pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL))
        self.in_flight += 1

    def poll(self) -> list:
        """The answers that are ready now (possibly none), in order; never waits."""
        out = []
        while self.in_flight:
            if self.pid is None:
                done = self._ready.popleft()
            else:
                try:
                    done = self._unpack(self._inbox.get_nowait())
                except queue.Empty:
                    break
            out.append(self._take(done))
        return out

    def get(self):
        """The next answer (waits for it).

        Raises
        ------
        Exception
            What ``fn`` raised on that item, or ``RuntimeError`` when the child died
            without an answer (killed, out of memory) or none is due.
        """
        if not self.in_flight:
            raise RuntimeError("no answer is due: every item's answer has been taken")
        if self.pid is None:
            return self._take(self._ready.popleft())
        return self._take(self._unpack(self._inbox.get()))

    def close(self) -> list:
        """Every answer still due, in order; then the child exits."""
        out = [self.get() for _ in range(self.in_flight)]
        if self.pid is not None:
            self._outbox.put(pickle.dumps(_END))
            self._end(kill=False)
        return out

    def cancel(self) -> None:
        """Stop the child (if running) and forget the answers due."""
        self.in_flight = 0
        self._ready.clear()
        if self.pid is not None:
            self._end(kill=True)

    def _end(self, kill: bool):
        """Wait for the child (killed first with ``kill``) and the two threads."""
        pid, self.pid = self.pid, None
        if kill:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        _, status = os.waitpid(pid, 0)
        self._outbox.put(None)  # the writer ends (its pipe closed: the child is gone)
        for th in self._threads:
            th.join()
        return status

    def _unpack(self, data):
        if data is None:  # the pipe closed: the child ended without this answer
            status = self._end(kill=False)
            self.in_flight = 0
            raise _no_answer(status)
        return pickle.loads(data)

    def _take(self, done):
        self.in_flight -= 1
        ok, value, caught, cpu = done
        self.cpu_s += cpu or 0.0
        for message, category in caught:
            warnings.warn(message, category, stacklevel=3)
        if not ok:
            self.cancel()
            raise value
        return value

    def __del__(self):  # never fetched: no process left behind
        try:
            self.cancel()
        except Exception:  # noqa: BLE001 - interpreter shutting down
            pass


#: What :meth:`Stream.close` sends to end the child's loop.
_END = "tissuestress.util.fork.Stream: end"


def _send(conn, outbox) -> None:
    """The writer thread of a :class:`Stream`: each pickled item from ``outbox`` to the
    child's pipe, until None (then the pipe is closed) or the child is gone."""
    try:
        while (data := outbox.get()) is not None:
            conn.send_bytes(data)
    except OSError:  # the child has ended (killed, failed): nothing more to send
        pass
    finally:
        conn.close()


def _receive(conn, inbox) -> None:
    """The reader thread of a :class:`Stream`: each answer's bytes into ``inbox``, then None
    once the child has closed its end."""
    try:
        while True:
            inbox.put(conn.recv_bytes())
    except (EOFError, OSError):
        inbox.put(None)
    finally:
        conn.close()


def _no_answer(status: int) -> RuntimeError:
    """The error of a child that ended without an answer, with its exit code (negative: the
    signal that killed it) from ``os.waitpid``'s ``status``."""
    return RuntimeError(f"a worker process ended without an answer (exit status "
                        f"{os.waitstatus_to_exitcode(status)})")


def _child_start() -> None:
    """What every forked child does first: Ctrl-C ends it at once, and the collector skips
    what it inherits (scanning it would write to, and so copy, every page it shares with the
    parent)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    gc.freeze()


def _packed(out) -> tuple[bool, bytes]:
    """(ok, pickled) of a :func:`_call` outcome, for the parent; a value that cannot be
    pickled becomes a failure that says so."""
    try:
        return out[0], pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # noqa: BLE001 - an unpicklable result: say so
        return False, pickle.dumps((False, RuntimeError(f"result cannot be sent: {exc}"), [],
                                    out[3]))


def _stream_loop(fn, items, answers) -> None:
    """The child of a :class:`Stream`: ``fn`` on each item until the end mark, the end of
    the pipe or a failure, each answer pickled here (an answer that cannot be pickled is a
    failure, said so)."""
    _child_start()
    while True:
        try:
            item = pickle.loads(items.recv_bytes())
        except EOFError:
            return
        if isinstance(item, str) and item == _END:
            return
        ok, data = _packed(_call(fn, (item,), {}))
        answers.send_bytes(data)
        if not ok:
            return
