"""The simulator: a numba Voronoi vertex model under quasi-static Lees-Edwards shear, and its analyses.

This layer owns the ground truth: the sheared periodic box (:mod:`.space`), states
(:mod:`.state`, :mod:`.lattice`), periodic Delaunay/Voronoi geometry (:mod:`.geometry`), energy,
forces and both stress measures (:mod:`.energy`), FIRE (:mod:`.fire`), the shear protocol and T1s
(:mod:`.shear`), the run folder format (:mod:`.runs`), the Born-Huang modulus and normal modes
(:mod:`.modulus`), rendering to labelled images with imaging errors (:mod:`.rendering`,
:mod:`.imaging`); and the analyses of runs: avalanches (:mod:`.avalanches`), the fluid/solid rule
(:mod:`.rigidity`), soft modes (:mod:`.soft_modes`), ensembles (:mod:`.sweep`), replays of
avalanches (:mod:`.replay`), the propagation field (:mod:`.propagation`), the statistics of an
ensemble (:mod:`.mechanics`), the paper's reproduction from a sweep's run folders
(:mod:`.reproduction`), the adapters of the simulator's truth into the image side's data model
(:mod:`.truth`), and tissues in exact force balance with prescribed tensions, the known-tension
benchmark of force inference (:mod:`.known_tension`). It may import every layer below it (util,
theory, io, junctions, stress); none of those imports it.

Example::

    from tissuestress import sim
    st = sim.random_state(400, seed=0, p0=3.75)        # minimised random tissue
    res = sim.shear(st, sim.ShearConfig(p0=3.75, gamma_max=1.0))   # quasi-static shear
    res.steps                                          # per-step table (gamma, sigma_xy, ...)
    table = sim.edges(st)                              # edge table (docs/data_model.md)
    run = sim.load_run("run/")                         # a folder written by simulate/sweep

Conventions: docs/physics.md.
"""

from __future__ import annotations

from tissuestress.sim import (
    avalanches,
    fire,
    geometry,
    imaging,
    known_tension,
    lattice,
    mechanics,
    modulus,
    propagation,
    rendering,
    replay,
    reproduction,
    rigidity,
    runs,
    soft_modes,
    space,
    state,
    sweep,
    truth,
)
from tissuestress.sim.energy import (
    cell_energies,
    edge_tensions,
    energy,
    energy_and_forces,
    energy_stress,
    force_noise,
    forces,
    tension_stress,
)
from tissuestress.sim.fire import FireOptions, MinimizeInfo, minimize
from tissuestress.sim.geometry import Tessellation, Topology, delaunay_ok, tessellate, triangulate
from tissuestress.sim.lattice import P_HEX, hexagonal_lattice, random_state, square_lattice
from tissuestress.sim.modulus import hessian, normal_modes, shear_modulus
from tissuestress.sim.rendering import (
    image_shape,
    pixel_size,
    render,
    render_movie,
    to_image_coords,
)
from tissuestress.sim.runs import ShearResult, load_run
from tissuestress.sim.shear import ShearConfig, detect_t1, edges, shear
from tissuestress.sim.space import minimum_image, wrap
from tissuestress.sim.state import Box, State
from tissuestress.sim.truth import force_network, scrambled_ids, simulated_t1, t1_in_true_ids

__all__ = [
    "Box",
    "State",
    "wrap",
    "minimum_image",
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
    "FireOptions",
    "MinimizeInfo",
    "minimize",
    "ShearResult",
    "ShearConfig",
    "shear",
    "load_run",
    "detect_t1",
    "edges",
    "P_HEX",
    "hexagonal_lattice",
    "square_lattice",
    "random_state",
    "render",
    "render_movie",
    "pixel_size",
    "image_shape",
    "to_image_coords",
    "hessian",
    "shear_modulus",
    "normal_modes",
    "force_network",
    "simulated_t1",
    "scrambled_ids",
    "t1_in_true_ids",
    "avalanches",
    "imaging",
    "mechanics",
    "reproduction",
    "propagation",
    "replay",
    "rigidity",
    "soft_modes",
    "sweep",
    "truth",
    "known_tension",
    "fire",
    "geometry",
    "lattice",
    "modulus",
    "rendering",
    "runs",
    "space",
    "state",
]
