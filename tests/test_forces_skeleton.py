"""Skeleton-native junction graphs (vertices on branch pixels, junctions traced along the
lines), arcs fitted to the traced pixels, and force inference on the published wing image."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile

from tissuestress.io import bfi
from tissuestress.junctions import graph
from tissuestress.stress import forces


def _plus_in_a_frame(spur=True):
    """A square frame of 1-px lines with a '+' inside: one 4-fold vertex, four T vertices on
    the frame, eight junctions, four quadrant cells and the ring outside the frame."""
    sk = np.zeros((50, 50), np.uint8)
    sk[5, 5:46] = sk[45, 5:46] = sk[5:46, 5] = sk[5:46, 45] = 255
    sk[25, 5:46] = sk[5:46, 25] = 255
    if spur:
        sk[10:14, 35] = 255  # a dangling line inside the top-right quadrant
    return sk


def test_trace_finds_branch_pixels_and_traces_lines():
    """Crossing number >= 3 puts the vertices on the branch pixels (the 4-fold centre, the
    four T's; the frame's corners are not vertices); the spur is pruned; each junction's
    path runs along the line pixels between its ends, with a quadrant on each side."""
    tr = graph.trace_skeleton(_plus_in_a_frame())
    got = {tuple(p) for p in tr.nodes}
    assert got == {(25, 25), (5, 25), (45, 25), (25, 5), (25, 45)}
    assert tr.edges.shape == (8, 2) and tr.n_pruned >= 1
    deg = np.bincount(tr.edges.ravel())
    centre = [i for i, p in enumerate(tr.nodes) if tuple(p) == (25, 25)][0]
    assert deg[centre] == 4 and sorted(deg) == [3, 3, 3, 3, 4]
    for (a, b), path, cells in zip(tr.edges, tr.paths, tr.edge_cells, strict=True):
        assert tuple(path[0]) == tuple(tr.nodes[a]) and tuple(path[-1]) == tuple(tr.nodes[b])
        assert np.abs(np.diff(path, axis=0)).max() == 1  # 8-connected steps
        assert cells[0] != cells[1] and cells.min() > 0
    # the spokes are straight 20-px lines
    spokes = [k for k, e in enumerate(tr.edges) if centre in e]
    assert all(len(tr.paths[k]) == 21 for k in spokes)


def _digital(xy):
    px = np.round(xy).astype(int)
    px = px[np.r_[True, np.any(np.diff(px, axis=0) != 0, axis=1)]]
    return np.column_stack([-px[:, 1], px[:, 0]])  # (row, col), y = -row


def _trace_of(paths):
    n = len(paths)
    return graph.SkeletonTrace(
        nodes=np.zeros((2 * n, 2), np.int64), edges=np.arange(2 * n).reshape(n, 2),
        paths=tuple(paths), edge_cells=np.tile([1, 2], (n, 1)),
        labels=np.zeros((1, 1), np.int32), node_border=np.zeros(2 * n, bool),
        node_background=np.zeros(2 * n, bool), n_pruned=0)


def test_arc_fit_recovers_curvature_and_leaves_digital_lines_straight():
    """Digitised 60-degree arcs of radius 20-80 px: curvature within 10 %, flagged curved,
    end tangents within 3 degrees of the circle's; 200 digital straight lines of random
    angle, offset and length 8-40 px: at most 2 % called curved (a plain BIC test calls
    about half of them curved)."""
    rng = np.random.default_rng(0)
    for R in (20.0, 40.0, 80.0):
        th = np.linspace(0.0, np.pi / 3, 4000)
        xy = np.column_stack([100 + R * np.cos(th), 100 + R * np.sin(th)])
        k, tang, curved, rms = graph.fit_arcs(_trace_of([_digital(xy)]))
        assert curved[0] and abs(k[0]) * R == pytest.approx(1.0, abs=0.1)
        # counter-clockwise arc from angle 0: the tangent at the start points along +y
        assert np.degrees(np.arccos(np.clip(tang[0, 0] @ [0.0, 1.0], -1, 1))) < 3.0
        assert rms[0] < 0.5
    flagged = []
    for _ in range(200):
        a, L = rng.uniform(0, np.pi), rng.uniform(8, 40)
        s = np.linspace(0, L, 3000)
        xy = np.column_stack([50 + s * np.cos(a), 50 + s * np.sin(a)]) + rng.uniform(0, 1, 2)
        k, tang, curved, _ = graph.fit_arcs(_trace_of([_digital(xy)]))
        flagged.append(curved[0])
        if not curved[0]:
            c = tang[0, 0]
            assert np.allclose(tang[0, 1], -c)
    assert np.mean(flagged) <= 0.02


@pytest.fixture(scope="module")
def wing(real_data):
    d = real_data / "ishihara_bfi_sample"
    if not (d / "sample.tif").exists():
        pytest.skip("the published sample image is absent")
    return (tifffile.imread(d / "sample.tif"), bfi.read_vdat(d / "VDat_sample.txt"),
            bfi.read_tp(d / "VDat_sample_TP.txt"))


def test_skeleton_graph_reproduces_the_published_graph_and_tensions(wing):
    """On the published wing skeleton, every non-border vertex of the published graph is a
    vertex of the skeleton graph at the same pixel and every interior published junction is
    one of its junctions; force inference on the whole image (defaults: chords) gives the
    published tensions of those junctions with r >= 0.96 (measured 0.973; the label front
    end gives 0.785)."""
    im, vd, tp = wing
    g = graph.skeleton_graph(im)
    key = {(float(x), float(y)): i for i, (x, y) in enumerate(g.vertices)}
    vmap = np.array([key.get((float(x), float(y)), -1) for x, y in vd.vertices])
    assert (vmap[~vd.vertex_ext] >= 0).all()
    ekey = {tuple(e): k for k, e in enumerate(np.sort(g.edges, axis=1))}
    inner = np.flatnonzero(~vd.edge_ext)
    emap = np.array([ekey.get(tuple(sorted(vmap[vd.edges[k]])), -1) for k in inner])
    assert (emap >= 0).all()
    fr = forces.infer(g, warn=False)
    assert fr.ok and fr.n_merged == 0
    t = fr.tension[emap]
    assert np.isfinite(t).all()
    assert np.corrcoef(t, tp.tension[inner])[0, 1] >= 0.96


def test_free_edges_balance_the_colony_boundary():
    """A '+' in a square drawn in a large empty image is a 4-cell colony in a medium. With
    free_edges the 4 cell-medium junctions are kept (cell 0), the T vertices on the boundary
    are balanced, every tension is inferred, and the 4-fold symmetry holds: the spokes share
    one tension, the boundary junctions another; the medium is never a closed cell."""
    sk = np.zeros((200, 200), np.uint8)
    sk[80, 80:121] = sk[120, 80:121] = sk[80:121, 80] = sk[80:121, 120] = 255
    sk[100, 80:121] = sk[80:121, 100] = 255
    g0 = graph.skeleton_graph(sk)
    assert g0.n_edges == 4 and not (g0.edge_cells == 0).any()
    g = graph.skeleton_graph(sk, free_edges=True)
    medium = (g.edge_cells == 0).any(axis=1)
    assert g.n_edges == 8 and medium.sum() == 4
    net = forces.network(g)
    assert net.balanced.sum() == 5 and not net.cell_closed[net.cell_ids == 0].any()
    fr = forces.infer(g, warn=False)
    assert np.isfinite(fr.tension).all()
    np.testing.assert_allclose(fr.tension[~medium], fr.tension[~medium][0], rtol=1e-6)
    np.testing.assert_allclose(fr.tension[medium], fr.tension[medium][0], rtol=1e-6)
