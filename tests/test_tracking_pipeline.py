"""Tracking inside the pipeline (t1.parquet, frames.csv columns, figure), the simulator check
(recall of T1s on scrambled renders of the bundled sample movie) and real movies."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests._tracking_movies import render, scramble, t1_movie
from tissuestress import sim
from tissuestress.junctions import tracking
from tissuestress.workflow import pipeline


def _t1_label_movie():
    frames, cells = t1_movie(n_frames=9, flip_at=(3, 6))
    movie = np.stack([render(p) for p in frames])
    scr, truth = scramble(movie, seed=21)
    return scr, truth, cells


def test_pipeline_writes_t1_and_counts(tmp_path):
    scr, truth, (i, j, k, l) = _t1_label_movie()
    res = pipeline.run(scr, pipeline.Options(n_boot=0, pixel_size=0.5))
    assert res.t1 is not None and len(res.t1) == 1
    assert res.frames["n_t1"].sum() == 1
    t = int(res.t1["frame"].iloc[0])
    assert res.frames.loc[res.frames["frame"] == t, "n_t1"].item() == 1
    # sites in the edge-table units (pixels x pixel_size)
    tab = res.table[res.table["frame"] == t]
    assert tab["x0"].min() <= res.t1["x"].iloc[0] <= tab["x0"].max()
    assert res.summary["tracking"]["n_t1"] == 1
    # a quiet movie: no frame loses its link confidence, no T1 is uncertain
    assert res.summary["tracking"]["n_t1_uncertain"] == 0
    assert res.summary["tracking"]["frames_uncertain"] == 0
    assert not res.t1["uncertain"].any() and "compound" in res.t1.columns
    files = {p.name for p in res.save(tmp_path)}
    assert {"t1.parquet", "divisions.parquet", "t1.png"} <= files
    back = pipeline.MovieResult.load(tmp_path)
    pd.testing.assert_frame_equal(back.t1, res.t1)
    assert "n_t1" in back.frames.columns
    off = pipeline.run(scr, pipeline.Options(n_boot=0, track=False))
    assert off.t1 is None and "n_t1" not in off.frames.columns


def test_pipeline_gap_in_file_numbers(tmp_path):
    import tifffile

    scr, _, _ = _t1_label_movie()
    for t in range(len(scr)):
        if t != 2:
            tifffile.imwrite(tmp_path / f"frame_{t:03d}.tif", scr[t].astype(np.uint16))
    res = pipeline.run(tmp_path, pipeline.Options(n_boot=0, figures=False))
    assert res.summary["tracking"]["gaps"] == [0, 1, 3, 4, 5, 6, 7, 8]
    assert len(res.t1) == 1
    assert res.t1["frame"].iloc[0] < len(scr) - 1  # a movie index, as in frames.csv


def test_napari_t1_points_layer_coordinates():
    from napari_tissuestress import core as _core

    t1 = pd.DataFrame({"frame": [3, 5], "x": [10.0, 4.0], "y": [-6.0, -2.0]})
    data, kw, kind = _core.t1_points_layer(t1, "T1", pixel_size=2.0)
    assert kind == "points"
    np.testing.assert_allclose(data, [[3, 3, 5], [5, 1, 2]])
    assert len(kw["features"]) == 2


def test_t1_sites_in_the_stress_widget(make_napari_viewer_proxy, qtbot, monkeypatch):
    pytest.importorskip("napari")
    pytest.importorskip("pytestqt")
    from napari_tissuestress import widgets as _widgets
    from napari_tissuestress.widgets import StressWidget

    monkeypatch.setattr(_widgets, "show_error", lambda m: None)
    monkeypatch.setattr(_widgets, "show_warning", lambda m: None)
    scr, _, _ = _t1_label_movie()
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(scr, name="cells")
    widget = StressWidget(viewer)
    viewer.window.add_dock_widget(widget)
    widget.reset_choices()
    widget.n_boot.value = 0
    worker = widget.run()
    with qtbot.waitSignal(worker.finished, timeout=60_000):
        pass
    layer = viewer.layers["cells T1 sites"]
    assert layer.data.shape == (1, 3)
    assert "T1" in widget.status.text()


# ----------------------------------------------------------------------------- simulator


def test_sample_movie_t1_recall_with_scrambled_ids():
    """The bundled sample (121 cells, 76 frames of quasi-static shear): with label ids
    scrambled in every frame (and periodic pieces split into separate cells), the T1s found
    match the simulator's neighbour exchanges outside system-spanning avalanches."""
    from pathlib import Path

    from skimage.measure import label

    from tissuestress import io

    root = Path(__file__).resolve().parents[1] / "sample_data"
    movie = io.read_frames(root / "movie.tif")
    pos = pd.read_csv(root / "positions.csv")
    st = pd.read_csv(root / "stress.csv")
    states = [sim.State(g[["x", "y"]].to_numpy(), (11.0, 11.0), gm)
              for (_, g), gm in zip(pos.groupby("frame"), st["gamma"], strict=True)]
    truth_t1 = sim.simulated_t1(states, 20)
    rng = np.random.default_rng(0)
    scr = np.zeros(movie.shape, np.int32)
    true_of = []
    for t, f in enumerate(movie):
        cc = label(f, background=0, connectivity=1)
        perm = rng.permutation(cc.max()) + 1
        scr[t] = np.r_[0, perm][cc]
        tm = np.zeros(cc.max() + 1, np.int64)
        tm[cc.ravel()] = f.ravel()
        inv = np.zeros(cc.max() + 1, np.int64)
        inv[perm] = tm[1:]
        true_of.append(inv)
    tr = tracking.track(scr)
    det = tracking.t1_events(tr)
    tk = tr.tracks
    key = {(int(fr), int(i)): int(true_of[x][lab]) for fr, i, x, lab in
           zip(tk["frame"], tk["id"], tk["index"], tk["label"], strict=True)}
    for c in ("lost_i", "lost_j", "gained_i", "gained_j"):
        det[c] = [key[(int(f), int(v))] for f, v in zip(det["frame_before"], det[c],
                                                        strict=True)]
    big = set(st.loc[st["n_t1_since_prev"] > 10, "frame"])

    def quiet_inside(df):
        inside = (df["x"] > 20) & (df["x"] < 200) & (-df["y"] > 20) & (-df["y"] < 200)
        return df[inside & ~df["frame"].isin(big)]

    r = tracking.match_t1(quiet_inside(det), quiet_inside(truth_t1), tolerance=2)
    # about 15 quiet exchanges in view: the thresholds are the binomial lower bounds for
    # the rates measured at 20 px per cell on independent seeds (docs/tracking.md: recall
    # 0.95, precision 0.99 on 101 T1s), not the values seen here
    assert r["n_true"] >= 10
    assert r["recall"] >= 0.75
    assert r["precision"] >= 0.8


# ----------------------------------------------------------------------------- real movies


def test_real_wt3_lineage_bookkeeping(real_data):
    """On the first 20 frames of the real WT3 movie: every frame's cells are the previous
    frame's minus those that ended plus those that started, divisions are found (the tissue
    grows by division) and each division's daughters are new tracks of the mother."""
    from tissuestress import io

    movie = io.read_frames(real_data / "ishihara_wt3" / "skeleton_wt3.tif")[:20]
    tr = tracking.track(movie)
    tk, lin = tr.tracks, tr.lineage
    per = tk.groupby("index")["id"].apply(set)
    for t in range(1, 20):
        ended = per[t - 1] - per[t]
        started = per[t] - per[t - 1]
        assert len(per[t]) == len(per[t - 1]) - len(ended) + len(started)
        born = set(lin.loc[lin["first_frame"] == t, "id"])
        gap_back = set(tk.loc[(tk["index"] == t) & (tk["link"] == "gap"), "id"])
        assert started == born | gap_back
    assert (tk.groupby(["index", "id"]).size() == 1).all()  # one region per id and frame
    div = tracking.divisions(tr)
    assert len(div) >= 20
    for d in div.itertuples():
        kids = lin.set_index("id").loc[[d.daughter_1, d.daughter_2]]
        assert (kids["parent"] == d.mother).all() and (kids["first_frame"] == d.frame).all()
    assert lin.set_index("id").loc[div["mother"], "fate"].eq("divided").all()
    # labels: each track id is one region in each frame
    assert set(np.unique(tr.labels[5])) - {0} == per[5]
