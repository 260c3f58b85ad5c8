"""Matplotlib figures of the stress inference (used by the CLI, the reports and the plugin).

Every function draws into a given ``ax`` (or makes its own :class:`matplotlib.figure.Figure`
when ``ax`` is None, without pyplot, so nothing here needs a display or changes the backend)
and returns the Figure. :func:`save` writes a figure atomically.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from tissuestress.io import atomic_path
from tissuestress.junctions.edges import polar_histogram
from tissuestress.stress import significance as _significance

__all__ = ["r_map", "c_star", "c_star_t1", "c_of_l", "polar", "stress_correlation", "sigma_fi",
           "tension_map", "stress_map", "significance", "save", "is_significant", "length_label",
           "test_text", "difference_test_text", "NOT_SIGNIFICANT", "ALPHA"]


#: Colour of a curve or marker whose test is not significant.
NOT_SIGNIFICANT = "0.55"
#: Significance level of the figures' verdicts: the significance module's.
ALPHA = _significance.ALPHA


def is_significant(p) -> bool:
    """True when ``p`` is a finite p-value <= :data:`ALPHA` (None, NaN: False)."""
    return p is not None and np.isfinite(float(p)) and float(p) <= ALPHA


def _wrap(text: str, width: int = 70) -> str:
    """Break a title into lines of at most ``width`` characters (at spaces)."""
    if not text:
        return ""
    return "\n".join(textwrap.fill(line, width) for line in str(text).split("\n"))


def _not_significant_prefix(verdict: str, significant: bool) -> str:
    """The verdict, prefixed with "not significant: " unless it is or says so itself."""
    low = verdict.lower()
    if significant or "significan" in low or low.startswith(("inconclusive", "not test")):
        return verdict
    return "not significant: " + verdict


def length_label(axis: str, unit: str | None) -> str:
    """Axis label of an image coordinate: ``"x (µm)"``, ``"y (px, down)"``.

    Parameters
    ----------
    axis : {"x", "y"}
    unit : str or None
        ``"µm"``, ``"pixel"`` / ``"px"`` or None (pixels).
    """
    u = "px" if unit in (None, "", "pixel", "px") else unit
    return f"{axis} ({u}, down)" if axis == "y" else f"{axis} ({u})"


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
        sig = is_significant(getattr(result, "p_value", None))
        mk = "k" if sig else NOT_SIGNIFICANT
        ax.plot([result.omega_star], [result.l_star], marker="x", color=mk, ms=10, mew=2)
        lo, hi = result.l_star_interval
        if np.isfinite(lo) and np.isfinite(hi):
            ax.plot([result.omega_star] * 2, [lo, hi], color=mk, lw=1)
        ax.set_title(rf"$l^*={result.l_star:.2f}$, $\omega^*={result.omega_star:.0f}°$, "
                     rf"$R_{{max}}={result.r_max:.2f}$ (bar: 95% over frames)"
                     + ("" if sig else ", not significant") + "\n"
                     + _wrap(result.verdict, 70), fontsize=8)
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
           time_label: str | None = None, stress_unit: str = "", stress_tests=None):
    """C*(t) = C(l*, t) with its edge-bootstrap band; known stresses on a twin axis.

    The title is the movie's verdict (:attr:`InferenceResult.verdict`: the significance test
    of R_max, with p and the power); when that test is not significant (or was not run) C*
    and its band are drawn grey and labelled so.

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
    stress_tests : dict, optional
        Stress name -> the trend-robust test of R(σ, C*)
        (:meth:`tissuestress.stress.significance.PairTestResult.to_dict`): its p is put beside R
        in the legend.

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(6.4, 3.8))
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
    sig = is_significant(getattr(result, "p_value", None))
    colour = "C0" if sig else NOT_SIGNIFICANT
    ax.fill_between(t, fr["c_star_low"], fr["c_star_high"], color=colour, alpha=0.3, lw=0,
                    label="95% interval (edge bootstrap)")
    ls = result.l_star
    label = rf"$C^*(t)$, $l^*={ls:.2f}$" if np.isfinite(ls) else r"$C^*(t)$"
    ax.plot(t, result.c_star, color=colour, marker=".", ms=4,
            label=label + ("" if sig else " (not significant)"))
    defined = np.isfinite(np.asarray(result.c_star, float)).any()
    if not defined:
        ax.text(0.5, 0.5, "C*(t) undefined\n(no l*: too few usable frames or constant series)",
                transform=ax.transAxes, ha="center", va="center")
    ax.set_title(_wrap(result.verdict, 80), fontsize=8.5,
                 color="k" if sig else "0.3")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$C^*$ (fraction of edges with $l \leq l^*$)")
    handles, labels = ax.get_legend_handles_labels() if defined else ([], [])
    series = _stress_series(result, stress)
    if series:
        ax2 = ax.twinx()
        for k, (name, vals) in enumerate(series[:2]):
            label = stress_label if (stress_label and len(series) == 1) else STRESS_NAMES.get(
                name, name)
            sc = result.stress.get(name) if getattr(result, "stress", None) else None
            if sc is not None and np.isfinite(sc.r_sigma_c_star):
                label += rf" ($R_{{\sigma,C^*}}={sc.r_sigma_c_star:.2f}$"
                test = (stress_tests or {}).get(name) or {}
                label += (f"; {difference_test_text(test)})"
                          if test.get("p_value") is not None else ", no p)")
            (ln,) = ax2.plot(t, vals, color=("C3", "C1")[k], lw=1.2, label=label)
            handles.append(ln)
            labels.append(label)
        unit = f" ({stress_unit})" if stress_unit else ""
        ax2.set_ylabel(("known stress" if len(series) > 1 else labels[-1].split(" ($R")[0])
                       + unit)
    if defined or series:  # no legend of lines that are not drawn; on the twin axis, if any,
        # which is drawn last, so that its lines do not cross the legend
        (ax2 if series else ax).legend(handles, labels, loc="upper left", fontsize=7,
                                       framealpha=0.8)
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


def stress_correlation(sc, ax=None, *, test: dict | None = None):
    """R_{σ,C(l)} against l with l* marked and, on a top axis, R_{σ,F(ω)} (Fig. 4e and inset).

    Parameters
    ----------
    sc : StressCorrelation
    ax : Axes, optional
    test : dict, optional
        The trend-robust test of R(σ, C*) (``summary.json``'s
        ``stress.<name>.r_sigma_c_star_test``), named in the title.

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(5.0, 4.3))
    ax.set_title(_wrap(test_text(rf"R($\sigma$, C*), {sc.name}", test), 60), fontsize=8)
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

    Both are maxima over the grid of the map of the *detrended* series (first differences by
    default), which is what the test compares; the movie's R_max (of the raw series, on
    ``r_map.png``) is quoted beside it. The dashed line is the smallest correlation the test
    detects at 80 % power (:func:`tissuestress.stress.significance.min_detectable_r`).

    Parameters
    ----------
    result : InferenceResult
        With ``result.significance`` (:func:`tissuestress.stress.significance.max_correlation_test`).
    ax : matplotlib Axes, optional

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(5.8, 4.0))
    sig = getattr(result, "significance", None)
    if sig is None or sig.null.size == 0 or not np.isfinite(sig.statistic):
        ax.text(0.5, 0.5, "significance not tested\n(movie too short or test skipped)",
                transform=ax.transAxes, ha="center", va="center")
        ax.set_axis_off()
        return fig
    what = {"diff": "first differences", "none": "raw series", "linear": "linear trend removed",
            "smooth": "cubic trend removed"}.get(sig.detrend, sig.detrend)
    ax.hist(sig.null, bins=40, color="0.6", label=f"{sig.null.size} surrogates (AAFT)"
            if sig.surrogate == "aaft" else f"{sig.null.size} surrogates ({sig.surrogate})")
    ok = is_significant(sig.p_value)
    ax.axvline(sig.statistic, color="C3" if ok else "0.2", lw=2,
               label=f"this movie: {sig.statistic:.2f} ({what})")
    ax.axvline(sig.null_quantile(0.95), color="k", ls=":", lw=1, label="95 % of the null")
    r80 = _significance.min_detectable_r(sig)
    if np.isfinite(r80):
        ax.axvline(r80, color="C0", ls="--", lw=1,
                   label=f"detectable at 80 % power: {r80:.2f}")
    ax.set_xlabel(f"max over the grid of R of the {what}")
    ax.set_ylabel("surrogates")
    rmax = getattr(result, "r_max", np.nan)
    note = (f"R_max = {rmax:.2f} is the maximum of the raw series' map (r_map.png); the test "
            f"compares the {what}") if np.isfinite(rmax) else ""
    ax.set_title(_wrap(result.verdict + ("\n" + note if note else ""), 80), fontsize=8)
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
    if t.size < 2:
        ax2.text(0.5, 0.5, "no T1 counts: a T1 needs two or more frames",
                 transform=ax2.transAxes, ha="center", va="center")
    if "n_divisions" in frames.columns and frames["n_divisions"].sum():
        ax2.plot(t, frames["n_divisions"], color="C4", marker=".", lw=1, label="divisions")
    ax2.set_ylabel("events per frame")
    ax2.set_xlabel(xlabel)
    if t.size >= 2:  # no legend of an empty panel
        ax2.legend(fontsize="small", loc="upper left")
    ax1.set_xlabel("")
    return fig


#: Margins (inches) of a map figure: left (y ticks and label), bottom (x ticks and label),
#: gap to the colourbar, its width, right of it (ticks and label), top per title line.
_MAP_MARGINS = {"left": 0.85, "bottom": 0.62, "gap": 0.12, "bar": 0.16, "right": 0.8,
                "line": 0.15}


def _map_fig(ax, width: float, height: float, title_lines: int = 1):
    """Figure, axes and colourbar axes for an image-like map of ``width`` x ``height`` (data
    units): the axes box has the map's aspect and the colourbar is exactly as tall (placed
    by hand, not by a layout engine, which sized the bar to the box before the equal aspect
    shrank the map). With a given ``ax``: ``(ax.figure, ax, None)``."""
    if ax is not None:
        return ax.figure, ax, None
    m = _MAP_MARGINS
    aspect = float(np.clip(height / width if width > 0 else 1.0, 0.12, 4.0))
    axes_w = 5.6 if aspect <= 1.2 else 4.4 / aspect ** 0.5
    axes_h = axes_w * aspect
    top = m["line"] * title_lines + 0.15
    W = m["left"] + axes_w + m["gap"] + m["bar"] + m["right"]
    H = m["bottom"] + axes_h + top
    fig = Figure(figsize=(W, H))
    ax = fig.add_axes((m["left"] / W, m["bottom"] / H, axes_w / W, axes_h / H))
    cax = fig.add_axes(((m["left"] + axes_w + m["gap"]) / W, m["bottom"] / H, m["bar"] / W,
                        axes_h / H))
    return fig, ax, cax


def _map_colorbar(fig, ax, cax, mappable, label: str):
    """The colourbar of a map: in ``cax`` when :func:`_map_fig` made one, else beside ``ax``."""
    if cax is not None:
        return fig.colorbar(mappable, cax=cax, label=label)
    return fig.colorbar(mappable, ax=ax, label=label)


def stress_map(local, ax=None, *, frame=None, cmap: str = "viridis", verdict: str | None = None,
               p_value=None, length_unit: str | None = None):
    """Map of local C* (:func:`tissuestress.stress.stressmap.local_c_star`) over the field of view.

    Drawn in image orientation (x = column to the right, y = row downwards, as napari shows
    the movie), in the table's length unit.

    Parameters
    ----------
    local : tissuestress.stress.stressmap.LocalCStar
    ax : matplotlib Axes, optional
    frame : int, optional
        One frame; default the mean over frames (NaN-aware), the map of where stress is high
        on average.
    cmap : str
    verdict : str, optional
        The movie's verdict (:attr:`InferenceResult.verdict`), put in the title; with
        ``p_value`` not significant (or None) the title says the map is not significant.
    p_value : float, optional
    length_unit : str, optional
        ``"µm"`` or ``"pixel"`` (default pixels).

    Returns
    -------
    matplotlib.figure.Figure
    """
    w = local.windows
    when = "mean over frames" if frame is None else f"frame {frame}"
    shape = "Gaussian" if w.kind == "gaussian" else "square"
    tab = local.table if frame is None else local.table[local.table["frame"] == frame]
    half = float(np.nanmedian(tab["c_star_high"] - tab["c_star_low"])) / 2
    sig = is_significant(p_value)
    lines = [f"local C*, {shape} windows of {w.size_cells:.3g} cells ({when}); one window "
             f"in one frame: ± {half:.3f} (median 95 % interval)"]
    if verdict:
        lines.append(_not_significant_prefix(str(verdict), sig))
    title = _wrap("\n".join(lines), 95)
    fig, ax, cax = _map_fig(ax, w.nx * w.size, w.ny * w.size, title.count("\n") + 1)
    grid = local.grid(frame)
    # table y is -row: the grid's row 0 (largest y) is the image's top row
    extent = (w.x0, w.x0 + w.nx * w.size, -w.y0, -(w.y0 + w.ny * w.size))
    im = ax.imshow(grid, cmap=cmap, extent=extent, origin="upper", interpolation="nearest")
    _map_colorbar(fig, ax, cax, im, f"local C* (l* = {local.l_star:.2f})")
    ax.set_title(title, fontsize=8, color="k" if sig else "0.3")
    ax.set_xlabel(length_label("x", length_unit))
    ax.set_ylabel(length_label("y", length_unit))
    ax.set_aspect("equal", adjustable="datalim")
    return fig


def save(fig, path, dpi: int = 110) -> Path:
    """Write a figure atomically (format from the suffix of ``path``, e.g. ``.png``)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    return path


def difference_test_text(test: dict) -> str:
    """``"first differences: R = 0.02, p = 0.86"``: the correlation a trend-robust pair test
    (:meth:`tissuestress.stress.significance.PairTestResult.to_dict`, with a p) is about, and
    its p (``R`` left out when the test has no ``r_diff``)."""
    rd = test.get("r_diff")
    return f"first differences: {'' if rd is None else f'R = {rd:.2f}, '}p = {test['p_value']:.2g}"


def test_text(name: str, test: dict | None) -> str:
    """One line for a correlation and its trend-robust test
    (:meth:`tissuestress.stress.significance.PairTestResult.to_dict`), e.g.
    ``"R(σ_FI,xy, C*) = -0.73; first differences: R = 0.02, p = 0.86: not significant"``:
    the level correlation, then the correlation the test is about (two trends alone make a
    strong level correlation)."""
    if not test or test.get("r") is None:
        return f"{name}: not computed"
    p = test.get("p_value")
    if p is None:
        return f"{name} = {test['r']:.2f} (too short to test)"
    word = "significant" if is_significant(p) else "not significant"
    return f"{name} = {test['r']:.2f}; {difference_test_text(test)}: {word}"


def sigma_fi(frames, ax=None, *, stress=None, time=None, test: dict | None = None,
             p_value=None):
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
    test : dict, optional
        The trend-robust test of R(σ_FI,xy, C*) (``summary.json``'s
        ``forces.r_sigma_fi_xy_c_star``), named in the title.
    p_value : float, optional
        p of the movie's significance test: C* is drawn grey when it is not significant.

    Returns
    -------
    Figure
    """
    fig, ax = _fig_ax(ax, figsize=(6.0, 4.2))
    f = frames["frame"].to_numpy()
    x, xlabel = (f, "frame") if time is None else (time[0].reindex(f).to_numpy(), time[1])
    xy = frames["sigma_fi_xy"].to_numpy(float)
    few = np.isfinite(xy).sum() < 3  # a line through one or two frames would not show
    mk = "o" if few else None
    sd = (frames["sigma_fi_xy_std"].to_numpy(float) if "sigma_fi_xy_std" in frames.columns
          else None)
    gaps = 0 if sd is None else int((np.isfinite(xy) & ~np.isfinite(sd)).sum())
    band = r"$\pm 2$ posterior s.d." + (
        f" (none in {gaps} frame(s): μ at its upper end)" if gaps else "")
    if few and sd is not None:
        ax.errorbar(x, xy, yerr=2 * sd, color="C0", marker=mk, lw=1.5, capsize=3,
                    label=r"$\sigma_{FI,xy}$, " + band)
    else:
        ax.plot(x, xy, color="C0", lw=1.5, marker=mk, label=r"$\sigma_{FI,xy}$")
        if sd is not None:
            ax.fill_between(x, xy - 2 * sd, xy + 2 * sd, color="C0", alpha=0.2, lw=0,
                            label=band)
    dev = 0.5 * (frames["sigma_fi_xx"].to_numpy(float) - frames["sigma_fi_yy"].to_numpy(float))
    ax.plot(x, dev, color="C3", lw=1, marker="s" if few else None,
            label=r"$(\sigma_{FI,xx}-\sigma_{FI,yy})/2$")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$\sigma_{FI}$ (mean tension / length)")
    handles, labels = ax.get_legend_handles_labels()
    top = ax  # the legend goes on the axes drawn last, so that no line crosses it
    if "c_star" in frames.columns and np.isfinite(frames["c_star"].to_numpy(float)).any():
        ax2 = top = ax.twinx()
        sig = is_significant(p_value)
        ax2.plot(x, frames["c_star"].to_numpy(float), color="k" if sig else NOT_SIGNIFICANT,
                 lw=1.2, ls="--", label="C*" + ("" if sig else " (not significant)"))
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
    top.legend(handles, labels, fontsize=7, loc="upper left", framealpha=0.8)
    ax.set_title("force inference (Bayesian, ABIC) beside C*\n"
                 + _wrap(test_text(r"R($\sigma_{FI,xy}$, C*)", test), 80), fontsize=8)
    return fig


def tension_map(table, frame: int, ax=None, *, cmap: str = "magma", verdict: str | None = None,
                p_value=None, length_unit: str | None = None):
    """The junctions of one frame coloured by their inferred tension, in image orientation.

    x = column to the right, y = row downwards (as napari shows the movie; the edge table's
    y is -row), in the table's length unit.

    Parameters
    ----------
    table : pandas.DataFrame
        Edge table with a ``tension`` column (``tissuestress infer --forces``).
    frame : int
    ax : matplotlib Axes, optional
    cmap : str
    verdict : str, optional
        A verdict for the title, e.g. the trend-robust test of R(σ_FI,xy, C*); with
        ``p_value`` not significant (or None) the title says so.
    p_value : float, optional
    length_unit : str, optional
        ``"µm"`` or ``"pixel"`` (default pixels).

    Returns
    -------
    Figure
    """
    t = table[table["frame"] == frame]
    xs = t[["x0", "x1"]].to_numpy(float)
    ys = -t[["y0", "y1"]].to_numpy(float)   # image rows
    span = lambda v: float(np.ptp(v)) if v.size else 1.0  # noqa: E731
    sig = is_significant(p_value)
    lines = [f"frame {frame}: inferred tensions (grey: not inferred)"]
    if verdict:
        lines.append(_not_significant_prefix(str(verdict), sig))
    title = _wrap("\n".join(lines), 95)
    fig, ax, cax = _map_fig(ax, span(xs), span(ys), title.count("\n") + 1)
    segs = np.stack([np.column_stack([xs[:, 0], ys[:, 0]]),
                     np.column_stack([xs[:, 1], ys[:, 1]])], axis=1)
    ten = t["tension"].to_numpy(float)
    ok = np.isfinite(ten)
    if (~ok).any():
        ax.add_collection(LineCollection(segs[~ok], colors="0.75", linewidths=0.8))
    if ok.any():
        lo, hi = np.percentile(ten[ok], [2, 98])
        lc = LineCollection(segs[ok], cmap=cmap, norm=Normalize(lo, hi), linewidths=1.2)
        lc.set_array(ten[ok])
        ax.add_collection(lc)
        _map_colorbar(fig, ax, cax, lc, "tension (mean 1)")
    elif cax is not None:
        cax.set_axis_off()
    ax.autoscale()
    # the limits, not the box, give way to the equal aspect: the colourbar fits the map
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()
    ax.set_title(title, fontsize=8, color="k" if sig else "0.3")
    ax.set_xlabel(length_label("x", length_unit))
    ax.set_ylabel(length_label("y", length_unit))
    return fig
