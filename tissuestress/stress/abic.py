"""Empirical-Bayes machinery of force inference: the marginal likelihood, its ABIC, the
search for its minimum and the identifiability of the tensions.

Model
-----
Rows ``A x = eps`` with ``x = (T, P)`` (``K`` tensions, then ``M - K`` pressures with one
pressure per connected set of cells pinned: the gauge), ``eps ~ N(0, s^2 I)``; prior
``T ~ N(m, w^2 I_K)`` (``m = 1``: tensions around a common mean; or a previous frame's
tensions), flat on the pressures; ``mu = s^2 / w^2``.

Marginal likelihood
-------------------
Only the ``r = rank(A)`` combinations of rows in the range of ``A`` carry information (a
combination of rows that vanishes identically, e.g. the total force of a periodic network,
is observed as 0 whatever the noise; counting it as data makes the likelihood diverge as
s -> 0). Project the rows on an orthonormal basis Q of range(A) (``|Q^T A x| = |A x|``).
With ``H(mu) = A^T A + mu B^T B`` (B picks the tensions) positive definite and
``S(mu) = min_x |A x|^2 + mu |B x - m|^2`` at the posterior mode ``x_mu``,

    -2 log p(0 | s^2, mu) = (r + K - M) log(2 pi s^2) - K log mu + log det H(mu) + S / s^2,

(Gaussian integral over x: ``(2 pi s^2)^(M/2) det(H)^(-1/2)``), the same formula for N > M and
N < M. At its maximum ``s^2 = S / (r + K - M)``; with two hyper-parameters,

    ABIC(mu) = n_d log(2 pi S / n_d) + n_d - K log mu + log det H(mu) + 4,   n_d = r + K - M,

which is Ishihara & Sugimura's ABIC with ``r`` in place of the row count (the published code's
``NKM``; the two agree when the rows are independent, ``r = N``).

Ends of the range. With the nullity ``d = M - r`` of A, as mu -> 0: ``S ~ c mu`` and ``log det
H ~ d log mu``, so ABIC -> const (slope ``(r + K - M) - K + d = 0``); with ``N`` in place of
``r`` the slope is ``(N - r) ln 10`` per decade and ABIC falls without bound whenever rows are
dependent or more numerous than unknowns with a full-rank A. As mu -> infinity, ABIC ->
const too. ABIC is therefore bounded on (0, inf), and its minimum can sit at either end:

* lower end (the data are balanced better than the prior says): the estimate is the limit
  mu -> 0 of the normalised mode, i.e. the tensions that minimise |A x|^2 with their mean
  fixed (exactly balanced solutions closest to the prior mean when A has a null space;
  constrained least squares, as CellFIT, when it has none);
* upper end (the prior dominates): the mode at the upper end of the range, tensions close to
  uniform.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spilu

from tissuestress.stress import kernels

__all__ = ["Posterior", "search", "neg2_log_marginal", "abic_from_parts", "NULLITY_PROBE",
           "ABIC_TOL", "WARM_STEP",
           "LOCAL_WIDTH"]

#: log10 of the two hyper-parameters at which the slope of log det H(mu) counts the null
#: directions of A (far below the smallest non-zero eigenvalue of A^T A, whose tension
#: diagonal is 1-2); the lower one is the search grid's lowest point, the upper one an extra
#: factorisation.
NULLITY_PROBE = (-10.0, -9.0)
#: ABIC difference below which an interior minimum is not preferred to the lower end.
ABIC_TOL = 1.0


def abic_from_parts(S, log_mu, logdet, n_data, n_t):
    """ABIC from its parts (module docstring): ``n_d log(2 pi S / n_d) + n_d - K log mu +
    log det H + 4`` with ``n_d = n_data`` (``r + K - M``) and ``K = n_t``. Natural logs."""
    nd = max(int(n_data), 1)
    mu_ln = log_mu * math.log(10.0)
    return nd * math.log(2.0 * math.pi * max(S, 1e-300) / nd) + nd - n_t * mu_ln + logdet + 4.0


def neg2_log_marginal(A, n_t, mu, s2, rank=None):
    """Closed-form ``-2 log p(0 | s^2, w^2 = s^2 / mu)`` of the model (dense; for tests and
    small systems).

    Parameters
    ----------
    A : (N, M) array_like
        Rows (tension columns first, gauge already pinned).
    n_t : int
        Number of tension columns K.
    mu, s2 : float
        Hyper-parameter and noise variance.
    rank : int, optional
        Number of independent rows r (default: numpy's rank of A).

    Returns
    -------
    float
    """
    A = np.asarray(A, dtype=np.float64)
    M = A.shape[1]
    r = np.linalg.matrix_rank(A) if rank is None else int(rank)
    b = np.r_[np.ones(n_t), np.zeros(M - n_t)]
    H = A.T @ A + mu * np.diag(b)
    x = np.linalg.solve(H, mu * b)
    S = float(np.sum((A @ x) ** 2) + mu * np.sum((x[:n_t] - 1.0) ** 2))
    _, logdet = np.linalg.slogdet(H)
    return ((r + n_t - M) * math.log(2 * math.pi * s2) - n_t * math.log(mu) + logdet
            + S / s2)


class _Factor:
    """An LDL^T factor of H(mu) permuted by a fill-reducing ordering (``perm``: the original
    index of each permuted row), from :func:`tissuestress.stress.kernels.ldl_numeric`; ``Lp,
    Li`` the pattern of L (CSC), ``layout`` its supernodes (:func:`kernels.ldl_supernodes`)."""

    def __init__(self, Lp, Li, layout, Lx, D, perm):
        self.Lp, self.Li, self.layout, self.Lx, self.D, self.perm = Lp, Li, layout, Lx, D, perm

    def solve(self, rhs):
        rhs = np.asarray(rhs, dtype=np.float64)
        B = np.ascontiguousarray(rhs[self.perm].reshape(rhs.shape[0], -1))
        kernels.ldl_solve(*self.layout, self.Lx, self.D, B)
        out = np.empty_like(B)
        out[self.perm] = B
        return out.reshape(rhs.shape)

    def quad(self, rhs) -> float:
        """``rhs^T H^-1 rhs`` for one (M,) vector: a forward substitution only."""
        B = np.ascontiguousarray(np.asarray(rhs, dtype=np.float64)[self.perm].reshape(-1, 1))
        kernels.ldl_forward(*self.layout, self.Lx, B)
        return float(np.sum(B[:, 0] ** 2 / self.D))

    def logdet(self) -> float:
        return float(np.sum(np.log(np.abs(self.D))))


def _ordering(H):
    """Fill-reducing ordering of a symmetric sparse matrix: SuperLU's minimum degree on
    H + H^T (the column permutation of its LU factorisation with symmetric mode), taken from
    an incomplete factorisation of a diagonally dominant matrix with H's pattern that drops
    every off-diagonal entry, so that only the ordering costs (it depends on the pattern
    only). Returns ``perm``: the original index of each row of the permuted H."""
    n = H.shape[0]
    pattern = sp.csc_matrix((np.ones(H.nnz), H.indices, H.indptr), shape=H.shape)
    pattern = (pattern + sp.identity(n, format="csc") * (n + 1.0)).tocsc()  # no zero pivot
    ilu = spilu(pattern, drop_tol=1e300, fill_factor=1.0, permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0, relax=1, panel_size=1,
                options=dict(SymmetricMode=True))
    return np.argsort(ilu.perm_c)


def _permuted_pattern(base, tension_cols, perm):
    """CSC arrays of ``base`` with an explicit diagonal entry in every ``tension_cols``,
    rows and columns permuted by ``perm``, and where the values go.

    Returns (indptr, indices, values of base in that pattern, positions of the tension
    diagonal in it), int64 / float64, rows sorted in each column.
    """
    n = base.shape[0]
    missing = tension_cols[base.diagonal()[tension_cols] == 0]
    if missing.size:  # an explicit zero where the pattern lacks a tension diagonal
        bc = base.tocoo()
        base = sp.csc_matrix((np.r_[bc.data, np.zeros(missing.size)],  # scipy keeps them
                              (np.r_[bc.row, missing], np.r_[bc.col, missing])), shape=(n, n))
    Hp = base[perm][:, perm].tocsc()
    Hp.sort_indices()
    cols = np.repeat(np.arange(n), np.diff(Hp.indptr))
    pos = np.flatnonzero(Hp.indices == cols)  # the diagonal of every column
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    is_t = np.zeros(n, bool)
    is_t[inv[tension_cols]] = True
    return (Hp.indptr.astype(np.int64), Hp.indices.astype(np.int64), Hp.data.copy(),
            pos[is_t[cols[pos]]])


class Posterior:
    """Factorisations of ``H(mu) = A^T A + mu B^T B (+ ridge on pressures)``, the ABIC, and
    what the rows determine.

    Parameters
    ----------
    A : (N, M) sparse matrix
        Rows, tension columns first (gauge pinned).
    n_t : int
        Number of tension columns K.
    ridge : float
        Ridge on the pressure columns, relative to their mean diagonal (0: none).
    prior_mean : (K,) array_like, optional
        Prior mean of each tension (default 1: tensions around a common mean; a previous
        frame's tensions in a tracked movie).

    Attributes
    ----------
    nullity : int
        Dimension d of the null space of A: ``log det H(mu) ~ d log mu`` as mu -> 0 (a
        direction A does not see has an eigenvalue proportional to mu), measured from two
        factors at ``NULLITY_PROBE``; exact to round-off for an integer slope.
    nullity_slope : float
        The measured slope (far from an integer: directions A barely sees).
    rank : int
        ``M - nullity`` (at most N): the number of independent rows. With a ridge on the
        pressures, pressure-only null directions are not counted.
    uniform_prior : bool
        No ``prior_mean`` was given (every tension's prior mean is 1).

    The fill-reducing ordering (SuperLU's minimum degree on H + H^T) and the pattern of the
    factor are computed once, by the first factorisation; every factorisation is a sparse
    LDL^T of the permuted matrix (:mod:`tissuestress.stress.kernels`).
    """

    def __init__(self, A, n_t, ridge=0.0, prior_mean=None):
        self.A = A.tocsr()
        self.N, self.M = A.shape
        self.K = int(n_t)
        AtA = (A.T @ A).tocsc()
        diag = AtA.diagonal()
        rd = ridge * (diag[n_t:].mean() if self.M > n_t else 0.0)
        self.base = (AtA + sp.diags(np.r_[np.zeros(n_t), np.full(self.M - n_t, rd)])).tocsc()
        self.base.sort_indices()
        self.b = np.r_[np.ones(n_t), np.zeros(self.M - n_t)]
        pm = np.ones(n_t) if prior_mean is None else np.asarray(prior_mean, np.float64)
        if pm.shape != (n_t,) or not np.isfinite(pm).all():
            raise ValueError(f"prior_mean must be {n_t} finite tensions, got shape {pm.shape}")
        self.m = np.r_[pm, np.zeros(self.M - n_t)]  # B^T (prior mean)
        self.uniform_prior = prior_mean is None
        self.perm = None
        self.cache: dict[float, tuple] = {}
        z0, z1 = NULLITY_PROBE
        e0, e1 = self._parts(z0), self._parts(z1)
        self.nullity_slope = (e1[2] - e0[2]) / ((z1 - z0) * math.log(10.0))
        self.nullity = int(min(max(round(self.nullity_slope), 0), self.M))
        self.rank = min(self.M - self.nullity, self.N)

    @property
    def n_data(self) -> int:
        """Degrees of freedom of the noise, ``r + K - M``."""
        return self.rank + self.K - self.M

    def matrix(self, mu):
        """``H(mu)``, (M, M) csc."""
        return (self.base + sp.diags(mu * self.b)).tocsc()

    def factor(self, mu):
        """LDL^T factor of ``H(mu)`` (use :meth:`solve`; :func:`kernels.ldl_numeric`).

        The fill-reducing ordering (SuperLU's minimum degree on H + H^T) and the pattern of
        the factor are computed once, by the first factor; every factor writes ``H(mu)``'s
        values into the permuted pattern (only the tension diagonal depends on mu) and
        factors it without pivoting (H is symmetric positive definite: the pivots of a
        natural-order LU with diagonal pivots). Raises RuntimeError on a zero pivot (an
        exactly singular H)."""
        if self.perm is None:
            self.perm = _ordering(self.matrix(1.0))
            self.Hp, self.Hi, self.Hx, self.diag_pos = _permuted_pattern(
                self.base, np.arange(self.K, dtype=np.int64), self.perm)
            self.Lp, self.Li = kernels.ldl_pattern(self.M, self.Hp, self.Hi)
            self.layout = kernels.ldl_supernodes(self.Lp, self.Li)
        data = self.Hx.copy()
        data[self.diag_pos] += mu
        Lx = np.empty(int(self.layout[3][-1]))
        D = np.empty(self.M)
        bad = kernels.ldl_numeric(self.Hp, self.Hi, data, *self.layout, Lx, D)
        if bad >= 0:
            raise RuntimeError(f"H(mu = {mu:.3g}) is singular: zero pivot at its row "
                               f"{int(self.perm[bad])}")
        return _Factor(self.Lp, self.Li, self.layout, Lx, D, self.perm)

    def solve(self, lu, rhs):
        """``H^-1 rhs`` for a factor of :meth:`factor`; rhs (M,) or (M, k)."""
        return lu.solve(rhs)

    def _parts(self, z, with_mode=False):
        """[x, S, log det H, lu] at mu = 10**z (cached by z; the mode x is None until it is
        asked for with ``with_mode``: S needs only ``m^T H^-1 m``, a forward substitution)."""
        z = round(float(z), 12)
        if z not in self.cache:
            mu = 10.0 ** z
            lu = self.factor(mu)
            # |Ax|^2 + mu |Bx - m|^2 at the mode x = mu H^-1 m
            S = max(mu * (float(self.m @ self.m) - mu * lu.quad(self.m)), 0.0)
            self.cache[z] = [None, S, lu.logdet(), lu]
        parts = self.cache[z]
        if with_mode and parts[0] is None:
            parts[0] = (10.0 ** z) * self.solve(parts[3], self.m)
        return parts

    def abic(self, log_mu) -> float:
        """ABIC at ``mu = 10**log_mu`` (natural logs, with its constants)."""
        _, S, logdet, _ = self._parts(float(log_mu))
        return abic_from_parts(S, float(log_mu), logdet, self.n_data, self.K)

    def mode(self, log_mu):
        """(x, S, lu): posterior mode (M,), ``S`` and the factor at ``mu = 10**log_mu``."""
        x, S, _, lu = self._parts(float(log_mu), with_mode=True)
        return x, S, lu

    def grid(self) -> np.ndarray:
        """(G, 2) ``(log10 mu, ABIC)`` of every evaluation so far, sorted by mu."""
        return np.array(sorted((z, self.abic(z)) for z in self.cache)).reshape(-1, 2)

    def limit(self, max_iter=50):
        """The mu -> 0 limit of the mode normalised to mean tension 1, (M,).

        With a null space (``nullity = d > 0``) it is the exactly balanced pattern closest to
        the prior mean, ``Z z`` with ``Z`` an orthonormal basis (M, d) of the null space of A
        (:meth:`null_space`) and ``z`` the least-squares solution of ``Z_T z = m`` (``Z_T``
        its tension rows): round-off of the nearly singular factor only mixes null
        directions, which the least squares undoes. Without one it is the least-squares
        balance with fixed mean tension, ``(A^T A)^-1 B^T m``, by iterative refinement
        ``y <- y + H^-1 (B^T m - A^T A y)`` with the factor at the smallest probe (rate
        ``mu / lambda_min`` per step).
        """
        if self.nullity:
            Z = self.null_space()
            z = np.linalg.lstsq(Z[:self.K], self.m[:self.K], rcond=None)[0]
            y = Z @ z
        else:
            lu = self._parts(NULLITY_PROBE[0])[3]
            y = np.zeros(self.M)
            prev = np.inf
            for k in range(max_iter):
                step = self.solve(lu, self.m - self.base @ y)
                y += step
                size = float(np.abs(step).max())
                if size <= 1e-14 * float(np.abs(y).max()) or (k > 3 and size >= 0.9 * prev):
                    break
                prev = size
        return y / y[:self.K].mean()

    def null_space(self, seed=0):
        """Orthonormal basis (M, d) of the null space of A: three steps of block inverse
        iteration with the factor at the smallest probe (null directions have eigenvalues
        ~mu, the others >= the smallest non-zero eigenvalue of A^T A), then one projection
        step ``Z <- Z - H^-1 A^T A Z`` against the exact product."""
        lu = self._parts(NULLITY_PROBE[0])[3]
        Z = np.random.default_rng(seed).standard_normal((self.M, self.nullity))
        for _ in range(3):
            Z, _ = np.linalg.qr(self.solve(lu, Z))
        Z, _ = np.linalg.qr(Z - self.solve(lu, self.base @ Z))
        return Z

    def tension_null_space(self, max_dim=200):
        """Orthonormal basis (K, k) of the tension part of the null space of A (k <=
        nullity); None above ``max_dim``."""
        if self.nullity == 0:
            return np.zeros((self.K, 0))
        if self.nullity > max_dim:
            return None
        u, sv, _ = np.linalg.svd(self.null_space()[:self.K], full_matrices=False)
        return u[:, sv > 1e-8 * max(float(sv.max()), 1e-300)]

#: Half-width (decades of mu) of the first bracket of a warm-started search.
WARM_STEP = 0.05
#: Bracket width (decades of mu) below which ABIC is close enough to a parabola that two
#: parabolas agreeing on their vertex end the refinement.
LOCAL_WIDTH = 0.08


def search(post: Posterior, lo: float, hi: float, *, step: float = 3.5, xatol: float = 5e-4,
           start: float | None = None, tol: float = ABIC_TOL):
    """Global minimum of ABIC over ``log10 mu`` in [lo, hi].

    A grid of ``step`` decades over the whole range (ABIC can have several local minima),
    through mu = 1 (factored anyway for the condition number) and both ends, then successive
    parabolic interpolation through the best point and its bracketing neighbours
    (:func:`_refine`, to ``xatol`` decades). When the grid is lowest at an end, the midpoint
    between the end and its neighbour is tried: a minimum narrower than the grid step lies
    there if ABIC is lower at the midpoint than at the end (on WT3 frames an interior
    minimum at mu ~ 3-4, 70-100 below ABIC at mu = 1e4, sat between the grid points 1 and
    1e4 while ABIC(1) > ABIC(1e4)), and it is refined. With a ``start`` (warm start, e.g. the previous
    frame's mu) the points ``start`` and ``start`` +- ``WARM_STEP`` are tried first, the
    bracket is walked downhill (steps growing 2.5-fold, at most 4) until it holds a minimum,
    which is refined and kept if it lies at least ``tol`` below ABIC at the lower end and
    below ABIC at the upper end; otherwise, or from a start within ``WARM_STEP`` of an end,
    the whole grid. An interior minimum less than ``tol`` below ABIC at the lower end is no
    evidence against the lower end (ABIC tends to a constant as mu -> 0, module docstring):
    the lower end is returned.

    Returns
    -------
    (log10 mu, edge)
        ``edge`` is 'lower' or 'upper' when the minimum is at that end of the range
        (ABIC monotone or flat there: the module docstring's rules apply), '' otherwise.
    """
    if start is not None and lo + WARM_STEP <= float(start) <= hi - WARM_STEP:
        z3 = _warm_bracket(post, float(start), lo, hi)
        if z3 is not None:
            z = _refine(post, z3, [post.abic(v) for v in z3], xatol)
            fz = post.abic(z)
            if post.abic(lo) - fz >= tol and fz < post.abic(hi):
                return z, ""
    zs = np.arange(math.ceil(lo / step), math.floor(hi / step) + 1) * step  # holds mu = 1
    # both ends; a grid point within a third of a step of an end adds nothing
    zs = np.unique(np.r_[lo, hi, zs[(zs > lo + step / 3) & (zs < hi - step / 3)]])
    f = np.array([post.abic(z) for z in zs])
    i = int(np.argmin(f))
    if i in (0, zs.size - 1):  # a minimum between the end and its neighbour, or the end
        j = 1 if i == 0 else zs.size - 2
        mid = 0.5 * (zs[i] + zs[j])
        fm = post.abic(mid)
        if not fm < f[i] - (tol if i == 0 else 0.0):  # near the lower end: tol, as below
            return (float(lo), "lower") if i == 0 else (float(hi), "upper")
        z3, f3 = ([zs[0], mid, zs[1]], [f[0], fm, f[1]]) if i == 0 else (
            [zs[-2], mid, zs[-1]], [f[-2], fm, f[-1]])
    else:
        z3, f3 = zs[i - 1:i + 2], f[i - 1:i + 2]
    z = _refine(post, z3, f3, xatol)
    if f[0] - post.abic(z) < tol:
        return float(lo), "lower"
    return z, ""


def _warm_bracket(post, s, lo, hi, max_steps=4):
    """Three points ``a < b < c`` in [lo, hi] around ``s`` with ABIC(b) below both ends, by
    walking downhill from ``s`` +- ``WARM_STEP``; None if the walk reaches an end of the range
    or takes more than ``max_steps`` steps."""
    z = [s - WARM_STEP, s, s + WARM_STEP]
    f = [post.abic(v) for v in z]
    for _ in range(max_steps):
        if f[1] < f[0] and f[1] < f[2]:
            return z
        if f[0] < f[2]:  # downhill to the left
            new = max(z[0] - 2.5 * (z[1] - z[0]), lo)
            z, f = [new, z[0], z[1]], [post.abic(new), f[0], f[1]]
        else:
            new = min(z[2] + 2.5 * (z[2] - z[1]), hi)
            z, f = [z[1], z[2], new], [f[1], f[2], post.abic(new)]
        if new in (lo, hi):
            return None
    return z if f[1] < f[0] and f[1] < f[2] else None


def _refine(post, z3, f3, xatol, max_iter=40):
    """Successive parabolic interpolation from a bracket ``z3[0] < z3[1] < z3[2]`` with
    ``f3[1]`` below both ends (from a bracket whose both sides are wider than 10
    ``LOCAL_WIDTH``, the grid's, the first point is a probe ``LOCAL_WIDTH`` from the middle
    point into the larger side). A step that the parabola cannot give, that lands within 2 %
    of the bracket of its ends, or that is not shorter than half the step before the last
    (Brent's safeguard against parabolas creeping in ever shorter steps), is a
    golden-section step into the larger side; a step below
    ``xatol`` in a bracket wider than 8 ``xatol`` becomes a step of 2 ``xatol`` into the
    larger side, unless the best point is itself the vertex of an earlier parabola (the
    vertices have converged) and the bracket narrower than ``LOCAL_WIDTH``; so a parabola
    through distant points that happens to put its vertex on the best point cannot stop the
    search in a wide bracket. Stops when a step below ``xatol`` is predicted
    from a converged vertex or in a bracket narrower than 8 ``xatol``, or when the bracket is
    narrower than 4 ``xatol``. Returns the best evaluated point."""
    a, b, c = (float(v) for v in z3)
    fa, fb, fc = (float(v) for v in f3)
    b_vertex = False  # b is a vertex of an earlier parabola
    steps = [math.inf, math.inf]  # the last two steps, as Brent keeps them (see below)
    for it in range(max_iter):
        num = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
        den = (b - a) * (fb - fc) - (b - c) * (fb - fa)
        u = b - 0.5 * num / den if den != 0 else math.nan
        width = c - a
        wide_right = c - b > b - a
        # Brent's safeguard: a parabolic step must be shorter than half the step before the
        # last, else the parabolas are creeping (a far end point and two close ones, on a
        # curve that is not a parabola at that scale) and a golden-section step is taken.
        # As in Brent's method, a golden step counts as the side it cuts into, and a forced
        # short step (the probe, the 2 xatol nudge) does not hold the next parabola back.
        vertex = (a + 0.02 * width < u < c - 0.02 * width
                  and abs(u - b) < 0.5 * steps[-2])
        step = abs(u - b)
        if it == 0 and min(b - a, c - b) > 10 * LOCAL_WIDTH:
            # a parabola through grid points a step apart is ruled by the ends' asymmetry (a
            # steep wall on one side, a plateau on the other): a short probe next to b first,
            # so that the next parabola holds the local slope at b
            u = b + (LOCAL_WIDTH if wide_right else -LOCAL_WIDTH)
            vertex, step = False, math.inf
        elif not vertex:
            side = (c - b) if wide_right else (a - b)
            u, step = b + 0.381966 * side, abs(side)
        if abs(u - b) < xatol:
            if width < 8 * xatol or (vertex and b_vertex and width < LOCAL_WIDTH):
                break
            u = b + (2 * xatol if wide_right else -2 * xatol)
            vertex, step = False, math.inf
        steps.append(step)
        fu = post.abic(u)
        if fu < fb:
            if u < b:
                c, fc = b, fb
            else:
                a, fa = b, fb
            b, fb, b_vertex = u, fu, vertex
        elif u < b:
            a, fa = u, fu
        else:
            c, fc = u, fu
        if c - a < 4 * xatol:
            break
    return b
