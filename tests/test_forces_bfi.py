"""The published Bayesian force inference's formats (tissuestress.io.bfi) and agreement with
its published result on its own sample graph (skipped when the shared data are absent)."""

from __future__ import annotations

import numpy as np
import pytest
from _force_networks import balanced_periodic

from tissuestress.io import bfi
from tissuestress.stress import forces


@pytest.fixture(scope="module")
def sample(real_data):
    d = real_data / "ishihara_bfi_sample"
    if not (d / "VDat_sample.txt").exists():
        pytest.skip("the published sample graph is absent")
    return bfi.read_vdat(d / "VDat_sample.txt"), bfi.read_tp(d / "VDat_sample_TP.txt")


def test_vdat_reader_counts_match_the_header(sample):
    """The reader finds what the file's header announces (205 cells, 556 edges, 407 vertices,
    55 of each on the border) and every cell loop is counter-clockwise (positive area)."""
    vd, tp = sample
    assert (vd.vertices.shape[0], vd.edges.shape[0], len(vd.cells)) == (407, 556, 205)
    assert vd.vertex_ext.sum() == vd.edge_ext.sum() == vd.cell_ext.sum() == 55
    assert (vd.cell_area > 0).all()
    assert tp.tension.shape == (556,) and tp.pressure.shape == (205,)
    assert tp.mu == pytest.approx(0.4683737)


def test_defaults_reproduce_the_published_tensions(sample):
    """With the defaults (ABIC's mu, no merging) the published tensions and pressures come
    back with r >= 0.999 and mu within 1 %; at the published mu the tensions agree to 1e-5
    (the published code's rows, by an independent sparse solver)."""
    vd, tp = sample
    net = forces.network_from_vdat(vd)
    fr = forces.infer(net, warn=False)
    assert fr.n_merged == 0 and fr.abic_edge == ""
    assert np.corrcoef(fr.tension, tp.tension)[0, 1] >= 0.999
    assert np.corrcoef(fr.pressure, tp.pressure)[0, 1] >= 0.999
    assert abs(fr.mu / tp.mu - 1) < 0.01
    at = forces.infer(net, mu=tp.mu, warn=False)
    np.testing.assert_allclose(at.tension, tp.tension, atol=1e-5)
    np.testing.assert_allclose(at.pressure, tp.pressure, atol=1e-7)
    # identifiability: 704 independent rows for 760 unknowns, 56 balanced patterns
    assert (fr.rank, fr.nullity) == (704, 56)


def test_tp_and_vdat_round_trip(sample, tmp_path):
    """write_tp / write_vdat give files that read back to the same arrays."""
    vd, tp = sample
    net = forces.network_from_vdat(vd)
    fr = forces.infer(net, warn=False)
    out = bfi.write_tp(tmp_path / "ours_TP.txt", vd, fr.tension, fr.pressure, fr.mu)
    back = bfi.read_tp(out)
    np.testing.assert_allclose(back.tension, fr.tension, rtol=1e-6)
    np.testing.assert_allclose(back.pressure, fr.pressure, rtol=1e-6, atol=1e-12)
    assert back.mu == pytest.approx(fr.mu, rel=1e-6)
    vd2 = bfi.read_vdat(bfi.write_vdat(tmp_path / "VDat_copy.txt", vd))
    np.testing.assert_array_equal(vd2.vertices, vd.vertices)
    np.testing.assert_array_equal(vd2.edges, vd.edges)
    np.testing.assert_array_equal(vd2.cell_ext, vd.cell_ext)
    assert all(np.array_equal(a, b) for a, b in zip(vd2.cells, vd.cells, strict=True))
    with pytest.raises(ValueError, match="tension must be"):
        bfi.write_tp(tmp_path / "bad.txt", vd, fr.tension[:-1], fr.pressure, fr.mu)


def test_published_stress_convention_equals_ours_without_a_border():
    """Where every cell is closed and every junction lies between two cells (a periodic
    balanced network) the published convention and Batchelor's per-cell mean are the same
    tensor; on a bounded graph they differ by the border's share."""
    topo, r, T, P, _ = balanced_periodic(4, 0)
    net = topo.network(r)
    fr = forces.infer(net, warn=False)
    np.testing.assert_allclose(forces.published_stress(net, fr.tension, fr.pressure),
                               fr.stress, atol=1e-12)


def test_published_stress_differs_on_a_bounded_graph(sample):
    vd, tp = sample
    net = forces.network_from_vdat(vd)
    ours = forces.batchelor_stress(net, tp.tension, tp.pressure)[1]
    pub = forces.published_stress(net, tp.tension, tp.pressure)
    dev = lambda s: s - 0.5 * np.trace(s) * np.eye(2)  # noqa: E731
    rel = np.abs(dev(pub) - dev(ours)).max() / np.abs(dev(ours)).max()
    assert 0 < rel < 1


def test_bad_vdat_lines_are_named(tmp_path):
    p = tmp_path / "VDat_bad.txt"
    p.write_text("### V_NUM 1\nV[0] 1.0 2.0\nE[0] 0\n")
    with pytest.raises(ValueError, match="line 3"):
        bfi.read_vdat(p)
    p.write_text("V[0] 1.0 2.0\nV[2] 1.0 2.0\n")
    with pytest.raises(ValueError, match="not 0..1"):
        bfi.read_vdat(p)
