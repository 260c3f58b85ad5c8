"""Batches of movies: find the movies in the paths a user gives, run each, resume.

Discovery
---------
Each PATH is one of:

* a movie file (TIFF stack, .npy/.npz, Zarr, or a single 2-D label/skeleton image);
* an edge table (.parquet or .csv with the columns of docs/data_model.md), used as is;
* a folder of frames: image/array files that are all single frames (2-D, or 2-D RGB) of one
  shape, read in natural order (t_2 before t_10);
* a folder of movies: a folder that holds sub-folders or Zarr arrays, or whose files are stacks
  (3-D non-RGB) or have different shapes. Each file and each sub-folder is then its own movie.
  A folder holding a single movie file is that movie.

A known stress next to a movie (``stress.csv`` in a frames folder or in a folder holding one
movie, or ``<movie>.stress.csv`` / ``<movie>_stress.csv`` beside a movie file) is its ground
truth. While scanning folders, the output folder itself, tissuestress result folders (a
``summary.json`` or ``failed.json`` beside the results, or a batch output folder marked with
``.tissuestress-output``) and hidden entries are never taken for input, and every folder and
file is visited once by its resolved path (a symbolic link to a folder already scanned, such as
``self -> .``, is skipped; links to other folders are followed once).

Results
-------
Every movie is run by :func:`tissuestress.workflow.pipeline.run` and its whole result folder
``OUTDIR/<name>/`` is written with :func:`tissuestress.io.atomic_dir`: into a hidden sibling,
then renamed into place, so the folder is always the complete output of exactly one run (a
killed run leaves the previous folder, or none; two runs into the same output never mix
files). ``summary.json`` records the run's *provenance*: a fingerprint of the input files (names,
sizes, modification times and a hash of the first and last 64 KiB of each, the stress file
included), every option, and the tissuestress version. ``resume`` skips a movie only when its
folder holds a ``summary.json`` with the same provenance and every file it lists, at the listed
size; anything else (another movie of the same name, other options, a failed or interrupted
run) is redone. A movie that fails gets a folder with ``failed.json`` (the error, its
provenance) and the others go on.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import tifffile
from PIL import Image

from tissuestress import __version__, io
from tissuestress.io import frame_files, is_edge_table, natural_key
from tissuestress.io.cellpose import is_seg_npy, read_seg_npy
from tissuestress.io.formats import is_zarr, tifffile_messages
from tissuestress.io.movies import skipped_files
from tissuestress.util import fork
from tissuestress.util import scheduler as dask_scheduler
from tissuestress.util.progress import progress_bar
from tissuestress.workflow import farm, runner

__all__ = ["MovieSpec", "BatchReport", "inputs_report", "annotate_inputs", "OutputExists",
           "classify_folder", "discover",
           "is_result_folder", "spec_files", "fingerprint", "provenance", "result_status",
           "check_output", "run_batch", "MARKER",
           "IMAGE_SUFFIXES", "ARRAY_SUFFIXES", "TABLE_SUFFIXES"]

IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp")
ARRAY_SUFFIXES = (".npy", ".npz")
TABLE_SUFFIXES = (".parquet", ".csv")
#: Empty file marking a batch output folder (never scanned as input).
MARKER = ".tissuestress-output"
#: Start method of the worker processes of ``run_batch(jobs > 1)``: "spawn" (safe with
#: threads and numba; each worker imports the package once).
MP_CONTEXT = "spawn"
#: Bytes hashed at the start and at the end of every input file for its fingerprint.
FINGERPRINT_BYTES = 65536


# ----------------------------------------------------------------------------- discovery


@dataclass
class MovieSpec:
    """One unit of work: a movie (or edge table) and where its result goes.

    Attributes
    ----------
    name : str
        Result name (unique in a batch): the folder ``outdir``.
    source : list of str
        One path (file or folder), or the frame files of one movie in order.
    kind : {"movie", "table"}
        A movie to read, or an edge table used as is.
    stress : str or None
        Path of the ground-truth stress table.
    outdir : str
        ``OUTDIR/<name>``.
    """

    name: str
    source: list[str]
    kind: str
    stress: str | None = None
    outdir: str = ""

    @property
    def input(self):
        """The source as the readers take it: its one path, or the list of frame files."""
        return self.source if len(self.source) > 1 else self.source[0]


def _frame_shape(path: Path):
    """Cheap shape of an image/array file without reading its pixels (None if unknown)."""
    suffix = path.suffix.lower()
    try:
        if suffix in (".tif", ".tiff"):
            with tifffile_messages(), tifffile.TiffFile(path) as tf:  # the run reports damage
                return tuple(tf.series[0].shape)
        if suffix == ".npy":
            if is_seg_npy(path):  # Cellpose: a pickled dict, read without running code
                return tuple(read_seg_npy(path).shape)
            return tuple(np.load(path, mmap_mode="r", allow_pickle=False).shape)
        if suffix in (".png", ".jpg", ".jpeg", ".bmp"):
            with Image.open(path) as im:
                w, h = im.size
                bands = len(im.getbands())
                return (h, w) if bands == 1 else (h, w, bands)
    except Exception:  # unreadable: let the reader report it
        return None
    return None


def _is_single_frame(shape) -> bool:
    if shape is None:
        return False
    return len(shape) == 2 or (len(shape) == 3 and shape[-1] in (3, 4) and shape[-2] > 4)


def _stress_for_file(p: Path) -> str | None:
    for cand in (p.with_name(p.stem + ".stress.csv"), p.with_name(p.stem + "_stress.csv")):
        if cand.is_file():
            return str(cand)
    return None


def is_result_folder(p) -> bool:
    """True for a folder tissuestress wrote: a movie's result (``summary.json`` or
    ``failed.json``), or a batch output folder (holding :data:`MARKER`)."""
    p = Path(p)
    if not p.is_dir():
        return False
    if (p / MARKER).is_file() or (p / "failed.json").is_file():
        return True
    return (p / "summary.json").is_file() and (p / "edges.parquet").is_file()


@dataclass
class _Scan:
    """State of one discovery: what was visited, what is excluded, what to tell the user."""

    exclude: Path | None
    seen: set = field(default_factory=set)
    notes: list = field(default_factory=list)
    skipped: list = field(default_factory=list)

    def skip(self, p, reason: str) -> None:
        """Record an entry left out: a note for the user and a row of inputs.json."""
        self.notes.append(f"{p}: {reason}")
        self.skipped.append({"path": str(p), "status": "skipped",
                             "reason": reason.removeprefix("skipped, ")})

    def visit(self, p: Path) -> bool:
        """False (with a note) when ``p`` must not be read: seen, the output, a result."""
        r = p.resolve()
        if self.exclude is not None and r == self.exclude:
            self.skip(p, "the output folder, not read as input")
            return False
        if r in self.seen:
            what = "link to a folder" if p.is_dir() else "file"
            self.skip(p, f"skipped, a {what} already read ({r})")
            return False
        if p.is_dir() and is_result_folder(p):
            self.skip(p, "a tissuestress result folder, not read as input")
            return False
        self.seen.add(r)
        return True


def classify_folder(folder: Path, *, _scan: _Scan | None = None) -> tuple[str, list[Path]]:
    """Decide what a folder holds: ``("frames", files)`` or ``("movies", entries)``.

    A folder of movies holds sub-folders or Zarr arrays, or files that are stacks (3-D,
    not RGB) or of different shapes; otherwise its image/array files are the frames of one
    movie. Edge tables (.parquet/.csv with frame, length and angle columns) are movies.
    Hidden entries, the batch output folder and tissuestress result folders are left out.
    """
    folder = Path(folder)
    entries = sorted((p for p in folder.iterdir() if not p.name.startswith(".")),
                     key=natural_key)
    here = folder.resolve()
    kept = []
    for p in entries:
        r = p.resolve()
        if _scan is not None and r == _scan.exclude:
            _scan.skip(p, "the output folder, not read as input")
        elif p.is_dir() and (r == here or r in here.parents):
            if _scan is not None:
                _scan.skip(p, f"skipped, a link to {r}, which holds it (a loop)")
        elif _scan is not None and p.is_dir() and r in _scan.seen:
            _scan.skip(p, f"skipped, a link to a folder already read ({r})")
        else:
            kept.append(p)
    entries = kept
    results = [p for p in entries if p.is_dir() and is_result_folder(p)]
    if _scan is not None:
        for p in results:
            _scan.skip(p, "a tissuestress result folder, not read as input")
    subdirs = [p for p in entries if p.is_dir() and p not in results]

    frame_like = set(frame_files(folder))  # beside Cellpose results: not their raw images
    files = [p for p in entries if p.is_file() and p in frame_like]
    tables = [p for p in entries if p.is_file() and is_edge_table(p)]
    if _scan is not None:
        _note_unused(entries, set(files) | set(tables), folder, _scan)
    if subdirs or tables:
        return "movies", subdirs + files + tables
    if not files:
        why = " (only tissuestress results)" if results else ""
        raise ValueError(f"{folder}: holds no image, array or edge-table files{why}")
    shapes = [_frame_shape(p) for p in files]
    if len(files) == 1:
        return "movies", files
    if all(_is_single_frame(s) for s in shapes) and len(set(shapes)) == 1:
        return "frames", files
    return "movies", files


def _note_unused(entries, used: set, folder: Path, scan: _Scan) -> None:
    """Say why each file of a folder that is not read is left out."""
    why = dict(skipped_files(folder))
    for p in entries:
        if not p.is_file() or p in used or _is_stress_file(p):
            continue
        scan.skip(p, "skipped, " + why.get(p, "not an image, array or edge-table file"))


def _is_stress_file(p: Path) -> bool:
    name = p.name.lower()
    return name == "stress.csv" or name.endswith((".stress.csv", "_stress.csv"))


def _describe(spec: MovieSpec) -> list[dict]:
    """The rows of inputs.json of one spec: its source(s) and its ground truth."""
    rows = []
    for src in map(Path, spec.source):
        if spec.kind == "table":
            what = "edge table"
        elif is_zarr(src):
            what = "Zarr store"
        elif src.is_dir():
            what = f"folder of frames ({len(frame_files(src))} files)"
        elif len(spec.source) > 1:
            what = "frame file"
        elif is_seg_npy(src):
            what = "Cellpose _seg.npy"
        else:
            what = f"movie file ({src.suffix.lower().lstrip('.') or 'no suffix'})"
        rows.append({"path": str(src), "status": "read", "as": what, "movie": spec.name})
    if spec.stress:
        rows.append({"path": spec.stress, "status": "read", "as": "ground-truth stress",
                     "movie": spec.name})
    return rows


def discover(paths, outdir, one_movie: bool = False, *,
             notes: list | None = None, inputs: list | None = None) -> list[MovieSpec]:
    """Turn the command-line PATHs into movie specifications (see the module docstring).

    Parameters
    ----------
    paths : sequence of path
        Movie files, edge tables, folders of frames or of movies.
    outdir : path
        The batch output folder: ``OUTDIR/<name>/`` per movie. It is never read as input.
    one_movie : bool
        The paths are the frame files of one movie, in the order given.
    notes : list, optional
        Receives one sentence per entry left out (the output folder, result folders, links
        to folders already scanned, files given twice, files that are not images, the raw
        images and outlines beside Cellpose results).
    inputs : list, optional
        Receives one dict per input (``path``, ``status`` "read" with ``as`` (what it was
        read as) and ``movie`` (its result name), or "skipped" with ``reason``), for
        ``OUT/inputs.json``.

    Returns
    -------
    list of MovieSpec
        Unique names and result folders.

    Raises
    ------
    ValueError
        A path that does not exist, an output folder that is one of the input folders, a
        folder without movies.
    """
    outdir = Path(outdir)
    out_r = outdir.resolve()
    for raw in paths:
        p = Path(raw)
        if p.is_dir() and p.resolve() == out_r:
            raise ValueError(f"the output folder {outdir} is the input folder {p}; results "
                             "must go to another folder (e.g. a new sub-folder)")
    scan = _Scan(exclude=out_r)
    specs: list[MovieSpec] = []
    if one_movie:
        files = [Path(p) for p in paths]
        missing = [str(p) for p in files if not p.is_file()]
        if missing:
            raise ValueError(f"one movie from frame files: not files: {missing}")
        parent = files[0].resolve().parent
        stress = parent / "stress.csv"
        specs.append(MovieSpec(parent.name or "movie", [str(p) for p in files], "movie",
                               str(stress) if stress.is_file() else None))
    else:
        for raw in paths:
            p = Path(raw)
            if not p.exists():
                raise ValueError(f"{p}: no such file or folder")
            r = p.resolve()
            if r in scan.seen:
                scan.skip(p, "given twice, read once")
                continue
            scan.seen.add(r)
            specs.extend(_specs_for(p, scan, top=True))
    if notes is not None:
        notes.extend(scan.notes)
    # unique result names
    seen: dict[str, int] = {}
    for s in specs:
        base = "".join(c if c.isalnum() or c in "-_." else "_" for c in s.name) or "movie"
        base = base.lstrip(".") or "movie"  # never a hidden result folder
        n = seen.get(base, 0)
        seen[base] = n + 1
        s.name = base if n == 0 else f"{base}_{n + 1}"
        s.outdir = str(outdir / s.name)
    if inputs is not None:
        inputs.extend(row for s in specs for row in _describe(s))
        inputs.extend(scan.skipped)
    return specs


def _specs_for(p: Path, scan: _Scan, top: bool = False) -> list[MovieSpec]:
    if p.is_file():
        if is_edge_table(p) or (top and p.suffix.lower() in TABLE_SUFFIXES):
            # a table named on the command line is meant as an edge table: if it is not
            # one, the run says which columns it lacks
            return [MovieSpec(p.stem, [str(p)], "table", _stress_for_file(p))]
        return [MovieSpec(p.stem, [str(p)], "movie", _stress_for_file(p))]
    if is_zarr(p):
        return [MovieSpec(p.stem, [str(p)], "movie", None)]
    kind, entries = classify_folder(p, _scan=scan)
    own_stress = p / "stress.csv"
    own = str(own_stress) if own_stress.is_file() else None
    if kind == "frames":
        return [MovieSpec(p.resolve().name, [str(p)], "movie", own)]
    out = []
    single = len(entries) == 1
    for e in entries:
        if not scan.visit(e):
            continue
        if e.is_dir() and not is_zarr(e):
            sub = _Scan(exclude=scan.exclude)
            try:
                sub_kind, _ = classify_folder(e, _scan=sub)
            except ValueError as exc:  # an empty sub-folder: say so, go on
                scan.skip(e, f"skipped, {str(exc).removeprefix(f'{e}: ')}")
                continue
            if sub_kind == "movies":  # nested folder of movies
                out.extend(_specs_for(e, scan))
                continue
            scan.notes.extend(sub.notes)  # what the frames folder leaves out
            scan.skipped.extend(sub.skipped)
            st = e / "stress.csv"
            out.append(MovieSpec(e.name, [str(e)], "movie", str(st) if st.is_file() else None))
        else:
            st = _stress_for_file(e) or (own if single else None)
            out.append(MovieSpec(e.stem, [str(e)], "table" if is_edge_table(e) else "movie",
                                 st))
    return out


# ----------------------------------------------------------------------------- provenance


def spec_files(spec: MovieSpec) -> list[tuple[str, Path]]:
    """The input files a movie's result depends on, as ``(name, path)`` pairs.

    Names are relative to the movie's folder (frames folder, Zarr store) or the file names
    (movie files, frame lists); the stress table is named ``"stress:<file name>"``.
    """

    out: list[tuple[str, Path]] = []
    for src in map(Path, spec.source):
        if src.is_dir():
            if is_zarr(src):
                files = sorted(q for q in src.rglob("*") if q.is_file())
            else:
                files = list(io.frame_files(src))
            out.extend((q.relative_to(src).as_posix(), q) for q in files)
        else:
            out.append((src.name, src))
    if spec.stress:
        out.append((f"stress:{Path(spec.stress).name}", Path(spec.stress)))
    return out


def fingerprint(files) -> dict:
    """A fingerprint of input files that changes when any of them does.

    Parameters
    ----------
    files : sequence of (name, path)
        As :func:`spec_files` returns.

    Returns
    -------
    dict
        ``digest`` (hex BLAKE2b of every file's name, size, modification time in ns and its
        first and last :data:`FINGERPRINT_BYTES` bytes), ``n_files`` and ``bytes`` (total
        size). Files beyond the first 1,000 (Zarr chunk stores) enter by name, size and time
        only. A file that cannot be read enters as missing.

    Notes
    -----
    Reading only the ends keeps the check cheap for movies of many GB; an edit in the
    middle of a file still changes its modification time. Copying the inputs without
    preserving times (``cp`` without ``-p``) therefore makes ``resume`` redo them: the safe
    side.
    """
    h = hashlib.blake2b(digest_size=16)
    total = 0
    for i, (name, path) in enumerate(files):
        h.update(name.encode() + b"\0")
        try:
            st = os.stat(path)
        except OSError:
            h.update(b"missing\0")
            continue
        total += st.st_size
        h.update(f"{st.st_size}:{st.st_mtime_ns}\0".encode())
        if i < 1000 and st.st_size:
            try:
                with open(path, "rb") as fh:
                    h.update(fh.read(FINGERPRINT_BYTES))
                    if st.st_size > FINGERPRINT_BYTES:
                        fh.seek(max(FINGERPRINT_BYTES, st.st_size - FINGERPRINT_BYTES))
                        h.update(fh.read(FINGERPRINT_BYTES))
            except OSError:
                h.update(b"unreadable\0")
    return {"digest": h.hexdigest(), "n_files": len(files), "bytes": total}


def provenance(spec: MovieSpec, options) -> dict:
    """What makes a movie's result: input fingerprint, every option, the tissuestress version.

    Parameters
    ----------
    spec : MovieSpec
    options : tissuestress.workflow.pipeline.Options

    Returns
    -------
    dict
        ``{"source": fingerprint(...), "options": options.to_dict(), "tissuestress": version}``
        (JSON-friendly; stored in ``summary.json`` and ``failed.json``).
    """

    return {"source": fingerprint(spec_files(spec)),
            "options": _result_options(options.to_dict()), "tissuestress": __version__}


#: Options that change how a movie is computed, not its result (left out of the provenance,
#: so that ``--resume`` with another ``--jobs`` keeps the finished movies).
EXECUTION_OPTIONS = ("threads", "max_pixels")


def _result_options(d: dict) -> dict:
    return {k: v for k, v in d.items() if k not in EXECUTION_OPTIONS}


def _differences(old: dict, new: dict) -> str:
    if old.get("source", {}).get("digest") != new["source"]["digest"]:
        return "the input files changed (or are another movie of the same name)"
    if old.get("tissuestress") != new["tissuestress"]:
        return f"made by tissuestress {old.get('tissuestress')}, this is {new['tissuestress']}"
    o, n = old.get("options", {}), new["options"]
    diff = [f"{k} {o.get(k)!r} -> {n[k]!r}" for k in n if o.get(k) != n[k]]
    return "other options: " + ", ".join(diff) if diff else "other options"


def result_status(spec: MovieSpec, prov: dict) -> tuple[str, str]:
    """Whether ``spec.outdir`` holds the finished result of this provenance.

    Returns
    -------
    status : {"done", "missing", "failed", "outdated", "incomplete"}
        ``"done"`` only when ``summary.json`` records the same provenance and every file it
        lists exists with the recorded size.
    reason : str
        Why it is not done (empty when done).
    """
    folder = Path(spec.outdir)
    if not folder.exists():
        return "missing", ""
    sj = folder / "summary.json"
    if sj.is_file():
        try:
            summary = json.loads(sj.read_text())
        except (OSError, ValueError):
            return "incomplete", "its summary.json is unreadable"
        old = summary.get("provenance")
        if not isinstance(old, dict):
            return "outdated", "made by a version that did not record its inputs"
        if isinstance(old.get("options"), dict):
            old = {**old, "options": _result_options(old["options"])}
        if old != prov:
            return "outdated", _differences(old, prov)
        for name, size in (summary.get("output_bytes") or {}).items():
            f = folder / name
            if not f.is_file() or f.stat().st_size != size:
                return "incomplete", f"{name} is missing or was changed"
        return "done", ""
    if (folder / "failed.json").is_file():
        try:
            err = json.loads((folder / "failed.json").read_text()).get("error", "")
        except (OSError, ValueError):
            err = ""
        return "failed", f"it failed before ({err})" if err else "it failed before"
    return "incomplete", "no summary.json"


class OutputExists(ValueError):
    """Result folders exist already and neither ``resume`` nor ``force`` was given."""

    def __init__(self, folders: list[str]):
        self.folders = folders
        shown = ", ".join(folders[:3]) + (f" and {len(folders) - 3} more"
                                           if len(folders) > 3 else "")
        super().__init__(f"results exist already: {shown}; pass resume=True to keep the "
                         "finished ones and redo the others, or force=True to overwrite them")


def check_output(outdir, specs: list[MovieSpec], *, resume: bool = False,
                 force: bool = False) -> None:
    """Refuse an output that cannot be written or that would overwrite results unasked.

    Raises
    ------
    NotADirectoryError
        ``outdir`` (or a movie's result path) exists and is not a folder.
    OutputExists
        Some ``OUTDIR/<name>`` exists and neither ``resume`` nor ``force`` is set.
    """
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise NotADirectoryError(f"{outdir}: exists and is a file; the output is a folder "
                                 "(one sub-folder per movie)")
    bad = [s.outdir for s in specs if Path(s.outdir).exists() and not Path(s.outdir).is_dir()]
    if bad:
        raise NotADirectoryError(f"{bad[0]}: exists and is a file where a movie's result "
                                 "folder goes")
    if not (resume or force):
        exist = [s.outdir for s in specs if Path(s.outdir).exists()]
        if exist:
            raise OutputExists(exist)


# ----------------------------------------------------------------------------- running










@dataclass
class BatchReport:
    """What a batch did.

    Attributes
    ----------
    results : list of dict
        Summaries of the movies run in this batch, in the order of the specs.
    failed : list of (MovieSpec, str)
        Movies that failed, with the message.
    skipped : list of MovieSpec
        Finished earlier with the same provenance (``resume``).
    redone : list of (MovieSpec, str)
        Movies whose earlier folder was not a finished result of this provenance, and why.
    not_run : list of MovieSpec
        Movies left undone because the batch was interrupted.
    interrupted : bool
        Ctrl-C (KeyboardInterrupt) stopped the batch; finished movies are kept.
    removed : list of Path
        Left-overs of dead writers removed from the output folder.
    """

    results: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    redone: list = field(default_factory=list)
    not_run: list = field(default_factory=list)
    interrupted: bool = False
    removed: list = field(default_factory=list)

    def __iter__(self):  # results, failed, skipped = run_batch(...) as before
        return iter((self.results, self.failed, self.skipped))


def run_batch(specs: list[MovieSpec], options, *, jobs: int = 1, resume: bool = False,
              force: bool = False, progress: bool = False, on_done: Callable | None = None,
              scheduler: str | None = None, chunk_frames: int | None = None,
              mp_context: str | None = None,
              scheduler_timeout: float | None = None) -> BatchReport:
    """Run every movie of a batch (serially, in processes, or on dask.distributed).

    Parameters
    ----------
    specs : list of MovieSpec
        From :func:`discover` (all with result folders under one output folder).
    options : tissuestress.workflow.pipeline.Options
    jobs : int
        Movies processed at once (separate processes) when no scheduler is given; with
        fewer movies than jobs, each movie's frames run in ``jobs // processes`` threads
        (``Options.threads``, results identical; left out of the provenance, like every
        option in :data:`EXECUTION_OPTIONS`).
    resume : bool
        Skip movies whose folder holds a finished result of the same provenance
        (:func:`result_status`); redo the others.
    force : bool
        Overwrite existing result folders. Without ``resume`` or ``force`` an existing one
        is refused (:class:`OutputExists`) before anything runs.
    progress : bool
        Progress: serial runs show each movie's frames; parallel and farmed runs one bar
        over the movies (a live bar on a terminal, a line about every 10 s otherwise).
    on_done : callable, optional
        ``on_done(spec, summary, error)`` as each movie finishes (in completion order).
    scheduler : str, optional
        Address of a dask.distributed scheduler (``tcp://HOST:PORT``): the movies (and
        chunks of ``chunk_frames`` frames of long movies) are farmed to its workers, see
        :mod:`tissuestress.workflow.farm`. The output folder must be on a filesystem the workers
        share.
    chunk_frames : int, optional
        With a scheduler: movies of more than this many frames are split into chunks of
        junction graphs (default :data:`tissuestress.workflow.farm.CHUNK_FRAMES`).
    mp_context : str, optional
        multiprocessing start method of the worker processes (``jobs > 1``; default
        :data:`MP_CONTEXT`).
    scheduler_timeout : float, optional
        Seconds to wait for the scheduler to answer (default
        :data:`tissuestress.workflow.farm.CONNECT_TIMEOUT`); then a ValueError names it.

    Returns
    -------
    BatchReport
        (Also unpacks as ``results, failed, skipped``.) After Ctrl-C, the movies finished
        so far are reported and ``interrupted`` is set; pending movies are cancelled.
    """

    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    report = BatchReport()
    if not specs:
        return report
    outdir = Path(specs[0].outdir).parent
    check_output(outdir, specs, resume=resume, force=force)
    _check_scheduler(scheduler, scheduler_timeout)  # before anything is written
    outdir.mkdir(parents=True, exist_ok=True)
    marker = outdir / MARKER
    if not marker.exists():
        marker.write_text("tissuestress batch output: never read as input\n")
    report.removed = io.clean_partial(outdir)
    provs = {s.name: provenance(s, options) for s in specs}
    todo = []
    for s in specs:
        if resume:
            status, why = result_status(s, provs[s.name])
            if status == "done":
                report.skipped.append(s)
                continue
            if status != "missing":
                report.redone.append((s, why))
        todo.append(s)

    def collect(item):
        spec, summary, err = item
        if err is None:
            report.results.append(summary)
        else:
            report.failed.append((spec, err))
        if on_done is not None:
            on_done(spec, summary, err)

    finished: set[str] = set()
    parallel = scheduler is not None or not (jobs == 1 or len(todo) <= 1)
    bar = progress_bar(None, total=len(todo), desc="movies", unit="movie") if (
        progress and parallel) else None

    def collect_once(item):
        if item[0].name not in finished:  # news of a movie can come twice after Ctrl-C
            finished.add(item[0].name)
            collect(item)
            if bar is not None:
                bar.update(1)

    try:
        if scheduler is not None:
            farm.run_movies(todo, options, provs, scheduler, collect_once,
                            chunk_frames=chunk_frames, connect_timeout=scheduler_timeout)
        elif jobs == 1 or len(todo) <= 1:
            if jobs > 1 and int(options.threads) == 1:  # one movie: its frames in threads
                options = replace(options, threads=jobs)
            for s in todo:
                if progress:
                    print(f"{s.name}: {s.source[0]}{' …' if len(s.source) > 1 else ''}",
                          file=sys.stderr)
                collect_once(runner.run_one(s, options, progress=progress, prov=provs[s.name]))
        else:
            _run_processes(todo, options, provs, jobs, mp_context or MP_CONTEXT, collect_once)
    except KeyboardInterrupt:
        report.interrupted = True
        # workers may have finished movies whose news had not arrived: look at the folders
        for s in todo:
            if s.name not in finished and result_status(s, provs[s.name])[0] == "done":
                summary = json.loads((Path(s.outdir) / "summary.json").read_text())
                collect_once((s, summary, None))
    if bar is not None:
        bar.close()
    report.not_run = [s for s in todo if s.name not in finished]
    order = {s.name: i for i, s in enumerate(specs)}
    report.results.sort(key=lambda s: order.get(s["name"], 0))
    return report


def inputs_report(inputs: list[dict], report: BatchReport) -> list[dict]:
    """The rows of :func:`discover` (``inputs``) with what became of each movie: ``result``
    ("done", "failed", "done earlier" with --resume, "not run" after Ctrl-C), ``read_as``
    (labels, skeleton or table) and ``error``."""
    outcome = {s.name: {"result": "not run"} for s in report.not_run}
    outcome.update({s.name: {"result": "done earlier"} for s in report.skipped})
    outcome.update({s.name: {"result": "failed", "error": err} for s, err in report.failed})
    for r in report.results:
        read = r.get("read") or {}
        outcome[r["name"]] = {"result": "done", "read_as": read.get("kind", r.get("input"))}
    return annotate_inputs(inputs, outcome)


def annotate_inputs(inputs: list[dict], outcome: dict) -> list[dict]:
    """The rows of :func:`discover` (``inputs``), each updated with the fields that
    ``outcome`` gives for its movie (``{movie: {"result": ..., "error": ...}}``); a
    ground-truth stress file gets the result but not ``read_as``."""
    out = []
    for row in inputs:
        row = dict(row)
        fields = dict(outcome.get(row.get("movie"), {}))
        if row.get("as") == "ground-truth stress":
            fields.pop("read_as", None)
        row.update(fields)
        out.append(row)
    return out


def _check_scheduler(scheduler, timeout) -> None:
    """ValueError for a scheduler address that cannot be one, or a timeout that is not > 0."""
    if isinstance(scheduler, str):
        dask_scheduler.check_address(scheduler)
    if timeout is not None:
        dask_scheduler.check_timeout(timeout)


def _worker_init(parent: int) -> None:  # pragma: no cover - runs in the worker processes
    """Worker set-up: Ctrl-C is the parent's business; exit when the parent is gone; no
    second process per movie (the workers already fill the cores)."""

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ[fork.ENV] = "0"

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(1.0)

    threading.Thread(target=watch, daemon=True).start()


def _run_processes(todo, options, provs, jobs, mp_context, collect) -> None:

    workers = min(jobs, len(todo), os.cpu_count() or 1)
    if jobs > workers and int(options.threads) == 1:  # fewer movies than jobs: frames in threads
        options = replace(options, threads=max(1, jobs // workers))
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(mp_context),
                             initializer=_worker_init, initargs=(os.getpid(),))
    try:
        futs = {ex.submit(runner.run_one, s, options, prov=provs[s.name]): s for s in todo}
        for f in as_completed(futs):
            try:
                collect(f.result())
            except Exception as exc:  # the worker process died (killed, out of memory)
                collect(runner.save_failure(futs[f], exc, provs[futs[f].name]))
    except KeyboardInterrupt:
        # stop every worker (they ignore SIGINT); the pool then fails what had not run. No
        # Future.cancel() here: the pool's manager thread sets BrokenProcessPool on every
        # pending future, and on a cancelled one that raised InvalidStateError in the thread
        # (a thread traceback after "interrupted")
        for f in futs:
            if f.done() and not f.cancelled() and f.exception() is None:
                collect(f.result())
        procs = list(getattr(ex, "_processes", {}).values())
        for p in procs:
            p.terminate()
        for p in procs:  # dead before the folders are looked at: nothing lands after
            p.join(10)
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        ex.shutdown(wait=True)
