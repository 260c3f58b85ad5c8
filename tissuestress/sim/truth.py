"""The simulator's ground truth in the image side's data model.

Adapters from simulator states to the tables and networks of the image side, so that the
image-side layers (io, junctions, stress) never import the simulator: the exact T1 list of a
simulated movie in the coordinates of its render (compared with
:func:`tissuestress.junctions.tracking.t1_events`), and the exact force-inference network of a
state (for :func:`tissuestress.stress.forces.infer`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from skimage.measure import label as connected_components

from tissuestress.junctions.tracking import frame_numbers_arg
from tissuestress.sim.geometry import tessellate
from tissuestress.sim.rendering import to_image_coords
from tissuestress.sim.shear import detect_t1
from tissuestress.sim.space import wrap
from tissuestress.sim.state import State
from tissuestress.stress.forces import Network

__all__ = ["simulated_t1", "force_network", "scrambled_ids", "t1_in_true_ids"]


def simulated_t1(states, px_per_cell: float = 20, frames=None) -> pd.DataFrame:
    """Ground-truth T1s of a simulated movie: neighbour exchanges between consecutive states.

    Each pair of consecutive states is compared with :func:`tissuestress.sim.detect_t1`
    (Delaunay neighbour pairs, i.e. cells sharing a Voronoi edge); only exchanges with both a
    lost and a gained pair are kept. Cell ids are given as the labels of
    :func:`tissuestress.sim.render` (cell index + 1) and sites in the image frame of that
    render (pixels, x = column, y = -row), so the table compares directly with
    :func:`t1_events` on the rendered movie.

    Parameters
    ----------
    states : sequence of sim.State
        The rendered states (same N and box), frame 0 first.
    px_per_cell : float
        The scale used by :func:`tissuestress.sim.render`.
    frames : (T,) array of int, optional
        Frame numbers of the states (default ``0 .. T-1``).

    Returns
    -------
    DataFrame
        Columns ``frame`` (the state after the exchange), ``lost_i, lost_j, gained_i,
        gained_j`` (render labels), ``x``, ``y`` (pixels).
    """
    states = list(states)
    fr = frame_numbers_arg(frames, len(states))
    parts = []
    for t in range(1, len(states)):
        d = detect_t1(states[t - 1], states[t])
        d = d[(d["lost_i"] >= 0) & (d["gained_i"] >= 0)]
        if d.empty:
            continue
        st = states[t - 1]
        p = wrap(d[["x", "y"]].to_numpy(float), st.box, st.gamma)
        xy = to_image_coords(p, st, px_per_cell)
        parts.append(pd.DataFrame({
            "frame": np.full(len(d), fr[t], dtype=np.int64),
            "lost_i": d["lost_i"].to_numpy(np.int64) + 1,
            "lost_j": d["lost_j"].to_numpy(np.int64) + 1,
            "gained_i": d["gained_i"].to_numpy(np.int64) + 1,
            "gained_j": d["gained_j"].to_numpy(np.int64) + 1,
            "x": xy[:, 0], "y": xy[:, 1],
        }))
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype=np.int64 if c not in "xy" else float)
                             for c in ("frame", "lost_i", "lost_j", "gained_i", "gained_j",
                                       "x", "y")})
    return pd.concat(parts, ignore_index=True)


def force_network(state: State) -> Network:
    """The exact force-inference network of a simulator state (periodic Voronoi tissue).

    Every vertex is balanced, every junction straight, the cell areas are the exact polygon
    areas, and chords are the periodic edge vectors, so nothing is lost at a border.

    Parameters
    ----------
    state : tissuestress.sim.State

    Returns
    -------
    Network
        ``cell_ids`` are the simulator's cell indices; ``vertices`` the Voronoi vertices
        (one per Delaunay triangle); ``periodic`` True.
    """
    if not isinstance(state, State):
        raise ValueError(f"force_network: expected a sim.State, got {type(state).__name__}")
    tess = tessellate(state)
    topo = tess.topology
    n = topo.n_cells
    ptr = topo.ring_ptr
    cnt = np.diff(ptr)
    cell = np.repeat(np.arange(n), cnt)
    k = np.arange(ptr[-1]) - ptr[cell]
    nxt = ptr[cell] + (k + 1) % cnt[cell]
    t_a = topo.ring_tri
    t_b = topo.ring_tri[nxt]
    other = topo.tri_cells[t_a, (topo.ring_corner + 2) % 3]
    d = tess.polygon_vertices[nxt] - tess.polygon_vertices
    keep = cell < other  # each junction once, from its lower cell (which is on its left)
    edges = np.column_stack([t_a[keep], t_b[keep]]).astype(np.int64)
    d = d[keep]
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    ne = edges.shape[0]
    return Network(
        vertices=np.asarray(tess.vertices, dtype=np.float64), edges=edges, edge_vector=d,
        end_tangents=np.stack([u, -u], axis=1), curved=np.zeros(ne, dtype=bool),
        left=cell[keep].astype(np.int64), right=other[keep].astype(np.int64),
        balanced=np.ones(tess.vertices.shape[0], dtype=bool), cell_ids=np.arange(n),
        cell_area=np.asarray(tess.areas, dtype=np.float64), cell_closed=np.ones(n, bool),
        periodic=True,
    )


def scrambled_ids(movie: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, list]:
    """A rendered movie as a segmentation would give it: every frame's cells renumbered at random.

    Each frame is split into its 4-connected components (a render of the periodic box can cut a
    cell in two at the border: each piece becomes its own label, as in a real segmentation) and
    the components get a random permutation of ``1..n`` as ids, so that no id carries over from
    one frame to the next.

    Parameters
    ----------
    movie : (T, H, W) int array
        Label frames with the simulator's ids (cell index + 1, 0 = no cell).
    rng : numpy.random.Generator
        The source of the permutations.

    Returns
    -------
    scrambled : (T, H, W) int32 array
    truth : list of T int64 arrays
        ``truth[t][k]`` is the simulator id of scrambled label ``k`` in frame ``t``
        (``truth[t][0] == 0``).
    """
    movie = np.asarray(movie)
    if movie.ndim != 3:
        raise ValueError(f"movie must be a (T, H, W) label array, got shape {movie.shape}")
    out = np.zeros(movie.shape, np.int32)
    truth = []
    for t, frame in enumerate(movie):
        cc = connected_components(frame, background=0, connectivity=1)
        n = int(cc.max())
        perm = rng.permutation(n) + 1
        out[t] = np.r_[0, perm][cc]
        true_of_cc = np.zeros(n + 1, np.int64)
        true_of_cc[cc.ravel()] = frame.ravel()
        inv = np.zeros(n + 1, np.int64)
        inv[perm] = true_of_cc[1:]
        truth.append(inv)
    return out, truth


def t1_in_true_ids(t1: pd.DataFrame, tracked, truth: list) -> pd.DataFrame:
    """Detected T1s with their track ids replaced by the simulator's ids, for scoring.

    Parameters
    ----------
    t1 : DataFrame
        :func:`tissuestress.junctions.tracking.t1_events` of a movie made by
        :func:`scrambled_ids` (columns ``frame_before``, ``lost_i``, ``lost_j``, ``gained_i``,
        ``gained_j``: track ids).
    tracked : tissuestress.junctions.tracking.Tracked
        The tracking of that movie (its ``tracks`` table: frame, index, label, id).
    truth : list of (n_t + 1,) int arrays
        The second return value of :func:`scrambled_ids`.

    Returns
    -------
    DataFrame
        ``t1`` with the four id columns as simulator ids at ``frame_before`` (NaN where a
        track has no cell then).
    """
    tk = tracked.tracks
    key = pd.Series([truth[i][lab] for i, lab in zip(tk["index"], tk["label"], strict=True)],
                    index=pd.MultiIndex.from_arrays([tk["frame"], tk["id"]]))
    out = t1.copy()
    for c in ("lost_i", "lost_j", "gained_i", "gained_j"):
        out[c] = key.reindex(pd.MultiIndex.from_arrays([out["frame_before"], out[c]])).to_numpy()
    return out
