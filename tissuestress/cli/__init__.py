"""The ``tissuestress`` command line: one module per sub-command, flags and printing only.

This layer owns the shell's words: parsing flags (:mod:`.app` builds the parser from the
sub-command modules :mod:`.infer`, :mod:`.graph`, :mod:`.simulate`, :mod:`.sweep`,
:mod:`.validate`), saying library messages as flags (:mod:`.words`), the flags shared by sub-commands
(:mod:`.inputs`, :mod:`.fire_flags`) and printing results. It holds
no science: every number comes from the layers below, which it may all import; nothing imports
it but the ``tissuestress`` entry point (:func:`main`).
"""

from __future__ import annotations

from tissuestress.cli import app, fire_flags, graph, infer, inputs, simulate, sweep, validate, words
from tissuestress.cli.app import main

__all__ = ["app", "fire_flags", "graph", "infer", "inputs", "simulate", "sweep", "validate",
           "words", "main"]
