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

from tissuestress.cli.words import cli_words
from tissuestress.io import parse_quantity
from tissuestress.workflow import batch
from tissuestress.workflow.options import Options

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
    """PATHs, --one-movie, the reading flags (:data:`READ_OPTIONS`: --kind, --pixel-size,
    --frame-interval), --quiet (and the old --progress)."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = PATHS_HELP
    parser.add_argument("paths", nargs="+", metavar="PATH",
                        help="movie file, edge table, folder of frames or folder of movies")
    parser.add_argument("--one-movie", action="store_true",
                        help="the PATHs are the frames of one movie, in the order given")
    add_option_arguments(parser, READ_OPTIONS)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--progress", action="store_true", help=argparse.SUPPRESS)


# ----------------------------------------------------------------------------- option flags

#: The options of reading a movie, taken by every command that reads movies.
READ_OPTIONS = ("kind", "pixel_size", "frame_interval", "max_pixels")
#: The options of the junction graph (``tissuestress graph`` and ``tissuestress infer``).
GRAPH_OPTIONS = ("refine", "polish", "merge_distance", "max_line_width")


def add_option_arguments(parser: argparse.ArgumentParser, names) -> None:
    """One flag per :class:`~tissuestress.workflow.options.Options` field in ``names``, made
    from the field's :class:`~tissuestress.util.params.Param`: its flag name, type, valid
    choices, default and help (a bool gets ``--x`` and ``--no-x``)."""
    params = Options.params()
    for name in names:
        parser.add_argument(params[name].flags(name)[0], **_flag_kwargs(name, params[name]))


def _flag_kwargs(name: str, p) -> dict:
    """``add_argument`` keywords of the flag of Options field ``name`` (Param ``p``)."""
    if p.default is None:
        default = p.none
    elif p.type is bool:
        default = "on" if p.default else "off"
    else:
        default = f"{p.default:g}" if p.type is float else str(p.default)
        default += f" {p.unit}" if p.unit and p.type in (int, float) else ""
    if p.cli_none:
        default += f"; {p.cli_none}: {p.none}"
    kw = {"dest": name, "default": p.default,
          "help": f"{p.help} (default: {default})".replace("%", "%%")}
    if p.type is bool:
        kw["action"] = argparse.BooleanOptionalAction
    elif p.choices:
        kw["choices"] = p.choices
    elif not p.quantity:  # a quantity is a string with a unit, read by options_from_args
        kw["type"] = p.type
    if p.metavar:
        kw["metavar"] = p.metavar
    return kw


def options_from_args(args: argparse.Namespace, **extra) -> Options:
    """The :class:`~tissuestress.workflow.options.Options` of the parsed flags (and
    ``extra`` keyword values).

    Quantities are read with their unit (``--pixel-size 200nm``), ``inf`` is None where the
    flag says so (``--max-table-mb inf``), and a bad value is reported with its flag's name
    (``--pixel-size must be ...``).
    """
    params = Options.params()
    kw = {}
    try:
        for name, p in params.items():
            if not hasattr(args, name):
                continue
            value = getattr(args, name)
            if p.quantity and value is not None:
                value = _quantity(value, p.quantity, p.flags(name)[0])
            if p.cli_none and value == float(p.cli_none):
                value = None
            kw[name] = value
        return Options(**{**kw, **extra})
    except ValueError as exc:
        msg = str(exc)
        for name, p in params.items():
            if msg.startswith(name + " "):
                msg = p.flags(name)[0] + msg[len(name):]
                break
        raise ValueError(msg) from None


def _quantity(value, kind: str, flag: str) -> float:
    try:
        return parse_quantity(value, kind)
    except ValueError as exc:
        raise ValueError(f"{flag}: {exc}") from None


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


def find_movies(args: argparse.Namespace, outdir: Path, stream=None, inputs=None):
    """The movies of the PATHs (:func:`tissuestress.workflow.batch.discover`).

    One line per input to ``stream`` (stderr): what it is read as, or why it is skipped;
    ``inputs`` (a list) receives the rows of ``inputs.json``.
    """
    stream = sys.stderr if stream is None else stream
    notes: list[str] = []
    rows: list[dict] = [] if inputs is None else inputs
    specs = batch.discover(args.paths, outdir, one_movie=args.one_movie, notes=notes,
                           inputs=rows)
    for row in rows:
        if row["status"] == "read":
            print(f"input: {row['path']}: {row['as']} -> {row['movie']}", file=stream)
    for n in notes:
        print(f"note: {n}", file=stream)
    if not specs:
        raise ValueError("no movie found in the given paths" + (
            " (see the notes above)" if notes else ""))
    return specs


def words_of(args: argparse.Namespace):
    """Library message -> the words of this command line (flags, not keyword arguments;
    :func:`tissuestress.cli.words.cli_words` with the sub-command's parser)."""
    parser = getattr(args, "_parser", None)
    return lambda msg: cli_words(msg, parser)
