"""Periodic Lees-Edwards Voronoi geometry: checks against scipy.spatial.Voronoi and identities."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Voronoi

from tissuestress import sim
from tissuestress.sim.lattice import P_HEX


def _reference_cells(state: sim.State):
    """Areas and perimeters from scipy.spatial.Voronoi of a 5 x 3 block of periodic images.

    Independent of the package's triangulation: every primary centre is surrounded by enough
    images that its Voronoi region is exact; the region is convex, so ConvexHull gives its area
    (``volume``) and perimeter (``area``).
    """
    a, b = state.box_vectors
    pos = state.positions
    pts = [pos + i * a + j * b for j in (-1, 0, 1) for i in (-2, -1, 0, 1, 2)]
    centre = 7  # (i, j) = (0, 0)
    vor = Voronoi(np.concatenate(pts))
    n = state.n
    areas, perims = np.zeros(n), np.zeros(n)
    for k in range(n):
        reg = vor.regions[vor.point_region[centre * n + k]]
        assert -1 not in reg
        hull = ConvexHull(vor.vertices[reg])
        areas[k], perims[k] = hull.volume, hull.area
    return areas, perims


@pytest.mark.parametrize("gamma", [0.0, 0.3, -0.3, 0.5, 2.7])
def test_areas_perimeters_match_scipy_voronoi(gamma, rng):
    st = sim.State(rng.uniform(0, 6, (36, 2)), None, gamma)
    tess = sim.tessellate(st)
    ref_a, ref_p = _reference_cells(st)
    np.testing.assert_allclose(tess.areas, ref_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tess.perimeters, ref_p, rtol=0, atol=1e-12)
    assert tess.areas.sum() == pytest.approx(st.area, rel=1e-13)
    assert tess.topology.tri_cells.shape == (2 * st.n, 3)  # torus: T = 2N


def test_tilt_stays_in_range_and_period():
    pos = np.random.default_rng(1).uniform(0, 5, (25, 2))
    for g in np.linspace(-6.2, 6.2, 37):
        st = sim.State(pos, None, g)
        assert -0.5 <= st.gamma_box <= 0.5
        assert np.all(st.positions >= 0) and np.all(st.positions < 5.0)
    # rectangular box: the strain period is Lx / Ly
    box = sim.Box(4.0, 2.0)
    assert box.period == 2.0
    assert box.tilt(1.7) == pytest.approx(-0.3)


def test_tessellation_invariant_under_gamma_plus_one_and_translation(rng):
    st = sim.State(rng.uniform(0, 7, (49, 2)), None, 0.37)
    t0 = sim.tessellate(st)
    t1 = sim.tessellate(sim.State(st.positions, None, st.gamma + 1.0))
    np.testing.assert_allclose(t1.areas, t0.areas, atol=1e-12)
    np.testing.assert_allclose(t1.perimeters, t0.perimeters, atol=1e-12)
    np.testing.assert_array_equal(t1.neighbours, t0.neighbours)
    moved = sim.State(st.positions + [2.3, -4.1], None, st.gamma)
    t2 = sim.tessellate(moved)
    np.testing.assert_allclose(t2.areas, t0.areas, atol=1e-12)
    np.testing.assert_array_equal(t2.neighbours, t0.neighbours)


def test_hexagonal_lattice_cells():
    st = sim.hexagonal_lattice(6, 4)
    tess = sim.tessellate(st)
    assert P_HEX == pytest.approx(2 * np.sqrt(2 * np.sqrt(3)))
    assert P_HEX == pytest.approx(3.7224, abs=1e-4)
    np.testing.assert_allclose(tess.perimeters, P_HEX, rtol=1e-13)
    np.testing.assert_allclose(tess.areas, 1.0, rtol=1e-13)
    assert np.all(np.diff(tess.polygon_ptr) == 6)


def test_square_lattice_cocircular_zero_length_edges():
    st = sim.square_lattice(5)
    tess = sim.tessellate(st)
    np.testing.assert_allclose(tess.areas, 1.0, atol=1e-13)
    np.testing.assert_allclose(tess.perimeters, 4.0, atol=1e-13)
    lengths = np.hypot(*tess.edge_vector.T)
    # each square's two Delaunay triangles share their circumcentre: one zero-length edge each
    assert np.sum(lengths < 1e-12) == st.n
    assert np.all(np.isfinite(tess.vertices))


@pytest.mark.parametrize("dist", [1e-9, 1e-13, 0.0])
def test_nearly_coincident_centres_finite_or_clear_error(dist, rng):
    pos = rng.uniform(0, 6, (36, 2))
    pos[1] = pos[0] + [dist, 0.0]
    st = sim.State(pos)
    try:
        tess = sim.tessellate(st)
    except ValueError as exc:
        assert "coincide" in str(exc)
        assert dist < 1e-10  # 1e-9 apart must still work
    else:
        assert np.all(np.isfinite(tess.areas))
        assert tess.areas.sum() == pytest.approx(st.area, rel=1e-9)
        assert (0, 1) in set(map(tuple, tess.neighbours.tolist()))
        if dist >= 1e-9:  # scipy's own Voronoi is wrong below that (its areas stop summing up)
            ref_a, _ = _reference_cells(st)
            np.testing.assert_allclose(tess.areas, ref_a, atol=1e-6)


def test_delaunay_check_and_carry_topology(rng):
    from tissuestress.sim.geometry import carry_topology

    st = sim.State(rng.uniform(0, 6, (36, 2)), None, 0.2)
    topo = sim.triangulate(st)
    assert sim.delaunay_ok(st, topo)
    # a large move of one centre (staying inside the box) breaks the empty-circumcircle test
    k = int(np.argmin(np.hypot(*(st.positions - 2.5).T)))
    pos = st.positions.copy()
    pos[k] += [0.9, 0.7]
    assert not sim.delaunay_ok(sim.State(pos, None, 0.2), topo)
    # a rigid translation wraps centres; the carried topology gives the same geometry
    c = np.array([3.3, 1.9])
    moved = sim.State(st.positions + c, None, 0.2)
    carried = carry_topology(topo, st.positions + c, st.box_vectors, moved.positions,
                             moved.box_vectors)  # fmt: skip
    assert sim.delaunay_ok(moved, carried)
    t_ref = sim.tessellate(moved)
    t_car = sim.tessellate(moved, topology=carried)
    np.testing.assert_allclose(t_car.areas, t_ref.areas, atol=1e-12)
    with pytest.raises(ValueError, match="images"):
        carry_topology(topo, st.positions, st.box_vectors, pos, st.box_vectors)


def test_edge_table_columns_and_consistency(rng):
    st = sim.State(rng.uniform(0, 5, (25, 2)), None, -0.4)
    df = sim.edges(st, p0=3.8)
    assert list(df.columns) == [
        "frame", "cell_i", "cell_j", "x0", "y0", "x1", "y1", "length", "angle", "interior",
        "tension",
    ]  # fmt: skip
    assert len(df) == 3 * st.n  # torus: E = 3N
    assert (df.cell_i < df.cell_j).all() and df.interior.all() and (df.frame == 0).all()
    assert ((df.angle >= 0) & (df.angle < 180)).all()
    np.testing.assert_allclose(np.hypot(df.x1 - df.x0, df.y1 - df.y0), df.length)
    tess = sim.tessellate(st)
    # every edge is counted by both of its cells
    assert df.length.sum() == pytest.approx(tess.perimeters.sum() / 2, rel=1e-12)
    # angle convention: counter-clockwise from +x, y up
    dx, dy = df.x1 - df.x0, df.y1 - df.y0
    expect = np.degrees(np.arctan2(dy, dx)) % 180
    np.testing.assert_allclose(
        np.minimum(abs(df.angle - expect), 180 - abs(df.angle - expect)), 0, atol=1e-9
    )
    t = 2 * ((tess.perimeters[df.cell_i] - 3.8) + (tess.perimeters[df.cell_j] - 3.8))
    np.testing.assert_allclose(df.tension, t)
    two = sim.edges([st, st.sheared(0.01)])
    assert set(two.frame) == {0, 1} and two.tension.isna().all()


def test_state_validation():
    with pytest.raises(ValueError, match="shape"):
        sim.State(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="NaN"):
        sim.State(np.full((5, 2), np.nan))
    with pytest.raises(ValueError, match="box"):
        sim.State(np.zeros((5, 2)), box=(1.0, -2.0))
