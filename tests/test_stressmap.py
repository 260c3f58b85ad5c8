"""Tests of stressmap: windows, local C*, the local tension stress, per-cell values."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tissuestress import sim
from tissuestress.junctions import graph
from tissuestress.sim import wrap as wrap_positions
from tissuestress.stress import inference
from tissuestress.stress import stressmap as sm


@pytest.fixture(scope="module")
def tissue():
    # raw random centres: the identities below hold for any state, minimised or not
    return sim.random_state(100, seed=5)


def wrapped_edges(states, p0):
    """sim.edges with every edge moved (as a whole) so that its midpoint is in the box."""
    tab = sim.edges(states, p0=p0)
    st = states[0] if isinstance(states, list) else states
    mid = np.column_stack([(tab.x0 + tab.x1) / 2, (tab.y0 + tab.y1) / 2])
    d = wrap_positions(mid, st.box, st.gamma) - mid
    for a, b in (("x0", 0), ("x1", 0), ("y0", 1), ("y1", 1)):
        tab[a] = tab[a] + d[:, b]
    return tab


def synthetic(n_frames=4, per_side=40, seed=0, p_short=0.3, scale_left=1.0):
    """Edges on a fine grid of midpoints in [0, 40)^2; a fraction p_short is short."""
    rng = np.random.default_rng(seed)
    rows = []
    g = (np.arange(per_side) + 0.5) * 40.0 / per_side
    xx, yy = np.meshgrid(g, g)
    xx, yy = xx.ravel(), yy.ravel()
    for t in range(n_frames):
        short = rng.random(xx.size) < p_short
        L = np.where(short, 0.2, 1.5) * np.where(xx < 20, scale_left, 1.0)
        rows.append(pd.DataFrame({
            "frame": t, "cell_i": np.arange(xx.size), "cell_j": np.arange(xx.size) + 10**6,
            "x0": xx - L / 2, "x1": xx + L / 2, "y0": yy, "y1": yy, "length": L, "angle": 0.0,
            "interior": True}))
    return pd.concat(rows, ignore_index=True)


# ----------------------------------------------------------------------------- ground truth


@pytest.mark.parametrize("kappa", [0.0, 1.0])
def test_local_stress_of_the_whole_box_is_the_tension_stress(tissue, kappa):
    rng = np.random.default_rng(1)
    p0 = 3.75 + 0.1 * rng.standard_normal(tissue.n)  # per-cell p0
    st = tissue.sheared(0.05)
    tab = wrapped_edges(st, p0)
    L = st.box.lx
    win = sm.make_windows(None, 1.0, cell_size=L, bounds=(0, L, 0, L))
    assert win.n == 1
    got = sm.local_tension_stress(tab, win).iloc[0]
    ref = sim.tension_stress(st, p0, kappa_a=kappa)
    # the area (pressure) term of the tension stress is diagonal: xy is the edge sum alone
    assert got.sigma_xy == pytest.approx(ref[0, 1], rel=1e-10, abs=1e-13)
    if kappa == 0.0:  # the diagonal carries the pressure term only when kappa_A > 0
        assert got.sigma_xx == pytest.approx(ref[0, 0], rel=1e-10)
        assert got.sigma_yy == pytest.approx(ref[1, 1], rel=1e-10)
    # additive: 3 x 3 windows tile the box, area-weighted mean = the whole
    win3 = sm.make_windows(None, L / 3, cell_size=1.0, bounds=(0, L, 0, L))
    loc = sm.local_tension_stress(tab, win3)
    assert len(loc) == 9
    assert loc.sigma_xy.mean() == pytest.approx(got.sigma_xy, rel=1e-10)
    assert loc.n_edges.sum() == len(tab)


def test_local_stress_gaussian_normalisation():
    # a uniform field of identical edges at 45 degrees: stress density is the same everywhere,
    # so a Gaussian window well inside the field gives the square window's value
    tab = synthetic(n_frames=1, per_side=80)
    mx = (tab.x0 + tab.x1) / 2
    tab["x0"], tab["x1"] = mx - 0.25, mx + 0.25
    tab["y0"], tab["y1"] = tab.y0 - 0.25, tab.y0 + 0.25
    tab["tension"] = 2.0
    sq = sm.make_windows(None, 10, cell_size=1.0, bounds=(0, 40, 0, 40))
    ga = sm.make_windows(None, 10, kind="gaussian", cell_size=1.0, bounds=(0, 40, 0, 40))
    s_sq = sm.local_tension_stress(tab, sq).sigma_xy.to_numpy()
    s_ga = sm.local_tension_stress(tab, ga).sigma_xy.to_numpy()
    expect = 80 * 80 / 40**2 * 2.0 * 0.25 / np.hypot(0.5, 0.5)  # density x T dx dy / l
    assert s_sq == pytest.approx(np.full(16, expect), rel=1e-9)
    inner = np.array([5, 6, 9, 10])  # the four windows away from the field's edge
    assert s_ga[inner] == pytest.approx(np.full(4, expect), rel=0.02)


# ----------------------------------------------------------------------------- local C*


def test_one_window_is_the_movie_c_star(tissue):
    states = [tissue.sheared(g) for g in (0.0, 0.02, 0.04, 0.06)]
    movie = np.stack([sim.render(s, 16) for s in states])
    tab = graph.edge_table(movie)
    res = inference.infer(tab, n_boot=0, l_star=0.6)
    H, W = movie.shape[1:]
    bounds = (-0.5, W - 0.5, -(H - 0.5), 0.5)
    loc = sm.local_c_star(tab, 0.6, window=100.0, cell_size=W / 100.0, bounds=bounds,
                          min_edges=1, kind="square", normalise="frame")
    assert loc.windows.n == 1
    assert loc.table.c_star.to_numpy() == pytest.approx(res.c_star, abs=1e-12)
    assert (loc.table.n_edges.to_numpy() == res.frames.n_edges.to_numpy()).all()


def test_windows_partition_the_edges_and_average_to_c_star():
    tab = synthetic(n_frames=3)
    loc = sm.local_c_star(tab, 0.5, window=10, cell_size=1.0, bounds=(0, 40, 0, 40),
                          kind="square", normalise="frame")
    t = loc.table
    assert loc.windows.n == 16
    assert t.groupby("frame").n_edges.sum().tolist() == [1600] * 3
    glob = tab.assign(s=tab.length / tab.groupby("frame").length.transform("mean") <= 0.5)
    for f, sub in t.groupby("frame"):
        w = sub.n_edges / sub.n_edges.sum()
        assert (w * sub.c_star).sum() == pytest.approx(glob[glob.frame == f].s.mean())


def test_window_normalisation_removes_a_cell_size_gradient():
    # the left half's edges are all twice as long (bigger cells), same fraction short
    tab = synthetic(n_frames=2, per_side=60, p_short=0.3, scale_left=2.0)
    kw = dict(window=20, cell_size=1.0, bounds=(0, 40, 0, 40), min_edges=5)
    fr = sm.local_c_star(tab, 0.5, normalise="frame", **kw, kind="square").table
    wi = sm.local_c_star(tab, 0.5, normalise="window", **kw, kind="square").table
    left = fr.x < 20
    # frame mean is ~1.5x the right half's mean: left short edges (0.4) stay short, right
    # ones too, but the long left ones (3.0) never are: per window the same 30 % here ...
    assert wi[left].c_star.mean() == pytest.approx(wi[~left].c_star.mean(), abs=0.05)
    # ... while with l* = 0.2 the frame normalisation sees short edges only on the right
    fr2 = sm.local_c_star(tab, 0.2, normalise="frame", **kw, kind="square").table
    wi2 = sm.local_c_star(tab, 0.2, normalise="window", **kw, kind="square").table
    assert fr2[left].c_star.max() == 0.0 and fr2[~left].c_star.min() > 0.2
    assert abs(wi2[left].c_star.mean() - wi2[~left].c_star.mean()) < 0.05
    assert fr.c_star.notna().all()


def test_gaussian_effective_number_and_large_window_limit():
    tab = synthetic(n_frames=1, per_side=80)  # density 4 edges per unit area
    loc = sm.local_c_star(tab, 0.5, window=8, kind="gaussian", cell_size=1.0,
                          bounds=(0, 40, 0, 40), normalise="frame")
    inner = loc.table[(loc.table.x.between(12, 28)) & (loc.table.y.between(12, 28))]
    assert inner.n_edges.to_numpy() == pytest.approx(np.full(len(inner), 4 * 64.0), rel=0.03)
    # a Gaussian much larger than the field weighs every edge almost equally
    big = sm.local_c_star(tab, 0.5, window=400, kind="gaussian", cell_size=0.1,
                          bounds=(0, 40, 0, 40), normalise="frame")
    glob = (tab.length / tab.length.mean() <= 0.5).mean()
    assert big.table.c_star.iloc[0] == pytest.approx(glob, abs=2e-3)


def test_wilson_interval_covers_at_its_level():
    # short edges are iid with p = 0.3: C*_w is binomial, the 90 % intervals cover p ~90 %
    tab = synthetic(n_frames=20, per_side=40, p_short=0.3, seed=3)
    loc = sm.local_c_star(tab, 0.5, window=5, cell_size=1.0, bounds=(0, 40, 0, 40), ci=0.9,
                          kind="square", normalise="frame")
    t = loc.table
    assert (t.n_edges == 25).all()
    # l = L / frame mean; short edges (0.2) are <= 0.5 mean (mean ~1.1), long ones not
    cover = ((t.c_star_low <= 0.3) & (0.3 <= t.c_star_high)).mean()
    assert 0.86 <= cover <= 0.95  # 1280 window-frames; Wilson's coverage for n = 25


def test_wilson_width_against_an_edge_bootstrap(tissue):
    # window normalisation: compare with the within-group edge bootstrap of inference
    from tissuestress.junctions.edges import EdgeArrays

    states = [tissue.sheared(g) for g in (0.0, 0.05, 0.1)]
    tab = wrapped_edges(states, 3.8)
    L = tissue.box.lx
    loc = sm.local_c_star(tab, 0.6, window=L / 2, cell_size=1.0, bounds=(0, L, 0, L),
                          normalise="window", min_edges=1, kind="square")
    win = loc.windows
    mid = np.column_stack([(tab.x0 + tab.x1) / 2, (tab.y0 + tab.y1) / 2])
    g = tab.frame.to_numpy() * win.n + win.locate(mid[:, 0], mid[:, 1])
    order = np.argsort(g, kind="stable")
    grp, idx = np.unique(g[order], return_inverse=True)
    ln = tab.length.to_numpy()[order]
    n = np.bincount(idx)
    ea = EdgeArrays(frames=grp, index=idx, length=ln, angle=np.zeros_like(ln), n_edges=n,
                    mean_length=np.bincount(idx, ln) / n, row=order)
    boot = inference.bootstrap_c_star(ea, 0.6, n_boot=2000, seed=0)
    b_lo, b_hi = np.quantile(boot, [0.025, 0.975], axis=1)
    t = loc.table.sort_values(["frame", "window"])
    # re-normalising each resample by its own mean anti-correlates count and threshold, so the
    # bootstrap is narrower than the binomial: Wilson is conservative here, not over-confident
    ratio = np.median((t.c_star_high - t.c_star_low).to_numpy() / (b_hi - b_lo))
    assert 0.9 <= ratio <= 1.5


def test_min_edges_and_errors():
    tab = synthetic(n_frames=1, per_side=10)
    with pytest.warns(sm.StressMapWarning, match="fewer than 10"):
        loc = sm.local_c_star(tab, 0.5, window=4, cell_size=1.0, bounds=(0, 40, 0, 40),
                              kind="square", normalise="frame")
    assert loc.table.c_star.isna().all() and not loc.table.used.any()
    with pytest.raises(ValueError, match="does not fit"):
        sm.make_windows(tab, 50, cell_size=1.0)
    with pytest.raises(ValueError, match="kind"):
        sm.make_windows(tab, 5, kind="hex")
    with pytest.raises(ValueError, match="l_star must be finite"):
        sm.local_c_star(tab, float("nan"), kind="square", normalise="frame")
    with pytest.raises(ValueError, match="lacks column"):
        sm.local_c_star(tab.drop(columns="x0"), 0.5, kind="square", normalise="frame")
    with pytest.raises(ValueError, match="tension"):
        sm.local_tension_stress(tab, sm.make_windows(tab, 5, cell_size=1.0))


def test_windows_locate_and_grid_orientation():
    win = sm.Windows("square", 2.0, 0.0, 0.0, 3, 2)
    k = win.locate([0.0, 5.999, 6.0, -0.1, np.nan, 1.0], [0.0, 3.9, 1.0, 1.0, 1.0, 2.0])
    assert k.tolist() == [0, 5, -1, -1, -1, 3]
    tab = synthetic(n_frames=1, per_side=40)
    tab.loc[tab.y0 > 30, "length"] = 0.01  # short edges only at the top
    loc = sm.local_c_star(tab, 0.5, window=10, cell_size=1.0, bounds=(0, 40, 0, 40),
                          kind="square", normalise="frame")
    g = loc.grid(0)
    assert g.shape == (4, 4)
    assert (g[0] == 1.0).all() and (g[1:] < 1.0).all()  # row 0 is the top of the tissue


def test_estimate_cell_size(tissue):
    px = 16
    movie = sim.render(tissue, px)
    full = graph.edge_table(movie)
    # the periodic box cut open: the pieces of a cell on opposite sides share its label, so
    # without the half-count of border cells the estimate is exact up to the vertex extent
    assert sm.estimate_cell_size(full.drop(columns="border")) == pytest.approx(px, rel=0.02)
    from tissuestress.sim import imaging

    o, s = imaging.centred_window(movie.shape, px, 36)
    crop = graph.edge_table(imaging.crop(movie, o, s))
    assert sm.estimate_cell_size(crop) == pytest.approx(px, rel=0.12)
    # exact geometry: vertices stick out of the box by up to an edge (pass cell_size=1 there)
    assert sm.estimate_cell_size(wrapped_edges(tissue, 3.8)) == pytest.approx(1.0, rel=0.1)


def test_cell_values_and_image(tissue):
    movie = np.stack([sim.render(s, 16) for s in (tissue, tissue.sheared(0.05),
                                                  tissue.sheared(0.1))])
    tab = graph.edge_table(movie)
    loc = sm.local_c_star(tab, 0.6, window=4, min_edges=3, kind="square", normalise="frame")
    cells = sm.cell_values(tab, loc)
    assert set(cells.frame) == {0, 1, 2}
    assert cells.groupby("frame").cell.nunique().min() >= 0.9 * tissue.n
    look = loc.table.set_index(["frame", "window"]).c_star
    for r in cells.sample(20, random_state=0).itertuples():
        assert np.isclose(r.c_star, look[(r.frame, r.window)], equal_nan=True)
        d = np.hypot(*(loc.windows.centres() - [r.x, r.y]).T)
        assert r.window == np.argmin(d) or d[r.window] <= d.min() + 1e-9 or \
            not (loc.windows.x0 <= r.x <= loc.windows.x0 + loc.windows.nx * loc.windows.size)
    img = sm.cell_image(movie, cells)
    assert img.shape == movie.shape and img.dtype == np.float32
    one = cells[(cells.frame == 1)].iloc[0]
    vals = img[1][movie[1] == one.cell]
    assert np.allclose(vals, one.c_star, equal_nan=True)


def test_per_cell_p0_shear_truth_is_consistent():
    # the simulator takes one p0 per cell; a short shear of two stripes of different p0: the
    # recorded stress of every step equals tension_stress at the per-cell p0, and the local
    # stresses of a window tiling add up to it
    raw = sim.random_state(36, seed=2)
    p0 = np.where(raw.positions[:, 0] < 3.0, 3.7, 3.9)
    res = sim.shear(raw, sim.ShearConfig(p0=p0, gamma_max=0.01, dgamma=5e-3,
                                         record_positions=True))
    states = res.states()
    L = raw.box.lx
    win = sm.make_windows(None, L / 2, cell_size=1.0, bounds=(0, L, 0, L))
    for k, st in enumerate(states):
        ref = sim.tension_stress(st, p0)
        assert res.steps.sigma_xy.iloc[k] == pytest.approx(ref[0, 1], rel=1e-9, abs=1e-14)
        loc = sm.local_tension_stress(wrapped_edges(st, p0), win)
        assert loc.sigma_xy.mean() == pytest.approx(ref[0, 1], rel=1e-9, abs=1e-14)
    # and a uniform p0 gives a different stress: the per-cell values are really used
    assert not np.isclose(sim.tension_stress(states[-1], 3.8)[0, 1], res.steps.sigma_xy.iloc[-1])


# ----------------------------------------------------------------------------- pipeline


def test_pipeline_writes_and_reads_back_the_stress_map(tissue, tmp_path):
    from tissuestress.workflow import pipeline

    movie = np.stack([sim.render(tissue.sheared(g), 12) for g in (0.0, 0.03, 0.06, 0.09)])
    res = pipeline.run(movie, pipeline.Options(n_boot=0, map_window=4.0))
    loc = res.local
    assert loc is not None and loc.windows.kind == "gaussian"
    assert loc.windows.size_cells == pytest.approx(4.0)
    # the same map as calling local_c_star on the result's table at its l*
    again = sm.local_c_star(res.table, res.inference.l_star, window=4.0, kind="gaussian")
    pd.testing.assert_frame_equal(loc.table, again.table)
    written = {p.name for p in res.save(tmp_path)}
    assert {"stress_map.parquet", "stress_map.png"} <= written
    back = pipeline.MovieResult.load(tmp_path)
    assert back.local.windows == loc.windows
    np.testing.assert_allclose(back.local.grid(), loc.grid(), equal_nan=True)
    off = pipeline.run(movie, pipeline.Options(n_boot=0, map_window=0, figures=False))
    assert off.local is None and "stress_map" not in off.summary
    with pytest.raises(ValueError, match="map_kind"):
        pipeline.Options(map_kind="hex")
    with pytest.raises(ValueError, match="map_window"):
        pipeline.Options(map_window=-1)


def test_pipeline_without_room_for_a_window_warns_and_goes_on(tissue):
    from tissuestress.workflow import pipeline

    movie = np.stack([sim.render(tissue.sheared(g), 12) for g in (0.0, 0.03, 0.06)])
    res = pipeline.run(movie, pipeline.Options(n_boot=0, map_window=50.0, figures=False))
    assert res.local is None and np.isfinite(res.inference.l_star)
    assert any("no stress map" in w and "does not fit" in w for w in res.warnings)


@pytest.mark.parametrize("size", [0.3, 1.0, 2.5, 3.0])
def test_gaussian_window_pairs_match_every_centre_by_distance(size):
    """The grid search finds exactly the (edge, window) pairs within CUTOFF * s of a brute
    force over all centres: midpoints on window borders and centres, beyond the grid on every
    side, far outside, at a distance of exactly the cutoff, NaN, and window sizes that make
    the cutoff radius 0.3 to 3.4 windows."""
    win = sm.make_windows(None, size, kind="gaussian", cell_size=1.0, bounds=(-1, 9, 2, 8))
    rng = np.random.default_rng(3)
    pts = [rng.uniform(-4, 13, (400, 2)) * [1, 0.8] + [0, 1],
           np.array([[win.x0, win.y0], [win.x0 + win.size, win.y0 + 0.5 * win.size],
                     [win.x0 + 0.5 * win.size, win.y0 + 0.5 * win.size],  # a centre
                     [win.x0 + 0.5 * win.size + sm.CUTOFF * win.sigma,      # exactly at
                      win.y0 + 0.5 * win.size],                             # the cutoff
                     [1e6, 0.0], [np.nan, 3.0], [3.0, np.inf]])]
    mid = np.concatenate(pts)
    e, k, w = sm.window_pairs(win, mid)
    cen = win.centres()
    d2 = ((mid[:, None, :] - cen[None, :, :]) ** 2).sum(axis=2)
    with np.errstate(invalid="ignore"):
        want = np.argwhere(d2 <= (sm.CUTOFF * win.sigma) ** 2)
    got = np.column_stack([e, k])
    got = got[np.lexsort((got[:, 1], got[:, 0]))]
    np.testing.assert_array_equal(got, want)  # argwhere: sorted by edge, then window
    order = np.lexsort((k, e))
    np.testing.assert_allclose(w[order], np.exp(-0.5 * d2[want[:, 0], want[:, 1]]
                                                / win.sigma ** 2), rtol=1e-12)
    assert np.all(np.diff(e) >= 0)  # grouped by edge
