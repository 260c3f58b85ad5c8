"""One source for each default and check: the Params, Options, the library, the CLI, the docs."""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np
import pytest

from tests._helpers import stress_table
from tissuestress import io
from tissuestress.cli import app, infer
from tissuestress.cli.inputs import options_from_args
from tissuestress.junctions import edges, graph, tracking
from tissuestress.stress import forces, inference, significance, stressmap
from tissuestress.theory import paper
from tissuestress.util.params import Param
from tissuestress.workflow import options as opt
from tissuestress.workflow.options import Options

#: (function, its keyword, the Options field whose default it must take)
LIBRARY_DEFAULTS = [
    (inference.infer, name, name) for name in
    ("delta_omega", "n_boot", "seed", "min_edges", "n_surrogates", "detrend")
] + [
    (inference.stress_correlations, "delta_omega", "delta_omega"),
    (inference.stress_correlations, "min_edges", "min_edges"),
    (inference.bootstrap_c_star, "n_boot", "n_boot"),
    (inference.bootstrap_c_star, "seed", "seed"),
    (edges.orientation_fraction, "delta_omega", "delta_omega"),
    (significance.max_correlation_test, "detrend", "detrend"),
    (significance.max_correlation_test, "n_surrogates", "n_surrogates"),
    (significance.max_correlation_test, "seed", "seed"),
    (significance.detrend_series, "method", "detrend"),
    (significance.pair_correlation_test, "n_surrogates", "n_surrogates"),
    (significance.pair_correlation_test, "seed", "seed"),
    (forces.series_correlation, "n_surrogates", "n_surrogates"),
    (forces.series_correlation, "seed", "seed"),
    (stressmap.local_c_star, "window", "map_window"),
    (stressmap.local_c_star, "kind", "map_kind"),
    (stressmap.local_c_star, "min_edges", "min_edges"),
    (graph.extract, "refine", "refine"),
    (graph.extract, "polish", "polish"),
    (graph.extract, "merge_distance", "merge_distance"),
    (graph.extract, "max_line_width", "max_line_width"),
    (graph.edge_table, "refine", "refine"),
    (io.open_movie, "kind", "kind"),
    (io.read_frames, "kind", "kind"),
    (tracking.track, "kind", "kind"),
]


# ----------------------------------------------------------------------------- Param


def test_param_bounds_open_and_closed():
    p = Param(18.0, "cone", unit="deg", low=0, low_open=True, high=90)
    assert p.check(90, "d") == 90.0 and isinstance(p.check(90, "d"), float)
    assert p.check(1e-9, "d") == 1e-9
    for bad in (0, 90.0000001, -1, math.nan, math.inf, "18", True, None):
        with pytest.raises(ValueError, match=r"^d must be a finite number in \(0, 90\] \(deg\)"):
            p.check(bad, "d")


def test_param_int_bool_choices_none():
    n = Param(200, "n", type=int, low=0)
    assert n.check(np.int64(3), "n") == 3 and n.check(4.0, "n") == 4
    for bad in (2.5, -1, True, "3", None):
        with pytest.raises(ValueError, match="n must be an integer >= 0"):
            n.check(bad, "n")
    b = Param(True, "b", type=bool)
    assert b.check(np.bool_(False), "b") is False and b.check(1, "b") is True
    with pytest.raises(ValueError, match="b must be True or False"):
        b.check(2, "b")
    c = Param("x", "c", type=str, choices=("x", "y"))
    with pytest.raises(ValueError, match="c must be one of 'x', 'y', got 'z'"):
        c.check("z", "c")
    z = Param(None, "z", low=0, none="the file's")
    assert z.check(None, "z") is None
    with pytest.raises(ValueError, match="needs `none`"):
        Param(None, "no meaning for None")
    with pytest.raises(ValueError, match="default must be"):
        Param(-1, "a default outside its own range", type=int, low=0)


# ----------------------------------------------------------------------------- one source


@pytest.mark.parametrize("func, kw, field", LIBRARY_DEFAULTS,
                         ids=[f"{f.__name__}.{k}" for f, k, _ in LIBRARY_DEFAULTS])
def test_library_defaults_are_the_options_defaults(func, kw, field):
    default = inspect.signature(func).parameters[kw].default
    assert default == getattr(Options(), field)
    assert type(default) is type(getattr(Options(), field))


def test_delta_omega_is_the_papers():
    assert Options().delta_omega == paper.value("delta_omega") == 18.0


def test_options_fields_are_params_and_values_are_converted():
    params = Options.params()
    assert list(params) == [f for f in Options().to_dict()]
    o = Options(delta_omega=12, n_boot=3.0, seed=np.int64(2))
    assert (o.delta_omega, o.n_boot, o.seed) == (12.0, 3, 2)
    assert type(o.delta_omega) is float and type(o.n_boot) is int and type(o.seed) is int
    assert Options.from_dict(o.to_dict()) == o


@pytest.mark.parametrize("kw, func", [
    ({"delta_omega": 120}, inference.infer), ({"n_boot": -1}, inference.infer),
    ({"seed": -2}, inference.infer), ({"n_surrogates": -1}, inference.infer),
    ({"min_edges": 0}, inference.infer), ({"detrend": "quadratic"}, inference.infer),
])
def test_one_check_per_parameter(kw, func):
    """Options and the library raise the very same message: the check is made in one place."""
    table, _ = stress_table(T=12, E_per=60)
    with pytest.raises(ValueError) as a:
        Options(**kw)
    with pytest.raises(ValueError) as b:
        func(table, **kw)
    assert str(a.value) == str(b.value) and str(a.value).startswith(next(iter(kw)) + " must be")


# ----------------------------------------------------------------------------- CLI


def _sub(name):
    return app.subparser(app.build_parser(), name)


@pytest.mark.parametrize("command, argv", [("infer", ["x", "-o", "out"]),
                                           ("graph", ["x", "-o", "out.parquet"])])
def test_cli_defaults_are_the_options(command, argv):
    args = _sub(command).parse_args(argv)
    assert options_from_args(args) == Options()


def test_cli_help_states_each_default():
    parser = _sub("infer")
    actions = {a.dest: a for a in parser._actions}
    for name, p in Options.params().items():
        if not p.cli:
            assert name not in actions
            continue
        a = actions[name]
        assert p.flags(name)[0] in a.option_strings
        text = a.help % {}
        assert p.help in text
        if p.default is None:
            assert f"default: {p.none}" in text
        elif p.type is bool:
            assert f"default: {'on' if p.default else 'off'}" in text
        elif p.type is float:
            assert f"default: {p.default:g}" in text
        else:
            assert f"default: {p.default}" in text
        if p.choices:
            assert tuple(a.choices) == p.choices


def _other_value(p: Param):
    """A valid value other than the default, and how it is typed on the command line."""
    if p.type is bool:
        return (not p.default), []
    if p.choices:
        v = next(c for c in p.choices if c != p.default)
        return v, [v]
    if p.default is None:
        return 0.5, ["0.5"]
    v = p.default + 1 if p.high is None or p.default + 1 <= p.high else p.default - 1
    return v, [str(v)]


def test_every_flag_reaches_its_option():
    parser = _sub("infer")
    for name, p in Options.params().items():
        if not p.cli:
            continue
        value, typed = _other_value(p)
        flag = p.flags(name)[0] if p.type is not bool or value else p.flags(name)[1]
        got = options_from_args(parser.parse_args(["x", "-o", "o", flag, *typed]))
        assert getattr(got, name) == value, name
        assert got == Options(**{name: value})


def test_cli_errors_name_the_flag():
    parser = _sub("infer")
    for argv, flag in [(["--delta-omega", "120"], "--delta-omega must be"),
                       (["--no-tracking", "--min-edges", "0"], "--min-edges must be"),
                       (["--pixel-size", "-2"], "--pixel-size"),
                       (["--max-table-mb", "-1"], "--max-table-mb must be"),
                       (["--max-pixels", "0"], "--max-pixels must be")]:
        with pytest.raises(ValueError, match=flag):
            options_from_args(parser.parse_args(["x", "-o", "o", *argv]))
    assert options_from_args(parser.parse_args(["x", "-o", "o", "--max-table-mb", "inf"])
                             ).max_table_mb is None
    assert options_from_args(parser.parse_args(["x", "-o", "o", "--pixel-size", "200nm"])
                             ).pixel_size == pytest.approx(0.2)
    assert set(infer.INFER_OPTIONS) == {n for n, p in Options.params().items() if p.cli} - {
        "kind", "pixel_size", "frame_interval", "max_pixels"}


# ----------------------------------------------------------------------------- docs


def test_parameter_doc_is_current():
    """docs/parameters.md is what the Params say (regenerate: options.write_parameters_doc())."""
    path = Path(__file__).resolve().parents[1] / opt.PARAMETERS_DOC
    assert path.read_text(encoding="utf-8") == opt.parameters_markdown()
    for name, p in Options.params().items():
        assert f"| `{name}` |" in opt.parameters_markdown()
        assert name in Options.__doc__ and p.help in Options.__doc__.replace("\n        ", " ")
