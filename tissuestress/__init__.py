"""tissuestress: infer mechanical stress in epithelia from segmented movies.

The package is organised in layers around one data model, the *edge table* (one row per
cell-cell junction per frame; docs/data_model.md), each layer importing only those below it::

    cli        the tissuestress command          workflow   pipeline, batches, dask farm
    report     figures                           sim        simulator and its analyses
    stress     inference, significance, forces   junctions  graphs, edge tables, tracking
    io         movies in, results out            theory     SGR, power laws, the paper
    util       numba cache, progress, optional dependencies

The names a user starts with are here::

    import tissuestress as ts
    movie = ts.open_movie("movie.tif")       # a lazy (T, H, W) label movie
    table = ts.edge_table(movie)             # one row per junction per frame
    result = ts.infer(table)                 # l*, ω*, R map, C*(t) with intervals
    res = ts.run("movie.tif")                # what ``tissuestress infer`` computes
"""

from __future__ import annotations

__version__ = "0.1.0"

from tissuestress import util, theory, io, junctions, stress, sim, report, workflow  # noqa: I001
from tissuestress.io import open_movie, read_frames
from tissuestress.junctions.graph import edge_table, extract
from tissuestress.stress.inference import infer
from tissuestress.workflow.pipeline import MovieResult, Options, run

__all__ = [
    "__version__",
    "util", "theory", "io", "junctions", "stress", "sim", "report", "workflow",
    "open_movie", "read_frames", "edge_table", "extract", "infer", "run", "Options",
    "MovieResult",
]
