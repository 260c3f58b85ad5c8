"""Cellpose outputs: ``*_seg.npy`` read without running code from the file.

Cellpose saves its GUI/command-line results as ``<image>_seg.npy``: ``numpy.save`` of a Python
``dict`` (``masks``, ``outlines``, ``flows``, ``filename``, ``chan_choose``, ``ismanual``,
``est_diam``, ...). Such a file is a *pickle*, and ``numpy.load(..., allow_pickle=True)`` would
run whatever code the file asks for. :func:`read_seg_npy` instead reads the ``.npy`` header
with :mod:`numpy.lib.format` and unpickles the payload with a restricted
:class:`pickle.Unpickler` whose ``find_class`` admits only what numpy arrays and scalars are
rebuilt from (``numpy.ndarray``, ``numpy.dtype``, ``numpy._core.multiarray._reconstruct`` and
``scalar``, ``numpy._core.numeric._frombuffer``, under both the numpy 1 ``numpy.core`` and the
numpy 2 ``numpy._core`` names) and a few plain containers (``collections.OrderedDict``, ``set``,
``frozenset``, ``complex``, ``slice``). Dicts, lists, tuples, strings, numbers, ``None`` and
booleans need no global at all. Anything else (``os.system``, ``builtins.eval``, a class from
some package) is refused with a :class:`ValueError` before it is imported, let alone called.

``*_cp_masks.png`` / ``*_cp_masks.tif`` are plain 16-bit label images and are read by the
ordinary image readers; :func:`is_cellpose_side_file` names the other files Cellpose writes
next to them (outlines, flows), which a folder of frames must skip.
"""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import numpy as np

__all__ = ["read_seg_npy", "is_seg_npy", "is_cellpose_side_file", "RestrictedUnpickler",
           "ALLOWED_GLOBALS", "load_npy_object", "pickle_budget", "PICKLE_EXPANSION",
           "PICKLE_SLACK"]

#: (module, name) pairs the restricted unpickler may import: what numpy arrays, dtypes and
#: scalars are rebuilt from, and plain containers. Nothing here can run arbitrary code.
ALLOWED_GLOBALS = frozenset(
    [(mod, name) for mod in ("numpy.core.multiarray", "numpy._core.multiarray")
     for name in ("_reconstruct", "scalar")]
    + [(mod, "_frombuffer") for mod in ("numpy.core.numeric", "numpy._core.numeric")]
    + [("numpy", "ndarray"), ("numpy", "dtype"), ("collections", "OrderedDict")]
    + [("builtins", n) for n in ("set", "frozenset", "complex", "slice", "bytearray")]
    + [("__builtin__", n) for n in ("set", "frozenset", "complex", "slice", "bytearray")]
)

_NUMPY2 = np.lib.NumpyVersion(np.__version__) >= "2.0.0"
_SIDE_FILES = re.compile(r"_(cp_outlines|outlines|flows|cp_output|cellprob|dP)\.[a-z]+$",
                         re.IGNORECASE)


#: A pickle may claim at most this multiple of its file size (plus :data:`PICKLE_SLACK`) in
#: allocations that its bytes do not carry (``bytearray(n)``, ``ndarray(shape)``, an empty
#: array of a given shape): a real Cellpose file stores its arrays' bytes and claims ~0.
PICKLE_EXPANSION = 4
#: Bytes any pickle may claim beyond :data:`PICKLE_EXPANSION` x its size.
PICKLE_SLACK = 2**20


def _nbytes(shape, dtype) -> int:
    """Bytes of an array of ``shape`` and ``dtype`` (ValueError for a malformed claim)."""
    try:
        dims = (int(shape),) if np.ndim(shape) == 0 else tuple(int(v) for v in shape)
        size = int(np.dtype(dtype).itemsize)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"an array of shape {shape!r} and dtype {dtype!r} ({exc})") from None
    if any(v < 0 for v in dims):
        raise ValueError(f"an array of negative shape {dims}")
    n = size
    for v in dims:
        n *= v
    return n


class _Guarded:
    """An allowed global whose calls are charged to the unpickler's allocation budget."""

    def __init__(self, fn, claim, owner):
        self.fn, self.claim, self.owner = fn, claim, owner

    def __call__(self, *args, **kwargs):
        self.owner.charge(self.claim(*args, **kwargs))
        # _reconstruct(ndarray, ...) gets the real class, not its guard
        args = tuple(a.fn if isinstance(a, _Guarded) else a for a in args)
        return self.fn(*args, **kwargs)


def _claim_bytearray(x=0, *a, **k) -> int:
    return int(x) if isinstance(x, int | np.integer) and not isinstance(x, bool) else 0


def _claim_ndarray(shape=(), dtype=float, buffer=None, *a, **k) -> int:
    return _nbytes(shape, dtype) if buffer is None else 0


def _claim_reconstruct(cls=None, shape=(), dtype="b", *a, **k) -> int:
    return _nbytes(shape, dtype)


def _claim_scalar(dtype=None, *a, **k) -> int:
    return _nbytes((), dtype)


class RestrictedUnpickler(pickle.Unpickler):
    """A :class:`pickle.Unpickler` that imports only :data:`ALLOWED_GLOBALS` and allocates
    only what the file can justify.

    Parameters
    ----------
    file : binary file object
        Positioned at the start of the pickle stream.
    where : str
        Name used in error messages (the file path).
    max_bytes : int, optional
        Budget of the allocations the pickle asks for without carrying their bytes
        (``bytearray(n)``, ``numpy.ndarray(shape)``, empty arrays of a shape); a claim beyond
        it raises ValueError before anything is allocated. None: no budget.
    """

    def __init__(self, file, where: str = "pickle", max_bytes: int | None = None):
        super().__init__(file, encoding="latin1")  # numpy 1 pickles from Python 2
        self._where = where
        self.budget = max_bytes
        self.claimed = 0

    def charge(self, n: int) -> None:
        """Add ``n`` bytes to what the pickle claimed; ValueError beyond the budget."""
        self.claimed += int(n)
        if self.budget is not None and self.claimed > self.budget:
            raise ValueError(
                f"{self._where}: refusing to load this pickle: it asks for "
                f"{self.claimed:,} bytes of memory that its own bytes do not hold, more than "
                f"{self.budget:,} ({PICKLE_EXPANSION} x its size): a Cellpose _seg.npy "
                "stores its arrays, so this file is damaged or made to exhaust memory")

    def find_class(self, module: str, name: str):
        """Return an allowed numpy/container global (allocating ones charged to the
        budget); refuse every other (ValueError)."""
        if (module, name) not in ALLOWED_GLOBALS:
            raise ValueError(
                f"{self._where}: refusing to load this pickle: it asks for {module}.{name}, "
                "which is neither a numpy array nor a plain container. A Cellpose _seg.npy "
                "holds only those, so this file is not one (or it was made to run code when "
                "loaded). Nothing from it was run."
            )
        if module.startswith("numpy.core.") and _NUMPY2:
            module = "numpy._core." + module[len("numpy.core."):]
        obj = super().find_class(module, name)
        claim = {"bytearray": _claim_bytearray, "ndarray": _claim_ndarray,
                 "_reconstruct": _claim_reconstruct, "scalar": _claim_scalar}.get(name)
        return obj if claim is None else _Guarded(obj, claim, self)

    def persistent_load(self, pid):  # pragma: no cover - numpy never writes these
        """Refuse persistent ids (numpy never writes them)."""
        raise ValueError(f"{self._where}: refusing a pickle with persistent ids ({pid!r})")


def is_seg_npy(path: str | Path) -> bool:
    """True when the file name ends in ``_seg.npy`` (Cellpose's GUI/CLI result)."""
    return Path(path).name.lower().endswith("_seg.npy")


def is_cellpose_side_file(path: str | Path) -> bool:
    """True for the non-label files Cellpose writes beside its masks (``*_cp_outlines.png``,
    ``*_flows.tif``, ...): a folder of frames skips them."""
    return bool(_SIDE_FILES.search(Path(path).name))


def _npy_header(fh, where: str):
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
    except ValueError as exc:
        raise ValueError(f"{where}: not a .npy file ({exc})") from exc
    if version == (1, 0):
        return fmt.read_array_header_1_0(fh)
    if version == (2, 0):
        return fmt.read_array_header_2_0(fh)
    if version == (3, 0) and hasattr(fmt, "_read_array_header"):
        return fmt._read_array_header(fh, version)
    raise ValueError(f"{where}: unsupported .npy format version {version}")


def pickle_budget(path: str | Path) -> int:
    """The allocation budget of a pickled ``.npy`` file: :data:`PICKLE_EXPANSION` x its size
    plus :data:`PICKLE_SLACK` bytes."""
    return PICKLE_EXPANSION * Path(path).stat().st_size + PICKLE_SLACK


def load_npy_object(path: str | Path):
    """Load a ``.npy`` file whose array holds Python objects, with :class:`RestrictedUnpickler`.

    Parameters
    ----------
    path : path
        A ``.npy`` file.

    Returns
    -------
    object
        The stored object: for a 0-d object array (``numpy.save`` of a dict) the dict
        itself, otherwise the array.

    Raises
    ------
    ValueError
        Not a ``.npy`` file, a plain numeric array (read it with ``numpy.load``), a damaged
        pickle, or a pickle that asks for anything but numpy arrays and plain containers.
    """
    path = Path(path)
    where = str(path)
    with open(path, "rb") as fh:
        _shape, _fortran, dtype = _npy_header(fh, where)
        if not dtype.hasobject:
            raise ValueError(f"{where}: a plain numeric .npy array, not a pickled object")
        try:
            obj = RestrictedUnpickler(fh, where, max_bytes=pickle_budget(path)).load()
        except ValueError:
            raise
        except Exception as exc:  # truncated or corrupt stream (or a MemoryError)
            raise ValueError(
                f"{where}: the pickled content is damaged ({type(exc).__name__}: {exc})"
            ) from exc
    if isinstance(obj, np.ndarray) and obj.dtype == object and obj.ndim == 0:
        obj = obj.item()
    return obj


def read_seg_npy(path: str | Path, max_pixels: int | None = None) -> np.ndarray:
    """The ``masks`` of a Cellpose ``*_seg.npy`` file, read without running code from it.

    The pickle may not ask for more memory than :func:`pickle_budget` allows, and a list of
    masks is stacked only when its arrays fit that budget too.

    Parameters
    ----------
    path : path
        A Cellpose ``_seg.npy`` file (a pickled ``dict`` with a ``masks`` entry).
    max_pixels : int, optional
        Refuse masks of more than this many pixels per plane (H x W).

    Returns
    -------
    masks : ndarray, shape (H, W) or (Z, H, W), integer
        Cellpose labels: 0 = no cell, 1, 2, ... = cells.

    Raises
    ------
    ValueError
        The file is not a pickle of a dict holding an integer ``masks`` array (e.g. a plain
        array, a pickle of something else, or a pickle that tries to import code or to
        allocate far more than the file holds); planes above ``max_pixels``.

    Examples
    --------
    >>> masks = read_seg_npy("img_001_seg.npy")  # doctest: +SKIP
    """
    where = str(path)
    obj = load_npy_object(path)
    if not isinstance(obj, dict):
        raise ValueError(
            f"{where}: not a Cellpose _seg.npy file: it holds a pickled "
            f"{type(obj).__name__}, not a dict with 'masks'"
        )
    if "masks" not in obj:
        keys = ", ".join(sorted(map(str, obj))[:8]) or "none"
        raise ValueError(
            f"{where}: not a Cellpose _seg.npy file: the pickled dict has no 'masks' entry "
            f"(keys: {keys})"
        )
    masks = _stacked(obj["masks"], where, pickle_budget(path))
    if masks.dtype == object or not (np.issubdtype(masks.dtype, np.integer)
                                     or masks.dtype == bool):
        raise ValueError(f"{where}: Cellpose 'masks' has dtype {masks.dtype}, not integer "
                         "labels")
    if masks.ndim not in (2, 3) or masks.size == 0:
        raise ValueError(f"{where}: Cellpose 'masks' has shape {masks.shape}; expected "
                         "(H, W) or (Z, H, W)")
    h, w = masks.shape[-2:]
    if max_pixels is not None and h * w > int(max_pixels):
        raise ValueError(f"{where}: frames of {h:,} x {w:,} = {h * w:,} pixels, more than "
                         f"max_pixels = {int(max_pixels):,}; raise max_pixels if the masks "
                         "really are this large")
    return masks


def _stacked(masks, where: str, budget: int) -> np.ndarray:
    """Cellpose ``masks``: an array, or a list of arrays stacked within ``budget`` bytes
    (a list can name one array many times, and stacking copies it each time)."""
    if isinstance(masks, np.ndarray):
        return masks
    if not isinstance(masks, list | tuple):
        raise ValueError(f"{where}: Cellpose 'masks' is a {type(masks).__name__}, not an "
                         "array")
    if not all(isinstance(m, np.ndarray) for m in masks):
        raise ValueError(f"{where}: Cellpose 'masks' is a list, but not of arrays")
    total = sum(m.nbytes for m in masks)
    if total > budget:
        raise ValueError(f"{where}: Cellpose 'masks' is a list of {len(masks):,} arrays of "
                         f"{total:,} bytes together, more than the file could hold "
                         f"({budget:,}): the file is damaged or made to exhaust memory")
    try:
        return np.stack(masks)
    except ValueError as exc:
        raise ValueError(f"{where}: Cellpose 'masks' is a list of arrays of different "
                         "shapes") from exc
