"""Junctions: labelled frames to junction graphs and edge tables, and cells followed in time.

This layer owns the front end of the data model: the junction graph of a labelled frame
(vertices where three or more cells meet, junctions shared by two cells; :mod:`.graph` with its
numba kernels in :mod:`.graph_kernels`), the edge table and its per-frame statistics C(l), F(ω),
polar histograms and θ (:mod:`.edges`), and tracking of cells through a movie with T1s, divisions
and bursts (:mod:`.tracking`, kernels in :mod:`.tracking_kernels`, the T1 rules in
:mod:`.t1_rules`); their parameters are
stated once in :mod:`.defaults`. It imports :mod:`tissuestress.io`, :mod:`tissuestress.theory`
(the paper's Δω) and :mod:`tissuestress.util`, never the stress layer or the simulator.
"""

from __future__ import annotations

from tissuestress.junctions import (
    defaults,
    edges,
    graph,
    graph_kernels,
    t1_rules,
    tracking,
    tracking_kernels,
)
from tissuestress.junctions.graph import JunctionGraph, edge_table, extract, iter_graphs
from tissuestress.junctions.tracking import track

__all__ = ["defaults", "edges", "graph", "graph_kernels", "t1_rules", "tracking",
           "tracking_kernels", "JunctionGraph", "edge_table", "extract", "iter_graphs", "track"]
