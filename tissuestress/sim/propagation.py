r"""Propagation of plastic events inside avalanches: the field :math:`\phi(\mathbf r, \Delta t)`.

The two-point two-time function of the paper ("Dynamics of tissue plasticity"),

.. math:: \phi(\mathbf r, \Delta t) = \langle P(\mathbf r_0, t_0)\,P(\mathbf r_0 + \mathbf r,
   t_0 + \Delta t)\rangle,

is the conditional probability of a T1 at separation :math:`\mathbf r` and time lag
:math:`\Delta t` after a T1 of the same avalanche. It is estimated from every ordered pair of
distinct T1 events of one avalanche (time = minimiser iteration, position = the centre of the
lost edge), with minimum-image separations in the sheared periodic box, binned and divided by
the number of events (:func:`propagation_field`). The cuts :math:`\phi_x = \phi(x, y\approx0)
/\sum_x\phi(x, y\approx0)` and :math:`\phi_y` give the separation of the two :math:`\phi_x`
peaks (a drift: the paper's "longitudinal wave" along the shear direction) and the FWHM of
:math:`\phi_y` (a diffusive spread) against :math:`\Delta t` (:func:`propagation_profiles`).

Input: the T1 table of a simulator run recorded with ``record_intra_t1=True`` and labelled by
:func:`tissuestress.sim.avalanches.t1_in_avalanches` (columns ``avalanche``, ``iteration``, ``x``,
``y``, optionally ``gamma_box``); or any table of plastic events with those columns (e.g. T1s
tracked in a movie, with the frame as time and ``box=None``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit

from tissuestress.sim.space import _min_image_many
from tissuestress.sim.space import min_image_xy as _min_image

__all__ = [
    "PropagationField",
    "propagation_field",
    "PropagationProfiles",
    "propagation_profiles",
    "minimum_image",
]


@njit(cache=True)
def _pair_histogram(starts, t, x, y, dt_edges, x_edges, y_edges, lx, ly, bxs, periodic, counts):
    """counts[kt, kx, ky] += 1 for ordered pairs (i, j), i != j, in the same group.

    Groups are contiguous ranges starts[g]:starts[g+1] with t sorted inside each; bxs[i] is
    the x-offset of the (bx, ly) lattice vector for pairs originating at event i.
    """
    ndt = dt_edges.size - 1
    nx = x_edges.size - 1
    ny = y_edges.size - 1
    for g in range(starts.size - 1):
        a, b = starts[g], starts[g + 1]
        tg = t[a:b]  # sorted within the group
        for i in range(a, b):
            j0 = a + np.searchsorted(tg, t[i] + dt_edges[0], side="left")
            for j in range(j0, b):
                dt = t[j] - t[i]
                if dt >= dt_edges[ndt]:
                    break
                if i == j or dt < dt_edges[0]:
                    continue
                dx = x[j] - x[i]
                dy = y[j] - y[i]
                if periodic:
                    dx, dy = _min_image(dx, dy, lx, ly, bxs[i])
                kx = np.searchsorted(x_edges, dx, side="right") - 1
                ky = np.searchsorted(y_edges, dy, side="right") - 1
                if kx < 0 or kx >= nx or ky < 0 or ky >= ny:
                    continue
                kt = np.searchsorted(dt_edges, dt, side="right") - 1
                counts[kt, kx, ky] += 1


def _box(box):
    if box is None:
        return 1.0, 1.0, 0.0, False
    try:
        lx, ly, tilt = (float(v) for v in box)
    except (TypeError, ValueError):
        raise ValueError("box must be (Lx, Ly, tilt)") from None
    if not (lx > 0 and ly > 0 and np.isfinite(lx) and np.isfinite(ly) and np.isfinite(tilt)):
        raise ValueError(f"box must have finite Lx, Ly > 0 and a finite tilt, got {box!r}")
    return lx, ly, tilt * ly, True


def minimum_image(dx, dy, box) -> tuple[np.ndarray, np.ndarray]:
    r"""Minimum-image separation in a sheared (Lees-Edwards) periodic box.

    Parameters
    ----------
    dx, dy : array_like
        Raw separations (same shape).
    box : (Lx, Ly, tilt)
        Box side lengths and tilt :math:`\gamma_{box}`: images are
        :math:`\mathbf r + n_x(L_x, 0) + n_y(\gamma_{box}L_y, L_y)` (docs/physics.md).

    Returns
    -------
    (ndarray, ndarray)
        The image of smallest Euclidean length.
    """
    lx, ly, bx, _ = _box(box)
    dx = np.ascontiguousarray(dx, dtype=float)
    dy = np.ascontiguousarray(dy, dtype=float)
    if dx.shape != dy.shape or not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dy))):
        raise ValueError("dx and dy must be finite arrays of the same shape")
    ox, oy = np.empty(dx.size), np.empty(dx.size)
    _min_image_many(dx.ravel(), dy.ravel(), lx, ly, bx, ox, oy)
    return ox.reshape(dx.shape), oy.reshape(dy.shape)


@dataclass(frozen=True)
class PropagationField:
    r"""Binned :math:`\phi(\mathbf r, \Delta t)`.

    Attributes
    ----------
    phi : ndarray, shape (n_dt, n_x, n_y)
        Pair counts divided by ``n_events``: the probability, given a T1 at
        :math:`(\mathbf r_0, t_0)`, of another T1 of the same avalanche with separation in the
        spatial bin and time lag in the :math:`\Delta t` bin.
    counts : ndarray of int64, shape (n_dt, n_x, n_y)
        Ordered pair counts.
    dt_edges, x_edges, y_edges : ndarray
        Bin edges (time in minimiser iterations; space in the events' length unit).
    n_events : int
        Number of T1 events (pair origins).
    """

    phi: np.ndarray
    counts: np.ndarray
    dt_edges: np.ndarray
    x_edges: np.ndarray
    y_edges: np.ndarray
    n_events: int


def _edges(value, name: str) -> np.ndarray:
    e = np.ascontiguousarray(value, dtype=float)
    if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise ValueError(f"{name} must be a strictly increasing 1-D array of >= 2 bin edges")
    return e


def propagation_field(events: pd.DataFrame, r_bins, dt_bins, box=None) -> PropagationField:
    r"""Two-point two-time function of T1 events inside avalanches (paper Eq. for :math:`\phi`).

    :math:`\phi(\mathbf r, \Delta t) = \langle P(\mathbf r_0, t_0) P(\mathbf r_0 + \mathbf r,
    t_0 + \Delta t)\rangle` is estimated from every ordered pair of distinct events of the
    same avalanche with :math:`\Delta t = t_j - t_i \ge` ``dt_bins[0]``, normalised by the
    number of events, so :math:`\phi` is the conditional probability of a second T1 in the bin.

    Parameters
    ----------
    events : DataFrame
        One row per T1 event with columns ``avalanche`` (id), ``iteration`` (time = minimiser
        progress), ``x``, ``y`` (position, e.g. the centre of the lost edge).
    r_bins : array_like or (array_like, array_like)
        Spatial bin edges, shared by x and y or given separately.
    dt_bins : array_like
        Time-lag bin edges (iterations), increasing; a pair counts when
        ``dt_bins[0] <= dt < dt_bins[-1]``.
    box : (Lx, Ly, tilt), optional
        Sheared periodic box for minimum-image separations (see :func:`minimum_image`);
        ``None`` for open boundaries. ``tilt`` may be the name of a column of ``events``
        (e.g. ``"gamma_box"``) when the box tilt differs between avalanches; the origin
        event's tilt is used for each pair.

    Returns
    -------
    PropagationField
    """
    need = {"avalanche", "iteration", "x", "y"}
    if not isinstance(events, pd.DataFrame) or not need <= set(events.columns):
        raise ValueError(f"events must be a DataFrame with columns {sorted(need)}")
    if isinstance(r_bins, tuple | list) and len(r_bins) == 2 and np.ndim(r_bins[0]) == 1:
        x_edges, y_edges = _edges(r_bins[0], "r_bins[0]"), _edges(r_bins[1], "r_bins[1]")
    else:
        x_edges = y_edges = _edges(r_bins, "r_bins")
    dt_edges = _edges(dt_bins, "dt_bins")
    tilt_col = None
    if box is not None and len(box) == 3 and isinstance(box[2], str):
        tilt_col = box[2]
        if tilt_col not in events.columns:
            raise ValueError(f"box tilt column {tilt_col!r} is not in events")
        box = (box[0], box[1], 0.0)
    lx, ly, bx, periodic = _box(box)
    ev = events.sort_values(["avalanche", "iteration"], kind="stable")
    if tilt_col is not None:
        tilts = ev[tilt_col].to_numpy(dtype=float)
        if not np.all(np.isfinite(tilts)):
            raise ValueError(f"events[{tilt_col!r}] must be finite")
        bxs = np.ascontiguousarray(tilts * ly)
    else:
        bxs = np.full(len(ev), bx)
    t = np.ascontiguousarray(ev["iteration"].to_numpy(dtype=float))
    x = np.ascontiguousarray(ev["x"].to_numpy(dtype=float))
    y = np.ascontiguousarray(ev["y"].to_numpy(dtype=float))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("events iteration, x and y must be finite")
    aval = ev["avalanche"].to_numpy()
    change = np.flatnonzero(aval[1:] != aval[:-1]) + 1
    starts = np.concatenate([[0], change, [aval.size]]).astype(np.int64)
    counts = np.zeros((dt_edges.size - 1, x_edges.size - 1, y_edges.size - 1), dtype=np.int64)
    if aval.size:
        _pair_histogram(starts, t, x, y, dt_edges, x_edges, y_edges, lx, ly, bxs, periodic, counts)
    n = int(aval.size)
    phi = counts / n if n else counts.astype(float)
    return PropagationField(phi, counts, dt_edges, x_edges, y_edges, n)


@dataclass(frozen=True)
class PropagationProfiles:
    r"""Cuts of :math:`\phi` and their summary per :math:`\Delta t` bin.

    Attributes
    ----------
    table : DataFrame
        Per :math:`\Delta t` bin: ``dt``, ``dt_lo``, ``dt_hi``, ``peak_left``, ``peak_right``
        (positions of the :math:`\phi_x` maxima on each side of 0), ``peak_separation``,
        ``fwhm_y`` (full width at half maximum of :math:`\phi_y`), ``fwhm_x``, ``n_pairs``.
    phi_x : ndarray, shape (n_dt, n_x)
        :math:`\phi(x, y\approx0)/\sum_x\phi(x, y\approx0)`.
    phi_y : ndarray, shape (n_dt, n_y)
        :math:`\phi(x\approx0, y)/\sum_y\phi(x\approx0, y)`.
    x, y : ndarray
        Bin centres.
    """

    table: pd.DataFrame
    phi_x: np.ndarray
    phi_y: np.ndarray
    x: np.ndarray
    y: np.ndarray


def _strip(edges: np.ndarray, half_width: float | None) -> np.ndarray:
    centres = 0.5 * (edges[1:] + edges[:-1])
    if half_width is None:
        k = np.searchsorted(edges, 0.0, side="right") - 1
        if k < 0 or k >= centres.size:
            raise ValueError("the bins do not contain 0; give a strip half-width")
        return np.array([k])
    sel = np.flatnonzero(np.abs(centres) <= half_width)
    if sel.size == 0:
        raise ValueError("no bin centre within the strip")
    return sel


def _peak(centres: np.ndarray, prof: np.ndarray, side: np.ndarray) -> float:
    idx = np.flatnonzero(side)
    if idx.size == 0 or not np.any(prof[idx] > 0):
        return np.nan
    k = idx[np.argmax(prof[idx])]
    if 0 < k < prof.size - 1 and side[k - 1] and side[k + 1]:
        a, b, c = prof[k - 1], prof[k], prof[k + 1]
        den = a - 2 * b + c
        if den < 0:
            h = centres[k + 1] - centres[k]
            return float(centres[k] + 0.5 * h * (a - c) / den)
    return float(centres[k])


def _fwhm(centres: np.ndarray, prof: np.ndarray) -> float:
    if not np.any(prof > 0):
        return np.nan
    k = int(np.argmax(prof))
    half = 0.5 * prof[k]
    left = k
    while left > 0 and prof[left - 1] > half:
        left -= 1
    right = k
    while right < prof.size - 1 and prof[right + 1] > half:
        right += 1
    if left == 0 or right == prof.size - 1:
        return np.nan  # the half maximum is not reached inside the bins

    def cross(i_out, i_in):
        f0, f1 = prof[i_out], prof[i_in]
        return centres[i_out] + (half - f0) / (f1 - f0) * (centres[i_in] - centres[i_out])

    return float(cross(right + 1, right) - cross(left - 1, left))


def propagation_profiles(
    field: PropagationField, *, strip: float | None = None, x_exclude: float = 0.0
) -> PropagationProfiles:
    r"""Profiles :math:`\phi_x`, :math:`\phi_y`; :math:`\phi_x` peak separation, FWHM.

    :math:`\phi_x = \phi(x, y=0)/\sum_x\phi(x, y=0)` uses the y bin containing 0 (or all bins
    with :math:`|y| \le` ``strip``); :math:`\phi_y` likewise. Peaks of :math:`\phi_x` are the
    maxima over :math:`x < -x_{ex}` and :math:`x > x_{ex}` (parabolic sub-bin refinement);
    the FWHM is linearly interpolated and NaN if the half maximum is not reached inside the
    bins.

    Parameters
    ----------
    field : PropagationField
    strip : float, optional
        Half-width of the strip around the axis; default: the single bin containing 0.
    x_exclude : float, default 0
        Ignore bins with :math:`|x| \le` ``x_exclude`` when locating the two :math:`\phi_x`
        peaks (e.g. to skip a central, non-propagating component).

    Returns
    -------
    PropagationProfiles
    """
    xe, ye = field.x_edges, field.y_edges
    xc, yc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1])
    ysel, xsel = _strip(ye, strip), _strip(xe, strip)
    cut_x = field.phi[:, :, ysel].sum(axis=2)
    cut_y = field.phi[:, xsel, :].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        phi_x = cut_x / cut_x.sum(axis=1, keepdims=True)
        phi_y = cut_y / cut_y.sum(axis=1, keepdims=True)
    rows = []
    for k in range(field.phi.shape[0]):
        px, py = np.nan_to_num(phi_x[k]), np.nan_to_num(phi_y[k])
        left = _peak(xc, px, xc < -x_exclude)
        right = _peak(xc, px, xc > x_exclude)
        rows.append(
            {
                "dt": 0.5 * (field.dt_edges[k] + field.dt_edges[k + 1]),
                "dt_lo": field.dt_edges[k],
                "dt_hi": field.dt_edges[k + 1],
                "peak_left": left,
                "peak_right": right,
                "peak_separation": right - left,
                "fwhm_y": _fwhm(yc, py),
                "fwhm_x": _fwhm(xc, px),
                "n_pairs": int(field.counts[k].sum()),
            }
        )
    return PropagationProfiles(pd.DataFrame(rows), phi_x, phi_y, xc, yc)
