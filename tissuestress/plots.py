"""Matplotlib figures of the stress inference (used by the CLI, the reports and the plugin).

Every function draws into a given ``ax`` (or makes its own :class:`matplotlib.figure.Figure`
when ``ax`` is None, without pyplot, so nothing here needs a display or changes the backend)
and returns the Figure. :func:`save` writes a figure atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["r_map", "c_star", "c_of_l", "polar", "stress_correlation", "save"]


def _fig_ax(ax, figsize=(5.0, 4.0), polar: bool = False):
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection="polar" if polar else None)
    return fig, ax


def r_map(result, ax=None, *, cmap: str = "RdBu_r"):
    """Colour map of R_{C(l),F(ω)} with (ω*, l*) marked (paper Fig. 4f).

    Parameters
    ----------
    result : InferenceResult
    ax : matplotlib Axes, optional

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax)
    R = np.asarray(result.r_map, float)
    om, lg = np.asarray(result.omega_grid), np.asarray(result.l_grid)
    order = np.argsort(om)
    im = ax.pcolormesh(om[order], lg, np.ma.masked_invalid(R[:, order]), cmap=cmap, vmin=-1,
                       vmax=1, shading="nearest")
    fig.colorbar(im, ax=ax, label=r"$R_{C(l),F(\omega)}$")
    if np.isfinite(result.l_star) and np.isfinite(result.omega_star):
        ax.plot([result.omega_star], [result.l_star], marker="x", color="k", ms=10, mew=2)
        lo, hi = result.l_star_interval
        if np.isfinite(lo) and np.isfinite(hi):
            ax.plot([result.omega_star] * 2, [lo, hi], color="k", lw=1)
        ax.set_title(rf"$l^*={result.l_star:.2f}$, $\omega^*={result.omega_star:.0f}°$, "
                     rf"$R_{{max}}={result.r_max:.2f}$ (bar: 95% over frames)", fontsize=9)
    else:
        ax.text(0.5, 0.5, "R map undefined\n(too few frames or constant series)",
                transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel(r"orientation $\omega$ (deg)")
    ax.set_ylabel(r"normalised length $l$")
    ax.set_xlim(0, 180)
    return fig


def c_star(result, ax=None, *, stress=None, stress_label: str = r"$\sigma$"):
    """C*(t) = C(l*, t) with its edge-bootstrap band; optionally a stress on a twin axis.

    Parameters
    ----------
    result : InferenceResult
    ax : Axes, optional
    stress : array_like (T_used,) or None
        Stress on the used frames (same order as ``result.c_star``).
    stress_label : str

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(6.0, 3.5))
    fr = result.frames[result.frames["used"]]
    t = fr["frame"].to_numpy()
    ax.fill_between(t, fr["c_star_low"], fr["c_star_high"], color="C0", alpha=0.3, lw=0,
                    label="95% band (edge bootstrap)")
    ax.plot(t, result.c_star, color="C0", marker=".", label=r"$C^*(t)$")
    ax.set_xlabel("frame")
    ax.set_ylabel(rf"$C^* = C(l^*={result.l_star:.2f})$" if np.isfinite(result.l_star)
                  else r"$C^*$")
    if stress is not None:
        ax2 = ax.twinx()
        ax2.plot(t, np.asarray(stress, float), color="C3", lw=1, label=stress_label)
        ax2.set_ylabel(stress_label, color="C3")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def c_of_l(result, ax=None, *, n_curves: int = 10, cmap: str = "viridis"):
    """Curves C(l) of a selection of frames coloured by time, with l* marked (paper Fig. 4d).

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax)
    C = np.asarray(result.cumulative)
    frames = result.used_frames
    if C.shape[0] == 0:
        ax.text(0.5, 0.5, "no usable frame", transform=ax.transAxes, ha="center")
        return fig
    import matplotlib as mpl

    pick = np.unique(np.linspace(0, C.shape[0] - 1, min(n_curves, C.shape[0])).astype(int))
    cm = mpl.colormaps[cmap]
    span = max(frames[-1] - frames[0], 1)
    for i in pick:
        ax.plot(result.l_grid, C[i], color=cm((frames[i] - frames[0]) / span), lw=1.2,
                label=f"frame {frames[i]}" if i in (pick[0], pick[-1]) else None)
    if np.isfinite(result.l_star):
        ax.axvline(result.l_star, color="k", ls="--", lw=1, label=rf"$l^*={result.l_star:.2f}$")
    ax.set_xlabel(r"normalised length $l = L/\bar L$")
    ax.set_ylabel(r"$C(l)$")
    ax.legend(fontsize=8)
    return fig


def polar(table, frame: int, ax=None, *, l_max: float = 2.5, n_l: int = 25, n_omega: int = 36,
          cmap: str = "magma_r"):
    """Polar histogram of one frame's edge vectors: radius l = L/mean L, azimuth ω (Fig. 4a,b).

    An undirected edge at ω is drawn at ω and ω + 180°, so the picture is point-symmetric.

    Parameters
    ----------
    table : DataFrame
        Edge table.
    frame : int
        Frame id.
    ax : polar Axes, optional
    l_max, n_l, n_omega
        Radial range and bin numbers (ω bins over [0°, 180°)).

    Returns
    -------
    Figure
    """
    from .edges import polar_histogram

    fig, ax = _fig_ax(ax, figsize=(4.5, 4.5), polar=True)
    H, lb, wb = polar_histogram(table, frame, l_bins=np.linspace(0, l_max, n_l + 1),
                                omega_bins=np.linspace(0, 180, n_omega + 1), density=True)
    theta = np.deg2rad(np.concatenate([wb[:-1], wb + 180.0]))
    Hfull = np.concatenate([H, H], axis=1)
    im = ax.pcolormesh(theta, lb, Hfull, cmap=cmap, shading="flat")
    fig.colorbar(im, ax=ax, label="fraction of edges", shrink=0.7, pad=0.1)
    ax.set_title(f"frame {frame}: edge vectors (radius $l$)", fontsize=9)
    ax.set_ylim(0, l_max)
    return fig


def stress_correlation(sc, ax=None):
    """R_{σ,C(l)} against l with l* marked and, on a top axis, R_{σ,F(ω)} (Fig. 4e and inset).

    Parameters
    ----------
    sc : StressCorrelation
    ax : Axes, optional

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax)
    ax.plot(sc.l_grid, sc.r_sigma_c, color="C0", label=rf"$R_{{\sigma,C(l)}}$ ({sc.name})")
    if np.isfinite(sc.l_star):
        ax.plot([sc.l_star], [sc.r_c_max], "o", color="C0",
                label=rf"$l^*={sc.l_star:.2f}$, $R={sc.r_c_max:.2f}$")
    ax.set_xlabel(r"normalised length $l$", color="C0")
    ax.set_ylabel("Pearson R")
    ax.set_ylim(-1.05, 1.05)
    top = ax.twiny()
    top.plot(sc.omega_grid, sc.r_sigma_f, color="C1", lw=1,
             label=rf"$R_{{\sigma,F(\omega)}}$, $\omega^*={sc.omega_star:.0f}°$"
             if np.isfinite(sc.omega_star) else r"$R_{\sigma,F(\omega)}$")
    top.set_xlabel(r"orientation $\omega$ (deg)", color="C1")
    top.set_xlim(0, 180)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = top.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower right")
    return fig


def save(fig, path, dpi: int = 110) -> Path:
    """Write a figure atomically (format from the suffix of ``path``, e.g. ``.png``)."""
    from .io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    return path
