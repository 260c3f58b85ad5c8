"""The ``tissuestress`` command line.

Each sub-command lives in its own module under :mod:`tissuestress.commands` and provides
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int`` (the exit code).
The parser imports only those light modules; heavy imports (numba kernels) happen in ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys

from . import __version__

#: the sub-commands, in the order ``--help`` lists them (one module each under commands/)
COMMANDS = ("infer", "graph", "simulate", "sweep", "validate")


def _available_commands() -> dict[str, object]:
    return {name: importlib.import_module(f"tissuestress.commands.{name}") for name in COMMANDS}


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


#: Library phrases whose command-line words are not a plain option name (``sweep --serial``).
_PHRASES = {"backend='serial'": "--serial", "backend=\"serial\"": "--serial"}


def _flags(parser: argparse.ArgumentParser | None) -> dict[str, argparse.Action]:
    """Optional arguments of a (sub-)parser by destination name (``pixel_size``)."""
    if parser is None:
        return {}
    return {a.dest: a for a in parser._actions if a.option_strings}


def _flag_name(action: argparse.Action) -> str:
    longs = [o for o in action.option_strings if o.startswith("--")]
    return longs[0] if longs else action.option_strings[0]


def cli_words(msg: str, parser: argparse.ArgumentParser | None) -> str:
    """Say a library message in the words of the command line the user typed.

    Python spellings of the command's own options become flags: ``kind='labels'`` ->
    ``--kind labels``, ``resume=True`` -> ``--resume``, ``pixel_size must`` -> ``--pixel-size
    must``. Names that are not options of the command are left as they are.
    """
    for py, flag in _PHRASES.items():
        if flag.split()[0] in {o for a in _flags(parser).values() for o in a.option_strings}:
            msg = msg.replace(py, flag)
    flags = _flags(parser)
    if not flags:
        return msg

    def keyword(m):
        a = flags.get(m.group(1))
        if a is None:
            return m.group(0)
        val = m.group(2).strip("'\"")
        if a.nargs == 0:  # store_true / store_false switches
            return _flag_name(a) if val == str(a.const) else m.group(0)
        return f"{_flag_name(a)} {val}"

    msg = re.sub(r"(?<![\w.-])([a-z][a-z0-9_]*) ?= ?('[^']*'|\"[^\"]*\"|[^\s,;:)]+)",
                 keyword, msg)

    def subject(m):
        a = flags.get(m.group(2))
        return m.group(0) if a is None else f"{m.group(1)}{_flag_name(a)} {m.group(3)}"

    msg = re.sub(r"(^|: |; |\()([a-z][a-z0-9_]*) (must|should|is|has)\b", subject, msg)

    def identifier(m):  # snake_case names are identifiers wherever they stand
        a = flags.get(m.group(1))
        return m.group(0) if a is None else _flag_name(a)

    return re.sub(r"(?<![\w.-])([a-z][a-z0-9]*(?:_[a-z0-9]+)+)\b", identifier, msg)


def flag_error(exc: BaseException, names) -> ValueError:
    """``exc`` as a ValueError whose message starts with its flag when it starts with one of
    ``names`` (keyword names, ``pixel_size must`` -> ``--pixel-size must``); for checks made
    before a parser is at hand (:func:`cli_words` does the whole message)."""
    msg = str(exc)
    for name in names:
        if msg.startswith(name + " "):
            return ValueError("--" + name.replace("_", "-") + msg[len(name):])
    return ValueError(msg)


def _error_text(exc: BaseException) -> str:
    """An exception as a sentence for the user (no Python type names for OS errors)."""
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename
        return f"{where}: {exc.strerror}" if where else exc.strerror
    return str(exc)


def _subparser(parser: argparse.ArgumentParser, name: str | None):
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
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    args._parser = _subparser(parser, args.command)  # commands print in CLI words too
    try:
        return int(args._run(args) or 0)
    except (ValueError, OSError) as exc:
        text = cli_words(_error_text(exc), _subparser(parser, args.command))
        print(f"tissuestress {args.command}: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tissuestress {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
