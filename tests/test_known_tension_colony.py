"""Known-tension colonies with a free edge (sim.known_tension.known_colony), the label front
end's free edges (graph.extract(free_edges=True)) and per-junction arcs (graph.fit_arc)."""

from __future__ import annotations

import numpy as np
import pytest

from tissuestress.junctions import graph
from tissuestress.sim import known_tension as kt
from tissuestress.stress import forces


@pytest.fixture(scope="module", params=[False, True], ids=["straight", "curved"])
def colony(request):
    return kt.known_colony(100, 0, curved=request.param)


def _truth_vector(t, sysm):
    x = np.zeros(sysm.A.shape[1])
    x[:sysm.n_t] = t.tension[sysm.t_edges]
    p = t.pressure[sysm.p_cells]
    free = sysm.p_col >= 0
    x[sysm.p_col[free]] = (p[free] - p[~free][0]) * sysm.scale
    return x


def test_colony_is_balanced_at_every_vertex_including_the_free_edge(colony):
    """Every vertex has a balance (the free edge's vertices with the medium as third cell),
    and the edge-by-edge rows of force inference (independent of the generator's
    cell-by-cell forces) vanish on the truth to round-off; arcs obey Young-Laplace with
    the medium at pressure 0."""
    net = colony.network
    med = colony.medium
    free = (net.left == med) | (net.right == med)
    assert free.sum() >= 20 and colony.pressure[med] == 0.0
    on_free = np.zeros(net.n_vertices, bool)
    on_free[net.edges[free].ravel()] = True
    assert net.balanced.all() and on_free.sum() >= 20
    assert np.bincount(net.edges.ravel()).min() == 3  # every vertex three-fold
    sysm = forces.assemble(net, 0.0)
    assert sysm.n_balanced == net.n_vertices
    res = sysm.A @ _truth_vector(colony, sysm)
    assert np.abs(res).max() < 1e-10
    if net.curved.any():
        dp = colony.pressure[net.left] - colony.pressure[net.right]
        np.testing.assert_allclose(colony.curvature, dp / colony.tension, atol=1e-12)
        assert np.abs(colony.curvature[free]).min() > 0.1  # the free edge bulges


def test_colony_exact_geometry_recovers_the_tensions(colony):
    """Straight colonies leave three tension patterns free besides the scale (rigid-body
    identities of a free network) and the prior picks them: r >= 0.98 with the defaults.
    Curved ones are determined up to the scale (nullity 1; the arc rows): the mu -> 0
    limit is the truth, and the ABIC choice stays above the worst-case floor 0.9 (it can
    pick an interior mu on exact data)."""
    fr = forces.infer(colony.network, warn=False)
    sc = kt.score(colony, fr.tension)
    assert sc["n"] == colony.network.n_edges
    if colony.network.curved.any():
        assert fr.nullity == 1 and sc["r"] >= 0.9
        lim = forces.infer(colony.network, mu=1e-9, warn=False)
        assert kt.score(colony, lim.tension)["r"] > 0.9999
    else:
        assert fr.nullity == 4 and sc["r"] >= 0.98


def test_label_front_end_keeps_the_free_edge(colony):
    """Rendered with background 0, extract(free_edges=True) traces one junction per free
    junction of the truth (cell pair (0, c)), balances their vertices, and the tensions
    inferred from 50 px per cell labels track the truth on them and overall (measured:
    0.975 and 0.917 straight, 0.811 and 0.705 curved; the bars sit a little below);
    the default extract drops them and leaves those vertices unbalanced."""
    lab = kt.render_labels(colony, 50)
    assert (lab == 0).any()
    net = colony.network
    n_free = int(((net.left == colony.medium) | (net.right == colony.medium)).sum())
    g = graph.extract(lab, free_edges=True, arcs=True)
    free = g.edge_cells[:, 0] == 0
    assert free.sum() == n_free
    gnet = forces.network(g)
    assert gnet.balanced[g.edges[free].ravel()].all()
    fr = forces.infer(g, warn=False)
    assert np.isfinite(fr.tension[free]).all()
    curved = bool(np.any(colony.curvature != 0))
    bar_free, bar_all = (0.75, 0.65) if curved else (0.95, 0.88)
    assert kt.score(colony, np.where(free, fr.tension, np.nan), g.edge_cells)["r"] > bar_free
    assert kt.score(colony, fr.tension, g.edge_cells)["r"] > bar_all
    g0 = graph.extract(lab)
    assert not (g0.edge_cells == 0).any()
    assert not forces.network(g0).balanced[np.asarray(g0.vertex_background)].any()


def test_fit_arc_recovers_a_circle_and_keeps_a_digital_line_straight():
    """Crack-like samples of a 60-degree arc of radius 40 px give its curvature within 5 %
    and its end tangents within 2 degrees; the staircase of a digital straight line at a
    random angle is kept as the chord."""
    R, th = 40.0, np.deg2rad(60)
    phi = np.linspace(-th / 2, th / 2, 80)[1:-1]
    pts = np.column_stack([R * np.sin(phi), R * np.cos(phi) - R * np.cos(th / 2)])
    pts = np.round(pts * 2) / 2  # half-pixel quantisation, like crack midpoints
    a = np.array([-R * np.sin(th / 2), 0.0])
    b = np.array([R * np.sin(th / 2), 0.0])
    kap, tang, curved, rms = graph.fit_arc(pts, a, b)
    assert curved and abs(abs(kap) - 1 / R) < 0.05 / R and rms < 0.5
    # the centre is below the chord a -> b (to its right): negative curvature
    assert kap < 0
    want0 = np.array([np.cos(th / 2), np.sin(th / 2)])
    assert np.degrees(np.arccos(np.clip(tang[0] @ want0, -1, 1))) < 2.0
    rng = np.random.default_rng(3)
    for _ in range(20):
        ang, off = rng.uniform(0, np.pi), rng.uniform(0, 1)
        s = np.arange(1, 30)
        line = np.column_stack([s * np.cos(ang), s * np.sin(ang) + off])
        q = np.round(line)
        k, t2, c2, _ = graph.fit_arc(q, np.array([0.0, off]),
                                     np.array([30 * np.cos(ang), 30 * np.sin(ang) + off]))
        assert not c2 and k == 0.0


def _vertex_errors(t, g, px):
    """Distance (px) of every image vertex of three cells to the true vertex of the same
    three cells (labels; the medium is 0)."""
    net, lab = t.network, t.labels

    def cell_sets(edges, cells, nv):
        out = [set() for _ in range(nv)]
        for (a, b), (c1, c2) in zip(edges, cells, strict=True):
            out[a] |= {int(c1), int(c2)}
            out[b] |= {int(c1), int(c2)}
        return [frozenset(s) for s in out]

    truth = {k: net.vertices[i] for i, k in enumerate(
        cell_sets(net.edges, np.c_[lab[net.left], lab[net.right]], net.n_vertices))}
    err = []
    for i, k in enumerate(cell_sets(g.edges, g.edge_cells, g.n_vertices)):
        if len(k) == 3 and k in truth:
            x, y = truth[k]  # render_labels' pixel geometry, graph y = -row
            err.append(np.hypot(*(g.vertices[i] - [x * px - 0.5, (y - t.box[1]) * px + 0.5])))
    return np.array(err)


def test_arcs_move_curved_vertices_to_where_the_boundaries_meet():
    """On a curved colony at 50 px per cell, refinement's vertices are 0.3-0.4 px (median)
    from the truth; with arcs=True the vertices of curved junctions move to the meeting
    point of the circles fitted to their boundaries, at least 25 % closer, and the
    tensions are closer to the truth. On a straight colony nothing moves."""
    t = kt.known_colony(100, 0, curved=True)
    lab = kt.render_labels(t, 50)
    g0 = graph.extract(lab, free_edges=True)
    g1 = graph.extract(lab, free_edges=True, arcs=True)
    e0, e1 = np.median(_vertex_errors(t, g0, 50)), np.median(_vertex_errors(t, g1, 50))
    assert e0 > 0.3 and e1 < 0.75 * e0
    r0 = kt.score(t, forces.infer(g0, warn=False).tension, g0.edge_cells)["r"]
    r1 = kt.score(t, forces.infer(g1, warn=False).tension, g1.edge_cells)["r"]
    assert r1 > r0
    s = kt.known_colony(100, 0)
    ls = kt.render_labels(s, 25)
    gs0, gs1 = graph.extract(ls, free_edges=True), graph.extract(ls, free_edges=True, arcs=True)
    assert not gs1.curved.any()
    np.testing.assert_array_equal(gs0.vertices, gs1.vertices)


def test_one_prior_mean_per_group_recovers_a_stiffer_free_edge():
    """A curved colony whose free edge pulls 1.5 times harder than the interior: the single
    prior mean of infer pulls the two groups together (r < 0.95 on the exact geometry);
    infer_grouped's free-edge / interior prior means recover the tensions (r >= 0.97, and
    at least 0.15 more), and
    free_edge_groups marks exactly the junctions against the medium."""
    t = kt.known_colony(100, 0, boundary_tension=1.5, curved=True)
    net = t.network
    groups = forces.free_edge_groups(net)
    np.testing.assert_array_equal(groups == 1, (net.left == t.medium) | (net.right == t.medium))
    single = kt.score(t, forces.infer(net, warn=False).tension)["r"]
    grouped = kt.score(t, forces.infer_grouped(net, warn=False).tension)["r"]
    assert single < 0.95 and grouped >= 0.97 and grouped > single + 0.15
    # one group: the same result as infer
    same = forces.infer_grouped(net, np.zeros(net.n_edges, int), warn=False)
    np.testing.assert_allclose(same.tension, forces.infer(net, warn=False).tension)
    with pytest.raises(ValueError, match="prior_tension"):
        forces.infer_grouped(net, prior_tension=np.ones(net.n_edges))
    with pytest.raises(ValueError, match="one entry per junction"):
        forces.infer_grouped(net, np.zeros(3, int))


def test_free_edges_survive_the_largest_int32_label():
    """The medium takes the label after the largest one: with 2**31 - 1 in use it must not
    wrap to a negative id (the free junctions were then lost without a word)."""
    t = kt.known_colony(40, 0)
    lab = kt.render_labels(t, 20).astype(np.int64)
    ref = graph.extract(lab, free_edges=True)
    top = lab.max()
    lab[lab == top] = 2**31 - 1
    big = graph.extract(lab, free_edges=True)
    n_free = int((np.asarray(ref.edge_cells) == 0).any(axis=1).sum())
    assert n_free > 10
    assert int((np.asarray(big.edge_cells) == 0).any(axis=1).sum()) == n_free
    assert big.n_edges == ref.n_edges
