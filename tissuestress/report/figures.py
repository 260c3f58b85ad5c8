"""Matplotlib figures of the stress inference (used by the CLI, the reports and the plugin).

Every function draws into a given ``ax`` (or makes its own :class:`matplotlib.figure.Figure`
when ``ax`` is None, without pyplot, so nothing here needs a display or changes the backend)
and returns the Figure. :func:`save` writes a figure atomically.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from tissuestress.io import atomic_path
from tissuestress.junctions.edges import polar_histogram

__all__ = ["r_map", "c_star", "c_star_t1", "c_of_l", "polar", "stress_correlation", "sigma_fi",
           "tension_map", "stress_map", "significance", "save"]


def _fig_ax(ax, figsize=(5.0, 4.0), polar: bool = False):
    if ax is not None:
        return ax.figure, ax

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


def _stress_series(result, stress):
    """``[(name, values on the used frames)]`` from an array, a Series or a stress table."""

    if stress is None:
        return []
    used = result.used_frames
    if isinstance(stress, pd.DataFrame):
        return _table_series(stress, used)
    if isinstance(stress, pd.Series):
        return [(str(stress.name or "sigma"), stress.reindex(used).to_numpy(float))]
    return [("sigma", np.asarray(stress, float))]


def _table_series(stress, frames):
    """``[(column, values on frames)]`` of the numeric columns of a stress table (``frame`` +
    columns, or indexed by frame; ``gamma`` left out)."""

    df = stress.set_index("frame") if "frame" in stress.columns else stress
    cols = [c for c in df.columns if c != "gamma" and pd.api.types.is_numeric_dtype(df[c])]
    return [(str(c), df[c].reindex(frames).to_numpy(float)) for c in cols]


#: Legend names of the simulator's two stress measures.
STRESS_NAMES = {"sigma_xy": r"tension stress $\sigma_{xy}$",
                "sigma_e_xy": r"energy stress $\sigma^E_{xy}$"}


def c_star(result, ax=None, *, stress=None, stress_label: str | None = None, time=None,
           time_label: str | None = None, stress_unit: str = ""):
    """C*(t) = C(l*, t) with its edge-bootstrap band; known stresses on a twin axis.

    Parameters
    ----------
    result : InferenceResult
    ax : Axes, optional
    stress : DataFrame, Series, array_like (T_used,) or None
        Known stress: a stress table (``frame`` + columns, as
        :func:`tissuestress.io.read_stress` returns), a Series indexed by frame, or values on
        the used frames (same order as ``result.c_star``). Each series is drawn on the twin
        axis with its R(σ, C*) in the legend when ``result.stress`` has it.
    stress_label : str, optional
        Legend/axis label of a single unnamed series.
    time : Series or (Series, str), optional
        x values per frame (a Series indexed by frame: strain, or minutes), optionally with
        its axis label; default: the frame index.
    time_label : str, optional
        Label of the x axis when ``time`` is given without one.
    stress_unit : str
        Unit of the stress axis (e.g. ``"K_P A0"`` in the simulator), shown in its label.

    Returns
    -------
    Figure
    """

    fig, ax = _fig_ax(ax, figsize=(6.4, 3.6))
    fr = result.frames[result.frames["used"]]
    t = fr["frame"].to_numpy()
    xlabel = "frame"
    if isinstance(time, tuple):
        time, xlabel = time[0], time[1]
    if time is not None:
        x = pd.Series(time).reindex(t).to_numpy(float)
        if np.isfinite(x).all():
            t = x
            xlabel = time_label or (xlabel if xlabel != "frame" else "time")
    ax.fill_between(t, fr["c_star_low"], fr["c_star_high"], color="C0", alpha=0.3, lw=0,
                    label="95% interval (edge bootstrap)")
    ls = result.l_star
    ax.plot(t, result.c_star, color="C0", marker=".", ms=4,
            label=rf"$C^*(t)$, $l^*={ls:.2f}$" if np.isfinite(ls) else r"$C^*(t)$")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$C^*$ (fraction of edges with $l \leq l^*$)")
    handles, labels = ax.get_legend_handles_labels()
    series = _stress_series(result, stress)
    if series:
        ax2 = ax.twinx()
        for k, (name, vals) in enumerate(series[:2]):
            label = stress_label if (stress_label and len(series) == 1) else STRESS_NAMES.get(
                name, name)
            sc = result.stress.get(name) if getattr(result, "stress", None) else None
            if sc is not None and np.isfinite(sc.r_sigma_c_star):
                label += rf" ($R_{{\sigma,C^*}}={sc.r_sigma_c_star:.2f}$)"
            (ln,) = ax2.plot(t, vals, color=("C3", "C1")[k], lw=1.2, label=label)
            handles.append(ln)
            labels.append(label)
        unit = f" ({stress_unit})" if stress_unit else ""
        ax2.set_ylabel(("known stress" if len(series) > 1 else labels[-1].split(" ($R")[0])
                       + unit)
    ax.legend(handles, labels, loc="upper left", fontsize=7, framealpha=0.8)
    return fig


def c_of_l(result, ax=None, *, n_curves: int = 10, cmap: str = "viridis"):
    """Curves C(l) of a selection of frames coloured by time (colour bar), l* marked (Fig. 4d).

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

    pick = np.unique(np.linspace(0, C.shape[0] - 1, min(n_curves, C.shape[0])).astype(int))
    cm = mpl.colormaps[cmap]
    lo, hi = int(frames[0]), int(max(frames[-1], frames[0] + 1))
    norm = mpl.colors.Normalize(vmin=lo, vmax=hi)
    for i in pick:
        ax.plot(result.l_grid, C[i], color=cm(norm(frames[i])), lw=1.2)
    fig.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cm), ax=ax, label="frame")
    if np.isfinite(result.l_star):
        ax.axvline(result.l_star, color="k", ls="--", lw=1, label=rf"$l^*={result.l_star:.2f}$")
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xlabel(r"normalised length $l = L/\bar L$")
    ax.set_ylabel(r"$C(l)$ (fraction of edges with length $\leq l$)")
    ax.set_ylim(0, 1)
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

    fig, ax = _fig_ax(ax, figsize=(4.5, 4.5), polar=True)
    H, lb, wb = polar_histogram(table, frame, l_bins=np.linspace(0, l_max, n_l + 1),
                                omega_bins=np.linspace(0, 180, n_omega + 1), density=True)
    theta = np.deg2rad(np.concatenate([wb[:-1], wb + 180.0]))
    Hfull = np.concatenate([H, H], axis=1)
    im = ax.pcolormesh(theta, lb, Hfull, cmap=cmap, shading="flat")
    fig.colorbar(im, ax=ax, label="fraction of edges", shrink=0.7, pad=0.1)
    ax.set_title(f"frame {frame}: edge vectors (radius $l = L/\\bar L$)", fontsize=9)
    ax.set_ylim(0, l_max)
    ticks = [v for v in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0) if v < l_max]
    ax.set_rticks(ticks)
    ax.set_yticklabels([f"{v:g}" for v in ticks], fontsize=7, color="0.2",
                       bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none",
                             "alpha": 0.7})
    ax.set_rlabel_position(100)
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
    if np.isfinite(sc.omega_star):
        top.plot([sc.omega_star], [sc.r_f_max], "s", color="C1", ms=5)
    top.set_xlabel(r"orientation $\omega$ (deg)", color="C1")
    top.set_xlim(0, 180)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = top.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower right")
    return fig


def significance(result, ax=None):
    """Histogram of the surrogate maxima of the R map against the observed maximum.

    Parameters
    ----------
    result : InferenceResult
        With ``result.significance`` (:func:`tissuestress.stress.significance.max_correlation_test`).
    ax : matplotlib Axes, optional

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(5.0, 3.2))
    sig = getattr(result, "significance", None)
    if sig is None or sig.null.size == 0 or not np.isfinite(sig.statistic):
        ax.text(0.5, 0.5, "significance not tested\n(movie too short or test skipped)",
                transform=ax.transAxes, ha="center", va="center")
        ax.set_axis_off()
        return fig
    ax.hist(sig.null, bins=40, color="0.6", label=f"{sig.null.size} surrogates")
    ax.axvline(sig.statistic, color="C3", lw=2, label="this movie")
    ax.axvline(sig.null_quantile(0.95), color="k", ls=":", lw=1, label="95 % of the null")
    ax.set_xlabel(rf"max over the grid of $R$ (detrend: {sig.detrend})")
    ax.set_ylabel("surrogates")
    ax.set_title(result.verdict, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return fig


def c_star_t1(result, frames, *, time=None):
    """C*(t) above, T1 transitions and divisions per frame below, on one time axis.

    Parameters
    ----------
    result : InferenceResult
    frames : DataFrame
        The per-frame table of a pipeline result (``frames.csv``) with ``frame``, ``n_t1``
        and optionally ``n_divisions``.
    time : Series or (Series, str), optional
        As for :func:`c_star`.

    Returns
    -------
    Figure
    """

    fig = Figure(figsize=(6.4, 5.2), constrained_layout=True)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    c_star(result, ax1, time=time)
    t = frames["frame"].to_numpy()
    xlabel = "frame"
    tt = time[0] if isinstance(time, tuple) else time
    if tt is not None:
        x = pd.Series(tt).reindex(t).to_numpy(float)
        if np.isfinite(x).all():
            t, xlabel = x, (time[1] if isinstance(time, tuple) else "time")
    width = float(np.median(np.diff(t))) * 0.8 if t.size > 1 else 0.8
    ax2.bar(t, frames["n_t1"], width=width, color="C2", label="T1 transitions")
    if "n_divisions" in frames.columns and frames["n_divisions"].sum():
        ax2.plot(t, frames["n_divisions"], color="C4", marker=".", lw=1, label="divisions")
    ax2.set_ylabel("events per frame")
    ax2.set_xlabel(xlabel)
    ax2.legend(fontsize="small", loc="upper left")
    ax1.set_xlabel("")
    return fig


def stress_map(local, ax=None, *, frame=None, cmap: str = "viridis"):
    """Map of local C* (:func:`tissuestress.stress.stressmap.local_c_star`) over the field of view.

    Parameters
    ----------
    local : tissuestress.stress.stressmap.LocalCStar
    ax : matplotlib Axes, optional
    frame : int, optional
        One frame; default the mean over frames (NaN-aware), the map of where stress is high
        on average.
    cmap : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _fig_ax(ax, figsize=(5.0, 4.2))
    w = local.windows
    grid = local.grid(frame)
    extent = (w.x0, w.x0 + w.nx * w.size, w.y0, w.y0 + w.ny * w.size)
    im = ax.imshow(grid, cmap=cmap, extent=extent, origin="upper", interpolation="nearest")
    fig.colorbar(im, ax=ax, label=f"local C* (l* = {local.l_star:.2f})")
    when = "mean over frames" if frame is None else f"frame {frame}"
    shape = "Gaussian" if w.kind == "gaussian" else "square"
    tab = local.table if frame is None else local.table[local.table["frame"] == frame]
    half = float(np.nanmedian(tab["c_star_high"] - tab["c_star_low"])) / 2
    ax.set_title(f"local C*, {shape} windows of {w.size_cells:.3g} cells ({when});\n"
                 f"one window in one frame: ± {half:.3f} (median 95 % interval)", fontsize=9)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_aspect("equal")
    return fig


def save(fig, path, dpi: int = 110) -> Path:
    """Write a figure atomically (format from the suffix of ``path``, e.g. ``.png``)."""

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    return path


def sigma_fi(frames, ax=None, *, stress=None, time=None):
    """Force-inference stress σ_FI(t) (xx, yy, xy) beside C*(t) on a twin axis.

    Parameters
    ----------
    frames : pandas.DataFrame
        Per-frame table with ``frame``, ``sigma_fi_xx``, ``sigma_fi_yy``, ``sigma_fi_xy``
        (optionally ``sigma_fi_xy_std``, ``c_star``), as in ``frames.csv``.
    ax : matplotlib Axes, optional
    stress : pandas.DataFrame, optional
        Known stress (``frame`` + columns), drawn z-scored on the C* axis for comparison.
    time : (Series indexed by frame, str), optional
        x values and label (e.g. the shear strain); default: frame index.

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(6.0, 4.0))
    f = frames["frame"].to_numpy()
    x, xlabel = (f, "frame") if time is None else (time[0].reindex(f).to_numpy(), time[1])
    xy = frames["sigma_fi_xy"].to_numpy(float)
    ax.plot(x, xy, color="C0", lw=1.5, label=r"$\sigma_{FI,xy}$")
    if "sigma_fi_xy_std" in frames.columns:
        sd = frames["sigma_fi_xy_std"].to_numpy(float)
        ax.fill_between(x, xy - 2 * sd, xy + 2 * sd, color="C0", alpha=0.2, lw=0,
                        label=r"$\pm 2$ posterior s.d.")
    dev = 0.5 * (frames["sigma_fi_xx"].to_numpy(float) - frames["sigma_fi_yy"].to_numpy(float))
    ax.plot(x, dev, color="C3", lw=1, label=r"$(\sigma_{FI,xx}-\sigma_{FI,yy})/2$")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$\sigma_{FI}$ (mean tension / length)")
    handles, labels = ax.get_legend_handles_labels()
    if "c_star" in frames.columns and np.isfinite(frames["c_star"].to_numpy(float)).any():
        ax2 = ax.twinx()
        ax2.plot(x, frames["c_star"].to_numpy(float), color="k", lw=1.2, ls="--", label="C*")
        ax2.set_ylabel("C*")
        h2, l2 = ax2.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    if stress is not None:
        for k, (c, v) in enumerate(_table_series(stress, f)):
            if np.nanstd(v) > 0:
                z = (v - np.nanmean(v)) / np.nanstd(v) * np.nanstd(xy) + np.nanmean(xy)
                (h,) = ax.plot(x, z, color=f"C{4 + k}", lw=1, alpha=0.8,
                               label=f"{STRESS_NAMES.get(c, c)} (rescaled)")
                handles.append(h)
                labels.append(h.get_label())
    ax.legend(handles, labels, fontsize=7, loc="best")
    ax.set_title("force inference (Bayesian, ABIC) beside C*", fontsize=9)
    return fig


def tension_map(table, frame: int, ax=None, *, cmap: str = "magma"):
    """The junctions of one frame coloured by their inferred tension (y up, as in the data).

    Parameters
    ----------
    table : pandas.DataFrame
        Edge table with a ``tension`` column (``tissuestress infer --forces``).
    frame : int
    ax : matplotlib Axes, optional
    cmap : str

    Returns
    -------
    Figure
    """

    fig, ax = _fig_ax(ax, figsize=(5.5, 5.0))
    t = table[table["frame"] == frame]
    segs = np.stack([t[["x0", "y0"]].to_numpy(float), t[["x1", "y1"]].to_numpy(float)], axis=1)
    ten = t["tension"].to_numpy(float)
    ok = np.isfinite(ten)
    if (~ok).any():
        ax.add_collection(LineCollection(segs[~ok], colors="0.75", linewidths=0.8))
    if ok.any():
        lo, hi = np.percentile(ten[ok], [2, 98])
        lc = LineCollection(segs[ok], cmap=cmap, norm=Normalize(lo, hi), linewidths=1.8)
        lc.set_array(ten[ok])
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label="tension (mean 1)")
    ax.autoscale()
    ax.set_aspect("equal")
    ax.set_title(f"frame {frame}: inferred tensions (grey: not inferred)", fontsize=9)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    return fig
