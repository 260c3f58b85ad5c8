"""Library messages said in the words of the command line (flags, not keyword arguments)."""

from __future__ import annotations

import argparse
import re

__all__ = ["cli_words", "flag_error"]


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
