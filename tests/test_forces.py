"""Force inference (tissuestress.stress.forces): exactness, ABIC, hard cases."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from _force_networks import PeriodicTopology, balanced_periodic

from tissuestress import sim
from tissuestress.junctions import graph
from tissuestress.stress import abic, forces
from tissuestress.stress.forces import ForceWarning


@pytest.fixture(scope="module")
def exact():
    topo, r, T, P, res = balanced_periodic(4, 0)
    assert res < 1e-12
    return topo, r, T, P


@pytest.fixture(scope="module")
def noisy():
    topo, r, T, P, _ = balanced_periodic(4, 0, noise=0.03)
    return topo, r


def _normalised(T, P):
    return T / T.mean(), (P - P.mean()) / T.mean()


def test_exact_recovery_on_a_force_balanced_network(exact):
    """Known tensions and pressures of an exactly balanced periodic network come back to
    round-off (the geometry was relaxed with an independent cell-by-cell force routine)."""
    topo, r, T, P = exact
    net = topo.network(r)
    with pytest.warns(ForceWarning, match="lower end"):
        fr = forces.infer(net, merge_length=0)
    Tn, Pn = _normalised(T, P)
    np.testing.assert_allclose(fr.tension, Tn, atol=1e-9)
    np.testing.assert_allclose(fr.pressure, Pn, atol=1e-9)
    assert fr.residual < 1e-12
    assert fr.n_rows == 2 * net.n_vertices and fr.n_tensions == net.n_edges
    # Batchelor stress of the truth (independently: sum over cells of their polygons)
    sig = np.zeros((2, 2))
    d = net.edge_vector
    for k in range(net.n_edges):
        sig += Tn[k] * np.outer(d[k], d[k]) / np.hypot(*d[k])
    sig -= np.sum(Pn * net.cell_area) * np.eye(2)
    sig /= net.cell_area.sum()
    np.testing.assert_allclose(fr.stress, sig, atol=1e-9)
    # area-weighted mean of the cell stresses is the tissue stress
    np.testing.assert_allclose(
        np.einsum("c,cij->ij", net.cell_area, fr.cell_stress) / net.cell_area.sum(), fr.stress,
        atol=1e-12)


def test_sides_from_angles_match_the_simulator_orientation():
    """The left/right cells found from the angular order at the vertices (used for image
    graphs) equal the counter-clockwise ring orientation of the exact tessellation."""
    topo = PeriodicTopology(6, 1)
    n0 = topo.net0
    cells2 = np.column_stack([n0.left, n0.right])
    left, right = forces.sides_from_angles(n0.edges, cells2, n0.end_tangents, n0.n_vertices)
    np.testing.assert_array_equal(left, n0.left)
    np.testing.assert_array_equal(right, n0.right)


def test_abic_matches_a_dense_computation(noisy):
    """ABIC(mu) from the sparse LU equals n_d log(2 pi S / n_d) + n_d - K log mu + log det H
    + 4, n_d = rank(A) + K - M, computed with dense numpy (S from the residual itself, not
    the identity used in the code; the rank from numpy's SVD, not the code's determinant
    slope)."""
    topo, r = noisy
    net = topo.network(r)
    sysm = forces.assemble(net, 0.0)
    A = sysm.A.toarray()
    N, M = A.shape
    K = sysm.n_t
    B = np.eye(M)[:K]
    z = np.array([-3.0, -1.5, 0.0, 1.0])
    got = forces.abic_curve(net, z, merge_length=0)
    for zi, g in zip(z, got, strict=True):
        mu = 10.0 ** zi
        H = A.T @ A + mu * B.T @ B
        x = np.linalg.solve(H, mu * B.T @ np.ones(K))
        S = np.sum((A @ x) ** 2) + mu * np.sum((B @ x - 1) ** 2)
        nd = np.linalg.matrix_rank(A) + K - M
        want = (nd * np.log(2 * np.pi * S / nd) + nd - K * np.log(mu)
                + np.linalg.slogdet(H)[1] + 4)
        assert g == pytest.approx(want, abs=1e-8 * abs(want))


def test_abic_minimum_lands_near_the_true_ratio():
    """Data generated from the Bayesian model itself (T ~ N(1, w^2), every vertex force
    ~ N(0, s^2)): the ABIC minimum lands near mu = s^2 / w^2: within 0.2 decades on a 36-cell
    network, and on average within 0.3 decades over five 16-cell ones (measured: -0.19,
    -0.42, -0.15, -0.02, -0.03 decades)."""
    s, w = 0.05, 0.1
    mu_true = s * s / (w * w)
    topo, r, T, P, res = balanced_periodic(6, 0, t_spread=w, a_spread=0.2, noise=s,
                                           gaussian=True, jitter=0.2)
    assert res < 1e-10
    fr = forces.infer(topo.network(r), merge_length=0)
    assert abs(np.log10(fr.mu / mu_true)) < 0.2
    assert np.corrcoef(fr.tension, T)[0, 1] > 0.6
    g = fr.abic_grid
    assert g[np.argmin(g[:, 1]), 0] == pytest.approx(np.log10(fr.mu), abs=1e-9)
    errs = []
    for seed in (0, 2, 3, 4, 5):
        topo, r, T, P, res = balanced_periodic(4, seed, t_spread=w, a_spread=0.2, noise=s,
                                               gaussian=True, jitter=0.2)
        assert res < 1e-10
        errs.append(np.log10(forces.infer(topo.network(r), merge_length=0).mu / mu_true))
    assert abs(np.mean(errs)) < 0.3 and np.max(np.abs(errs)) < 0.6


def _force_matrix(topo, r, rows_mask):
    """Dense A from the independent force routine: column k = forces of unit T_k / P_c."""
    ne, nc = topo.net0.n_edges, topo.n_cells
    cols = []
    for k in range(ne + nc):
        x = np.zeros(ne + nc)
        x[k] = 1.0
        cols.append(topo.vertex_forces(r, x[:ne], x[ne:])[rows_mask].ravel())
    return np.array(cols).T


def test_border_and_hole_vertices_have_no_balance(exact):
    """Vertices on a hole (all corners of two cells) and a few more 'border' vertices get no
    balance: edges with no balanced end and cells with no balanced corner are NaN; the rest
    is the Bayesian posterior mode at the chosen mu computed densely from the independent
    force routine (tensions normalised to mean 1, pressures to mean 0). With the ABIC's own
    choice (exact data: the lower end) it is the exactly balanced solution closest to the
    prior mean, computed densely from the rows' null space (numpy's SVD)."""
    topo, r, T, P = exact
    net0 = topo.network(r)
    bal = np.ones(net0.n_vertices, bool)
    ring = topo.ring
    for c in (0, 5):
        bal[ring[topo.ptr[c]:topo.ptr[c + 1]]] = False
    bal[[1, 9]] = False
    net = forces.Network(**{**net0.__dict__, "balanced": bal, "periodic": False})
    mu = 0.05
    fr = forces.infer(net, merge_length=0, warn=False, mu=mu)
    e = net.edges
    has_eq = bal[e[:, 0]] | bal[e[:, 1]]
    assert np.isnan(fr.tension[~has_eq]).all() and np.isfinite(fr.tension[has_eq]).all()
    A = _force_matrix(topo, r, bal)
    ne = net.n_edges
    used = np.abs(A).sum(axis=0) > 0
    assert (used[:ne] == has_eq).all()
    cell_used = used[ne:]
    assert np.isnan(fr.pressure[~cell_used]).all()
    assert np.isfinite(fr.pressure[cell_used]).all()
    Au = A[:, used]
    nt = int(has_eq.sum())
    # pin the pressure gauge on the first used cell, as any gauge gives the same mode
    Au = np.delete(Au, nt, axis=1)
    H = Au.T @ Au
    H[:nt, :nt] += mu * np.eye(nt)
    rhs = np.zeros(H.shape[0])
    rhs[:nt] = mu
    x = np.linalg.solve(H, rhs)
    t0 = x[:nt] / x[:nt].mean()
    np.testing.assert_allclose(fr.tension[has_eq], t0, atol=1e-7)
    p0 = np.r_[0.0, x[nt:]] / x[:nt].mean()
    p0 -= p0.mean()
    np.testing.assert_allclose(fr.pressure[cell_used], p0, atol=1e-7)
    # the cells with NaN pressure or tension are out of the stress
    assert np.isnan(fr.cell_stress[~cell_used]).all()
    # ABIC's choice on exact data: the balanced solution closest to the prior mean (the
    # free edges at the hole and the border vertices leave several balanced patterns)
    fa = forces.infer(net, merge_length=0, warn=False)
    assert fa.abic_edge == "lower"
    _, sv, vt = np.linalg.svd(Au)
    null = vt[sv.size:].T if sv.size < Au.shape[1] else vt[np.abs(sv) < 1e-9 * sv[0]].T
    assert fa.nullity == null.shape[1] >= 1
    z = np.linalg.lstsq(null[:nt], np.ones(nt), rcond=None)[0]
    x0 = null @ z
    np.testing.assert_allclose(fa.tension[has_eq], x0[:nt] / x0[:nt].mean(), atol=1e-8)


def test_curved_junctions_use_their_end_directions(exact):
    """Turn a third of the junctions of a balanced polygon network into circular arcs with
    the same end forces (T = sqrt(T'^2 + (dP l / 2)^2), tangents rotated by the Laplace
    angle): with the arc model the arcs' tensions and all pressures are exact; counting the
    arcs' pressure load at the vertices as well (curved flag off) is off by > 1e-3."""
    topo, r, Tp, P = exact
    net0 = topo.network(r)
    rng = np.random.default_rng(3)
    arc = rng.random(net0.n_edges) < 0.35
    d = net0.edge_vector
    lng = np.hypot(d[:, 0], d[:, 1])
    c = d / lng[:, None]
    jn = np.column_stack([c[:, 1], -c[:, 0]])
    dP = P[net0.left] - P[net0.right]
    half = 0.5 * dP * lng
    T = np.where(arc, np.hypot(Tp, half), Tp)
    t0 = np.where(arc[:, None], (Tp[:, None] * c + half[:, None] * jn) / T[:, None], c)
    t1 = np.where(arc[:, None], (-Tp[:, None] * c + half[:, None] * jn) / T[:, None], -c)
    tang = np.stack([t0, t1], axis=1)
    assert np.degrees(np.arccos(np.sum(t0 * c, axis=1)))[arc].max() > 3.0
    net = topo.network(r, curved=arc, tangents=tang)
    with pytest.warns(ForceWarning):
        fr = forces.infer(net, merge_length=0)
    Tn, Pn = _normalised(T, P)
    np.testing.assert_allclose(fr.tension, Tn, atol=1e-8)
    np.testing.assert_allclose(fr.pressure, Pn, atol=1e-8)
    wrong = forces.infer(topo.network(r, curved=None, tangents=tang), merge_length=0,
                         warn=False)
    assert np.abs(wrong.tension - Tn).max() > 1e-3


def test_square_lattice_four_fold_vertices_are_merged_and_ill_conditioned():
    """The square lattice's Voronoi vertices come in coincident pairs (zero-length edges):
    they are contracted into four-fold vertices; a checkerboard pressure exerts no force on
    any of them, so the pressures are undetermined: a warning, pressures NaN, tensions kept
    (all equal by symmetry)."""
    net = sim.force_network(sim.square_lattice(6))
    assert (net.length < 1e-9).sum() == 36
    with pytest.warns(ForceWarning, match="do not determine the pressures"):
        fr = forces.infer(net)
    assert fr.ill_conditioned and fr.n_merged == 36
    assert np.isnan(fr.pressure).all()
    short = net.length < 1e-9
    assert np.isnan(fr.tension[short]).all()
    np.testing.assert_allclose(fr.tension[~short], 1.0, atol=1e-8)
    assert fr.n_balanced == 36  # 72 Voronoi vertices merged pairwise
    assert fr.stress[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_merge_rule_contracts_junctions_up_to_merge_length(exact):
    """The one junction at most merge_length long is contracted (NaN tension, one balance
    fewer); every other junction keeps a finite tension."""
    topo, r, T, P = exact
    net = topo.network(r)
    lng = np.sort(net.length)
    ml = 0.5 * (lng[0] + lng[1])
    with pytest.warns(ForceWarning):
        fr = forces.infer(net, merge_length=ml)
    k = int(np.argmin(net.length))
    assert fr.n_merged == 1 and np.isnan(fr.tension[k])
    assert np.isfinite(np.delete(fr.tension, k)).all()
    assert fr.n_rows == 2 * (net.n_vertices - 1)
    with pytest.raises(ValueError, match="merge_length"):
        forces.infer(net, merge_length=-1)


def test_too_few_cells_gives_nan_and_a_message():
    lab = np.zeros((40, 40), np.int32)
    lab[:, :20] = 1
    lab[:20, 20:] = 2
    lab[20:, 20:] = 3
    g = graph.extract(lab)
    fr = forces.infer(g)
    assert not fr.ok and "min_vertices" in fr.message
    assert np.isnan(fr.tension).all() and np.isnan(fr.stress).all()
    assert fr.tension.shape == (g.n_edges,)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="JunctionGraph"):
        forces.infer(np.zeros((3, 3)))
    net = sim.force_network(sim.hexagonal_lattice(4, 4))
    with pytest.raises(ValueError, match="mu must be"):
        forces.infer(net, mu=-1.0)
    with pytest.raises(ValueError, match="mu_range"):
        forces.infer(net, mu_range=(1.0, 0.1))


def test_fixed_mu_and_to_dict(noisy):
    topo, r = noisy
    net = topo.network(r)
    fr = forces.infer(net, mu=0.1, merge_length=0)
    assert fr.mu == pytest.approx(0.1)
    assert np.mean(fr.tension) == pytest.approx(1.0)
    d = fr.to_dict()
    assert d["sigma_xy"] == pytest.approx(fr.sigma_xy) and d["message"] == ""
    assert 0 < fr.stress_std[0, 1] < 0.1


def test_stress_std_matches_the_spread_over_noise_draws(noisy):
    """The posterior standard deviation of sigma_xy at fixed mu matches the spread of
    sigma_xy over draws from the Gaussian posterior (sampled through the factor)."""
    topo, r = noisy
    net = topo.network(r)
    fr = forces.infer(net, mu=0.1, merge_length=0)
    sysm = forces.assemble(net, 0.0)
    post = abic.Posterior(sysm.A, sysm.n_t)
    x, S, lu = post.mode(-1.0)
    s2 = S / post.n_data
    rng = np.random.default_rng(0)
    vals = []
    A = sysm.A.toarray()
    K = sysm.n_t
    for _ in range(300):
        # posterior draws x ~ N(x_hat, s2 H^-1) via the factor: x_hat + H^-1 (A^T e + sqrt(mu) f)
        e = rng.standard_normal(A.shape[0]) * np.sqrt(s2)
        f = np.zeros(A.shape[1])
        f[:K] = rng.standard_normal(K) * np.sqrt(s2 * 0.1)
        xs = x + post.solve(lu, A.T @ e + f)
        t = np.full(net.n_edges, np.nan)
        t[sysm.t_edges] = xs[:K] / xs[:K].mean()
        vals.append(forces.batchelor_stress(net, t, fr.pressure)[1][0, 1])
    assert np.std(vals) == pytest.approx(fr.stress_std[0, 1], rel=0.2)


def test_exact_voronoi_geometry_gives_the_maxwell_cremona_self_stress():
    """A Voronoi tessellation is exactly force-balanced with zero pressures and tensions
    proportional to the distance between the two cell centres (its reciprocal diagram is the
    Delaunay triangulation, whose edges are perpendicular to the Voronoi edges). On a torus
    this is the only balanced solution, so force inference on exact simulator geometry
    returns it, whatever the model's own tensions 2[(p_i - p0) + (p_j - p0)] are."""
    st = sim.random_state(64, seed=4, p0=3.75)
    net = sim.force_network(st)
    fr = forces.infer(net, merge_length=0, warn=False)
    tess = sim.tessellate(st)
    # distance between the centres = twice the distance of centre i to the edge's line
    ptr = tess.topology.ring_ptr
    pv = tess.polygon_vertices
    cell = np.repeat(np.arange(64), np.diff(ptr))
    k = np.arange(ptr[-1]) - ptr[cell]
    nxt = ptr[cell] + (k + 1) % np.diff(ptr)[cell]
    d = pv[nxt] - pv
    dist = 2 * np.abs(pv[:, 0] * d[:, 1] - pv[:, 1] * d[:, 0]) / np.hypot(d[:, 0], d[:, 1])
    other = tess.topology.tri_cells[tess.topology.ring_tri, (tess.topology.ring_corner + 2) % 3]
    keep = cell < other
    want = dist[keep] / dist[keep].mean()
    np.testing.assert_allclose(fr.tension, want, rtol=1e-7)
    np.testing.assert_allclose(fr.pressure, 0.0, atol=1e-7)


def test_infer_docstring_example_runs():
    """The Examples section of forces.infer runs and gives what it shows."""
    finder = doctest.DocTestFinder()
    tests = [t for t in finder.find(forces.infer, "infer", globs={}) if t.examples]
    assert tests
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for t in tests:
        runner.run(t)
    assert runner.summarize(verbose=False).failed == 0


def test_ill_conditioned_frame_keeps_the_deviatoric_stress_and_its_sd():
    """A square lattice leaves the pressures undetermined (ill-conditioned): the isotropic
    stress and its s.d. are NaN, the shear stress sigma_xy is kept and so is its posterior
    s.d. (it needs no pressure; it was NaN while sigma_xy was given)."""
    res = forces.infer(sim.force_network(sim.square_lattice(6)), warn=False)
    assert res.ill_conditioned
    assert np.isfinite(res.stress[0, 1]) and np.isfinite(res.stress_std[0, 1])
    assert res.stress_std[0, 1] >= 0
    assert np.isnan(res.stress[[0, 1], [0, 1]]).all()
    assert np.isnan(res.stress_std[[0, 1], [0, 1]]).all()
