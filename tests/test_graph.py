"""tissuestress.junctions.graph: analytic cases, hard cases, accuracy against exact Voronoi geometry."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree

from tests._helpers import angle_error, ks_distance, match_edges, render_voronoi
from tests._helpers import nearest_labels as nearest
from tissuestress import io
from tissuestress.junctions import graph


def edge_set(g, decimals=6):
    """Edges as a set of (cell_i, cell_j, sorted rounded end points)."""
    out = set()
    for (a, b), (ci, cj) in zip(g.edges, g.edge_cells, strict=True):
        p = tuple(sorted([tuple(np.round(g.vertices[a], decimals)),
                          tuple(np.round(g.vertices[b], decimals))]))
        out.add((int(ci), int(cj), p))
    return out


def boundary_distance(R):
    """Distance (px) of every pixel centre to the bisector of its two nearest centres."""
    box = np.sqrt(len(R.points))
    n = R.labels.shape[0]
    centres = (np.arange(n) + 0.5) / R.scale
    xx, yy = np.meshgrid(centres, box - centres)
    q = np.column_stack([xx.ravel(), yy.ravel()])
    d, _ = cKDTree(R.points, boxsize=box).query(q, k=2)
    # |p - c2|^2 - |p - c1|^2 = 2 |c1 - c2| dist; |c1 - c2| >= d1 + d2 - ... use the exact pair
    _, idx = cKDTree(R.points, boxsize=box).query(q, k=2)
    sep = R.points[idx[:, 1]] - R.points[idx[:, 0]]
    sep -= box * np.round(sep / box)
    dist = (d[:, 1] ** 2 - d[:, 0] ** 2) / (2 * np.hypot(sep[:, 0], sep[:, 1]))
    return (dist * R.scale).reshape(n, n)


def one_sided_lines(lab):
    b = np.zeros(lab.shape, bool)
    b[:, :-1] |= lab[:, :-1] != lab[:, 1:]
    b[:-1] |= lab[:-1] != lab[1:]
    return b


# ----------------------------------------------------------------------------- analytic cases


def test_t_junction_exact_positions_and_flags():
    lab = np.array([[1, 1, 2, 2], [1, 1, 2, 2], [3, 3, 3, 3]])
    g = graph.extract(lab, refine=False)
    t = g.table().sort_values(["cell_i", "cell_j"]).reset_index(drop=True)
    assert t[["cell_i", "cell_j"]].values.tolist() == [[1, 2], [1, 3], [2, 3]]
    # pixel (r, c) centred at (c, -r): the A|B crack runs along x = 1.5 from y = 0.5 to -1.5
    np.testing.assert_allclose(sorted([t.y0[0], t.y1[0]]), [-1.5, 0.5])
    np.testing.assert_allclose([t.x0[0], t.x1[0]], [1.5, 1.5])
    np.testing.assert_allclose(t.length, [2.0, 2.0, 2.0])
    np.testing.assert_allclose(t.angle, [90.0, 0.0, 0.0])
    assert t.border.all() and not t.background.any() and not t.interior.any()
    assert g.n_cells == 3 and g.n_vertices == 4
    assert sorted(g.vertex_degree.tolist()) == [1, 1, 1, 3]


def test_orientation_up_right_is_between_0_and_90_degrees():
    r, c = np.indices((40, 40))
    lab = np.where(r + c < 40, 1, 2)  # boundary runs from bottom-left to top-right on screen
    lab[30:, 30:] = 3
    for refine in (False, True):
        g = graph.extract(lab, refine=refine)
        t = g.table()
        a = t.angle[(t.cell_i == 1) & (t.cell_j == 2)].to_numpy()
        assert a.size == 1 and 40.0 < a[0] < 50.0


@pytest.mark.parametrize("refine", [False, True])
def test_square_lattice_four_fold_vertices(refine):
    lab = np.kron(np.arange(1, 26).reshape(5, 5), np.ones((10, 10), int))
    g = graph.extract(lab, refine=refine)
    inner = ~(g.vertex_border | g.vertex_background)
    assert inner.sum() == 16 and (g.vertex_degree[inner] == 4).all()
    assert g.n_merged == 0  # 2x2 windows with four labels: 4-fold directly
    assert g.interior.sum() == 24
    np.testing.assert_allclose(g.length[g.interior], 10.0)
    a = g.angle[g.interior]
    assert (np.minimum(angle_error(a, 0.0), angle_error(a, 90.0)) < 1e-9).all()
    assert ((a >= 0) & (a < 180)).all()


def _rotated_lattice(angle_deg=10.0, spacing=15.3, size=150):
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    ij = np.array([(i, j) for i in range(-3, 14) for j in range(-3, 14)], float)
    centres = (ij + 0.37) @ rot.T * spacing + np.array([0.0, -size])
    return nearest(centres, (size, size))


def test_rotated_square_lattice_pixelated_four_fold_vertices_are_merged():
    lab = _rotated_lattice()
    g = graph.extract(lab, refine=False)  # merge every one-crack edge
    inner = ~(g.vertex_border | g.vertex_background)
    assert inner.sum() >= 80
    assert (g.vertex_degree[inner] == 4).all()
    assert g.n_merged >= 0.25 * inner.sum()  # most 4-fold vertices pixelate to two corners
    gr = graph.extract(lab)  # default: merge when the refined corners (nearly) coincide
    inner = ~(gr.vertex_border | gr.vertex_background)
    assert np.mean(gr.vertex_degree[inner] == 4) >= 0.9
    # whatever is not merged is a sub-pixel edge, never a spurious long one
    L = gr.length[gr.interior]
    assert ((L < 1.0) | (np.abs(L - 15.3) < 0.5)).all()
    long_ = gr.interior & (gr.length > 5)
    err = np.minimum(angle_error(gr.angle[long_], 10.0), angle_error(gr.angle[long_], 100.0))
    assert np.median(err) < 0.5 and np.median(np.abs(gr.length[long_] / 15.3 - 1)) < 0.01


def _two_junctions(k):
    lab = np.zeros((20, 20), int)
    lab[:10, :10] = 1
    lab[:10, 10:] = 2
    lab[10:, : 10 + k] = 3
    lab[10:, 10 + k:] = 4
    return lab


@pytest.mark.parametrize("k", [1, 2])
def test_tiny_edges_kept_with_refinement(k):
    g = graph.extract(_two_junctions(k))
    t = g.table()
    e = t[(t.cell_i == 2) & (t.cell_j == 3)]
    assert len(e) == 1
    np.testing.assert_allclose(e.length, float(k), atol=1e-9)
    np.testing.assert_allclose(e.angle, 0.0, atol=1e-9)
    assert g.n_merged == 0


def test_one_crack_edge_merged_into_four_fold_without_refinement():
    g = graph.extract(_two_junctions(1), refine=False)
    assert g.n_merged == 1
    assert not ((g.edge_cells[:, 0] == 2) & (g.edge_cells[:, 1] == 3)).any()
    inner = ~(g.vertex_border | g.vertex_background)
    assert g.vertex_degree[inner].tolist() == [4]
    np.testing.assert_allclose(g.vertices[inner][0], [10.0, -9.5])
    g0 = graph.extract(_two_junctions(1), refine=False, merge_distance=0)
    assert g0.n_merged == 0 and ((g0.edge_cells[:, 0] == 2) & (g0.edge_cells[:, 1] == 3)).any()
    g4 = graph.extract(_two_junctions(0))  # a 4-label window: 4-fold without merging
    assert g4.n_merged == 0 and sorted(g4.vertex_degree.tolist())[-1] == 4


# ----------------------------------------------------------------------------- hard cases


def test_background_hole_inside_tissue():
    R = render_voronoi(100, 20.0, seed=4)
    lab = R.labels.copy()
    rr, cc = np.indices(lab.shape)
    disk = (rr - 100) ** 2 + (cc - 100) ** 2 <= 15**2
    lab[disk] = 0
    g = graph.extract(lab, refine=False, merge_distance=0)
    g_full = graph.extract(R.labels, refine=False, merge_distance=0)
    # the opening by a 7x7 square keeps all of the hole but its 1-px tips (then "line")
    assert g.n_background_pixels + g.n_line_pixels == disk.sum()
    assert g.n_line_pixels <= 8
    centre = np.array([100.0, -100.0])
    dist = np.linalg.norm(g.vertices - centre, axis=1)
    assert g.background.any()
    bg_edges = g.edges[g.background]
    assert (np.minimum(dist[bg_edges[:, 0]], dist[bg_edges[:, 1]]) <= 15 + 1.5).all()
    assert (dist >= 15 - 1.0).all()  # no vertex inside the hole
    # edges away from the hole are exactly those of the full tissue
    far = {e for e in edge_set(g_full)
           if min(np.hypot(p[0] - 100, p[1] + 100) for p in e[2]) > 15 + 3}
    assert far <= edge_set(g)
    assert not (g.interior & g.background).any()


def test_cells_touching_image_border():
    R = render_voronoi(64, 16.0, seed=2)
    g = graph.extract(R.labels, refine=False, merge_distance=0)
    h, w = R.labels.shape
    x, y = g.vertices[:, 0], g.vertices[:, 1]
    on_border = np.isclose(x, -0.5) | np.isclose(x, w - 0.5) | np.isclose(y, 0.5) | np.isclose(
        y, -(h - 0.5))
    np.testing.assert_array_equal(g.vertex_border, on_border)
    np.testing.assert_array_equal(g.border, on_border[g.edges].any(1))
    assert g.border.sum() > 10 and g.n_cells == len(np.unique(R.labels))
    assert (g.vertex_degree[g.vertex_border] <= 2).all()


def test_one_label_in_two_pieces():
    R = render_voronoi(30, 20.0, seed=3)
    lab = R.labels.copy()
    pts = R.points * R.scale
    k, m = 1, 1 + int(np.argmax(np.linalg.norm(pts - pts[0], axis=1)))  # two far-apart cells
    g0 = graph.extract(lab)
    lab[lab == k] = m
    g = graph.extract(lab)
    assert g.n_cells == g0.n_cells - 1
    renamed = set()
    for ci, cj, p in edge_set(g0):
        a, b = (m if ci == k else ci), (m if cj == k else cj)
        renamed.add((min(a, b), max(a, b), p))
    assert edge_set(g) == renamed  # both pieces keep all their edges, under one id
    assert (g.edge_cells == m).any(1).sum() == (g0.edge_cells == m).any(1).sum() + (
        g0.edge_cells == k).any(1).sum()


@pytest.mark.parametrize("width", [1, 3])
def test_boundary_lines_1_and_3_px(width):
    R = render_voronoi(100, 24.0, seed=6)
    if width == 1:  # 4-connected, on one side of the true boundary
        b = one_sided_lines(R.labels)
    else:  # the pixels within 1.5 px of the true boundary: 3 px wide, centred on it
        b = boundary_distance(R) < 1.5
    lab = np.where(b, 0, R.labels)
    g = graph.extract(lab)
    assert g.n_line_pixels == b.sum() and g.n_background_pixels == 0
    t = g.table()
    m = match_edges(R, t, min_length=5.0)
    assert m["found"].mean() >= 0.99
    f = m["found"]
    rel = np.abs(m["length"][f] - m["true_length"][f]) / m["true_length"][f]
    assert np.median(rel) < 0.05  # the lines hide up to 1.5 px of the true boundary
    true_pairs = {tuple(c) for c in R.cells}
    inter = t[t.interior]
    assert all((i, j) in true_pairs for i, j in zip(inter.cell_i, inter.cell_j, strict=True))


def test_eight_connected_skeleton_lines():
    from skimage.morphology import skeletonize
    from skimage.segmentation import find_boundaries

    R = render_voronoi(100, 24.0, seed=8)
    n = R.labels.shape[0]  # skeletonise the periodic tiling, so lines run through the border
    sk = skeletonize(find_boundaries(np.tile(R.labels, (3, 3)), mode="thick"))[n:2 * n, n:2 * n]
    # 8-connected: the skeleton has diagonal-only steps
    diag = sk[:-1, :-1] & sk[1:, 1:] & ~sk[:-1, 1:] & ~sk[1:, :-1]
    assert diag.sum() > 100
    lab = np.where(sk, 0, R.labels)
    g = graph.extract(lab)
    m = match_edges(R, g.table(), min_length=5.0)
    assert m["found"].mean() >= 0.99
    # the same skeleton through io.skeleton_to_labels (new ids): every interior edge between
    # two real regions (skeletonize leaves a few tiny loops at junctions) joins true neighbours,
    # but for the few junctions that skeletonising flips (near-4-fold vertices)
    lab2 = io.skeleton_to_labels(sk, drop_outside=False)
    g2 = graph.extract(lab2)
    area = np.bincount(lab2.ravel())
    owner = {}
    for lbl in np.unique(lab2[lab2 > 0]):
        owner[lbl] = np.bincount(R.labels[lab2 == lbl]).argmax()
    true_pairs = {tuple(c) for c in R.cells} | {tuple(c[::-1]) for c in R.cells}
    real = g2.interior & (area[g2.edge_cells] >= 20).all(1)
    pairs = [(owner[i], owner[j]) for i, j in g2.edge_cells[real]]
    assert len(pairs) > 200 and np.mean([p in true_pairs for p in pairs]) >= 0.98


@pytest.mark.parametrize("dtype", [np.uint32, np.int64])
def test_non_consecutive_and_large_label_ids(dtype):
    R = render_voronoi(50, 16.0, seed=9)
    rng = np.random.default_rng(0)
    hi = 2**32 - 1 if dtype == np.uint32 else 2**62
    ids = rng.choice(np.arange(hi - 10_000, hi, dtype=np.int64), size=51, replace=False)
    ids[0] = 0
    lab = ids[R.labels].astype(dtype)
    g = graph.extract(lab)
    g0 = graph.extract(R.labels)
    inv = {int(v): k for k, v in enumerate(ids)}
    np.testing.assert_array_equal(g.vertices, g0.vertices)
    np.testing.assert_array_equal(g.edges, g0.edges)
    mapped = np.sort(np.vectorize(inv.get)(g.edge_cells), axis=1)
    np.testing.assert_array_equal(mapped, g0.edge_cells)
    assert g.n_cells == 50 and (g.edge_cells[:, 0] < g.edge_cells[:, 1]).all()


def test_single_cell_gives_empty_graph_and_warning():
    g = graph.extract(np.full((20, 20), 5, np.uint16))
    assert g.n_edges == 0 and g.n_vertices == 0 and g.n_cells == 1
    assert "min_cells" in g.message
    with pytest.warns(UserWarning, match="frame 0"):
        t = graph.edge_table(np.full((20, 20), 5))
    assert len(t) == 0 and list(t.columns) == list(graph.TABLE_COLUMNS)
    assert t.length.dtype == np.float64 and t.interior.dtype == bool


def test_empty_frame_in_a_movie():
    R = render_voronoi(30, 12.0, seed=1)
    movie = np.stack([np.zeros_like(R.labels), R.labels])
    g = graph.extract(movie[0])
    assert g.n_cells == 0 and "no cells" in g.message
    with pytest.warns(UserWarning, match="frame 0: no edges"):
        t = graph.edge_table(movie)
    assert len(t) > 0 and set(t.frame) == {1}


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="use edge_table for movies"):
        graph.extract(np.zeros((2, 5, 5), int))
    with pytest.raises(ValueError, match="negative"):
        graph.extract(np.array([[1, -1], [2, 3]]))
    with pytest.raises(ValueError, match="non-integer"):
        graph.extract(np.array([[1.5, 2], [2, 3]]))
    with pytest.raises(ValueError, match="NaN"):
        graph.extract(np.array([[np.nan, 2], [2, 3]]))
    with pytest.raises(ValueError, match="movie"):
        graph.edge_table(np.zeros((1, 2, 5, 5), int))
    with pytest.raises(ValueError, match="pixel_size"):
        graph.edge_table(np.ones((5, 5), int), pixel_size=0)
    with pytest.raises(ValueError, match="merge_distance"):
        graph.extract(np.ones((5, 5), int), merge_distance=-1)


# ----------------------------------------------------------------------------- the table


def test_edge_table_columns_units_and_invariants():
    R = render_voronoi(60, 14.0, seed=5)
    movie = np.stack([R.labels, np.roll(R.labels, 3, axis=1), R.labels])
    t = graph.edge_table(movie)
    t2 = graph.edge_table(movie, pixel_size=0.25)
    assert list(t.columns) == list(graph.TABLE_COLUMNS)
    dtypes = {"frame": np.int64, "cell_i": np.int64, "cell_j": np.int64, "x0": np.float64,
              "length": np.float64, "angle": np.float64, "interior": bool, "v0": np.int64}
    for col, dt in dtypes.items():
        assert t[col].dtype == dt, col
    assert set(t.frame) == {0, 1, 2} and (t.cell_i < t.cell_j).all()
    assert ((t.angle >= 0) & (t.angle < 180)).all()
    np.testing.assert_allclose(t.length, np.hypot(t.x1 - t.x0, t.y1 - t.y0))
    for col in ("x0", "y0", "x1", "y1", "length", "contour_length"):
        np.testing.assert_allclose(t2[col], 0.25 * t[col])
    np.testing.assert_allclose(t2.angle, t.angle)
    np.testing.assert_array_equal(t.interior, ~(t.border | t.background))
    f0, f2 = t[t.frame == 0].drop(columns="frame"), t[t.frame == 2].drop(columns="frame")
    pd.testing.assert_frame_equal(f0.reset_index(drop=True), f2.reset_index(drop=True))
    # angle of the undirected edge agrees with the direction v0 -> v1 modulo 180
    a = np.degrees(np.arctan2(t.y1 - t.y0, t.x1 - t.x0)) % 180
    assert (angle_error(a, t.angle) < 1e-9).all()


def test_progress_bar_runs():
    R = render_voronoi(30, 12.0, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = graph.edge_table(np.stack([R.labels] * 2), progress=True)
    assert set(t.frame) == {0, 1}


@pytest.mark.parametrize("slope", [0.0, 0.25, np.tan(np.radians(22.5)), 0.6, 1.0])
def test_contour_length_of_straight_edges_is_staircase_corrected(slope):
    r, c = np.indices((260, 200))
    lab = np.where(r < 130 + slope * (c - 100) + 0.37, 1, 2)
    lab[:, :5] = 3
    lab[:, -5:] = 4
    g = graph.extract(lab)
    k = np.flatnonzero((g.edge_cells[:, 0] == 1) & (g.edge_cells[:, 1] == 2))
    assert k.size == 1
    ratio = g.contour_length[k[0]] / g.length[k[0]]
    assert 0.94 <= ratio <= 1.03
    # rows grow with columns: the line runs down-right on screen, angle 180 - atan(slope)
    assert angle_error(g.angle[k[0]], -np.degrees(np.arctan(slope))) < 0.3


# ----------------------------------------------------------------------------- accuracy


@pytest.fixture(scope="module")
def voronoi20():
    return [render_voronoi(400, 20.0, seed=s) for s in (11, 12)]


@pytest.mark.parametrize("refine", [False, True])
def test_accuracy_floors_at_20_px_per_cell(voronoi20, refine):
    found, rel, ang, ks = [], [], [], []
    for R in voronoi20:
        t = graph.edge_table(R.labels, refine=refine)
        m = match_edges(R, t, min_length=2.0)
        f = m["found"]
        found.append(f.mean())
        rel.append(np.median(np.abs(m["length"][f] / m["true_length"][f] - 1)))
        l5 = f & (m["true_length"] >= 5)
        ang.append(np.median(angle_error(m["angle"][l5], m["true_angle"][l5])))
        tl = R.length[R.interior_mask()]
        el = t.length[t.interior].to_numpy()
        ks.append(ks_distance(tl / tl.mean(), el / el.mean()))
    assert min(found) >= 0.99
    if refine:  # the floors and (nearly) the refinement aim
        assert max(rel) <= 0.012 and max(ang) <= 0.55 and max(ks) <= 0.03
    else:  # the raw corner test sits at the floor of snapped vertices
        assert max(rel) <= 0.035 and max(ang) <= 1.6


def test_refinement_moves_vertices_towards_exact_voronoi_vertices():
    R = render_voronoi(200, 20.0, seed=21)
    exact = np.unique(np.round(np.vstack([R.edges[:, :2], R.edges[:, 2:]]), 6), axis=0)
    tree = cKDTree(exact)
    errs = {}
    for key, kw in {"raw": {"refine": False}, "refined": {}, "polished": {"polish": True}}.items():
        g = graph.extract(R.labels, **kw)
        inner = ~(g.vertex_border | g.vertex_background)
        errs[key], _ = tree.query(g.vertices[inner])
    assert np.median(errs["raw"]) < 0.75  # a corner of the pixel holding the vertex
    assert np.median(errs["refined"]) < 0.5 * np.median(errs["raw"])
    assert np.mean(errs["polished"]) < np.mean(errs["refined"])


def test_islands_without_vertices_give_an_empty_graph():
    lab = np.ones((30, 30), int)
    lab[5:10, 5:10] = 2
    lab[15:25, 12:20] = 3  # both islands are enclosed by cell 1: no three labels meet
    g = graph.extract(lab)
    assert g.n_edges == 0 and g.n_cells == 3 and "no vertex" in g.message


def _exact_voronoi(centres, shape, margin=1.5):
    """Exact (non-periodic) Voronoi edges of centres in graph coordinates, inside the image."""
    from scipy.spatial import Voronoi

    from tests._helpers import Rendered

    vor = Voronoi(centres)
    rv = np.array(vor.ridge_vertices)
    fin = (rv >= 0).all(1)
    a, b = vor.vertices[rv[fin, 0]], vor.vertices[rv[fin, 1]]
    cells = np.sort(vor.ridge_points[fin], axis=1) + 1
    return Rendered(labels=nearest(centres, shape), points=centres, scale=1.0,
                    edges=np.hstack([a, b]), cells=cells.astype(np.int64))


def test_large_shear_strain_elongated_cells():
    """A jittered hexagonal tissue sheared by gamma = 2: long thin cells, short edges
    (about 15 px per cell diameter)."""
    rng = np.random.default_rng(3)
    ij = np.array([(i, j) for i in range(-40, 60) for j in range(-5, 40)], float)
    hexa = np.column_stack([ij[:, 0] + 0.5 * (ij[:, 1] % 2), ij[:, 1] * np.sqrt(3) / 2]) * 16.0
    hexa += rng.normal(0, 1.2, hexa.shape)
    gamma = 2.0
    pts = np.column_stack([hexa[:, 0] + gamma * hexa[:, 1], hexa[:, 1] * 0.8]) + [-150, -250]
    pts = pts[(pts[:, 0] > -40) & (pts[:, 0] < 240) & (pts[:, 1] > -240) & (pts[:, 1] < 40)]
    R = _exact_voronoi(pts, (200, 200))
    t = graph.edge_table(R.labels)
    m = match_edges(R, t, min_length=2.0)
    f = m["found"]
    assert f.size > 300 and f.mean() >= 0.99
    rel = np.abs(m["length"][f] / m["true_length"][f] - 1)
    assert np.median(rel) <= 0.03
    l5 = f & (m["true_length"] >= 5)
    assert np.median(angle_error(m["angle"][l5], m["true_angle"][l5])) <= 1.0
    # the anisotropic orientation distribution of the sheared tissue is reproduced
    sel = R.interior_mask() & (R.length > 2)
    assert ks_distance(R.angle[sel], t.angle[t.interior & (t.length > 2)]) <= 0.05
    assert ks_distance(R.angle[sel], np.linspace(0, 180, 500)) > 0.1  # far from isotropic


def test_cli_graph_writes_table_and_record(tmp_path):
    import json

    from tissuestress import cli

    R = render_voronoi(30, 12.0, seed=1)
    src = tmp_path / "movie.npy"
    np.save(src, np.stack([R.labels, R.labels]))
    out = tmp_path / "edges.parquet"
    assert cli.main(["graph", str(src), "-o", str(out), "--pixel-size", "0.5"]) == 0
    t = pd.read_parquet(out)
    ref = graph.edge_table(np.stack([R.labels, R.labels]), pixel_size=0.5)
    pd.testing.assert_frame_equal(t, ref)
    rec = json.loads((tmp_path / "edges.parquet.json").read_text())
    assert [f["n_cells"] for f in rec["frames"]] == [30, 30]
    assert rec["parameters"]["refine"] is True
    out2 = tmp_path / "raw.csv"
    assert cli.main(["graph", str(src), "-o", str(out2), "--no-refine"]) == 0
    assert len(pd.read_csv(out2)) > 0
    assert cli.main(["graph", str(tmp_path / "missing.tif"), "-o", str(out)]) == 2


@pytest.mark.parametrize("seed", range(4))
def test_label_noise_keeps_graph_invariants(seed):
    """Pathological frames (1-px cells, checkerboards, 4-label corners, background specks):
    no crash, and the basic graph identities hold."""
    rng = np.random.default_rng(seed)
    lab = np.kron(rng.integers(0, 7, size=(12, 12)), np.ones((2, 2), int))
    lab[rng.random(lab.shape) < 0.15] = rng.integers(0, 9)
    for kw in ({}, {"refine": False}, {"polish": True}, {"merge_distance": 0}):
        g = graph.extract(lab, **kw)
        if g.n_edges == 0:
            continue
        assert (g.edge_cells[:, 0] < g.edge_cells[:, 1]).all() and (g.edge_cells > 0).all()
        assert g.vertex_degree.sum() == 2 * g.n_edges and (g.vertex_degree >= 1).all()
        assert (g.edges[:, 0] < g.edges[:, 1]).all()
        assert np.isfinite(g.vertices).all() and np.isfinite(g.contour_length).all()
        h, w = lab.shape
        assert (g.vertices[:, 0] >= -0.5).all() and (g.vertices[:, 0] <= w - 0.5).all()
        assert (g.vertices[:, 1] <= 0.5).all() and (g.vertices[:, 1] >= -(h - 0.5)).all()
        # the two cells of every edge touch across a pixel side once lines are filled
        from tissuestress.junctions import graph_kernels as K

        pairs = set()
        f, _, _ = K.fill_lines(np.ascontiguousarray(lab, dtype=np.int64), 3)
        for a, b in ((f[:, :-1], f[:, 1:]), (f[:-1], f[1:])):
            pairs |= set(zip(np.minimum(a, b).ravel().tolist(), np.maximum(a, b).ravel().tolist(),
                             strict=True))
        assert all(tuple(p) in pairs for p in g.edge_cells.tolist())


def test_vertex_cluster_around_a_tiny_cell():
    lab = np.zeros((20, 20), int)
    lab[:10, :10], lab[:10, 10:], lab[10:, :10], lab[10:, 10:] = 1, 2, 3, 4
    lab[9:11, 9:11] = 5  # a 2x2 cell on the 4-fold point: four 3-label corners around it
    g = graph.extract(lab)  # default: a real 2x2 cell keeps its four short edges
    five = (g.edge_cells == 5).any(1)
    assert five.sum() == 4
    np.testing.assert_allclose(g.length[five], np.sqrt(2.0))
    gm = graph.extract(lab, refine=False, merge_distance=1.5)  # the cluster becomes one vertex
    assert gm.n_merged == 1 and not (gm.edge_cells == 5).any()
    inner = ~(gm.vertex_border | gm.vertex_background)
    assert gm.vertex_degree[inner].tolist() == [4]
    np.testing.assert_allclose(gm.vertices[inner][0], [9.5, -9.5])
    assert gm.n_cells == 5


def test_two_cells_sharing_two_edges():
    lab = np.full((20, 40), 1)
    lab[10:] = 2
    lab[6:14, 16:24] = 3  # cell 3 sits on the 1|2 boundary and cuts it in two
    lab[:, :3] = 4  # cells at the sides give the 1|2 boundary interior ends
    lab[:, -3:] = 5
    g = graph.extract(lab)
    k = np.flatnonzero((g.edge_cells[:, 0] == 1) & (g.edge_cells[:, 1] == 2))
    assert k.size == 2
    np.testing.assert_allclose(np.sort(g.length[k]), [13.0, 13.0], atol=1e-9)
    assert (angle_error(g.angle[k], 0.0) < 1e-9).all()
    assert g.interior[k].all()


@pytest.mark.parametrize("lines", [False, True])
def test_curved_edges_refined_vertex_stays_at_the_junction(lines):
    """Three cells with strongly curved (spiral) boundaries meeting at a known point: the
    refinement uses each edge's local direction at the vertex, not a line through the arc."""
    rr, cc = np.indices((200, 200))
    jx, jy = 100.3, -100.6
    r = np.hypot(cc - jx, -rr - jy)
    theta = np.arctan2(-rr - jy, cc - jx) + 0.012 * r  # boundaries turn by ~70 deg over 100 px
    lab = 1 + (np.floor((theta % (2 * np.pi)) / (2 * np.pi / 3))).astype(int)
    if lines:
        lab[one_sided_lines(lab)] = 0
    g = graph.extract(lab)
    inner = ~(g.vertex_border | g.vertex_background)
    assert inner.sum() == 1 and g.vertex_degree[inner].tolist() == [3]
    err = np.hypot(*(g.vertices[inner][0] - [jx, jy]))
    raw = graph.extract(lab, refine=False)
    raw_err = np.hypot(*(raw.vertices[~(raw.vertex_border | raw.vertex_background)][0]
                         - [jx, jy]))
    if lines:  # one-sided 1-px lines shift the boundary by half a pixel
        assert err < 0.9 and err <= raw_err
    else:  # whole-arc lines would intersect far away (the move would be rejected)
        assert err < 0.18 and err < 0.75 * raw_err
