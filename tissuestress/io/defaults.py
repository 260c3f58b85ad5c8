"""The reading parameters, stated once: how pixel values are read, pixel size, frame interval.

Each is a :class:`tissuestress.util.params.Param` (default, unit, valid values, help). The
readers of :mod:`tissuestress.io.movies` take their defaults and checks from here, and so do the
pipeline's options (:class:`tissuestress.workflow.options.Options`), the command-line flags and
the napari controls made from them.
"""

from __future__ import annotations

from tissuestress.util.params import Param

__all__ = ["KIND", "PIXEL_SIZE", "FRAME_INTERVAL", "MAX_PIXELS"]

#: How pixel values are read (:func:`tissuestress.io.read_frames`).
KIND = Param(
    "auto", "how to read pixel values: cell labels, skeleton lines, or decide per movie",
    type=str, choices=("auto", "labels", "skeleton"),
    doc="``labels``: one integer id per cell (0: boundary lines or background); ``skeleton``: "
        "white junction lines on black, converted to labels; ``auto``: decided per movie on a "
        "sample of frames.")
#: Physical size of a pixel.
PIXEL_SIZE = Param(
    None, "µm per pixel, e.g. 0.2 or 200nm", unit="µm", low=0, low_open=True,
    none="the file's ImageJ/OME metadata, else lengths in pixels", metavar="SIZE",
    quantity="length", label="pixel size", step=0.0001,
    doc="Coordinates and lengths are multiplied by it. A number overrides the file's.")
#: Time between frames.
FRAME_INTERVAL = Param(
    None, "time between frames, e.g. 30 (s), 30s or 5min", unit="s", low=0, low_open=True,
    none="the file's metadata, else time in frames", metavar="DT", quantity="time",
    doc="With a frame interval ``frames.csv`` gets a ``time_s`` column and the time plots a "
        "time axis.")
#: Largest frame a reader accepts from a file.
MAX_PIXELS = Param(
    2**28, "refuse files whose frames have more pixels (H x W) than this, before reading them",
    type=int, low=1, none="no limit", cli_none="inf", metavar="N", label="max pixels",
    doc="2^28 = 268 M pixels, e.g. 16384 x 16384: 0.5 GB a frame as uint16 and several GB "
        "through the junction graph. The check reads only the file's header; Cellpose "
        "pickles and .npz members that claim far more memory than their file holds are "
        "refused too. Not part of a result's provenance (it changes no number).")
