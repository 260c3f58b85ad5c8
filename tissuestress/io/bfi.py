"""The file formats of the published Bayesian force inference (Ishihara & Sugimura 2012; the
IshiharaLab/BayesianForceInference scripts): its vertex graphs (``VDat_*.txt``) and its
tension/pressure results (``*_TP.txt``), so that one graph can go through both tools.

VDat (as the published loader reads it)
---------------------------------------
Header lines start with ``#`` (``### C_NUM``, ``### E_NUM``, ``### V_NUM`` ... counts).
Then one line per item, ids from 0:

* ``V[i] x y [Ext]``: vertex position (pixels; the published files store y up, i.e. minus the
  image row); ``Ext``: a vertex on the border of the inferred region (no force balance);
* ``E[i] v0 v1 [Ext]``: a junction between two vertices; ``Ext``: it has an ``Ext`` end;
* ``C[i] n : v0 ... v(n-1) [Ext]``: a cell as its loop of n vertices, counter-clockwise (y
  up); an ``Ext`` cell is open, its chain runs from one ``Ext`` vertex to another and has
  ``n - 1`` junctions.

TP
--
``### mu= value`` in the header, then ``id tension - - (x1 y1) (x2 y2)`` per junction and
``- - id pressure`` per cell (after a ``# cell pressure`` line). Tensions have mean 1 over all
junctions, pressures mean 0 over all cells.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tissuestress.io.atomic import atomic_path

__all__ = ["VDat", "TP", "read_vdat", "read_tp", "write_tp", "write_vdat"]

_ITEM = re.compile(r"^([VEC])\[(\d+)\]$")


@dataclass(frozen=True, eq=False)
class VDat:
    """A vertex graph in the published tool's format.

    Attributes
    ----------
    vertices : (V, 2) float64
        Positions as stored (pixels, y up in the published files).
    edges : (E, 2) int64
        End vertices of each junction.
    cells : tuple of (n_c,) int64 arrays
        Vertex loop of each cell (counter-clockwise; open chains for ``Ext`` cells).
    vertex_ext, edge_ext, cell_ext : (V,), (E,), (C,) bool
        The ``Ext`` flags (border of the inferred region).
    title : str
        The first ``# `` header line's last word, if any.
    """

    vertices: np.ndarray
    edges: np.ndarray
    cells: tuple
    vertex_ext: np.ndarray
    edge_ext: np.ndarray
    cell_ext: np.ndarray
    title: str = ""

    @property
    def cell_area(self) -> np.ndarray:
        """(C,) shoelace area of every cell's vertex loop (an open cell closed by its chord),
        as the published loader computes it (squared length units)."""
        out = np.empty(len(self.cells))
        for c, loop in enumerate(self.cells):
            p = self.vertices[loop]
            q = np.roll(p, -1, axis=0)
            out[c] = 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))
        return out


@dataclass(frozen=True, eq=False)
class TP:
    """A tension/pressure result in the published tool's format.

    Attributes
    ----------
    mu : float
        The hyper-parameter (NaN if the file has none).
    tension : (E,) float64
        Per junction, by id.
    pressure : (C,) float64
        Per cell, by id.
    """

    mu: float
    tension: np.ndarray
    pressure: np.ndarray


def _fill(items: dict, what: str, path) -> list:
    n = len(items)
    if n and sorted(items) != list(range(n)):
        missing = sorted(set(range(max(items) + 1)) - set(items))[:5]
        raise ValueError(f"{path}: {what} ids are not 0..{n - 1} (missing e.g. {missing})")
    return [items[i] for i in range(n)]


def read_vdat(path: str | os.PathLike) -> VDat:
    """Read a ``VDat_*.txt`` vertex graph (module docstring).

    Parameters
    ----------
    path : str or path

    Returns
    -------
    VDat

    Raises
    ------
    ValueError
        A line that is not a header, ``V[i]``, ``E[i]`` or ``C[i]`` item, ids that are not
        consecutive, or references to vertices that do not exist, named with the file and
        line.
    """
    V, E, C = {}, {}, {}
    vx, ex, cx = set(), set(), set()
    title = ""
    with open(path) as fh:
        for k, line in enumerate(fh, 1):
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                if s.startswith("# ") and not title:
                    title = s.split()[-1]
                continue
            tok = s.split()
            m = _ITEM.match(tok[0])
            ext = tok[-1] == "Ext"
            try:
                kind, i = m.group(1), int(m.group(2))
                if kind == "V":
                    V[i] = (float(tok[1]), float(tok[2]))
                elif kind == "E":
                    E[i] = (int(tok[1]), int(tok[2]))
                else:
                    n = int(tok[1])
                    C[i] = np.array([int(t) for t in tok[3:3 + n]], dtype=np.int64)
                    if C[i].size != n:
                        raise ValueError
            except (AttributeError, ValueError, IndexError):
                raise ValueError(f"{path}, line {k}: not a VDat item: {s[:60]!r}") from None
            (vx if kind == "V" else ex if kind == "E" else cx).add(i) if ext else None
    v = np.array(_fill(V, "vertex", path), dtype=np.float64).reshape(-1, 2)
    e = np.array(_fill(E, "edge", path), dtype=np.int64).reshape(-1, 2)
    cells = tuple(_fill(C, "cell", path))
    nv = v.shape[0]
    if e.size and (e.min() < 0 or e.max() >= nv):
        raise ValueError(f"{path}: an edge refers to a vertex outside 0..{nv - 1}")
    if any(c.size and (c.min() < 0 or c.max() >= nv) for c in cells):
        raise ValueError(f"{path}: a cell refers to a vertex outside 0..{nv - 1}")

    def flags(ids, n):
        out = np.zeros(n, dtype=bool)
        out[sorted(ids)] = True
        return out

    return VDat(vertices=v, edges=e, cells=cells, vertex_ext=flags(vx, nv),
                edge_ext=flags(ex, e.shape[0]), cell_ext=flags(cx, len(cells)), title=title)


def read_tp(path: str | os.PathLike) -> TP:
    """Read a ``*_TP.txt`` tension/pressure result (module docstring).

    Returns
    -------
    TP

    Raises
    ------
    ValueError
        Unparseable lines or ids that are not consecutive, named with the file and line.
    """
    mu = float("nan")
    T, P = {}, {}
    with open(path) as fh:
        for k, line in enumerate(fh, 1):
            s = line.strip()
            if "mu=" in s and s.startswith("#"):
                mu = float(s.split("mu=")[1].split()[0])
                continue
            if not s or s.startswith("#"):
                continue
            tok = s.split()
            try:
                if tok[0] == "-":
                    P[int(tok[2])] = float(tok[3])
                else:
                    T[int(tok[0])] = float(tok[1])
            except (ValueError, IndexError):
                raise ValueError(f"{path}, line {k}: not a TP line: {s[:60]!r}") from None
    return TP(mu=mu, tension=np.array(_fill(T, "edge", path), dtype=np.float64),
              pressure=np.array(_fill(P, "cell", path), dtype=np.float64))


def write_tp(path: str | os.PathLike, vdat: VDat, tension, pressure, mu: float,
             source: str = "") -> Path:
    """Write tensions and pressures on a VDat graph as a ``*_TP.txt`` file (atomically), in
    the published tool's layout, so that its plotting and analysis scripts read it.

    Parameters
    ----------
    path : str or path
        Destination.
    vdat : VDat
        The graph the values belong to.
    tension : (E,) array_like
        Per junction of ``vdat`` (NaN is written as ``nan``).
    pressure : (C,) array_like
        Per cell of ``vdat``.
    mu : float
        The hyper-parameter.
    source : str
        Name of the graph file for the header line.

    Returns
    -------
    Path
    """
    t = np.asarray(tension, dtype=np.float64)
    p = np.asarray(pressure, dtype=np.float64)
    if t.shape != (vdat.edges.shape[0],) or p.shape != (len(vdat.cells),):
        raise ValueError(f"write_tp: tension must be ({vdat.edges.shape[0]},) and pressure "
                         f"({len(vdat.cells)},) for this graph, got {t.shape} and {p.shape}")
    v = vdat.vertices
    lines = [f"### results saved in {source} ", f"### mu=   {float(mu):e} ",
             "# edge tension : edge_id, inf.tension, - -, (x1 y2), (x2 y2) "]
    for i, (a, b) in enumerate(vdat.edges):
        lines.append(f"{i:3d}   {t[i]:e} - -    ({v[a, 0]:.3f} {v[a, 1]:.3f}) "
                     f"({v[b, 0]:.3f} {v[b, 1]:.3f}) ")
    lines += ["", "# cell pressure : - - cell_id, inf.pressure"]
    lines += [f"- - {i:3d}   {p[i]:e}" for i in range(p.size)]
    dest = Path(path)
    with atomic_path(dest) as tmp:
        tmp.write_text("\n".join(lines) + "\n\n")
    return dest


def write_vdat(path: str | os.PathLike, vdat: VDat) -> Path:
    """Write a VDat graph (atomically) that the published loader reads.

    Returns
    -------
    Path
    """
    nv, ne, nc = vdat.vertices.shape[0], vdat.edges.shape[0], len(vdat.cells)
    lines = [f"### C_NUM {nc}", f"###  IN_CNUM {nc - int(vdat.cell_ext.sum())}",
             f"###  EX_CNUM {int(vdat.cell_ext.sum())}", f"### E_NUM {ne}",
             f"###  IN_E_NUM {ne - int(vdat.edge_ext.sum())}",
             f"###  EX_E_NUM {int(vdat.edge_ext.sum())}", f"### V_NUM {nv}",
             f"###  IN_V_NUM {nv - int(vdat.vertex_ext.sum())}",
             f"###  EX_V_NUM {int(vdat.vertex_ext.sum())}"]
    ext = {True: " Ext", False: ""}
    for i, (x, y) in enumerate(vdat.vertices):
        lines.append(f"V[{i}] {x:f} {y:f}{ext[bool(vdat.vertex_ext[i])]}")
    for i, (a, b) in enumerate(vdat.edges):
        lines.append(f"E[{i}] {a} {b}{ext[bool(vdat.edge_ext[i])]}")
    for i, loop in enumerate(vdat.cells):
        lines.append(f"C[{i}] {loop.size} : {' '.join(map(str, loop))} "
                     f"{ext[bool(vdat.cell_ext[i])]}")
    dest = Path(path)
    with atomic_path(dest) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return dest
