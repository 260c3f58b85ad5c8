"""Tests of the scipy reference Voronoi model, on its own and against the numba core."""

from __future__ import annotations

import math

import _scipy_reference as ref
import numpy as np
import pytest
from scipy.spatial import ConvexHull, Voronoi

P_HEX = 2.0 * math.sqrt(2.0 * math.sqrt(3.0))
TILTS = (0.0, 0.23, -0.41, 0.5, 1.37, 6.0)


def random_positions(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, math.sqrt(n), (n, 2))


def fd_forces(pos, p0, kappa_a, gamma, idx, h=1e-6, box=None):
    out = np.zeros((len(idx), 2))
    for r, i in enumerate(idx):
        for a in range(2):
            q = pos.copy()
            q[i, a] += h
            ep = ref.energy(q, p0, kappa_a, gamma=gamma, box=box)
            q[i, a] -= 2 * h
            em = ref.energy(q, p0, kappa_a, gamma=gamma, box=box)
            out[r, a] = -(ep - em) / (2 * h)
    return out


# ----------------------------------------------------------------------------- on its own


def test_hexagonal_lattice_perimeter_and_area():
    pos, box = ref.hexagonal_positions(6, 8)
    t = ref.tessellate(pos, box=box)
    np.testing.assert_allclose(t.areas, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t.perimeters, P_HEX, rtol=0, atol=1e-12)
    assert np.all(np.bincount(t.cell) == 6)


def test_square_lattice_cocircular():
    # every Voronoi vertex is 4-fold: qhull splits it into two triangles, one zero-length edge
    n = 6
    x, y = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    pos = np.column_stack([x.ravel(), y.ravel()])
    t = ref.tessellate(pos)
    np.testing.assert_allclose(t.areas, 1.0, atol=1e-12)
    np.testing.assert_allclose(t.perimeters, 4.0, atol=1e-12)
    f = ref.forces(pos, 3.7)
    # at a 4-fold vertex the energy has a cusp (a T1 point): the force is a one-sided
    # derivative that depends on qhull's choice of diagonal; it must be finite and balanced
    assert np.isfinite(f).all()
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)
    # just off the degenerate point the forces are smooth again and match the energy
    q = pos + np.random.default_rng(0).normal(0, 1e-3, pos.shape)
    fq = ref.forces(q, 3.7)
    fd = fd_forces(q, 3.7, 0.0, 0.0, [0, 14], h=1e-7)
    assert np.abs(fd - fq[[0, 14]]).max() < 1e-5


@pytest.mark.parametrize("gamma", TILTS)
def test_areas_match_scipy_voronoi(gamma):
    """Areas from our circumcentre polygons vs qhull's own Voronoi regions (ConvexHull)."""
    pos = random_positions(40, 1)
    t = ref.tessellate(pos, gamma=gamma)
    vor = Voronoi(t.points)
    n = pos.shape[0]
    areas = np.array(
        [ConvexHull(vor.vertices[vor.regions[vor.point_region[i]]]).volume for i in range(n)]
    )
    np.testing.assert_allclose(t.areas, areas, rtol=1e-10)
    assert abs(t.areas.sum() - n) < 1e-10  # cells tile the box exactly


@pytest.mark.parametrize("gamma", TILTS)
@pytest.mark.parametrize("kappa_a", [0.0, 1.0])
def test_forces_match_finite_differences(gamma, kappa_a):
    pos = random_positions(30, 2)
    f = ref.forces(pos, 3.7, kappa_a, gamma=gamma)
    idx = [0, 7, 19, 29]
    fd = fd_forces(pos, 3.7, kappa_a, gamma, idx)
    scale = np.abs(f).max()
    assert np.abs(fd - f[idx]).max() < 1e-6 * scale
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-11 * scale)  # Newton's third law


def test_rectangular_box_strain_period():
    # for Lx != Ly the lattice repeats under gamma -> gamma + Lx/Ly, not gamma + 1
    pos, box = ref.hexagonal_positions(6, 4)
    pos = pos + np.random.default_rng(0).normal(0, 0.1, pos.shape)
    per = box[0] / box[1]
    e0 = ref.energy(pos, 3.7, box=box, gamma=0.3)
    assert abs(ref.energy(pos, 3.7, box=box, gamma=0.3 + per) - e0) < 1e-11 * e0
    assert abs(ref.energy(pos, 3.7, box=box, gamma=0.3 - 2 * per) - e0) < 1e-11 * e0
    assert abs(ref.energy(pos, 3.7, box=box, gamma=1.3) - e0) > 1e-3 * e0


def test_forces_per_cell_p0_and_rectangular_box():
    rng = np.random.default_rng(3)
    box = np.array([7.0, 4.0])
    pos = rng.uniform(0, 1, (28, 2)) * box
    p0 = rng.uniform(3.5, 3.9, 28)
    f = ref.forces(pos, p0, 0.5, box=box, gamma=0.2)
    fd = fd_forces(pos, p0, 0.5, 0.2, [3, 11], box=box)
    assert np.abs(fd - f[[3, 11]]).max() < 1e-6 * np.abs(f).max()


def test_gamma_plus_one_and_translation_invariance():
    pos = random_positions(36, 4)
    for g in (0.1, -0.3, 0.5):
        e0 = ref.energy(pos, 3.75, 0.7, gamma=g)
        assert abs(ref.energy(pos, 3.75, 0.7, gamma=g + 1) - e0) < 1e-11 * e0
        assert abs(ref.energy(pos, 3.75, 0.7, gamma=g - 3) - e0) < 1e-11 * e0
        assert abs(ref.energy(pos + [0.37, -1.9], 3.75, 0.7, gamma=g) - e0) < 1e-11 * e0
        # a centre replaced by one of its periodic images: same state
        q = pos.copy()
        q[5] += [math.sqrt(36) * g + 6.0, 6.0]  # + a + b
        assert abs(ref.energy(q, 3.75, 0.7, gamma=g) - e0) < 1e-11 * e0
        np.testing.assert_allclose(
            ref.energy_stress(q, 3.75, gamma=g), ref.energy_stress(pos, 3.75, gamma=g),
            atol=1e-12,
        )
    # tilt +1/2 and -1/2 describe the same lattice
    assert abs(ref.energy(pos, 3.8, gamma=0.5) - ref.energy(pos, 3.8, gamma=-0.5)) < 1e-11


@pytest.mark.parametrize("gamma", [0.0, 0.31, -0.5, 2.2])
def test_energy_stress_is_derivative_at_fixed_fractional_coordinates(gamma):
    pos = random_positions(30, 5)
    s = ref.energy_stress(pos, 3.7, 1.0, gamma=gamma)
    fd = ref.energy_stress_fd(pos, 3.7, 1.0, gamma=gamma, h=1e-6)
    assert abs(s[0, 1] - fd) < 1e-7 * max(1.0, abs(s[0, 1]))


def test_tension_stress_is_derivative_with_vertices_moved_affinely():
    """sigma_xy = (1/A) d eps / d gamma when every Voronoi vertex moves x += d gamma y."""
    pos = random_positions(30, 6)
    p0 = 3.7
    t = ref.tessellate(pos, gamma=0.12)
    h_abs = t.points[t.cell] + t.u  # absolute vertices of every cell polygon

    def eps_affine(h):
        v = h_abs.copy()
        v[:, 0] += h * v[:, 1]
        d = v[t.nxt] - v
        per = np.bincount(t.cell, np.hypot(d[:, 0], d[:, 1]))
        return np.sum((per - p0) ** 2)

    h = 1e-6
    fd = (eps_affine(h) - eps_affine(-h)) / (2 * h) / 30.0
    s = ref.tension_stress(pos, p0, gamma=0.12)
    assert abs(s[0, 1] - fd) < 1e-7
    np.testing.assert_allclose(s, s.T, atol=1e-14)


def test_edge_list_pairs_are_voronoi_neighbours():
    pos = random_positions(40, 7)
    el = ref.edge_list(pos, gamma=0.3)
    t = ref.tessellate(pos, gamma=0.3)
    # Delaunay neighbours from qhull Voronoi ridges on the same image set
    vor = Voronoi(t.points)
    pairs = set()
    for a, b in vor.ridge_points:
        if a < 40 or b < 40:
            i, j = sorted((t.origin[a], t.origin[b]))
            pairs.add((i, j))
    got = set(zip(el["cell_i"].tolist(), el["cell_j"].tolist(), strict=True))
    assert got == pairs
    # total edge length = half the summed perimeters
    assert abs(el["length"].sum() - 0.5 * t.perimeters.sum()) < 1e-10


def test_nearly_coincident_centres():
    pos = random_positions(25, 8)
    pos[1] = pos[0] + [1e-7, 3e-8]
    t = ref.tessellate(pos, gamma=0.2)
    assert abs(t.areas.sum() - 25) < 1e-8
    f = ref.forces(pos, 3.7, 1.0, gamma=0.2)
    assert np.isfinite(f).all()


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="shape"):
        ref.energy(np.zeros((5, 3)), 3.7)
    with pytest.raises(ValueError, match="NaN"):
        ref.energy(np.full((5, 2), np.nan), 3.7)
    with pytest.raises(ValueError, match="p0"):
        ref.energy(random_positions(9, 0), np.ones(4))
    with pytest.raises(ValueError, match="kappa_a"):
        ref.energy(random_positions(9, 0), 3.7, -1.0)


def jittered_hex(nx, ny, sigma, seed):
    pos, box = ref.hexagonal_positions(nx, ny)
    return pos + np.random.default_rng(seed).normal(0, sigma, pos.shape), box


def test_minimize_and_shear_step():
    # a jittered lattice: uniform random centres can put two centres so close that FIRE
    # stops on a cusp of the energy (a T1 point) where the force does not vanish
    pos, box = jittered_hex(4, 4, 0.15, 9)
    new, info = ref.minimize(pos, 3.6, box=box, f_tol=1e-10, max_iter=20000)
    assert info["converged"] and info["residual"] < 1e-10
    assert np.abs(ref.forces(new, 3.6, box=box)).max() < 1e-10
    assert info["energy"] < ref.energy(pos, 3.6, box=box)
    sheared, g, info2 = ref.shear_step(new, 3.6, 0.01, box=box, f_tol=1e-10)
    assert g == pytest.approx(0.01) and info2["converged"]
    assert np.abs(ref.forces(sheared, 3.6, box=box, gamma=g)).max() < 1e-10
    # an honest report when the iteration cap is hit
    _, capped = ref.minimize(pos, 3.6, box=box, f_tol=1e-14, max_iter=5)
    assert not capped["converged"] and capped["iterations"] == 5


def test_lbfgs_reaches_the_same_minimum_as_fire():
    pos, box = jittered_hex(4, 4, 0.15, 10)
    a, ia = ref.minimize(pos, 3.6, box=box, f_tol=1e-10, method="fire")
    b, ib = ref.minimize(pos, 3.6, box=box, f_tol=1e-7, method="lbfgs")
    assert ia["converged"]
    assert ib["residual"] < 1e-6
    assert abs(ia["energy"] - ib["energy"]) < 1e-9


# ----------------------------------------------------------------------------- vs numba core


def _core():
    try:
        from tissuestress import sim

        sim.energy, sim.forces, sim.State  # noqa: B018
    except (ImportError, AttributeError) as exc:
        pytest.skip(f"numba simulator core not available yet ({exc})")
    return sim


def _states(sim):
    out = []
    for seed, gamma in [(11, 0.0), (12, 0.27), (13, -0.44), (14, 1.61), (15, 6.0)]:
        pos = random_positions(48, seed)
        out.append((pos, gamma, sim.State(pos, gamma=gamma)))
    return out


@pytest.mark.parametrize("kappa_a", [0.0, 1.0])
def test_core_energy_forces_match_reference(kappa_a):
    sim = _core()
    for pos, gamma, st in _states(sim):
        e_ref, f_ref = ref.energy_and_forces(pos, 3.72, kappa_a, gamma=gamma)
        e = sim.energy(st, 3.72, kappa_a=kappa_a)
        f = np.asarray(sim.forces(st, 3.72, kappa_a=kappa_a))
        assert abs(e - e_ref) < 1e-10 * max(1.0, abs(e_ref))
        assert np.abs(f - f_ref).max() < 1e-10 * max(1.0, np.abs(f_ref).max())


@pytest.mark.parametrize("kappa_a", [0.0, 1.0])
def test_core_stresses_match_reference(kappa_a):
    sim = _core()
    for pos, gamma, st in _states(sim):
        st_ref = ref.tension_stress(pos, 3.72, kappa_a, gamma=gamma)
        se_ref = ref.energy_stress(pos, 3.72, kappa_a, gamma=gamma)
        st_core = np.asarray(sim.tension_stress(st, 3.72, kappa_a))
        se_core = np.asarray(sim.energy_stress(st, 3.72, kappa_a))
        np.testing.assert_allclose(st_core, st_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(se_core, se_ref, rtol=0, atol=1e-10)


def test_core_minimum_is_a_reference_minimum_and_edges_agree():
    sim = _core()
    pos, box = jittered_hex(6, 6, 0.2, 21)
    st, info = sim.minimize(sim.State(pos, box, 0.13), 3.7, f_tol=1e-12)
    assert info.converged
    f = ref.forces(st, 3.7)
    assert np.abs(f).max() < 1e-11
    table = sim.edges(st)
    el = ref.edge_list(st)
    assert len(table) == len(el["length"])
    key_core = sorted(zip(table["cell_i"], table["cell_j"], np.round(table["length"], 9),
                          strict=True))
    key_ref = sorted(zip(el["cell_i"], el["cell_j"], np.round(el["length"], 9), strict=True))
    assert key_core == key_ref
    angle = np.degrees(np.arctan2(el["vec"][:, 1], el["vec"][:, 0])) % 180
    order_c = np.lexsort((table["length"], table["cell_j"], table["cell_i"]))
    order_r = np.lexsort((el["length"], el["cell_j"], el["cell_i"]))
    d = np.abs(table["angle"].to_numpy()[order_c] - angle[order_r])
    assert np.all(np.minimum(d, 180 - d) < 1e-7)


def test_core_areas_match_reference():
    sim = _core()
    for pos, gamma, st in _states(sim):
        tess = sim.tessellate(st)
        areas = getattr(tess, "areas", None)
        if areas is None:
            pytest.skip("sim.tessellate result has no 'areas' attribute")
        t = ref.tessellate(pos, gamma=gamma)
        np.testing.assert_allclose(np.asarray(areas), t.areas, atol=1e-10)
        np.testing.assert_allclose(np.asarray(tess.perimeters), t.perimeters, atol=1e-10)


def test_core_shear_step_matches_reference_shear_step():
    """One quasi-static step (affine move + FIRE) by both codes from the same minimum."""
    sim = _core()
    pos, box = jittered_hex(6, 6, 0.2, 22)
    st, info = sim.minimize(sim.State(pos, box, 0.0), 3.7, f_tol=1e-12)
    assert info.converged
    res = sim.shear(st, sim.ShearConfig(p0=3.7, gamma_max=0.01, dgamma=0.01, record_positions=True,
                                        fire=sim.FireOptions(f_tol=1e-12)))
    new, g, rinfo = ref.shear_step(st, 3.7, 0.01, f_tol=1e-12, dt0=0.02)
    assert rinfo["converged"] and res.steps["converged"].all()
    assert g == pytest.approx(res.steps["gamma"].iloc[1])
    assert abs(rinfo["energy"] - res.steps["energy"].iloc[1]) < 1e-11
    # same minimum: positions agree modulo the periodic lattice
    s_ref = sim.State(new, st.box, g).positions
    d = s_ref - res.positions[1]
    d -= np.round(d / [st.box.lx, st.box.ly]) * [st.box.lx, st.box.ly]
    assert np.abs(d).max() < 1e-8
