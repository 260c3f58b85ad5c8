"""The numba kernels of the tracker against direct numpy computations on random label
images and against the numpy contact histories of t1_rules
(tissuestress.junctions.tracking_kernels)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.sparse import csr_matrix

from tests._tracking_movies import lattice, render
from tests._tracking_reference import (
    dense_moments,
    outside_counts,
    overlap_cells,
    overlap_table,
    row_runs,
)
from tissuestress.junctions import t1_rules, tracking
from tissuestress.junctions import tracking_kernels as K


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(5)
    a = render(lattice(jitter=2.0, seed=1))
    b = render(lattice(jitter=2.0, seed=2))
    a[rng.random(a.shape) < 0.02] = 0  # some background pixels
    return a.astype(np.int32), b.astype(np.int32)


def pairs_direct(prev, cur, sr, sc, active):
    """{(a, b): pixels} and outside counts by moving every pixel one at a time."""
    h, w = prev.shape
    rr, cc = np.nonzero(prev > 0)
    a = prev[rr, cc]
    keep = active[a]
    rr, cc, a = rr[keep], cc[keep], a[keep]
    r2, c2 = rr + sr[a], cc + sc[a]
    ins = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
    out = np.bincount(a[~ins], minlength=active.size)
    b = cur[r2[ins], c2[ins]]
    a = a[ins]
    a, b = a[b > 0], b[b > 0]
    u, cnt = np.unique(a * 100000 + b, return_counts=True)
    keys = zip((u // 100000).tolist(), (u % 100000).tolist(), strict=True)
    return dict(zip(keys, cnt.tolist(), strict=True)), out


def moments_direct(dense, n):
    """Area, row sum, column sum and border contact of cells 1..n, with numpy (the reference
    of the fused dense_moments pass)."""
    rr, cc = np.indices(dense.shape)
    flat = dense.ravel()
    area = np.bincount(flat, minlength=n + 1)
    sum_r = np.bincount(flat, rr.ravel().astype(float), n + 1)
    sum_c = np.bincount(flat, cc.ravel().astype(float), n + 1)
    edge = np.r_[dense[0], dense[-1], dense[:, 0], dense[:, -1]]
    border = np.bincount(edge, minlength=n + 1) > 0
    for a in (area, sum_r, sum_c, border):
        a[0] = 0  # index 0 (no cell) unused
    return area, sum_r, sum_c, border


def boxes_direct(dense, n):
    """(4, n + 1) bounding boxes r0, r1, c0, c1 of cells 1..n (r0 > r1 for an absent one)."""
    h, w = dense.shape
    box = np.array([np.full(n + 1, h), np.full(n + 1, -1), np.full(n + 1, w), np.full(n + 1, -1)])
    for k in range(1, n + 1):
        rows, cols = np.nonzero(dense == k)
        if rows.size:
            box[:, k] = rows.min(), rows.max(), cols.min(), cols.max()
    return box


def test_dense_moments_equals_separate_passes(frames):
    f, _ = frames
    raw = np.unique(f[f > 0])
    lut = np.zeros(f.max() + 1, np.int32)
    lut[raw] = np.arange(1, raw.size + 1)
    lut2, raw2 = K.label_lut(f, int(f.max()))
    assert np.array_equal(lut2, lut) and np.array_equal(raw2[1:], raw)
    dense, area, sr, sc, border, box = dense_moments(f, lut, raw.size)
    assert np.array_equal(dense, lut[f])
    a2, r2, c2, b2 = moments_direct(dense, raw.size)
    assert np.array_equal(area, a2) and np.allclose(sr, r2) and np.allclose(sc, c2)
    assert np.array_equal(border, b2)
    assert np.array_equal(box, boxes_direct(dense, raw.size))
    k = 7
    rows, cols = np.nonzero(dense == k)
    assert box[:, k].tolist() == [rows.min(), rows.max(), cols.min(), cols.max()]


@pytest.mark.parametrize("max_shift", [0, 3, 12])
def test_overlap_table_and_cells_equal_pixel_by_pixel(frames, max_shift):
    prev, cur = frames
    n = int(prev.max())
    rng = np.random.default_rng(max_shift)
    sr = rng.integers(-max_shift, max_shift + 1, n + 1)
    sc = rng.integers(-max_shift, max_shift + 1, n + 1)
    active = rng.random(n + 1) < 0.7
    active[0] = False
    want, out_want = pairs_direct(prev, cur, sr, sc, active)
    a, b, c, out = overlap_table(prev, cur, sr, sc, active, int(cur.max()), 32)
    assert dict(zip(zip(a.tolist(), b.tolist(), strict=True), c.tolist(), strict=True)) == want
    assert np.array_equal(out[active], out_want[active])
    margin = max_shift + 1
    assert np.array_equal(outside_counts(prev, sr, sc, n, margin)[active], out_want[active])
    box = boxes_direct(prev, n)
    assert np.array_equal(K.outside_in_boxes(prev, sr, sc, box, n)[active], out_want[active])
    cells = np.flatnonzero(active)
    code, cnt = overlap_cells(prev, cur, sr, sc, cells, boxes_direct(prev, n), int(cur.max()))
    got: dict = {}
    for k, m in zip(code.tolist(), cnt.tolist(), strict=True):
        key = (k // (int(cur.max()) + 1), k % (int(cur.max()) + 1))
        got[key] = got.get(key, 0) + m
    assert got == want


def median_rows(nbr, values, valid):
    """numpy reference of the neighbour medians: per row of ``nbr`` the median (2 columns) of
    the valid neighbours' values, and their count; 0 where none is valid."""
    med = np.zeros((nbr.shape[0], 2))
    cnt = np.zeros(nbr.shape[0], np.int64)
    for i, row in enumerate(nbr):
        v = values[row[valid[row]]]
        cnt[i] = len(v)
        if len(v):
            med[i] = np.median(v, axis=0)
    return med, cnt


def random_history(seed=0, n_frames=12):
    """A contact history with three generations of divisions (3 -> 31, 32 at index 4;
    31 -> 33, 34 at 7; 10 -> 35, 36 at 5; a mother is absent once divided) and random
    contacts among the cells present: (ContactFrames, cells present per index)."""
    rng = np.random.default_rng(seed)
    births = {31: (3, 4), 32: (3, 4), 33: (31, 7), 34: (31, 7), 35: (10, 5), 36: (10, 5)}
    ends = {3: 4, 31: 7, 10: 5}
    rows, tr, cells_at = [], [], []
    for u in range(n_frames):
        cells = [c for c in range(1, 37) if births.get(c, (0, 0))[1] <= u < ends.get(c, 99)]
        cells_at.append(cells)
        tr.extend((u, c, births.get(c, (0, 0))[0]) for c in cells)
        for a in cells:
            for b in cells:
                if a < b and rng.random() < 0.3:
                    rows.append((u, a, b, rng.random(), rng.random(), 0.0,
                                 float(rng.integers(1, 4)), True))
    pairs = pd.DataFrame(rows, columns=["index", "cell_i", "cell_j", "x", "y", "angle",
                                        "length", "interior"])
    tracks = pd.DataFrame(tr, columns=["index", "id", "parent"])
    return t1_rules.ContactFrames(pairs, tracks, n_frames), cells_at


def test_lineage_contacts_match_the_numpy_contact_frames():
    """touch / present / pair_index (lineages walked down through the daughters) against
    ContactFrames.has / present / mapped (pairs mapped up to their ancestors)."""
    cf, cells_at = random_history()
    rng = np.random.default_rng(1)
    bufa, bufb = np.empty(K.LINEAGE_CAP, np.int64), np.empty(K.LINEAGE_CAP, np.int64)
    n_lineage = 0
    for _ in range(3000):
        ref = int(rng.integers(0, cf.n_index - 1))
        v = int(rng.integers(ref, cf.n_index))
        a, b = rng.choice(cells_at[ref], 2, replace=False)
        code = np.array([min(a, b) * cf.K + max(a, b)])
        lo, hi = cf.ptr[v], cf.ptr[v + 1]
        got = K.touch(cf.codes_flat, lo, hi, a, b, ref, cf.first, cf.cptr, cf.cidx, cf.K,
                      bufa, bufb)
        assert got == cf.has(v, ref, code)[0]
        assert K.present(cf.ids_flat, cf.iptr, v, ref, a, cf.split_at) == \
            cf.present(v, ref, np.array([a]))[0]
        row = K.pair_index(cf.codes_flat, lo, hi, cf.lens_flat, a, b, ref, cf.first, cf.cptr,
                           cf.cidx, cf.K, bufa, bufb)
        mc, mg = cf.mapped(v, ref)
        p = np.searchsorted(mc, code[0])
        if p < mc.size and mc[p] == code[0]:
            np.testing.assert_array_equal(cf.geo_flat[row], mg[p])
            n_lineage += not cf.plain(v, ref) and cf.codes_flat[row] != code[0]
        else:
            assert row == -1 and not got
    assert n_lineage > 20  # contacts made only through a daughter were among the queries


def test_merge_sorted_is_union1d():
    """The T1 kernels' sorted union equals numpy's, including empty and disjoint inputs."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        a = np.unique(rng.integers(0, 30, rng.integers(0, 12)))
        b = np.unique(rng.integers(0, 30, rng.integers(0, 12)))
        assert np.array_equal(K.merge_sorted(a.astype(np.int64), b.astype(np.int64)),
                              np.union1d(a, b))


def _points(case, rng, n_random, n_few):
    """Point sets (r, c) of the nearest-neighbour tests: random, two clusters far apart
    (empty bins, long ring searches), square and hexagonal lattices (many equal
    distances), all points in one place, and fewer points than bins."""
    if case == "random":
        return rng.uniform(0, 440, n_random), rng.uniform(0, 1084, n_random)
    if case == "clustered":
        return (np.r_[rng.normal(10, 2, 200), rng.normal(900, 3, 50)],
                np.r_[rng.normal(10, 2, 200), rng.normal(-500, 1, 50)])
    if case == "lattice":
        g = np.mgrid[0:15, 0:25].reshape(2, -1).astype(float)
        return g[0] * 16, g[1] * 16
    if case == "hexagonal":
        g = np.mgrid[0:12, 0:12].reshape(2, -1).astype(float)
        return g[0] * np.sqrt(3) / 2, g[1] + 0.5 * (g[0] % 2)
    if case == "same":
        return np.full(30, 2.5), np.full(30, -1.0)
    return rng.uniform(0, 5, n_few), rng.uniform(0, 5, n_few)


@pytest.mark.parametrize("case", ["random", "clustered", "lattice", "few"])
def test_knn_grid_equals_brute_force(case):
    """Exact k nearest points (itself first, equal distances by index) against a brute-force
    numpy sort, including a square lattice (many equal distances), clusters far apart (empty
    bins, long ring searches) and fewer points than bins."""
    r, c = _points(case, np.random.default_rng(3), n_random=900, n_few=3)
    k = min(7, r.size)
    got = K.knn_grid(r, c, k)
    d = (r[:, None] - r[None]) ** 2 + (c[:, None] - c[None]) ** 2
    idx = np.broadcast_to(np.arange(r.size), d.shape)
    want = np.lexsort((idx, d), axis=1)[:, :k]  # by distance, then index
    assert np.array_equal(got, want)
    assert np.array_equal(got[:, 0], np.arange(r.size))


@pytest.mark.parametrize("case", ["random", "clustered", "lattice", "hexagonal", "same", "few"])
def test_knn_exact_equals_knn_grid(case):
    """The k-d tree path of small frames gives the kernel's neighbours exactly: equal
    distances by index on square and hexagonal lattices (ties past the tree's candidates),
    clusters, points all in one place, fewer points than candidates."""
    r, c = _points(case, np.random.default_rng(5), n_random=300, n_few=6)
    for k in (1, 7, 13):
        k = min(k, r.size)
        assert np.array_equal(tracking.knn_exact(r, c, k), K.knn_grid(r, c, k))


def test_median_exact_equals_median_at():
    """numpy's neighbour medians of small frames equal the kernel's, bit for bit (signed
    zeros, repeated values, rows with no, one or an even number of measured neighbours)."""
    rng = np.random.default_rng(8)
    for n in (5, 80, 300):
        r, c = rng.uniform(0, 100, n), rng.uniform(0, 100, n)
        knn = K.knn_grid(r, c, min(7, n)) + 1
        for m in (0, 1, 2, n // 3, n):
            where = np.sort(rng.choice(np.arange(1, n + 1), m, replace=False))
            d = rng.normal(size=(m, 2))
            d[::3] = np.round(d[::3])
            d[1:2] = -0.0
            cells = np.sort(rng.choice(np.arange(1, n + 1), max(n // 2, 1), replace=False))
            want, want_cnt = K.median_at(knn, cells, where, d, n)
            got, cnt = tracking.median_exact(knn, cells, where, d, n)
            assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
            assert cnt.dtype == want_cnt.dtype and np.array_equal(cnt, want_cnt)


def test_tracks_same_with_the_kernels_of_large_frames(monkeypatch):
    """A movie tracked through the numba neighbour kernels (as frames of many cells are) and
    through numpy's (small frames) gives the same tracks."""
    seeds = lattice(jitter=1.0, seed=9)
    movie = np.stack([render(seeds + np.array([0.6, 0.2]) * t) for t in range(5)])
    assert movie[0].max() < tracking.KERNEL_MIN_CELLS  # numpy's path by default
    small = tracking.track(movie)
    monkeypatch.setattr(tracking, "KERNEL_MIN_CELLS", 0)
    large = tracking.track(movie)
    pd.testing.assert_frame_equal(small.tracks, large.tracks)
    assert np.array_equal(small.labels, large.labels)


def hard_frame():
    """Labels touching all four image borders, a cell in two separate pieces, absent ids
    (values not contiguous) and background pixels."""
    f = render(lattice(jitter=2.0, seed=4)).astype(np.int32)
    ids = np.unique(f)
    f[f == ids[len(ids) // 2]] = 9  # cell 9 now in two pieces (its own and another's)
    f[f == ids[len(ids) // 3]] = 0  # an absent id
    assert (f == 9).any()
    f[:, :3] = f[:, 3:4]  # cells reaching the left border with runs of one value
    f[10:20, 10:30] = 0
    return f


def test_raw_moments_equals_label_lut_then_dense_moments():
    f = hard_frame()
    hi = int(f.max())
    lut, raw = K.label_lut(f, hi)
    dense, area, sr, sc, border, box = dense_moments(f, lut, raw.size - 1)
    got = K.raw_moments(f, hi)
    for x, y in zip(got[:7], (lut, raw, area, sr, sc, border, box), strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)  # bit for bit
    assert np.array_equal(K.apply_lut(f, got[0]), dense)
    assert border[lut[9]] == (9 in np.r_[f[0], f[-1], f[:, 0], f[:, -1]])
    rows, cols = np.nonzero(f == 9)
    assert box[:, lut[9]].tolist() == [rows.min(), rows.max(), cols.min(), cols.max()]


@pytest.mark.parametrize("max_shift", [2, 9])
def test_view_iou_equals_numpy(max_shift):
    """The field-of-view IoU kernel against the numpy computation it replaced (largest
    overlap by a stable lexsort, out-of-view pixels by the margin scan), on the hard frame
    (cells on every border, a cell in two pieces, absent ids)."""
    prev = hard_frame()
    n = int(prev.max())
    cur = np.roll(prev, (2, -3), axis=(0, 1))
    rng = np.random.default_rng(max_shift)
    sr = rng.integers(-max_shift, max_shift + 1, n + 1)
    sc = rng.integers(-max_shift, max_shift + 1, n + 1)
    active = np.ones(n + 1, bool)
    a, b, ov, outside = overlap_table(prev, cur, sr, sc, active, n, 32)
    area = np.bincount(prev.ravel(), minlength=n + 1)
    carea = np.bincount(cur.ravel(), minlength=n + 1)
    area[0] = carea[0] = 0
    margin = max_shift + 1
    o = np.lexsort((ov, b))
    best = np.zeros(n + 1, np.int64)
    best[b[o]] = a[o]
    inb = carea - outside_counts(cur, -sr[best], -sc[best], n, margin)
    inb[best == 0] = carea[best == 0]
    ina = area - outside
    want = ov / np.maximum(ina[a] + inb[b] - ov, 1)
    got = K.view_iou(a, b, ov, ina, cur, carea, boxes_direct(cur, n), sr, sc)
    assert np.array_equal(got, want)
    assert (ina < area).any() and (inb < carea).any()  # cells do leave the view


def test_median_at_equals_numpy_medians():
    """median_at (values scattered from the measured cells, rows of the listed cells only)
    equals numpy's median of the valid neighbours, with cells that have no measured
    neighbour."""
    rng = np.random.default_rng(2)
    n = 80
    r, c = rng.uniform(0, 100, n), rng.uniform(0, 100, n)
    knn = K.knn_grid(r, c, 7) + 1
    where = np.sort(rng.choice(np.arange(1, n + 1), 25, replace=False))
    d = rng.normal(size=(25, 2))
    cells = np.sort(rng.choice(np.arange(1, n + 1), 50, replace=False))
    values = np.zeros((n + 1, 2))
    values[where] = d
    valid = np.zeros(n + 1, bool)
    valid[where] = True
    want, want_cnt = median_rows(knn[cells - 1], values, valid)
    got, cnt = K.median_at(knn, cells, where, d, n)
    assert np.array_equal(cnt, want_cnt) and (cnt == 0).any()
    assert np.array_equal(got[cells], want)
    rest = np.setdiff1d(np.arange(n + 1), cells)
    assert np.all(got[rest] == 0)


@pytest.mark.parametrize("max_shift", [0, 4, 15])
def test_overlap_boxes_equals_table_and_cells(max_shift):
    """overlap_boxes with slots is overlap_table with the same cells active (same pairs in the
    same order, same out-of-view counts), also when a cell meets more cells than the slots;
    without slots it is overlap_cells summed per pair and sorted by code. On the hard frame:
    cells on every border, a cell in two pieces, absent ids."""
    prev = hard_frame()
    n = int(prev.max())
    cur = np.roll(render(lattice(jitter=2.0, seed=7)), (1, 2), axis=(0, 1)).astype(np.int32)
    nb = int(cur.max())
    rng = np.random.default_rng(max_shift + 1)
    sr = rng.integers(-max_shift, max_shift + 1, n + 1)
    sc = rng.integers(-max_shift, max_shift + 1, n + 1)
    box = boxes_direct(prev, n)
    present = np.flatnonzero(box[1] >= box[0])
    cells = np.sort(rng.choice(present[present > 0], present.size // 2, replace=False))
    active = np.zeros(n + 1, bool)
    active[cells] = True
    for slots in (32, 2):
        want = overlap_table(prev, cur, sr, sc, active, nb, slots)
        got = K.overlap_boxes(prev, cur, sr, sc, cells, box, nb, slots)
        for x, y in zip(got[:3], want[:3], strict=True):
            assert np.array_equal(x, y)
        assert np.array_equal(got[3][active], want[3][active])
    code, count = overlap_cells(prev, cur, sr, sc, cells, box, nb)
    u, inv = np.unique(code, return_inverse=True)
    ov = np.bincount(inv, weights=count).astype(np.int64)
    a, b, c, _ = K.overlap_boxes(prev, cur, sr, sc, cells, box, nb, 0)
    assert np.array_equal(a, u // (nb + 1)) and np.array_equal(b, u % (nb + 1))
    assert np.array_equal(c, ov)


def test_row_runs_decode_to_the_frame():
    """The run-length code (row_runs, and the one raw_moments records in its pass) decodes
    to the dense frame."""
    f = hard_frame()
    lut, *_, runs = K.raw_moments(f, int(f.max()))
    dense = K.apply_lut(f, lut)
    for ptr, start, value in (runs, row_runs(dense)):
        out = np.full(f.shape, -1)
        for r in range(f.shape[0]):
            q = np.arange(ptr[r], ptr[r + 1])
            ends = np.r_[start[q][1:], f.shape[1]]
            for s0, s1, v in zip(start[q], ends, value[q], strict=True):
                out[r, s0:s1] = v
        assert np.array_equal(out, dense)
    assert np.array_equal(runs[0], row_runs(dense)[0])


@pytest.mark.parametrize("max_shift", [0, 3, 40])
def test_overlap_runs_table_equals_overlap_table(max_shift):
    """Run-by-run overlaps give overlap_table's pairs in its order and its out-of-view counts,
    with slots that truncate, shifts past the image border, and runs landing on many runs."""
    prev = hard_frame()
    cur = np.roll(render(lattice(jitter=2.0, seed=8)), (1, 2), axis=(0, 1)).astype(np.int32)
    n, nb = int(prev.max()), int(cur.max())
    rng = np.random.default_rng(max_shift + 2)
    sr = rng.integers(-max_shift, max_shift + 1, n + 1)
    sc = rng.integers(-max_shift, max_shift + 1, n + 1)
    active = rng.random(n + 1) < 0.8
    h, w = prev.shape
    for slots in (32, 3):
        want = overlap_table(prev, cur, sr, sc, active, nb, slots)
        got = K.overlap_runs_table(row_runs(prev), row_runs(cur), h, w, sr, sc, active,
                                   nb, slots)
        for x, y in zip(got, want, strict=True):
            assert np.array_equal(x, y)
    cells = np.flatnonzero(active[1:]) + 1
    code, cnt = overlap_cells(prev, cur, sr, sc, cells, boxes_direct(prev, n), nb)
    u, inv = np.unique(code, return_inverse=True)
    a, b, c, _ = K.overlap_runs_table(row_runs(prev), row_runs(cur), h, w, sr, sc, active,
                                      nb, 64, True)  # all pairs, sorted by code
    assert np.array_equal(a * (nb + 1) + b, u)
    assert np.array_equal(c, np.bincount(inv, weights=cnt).astype(np.int64))


def test_assignment_csr_equals_the_coo_built_matrix():
    """The augmented assignment matrix built in the kernel equals the one scipy builds from
    COO triplets (values, column order, row pointers), with sparse, repeated cell numbers."""
    rng = np.random.default_rng(4)
    code = np.unique(rng.integers(0, 40 * 1000, 120))
    a, b = 7 * (code // 1000) + 3, code % 1000  # distinct pairs, gaps in both numberings
    w = rng.random(a.size)
    data, indices, indptr, ia, ib, na, nb = K.assignment_csr(a, b, w)
    ua, ia2 = np.unique(a, return_inverse=True)
    ub, ib2 = np.unique(b, return_inverse=True)
    assert np.array_equal(ia, ia2) and np.array_equal(ib, ib2)
    assert (na, nb) == (ua.size, ub.size)
    m = a.size
    rows = np.concatenate([ia2, np.arange(na), na + ib2, na + np.arange(nb)])
    cols = np.concatenate([ib2, nb + np.arange(na), nb + ia2, np.arange(nb)])
    cost = np.concatenate([2.0 - w, np.full(na, 1.5), np.ones(m), np.full(nb, 1.5)])
    g = csr_matrix((cost, (rows, cols)), shape=(na + nb, na + nb))
    assert np.array_equal(indptr, g.indptr) and np.array_equal(indices, g.indices)
    assert np.array_equal(data, g.data)


def test_best_per_pair_equals_lexsort():
    """Largest IoU per pair code (the first of equal IoUs) as lexsort((-iou, code)) and each
    code's first row, with many repeated codes and tied IoUs."""
    rng = np.random.default_rng(6)
    code = rng.integers(0, 60, 400)
    iou = rng.integers(0, 5, 400) / 4.0  # many ties
    ov = np.arange(400)
    o = np.lexsort((-iou, code))
    first = np.r_[True, code[o][1:] != code[o][:-1]]
    got = K.best_per_pair(code // 7, code % 7, 6, ov, iou)  # code = a * 7 + b, b <= 6
    for x, y in zip(got, (code[o][first], ov[o][first], iou[o][first]), strict=True):
        assert np.array_equal(x, y)


def test_key_then_longest_equals_lexsort():
    """By (index, i, j), then longest first with NaN lengths last and equal lengths in input
    order, as np.lexsort((-length, j, i, index)); keys repeated many times, tied and NaN
    lengths."""
    rng = np.random.default_rng(9)
    idx, ci, cj = rng.integers(0, 4, 2000), rng.integers(0, 9, 2000), rng.integers(0, 9, 2000)
    length = rng.integers(0, 6, 2000).astype(float)
    length[rng.random(2000) < 0.1] = np.nan
    length[rng.random(2000) < 0.05] = -0.0
    assert np.array_equal(K.key_then_longest(idx, ci, cj, length),
                          np.lexsort((-length, cj, ci, idx)))
