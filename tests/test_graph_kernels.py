"""The numba kernels of tissuestress.junctions.graph against slow pure-numpy/Python references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from tests._helpers import render_voronoi
from tissuestress.junctions import graph_kernels as K
from tissuestress.junctions.graph import components, count_cells

# ----------------------------------------------------------------------------- references


def _padded(lab):
    p = np.full((lab.shape[0] + 2, lab.shape[1] + 2), -1, dtype=np.int64)
    p[1:-1, 1:-1] = lab
    return p


def ref_corners(lab):
    """Grid points with >= 3 distinct labels in their 2x2 window, by shifted views."""
    p = _padded(lab)
    w = np.stack([p[:-1, :-1], p[:-1, 1:], p[1:, :-1], p[1:, 1:]])  # (4, H+1, W+1)
    srt = np.sort(w, axis=0)
    nd = 1 + (np.diff(srt, axis=0) != 0).sum(0)
    gi, gj = np.nonzero(nd >= 3)
    flags = ((w < 0).any(0).astype(int) | 2 * (w == 0).any(0).astype(int))[gi, gj]
    return gi, gj, nd[gi, gj], flags, nd


def ref_trace(lab):
    """Edges as connected chains of cell-cell cracks (union-find over crack segments).

    Returns a sorted list of (vertex_key_a, vertex_key_b, cell_i, cell_j, n_cracks, sum_x, sum_y)
    with absolute crack-midpoint sums and vertex keys ``i * (W + 1) + j``.
    """
    H, W = lab.shape
    p = _padded(lab)
    _, _, _, _, nd = ref_corners(lab)
    cracks = {}  # id -> (grid point a, grid point b, label1, label2, midpoint)

    def add(key, a, b, l1, l2):
        if l1 > 0 and l2 > 0 and l1 != l2:
            mid = (0.5 * (a[1] + b[1]) - 0.5, 0.5 - 0.5 * (a[0] + b[0]))
            cracks[key] = (a, b, min(l1, l2), max(l1, l2), mid)

    for i in range(H + 1):
        for j in range(W):  # horizontal crack (i, j)-(i, j+1): pixels (i-1, j) and (i, j)
            add(("h", i, j), (i, j), (i, j + 1), p[i, j + 1], p[i + 1, j + 1])
    for i in range(H):
        for j in range(W + 1):  # vertical crack (i, j)-(i+1, j): pixels (i, j-1) and (i, j)
            add(("v", i, j), (i, j), (i + 1, j), p[i + 1, j], p[i + 1, j + 1])
    parent = {k: k for k in cracks}

    def find(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    def union(a, b):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb

    for i in range(H + 1):
        for j in range(W + 1):
            if nd[i, j] >= 3:
                continue
            up, down, left, right = ("v", i - 1, j), ("v", i, j), ("h", i, j - 1), ("h", i, j)
            inc = [k for k in (up, down, left, right) if k in cracks]
            if len(inc) == 2:
                union(*inc)
            elif len(inc) == 4:
                tl, tr = p[i, j], p[i, j + 1]
                if tl < tr:
                    union(up, right)
                    union(down, left)
                else:
                    union(up, left)
                    union(down, right)
    comps = {}
    for k in cracks:
        comps.setdefault(find(k), []).append(k)
    out = []
    for members in comps.values():
        ends = []
        for k in members:
            a, b, *_ = cracks[k]
            for g in (a, b):
                if nd[g] >= 3:
                    ends.append(g[0] * (W + 1) + g[1])
        if len(ends) != 2:
            continue
        _, _, c1, c2, _ = cracks[members[0]]
        sx = sum(cracks[k][4][0] for k in members)
        sy = sum(cracks[k][4][1] for k in members)
        out.append((min(ends), max(ends), c1, c2, len(members), sx, sy))
    return sorted(out)


def kernel_trace(lab):
    gi, gj, _, _ = K.find_corners(lab)
    ev, ecell, nsteps, _, sums, coff, mids, _, _ = K.trace_edges(lab, gi, gj, True, 10)
    W = lab.shape[1]
    keys = gi * (W + 1) + gj
    out = []
    for k in range(ev.shape[0]):
        a, b = keys[ev[k, 0]], keys[ev[k, 1]]
        x0, y0 = gj[ev[k, 0]] - 0.5, 0.5 - gi[ev[k, 0]]
        out.append((int(min(a, b)), int(max(a, b)), int(ecell[k, 0]), int(ecell[k, 1]),
                    int(nsteps[k]), sums[k, 0] + nsteps[k] * x0, sums[k, 1] + nsteps[k] * y0))
    return sorted(out)


def _tie_hash(r, c):
    h = (r * 73856093) ^ (c * 19349663)
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFFFFFFFFFF
    if h >= 2**63:
        h -= 2**64
    return (h ^ (h >> 16)) & 0x7FFFFFFF


def ref_fill(lab, w):
    """Boundary-line filling: opening of the 0-set for background, then rounds of propagation."""
    zero = lab == 0
    if not zero.any():
        return lab.copy(), 0, 0
    dist = ndimage.distance_transform_cdt(zero, metric="chessboard")
    core = zero & (dist > w)
    bg = ndimage.binary_dilation(core, structure=np.ones((2 * w + 1, 2 * w + 1), bool)) & zero
    filled = lab.astype(np.int64).copy()
    done = np.where(zero, -1, 0)
    pending = list(zip(*np.nonzero(zero & ~bg), strict=True))
    n_line = len(pending)
    H, W = lab.shape
    rnd = 0
    while pending:
        rnd += 1
        rest = []
        for r, c in pending:
            cands = {}
            for offs in (((-1, 0), (0, 1), (1, 0), (0, -1)), ((-1, -1), (-1, 1), (1, -1), (1, 1))):
                if cands:
                    break
                for dr, dc in offs:
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < H and 0 <= cc < W and 0 <= done[rr, cc] < rnd and \
                            filled[rr, cc] > 0:
                        cands[filled[rr, cc]] = cands.get(filled[rr, cc], 0) + 1
            if not cands:
                rest.append((r, c))
                continue
            best = max(cands.values())
            ties = [v for v in cands if cands[v] == best]  # insertion order = scan order
            filled[r, c] = ties[_tie_hash(int(r), int(c)) % len(ties)]
            done[r, c] = rnd
        if len(rest) == len(pending):
            break
        pending = rest
    return filled, n_line - len(pending), int(bg.sum())


# ----------------------------------------------------------------------------- frames


def _small_frames():
    frames = []
    for seed in range(3):
        frames.append(render_voronoi(12, 6.0, seed=seed).labels.astype(np.int64))
    rng = np.random.default_rng(7)
    # random blocky labels: many degenerate windows (checkerboards, 4-label corners, 1-px cells)
    for _ in range(3):
        frames.append(rng.integers(1, 4, size=(9, 11)).astype(np.int64))
    frames.append(np.kron(rng.integers(1, 6, size=(5, 5)), np.ones((2, 3), int)).astype(np.int64))
    checker = (np.indices((6, 6)).sum(0) % 2 + 1).astype(np.int64)
    frames.append(checker)
    with_bg = render_voronoi(12, 6.0, seed=5).labels.astype(np.int64)
    with_bg[5:9, 4:10] = 0
    frames.append(with_bg)
    return frames


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
@pytest.mark.parametrize("k", range(9))
def test_find_corners_matches_reference(k, dtype):
    lab = _small_frames()[k].astype(dtype)
    gi, gj, nlab, flags = K.find_corners(lab)
    rgi, rgj, rn, rf, _ = ref_corners(lab)
    np.testing.assert_array_equal(gi, rgi)
    np.testing.assert_array_equal(gj, rgj)
    np.testing.assert_array_equal(nlab, rn)
    np.testing.assert_array_equal(flags, rf)


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
@pytest.mark.parametrize("k", range(9))
def test_trace_edges_matches_reference(k, dtype):
    lab = _small_frames()[k].astype(dtype)
    assert kernel_trace(lab) == ref_trace(lab)


def test_trace_sums_and_midpoints_are_consistent():
    """Per-edge moment sums (whole path, first and last 4 cracks) equal the moments of the
    listed crack midpoints; each midpoint
    list is a connected unit-step path; turns are counted as direction changes."""
    lab = render_voronoi(12, 8.0, seed=3).labels.astype(np.int64)
    gi, gj, _, _ = K.find_corners(lab)
    ev, ecell, nsteps, nturns, sums, coff, mids, head, tail = K.trace_edges(
        lab, gi, gj, True, 4)
    assert coff[-1] == len(mids) and (np.diff(coff) == nsteps).all()
    for k in range(len(ev)):
        m = mids[coff[k]:coff[k + 1]]
        start = np.array([gj[ev[k, 0]] - 0.5, 0.5 - gi[ev[k, 0]]])
        d = m - start
        def moments(q):
            return [q[:, 0].sum(), q[:, 1].sum(), (q[:, 0] ** 2).sum(),
                    (q[:, 0] * q[:, 1]).sum(), (q[:, 1] ** 2).sum()]

        np.testing.assert_allclose(sums[k], moments(d), atol=1e-9)
        np.testing.assert_allclose(head[k], moments(d[:4]), atol=1e-9)  # window = 4
        np.testing.assert_allclose(tail[k], moments(d[-4:]), atol=1e-9)
        # the path: first midpoint half a pixel from the start vertex, consecutive midpoints
        # 1 apart (straight) or sqrt(1/2) apart (turn)
        assert np.isclose(np.hypot(*(m[0] - start)), 0.5)
        if len(m) > 1:
            step = np.hypot(*np.diff(m, axis=0).T)
            assert np.all(np.isclose(step, 1.0) | np.isclose(step, np.sqrt(0.5)))
            assert np.isclose(step, np.sqrt(0.5)).sum() == nturns[k]


def ref_polish_objective(pos, edges, coff, mids):
    """Sum over edges of squared distances of their midpoints to the chord (pure numpy)."""
    total = 0.0
    for k, (a, b) in enumerate(edges):
        p, q = pos[a], pos[b]
        d = p - q
        t = mids[coff[k]:coff[k + 1]] - q
        total += float((((t[:, 0] * d[1] - t[:, 1] * d[0]) / np.hypot(*d)) ** 2).sum())
    return total


def _polish_case(noise, seed=0):
    """Exact Voronoi vertices/edges with samples exactly on the segments, perturbed start."""
    from scipy.spatial import Voronoi

    rng = np.random.default_rng(seed)
    vor = Voronoi(rng.uniform(0, 100, size=(40, 2)))
    rv = np.array(vor.ridge_vertices)
    rv = rv[(rv >= 0).all(1)]
    inside = ((vor.vertices > 5) & (vor.vertices < 95)).all(1)
    rv = rv[inside[rv].all(1)]
    used, edges = np.unique(rv, return_inverse=True)
    edges = edges.reshape(-1, 2).astype(np.int64)
    exact = vor.vertices[used]
    mids, coff = [], [0]
    for a, b in edges:
        n = max(3, int(np.hypot(*(exact[b] - exact[a]))))
        s = (np.arange(n) + 0.5) / n
        mids.append(exact[a] + s[:, None] * (exact[b] - exact[a]))
        coff.append(coff[-1] + n)
    mids = np.vstack(mids)
    coff = np.array(coff, dtype=np.int64)
    inc = np.concatenate([edges[:, 0], edges[:, 1]])
    order = np.argsort(inc, kind="stable")
    vedge = (order % len(edges)).astype(np.int64)
    deg = np.bincount(inc, minlength=len(exact))
    voff = np.concatenate([[0], np.cumsum(deg)]).astype(np.int64)
    start = exact + rng.normal(0, noise, exact.shape)
    return exact, start, edges, coff, mids, voff, vedge, deg


def test_polish_vertices_recovers_exact_polygon():
    exact, start, edges, coff, mids, voff, vedge, deg = _polish_case(0.3)
    out = K.polish_vertices(start, edges, coff, mids, voff, vedge, 60, 0.1, 0.5)
    inner = deg == 3
    assert inner.sum() >= 20
    err0 = np.hypot(*(start - exact)[inner].T)
    err = np.hypot(*(out - exact)[inner].T)
    assert np.median(err) < 1e-3 * np.median(err0) + 1e-6
    assert ref_polish_objective(out, edges, coff, mids) < 1e-6 * ref_polish_objective(
        start, edges, coff, mids)


def test_polish_vertices_sweeps_never_increase_the_objective():
    exact, start, edges, coff, mids, voff, vedge, _ = _polish_case(0.5, seed=1)
    mids = mids + np.random.default_rng(2).normal(0, 0.2, mids.shape)  # noisy boundary
    f = [ref_polish_objective(start, edges, coff, mids)]
    pos = start
    for _ in range(6):
        pos = K.polish_vertices(pos, edges, coff, mids, voff, vedge, 1, 0.1, 0.5)
        f.append(ref_polish_objective(pos, edges, coff, mids))
    assert all(b <= a * (1 + 1e-9) for a, b in zip(f, f[1:], strict=False))
    assert f[-1] < 0.9 * f[0]


def _lined_frames():
    out = []
    for seed in range(3):
        lab = render_voronoi(12, 8.0, seed=seed).labels.astype(np.int64)
        b = np.zeros(lab.shape, bool)
        b[:, :-1] |= lab[:, :-1] != lab[:, 1:]
        b[:-1] |= lab[:-1] != lab[1:]
        out.append(np.where(b, 0, lab))  # 1-px lines
        thick = ndimage.binary_dilation(b, structure=np.ones((3, 3), bool))
        out.append(np.where(thick, 0, lab))  # 3-px lines
    hole = out[0].copy()
    hole[6:18, 6:18] = 0  # a background hole
    out.append(hole)
    return out


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
@pytest.mark.parametrize("k", range(7))
def test_fill_lines_matches_reference(k, dtype):
    lab = _lined_frames()[k].astype(dtype)
    filled, n_line, n_bg = K.fill_lines(lab, 3)
    rfilled, rline, rbg = ref_fill(lab, 3)
    assert (n_line, n_bg) == (rline, rbg)
    np.testing.assert_array_equal(filled, rfilled)


def test_fill_lines_never_invents_labels_and_keeps_cells():
    lab = render_voronoi(12, 12.0, seed=0).labels.astype(np.int64)
    b = np.zeros(lab.shape, bool)
    b[:, :-1] |= lab[:, :-1] != lab[:, 1:]
    b[:-1] |= lab[:-1] != lab[1:]
    lab = np.where(ndimage.binary_dilation(b, structure=np.ones((3, 3), bool)), 0, lab)
    filled, n_line, _ = K.fill_lines(lab, 3)
    assert n_line == (lab == 0).sum()  # all 3-px lines are lines, none is background
    np.testing.assert_array_equal(filled[lab > 0], lab[lab > 0])
    assert set(np.unique(filled)) <= set(np.unique(lab[lab > 0]))


def test_components_numbered_by_smallest_node():

    comp = components(6, np.array([0, 4, 2]), np.array([3, 5, 3]))
    assert comp.tolist() == [0, 1, 0, 0, 2, 2]
    assert components(3, np.zeros(0, np.int64), np.zeros(0, np.int64)).tolist() == [0, 1, 2]
    # a long chain given in reverse order is still one component numbered 0
    rng = np.random.default_rng(0)
    order = rng.permutation(999)
    comp = components(1000, order, order + 1)
    assert (comp == 0).all()


def test_count_cells():

    lab = np.array([[0, 7, 7], [3, 3, 100]], dtype=np.int64)
    assert count_cells(lab, 0, 100) == 3
    sparse = np.array([[0, 2**40], [5, 5]], dtype=np.int64)  # huge ids: the np.unique path
    assert count_cells(sparse, 0, 2**40) == 2
