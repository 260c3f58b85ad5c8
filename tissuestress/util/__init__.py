"""Utilities every layer may use: numba's cache, progress bars, optional dependencies.

This layer owns the small helpers that are not science: telling whether a numba kernel will
compile on first call (:mod:`.jit`), progress bars that read well on a terminal and in a log
(:mod:`.progress`), the one lazy loader of optional dependencies (:mod:`.optional`), the
type of a parameter specification, its default, unit, valid values and help stated once
(:mod:`.params`), a stage run in a forked second process (:mod:`.fork`), and a connection to a dask scheduler that never waits without a deadline
(:mod:`.scheduler`). It imports nothing from the rest of the package.
"""

from __future__ import annotations

from tissuestress.util import fork, jit, optional, params, progress, scheduler
from tissuestress.util.jit import will_compile
from tissuestress.util.optional import optional_import
from tissuestress.util.progress import progress_bar

__all__ = ["fork", "jit", "optional", "params", "progress", "scheduler", "will_compile",
           "optional_import", "progress_bar"]
