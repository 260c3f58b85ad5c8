r"""The paper's numbers, each with where it is stated: the one table the package compares with.

*Origin of yield stress and mechanical plasticity in model biological tissues* (the reference of
this package). Every constant the reproduction (``tissuestress validate``, docs/validation.md)
sets or compares against is here, with the section of the paper it comes from, so that a
difference in a report can be traced to one line. Values are as printed; where the paper's text
is ambiguous the note says how it is read.

Use :data:`PAPER` (``key -> PaperValue``) or :func:`value`.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

__all__ = ["PaperValue", "PAPER", "value", "table"]


@dataclass(frozen=True)
class PaperValue:
    """One number of the paper.

    Attributes
    ----------
    value : float, int, tuple or str
        As printed (units of the paper: energy K_P A0, length sqrt(A0), angles in degrees).
    where : str
        Section, figure or equation of the paper.
    note : str
        How it is read, when the text needs reading.
    """

    value: object
    where: str
    note: str = ""


PAPER: dict[str, PaperValue] = {
    # ---- protocol (Methods, "Simulation Model")
    "n_cells": PaperValue(400, "Methods, Simulation Model", "N = 400 cells"),
    "n_seeds": PaperValue(84, "Methods, Simulation Model", "84 random initial samples per p0"),
    "gamma_max": PaperValue(6.0, "Methods, Simulation Model"),
    "dgamma": PaperValue(2e-3, "Methods, Simulation Model", "strain step"),
    "f_tol": PaperValue(1e-14, "Methods, Simulation Model",
                        "residual force on the cell centres below 1e-14"),
    "kappa_a": PaperValue(0.0, "Methods, Simulation Model", "K_A = 0, K_P = 1"),
    "p0_range": PaperValue((3.66, 4.0), "Methods, Simulation Model"),
    "p0_step": PaperValue(0.02, "Methods, Simulation Model",
                          "printed 'a step size of 0.2' with 'a finer step size of 0.02' for "
                          "3.8 <= p0 <= 3.82; read as 0.02 (0.2 would give two points)"),
    # ---- mechanics (Results, "The confluent jamming transition is not unique"; Fig. SGR)
    "p0_star": PaperValue(3.81, "Results, jamming transition; Fig. SGR a (top)",
                          "start-up shear modulus G0 vanishes"),
    "p0_yield_vanishes": PaperValue(4.0, "Results, jamming transition; Fig. SGR a (bottom)",
                                    "sigma_yield vanishes at p0 ~ 4"),
    "coexistence": PaperValue((3.81, 4.0), "Results; Fig. SGR b",
                              "0 < rho_solid < 1 for p0 in [3.81, 4]"),
    "g_floor": PaperValue(1e-12, "Results; Fig. SGR b",
                          "fluid peak of p.d.f.(G) near the numerical floor ~1e-12"),
    "k": PaperValue(0.0386, "Fig. SGR a caption",
                    "SGR elastic constant, the only fitting parameter; chi is only given as "
                    "proportional to <dE>/<E> (Eq. chi)"),
    # ---- stress inference (Results, "A novel method to infer tissue stresses")
    "l_star": PaperValue(0.61, "Results, stress inference; Fig. stress inference e",
                         "l* ~ 0.61, robust across p0"),
    "r_c_min": PaperValue(0.9, "Results, stress inference", "R_{sigma,C*} exceeds 0.9"),
    "omega_star": PaperValue(120.0, "Results, stress inference; Fig. e inset",
                             "omega* ~ 120 degrees"),
    "r_f_min": PaperValue(0.9, "Results, stress inference", "R_{sigma,F(omega*)} > 0.9"),
    "delta_omega": PaperValue(18.0, "Results, stress inference", "cone half-width pi/10"),
    "r_cf_min": PaperValue(0.93, "Results, stress inference; Fig. f",
                           "R_{C,F} > 0.93 inside the dashed circle"),
    # ---- avalanches (Results, "Dynamics of tissue plasticity", "Statistics of tissue avalanches")
    "tau": PaperValue(1.36, "Results, Statistics of tissue avalanches; Fig. avalanches b",
                      "printed as tau = -1.36 (the slope); exponent of P(S) ~ S^-tau on type-II "
                      "events (avalanches) pooled over p0; fit method and x_min not stated"),
    "s_s_flat": PaperValue("S_s independent of p0", "Fig. avalanches a inset",
                           "mean avalanche size (type II) does not vary significantly with p0"),
    "p0_propagation": PaperValue(3.72, "Fig. propagation (stress propagation)",
                                 "phi(r, dt) shown at p0 = 3.72"),
    "propagation": PaperValue("d_peaks grows faster than FWHM(phi_y)",
                              "Fig. propagation d", "drift along x (shear direction)"),
    "p0_cdf_s": PaperValue(3.79, "Fig. C as order parameter c", "c.d.f.(S) at several C*"),
    "s_large": PaperValue(25, "Fig. C as order parameter d", "P(S >= 25 | C*)"),
    "susceptible_angle": PaperValue(135.0, "Results, predicting avalanches",
                                    "delta L ~ gamma_dot L sin(2 phi): most negative at 3 pi/4"),
    # ---- SI
    "theta_range": PaperValue((0.05, 0.5), "SI, exponent of instability",
                              "power-law fit of c.d.f.(L) on 0.05 < L < 0.5; theta of "
                              "p(x) ~ x^theta, so slope of the c.d.f. minus one"),
    "theta_p0_max": PaperValue(3.81, "SI, exponent of instability",
                               "tissues in the solid regime only (p0 < 3.81)"),
    "mse_scale": PaperValue(1e-2, "SI, stress calibrations; Fig. fitting and error f",
                            "residuals ~ two orders of magnitude smaller than the stress"),
    "alpha_beta_trend": PaperValue("alpha and beta increase with p0", "SI; Fig. fitting d, e"),
}


def value(key: str):
    """The paper's value of ``key`` (see :data:`PAPER`).

    Raises
    ------
    KeyError
        Naming the known keys.
    """
    try:
        return PAPER[key].value
    except KeyError:
        raise KeyError(f"no paper value {key!r}; known: {sorted(PAPER)}") from None


def table():
    """All values as a DataFrame (index ``key``; columns ``value``, ``where``, ``note``)."""

    return pd.DataFrame(
        [{"key": k, "value": v.value, "where": v.where, "note": v.note} for k, v in PAPER.items()]
    ).set_index("key")
