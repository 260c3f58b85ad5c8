"""The marginal likelihood behind ABIC (tissuestress.stress.abic) against brute-force
numerical integration, its rank and null space against dense linear algebra, and its ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from _force_networks import balanced_periodic
from numba.core import sigutils
from scipy.optimize import minimize_scalar

from tissuestress.stress import abic, forces, kernels


def _brute_neg2_log_marginal(A, K, mu, s2, n=41, half_width=9.0):
    """-2 log of the integral over x = (T, P) of the likelihood of the rank(A) independent
    row combinations (rows projected on an orthonormal basis of range(A), from numpy's SVD)
    times the prior N(T; 1, s2 / mu) and a flat prior on P, by the tensor-product
    trapezoid rule in quadrature coordinates x = x0 + L u (L a Cholesky factor of a
    covariance, u on a box of +-half_width; Jacobian det L), spectrally accurate for this
    smooth, fast-decaying integrand. The integrand is the literal product of densities."""
    A = np.asarray(A, float)
    N, M = A.shape
    u, sv, _ = np.linalg.svd(A, full_matrices=False)
    r = int(np.sum(sv > 1e-10 * sv[0]))
    QA = u[:, :r].T @ A
    w2 = s2 / mu
    b = np.r_[np.ones(K), np.zeros(M - K)]
    H = A.T @ A + mu * np.diag(b)
    x0 = np.linalg.solve(H, mu * b)
    L = np.linalg.cholesky(s2 * np.linalg.inv(H))
    g = np.linspace(-half_width, half_width, n)
    U = np.stack(np.meshgrid(*[g] * M, indexing="ij"), axis=-1).reshape(-1, M)
    X = x0 + U @ L.T
    e = X @ QA.T
    log_f = (-np.sum(e * e, axis=1) / (2 * s2) - np.sum((X[:, :K] - 1) ** 2, axis=1) / (2 * w2)
             - r / 2 * math.log(2 * math.pi * s2) - K / 2 * math.log(2 * math.pi * w2))
    wts = np.prod(np.where(np.isclose(np.abs(U), half_width), 0.5, 1.0), axis=1)
    vol = (g[1] - g[0]) ** M * abs(np.linalg.det(L))
    mx = log_f.max()
    return -2 * (mx + math.log(np.sum(wts * np.exp(log_f - mx)) * vol)), r


def _systems():
    rs = np.random.default_rng(1)
    a1 = rs.standard_normal((2, 3))
    return {
        "more rows than unknowns": rs.standard_normal((5, 3)),
        "fewer rows than unknowns": rs.standard_normal((2, 3)),
        "dependent rows": np.vstack([a1, rs.standard_normal((2, 2)) @ a1]),
        # arc-like rows: two vertex rows plus a row that holds one tension and the pressure
        "vertex and arc rows": np.vstack([rs.standard_normal((2, 3)), [0.0, 0.7, -1.3]]),
    }


@pytest.mark.parametrize("name", list(_systems()))
def test_marginal_likelihood_matches_brute_force_integration(name):
    """The closed form -2 log p(0 | s^2, mu) = (r + K - M) log(2 pi s^2) - K log mu +
    log det H + S / s^2 equals a brute-force integral over the unknowns (2 tensions with the
    Gaussian prior, 1 pressure with a flat prior), for N > M, N < M, dependent rows and arc
    rows, at two (mu, s^2)."""
    A = _systems()[name]
    for mu, s2 in ((0.3, 0.5), (2.0, 0.1)):
        bf, r = _brute_neg2_log_marginal(A, 2, mu, s2)
        cf = abic.neg2_log_marginal(A, 2, mu, s2)
        assert cf == pytest.approx(bf, abs=1e-7), (name, mu, s2)


@pytest.mark.parametrize("name", list(_systems()))
def test_sparse_abic_is_the_profiled_marginal_likelihood(name):
    """Posterior.abic(mu) equals the brute-force -2 log marginal likelihood minimised over s^2
    numerically, plus 2 x 2 hyper-parameters; and its rank (from the slope of log det H)
    equals numpy's."""
    A = _systems()[name]
    post = abic.Posterior(sp.csr_matrix(A), 2)
    assert post.rank == np.linalg.matrix_rank(A)
    for log_mu in (-1.0, 0.3):
        mu = 10.0 ** log_mu
        res = minimize_scalar(lambda ls, mu=mu: _brute_neg2_log_marginal(A, 2, mu, math.exp(ls))[0],
                              bounds=(-12.0, 5.0), method="bounded",
                              options=dict(xatol=1e-7))
        assert post.abic(log_mu) == pytest.approx(res.fun + 4.0, abs=1e-5), name


def test_abic_is_bounded_where_the_row_count_runs_away():
    """More independent rows than unknowns (full-rank A): with the row count N in place of
    rank(A), ABIC falls by (N - M) ln 10 per decade as mu -> 0 (the old failure: all tensions
    -> 0); with the rank it tends to a constant."""
    A = _systems()["more rows than unknowns"]
    N, M = A.shape
    post = abic.Posterior(sp.csr_matrix(A), 2)
    lo = [post.abic(z) for z in (-12.0, -10.0, -8.0)]
    assert max(lo) - min(lo) < 1e-6
    prof = []
    for z in (-10.0, -9.0):
        mu = 10.0 ** z
        b = np.r_[1.0, 1.0, 0.0]
        x = np.linalg.solve(A.T @ A + mu * np.diag(b), mu * b)
        S = np.sum((A @ x) ** 2) + mu * np.sum((x[:2] - 1) ** 2)
        logdet = np.linalg.slogdet(A.T @ A + mu * np.diag(b))[1]
        prof.append(abic.abic_from_parts(S, z, logdet, N + 2 - M, 2))
    assert prof[1] - prof[0] == pytest.approx((N - M) * math.log(10.0), rel=1e-3)


def test_rank_and_null_space_match_dense_linear_algebra():
    """On a periodic balanced network (2 dependent rows: the total force) with holes cut in
    it, the rank from the determinant slope and the tension null space from block inverse
    iteration equal numpy's SVD (rank; the span of the tension rows of the null vectors)."""
    topo, r, T, P, res = balanced_periodic(4, 0)
    net0 = topo.network(r)
    for holes in ((), (0, 5)):
        bal = np.ones(net0.n_vertices, bool)
        for c in holes:
            bal[topo.ring[topo.ptr[c]:topo.ptr[c + 1]]] = False
        net = forces.Network(**{**net0.__dict__, "balanced": bal, "periodic": not holes})
        sysm = forces.assemble(net, 0.0)
        Ad = sysm.A.toarray()
        post = abic.Posterior(sysm.A, sysm.n_t)
        rank = np.linalg.matrix_rank(Ad)
        assert post.rank == rank
        _, sv, vt = np.linalg.svd(Ad)
        null = vt[rank:].T
        basis = forces.tension_null_space(net)
        got = basis[sysm.t_edges]
        u, s, _ = np.linalg.svd(null[:sysm.n_t], full_matrices=False)
        want = u[:, s > 1e-8]
        assert got.shape == want.shape
        # same subspace: the projector difference vanishes
        np.testing.assert_allclose(got @ got.T, want @ want.T, atol=1e-8)
        fr = forces.infer(net, warn=False)
        assert (fr.rank, fr.nullity) == (rank, Ad.shape[1] - rank)


def _arc_network(topo, r, Tp, P, frac=0.35, seed=3, angle_noise=0.0):
    """A third of the junctions of a balanced polygon network made circular arcs with the
    same end forces (T = sqrt(T'^2 + (dP l / 2)^2), tangents rotated by the Laplace angle),
    then every end tangent rotated by N(0, angle_noise) radians. Returns (net, T)."""
    net0 = topo.network(r)
    rng = np.random.default_rng(seed)
    arc = rng.random(net0.n_edges) < frac
    d = net0.edge_vector
    lng = np.hypot(d[:, 0], d[:, 1])
    c = d / lng[:, None]
    jn = np.column_stack([c[:, 1], -c[:, 0]])
    half = 0.5 * (P[net0.left] - P[net0.right]) * lng
    T = np.where(arc, np.hypot(Tp, half), Tp)
    t0 = np.where(arc[:, None], (Tp[:, None] * c + half[:, None] * jn) / T[:, None], c)
    t1 = np.where(arc[:, None], (-Tp[:, None] * c + half[:, None] * jn) / T[:, None], -c)
    tang = np.stack([t0, t1], axis=1)
    a = rng.normal(0.0, angle_noise, tang.shape[:2])
    cs, sn = np.cos(a), np.sin(a)
    tang = np.stack([cs * tang[..., 0] - sn * tang[..., 1],
                     sn * tang[..., 0] + cs * tang[..., 1]], axis=-1)
    return topo.network(r, curved=arc, tangents=tang), T


def test_overdetermined_arc_rows_give_tensions_not_nan():
    """Curved junctions add rows: a balanced periodic network with a third of its junctions
    made arcs has more rows than unknowns; with 1 degree of noise on every end direction
    the rows have full column rank (nullity 0), where the row-count ABIC has no lower bound
    (its global minimum is mu -> 0 with all tensions -> 0). The bounded ABIC gives tensions
    close to the truth, and exact arcs (nullity 1: the truth) come back exactly."""
    topo, r, Tp, P, res = balanced_periodic(4, 0)
    net, T = _arc_network(topo, r, Tp, P)
    fr = forces.infer(net, warn=False)
    np.testing.assert_allclose(fr.tension, T / T.mean(), atol=1e-8)
    net, T = _arc_network(topo, r, Tp, P, angle_noise=np.radians(1.0))
    sysm = forces.assemble(net, 0.0)
    assert sysm.A.shape[0] > sysm.A.shape[1]
    fr = forces.infer(net, warn=False)
    assert fr.ok and np.isfinite(fr.tension).all() and fr.nullity == 0
    assert np.corrcoef(fr.tension, T)[0, 1] > 0.9


class _Curve:
    """Stands in for a Posterior: ABIC(z) given analytically, evaluations counted."""

    def __init__(self, f):
        self.f, self.calls = f, 0

    def abic(self, z):
        self.calls += 1
        return self.f(z)


def test_search_finds_the_global_minimum_of_an_asymmetric_curve_to_xatol():
    # a steep wall on the left, a shallow rise on the right (the shape on image graphs),
    # plus a second, shallower local minimum near z = 3: the search must pick the deeper
    # one and the parabolic refinement land within xatol of the exact minimiser
    z0 = -1.183

    def f(z):
        return (400.0 * math.log1p(math.exp(-3.0 * (z - z0))) + 40.0 * (z - z0)
                - 80.0 * math.exp(-((z - 3.0) / 0.4) ** 2))

    zmin = minimize_scalar(f, bounds=(-4, 2), method="bounded", options=dict(xatol=1e-9)).x
    zloc = minimize_scalar(f, bounds=(2.5, 3.5), method="bounded", options=dict(xatol=1e-9)).x
    assert 2.5 < zloc < 3.5 and f(zmin) < f(zloc) < f(3.5)  # the curve has both minima
    c = _Curve(f)
    z, edge = abic.search(c, -10.0, 4.0)
    assert edge == ""
    assert abs(z - zmin) < 0.004
    # the warm start from a nearby value finds the same minimum
    c2 = _Curve(f)
    z2, edge2 = abic.search(c2, -10.0, 4.0, start=zmin + 0.3)
    assert edge2 == "" and abs(z2 - zmin) < 0.004


def test_search_end_rules_on_monotone_curves():
    assert abic.search(_Curve(lambda z: z), -10.0, 4.0) == (-10.0, "lower")
    assert abic.search(_Curve(lambda z: -z), -10.0, 4.0) == (4.0, "upper")
    # an interior dip shallower than tol below the lower end: the lower end
    z, edge = abic.search(_Curve(lambda z: -0.5 * math.exp(-(z + 3.0) ** 2)), -10.0, 4.0)
    assert edge == "lower"


def _ldl_cases():
    """Symmetric matrices H = A^T A + mu B^T B (+ a tiny pressure-only eigenvalue): a balanced
    periodic network at the lowest nullity probe (null directions: eigenvalues ~1e-10, cond
    ~1e11), random sparse rows with fewer rows than unknowns (N < M), and the same with its
    columns scaled over 8 decades (ill-conditioned), and rows that leave a tension out."""
    topo, r, T, P, res = balanced_periodic(4, 0)
    sysm = forces.assemble(topo.network(r), 0.0)
    rng = np.random.default_rng(5)
    A2 = (sp.random(60, 80, density=0.06, random_state=rng)
          + sp.csr_matrix((rng.uniform(0.5, 1.0, 80), (np.arange(80) % 60, np.arange(80))),
                          shape=(60, 80))).tocsr()  # no empty column
    A3 = A2 @ sp.diags(10.0 ** rng.uniform(-4, 4, 80))
    A4 = rng.standard_normal((8, 6))
    A4[:, 2] = 0.0  # a tension that no row holds: its diagonal is mu alone
    return {"periodic, mu = 1e-10": (sysm.A, sysm.n_t, 1e-10),
            "N < M": (A2, 50, 0.3), "columns over 8 decades": (A3, 50, 1e-3),
            "a tension column no row holds": (A4, 4, 1e-10)}


@pytest.mark.parametrize("name", list(_ldl_cases()))
def test_sparse_ldl_factor_matches_dense_linear_algebra(name):
    """The Posterior's sparse LDL^T factor (numba kernels, fill-reducing ordering) gives numpy's
    log det H and solves H x = b backward stably, on rank-deficient, N < M and badly scaled
    systems; the pattern of L is the exact fill of the ordered matrix (a dense Cholesky of a
    random SPD matrix with H's ordered pattern has its nonzeros where, and only where, the
    symbolic factorisation put them)."""
    A, K, mu = _ldl_cases()[name]
    post = abic.Posterior(sp.csr_matrix(A), K)
    H = post.matrix(mu).toarray()
    lu = post.factor(mu)
    sign, logdet = np.linalg.slogdet(H)
    assert sign > 0
    assert lu.logdet() == pytest.approx(logdet, abs=1e-7 * max(1.0, abs(logdet)))
    b = np.random.default_rng(0).standard_normal((H.shape[0], 3))
    x = post.solve(lu, b)
    res = np.abs(H @ x - b).max() / (np.abs(H).sum(1).max() * np.abs(x).max())
    assert res < 1e-13
    # pattern: a random SPD matrix with the ordered pattern of H (diagonal dominance)
    Hp = H[np.ix_(lu.perm, lu.perm)] != 0
    R = np.where(Hp, np.random.default_rng(1).uniform(0.5, 1.0, Hp.shape), 0.0)
    R = R + R.T + np.diag(2.0 * Hp.sum(1) + 1.0)
    Ld = np.linalg.cholesky(R)
    want = np.abs(Ld) > 1e-300
    got = np.zeros_like(want)
    for j in range(H.shape[0]):
        got[lu.Li[lu.Lp[j]:lu.Lp[j + 1]], j] = True
    assert np.array_equal(got, want)


def test_sparse_ldl_factor_reports_an_exactly_singular_matrix():
    """A pressure column that no row holds (an exactly singular H: no prior, no row) raises
    RuntimeError, which forces.infer takes as an infinite condition number (as SuperLU's
    exactly singular factor was); with that column held by a row it factors."""
    with pytest.raises(RuntimeError, match="singular"):
        abic.Posterior(sp.csr_matrix(np.array([[1.0, 0.5, 0.0], [0.2, 1.0, 0.0]])), 2)
    post = abic.Posterior(sp.csr_matrix(np.array([[1.0, 0.5, 0.0], [0.2, 1.0, 0.3]])), 2)
    assert np.isfinite(post.abic(0.0))


@pytest.mark.parametrize("name", list(_ldl_cases()))
def test_abic_parts_without_the_mode_match_the_mode(name):
    """S(mu) from the forward substitution alone (m^T H^-1 m) equals |A x|^2 + mu |x_T - m|^2
    at the mode x = mu H^-1 m solved in full, and ABIC from it equals abic_from_parts with a
    dense log det, on rank-deficient, N < M and badly scaled systems."""
    A, K, mu = _ldl_cases()[name]
    A = sp.csr_matrix(A)
    post = abic.Posterior(A, K)
    for z in (math.log10(mu), 0.0):
        f = post.abic(z)
        x, S, _ = post.mode(z)
        direct = float(np.sum((A @ x) ** 2) + 10.0 ** z * np.sum((x[:K] - 1.0) ** 2))
        assert S == pytest.approx(direct, rel=1e-8, abs=1e-12 * max(1.0, float(x @ x)))
        logdet = np.linalg.slogdet(post.matrix(10.0 ** z).toarray())[1]
        assert f == pytest.approx(abic.abic_from_parts(S, z, logdet, post.n_data, K),
                                  rel=1e-10, abs=1e-6)


def test_refinement_is_not_stopped_by_a_vertex_on_a_grid_point():
    """A parabola through the grid bracket (-3.5, 0, 4) whose vertex falls on the grid point
    0 (the curve is symmetric there at the grid scale but its minimum sits 0.2 decades off)
    must not end the search: it reaches the minimum, to 2 xatol."""
    z0 = 0.2

    def f(z):  # log-cosh well: parabolic near z0, linear far away, symmetric about z0
        return 50.0 * math.log(math.cosh(4.0 * (z - z0))) + 1e3

    zmin = minimize_scalar(f, bounds=(-1, 1), method="bounded", options=dict(xatol=1e-10)).x
    z, edge = abic.search(_Curve(f), -10.0, 4.0)
    assert edge == "" and abs(z - zmin) < 2 * 5e-4


def test_warm_start_walks_downhill_and_checks_the_upper_end():
    """A warm start 0.4 decades from the minimum walks to it (steps growing 2.5-fold) and
    refines it with fewer evaluations than the cold search; a warm start next to an interior
    minimum that lies above ABIC at the upper end falls back to the grid and answers the
    upper end, as the cold search does."""
    zmin = -1.3

    def f(z):
        return 400.0 * math.log1p(math.exp(-3.0 * (z - zmin))) + 40.0 * (z - zmin)

    zt = minimize_scalar(f, bounds=(-4, 2), method="bounded", options=dict(xatol=1e-10)).x
    cold, warm = _Curve(f), _Curve(f)
    zc, _ = abic.search(cold, -10.0, 4.0)
    zw, edge = abic.search(warm, -10.0, 4.0, start=zt + 0.4)
    assert edge == "" and abs(zw - zt) < 2 * 5e-4 and abs(zc - zt) < 2 * 5e-4
    assert warm.calls < cold.calls

    def g(z):  # a local minimum at 0 and a lower plateau at the upper end
        return 20.0 * (1.0 - math.exp(-z * z)) - 60.0 / (1.0 + math.exp(-6.0 * (z - 3.5)))

    assert abic.search(_Curve(g), -10.0, 4.0, start=0.05) == abic.search(_Curve(g), -10.0,
                                                                         4.0)
    assert abic.search(_Curve(g), -10.0, 4.0)[1] == "upper"


def test_ldl_kernel_signatures_are_the_ones_force_inference_calls():
    """Each LDL^T kernel's declared signature (for precompiling on a second core) is the one
    type specialisation that a Posterior's factor, solve and ABIC create."""
    post = abic.Posterior(sp.csr_matrix(np.random.default_rng(0).standard_normal((8, 6))), 4)
    post.mode(0.0)
    post.solve(post.factor(1.0), np.ones((6, 2)))
    for k, sig in kernels.LDL_KERNELS:
        assert k.signatures == [sigutils.normalize_signature(sig)[0]], k.__name__


def test_a_minimum_between_the_last_grid_points_is_not_taken_for_the_end():
    """ABIC(1) > ABIC(1e4) with the minimum at mu ~ 4 in between (the shape of some WT3
    frames: a steep wall, a sharp minimum, a rise to a plateau at large mu): the search
    refines that minimum instead of answering the upper end; a plateau that is lowest at the
    end is still the upper end."""
    zmin = 0.6

    def f(z):  # WT3 frame 13: 3209 at mu = 1, 3125 at 1e4, 3055 at mu ~ 4
        u = z - zmin
        return 3055.0 + 70.0 * math.tanh(u) ** 2 + 400.0 * u * u / (1.0 + math.exp(8.0 * u))

    assert f(0.0) > f(4.0) > f(2.0) > f(zmin)
    zt = minimize_scalar(f, bounds=(0, 2), method="bounded", options=dict(xatol=1e-10)).x
    z, edge = abic.search(_Curve(f), -10.0, 4.0)
    assert edge == "" and abs(z - zt) < 2 * 5e-4
    assert abic.search(_Curve(lambda z: -math.tanh(z)), -10.0, 4.0) == (4.0, "upper")


def test_refinement_does_not_creep_on_a_flat_bottomed_minimum():
    """On a minimum flatter than a parabola (quartic at the bottom, as ABIC is where the
    prior and the data trade evenly) successive parabolas through one far end point and two
    close ones creep toward the minimum in ever shorter steps; Brent's safeguard (a parabolic
    step must be shorter than half the step before the last, else golden section) reaches it
    to 2 xatol in fewer evaluations than the 28 the unguarded refinement took (22)."""
    z0 = 0.8

    def f(z):
        return (z - z0) ** 4 + 0.01 * (z - z0) ** 2

    c = _Curve(f)
    z, edge = abic.search(c, -10.0, 4.0)
    assert edge == "" and abs(z - z0) < 2 * 5e-4
    assert c.calls <= 24
