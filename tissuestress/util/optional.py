"""Optional dependencies, loaded when a feature needs them: the one place that imports lazily.

The core package imports everything at module top. Only the dependencies of the extras
(``distributed``: dask.distributed; ``zarr``; ``napari``) are loaded on first use, through
:func:`optional_import`, so that a core install never needs them and says which extra to install
when they are missing.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["optional_import", "EXTRAS"]

#: the extra of pyproject.toml that installs each optional top-level module
EXTRAS = {"dask": "distributed", "distributed": "distributed", "zarr": "zarr",
          "napari": "napari", "magicgui": "napari", "qtpy": "napari"}


def optional_import(module: str, purpose: str) -> ModuleType:
    """Import an optional dependency, or raise a ValueError that names the extra to install.

    Parameters
    ----------
    module : str
        Dotted module name, e.g. ``"dask.distributed"`` or ``"zarr"``.
    purpose : str
        What needs it, in the user's words (``"reading Zarr"``), for the message.

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    ValueError
        When the module is not installed: ``"reading Zarr needs zarr: pip install
        'tissuestress[zarr]'"``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra = EXTRAS.get(module.split(".")[0], module.split(".")[0])
        raise ValueError(f"{purpose} needs {module}: pip install 'tissuestress[{extra}]'") from exc
