"""Sample-data contribution: the bundled simulated movie with its ground-truth stress.

The files are ``movie.tif`` (a ``(T, H, W)`` label movie rendered from the tissuestress Voronoi
shear simulator), ``stress.csv`` (one row per frame, the simulator's stress) and
``params.json`` (the simulation's parameters): the repository's ``sample_data/`` folder, which
is installed with the plugin as package data (``napari_tissuestress/sample_data/``, see
pyproject.toml). They are found, in order, in the folder named by the environment variable
``TISSUESTRESS_SAMPLE_DATA``, in the installed package data (a wheel or ``pip install .``),
and in ``sample_data/`` beside the ``plugins/`` folder holding this package (a source checkout
or an editable install).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from tissuestress.io import read_frames

MOVIE = "movie.tif"
STRESS = "stress.csv"
PARAMS = "params.json"

#: the files the sample needs, shipped as package data
FILES = (MOVIE, STRESS, PARAMS)


def sample_folder() -> Path | None:
    """The folder holding ``movie.tif``, or None when no candidate folder has it."""
    candidates = []
    env = os.environ.get("TISSUESTRESS_SAMPLE_DATA")
    if env:
        candidates.append(Path(env))
    here = Path(__file__).resolve().parent
    candidates.append(here / "sample_data")  # package data of an installed plugin
    candidates.append(here.parents[1] / "sample_data")  # source checkout / editable install
    for folder in candidates:
        if (folder / MOVIE).is_file():
            return folder
    return None


def simulated_movie() -> list[tuple]:
    """Layer data of the bundled simulated movie.

    Returns
    -------
    list of (data, kwargs, "labels")
        One Labels layer, ``data`` of shape ``(T, H, W)`` (int32 labels). When
        ``stress.csv`` is present its table (one row per frame) is in
        ``metadata["ground_truth"]`` (a pandas DataFrame) and its path in
        ``metadata["ground_truth_path"]``; the Stress widget correlates C*(t) with its shear
        stress columns and overlays ``sigma_xy`` on the C*(t) plot. With ``params.json``
        (the simulation's parameters, in ``metadata["params"]``) the layer's ``scale`` is
        its ``pixel_size``, so lengths come out in model units (sqrt of the mean cell area).

    Raises
    ------
    FileNotFoundError
        When ``sample_data/movie.tif`` is found nowhere (see the module docstring).
    """

    folder = sample_folder()
    if folder is None:
        raise FileNotFoundError(
            f"tissuestress sample data not found: no {MOVIE} in the plugin's package data "
            "or in sample_data/ of the tissuestress checkout; reinstall tissuestress, or set "
            "TISSUESTRESS_SAMPLE_DATA to the folder holding it"
        )
    movie = read_frames(folder / MOVIE, kind="labels")
    meta = {"source": str(folder / MOVIE)}
    kwargs = {"name": "simulated tissue", "metadata": meta}
    if (folder / PARAMS).is_file():
        params = json.loads((folder / PARAMS).read_text())
        meta["params"] = params
        size = params.get("pixel_size")
        if isinstance(size, (int, float)) and size > 0:  # model units (sqrt(A0)) per pixel
            kwargs["scale"] = (1.0, float(size), float(size))
    if (folder / STRESS).is_file():
        meta["ground_truth"] = pd.read_csv(folder / STRESS)
        meta["ground_truth_path"] = str(folder / STRESS)
    return [(movie, kwargs, "labels")]
