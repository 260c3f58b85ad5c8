"""Tests of the Hessian, the Born-Huang shear modulus and the normal modes."""

from __future__ import annotations

import math

import numpy as np
import pytest

sim = pytest.importorskip("tissuestress.sim")
if not hasattr(sim, "minimize"):
    pytest.skip("numba simulator core not available", allow_module_level=True)

import _scipy_reference as ref  # noqa: E402

from tissuestress.sim import modulus as M  # noqa: E402

P_HEX = 2.0 * math.sqrt(2.0 * math.sqrt(3.0))


def minimised(n, seed, p0, f_tol=1e-13):
    st, info = sim.minimize(sim.random_state(n, seed=seed), p0, f_tol=f_tol, max_iter=200_000)
    assert info.converged, info
    return st


@pytest.fixture(scope="module")
def solid64():
    return minimised(64, 1, 3.7)


@pytest.fixture(scope="module")
def fluid64():
    return minimised(64, 3, 3.95)


def neighbour_pairs(st):
    return set(map(tuple, sim.triangulate(st).neighbour_pairs().tolist()))


# ----------------------------------------------------------------------------- Hessian


def test_hessian_symmetric_with_zero_translation_modes(solid64):
    m = M.model_of(solid64, 3.7, 0.0, "core")
    raw = M.hessian_matrix(m, M.DEFAULT_STEP, sparse=False, symmetrize=False)
    scale = np.abs(raw).max()
    assert np.abs(raw - raw.T).max() < 1e-7 * scale  # symmetry of the raw finite difference
    h = M.hessian(solid64, 3.7)
    t = M.translations(64)
    assert np.abs(h @ t).max() < 1e-7 * scale
    # a minimised solid is a minimum: no negative mode besides round-off
    lam = np.linalg.eigvalsh(h)
    assert lam.min() > -1e-7 * scale


def test_hessian_core_matches_reference_and_sparse(solid64):
    h_core = M.hessian(solid64, 3.7, kappa_a=0.5)
    h_ref = M.hessian(solid64, 3.7, kappa_a=0.5, model=ref.ReferenceModel)
    assert np.abs(h_core - h_ref).max() < 1e-6 * np.abs(h_core).max()
    hs = M.hessian(solid64, 3.7, kappa_a=0.5, sparse=True)
    assert hs.nnz < h_core.size  # local interactions
    np.testing.assert_array_equal(hs.toarray(), h_core)


def test_hessian_matches_second_difference_of_energy():
    """An entry checked against a second difference of the energy itself (independent of the
    force code path)."""
    st = minimised(16, 7, 3.7)
    h = M.hessian(st, 3.7)
    pos = np.array(st.positions)
    d = 1e-4
    for i, a, j, b in [(0, 0, 0, 0), (3, 1, 5, 0), (2, 0, 2, 1)]:
        def e(di, dj, i=i, a=a, j=j, b=b):
            q = pos.copy()
            q[i, a] += di
            q[j, b] += dj
            return sim.energy(sim.State(q, st.box, st.gamma), 3.7)

        fd = (e(d, d) - e(d, -d) - e(-d, d) + e(-d, -d)) / (4 * d * d)
        assert abs(fd - h[2 * i + a, 2 * j + b]) < 1e-5 * max(1.0, abs(fd))


# ----------------------------------------------------------------------------- shear modulus


@pytest.mark.parametrize("kappa_a", [0.0, 1.0])
@pytest.mark.parametrize("p0", [3.5, 3.65, 3.7])
def test_hexagonal_lattice_modulus(p0, kappa_a):
    """G = (3/4) p_hex (p_hex - p0): p'' = (3/8) p_hex for the Voronoi cell of the sheared
    triangular lattice, the affine term 2 (p - p0) p'' per unit area, and Xi = 0 by the
    inversion symmetry of every site (so the result is independent of kappa_A)."""
    st = sim.hexagonal_lattice(6, 6)
    g, det = M.shear_modulus(st, p0, kappa_a, return_details=True)
    expect = 0.75 * P_HEX * (P_HEX - p0)
    assert g == pytest.approx(expect, rel=1e-7)
    assert abs(det["nonaffine"]) < 1e-10
    assert det["n_negative"] == 0


def test_hexagonal_lattice_tension_stress_slope_is_a_third_of_g():
    # the lattice shears affinely (Xi = 0): d sigma^E/d gamma = G, d sigma_xy/d gamma = G / 3
    st = sim.hexagonal_lattice(6, 6)
    g = M.shear_modulus(st, 3.6)
    h = 1e-5
    s_t = [sim.tension_stress(st.sheared(d), 3.6)[0, 1] for d in (h, -h)]
    s_e = [sim.energy_stress(st.sheared(d), 3.6)[0, 1] for d in (h, -h)]
    assert (s_e[0] - s_e[1]) / (2 * h) == pytest.approx(g, rel=1e-7)
    assert (s_t[0] - s_t[1]) / (2 * h) == pytest.approx(g / 3, rel=1e-7)


def test_hexagonal_lattice_above_p_hex_is_a_saddle():
    st = sim.hexagonal_lattice(6, 6)
    _, det = M.shear_modulus(st, 3.8, return_details=True)
    assert det["n_negative"] > 0


def test_modulus_equals_finite_strain_response(solid64):
    p0, delta = 3.7, 1e-4
    g, det = M.shear_modulus(solid64, p0, return_details=True)
    assert det["n_negative"] == 0 and g > 0.05
    pairs0 = neighbour_pairs(solid64)
    s = []
    for sign in (1, -1):
        st, info = sim.minimize(solid64.sheared(sign * delta), p0, f_tol=1e-13, max_iter=200_000)
        assert info.converged
        assert neighbour_pairs(st) == pairs0  # no T1 inside the step
        s.append(sim.energy_stress(st, p0)[0, 1])
    dsdg = (s[0] - s[1]) / (2 * delta)
    # finite-strain truncation ~ delta^2 G''' and the minimiser tolerance 1e-13 / delta
    assert g == pytest.approx(dsdg, rel=1e-5)


def test_modulus_independent_of_step_and_model(solid64):
    g = M.shear_modulus(solid64, 3.7)
    assert M.shear_modulus(solid64, 3.7, h=1e-5) == pytest.approx(g, rel=1e-7)
    assert M.shear_modulus(solid64, 3.7, model=ref.ReferenceModel) == pytest.approx(g, rel=1e-7)


def test_fluid_state_modulus_at_floor(fluid64):
    """p0 = 3.95 (fluid): the energy minimum is a manifold of zero-energy states, the Hessian
    has ~N zero modes and G sits at the numerical floor (measured ~1e-11, see modulus.py)."""
    g, det = M.shear_modulus(fluid64, 3.95, return_details=True)
    assert det["affine"] > 0.1  # the affine response alone is stiff ...
    assert abs(g) < 1e-9  # ... and non-affine relaxation cancels it to round-off
    assert det["n_dropped"] > 32


def test_details_report_shortest_edge_and_residual(fluid64):
    # fluid states have very short edges: the reported shortest edge is the exact one
    _, det = M.shear_modulus(fluid64, 3.95, return_details=True)
    assert det["min_edge"] == pytest.approx(ref.edge_list(fluid64)["length"].min(), abs=1e-12)
    assert det["residual"] < 1e-12
    assert det["area"] == pytest.approx(64.0)


def test_bad_arguments(solid64):
    with pytest.raises(ValueError, match="only finite differences"):
        M.shear_modulus(solid64, 3.7, method="analytic")
    with pytest.raises(ValueError, match="threshold"):
        M.shear_modulus(solid64, 3.7, threshold=-1)
    with pytest.raises(ValueError, match="step"):
        M.hessian(solid64, 3.7, h=0.5)
    with pytest.raises(ValueError, match="model"):
        M.hessian(solid64, 3.7, model="gpu")
    with pytest.raises(ValueError, match="sim.State"):
        M.hessian(np.zeros((4, 2)), 3.7)


# ----------------------------------------------------------------------------- normal modes


def test_normal_modes(solid64):
    h = M.hessian(solid64, 3.7)
    lam, vec = M.normal_modes(solid64, 3.7, k=6, hessian_matrix=h)
    assert lam.shape == (6,) and vec.shape == (128, 6)
    assert np.all(np.diff(lam) >= 0)
    np.testing.assert_allclose(vec.T @ vec, np.eye(6), atol=1e-10)
    np.testing.assert_allclose(M.translations(64).T @ vec, 0.0, atol=1e-10)
    np.testing.assert_allclose(h @ vec, vec * lam, atol=1e-8)
    # the full spectrum has two (near-)zero translations below these
    full = np.linalg.eigvalsh(h)
    np.testing.assert_allclose(lam, full[2:8], rtol=1e-8)
    assert np.abs(full[:2]).max() < 1e-7
    # through the package-level lazy wrapper, computing its own Hessian
    lam2, _ = sim.normal_modes(solid64, 3.7, k=3)
    np.testing.assert_allclose(lam2, lam[:3], rtol=1e-8)
