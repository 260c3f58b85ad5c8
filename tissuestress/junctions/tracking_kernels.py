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
def masked_median(nbr, values, valid):
    """Per row i of ``nbr`` ((m, k) indices into ``values``): the component-wise median of
    ``values[j]`` ((n, 2)) over the ``j = nbr[i, :]`` with ``valid[j]``. Returns ((m, 2)
    medians, (m,) counts); rows without a valid neighbour get 0 and count 0."""
    m, k = nbr.shape
    med = np.zeros((m, 2))
    cnt = np.zeros(m, dtype=np.int64)
    buf = np.empty(k)
    for i in range(m):
        for d in range(2):
            q = 0
            for s in range(k):
                j = nbr[i, s]
                if j >= 0 and valid[j]:
                    x = values[j, d]
                    p = q
                    while p > 0 and buf[p - 1] > x:  # insertion sort
                        buf[p] = buf[p - 1]
                        p -= 1
                    buf[p] = x
                    q += 1
            cnt[i] = q
            if q == 0:
                continue
            med[i, d] = buf[q // 2] if q % 2 == 1 else 0.5 * (buf[q // 2 - 1] + buf[q // 2])
    return med, cnt


@njit(cache=True)
def overlap_cells(prev, cur, shift_r, shift_c, cells, box, nb):
    """Pixel overlaps of the listed previous ``cells`` moved by their shifts with ``cur``,
    visiting their bounding boxes ``box`` (from :func:`dense_moments`) only.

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
    (area, row and column sums, border contact, bounding boxes). Runs of equal pixels along a row are
    summed first, so the per-cell arrays are touched once per run."""
    h, w = frame.shape
    dense = np.empty((h, w), dtype=np.int32)
    area = np.zeros(n + 1, dtype=np.int64)
    sr = np.zeros(n + 1, dtype=np.float64)
    sc = np.zeros(n + 1, dtype=np.float64)
    border = np.zeros(n + 1, dtype=np.bool_)
    box = np.empty((4, n + 1), dtype=np.int64)
    box[0, :] = h
    box[1, :] = -1
    box[2, :] = w
    box[3, :] = -1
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
                m = c - start
                area[k] += m
                sr[k] += r * m
                sc[k] += 0.5 * (start + c - 1) * m
                if edge_row or start == 0 or c == w:
                    border[k] = True
                if r < box[0, k]:
                    box[0, k] = r
                box[1, k] = r
                if start < box[2, k]:
                    box[2, k] = start
                if c - 1 > box[3, k]:
                    box[3, k] = c - 1
            k = kc
            start = c
    return dense, area, sr, sc, border, box


@njit(cache=True)
def label_lut(frame, hi):
    """Dense numbering of the labels present in ``frame`` (values in ``0 .. hi``): returns
    ``(lut, raw)``, ``lut[v]`` the dense label (1..n) of value v (0 for 0 and absent values),
    ``raw`` (n + 1,) int64 the value of each dense label (``raw[0] = 0``)."""
    present = np.zeros(hi + 1, dtype=np.bool_)
    h, w = frame.shape
    for r in range(h):
        last = -1
        for c in range(w):
            v = frame[r, c]
            if v != last:
                present[v] = True
                last = v
    present[0] = False
    lut = np.zeros(hi + 1, dtype=np.int32)
    n = 0
    for v in range(hi + 1):
        if present[v]:
            n += 1
            lut[v] = n
    raw = np.zeros(n + 1, dtype=np.int64)
    for v in range(hi + 1):
        if present[v]:
            raw[lut[v]] = v
    return lut, raw
