"""Edge tables kept on disk: a movie's edge rows streamed to Parquet, read back by frames.

A long movie's edge table outgrows memory (1,000 frames of 2048² with 8,000 cells: 24 million
rows, about 2.6 GB as a DataFrame). :class:`EdgeWriter` appends each frame's rows to a Parquet
file as they are made (pyarrow ``ParquetWriter``; row groups hold whole frames, at least
:data:`ROW_GROUP_ROWS` rows each), so the pipeline's memory does not grow with the movie;
:class:`EdgeFile` is the finished file: its number of rows, its columns, and readers that
give the rows in chunks of whole frames (:meth:`EdgeFile.iter_chunks`), the rows of chosen
frames (:meth:`EdgeFile.read_frames`) or the whole table (:meth:`EdgeFile.read`, which costs
the whole table in memory).

The file is written into a fresh hidden folder (``.tissuestress-edges.partial-<host>-<pid>-*``
under ``spill_dir``, default the system temporary folder) that is removed when the
:class:`EdgeFile` is garbage-collected, when the program exits, or at once if the run fails;
one left behind by a killed process is removed by :func:`tissuestress.io.clean_partial` of its
folder. :meth:`EdgeFile.place` puts the file at its destination atomically (a hard link when
both are on one file system, else a streamed copy, then one rename), so a result folder never
holds a partial ``edges.parquet``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import weakref
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet
import pyarrow.parquet as pq

from tissuestress.io.atomic import atomic_path, host_name

__all__ = ["EdgeWriter", "EdgeFile", "ROW_GROUP_ROWS", "table_nbytes"]

#: Smallest number of rows per Parquet row group (whole frames are never split).
ROW_GROUP_ROWS = 1 << 16


def table_nbytes(df: pd.DataFrame) -> int:
    """Memory of a DataFrame's columns (bytes; object columns by their pointers only)."""
    return int(df.memory_usage(index=False, deep=False).sum())


class EdgeWriter:
    """Appends per-frame edge tables to one Parquet file, in frame order.

    Parameters
    ----------
    spill_dir : path, optional
        Folder in which the hidden working folder is made (default: the system temporary
        folder). Put it on the file system of the results to make :meth:`EdgeFile.place`
        a hard link instead of a copy.
    """

    def __init__(self, spill_dir=None):


        base = Path(spill_dir) if spill_dir is not None else Path(tempfile.gettempdir())
        base.mkdir(parents=True, exist_ok=True)
        self.dir = Path(tempfile.mkdtemp(
            prefix=f".tissuestress-edges.partial-{host_name()}-{os.getpid()}-", dir=base))
        self.path = self.dir / "edges.parquet"
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self.dir), True)
        self._writer = None
        self._schema = None
        self._buffer: list[pd.DataFrame] = []
        self._buffered = 0
        self.n_rows = 0
        self.nbytes = 0  # memory the rows would take as a DataFrame
        self.columns: list[str] = []

    def write(self, part: pd.DataFrame) -> None:
        """Append the rows of whole frames (frames after those already written)."""
        if not len(part):
            return
        self._buffer.append(part)
        self._buffered += len(part)
        self.n_rows += len(part)
        self.nbytes += table_nbytes(part)
        if self._buffered >= ROW_GROUP_ROWS:
            self._flush()

    def _flush(self) -> None:

        if not self._buffer:
            return
        df = self._buffer[0] if len(self._buffer) == 1 else pd.concat(self._buffer,
                                                                       ignore_index=True)
        self._buffer, self._buffered = [], 0
        if self._writer is None:
            tab = pa.Table.from_pandas(df, preserve_index=False)
            self._schema = tab.schema
            self.columns = list(df.columns)
            self._writer = pq.ParquetWriter(self.path, self._schema)
        else:
            if list(df.columns) != self.columns:
                raise ValueError(f"edge rows with columns {list(df.columns)} cannot follow rows "
                                 f"with columns {self.columns}")
            tab = pa.Table.from_pandas(df, schema=self._schema, preserve_index=False)
        self._writer.write_table(tab, row_group_size=len(df))

    def close(self) -> EdgeFile | None:
        """Finish the file; the :class:`EdgeFile` (owning the working folder), or None (and
        the folder removed) when no row was written."""
        try:
            self._flush()
        except BaseException:
            self.discard()
            raise
        if self._writer is None:
            self.discard()
            return None
        self._writer.close()
        self._writer = None
        self._cleanup.detach()
        return EdgeFile(self.path, owned_dir=self.dir)

    def discard(self) -> None:
        """Drop everything written (a failed run): the working folder is removed."""
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # the file is removed anyway
                pass
            self._writer = None
        self._buffer = []
        self._cleanup()


class EdgeFile:
    """An edge table in a Parquet file, read in chunks of whole frames.

    Parameters
    ----------
    path : path
        A Parquet edge table (docs/data_model.md) whose rows are grouped by frame.
    owned_dir : path, optional
        A working folder holding the file, removed with this object (or at exit).

    Attributes
    ----------
    path : Path
    n_rows : int
    columns : list of str
    nbytes : int
        Memory the whole table takes as a DataFrame (bytes, from the column types).
    on_disk : bool
        True (the in-memory table of the pipeline has the same readers and False).
    """

    on_disk = True

    def __init__(self, path, owned_dir=None):

        self.path = Path(path)
        pf = pq.ParquetFile(self.path)  # the footer, read once: row counts and schema
        meta, schema = pf.metadata, pf.schema_arrow
        self.n_rows = int(meta.num_rows)
        self.n_row_groups = int(meta.num_row_groups)
        self.columns = [c for c in schema.names if not c.startswith("__index_level_")]
        self.nbytes = self.n_rows * sum(_row_bytes(schema.field(c).type) for c in self.columns)
        self._cleanup = (weakref.finalize(self, shutil.rmtree, str(owned_dir), True)
                         if owned_dir is not None else None)

    def __len__(self) -> int:
        return self.n_rows

    def __repr__(self) -> str:
        return (f"EdgeFile({str(self.path)!r}, {self.n_rows} rows, "
                f"{self.nbytes / 1e6:.0f} MB in memory)")

    def iter_chunks(self, columns: Sequence[str] | None = None) -> Iterator[pd.DataFrame]:
        """The rows in file order, in chunks that never split a frame.

        Parameters
        ----------
        columns : sequence of str, optional
            Only these columns (``frame`` is read in any case to keep frames whole).

        Yields
        ------
        DataFrame
            Row groups of the file (the rows of a frame that continues in the next row group
            are held back and yielded with it); indexes are positions in the whole table.
        """

        cols = None if columns is None else list(dict.fromkeys(["frame", *columns]))
        pf = pq.ParquetFile(self.path)
        carry = None
        start = 0
        for i in range(self.n_row_groups):
            df = pf.read_row_group(i, columns=cols).to_pandas()
            if carry is not None:
                df = pd.concat([carry, df], ignore_index=True)
                carry = None
            if not len(df):
                continue
            fr = df["frame"].to_numpy()
            if i + 1 < self.n_row_groups:
                tail = np.flatnonzero(fr != fr[-1])
                cut = int(tail[-1]) + 1 if tail.size else 0
                carry, df = df.iloc[cut:].reset_index(drop=True), df.iloc[:cut]
                if not len(df):
                    continue
            df.index = pd.RangeIndex(start, start + len(df))
            start += len(df)
            yield df
        if carry is not None and len(carry):
            carry.index = pd.RangeIndex(start, start + len(carry))
            yield carry

    def read_frames(self, frames, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The rows of the given frame ids (a new 0-based index), reading the file once."""

        want = [int(f) for f in np.atleast_1d(frames)]
        return pq.read_table(self.path, columns=None if columns is None else list(columns),
                             filters=[("frame", "in", want)]).to_pandas()

    def read(self, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The whole table as a DataFrame (costs :attr:`nbytes` of memory, and more while
        it is decoded)."""
        return pd.read_parquet(self.path, columns=None if columns is None else list(columns))

    def place(self, dest) -> Path:
        """Put the file at ``dest`` atomically: a hard link (same file system) or a streamed
        copy, then one rename; ``dest`` is never left partial. Returns ``dest``."""

        dest = Path(dest)
        if dest.exists() and os.path.samefile(dest, self.path):
            return dest
        with atomic_path(dest) as tmp:
            tmp.unlink()
            try:
                os.link(self.path, tmp)
            except OSError:
                shutil.copyfile(self.path, tmp)
        return dest


def _row_bytes(t) -> int:
    """Bytes per row of an Arrow type in a pandas DataFrame (8 for pointers/objects)."""

    if pa.types.is_boolean(t):
        return 1
    try:
        return max(1, t.bit_width // 8)
    except ValueError:
        return 8
