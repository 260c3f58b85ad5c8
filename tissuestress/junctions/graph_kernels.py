"""numba kernels for :mod:`tissuestress.junctions.graph` (private; call them through ``graph``).

Conventions shared by every kernel
----------------------------------
* ``lab`` is a C-contiguous ``(H, W)`` int64 label image; ``0`` is background, ``> 0`` a cell.
  Outside the image the kernels read the pseudo-label ``-1`` (the image border).
* A *grid point* ``(i, j)``, ``0 <= i <= H``, ``0 <= j <= W``, is the pixel corner at the top-left
  of pixel ``(i, j)``; in graph coordinates it sits at ``x = j - 0.5``, ``y = 0.5 - i`` (pixel
  ``(r, c)`` is centred at ``x = c``, ``y = -r``). Its 2x2 *window* is the pixels
  ``TL = (i-1, j-1)``, ``TR = (i-1, j)``, ``BL = (i, j-1)``, ``BR = (i, j)``.
* A *crack* is the unit pixel side leaving a grid point in direction ``d``
  (0 up, 1 right, 2 down, 3 left); it separates the two window pixels on either side of it.

The kernels are small and typed by their inputs; the wrappers in :mod:`tissuestress.junctions.graph`
validate everything before calling them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The decorator of the helpers that only kernels call: without the wrapper that converts
#: Python arguments (never used), which a first run would otherwise compile too.
_helper = njit(cache=True, nogil=True, no_cpython_wrapper=True)

# direction d: grid-point step (di, dj)
_DI = np.array([-1, 0, 1, 0], dtype=np.int64)
_DJ = np.array([0, 1, 0, -1], dtype=np.int64)


@_helper
def _px(lab, r, c):
    """Label of pixel (r, c), or -1 outside the image."""
    if r < 0 or c < 0 or r >= lab.shape[0] or c >= lab.shape[1]:
        return -1
    return lab[r, c]


@_helper
def _window(lab, i, j):
    return _px(lab, i - 1, j - 1), _px(lab, i - 1, j), _px(lab, i, j - 1), _px(lab, i, j)


@_helper
def _n_distinct(a, b, c, d):
    n = 1
    if b != a:
        n += 1
    if c != a and c != b:
        n += 1
    if d != a and d != b and d != c:
        n += 1
    return n


@_helper
def _crack(tl, tr, bl, br, d):
    """The two labels separated by the crack leaving the grid point in direction d."""
    if d == 0:
        return tl, tr
    if d == 1:
        return tr, br
    if d == 2:
        return bl, br
    return tl, bl


@_helper
def _tie_hash(r, c):
    """Deterministic pseudo-random non-negative integer of a pixel (tie-breaking)."""
    h = (r * 73856093) ^ (c * 19349663)
    h = (h ^ (h >> 13)) * 1274126177
    return (h ^ (h >> 16)) & 0x7FFFFFFF


# ----------------------------------------------------------------------------- labels


# ----------------------------------------------------------------------------- lines


@_helper
def _box_any(mask, w):
    """``out[r, c]`` = any ``mask`` pixel within chessboard distance ``w`` (clipped window).

    Two running-sum passes, both in row-major order: along each row, then down the rows with
    a per-column count of the rows inside the window.
    """
    H, W = mask.shape
    rows = np.zeros((H, W), dtype=np.bool_)
    for r in range(H):
        run = 0
        for c in range(min(w, W)):
            run += mask[r, c]
        for c in range(W):
            if c + w < W:
                run += mask[r, c + w]
            if c - w - 1 >= 0:
                run -= mask[r, c - w - 1]
            rows[r, c] = run > 0
    out = np.zeros((H, W), dtype=np.bool_)
    cnt = np.zeros(W, dtype=np.int64)
    for r in range(min(w, H)):
        for c in range(W):
            cnt[c] += rows[r, c]
    for r in range(H):
        if r + w < H:
            for c in range(W):
                cnt[c] += rows[r + w, c]
        if r - w - 1 >= 0:
            for c in range(W):
                cnt[c] -= rows[r - w - 1, c]
        for c in range(W):
            out[r, c] = cnt[c] > 0
    return out


@njit(cache=True, nogil=True)
def fill_lines(lab, max_width):
    """Assign the pixels of thin 0-valued boundary lines to neighbouring cells.

    Parameters
    ----------
    lab : (H, W) int64
    max_width : int
        Widest boundary line, in pixels. A 0-pixel is *background* if it lies within
        chessboard distance ``max_width`` of a *core* 0-pixel, one whose chessboard distance to
        every labelled pixel exceeds ``max_width`` (a morphological opening of the 0-set by a
        ``(2 max_width + 1)``-square). Every other 0-pixel is a *line* pixel.

    Returns
    -------
    filled : (H, W) int64
        ``lab`` with every line pixel given the label of a neighbouring cell (rounds of
        propagation from the cells; candidates are the labels of 4-neighbours assigned in
        earlier rounds, else of diagonal neighbours; the most frequent wins, ties broken by a
        pixel hash so that a symmetric line is split without a systematic shift).
    n_line : int
        Number of line pixels that were filled.
    n_background : int
        Number of 0-pixels kept as background.
    """
    H, W = lab.shape
    filled = lab.copy()
    zero = np.empty((H, W), dtype=np.bool_)
    mask = np.empty((H, W), dtype=np.bool_)  # labelled pixels, then the core
    nz = 0
    for r in range(H):
        for c in range(W):
            z = lab[r, c] == 0
            zero[r, c] = z
            mask[r, c] = not z
            if z:
                nz += 1
    if nz == 0:
        return filled, 0, 0
    # core: 0-pixels whose (2w+1)-square holds no labelled pixel; background: the 0-pixels
    # whose (2w+1)-square holds a core pixel (opening of the 0-set by the square). Element
    # loops, not array expressions: each of those is a kernel of its own for numba to compile
    near_cell = _box_any(mask, max_width)
    n_core = 0
    for r in range(H):
        for c in range(W):
            k = zero[r, c] and not near_cell[r, c]
            mask[r, c] = k
            if k:
                n_core += 1
    # only thin lines (no core): no background at all (mask is all False then)
    bg = _box_any(mask, max_width) if n_core > 0 else mask
    n_bg = 0
    zr = np.empty(nz, dtype=np.int64)
    zc = np.empty(nz, dtype=np.int64)
    npend = 0
    for r in range(H):
        for c in range(W):
            if zero[r, c]:
                if bg[r, c]:
                    n_bg += 1
                else:
                    zr[npend] = r
                    zc[npend] = c
                    npend += 1
    pending = np.empty(npend, dtype=np.int64)
    for q in range(npend):
        pending[q] = q
    # propagation rounds into line pixels
    done = np.zeros((H, W), dtype=np.int64)  # round in which a pixel got its label; 0 = cell
    for q in range(npend):
        done[zr[q], zc[q]] = -1
    n_line = npend
    cand = np.empty(8, dtype=np.int64)
    cnt = np.empty(8, dtype=np.int64)
    rnd = 0
    while npend > 0 and rnd < 32000:
        rnd += 1
        newp = 0
        for t in range(npend):
            q = pending[t]
            r = zr[q]
            c = zc[q]
            nc = 0
            for pas in range(2):  # pass 0: 4-neighbours, pass 1: diagonal neighbours
                if nc > 0:
                    break
                for m in range(4):
                    if pas == 0:
                        rr = r + (-1, 0, 1, 0)[m]
                        cc = c + (0, 1, 0, -1)[m]
                    else:
                        rr = r + (-1, -1, 1, 1)[m]
                        cc = c + (-1, 1, -1, 1)[m]
                    if rr < 0 or cc < 0 or rr >= H or cc >= W:
                        continue
                    dn = done[rr, cc]
                    if dn < 0 or dn >= rnd or filled[rr, cc] <= 0:
                        continue
                    v = filled[rr, cc]
                    found = False
                    for u in range(nc):
                        if cand[u] == v:
                            cnt[u] += 1
                            found = True
                    if not found:
                        cand[nc] = v
                        cnt[nc] = 1
                        nc += 1
            if nc == 0:
                pending[newp] = q
                newp += 1
                continue
            best = 0
            for u in range(nc):
                if cnt[u] > best:
                    best = cnt[u]
            nties = 0
            for u in range(nc):
                if cnt[u] == best:
                    nties += 1
            pick = _tie_hash(r, c) % nties
            for u in range(nc):
                if cnt[u] == best:
                    if pick == 0:
                        filled[r, c] = cand[u]
                        break
                    pick -= 1
            done[r, c] = rnd
        if newp == npend:  # isolated line pixels that no cell reaches (cannot happen)
            break
        npend = newp
    return filled, n_line - npend, n_bg


# ----------------------------------------------------------------------------- corners


@njit(cache=True, nogil=True)
def find_corners(lab):
    """Grid points where three or more labels (cells, background 0, outside -1) meet.

    Parameters
    ----------
    lab : (H, W) int64, filled label image

    Returns
    -------
    gi, gj : (V,) int64
        Grid-point indices in raster order (so ``gi * (W + 1) + gj`` is sorted).
    nlab : (V,) int64
        Number of distinct labels in the window (3 or 4).
    flags : (V,) int64
        Bit 0: the window reaches outside the image; bit 1: it holds background (0).
    """
    H, W = lab.shape
    cap = 1024
    gi = np.empty(cap, dtype=np.int64)
    gj = np.empty(cap, dtype=np.int64)
    nlab = np.empty(cap, dtype=np.int64)
    flags = np.empty(cap, dtype=np.int64)
    n = 0
    for i in range(H + 1):
        inner_row = 0 < i < H
        for j in range(W + 1):
            if inner_row and 0 < j < W:
                a = lab[i - 1, j - 1]
                b = lab[i - 1, j]
                c = lab[i, j - 1]
                d = lab[i, j]
                if a == b and c == d:
                    continue  # at most two labels (fast path)
            else:
                a, b, c, d = _window(lab, i, j)
            k = _n_distinct(a, b, c, d)
            if k < 3:
                continue
            if n == cap:
                cap *= 2
                gi2 = np.empty(cap, dtype=np.int64)
                gj2 = np.empty(cap, dtype=np.int64)
                nl2 = np.empty(cap, dtype=np.int64)
                fl2 = np.empty(cap, dtype=np.int64)
                for k in range(n):  # element loops: a slice copy would compile numba's
                    gi2[k] = gi[k]  # shape-mismatch error formatting (seconds, first run)
                    gj2[k] = gj[k]
                    nl2[k] = nlab[k]
                    fl2[k] = flags[k]
                gi, gj, nlab, flags = gi2, gj2, nl2, fl2
            f = 0
            if a < 0 or b < 0 or c < 0 or d < 0:
                f |= 1
            if a == 0 or b == 0 or c == 0 or d == 0:
                f |= 2
            gi[n] = i
            gj[n] = j
            nlab[n] = k
            flags[n] = f
            n += 1
    return gi[:n].copy(), gj[:n].copy(), nlab[:n].copy(), flags[:n].copy()


# ----------------------------------------------------------------------------- tracing


@_helper
def _lookup(keys, key):
    """Index of ``key`` in the sorted array ``keys``, or -1."""
    lo = 0
    hi = keys.shape[0] - 1
    while lo <= hi:
        mid = (lo + hi) >> 1
        v = keys[mid]
        if v == key:
            return mid
        if v < key:
            lo = mid + 1
        else:
            hi = mid - 1
    return -1


@_helper
def _checker_partner(tl, tr, d_in):
    """Outgoing crack paired with incoming crack ``d_in`` at a checkerboard grid point.

    The window is ``TL = BR = tl`` and ``TR = BL = tr``. The diagonal holding the smaller label
    is kept connected, so the cracks pair around the two pixels of the other label: around TR
    (up-right) and BL (down-left) if ``tl < tr``, else around TL (up-left) and BR (down-right).
    The rule does not depend on the direction of travel, so a path traced from either end is
    the same.
    """
    if tl < tr:
        return (1, 0, 3, 2)[d_in]
    return (3, 2, 1, 0)[d_in]


@njit(cache=True, nogil=True)
def trace_paths(lab, gi, gj, want_mids, window):
    """Follow every cell-cell crack path from one vertex grid point to the next.

    Parameters
    ----------
    lab : (H, W) int64, filled label image
    gi, gj : (V,) int64, vertex grid points from :func:`find_corners` (raster order)
    want_mids : bool
        Also list every crack midpoint (``coff``, ``mids``); otherwise they come back empty.
    window : int
        Number of cracks at each end of a path summed separately in ``head`` / ``tail``.

    Returns
    -------
    ints : (cap, 6) int64
        Rows ``0 .. ne - 1``: start and end vertex index, the two cells (smaller id first),
        number of cracks and of direction changes of each path (see :func:`trace_edges`).
    flt : (cap, 15) float64
        Rows ``0 .. ne - 1``: ``sums``, ``head`` and ``tail`` of :func:`trace_edges`, five
        columns each.
    coff : (cap + 1, 1) int64
        Rows ``0 .. ne``: crack-midpoint offsets.
    mids : (mcap, 2) float64
        Rows ``0 .. nmid - 1``: crack midpoints.
    ne, nmid : int
        Numbers of paths and of midpoints.

    Notes
    -----
    Two packed arrays instead of nine: each distinct array allocation, slice and copy is a
    separate specialisation for numba to compile, and this is the largest kernel of a run
    (its compile time is measured by ``benchmarks/bench_pipeline.py``).
    """
    H, W = lab.shape
    nv = gi.shape[0]
    keys = gi * (W + 1) + gj
    cap = 2 * nv + 16
    # zeroed by element loops: each np.zeros specialisation is compiled separately
    ints = np.empty((cap, 6), dtype=np.int64)      # ev (2), ecell (2), nsteps, nturns
    flt = np.empty((cap, 15), dtype=np.float64)    # sums (5), head (5), tail (5)
    coff = np.empty((cap + 1, 1), dtype=np.int64)
    for r in range(cap):
        for k in range(6):
            ints[r, k] = 0
        for k in range(15):
            flt[r, k] = 0.0
    for r in range(cap + 1):
        coff[r, 0] = 0
    if window < 1:
        window = 1
    rb = np.empty((window, 2), dtype=np.float64)
    mcap = 32 * nv + 64 if want_mids else 1
    mids = np.empty((mcap, 2), dtype=np.float64)
    for r in range(window):
        rb[r, 0] = rb[r, 1] = 0.0
    for r in range(mcap):
        mids[r, 0] = mids[r, 1] = 0.0
    nmid = 0
    max_steps = 2 * (H + 1) * (W + 1) + 8
    done = np.empty((4 * nv, 1), dtype=np.int64)
    for r in range(4 * nv):
        done[r, 0] = 0
    ne = 0
    for v in range(nv):
        i0 = gi[v]
        j0 = gj[v]
        tl, tr, bl, br = _window(lab, i0, j0)
        for d0 in range(4):
            if done[v * 4 + d0, 0]:
                continue  # this path was traced from its other end
            p, q = _crack(tl, tr, bl, br, d0)
            if p <= 0 or q <= 0 or p == q:
                continue
            i = i0
            j = j0
            d = d0
            steps = 0
            turns = 0
            sx = 0.0
            sy = 0.0
            sxx = 0.0
            sxy = 0.0
            syy = 0.0
            end = -1
            start_mid = nmid
            while steps < max_steps:
                # midpoint of the crack from (i, j) in direction d, relative to the start
                mx = (j - j0) + 0.5 * _DJ[d]
                my = -((i - i0) + 0.5 * _DI[d])
                if want_mids:
                    if nmid == mcap:
                        mcap *= 2
                        grown = np.empty((mcap, 2), dtype=np.float64)
                        for k in range(mcap):  # element copy (see find_corners)
                            grown[k, 0] = mids[k, 0] if k < nmid else 0.0
                            grown[k, 1] = mids[k, 1] if k < nmid else 0.0
                        mids = grown
                    mids[nmid, 0] = mx + (j0 - 0.5)
                    mids[nmid, 1] = my + (0.5 - i0)
                    nmid += 1
                sx += mx
                sy += my
                sxx += mx * mx
                sxy += mx * my
                syy += my * my
                if steps < window:
                    flt[ne, 5] += mx
                    flt[ne, 6] += my
                    flt[ne, 7] += mx * mx
                    flt[ne, 8] += mx * my
                    flt[ne, 9] += my * my
                rb[steps % window, 0] = mx
                rb[steps % window, 1] = my
                steps += 1
                i += _DI[d]
                j += _DJ[d]
                a, b, c, e = _window(lab, i, j)
                if _n_distinct(a, b, c, e) >= 3:
                    end = _lookup(keys, i * (W + 1) + j)
                    break
                d_in = (d + 2) % 4  # the crack we arrived along, seen from here
                nd = -1
                ncr = 0
                for dd in range(4):
                    if dd == d_in:
                        continue
                    x, y = _crack(a, b, c, e, dd)
                    if x != y:
                        ncr += 1
                        nd = dd
                if ncr == 3:
                    nd = _checker_partner(a, b, d_in)
                if nd < 0:  # cannot happen in a valid window; stop safely
                    break
                if nd != d:
                    turns += 1
                d = nd
            if end < 0:
                nmid = start_mid
                for k in range(5, 10):
                    flt[ne, k] = 0.0
                continue
            d_back = (d + 2) % 4
            done[end * 4 + d_back, 0] = 1  # do not trace it back from the other end
            ints[ne, 0] = v
            ints[ne, 1] = end
            if p < q:
                ints[ne, 2] = p
                ints[ne, 3] = q
            else:
                ints[ne, 2] = q
                ints[ne, 3] = p
            ints[ne, 4] = steps
            ints[ne, 5] = turns
            flt[ne, 0] = sx
            flt[ne, 1] = sy
            flt[ne, 2] = sxx
            flt[ne, 3] = sxy
            flt[ne, 4] = syy
            nt = steps if steps < window else window
            for t in range(nt):
                bx = rb[t, 0]
                by = rb[t, 1]
                flt[ne, 10] += bx
                flt[ne, 11] += by
                flt[ne, 12] += bx * bx
                flt[ne, 13] += bx * by
                flt[ne, 14] += by * by
            ne += 1
            coff[ne, 0] = nmid
            if ne == cap:  # cannot happen (each vertex has at most 4 cracks)
                break
        if ne == cap:
            break
    return ints, flt, coff, mids, ne, nmid




def trace_edges(lab, gi, gj, want_mids, window):
    """Follow every cell-cell crack path from one vertex grid point to the next.

    Parameters: as :func:`trace_paths`.

    Returns
    -------
    ev : (E, 2) int64
        Start and end vertex index of each path (every path is traced and reported once,
        from the end met first in raster order).
    ecell : (E, 2) int64
        The two cells on either side, smaller id first.
    nsteps : (E,) int64
        Number of cracks (unit pixel sides) of the path.
    nturns : (E,) int64
        Number of direction changes along the path.
    sums : (E, 5) float64
        ``sum dx, sum dy, sum dx^2, sum dx dy, sum dy^2`` of the crack midpoints relative to
        the start vertex (for a least-squares line through the boundary).
    coff : (E + 1,) int64
        The crack midpoints of edge k are rows ``coff[k]:coff[k + 1]`` of ``mids``.
    mids : (M, 2) float64
        Crack midpoints ``(x, y)`` in graph coordinates, in path order.
    head, tail : (E, 5) float64
        The same sums as ``sums`` over the first / last ``min(nsteps, window)`` cracks (the
        local boundary direction at the start / end vertex of a curved edge).
    """
    ints, flt, coff, mids, ne, nmid = trace_paths(lab, gi, gj, want_mids, window)
    return (ints[:ne, 0:2].copy(), ints[:ne, 2:4].copy(), ints[:ne, 4].copy(),
            ints[:ne, 5].copy(), flt[:ne, 0:5].copy(), coff[:ne + 1, 0].copy(),
            mids[:nmid].copy(), flt[:ne, 5:10].copy(), flt[:ne, 10:15].copy())


# ----------------------------------------------------------------------------- polishing


@njit(cache=True, nogil=True)
def polish_vertices(pos, edges, coff, mids, voff, vedge, sweeps, reg, max_step):
    """Fit straight edges to the boundary: move vertices to minimise the squared distances
    of every edge's crack midpoints to the chord between its two vertices.

    Block Gauss-Seidel: each vertex in turn takes one Gauss-Newton step for its own position
    with its neighbours held fixed, ``sweeps`` times over all vertices.

    Parameters
    ----------
    pos : (V, 2) float64, starting positions (modified copy returned)
    edges : (E, 2) int64
    coff, mids : crack midpoints of each edge (CSR, graph coordinates)
    voff, vedge : incident edges of each vertex (CSR)
    sweeps : int
    reg : float
        Tikhonov weight pulling each step towards zero (keeps directions that no sample
        constrains, e.g. along the only edge of a border vertex, where they are).
    max_step : float
        Largest move of a vertex in one step, in pixels.
    """
    out = pos.copy()
    nv = pos.shape[0]
    for _s in range(sweeps):
        for v in range(nv):
            axx = reg
            axy = 0.0
            ayy = reg
            gx = 0.0
            gy = 0.0
            px = out[v, 0]
            py = out[v, 1]
            for t in range(voff[v], voff[v + 1]):
                e = vedge[t]
                u = edges[e, 1] if edges[e, 0] == v else edges[e, 0]
                qx = out[u, 0]
                qy = out[u, 1]
                dx = px - qx
                dy = py - qy
                L2 = dx * dx + dy * dy
                if L2 < 1e-12:
                    continue
                L = np.sqrt(L2)
                for k in range(coff[e], coff[e + 1]):
                    tx = mids[k, 0] - qx
                    ty = mids[k, 1] - qy
                    num = tx * dy - ty * dx
                    r = num / L
                    # gradient of r with respect to p (= d)
                    jx = -ty / L - num * dx / (L2 * L)
                    jy = tx / L - num * dy / (L2 * L)
                    axx += jx * jx
                    axy += jx * jy
                    ayy += jy * jy
                    gx += jx * r
                    gy += jy * r
            det = axx * ayy - axy * axy
            if det <= 0:
                continue
            sx = -(ayy * gx - axy * gy) / det
            sy = -(axx * gy - axy * gx) / det
            step = np.sqrt(sx * sx + sy * sy)
            if step > max_step:
                sx *= max_step / step
                sy *= max_step / step
            out[v, 0] = px + sx
            out[v, 1] = py + sy
    return out
