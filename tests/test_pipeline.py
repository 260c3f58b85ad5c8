"""The library pipeline: one movie from pixels (or an edge table) to a saved result bundle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile

from tests._helpers import voronoi_movie
from tissuestress import io
from tissuestress.io import edgefile
from tissuestress.io.edgefile import EdgeWriter
from tissuestress.junctions import graph
from tissuestress.stress import inference
from tissuestress.workflow import edgestore, pipeline

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


@pytest.fixture(scope="module")
def movie():
    return voronoi_movie(n_frames=6, shape=(160, 160), n_cells=70, shear=0.05, seed=0)


def test_run_equals_the_library_steps(movie):
    """The pipeline is exactly graph.edge_table followed by inference.infer (same numbers)."""
    opts = pipeline.Options(n_boot=20, seed=3)
    res = pipeline.run(movie, opts)
    table = graph.edge_table(movie)
    pd.testing.assert_frame_equal(res.table, table)
    direct = inference.infer(table, n_boot=20, seed=3)
    assert res.inference.l_star == direct.l_star and res.inference.r_max == direct.r_max
    np.testing.assert_array_equal(res.frames["c_star"], direct.frames["c_star"])
    # per-frame graph numbers beside the inference columns
    assert list(res.frames["n_cells"]) == [len(np.unique(f)) for f in movie]
    assert res.summary["l_star"] == direct.l_star
    assert res.summary["parameters"]["seed"] == 3


def test_on_frame_and_run_iter_see_every_frame_once(movie):
    seen = []
    pipeline.run(movie, pipeline.Options(n_boot=0), on_frame=lambda fr: seen.append(fr.frame))
    assert seen == list(range(len(movie)))
    gen = pipeline.run_iter(movie, pipeline.Options(n_boot=0))
    frames = []
    with pytest.raises(StopIteration) as stop:
        while True:
            frames.append(next(gen).frame)
    assert frames == seen and isinstance(stop.value.value, pipeline.MovieResult)


def test_iter_frames_subset_and_bad_index(movie):
    got = [fr.frame for fr in pipeline.iter_frames(movie, which=[4, 1])]
    assert got == [4, 1]
    with pytest.raises(ValueError, match="out of range"):
        list(pipeline.iter_frames(movie, which=[len(movie)]))


def test_save_load_round_trip(movie, tmp_path):
    """Everything saved comes back: tables equal, the inference rebuilt, R map included."""
    stress = pd.DataFrame({"frame": np.arange(len(movie)), "gamma": 0.05 * np.arange(len(movie)),
                           "sigma_xy": np.linspace(0, 1, len(movie)) ** 2})
    res = pipeline.run(movie, pipeline.Options(n_boot=10), stress=stress, name="m")
    files = res.save(tmp_path / "m")
    assert files[-1].name == "summary.json"  # written last: marks the folder as finished
    back = pipeline.MovieResult.load(tmp_path / "m")
    pd.testing.assert_frame_equal(back.table, res.table)
    a, b = res.inference, back.inference
    assert (b.l_star, b.omega_star, b.r_max) == (a.l_star, a.omega_star, a.r_max)
    np.testing.assert_array_equal(b.r_map, a.r_map)
    np.testing.assert_array_equal(b.cumulative, a.cumulative)
    np.testing.assert_allclose(b.c_star, a.c_star)
    np.testing.assert_allclose(b.stress["sigma_xy"].r_sigma_c, a.stress["sigma_xy"].r_sigma_c)
    assert b.stress["sigma_xy"].r_sigma_c_star == pytest.approx(a.stress["sigma_xy"].r_sigma_c_star)
    assert back.options == res.options
    assert b.p_value == a.p_value or (np.isnan(b.p_value) and np.isnan(a.p_value))
    if a.significance is not None:
        np.testing.assert_array_equal(b.significance.null, a.significance.null)
        assert b.significance.to_dict() == a.significance.to_dict()
        assert b.verdict == a.verdict
    assert "gamma" in back.frames.columns  # strain kept as the time axis of the plots
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert "params" not in summary and "options" not in summary  # one parameter record
    assert set(summary["outputs"]) == {p.name for p in files}


def test_load_refuses_unfinished(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(FileNotFoundError, match="summary.json"):
        pipeline.MovieResult.load(tmp_path / "x")


def test_edge_table_source_and_empty_frames(movie, tmp_path):
    """An edge table skips the graph; a blank frame is recorded with its reason."""
    table = graph.edge_table(movie)
    res = pipeline.run(table, pipeline.Options(n_boot=0))
    assert res.summary["input"] == "table"
    direct = inference.infer(table, n_boot=0, n_surrogates=0)  # the table used as is
    assert np.isfinite(res.inference.l_star) and res.inference.l_star == direct.l_star
    assert res.inference.r_max == pytest.approx(direct.r_max, abs=1e-12)
    gappy = movie.copy()
    gappy[2] = 0
    res = pipeline.run(gappy, pipeline.Options(n_boot=0))
    row = res.frames.set_index("frame").loc[2]
    assert not row["used"] and row["n_edges"] == 0 and "no" in row["message"]
    assert list(res.frames["frame"]) == list(range(len(movie)))


def test_bad_options_name_the_argument():
    for kw, word in [({"pixel_size": 0}, "pixel_size"), ({"pixel_size": float("nan")},
                     "pixel_size"), ({"delta_omega": 120}, "delta_omega"),
                     ({"n_boot": -1}, "n_boot"), ({"kind": "rgb"}, "kind")]:
        with pytest.raises(ValueError, match=word):
            pipeline.Options(**kw)


def test_not_an_edge_table_names_missing_columns(tmp_path):
    bad = pd.DataFrame({"frame": [0, 1], "len": [1.0, 2.0]})
    with pytest.raises(ValueError, match="missing column.*length.*angle"):
        pipeline.run(bad)


def test_read_stress_bom_quotes_gamma(tmp_path):
    p = tmp_path / "stress.csv"
    p.write_bytes(b'\xef\xbb\xbf"frame","gamma","sigma_xy","energy"\n0,0.0,1.5,3\n1,0.1,2.5,4\n')
    st = io.read_stress(p)
    assert list(st.columns) == ["frame", "gamma", "sigma_xy"]
    np.testing.assert_array_equal(st["sigma_xy"], [1.5, 2.5])
    p.write_text("frame,sigma_xy\n0,1\n0,2\n")
    with pytest.raises(ValueError, match="duplicate frames"):
        io.read_stress(p)
    p.write_text("frame,energy\n0,1\n")
    with pytest.raises(ValueError, match="no stress column"):
        io.read_stress(p)


@pytest.mark.skipif(not (SAMPLE / "movie.tif").is_file(), reason="sample_data absent")
def test_sample_movie_summary(tmp_path):
    """The README main job, through the library: the known-stress checks are in the summary."""
    res = pipeline.run(SAMPLE / "movie.tif", pipeline.Options(n_boot=20),
                       stress=SAMPLE / "stress.csv")
    assert set(res.summary["stress"]) == {"sigma_xy", "sigma_e_xy"}
    assert res.summary["stress"]["sigma_xy"]["r_sigma_c_star"] > 0.9
    assert res.summary["p_value"] < 0.01 and res.summary["verdict"].startswith("stress signal")
    assert res.frames["gamma"].iloc[-1] == pytest.approx(1.5)


# ----------------------------------------------------------------------------- one path


def _on_disk(table, tmp_path):
    writer = EdgeWriter(tmp_path)
    for _, part in table.groupby("frame", sort=True):
        writer.write(part)
    return writer.close()


def test_edge_stores_read_alike(movie, tmp_path, monkeypatch):
    """A table in memory and the same table in a Parquet file give the same chunks of whole
    frames, frames, columns, size and written file."""
    monkeypatch.setattr(edgefile, "ROW_GROUP_ROWS", 100)  # several chunks of a small movie
    table = graph.edge_table(movie)
    mem, disk = edgestore.as_edge_store(table), _on_disk(table, tmp_path)
    assert isinstance(mem, edgestore.MemoryEdges) and not mem.on_disk and disk.on_disk
    assert (mem.n_rows, mem.columns, mem.nbytes) == (disk.n_rows, disk.columns, disk.nbytes)
    cols = ["length", "cell_i"]
    chunks = {k: list(s.iter_chunks(cols)) for k, s in (("mem", mem), ("disk", disk))}
    for got in chunks.values():
        assert len(got) > 2
        frames = [set(c["frame"]) for c in got]  # every frame in exactly one chunk
        assert sum(map(len, frames)) == len(set().union(*frames)) == len(movie)
        pd.testing.assert_frame_equal(pd.concat(got).reset_index(drop=True),
                                      table[["frame", *cols]])
    pd.testing.assert_frame_equal(mem.read_frames([1, 4]).reset_index(drop=True),
                                  disk.read_frames([1, 4]))
    pd.testing.assert_frame_equal(mem.read(), disk.read())
    a, b = mem.place(tmp_path / "a.parquet"), disk.place(tmp_path / "b.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(a), pd.read_parquet(b))
    with pytest.raises(TypeError, match="DataFrame or an EdgeFile"):
        edgestore.as_edge_store(table.to_numpy())


def _same_result(a, b):
    pd.testing.assert_frame_equal(a.frames, b.frames)
    pd.testing.assert_frame_equal(a.table.reset_index(drop=True), b.table.reset_index(drop=True))
    drop = ("timings", "versions", "edge_table")
    assert ({k: v for k, v in a.summary.items() if k not in drop}
            == {k: v for k, v in b.summary.items() if k not in drop})


def test_every_input_takes_the_same_tail(movie, tmp_path):
    """A movie run whole, its graphs finished elsewhere (from_graphs, as farmed chunks are),
    and its edge table in memory or on disk give the same result: one tail for all."""
    path = tmp_path / "m.tif"
    tifffile.imwrite(path, movie)
    opts = pipeline.Options(n_boot=20, n_surrogates=49, map_window=2.0)
    whole = pipeline.run(path, opts)
    with io.open_movie(path) as m:
        table, records = pipeline.graph_movie(m, opts)
        info = m.info
    farmed = pipeline.from_graphs(table, records, opts, source=path, info=info)
    _same_result(whole, farmed)
    assert whole.t1 is not None and farmed.t1 is not None  # tracked in both
    pd.testing.assert_frame_equal(whole.t1, farmed.t1)
    in_memory = pipeline.run(table, opts, name="m")
    on_disk = pipeline.from_graphs(_on_disk(table, tmp_path), None, opts,
                                   source=table, name="m")
    assert on_disk.edge_file is not None and in_memory.edge_file is None
    _same_result(in_memory, on_disk)
    assert in_memory.summary["input"] == on_disk.summary["input"] == "table"
    np.testing.assert_array_equal(in_memory.frames["c_star"], whole.frames["c_star"])
    pd.testing.assert_frame_equal(in_memory.local.table, whole.local.table)
