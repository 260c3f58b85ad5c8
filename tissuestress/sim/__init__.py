"""Bundled Voronoi vertex-model simulator under quasi-static Lees-Edwards shear.

Public API (see issue 3 and docs/simulator_speed.md)::

    from tissuestress import sim
    st = sim.random_state(400, seed=0, p0=3.75)        # minimised random tissue
    res = sim.shear(st, p0=3.75, gamma_max=1.0)         # quasi-static shear
    res.steps                                          # per-step table (gamma, sigma_xy, ...)
    table = sim.edges(st)                              # edge table (docs/data_model.md)

Modules: :mod:`.state` (State, Box), :mod:`.geometry` (periodic Delaunay/Voronoi),
:mod:`.energy` (energy, forces, stresses), :mod:`.fire` (FIRE minimiser), :mod:`.shear`
(quasi-static shear, T1 detection, edge tables), :mod:`.lattice` (initial states). The Hessian,
shear modulus and rendering live in :mod:`.modulus` and :mod:`.render` and are imported on
first use.
"""

from __future__ import annotations

from .energy import (
    cell_energies,
    edge_tensions,
    energy,
    energy_and_forces,
    energy_stress,
    force_noise,
    forces,
    tension_stress,
)
from .fire import MinimizeInfo, minimize
from .geometry import Tessellation, Topology, delaunay_ok, tessellate, triangulate
from .lattice import P_HEX, hexagonal_lattice, random_state, square_lattice
from .shear import ShearResult, detect_t1, edges, shear
from .state import Box, State

__all__ = [
    "Box",
    "State",
    "Topology",
    "Tessellation",
    "triangulate",
    "tessellate",
    "delaunay_ok",
    "energy",
    "forces",
    "energy_and_forces",
    "tension_stress",
    "energy_stress",
    "cell_energies",
    "edge_tensions",
    "force_noise",
    "MinimizeInfo",
    "minimize",
    "ShearResult",
    "shear",
    "detect_t1",
    "edges",
    "P_HEX",
    "hexagonal_lattice",
    "square_lattice",
    "random_state",
    "render",
    "shear_modulus",
    "normal_modes",
]


def render(*args, **kwargs):
    """Draw a labelled image of a state; see :func:`tissuestress.sim.render.render`."""
    from .render import render as _render

    # importing the submodule rebinds the package attribute ``render`` to the module: put the
    # function back so that ``sim.render(...)`` keeps working
    globals()["render"] = _render
    return _render(*args, **kwargs)


def shear_modulus(*args, **kwargs):
    """Born-Huang shear modulus; see :func:`tissuestress.sim.modulus.shear_modulus`."""
    from .modulus import shear_modulus as _g

    return _g(*args, **kwargs)


def normal_modes(*args, **kwargs):
    """Lowest normal modes; see :func:`tissuestress.sim.modulus.normal_modes`."""
    from .modulus import normal_modes as _m

    return _m(*args, **kwargs)
