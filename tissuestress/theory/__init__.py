"""Theory: dual-state Soft Glassy Rheology, power-law fits, and the paper's values.

This layer owns the models and numbers that stand apart from any data: the dual-state SGR
model of the paper (:mod:`.sgr`), size-distribution fits with intervals (:mod:`.powerlaw`) and
the one table of the paper's values with where each is stated (:mod:`.paper`). It imports only
:mod:`tissuestress.util`; the simulator's analyses and the reports use it.
"""

from __future__ import annotations

from tissuestress.theory import paper, powerlaw, sgr

__all__ = ["paper", "powerlaw", "sgr"]
