"""The pipeline on lazy movies: units from the file, overrides, frame ranges, threads, CLI."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import tifffile

from tests._helpers import render_voronoi
from tissuestress import io
from tissuestress.workflow import pipeline, result


@pytest.fixture(scope="module")
def movie_frames():
    """12 frames of a 150-cell Voronoi tessellation, sheared a little more each frame."""
    base = render_voronoi(150, 14, seed=11)
    frames = []
    for k in range(12):
        pts = base.points.copy()
        pts[:, 0] += 0.02 * k * (pts[:, 1] - pts[:, 1].mean())
        frames.append(render_voronoi(150, 14, seed=11, points=pts).labels)
    return np.stack(frames).astype(np.uint16)


@pytest.fixture
def imagej_movie(tmp_path, movie_frames):
    p = tmp_path / "movie.tif"
    tifffile.imwrite(p, movie_frames, imagej=True, resolution=(4.0, 4.0),
                     metadata={"axes": "TYX", "unit": "um", "finterval": 2.0, "tunit": "min"})
    return p


OPTS = {"n_boot": 0, "figures": False, "min_edges": 5}


def test_units_from_the_file_reach_tables_and_summary(imagej_movie, tmp_path):
    res = pipeline.run(imagej_movie, pipeline.Options(**OPTS))
    u = res.summary["units"]
    assert u["pixel_size"] == pytest.approx(0.25) and u["length_unit"] == "µm"
    assert u["frame_interval"] == 120.0 and u["time_unit"] == "s"
    assert "ImageJ" in u["pixel_size_from"]
    assert res.summary["length_unit"] == "µm" and res.summary["read"]["format"] == "imagej-tiff"
    np.testing.assert_allclose(res.frames["time_s"], 120.0 * res.frames["frame"])
    # the same movie without units: lengths in pixels, 4 x longer; l* (normalised) unchanged
    raw = tmp_path / "raw.npy"
    np.save(raw, tifffile.imread(imagej_movie))
    res_px = pipeline.run(raw, pipeline.Options(**OPTS))
    assert res_px.summary["units"]["length_unit"] == "pixel"
    assert "time_s" not in res_px.frames.columns
    np.testing.assert_allclose(res.table["length"].to_numpy() * 4.0,
                               res_px.table["length"].to_numpy(), rtol=1e-12)
    assert res.inference.l_star == res_px.inference.l_star
    # the time axis of the plots
    values, label = result.time_axis(res)
    assert label == "time (min)" and values.iloc[-1] == pytest.approx(22.0)


def test_options_override_the_file(imagej_movie):
    res = pipeline.run(imagej_movie, pipeline.Options(pixel_size=0.5, frame_interval=10, **OPTS))
    u = res.summary["units"]
    assert u["pixel_size"] == 0.5 and u["pixel_size_from"] == "given"
    assert u["frame_interval"] == 10.0
    assert any("0.25 µm" in n for n in res.summary["read"]["notes"])


def test_frame_range_chunk_matches_the_full_run(imagej_movie):
    opts = pipeline.Options(**OPTS)
    full = pipeline.run(imagej_movie, opts)
    chunk = pipeline.run(imagej_movie, opts, frames=range(4, 9))
    assert chunk.frames["frame"].tolist() == [4, 5, 6, 7, 8]
    sub = full.table[full.table.frame.between(4, 8)].reset_index(drop=True)
    pd.testing.assert_frame_equal(chunk.table, sub)
    # a chunk of an opened Movie, graphs only (what a worker of a batch does)
    with io.open_movie(imagej_movie) as m:
        table, records = pipeline.graph_movie(m[4:9], opts)
    pd.testing.assert_frame_equal(table, sub)
    assert records["frame"].tolist() == [4, 5, 6, 7, 8]


def test_threads_give_the_same_result(imagej_movie):
    one = pipeline.run(imagej_movie, pipeline.Options(**OPTS))
    two = pipeline.run(imagej_movie, pipeline.Options(threads=2, **OPTS))
    pd.testing.assert_frame_equal(one.table, two.table)
    pd.testing.assert_frame_equal(one.frames, two.frames)
    with pytest.raises(ValueError, match="threads"):
        pipeline.Options(threads=0)


def test_cli_units_flags(imagej_movie, tmp_path, capsys):
    from tissuestress.cli import main

    out = tmp_path / "out"
    code = main(["infer", str(imagej_movie), "-o", str(out), "--n-boot", "0", "--no-figures",
                 "--quiet", "--min-edges", "5", "--pixel-size", "200nm",
                 "--frame-interval", "5min"])
    assert code == 0
    summary = json.loads((out / "movie" / "summary.json").read_text())
    assert summary["units"]["pixel_size"] == pytest.approx(0.2)
    assert summary["units"]["frame_interval"] == 300.0
    frames = pd.read_csv(out / "movie" / "frames.csv")
    np.testing.assert_allclose(frames["time_s"], 300.0 * frames["frame"])
    capsys.readouterr()
    code = main(["infer", str(imagej_movie), "-o", str(tmp_path / "bad"), "--frame-interval",
                 "5 parsecs"])
    err = capsys.readouterr().err
    assert code == 2 and "--frame-interval" in err and "parsecs" in err


def test_napari_reader_scale_from_the_file(imagej_movie):
    pytest.importorskip("napari")
    from napari_tissuestress.reader import read_segmentation

    [(data, kwargs, kind)] = read_segmentation(imagej_movie)
    assert kind == "labels" and data.shape == (12, *data.shape[1:])
    assert kwargs["scale"] == (1.0, 0.25, 0.25)
    assert kwargs["metadata"]["units"]["frame_interval"] == 120.0
