"""Input and output: movies in any container, result files written atomically, edge files.

This layer owns reading segmentations (TIFF/OME/ImageJ, PNG folders, ``.npy``/``.npz``,
Zarr/OME-Zarr, Cellpose ``*_seg.npy`` without running code) as lazy label movies in physical
units (:mod:`.movies`, :mod:`.formats`, :mod:`.cellpose`; the reading parameters stated once in
:mod:`.defaults`), edge and stress tables given as input (:mod:`.tables`), a long movie's edge
rows kept on disk (:mod:`.edgefile`), the published Bayesian force inference's graph and result
files (:mod:`.bfi`), and the atomic writers and run records (:mod:`.atomic`). It imports only
:mod:`tissuestress.util`; everything above
reads and writes through it.
"""

from __future__ import annotations

from tissuestress.io import atomic, bfi, cellpose, defaults, edgefile, formats, movies, tables
from tissuestress.io.atomic import (
    atomic_dir,
    atomic_path,
    clean_partial,
    read_table,
    versions,
    write_json,
    write_table,
)
from tissuestress.io.movies import (
    KINDS,
    FrameInfo,
    Movie,
    MovieInfo,
    as_label_movie,
    detect_kind,
    frame_files,
    natural_key,
    neighbour_agreement,
    open_movie,
    parse_quantity,
    read_frames,
    skeleton_to_labels,
)
from tissuestress.io.tables import (
    EDGE_TABLE_REQUIRED,
    STRESS_COLUMNS,
    check_edge_table,
    is_edge_table,
    read_stress,
    table_columns,
)

__all__ = [
    "atomic", "bfi", "cellpose", "defaults", "edgefile", "formats", "movies", "tables",
    "atomic_dir", "atomic_path", "clean_partial", "read_table", "versions", "write_json",
    "write_table",
    "KINDS", "FrameInfo", "Movie", "MovieInfo", "as_label_movie", "detect_kind", "frame_files",
    "natural_key", "neighbour_agreement", "open_movie", "parse_quantity", "read_frames",
    "skeleton_to_labels",
    "EDGE_TABLE_REQUIRED", "STRESS_COLUMNS", "check_edge_table", "is_edge_table", "read_stress",
    "table_columns",
]
