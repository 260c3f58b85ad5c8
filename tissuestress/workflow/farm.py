"""Batches on dask.distributed: movies, and chunks of frames of long movies, farmed to workers.

``tissuestress infer PATH... -o OUT --scheduler tcp://HOST:PORT`` (or
:func:`tissuestress.workflow.batch.run_batch` with ``scheduler=``) sends the work to the workers of a
running dask scheduler, the engine :mod:`tissuestress.sim.sweep` uses for simulations:

* a movie of at most ``chunk_frames`` frames (and every edge table) is one task,
  :func:`tissuestress.workflow.batch.run_one`, which writes the movie's whole result folder at once
  (:func:`tissuestress.io.atomic_dir`);
* a longer movie is cut into chunks of ``chunk_frames`` frames: one task per chunk computes the
  junction graphs of its frames (:func:`graph_chunk`, the movie read lazily with
  :func:`tissuestress.io.open_movie`, only the chunk's frames) and writes them as parts into
  the hidden folder ``OUT/.<movie>.chunks-<fingerprint>/``; one more task, depending on all
  of them, joins the parts, runs the inference and writes the result folder
  (:func:`finish_chunks`), equal to a run of the whole movie in one piece (timings aside).

The parts make a long movie resumable: a chunk whose part exists (same fingerprint of inputs
and options) is not recomputed, neither after a worker is lost (dask gives the lost worker's
tasks to another worker; only the chunk it was computing is redone) nor by a later
``--resume`` run after the client itself was stopped. The parts are removed once the movie's
result is written.

The workers write into ``OUT`` themselves, so ``OUT`` must be a path every worker sees (a
shared filesystem), and tissuestress must be installed on every worker.
"""

from __future__ import annotations

import json
import shutil
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from tissuestress import io
from tissuestress.io.edgefile import EdgeFile, EdgeWriter
from tissuestress.junctions import graph
from tissuestress.util import scheduler as dask_scheduler
from tissuestress.util.optional import optional_import
from tissuestress.workflow import pipeline, runner

__all__ = ["CHUNK_FRAMES", "plan", "graph_chunk", "finish_chunks", "run_movies"]

#: Default length of a chunk of frames (a movie with more frames is split).
CHUNK_FRAMES = 16
#: Seconds to wait for the scheduler to answer (connect and handshake) by default.
CONNECT_TIMEOUT = dask_scheduler.CONNECT_TIMEOUT


def _parts_dir(spec, prov: dict) -> Path:
    out = Path(spec.outdir)
    return out.parent / f".{out.name}.chunks-{prov['source']['digest'][:12]}"


def _open(spec, options):
    return pipeline.open_movie(spec.input, options)


def plan(spec, options, chunk_frames: int = CHUNK_FRAMES):
    """How a movie is farmed: ``None`` (one task) or its chunks as ``(start, stop)`` pairs.

    Parameters
    ----------
    spec : tissuestress.workflow.batch.MovieSpec
    options : tissuestress.workflow.pipeline.Options
    chunk_frames : int
        Frames per chunk; movies of at most this many frames are one task.

    Returns
    -------
    list of (int, int) or None
        Frame ranges (indices into the movie) covering every frame once, in order.
    """
    if spec.kind == "table":
        return None
    try:
        with _open(spec, options) as movie:
            n = len(movie)
    except ValueError:
        return None  # unreadable: run_one reports it in the movie's words
    if n <= chunk_frames:
        return None
    return [(a, min(a + chunk_frames, n)) for a in range(0, n, chunk_frames)]


def graph_chunk(spec, options, prov: dict, start: int, stop: int) -> str:
    """Junction graphs of frames ``start:stop`` of a movie, written as a part (a task).

    Returns
    -------
    str
        Path of the part's record (``<start>-<stop>.json``, written last); an existing
        record of the same provenance is returned without recomputing.
    """

    parts = _parts_dir(spec, prov)
    stem = f"{start:08d}-{stop:08d}"
    rec_path = parts / f"{stem}.json"
    if rec_path.is_file():
        try:
            if json.loads(rec_path.read_text()).get("provenance") == prov:
                return str(rec_path)
        except (OSError, ValueError):
            pass
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with _open(spec, options) as movie:
            opts = pipeline.with_movie_units(options, movie)
            table, records = pipeline.graph_movie(movie[start:stop], opts)
    io.write_table(table, parts / f"{stem}.edges.parquet")
    io.write_table(records, parts / f"{stem}.frames.parquet")
    io.write_json({"start": start, "stop": stop, "provenance": prov,
                   "graph_s": time.perf_counter() - t0,
                   "warnings": pipeline.messages(caught)},
                  rec_path)
    return str(rec_path)


def finish_chunks(spec, options, prov: dict, records: list[str]):
    """Join a movie's parts, infer, write its result folder (a task); ``run_one``'s return.

    Parameters
    ----------
    spec, options, prov
        As for :func:`tissuestress.workflow.batch.run_one`.
    records : list of str
        The parts' records (:func:`graph_chunk`), in frame order.

    Returns
    -------
    (spec, summary or None, error or None)
    """

    try:
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with _open(spec, options) as movie:  # the same decisions as the chunks'
                opts = pipeline.with_movie_units(options, movie)
                info = movie.info
        open_s = time.perf_counter() - t0
        tables, frames, extra, graph_s = [], [], [], 0.0
        for r in records:
            rec = json.loads(Path(r).read_text())
            stem = Path(r).name[: -len(".json")]
            tables.append(Path(r).with_name(f"{stem}.edges.parquet"))
            frames.append(io.read_table(Path(r).with_name(f"{stem}.frames.parquet")))
            extra.extend(rec.get("warnings", []))
            graph_s += float(rec.get("graph_s", 0.0))
        table = _join_tables(tables, opts, Path(spec.outdir).parent)
        recs = pd.concat(frames, ignore_index=True)
        src = spec.input
        res = pipeline.from_graphs(
            table, recs, opts, source=src, info=info, stress=spec.stress, name=spec.name,
            timings={"open_s": open_s, "graph_s": graph_s},
            extra_warnings=pipeline.messages(caught) + extra)
        res.summary["timings"]["chunks"] = len(records)  # how it ran, like the timings
        return runner.save_result(spec, res, prov)
    except Exception as exc:  # one bad movie must not stop the batch
        return runner.save_failure(spec, exc, prov)


def _join_tables(paths, options, spill_dir):
    """The parts' edge tables joined in frame order: one DataFrame, or, when together they
    are larger than ``options.max_table_mb``, one Parquet file
    (:class:`tissuestress.io.edgefile.EdgeFile` in a hidden folder of ``spill_dir``) written a
    part at a time."""

    limit = options.max_table_mb
    if limit is not None and sum(EdgeFile(p).nbytes for p in paths) > 1e6 * float(limit):
        writer = EdgeWriter(spill_dir)
        try:
            for p in paths:
                writer.write(io.read_table(p))
            out = writer.close()
        except BaseException:
            writer.discard()
            raise
        if out is not None:
            return out
    return graph.tables_concat([io.read_table(p) for p in paths],
                               pixel_size=options.length_scale)


def run_movies(todo, options, provs: dict, scheduler, collect: Callable, *,
               chunk_frames: int | None = None, connect_timeout: float | None = None) -> None:
    """Farm movies to a dask scheduler; ``collect((spec, summary, error))`` as each ends.

    Parameters
    ----------
    todo : list of tissuestress.workflow.batch.MovieSpec
    options : tissuestress.workflow.pipeline.Options
    provs : dict
        :func:`tissuestress.workflow.batch.provenance` of each spec, by name.
    scheduler : str or dask.distributed.Client
        Address (``tcp://HOST:PORT``) or a connected client (left open).
    collect : callable
    chunk_frames : int, optional
        Default :data:`CHUNK_FRAMES`.
    connect_timeout : float, optional
        Seconds to wait for the scheduler at an address to answer (default
        :data:`CONNECT_TIMEOUT`); then a ValueError names the address.

    Notes
    -----
    A task lost with its worker is redone by dask on another worker; a task that fails for
    good (the movie's input, or a worker killed every time it runs it) is recorded as the
    movie's failure (``failed.json``) and the others go on. Ctrl-C cancels every pending task.
    """

    as_completed = optional_import("dask.distributed", "farming to a dask scheduler").as_completed

    chunk = int(chunk_frames or CHUNK_FRAMES)
    if chunk < 1:
        raise ValueError(f"chunk_frames must be >= 1, got {chunk_frames}")
    own = isinstance(scheduler, str)
    timeout = CONNECT_TIMEOUT if connect_timeout is None else connect_timeout
    client = dask_scheduler.connect(scheduler, timeout) if own else scheduler
    futures: dict = {}
    try:
        for s in todo:
            prov = provs[s.name]
            ranges = plan(s, options, chunk)
            if ranges is None:
                f = client.submit(runner.run_one, s, options, prov=prov, pure=False,
                                  key=f"movie-{s.name}-{prov['source']['digest'][:12]}")
            else:
                parts = [client.submit(graph_chunk, s, options, prov, a, b, pure=False,
                                       key=f"chunk-{s.name}-{a}-{prov['source']['digest'][:12]}")
                         for a, b in ranges]
                f = client.submit(finish_chunks, s, options, prov, parts, pure=False,
                                  key=f"finish-{s.name}-{prov['source']['digest'][:12]}")
            futures[f] = s
        for f in as_completed(list(futures), loop=client.loop):
            s = futures[f]
            try:
                item = f.result()
            except Exception as exc:  # lost for good (KilledWorker, ...): record, go on
                item = runner.save_failure(s, exc, provs[s.name])
            collect(item)
            if item[2] is None:  # finished: its parts are no longer needed
                for p in Path(s.outdir).parent.glob(f".{Path(s.outdir).name}.chunks-*"):
                    shutil.rmtree(p, ignore_errors=True)
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    finally:
        if own:
            client.close()
