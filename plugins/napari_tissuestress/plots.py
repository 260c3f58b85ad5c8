"""The three panels of the Stress dock (Qt-free matplotlib, each draws into a given ``ax``).

Where :mod:`tissuestress.report.figures` provides the figure, the panel calls it; what is drawn here on
top is only what follows the viewer: the marker of the current frame, the current frame's C(l)
curve and the ground-truth stress of the sample (when the layer's metadata has it).
"""

from __future__ import annotations

import numpy as np

from tissuestress.report import figures as plots


def truth_series(truth, n_frames: int):
    """``(frames, values, name)`` of the first stress column of a ground-truth table, or None.

    ``truth`` is the output of :func:`._core.ground_truth_stress` (columns ``frame`` and the
    stress columns); rows with ``frame >= n_frames`` are left out.
    """
    if truth is None or len(truth) == 0 or truth.shape[1] < 2:
        return None
    frames = truth["frame"].to_numpy()
    names = [c for c in truth.columns if c not in ("frame", "gamma")]
    if not names:
        return None
    name = names[0]
    keep = frames < n_frames
    return frames[keep], truth[name].to_numpy(dtype=float)[keep], name


def cstar_panel(ax, result, frame: int, truth=None) -> None:
    """C*(t) with its band (:func:`tissuestress.report.figures.c_star`), the current frame marked.

    ``truth`` (see :func:`truth_series`) is drawn on a twin axis when the inference was given
    it (its values are then in ``result.frames``, aligned to the used frames).
    """

    stress, label = None, r"$\sigma$"
    got = truth_series(truth, 1 + int(result.frames["frame"].max()))
    if got is not None and got[2] in result.frames.columns:
        name = got[2]
        stress = result.frames.loc[result.frames["used"], name].to_numpy(dtype=float)
        label = f"ground truth {name}"
    plots.c_star(result, ax, stress=stress, stress_label=label)
    ax.axvline(frame, color="0.3", lw=1, ls="--", gid="current_frame")
    ax.set_title("C*(t)", fontsize=10)


def rmap_panel(ax, result) -> None:
    """The R_{C(l),F(ω)} map with l* and ω* (:func:`tissuestress.report.figures.r_map`)."""

    plots.r_map(result, ax)
    ax.set_title("R map", fontsize=10)


def cl_panel(ax, result, frame: int) -> None:
    """C(l) curves of a few frames (:func:`tissuestress.report.figures.c_of_l`), the current one bold.

    The current frame's curve (``gid="current_frame"``) and its C* point
    (``gid="current_cstar"``) are then moved by :func:`set_frame`.
    """

    plots.c_of_l(result, ax, n_curves=6)
    lg = np.asarray(result.l_grid, dtype=float)
    ax.plot(lg, np.full(lg.size, np.nan), color="C3", lw=2.2, gid="current_frame",
            label="current frame")
    ax.plot([np.nan], [np.nan], "o", color="C3", ms=5, gid="current_cstar")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, loc="upper left")
    set_frame([None, None, ax], result, frame)


def _by_gid(ax, gid):
    return next((ln for ln in ax.lines if ln.get_gid() == gid), None)


def set_frame(axes, result, frame: int) -> None:
    """Move the current-frame artists of the panels to ``frame`` (no re-plotting).

    Parameters
    ----------
    axes : sequence of 3 Axes (or None)
        The C*(t), R map and C(l) panels as made by :func:`cstar_panel`, :func:`rmap_panel`
        and :func:`cl_panel`.
    result : InferenceResult
    frame : int
        Frame id; a frame that did not enter the inference shows no C(l) curve.
    """
    if axes[0] is not None:
        marker = _by_gid(axes[0], "current_frame")
        if marker is not None:
            marker.set_xdata([frame, frame])
    ax = axes[2]
    line, point = _by_gid(ax, "current_frame"), _by_gid(ax, "current_cstar")
    lg = np.asarray(result.l_grid, dtype=float)
    rows = np.flatnonzero(np.asarray(result.used_frames) == frame)
    if rows.size == 0:
        line.set_visible(False)
        point.set_visible(False)
        ax.set_title(f"C(l), frame {frame}: not used (too few edges)", fontsize=10)
        return
    curve = np.asarray(result.cumulative)[rows[0]]
    line.set_ydata(curve)
    line.set_visible(True)
    title = f"C(l), frame {frame}"
    if np.isfinite(result.l_star):
        k = int(np.argmin(np.abs(lg - result.l_star)))
        point.set_data([lg[k]], [curve[k]])
        point.set_visible(True)
        title += f": C* = {curve[k]:.3f}"
    ax.set_title(title, fontsize=10)
