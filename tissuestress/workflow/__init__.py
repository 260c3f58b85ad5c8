"""Workflow: one movie to one result bundle, batches of movies, and farming them to dask.

This layer owns orchestration, no science of its own: the pipeline (:mod:`.pipeline`: per-frame
processing and the one tail every input shares), its options built from the parameters of every
layer (:mod:`.options`), the edge table in memory or on disk behind one interface
(:mod:`.edgestore`), the frames' force inference chained in time and run beside the graphs
(:mod:`.frameforces`), the stages after the junction graphs (:mod:`.stages`), the result bundle
with ``save``/``load`` (:mod:`.result`), one movie to one result folder written whole
(:mod:`.runner`), movies found in paths and resumable batch runs (:mod:`.batch`), and the same on
dask.distributed workers (:mod:`.farm`). It may import every layer below it; only the CLI and
the napari plugin import it.
"""

from __future__ import annotations

from tissuestress.workflow import (
    batch,
    edgestore,
    farm,
    frameforces,
    options,
    pipeline,
    result,
    runner,
    stages,
)
from tissuestress.workflow.pipeline import MovieResult, Options, process_frame, run

__all__ = ["batch", "edgestore", "farm", "frameforces", "options", "pipeline", "result", "runner", "stages",
           "MovieResult", "Options", "process_frame", "run"]
