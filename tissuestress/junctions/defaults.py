"""The junction-graph and edge-statistics parameters, stated once.

Each is a :class:`tissuestress.util.params.Param` (default, unit, valid values, help):
:func:`tissuestress.junctions.graph.extract` and :func:`tissuestress.junctions.edges.
orientation_fraction` take their defaults from here, and so do the pipeline's options, the
command-line flags and the napari controls made from them. The cone half-width Δω is the
paper's (:mod:`tissuestress.theory.paper`).
"""

from __future__ import annotations

from tissuestress.theory import paper
from tissuestress.util.params import Param

__all__ = ["REFINE", "POLISH", "MERGE_DISTANCE", "MAX_LINE_WIDTH", "DELTA_OMEGA"]

#: Sub-pixel vertex refinement (:func:`tissuestress.junctions.graph.extract`).
REFINE = Param(
    True, "sub-pixel vertex refinement (off: vertices at pixel corners, faster)", type=bool,
    label="refine vertices",
    doc="Vertices move to the least-squares intersection of lines fitted to the boundary "
        "pixels of their edges.")
#: Joint straight-edge fit of the vertices.
POLISH = Param(
    False, "also fit the vertices jointly to straight edges (slower, a little more accurate)",
    type=bool,
    doc="About 3 % smaller length errors for roughly 50 % more time; it assumes straight "
        "edges.")
#: Vertices joined by an edge this short are merged.
MERGE_DISTANCE = Param(
    None, "merge vertices joined by edges this short", unit="px", low=0,
    none="0.5 px refined, 1 px raw", metavar="PX",
    doc="``0`` merges only coincident vertices (4-fold vertices, vertex clusters).")
#: Widest 0-valued boundary line.
MAX_LINE_WIDTH = Param(
    3, "widest 0-valued boundary line; wider 0-regions are background", type=int, unit="px",
    low=1, metavar="PX")
#: Cone half-width of F(ω), the paper's π/10.
DELTA_OMEGA = Param(
    float(paper.value("delta_omega")), "cone half-width Δω of F(ω) (the paper's π/10)",
    unit="deg", metavar="DEG",
    low=0, low_open=True, high=90, label="Δω (deg)", step=1.0,
    doc="F(ω) is the fraction of a frame's edges whose orientation lies within Δω of ω.")
