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
           "ALLOWED_GLOBALS"]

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


class RestrictedUnpickler(pickle.Unpickler):
    """A :class:`pickle.Unpickler` that imports only :data:`ALLOWED_GLOBALS`.

    Parameters
    ----------
    file : binary file object
        Positioned at the start of the pickle stream.
    where : str
        Name used in error messages (the file path).
    """

    def __init__(self, file, where: str = "pickle"):
        super().__init__(file, encoding="latin1")  # numpy 1 pickles from Python 2
        self._where = where

    def find_class(self, module: str, name: str):
        """Return an allowed numpy/container global; refuse every other (ValueError)."""
        if (module, name) in ALLOWED_GLOBALS:
            if module.startswith("numpy.core.") and _NUMPY2:
                module = "numpy._core." + module[len("numpy.core."):]
            return super().find_class(module, name)
        raise ValueError(
            f"{self._where}: refusing to load this pickle: it asks for {module}.{name}, "
            "which is neither a numpy array nor a plain container. A Cellpose _seg.npy "
            "holds only those, so this file is not one (or it was made to run code when "
            "loaded). Nothing from it was run."
        )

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
            obj = RestrictedUnpickler(fh, where).load()
        except ValueError:
            raise
        except Exception as exc:  # truncated or corrupt stream
            raise ValueError(
                f"{where}: the pickled content is damaged ({type(exc).__name__}: {exc})"
            ) from exc
    if isinstance(obj, np.ndarray) and obj.dtype == object and obj.ndim == 0:
        obj = obj.item()
    return obj


def read_seg_npy(path: str | Path) -> np.ndarray:
    """The ``masks`` of a Cellpose ``*_seg.npy`` file, read without running code from it.

    Parameters
    ----------
    path : path
        A Cellpose ``_seg.npy`` file (a pickled ``dict`` with a ``masks`` entry).

    Returns
    -------
    masks : ndarray, shape (H, W) or (Z, H, W), integer
        Cellpose labels: 0 = no cell, 1, 2, ... = cells.

    Raises
    ------
    ValueError
        The file is not a pickle of a dict holding an integer ``masks`` array (e.g. a plain
        array, a pickle of something else, or a pickle that tries to import code).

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
    masks = obj["masks"]
    if isinstance(masks, list):
        try:
            masks = np.stack([np.asarray(m) for m in masks])
        except ValueError as exc:
            raise ValueError(f"{where}: Cellpose 'masks' is a list of arrays of different "
                             "shapes") from exc
    masks = np.asarray(masks)
    if masks.dtype == object or not (np.issubdtype(masks.dtype, np.integer)
                                     or masks.dtype == bool):
        raise ValueError(f"{where}: Cellpose 'masks' has dtype {masks.dtype}, not integer "
                         "labels")
    if masks.ndim not in (2, 3) or masks.size == 0:
        raise ValueError(f"{where}: Cellpose 'masks' has shape {masks.shape}; expected "
                         "(H, W) or (Z, H, W)")
    return masks
