"""Extract the junction graph of segmented movies and write their edge tables.

PATHs are what ``tissuestress infer`` takes (movie files, folders of frames, folders of
movies, or with --one-movie the frame files of one movie; see below); skeleton images (white
junction lines) are converted to labels; frames are streamed (:func:`tissuestress.io.open_movie`). Each movie's edge table (docs/data_model.md: one row
per cell-cell edge per frame) is written atomically, with a JSON record of the parameters,
versions, input fingerprint and per-frame counts next to it (<table>.json):

* -o EDGES.parquet (or .csv): the one movie of the PATHs goes to that file;
* -o FOLDER: every movie goes to FOLDER/<movie>.parquet (``tissuestress infer FOLDER`` then
  reads them all). A movie that fails leaves FOLDER/<movie>.failed.json and the others go on.

Existing tables are refused unless --force is given.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tissuestress import io
from tissuestress.cli.inputs import (
    GRAPH_OPTIONS,
    add_input_arguments,
    add_option_arguments,
    find_movies,
    options_from_args,
    words_of,
)
from tissuestress.workflow import batch, pipeline, runner

HELP = "label movies -> junction graph edge tables (Parquet/CSV)"

TABLE_SUFFIXES = (".parquet", ".csv")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``tissuestress graph`` to its sub-parser."""

    add_input_arguments(parser)
    parser.add_argument("-o", "--output", required=True, metavar="EDGES",
                        help="edge table to write (.parquet or .csv) for one movie, or a "
                             "folder: FOLDER/<movie>.parquet per movie")
    add_option_arguments(parser, GRAPH_OPTIONS)
    parser.add_argument("--force", action="store_true", help="overwrite existing tables")


def _graph_one(spec, opts, out, *, progress: bool, stream) -> str:
    """Junction graphs of one movie -> ``out`` (+ ``out.json``); returns the line to print."""

    out = Path(out)
    prov = batch.provenance(spec, opts)
    movie = pipeline.open_movie(spec.input, opts)  # frames streamed
    info = movie.info
    t0 = time.perf_counter()
    with movie:
        table, records = pipeline.graph_movie(movie, opts, progress=progress)
    seconds = time.perf_counter() - t0
    for n in info.notes:  # e.g. how the axes were read
        print(f"note: {spec.name}: {n}", file=stream)
    for t, msg in zip(records["frame"], records["message"], strict=True):
        if msg:
            print(f"warning: {spec.name}: frame {t}: no edges ({msg})", file=stream)
    io.write_table(table, out)
    io.write_json({
        "command": "graph", "name": spec.name, "input": spec.input, "kind": info.kind,
        "reason": info.reason, "shape": list(movie.shape), "format": info.format,
        "units": info.units, "notes": list(info.notes), "parameters": opts.to_dict(),
        "provenance": prov, "seconds": seconds, "n_rows": len(table),
        "frames": records.to_dict(orient="records"), "versions": io.versions(),
    }, out.with_name(out.name + ".json"))
    n_int = int(table.interior.sum())
    return (f"{out}: {len(table)} edges ({n_int} interior) in {movie.shape[0]} frame(s), "
            f"read as {info.kind}; {seconds:.2f} s")


def run(args: argparse.Namespace) -> int:
    """Run ``tissuestress graph`` with the parsed flags; returns the exit code (0 = success)."""

    out = Path(args.output)
    one_file = out.suffix.lower() in TABLE_SUFFIXES
    if not one_file and out.suffix and not out.is_dir():
        raise ValueError(f"-o {out}: an edge table ends in .parquet or .csv; any other name "
                         "is a folder (one table per movie)")
    if one_file and out.is_dir():
        raise ValueError(f"-o {out}: is a folder; name a .parquet/.csv file or drop the suffix")
    if not one_file and out.exists() and not out.is_dir():
        raise ValueError(f"-o {out}: is a file; name a .parquet/.csv table or a folder")
    opts = options_from_args(args)
    rows: list[dict] = []
    specs = find_movies(args, out, inputs=rows)
    tables = [s for s in specs if s.kind == "table"]
    for s in tables:
        print(f"note: {s.source[0]}: already an edge table, skipped", file=sys.stderr)
    specs = [s for s in specs if s.kind != "table"]
    if not specs:
        raise ValueError("no movie to graph in the given paths")
    if one_file and len(specs) > 1:
        raise ValueError(f"-o {out}: one table file, but the PATHs hold {len(specs)} movies "
                         f"({', '.join(s.name for s in specs[:4])}…); give a folder instead")
    suffix = out.suffix.lower() if one_file else ".parquet"
    targets = [out] if one_file else [out / f"{s.name}{suffix}" for s in specs]
    exist = [t for t in targets if t.exists()]
    if exist and not args.force:
        shown = ", ".join(map(str, exist[:3])) + (" …" if len(exist) > 3 else "")
        raise ValueError(f"{shown}: exist(s) already; pass --force to overwrite")
    if not one_file:
        out.mkdir(parents=True, exist_ok=True)
        (out / batch.MARKER).touch()
    progress = not args.quiet
    n_failed = 0
    outcome = {s.name: {"result": "skipped", "reason": "already an edge table"} for s in tables}
    for spec, target in zip(specs, targets, strict=True):
        if progress and len(specs) > 1:
            print(f"{spec.name}: {spec.source[0]}{' …' if len(spec.source) > 1 else ''}",
                  file=sys.stderr)
        if one_file:  # a single movie: its error is the command's error
            print(_graph_one(spec, opts, target, progress=progress, stream=sys.stdout))
            continue
        try:
            print(_graph_one(spec, opts, target, progress=progress, stream=sys.stdout))
            target.with_name(target.stem + ".failed.json").unlink(missing_ok=True)
            outcome[spec.name] = {"result": "done"}
        except Exception as exc:  # one bad movie must not stop the others
            n_failed += 1
            msg = words_of(args)(runner.error_message(exc))
            outcome[spec.name] = {"result": "failed", "error": msg}
            print(f"FAILED {spec.name}: {msg}")
            try:
                io.write_json({"name": spec.name, "source": spec.source, "error": msg,
                               "versions": io.versions()},
                              target.with_name(target.stem + ".failed.json"))
            except OSError:
                pass
    if not one_file:  # what became of every input, beside the tables
        io.write_json({"inputs": batch.annotate_inputs(rows, outcome)}, out / "inputs.json")
    if n_failed:
        print(f"{n_failed} of {len(specs)} movie(s) failed; records in {out}/")
    return 1 if n_failed else 0

