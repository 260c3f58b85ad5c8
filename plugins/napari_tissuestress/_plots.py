"""The three panels of the Stress dock (Qt-free matplotlib, each draws into a given ``ax``).

Where :mod:`tissuestress.plots` provides the figure, the panel calls it; what is drawn here on
top is only what follows the viewer: the marker of the current frame, the current frame's C(l)
curve and the ground-truth stress of the sample (when the layer's metadata has it).
"""

from __future__ import annotations

import numpy as np


def truth_series(truth, n_frames: int):
    """``(frames, values, name)`` of the first stress column of a ground-truth table, or None.

    ``truth`` is the output of :func:`._core.ground_truth_stress` (columns ``frame`` and the
    stress columns); rows with ``frame >= n_frames`` are left out.
    """
    if truth is None or len(truth) == 0 or truth.shape[1] < 2:
        return None
    frames = truth["frame"].to_numpy()
    name = truth.columns[1]
    keep = frames < n_frames
    return frames[keep], truth[name].to_numpy(dtype=float)[keep], name


def cstar_panel(ax, result, frame: int, truth=None) -> None:
    """C*(t) with its interval band, a marker at the current frame, the truth on a twin axis."""
    frames = result.frames
    t = frames["frame"].to_numpy()
    ax.fill_between(
        t, frames["c_star_low"], frames["c_star_high"], color="C0", alpha=0.25, lw=0,
        label="interval",
    )
    ax.plot(t, frames["c_star"], "o-", color="C0", ms=3, label="C*(t)")
    ax.axvline(frame, color="0.3", lw=1, ls="--")
    ax.set_xlabel("frame")
    ax.set_ylabel(f"C* = C(l*={result.l_star:.2f})")
    got = truth_series(truth, int(t.max()) + 1 if len(t) else 0)
    if got is not None:
        tf, values, name = got
        twin = ax.twinx()
        twin.plot(tf, values, color="C3", lw=1.2, label=f"truth {name}")
        twin.set_ylabel(f"ground truth {name}", color="C3")
        twin.tick_params(axis="y", colors="C3")
    ax.set_title("C*(t)", fontsize=10)


def rmap_panel(ax, result) -> None:
    """The R_{C(l),F(ω)} map over (ω, l) with l* and ω* marked."""
    r = np.asarray(result.r_map, dtype=float)
    lg = np.asarray(result.l_grid, dtype=float)
    og = np.asarray(result.omega_grid, dtype=float)
    im = ax.pcolormesh(og, lg, r, cmap="RdBu_r", vmin=-1, vmax=1, shading="nearest")
    ax.figure.colorbar(im, ax=ax, label="R", fraction=0.05)
    ax.plot([result.omega_star], [result.l_star], "k*", ms=10, mfc="yellow")
    ax.axhline(result.l_star, color="k", lw=0.6, ls=":")
    ax.axvline(result.omega_star, color="k", lw=0.6, ls=":")
    ax.set_xlabel("ω (deg)")
    ax.set_ylabel("l")
    ax.set_title(
        f"R map: l*={result.l_star:.2f}, ω*={result.omega_star:.0f}°, R={result.r_max:.2f}",
        fontsize=10,
    )


def cl_panel(ax, result, cl: np.ndarray, cl_frames: np.ndarray, frame: int) -> None:
    """C(l) of the current frame, with l* and C*(t) marked.

    Parameters
    ----------
    cl : ndarray, shape (T', n_l)
        :func:`tissuestress.edges.cumulative_length` on ``result.l_grid``.
    cl_frames : ndarray, shape (T',)
        Frame id of each row of ``cl`` (frames without interior edges have no row).
    frame : int
        Frame to draw.
    """
    lg = np.asarray(result.l_grid, dtype=float)
    rows = np.flatnonzero(np.asarray(cl_frames) == frame)
    ax.axvline(result.l_star, color="k", lw=0.8, ls=":")
    ax.set_xlabel("l = L / ⟨L⟩")
    ax.set_ylabel("C(l)")
    ax.set_xlim(lg.min(), lg.max())
    ax.set_ylim(0, 1)
    if rows.size == 0:
        ax.set_title(f"C(l), frame {frame}: no interior edges", fontsize=10)
        return
    curve = cl[rows[0]]
    ax.plot(lg, curve, color="C2", label=f"frame {frame}")
    k = int(np.argmin(np.abs(lg - result.l_star)))
    ax.plot([lg[k]], [curve[k]], "o", color="C3", ms=5)
    ax.set_title(f"C(l), frame {frame}: C* = {curve[k]:.3f}", fontsize=10)
