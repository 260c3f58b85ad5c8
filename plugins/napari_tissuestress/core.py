"""Qt-free conversions between tissuestress results and napari layer data.

Coordinates: tissuestress works in image coordinates with x = column and **y = −row**
(``docs/data_model.md``); napari draws ``(row, col)``. A vertex ``(x, y)`` is therefore shown at
``(row, col) = (−y, x)``, with the frame index prepended for a movie: ``(t, −y, x)``.

Nothing here computes science: graphs come from :func:`tissuestress.junctions.graph.extract`, edge tables
from :mod:`tissuestress.junctions.graph`, normalised lengths and C(l) from :mod:`tissuestress.junctions.edges`.
These functions only reshape their outputs into arrays and keyword dictionaries that napari's
``Points`` and ``Vectors`` layers take, so they can be tested without a viewer.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib
import numpy as np
import pandas as pd

from tissuestress.io import as_label_movie, read_stress
from tissuestress.stress import stressmap

#: colour of edges that are not ``interior`` (touching the image border or background)
BORDER_RGBA = (0.55, 0.55, 0.55, 1.0)


#: colour of the highlighted short edges (normalised length <= l*)
SHORT_RGBA = (1.0, 0.15, 0.1, 1.0)
COLOR_BY = ("length", "orientation", "tension")


def layer_movie(data, name: str = "layer") -> tuple[np.ndarray, bool]:
    """A Labels layer's data as a validated ``(T, H, W)`` integer label movie.

    Parameters
    ----------
    data : array_like or list of array_like
        ``layer.data``: shape ``(H, W)`` or ``(T, H, W)``; a multiscale list uses its first
        (full-resolution) level; dask or Zarr arrays are read into memory.
    name : str
        Layer name, used in error messages.

    Returns
    -------
    movie : ndarray, shape (T, H, W), int32 or int64
        A copy: never a view of the layer's data (workers read it while the user may paint).
    is_2d : bool
        True when the layer is a single 2-D frame (``T == 1`` and no time axis).

    Raises
    ------
    ValueError
        More than three dimensions, negative or non-integer values (via
        :func:`tissuestress.io.as_label_movie`).
    """

    if isinstance(data, (list, tuple)):  # multiscale
        if not data:
            raise ValueError(f"layer {name!r} holds no data")
        data = data[0]
    arr = np.asarray(data)
    if arr.ndim not in (2, 3):
        raise ValueError(
            f"layer {name!r} has {arr.ndim} dimensions (shape {arr.shape}); the Junctions and "
            "Stress widgets take a 2-D label image (H, W) or a label movie (T, H, W)"
        )
    movie, _ = as_label_movie(arr, kind="labels", where=f"layer {name!r}")
    if np.shares_memory(movie, arr):  # the worker must not see later painting on the layer
        movie = movie.copy()
    return movie, arr.ndim == 2


def rowcol(xy: np.ndarray) -> np.ndarray:
    """Convert ``(x, y)`` image coordinates (y = −row) to napari ``(row, col)``.

    Parameters
    ----------
    xy : ndarray, shape (N, 2)
        Pixels, x = column, y = −row.

    Returns
    -------
    ndarray, shape (N, 2), float64
        ``(row, col) = (−y, x)``.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([-xy[:, 1], xy[:, 0]])


def _with_frame(rc: np.ndarray, t: int | None) -> np.ndarray:
    if t is None:
        return rc
    return np.column_stack([np.full(len(rc), float(t)), rc])


def vertex_points(graphs: Sequence[tuple[int, object]], is_2d: bool) -> np.ndarray:
    """Vertices of junction graphs as napari Points data.

    Parameters
    ----------
    graphs : sequence of (t, JunctionGraph)
        Frame index and the output of :func:`tissuestress.junctions.graph.extract` for that frame.
    is_2d : bool
        Drop the frame coordinate (a single 2-D image).

    Returns
    -------
    ndarray, shape (V_total, 2) if ``is_2d`` else (V_total, 3)
        ``(row, col)`` or ``(t, row, col)`` per vertex, frames in the order given.
    """
    ndim = 2 if is_2d else 3
    parts = [
        _with_frame(rowcol(g.vertices), None if is_2d else t)
        for t, g in graphs
        if len(g.vertices)
    ]
    return np.concatenate(parts) if parts else np.zeros((0, ndim))


def edge_vectors(table, is_2d: bool, pixel_size: float = 1.0) -> np.ndarray:
    """Edges of an edge table as napari Vectors data (start point and projection).

    Parameters
    ----------
    table : pandas.DataFrame
        Edge table (``docs/data_model.md``): columns ``frame, x0, y0, x1, y1``.
    is_2d : bool
        Drop the frame coordinate.
    pixel_size : float
        The table's length unit per pixel (the ``pixel_size`` it was made with); coordinates are
        divided by it to get back to pixels.

    Returns
    -------
    ndarray, shape (E, 2, 2) if ``is_2d`` else (E, 2, 3)
        ``[start, end - start]`` per edge in ``(row, col)`` (or ``(t, row, col)``) pixels;
        the frame component of the projection is 0.
    """
    ndim = 2 if is_2d else 3
    if len(table) == 0:
        return np.zeros((0, 2, ndim))
    s = 1.0 / float(pixel_size)
    p0 = rowcol(table[["x0", "y0"]].to_numpy() * s)
    p1 = rowcol(table[["x1", "y1"]].to_numpy() * s)
    if not is_2d:
        t = table["frame"].to_numpy(dtype=np.float64)
        p0 = np.column_stack([t, p0])
        p1 = np.column_stack([t, p1])
    return np.stack([p0, p1 - p0], axis=1)


def edge_colors(table, color_by: str = "length", cmap: str | None = None) -> np.ndarray:
    """RGBA colours of edges: interior edges by length or orientation, the others grey.

    Parameters
    ----------
    table : pandas.DataFrame
        Edge table with ``length``, ``angle`` (degrees, [0, 180)) and ``interior``.
    color_by : {"length", "orientation", "tension"}
        ``"length"``: ``viridis`` over the 1st–99th percentile of interior lengths;
        ``"orientation"``: the cyclic ``twilight`` map over [0°, 180°), so 0° and 180° meet;
        ``"tension"``: ``magma`` over the 2nd–98th percentile of the inferred tensions (the
        ``tension`` column of force inference; every junction with a tension is coloured,
        border ones included; junctions without one are grey).
    cmap : str, optional
        Override the matplotlib colormap.

    Returns
    -------
    ndarray, shape (E, 4), float64 in [0, 1]
        Border/background edges (``interior`` False) get :data:`BORDER_RGBA`.
    """

    if color_by not in COLOR_BY:
        raise ValueError(f"color_by must be one of {COLOR_BY}, got {color_by!r}")
    n = len(table)
    out = np.tile(np.asarray(BORDER_RGBA), (n, 1))
    if n == 0:
        return out
    interior = table["interior"].to_numpy(dtype=bool)
    if color_by == "tension":
        if "tension" not in table.columns:
            return out
        values = table["tension"].to_numpy(dtype=np.float64)
        has = np.isfinite(values)
        if not has.any():
            return out
        lo, hi = np.percentile(values[has], [2, 98])
        scaled = np.clip((values - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.full(n, 0.5)
        colors = matplotlib.colormaps[cmap or "magma"](np.nan_to_num(scaled))
        out[has] = colors[has]
        return out
    if color_by == "length":
        values = table["length"].to_numpy(dtype=np.float64)
        ref = values[interior] if interior.any() else values
        lo, hi = np.percentile(ref, [1, 99])
        name = cmap or "viridis"
    else:
        values = table["angle"].to_numpy(dtype=np.float64)
        lo, hi = 0.0, 180.0
        name = cmap or "twilight"
    scaled = np.clip((values - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.full(n, 0.5)
    colors = matplotlib.colormaps[name](scaled)
    out[interior] = colors[interior]
    return out


def layer_placement(layer, is_2d: bool) -> dict:
    """``scale`` and ``translate`` of a Labels layer, so derived layers overlay it exactly."""
    ndim = 2 if is_2d else 3
    scale = tuple(np.asarray(layer.scale, dtype=float)[-ndim:])
    translate = tuple(np.asarray(layer.translate, dtype=float)[-ndim:])
    return {"scale": scale, "translate": translate}


def vertices_layer(graphs, is_2d: bool, name: str, placement: dict | None = None) -> tuple:
    """Layer-data tuple ``(data, kwargs, "points")`` of the vertices of ``graphs``.

    ``features`` holds ``frame`` and ``vertex`` (the index within its frame's graph).
    """

    data = vertex_points(graphs, is_2d)
    frames = np.concatenate(
        [np.full(len(g.vertices), t, np.int64) for t, g in graphs] or [np.zeros(0, np.int64)]
    )
    ids = np.concatenate(
        [np.arange(len(g.vertices)) for _, g in graphs] or [np.zeros(0, np.int64)]
    )
    kwargs = {
        "name": name,
        "features": pd.DataFrame({"frame": frames, "vertex": ids}),
        "size": 3,
        "face_color": "white",
        "border_width": 0,
        "out_of_slice_display": False,
        **(placement or {}),
    }
    return data, kwargs, "points"


def edges_layer(
    table, is_2d: bool, name: str, color_by: str = "length", placement: dict | None = None,
    pixel_size: float = 1.0, width: float = 1.5,
) -> tuple:
    """Layer-data tuple ``(data, kwargs, "vectors")`` drawing the edges of an edge table.

    The table becomes the layer's ``features`` (one row per vector, columns as in
    ``docs/data_model.md``), so the napari features table and ``layer.features`` show it.
    """
    data = edge_vectors(table, is_2d, pixel_size=pixel_size)
    kwargs = {
        "name": name,
        "features": table.reset_index(drop=True),
        "edge_width": width,
        "length": 1.0,
        "vector_style": "line",
        "out_of_slice_display": False,
        **(placement or {}),
    }
    if len(table):  # napari cannot take an empty colour array
        kwargs["edge_color"] = edge_colors(table, color_by)
    return data, kwargs, "vectors"


#: colour of T1 sites
T1_RGBA = (1.0, 0.85, 0.1, 1.0)


def t1_points_layer(t1, name: str, placement: dict | None = None,
                    pixel_size: float = 1.0) -> tuple:
    """Layer-data tuple ``(data, kwargs, "points")`` of T1 sites over a ``(T, H, W)`` movie.

    Each T1 of :func:`tissuestress.junctions.tracking.t1_events` (``frame`` a movie index, ``x``, ``y``
    in the edge table's units, i.e. pixels × ``pixel_size``) is a point ``(frame, row, col)``
    shown in the frame where the new junction first exists; the table is the layer's
    ``features``.
    """
    t1 = t1.reset_index(drop=True)
    xy = t1[["x", "y"]].to_numpy(float) / pixel_size
    data = np.column_stack([t1["frame"].to_numpy(float), rowcol(xy)]) if len(t1) else \
        np.zeros((0, 3))
    kwargs = {
        "name": name,
        "features": t1,
        "size": 9,
        "symbol": "ring",
        "face_color": [T1_RGBA] * len(t1) if len(t1) else "yellow",
        "border_width": 0,
        "out_of_slice_display": False,
        **(placement or {}),
    }
    return data, kwargs, "points"


def frame_index(layer, world_point: Sequence[float], n_frames: int) -> int:
    """The frame of a (T, H, W) layer shown at the viewer's current ``dims.point``.

    Parameters
    ----------
    layer : napari layer
        Provides ``world_to_data``.
    world_point : sequence of float
        ``viewer.dims.point``.
    n_frames : int
        T; the result is clipped to ``[0, T - 1]``.
    """
    point = np.asarray(world_point, dtype=float)[-layer.ndim:]
    data_point = np.asarray(layer.world_to_data(point))
    if layer.ndim < 3:
        return 0
    return int(np.clip(np.round(data_point[0]), 0, n_frames - 1))


def ground_truth_stress(truth):
    """The stress table of a layer's ground truth (``sample_data/stress.csv``), or None.

    Parameters
    ----------
    truth : pandas.DataFrame or None
        One row per frame (``layer.metadata["ground_truth"]``), read by
        :func:`tissuestress.io.read_stress`: ``sigma_xy``/``sigma_e_xy`` (or any
        ``sigma*``/``stress*`` columns) and ``gamma`` when present.

    Returns
    -------
    pandas.DataFrame or None
        Columns ``frame``, optionally ``gamma``, and the stress columns; None when there are
        none.
    """

    if not isinstance(truth, pd.DataFrame) or len(truth) == 0:
        return None
    try:
        return read_stress(truth)
    except ValueError:
        return None


def concat_tables(tables: list):
    """Concatenate per-frame edge tables (empty ones skipped; all empty gives the first).

    Parameters
    ----------
    tables : list of pandas.DataFrame
        Outputs of :func:`tissuestress.junctions.graph.to_table`, at least one.

    Returns
    -------
    pandas.DataFrame
        One edge table with a fresh ``RangeIndex``.
    """

    if not tables:
        raise ValueError("concat_tables needs at least one table")
    full = [t for t in tables if len(t)]
    if not full:
        return tables[0].reset_index(drop=True)
    return pd.concat(full, ignore_index=True)


#: colour levels of the stress-map layer
MAP_LEVELS = 32


def stress_map_labels(movie: np.ndarray, table, local, cmap: str = "viridis"):
    """The stress map as a Labels layer's data: each cell's local C* binned into levels.

    A Labels layer (unlike a float Image layer) needs no GL float textures, so it shows in any
    viewer. Returns ``(levels, colors, (vmin, vmax))``: ``levels`` (T, H, W) int32, 1 ... L for
    C* from vmin to vmax and 0 on boundaries and cells without a value; ``colors`` the
    ``(L + 1, 4)`` RGBA rows of a cyclic label colormap (row 0 transparent, row k level k).
    """

    img = stressmap.cell_image(movie, stressmap.cell_values(table, local))
    ok = np.isfinite(img)
    if ok.any():
        lo, hi = float(img[ok].min()), float(img[ok].max())
    else:
        lo, hi = 0.0, 1.0
    span = max(hi - lo, 1e-12)
    levels = np.zeros(img.shape, np.int32)
    levels[ok] = 1 + np.minimum((MAP_LEVELS * (img[ok] - lo) / span).astype(np.int32),
                                MAP_LEVELS - 1)
    rgba = matplotlib.colormaps[cmap]((np.arange(MAP_LEVELS) + 0.5) / MAP_LEVELS)
    colors = np.vstack([[0.0, 0.0, 0.0, 0.0], rgba])
    return levels, colors, (lo, hi)
