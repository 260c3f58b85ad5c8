"""Reports: the figures of a result and of the validation, drawn from tables alone.

This layer owns what a person looks at: matplotlib figures of the stress inference, forces,
maps and tracking (:mod:`.figures`) and of the paper's reproduction (:mod:`.validation_figures`),
the batch report in the browser (:mod:`.html`: ``OUT/index.html`` and a page per movie,
built from the saved result folders) and the validation report's page (:mod:`.validation`:
docs/validation.md from its summary JSON). Figures are drawn from result tables (never
recomputed) and written atomically. It may import
every layer below it (util, theory, io, junctions, stress, sim), never workflow or cli.
"""

from __future__ import annotations

from tissuestress.report import figures, html, validation, validation_figures

__all__ = ["figures", "html", "validation", "validation_figures"]
