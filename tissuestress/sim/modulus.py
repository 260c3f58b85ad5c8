"""Hessian, Born-Huang shear modulus and normal modes of a Voronoi-model state.

Born-Huang (paper SI, eq. "shear modulus"; Maloney & Lemaitre 2006)::

    G = (1/A) ( d^2 eps / d gamma^2  -  Xi^T H^+ Xi )

* ``H`` the 2N x 2N Hessian d^2 eps / d r_{i a} d r_{j b} in centre coordinates, ordered
  ``(x_0, y_0, x_1, y_1, ...)``;
* ``Xi_{i a} = d^2 eps / d r_{i a} d gamma = - d F_{i a} / d gamma`` at fixed fractional
  coordinates (centres sheared affinely, ``x += d gamma y``, together with the box);
* ``d^2 eps / d gamma^2`` along the same affine path;
* ``H^+`` the pseudo-inverse on the complement of the two rigid translations, also dropping
  every mode with ``|lambda| < threshold`` (fluid states have many zero modes);
* ``A = Lx Ly`` the box area.

All three are central finite differences of *analytic* first derivatives (the numba core's
forces and its analytic d eps / d gamma), evaluated on one fixed Delaunay topology so that a
step never straddles a re-triangulation. Error of a central difference with step ``h``:
truncation ``~h^2 |f'''| / 6`` plus round-off ``~delta_f / h``, with ``delta_f ~ 1e-15`` the
force round-off of the core (relative coordinates; :func:`tissuestress.sim.force_noise`).
Measured on minimised random states (N = 64 - 100; tests/test_sim_modulus.py):

* the zero modes of fluid states (p0 = 3.9 - 3.95) come out as |lambda| ~ 7e-10, 3e-9, 1e-8
  and 5e-8 for h = 1e-6, 2e-6, 3e-6 and 1e-5: the truncation term dominates down to
  h ~ 1e-6, below which round-off takes over;
* the fluid G floor is 1e-12 - 1e-10 at h = 2e-6 (|G| < 1e-10 in all 16 states tried,
  N = 64 - 100), ~5e-10 at h = 1e-5;
* G of a solid state (p0 = 3.7) changes by ~1e-9 relative between h = 1e-6 and 1e-5.

Hence the defaults ``h = 2e-6`` and ``threshold = 1e-7`` (above the fluid zero-mode noise, far
below the softest solid modes, ~1e-1 at p0 = 3.7). The finite difference is inaccurate when a
Voronoi edge is not much longer than ``h`` (the perimeter has a cusp at zero edge length):
:func:`shear_modulus` reports the shortest edge in its details.

No analytic Hessian is implemented: ``method="fd"`` is the only method.

Cost: 4N + 2 force evaluations on a fixed topology plus one dense ``eigh`` of 2N x 2N. On
this (shared, 2-core, heavily loaded) machine, with ``OPENBLAS_NUM_THREADS=1``: 0.05 s at
N = 121 and 0.6 s at N = 400 (minimum of 3); with OpenBLAS's default threads the same calls
took 2.3 s and 2.1 s, because its threads spin against other processes. Run sweeps with one
BLAS thread per process.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix

from tissuestress.sim.energy import Evaluator
from tissuestress.sim.geometry import tessellate, triangulate
from tissuestress.sim.space import lattice_vectors
from tissuestress.sim.state import State

__all__ = ["hessian", "strain_derivatives", "shear_modulus", "normal_modes"]

DEFAULT_STEP = 2e-6
#: default eigenvalue threshold of the pseudo-inverse (energy units per length^2)
DEFAULT_THRESHOLD = 1e-7


# ----------------------------------------------------------------------------- backends


class _CoreModel:
    """Forces and d eps/d gamma of the numba core on one fixed topology.

    The model protocol (``model=`` of the functions below takes ``"core"`` or any callable
    ``model(state, p0, kappa_a)`` returning such an object, e.g. the scipy reference of the
    test suite, tests/_scipy_reference.py): attributes ``n``, ``area`` and ``x0`` ((2N,)
    centres ``x_0, y_0, x_1, ...``), ``forces(x, dg)`` ((2N,) forces at centres ``x`` with the
    tilt moved by ``dg``), ``de_dgamma(x, dg)`` (d eps / d gamma there) and ``edge_min()``.
    """

    def __init__(self, state, p0, kappa_a):

        if not isinstance(state, State):
            raise ValueError(f"expected a sim.State, got {type(state).__name__}")
        self.n = state.n
        self.area = state.area
        self.x0 = np.ascontiguousarray(state.positions, dtype=np.float64).ravel().copy()
        self.lx, self.ly = state.box.lx, state.box.ly
        self.tilt = state.gamma_box
        self.state = state
        self.topology = triangulate(state)
        self.ev = Evaluator(self.topology, p0, kappa_a, self.n)

    def _vecs(self, dg):
        # the tilt is moved by dg without folding it back into [-1/2, 1/2]
        return lattice_vectors(self.lx, self.ly, self.tilt + dg)

    def _eval(self, x, dg):
        pos = np.ascontiguousarray(x.reshape(-1, 2))
        self.ev.evaluate(pos, self._vecs(dg), check=False)

    def forces(self, x, dg=0.0):
        self._eval(x, dg)
        return self.ev.forces.ravel().copy()

    def de_dgamma(self, x, dg=0.0):
        self._eval(x, dg)
        s = self.ev.stress
        return float(s[0, 0, 1] + s[1, 0, 1])

    def edge_min(self):

        tess = tessellate(self.state, self.topology)
        return float(np.hypot(*np.asarray(tess.edge_vector).T).min())


def model_of(state, p0, kappa_a, model):
    if isinstance(model, str):
        if model == "core":
            return _CoreModel(state, p0, kappa_a)
        raise ValueError(
            f"model must be 'core' or a callable model(state, p0, kappa_a), got {model!r}"
        )
    if not callable(model):
        raise ValueError(f"model must be 'core' or a callable, got {type(model).__name__}")
    return model(state, p0, kappa_a)


def _check_step(h):
    h = float(h)
    if not (math.isfinite(h) and 0 < h < 1e-2):
        raise ValueError(f"finite-difference step h must be in (0, 1e-2), got {h}")
    return h


def _check_method(method):
    if method != "fd":
        raise ValueError(
            f"method {method!r} is not available: only finite differences of the analytic "
            "forces ('fd') are implemented"
        )


# ----------------------------------------------------------------------------- Hessian


def hessian_matrix(m, h, sparse, symmetrize=True):
    n2 = 2 * m.n
    x0 = m.x0
    if sparse:
        rows, cols, vals = [], [], []
    else:
        hm = np.empty((n2, n2))
    for k in range(n2):
        xp = x0.copy()
        xp[k] += h
        fp = m.forces(xp)
        xp[k] -= 2 * h
        fm = m.forces(xp)
        col = -(fp - fm) / (2 * h)
        if sparse:
            nz = np.nonzero(col)[0]
            rows.append(nz)
            cols.append(np.full(nz.size, k))
            vals.append(col[nz])
        else:
            hm[:, k] = col
    if sparse:
        hs = coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n2, n2)
        ).tocsr()
        return ((hs + hs.T) * 0.5).tocsr() if symmetrize else hs
    return 0.5 * (hm + hm.T) if symmetrize else hm


def hessian(
    state, p0, kappa_a: float = 0.0, *, h: float = DEFAULT_STEP, sparse: bool | None = None,
    model: str = "core",
):  # fmt: skip
    """Hessian of the energy in centre coordinates by central differences of the forces.

    Parameters
    ----------
    state : sim.State
    p0 : float or (N,) array_like
        Preferred shape index.
    kappa_a : float
        Area stiffness (>= 0).
    h : float
        Finite-difference step in model length units (see the module docstring for its error).
    sparse : bool, optional
        Return a ``scipy.sparse.csr_matrix`` (default: dense for N <= 1000, sparse above).
        Entries are exactly zero for cells that share no triangle neighbourhood because the
        topology is fixed, so the sparse pattern is exact.
    model : "core" or callable
        The numba core on a fixed topology, or ``model(state, p0, kappa_a)`` returning an
        object of the model protocol (see ``_CoreModel``).

    Returns
    -------
    (2N, 2N) float64 ndarray or csr_matrix
        ``H[2i + a, 2j + b] = d^2 eps / d r_{i a} d r_{j b}`` (K_P), symmetrised.
    """
    m = model_of(state, p0, kappa_a, model)
    if sparse is None:
        sparse = m.n > 1000
    return hessian_matrix(m, _check_step(h), bool(sparse))


def strain_derivatives(
    state, p0, kappa_a: float = 0.0, *, h: float = DEFAULT_STEP, model: str = "core"
):
    """``Xi = d^2 eps / d r d gamma`` (2N,) and ``d^2 eps / d gamma^2`` (float).

    Both along the affine shear at fixed fractional coordinates (centres ``x += d gamma y``
    with the box tilt), by central differences of the analytic forces and of the analytic
    ``d eps / d gamma`` (``A sigma^E_xy``). Parameters as :func:`hessian`.

    Returns
    -------
    xi : (2N,) float64
        Ordered like the Hessian, units K_P sqrt(A0).
    d2e : float
        Units K_P A0.
    """
    m = model_of(state, p0, kappa_a, model)
    return _strain_derivatives(m, _check_step(h))


def _strain_derivatives(m, h):
    x0 = m.x0
    y = np.zeros_like(x0)
    y[0::2] = x0[1::2]  # d x_i / d gamma = y_i, d y_i / d gamma = 0
    fp = m.forces(x0 + h * y, h)
    fm = m.forces(x0 - h * y, -h)
    xi = -(fp - fm) / (2 * h)
    d2e = (m.de_dgamma(x0 + h * y, h) - m.de_dgamma(x0 - h * y, -h)) / (2 * h)
    return xi, d2e


def translations(n):
    t = np.zeros((2 * n, 2))
    t[0::2, 0] = 1.0
    t[1::2, 1] = 1.0
    return t / math.sqrt(n)


def _dense(hm):
    return hm.toarray() if hasattr(hm, "toarray") else np.asarray(hm)


def shear_modulus(
    state,
    p0,
    kappa_a: float = 0.0,
    *,
    method: str = "fd",
    threshold: float = DEFAULT_THRESHOLD,
    h: float = DEFAULT_STEP,
    model: str = "core",
    return_details: bool = False,
):
    """Born-Huang shear modulus ``G = (1/A)(d^2 eps/d gamma^2 - Xi^T H^+ Xi)``.

    Paper SI, eq. "shear modulus"; see the module docstring for the definitions and the
    finite-difference error. The state should be at force balance (minimised); G is the
    linear-response derivative of the energy stress, ``d sigma^E_xy / d gamma``, with the
    centres relaxing.

    Parameters
    ----------
    state : sim.State
    p0 : float or (N,) array_like
    kappa_a : float
    method : {"fd"}
        Finite differences of the analytic forces (the only one implemented).
    threshold : float
        Modes with ``|lambda| < threshold`` (K_P per length^2) are dropped from the
        pseudo-inverse, in addition to the two translations.
    h : float
        Finite-difference step (model length units).
    model : "core" or callable
        As :func:`hessian`.
    return_details : bool
        Also return a dict: ``affine`` ((1/A) d^2 eps/d gamma^2), ``nonaffine``
        ((1/A) Xi^T H^+ Xi), ``eigenvalues`` (all of H on the translation complement,
        ascending), ``n_dropped`` (modes below threshold), ``n_negative`` (modes below
        ``-threshold``: the state is not a minimum), ``residual`` (max |F_i|), ``min_edge``
        (shortest Voronoi edge; the FD is unreliable if it is not >> h), ``area``.

    Returns
    -------
    G : float
        Units K_P (energy per area with A0 = 1). Solid states: O(1e-2 - 1); fluid: at the
        numerical floor (see docs and tests).
    details : dict, only with ``return_details``
    """
    _check_method(method)
    threshold = float(threshold)
    if not (threshold >= 0 and math.isfinite(threshold)):
        raise ValueError(f"threshold must be finite and >= 0, got {threshold}")
    h = _check_step(h)
    m = model_of(state, p0, kappa_a, model)
    if m.n > 3000:
        raise ValueError(f"shear_modulus uses a dense eigendecomposition; N = {m.n} > 3000")
    hm = _dense(hessian_matrix(m, h, sparse=False))
    xi, d2e = _strain_derivatives(m, h)
    # restrict to the complement of the two rigid translations
    lam, vec = _complement_eigh(hm)
    keep = np.abs(lam) >= threshold
    xq = vec.T @ xi
    nonaffine = float(np.sum(xq[keep] ** 2 / lam[keep]))
    g = (d2e - nonaffine) / m.area
    if not return_details:
        return float(g)
    f0 = m.forces(m.x0)
    details = {
        "affine": d2e / m.area,
        "nonaffine": nonaffine / m.area,
        "eigenvalues": lam,
        "n_dropped": int(np.sum(~keep)),
        "n_negative": int(np.sum(lam <= -threshold)),
        "residual": float(np.hypot(f0[0::2], f0[1::2]).max()),
        "min_edge": m.edge_min(),
        "area": m.area,
    }
    return float(g), details


def _complement_eigh(hm):
    """Eigenpairs of H restricted to the complement of the two rigid translations.

    With T the (2N, 2) orthonormal translation basis and P = I - T T^T, the matrix
    ``P H P + c T T^T`` has T as an eigen-subspace with eigenvalue c and every other
    eigenvector orthogonal to T; c above the Gershgorin bound of H puts the translations at
    the top of the spectrum, where they are dropped (no basis of the complement is built).

    Returns
    -------
    lam : (2N - 2,) ascending; vec : (2N, 2N - 2), columns orthonormal and orthogonal to T.
    """
    n2 = hm.shape[0]
    t = translations(n2 // 2)
    ht = hm @ t
    tht = t.T @ ht
    hp = hm - t @ ht.T - ht @ t.T + t @ tht @ t.T
    c = 1.0 + 2.0 * float(np.abs(hm).sum(axis=1).max())
    hp += c * (t @ t.T)
    lam, vec = np.linalg.eigh(0.5 * (hp + hp.T))
    return lam[:-2], vec[:, :-2]


def normal_modes(
    state, p0, kappa_a: float = 0.0, k: int = 10, *, h: float = DEFAULT_STEP,
    model: str = "core", hessian_matrix=None,
):  # fmt: skip
    """Lowest ``k`` normal modes of the Hessian, rigid translations excluded.

    Parameters
    ----------
    state, p0, kappa_a, h, model
        As :func:`hessian`.
    k : int
        Number of modes (1 <= k <= 2N - 2).
    hessian_matrix : (2N, 2N) array, optional
        A Hessian already computed by :func:`hessian` (dense or sparse).

    Returns
    -------
    eigenvalues : (k,) float64, ascending (K_P per length^2)
    eigenvectors : (2N, k) float64, orthonormal, each orthogonal to both translations;
        component ``2i + a`` is the displacement of cell i along axis a.
    """
    if hessian_matrix is None:
        hm = hessian(state, p0, kappa_a, h=h, sparse=False, model=model)
    else:
        hm = hessian_matrix
    hm = _dense(hm)
    n2 = hm.shape[0]
    if hm.shape != (n2, n2) or n2 % 2:
        raise ValueError(f"hessian_matrix must be square with even size, got {hm.shape}")
    k = int(k)
    if not 1 <= k <= n2 - 2:
        raise ValueError(f"k must be in [1, {n2 - 2}], got {k}")
    lam, vec = _complement_eigh(hm)
    return lam[:k], vec[:, :k]
