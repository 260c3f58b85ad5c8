"""Tests of sim.imaging: fields of view, boundary jitter, missed and spurious boundaries, frames."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from tissuestress.junctions import graph
from tissuestress.sim import imaging as im
from tissuestress.sim import random_state, render


@pytest.fixture(scope="module")
def tissue():
    st = random_state(64, seed=3)
    return st, render(st, 20), render(st, 20, boundary_width=1)


def _components(n_ids, pairs):
    """Union-find over label ids (independent of scipy's connected components)."""
    parent = {}

    def find(a):
        parent.setdefault(a, a)
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in pairs:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return {k: find(k) for k in list(parent)}


# ----------------------------------------------------------------------------- adjacency


def test_adjacent_pairs_across_lines_up_to_max_gap():
    lab = np.zeros((6, 20), np.int32)
    lab[:, 0:4] = 1
    lab[:, 6:10] = 2  # 2-px line between 1 and 2
    lab[:, 15:20] = 3  # 5-px gap between 2 and 3: background, not a line
    assert im.adjacent_pairs(lab).tolist() == [[1, 2]]
    assert im.adjacent_pairs(lab, max_gap=5).tolist() == [[1, 2], [2, 3]]
    assert im.adjacent_pairs(lab, max_gap=0).tolist() == []
    # diagonal-only contact is no contact; a column contact is
    lab2 = np.array([[1, 0], [0, 2]])
    assert im.adjacent_pairs(lab2, max_gap=0).tolist() == []
    assert im.adjacent_pairs(np.array([[1], [4]]), max_gap=0).tolist() == [[1, 4]]


def test_adjacent_pairs_match_voronoi_neighbours(tissue):
    st, lab, lab_lines = tissue
    from tissuestress.sim import triangulate

    true = {tuple(p + 1) for p in triangulate(st).neighbour_pairs()}
    for img in (lab, lab_lines):
        found = {tuple(p) for p in im.adjacent_pairs(img)}
        # the image is the box cut open and pixelated: nearly every contact found is a true
        # neighbour pair (pixels can touch across a vertex next to a very short edge) and
        # nearly all true pairs are found (not those meeting only across the box sides)
        assert len(found - true) <= 0.02 * len(true)
        assert len(found & true) >= 0.95 * len(true)


# ----------------------------------------------------------------------------- merges


def test_merge_fraction_zero_and_one(tissue):
    _, lab, _ = tissue
    same = im.merge_boundaries(lab, 0.0, seed=1)
    assert np.array_equal(same, lab) and same is not lab
    one = im.merge_boundaries(lab, 1.0, seed=1)
    # every contact removed: the connected tissue is one cell with the smallest label
    assert np.unique(one).tolist() == [1]


def test_merge_groups_equal_union_find(tissue):
    _, lab, _ = tissue
    out, pairs = im.merge_boundaries(lab, 0.2, seed=7, return_pairs=True)
    comp = _components(lab.max(), pairs)
    expect = lab.copy()
    for k, root in comp.items():
        expect[lab == k] = root
    assert np.array_equal(out, expect)
    assert out.dtype == lab.dtype
    assert set(np.unique(out)) <= set(np.unique(lab))


def test_merge_fraction_is_binomial():
    lab = render(random_state(400, seed=1), 12)
    n_pairs = len(im.adjacent_pairs(lab))
    counts = [len(im.merge_boundaries(lab, 0.1, seed=s, return_pairs=True)[1])
              for s in range(5)]
    mean, sd = 0.1 * n_pairs, np.sqrt(n_pairs * 0.09 / 5)
    assert abs(np.mean(counts) - mean) < 4 * sd


def test_merge_with_lines_removes_the_junction(tissue):
    _, _, lab = tissue
    out, pairs = im.merge_boundaries(lab, 0.1, seed=2, return_pairs=True)
    assert len(pairs) > 0
    g = graph.extract(out)
    found = {tuple(p) for p in g.edge_cells}
    comp = _components(lab.max(), pairs)
    for a, b in pairs:
        assert (comp[int(a)], comp[int(b)]) not in found
    # the missed line is filled: fewer 0-pixels, and no 0-pixel lies between two pixels of a
    # merged group along a row in a run of <= 3
    assert (out == 0).sum() < (lab == 0).sum()
    roots = set(comp.values())
    row = out[:, :-2], out[:, 1:-1], out[:, 2:]
    bad = (row[1] == 0) & (row[0] == row[2]) & np.isin(row[0], list(roots))
    assert not bad.any()


# ----------------------------------------------------------------------------- splits


def test_split_square_cell_in_equal_halves():
    lab = np.zeros((30, 30), np.int32)
    lab[5:25, 5:25] = 4  # a 20 x 20 square cell; any line through its centre halves it
    lab[:, 26:] = 9
    for seed in range(10):
        out, cut = im.split_cells(lab, 1.0, seed=seed, return_cells=True)
        assert cut.tolist() == [4, 9] or cut.tolist() == [4]  # 9 is 30 x 4 >= 16 px: cut too
        a = (out == 4).sum()
        b = (out == 10).sum()
        assert a + b == 400
        assert abs(a - b) <= 2 * 20 * 0.75  # a digital line: at most ~one pixel row of slack
        for k in (4, 10):
            assert ndimage.label(out == k)[1] == 1  # each half is connected


def test_split_line_width_min_area_and_dtype():
    lab = np.zeros((40, 40), np.uint8)
    lab[:, :20] = 1
    lab[:, 20:] = 255
    lab[0:3, 0:3] = 7  # 9 px < min_area: never cut
    out, cut = im.split_cells(lab, 1.0, seed=0, line_width=2, return_cells=True)
    assert 7 not in cut.tolist()
    assert out.dtype == np.int64  # 255 + 1 does not fit in uint8
    assert set(np.unique(out)) == {0, 1, 7, 255, 256, 257}
    assert (out == 0).sum() > 0  # the drawn lines
    none = im.split_cells(lab, 0.0, seed=0)
    assert np.array_equal(none, lab)


def test_split_adds_edges_to_the_graph(tissue):
    _, lab, _ = tissue
    out, cut = im.split_cells(lab, 0.2, seed=4, return_cells=True)
    assert len(np.unique(out)) == len(np.unique(lab)) + len(cut)
    # a cut through a cell adds one edge and cuts two edges in two: +3 edges each, minus the
    # few cut cells on the image border
    de = graph.extract(out).n_edges - graph.extract(lab).n_edges
    assert 2 * len(cut) <= de <= 3 * len(cut)


# ----------------------------------------------------------------------------- warp


def test_warp_zero_is_identity_and_seeded(tissue):
    _, lab, _ = tissue
    assert np.array_equal(im.warp_boundaries(lab, 0.0, seed=1), lab)
    a = im.warp_boundaries(lab, 1.5, seed=11)
    b = im.warp_boundaries(lab, 1.5, seed=11)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, im.warp_boundaries(lab, 1.5, seed=12))
    assert set(np.unique(a)) <= set(np.unique(lab))


@pytest.mark.parametrize("amp", [0.5, 2.0])
def test_warp_moves_a_straight_boundary_by_the_amplitude(amp):
    # two half-planes split at column 100: the boundary's column per row moves by the field's
    # x component, r.m.s. amp / sqrt(2) (nearest-pixel resampling adds ~1/sqrt(12) px)
    lab = np.ones((400, 200), np.int32)
    lab[:, 100:] = 2
    dev = []
    for seed in range(4):
        out = im.warp_boundaries(lab, amp, correlation=4.0, seed=seed)
        edge = (out == 1).sum(axis=1)  # boundary column of each row (one crossing)
        dev.append(edge - 100)
    rms = np.sqrt(np.mean(np.concatenate(dev) ** 2))
    expect = np.sqrt(amp**2 / 2 + 1 / 12)
    assert 0.75 * expect < rms < 1.25 * expect


# ----------------------------------------------------------------------------- field of view


def test_crop_and_centred_window(tissue):
    st, lab, _ = tissue
    origin, shape = im.centred_window(lab.shape, 20, 25)
    assert shape == (100, 100)
    win = im.crop(lab, origin, shape)
    assert win.shape == (100, 100)
    assert np.array_equal(win, lab[origin[0]:origin[0] + 100, origin[1]:origin[1] + 100])
    # about 25 cells' area in view: cells whose pixels lie inside, weighted by the fraction
    ids, counts = np.unique(win, return_counts=True)
    assert abs(counts.sum() / (20 * 20) - 25) < 1e-9
    assert 25 <= ids.size <= 25 + 4 * 5 + 4  # plus the cells cut by the sides
    movie = np.stack([lab, lab])
    assert im.crop(movie, origin, shape).shape == (2, 100, 100)
    g = graph.extract(win)
    assert g.border.any() and g.interior.any()
    with pytest.raises(ValueError, match="do not fit"):
        im.crop(lab, (100, 100), (100, 100))
    with pytest.raises(ValueError, match="does not fit"):
        im.centred_window(lab.shape, 20, 100)


# ----------------------------------------------------------------------------- frames


def test_drop_and_duplicate_frame():
    movie = np.arange(5)[:, None, None] * np.ones((5, 2, 3), np.int32)
    out, src = im.drop_frame(movie, 2)
    assert src.tolist() == [0, 1, 3, 4]
    assert out[:, 0, 0].tolist() == [0, 1, 3, 4]
    out, src = im.duplicate_frame(movie, -1)
    assert src.tolist() == [0, 1, 2, 3, 4, 4]
    out, src = im.duplicate_frame(movie, 1)
    assert out[:, 0, 0].tolist() == [0, 1, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="not in a movie"):
        im.drop_frame(movie, 5)
    with pytest.raises(ValueError, match="at least 2"):
        im.drop_frame(movie[:1], 0)


def test_degrade_movie_streams_are_per_frame(tissue):
    _, lab, _ = tissue
    movie = np.stack([lab, lab, lab])
    kw = dict(warp=1.0, merge=0.05, split=0.05)
    full = im.degrade_movie(movie, seed=5, **kw)
    part = im.degrade_movie(movie[:2], seed=5, **kw)
    assert np.array_equal(full[1], part[1])
    assert not np.array_equal(full[0], full[1])  # independent errors in each frame
    assert np.array_equal(im.degrade(lab), lab)


def test_bad_input_messages():
    with pytest.raises(ValueError, match="fraction"):
        im.merge_boundaries(np.ones((3, 3), int), 1.5)
    with pytest.raises(ValueError, match="2-D"):
        im.split_cells(np.ones((2, 3, 3), int), 0.1)
    with pytest.raises(ValueError, match="integer labels"):
        im.warp_boundaries(np.ones((3, 3)), 1.0)
    with pytest.raises(ValueError, match="negative"):
        im.adjacent_pairs(-np.ones((3, 3), int))
    with pytest.raises(ValueError, match="amplitude"):
        im.warp_boundaries(np.ones((3, 3), int), -1)


# ----------------------------------------------------------------------------- render options


def test_render_options_call_the_imaging_models(tissue):
    from tissuestress.sim import render_movie

    st, lab, lab_lines = tissue
    o, s = im.centred_window(lab.shape, 20, 25)
    assert np.array_equal(render(st, 20, fov=25), im.crop(lab, o, s))
    assert np.array_equal(render(st, 20, fov=((3, 5), (40, 50))), lab[3:43, 5:55])
    kw = dict(warp=1.0, merge=0.05, split=0.05)
    got = render(st, 20, seed=3, **kw)
    assert np.array_equal(got, im.degrade(lab, seed=np.random.default_rng(3), **kw))
    # with boundary lines the splits draw lines of the same width
    got = render(st, 20, boundary_width=1, split=0.1, seed=4)
    assert np.array_equal(got, im.split_cells(lab_lines, 0.1, np.random.default_rng(4),
                                              line_width=1))
    movie = render_movie([st, st], 20, seed=0, merge=0.1, fov=36)
    assert movie.shape == (2, 120, 120) and not np.array_equal(movie[0], movie[1])
