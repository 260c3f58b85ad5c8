"""Tests of sim.space (box, tilt, wrap, minimum image) and of sim.FireOptions."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from tissuestress import sim
from tissuestress.sim.space import Box, lattice_vectors, minimum_image, wrap


def _brute_force_shortest(d, box, gamma):
    """Shortest |d + n_a a + n_b b| over all images that can matter (independent of sim.space).

    |n_b| <= (max |d_y| + Ly) / Ly and |n_a| <= (max |d_x| + |n_b| |b_x| + Lx) / Lx.
    """
    a, b = box.vectors(gamma)
    nb_max = int(np.abs(d[:, 1]).max() / box.ly) + 2
    reach = int((np.abs(d[:, 0]).max() + nb_max * abs(b[0])) / box.lx) + 2
    reach = max(reach, nb_max)
    n = np.arange(-reach, reach + 1)
    na, nb = np.meshgrid(n, n, indexing="ij")
    shifts = na.ravel()[:, None] * a + nb.ravel()[:, None] * b  # (S, 2)
    cand = d[:, None, :] + shifts[None, :, :]
    return np.min(np.hypot(cand[..., 0], cand[..., 1]), axis=1)


@pytest.mark.parametrize("lx, ly", [(10.0, 10.0), (12.0, 7.0), (5.0, 9.0)])
@pytest.mark.parametrize("gamma", [0.0, 0.23, -0.5, 0.5, 3.41])
def test_minimum_image_is_the_shortest_lattice_image(lx, ly, gamma, rng):
    box = Box(lx, ly)
    d = rng.uniform(-40, 40, (2000, 2))
    m = minimum_image(d, box, gamma)
    np.testing.assert_allclose(np.hypot(m[:, 0], m[:, 1]), _brute_force_shortest(d, box, gamma),
                               rtol=1e-12, atol=1e-12)
    # the result differs from d by a lattice vector
    k = np.linalg.solve(box.vectors(gamma).T, (m - d).T).T
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    # short separations are returned bit for bit
    small = rng.uniform(-0.2, 0.2, (50, 2)) * min(lx, ly)
    np.testing.assert_array_equal(minimum_image(small, box, gamma), small)


def test_minimum_image_beats_plain_rounding_in_a_tilted_box():
    """Rounding along b then a is not always the shortest image when the box is tilted."""
    box, gamma = Box(10.0, 10.0), 0.5
    d = np.array([[-4.0, 4.9]])  # rounding gives (-4, 4.9), length 6.3; (1, -5.1) is 5.2
    m = minimum_image(d, box, gamma)
    assert np.hypot(*m[0]) < np.hypot(*d[0]) - 1
    assert np.hypot(*m[0]) == pytest.approx(_brute_force_shortest(d, box, gamma)[0])


def test_minimum_image_shapes_and_errors():
    box = Box(4.0, 4.0)
    assert minimum_image(np.zeros((3, 5, 2)), box, 0.1).shape == (3, 5, 2)
    np.testing.assert_array_equal(minimum_image([4.0, 0.0], box, 0.0), [0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        minimum_image(np.zeros((3, 3)), box, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        minimum_image([[np.nan, 0.0]], box, 0.0)


@pytest.mark.parametrize("gamma", [0.0, 0.37, -1.26])
def test_wrap_lands_in_the_rectangle_by_lattice_translations(gamma, rng):
    box = Box(7.0, 5.0)
    p = rng.uniform(-30, 30, (500, 2))
    w = wrap(p, box, gamma)
    assert (w[:, 0] >= 0).all() and (w[:, 0] < 7).all()
    assert (w[:, 1] >= 0).all() and (w[:, 1] < 5).all()
    k = np.linalg.solve(box.vectors(gamma).T, (w - p).T).T
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    np.testing.assert_array_equal(wrap(w, box, gamma), w)  # idempotent, bit for bit


def test_tilt_folds_the_strain_by_its_period():
    box = Box(12.0, 6.0)  # period Lx / Ly = 2
    assert box.period == 2.0
    for gamma in (0.3, 2.3, -1.7, 5.9):
        g = box.tilt(gamma)
        assert -1.0 <= g <= 1.0
        assert (gamma - g) / 2.0 == pytest.approx(round((gamma - g) / 2.0), abs=1e-12)
    np.testing.assert_array_equal(box.vectors(2.3), lattice_vectors(12.0, 6.0, box.tilt(2.3)))
    np.testing.assert_array_equal(lattice_vectors(2.0, 3.0, 0.5), [[2.0, 0.0], [1.5, 3.0]])
    st = sim.State(np.array([[1.0, 1.0], [2.0, 3.0], [3.0, 5.0]]), box, 2.3)
    assert st.gamma_box == box.tilt(2.3)
    np.testing.assert_array_equal(st.minimum_image([[11.0, 0.0]]), [[-1.0, 0.0]])


def test_box_make_and_errors():
    assert Box.make(None, 16) == Box(4.0, 4.0)
    assert Box.make(3, 5) == Box(3.0, 3.0)
    assert Box.make((2, 5), 5) == Box(2.0, 5.0)
    with pytest.raises(ValueError, match="positive"):
        Box(0.0, 1.0)
    with pytest.raises(ValueError, match="pair"):
        Box.make((1, 2, 3), 4)
    assert sim.Box is Box


# ----------------------------------------------------------------------------- FireOptions


def test_fire_options_defaults_validation_and_overrides():
    f = sim.FireOptions()
    assert (f.f_tol, f.max_iter, f.criterion, f.algorithm) == (1e-12, 100_000, "max", "fire2")
    assert f.dt0 == 0.02 and f.dt_max is None and f.stall_window == 2000
    g = sim.FireOptions.resolve(f, f_tol=1e-8, max_iter=5.0)
    assert g.f_tol == 1e-8 and g.max_iter == 5 and isinstance(g.max_iter, int) and f.f_tol == 1e-12
    assert sim.FireOptions.resolve(None) == sim.FireOptions()
    for bad, word in [({"f_tol": 0.0}, "f_tol"), ({"max_iter": -1}, "max_iter"),
                      ({"max_iter": 2.5}, "integer"), ({"criterion": "rms"}, "criterion"),
                      ({"algorithm": "bfgs"}, "algorithm"), ({"dt0": -1.0}, "dt0"),
                      ({"dt_max": 0.0}, "dt_max"), ({"max_step": np.inf}, "max_step"),
                      ({"stall_window": -2}, "stall_window"), ({"f_tol": "1e-3"}, "number")]:
        with pytest.raises(ValueError, match=word):
            sim.FireOptions(**bad)
    with pytest.raises(ValueError, match="unknown FIRE option.*f_tool"):
        sim.FireOptions.resolve(f, f_tool=1.0)
    with pytest.raises(ValueError, match="FireOptions"):
        sim.FireOptions.resolve({"f_tol": 1.0})


def test_fire_options_object_and_keywords_give_the_same_minimisation():
    st = sim.random_state(25, seed=2)
    fire = sim.FireOptions(f_tol=1e-10, algorithm="fire", dt0=0.03)
    a, ia = sim.minimize(st, 3.7, fire=fire)
    b, ib = sim.minimize(st, 3.7, f_tol=1e-10, algorithm="fire", dt0=0.03)
    c, ic = sim.minimize(st, 3.7, fire=fire.replace(dt0=0.02), dt0=0.03)  # keyword wins
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.positions, c.positions)
    assert ia.n_iter == ib.n_iter == ic.n_iter and ia.converged
    # shear records the options it used (stall detection off for strain steps)
    cfg = sim.ShearConfig(p0=3.7, gamma_max=0.004, fire=fire)
    res = sim.shear(a, cfg)
    assert res.params["fire"] == {**fire.to_dict(), "stall_window": None}
    with pytest.raises(ValueError, match="unknown shear option"):
        cfg.replace(ftol=1e-9)


def test_cli_fire_flags_match_fire_options():
    """One flag per FireOptions field, each help naming the field's default."""
    from tissuestress.cli import fire_flags as _fire

    assert tuple(_fire.FLAGS) == sim.FireOptions.fields()
    defaults = sim.FireOptions().to_dict()
    for name, (_, text, choices) in _fire.FLAGS.items():
        d = defaults[name]
        if choices is not None:
            assert choices[0] == d and "default" in text
        elif d is None:
            assert "10 x dt0" in text
        else:
            assert f"({d:g}" in text, (name, text)
    p = argparse.ArgumentParser()
    _fire.add_fire_arguments(p)
    assert _fire.fire_options(p.parse_args([])) == sim.FireOptions()
    got = _fire.fire_options(p.parse_args(["--f-tol", "1e-9", "--criterion", "mean",
                                           "--stall-window", "0"]))
    assert got == sim.FireOptions(f_tol=1e-9, criterion="mean", stall_window=0)
    with pytest.raises(ValueError, match="^--max-step must be positive"):
        _fire.fire_options(p.parse_args(["--max-step", "-1"]))
