"""Stress: the paper's inference from edge tables, its significance, local maps, and forces.

This layer owns what is inferred from junctions: the R_{C(l),F(ω)} map, l*, ω*, C*(t) with
intervals and calibrations (:mod:`.inference`), the trend-robust surrogate test of R_max
(:mod:`.significance`), local C* in windows (:mod:`.stressmap`), and Bayesian force inference
(tensions, pressures, σ_FI; :mod:`.forces`, its marginal likelihood and ABIC in :mod:`.abic`)
as an independent estimate; their parameters are stated once in :mod:`.defaults`. It imports
:mod:`tissuestress.junctions`, :mod:`tissuestress.io` and :mod:`tissuestress.util`, never the
simulator: simulator states reach it as edge tables or networks made in :mod:`tissuestress.sim`.
"""

from __future__ import annotations

from tissuestress.stress import abic, defaults, forces, inference, kernels, significance, stressmap

__all__ = ["abic", "defaults", "forces", "inference", "kernels", "significance", "stressmap"]
