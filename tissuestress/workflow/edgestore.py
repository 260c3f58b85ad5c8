"""A movie's edge table behind one interface, whether it is in memory or kept on disk.

The pipeline reads an edge table in chunks of whole frames (the inference's arrays, the stress
map's two passes), reads the rows of a few frames (figures), reads it whole (tracking) and
writes it into a result folder. :class:`tissuestress.io.edgefile.EdgeFile` does that for a table
in a Parquet file; :class:`MemoryEdges` does the same for a DataFrame, so every stage has one
code path: :func:`as_edge_store` gives either. Both have ``n_rows``, ``columns``, ``nbytes``,
``on_disk``, ``iter_chunks(columns)``, ``read_frames(frames, columns)``, ``read(columns)`` and
``place(dest)``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import io
from tissuestress.io import edgefile
from tissuestress.io.edgefile import EdgeFile, EdgeWriter, table_nbytes

__all__ = ["MemoryEdges", "as_edge_store", "frame_groups", "with_column"]


def frame_groups(table: pd.DataFrame, rows: int | None = None):
    """``[(start, stop), ...]`` row ranges of whole frames, about ``rows`` rows each
    (default :data:`tissuestress.io.edgefile.ROW_GROUP_ROWS`), for a table longer than 4 of
    them whose ``frame`` column is sorted; else None (the table is used whole).

    Parameters
    ----------
    table : pandas.DataFrame
        An edge table.
    rows : int, optional
        Rows per chunk (a chunk never splits a frame).

    Returns
    -------
    list of (int, int) or None
    """
    rows = int(rows or edgefile.ROW_GROUP_ROWS)
    if len(table) <= 4 * rows or "frame" not in table.columns:
        return None
    try:
        fr = pd.to_numeric(table["frame"]).to_numpy(np.float64)
    except (TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(fr)) and np.all(fr[1:] >= fr[:-1])):
        return None
    starts = np.flatnonzero(np.r_[True, fr[1:] != fr[:-1]])  # first row of each frame
    cuts = np.unique(starts[np.searchsorted(starts, np.arange(0, len(fr), rows),
                                            side="right") - 1])
    bounds = [*cuts.tolist(), len(fr)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


class MemoryEdges:
    """An edge table in memory, read like an :class:`~tissuestress.io.edgefile.EdgeFile`.

    Parameters
    ----------
    table : pandas.DataFrame
        The edge table (docs/data_model.md); kept as is, not copied.

    Attributes
    ----------
    table : pandas.DataFrame
    on_disk : bool
        False (an :class:`~tissuestress.io.edgefile.EdgeFile` is on disk).
    """

    on_disk = False

    def __init__(self, table: pd.DataFrame):
        self.table = table

    def __len__(self) -> int:
        return len(self.table)

    def __repr__(self) -> str:
        return f"MemoryEdges({len(self.table)} rows, {self.nbytes / 1e6:.0f} MB)"

    @property
    def n_rows(self) -> int:
        """Rows of the table."""
        return len(self.table)

    @property
    def columns(self) -> list[str]:
        """Column names."""
        return list(self.table.columns)

    @property
    def nbytes(self) -> int:
        """Memory of the table's columns (bytes)."""
        return table_nbytes(self.table)

    def iter_chunks(self, columns: Sequence[str] | None = None) -> Iterator[pd.DataFrame]:
        """The rows in chunks of whole frames (:func:`frame_groups`; the whole table when it
        is short or its frames are not sorted), without copying; ``columns`` as in
        :meth:`tissuestress.io.edgefile.EdgeFile.iter_chunks` (``frame`` always kept)."""
        t = self.table if columns is None else self.table[list(dict.fromkeys(["frame",
                                                                                *columns]))]
        groups = frame_groups(self.table)
        if groups is None:
            yield t
            return
        for a, b in groups:
            yield t.iloc[a:b]

    def read_frames(self, frames, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The rows of the given frame ids (only ``columns``, if given)."""
        sel = self.table[self.table["frame"].isin(np.atleast_1d(frames))]
        return sel if columns is None else sel[list(columns)]

    def read(self, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The table itself (or a view of ``columns``)."""
        return self.table if columns is None else self.table[list(columns)]

    def place(self, dest) -> Path:
        """Write the table to ``dest`` (Parquet or CSV by suffix) atomically; returns it."""
        return io.write_table(self.table, dest)


def as_edge_store(table) -> MemoryEdges | EdgeFile:
    """``table`` behind the edge-store interface: an
    :class:`~tissuestress.io.edgefile.EdgeFile` or :class:`MemoryEdges` as is, a DataFrame
    wrapped in :class:`MemoryEdges`."""
    if isinstance(table, (MemoryEdges, EdgeFile)):
        return table
    if isinstance(table, pd.DataFrame):
        return MemoryEdges(table)
    raise TypeError(f"an edge table is a DataFrame or an EdgeFile, got {type(table).__name__}")


def with_column(store, name: str, values):
    """``store`` with column ``name`` set to ``values`` (one per row, in the store's order).

    Parameters
    ----------
    store : MemoryEdges or tissuestress.io.edgefile.EdgeFile
        In memory: the column is set in place. On disk: the file is written anew, a chunk of
        whole frames at a time, beside the old one, and the new
        :class:`~tissuestress.io.edgefile.EdgeFile` returned. The old file stays on disk
        (twice the disk for a while) until the last reference to its store goes: its
        folder is removed with it.
    name : str
    values : (n_rows,) array_like

    Returns
    -------
    MemoryEdges or tissuestress.io.edgefile.EdgeFile

    Raises
    ------
    ValueError
        ``values`` does not have one value per row.
    """
    values = np.asarray(values)
    if values.shape != (store.n_rows,):
        raise ValueError(f"column {name!r} needs {store.n_rows} values, one per edge row, "
                         f"got shape {values.shape}")
    if isinstance(store, MemoryEdges):
        store.table[name] = values
        return store
    writer = EdgeWriter(Path(store.path).parent.parent)
    pos = 0
    for chunk in store.iter_chunks():
        chunk = chunk.reset_index(drop=True)
        chunk[name] = values[pos:pos + len(chunk)]
        pos += len(chunk)
        writer.write(chunk)
    return writer.close()
