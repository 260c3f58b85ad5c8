"""The options of a pipeline run, built from the parameter specifications of every layer.

Each field of :class:`Options` is made by :meth:`tissuestress.util.params.Param.field` from the
one :class:`~tissuestress.util.params.Param` of its parameter: the reading parameters of
:mod:`tissuestress.io.defaults`, the graph and Δω of :mod:`tissuestress.junctions.defaults`, the
inference parameters of :mod:`tissuestress.stress.defaults`, and the few that only a run has
(threads, figures, forces, tracking, the in-memory limit of the edge table), declared here. The
library functions take their defaults from the same objects, so a default, its unit, its valid
values and its help are written once; :class:`Options` checks every value with
:meth:`~tissuestress.util.params.Param.check` (the check the library functions make), and the
command-line flags (:mod:`tissuestress.cli`), the napari controls and ``docs/parameters.md``
(:func:`parameters_markdown`) are generated from the fields' metadata.
"""

from __future__ import annotations

import re
import textwrap
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from tissuestress.io.atomic import atomic_path
from tissuestress.io.defaults import FRAME_INTERVAL, KIND, MAX_PIXELS, PIXEL_SIZE
from tissuestress.junctions.defaults import (
    DELTA_OMEGA,
    MAX_LINE_WIDTH,
    MERGE_DISTANCE,
    POLISH,
    REFINE,
)
from tissuestress.stress.defaults import (
    DETREND,
    MAP_KIND,
    MAP_WINDOW,
    MIN_EDGES,
    N_BOOT,
    N_SURROGATES,
    SEED,
)
from tissuestress.util.params import Param, option_params

__all__ = ["Options", "THREADS", "FIGURES", "FORCES", "TRACK", "MAX_TABLE_MB",
           "parameters_markdown", "write_parameters_doc", "PARAMETERS_DOC"]

#: Frames processed in parallel threads within one process.
THREADS = Param(
    1, "frames processed in parallel threads within one process (identical results)",
    type=int, low=1, cli=False,
    doc="The numba kernels release the GIL; results are identical to one thread. On the "
        "command line ``--jobs`` sets it when there are fewer movies than jobs.")
#: Write the standard figures with the tables.
FIGURES = Param(True, "write the figures with the tables", type=bool)
#: Bayesian force inference per frame.
FORCES = Param(
    False, "also infer junction tensions, cell pressures and the stress tensor per frame "
           "(costs more than the junction graph)", type=bool,
    doc="Bayesian force inference (:func:`tissuestress.stress.forces.infer`): a ``tension`` "
        "column in the edge table, ``sigma_fi_xx/yy/xy`` in ``frames.csv``, a tension map and "
        "σ_FI(t) beside C*(t) (benchmarks/bench_forces.py).")
#: Follow the cells: T1 transitions and divisions.
TRACK = Param(
    True, "follow cells through the movie: t1.parquet, divisions.parquet, n_t1", type=bool,
    flag="tracking",
    doc="Movies only (not edge tables). Skipped, with a warning, when the edge table is kept "
        "on disk (``max_table_mb``).")
#: Largest edge table kept in memory.
MAX_TABLE_MB = Param(
    256.0, "a movie's edge table larger than this is kept on disk, not in memory (same "
           "results; tracking is then skipped); 0: always", unit="MB", low=0,
    none="always in memory", cli_none="inf", metavar="MB",
    doc="Measured as a DataFrame, ~100 B a row. A movie whose rows outgrow it (or, from the "
        "first frames, are predicted to) has them appended to a Parquet file as they are made "
        "(:mod:`tissuestress.io.edgefile`); the numbers are identical either way. The default "
        "(~2.5 M rows, e.g. 100 frames of 2048² with 8,000 cells) keeps a tracked run under "
        "~2 GB: in memory, table + tracking peak at ~5x the table (docs/inputs.md).")


@dataclass(frozen=True)
class Options:
    """Every option of a pipeline run (the CLI flags and the napari controls are made from
    these fields; each field's :class:`~tissuestress.util.params.Param` is in its metadata).

    Every value is checked (and converted to its type) on construction; a bad one raises
    ValueError naming the field (``delta_omega must be ...``).
    """

    pixel_size: float | None = PIXEL_SIZE.field()
    frame_interval: float | None = FRAME_INTERVAL.field()
    threads: int = THREADS.field()
    kind: str = KIND.field()
    refine: bool = REFINE.field()
    polish: bool = POLISH.field()
    merge_distance: float | None = MERGE_DISTANCE.field()
    max_line_width: int = MAX_LINE_WIDTH.field()
    delta_omega: float = DELTA_OMEGA.field()
    n_boot: int = N_BOOT.field()
    seed: int = SEED.field()
    min_edges: int = MIN_EDGES.field()
    n_surrogates: int = N_SURROGATES.field()
    detrend: str = DETREND.field()
    figures: bool = FIGURES.field()
    forces: bool = FORCES.field()
    map_window: float = MAP_WINDOW.field()
    map_kind: str = MAP_KIND.field()
    track: bool = TRACK.field()
    max_table_mb: float | None = MAX_TABLE_MB.field()
    max_pixels: int | None = MAX_PIXELS.field()

    def __post_init__(self):
        for name, p in option_params(type(self)).items():
            object.__setattr__(self, name, p.check(getattr(self, name), name))

    @classmethod
    def params(cls) -> dict[str, Param]:
        """``{field name: Param}``, in field order."""
        return option_params(cls)

    @property
    def length_scale(self) -> float:
        """Length of a pixel in the table's unit: ``pixel_size``, or 1 when it is None."""
        return 1.0 if self.pixel_size is None else float(self.pixel_size)

    def extract_kwargs(self) -> dict:
        """Keyword arguments of :func:`tissuestress.junctions.graph.extract`."""
        return {"refine": self.refine, "polish": self.polish,
                "merge_distance": self.merge_distance, "max_line_width": self.max_line_width}

    def infer_kwargs(self) -> dict:
        """Keyword arguments of :func:`tissuestress.stress.inference.infer`."""
        return {"delta_omega": self.delta_omega, "n_boot": self.n_boot, "seed": self.seed,
                "min_edges": self.min_edges, "n_surrogates": self.n_surrogates,
                "detrend": self.detrend}

    def to_dict(self) -> dict:
        """The options as a JSON-friendly dictionary."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Options:
        """Options from :meth:`to_dict` output (unknown keys are ignored)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def _default_text(p: Param) -> str:
    if p.default is None:
        return f"None ({p.none})"
    unit = f" {p.unit}" if p.unit and p.type in (int, float) else ""
    return f"{p.default!r}{unit}" if p.type is str else f"{p.default}{unit}"


def _sentence(p: Param) -> str:
    """The help and the longer text of a parameter as sentences."""
    text = f"{p.help}." + (f" {p.doc}" if p.doc else "")
    if p.cli_none:
        text += f" On the command line ``{p.cli_none}`` is None ({p.none})."
    return text


def _attributes_section(params: dict[str, Param]) -> str:
    """The numpydoc ``Attributes`` section of the options, from their Params."""
    lines = ["", "    Attributes", "    ----------"]
    for name, p in params.items():
        lines.append(f"    {name} : {p.type.__name__}{' or None' if p.none else ''}")
        lines += textwrap.wrap(f"{_sentence(p)} Default {_default_text(p)}.", 92,
                               initial_indent=" " * 8, subsequent_indent=" " * 8)
    return "\n".join(lines) + "\n"


if Options.__doc__ is not None:  # (python -OO drops docstrings)
    Options.__doc__ += _attributes_section(option_params(Options))

#: The committed parameter table, generated by :func:`write_parameters_doc`.
PARAMETERS_DOC = "docs/parameters.md"


def parameters_markdown() -> str:
    """The parameter table of ``docs/parameters.md``: one row per :class:`Options` field.

    Returns
    -------
    str
        Markdown: option, command-line flag(s), default, valid values, what it does.
    """
    rows = ["# Parameters", "",
            "Every option of a pipeline run (`tissuestress.workflow.Options`), the flags of "
            "`tissuestress infer` and `tissuestress graph` and the controls of the napari "
            "plugin are made from one specification per parameter (default, unit, valid "
            "values, help; `tissuestress.util.params.Param`), declared in the `defaults` "
            "module of the lowest layer that uses it. The library functions take their "
            "defaults from the same place. This file is generated by "
            "`tissuestress.workflow.options.write_parameters_doc()`; do not edit it by hand.",
            "", "| option | flag | default | valid values | what it does |",
            "|---|---|---|---|---|"]
    for name, p in option_params(Options).items():
        flags = " ".join(f"`{f}`" for f in p.flags(name)) if p.cli else "—"
        rows.append(f"| `{name}` | {flags} | {_default_text(p)} | {p.domain()} | "
                    f"{_markdown(_sentence(p))} |")
    return "\n".join(rows) + "\n"


def _markdown(text: str) -> str:
    """reStructuredText of a docstring as Markdown: roles and double backticks dropped."""
    text = re.sub(r":(?:mod|func|class|meth|data|attr):`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`").replace("|", r"\|")


def write_parameters_doc(path=None) -> Path:
    """Write :func:`parameters_markdown` to ``path`` (default ``docs/parameters.md`` of the
    source tree), atomically; returns the path."""
    path = Path(path) if path is not None else (Path(__file__).resolve().parents[2]
                                                / PARAMETERS_DOC)
    with atomic_path(path) as tmp:
        tmp.write_text(parameters_markdown(), encoding="utf-8")
    return path
