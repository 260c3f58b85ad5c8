"""One movie, one result folder: run a movie and write its folder whole, or its failure.

Used by the local batch runner (:mod:`tissuestress.workflow.batch`) and by the dask farm
(:mod:`tissuestress.workflow.farm`), so that both write the same folders.
"""

from __future__ import annotations

from pathlib import Path

from tissuestress import io
from tissuestress.workflow import pipeline

__all__ = ["error_message", "run_one", "save_result", "save_failure"]


def error_message(exc: BaseException) -> str:
    """A one-line message for a failed movie (no traceback; no type name for input and
    file errors)."""
    if isinstance(exc, ValueError):
        return str(exc)
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename or ""
        return f"{where}: {exc.strerror}" if where else exc.strerror
    return f"{type(exc).__name__}: {exc}"


def run_one(spec, options, *, prov: dict, progress: bool = False):
    """Run one movie and write its result folder; returns ``(spec, summary or None, error)``.

    The folder ``spec.outdir`` is replaced as a whole (:func:`tissuestress.io.atomic_dir`)
    by the finished result, or, when the movie fails (bad input, a bug, a full disk), by a
    folder holding only ``failed.json`` (the error and the provenance). If even that cannot be
    written, the folder is left as it was. A failure is returned as a message, so that one
    bad movie does not stop a batch.

    Parameters
    ----------
    spec : tissuestress.workflow.batch.MovieSpec
    options : tissuestress.workflow.pipeline.Options
    progress : bool
        Progress bar over frames.
    prov : dict
        :func:`tissuestress.workflow.batch.provenance` of the spec (recorded in the folder).
    """
    try:
        src = spec.input
        if spec.kind == "table":
            src_path, src = src, io.read_table(src)
            io.check_edge_table(src, where=str(src_path))
        res = pipeline.run(src, options, stress=spec.stress, name=spec.name, progress=progress,
                           spill_dir=Path(spec.outdir).parent)  # a big table: linked on save
        return save_result(spec, res, prov)
    except Exception as exc:  # one bad movie must not stop the batch
        return save_failure(spec, exc, prov)


def save_result(spec, res, prov: dict):
    """Write a finished movie's result folder whole; returns ``(spec, summary, None)``."""
    res.summary["source"] = spec.input
    res.summary["input"] = spec.kind
    res.summary["provenance"] = prov
    with io.atomic_dir(spec.outdir) as tmp:
        res.save(tmp)
    return spec, res.summary, None


def save_failure(spec, exc: BaseException, prov: dict):
    """Replace a failed movie's folder by one holding ``failed.json``; returns
    ``(spec, None, message)``."""
    msg = error_message(exc)
    try:
        with io.atomic_dir(spec.outdir) as tmp:
            io.write_json({"name": spec.name, "source": spec.source, "error": msg,
                           "error_type": type(exc).__name__, "provenance": prov,
                           "versions": io.versions()}, tmp / "failed.json")
    except OSError:
        pass
    return spec, None, msg
