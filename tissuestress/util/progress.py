"""Progress bars that read well on a terminal and in a log file."""

from __future__ import annotations

import logging
import sys

from tqdm.auto import tqdm

log = logging.getLogger("tissuestress")

__all__ = ["progress_bar"]
def progress_bar(iterable, **kwargs):
    """A tqdm progress bar; on a non-terminal (a log file, CI) one line at most every 10 s."""


    stream = kwargs.get("file") or sys.stderr
    if not getattr(stream, "isatty", lambda: False)():
        kwargs.setdefault("mininterval", 10.0)
        kwargs.setdefault("ascii", True)
    return tqdm(iterable, **kwargs)
