"""Numba's on-disk cache: tell whether the first call of a kernel will compile it.

Every kernel is ``@njit(cache=True)``: its first call after installation compiles it (seconds)
and stores the machine code beside the source (``__pycache__``); later runs load it. Progress
bars use :func:`will_compile` to say so instead of showing a first frame that looks stuck.
"""

from __future__ import annotations

import os

__all__ = ["will_compile"]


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
