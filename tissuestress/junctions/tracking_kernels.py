"""numba kernels for :mod:`tissuestress.junctions.tracking` (private; call them through ``tracking``).

Label frames reaching these kernels are *dense*: C-contiguous ``(H, W)`` int32 arrays whose
cells are numbered ``1..n`` (``0`` is background or a boundary line).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def apply_lut(frame, lut):
    """``out[r, c] = lut[frame[r, c]]`` for a dense frame (int32 -> int64)."""
    h, w = frame.shape
    out = np.empty((h, w), dtype=lut.dtype)
    for r in range(h):
        for c in range(w):
            out[r, c] = lut[frame[r, c]]
    return out


@njit(cache=True)
def cell_moments(frame, n):
    """Area, sum of rows, sum of columns and border contact of cells ``1..n``.

    Returns ``(area, sum_r, sum_c, border)``, each of length ``n + 1`` (index 0 unused);
    ``border[k]`` is True when cell k has a pixel on the outermost row or column.
    """
    h, w = frame.shape
    area = np.zeros(n + 1, dtype=np.int64)
    sr = np.zeros(n + 1, dtype=np.float64)
    sc = np.zeros(n + 1, dtype=np.float64)
    border = np.zeros(n + 1, dtype=np.bool_)
    for r in range(h):
        edge_row = r == 0 or r == h - 1
        for c in range(w):
            k = frame[r, c]
            if k > 0:
                area[k] += 1
                sr[k] += r
                sc[k] += c
                if edge_row or c == 0 or c == w - 1:
                    border[k] = True
    return area, sr, sc, border


@njit(cache=True)
def overlap_runs(prev, cur, shift_r, shift_c, active, nb):
    """Pixel overlaps between the cells of ``prev`` moved by per-cell shifts and ``cur``.

    Pixel ``(r, c)`` of previous cell ``a`` (with ``active[a]``) is compared with pixel
    ``(r + shift_r[a], c + shift_c[a])`` of the current frame (pixels moved outside the image
    count for nothing). Consecutive pixels of one row with the same pair are counted as one
    run, so the output is short (about one run per boundary crossing).

    Returns
    -------
    code : (K,) int64
        ``a * (nb + 1) + b`` of each run (both ``> 0``).
    count : (K,) int64
        Pixels in the run.
    """
    h, w = prev.shape
    code = np.empty(h * w, dtype=np.int64)
    count = np.empty(h * w, dtype=np.int64)
    k = 0
    stride = nb + 1
    for r in range(h):
        last = -1
        run = 0
        for c in range(w):
            a = prev[r, c]
            key = -1
            if a > 0 and active[a]:
                rr = r + shift_r[a]
                cc = c + shift_c[a]
                if rr >= 0 and rr < h and cc >= 0 and cc < w:
                    b = cur[rr, cc]
                    if b > 0:
                        key = a * stride + b
            if key != last:
                if last >= 0:
                    code[k] = last
                    count[k] = run
                    k += 1
                last = key
                run = 0
            run += 1
        if last >= 0:
            code[k] = last
            count[k] = run
            k += 1
    return code[:k].copy(), count[:k].copy()


@njit(cache=True)
def inside_counts(frame, shift_r, shift_c, n):
    """Pixels of each cell ``1..n`` that stay inside the image when the cell is moved by its
    shift ``(shift_r[k], shift_c[k])``; returns an (n + 1,) int64 array."""
    h, w = frame.shape
    out = np.zeros(n + 1, dtype=np.int64)
    for r in range(h):
        for c in range(w):
            k = frame[r, c]
            if k > 0:
                rr = r + shift_r[k]
                cc = c + shift_c[k]
                if rr >= 0 and rr < h and cc >= 0 and cc < w:
                    out[k] += 1
    return out
