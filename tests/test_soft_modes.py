"""Tests of tissuestress.sim.soft_modes: mode following, onsets, the fine approach to an avalanche."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import ortho_group

from tissuestress import sim
from tissuestress.sim import soft_modes as sm
from tissuestress.sim.modulus import normal_modes

P0 = 3.7


@pytest.fixture(scope="module")
def coarse():
    st = sim.random_state(64, seed=1, p0=P0)
    return sim.shear(st, sim.ShearConfig(p0=P0, gamma_max=0.24, dgamma=2e-3, record_positions=True))


@pytest.fixture(scope="module")
def fine(coarse):
    on = sm.find_onsets(coarse)
    o = on.iloc[0]
    ap = sm.approach(
        coarse.states()[int(o.step_before)], P0, dgamma_fine=o.dgamma / 100, n_fine=250, k=4,
        after=2,
    )
    return o, ap


# ----------------------------------------------------------------------------- following


def _rotating_bases(rng, dim=30, k=8, n_steps=12, angle=0.08):
    """Orthonormal bases rotated a little per step, columns permuted, signs flipped."""
    q = ortho_group.rvs(dim, random_state=rng)[:, :k]
    vals, vecs, perms = [], [], []
    lam = np.linspace(1.0, 2.0, k)
    for _ in range(n_steps):
        a = rng.normal(size=(dim, dim))
        gen = (a - a.T) / np.linalg.norm(a - a.T, 2) * angle  # skew: exp(gen) rotates by <= angle
        w, v = np.linalg.eig(gen)
        rot = np.real(v @ np.diag(np.exp(w)) @ np.linalg.inv(v))
        q = rot @ q
        perm = rng.permutation(k)
        signs = rng.choice([-1.0, 1.0], size=k)
        vals.append(lam[perm])
        vecs.append(q[:, perm] * signs)
        perms.append(perm)
    return vals, vecs, perms


def _argmax_follow(vals, vecs, n_track):
    """Independent reference: each tracked mode goes to its row-wise best overlap."""
    order = np.argsort(vals[0], kind="stable")[:n_track]
    prev = vecs[0][:, order] / np.linalg.norm(vecs[0][:, order], axis=0)
    out = list(order)
    for vec in vecs[1:]:
        unit = vec / np.linalg.norm(vec, axis=0)
        best = np.argmax(np.abs(prev.T @ unit), axis=1)
        out += list(best)
        prev = unit[:, best]
    return np.array(out)


def test_follow_recovers_permutation_of_rotating_bases(rng):
    vals, vecs, perms = _rotating_bases(rng)
    tab = sm.follow(vals, vecs)
    lam_sorted = np.sort(vals[0])
    for s, perm in enumerate(perms):
        rows = tab[tab["step"] == s].sort_values("mode")
        # tracked mode m is the step-0 mode of rank m, i.e. underlying column perms[0][order[m]]
        order0 = np.argsort(vals[0])
        underlying = perms[0][order0]
        expect = np.array([np.flatnonzero(perm == u)[0] for u in underlying])
        np.testing.assert_array_equal(rows["index"].to_numpy(), expect)
        np.testing.assert_allclose(rows["eigenvalue"].to_numpy(), lam_sorted)
        if s > 0:
            # a rotation by <= 0.08 rad keeps |cos| >= cos(0.08) per column
            assert rows["overlap_prev"].min() >= np.cos(0.08) - 1e-12
    # the same matching as a row-wise argmax follower when the winner is clear
    ref = _argmax_follow(vals, vecs, 8)
    np.testing.assert_array_equal(ref, tab["index"].to_numpy())


def test_follow_assignment_never_maps_two_modes_to_one():
    # both previous modes (e0, e1) overlap most with the new column (e0 + e1)/sqrt 2: a row-wise
    # argmax follows both onto it, the assignment keeps them distinct
    e = np.eye(3)
    v0 = e[:, :2]
    v1 = np.stack([(e[:, 0] + e[:, 1]) / np.sqrt(2), (e[:, 0] - e[:, 1] + 2 * e[:, 2]) / np.sqrt(6)],
                  axis=1)  # fmt: skip
    lam = [np.array([1.0, 2.0]), np.array([1.0, 2.0])]
    argmax = _argmax_follow(lam, [v0, v1], 2)
    assert list(argmax[2:]) == [0, 0]
    tab = sm.follow(lam, [v0, v1])
    one = tab[tab["step"] == 1]
    assert sorted(one["index"]) == [0, 1]
    np.testing.assert_allclose(sorted(one["overlap_prev"]), [1 / np.sqrt(6), 1 / np.sqrt(2)])


def test_subspace_overlap_known_cases(rng):
    q = ortho_group.rvs(6, random_state=rng)
    a = q[:, :2]
    mix = np.array([[np.cos(1.0), -np.sin(1.0)], [np.sin(1.0), np.cos(1.0)]]) * [2.0, 0.5]
    assert sm.subspace_overlap(a, a @ mix) == pytest.approx(1.0, abs=1e-12)
    assert sm.subspace_overlap(a, q[:, 2:4]) == pytest.approx(0.0, abs=1e-12)
    th = 0.3
    b = np.stack([np.cos(th) * q[:, 0] + np.sin(th) * q[:, 5], q[:, 1]], axis=1)
    assert sm.subspace_overlap(a, b) == pytest.approx(np.cos(th), rel=1e-12)
    assert sm.subspace_overlap(q[:, 0], -q[:, 0]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="linearly dependent"):
        sm.subspace_overlap(np.stack([q[:, 0], q[:, 0]], 1), a)


# ----------------------------------------------------------------------------- softening


def _quasi_static_1d(energy, force, gammas, x0, jump=0.05):
    """Follow a local minimum of a 1-D energy E(x; gamma) by gradient descent from the previous
    minimum; return (gamma, curvature) of the stable states and the first gamma at which the
    state jumps by more than ``jump`` (lost its minimum)."""
    x, out = x0, []
    for g in gammas:
        y = x
        for _ in range(50_000):
            f = force(y, g)
            y += 0.5 * f
            if abs(f) < 1e-13 or abs(y - x) > jump:
                break
        if abs(y - x) > jump:
            return np.array(out), g
        x = y
        hh = 1e-4  # central difference of the energy on the branch the state is on
        curv = (energy(x + hh, g) - 2 * energy(x, g) + energy(x - hh, g)) / hh**2
        out.append((g, curv))
    return np.array(out), None


def test_softening_tells_saddle_node_from_cusp():
    # smooth: E = x^2/2 - x^3/3 - gamma x, curvature sqrt(1 - 4 gamma) -> 0 at gamma_c = 1/4
    def smooth(x, g):
        return x**2 / 2 - x**3 / 3 - g * x

    def smooth_force(x, g):
        return -(x - x**2 - g)

    gam = np.linspace(0.20, 0.26, 590)  # no grid point at gamma_c itself
    data, g_on = _quasi_static_1d(smooth, smooth_force, gam, (1 - np.sqrt(1 - 4 * gam[0])) / 2)
    assert g_on is not None and abs(g_on - 0.25) < 2e-4
    np.testing.assert_allclose(data[:, 1], np.sqrt(1 - 4 * data[:, 0]), atol=2e-3)
    r = sm.softening(data[:, 0], data[:, 1], g_on, n_fit=len(data) // 2)
    assert r["beta"] == pytest.approx(0.5, abs=0.05)
    assert r["ratio"] < 0.1

    # cusped: E = x^2/2 - gamma x - c|x - 1|, a ridge at x = 1; the minimum x = gamma - c keeps
    # curvature 1 until it reaches the cusp at gamma_c = 1 + c and then jumps
    c = 0.3

    def cusp(x, g):
        return x**2 / 2 - g * x - c * abs(x - 1)

    def cusp_force(x, g):
        return -(x - g - c * np.sign(x - 1))

    gam = np.linspace(1.2, 1.35, 290)  # no grid point at the cusp itself
    data, g_on = _quasi_static_1d(cusp, cusp_force, gam, gam[0] - c)
    assert g_on is not None and abs(g_on - 1.3) < 1e-3
    r = sm.softening(data[:, 0], data[:, 1], g_on)
    assert r["ratio"] == pytest.approx(1.0, abs=1e-3)
    assert abs(r["beta"]) < 0.01
    assert r["saddle_node_ratio"] < 0.1  # a saddle-node would have softened 10x by then


def test_hexagonal_lattice_softens_continuously_to_p_hex():
    """G -> 0 smoothly as p0 -> p_hex: the followed lowest (threefold degenerate) mode goes to zero
    linearly, with its eigenspace unchanged (subspace overlap 1)."""
    st = sim.hexagonal_lattice(4, 4)
    dp = np.geomspace(0.2, 0.002, 9)
    lam, spaces = [], []
    for d in dp:
        val, vec = normal_modes(st, sim.P_HEX - d, k=3)
        lam.append(val)
        spaces.append(vec)
    lam = np.array(lam)
    np.testing.assert_allclose(lam[:, 0], lam[:, 2], rtol=1e-6)  # threefold on 4 x 4
    slope = lam[:, 0] / dp
    np.testing.assert_allclose(slope, slope[0], rtol=1e-3)  # lambda = c (p_hex - p0)
    for a, b in zip(spaces[:-1], spaces[1:], strict=True):
        assert sm.subspace_overlap(a, b) > 1 - 1e-6
    r = sm.softening(-dp, lam[:, 0], 0.0)
    assert r["beta"] == pytest.approx(1.0, abs=0.01) and r["ratio"] < 0.02


def test_softening_bad_input():
    with pytest.raises(ValueError, match="below gamma_onset"):
        sm.softening([0.0, 1.0], [1.0, 1.0], 0.5)
    with pytest.raises(ValueError, match="same length"):
        sm.softening([0.0], [1.0], 1.0)


# ----------------------------------------------------------------------------- onsets


def test_find_onsets_matches_t1_steps(coarse):
    on = sm.find_onsets(coarse)
    steps = coarse.steps
    t1_steps = set(np.flatnonzero(steps["n_t1"].to_numpy() > 0))
    drops = set(np.flatnonzero(np.diff(steps["sigma_xy"].to_numpy()) < -1e-9) + 1)
    assert set(on["step_after"]) == {s for s in t1_steps | drops if s >= 2}
    assert (on["step_after"] == on["step_before"] + 1).all()
    np.testing.assert_allclose(on["dgamma"], 2e-3)
    top = sm.find_onsets(coarse, max_events=1)
    assert top["drop"].iloc[0] == on["drop"].max()
    with pytest.raises(ValueError, match="ShearResult"):
        sm.find_onsets(steps)


# ----------------------------------------------------------------------------- approach


def test_approach_reaches_the_t1_by_shrinking_edge(fine):
    o, ap = fine
    assert ap.onset is not None and ap.onset > 10
    st = ap.steps
    pre = st[~st["after_onset"]]
    assert (
        st.loc[ap.onset, "n_t1"] > 0
        or st.loc[ap.onset - 1, "sigma_xy"] > st.loc[ap.onset, "sigma_xy"]
    )
    assert (pre["n_t1"].iloc[1:] == 0).all()
    np.testing.assert_allclose(np.diff(st["gamma"]), o.dgamma / 100, rtol=1e-9)
    length = pre["t1_edge_length"].to_numpy()
    rate = -np.diff(length)
    assert np.all(rate > 0)  # the edge that flips shrinks monotonically ...
    assert length[-1] < 3 * rate.mean()  # ... and is within a few steps of zero at onset
    assert np.isnan(st.loc[ap.onset, "t1_edge_length"])


def test_approach_eigenvalues_equal_direct_normal_modes(fine):
    _, ap = fine
    kc = ap.eigenvalues.shape[1]
    for s in (0, ap.onset // 2, ap.onset - 1, ap.onset):
        state = sim.State(ap.positions[s], ap.box, float(ap.steps["gamma"].iloc[s]))
        lam, vec = normal_modes(state, P0, k=kc)
        np.testing.assert_allclose(ap.eigenvalues[s], lam, rtol=1e-9, atol=1e-12)
        for j in range(2):  # well separated: vectors equal up to sign
            assert abs(vec[:, j] @ ap.eigenvectors[s][:, j]) > 1 - 1e-8


def test_approach_followed_modes_continuous_where_overlap_is_one(fine):
    _, ap = fine
    m = ap.modes
    for mode, g in m.groupby("mode"):
        g = g.sort_values("step")
        lam = g["eigenvalue"].to_numpy()
        ov = g["overlap_prev"].to_numpy()
        good = (ov[1:] > 0.999) & ~g["after_onset"].to_numpy()[1:]
        assert good.sum() > 0.8 * (ap.onset - 1), mode
        jump = np.abs(np.diff(lam))[good]
        # a fine strain step of 2e-5 changes a followed eigenvalue by far less than 1 %
        assert jump.max() < 1e-2 * np.abs(lam).max(), mode
    # the same lambda_min as the lowest computed eigenvalue, and a stable (positive) spectrum
    np.testing.assert_allclose(ap.steps["lambda_min"], ap.eigenvalues[:, 0])
    assert (ap.steps["n_negative"] == 0).all()


def test_approach_bad_arguments(coarse):
    st = coarse.final
    with pytest.raises(ValueError, match="dgamma_fine"):
        sm.approach(st, P0, dgamma_fine=-1e-5)
    with pytest.raises(ValueError, match="k \\+ k_extra"):
        sm.approach(st, P0, dgamma_fine=1e-5, k=200)
    with pytest.raises(ValueError, match="callback"):
        sm.approach(st, P0, dgamma_fine=1e-5, callback=print)
    with pytest.raises(ValueError, match="sim.State"):
        sm.approach(np.zeros((64, 2)), P0, dgamma_fine=1e-5)


def test_approach_without_onset(coarse):
    """Too few fine steps to reach the avalanche: no onset, every row stable, NaN T1 edge."""
    o = sm.find_onsets(coarse).iloc[0]
    ap = sm.approach(
        coarse.states()[int(o.step_before)], P0, dgamma_fine=o.dgamma / 100, n_fine=5, k=2,
        k_extra=0,
    )
    assert ap.onset is None
    assert len(ap.steps) == 6 and not ap.steps["after_onset"].any()
    assert ap.steps["t1_edge_length"].isna().all()
    assert len(ap.modes) == 12 and ap.eigenvalues.shape == (6, 2)
    assert ap.params["t1_lost_pair"] is None
