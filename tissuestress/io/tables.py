"""Tables given as input: edge tables (docs/data_model.md) and ground-truth stress tables."""

from __future__ import annotations

import csv
import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

log = logging.getLogger("tissuestress")

__all__ = ["EDGE_TABLE_REQUIRED", "STRESS_COLUMNS", "table_columns", "is_edge_table", "check_edge_table", "read_stress"]


#: Columns an edge table must have to be used as input (docs/data_model.md).
EDGE_TABLE_REQUIRED = ("frame", "length", "angle")
#: Columns read from a stress table when present (tension stress, energy stress), in order.
STRESS_COLUMNS = ("sigma_xy", "sigma_e_xy")


def _csv_header(path: Path) -> list[str]:
    """Column names of a CSV file (a UTF-8 byte-order mark and quotes are removed)."""

    with open(path, encoding="utf-8-sig", errors="replace", newline="") as fh:
        row = next(csv.reader(fh, skipinitialspace=True), [])
    return [c.strip() for c in row]


def table_columns(path: str | os.PathLike) -> list[str]:
    """Column names of a Parquet or CSV table without reading its rows."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        return list(pq.read_schema(path).names)
    if path.suffix.lower() == ".csv":
        return _csv_header(path)
    raise ValueError(f"{path}: table files must end in .parquet or .csv")


def is_edge_table(path: str | os.PathLike) -> bool:
    """True when ``path`` is a .parquet/.csv file with the edge-table columns (not a stress
    table): ``frame``, ``length`` and ``angle`` at least."""
    path = Path(path)
    if (path.suffix.lower() not in (".parquet", ".csv") or not path.is_file()
            or path.name.lower().endswith("stress.csv")):
        return False
    try:
        return set(EDGE_TABLE_REQUIRED) <= set(table_columns(path))
    except Exception:  # unreadable: not an edge table (the reader will say why if asked)
        return False


def check_edge_table(table, where: str = "edge table") -> None:
    """Raise a ValueError naming the missing columns when ``table`` is not an edge table, or
    the rows whose ``angle`` (degrees, [0, 180)) or ``length`` (finite, >= 0) cannot be."""
    missing = [c for c in EDGE_TABLE_REQUIRED if c not in table.columns]
    if missing:
        raise ValueError(
            f"{where}: not an edge table: missing column(s) {', '.join(missing)} (an edge "
            f"table needs at least {', '.join(EDGE_TABLE_REQUIRED)}; see docs/data_model.md)")
    if not hasattr(table, "__getitem__") or isinstance(table, str | os.PathLike):
        return  # a table on disk: its columns are checked as they are read
    for col, ok, rule in _RANGES:
        try:
            v = np.asarray(table[col], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: the {col} column is not numeric") from None
        bad = ~np.isnan(v) & ~(np.isfinite(v) & ok(v))
        if bad.any():
            raise ValueError(f"{where}: {int(bad.sum()):,} of {v.size:,} rows have {rule} "
                             f"(e.g. {v[bad][0]:g}; docs/data_model.md)")


#: (column, valid values, what the message says of the others) of :func:`check_edge_table`
_RANGES = (
    ("angle", lambda a: (a >= 0) & (a < 180),
     "an angle outside [0, 180) degrees: orientations are undirected, counter-clockwise "
     "from +x; convert radians, or (-180, 180], first (angle % 180)"),
    ("length", lambda v: v >= 0, "a negative or infinite length"),
)


def read_stress(source):
    """Read a ground-truth stress table: ``frame`` plus the stress columns to correlate.

    Parameters
    ----------
    source : path or pandas.DataFrame
        A CSV/Parquet file or a table with one row per frame: a ``frame`` column (else the
        row order is the frame), and stress columns. ``sigma_xy`` (tension stress) and
        ``sigma_e_xy`` (energy stress) are used when present; without either, every numeric
        column whose name starts with ``sigma`` or ``stress``. A ``gamma`` column (shear
        strain) is kept as the time axis of plots.

    Returns
    -------
    pandas.DataFrame
        Columns ``frame`` (int64), optionally ``gamma``, then the stress columns (float64).

    Raises
    ------
    ValueError
        No stress column, duplicate frames, unreadable file.
    """

    where = "stress table"
    if isinstance(source, pd.DataFrame):
        df = source
    else:
        where = str(source)
        path = Path(source)
        if path.suffix.lower() == ".parquet":
            df = pd.read_parquet(path)
        else:
            df = pd.read_csv(path, encoding="utf-8-sig")
        df.columns = [str(c).strip() for c in df.columns]
    if "frame" not in df.columns:
        df = df.reset_index(drop=True).assign(frame=np.arange(len(df)))
    numeric = [c for c in df.columns if c not in ("frame", "gamma")
               and pd.api.types.is_numeric_dtype(df[c])]
    cols = [c for c in STRESS_COLUMNS if c in numeric]
    if not cols:
        cols = [c for c in numeric if str(c).lower().startswith(("sigma", "stress"))]
    if not cols:
        raise ValueError(f"{where}: no stress column (expected sigma_xy and/or sigma_e_xy, or "
                         "columns named sigma*/stress*)")
    frames = pd.to_numeric(df["frame"], errors="coerce")
    if frames.isna().any() or (frames % 1 != 0).any():
        raise ValueError(f"{where}: the 'frame' column must hold integer frame indices")
    if frames.duplicated().any():
        raise ValueError(f"{where}: duplicate frames {frames[frames.duplicated()].tolist()[:5]}")
    out = pd.DataFrame({"frame": frames.to_numpy(np.int64)})
    if "gamma" in df.columns and pd.api.types.is_numeric_dtype(df["gamma"]):
        out["gamma"] = df["gamma"].to_numpy(np.float64)
    for c in cols:
        out[c] = df[c].to_numpy(np.float64)
    return out
