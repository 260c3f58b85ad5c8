"""The known-tension generator (tissuestress.sim.known_tension) and force inference on it."""

from __future__ import annotations

import numpy as np
import pytest

from tissuestress.junctions import graph
from tissuestress.sim import known_tension as kt
from tissuestress.stress import forces


@pytest.fixture(scope="module", params=[False, True], ids=["straight", "curved"])
def tissue(request):
    return kt.known_tissue(4, 0, curved=request.param)


def test_truth_satisfies_the_force_inference_rows(tissue):
    """The generator balances vertices cell by cell; the edge-by-edge rows of force inference
    (an independent assembly, with Young-Laplace rows for the arcs) vanish on the truth."""
    net = tissue.network
    assert tissue.residual < 1e-10
    sysm = forces.assemble(net, 0.0)
    x = np.zeros(sysm.A.shape[1])
    x[:sysm.n_t] = tissue.tension[sysm.t_edges]
    p = tissue.pressure[sysm.p_cells]
    free = sysm.p_col >= 0
    pinned = p[~free][0]  # one pinned cell (one connected set)
    x[sysm.p_col[free]] = (p[free] - pinned) * sysm.scale
    assert np.abs(sysm.A @ x).max() < 1e-9
    if net.curved.any():  # Young-Laplace: kappa = dP / T on every arc
        dp = tissue.pressure[net.left] - tissue.pressure[net.right]
        np.testing.assert_allclose(tissue.curvature, dp / tissue.tension, atol=1e-12)


def test_exact_geometry_recovers_the_tensions(tissue):
    fr = forces.infer(tissue.network, warn=False)
    sc = kt.score(tissue, fr.tension)
    assert sc["n"] == tissue.network.n_edges
    assert sc["r"] >= 0.98


def test_render_labels_areas_and_score_matching(tissue):
    """Each cell is one label with its area (the rendered area at 40 px per cell within 3 %
    of the polygon-with-arcs area x 40^2); the true tensions on the true cell pairs score
    r = 1."""
    px = 40
    lab = kt.render_labels(tissue, px)
    net = tissue.network
    assert set(np.unique(lab)) == set(range(1, net.cell_ids.size + 1))
    area = np.bincount(lab.ravel(), minlength=net.cell_ids.size + 1)[1:] / px ** 2
    # polygon area plus the circular segments of the arcs: an arc with kappa > 0 bulges to
    # the right of v0 -> v1, so its left cell (the higher pressure) gains the segment
    seg = np.zeros(net.cell_ids.size)
    k, L = tissue.curvature, net.length
    with np.errstate(invalid="ignore", divide="ignore"):
        th = 2 * np.arcsin(np.clip(np.abs(k) * L / 2, 0, 1))
        a_seg = np.where(np.abs(k) > 1e-12, (th - np.sin(th)) / (2 * k * k), 0.0)
    np.add.at(seg, net.left, np.sign(k) * a_seg)
    np.add.at(seg, net.right, -np.sign(k) * a_seg)
    np.testing.assert_allclose(area, net.cell_area + seg, rtol=0.03)
    ec = np.column_stack([net.left + 1, net.right + 1])
    sc = kt.score(tissue, tissue.tension * 3.0, ec)
    assert sc["r"] == pytest.approx(1.0) and sc["rel_rms"] == pytest.approx(0.0, abs=1e-12)


def test_prior_tension_is_the_prior_mean():
    """With the prior dominating (large mu) the tensions are the prior mean scaled to mean 1;
    carry_tensions matches junctions by cell pair (NaN for new pairs)."""
    t = kt.known_tissue(4, 1)
    net = t.network
    fr = forces.infer(net, mu=1e6, prior_tension=t.tension * 2.0, warn=False)
    np.testing.assert_allclose(fr.tension, t.tension / t.tension.mean(), atol=1e-4)
    cells = np.column_stack([net.left, net.right])
    carried = forces.carry_tensions(cells[::-1], t.tension[::-1], np.vstack([cells, [[90, 91]]]))
    np.testing.assert_allclose(carried[:-1], t.tension)
    assert np.isnan(carried[-1])
    with pytest.raises(ValueError, match="prior_tension"):
        forces.infer(net, prior_tension=np.ones(3))


@pytest.mark.parametrize("scale", [1, -(2 ** 20), 2 ** 56])
def test_carry_tensions_matches_a_dictionary_of_cell_pairs(scale):
    """carry_tensions against a dictionary by cell pair: pairs in either order, repeated
    pairs (their mean), NaN tensions skipped, new pairs NaN; with ids small, negative, or
    so large that the pairs cannot be packed into one int64 key (the structured-key path)."""
    rng = np.random.default_rng(7)
    prev = rng.integers(0, 40, size=(300, 2)) * scale
    prev = prev[prev[:, 0] != prev[:, 1]]
    t = rng.uniform(0.5, 1.5, len(prev))
    t[::17] = np.nan
    cur = np.vstack([prev[::3, ::-1], rng.integers(40, 60, size=(20, 2)) * scale])
    book: dict = {}
    for (i, j), v in zip(prev.tolist(), t, strict=True):
        if np.isfinite(v):
            book.setdefault((min(i, j), max(i, j)), []).append(v)
    want = [np.mean(book[(min(i, j), max(i, j))]) if (min(i, j), max(i, j)) in book
            else np.nan for i, j in cur.tolist()]
    got = forces.carry_tensions(prev, t, cur)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.isnan(got[-20:]).all() and np.isfinite(got[:-20]).sum() > 50


def test_time_prior_beats_single_frames_in_the_worst_case():
    """A tracked 6-frame movie of a balanced 36-cell tissue with drifting tensions (known_series),
    rendered at 25 px per cell: the previous frame's tensions as the prior raise the worst
    frame's r and the mean r over frames 1-5 above the single-frame results."""
    single, prior, prev = [], [], None
    for t in kt.known_series(6, 0, 6, drift=0.03):
        g = graph.extract(kt.render_labels(t, 25))
        single.append(kt.score(t, forces.infer(g, warn=False).tension, g.edge_cells)["r"])
        pt = None if prev is None else forces.carry_tensions(*prev, g.edge_cells)
        f2 = forces.infer(g, warn=False, prior_tension=pt)
        prior.append(kt.score(t, f2.tension, g.edge_cells)["r"])
        prev = (g.edge_cells, f2.tension)
    assert min(prior[1:]) > min(single[1:])
    assert np.mean(prior[1:]) > np.mean(single[1:])
