"""The ``tissuestress`` command line.

Each sub-command lives in its own module of :mod:`tissuestress.cli` and provides ``HELP``
(one line), ``add_arguments(parser)`` and ``run(args) -> int`` (the exit code). Importing the
library compiles nothing: numba kernels compile (or load from their cache) on first call.
"""

from __future__ import annotations

import argparse
import logging
import sys

from tissuestress import __version__
from tissuestress.cli import graph, infer, simulate, sweep, validate
from tissuestress.cli.words import cli_words

#: the sub-commands, in the order ``--help`` lists them (one module each in cli/)
COMMANDS = ("infer", "graph", "simulate", "sweep", "validate")


def _available_commands() -> dict[str, object]:
    return dict(zip(COMMANDS, (infer, graph, simulate, sweep, validate), strict=True))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tissuestress`` command (all available sub-commands)."""
    parser = argparse.ArgumentParser(
        prog="tissuestress",
        description="Infer tissue stress from segmented epithelial movies; simulate ground truth.",
    )
    parser.add_argument("--version", action="version", version=f"tissuestress {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log what is decided")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in _available_commands().items():
        p = sub.add_parser(name, help=mod.HELP, description=mod.__doc__)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser












def _error_text(exc: BaseException) -> str:
    """An exception as a sentence for the user (no Python type names for OS errors)."""
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename
        return f"{where}: {exc.strerror}" if where else exc.strerror
    return str(exc)


def subparser(parser: argparse.ArgumentParser, name: str | None):
    """The sub-command parser ``name`` of ``parser`` (None when there is none)."""
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction) and name in a.choices:
            return a.choices[name]
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse ``argv`` and run the chosen sub-command; returns the exit code.

    Errors of the input (``ValueError``) and of files and folders (``OSError``: missing,
    not a folder, no permission, disk full) are printed as one line in the command line's
    words (:func:`cli_words`) with exit code 2; Ctrl-C gives 130.
    """
    command = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        logging.basicConfig(
            level=logging.INFO if args.verbose else logging.WARNING,
            format="%(levelname)s %(name)s: %(message)s",
        )
        if not getattr(args, "_run", None):
            parser.print_help()
            return 2
        args._parser = subparser(parser, args.command)  # commands print in CLI words too
        try:
            return int(args._run(args) or 0)
        except (ValueError, OSError) as exc:
            text = cli_words(_error_text(exc), subparser(parser, args.command))
            print(f"tissuestress {args.command}: error: {text}", file=sys.stderr)
            return 2
    except KeyboardInterrupt:  # also while parsing, or a second Ctrl-C during clean-up
        print(f"tissuestress{' ' + command if command else ''}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
