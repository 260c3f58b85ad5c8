"""Workflow: one movie to one result bundle, batches of movies, and farming them to dask.

This layer owns orchestration, no science of its own: the pipeline (:mod:`.pipeline`: per-frame
processing, the result bundle with ``save``/``load``), its options built from the parameters of
every layer (:mod:`.options`), one movie to one result folder written whole
(:mod:`.runner`), movies found in paths and resumable batch runs (:mod:`.batch`), and the same on
dask.distributed workers (:mod:`.farm`). It may import every layer below it; only the CLI and
the napari plugin import it.
"""

from __future__ import annotations

from tissuestress.workflow import (
    batch,
    farm,
    options,
    pipeline,
    runner,
)
from tissuestress.workflow.pipeline import MovieResult, Options, process_frame, run

__all__ = ["batch", "farm", "options", "pipeline", "runner",
           "MovieResult", "Options", "process_frame", "run"]
