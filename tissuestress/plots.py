"""Matplotlib figures of the stress inference (used by the CLI, the reports and the plugin).

Every function draws into a given ``ax`` (or makes its own :class:`matplotlib.figure.Figure`
when ``ax`` is None, without pyplot, so nothing here needs a display or changes the backend)
and returns the Figure. :func:`save` writes a figure atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["r_map", "c_star", "c_star_t1", "c_of_l", "polar", "stress_correlation", "sigma_fi",
           "tension_map", "stress_map", "significance", "save"]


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


def _stress_series(result, stress):
    """``[(name, values on the used frames)]`` from an array, a Series or a stress table."""
    import pandas as pd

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
    import pandas as pd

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
    import pandas as pd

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
    import matplotlib as mpl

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
    from .edges import polar_histogram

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
        With ``result.significance`` (:func:`tissuestress.significance.max_correlation_test`).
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
    import pandas as pd
    from matplotlib.figure import Figure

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
    """Map of local C* (:func:`tissuestress.stressmap.local_c_star`) over the field of view.

    Parameters
    ----------
    local : tissuestress.stressmap.LocalCStar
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
    from .io import atomic_path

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
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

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


# ----------------------------------------------------------------------------- validation
# Figures of docs/validation.md (the paper's reproduction). Each takes the JSON-friendly tables
# of :func:`tissuestress.mechanics.reproduce` ({column: list}), so a report is redrawn from its
# summary JSON alone. The paper's values come from :mod:`tissuestress.paper`.

__all__ += [
    "validation_start_up", "validation_yield", "validation_solid", "validation_sizes",
    "validation_avalanche_stats", "validation_inference", "validation_propagation",
    "validation_failure", "validation_theta", "validation_calibration", "validation_trace",
    "validation_triggers",
]  # fmt: skip


def _panels(n: int, w: float = 4.6, h: float = 3.6):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * n, h), layout="constrained")
    return fig, [fig.add_subplot(1, n, i + 1) for i in range(n)]


def _col(t: dict, key: str) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in t[key]], dtype=float)


def validation_start_up(t: dict, p0_star: float):
    """G0(p0) and the rigid fraction of start-up states (paper Fig. SGR a, top)."""
    from .paper import value

    fig, (a, b) = _panels(2)
    p = _col(t, "p0")
    a.errorbar(p, _col(t, "G0_mean"), _col(t, "G0_sem"), marker="o", label="Born-Huang $G_0$")
    if "slope_e_mean" in t:
        a.errorbar(p, _col(t, "slope_e_mean"), _col(t, "slope_e_sem"), marker="s", ls="--",
                   label=r"start-up slope of $\sigma^E_{xy}$")
    a.axvline(value("p0_star"), color="gray", lw=0.8, ls="--", label="paper $p_0^*$")
    a.set_xlabel("$p_0$")
    a.set_ylabel("start-up modulus ($K_P$)")
    a.legend(fontsize=8)
    b.plot(p, _col(t, "solid_fraction_0"), "o-")
    b.axhline(0.5, color="gray", lw=0.5)
    if np.isfinite(p0_star):
        b.axvline(p0_star, color="C3", label=f"here {p0_star:.3f}")
    b.axvline(value("p0_star"), color="gray", ls="--", label=f"paper {value('p0_star')}")
    b.set_xlabel("$p_0$")
    b.set_ylabel(r"fraction of $\gamma=0$ states with $G_0 > G_c$")
    b.legend(fontsize=8)
    return fig


def validation_yield(t: dict, sgr: dict | None = None, k: float | None = None):
    """sigma_yield(p0), both stress measures, with the dual-state SGR prediction (Fig. SGR a)."""
    fig, (a,) = _panels(1, 5.4)
    p = _col(t, "p0")
    a.errorbar(p, _col(t, "sigma_yield"), _col(t, "sigma_yield_sem"), marker="o",
               label=r"tension stress $\sigma_{xy}$ (paper's $\sigma$)")
    a.errorbar(p, _col(t, "sigma_e_yield"), _col(t, "sigma_e_yield_sem"), marker="s", ls="--",
               label=r"energy stress $\sigma^E_{xy}$")
    if sgr:
        q, s = _col(sgr, "p0"), _col(sgr, "sigma")
        ok = np.isfinite(s)
        a.plot(q[ok], s[ok], "k-", lw=2, alpha=0.6,
               label="dual-state SGR" + (f", $k={k:.3g}$" if k is not None else ""))
    a.axhline(0, color="gray", lw=0.5)
    a.set_xlabel("$p_0$")
    a.set_ylabel(r"$\sigma_{yield}$ ($K_P\sqrt{A_0}$), mean $\pm$ s.e. over runs")
    a.legend(fontsize=8)
    return fig


def validation_solid(solid: dict, pdf: dict, threshold: float, rule: str):
    """rho_solid(p0) and p.d.f.(log10|G|) (paper Fig. SGR b)."""
    from .paper import value

    fig, (a, b) = _panels(2)
    a.errorbar(_col(solid, "p0"), _col(solid, "rho_solid"), _col(solid, "rho_solid_sem"),
               marker="o")
    lo, hi = value("coexistence")
    a.axvspan(lo, hi, color="gray", alpha=0.15, label="paper: coexistence")
    a.set_xlabel("$p_0$")
    a.set_ylabel(r"$\rho_{solid}$ (steady window)")
    a.set_ylim(-0.05, 1.05)
    a.legend(fontsize=8)
    p = _col(pdf, "p0")
    for p0 in np.unique(p):
        sel = p == p0
        c = 0.5 * (_col(pdf, "log10_G_lo")[sel] + _col(pdf, "log10_G_hi")[sel])
        b.plot(c, _col(pdf, "density")[sel], drawstyle="steps-mid", label=f"{p0:.2f}")
    b.axvline(np.log10(threshold), color="k", ls="--", lw=1, label=f"$G_c$ ({rule})")
    b.set_xlabel(r"$\log_{10}|G|$")
    b.set_ylabel("p.d.f.")
    b.legend(fontsize=7, ncol=2, title="$p_0$", title_fontsize=7)
    return fig


def _log_hist(sizes: np.ndarray, n_bins: int = 15):
    smax = int(sizes.max())
    edges = np.unique(np.round(np.logspace(0, np.log10(smax + 1), n_bins)).astype(int))
    if edges[-1] <= smax:
        edges = np.r_[edges, smax + 1]
    cnt, e = np.histogram(sizes, bins=edges)
    cent = np.sqrt(e[:-1] * np.maximum(e[1:] - 1, e[:-1]))
    return cent, cnt / (np.diff(e) * sizes.size), cnt


def validation_sizes(sizes_ii, fit: dict | None, sizes_i=None, scaled_drops=None):
    """P(S) of tissue avalanches (type II) with the fitted law; scaled drops (Fig. avalanches b)."""
    from .paper import value
    from .powerlaw import pmf

    fig, (a, b) = _panels(2)
    s = np.asarray(sizes_ii, dtype=np.int64)
    if s.size:
        c, d, cnt = _log_hist(s)
        ok = cnt > 0
        a.loglog(c[ok], d[ok], "o", label=f"type II (avalanches), {s.size} events")
        if fit is not None:
            ss = np.arange(fit["x_min"], int(s.max()) + 1)
            frac = np.mean(s >= fit["x_min"])
            kw = ({"s_c": fit["s_c"] if fit["s_c"] is not None else np.inf}
                  if fit["model"] == "cutoff" else {"x_max": fit["s_c"]})
            lab = (rf"$S^{{-\tau}}e^{{-S/S_c}}$, $\tau={fit['tau']:.2f}$"
                   rf" [{fit['tau_interval'][0]:.2f}, {fit['tau_interval'][1]:.2f}]"
                   if fit["model"] == "cutoff" else rf"truncated, $\tau={fit['tau']:.2f}$")
            if fit["model"] == "cutoff" and fit["s_c"] is not None:
                lab += rf", $S_c={fit['s_c']:.0f}$"
            a.loglog(ss, pmf(ss, fit["tau"], fit["x_min"], **kw) * frac, "k-", label=lab)
        ref = np.arange(1, int(s.max()) + 1) ** -float(value("tau"))
        a.loglog(np.arange(1, ref.size + 1), ref / ref.sum(), "C3--", lw=1,
                 label=rf"paper slope $\tau={value('tau')}$")
    if sizes_i is not None and len(sizes_i):
        si = np.asarray(sizes_i, dtype=np.int64)
        c, d, cnt = _log_hist(si, 10)
        ok = cnt > 0
        a.loglog(c[ok], d[ok], "^", color="C2", ms=4, label=f"type I, {si.size} events")
    a.set_xlabel("avalanche size $S$ (T1s)")
    a.set_ylabel("$P(S)$")
    a.legend(fontsize=7)
    if scaled_drops is not None and len(scaled_drops):
        x = np.asarray(scaled_drops, float)
        e = np.logspace(np.log10(x.min()), np.log10(x.max()), 16)
        cnt, _ = np.histogram(x, e)
        cent = np.sqrt(e[1:] * e[:-1])
        ok = cnt > 0
        b.loglog(cent[ok], (cnt / (np.diff(e) * x.size))[ok], "o")
        b.set_xlabel(r"$\Delta\sigma/\langle\Delta\sigma\rangle$ (type II)")
        b.set_ylabel("p.d.f.")
    return fig


def _interval_bars(ax, x, m, lo, hi, **kw):
    """Error bars of the interval [lo, hi] around m (missing or inverted ends drawn as 0)."""
    err = np.vstack([m - lo, hi - m])
    ax.errorbar(x, m, np.clip(np.nan_to_num(err), 0, None), **kw)


def validation_avalanche_stats(t: dict):
    """S, mean stress drop and S_s against p0 (paper Fig. avalanches a and inset)."""
    fig, (a, b) = _panels(2)
    p = _col(t, "p0")

    def bars(ax, key, **kw):
        _interval_bars(ax, p, _col(t, f"{key}_mean"), _col(t, f"{key}_lo"), _col(t, f"{key}_hi"),
                       marker="o", capsize=2, **kw)

    bars(a, "S", label=r"$\bar S$ (all yielding events)")
    bars(a, "S_s", ls="--", label=r"$\bar S_s$ (type II, avalanches)")
    bars(a, "S_I", ls=":", label=r"$\bar S_I$ (type I)")
    a.set_xlabel("$p_0$")
    a.set_ylabel("mean size (T1s), 95 % bootstrap over runs")
    a.legend(fontsize=8)
    bars(b, "drop", color="C3")
    b.set_xlabel("$p_0$")
    b.set_ylabel(r"$\overline{\Delta\sigma}$ ($K_P\sqrt{A_0}$)")
    return fig


def validation_inference(curves: dict, curves_e: dict | None = None):
    """Mean R_sigma,C(l) and R_sigma,F(omega) per p0 (paper Fig. stress inference e)."""
    from .paper import value

    fig, (a, b) = _panels(2)
    for ls, cur in (("-", curves), ("--", curves_e)):
        if not cur:
            continue
        lg, og = np.asarray(cur["l_grid"]), np.asarray(cur["omega_grid"])
        for i, (p0, c) in enumerate(sorted(cur["per_p0"].items())):
            lab = p0 if ls == "-" else None
            a.plot(lg, _col(c, "r_sigma_c"), ls, color=f"C{i}", label=lab)
            b.plot(og, _col(c, "r_sigma_f"), ls, color=f"C{i}", label=lab)
    a.axvline(value("l_star"), color="gray", ls=":", label="paper $l^*$")
    b.axvline(value("omega_star"), color="gray", ls=":", label=r"paper $\omega^*$")
    a.set_xlabel("$l$")
    a.set_ylabel(r"$R_{\sigma,C(l)}$ (mean over runs)")
    b.set_xlabel(r"$\omega$ (deg)")
    b.set_ylabel(r"$R_{\sigma,F(\omega)}$")
    a.legend(fontsize=7, title="$p_0$ (solid: tension, dashed: energy)", title_fontsize=7)
    b.legend(fontsize=7)
    return fig


def validation_propagation(prop: dict):
    """phi(r, dt) maps, phi_x, phi_y and peak separation / FWHM against dt (Fig. propagation)."""
    from matplotlib.figure import Figure

    phi = np.asarray(prop["phi"], float)
    xe, ye = np.asarray(prop["x_edges"]), np.asarray(prop["y_edges"])
    n_dt = phi.shape[0]
    fig = Figure(figsize=(3.0 * n_dt, 6.4), layout="constrained")
    top = [fig.add_subplot(2, n_dt, i + 1) for i in range(n_dt)]
    vmax = np.nanmax(phi) if np.isfinite(phi).any() else 1
    for k, ax in enumerate(top):
        ax.pcolormesh(xe, ye, phi[k].T, cmap="magma", vmin=0, vmax=vmax, shading="flat")
        ax.set_title(rf"$\Delta t\in[{prop['dt_edges'][k]:.0f}, {prop['dt_edges'][k + 1]:.0f})$",
                     fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel(r"$\Delta x$")
    top[0].set_ylabel(r"$\Delta y$")
    third = max(1, n_dt // 3)
    a = fig.add_subplot(2, 3, 4)
    b = fig.add_subplot(2, 3, 5)
    c = fig.add_subplot(2, 3, 6)
    x, y = np.asarray(prop["x"]), np.asarray(prop["y"])
    for k in range(0, n_dt, third):
        a.plot(x, np.asarray(prop["phi_x"][k], float), label=f"bin {k}")
        b.plot(y, np.asarray(prop["phi_y"][k], float), label=f"bin {k}")
    a.set_xlabel(r"$\Delta x$ (shear direction)")
    a.set_ylabel(r"$\phi_x$")
    b.set_xlabel(r"$\Delta y$")
    b.set_ylabel(r"$\phi_y$")
    a.legend(fontsize=7)
    t = prop["table"]
    c.plot(_col(t, "dt"), _col(t, "peak_separation"), "o-", label=r"$d_{peaks}$ of $\phi_x$")
    c.plot(_col(t, "dt"), _col(t, "fwhm_y"), "s--", label=r"FWHM of $\phi_y$")
    c.set_xlabel(r"$\Delta t$ (FIRE iterations)")
    c.set_ylabel("distance (cell spacings)")
    c.legend(fontsize=8)
    return fig


def validation_failure(p_large: dict, failure: dict, s_large: int, p_scaled=None,
                       s_scaled=None):
    """c.d.f.(S) of failure states by C* and P(S >= 25 | C*) (paper Fig. C as order parameter)."""
    fig, (a, b) = _panels(2)
    c = _col(failure, "c_star")
    s = _col(failure, "size")
    if c.size:
        q = np.quantile(c, [0, 1 / 3, 2 / 3, 1])
        for i in range(3):
            sel = (c >= q[i]) & (c <= q[i + 1])
            v = np.sort(s[sel])
            if v.size:
                a.step(v, np.arange(1, v.size + 1) / v.size, where="post",
                       label=f"$C^*$ in [{q[i]:.3f}, {q[i + 1]:.3f}]")
        a.set_xscale("log")
    a.set_xlabel("size $S$ of the following event")
    a.set_ylabel("c.d.f.$(S)$")
    a.legend(fontsize=7)
    for tab, s_min, mk in ((p_large, s_large, "o"), (p_scaled, s_scaled, "s")):
        if not tab:
            continue
        m = _col(tab, "c_mid")
        p = _col(tab, "p")
        _interval_bars(b, m, p, _col(tab, "p_lo"), _col(tab, "p_hi"), marker=mk, capsize=2,
                       label=f"$S \\geq {s_min}$")
    b.set_xlabel("$C^*$ of the failure state")
    b.set_ylabel(r"$P(S \geq s \mid C^*)$ (Wilson 95 %)")
    b.legend(fontsize=8)
    return fig


def validation_theta(t: dict):
    """Mean size of the next event and probability to yield against theta (SI Fig. theta b)."""
    fig, (a, b) = _panels(2)
    th = _col(t, "theta_mid")
    a.errorbar(th, _col(t, "S_mean"), _col(t, "S_sem"), marker="o")
    a.set_xlabel(r"$\theta$ (c.d.f.$(L)\propto L^{\theta+1}$ on $0.05<L<0.5$)")
    a.set_ylabel(r"$\bar S$ of the next event")
    _interval_bars(b, th, _col(t, "p_yield"), _col(t, "p_lo"), _col(t, "p_hi"), marker="s",
                   color="C1")
    b.set_xlabel(r"$\theta$")
    b.set_ylabel(r"$P_{yield}$ at the next step (Wilson 95 %)")
    return fig


def validation_calibration(t: dict):
    """alpha, beta and the MSE of both stress calibrations against p0 (SI Fig. fitting d-f)."""
    fig, (a, b, c) = _panels(3, 4.0)
    p = _col(t, "p0")
    for ax, key in ((a, "alpha"), (b, "beta")):
        _interval_bars(ax, p, _col(t, key), _col(t, f"{key}_lo"), _col(t, f"{key}_hi"),
                       marker="o", capsize=2)
        ax.set_xlabel("$p_0$")
    a.set_ylabel(r"$\alpha$ of $\sigma = m\,e^{\alpha C^*}$")
    b.set_ylabel(r"$\beta$ of $\sigma = m\,C^{*\beta}$")
    c.semilogy(p, _col(t, "mse_exp"), "o-", label="exponential")
    c.semilogy(p, _col(t, "mse_pow"), "s--", label="power law")
    c.semilogy(p, _col(t, "sigma_rms") ** 2, "k:", label=r"$\langle\sigma^2\rangle$")
    c.set_xlabel("$p_0$")
    c.set_ylabel("MSE")
    c.legend(fontsize=8)
    return fig


def validation_trace(t: dict, title: str = ""):
    """Cumulative T1 count and shear stress along one avalanche (paper Fig. per homo b)."""
    fig, (a,) = _panels(1, 5.4)
    it = _col(t, "iteration")
    a.plot(it, _col(t, "n_t1"), "o-", ms=3, label="cumulative T1s")
    a.plot(it, _col(t, "n_lost"), ".--", ms=3, label="net lost neighbour pairs")
    a.set_xlabel("FIRE iteration inside the avalanche step")
    a.set_ylabel("T1 count")
    tw = a.twinx()
    tw.plot(it, _col(t, "sigma_xy"), "C3-", label=r"$\sigma_{xy}$")
    tw.set_ylabel(r"$\sigma_{xy}$ ($K_P\sqrt{A_0}$)", color="C3")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = tw.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, fontsize=8, loc="center right")
    a.set_title(title, fontsize=9)
    return fig


def validation_triggers(t: dict):
    """Sizes of avalanches triggered by hand at different edges of one configuration."""
    fig, (a, b) = _panels(2)
    lab = np.asarray(t["state"])
    size = _col(t, "size")
    for i, name in enumerate(dict.fromkeys(lab)):
        sel = lab == name
        v = np.sort(size[sel])
        a.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=str(name))
        b.scatter(_col(t, "l")[sel], size[sel], s=12, color=f"C{i}", label=str(name))
    a.set_xlabel("size of the triggered avalanche (lost neighbour pairs)")
    a.set_ylabel("c.d.f. over trigger locations")
    a.legend(fontsize=7)
    b.set_xlabel("normalised length $l$ of the shrunk edge")
    b.set_ylabel("size")
    return fig
