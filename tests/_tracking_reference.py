"""Reference kernels of the tracking tests: the per-pixel passes the tracker used before it
worked on runs of equal pixels (:mod:`tissuestress.junctions.tracking_kernels`), kept here
as independent computations to compare the faster kernels with."""

from __future__ import annotations

import numpy as np
from numba import njit

from tissuestress.junctions.tracking_kernels import add_run, empty_moments


@njit(cache=True)
def outside_counts(frame, shift_r, shift_c, n, margin):
    """Pixels of each cell ``1..n`` that leave the image when the cell is moved by its shift
    ``(shift_r[k], shift_c[k])``; only pixels within ``margin`` (>= the largest |shift|) of
    the image border can leave, so only those are visited. Returns an (n + 1,) int64 array."""
    h, w = frame.shape
    out = np.zeros(n + 1, dtype=np.int64)
    m = min(margin, max(h, w))
    for r in range(h):
        edge = r < m or r >= h - m
        c = 0
        while c < w:
            if not edge and c == m and w - m > m:
                c = w - m  # skip the interior of the row
                continue
            k = frame[r, c]
            if k > 0:
                rr = r + shift_r[k]
                cc = c + shift_c[k]
                if rr < 0 or rr >= h or cc < 0 or cc >= w:
                    out[k] += 1
            c += 1
    return out


@njit(cache=True)
def overlap_cells(prev, cur, shift_r, shift_c, cells, box, nb):
    """Pixel overlaps of the listed previous ``cells`` moved by their shifts with ``cur``,
    visiting their bounding boxes ``box`` (from ``dense_moments``) only.

    Returns ``(code, count)``: ``a * (nb + 1) + b`` of each run of equal pairs along a row
    (both ``> 0``; a pair may appear in several runs) and the pixels in the run."""
    h, w = prev.shape
    total = 0
    for a in cells:
        total += (box[1, a] - box[0, a] + 1) * (box[3, a] - box[2, a] + 1)
    code = np.empty(max(total, 1), dtype=np.int64)
    count = np.empty(max(total, 1), dtype=np.int64)
    k = 0
    stride = nb + 1
    for a in cells:
        for r in range(box[0, a], box[1, a] + 1):
            last = -1
            run = 0
            rr = r + shift_r[a]
            for c in range(box[2, a], box[3, a] + 1):
                key = -1
                if prev[r, c] == a:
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
def overlap_table(prev, cur, shift_r, shift_c, active, nb, slots):
    """Pixel overlaps of the ``active`` previous cells moved by their shifts with the cells of
    ``cur`` (pixel ``(r, c)`` of ``a`` against ``(r + shift_r[a], c + shift_c[a])``),
    summed per pair in a per-cell table of ``slots``
    entries (a cell overlapping more cells than that loses the ones met later in raster order,
    whatever their overlap).

    Returns ``(a, b, count, outside)``: the pairs and their pixel counts, and per previous
    cell the pixels moved outside the image ((n + 1,) int64).
    """
    h, w = prev.shape
    n = active.size - 1
    tb = np.zeros((n + 1, slots), dtype=np.int64)
    tc = np.zeros((n + 1, slots), dtype=np.int64)
    fill = np.zeros(n + 1, dtype=np.int64)
    outside = np.zeros(n + 1, dtype=np.int64)
    for r in range(h):
        last_a = -1
        last_b = -1
        run = 0
        for c in range(w + 1):
            a = -1
            b = -1
            if c < w:
                a = prev[r, c]
                if a > 0 and active[a]:
                    rr = r + shift_r[a]
                    cc = c + shift_c[a]
                    if rr >= 0 and rr < h and cc >= 0 and cc < w:
                        b = cur[rr, cc]
                    else:
                        outside[a] += 1
                else:
                    a = -1
            if a == last_a and b == last_b:
                run += 1
                continue
            if last_a > 0 and last_b > 0:
                f = fill[last_a]
                s = 0
                while s < f and tb[last_a, s] != last_b:
                    s += 1
                if s < f:
                    tc[last_a, s] += run
                elif f < slots:
                    tb[last_a, f] = last_b
                    tc[last_a, f] = run
                    fill[last_a] = f + 1
            last_a = a
            last_b = b
            run = 1
    m = 0
    for a in range(n + 1):
        m += fill[a]
    oa = np.empty(m, dtype=np.int64)
    ob = np.empty(m, dtype=np.int64)
    oc = np.empty(m, dtype=np.int64)
    k = 0
    for a in range(n + 1):
        for s in range(fill[a]):
            oa[k] = a
            ob[k] = tb[a, s]
            oc[k] = tc[a, s]
            k += 1
    return oa, ob, oc, outside


@njit(cache=True)
def dense_moments(frame, lut, n):
    """One pass over a label frame: the dense frame ``lut[frame]`` (int32, cells ``1..n``)
    and, per dense cell, area, sum of rows, sum of columns, border contact and bounding box
    (area, row and column sums, border contact, bounding boxes). Runs of equal pixels along
    a row are summed first, so the per-cell arrays are touched once per run."""
    h, w = frame.shape
    dense = np.empty((h, w), dtype=np.int32)
    area, sr, sc, border, box = empty_moments(n + 1, h, w)
    for r in range(h):
        edge_row = r == 0 or r == h - 1
        start = 0
        k = lut[frame[r, 0]] if w else 0
        for c in range(w + 1):
            kc = lut[frame[r, c]] if c < w else -1
            if c < w:
                dense[r, c] = kc
            if kc == k:
                continue
            if k > 0:  # flush the run start .. c - 1 of cell k
                add_run(k, r, start, c, w, edge_row, area, sr, sc, border, box)
            k = kc
            start = c
    return dense, area, sr, sc, border, box


@njit(cache=True)
def row_runs(dense):
    """Run-length code of a dense frame: ``(row_ptr, start, value)``; the runs of row ``r``
    are ``row_ptr[r] .. row_ptr[r + 1] - 1``, run ``q`` covers columns ``start[q]`` up to the
    next run's start (or the row's end) with value ``value[q]`` (0 included)."""
    h, w = dense.shape
    row_ptr = np.zeros(h + 1, dtype=np.int64)
    start = np.empty(h * w, dtype=np.int32)
    value = np.empty(h * w, dtype=np.int32)
    nr = 0
    for r in range(h):
        for c in range(w):
            if c == 0 or dense[r, c] != dense[r, c - 1]:
                start[nr] = c
                value[nr] = dense[r, c]
                nr += 1
        row_ptr[r + 1] = nr
    return row_ptr, start[:nr].copy(), value[:nr].copy()
