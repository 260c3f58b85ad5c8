"""Reading segmented movies, lazily and in physical units.

:func:`open_movie` opens any of the usual containers of a segmentation as a :class:`Movie`, a
lazy sequence of 2-D integer label frames: ``len(movie)``, ``movie.shape == (T, H, W)``,
``movie[t]`` / iteration read and convert ONE frame at a time, so memory does not grow with the
number of frames (formats and what is lazy: :mod:`tissuestress.io.formats`;
``docs/inputs.md``). :func:`read_frames` returns the whole movie as one ``(T, H, W)`` array,
for in-memory use.

* a 2-D label image (TIFF, PNG, Cellpose ``*_cp_masks.png``), a ``T x H x W`` TIFF stack
  (plain, ImageJ or OME-TIFF), a folder of frames (natural sort: ``t_2.tif`` before
  ``t_10.tif``; in a Cellpose folder only the masks are frames), ``.npy`` / ``.npz`` files,
  Cellpose ``*_seg.npy`` (read without running code: :mod:`tissuestress.io.cellpose`), Zarr
  arrays and OME-Zarr label images (``labels/`` groups);
* binary *skeleton* images (white, 1-px junction lines on black, possibly stored as RGB, as
  written by Tissue Analyzer-style tools) are converted to labels: the zero regions are
  labelled (4-connectivity, so 8-connected lines still separate cells), the lines become the
  0-valued boundary and the large outside region that touches the image border is dropped.
  With ``kind="auto"`` the labels/skeleton decision is made on a sample of at most
  :data:`SAMPLE_FRAMES` frames spread over the movie (first and last included).

Units: the pixel size (µm) and the frame interval (s) are taken from the file when it holds
them (ImageJ, OME-TIFF, OME-Zarr metadata) and can be overridden (``pixel_size=``,
``frame_interval=``); :attr:`MovieInfo.units` says what was used and where it came from.

Result files are written by :mod:`tissuestress.io.atomic` (every writer atomic).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from tissuestress.io.cellpose import is_cellpose_side_file
from tissuestress.io.defaults import FRAME_INTERVAL, KIND, PIXEL_SIZE
from tissuestress.io.formats import (
    ARRAY_SUFFIXES,
    IMAGE_SUFFIXES,
    MAX_PIXELS,
    Source,
    check_max_pixels,
    check_quantity,
    open_source,
    parse_quantity,
)

log = logging.getLogger("tissuestress")

__all__ = [
    "Movie",
    "MovieInfo",
    "FrameInfo",
    "open_movie",
    "read_frames",
    "frame_files",
    "skipped_files",
    "as_label_movie",
    "skeleton_to_labels",
    "detect_kind",
    "natural_key",
    "parse_quantity",
]

KINDS = KIND.choices
#: Frames looked at (spread evenly over the movie) to decide labels vs skeleton.
SAMPLE_FRAMES = 5


def natural_key(name: str | os.PathLike) -> list:
    """Sort key that orders embedded integers numerically (``t_2`` before ``t_10``)."""
    parts = re.split(r"(\d+)", Path(name).name)
    return [int(p) if p.isdigit() else p.lower() for p in parts]


# ----------------------------------------------------------------------------- reading


_CP_MASKS = re.compile(r"_cp_masks$", re.IGNORECASE)


def _cellpose_stem(p: Path) -> str | None:
    """The image name a Cellpose output belongs to (None: not a Cellpose label file)."""
    name = p.name
    if name.lower().endswith("_seg.npy"):
        return name[: -len("_seg.npy")]
    if _CP_MASKS.search(p.stem) and p.suffix.lower() in (".png", ".tif", ".tiff"):
        return p.stem[: -len("_cp_masks")]
    return None


def _image_files(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir()
            if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES + ARRAY_SUFFIXES
            and not p.name.startswith(".")]


def _cellpose_masks(files: list[Path]) -> dict[str, Path]:
    """Image name -> its Cellpose label file (``_cp_masks`` preferred to ``_seg.npy``)."""
    by_stem: dict[str, Path] = {}
    for p in sorted(files, key=lambda q: q.suffix.lower() != ".npy"):  # masks override seg
        stem = _cellpose_stem(p)
        if stem is not None:
            by_stem[stem] = p
    return by_stem


def _why_skipped(p: Path, by_stem: dict[str, Path]) -> str | None:
    """Why :func:`frame_files` leaves ``p`` out (None: it is a frame)."""
    stem = _cellpose_stem(p)
    if stem is not None and by_stem.get(stem) != p:
        return f"Cellpose result of {stem}: its {by_stem[stem].name} is read instead"
    if stem is None and p.stem in by_stem:
        return f"the raw image of the Cellpose result {by_stem[p.stem].name}"
    if is_cellpose_side_file(p):
        return "Cellpose outlines or flows, not labels"
    return None


def frame_files(folder: str | os.PathLike) -> list[Path]:
    """The frame files of a folder, in natural order.

    Image and array files (``.tif``, ``.png``, ``.npy``, ...; hidden files skipped). Beside
    Cellpose results (``*_cp_masks.png|tif`` or ``*_seg.npy``) the raw image of each (same
    name without the suffix), its outlines and flows are skipped, and ``_cp_masks`` is
    preferred to ``_seg.npy`` of the same image; every other image file is kept.
    :func:`skipped_files` says what was left out and why.

    Parameters
    ----------
    folder : path

    Returns
    -------
    list of Path
    """
    files = _image_files(Path(folder))
    by_stem = _cellpose_masks(files)
    return sorted((p for p in files if _why_skipped(p, by_stem) is None), key=natural_key)


def skipped_files(folder: str | os.PathLike) -> list[tuple[Path, str]]:
    """The image and array files of a folder that :func:`frame_files` leaves out, and why.

    Returns
    -------
    list of (Path, str)
        In natural order: Cellpose outlines and flows, the raw images beside Cellpose
        results, and ``_seg.npy`` files whose ``_cp_masks`` is read instead.
    """
    files = _image_files(Path(folder))
    by_stem = _cellpose_masks(files)
    out = [(p, _why_skipped(p, by_stem)) for p in sorted(files, key=natural_key)]
    return [(p, why) for p, why in out if why is not None]


def _more_than_two_values(frame: np.ndarray) -> bool:
    """True when a frame holds three or more distinct values (one O(n) pass, no sort)."""
    flat = frame.ravel()
    v0 = flat[0]
    other = flat[flat != v0]
    if other.size == 0:
        return False
    v1 = other[0]
    return bool(np.any(other != v1))


def _rgb_to_binary(arr: np.ndarray, where: str) -> np.ndarray:
    """Collapse a binary RGB(A) image to a boolean mask, or raise if it is not binary."""
    rgb = arr[..., :3]
    if not np.array_equal(rgb[..., 0], rgb[..., 1]) or not np.array_equal(rgb[..., 0], rgb[..., 2]):
        raise ValueError(
            f"{where}: RGB image is not binary (its colour channels differ); tissuestress "
            "reads RGB only as black/white skeleton images. Convert colour label images to "
            "integer labels first. (An array whose last axis has 3 or 4 values is taken for "
            "RGB: if that axis is time, put it first: (T, H, W).)"
        )
    grey = rgb[..., 0]
    values = np.unique(grey)
    if values.size > 2:
        raise ValueError(
            f"{where}: RGB image is not binary ({values.size} grey levels, e.g. "
            f"{values[:5].tolist()}); expected black background and white junction lines"
        )
    return grey > grey.min() if values.size == 2 else np.zeros(grey.shape, bool)


def _check_values(arr: np.ndarray, where: str) -> np.ndarray:
    """Validate pixel values and return an integer (or bool) array."""
    if arr.dtype == bool:
        return arr
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{where}: complex pixel values (dtype {arr.dtype}) are not labels")
    if np.issubdtype(arr.dtype, np.floating):
        if np.isnan(arr).any():
            raise ValueError(f"{where}: the image contains NaN; labels must be finite integers")
        if not np.isfinite(arr).all():
            raise ValueError(f"{where}: the image contains infinite values")
        if not np.all(arr == np.round(arr)):
            raise ValueError(
                f"{where}: float image with non-integer values (dtype {arr.dtype}); this looks "
                "like an intensity image, not a segmentation. Pass integer labels."
            )
        if arr.size and np.abs(arr).max() > 2.0**53:  # would wrap or merge ids in int64
            raise ValueError(
                f"{where}: float label {arr.max():.6g} is beyond 2**53, where floats cannot "
                "hold every integer (neighbouring ids merge, ids near 2**63 overflow); store "
                "the labels as integers")
        arr = arr.astype(np.int64)
    elif not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{where}: unsupported dtype {arr.dtype}; expected integer labels")
    if np.issubdtype(arr.dtype, np.signedinteger) and arr.size and arr.min() < 0:
        raise ValueError(
            f"{where}: negative labels (min {int(arr.min())}); labels must be >= 0 "
            "(0 = background or boundary)"
        )
    return arr

INTENSITY_AGREEMENT = 0.5


def neighbour_agreement(frame: np.ndarray) -> float:
    """Fraction of horizontally or vertically adjacent pixel pairs with equal values.

    Label images are piecewise constant (typically > 0.9: only boundary pairs differ);
    raw microscopy intensities are not (typically < 0.3). Used to refuse intensity images.
    """
    frame = np.asarray(frame)
    same = np.count_nonzero(frame[1:] == frame[:-1]) + np.count_nonzero(
        frame[:, 1:] == frame[:, :-1]
    )
    total = frame[1:].size + frame[:, 1:].size
    return same / total if total else 1.0


def detect_kind(movie) -> tuple[str, str]:
    """Decide whether frames hold labels or binary skeleton images.

    Parameters
    ----------
    movie : ndarray, shape (S, H, W), integer or bool, or a sequence of (H, W) frames
        Validated pixel values of the frames to look at (:func:`open_movie` passes a sample
        of at most :data:`SAMPLE_FRAMES` frames spread over the movie).

    Returns
    -------
    kind : {"labels", "skeleton", "intensity"}
        ``"intensity"`` means the values vary pixel to pixel like a raw microscopy image
        (:func:`neighbour_agreement` below 0.5); :func:`open_movie` refuses it in
        ``"auto"`` mode.
    reason : str
        A sentence saying why.

    Notes
    -----
    A frame is a skeleton when it has exactly two values, the non-zero value covers less than
    half of the pixels, and the zero pixels split into at least two 4-connected regions (lines
    enclosing cells). Anything else with integer values is a label image: a two-valued image
    whose zero part is one connected region is a single cell on background. When any
    sampled frame holds more than two values the movie is a label image.
    """
    frames = [np.asarray(f) for f in movie]
    first = frames[0]
    if first.dtype != bool and any(_more_than_two_values(f) for f in frames):
        n_values = int(np.unique(first).size)
        agree = neighbour_agreement(first)
        if agree < INTENSITY_AGREEMENT:
            return "intensity", (
                f"{n_values}+ distinct values but only {agree:.0%} of neighbouring "
                "pixels share a value (a segmentation has > 80 %): this looks like an "
                "intensity image, not labels"
            )
        return "labels", f"{n_values}+ distinct integer values: a label image"
    fg = [f != 0 for f in frames]
    frac = float(np.mean([m.mean() for m in fg]))
    if frac == 0.0:
        return "labels", "all pixels are zero: an empty label image"
    if frac >= 0.5:
        return "labels", f"two values with {frac:.0%} foreground: a single-label image"

    _, n_regions = ndimage.label(~fg[0])
    if n_regions >= 2:
        return "skeleton", (
            f"binary image, {frac:.1%} line pixels enclosing {n_regions} regions: a skeleton"
        )
    return "labels", "two values and the zero pixels form one region: a single-label image"

def skeleton_to_labels(
    skeleton: np.ndarray, drop_outside: bool = True, outside_factor: float = 5.0
) -> np.ndarray:
    """Convert one binary skeleton frame to a label frame.

    Parameters
    ----------
    skeleton : ndarray, shape (H, W), bool or {0, v}
        True (non-zero) on junction lines, False inside cells.
    drop_outside : bool
        Drop the outside background: zero regions that touch the image border (or the inside
        of a 1-px frame drawn along it) and are larger than ``outside_factor`` times the median
        region area. Cells cut by the image border are kept; they are flagged later by
        :func:`tissuestress.junctions.graph.extract`.
    outside_factor : float
        See ``drop_outside``.

    Returns
    -------
    labels : ndarray, shape (H, W), int32
        Cells numbered 1..n in raster order of their first pixel; lines and outside are 0.
    """

    lines = np.asarray(skeleton) != 0
    if lines.ndim != 2:
        raise ValueError(f"skeleton_to_labels expects one 2-D frame, got shape {lines.shape}")
    labels, n = ndimage.label(~lines)  # 4-connectivity: 8-connected lines separate cells
    labels = labels.astype(np.int32, copy=False)
    if drop_outside and n > 0:
        areas = np.bincount(labels.ravel(), minlength=n + 1)
        # the border ring, or the ring just inside a 1-px frame of line pixels
        ring = _border_ids(labels)
        if lines[0].all() and lines[-1].all() and lines[:, 0].all() and lines[:, -1].all():
            ring = np.union1d(ring, _border_ids(labels[1:-1, 1:-1]))
        ring = ring[ring > 0]
        median = float(np.median(areas[1:])) if n > 0 else 0.0
        big = ring[areas[ring] > outside_factor * median]
        if big.size:  # drop them and renumber the rest 1..n' in the same order
            keep = np.ones(n + 1, dtype=bool)
            keep[0] = False
            keep[big] = False
            new_id = np.where(keep, np.cumsum(keep), 0).astype(np.int32)
            labels = new_id[labels]
    return labels


def _border_ids(labels: np.ndarray) -> np.ndarray:
    return np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))


def _int_dtype(arr: np.ndarray) -> np.ndarray:
    if arr.dtype == bool:
        return arr.astype(np.int32)
    vmax = int(arr.max()) if arr.size else 0
    target = np.int32 if vmax < 2**31 - 1 else np.int64
    if vmax > np.iinfo(np.int64).max:  # pragma: no cover - uint64 beyond int64
        raise ValueError(f"label id {vmax} does not fit in int64")
    return arr.astype(target, copy=False)

# ----------------------------------------------------------------------------- the movie


@dataclass(frozen=True)
class MovieInfo:
    """What :func:`open_movie` read and decided.

    Attributes
    ----------
    source : str
        The path that was read (or ``"array"``).
    kind : str
        ``"labels"`` or ``"skeleton"``: how the pixel values are interpreted.
    reason : str
        One sentence saying why (for ``kind="auto"``) or ``"requested"``.
    shape : tuple of int
        ``(T, H, W)`` of the movie as opened (all frames of the file).
    files : tuple of str
        For a folder or a list, the frame files in the order used.
    format : str
        The container (``"ome-tiff"``, ``"imagej-tiff"``, ``"cellpose-seg"``,
        ``"ome-zarr"``, ... see :mod:`tissuestress.io.formats`).
    dtype : str
        Raw pixel type in the file (``""`` when only known per file).
    pixel_size : float or None
        Side of a pixel in µm as used (None: unknown, lengths in pixels).
    pixel_size_from : str
        Where it came from: the file's metadata (e.g. ``"OME PhysicalSizeX/Y"``),
        ``"given"`` (an argument or ``--pixel-size``), or ``""``.
    frame_interval : float or None
        Time between frames in seconds as used (None: unknown, time in frames).
    frame_interval_from : str
    sampled_frames : tuple of int
        Frames looked at for the ``kind="auto"`` decision.
    notes : tuple of str
        Remarks worth passing on (e.g. a stack axis read as time, a pixel size in the file
        overridden, anisotropic pixels).
    """

    source: str
    kind: str
    reason: str
    shape: tuple[int, ...] = ()
    files: tuple[str, ...] = ()
    format: str = ""
    dtype: str = ""
    pixel_size: float | None = None
    pixel_size_from: str = ""
    frame_interval: float | None = None
    frame_interval_from: str = ""
    sampled_frames: tuple[int, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def length_unit(self) -> str:
        """``"µm"`` when the pixel size is known, else ``"pixel"``."""
        return "µm" if self.pixel_size is not None else "pixel"

    @property
    def time_unit(self) -> str:
        """``"s"`` when the frame interval is known, else ``"frame"``."""
        return "s" if self.frame_interval is not None else "frame"

    @property
    def units(self) -> dict:
        """The calibration used, for ``summary.json``: pixel size (µm per pixel, or 1 pixel),
        frame interval (s, or 1 frame), their units and where each came from."""
        return {
            "pixel_size": self.pixel_size if self.pixel_size is not None else 1.0,
            "length_unit": self.length_unit,
            "pixel_size_from": self.pixel_size_from or "unknown: lengths in pixels",
            "frame_interval": self.frame_interval if self.frame_interval is not None else 1.0,
            "time_unit": self.time_unit,
            "frame_interval_from": self.frame_interval_from or "unknown: time in frames",
        }

    def to_dict(self) -> dict:
        """All fields as a JSON-friendly dictionary, :attr:`units` included."""
        d = asdict(self)
        d["shape"] = list(self.shape)
        d["files"] = list(self.files)
        d["sampled_frames"] = list(self.sampled_frames)
        d["notes"] = list(self.notes)
        d["units"] = self.units
        return d


#: The old name of :class:`MovieInfo` (what :func:`read_frames` returns with ``return_info``).
FrameInfo = MovieInfo


def sample_frames(n: int, k: int = SAMPLE_FRAMES) -> tuple[int, ...]:
    """At most ``k`` frame indices spread evenly over ``0 .. n-1``, first and last included."""
    if n <= 0:
        return ()
    return tuple(int(i) for i in np.unique(np.linspace(0, n - 1, min(n, k)).round()))


def _to_labels(raw: np.ndarray, kind: str, rgb: bool, where: str) -> np.ndarray:
    """One raw frame -> a validated (H, W) int32/int64 label frame."""
    if rgb:
        raw = _rgb_to_binary(raw, where)
    if raw.ndim != 2:
        raise ValueError(f"{where}: a frame of shape {raw.shape} is not a 2-D image")
    arr = _check_values(raw, where)
    if kind == "skeleton":
        if arr.dtype != bool and _more_than_two_values(arr):
            n = int(np.unique(arr).size)
            raise ValueError(
                f"{where}: kind='skeleton' but the image has {n} values; a skeleton is "
                "binary (lines on background)"
            )
        return skeleton_to_labels(arr)
    return np.ascontiguousarray(_int_dtype(arr))


class Movie(Sequence):
    """A segmented movie read lazily: a sequence of 2-D integer label frames.

    Made by :func:`open_movie`. ``movie[i]`` (and iteration) reads, validates and converts
    frame ``i`` only (skeletons become labels); ``movie[a:b]`` is a movie of frames ``a..b-1``
    sharing the open file (chunks of a long movie; :attr:`frame_numbers` keeps the frame
    numbers of the file). Thread-safe for reading; picklable (a worker process reopens the
    file, with the kind and units already decided). Use as a context manager, or
    :meth:`close`, to release the file.

    Attributes
    ----------
    info : MovieInfo
        What was read and decided (kind, format, units, sampled frames, notes).
    """

    def __init__(self, source: Source, info: MovieInfo, frames: range, spec: dict):
        self._source = source
        self.info = info
        self._frames = frames
        self._spec = spec

    # -- sequence
    def __len__(self) -> int:
        return len(self._frames)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return Movie(self._source, self.info, self._frames[i], self._spec)
        if isinstance(i, (int, np.integer)):
            return self.frame(int(i))
        raise TypeError(f"Movie indices are integers or slices, not {type(i).__name__}")

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(len(self)):
            yield self.frame(i)

    def __repr__(self) -> str:
        return (f"Movie({self.info.source!r}, frames {self._frames.start}.."
                f"{self._frames.stop - 1}, {self.shape[1]}x{self.shape[2]}, {self.info.kind}, "
                f"{self.info.format})")

    # -- frames
    def frame(self, i: int) -> np.ndarray:
        """Frame ``i`` of this movie (0-based within it) as an ``(H, W)`` label array.

        Returns
        -------
        ndarray, shape (H, W), int32 (int64 when ids exceed 2**31 - 1)

        Raises
        ------
        IndexError
            ``i`` out of range.
        ValueError
            The frame cannot be read (truncated file) or its values are not labels; the
            message names the file and the frame.
        """
        t = self._frames[i]  # IndexError when out of range
        where = f"{self.info.source} frame {t}"
        return _to_labels(self._source.read(t), self.info.kind, self._source.rgb, where)

    def read(self) -> np.ndarray:
        """All frames of this movie as one ``(T, H, W)`` array (int32, int64 if needed)."""
        out = np.empty(self.shape, np.int32)
        for i in range(len(self)):
            f = self.frame(i)
            if f.dtype != out.dtype and f.dtype.itemsize > out.dtype.itemsize:
                out = out.astype(f.dtype)
            out[i] = f
        return out

    def __array__(self, dtype=None, copy=None):
        arr = self.read()
        return arr if dtype is None else arr.astype(dtype)

    # -- description
    @property
    def shape(self) -> tuple[int, int, int]:
        """``(T, H, W)`` of this movie (T = its number of frames)."""
        return (len(self), *self._source.frame_shape)

    @property
    def frame_numbers(self) -> np.ndarray:
        """The file's frame number of each frame of this movie, shape (T,), int64."""
        return np.arange(self._frames.start, self._frames.stop, self._frames.step,
                         dtype=np.int64)

    @property
    def pixel_size(self) -> float:
        """µm per pixel when known, else 1.0 (lengths in pixels)."""
        return self.info.pixel_size if self.info.pixel_size is not None else 1.0

    @property
    def frame_interval(self) -> float | None:
        """Seconds between frames, or None when unknown."""
        return self.info.frame_interval

    @property
    def times(self) -> np.ndarray | None:
        """Time of each frame in seconds from frame 0, shape (T,), or None when unknown."""
        if self.info.frame_interval is None:
            return None
        return self.frame_numbers * float(self.info.frame_interval)

    # -- resources
    def close(self) -> None:
        """Close the file (a later read reopens it where the format allows)."""
        self._source.close()

    def __enter__(self) -> Movie:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def select(self, frames) -> Movie:
        """The same file with only the frames ``frames`` (a ``range`` or ``slice`` of the
        file's frame indices, not of this view's), read lazily like this one.

        Raises
        ------
        ValueError
            ``frames`` is not a range or slice, or reaches outside the file's frames.
        """
        return Movie(self._source, self.info, _select_range(self.info.shape[0], frames),
                     self._spec)

    def __reduce__(self):
        return (_reopen, (self._spec, self.info.kind, self._frames))


def _reopen(spec: dict, kind: str, frames: range) -> Movie:
    movie = open_movie(**{**spec, "kind": kind})
    return movie.select(frames)


def _check_positive(value, name: str):
    """``pixel_size`` or ``frame_interval`` as a number (a string read with its unit), checked
    by its :mod:`tissuestress.io.defaults` parameter."""
    param = PIXEL_SIZE if name == "pixel_size" else FRAME_INTERVAL
    if isinstance(value, str):
        value = parse_quantity(value, param.quantity)
    value = param.check(value, name)
    if value is None:
        return None
    try:
        return check_quantity(value, param.quantity)
    except ValueError as exc:
        raise ValueError(f"{name} = {value:g}: {exc}") from None


def _given_or_file(given, value, value_from, unit: str, what: str, notes: list):
    """``(value, from)`` of a unit: the given one over the file's (noted when they differ)."""
    if given is None:
        return value, value_from
    if value is not None and abs(value - given) > 1e-9 * given:
        notes.append(f"the file gives {value:g} {unit} {what} ({value_from}); {given:g} {unit} "
                     "was given and is used")
    return given, "given"


def open_movie(
    path,
    kind: str = KIND.default,
    *,
    pixel_size: float | str | None = None,
    frame_interval: float | str | None = None,
    frames: range | slice | None = None,
    label: str | None = None,
    where: str | None = None,
    max_pixels: int | None = MAX_PIXELS,
) -> Movie:
    """Open a segmentation lazily as a :class:`Movie` (frames are read one at a time).

    Parameters
    ----------
    path : path, list of paths, or array-like
        A movie file (TIFF/ImageJ/OME-TIFF stack, ``.npy``, ``.npz``, Cellpose
        ``*_seg.npy`` or ``*_cp_masks.png``, a 2-D image), a folder of frames
        (:func:`frame_files`), a Zarr array or group, an OME-Zarr image (its first
        ``labels/`` image is read) or label image, a list of frame files in order, or an
        in-memory array (numpy, memmap, zarr, dask: any ``shape`` + ``__getitem__``) of shape
        ``(H, W)``, ``(T, H, W)``, ``(H, W, 3|4)`` or ``(T, H, W, 3|4)``.
    kind : {"auto", "labels", "skeleton"}
        ``"labels"``: pixel values are cell ids (0 = background or boundary line).
        ``"skeleton"``: binary junction-line images, converted by :func:`skeleton_to_labels`.
        ``"auto"`` decides from a sample of at most :data:`SAMPLE_FRAMES` frames
        (:func:`detect_kind`) and refuses intensity images.
    pixel_size : float or str, optional
        µm per pixel, overriding the file's (a string may carry a unit: ``"200nm"``).
    frame_interval : float or str, optional
        Seconds between frames, overriding the file's (``"5 min"`` allowed).
    frames : range or slice, optional
        Only these frames of the file (a chunk of a long movie); frame numbers are kept
        (:attr:`Movie.frame_numbers`).
    label : str, optional
        For an OME-Zarr image with several label images, which one (default: the first).
    where : str, optional
        Name used in messages for an in-memory array (default ``"array"``).
    max_pixels : int or None
        Refuse files whose frames have more pixels (H x W) than this, before any is read
        (default :data:`~tissuestress.io.formats.MAX_PIXELS`; None: no limit). Cellpose
        pickles and .npz members that claim far more memory than their file holds are
        refused too.

    Returns
    -------
    Movie

    Raises
    ------
    ValueError
        Missing, empty, truncated or unreadable file; frames of different shapes; a pickle
        that is not a Cellpose file; float images with non-integer values; NaN; negative
        labels; an RGB image that is not binary; more dimensions than a (possibly RGB)
        movie; in ``"auto"`` mode, pixels that look like raw intensities (for an OME-Zarr
        image without ``labels/``, the message says so).

    Examples
    --------
    The repository's sample movie (sample_data/, a rendered simulation), one frame at a time:

    >>> with open_movie("sample_data/movie.tif") as movie:
    ...     print(len(movie), movie.info.kind, movie.info.shape)
    ...     first = next(iter(movie))
    76 labels (76, 220, 220)
    >>> first.shape, int(first.max())
    ((220, 220), 121)
    """
    KIND.check(kind, "kind")
    ps = _check_positive(pixel_size, "pixel_size")
    fi = _check_positive(frame_interval, "frame_interval")
    max_pixels = check_max_pixels(max_pixels)
    spec = {"path": path, "pixel_size": ps, "frame_interval": fi, "label": label,
            "where": where, "max_pixels": max_pixels}
    source = open_source(path, label=label, folder_files=frame_files, max_pixels=max_pixels)
    if where is not None and source.format == "array":
        source.where = where
    name = source.where
    n = source.n_frames
    sample = sample_frames(n) if kind == "auto" else ()
    try:
        if kind == "auto":
            if source.rgb:
                kind, reason = "skeleton", "binary RGB image: a skeleton (junction lines)"
                for t in sample:  # every sampled frame must be binary
                    _rgb_to_binary(source.read(t), f"{name} frame {t}")
            else:
                values = [_check_values(source.read(t), f"{name} frame {t}") for t in sample]
                kind, reason = detect_kind(values)
            if kind == "intensity":
                lead = f"{source.labels_expected}, and its" if source.labels_expected else \
                    f"{name}:"
                raise ValueError(
                    f"{lead} {reason}. Segment it first (e.g. Cellpose, watershed), or pass "
                    "kind='labels' if it really is a label image."
                )
        else:
            reason = "requested"
    except Exception:
        source.close()
        raise
    phys = source.physical
    notes = list(source.notes) + list(phys.notes)
    if source.labels_expected:
        notes.append(f"{source.labels_expected}; its pixels were read as {kind}")
    px, px_from = _given_or_file(ps, phys.pixel_size, phys.pixel_size_from, "µm",
                                 "per pixel", notes)
    dt, dt_from = _given_or_file(fi, phys.frame_interval, phys.frame_interval_from, "s",
                                 "between frames", notes)
    info = MovieInfo(
        source=name, kind=kind, reason=reason, shape=(n, *source.frame_shape),
        files=tuple(source.files), format=source.format,
        dtype="" if source.dtype is None else str(source.dtype),
        pixel_size=px, pixel_size_from=px_from, frame_interval=dt, frame_interval_from=dt_from,
        sampled_frames=tuple(sample), notes=tuple(notes),
    )
    movie = Movie(source, info, range(n), spec)
    log.info("%s: %s frames %s, %s (%s); %s", name, n, source.frame_shape, kind, reason,
             info.units)
    if frames is not None:
        movie = movie.select(frames)
    return movie


def _select_range(n: int, frames) -> range:
    if isinstance(frames, slice):
        return range(n)[frames]
    if isinstance(frames, range):
        if len(frames) and (frames[0] < 0 or frames[-1] >= n):
            raise ValueError(f"frames {frames} out of the movie's 0..{n - 1}")
        return frames
    raise ValueError(f"frames must be a range or a slice, got {type(frames).__name__}")


def as_label_movie(
    arr, kind: str = KIND.default, where: str = "array"
) -> tuple[np.ndarray, MovieInfo]:
    """Validate an in-memory array and return it as a (T, H, W) integer label movie.

    Parameters
    ----------
    arr : array_like
        ``(H, W)``, ``(T, H, W)``, ``(H, W, 3|4)`` or ``(T, H, W, 3|4)``.
    kind : {"auto", "labels", "skeleton"}
        How to interpret pixel values; ``"auto"`` decides with :func:`detect_kind`.
    where : str
        Name used in error messages.

    Returns
    -------
    movie : ndarray, shape (T, H, W), int32 (int64 if ids exceed 2**31)
    info : MovieInfo

    Raises
    ------
    ValueError
        NaN, non-integer floats, negative labels, non-binary RGB, too many dimensions.
    """
    arr = np.asarray(arr)
    if arr.dtype == object:
        raise ValueError(f"{where}: object arrays are not images")
    with open_movie(arr, kind=kind, where=where) as movie:
        return movie.read(), movie.info


def read_frames(
    path, kind: str = KIND.default, return_info: bool = False, **kwargs
) -> np.ndarray | tuple[np.ndarray, MovieInfo]:
    """Read a whole segmentation (file, stack or folder of frames) as a (T, H, W) array.

    The in-memory counterpart of :func:`open_movie` (same inputs, same checks): the movie is
    held in memory as int32, ``T x H x W x 4`` bytes; for long movies iterate over
    :func:`open_movie` instead.

    Parameters
    ----------
    path : str, path-like, list of them, or array-like
        See :func:`open_movie`.
    kind : {"auto", "labels", "skeleton"}
        See :func:`open_movie`.
    return_info : bool
        Also return the :class:`MovieInfo` saying what was read and decided.
    **kwargs
        ``pixel_size``, ``frame_interval``, ``frames``, ``label`` of :func:`open_movie`.

    Returns
    -------
    movie : ndarray, shape (T, H, W), int32 (int64 when ids exceed 2**31 - 1)
        Label ids as stored (not renumbered), except for skeletons, which are numbered 1..n.
    info : MovieInfo, only if ``return_info``

    Raises
    ------
    ValueError
        As :func:`open_movie`, and for any frame that cannot be read.

    Examples
    --------
    >>> movie = read_frames("sample_data/movie.tif")
    >>> movie.shape
    (76, 220, 220)
    """
    with open_movie(path, kind=kind, **kwargs) as m:
        movie, info = m.read(), m.info
    return (movie, info) if return_info else movie
