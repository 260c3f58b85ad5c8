"""The known-tension generator's record of softened junctions, and the score's spread terms
(the r of an error independent of the truth) used by the spread sweep of
scripts/forces_known_tension.py."""

from __future__ import annotations

import numpy as np
import pytest

from tissuestress.sim import known_tension as kt
from tissuestress.stress import forces


@pytest.mark.parametrize("t_spread", [0.3, 0.5])
def test_softened_junctions_are_flagged_and_the_tissue_stays_balanced(t_spread):
    """At a wide spread some draws need softening (no 36-cell draw at 0.5 relaxes without
    it); the flags mark them, the tensions stay within 1 +- t_spread, the tissue is balanced
    (exact geometry gives the tensions back), and the curved tissue of the same draw has
    the same flags."""
    flat = kt.known_tissue(6, 1, t_spread=t_spread)
    assert flat.softened.shape == flat.tension.shape and flat.softened.dtype == bool
    assert flat.softened.any()
    assert flat.tension.min() >= 1 - t_spread - 1e-12
    assert flat.tension.max() <= 1 + t_spread + 1e-12
    assert flat.residual < 1e-10
    assert kt.score(flat, forces.infer(flat.network, warn=False).tension)["r"] > 0.999
    curved = kt.known_tissue(6, 1, t_spread=t_spread, curved=True)
    np.testing.assert_array_equal(curved.softened, flat.softened)


def test_a_draw_without_softening_flags_nothing():
    """With ``soften=0`` a collapsing draw is rejected, so nothing accepted was softened."""
    t = kt.known_tissue(6, 0, t_spread=0.3, soften=0, max_attempts=40)
    assert not t.softened.any()
    col = kt.known_colony(30, 0, t_spread=0.3)  # this draw relaxes without softening
    assert col.softened.shape == col.tension.shape and not col.softened.any()


def test_colony_softening_keeps_each_group_in_its_range():
    """Free-edge tensions stay within boundary_tension +- t_spread, interior ones within
    1 +- t_spread, softened or not."""
    col = kt.known_colony(30, 1, t_spread=0.5, boundary_tension=1.5)
    free = col.network.right == col.medium
    assert col.softened.any()
    for sel, mean in ((free, 1.5), (~free, 1.0)):
        assert np.all(np.abs(col.tension[sel] - mean) <= 0.5 + 1e-12)


def test_score_of_an_independent_error_follows_the_signal_to_noise_law():
    """Truth plus an error independent of it, of RMS e: the score's ``rms`` is e, its
    ``sd_truth`` the truth's SD s (scaled to mean 1), ``rel_rms = rms / sd_truth``, and r
    averages s / sqrt(s^2 + e^2) over many draws of the error."""
    t = kt.known_tissue(6, 0, t_spread=0.3)
    truth = t.tension / t.tension.mean()
    s = truth.std()
    rng = np.random.default_rng(5)
    for e in (0.05, 0.2):
        got = [kt.score(t, truth + e * rng.standard_normal(truth.size)) for _ in range(300)]
        rms = np.sqrt(np.mean([g["rms"] ** 2 for g in got]))
        assert rms == pytest.approx(e, rel=0.03)
        assert got[0]["sd_truth"] == pytest.approx(s, rel=1e-12)
        assert got[0]["rel_rms"] == pytest.approx(got[0]["rms"] / got[0]["sd_truth"])
        assert np.mean([g["r"] for g in got]) == pytest.approx(s / np.hypot(s, e), abs=0.01)
        slope = [g["r"] * g["sd_inferred"] / g["sd_truth"] for g in got]
        assert np.mean(slope) == pytest.approx(1.0, abs=0.03)  # no shrinkage in this error
