"""The FIRE flags shared by ``simulate`` and ``sweep``: one per field of ``sim.FireOptions``.

Kept free of heavy imports (the parser must not load numba): every flag defaults to None,
meaning the ``FireOptions`` default that its help text names; tests/test_sim_shear.py checks
that the flags and their stated defaults match ``FireOptions``.
"""

from __future__ import annotations

import argparse

from tissuestress.cli.words import flag_error
from tissuestress.sim import FireOptions

#: field -> (type, help, choices); the help states the FireOptions default
FLAGS = {
    "f_tol": (float, "FIRE stops when the residual force is below this (1e-12)", None),
    "max_iter": (int, "FIRE iteration cap per minimisation (100000)", None),
    "criterion": (str, "residual: max |F_i| (max, default) or mean |F_i| (mean, the paper's "
                  "code)", ("max", "mean")),
    "algorithm": (str, "FIRE 2.0 (fire2, default) or FIRE (fire, Bitzek 2006)",
                  ("fire2", "fire")),
    "dt0": (float, "initial FIRE time step (0.02)", None),
    "dt_max": (float, "largest FIRE time step (10 x dt0)", None),
    "max_step": (float, "largest move of a centre per FIRE iteration, in cell spacings (0.1)",
                 None),
    "stall_window": (int, "stop the initial minimisation when it stalls on a T1 cusp for this "
                     "many iterations; 0: never (2000; shear steps never stop early)", None),
}


def add_fire_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--f-tol``, ``--max-iter``, ... (one flag per FIRE option) in a group."""
    group = parser.add_argument_group("FIRE minimiser (sim.FireOptions)")
    for name, (typ, text, choices) in FLAGS.items():
        group.add_argument("--" + name.replace("_", "-"), dest="fire_" + name, type=typ,
                           choices=choices, default=None, help=text)


def fire_options(args: argparse.Namespace):
    """``sim.FireOptions`` from the parsed flags (unset flags keep the defaults).

    Bad values raise ValueError naming the flag.
    """

    given = {name: getattr(args, "fire_" + name) for name in FLAGS
             if getattr(args, "fire_" + name, None) is not None}
    try:
        return FireOptions(**given)
    except ValueError as exc:
        raise flag_error(exc, FLAGS) from None
