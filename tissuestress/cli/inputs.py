"""The input model shared by ``tissuestress infer`` and ``tissuestress graph``.

Both take the same PATHs (movie files, edge tables, folders of frames, folders of movies, or
with ``--one-movie`` the frame files of one movie), the same reading flags (``--kind``,
``--pixel-size``) and the same progress switch (a bar on by default, ``--quiet`` off); both
find the movies with :func:`tissuestress.workflow.batch.discover`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tissuestress.workflow import batch

PATHS_HELP = """\
Each PATH is one of:

* a movie file (TIFF stack, .npy/.npz, Zarr, or a single 2-D label/skeleton image);
* an edge table (.parquet or .csv with the columns of docs/data_model.md), used as is;
* a folder of frames: image/array files that are all single frames (2-D, or 2-D RGB) of one
  shape, read in natural order (t_2 before t_10);
* a folder of movies: a folder that holds sub-folders or Zarr arrays, or whose files are stacks
  (3-D non-RGB) or have different shapes. Each file and each sub-folder is then its own movie.
  A folder holding a single movie file is that movie.

The output folder, earlier tissuestress results and hidden files are never read as input, and
a folder reached twice through symbolic links is read once.
"""


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """PATHs, --one-movie, --kind, --pixel-size, --frame-interval, --quiet (and the old
    --progress)."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = PATHS_HELP
    parser.add_argument("paths", nargs="+", metavar="PATH",
                        help="movie file, edge table, folder of frames or folder of movies")
    parser.add_argument("--one-movie", action="store_true",
                        help="the PATHs are the frames of one movie, in the order given")
    parser.add_argument("--kind", choices=("auto", "labels", "skeleton"), default="auto",
                        help="how to read pixel values (default: decide per movie)")
    add_unit_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--progress", action="store_true", help=argparse.SUPPRESS)


def add_unit_arguments(parser: argparse.ArgumentParser) -> None:
    """``--pixel-size`` and ``--frame-interval`` (shared by infer and graph)."""
    parser.add_argument("--pixel-size", default=None, metavar="SIZE",
                        help="µm per pixel, e.g. 0.2 or 200nm (default: from the file's "
                             "ImageJ/OME metadata, else lengths in pixels)")
    parser.add_argument("--frame-interval", default=None, metavar="DT",
                        help="time between frames, e.g. 30 (s), 30s or 5min (default: from "
                             "the file's metadata, else time in frames)")


def output_folder(raw: str) -> Path:
    """The ``-o`` folder of a batch; refuses a file (or a name that looks like one)."""
    out = Path(raw)
    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {raw}: is a file; -o names a folder (one sub-folder per movie)")
    if not out.exists() and out.suffix.lower() in (".parquet", ".csv", ".json", ".tif",
                                                   ".tiff", ".npz", ".png"):
        raise ValueError(f"-o {raw}: looks like a file name; -o names a folder (one "
                         "sub-folder per movie)")
    return out


def find_movies(args: argparse.Namespace, outdir: Path, stream=None):
    """The movies of the PATHs (:func:`tissuestress.workflow.batch.discover`); notes to ``stream``."""

    stream = sys.stderr if stream is None else stream
    notes: list[str] = []
    specs = batch.discover(args.paths, outdir, one_movie=args.one_movie, notes=notes)
    for n in notes:
        print(f"note: {n}", file=stream)
    if not specs:
        raise ValueError("no movie found in the given paths" + (
            " (see the notes above)" if notes else ""))
    return specs
