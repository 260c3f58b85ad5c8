"""Atomic writers: files and folders appear whole or not at all, and run records.

Every writer here writes next to its destination under a temporary name and moves the result
into place with :func:`os.replace`, so a crashed or interrupted batch job never leaves a
half-written result that ``--resume`` would mistake for a finished one.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import importlib.metadata as md
import json
import logging
import os
import platform
import re
import secrets
import shutil
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd

log = logging.getLogger("tissuestress")

__all__ = ["atomic_path", "write_table", "read_table", "write_json", "atomic_dir", "clean_partial", "versions"]


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; move it onto ``dest`` only on success.

    Examples
    --------
    >>> with atomic_path("out/table.parquet") as tmp:  # doctest: +SKIP
    ...     df.to_parquet(tmp)
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the permissions a plain open() would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, dest)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_table(df, dest: str | os.PathLike) -> Path:
    """Write a pandas DataFrame atomically as Parquet (``.parquet``) or CSV (``.csv``)."""
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        if dest.suffix == ".parquet":
            df.to_parquet(tmp, index=False)
        elif dest.suffix == ".csv":
            df.to_csv(tmp, index=False)
        else:
            raise ValueError(f"{dest}: table files must end in .parquet or .csv")
    return dest


def read_table(path: str | os.PathLike):
    """Read a table written by :func:`write_table` (Parquet or CSV) as a DataFrame."""

    path = Path(path)
    if path.suffix.lower() == ".parquet":
        return pd.read_parquet(path)
    if path.suffix.lower() == ".csv":  # a UTF-8 byte-order mark and spaced names are undone
        df = pd.read_csv(path, encoding="utf-8-sig", skipinitialspace=True)
        df.columns = [str(c).strip() for c in df.columns]
        return df
    raise ValueError(f"{path}: table files must end in .parquet or .csv")


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def write_json(obj, dest: str | os.PathLike) -> Path:
    """Write a JSON-serialisable object (numpy scalars/arrays allowed) atomically."""
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=_json_default, allow_nan=True) + "\n")
    return dest


#: Hidden siblings made by :func:`atomic_dir`: ``.<name>.partial-<host>-<pid>-<token>`` (being
#: written) and ``.<name>.old-<host>-<pid>-<token>`` (the folder being replaced).
_PARTIAL_RE = re.compile(r"^\.(?P<name>.+)\.(?:partial|old)-(?P<host>[^-]+)-(?P<pid>\d+)-\w+$")


def host_name() -> str:

    return re.sub(r"[^A-Za-z0-9_.]", "_", socket.gethostname()) or "host"


@contextlib.contextmanager
def atomic_dir(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh hidden folder beside ``dest``; on success it *replaces* ``dest`` as a whole.

    Everything written into the yielded folder appears at ``dest`` at once (one
    ``os.rename``), so ``dest`` always holds the complete output of exactly one writer: an
    interrupted writer (exception, Ctrl-C, SIGKILL, a full disk) leaves ``dest`` as it was, and
    two writers racing for the same ``dest`` never mix their files (the last one to finish
    wins). Use it only for folders the program owns (a batch's per-movie result folders).

    Parameters
    ----------
    dest : path
        The folder to create or replace; its parent is created if missing.

    Yields
    ------
    Path
        ``.<name>.partial-<host>-<pid>-<token>`` in the same parent (same filesystem, so the
        final rename is atomic). It is removed if the block raises.

    Raises
    ------
    NotADirectoryError
        ``dest`` exists and is not a folder.

    Notes
    -----
    Replacing a non-empty folder takes two renames (the old one aside, the new one in); a
    process killed between them leaves no ``dest`` (and the old folder under a hidden
    ``.old-`` name), which a resuming batch redoes. Left-over hidden folders of dead processes
    are removed by :func:`clean_partial`. Files are not fsync'ed: the guarantee covers killed
    processes, not power loss.
    """

    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise NotADirectoryError(f"{dest}: exists and is not a folder")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tag = f"{host_name()}-{os.getpid()}-{secrets.token_hex(4)}"
    tmp = dest.parent / f".{dest.name}.partial-{tag}"
    tmp.mkdir()
    try:
        yield tmp
        _swap_in(tmp, dest, dest.parent / f".{dest.name}.old-{tag}")
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _swap_in(tmp: Path, dest: Path, old: Path) -> None:
    """Rename folder ``tmp`` onto ``dest``, moving an existing ``dest`` aside first."""

    for _ in range(100):  # another writer may swap its folder in between our renames
        try:
            os.rename(tmp, dest)  # atomic; succeeds when dest is absent or an empty folder
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
        try:
            os.rename(dest, old)
        except FileNotFoundError:
            continue  # someone else moved it aside: try again
        try:
            os.rename(tmp, dest)
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
        except BaseException:  # Ctrl-C between the two renames: put the old folder back
            if not dest.exists() and old.exists():
                os.rename(old, dest)
            raise
        finally:
            shutil.rmtree(old, ignore_errors=True)
    raise OSError(f"{dest}: could not be replaced (other writers keep replacing it)")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def clean_partial(folder: str | os.PathLike) -> list[Path]:
    """Remove the hidden left-overs of :func:`atomic_dir` writers that died.

    Only entries made on this host by a process that no longer exists are removed (those of
    live writers, and of other hosts sharing the folder, are left alone).

    Parameters
    ----------
    folder : path
        The parent folder of ``atomic_dir`` destinations (e.g. a batch's output folder).

    Returns
    -------
    list of Path
        The entries removed.
    """

    folder = Path(folder)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    host = host_name()
    for p in folder.iterdir():
        m = _PARTIAL_RE.match(p.name)
        if (m and m["host"] == host and int(m["pid"]) != os.getpid()
                and not _pid_alive(int(m["pid"]))):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def versions() -> dict[str, str]:
    """Versions of tissuestress and its main dependencies, for result records."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:  # reading package metadata costs ~10 ms a package

    out = {"python": platform.python_version()}
    for name in ("tissuestress", "numpy", "scipy", "numba", "pandas", "scikit-image"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:  # pragma: no cover
            out[name] = "not installed"
    return out
