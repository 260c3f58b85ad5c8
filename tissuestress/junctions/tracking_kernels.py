"""numba kernels of `tracking` and `t1_rules` (private; call them through ``tracking``).

Label frames reaching these kernels are *dense*: C-contiguous ``(H, W)`` int32 arrays whose
cells are numbered ``1..n`` (``0`` is background or a boundary line).

The per-pixel passes that the run-length kernels replaced (``overlap_table``,
``overlap_cells``, ``outside_counts``, ``dense_moments``, ``row_runs``) live on in
``tests/_tracking_reference.py``, as the tests' independent reference.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The decorator of the helpers that only kernels call: without the wrapper that converts
#: Python arguments (never used), which a first run would otherwise compile too.
_helper = njit(cache=True, no_cpython_wrapper=True)


@_helper
def _ranks(x):
    """(rank of each value of x among its distinct values (0..u-1), u): np.unique's inverse."""
    hi = 0
    for v in x:
        hi = max(hi, v)
    rank = np.empty(hi + 1, dtype=np.int64)
    for v in range(hi + 1):
        rank[v] = -1
    for v in x:
        rank[v] = 0
    u = 0
    for v in range(hi + 1):
        if rank[v] == 0:
            rank[v] = u
            u += 1
    out = np.empty(x.size, dtype=np.int64)
    for k in range(x.size):
        out[k] = rank[x[k]]
    return out, u


@_helper
def _by_two_keys(major, n_major, minor, n_minor):
    """Indices ordering the rows by ``major`` then ``minor`` (ranks below ``n_major``,
    ``n_minor``), equal rows in input order: two stable counting sorts
    (:func:`_stable_pass`, loops only, no library sort to compile)."""
    order = np.empty(major.size, dtype=np.int64)
    for k in range(major.size):
        order[k] = k
    return _stable_pass(_stable_pass(order, minor, n_minor), major, n_major)


@njit(cache=True)
def assignment_csr(a, b, w):
    """CSR arrays ``(data, indices, indptr)`` of the augmented no-link assignment problem of
    the distinct candidate pairs ``(a[k], b[k])`` of weight ``w[k]`` (rows: the distinct
    ``a`` then one per distinct ``b``; columns: the distinct ``b`` then one per distinct
    ``a``; a link costs ``2 - w``, its mirror 1, staying unlinked 1.5; columns sorted in each
    row), and ``(ia, ib, na, nb)``, the ranks of ``a`` and ``b``."""
    m = a.size
    ia, na = _ranks(a)
    ib, nb = _ranks(b)
    order = _by_two_keys(ia, na, ib, nb)  # the pairs are distinct: by row, then column
    mirror = _by_two_keys(ib, nb, ia, na)
    nrow = na + nb
    indptr = np.empty(nrow + 1, dtype=np.int32)
    for i in range(nrow + 1):
        indptr[i] = 0
    for k in range(m):
        indptr[ia[k] + 1] += 1
        indptr[na + ib[k] + 1] += 1
    for i in range(nrow):
        indptr[i + 1] += indptr[i] + 1  # + the unmatched entry of each row
    data = np.empty(indptr[nrow], dtype=np.float64)
    indices = np.empty(indptr[nrow], dtype=np.int32)
    q = 0
    for i in range(na):  # link columns (ascending), then the unmatched column nb + i
        t = indptr[i]
        while q < m and ia[order[q]] == i:
            k = order[q]
            indices[t] = ib[k]
            data[t] = 2.0 - w[k]
            t += 1
            q += 1
        indices[indptr[i + 1] - 1] = nb + i
        data[indptr[i + 1] - 1] = 1.5
    q = 0
    for j in range(nb):  # the unmatched column j first, then the mirrors nb + ia
        row = na + j
        indices[indptr[row]] = j
        data[indptr[row]] = 1.5
        t = indptr[row] + 1
        while q < m and ib[mirror[q]] == j:
            indices[t] = nb + ia[mirror[q]]
            data[t] = 1.0
            t += 1
            q += 1
    return data, indices, indptr, ia, ib, na, nb


@njit(cache=True)
def best_per_pair(a, b, nb, ov, iou):
    """Per distinct pair (``code = a * (nb + 1) + b`` ascending, ``0 <= b <= nb``): the entry
    of largest ``iou`` (the first of equal ones), as ``lexsort((-iou, code))`` and taking each
    code's first. Returns (code, ov, iou) of those entries."""
    code = a * (nb + 1) + b
    na = np.int64(0)  # not the literal 0: _by_two_keys would be compiled for it too
    for v in a:
        na = max(na, v + 1)
    order = _by_two_keys(a, na, b, nb + 1)  # stable by code
    oc = np.empty(code.size, dtype=np.int64)
    oo = np.empty(code.size, dtype=ov.dtype)
    oi = np.empty(code.size, dtype=np.float64)
    k = -1
    for q in range(code.size):
        e = order[q]
        if k < 0 or code[e] != oc[k]:
            k += 1
            oc[k] = code[e]
            oo[k] = ov[e]
            oi[k] = iou[e]
        elif iou[e] > oi[k]:
            oo[k] = ov[e]
            oi[k] = iou[e]
    return oc[:k + 1].copy(), oo[:k + 1].copy(), oi[:k + 1].copy()


@_helper
def _stable_pass(order, key, n_key):
    """``order`` re-ordered stably by ``key[order]`` (values in ``0 .. n_key - 1``): one
    counting sort."""
    cnt = np.empty(n_key + 1, dtype=np.int64)
    for v in range(n_key + 1):
        cnt[v] = 0
    for k in order:
        cnt[key[k] + 1] += 1
    for v in range(n_key):
        cnt[v + 1] += cnt[v]
    out = np.empty(order.size, dtype=np.int64)
    for k in order:
        out[cnt[key[k]]] = k
        cnt[key[k]] += 1
    return out


@njit(cache=True)
def key_then_longest(idx, ci, cj, length):
    """The order of ``np.lexsort((-length, cj, ci, idx))`` (non-negative int keys): by
    ``(idx, ci, cj)``, then longest first (NaN lengths last), equal ones in their input
    order. Three stable counting sorts, then each run of equal keys (a few rows) by
    insertion."""
    hi = np.int64(0)  # not the literal 0: _stable_pass would be compiled for it too
    for x in (idx, ci, cj):
        for v in x:
            hi = max(hi, v + 1)
    order = np.empty(idx.size, dtype=np.int64)
    for q in range(idx.size):
        order[q] = q
    order = _stable_pass(order, cj, hi)
    order = _stable_pass(order, ci, hi)
    order = _stable_pass(order, idx, hi)
    key = np.empty(idx.size, dtype=np.int64)  # equal keys <=> equal rank triples
    for q in range(idx.size):
        k = order[q]
        same = q > 0 and idx[k] == idx[order[q - 1]] and ci[k] == ci[order[q - 1]] \
            and cj[k] == cj[order[q - 1]]
        key[k] = key[order[q - 1]] if same else q
    n = key.size
    s = 0
    while s < n:
        e = s + 1
        while e < n and key[order[e]] == key[order[s]]:
            e += 1
        for i in range(s + 1, e):
            x = order[i]
            lx = length[x]
            j = i
            while j > s:
                ly = length[order[j - 1]]
                # x goes first when longer, or when y's length is NaN and x's is not
                if not np.isnan(lx) and (np.isnan(ly) or lx > ly):
                    order[j] = order[j - 1]
                    j -= 1
                else:
                    break
            order[j] = x
        s = e
    return order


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
def outside_in_boxes(frame, shift_r, shift_c, box, n):
    """``outside_counts`` (of tests/_tracking_reference.py) by visiting only the cells whose
    bounding box (``box``, from :func:`raw_moments`) leaves the image under their shift,
    and only their box: the pixels of each cell ``1..n`` moved outside the image. Returns an
    (n + 1,) int64 array."""
    h, w = frame.shape
    out = np.empty(n + 1, dtype=np.int64)
    for k in range(n + 1):
        out[k] = 0
    for k in range(1, n + 1):
        if box[1, k] < box[0, k]:
            continue
        dr = shift_r[k]
        dc = shift_c[k]
        if box[0, k] + dr >= 0 and box[1, k] + dr < h and box[2, k] + dc >= 0 \
                and box[3, k] + dc < w:
            continue
        m = 0
        for r in range(box[0, k], box[1, k] + 1):
            rr = r + dr
            row_out = rr < 0 or rr >= h
            for c in range(box[2, k], box[3, k] + 1):
                if frame[r, c] == k:
                    cc = c + dc
                    if row_out or cc < 0 or cc >= w:
                        m += 1
        out[k] = m
    return out


@njit(cache=True)
def view_iou(a, b, ov, ina, cur, cur_area, cur_box, shift_r, shift_c):
    """IoU within the common field of view of candidate pairs ``(a[k], b[k])`` with ``ov[k]``
    overlapping pixels: ``ina`` (per previous cell) are its pixels staying in the image under
    its shift; a current cell counts its pixels that stay in the image when moved back by the
    shift of the previous cell it overlaps most (the later candidate on equal overlaps), all
    of them when it overlaps none. Returns (K,) float64."""
    nb = cur_area.size - 1
    best = np.empty(nb + 1, dtype=np.int64)
    best_ov = np.empty(nb + 1, dtype=np.int64)
    for j in range(nb + 1):
        best[j] = 0
        best_ov[j] = -1
    for k in range(a.size):
        if ov[k] >= best_ov[b[k]]:
            best_ov[b[k]] = ov[k]
            best[b[k]] = a[k]
    back_r = np.empty(nb + 1, dtype=np.int64)
    back_c = np.empty(nb + 1, dtype=np.int64)
    back_r[0] = 0
    back_c[0] = 0
    for j in range(1, nb + 1):
        back_r[j] = -shift_r[best[j]]
        back_c[j] = -shift_c[best[j]]
    inb = cur_area - outside_in_boxes(cur, back_r, back_c, cur_box, nb)
    for j in range(nb + 1):
        if best[j] == 0:
            inb[j] = cur_area[j]
    iou = np.empty(a.size, dtype=np.float64)
    for k in range(a.size):
        iou[k] = ov[k] / max(ina[a[k]] + inb[b[k]] - ov[k], 1)
    return iou


@_helper
def extent(x):
    """(min, max) of a non-empty float array, both NaN when any entry is NaN, as
    ``ndarray.min/max`` give them, by a loop: their numba implementations cost 0.4 s to
    compile."""
    lo = hi = x[0]
    for i in range(x.size):
        if np.isnan(x[i]) or np.isnan(lo):
            lo = hi = np.nan
        elif x[i] < lo:
            lo = x[i]
        elif x[i] > hi:
            hi = x[i]
    return lo, hi


@njit(cache=True)
def knn_grid(r, c, k):
    """The ``k`` nearest points of every point (itself first) among the points ``(r, c)``
    ((n,) float arrays each), by exact search over a uniform grid of about one point per
    bin; equal distances are ordered by index. Returns an (n, k) int64 array of point
    indices (``k <= n``), each row by increasing distance."""
    n = r.size
    out = np.empty((n, k), dtype=np.int64)
    if n == 0:
        return out
    r0, r1 = extent(r)
    c0, c1 = extent(c)
    s = np.sqrt(max((r1 - r0) * (c1 - c0), 1.0) / n)
    s = max(s, 1e-9)
    nr = int((r1 - r0) / s) + 1
    nc = int((c1 - c0) / s) + 1
    bins = np.empty(n, dtype=np.int64)
    start = np.empty(nr * nc + 1, dtype=np.int64)
    for b in range(nr * nc + 1):
        start[b] = 0
    for i in range(n):
        b = min(int((r[i] - r0) / s), nr - 1) * nc + min(int((c[i] - c0) / s), nc - 1)
        bins[i] = b
        start[b + 1] += 1
    for b in range(nr * nc):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):  # counting sort: points of a bin in index order
        order[fill[bins[i]]] = i
        fill[bins[i]] += 1
    bd = np.empty(k, dtype=np.float64)
    bj = np.empty(k, dtype=np.int64)
    for i in range(n):
        br = bins[i] // nc
        bc = bins[i] % nc
        m = 0
        ring = 0
        while True:
            for rr in range(max(br - ring, 0), min(br + ring, nr - 1) + 1):
                edge = rr == br - ring or rr == br + ring
                step = 1 if edge else 2 * ring
                cc = bc - ring
                while cc <= bc + ring:
                    if 0 <= cc < nc and step > 0:
                        b = rr * nc + cc
                        for q in range(start[b], start[b + 1]):
                            j = order[q]
                            d = (r[i] - r[j]) ** 2 + (c[i] - c[j]) ** 2
                            if m == k and (d > bd[k - 1] or (d == bd[k - 1] and j > bj[k - 1])):
                                continue
                            p = m if m < k else k - 1
                            while p > 0 and (bd[p - 1] > d or (bd[p - 1] == d and bj[p - 1] > j)):
                                bd[p] = bd[p - 1]
                                bj[p] = bj[p - 1]
                                p -= 1
                            bd[p] = d
                            bj[p] = j
                            if m < k:
                                m += 1
                    cc += step if step > 0 else 1
            # points in rings beyond this one are at least (ring - 1e-6) * s away
            lim = max(ring - 1e-6, 0.0) * s
            if (m == k and bd[k - 1] < lim * lim) or (ring >= nr and ring >= nc):
                break
            ring += 1
        for q in range(k):
            out[i, q] = bj[q]
    return out


@njit(cache=True)
def median_at(knn, cells, where, d, n):
    """Per dense label of ``cells``: the median of its measured neighbours' values, the
    neighbours being the rows ``knn[cells - 1]`` ((n, k) dense labels, from
    :func:`knn_grid` + 1) and the values ``d`` ((m, 2)) measured at the dense labels
    ``where`` only. Returns ((n + 1, 2) medians, zero
    outside ``cells``; (cells.size,) counts of measured neighbours)."""
    values = np.empty((n + 1, 2), dtype=np.float64)
    valid = np.empty(n + 1, dtype=np.bool_)
    out = np.empty((n + 1, 2), dtype=np.float64)
    for j in range(n + 1):
        values[j, 0] = values[j, 1] = out[j, 0] = out[j, 1] = 0.0
        valid[j] = False
    for q in range(where.size):
        values[where[q], 0] = d[q, 0]
        values[where[q], 1] = d[q, 1]
        valid[where[q]] = True
    k = knn.shape[1]
    cnt = np.empty(cells.size, dtype=np.int64)
    buf = np.empty(k, dtype=np.float64)
    for i in range(cells.size):
        row = cells[i] - 1
        for dd in range(2):
            q = 0
            for s in range(k):
                j = knn[row, s]
                if valid[j]:
                    x = values[j, dd]
                    p = q
                    while p > 0 and buf[p - 1] > x:  # insertion sort
                        buf[p] = buf[p - 1]
                        p -= 1
                    buf[p] = x
                    q += 1
            cnt[i] = q
            if q == 0:
                continue
            out[cells[i], dd] = buf[q // 2] if q % 2 == 1 else \
                0.5 * (buf[q // 2 - 1] + buf[q // 2])
    return out, cnt


@njit(cache=True)
def overlap_boxes(prev, cur, shift_r, shift_c, cells, box, nb, slots):
    """Pixel overlaps of the listed previous ``cells`` (ascending) moved by their shifts with
    ``cur``, visiting their bounding boxes ``box`` (from :func:`raw_moments`) only.

    ``slots > 0``: the result of ``overlap_table`` (tests/_tracking_reference.py) with these
    cells active (a cell's pairs in the order its pixels first meet them in raster order, at
    most ``slots``).
    ``slots == 0``: every pair, each cell's sorted by ``b`` (the pairs of
    ``overlap_cells`` summed and sorted by their code). Returns ``(a, b, count,
    outside)``, ``outside`` the pixels of each previous cell moved outside the image
    ((n + 1,) int64, counted for the listed cells only)."""
    h, w = prev.shape
    n = box.shape[1] - 1
    outside = np.zeros(n + 1, dtype=np.int64)
    total = 0
    cap = 1
    for a in cells:
        m = max((box[1, a] - box[0, a] + 1) * (box[3, a] - box[2, a] + 1), 0)
        m = m if slots == 0 else min(m, slots)
        total += m
        cap = max(cap, m)
    oa = np.empty(total, dtype=np.int64)
    ob = np.empty(total, dtype=np.int64)
    oc = np.empty(total, dtype=np.int64)
    lb = np.empty(cap, dtype=np.int64)
    lc = np.empty(cap, dtype=np.int64)
    k = 0
    for a in cells:
        if box[1, a] < box[0, a]:
            continue
        f = 0
        lim = cap if slots == 0 else slots
        out_a = 0
        for r in range(box[0, a], box[1, a] + 1):
            rr = r + shift_r[a]
            row_in = rr >= 0 and rr < h
            last = -1
            run = 0
            for c in range(box[2, a], box[3, a] + 2):
                key = -1
                if c <= box[3, a] and prev[r, c] == a:
                    cc = c + shift_c[a]
                    if row_in and cc >= 0 and cc < w:
                        key = cur[rr, cc]
                        if key == 0:
                            key = -1
                    else:
                        out_a += 1
                if key == last:
                    run += 1
                    continue
                if last > 0:
                    s = 0
                    while s < f and lb[s] != last:
                        s += 1
                    if s < f:
                        lc[s] += run
                    elif f < lim:
                        lb[f] = last
                        lc[f] = run
                        f += 1
                last = key
                run = 1
        outside[a] = out_a
        if slots == 0:
            for i in range(1, f):  # insertion sort by b
                x, y = lb[i], lc[i]
                j = i
                while j > 0 and lb[j - 1] > x:
                    lb[j] = lb[j - 1]
                    lc[j] = lc[j - 1]
                    j -= 1
                lb[j] = x
                lc[j] = y
        for i in range(f):
            oa[k] = a
            ob[k] = lb[i]
            oc[k] = lc[i]
            k += 1
    return oa[:k].copy(), ob[:k].copy(), oc[:k].copy(), outside


@njit(cache=True)
def overlap_runs_table(prev_runs, cur_runs, h, w, shift_r, shift_c, active, nb, slots,
                       sort_b=False):
    """``overlap_table`` (tests/_tracking_reference.py) from the run-length codes
    (:func:`raw_moments`) of the two frames: each run of an active previous cell, moved by its
    shift, is intersected with the runs
    of the current frame's row it lands on, so the work is per run, not per pixel. Same
    result: ``(a, b, count, outside)``, each cell's pairs in the order its pixels first
    meet them in raster order, at most ``slots`` of them; with ``sort_b`` each cell's pairs
    sorted by ``b`` instead."""
    pp, ps, pv = prev_runs
    cp, cs, cv = cur_runs
    n = active.size - 1
    tb = np.empty((n + 1, slots), dtype=np.int64)  # read only below fill[a]
    tc = np.empty((n + 1, slots), dtype=np.int64)
    fill = np.empty(n + 1, dtype=np.int64)
    outside = np.empty(n + 1, dtype=np.int64)
    for a in range(n + 1):
        fill[a] = 0
        outside[a] = 0
    last_rr = -1
    last_j = 0
    for r in range(h):
        for q in range(pp[r], pp[r + 1]):
            a = pv[q]
            if a <= 0 or not active[a]:
                continue
            c0 = ps[q]
            c1 = ps[q + 1] if q + 1 < pp[r + 1] else w
            rr = r + shift_r[a]
            if rr < 0 or rr >= h:
                outside[a] += c1 - c0
                continue
            lo = max(c0 + shift_c[a], 0)
            hi = min(c1 + shift_c[a], w)
            if hi <= lo:
                outside[a] += c1 - c0
                continue
            outside[a] += (c1 - c0) - (hi - lo)
            # the run of row rr holding column lo: forward from the last one found in the
            # same row (runs of one row mostly land on one row, left to right), else by
            # binary search on the starts
            end_row = cp[rr + 1]
            if rr == last_rr and cs[last_j] <= lo:
                i0 = last_j
                while i0 + 1 < end_row and cs[i0 + 1] <= lo:
                    i0 += 1
            else:
                i0 = cp[rr]
                i1 = end_row
                while i1 - i0 > 1:
                    mid = (i0 + i1) >> 1
                    if cs[mid] <= lo:
                        i0 = mid
                    else:
                        i1 = mid
            last_rr = rr
            last_j = i0
            j = i0
            while j < end_row and cs[j] < hi:
                b = cv[j]
                s0 = max(cs[j], lo)
                s1 = min(cs[j + 1] if j + 1 < end_row else w, hi)
                if b > 0 and s1 > s0:
                    run = s1 - s0
                    f = fill[a]
                    s = 0
                    while s < f and tb[a, s] != b:
                        s += 1
                    if s < f:
                        tc[a, s] += run
                    elif f < slots:
                        tb[a, f] = b
                        tc[a, f] = run
                        fill[a] = f + 1
                j += 1
    m = 0
    for a in range(n + 1):
        m += fill[a]
    oa = np.empty(m, dtype=np.int64)
    ob = np.empty(m, dtype=np.int64)
    oc = np.empty(m, dtype=np.int64)
    k = 0
    for a in range(n + 1):
        k0 = k
        for s in range(fill[a]):
            x = tb[a, s]
            y = tc[a, s]
            p = k
            while sort_b and p > k0 and ob[p - 1] > x:  # insertion sort by b
                ob[p] = ob[p - 1]
                oc[p] = oc[p - 1]
                p -= 1
            oa[k] = a
            ob[p] = x
            oc[p] = y
            k += 1
    return oa, ob, oc, outside


@_helper
def empty_moments(m, h, w):
    """Zeroed per-cell moments for labels ``0 .. m - 1`` of an ``(h, w)`` frame: area, row
    and column sums, border contact, and bounding boxes (4, m) set empty (r0 = h, r1 = -1,
    c0 = w, c1 = -1), as :func:`add_run` fills them."""
    area = np.empty(m, dtype=np.int64)
    sr = np.empty(m, dtype=np.float64)
    sc = np.empty(m, dtype=np.float64)
    border = np.empty(m, dtype=np.bool_)
    box = np.empty((4, m), dtype=np.int64)
    for k in range(m):  # element loops: np.zeros and slice fills each compile separately
        area[k] = 0
        sr[k] = sc[k] = 0.0
        border[k] = False
        box[0, k] = h
        box[1, k] = -1
        box[2, k] = w
        box[3, k] = -1
    return area, sr, sc, border, box


@_helper
def add_run(k, r, start, c, w, edge_row, area, sr, sc, border, box):
    """Add the run of pixels ``start .. c - 1`` of row ``r`` (of a frame ``w`` wide) to cell
    ``k``'s area, row and column sums, border contact and bounding box (in place)."""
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


@njit(cache=True)
def raw_moments(frame, hi):
    """:func:`label_lut` and the per-cell moments in one pass over a label frame with values
    in ``0 .. hi``, without writing the dense frame: returns ``(lut, raw, area, sr, sc,
    border, box, runs)``: :func:`label_lut`'s two, then per dense label ``1..n`` the area,
    row and column sums, border contact and bounding box (4, n+1) (:func:`add_run`), and the
    run-length code of the dense frame ``(row_ptr (h+1,), run_start, run_value)``: the runs
    of equal pixels of row ``r`` are ``row_ptr[r]:row_ptr[r + 1]``. The moments are summed
    per run, in raster order."""
    h, w = frame.shape
    area, sr, sc, border, box = empty_moments(hi + 1, h, w)
    row_ptr = np.empty(h + 1, dtype=np.int64)
    row_ptr[0] = 0
    run_start = np.empty(h * w, dtype=np.int32)
    run_value = np.empty(h * w, dtype=np.int32)
    nr = 0
    for r in range(h):
        edge_row = r == 0 or r == h - 1
        start = np.int64(0)  # not the literal 0: add_run would be compiled for it too
        k = frame[r, 0] if w else 0
        for c in range(1, w + 1):
            kc = frame[r, c] if c < w else -1
            if kc == k:
                continue
            run_start[nr] = start
            run_value[nr] = k
            nr += 1
            if k > 0:  # flush the run start .. c - 1 of cell k
                add_run(k, r, start, c, w, edge_row, area, sr, sc, border, box)
            k = kc
            start = c
        row_ptr[r + 1] = nr
    lut = np.empty(hi + 1, dtype=np.int32)
    lut[0] = 0
    n = 0
    for v in range(1, hi + 1):
        lut[v] = 0
        if area[v] > 0:
            n += 1
            lut[v] = n
    raw = np.empty(n + 1, dtype=np.int64)
    a2 = np.empty(n + 1, dtype=np.int64)
    r2 = np.empty(n + 1, dtype=np.float64)
    c2 = np.empty(n + 1, dtype=np.float64)
    b2 = np.empty(n + 1, dtype=np.bool_)
    x2 = np.empty((4, n + 1), dtype=np.int64)
    raw[0] = a2[0] = 0
    r2[0] = c2[0] = 0.0
    b2[0] = False
    x2[0, 0] = h
    x2[1, 0] = -1
    x2[2, 0] = w
    x2[3, 0] = -1
    for v in range(1, hi + 1):
        d = lut[v]
        if d > 0:
            raw[d] = v
            a2[d] = area[v]
            r2[d] = sr[v]
            c2[d] = sc[v]
            b2[d] = border[v]
            for q in range(4):
                x2[q, d] = box[q, v]
    runs_value = np.empty(nr, dtype=np.int32)
    for q in range(nr):
        runs_value[q] = lut[run_value[q]]
    return lut, raw, a2, r2, c2, b2, x2, (row_ptr, run_start[:nr].copy(), runs_value)


@njit(cache=True)
def ids_of_labels(idx, lbl, t_idx, t_lbl, t_id, hi):
    """Track id of each (movie index ``idx[q]``, input label ``lbl[q]``) row, from the rows
    ``(t_idx, t_lbl, t_id)`` of a tracks table (0 when absent), through one lookup table
    over labels ``0 .. hi`` per movie index, filled and cleared per index. Returns (Q,)
    int64."""
    n_idx = 0
    for v in t_idx:
        n_idx = max(n_idx, v + 1)
    for v in idx:
        n_idx = max(n_idx, v + 1)
    # rows of each movie index, for both tables (counting sort)
    tp = np.empty(n_idx + 1, dtype=np.int64)
    qp = np.empty(n_idx + 1, dtype=np.int64)
    for f in range(n_idx + 1):
        tp[f] = qp[f] = 0
    for v in t_idx:
        tp[v + 1] += 1
    for v in idx:
        qp[v + 1] += 1
    for f in range(n_idx):
        tp[f + 1] += tp[f]
        qp[f + 1] += qp[f]
    trow = np.empty(t_idx.size, dtype=np.int64)
    fill = tp[:-1].copy()
    for q in range(t_idx.size):
        trow[fill[t_idx[q]]] = q
        fill[t_idx[q]] += 1
    qrow = np.empty(idx.size, dtype=np.int64)
    fill = qp[:-1].copy()
    for q in range(idx.size):
        qrow[fill[idx[q]]] = q
        fill[idx[q]] += 1
    lut = np.empty(hi + 1, dtype=np.int64)
    for v in range(hi + 1):
        lut[v] = 0
    out = np.empty(idx.size, dtype=np.int64)
    for q in range(idx.size):
        out[q] = 0
    for f in range(n_idx):
        for s in range(tp[f], tp[f + 1]):
            q = trow[s]
            lut[t_lbl[q]] = t_id[q]
        for s in range(qp[f], qp[f + 1]):
            q = qrow[s]
            v = lbl[q]
            if 0 <= v <= hi:
                out[q] = lut[v]
        for s in range(tp[f], tp[f + 1]):
            lut[t_lbl[trow[s]]] = 0
    return out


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


_I1 = "int64[::1]"
_RUNS = "Tuple((int64[::1], int32[::1], int32[::1]))"  # a frame's runs (raw_moments)
#: The kernels :func:`tissuestress.junctions.tracking.track` calls (frame 0 needs the first;
#: frame 1 on, all; :data:`LARGE_FRAME_KERNELS` too on large frames), each with the one
#: signature it calls it with: on a first run of
#: ``tissuestress infer`` they compile in the background process
#: (:func:`tissuestress.util.jit.precompile_in_background`) and ``track`` waits for them.
FOLLOW_KERNELS = (
    (raw_moments, "(int32[:, ::1], int64)"),
    (overlap_runs_table,
     f"({_RUNS}, {_RUNS}, int64, int64, {_I1}, {_I1}, boolean[::1], int64, int64, boolean)"),
    (view_iou,
     f"({_I1}, {_I1}, {_I1}, {_I1}, int32[:, ::1], {_I1}, int64[:, ::1], {_I1}, {_I1})"),
    (best_per_pair, f"({_I1}, {_I1}, int64, {_I1}, float64[::1])"),
    (assignment_csr, f"({_I1}, {_I1}, float64[::1])"),
)
#: The kernels :func:`tissuestress.junctions.tracking.track` calls on frames of at least
#: ``tracking.KERNEL_MIN_CELLS`` cells only (numpy's path below), with their signatures.
LARGE_FRAME_KERNELS = (
    (knn_grid, "(float64[::1], float64[::1], int64)"),
    (median_at, f"(int64[:, ::1], {_I1}, {_I1}, float64[:, ::1], int64)"),
)
_R1 = "Array(int64, 1, 'C', readonly=True)"  # a column of a tracks or edge table
#: The kernels that turn a tracks table and the edge tables into contact histories
#: (:func:`tissuestress.junctions.tracking.neighbour_pairs`, before the T1 rules), with the
#: one signature each is called with (``neighbour_pairs`` passes read-only columns).
EVENT_KERNELS = (
    (ids_of_labels, f"({_R1}, {_R1}, {_R1}, {_R1}, {_R1}, int64)"),
    (key_then_longest, f"({_I1}, {_I1}, {_I1}, float64[::1])"),
)


# ----------------------------------------------------------------------------- T1 rules
#
# Contact histories (:class:`tissuestress.junctions.t1_rules.ContactFrames`) flattened: the
# sorted pair codes ``min * K + max`` of movie index ``u`` are ``codes[ptr[u]:ptr[u + 1]]``,
# the sorted ids present at ``u`` are ``ids[iptr[u]:iptr[u + 1]]``; ``first[x]`` is the first
# index of id ``x``, ``split[x]`` the first index of a daughter of ``x`` (int64 max when
# none), and the daughters of ``x`` are ``cidx[cptr[x]:cptr[x + 1]]``. A cell of index
# ``ref`` stands for itself and every descendant born after ``ref`` (its *lineage at ref*).

#: most cells a lineage may hold (as the 64 generations of ``ContactFrames.ancestor``)
LINEAGE_CAP = 64


@_helper
def lower_bound(arr, lo, hi, x):
    """First index ``p`` in ``lo .. hi`` with ``arr[p] >= x`` in the sorted slice
    ``arr[lo:hi]`` (``hi`` when none; binary search)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if arr[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@_helper
def in_sorted(arr, lo, hi, x):
    """Whether ``x`` is in the sorted slice ``arr[lo:hi]`` (binary search)."""
    p = lower_bound(arr, lo, hi, x)
    return p < hi and arr[p] == x


@_helper
def lineage(a, ref, first, cptr, cidx, out):
    """Fill ``out`` with ``a`` and its descendants born after ``ref`` (breadth first);
    returns how many (at most ``out.size``)."""
    out[0] = a
    n = 1
    i = 0
    while i < n:
        x = out[i]
        i += 1
        for p in range(cptr[x], cptr[x + 1]):
            c = cidx[p]
            if first[c] > ref and n < out.size:
                out[n] = c
                n += 1
    return n


@njit(cache=True)
def pair_index(codes, lo, hi, lens, a, b, ref, first, cptr, cidx, K, bufa, bufb):
    """Row (in ``codes``) of the contact of cells ``a != b`` (ids of ``ref``) among the sorted
    pair codes ``codes[lo:hi]``: the pair itself when there, else the longest (``lens``;
    ties: the smaller code) of the pairs between their lineages at ``ref``; -1 when none."""
    x, y = min(a, b), max(a, b)
    p = lower_bound(codes, lo, hi, x * K + y)
    if p < hi and codes[p] == x * K + y:
        return p
    if cptr[a + 1] == cptr[a] and cptr[b + 1] == cptr[b]:
        return -1
    na = lineage(a, ref, first, cptr, cidx, bufa)
    nb = lineage(b, ref, first, cptr, cidx, bufb)
    best = -1
    for s in range(na):
        for t in range(nb):
            if s == 0 and t == 0:
                continue
            da, db = bufa[s], bufb[t]
            c = min(da, db) * K + max(da, db)
            p = lower_bound(codes, lo, hi, c)
            if p < hi and codes[p] == c:
                if best < 0 or lens[p] > lens[best] or (lens[p] == lens[best]
                                                        and codes[p] < codes[best]):
                    best = p
    return best


@njit(cache=True)
def touch(codes, lo, hi, a, b, ref, first, cptr, cidx, K, bufa, bufb):
    """Whether cells ``a != b`` (ids of ``ref``) touch, through their lineages at ``ref``,
    in the sorted pair codes ``codes[lo:hi]``."""
    x, y = min(a, b), max(a, b)
    if in_sorted(codes, lo, hi, x * K + y):
        return True
    if cptr[a + 1] == cptr[a] and cptr[b + 1] == cptr[b]:
        return False
    na = lineage(a, ref, first, cptr, cidx, bufa)
    nb = lineage(b, ref, first, cptr, cidx, bufb)
    for s in range(na):
        for t in range(nb):
            if s == 0 and t == 0:
                continue
            da, db = bufa[s], bufb[t]
            if in_sorted(codes, lo, hi, min(da, db) * K + max(da, db)):
                return True
    return False


@njit(cache=True)
def present(ids, iptr, v, ref, x, split):
    """Whether the lineage of cell ``x`` (an id of ``ref``) is present at index ``v``: ``x``
    itself, or ``x`` divided in ``(ref, v]``."""
    return in_sorted(ids, iptr[v], iptr[v + 1], x) or (split[x] > ref and split[x] <= v)


@_helper
def ancestor_at(x, ref, first, parent):
    """The ancestor of id ``x`` alive at index ``ref`` (``x`` itself when born by then;
    0 when it has none)."""
    for _ in range(LINEAGE_CAP):
        if x <= 0 or first[x] <= ref:
            return x
        x = parent[x]
    return x


@njit(cache=True)
def was_settled(lost, ref, persist, codes, ptr, ids, iptr, first, parent, K):
    """Which contact codes ``lost`` (ids of ``ref``, present at ``ref``) had held for the
    ``persist`` frames up to ``ref``, or since their history starts (movie start, a cell's
    first frame: its ancestor at ``w`` missing, the same or absent)."""
    out = np.empty(lost.size, np.bool_)
    for r in range(lost.size):
        out[r] = True
        a, b = lost[r] // K, lost[r] % K
        for w in range(ref - 1, max(-1, ref - persist), -1):
            i = ancestor_at(a, w, first, parent)
            j = ancestor_at(b, w, first, parent)
            if i == 0 or j == 0 or i == j or not in_sorted(ids, iptr[w], iptr[w + 1], i) \
                    or not in_sorted(ids, iptr[w], iptr[w + 1], j):
                break
            if not in_sorted(codes, ptr[w], ptr[w + 1], min(i, j) * K + max(i, j)):
                out[r] = False
                break
    return out


@njit(cache=True)
def merge_sorted(a, b):
    """The union of two ascending int64 arrays ``a`` and ``b`` (each without repeats),
    ascending; what ``np.union1d`` gives, at a fraction of its compile time."""
    out = np.empty(a.size + b.size, np.int64)
    p = q = n = 0
    while p < a.size or q < b.size:
        if q == b.size or (p < a.size and a[p] < b[q]):
            out[n] = a[p]
            p += 1
        elif p == a.size or b[q] < a[p]:
            out[n] = b[q]
            q += 1
        else:
            out[n] = a[p]
            p += 1
            q += 1
        n += 1
    return out[:n]


@njit(cache=True)
def loss_candidates(lost, ref, codes, ptr, K, min_flanks):
    """Rows ``(i, j, k, m)`` for the lost contacts ``lost`` (codes present at ``ref``): ``k``
    a common neighbour of ``i`` and ``j`` at ``ref``, ``m`` any other neighbour of either,
    ``(k, m)`` not touching at ``ref`` and at least ``min_flanks`` of the flank contacts
    ``i-k, i-m, j-k, j-m`` holding then. Rows in order of ``lost``, then ``k``, then ``m``
    ascending (a common ``m`` only above ``k``). Returns (rows (n, 4), flank codes (n, 4),
    flanks holding at ``ref`` (n, 4) bool)."""
    lo, hi = ptr[ref], ptr[ref + 1]
    # adjacency of frame ref, each cell's neighbours ascending: the codes (i * K + j, i < j)
    # are sorted, so a cell's lower neighbours arrive ascending, and so do its higher ones
    start = np.empty(K + 1, np.int64)
    for c in range(K + 1):
        start[c] = 0
    for p in range(lo, hi):
        start[codes[p] // K + 1] += 1
        start[codes[p] % K + 1] += 1
    for c in range(K):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    nbr = np.empty(2 * (hi - lo), np.int64)
    for p in range(lo, hi):  # the lower neighbours of each cell first, then the higher
        a, b = codes[p] // K, codes[p] % K
        nbr[fill[b]] = a
        fill[b] += 1
    for p in range(lo, hi):
        a, b = codes[p] // K, codes[p] % K
        nbr[fill[a]] = b
        fill[a] += 1
    cap = 8 * lost.size + 16
    R = np.empty((cap, 4), np.int64)
    n = 0
    z = np.int64(0)  # not the literal 0: in_sorted would be compiled for it too
    for r in range(lost.size):
        i, j = lost[r] // K, lost[r] % K
        ni = nbr[start[i]:start[i + 1]]
        nj = nbr[start[j]:start[j + 1]]
        other = merge_sorted(ni, nj)
        for k in ni:
            if k == i or k == j or not in_sorted(nj, z, nj.size, k):
                continue
            for m in other:
                if m == i or m == j or m == k:
                    continue
                mi, mj = in_sorted(ni, z, ni.size, m), in_sorted(nj, z, nj.size, m)
                if (m < k and mi and mj) or 2 + mi + mj < min_flanks:
                    continue
                if in_sorted(codes, lo, hi, min(k, m) * K + max(k, m)):
                    continue
                if n == cap:  # grown by a loop: a 2-D slice assignment costs 2 s to compile
                    R2 = np.empty((2 * cap, 4), np.int64)
                    for a in range(n):
                        for b in range(4):
                            R2[a, b] = R[a, b]
                    R, cap = R2, 2 * cap
                R[n, 0], R[n, 1], R[n, 2], R[n, 3] = i, j, k, m
                n += 1
    R = R[:n].copy()
    F = np.empty((n, 4), np.int64)
    H = np.empty((n, 4), np.bool_)
    for r in range(n):
        i, j, k, m = R[r, 0], R[r, 1], R[r, 2], R[r, 3]
        F[r, 0], F[r, 1] = min(i, k) * K + max(i, k), min(i, m) * K + max(i, m)
        F[r, 2], F[r, 3] = min(j, k) * K + max(j, k), min(j, m) * K + max(j, m)
        for q in range(4):
            H[r, q] = in_sorted(codes, lo, hi, F[r, q])
    return R, F, H


@njit(cache=True)
def scan_losses(R, F, H, u, n_index, max_delay, persist, min_flanks, codes, ptr, ids, iptr,
                gains, gptr, gsort, gsort_v, first, split, cptr, cidx, K):
    """Follow each candidate row ``(i, j, k, m)`` of the losses at ``u`` (ids of ``u - 1``)
    through ``v = u .. u + max_delay``: the row dies when a cell's lineage is absent, fewer
    than ``min_flanks`` flank contacts (codes ``F``; ``H`` holding so far, updated in place)
    have held in every frame, or ``(i, j)`` is back ``persist`` frames in a row; it ends
    found at the first ``v`` where ``(i, j)`` is absent and ``(k, m)`` is among the settled
    gains of ``v`` (``gains[gptr[v]:gptr[v + 1]]``, ids of ``v - 1``; the same sorted by code
    then index: ``gsort``, their indices ``gsort_v``). A row is followed only up to the last
    frame where its new pair could be gained. Returns (that ``v`` or -1, the flank contacts
    held then) per row."""
    ref = u - 1
    n = R.shape[0]
    hit = np.empty(n, np.int64)
    nf = np.empty(n, np.int64)
    bufa = np.empty(LINEAGE_CAP, np.int64)
    bufb = np.empty(LINEAGE_CAP, np.int64)
    for r in range(n):
        hit[r] = -1
        nf[r] = 0
        i, j, k, m = R[r, 0], R[r, 1], R[r, 2], R[r, 3]
        v_end = last_gain(k, m, ref, u, u + max_delay, gsort, gsort_v, first, cptr, cidx, K,
                          bufa, bufb)
        back = 0
        for v in range(u, min(v_end + 1, n_index)):
            lo, hi = ptr[v], ptr[v + 1]
            alive = present(ids, iptr, v, ref, i, split) and present(ids, iptr, v, ref, j, split) \
                and present(ids, iptr, v, ref, k, split) and present(ids, iptr, v, ref, m, split)
            cnt = 0
            for q in range(4):
                if H[r, q] and not touch(codes, lo, hi, F[r, q] // K, F[r, q] % K, ref, first,
                                         cptr, cidx, K, bufa, bufb):
                    H[r, q] = False
                cnt += H[r, q]
            hij = touch(codes, lo, hi, i, j, ref, first, cptr, cidx, K, bufa, bufb)
            back = back + 1 if hij else 0
            if not (alive and cnt >= min_flanks and back < persist):
                break
            if not hij and gptr[v + 1] > gptr[v] and touch(gains, gptr[v], gptr[v + 1], k, m, ref,
                                                            first, cptr, cidx, K, bufa, bufb):
                hit[r] = v
                nf[r] = cnt
                break
    return hit, nf


@_helper
def last_gain(k, m, ref, v0, v1, gsort, gsort_v, first, cptr, cidx, K, bufa, bufb):
    """The last index in ``v0 .. v1`` at which cells ``k, m`` (ids of ``ref``) gain a contact,
    through their lineages at ``ref`` (gains: codes ``gsort`` sorted by code then index,
    indices ``gsort_v``); -1 when none."""
    nk = lineage(k, ref, first, cptr, cidx, bufa)
    nm = lineage(m, ref, first, cptr, cidx, bufb)
    best = -1
    z = np.int64(0)  # not the literal 0: lower_bound would be compiled for it too
    for s in range(nk):
        for t in range(nm):
            a, b = bufa[s], bufb[t]
            c = min(a, b) * K + max(a, b)
            # the last gain of c, the last code <= c (integer codes: the first >= c + 1, - 1)
            p = lower_bound(gsort, z, gsort.size, c + 1) - 1
            while p >= 0 and gsort[p] == c and gsort_v[p] > v1:
                p -= 1
            if p >= 0 and gsort[p] == c and gsort_v[p] >= v0 and gsort_v[p] > best:
                best = gsort_v[p]
    return best


@njit(cache=True)
def gain_runs(g, gv, longest, horizon, n_index, codes, ptr, lens, first, cptr, cidx, K):
    """For new contacts ``g`` (codes in ids of ``gv - 1``, gained at ``gv``, junction length
    ``longest`` there): the number of consecutive frames from ``gv`` they hold (looking
    ``horizon - 1`` frames ahead at most) and their longest junction over that run (lengths
    read where the pair itself, unchanged ids, is in contact). Returns (n_run, longest)."""
    n = g.size
    n_run = np.empty(n, np.int64)
    for r in range(n):
        n_run[r] = 1
    best = longest.copy()
    bufa = np.empty(LINEAGE_CAP, np.int64)
    bufb = np.empty(LINEAGE_CAP, np.int64)
    for r in range(n):
        v, a, b = gv[r], g[r] // K, g[r] % K
        ref = v - 1
        for v2 in range(v + 1, min(v + horizon, n_index)):
            lo, hi = ptr[v2], ptr[v2 + 1]
            if not touch(codes, lo, hi, a, b, ref, first, cptr, cidx, K, bufa, bufb):
                break
            n_run[r] += 1
            p = lower_bound(codes, lo, hi, g[r])
            if p < hi and codes[p] == g[r] and lens[p] > best[r]:
                best[r] = lens[p]
    return n_run, best


@njit(cache=True)
def exchange_rows(ev, codes, ptr, lens, first, cptr, cidx, K):
    """Rows (in ``codes``) of the old junction ``(i, j)`` at ``u - 1`` and of the new one
    ``(k, m)`` at ``v`` of each exchange ``ev`` (columns ``u, v, i, j, k, m``, ids of
    ``u - 1``), as :func:`pair_index`. Returns two (n,) int64 arrays (-1: not found)."""
    n = ev.shape[0]
    old = np.empty(n, np.int64)
    new = np.empty(n, np.int64)
    bufa = np.empty(LINEAGE_CAP, np.int64)
    bufb = np.empty(LINEAGE_CAP, np.int64)
    for r in range(n):
        u, v = ev[r, 0], ev[r, 1]
        ref = u - 1
        old[r] = pair_index(codes, ptr[ref], ptr[ref + 1], lens, ev[r, 2], ev[r, 3], ref, first,
                            cptr, cidx, K, bufa, bufb)
        new[r] = pair_index(codes, ptr[v], ptr[v + 1], lens, ev[r, 4], ev[r, 5], ref, first,
                            cptr, cidx, K, bufa, bufb)
    return old, new
