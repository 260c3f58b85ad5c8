"""Parameter specifications: a default, its unit, its valid values and its help, stated once.

A :class:`Param` describes one user-facing parameter (an option of a pipeline run, a keyword of
a library function). The layer that first uses a parameter declares its ``Param`` in its
``defaults`` module; library functions take their signature defaults from it
(``def infer(..., n_boot: int = N_BOOT.default)``) and check their arguments with
:meth:`Param.check`; :class:`tissuestress.workflow.options.Options` builds its dataclass fields
from the same objects (:meth:`Param.field`), and the command-line flags, the napari controls and
the parameter table of ``docs/parameters.md`` are generated from those fields' metadata.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["Param", "param_of", "option_params"]

#: Key of a dataclass field's metadata that holds its :class:`Param`.
METADATA_KEY = "param"

_TYPE_WORDS = {int: "an integer", float: "a number", bool: "True or False", str: "a string"}


@dataclass(frozen=True)
class Param:
    """One parameter: default, type, unit, valid values, help text.

    Attributes
    ----------
    default : object
        The default value (None allowed only with ``none``).
    help : str
        One sentence for a user: what the value does.
    type : type
        ``int``, ``float``, ``bool`` or ``str``.
    unit : str
        Unit of a number ("deg", "px", "µm", "s", "cells", "MB"); "" when it has none.
    low, high : float or None
        Bounds of a number (None: unbounded on that side).
    low_open, high_open : bool
        The bound itself is excluded.
    choices : tuple of str
        The allowed strings (``type`` str).
    none : str
        What None means, when None is allowed ("" : None is not allowed).
    flag : str
        Name of the command-line flag without dashes (default: the field name with dashes).
        A bool gets ``--flag`` and ``--no-flag``.
    metavar : str
        Placeholder of the flag's value in ``--help``.
    quantity : str
        ``"length"`` or ``"time"``: on the command line the value may carry a unit
        (``200nm``, ``5min``), read by :func:`tissuestress.io.parse_quantity`.
    cli : bool
        The parameter has a command-line flag (False: it is set otherwise, or not at all).
    cli_none : str
        The command-line value that means None (``"inf"``), when there is one.
    label : str
        Short label of a GUI control (default: the field name).
    step, gui_max : float or None
        Step and largest value of a GUI spin box (``gui_max``: for numbers unbounded above).
    doc : str
        More about the parameter, for the docstring of the options and the parameter table
        (``help`` is the one line of ``--help``).
    """

    default: object
    help: str
    type: type = float
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    none: str = ""
    flag: str = ""
    metavar: str = ""
    quantity: str = ""
    cli: bool = True
    cli_none: str = ""
    label: str = ""
    step: float | None = None
    gui_max: float | None = None
    doc: str = ""

    def __post_init__(self):
        if self.default is None:
            if not self.none:
                raise ValueError("a Param with default None needs `none` (what None means)")
        else:
            self.check(self.default, "default")

    # ------------------------------------------------------------------ checking

    def domain(self) -> str:
        """The valid values in words, e.g. ``"a number in (0, 90] deg"``."""
        if self.choices:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        elif self.type in (int, float) and (self.low is not None or self.high is not None):
            word = "an integer" if self.type is int else "a finite number"
            if self.low is not None and self.high is not None:
                text = (f"{word} in {'(' if self.low_open else '['}{self.low:g}, "
                        f"{self.high:g}{')' if self.high_open else ']'}")
            elif self.low is not None:
                text = f"{word} {'>' if self.low_open else '>='} {self.low:g}"
            else:
                text = f"{word} {'<' if self.high_open else '<='} {self.high:g}"
        else:
            text = _TYPE_WORDS.get(self.type, self.type.__name__)
        if self.unit and self.type in (int, float):
            text += f" ({self.unit})"
        return text + (" (or None)" if self.none else "")

    def check(self, value, name: str):
        """``value`` as this parameter's type, or ValueError ``"<name> must be ..., got ..."``.

        Parameters
        ----------
        value : object
        name : str
            The argument's name, for the message.

        Returns
        -------
        object
            ``int``/``float``/``bool``/``str`` (or None where allowed).
        """
        if value is None and self.none:
            return None
        try:
            out = self._convert(value)
        except (TypeError, ValueError):
            out = None
        if out is None or not self._inside(out):
            raise ValueError(f"{name} must be {self.domain()}, got {value!r}")
        return out

    def _convert(self, value):
        if self.type is bool:
            if isinstance(value, (bool, numbers.Integral, np.bool_)) and value in (0, 1):
                return bool(value)
            return None
        if self.type is str:
            return value if isinstance(value, str) else None
        if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
            return None
        if self.type is int:
            if isinstance(value, float) and not value.is_integer():
                return None
            return int(value)
        v = float(value)
        return v if math.isfinite(v) else None

    def _inside(self, v) -> bool:
        if self.choices:
            return v in self.choices
        if self.type not in (int, float):
            return True
        if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
            return False
        if self.high is not None and (v > self.high or (self.high_open and v == self.high)):
            return False
        return True

    # ------------------------------------------------------------------ as a flag, a field

    def flags(self, name: str) -> list[str]:
        """The command-line flag(s) of the parameter ``name``: ``["--delta-omega"]``; a bool
        gets both ``["--refine", "--no-refine"]``."""
        flag = "--" + (self.flag or name.replace("_", "-"))
        return [flag, "--no-" + flag[2:]] if self.type is bool else [flag]

    def field(self):
        """A :func:`dataclasses.field` with this default and this Param in its metadata."""
        return dataclasses.field(default=self.default, metadata={METADATA_KEY: self})


def param_of(f: dataclasses.Field) -> Param | None:
    """The :class:`Param` of a dataclass field made by :meth:`Param.field` (else None)."""
    return f.metadata.get(METADATA_KEY)


def option_params(cls) -> dict[str, Param]:
    """``{field name: Param}`` of a dataclass built with :meth:`Param.field`, in field order."""
    return {f.name: param_of(f) for f in dataclasses.fields(cls) if param_of(f) is not None}
