r"""Normal modes on the approach to an avalanche (paper SI, "Normal modes unable to identify the
soft spots in the Vertex-based model").

Protocol of the paper: take the last force-balanced state before a stress drop of a coarse
quasi-static run (strain step :math:`\Delta\gamma`), re-shear it with :math:`\Delta\gamma/100`
until the avalanche sets in, and at every fine step compute the lowest non-trivial eigenpairs of
the Hessian; follow the modes from step to step by the overlap
:math:`\Omega = |\mathbf e_i(t)\cdot\mathbf e_j(t+1)|`. In a smooth (particle) glass the lowest
eigenvalue vanishes at a saddle-node bifurcation, :math:`\lambda \propto (\gamma_c-\gamma)^{1/2}`;
the paper finds instead that the modes are still stiff when the avalanche starts (a cusped
energy landscape: a Voronoi edge reaches zero length and the topology flips).

* :func:`find_onsets` — candidate avalanches of a coarse :class:`~tissuestress.sim.ShearResult`.
* :func:`approach` — the fine re-shear with the followed modes (:class:`Approach`).
* :func:`follow` — step-to-step mode following by maximum total overlap (an assignment).
* :func:`subspace_overlap` — overlap of two (possibly degenerate) eigen-subspaces.
* :func:`softening` — numbers that tell a gradual softening from an abrupt onset.

The Hessian is :func:`tissuestress.sim.modulus.hessian`: central differences of the analytic
forces on the *fixed* Delaunay topology of each state. Close to a T1 (an edge of length
:math:`l \to 0`) it is therefore the curvature of one branch of a cusped energy, and it is
only a faithful finite difference while :math:`l \gg h` (``h = 2e-6`` by default); the
``t1_edge_length`` column reports :math:`l` of the edge that flips.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from tissuestress.sim.energy import tension_stress
from tissuestress.sim.fire import FireOptions, minimize
from tissuestress.sim.modulus import DEFAULT_STEP, normal_modes
from tissuestress.sim.shear import ShearConfig, shear
from tissuestress.sim.shear import edges as sim_edges
from tissuestress.sim.state import State

__all__ = [
    "Approach",
    "approach",
    "find_onsets",
    "follow",
    "subspace_overlap",
    "softening",
    "MODE_COLUMNS",
    "STEP_COLUMNS",
]

#: columns of :attr:`Approach.modes`
MODE_COLUMNS = [
    "step", "gamma", "mode", "index", "eigenvalue", "overlap_prev", "overlap_start",
    "after_onset",
]  # fmt: skip

#: columns of :attr:`Approach.steps`
STEP_COLUMNS = [
    "step", "gamma", "sigma_xy", "energy", "n_t1", "lambda_min", "n_negative", "min_edge",
    "t1_edge_length", "residual", "after_onset",
]  # fmt: skip


# ----------------------------------------------------------------------------- following


def _check_bases(eigenvalues, eigenvectors):
    if len(eigenvalues) != len(eigenvectors) or len(eigenvalues) == 0:
        raise ValueError("eigenvalues and eigenvectors must be non-empty, of the same length")
    vals = [np.asarray(v, dtype=float).ravel() for v in eigenvalues]
    vecs = [np.asarray(v, dtype=float) for v in eigenvectors]
    dim = vecs[0].shape[0] if vecs[0].ndim == 2 else -1
    for s, (lam, vec) in enumerate(zip(vals, vecs, strict=True)):
        if vec.ndim != 2 or vec.shape[0] != dim or vec.shape[1] != lam.size:
            raise ValueError(
                f"step {s}: eigenvectors must have shape ({dim}, {lam.size}), got {vec.shape}"
            )
        if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(vec))):
            raise ValueError(f"step {s}: non-finite eigenvalues or eigenvectors")
        norms = np.linalg.norm(vec, axis=0)
        if np.any(norms == 0):
            raise ValueError(f"step {s}: a zero eigenvector")
    return vals, vecs


def follow(eigenvalues, eigenvectors, n_track: int | None = None) -> pd.DataFrame:
    r"""Follow modes from step to step by maximum overlap :math:`|\mathbf e_i(t)\cdot\mathbf
    e_j(t+1)|` (paper SI, "Normal modes unable to identify the soft spots").

    The ``n_track`` lowest modes of step 0 are tracked. At each step the tracked modes of the
    previous step are matched to *distinct* modes of the current step by maximising the sum of
    overlaps (a linear assignment, :func:`scipy.optimize.linear_sum_assignment`), so two tracked
    modes never collapse onto one; with a clear winner per row this is the same as the row-wise
    maximum of :func:`tissuestress.sim.avalanches.follow_modes` (``reference="previous"``). Compute a
    few more modes per step than you track so that a tracked mode can move up the spectrum.

    Parameters
    ----------
    eigenvalues : sequence of array_like, each (k_s,)
        Eigenvalues per step (any units, e.g. K_P per length^2 from ``sim.normal_modes``).
    eigenvectors : sequence of array_like, each (D, k_s)
        Eigenvectors per step, columns matching ``eigenvalues`` (normalised here).
    n_track : int, optional
        Number of lowest step-0 modes to follow (default: all of step 0, at most min k_s).

    Returns
    -------
    DataFrame
        One row per (step, tracked mode): ``step``, ``mode`` (rank at step 0), ``index``
        (matched column at this step), ``eigenvalue``, ``overlap_prev`` (:math:`\Omega` with the
        matched vector of the previous step; 1 at step 0), ``overlap_start`` (:math:`\Omega`
        with the step-0 vector).
    """

    vals, vecs = _check_bases(eigenvalues, eigenvectors)
    kmin = min(v.size for v in vals)
    n_track = kmin if n_track is None else int(n_track)
    if not 1 <= n_track <= kmin:
        raise ValueError(
            f"n_track must be in [1, {kmin}] (fewest modes of any step), got {n_track}"
        )
    order = np.argsort(vals[0], kind="stable")[:n_track]
    unit0 = vecs[0] / np.linalg.norm(vecs[0], axis=0)
    start = unit0[:, order]
    prev = start
    rows = [(0, m, int(order[m]), vals[0][order[m]], 1.0, 1.0) for m in range(n_track)]
    for s in range(1, len(vals)):
        unit = vecs[s] / np.linalg.norm(vecs[s], axis=0)
        omega = np.abs(prev.T @ unit)  # (n_track, k_s)
        r, c = linear_sum_assignment(-omega)
        match = np.empty(n_track, dtype=np.int64)
        match[r] = c
        cur = unit[:, match]
        o_start = np.abs(np.sum(start * cur, axis=0))
        for m in range(n_track):
            j = int(match[m])
            rows.append((s, m, j, vals[s][j], float(omega[m, j]), float(o_start[m])))
        prev = cur
    return pd.DataFrame(
        rows, columns=["step", "mode", "index", "eigenvalue", "overlap_prev", "overlap_start"]
    )


def subspace_overlap(a, b) -> float:
    r"""Overlap of the subspaces spanned by the columns of ``a`` and ``b``.

    The product of the cosines of the principal angles between span(a) and span(b) (the
    absolute determinant of :math:`Q_a^T Q_b` for equal dimensions): 1 when the spans coincide,
    0 when a direction of one is orthogonal to the other. For a single vector each it is
    :math:`\Omega = |\mathbf e_a\cdot\mathbf e_b|`; use it for degenerate eigenvalues, whose
    individual eigenvectors are an arbitrary basis of the eigenspace.

    Parameters
    ----------
    a : (D, p) array_like
    b : (D, q) array_like, with p = q

    Returns
    -------
    float in [0, 1]
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a = a[:, None] if a.ndim == 1 else a
    b = b[:, None] if b.ndim == 1 else b
    if a.ndim != 2 or b.ndim != 2 or a.shape != b.shape:
        raise ValueError(
            f"a and b must be (D, p) arrays of the same shape, got {a.shape}, {b.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("a and b must be finite")
    qa, ra = np.linalg.qr(a)
    qb, rb = np.linalg.qr(b)
    for name, r in (("a", ra), ("b", rb)):
        d = np.abs(np.diag(r))
        if d.min() <= 1e-12 * max(d.max(), 1e-300):
            raise ValueError(f"the columns of {name} are linearly dependent")
    sv = np.linalg.svd(qa.T @ qb, compute_uv=False)
    return float(np.clip(np.prod(sv), 0.0, 1.0))


# ----------------------------------------------------------------------------- onsets


def find_onsets(
    result,
    *,
    min_drop: float = 1e-9,
    stress: str = "sigma_xy",
    min_size: int = 1,
    max_events: int | None = None,
    select: str = "largest",
    skip_first: int = 1,
) -> pd.DataFrame:
    r"""Avalanches of a coarse quasi-static run to study with :func:`approach`.

    An onset is a step ``k`` whose minimisation changed the neighbour graph
    (``n_t1[k] >= min_size``) *or* dropped the stress by more than ``min_drop``
    (:math:`\sigma_{k-1}-\sigma_k`); state ``k - 1`` is the last force-balanced state before it
    (the pre-yield state of :func:`tissuestress.sim.avalanches.find_avalanches`). Onsets whose
    pre-yield state is itself the result of an onset step are kept (they are valid starting
    points), but flagged ``follows_event``.

    Parameters
    ----------
    result : sim.ShearResult
        A coarse run; ``record_positions=True`` is needed to rebuild the pre-yield states
        (``result.states()[step_before]``).
    min_drop : float
        Stress-drop threshold (stress units K_P sqrt(A0)^-1 ... as ``stress``).
    stress : {"sigma_xy", "sigma_e_xy"}
        Stress column used for drops.
    min_size : int
        Smallest number of T1s (lost neighbour pairs) that makes an onset by itself.
    max_events : int, optional
        Keep at most this many (see ``select``).
    select : {"largest", "first"}
        Keep the largest drops or the earliest onsets.
    skip_first : int
        Ignore onsets with ``step_before < skip_first`` (step 0 is the initial minimisation).

    Returns
    -------
    DataFrame
        Columns ``step_before``, ``step_after`` (= step_before + 1), ``gamma_before``,
        ``dgamma`` (coarse step), ``drop`` (stress drop, may be <= 0 for a T1 without a drop),
        ``size`` (T1s in the step), ``follows_event``; sorted by ``step_before``.
    """
    steps = getattr(result, "steps", None)
    if not isinstance(steps, pd.DataFrame):
        raise ValueError("result must be a sim.ShearResult (with a .steps table)")
    if stress not in ("sigma_xy", "sigma_e_xy"):
        raise ValueError(f"stress must be 'sigma_xy' or 'sigma_e_xy', got {stress!r}")
    if select not in ("largest", "first"):
        raise ValueError(f"select must be 'largest' or 'first', got {select!r}")
    md = float(min_drop)
    if not (math.isfinite(md) and md >= 0):
        raise ValueError(f"min_drop must be finite and >= 0, got {min_drop!r}")
    if len(steps) < 2:
        raise ValueError("the run has fewer than two states")
    sig = steps[stress].to_numpy(float)
    gam = steps["gamma"].to_numpy(float)
    nt1 = steps["n_t1"].to_numpy(np.int64)
    drop = np.concatenate([[0.0], sig[:-1] - sig[1:]])
    is_ev = (nt1 >= max(int(min_size), 1)) | (drop > md)
    is_ev[0] = False
    k = np.flatnonzero(is_ev)
    k = k[k - 1 >= int(skip_first)]
    out = pd.DataFrame(
        {
            "step_before": k - 1,
            "step_after": k,
            "gamma_before": gam[k - 1],
            "dgamma": gam[k] - gam[k - 1],
            "drop": drop[k],
            "size": nt1[k],
            "follows_event": is_ev[k - 1],
        }
    )
    if max_events is not None:
        m = int(max_events)
        if m < 1:
            raise ValueError(f"max_events must be >= 1, got {max_events}")
        out = out.nlargest(m, "drop") if select == "largest" else out.head(m)
    return out.sort_values("step_before").reset_index(drop=True)


# ----------------------------------------------------------------------------- approach


@dataclass(frozen=True, eq=False)
class Approach:
    """Result of :func:`approach`.

    Attributes
    ----------
    modes : DataFrame
        Followed modes, columns ``MODE_COLUMNS``: step (fine step, 0 = start), gamma, mode
        (rank at step 0), index (rank at this step), eigenvalue (K_P per length^2),
        overlap_prev, overlap_start (:math:`\\Omega`), after_onset.
    steps : DataFrame
        One row per fine state, columns ``STEP_COLUMNS``: step, gamma, sigma_xy, energy, n_t1
        (lost neighbour pairs in this step), lambda_min (lowest non-trivial eigenvalue),
        n_negative (eigenvalues below ``-threshold`` among those computed), min_edge (shortest
        Voronoi edge, model length units), t1_edge_length (length of the edge shared by the
        trigger pair, the pair of cells losing contact at onset whose edge was shortest at the
        last stable state, i.e. the edge that shrinks to zero; NaN at and after the onset and
        without one),
        residual (max |F|), after_onset.
    onset : int or None
        First fine step with a T1 or a stress drop (``None``: no avalanche within ``n_fine``).
    eigenvalues : (S, k_compute) float64
    eigenvectors : (S, 2N, k_compute) float64 or None (``keep_vectors=False``)
    positions : (S, N, 2) float64
        Cell centres of every fine state (with ``steps.gamma`` and ``box`` they rebuild it).
    box : sim.Box
    t1 : DataFrame
        T1 events of the fine run (``sim.shear`` columns).
    params : dict
        Arguments, plus ``gamma_start``, ``t1_lost_pair`` (the trigger pair) and
        ``t1_gained_pair`` (the pair gaining contact in the same T1, if identified).
    """

    modes: pd.DataFrame
    steps: pd.DataFrame
    onset: int | None
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray | None
    positions: np.ndarray
    box: object
    t1: pd.DataFrame
    params: dict


def edge_length(e, pair) -> float:
    """Length of the edge between cells ``pair`` in edge table ``e`` (NaN if not neighbours)."""
    i, j = min(pair), max(pair)
    hit = e[(e["cell_i"] == i) & (e["cell_j"] == j)]
    return float(hit["length"].min()) if len(hit) else float("nan")


def approach(
    state_before,
    p0,
    kappa_a: float = 0.0,
    *,
    dgamma_fine: float,
    n_fine: int = 100,
    k: int = 5,
    k_extra: int | None = None,
    after: int = 1,
    min_drop: float = 1e-9,
    h: float | None = None,
    threshold: float = 1e-7,
    keep_vectors: bool = True,
    fire=None,
    **shear_kw,
) -> Approach:
    r"""Re-shear a pre-yield state with small steps up to the avalanche, following its modes.

    Paper SI, "Normal modes unable to identify the soft spots": from the last force-balanced
    state before a stress drop, shear quasi-statically with ``dgamma_fine`` (the paper:
    :math:`\Delta\gamma/100`) with :func:`tissuestress.sim.shear`; at every minimised state
    compute the lowest ``k + k_extra`` non-trivial Hessian eigenpairs
    (:func:`tissuestress.sim.modulus.normal_modes`, translations excluded) and follow the ``k``
    lowest starting modes with :func:`follow`. The onset is the first fine step whose
    minimisation changes the neighbour graph or drops ``sigma_xy`` by more than ``min_drop``;
    the run stops ``after`` steps past it.

    Parameters
    ----------
    state_before : sim.State
        Starting state (minimised again first; e.g. ``coarse.states()[onset.step_before]``).
    p0 : float or (N,) array_like
        Preferred shape index.
    kappa_a : float
        Area stiffness.
    dgamma_fine : float
        Fine strain step (> 0; keyword).
    n_fine : int
        Largest number of fine steps.
    k : int
        Number of modes followed.
    k_extra : int, optional
        Modes computed above the ``k`` followed ones (default ``k``), so a followed mode can
        cross others.
    after : int
        Fine steps to keep going after the onset (their rows have ``after_onset=True``).
    min_drop : float
        Stress-drop threshold for the onset.
    h : float, optional
        Finite-difference step of the Hessian (default that of :mod:`tissuestress.sim.modulus`).
    threshold : float
        Eigenvalues below ``-threshold`` count in ``n_negative``.
    keep_vectors : bool
        Keep all eigenvectors (S x 2N x (k + k_extra) floats).
    fire : sim.FireOptions, optional
        FIRE settings of the re-minimisation of the start and of every fine step.
    **shear_kw
        Passed to :func:`tissuestress.sim.shear` (``predictor``, ``record_intra_t1``, and
        FIRE options such as ``f_tol`` that override ``fire``).

    Returns
    -------
    Approach
    """
    dg, n_fine, k, k_extra, after, h, fire = _check_approach_arguments(
        state_before, dgamma_fine, n_fine, k, k_extra, after, h, fire, shear_kw)
    start, info = minimize(state_before, p0, kappa_a, fire=fire)
    if not info.converged:
        raise ValueError(f"the starting state did not minimise (residual {info.residual:.2e})")
    run = _fine_run(start, p0, kappa_a, k=k + k_extra, h=h, dgamma=dg, n_fine=n_fine,
                    after=after, min_drop=min_drop, fire=fire, shear_kw=shear_kw)
    onset, states = run["onset"], run["states"]
    lost_pair, t1_pair = _trigger_pair(run["t1"], states, onset)
    after_flag = np.zeros(len(states), dtype=bool)
    if onset is not None:
        after_flag[onset:] = True
    lam_arr = np.stack(run["eigenvalues"])
    step_tab = _step_table(run["steps"], lam_arr, states, lost_pair, after_flag, threshold)
    fol = follow(run["eigenvalues"], run["eigenvectors"], n_track=k)
    fol.insert(1, "gamma", step_tab["gamma"].to_numpy()[fol["step"].to_numpy()])
    fol["after_onset"] = after_flag[fol["step"].to_numpy()]
    params = dict(
        n_cells=state_before.n, p0=np.asarray(p0).tolist(), kappa_a=kappa_a, dgamma_fine=dg,
        n_fine=n_fine, k=k, k_extra=k_extra, after=after, min_drop=min_drop, h=h,
        gamma_start=float(start.gamma), t1_lost_pair=None if lost_pair is None else list(lost_pair),
        t1_gained_pair=None if t1_pair is None else list(t1_pair),
    )  # fmt: skip
    return Approach(
        modes=fol[MODE_COLUMNS],
        steps=step_tab,
        onset=onset,
        eigenvalues=lam_arr,
        eigenvectors=np.stack(run["eigenvectors"]) if keep_vectors else None,
        positions=np.stack([st.positions for st in states]),
        box=start.box,
        t1=run["t1"],
        params=params,
    )


def _check_approach_arguments(state_before, dgamma_fine, n_fine, k, k_extra, after, h, fire,
                              shear_kw: dict):
    """Checked arguments of :func:`approach` (ValueError naming the argument); pops the FIRE
    options out of ``shear_kw`` into the returned FireOptions."""
    if not isinstance(state_before, State):
        raise ValueError(f"state_before must be a sim.State, got {type(state_before).__name__}")
    dg = float(dgamma_fine)
    if not (math.isfinite(dg) and dg > 0):
        raise ValueError(f"dgamma_fine must be positive and finite, got {dgamma_fine!r}")
    n_fine = int(n_fine)
    if n_fine < 1:
        raise ValueError(f"n_fine must be >= 1, got {n_fine}")
    k = int(k)
    k_extra = k if k_extra is None else int(k_extra)
    if k < 1 or k_extra < 0 or k + k_extra > 2 * state_before.n - 2:
        raise ValueError(
            f"need 1 <= k and 0 <= k_extra with k + k_extra <= 2N - 2 = {2 * state_before.n - 2}"
            f", got k = {k}, k_extra = {k_extra}"
        )
    after = int(after)
    if after < 0:
        raise ValueError(f"after must be >= 0, got {after}")
    h = DEFAULT_STEP if h is None else float(h)
    for bad in ("record_positions", "callback", "modulus_every"):
        if bad in shear_kw:
            raise ValueError(f"approach sets {bad!r} itself; do not pass it")
    fire = FireOptions.resolve(
        fire, **{key: shear_kw.pop(key) for key in FireOptions.fields() if key in shear_kw}
    )
    return dg, n_fine, k, k_extra, after, h, fire


def _fine_run(start, p0, kappa_a, *, k: int, h: float, dgamma: float, n_fine: int, after: int,
              min_drop: float, fire, shear_kw: dict) -> dict:
    """Shear ``start`` in steps ``dgamma`` until ``after`` steps past the onset, with the ``k``
    lowest eigenpairs of every state (step 0 = ``start``).

    Returns ``{"steps" (S rows), "t1", "onset", "states" (S), "eigenvalues" (S x (k,)),
    "eigenvectors" (S x (2N, k))}``.
    """
    vals, vecs, states = [], [], []
    sig = [float(tension_stress(start, p0, kappa_a)[0, 1])]
    onset = [None]

    def callback(step, st, row):
        lam, vec = normal_modes(st, p0, kappa_a, k=k, h=h)
        vals.append(lam)
        vecs.append(vec)
        states.append(st)
        drop = sig[-1] - row["sigma_xy"]
        sig.append(row["sigma_xy"])
        if onset[0] is None and (row["n_t1"] > 0 or drop > min_drop):
            onset[0] = step
        return onset[0] is not None and step >= onset[0] + after

    unknown = sorted(set(shear_kw) - {f.name for f in dataclasses.fields(ShearConfig)})
    if unknown:
        raise ValueError(f"approach: unknown shear option(s) {unknown}")
    cfg = ShearConfig(p0=p0, kappa_a=kappa_a, gamma_max=n_fine * dgamma, dgamma=dgamma,
                      fire=fire, **shear_kw)
    res = shear(start, cfg, callback=callback)
    # step 0 (the re-minimised start) is not seen by the callback
    lam0, vec0 = normal_modes(start, p0, kappa_a, k=k, h=h)
    vals.insert(0, lam0)
    vecs.insert(0, vec0)
    states.insert(0, start)
    return {"steps": res.steps.iloc[:len(vals)].reset_index(drop=True), "t1": res.t1,
            "onset": onset[0], "states": states, "eigenvalues": vals, "eigenvectors": vecs}


def _trigger_pair(t1: pd.DataFrame, states: list, onset):
    """The trigger of the avalanche at fine step ``onset``: of the pairs that lose contact
    then, the one whose shared edge was the shortest in the last stable state (the others are
    the cascade). Returns ``(lost_pair, gained_pair)`` of cell ids, ``None`` where unknown."""
    if onset is None or not len(t1):
        return None, None
    at = t1[(t1["step"] == onset) & (t1["lost_i"] >= 0)]
    if not len(at):
        return None, None
    e_last = sim_edges(states[onset - 1])
    lens = [edge_length(e_last, (int(r.lost_i), int(r.lost_j))) for r in at.itertuples()]
    lens = np.where(np.isnan(lens), np.inf, lens)
    r = at.iloc[int(np.argmin(lens))]
    lost_pair = (int(r["lost_i"]), int(r["lost_j"]))
    gained = (int(r["gained_i"]), int(r["gained_j"])) if r["gained_i"] >= 0 else None
    return lost_pair, gained


def _step_table(steps: pd.DataFrame, lam: np.ndarray, states: list, lost_pair, after_flag,
                threshold: float) -> pd.DataFrame:
    """:attr:`Approach.steps` of the fine run: ``steps`` with the (S, k) eigenvalues ``lam``,
    the shortest edge and the length of the trigger pair's edge at each of the S states."""
    min_edge, t1_len = [], []
    for s, st in enumerate(states):
        e = sim_edges(st)
        min_edge.append(float(e["length"].min()))
        # before the flip the lost pair shares the shrinking edge; after it, NaN
        if lost_pair is None or after_flag[s]:
            t1_len.append(np.nan)
        else:
            t1_len.append(edge_length(e, lost_pair))
    return pd.DataFrame(
        {
            "step": steps["step"].to_numpy(np.int64),
            "gamma": steps["gamma"].to_numpy(float),
            "sigma_xy": steps["sigma_xy"].to_numpy(float),
            "energy": steps["energy"].to_numpy(float),
            "n_t1": steps["n_t1"].to_numpy(np.int64),
            "lambda_min": lam[:, 0],
            "n_negative": (lam < -threshold).sum(axis=1),
            "min_edge": min_edge,
            "t1_edge_length": t1_len,
            "residual": steps["residual"].to_numpy(float),
            "after_onset": after_flag,
        }
    )[STEP_COLUMNS]


# ----------------------------------------------------------------------------- diagnosis


def softening(gamma, lam, gamma_onset: float, *, n_fit: int | None = None) -> dict:
    r"""How the lowest eigenvalue behaves on the approach to an instability at ``gamma_onset``.

    A saddle-node (smooth energy) gives :math:`\lambda \simeq A(\gamma_c-\gamma)^{1/2}`, which
    vanishes at the onset; a cusp-driven onset (the paper's claim for the vertex model) leaves
    :math:`\lambda` finite up to the last stable state. Fitting
    :math:`\lambda = A(\gamma_c - \gamma)^{\beta}` (log-log least squares, with
    :math:`\gamma_c` scanned over (last stable strain, ``gamma_onset``], where a quasi-static
    run places it) tells them apart: :math:`\beta \approx 1/2` and ``ratio`` :math:`\to 0` for a saddle-node,
    :math:`\beta \approx 0` and ``ratio`` :math:`\approx 1` for an abrupt onset.

    Parameters
    ----------
    gamma : (S,) array_like
        Strain of the stable states before the onset, increasing, all ``< gamma_onset``.
    lam : (S,) array_like
        Lowest (followed) eigenvalue at those states (K_P per length^2).
    gamma_onset : float
        Strain at which stability is lost (for a quasi-static run: the first unstable step).
    n_fit : int, optional
        Fit only the last ``n_fit`` states (default all).

    Returns
    -------
    dict
        ``ratio`` (:math:`\lambda_{last}/\lambda_{first}`), ``lam_first``, ``lam_last``,
        ``beta`` (fitted exponent, NaN if any :math:`\lambda \le 0`), ``prefactor`` A,
        ``gamma_c`` (fitted critical strain),
        ``distance`` (:math:`(\gamma_c - \gamma_{last})/(\gamma_c - \gamma_{first})`, the
        strain fraction left at the last state), ``saddle_node_ratio``
        (:math:`\sqrt{\text{distance}}`: the ratio a saddle-node would give).
    """
    g = np.asarray(gamma, dtype=float).ravel()
    y = np.asarray(lam, dtype=float).ravel()
    gc = float(gamma_onset)
    if g.size != y.size or g.size < 2:
        raise ValueError(f"gamma and lam need the same length >= 2, got {g.size} and {y.size}")
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(y)) and math.isfinite(gc)):
        raise ValueError("gamma, lam and gamma_onset must be finite")
    if np.any(np.diff(g) <= 0) or g[-1] >= gc:
        raise ValueError("gamma must be increasing and below gamma_onset")
    if n_fit is not None:
        n_fit = int(n_fit)
        if n_fit < 2:
            raise ValueError(f"n_fit must be >= 2, got {n_fit}")
        gf, yf = g[-n_fit:], y[-n_fit:]
    else:
        gf, yf = g, y
    beta = amp = gfit = float("nan")
    if np.all(yf > 0):
        # gamma_c is only known to lie in (gamma_last, gamma_onset]: fit it too, by scanning
        last = g[-1]
        best = None
        for t in np.geomspace(1e-3, 1.0, 61):
            gci = last + t * (gc - last)
            fit = np.polyfit(np.log(gci - gf), np.log(yf), 1, full=True)
            coef, res = fit[0], fit[1]
            r = float(res[0]) if len(res) else 0.0
            if best is None or r < best[0]:
                best = (r, coef, gci)
        _, (beta, la), gfit = best
        amp = float(np.exp(la))
    dist = (gc - g[-1]) / (gc - g[0])
    return {
        "ratio": float(y[-1] / y[0]) if y[0] != 0 else float("nan"),
        "lam_first": float(y[0]),
        "lam_last": float(y[-1]),
        "beta": float(beta),
        "prefactor": amp,
        "gamma_c": float(gfit),
        "distance": float(dist),
        "saddle_node_ratio": float(math.sqrt(dist)),
    }
