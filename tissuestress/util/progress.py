"""Progress that reads well on a terminal and in a log file.

:func:`progress_bar` is the one progress helper of the package (the junction graphs, the
simulator's shear, sweeps, validation runs, batches of movies): on a terminal it is a live
tqdm bar; on anything else (a pipe, a log file, CI) it is a :class:`LineProgress`, which writes
one plain line (ending in a newline, no carriage returns) about every ``interval`` seconds and a
last one when it closes, so that ``command | cat`` or a scheduler's log holds a readable
history instead of hundreds of overwritten bar updates.
"""

from __future__ import annotations

import sys
import time

from tqdm.auto import tqdm

__all__ = ["LOG_INTERVAL", "LineProgress", "is_terminal", "progress_bar"]

#: Seconds between two progress lines off a terminal.
LOG_INTERVAL = 10.0


def is_terminal(stream) -> bool:
    """True when ``stream`` is an interactive terminal (``isatty()``), False otherwise."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def _duration(s: float) -> str:
    """``s`` seconds as ``12.3 s``, ``4 min 05 s`` or ``2 h 03 min``."""
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        return f"{int(s // 60)} min {int(s % 60):02d} s"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


class LineProgress:
    """A tqdm-like progress reporter that writes one line about every ``interval`` seconds.

    It supports the part of tqdm's interface the package uses: iteration over ``iterable``,
    :meth:`update`, :meth:`set_postfix`, :meth:`set_description`, :meth:`close` and the
    context-manager protocol. A line reads ``desc: 120/500 step (24%), 12.3 s, ETA 38.9 s,
    gamma=0.12`` (no total: ``desc: 120 step, 12.3 s``); the last one, at :meth:`close`,
    ends in ``done``.

    Parameters
    ----------
    iterable : iterable, optional
        Items to yield (``total`` defaults to its length when it has one).
    total : int, optional
        Number of units expected.
    desc : str
        Name of the task, at the start of every line.
    unit : str
        Name of one unit (``frame``, ``step``, ``run``).
    initial : int
        Units already done (e.g. resumed runs).
    file : text stream, optional
        Where to write (default ``sys.stderr``).
    interval : float
        Least seconds between two lines (default :data:`LOG_INTERVAL`).
    """

    def __init__(self, iterable=None, total=None, desc: str = "", unit: str = "it",
                 initial: int = 0, file=None, interval: float = LOG_INTERVAL):
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable) + int(initial)
        self.iterable = iterable
        self.total = None if total is None else int(total)
        self.desc = str(desc)
        self.unit = str(unit)
        self.n = int(initial)
        self.file = file if file is not None else sys.stderr
        self.interval = float(interval)
        self.postfix = ""
        self._n0 = self.n
        self._start = time.monotonic()
        self._last = self._start
        self._closed = False
        self.n_lines = 0

    def __iter__(self):
        if self.iterable is None:
            raise TypeError("LineProgress without an iterable cannot be iterated")
        try:
            for item in self.iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def __len__(self):
        return self.total if self.total is not None else len(self.iterable)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done; write a line if ``interval`` seconds have passed."""
        self.n += int(n)
        now = time.monotonic()
        if now - self._last >= self.interval:
            self._write(now)

    def set_postfix(self, ordered_dict=None, refresh: bool = True, **kwargs) -> None:
        """Values shown at the end of the next line (``key=value``); never writes by itself."""
        items = dict(ordered_dict or {}, **kwargs)
        self.postfix = ", ".join(f"{k}={_fmt(v)}" for k, v in items.items())

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        """Text shown at the end of the next line."""
        self.postfix = str(s)

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        """Change the task name at the start of the lines."""
        self.desc = "" if desc is None else str(desc)

    def refresh(self) -> None:
        """Kept for tqdm compatibility: lines are written on their own schedule."""

    def write(self, s: str) -> None:
        """Write a message line (tqdm.write's role)."""
        print(s, file=self.file, flush=True)

    def close(self) -> None:
        """Write the last line (once)."""
        if self._closed:
            return
        self._closed = True
        self._write(time.monotonic(), done=True)

    def line(self, now: float | None = None, done: bool = False) -> str:
        """The progress line as it would be written now."""
        now = time.monotonic() if now is None else now
        el = now - self._start
        head = f"{self.desc}: " if self.desc else ""
        if self.total:
            s = f"{head}{self.n}/{self.total} {self.unit} ({100.0 * self.n / self.total:.0f}%)"
        else:
            s = f"{head}{self.n} {self.unit}"
        s += f", {_duration(el)}"
        done_here = self.n - self._n0
        if not done and self.total and 0 < done_here and self.n < self.total:
            s += f", ETA {_duration(el / done_here * (self.total - self.n))}"
        if self.postfix:
            s += f", {self.postfix}"
        return s + (", done" if done else "")

    def _write(self, now: float, done: bool = False) -> None:
        print(self.line(now, done), file=self.file, flush=True)
        self._last = now
        self.n_lines += 1


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def progress_bar(iterable=None, *, total=None, desc: str = "", unit: str = "it",
                 initial: int = 0, file=None, interval: float = LOG_INTERVAL, **kwargs):
    """A live tqdm bar on a terminal; one plain line about every ``interval`` s otherwise.

    Parameters
    ----------
    iterable : iterable, optional
        Items to wrap (None: call ``update`` yourself).
    total : int, optional
        Units expected (default ``len(iterable)``).
    desc, unit : str
        Task and unit names.
    initial : int
        Units already done.
    file : text stream, optional
        Default ``sys.stderr``; whether it is a terminal decides the kind of bar.
    interval : float
        Seconds between two lines off a terminal.
    **kwargs
        More tqdm options (used on a terminal only).

    Returns
    -------
    tqdm.tqdm or LineProgress
        Both iterate, ``update``, ``set_postfix``, ``set_description`` and ``close``.
    """
    stream = file if file is not None else sys.stderr
    if is_terminal(stream):
        return tqdm(iterable, total=total, desc=desc, unit=unit, initial=initial, file=stream,
                    **kwargs)
    return LineProgress(iterable, total=total, desc=desc, unit=unit, initial=initial,
                        file=stream, interval=interval)
