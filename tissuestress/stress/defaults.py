"""The inference parameters, stated once: bootstrap, seed, frames used, significance, stress map.

Each is a :class:`tissuestress.util.params.Param` (default, unit, valid values, help):
:func:`tissuestress.stress.inference.infer`, :func:`~tissuestress.stress.inference.
stress_correlations`, :func:`tissuestress.stress.significance.max_correlation_test` and
:func:`tissuestress.stress.stressmap.local_c_star` take their defaults and checks from here, and
so do the pipeline's options, the command-line flags and the napari controls made from them.
"""

from __future__ import annotations

from tissuestress.util.params import Param

__all__ = ["N_BOOT", "SEED", "MIN_EDGES", "N_SURROGATES", "DETREND", "SURROGATE",
           "MAP_WINDOW", "MAP_KIND"]

#: Bootstrap resamples of the intervals of l*, ω*, R_max and C*(t).
N_BOOT = Param(
    200, "bootstrap resamples for the intervals (0: none)", type=int, low=0, metavar="N",
    label="bootstrap", step=50, gui_max=10000,
    doc="Frames are resampled for l*, ω* and R_max, edges within frames for C*(t).")
#: Seed of every random choice.
SEED = Param(0, "seed of every random choice (bootstraps, surrogates)", type=int, low=0)
#: Fewest interior edges of a frame used in the correlation.
MIN_EDGES = Param(
    10, "frames with fewer interior edges are left out of the correlation", type=int, low=1,
    metavar="N")
#: Surrogates of the significance test of R_max.
N_SURROGATES = Param(
    999, "surrogates of the significance test of R_max (0: no test, p = NaN)", type=int,
    low=0, metavar="N", step=100, gui_max=100000)
#: Detrending of the significance test.
DETREND = Param(
    "diff", "detrending of the significance test (diff: first differences)", type=str,
    choices=("none", "diff", "linear", "smooth"),
    doc="Chosen by the false-positive rate and power measured in docs/inference.md; the R "
        "map, l*, ω* and R_max themselves are those of the raw series.")
#: Surrogate construction of the significance test.
SURROGATE = Param(
    "aaft", "surrogate construction of the significance test", type=str,
    choices=("phase", "aaft", "shift", "block"),
    doc="Amplitude-adjusted Fourier surrogates by default (docs/inference.md).")
#: Window side of the stress map, in cells.
MAP_WINDOW = Param(
    3.0, "stress map: window side in cells (local C* at l*; 0: no map)", unit="cells", low=0,
    metavar="CELLS")
#: Window shape of the stress map.
MAP_KIND = Param(
    "gaussian", "stress map window shape", type=str, choices=("square", "gaussian"),
    doc="Gaussian windows track the local stress better than squares of the same effective "
        "area (docs/stress_benchmark.md).")
