"""The fluid/solid rule: which states are rigid, from their Born-Huang shear modulus G.

One rule for the whole package: :func:`modulus_threshold` splits pooled moduli at the Otsu
threshold of log10 |G| when the distribution is bimodal over enough decades, else at
:data:`FIXED_THRESHOLD`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FLOOR", "SOLID_MIN", "FIXED_THRESHOLD", "otsu_threshold", "modulus_threshold"]


#: |G| below this is the numerical floor (fluid); paper: ~1e-12
FLOOR = 1e-8


#: G above this is certainly solid
SOLID_MIN = 1e-4


#: threshold used when the pooled p.d.f.(G) is not bimodal
FIXED_THRESHOLD = 1e-6


def otsu_threshold(G, *, min_decades: float = 3.0, fallback: float = FIXED_THRESHOLD) -> float:
    r"""Threshold on the shear modulus between the fluid and solid peaks of p.d.f.(G).

    Fluid states have :math:`G` at the numerical floor (:math:`\sim 10^{-12}`, either sign),
    solid ones a finite :math:`G`: the distribution of :math:`\log_{10}|G|` is bimodal
    (paper, Fig. SGR b). The split is Otsu's (maximum between-class variance
    :math:`w_0 w_1(\mu_0 - \mu_1)^2`) over the sorted samples of :math:`\log_{10}|G|`, and
    the threshold is the geometric midpoint of the gap at that split (so it sits in the middle
    of an empty valley, not at the edge of the fluid peak). Otsu always splits; when the two
    classes' mean :math:`\log_{10}|G|` differ by less than ``min_decades`` the distribution is
    taken as unimodal (all solid or all fluid) and ``fallback`` is returned.

    Parameters
    ----------
    G : array_like, shape (n,)
        Shear moduli of many states (NaN ignored; exact zeros treated as 1e-300).
    min_decades : float, default 3
        Minimum separation of the class means (decades) to accept the split.
    fallback : float, default :data:`FIXED_THRESHOLD`
        Threshold returned for a unimodal distribution.

    Returns
    -------
    float
        Threshold :math:`G_c`; states with :math:`G > G_c` are solid.
    """
    g = np.asarray(G, dtype=float).ravel()
    g = g[np.isfinite(g)]
    if g.size < 2:
        raise ValueError("need at least two finite moduli")
    lg = np.sort(np.log10(np.maximum(np.abs(g), 1e-300)))
    if lg[0] == lg[-1]:
        return float(fallback)
    n = lg.size
    k = np.arange(1, n)  # split after k samples
    csum = np.cumsum(lg)[:-1]
    mu0 = csum / k
    mu1 = (lg.sum() - csum) / (n - k)
    between = k * (n - k) * (mu0 - mu1) ** 2
    between[lg[1:] == lg[:-1]] = -1.0  # cannot split between equal values
    i = int(np.argmax(between))
    if mu1[i] - mu0[i] < min_decades:
        return float(fallback)
    return float(10.0 ** (0.5 * (lg[i] + lg[i + 1])))


def modulus_threshold(G) -> tuple[float, str]:
    """Threshold :math:`G_c` between the fluid and solid peaks, by the rule of the module doc.

    Parameters
    ----------
    G : array_like
        Moduli of many states (NaN ignored).

    Returns
    -------
    threshold : float
    rule : str
        ``"otsu"`` or ``"fixed"``.
    """
    g = np.asarray(G, float).ravel()
    g = g[np.isfinite(g) & (g > -FLOOR)]
    if g.size >= 2 and np.any(np.abs(g) < FLOOR) and np.any(g > SOLID_MIN):
        return otsu_threshold(g), "otsu"
    return FIXED_THRESHOLD, "fixed"
