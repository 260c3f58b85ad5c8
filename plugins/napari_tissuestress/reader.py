"""Reader contribution: open a segmentation with :func:`tissuestress.io.read_frames`.

Label movies (TIFF stacks, 2-D label images), binary skeleton images (junction lines), folders
of frames, ``.npy``/``.npz`` and Zarr arrays all become one Labels layer, ``(T, H, W)`` for a
movie or ``(H, W)`` for a single frame.
"""

from __future__ import annotations

import os
from pathlib import Path

from tissuestress.io import read_frames

SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp", ".npy", ".npz", ".zarr")


def _accepts(path) -> bool:
    p = Path(path)
    return p.suffix.lower() in SUFFIXES or p.is_dir()


def get_reader(path: str | os.PathLike | list):
    """Return :func:`read_segmentation` if ``path`` looks like something we read, else None.

    Parameters
    ----------
    path : str, path-like or list of them
        One file or folder, or a list of frame files (napari passes a list when several files
        are opened together; they are stacked in the order given).

    Returns
    -------
    callable or None
        napari calls the returned function with the same ``path``.
    """
    paths = path if isinstance(path, (list, tuple)) else [path]
    if not paths or not all(_accepts(p) for p in paths):
        return None
    return read_segmentation


def read_segmentation(path: str | os.PathLike | list) -> list[tuple]:
    """Read a segmentation as napari layer data.

    Parameters
    ----------
    path : str, path-like or list of them
        See :func:`tissuestress.io.read_frames`.

    Returns
    -------
    list of (data, kwargs, "labels")
        One Labels layer: ``data`` is an int32 (or int64) array of shape ``(T, H, W)``, or
        ``(H, W)`` when there is one frame. ``metadata`` records the source, how the pixel
        values were interpreted (``"labels"`` or ``"skeleton"``) and why, and the units;
        a pixel size in the file (ImageJ, OME metadata) becomes the layer's ``scale`` in µm.

    Raises
    ------
    ValueError
        From :func:`tissuestress.io.read_frames`, naming the file and the problem (e.g. an
        intensity image rather than labels); napari shows it to the user.
    """

    src = [str(p) for p in path] if isinstance(path, (list, tuple)) else str(path)
    if isinstance(src, list) and len(src) == 1:
        src = src[0]
    movie, info = read_frames(src, return_info=True)
    data = movie[0] if movie.shape[0] == 1 else movie
    name = Path(src[0] if isinstance(src, list) else src).stem or "segmentation"
    meta = {
        "source": info.source,
        "kind": info.kind,
        "reason": info.reason,
        "files": list(info.files),
        "units": info.units,
    }
    kwargs = {"name": name, "metadata": meta}
    if info.pixel_size is not None:  # µm per pixel from the file: the layer's scale
        ps = float(info.pixel_size)
        kwargs["scale"] = (ps, ps) if data.ndim == 2 else (1.0, ps, ps)
    return [(data, kwargs, "labels")]
