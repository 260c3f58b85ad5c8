"""Force inference in the pipeline (Options.forces / --forces) and on rendered frames."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
import tifffile

from tissuestress import cli, sim
from tissuestress.junctions import graph
from tissuestress.sim import known_tension
from tissuestress.stress import forces
from tissuestress.workflow import frameforces, pipeline


@pytest.fixture(scope="module")
def movie():
    st = sim.random_state(36, seed=21, p0=3.75)
    return np.stack([sim.render(st.sheared(0.02 * k), px_per_cell=16) for k in range(4)])


def test_pipeline_forces_columns_match_forces_infer(movie, tmp_path):
    opts = pipeline.Options(forces=True, n_boot=0, pixel_size=0.5)
    res = pipeline.run(movie, opts, name="m")
    t = res.table
    assert "tension" in t.columns
    prev = None
    starts = [0]  # a tracked movie: one chain, never cut
    assert res.frames["fi_chain_start"].tolist() == [True, False, False, False]
    for f in range(len(movie)):
        g = graph.extract(movie[f])
        # a tracked movie: the previous frame's tensions are the prior, its mu the start
        pt = None if prev is None else forces.carry_tensions(prev[0].edge_cells,
                                                             prev[1].tension, g.edge_cells)
        fr = forces.infer(g, warn=False, prior_tension=pt,
                          start_mu=None if prev is None else prev[1].mu)
        prev = (g, fr)
        np.testing.assert_allclose(t.loc[t["frame"] == f, "tension"].to_numpy(), fr.tension)
        row = res.frames.set_index("frame").loc[f]
        # pixel size 0.5: stress in mean tension per unit length = per-pixel value / 0.5
        assert row["sigma_fi_xy"] == pytest.approx(fr.sigma_xy / 0.5, rel=1e-12)
        assert row["sigma_fi_xx"] == pytest.approx(fr.sigma_xx / 0.5, rel=1e-12)
        assert row["fi_mu"] == pytest.approx(fr.mu)
    assert res.summary["forces"]["frames_inferred"] == len(movie)
    assert res.summary["forces"]["fresh_start_frames"] == starts
    c = res.summary["forces"]["r_sigma_fi_xy_c_star"]
    # 4 frames: r and its interval, but too short for the trend-robust test (no p)
    assert c["n_frames"] == len(movie) and c["r"] is not None and c["p_value"] is None
    assert "first differences" in c["test"]
    files = [p.name for p in res.save(tmp_path / "out")]
    assert "sigma_fi.png" in files and "tension_map.png" in files
    back = pipeline.MovieResult.load(tmp_path / "out")
    np.testing.assert_allclose(back.frames["sigma_fi_xy"], res.frames["sigma_fi_xy"])
    np.testing.assert_allclose(back.table["tension"], t["tension"])


def test_pipeline_without_forces_has_no_force_columns(movie):
    res = pipeline.run(movie[:3], pipeline.Options(n_boot=0, figures=False))
    assert "tension" not in res.table.columns
    assert "sigma_fi_xy" not in res.frames.columns and "forces" not in res.summary


def test_cli_forces_flag(movie, tmp_path):
    src = tmp_path / "movie.tif"
    tifffile.imwrite(src, movie)
    out = tmp_path / "rep"
    code = cli.main(["infer", str(src), "-o", str(out), "--forces", "--n-boot", "0",
                     "--no-figures", "--quiet"])
    assert code == 0
    frames = pd.read_csv(next(out.rglob("frames.csv")))
    assert {"sigma_fi_xx", "sigma_fi_yy", "sigma_fi_xy"} <= set(frames.columns)
    assert np.isfinite(frames["sigma_fi_xy"]).all()


def test_rendered_frame_border_cells_and_tension_recovery():
    """On a rendered frame, vertices on the image border have no balance: junctions ending
    there are still inferred from their inner end, junctions between two border vertices are
    not, cells cut by the border stay out of the stress; and the image tensions follow the
    exact-geometry force inference of the same state (both are the Maxwell-Cremona self-
    stress of the Voronoi tessellation, up to pixel noise)."""
    st = sim.random_state(64, seed=5, p0=3.75)
    g = graph.extract(sim.render(st, px_per_cell=24))
    fr = forces.infer(g, warn=False)
    vb = g.vertex_border
    both = vb[g.edges[:, 0]] & vb[g.edges[:, 1]]
    one = vb[g.edges[:, 0]] ^ vb[g.edges[:, 1]]
    assert np.isnan(fr.tension[both]).all()
    assert one.any() and np.isfinite(fr.tension[one]).mean() > 0.9
    border_cells = np.unique(g.edge_cells[g.border])
    idx = np.searchsorted(fr.cell_ids, border_cells)
    assert np.isnan(fr.cell_stress[idx]).all()
    assert fr.stress_area < 64 * (24 ** 2)
    ex = forces.infer(sim.force_network(st), warn=False)
    net = sim.force_network(st)
    key = {tuple(sorted((int(a), int(b)))): t
           for a, b, t in zip(net.left, net.right, ex.tension, strict=True)}
    pairs = g.edge_cells - 1
    te = np.array([key.get((int(a), int(b)), np.nan) for a, b in pairs])
    ok = np.isfinite(te) & np.isfinite(fr.tension) & g.interior
    assert ok.sum() > 50
    assert np.corrcoef(te[ok], fr.tension[ok])[0, 1] > 0.5


def test_graph_end_tangents_of_a_circular_arc():
    """A junction drawn as a circular arc (sagitta 7 px): the graph calls it curved and its
    end directions follow the circle's tangent at the vertices (13.9 degrees off the chord)
    within 3 degrees."""
    h = w = 200
    rr, cc = np.mgrid[0:h, 0:w]
    cx, cy, rad = -150.0, 100.0, 250.0
    arc_col = cx + np.sqrt(rad ** 2 - (rr - cy) ** 2)
    lab = np.where(cc < arc_col, 1, 2).astype(np.int32)
    lab[rr < 40] = 3
    lab[rr >= 160] = 4
    g = graph.extract(lab)
    k = [i for i, c in enumerate(g.edge_cells.tolist()) if c == [1, 2]]
    assert len(k) == 1
    k = k[0]
    assert g.curved[k]
    for end in (0, 1):
        v = g.vertices[g.edges[k, end]]
        row = -v[1]
        s = np.sqrt(rad ** 2 - (row - cy) ** 2)
        # tangent of the circle in (x, y) = (col, -row), pointing into the junction
        into = 1.0 if row < cy else -1.0
        t = np.array([-(row - cy) / s, -1.0]) * into
        t /= np.linalg.norm(t)
        got = g.end_tangents[k, end]
        assert np.degrees(np.arccos(np.clip(got @ t, -1, 1))) < 3.0
        chord = g.vertices[g.edges[k, 1 - end]] - v
        chord /= np.linalg.norm(chord)
        assert np.degrees(np.arccos(np.clip(chord @ t, -1, 1))) > 10.0


def test_forsys_exp1_agreement(real_data):
    """ForSys 1.1.6's 30 inferred tensions of exp_1 (matched by end-vertex position, see
    scripts/forsys_exp1_positions.py): every one is found within 6 px, and the tensions
    correlate (measured r = 0.60; 0.34 with chords only, so the end tangents matter)."""
    import json
    from dataclasses import replace
    from pathlib import Path

    from scipy.optimize import linear_sum_assignment

    from tissuestress import io

    root = Path(__file__).resolve().parents[1]
    pos = json.loads((root / "benchmarks" / "results" / "forsys_exp1_positions.json")
                     .read_text())["edges"]
    ref = pd.read_csv(real_data / "forsys_in_vivo" / "exp_1.csv")["stress"].to_numpy()
    g = graph.extract(io.read_frames(real_data / "forsys_in_vivo" / "exp_1.tif")[0])
    a = np.array([[e["x0"], -e["y0"]] for e in pos])
    b = np.array([[e["x1"], -e["y1"]] for e in pos])
    v0, v1 = g.vertices[g.edges[:, 0]], g.vertices[g.edges[:, 1]]

    def dist(p, q):
        return np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2)

    cost = np.minimum(dist(a, v0) + dist(b, v1), dist(a, v1) + dist(b, v0))
    rows, cols = linear_sum_assignment(cost)
    assert cost[rows, cols].max() < 12.0  # both ends within 6 px on average
    idx = cols[np.argsort(rows)]
    r_tan = np.corrcoef(forces.infer(g, warn=False).tension[idx], ref)[0, 1]
    chords = replace(g, end_tangents=None, curved=None)
    r_chord = np.corrcoef(forces.infer(chords, warn=False).tension[idx], ref)[0, 1]
    assert r_tan > 0.45 and r_tan > r_chord


def test_pipeline_carries_tensions_over_a_tracked_movie():
    """In the pipeline with forces on, each frame's prior is the previous frame's tensions: on
    a tracked known-tension movie (drifting tensions, 25 px per cell) the worst frame after
    the first beats the worst single-frame result, frame 0 equals the single-frame result,
    and the threaded pipeline gives the same tensions."""
    series = known_tension.known_series(6, 0, 6, drift=0.03)
    movie = np.stack([known_tension.render_labels(t, 25) for t in series])
    opts = pipeline.Options(forces=True)
    frs = list(pipeline.iter_frames(movie, opts))
    single = [pipeline.process_frame(fr.frame, fr.graph, opts).forces for fr in frs]
    r_pipe = [known_tension.score(t, fr.forces.tension, fr.graph.edge_cells)["r"]
              for t, fr in zip(series, frs, strict=True)]
    r_single = [known_tension.score(t, f.tension, fr.graph.edge_cells)["r"]
                for t, f, fr in zip(series, single, frs, strict=True)]
    np.testing.assert_allclose(frs[0].forces.tension, single[0].tension)
    assert [fr.record["fi_chain_start"] for fr in frs] == [True] + [False] * 5  # never cut
    assert min(r_pipe[1:]) > min(r_single[1:])
    threaded = list(pipeline.iter_frames(movie, replace(opts, threads=2)))
    for a, b in zip(frs, threaded, strict=True):
        np.testing.assert_allclose(a.forces.tension, b.forces.tension, rtol=1e-9)


def test_forces_are_the_same_in_memory_on_disk_and_serial(movie, monkeypatch):
    """The run infers the forces in second processes while it goes on and fills the tension
    column in afterwards: in memory, with the edge rows kept on disk (the file written anew
    with the column), and serially (no fork) the tensions and force columns are the same, and
    equal those of ``iter_frames`` (which yields each frame with its forces)."""
    opts = pipeline.Options(forces=True, n_boot=0, figures=False, track=False)
    mem = pipeline.run(movie, opts, name="m")
    disk = pipeline.run(movie, replace(opts, max_table_mb=0), name="m")
    assert disk.edge_file is not None and mem.edge_file is None
    monkeypatch.setenv("TISSUESTRESS_FORK", "0")
    serial = pipeline.run(movie, opts, name="m")
    frs = list(pipeline.iter_frames(movie, opts))
    want = np.concatenate([fr.forces.tension for fr in frs])
    cols = list(pipeline.FORCE_COLUMNS)
    for res in (mem, disk, serial):
        np.testing.assert_array_equal(res.table["tension"].to_numpy(), want)
        pd.testing.assert_frame_equal(res.frames[cols], mem.frames[cols])
        assert np.isfinite(res.frames["sigma_fi_xy"]).all()
    np.testing.assert_array_equal(mem.frames["fi_mu"], [fr.forces.mu for fr in frs])


def test_an_untracked_movie_is_cut_in_two_chains(monkeypatch):
    """With the ids scrambled in every frame no tension can be carried: the chain is cut at
    frame ceil(0.6 T), which starts afresh (its single-frame result), and every other frame
    is warm-started from the mu of the frame before it (the run's tensions equal those
    recomputed here by hand); summary.json and frames.csv say where the chains start; and
    with at most one answer outstanding (the graphs wait for the chains) the tables are the
    same."""
    st = sim.random_state(36, seed=4, p0=3.75)
    rng = np.random.default_rng(2)
    frames = []
    for k in range(5):
        f = sim.render(st.sheared(0.02 * k), px_per_cell=16)
        lut = np.r_[0, rng.permutation(np.arange(1, f.max() + 1)) + 100]
        frames.append(lut[f])
    movie = np.stack(frames)
    cut = frameforces.split_frame(len(movie))
    assert cut == 3
    opts = pipeline.Options(forces=True, n_boot=0, figures=False, track=False)
    res = pipeline.run(movie, opts, name="m")
    prev = None
    for f in range(len(movie)):
        g = graph.extract(movie[f])
        if f == cut:
            prev = None
        fr = forces.infer(g, warn=False, start_mu=None if prev is None else prev.mu)
        assert (prev is None) == bool(res.frames["fi_chain_start"].iloc[f])
        prev = fr
        np.testing.assert_allclose(res.table.loc[res.table["frame"] == f, "tension"], fr.tension)
    assert res.summary["forces"]["fresh_start_frames"] == [0, cut]
    job = frameforces.ForceJob(len(movie))
    for f in movie:
        job.put(graph.extract(f))
    job.results()
    assert job.starts == [0, cut]
    monkeypatch.setattr(frameforces, "FORCES_AHEAD", 1)
    slow = pipeline.run(movie, opts, name="m")
    pd.testing.assert_frame_equal(slow.table, res.table)
    pd.testing.assert_frame_equal(slow.frames, res.frames)


def test_a_frame_after_an_empty_one_is_marked_as_starting_afresh(movie):
    """A frame whose previous frame has no junctions takes nothing from it (uniform prior,
    full search): fi_chain_start marks it, as it marks frame 0, and not the empty frame;
    the run's tables equal those of iter_frames, frame by frame."""
    m = movie.copy()
    m[1] = 0
    opts = pipeline.Options(forces=True, n_boot=0, figures=False, track=False)
    res = pipeline.run(m, opts, name="m")
    assert res.frames["fi_chain_start"].tolist() == [True, False, True, False]
    assert res.summary["forces"]["fresh_start_frames"] == [0, 2]
    assert res.frames["fi_message"].iloc[1] == "no junctions"
    frs = list(pipeline.iter_frames(m, opts))
    want = pd.DataFrame([fr.record for fr in frs])[list(pipeline.FORCE_COLUMNS)]
    pd.testing.assert_frame_equal(res.frames[list(pipeline.FORCE_COLUMNS)].reset_index(
        drop=True), want)


def test_no_posterior_sd_where_abic_is_lowest_at_the_upper_end():
    """A tracked movie sheared in small steps: the previous frame's tensions explain the next
    frame so well that ABIC is lowest at the upper end of the mu range in some frames. There
    the posterior s.d. would be as narrow as the range's end makes it (tens of times below
    the neighbouring frames'), so none is given (NaN), and the message says why and names
    the prior mean (the previous frame's tensions, not uniform ones)."""
    st = sim.random_state(36, seed=21, p0=3.75)
    movie = np.stack([sim.render(st.sheared(0.002 * k), px_per_cell=16) for k in range(5)])
    step = frameforces.ForcesInOrder()
    edges = []
    for k in range(5):
        fr = step(graph.extract(movie[k]))
        edges.append(fr.abic_edge)
        msg = " ".join(fr.warnings)
        if fr.abic_edge == "upper":
            assert np.isnan(fr.stress_std).all() and fr.mu == pytest.approx(forces.MU_RANGE[1])
            assert "no posterior s.d." in msg and "previous frame" in msg
            assert np.isfinite(fr.stress[0, 1]) and np.isfinite(fr.tension).sum() > 50
        else:
            assert np.isfinite(fr.stress_std[0, 1]) and fr.stress_std[0, 1] > 0
            assert "upper end" not in msg
    assert "upper" in edges and "" in edges  # both kinds of frame were met
    # the pipeline: one column per frame, the frames listed in the summary, one warning
    res = pipeline.run(movie, pipeline.Options(forces=True, n_boot=0, figures=False))
    assert res.frames["fi_abic_edge"].tolist() == edges
    upper = [k for k, e in enumerate(edges) if e == "upper"]
    assert res.summary["forces"]["upper_end_frames"] == upper
    assert res.summary["forces"]["lower_end_frames"] == []
    assert np.isnan(res.frames["sigma_fi_xy_std"].to_numpy()[upper]).all()
    (w,) = [m for m in res.warnings if "mu at the upper end" in m]
    assert w.startswith(f"force inference: no sigma_fi_xy_std in {len(upper)} of 5 frames")


def test_cli_prints_a_forces_line_from_the_summary(movie, tmp_path, capsys):
    """`infer --forces` prints, under the movie's row, the frames inferred, the median mu and
    R(σ_FI,xy, C*) as summary.json has them: on 4 frames R, too short for its test; on one
    frame no R."""
    for n, name in ((4, "four"), (1, "one")):
        src = tmp_path / f"{name}.tif"
        tifffile.imwrite(src, movie[:n])
        code = cli.main(["infer", str(src), "-o", str(tmp_path / name), "--forces",
                         "--n-boot", "0", "--no-figures"])
        assert code == 0
        text = capsys.readouterr().out
        f = json.loads(next((tmp_path / name).rglob("summary.json")).read_text())["forces"]
        (line,) = [ln.strip() for ln in text.splitlines() if "frame(s) inferred" in ln]
        assert line.startswith(f"forces: {n} frame(s) inferred, median mu = "
                               f"{f['median_mu']:.3g}")
        r = f["r_sigma_fi_xy_c_star"]["r"]
        if n == 4:
            assert f"R(σ_FI,xy, C*) = {r:.2f}" in line and "(too short to test)" in line
        else:
            assert r is None and "R(σ_FI,xy, C*) = — (too few frames" in line


def test_forces_on_an_edge_table_are_skipped_with_a_warning(movie, tmp_path):
    """An edge table has no junction graph to infer forces on: --forces is skipped with a
    warning that says so, and the rest of the result is the one without --forces."""
    table = pipeline.run(movie, pipeline.Options(n_boot=0, figures=False)).table
    res = pipeline.run(table, pipeline.Options(forces=True, n_boot=0, figures=False))
    assert "forces" not in res.summary and "sigma_fi_xy" not in res.frames.columns
    assert any("force inference skipped: an edge table" in w for w in res.warnings)
    plain = pipeline.run(table, pipeline.Options(n_boot=0, figures=False))
    assert res.summary["l_star"] == plain.summary["l_star"]
    # from_graphs with no records (an edge table computed elsewhere) takes the same path
    fg = pipeline.from_graphs(table, None, pipeline.Options(forces=True, n_boot=0,
                                                            figures=False))
    assert "forces" not in fg.summary and pipeline.FORCES_ON_TABLE in fg.warnings
    src = tmp_path / "edges.parquet"
    table.to_parquet(src)
    assert cli.main(["infer", str(src), "-o", str(tmp_path / "o"), "--forces", "--n-boot", "0",
                     "--no-figures", "--quiet"]) == 0
