"""tissuestress.junctions.graph on real third-party segmentations (skipped when the data are absent)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from tissuestress import io
from tissuestress.junctions import graph

# per-frame label counts stated in ../shared/data/real/README.md (independent of this code)
EPITOOLS_LABELS = [90, 80, 83, 82, 81, 80, 77, 69]


def neighbour_pairs(lab, reach):
    """Label pairs (i < j) with pixels within chessboard distance ``reach`` of each other."""
    h, w = lab.shape
    pairs = set()
    for dr in range(0, reach + 1):
        for dc in range(-reach, reach + 1):
            if dr == 0 and dc <= 0:
                continue
            a = lab[: h - dr, max(0, -dc): w - max(0, dc)]
            b = lab[dr:, max(0, dc): w + min(0, dc)]
            m = (a > 0) & (b > 0) & (a != b)
            lo = np.minimum(a[m], b[m])
            hi = np.maximum(a[m], b[m])
            pairs.update(zip(lo.tolist(), hi.tolist(), strict=True))
    return pairs


def euler_defect(g):
    """(E - V + C) of the interior subgraph minus the number of cells enclosed by it."""
    e = g.edges[g.interior]
    used = np.unique(e)
    idx = np.searchsorted(used, e)
    n = used.size
    adj = coo_matrix((np.ones(len(idx)), (idx[:, 0], idx[:, 1])), shape=(n, n))
    n_comp, _ = connected_components(adj, directed=False)
    faces = len(e) - n + n_comp  # bounded faces of a planar graph
    outside_cells = set(g.edge_cells[~g.interior].ravel().tolist())
    enclosed = set(g.edge_cells[g.interior].ravel().tolist()) - outside_cells
    return faces - len(enclosed)


def check_frame(g, lab, reach):
    inner = ~(g.vertex_border | g.vertex_background)
    deg = g.vertex_degree[inner]
    assert 2.95 <= deg.mean() <= 3.08 and deg.min() >= 3
    assert euler_defect(g) == 0
    real = neighbour_pairs(lab, reach)
    assert all(tuple(p) in real for p in g.edge_cells[g.interior].tolist())
    h, w = lab.shape
    assert (g.vertices[:, 0] >= -0.5).all() and (g.vertices[:, 0] <= w - 0.5).all()
    assert (g.vertices[:, 1] <= 0.5).all() and (g.vertices[:, 1] >= -(h - 0.5)).all()
    assert (g.length[g.interior] > 0).all()


@pytest.fixture(scope="module")
def forsys(real_data):
    files = [real_data / "forsys_in_vivo" / f"t_{i}.tif" for i in range(5)]
    if not all(f.exists() for f in files):
        pytest.skip("forsys_in_vivo frames absent")
    return io.read_frames(files)


@pytest.fixture(scope="module")
def epitools(real_data):
    path = real_data / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif"
    if not path.exists():
        pytest.skip("epitools_wingdisc movie absent")
    return io.read_frames(path)


def test_forsys_skeleton_movie(forsys):
    assert forsys.shape[0] == 5
    for lab in forsys:
        g = graph.extract(lab)
        assert g.n_cells == 48  # README: 48 cells
        assert g.n_line_pixels > 0 and g.n_background_pixels > 0  # 1-px lines, outside dropped
        # the tissue is an island: its rim touches background, not the image border
        assert g.background.sum() >= 15 and not g.border.any()
        assert 80 <= g.interior.sum() <= 110
        check_frame(g, lab, reach=2)


def test_epitools_label_movie(epitools):
    assert epitools.shape[0] == 8
    counts = []
    for lab in epitools:
        g = graph.extract(lab)
        counts.append(g.n_cells)
        assert g.n_line_pixels == 0  # touching labels
        check_frame(g, lab, reach=1)
        # most cells are enclosed: interior edges about 3 per cell minus the rim
        assert 2.0 * g.n_cells <= g.interior.sum() <= 3.0 * g.n_cells
    assert counts == EPITOOLS_LABELS


def test_edge_table_on_real_movie(forsys):
    t = graph.edge_table(forsys, pixel_size=0.5)
    assert set(t.frame) == set(range(5)) and (t.cell_i < t.cell_j).all()
    assert ((t.angle >= 0) & (t.angle < 180)).all()
    # the same junctions persist: interior edges per frame vary by a few only
    per = t[t.interior].groupby("frame").size()
    assert per.max() - per.min() <= 6
