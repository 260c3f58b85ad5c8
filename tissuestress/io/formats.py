"""File formats behind :func:`tissuestress.io.open_movie`: raw frames, one at a time, and units.

Each *source* here opens one container and reads one raw frame on request (``read(t)``:
``(H, W)`` values, or ``(H, W, C)`` for RGB(A) skeleton images), so a movie is never held in
memory whole. The validation of pixel values and the labels/skeleton decision are done one
level up, in :mod:`tissuestress.io`.

==================  ============================================================  ==========
format              what is read                                                  lazily
==================  ============================================================  ==========
TIFF / ImageJ /     ``tifffile``: series 0, one page per frame (compressed or     yes
OME-TIFF            tiled pages decoded one at a time)
``.npy``            ``numpy.load(mmap_mode="r")``; object arrays: Cellpose        yes (mmap)
``*_seg.npy``       :func:`tissuestress.io.cellpose.read_seg_npy` (restricted)    no (small)
``.npz``            the member ``labels``, ``frames`` or ``masks`` (else first)   no
Zarr / OME-Zarr     ``zarr``: a plain array, a group's array, or an NGFF image's  yes (chunks)
                    ``labels/`` image (first label, level 0)
PNG, JPEG, BMP      ``scikit-image`` (single frames; ``*_cp_masks.png``)          one frame
folder / file list  one file per frame (or stacks), opened when a frame is read   yes
in-memory array     numpy, ``np.memmap``, zarr or dask arrays (any ``shape`` +    yes
                    ``__getitem__``)
==================  ============================================================  ==========

Units
-----
Pixel size is returned in µm and the frame interval in seconds, each with where it came
from: ImageJ TIFF (``XResolution`` with the ``unit=`` of the ImageJ description,
``finterval`` with ``tunit``; ``spacing`` is the z-step of 3-D stacks and is only noted),
OME-TIFF (``PhysicalSizeX/Y`` with their units; ``TimeIncrement``, else the median step of the
planes' ``DeltaT``), a plain TIFF's resolution tags when the unit is centimetres (a resolution
in dots per inch is a print or screen setting and is ignored), OME-Zarr (NGFF 0.4 and 0.5:
the ``scale`` of level 0's ``coordinateTransformations`` times any multiscales-level scale,
with the axes' units). Missing values stay ``None``: lengths are then in pixels.
"""

from __future__ import annotations

import logging
import math
import threading
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import skimage.io
import tifffile
from PIL import Image

from tissuestress.io import cellpose as io_cellpose
from tissuestress.io import defaults
from tissuestress.io.cellpose import _npy_header
from tissuestress.util.optional import optional_import

__all__ = ["Physical", "Source", "ArraySource", "open_source", "open_file", "length_to_um",
           "time_to_s", "parse_quantity", "check_frame_size", "check_max_pixels", "MAX_PIXELS",
           "NPZ_EXPANSION", "MIN_FRAME_SIDE", "check_frame_side", "tifffile_messages",
           "check_quantity", "QUANTITY_RANGE"]

IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp")
ARRAY_SUFFIXES = (".npy", ".npz")
#: Largest frame (H x W pixels) the readers accept unless told otherwise (``max_pixels``,
#: ``--max-pixels``; :data:`tissuestress.io.defaults.MAX_PIXELS`).
MAX_PIXELS = defaults.MAX_PIXELS.default
#: Largest ratio of the bytes a .npz member claims to its compressed size: deflate's own
#: limit is about 1032, so only an archive whose header lies is refused.
NPZ_EXPANSION = 1100

# ----------------------------------------------------------------------------- units

_LENGTH_UM = {
    "um": 1.0, "micron": 1.0, "microns": 1.0, "micrometer": 1.0, "micrometre": 1.0,
    "micrometers": 1.0, "micrometres": 1.0,
    "nm": 1e-3, "nanometer": 1e-3, "nanometre": 1e-3, "nanometers": 1e-3,
    "pm": 1e-6, "picometer": 1e-6, "a": 1e-4, "angstrom": 1e-4, "å": 1e-4,
    "mm": 1e3, "millimeter": 1e3, "millimetre": 1e3, "cm": 1e4, "centimeter": 1e4,
    "centimetre": 1e4, "m": 1e6, "meter": 1e6, "metre": 1e6,
    "in": 25400.0, "inch": 25400.0,
}
_TIME_S = {
    "s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
    "ms": 1e-3, "msec": 1e-3, "millisecond": 1e-3, "milliseconds": 1e-3,
    "us": 1e-6, "microsecond": 1e-6, "ns": 1e-9, "nanosecond": 1e-9,
    "min": 60.0, "mins": 60.0, "minute": 60.0, "minutes": 60.0,
    "h": 3600.0, "hr": 3600.0, "hrs": 3600.0, "hour": 3600.0, "hours": 3600.0,
    "d": 86400.0, "day": 86400.0, "days": 86400.0,
}


def _norm_unit(unit: str) -> str:
    u = str(unit).strip().lower()
    for micro in ("\\u00b5", "\u00b5", "\u03bc"):  # escaped (ImageJ), micro sign, greek mu
        u = u.replace(micro, "u")
    return u


def length_to_um(value: float, unit: str | None) -> float | None:
    """A length in ``unit`` as micrometres, or None when the unit is not a length.

    Parameters
    ----------
    value : float
    unit : str or None
        ``"µm"``, ``"um"``, ``"micron"``, ``"nm"``, ``"mm"``, ``"micrometer"`` (NGFF names),
        ... ``None`` or ``"pixel"`` gives None.
    """
    if unit is None:
        return None
    f = _LENGTH_UM.get(_norm_unit(unit))
    return None if f is None else float(value) * f


def time_to_s(value: float, unit: str | None) -> float | None:
    """A duration in ``unit`` (``"s"``, ``"sec"``, ``"ms"``, ``"min"``, ``"minute"``,
    ``"h"``, ...) as seconds, or None when the unit is not a time."""
    if unit is None:
        return None
    f = _TIME_S.get(_norm_unit(unit))
    return None if f is None else float(value) * f


def parse_quantity(text, kind: str) -> float:
    """Parse ``"0.2"``, ``"200nm"``, ``"0.2 µm"`` (kind ``"length"``, µm) or ``"30"``,
    ``"30s"``, ``"5 min"`` (kind ``"time"``, seconds); a bare number is µm or s.

    Raises
    ------
    ValueError
        Not a positive finite number with a known unit.
    """
    s = str(text).strip()
    i = len(s)
    while i > 0 and not (s[i - 1].isdigit() or s[i - 1] == "."):
        i -= 1
    num, unit = s[:i].strip(), s[i:].strip()
    try:
        num, unit = float(s), ""  # a bare number, also inf and nan
    except ValueError:
        pass
    try:
        value = float(num)
    except ValueError:
        raise ValueError(f"{text!r} is not a number with an optional unit") from None
    if unit:
        out = length_to_um(value, unit) if kind == "length" else time_to_s(value, unit)
        if out is None:
            known = "µm, nm, mm" if kind == "length" else "s, ms, min, h"
            raise ValueError(f"{text!r}: unknown {kind} unit {unit!r} (e.g. {known})")
        value = out
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{text!r} must be a finite number > 0")
    return check_quantity(value, kind, text)


#: Plausible range of a pixel size (µm: 1 fm to 1 m) and of a frame interval (s: 1 µs to
#: ~30 years); outside it, lengths or times overflow or vanish in the products downstream.
QUANTITY_RANGE = {"length": (1e-6, 1e6), "time": (1e-6, 1e9)}


def check_quantity(value: float, kind: str, text=None) -> float:
    """``value`` (µm for kind ``"length"``, s for ``"time"``) if it lies in
    :data:`QUANTITY_RANGE`, else ValueError saying so in the unit of the kind."""
    lo, hi = QUANTITY_RANGE[kind]
    if not lo <= value <= hi:
        unit, what = ("µm", "per pixel") if kind == "length" else ("s", "between frames")
        given = f"{text!r} is " if text is not None else ""
        raise ValueError(f"{given}{value:g} {unit} {what}, outside the plausible {lo:g} - "
                         f"{hi:g} {unit}: lengths or times would overflow or vanish")
    return value


@dataclass
class Physical:
    """Physical calibration of a movie as found in its file.

    Attributes
    ----------
    pixel_size : float or None
        Side of a pixel in µm (None: not in the file).
    pixel_size_from : str
        Where it was found (e.g. ``"ImageJ resolution (unit um)"``).
    frame_interval : float or None
        Time between frames in seconds (None: not in the file).
    frame_interval_from : str
    notes : list of str
        Things worth telling the user (anisotropic pixels, ignored dpi, irregular times).
    """

    pixel_size: float | None = None
    pixel_size_from: str = ""
    frame_interval: float | None = None
    frame_interval_from: str = ""
    notes: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- sources


class Source:
    """One opened container of raw frames (see the module docstring).

    Attributes
    ----------
    where : str
        The path (or a name) used in messages.
    format : str
        ``"tiff"``, ``"imagej-tiff"``, ``"ome-tiff"``, ``"npy"``, ``"npz"``,
        ``"cellpose-seg"``, ``"cellpose-masks"``, ``"zarr"``, ``"ome-zarr"``, ``"image"``,
        ``"files"``, ``"array"``.
    n_frames : int
    frame_shape : tuple of int
        ``(H, W)``.
    rgb : bool
        Raw frames are ``(H, W, C)`` colour images (read as skeletons).
    dtype : numpy.dtype or None
        Raw pixel type (None when only known after reading, e.g. for a list of PNGs).
    physical : Physical
    files : tuple of str
        The frame files, for folders and lists.
    notes : list of str
    labels_expected : str
        Empty, or why the data might not be labels at all (an OME-Zarr image without a
        ``labels/`` group); used in the message when the pixels look like intensities.
    """

    where: str = ""
    format: str = ""
    n_frames: int = 0
    frame_shape: tuple = ()
    rgb: bool = False
    dtype = None
    files: tuple = ()
    labels_expected: str = ""

    def __init__(self):
        self.physical = Physical()
        self.notes: list[str] = []

    def read(self, t: int) -> np.ndarray:  # pragma: no cover - abstract
        """Frame ``t`` (0-based) as a 2-D array (H, W), or (H, W, C) for RGB."""
        raise NotImplementedError

    def close(self) -> None:
        """Release open files (a closed source reopens on the next read where it can)."""


class ArraySource(Source):
    """Frames of an array-like object (numpy, memmap, zarr, dask), indexed lazily.

    Parameters
    ----------
    arr : array-like
        Anything with ``shape``, ``dtype`` and ``__getitem__``.
    where : str
    fmt : str
    axes : str, optional
        One letter per dimension; ``Y`` and ``X`` are the frame, ``S`` colour samples, one
        other axis of length > 1 is time (``T``, or a stack axis ``Z``/``C``/``Q``/``I`` read
        as time with a note), length-1 axes are dropped. Default: from the shape, ``(H, W)``,
        ``(T, H, W)``, ``(H, W, 3|4)``, ``(T, H, W, 3|4)`` or ``(T, 1, H, W)``.
    """

    def __init__(self, arr, where: str = "array", fmt: str = "array", axes: str | None = None):
        super().__init__()
        self.arr = arr
        self.where = where
        self.format = fmt
        shape = tuple(int(s) for s in arr.shape)
        if any(s == 0 for s in shape) or not shape:
            raise ValueError(f"{where}: empty array (shape {shape})")
        guessed = axes is None
        if axes is None:
            axes = _guess_axes(shape, where)
        axes = axes.upper()
        if guessed and axes.endswith("S"):  # say it: a (T, H, 3) stack would look the same
            self.notes.append(
                f"shape {shape}: the last axis ({shape[-1]} values) is read as RGB colour "
                f"channels, i.e. {'one image' if len(shape) == 3 else f'{shape[0]} images'} "
                f"of {shape[-3]} x {shape[-2]} px; if it is time, put it first: (T, H, W)")
        if len(axes) != len(shape):
            raise ValueError(f"{where}: axes {axes!r} do not match the shape {shape}")
        if "Y" not in axes or "X" not in axes:
            raise ValueError(f"{where}: axes {axes!r} lack Y and X")
        stack = [i for i, a in enumerate(axes) if a not in "YXS" and shape[i] > 1]
        if len(stack) > 1:
            desc = ", ".join(f"{axes[i]}={shape[i]}" for i in stack)
            raise ValueError(
                f"{where}: array of shape {shape} (axes {axes}) has more than one axis "
                f"besides the frame ({desc}); tissuestress reads one 2-D label image per "
                "time point: pick one channel or z-plane first"
            )
        self._t_axis = stack[0] if stack else None
        if stack and axes[stack[0]] != "T":
            self.notes.append(f"the stack axis is labelled {axes[stack[0]]!r}; its "
                              f"{shape[stack[0]]} planes are read as frames (time)")
        self.n_frames = shape[self._t_axis] if stack else 1
        self.frame_shape = (shape[axes.index("Y")], shape[axes.index("X")])
        self.rgb = "S" in axes and shape[axes.index("S")] in (3, 4)
        if "S" in axes and not self.rgb and shape[axes.index("S")] > 1:
            raise ValueError(f"{where}: {shape[axes.index('S')]} colour samples per pixel; "
                             "expected grey, RGB or RGBA")
        self._axes = axes
        self.dtype = np.dtype(arr.dtype)
        if self.dtype == object:
            raise ValueError(f"{where}: object arrays are not images")
        check_frame_side(self.frame_shape, where)

    def read(self, t: int) -> np.ndarray:
        """Frame ``t`` (0-based) as a 2-D array (H, W), or (H, W, C) for RGB."""
        idx = []
        for i, a in enumerate(self._axes):
            if i == self._t_axis:
                idx.append(int(t))
            elif a in "YXS":
                idx.append(slice(None))
            else:
                idx.append(0)
        kept = "".join(a for a in self._axes if a in "YXS")
        return _to_yxs(np.asarray(self.arr[tuple(idx)]), kept, self.rgb)


def _to_yxs(out: np.ndarray, axes: str, rgb: bool) -> np.ndarray:
    """A frame whose axes are ``axes`` (some order of Y, X and maybe S) as (H, W), or
    (H, W, C) when ``rgb``; a non-RGB sample axis keeps its first sample."""
    out = np.transpose(out, [axes.index(a) for a in "YXS" if a in axes])
    if "S" in axes and not rgb:
        out = out[..., 0]
    return out


def _guess_axes(shape: tuple, where: str) -> str:
    rgb_last = len(shape) >= 3 and shape[-1] in (3, 4) and shape[-2] > 4
    if len(shape) == 2:
        return "YX"
    if len(shape) == 3:
        return "YXS" if rgb_last else "TYX"
    if len(shape) == 4 and rgb_last:
        return "TYXS"
    if len(shape) == 4 and shape[1] == 1:
        return "TCYX"
    raise ValueError(
        f"{where}: array of shape {shape} has more dimensions than a (possibly RGB) movie; "
        "expected (H, W), (T, H, W), (H, W, 3) or (T, H, W, 3)"
    )


# ----------------------------------------------------------------------------- TIFF


class _TiffLog(logging.Handler):
    """Collects what tifffile logs while a file is opened (damaged IFDs, bad metadata)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@contextmanager
def tifffile_messages():
    """Collect what tifffile logs inside the block (a list of str) instead of printing it."""
    logger = logging.getLogger("tifffile")
    handler = _TiffLog()
    logger.addHandler(handler)
    propagate, logger.propagate = logger.propagate, False
    try:
        yield handler.messages
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _open_tiff(path: Path):
    """Open a TIFF and read the structure of series 0: ``(TiffFile, series0, messages)``.

    ``series0`` holds ``n_series``, ``axes``, ``shape``, ``n_pages`` and the first and last
    pages (None without pages); ``messages`` are what tifffile logged while parsing. A file
    that tifffile cannot parse gives ValueError (damaged or truncated) when it has a TIFF
    header.
    """
    logger = logging.getLogger("tifffile")
    handler = _TiffLog()
    logger.addHandler(handler)
    propagate, logger.propagate = logger.propagate, False  # collected, not printed
    try:
        try:
            tf = tifffile.TiffFile(path)
        except tifffile.TiffFileError as exc:
            with open(path, "rb") as fh:
                magic = fh.read(4)
            if magic[:2] in (b"II", b"MM"):  # a TIFF header: the rest is damaged
                raise ValueError(f"{path}: the TIFF is damaged or truncated (incomplete "
                                 f"copy, or still being written?): {exc}") from exc
            raise
        try:
            series = tf.series
            s = series[0]
            pages = s.pages
            n_pages = len(pages)
            series0 = {"n_series": len(series), "axes": s.get_axes(False),
                       "shape": s.get_shape(False), "n_pages": n_pages,
                       "last": pages[n_pages - 1] if n_pages else None,
                       "page0": pages[0] if n_pages else None}
        except Exception as exc:
            tf.close()
            raise ValueError(f"{path}: the TIFF is damaged or truncated (incomplete copy, "
                             f"or still being written?): {type(exc).__name__}: {exc}"
                             ) from exc
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
    return tf, series0, handler.messages


def _check_complete(path: Path, tf, series0: dict, messages) -> tuple[int, object]:
    """ValueError unless the TIFF is whole and holds one series of images; returns the number
    of pages and the first page."""
    bad = [m for m in messages if any(
        w in m.lower() for w in ("invalid", "corrupt", "truncat", "failed", "error"))]
    if bad:
        raise ValueError(
            f"{path}: the TIFF is damaged (truncated, or still being written?): tifffile "
            f"reports {bad[0]!r}"
        )
    n_series = series0["n_series"]
    if n_series > 1:
        shapes = [tuple(x.shape) for x in tf.series[:4]]
        raise ValueError(
            f"{path}: the TIFF holds {n_series} image series of shapes {shapes}"
            f"{' …' if n_series > 4 else ''}: pages of different shapes (changing "
            "frame size), or several positions in one file. A movie needs one frame "
            "shape: crop or pad the frames to one size, or save one position per file."
        )
    last = series0["last"]
    if last is None:
        raise ValueError(f"{path}: the TIFF holds no image")
    end = max((o + c for o, c in zip(last.dataoffsets, last.databytecounts, strict=False)),
              default=0)
    size = path.stat().st_size
    if end > size:
        raise ValueError(
            f"{path}: the TIFF is truncated: its last page needs {end:,} bytes but the "
            f"file has {size:,} (incomplete copy, or still being written?)"
        )
    return series0["n_pages"], series0["page0"]


class TiffSource(Source):
    """A TIFF file (plain, ImageJ hyperstack or OME-TIFF): series 0, one page per frame."""

    def __init__(self, path: Path):
        super().__init__()
        self.path = path
        self.where = str(path)
        tf, series0, messages = _open_tiff(path)
        self._tf = tf
        self._lock = threading.Lock()
        try:
            n_pages, page0 = _check_complete(path, tf, series0, messages)
            self._layout(tf, series0, n_pages, page0)
        except ValueError:
            tf.close()
            raise
        tf.filehandle.lock = True
        if tf.is_ome:
            self.format = "ome-tiff"
            _ome_physical(tf.ome_metadata, self.physical)
        elif tf.is_imagej:
            self.format = "imagej-tiff"
            _imagej_physical(tf.imagej_metadata or {}, page0, self.physical)
        else:
            self.format = "tiff"
            _resolution_physical(page0, self.physical)

    def _layout(self, tf, series0: dict, n_pages: int, page0) -> None:
        """Frames, frame shape, dtype and notes from the axes of series 0 (ValueError for a
        layout that is not one 2-D label image per frame)."""
        path, page_axes = self.path, page0.axes
        # axes outside a page index pages; the page holds Y, X and maybe S
        outer = [(a, n) for a, n in zip(series0["axes"], series0["shape"], strict=False)
                 if a not in page_axes]
        stack = [(a, n) for a, n in outer if n > 1]
        if len(stack) > 1:
            desc = ", ".join(f"{a}={n}" for a, n in stack)
            raise ValueError(
                f"{path}: the TIFF has more than one stack axis ({desc}); tissuestress "
                "reads one 2-D label image per time point: save one channel / z-plane"
            )
        self.n_frames = stack[0][1] if stack else 1
        self._planar = page_axes == "SYX" and n_pages == 1 and not stack
        if self._planar:
            # tifffile writes a (3|4, H, W) array as one planar-RGB page by default: read it
            # as 3 or 4 frames, as tifffile.imread / numpy would
            self.n_frames = n_pages = int(page0.shape[0])
            self.notes.append(f"one planar page of {n_pages} samples is read as {n_pages} "
                              "frames (not as an RGB image)")
        if stack and stack[0][0] not in "TQI" and not (stack[0][0] == "C" and tf.is_imagej):
            self.notes.append(f"the TIFF stack axis is {stack[0][0]!r}; its planes are read "
                              "as frames (time)")
        if self.n_frames != n_pages:
            raise ValueError(f"{path}: {n_pages} pages for {self.n_frames} frames: "
                             "unsupported TIFF layout")
        self._page_axes = page_axes
        self._page_shape = tuple(page0.shape)
        pshape = dict(zip(page_axes, page0.shape, strict=False))
        self.frame_shape = (int(pshape["Y"]), int(pshape["X"]))
        self.rgb = pshape.get("S", 1) in (3, 4) and not self._planar
        self.dtype = np.dtype(page0.dtype)
        check_frame_side(self.frame_shape, str(path))

    def read(self, t: int) -> np.ndarray:
        """Frame ``t`` (0-based) as a 2-D array (H, W), or (H, W, C) for RGB."""
        tf = self._tf
        if tf is None or tf.filehandle.closed:
            with self._lock:
                if self._tf is None or self._tf.filehandle.closed:
                    self._tf = tifffile.TiffFile(self.path)
                    self._tf.filehandle.lock = True
                tf = self._tf
        if self._planar:
            return np.asarray(tf.asarray(key=0, series=0, maxworkers=1))[int(t)]
        try:
            # one page at a time: parsing a page's IFD moves the file pointer, and decoding a
            # TiffFrame outside the lock raced with other threads (wrong pixels now and then,
            # seen in test_threads_give_the_same_result); the junction graph of the frame,
            # the expensive part, still runs in parallel threads
            with self._lock:
                page = tf.series[0].pages[int(t)]
                out = page.asarray(maxworkers=1)
        except Exception as exc:
            raise ValueError(
                f"{self.path}: frame {t} could not be read ({type(exc).__name__}: {exc}); "
                "the file may be truncated or damaged"
            ) from exc
        return _to_yxs(np.asarray(out).reshape(self._page_shape), self._page_axes, self.rgb)

    def close(self) -> None:
        """Release open files (a closed source reopens on the next read where it can)."""
        with self._lock:
            if self._tf is not None:
                self._tf.close()
                self._tf = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def _ratio(value) -> float | None:
    try:
        num, den = value
        return float(num) / float(den) if float(den) else None
    except (TypeError, ValueError):
        try:
            return float(value)
        except (TypeError, ValueError):
            return None


def _resolution(page) -> tuple[float | None, float | None, int]:
    tags = page.tags
    xr = _ratio(tags["XResolution"].value) if "XResolution" in tags else None
    yr = _ratio(tags["YResolution"].value) if "YResolution" in tags else None
    unit = int(tags["ResolutionUnit"].value) if "ResolutionUnit" in tags else 2
    return xr, yr, unit


def _set_pixel(phys: Physical, sx: float | None, sy: float | None, source: str) -> None:
    if sx is None or not (math.isfinite(sx) and sx > 0):
        return
    if sy is not None and math.isfinite(sy) and sy > 0 and abs(sy - sx) > 1e-3 * sx:
        phys.notes.append(f"pixels are not square ({sx:g} x {sy:g} µm); lengths use the "
                          f"x size {sx:g} µm")
    phys.pixel_size, phys.pixel_size_from = float(sx), source


def _imagej_physical(meta: dict, page, phys: Physical) -> None:
    xr, yr, _unit = _resolution(page)
    unit = meta.get("unit")
    if unit and xr:
        sx = length_to_um(1.0 / xr, unit)
        sy = length_to_um(1.0 / yr, unit) if yr else None
        if sx is None:
            phys.notes.append(f"ImageJ length unit {unit!r} is not a length: lengths in pixels")
        else:
            _set_pixel(phys, sx, sy, f"ImageJ resolution (unit {unit})")
    fi = meta.get("finterval")
    if fi:
        tunit = meta.get("tunit", "sec")
        secs = time_to_s(float(fi), tunit)
        if secs is not None and secs > 0:
            phys.frame_interval, phys.frame_interval_from = secs, f"ImageJ finterval ({tunit})"
    if meta.get("spacing"):
        phys.notes.append(f"ImageJ spacing={meta['spacing']} is a z-step (3-D stacks); "
                          "not used")


def _resolution_physical(page, phys: Physical) -> None:
    xr, yr, unit = _resolution(page)
    if not xr or xr == 1.0:
        return
    if unit == 3:  # centimetre
        _set_pixel(phys, 1e4 / xr, 1e4 / yr if yr else None,
                   "TIFF resolution (pixels per cm)")
    elif unit == 2:
        phys.notes.append(f"TIFF resolution {xr:g} dpi ignored (a print/screen setting, not "
                          "a pixel size)")


def _ome_physical(xml: str, phys: Physical) -> None:
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        phys.notes.append(f"OME-XML could not be parsed ({exc}); no units read")
        return
    pixels = next((el for el in root.iter() if el.tag.endswith("}Pixels") or el.tag == "Pixels"),
                  None)
    if pixels is None:
        return
    a = pixels.attrib
    if "PhysicalSizeX" in a:
        sx = length_to_um(float(a["PhysicalSizeX"]), a.get("PhysicalSizeXUnit", "µm"))
        sy = (length_to_um(float(a["PhysicalSizeY"]), a.get("PhysicalSizeYUnit", "µm"))
              if "PhysicalSizeY" in a else None)
        _set_pixel(phys, sx, sy, "OME PhysicalSizeX/Y")
    if "TimeIncrement" in a:
        secs = time_to_s(float(a["TimeIncrement"]), a.get("TimeIncrementUnit", "s"))
        if secs is not None and secs > 0:
            phys.frame_interval, phys.frame_interval_from = secs, "OME TimeIncrement"
            return
    times = []
    for el in pixels:
        if el.tag.endswith("Plane") and "DeltaT" in el.attrib:
            if el.attrib.get("TheZ", "0") == "0" and el.attrib.get("TheC", "0") == "0":
                s = time_to_s(float(el.attrib["DeltaT"]), el.attrib.get("DeltaTUnit", "s"))
                if s is not None:
                    times.append((int(el.attrib.get("TheT", len(times))), s))
    if len(times) >= 2:
        times.sort()
        steps = np.diff([s for _, s in times])
        step = float(np.median(steps))
        if step > 0:
            phys.frame_interval, phys.frame_interval_from = step, "OME Plane DeltaT (median)"
            if np.ptp(steps) > 0.05 * step:
                phys.notes.append(f"frame times are irregular (steps {steps.min():g} to "
                                  f"{steps.max():g} s); the median step {step:g} s is used")


# ----------------------------------------------------------------------------- Zarr


def is_zarr(path: Path) -> bool:
    """A Zarr store: a ``.zarr`` name, or a folder with Zarr v2/v3 metadata files."""
    return path.suffix.lower() == ".zarr" or (path.is_dir() and any(
        (path / f).exists() for f in (".zarray", ".zgroup", "zarr.json")))


def _ngff(attrs) -> dict:
    attrs = dict(attrs)
    return dict(attrs["ome"]) if "ome" in attrs and isinstance(attrs["ome"], dict) else attrs


def _ngff_axes(ms: dict, ndim: int) -> tuple[str, list]:
    axes = ms.get("axes")
    if axes is None:  # NGFF 0.1/0.2: always tczyx
        return "TCZYX"[-ndim:], [None] * ndim
    names, units = [], []
    for ax in axes:
        if isinstance(ax, str):
            names.append(ax)
            units.append(None)
        else:
            names.append(str(ax.get("name", "?")))
            units.append(ax.get("unit"))
    letters = "".join(n[:1].upper() if n.lower() in ("t", "c", "z", "y", "x") else "?"
                      for n in names)
    return letters, units


def _ngff_scale(ms: dict, level: dict, ndim: int) -> list[float]:
    scale = [1.0] * ndim
    for transforms in (level.get("coordinateTransformations", []),
                       ms.get("coordinateTransformations", [])):
        for tr in transforms or []:
            if tr.get("type") == "scale" and "scale" in tr and len(tr["scale"]) == ndim:
                scale = [a * float(b) for a, b in zip(scale, tr["scale"], strict=True)]
    return scale


class ZarrSource(ArraySource):
    """A Zarr array, a group holding one, or an OME-Zarr (NGFF) image or label image."""

    def __init__(self, path: Path, label: str | None = None):
        zarr = optional_import("zarr", "reading Zarr")
        try:
            node = zarr.open(str(path), mode="r")
        except Exception as exc:
            raise ValueError(f"{path}: could not be opened as Zarr ({type(exc).__name__}: "
                             f"{exc})") from exc
        where, fmt, axes, ms, level, notes, no_labels = str(path), "zarr", None, None, None, [], ""
        if hasattr(node, "shape"):
            arr = node
        else:
            meta = _ngff(node.attrs)
            group_keys = set(node.group_keys()) if hasattr(node, "group_keys") else set()
            if "multiscales" in meta and "image-label" not in meta and "labels" in group_keys:
                names = list(_ngff(node["labels"].attrs).get("labels", [])) or sorted(
                    node["labels"].group_keys())
                if not names:
                    raise ValueError(f"{path}: the OME-Zarr labels/ group lists no label image")
                pick = label or names[0]
                if pick not in names:
                    raise ValueError(f"{path}: no label image {pick!r}; it has {names}")
                if len(names) > 1:
                    notes.append(f"OME-Zarr label images {names}; read {pick!r}")
                held = sorted(set(node["labels"].group_keys())
                              | {n for n, _ in node["labels"].arrays()})
                if pick not in held:
                    raise ValueError(f"{path}: the OME-Zarr labels/ group lists the label "
                                     f"image {pick!r}, but holds no such image (it holds "
                                     f"{held or 'nothing'})")
                node = node["labels"][pick]
                meta = _ngff(node.attrs)
                where = f"{path}/labels/{pick}"
                fmt = "ome-zarr"
            elif "multiscales" in meta:
                fmt = "ome-zarr"
                if "image-label" not in meta:
                    no_labels = (f"{path} is an OME-Zarr image with no labels/ group (no "
                                 "segmentation stored with it)")
            if "multiscales" in meta:
                ms = meta["multiscales"][0]
                level = ms["datasets"][0]
                arr = node[level["path"]]
                axes, _ = _ngff_axes(ms, len(arr.shape))
                if "?" in axes:
                    names = [a if isinstance(a, str) else a.get("name", "?")
                             for a in ms.get("axes", [])]
                    notes.append(f"its axes {names} are not named t, c, z, y, x: read by "
                                 "their shape instead, as AXES")
                    axes = None
            else:
                names = [n for n, _ in node.arrays()]
                if not names:
                    raise ValueError(f"{path}: the Zarr group holds no array")
                key = next((k for k in ("labels", "frames", "masks", "0") if k in names),
                           names[0])
                arr = node[key]
        super().__init__(arr, where=where, fmt=fmt, axes=axes)
        self.notes.extend(n.replace("AXES", "".join(self._axes).lower()) for n in notes)
        self.labels_expected = no_labels
        if ms is not None:
            self._physical_from_ngff(ms, level, len(arr.shape))

    def _physical_from_ngff(self, ms: dict, level: dict, ndim: int) -> None:
        letters, units = _ngff_axes(ms, ndim)
        scale = _ngff_scale(ms, level, ndim)
        if "X" in letters:
            ix = letters.index("X")
            iy = letters.index("Y") if "Y" in letters else None
            sx = length_to_um(scale[ix], units[ix]) if units[ix] else None
            sy = length_to_um(scale[iy], units[iy]) if iy is not None and units[iy] else None
            if sx is not None:
                _set_pixel(self.physical, sx, sy, f"OME-Zarr multiscales scale ({units[ix]})")
            elif scale[ix] != 1.0:
                self.physical.notes.append(f"OME-Zarr x scale {scale[ix]:g} has no length "
                                           "unit; lengths in pixels")
        if "T" in letters:
            it = letters.index("T")
            secs = time_to_s(scale[it], units[it]) if units[it] else None
            if secs is not None and secs > 0:
                self.physical.frame_interval = secs
                self.physical.frame_interval_from = f"OME-Zarr multiscales scale ({units[it]})"


# ----------------------------------------------------------------------------- one file


#: Fewest pixels a frame has along each side: a border pixel, a cell, a border pixel (a
#: thinner frame has no cell that does not touch its border, hence no interior edge).
MIN_FRAME_SIDE = 3


def check_frame_side(shape, where: str) -> None:
    """Refuse frames (H, W) with fewer than :data:`MIN_FRAME_SIDE` pixels along a side, the
    same way whichever side it is."""
    h, w = (int(v) for v in tuple(shape)[:2])
    if min(h, w) < MIN_FRAME_SIDE:
        raise ValueError(
            f"{where}: frames of {h} x {w} px are too small to segment: a frame needs at least "
            f"{MIN_FRAME_SIDE} px along each side to hold a cell that does not touch its "
            "border")


def check_frame_size(shape, where: str, max_pixels: int | None = MAX_PIXELS) -> None:
    """Refuse frames of more than ``max_pixels`` pixels (H x W), before they are read.

    Parameters
    ----------
    shape : (H, W) or more
        Frame shape in pixels (only the first two numbers count).
    where : str
        Name used in the message.
    max_pixels : int or None
        Largest H x W accepted (None: no limit).
    """
    if max_pixels is None:
        return
    h, w = (int(v) for v in tuple(shape)[:2])
    if h * w > int(max_pixels):
        raise ValueError(
            f"{where}: frames of {h:,} x {w:,} = {h * w:,} pixels, more than max_pixels = "
            f"{int(max_pixels):,} (reading one would take {h * w * 8 / 1e9:.3g} GB or more as "
            "labels); raise max_pixels if the frames really are this large")


def check_max_pixels(max_pixels) -> int | None:
    """``max_pixels`` as a positive int (or None); ValueError otherwise."""
    return defaults.MAX_PIXELS.check(max_pixels, "max_pixels")


def _npz_array(path: Path, max_pixels: int | None) -> np.ndarray:
    """The labels array of a .npz archive, its header checked before it is inflated."""
    with np.load(path, allow_pickle=False) as z:
        keys = list(z.keys())
        if not keys:
            raise ValueError(f"{path}: the .npz archive holds no array")
        key = next((k for k in ("labels", "frames", "masks") if k in keys), keys[0])
        info = z.zip.getinfo(key + ".npy")
        with z.zip.open(info) as fh:
            shape, _, dtype = _npy_header(fh, f"{path}[{key}]")
        claim = math.prod(shape) * dtype.itemsize
        if claim > NPZ_EXPANSION * info.compress_size + 2**20:
            raise ValueError(
                f"{path}: the array {key!r} claims {claim:,} bytes ({shape}, {dtype}) from "
                f"{info.compress_size:,} compressed bytes, more than deflate can hold "
                f"({NPZ_EXPANSION}x): the archive is damaged or forged")
        if len(shape) >= 2:
            check_frame_size(sorted(shape)[-2:], str(path), max_pixels)
        return z[key]


def _check_npy_size(path: Path) -> None:
    """ValueError when a plain .npy header claims more bytes than the file holds."""
    with open(path, "rb") as fh:
        shape, _, dtype = _npy_header(fh, str(path))
        start = fh.tell()
    claim = math.prod(shape) * dtype.itemsize
    held = path.stat().st_size - start
    if claim > held:
        raise ValueError(f"{path}: the .npy header claims {claim:,} bytes ({shape}, {dtype}) but "
                         f"the file holds {held:,}: it is truncated or damaged")


def _image_array(path: Path, max_pixels: int | None) -> np.ndarray:
    """A PNG/JPEG/BMP image, its size checked from the header first."""
    try:
        with Image.open(path) as im:
            w, h = im.size
    except Exception:  # let the reader say what is wrong
        w = h = 0
    check_frame_size((h, w), str(path), max_pixels)
    return np.asarray(skimage.io.imread(path))


def open_file(path: Path, label: str | None = None, max_pixels: int | None = MAX_PIXELS
              ) -> Source:
    """Open one file (or Zarr store) as a :class:`Source`; ValueError names the problem.

    Frames of more than ``max_pixels`` pixels are refused before any pixel is read
    (:func:`check_frame_size`); a Cellpose pickle or a .npz member that claims far more
    memory than its file could hold is refused before it is allocated.
    """
    src = _open_file(path, label, max_pixels)
    try:
        check_frame_size(src.frame_shape, str(path), max_pixels)
    except ValueError:
        src.close()
        raise
    return src


def _open_file(path: Path, label: str | None, max_pixels: int | None) -> Source:

    if not path.exists():
        raise ValueError(f"{path}: no such file or folder")
    if path.is_file() and path.stat().st_size == 0:
        raise ValueError(f"{path}: the file is empty")
    suffix = path.suffix.lower()
    try:
        if is_zarr(path):
            return ZarrSource(path, label=label)
        if suffix in (".tif", ".tiff"):
            src = TiffSource(path)
            if "_cp_masks" in path.name.lower():
                src.format = "cellpose-masks"
            return src
        if suffix == ".npy":
            if io_cellpose.is_seg_npy(path) or _npy_is_object(path):
                masks = io_cellpose.read_seg_npy(path, max_pixels=max_pixels)
                return ArraySource(masks, str(path), "cellpose-seg")
            _check_npy_size(path)
            return ArraySource(np.load(path, mmap_mode="r", allow_pickle=False), str(path),
                               "npy")
        if suffix == ".npz":
            return ArraySource(_npz_array(path, max_pixels), str(path), "npz")
        if suffix in IMAGE_SUFFIXES:
            fmt = "cellpose-masks" if "_cp_masks" in path.name.lower() else "image"
            return ArraySource(_image_array(path, max_pixels), str(path), fmt)
    except ValueError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ValueError(f"{path}: could not be read ({exc})") from exc
    except Exception as exc:  # unreadable: corrupt TIFF, truncated PNG, ...
        raise ValueError(f"{path}: could not be read ({type(exc).__name__}: {exc})") from exc
    raise ValueError(
        f"{path}: unknown file type {suffix!r}; expected one of "
        f"{', '.join(IMAGE_SUFFIXES + ARRAY_SUFFIXES + ('.zarr',))}"
    )


def _npy_is_object(path: Path) -> bool:

    try:
        with open(path, "rb") as fh:
            return bool(_npy_header(fh, str(path))[2].hasobject)
    except ValueError:
        return False


# ----------------------------------------------------------------------------- many files


def _image_header(path: Path):
    """``((H, W), rgb)`` of a PNG/JPEG/BMP from its header (PIL), or None to open it fully."""
    if path.suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp"):
        return None
    try:
        with Image.open(path) as im:
            if im.mode not in ("1", "L", "I", "I;16", "I;16B", "I;16L", "F", "RGB", "RGBA"):
                return None  # palette or other modes: let the reader decide
            w, h = im.size
            return (h, w), len(im.getbands()) in (3, 4)
    except Exception:  # unreadable: the reader reports it when the frame is read
        return None


class FilesSource(Source):
    """The frames of a list of files (a folder of frames), each file opened when read.

    Every file is opened once here to learn its frame count and frame shape (for TIFF,
    ``.npy`` and PNG/JPEG/BMP only the header is read), so that frames of different shapes are reported before
    any work starts. Reading frame ``t`` opens its file, reads the frame and keeps that file
    open for the next read (a folder of stacks is read stack by stack).
    """

    def __init__(self, files: list[Path], where: str, max_pixels: int | None = MAX_PIXELS):
        super().__init__()
        self._max_pixels = max_pixels
        if not files:
            raise ValueError(f"{where}: the list of frame files is empty")
        self.where = where
        self.format = "files"
        self.files = tuple(str(p) for p in files)
        self._paths = list(files)
        counts, shapes, rgbs = [], [], []
        first = None
        for p in files:
            header = _image_header(p) if first is not None else None
            if header is not None:  # a PNG/JPEG/BMP frame: its header is enough
                check_frame_size(header[0], str(p), max_pixels)
                counts.append(1)
                shapes.append(header[0])
                rgbs.append(header[1])
                continue
            src = open_file(p, max_pixels=max_pixels)
            counts.append(src.n_frames)
            shapes.append(src.frame_shape)
            rgbs.append(src.rgb)
            if first is None:
                first = src
                self.dtype = src.dtype
                self.physical = src.physical
                self.notes = list(src.notes)
                self.format = f"files ({src.format})"
            else:
                src.close()
        if len(set(shapes)) > 1 or len(set(rgbs)) > 1:
            ref = shapes[0]
            odd = next(i for i, s in enumerate(shapes) if s != ref or rgbs[i] != rgbs[0])
            raise ValueError(
                f"{where}: frames have different shapes: {Path(self.files[0]).name} is "
                f"{ref[0]}x{ref[1]}{' RGB' if rgbs[0] else ''}, {Path(self.files[odd]).name} "
                f"is {shapes[odd][0]}x{shapes[odd][1]}{' RGB' if rgbs[odd] else ''} "
                f"({len(set(shapes))} different shapes {sorted(set(shapes))[:4]}); a movie "
                "needs one frame shape"
            )
        self.frame_shape = shapes[0]
        self.rgb = rgbs[0]
        self._starts = np.concatenate([[0], np.cumsum(counts)])
        self.n_frames = int(self._starts[-1])
        self._lock = threading.Lock()
        self._open = (0, first)

    def read(self, t: int) -> np.ndarray:
        """Frame ``t`` (0-based) as a 2-D array (H, W), or (H, W, C) for RGB."""
        i = int(np.searchsorted(self._starts, t, side="right") - 1)
        with self._lock:
            idx, src = self._open
            if idx != i or src is None:
                if src is not None:
                    src.close()
                src = open_file(self._paths[i], max_pixels=self._max_pixels)
                self._open = (i, src)
            out = src.read(int(t - self._starts[i]))
        if tuple(out.shape[:2]) != tuple(self.frame_shape):
            raise ValueError(f"{self._paths[i]}: frame of shape {out.shape[:2]}, but the movie's "
                             f"frames are {self.frame_shape[0]}x{self.frame_shape[1]}")
        return out

    def close(self) -> None:
        """Release open files (a closed source reopens on the next read where it can)."""
        with self._lock:
            _, src = self._open
            if src is not None:
                src.close()
            self._open = (0, None)


def open_source(path, label: str | None = None, folder_files=None,
                max_pixels: int | None = MAX_PIXELS) -> Source:
    """Open a path, list of frame files or array-like as a :class:`Source`.

    Parameters
    ----------
    path : path, list of paths or array-like
    label : str, optional
        For an OME-Zarr image with several label images: which one (default: the first).
    folder_files : callable, optional
        ``folder -> list of frame files`` (the folder rules of :mod:`tissuestress.io`).
    max_pixels : int or None
        Largest frame (H x W pixels) of a file accepted (:func:`check_frame_size`); None: no
        limit. In-memory arrays are not checked (they are already allocated).
    """
    if isinstance(path, (list, tuple)):
        files = [Path(p) for p in path]
        if not files:
            raise ValueError("the list of frame files is empty")
        where = f"{files[0].parent}/[{len(files)} files]"
        return FilesSource(files, where, max_pixels)
    if isinstance(path, (str, Path)) or hasattr(path, "__fspath__"):
        p = Path(path)
        if p.is_dir() and not is_zarr(p):
            files = folder_files(p) if folder_files is not None else []
            if not files:
                raise ValueError(f"{p}: the folder holds no image or array files")
            return FilesSource(files, str(p), max_pixels)
        return open_file(p, label=label, max_pixels=max_pixels)
    if hasattr(path, "shape") and hasattr(path, "__getitem__") and hasattr(path, "dtype"):
        return ArraySource(path)
    return ArraySource(np.asarray(path))
