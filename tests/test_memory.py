"""Long movies: the edge table kept on disk (Options.max_table_mb) gives the same results with
memory that does not grow with the movie."""

from __future__ import annotations

import gc
import json
import os
import shutil
import tracemalloc
import warnings

import numpy as np
import pandas as pd
import pytest

from tests._helpers import voronoi_movie
from tissuestress.io import edgefile
from tissuestress.junctions import edges
from tissuestress.stress import inference
from tissuestress.workflow import edgestore, pipeline, stages


@pytest.fixture(scope="module")
def movie():
    return voronoi_movie(n_frames=8, shape=(180, 180), n_cells=90, shear=0.03, seed=4)


@pytest.fixture
def small_groups(monkeypatch):
    """Row groups of about one frame, so that every chunked reader really reads in chunks."""
    monkeypatch.setattr(edgefile, "ROW_GROUP_ROWS", 50)


def _stress(n):
    t = np.arange(n)
    return pd.DataFrame({"frame": t, "gamma": 0.03 * t, "sigma_xy": np.sqrt(t + 1.0)})


def _opts(**kw):
    return pipeline.Options(**{"n_boot": 25, "n_surrogates": 49, "seed": 5, "track": False,
                               **kw})


def _spill_dirs(root):
    return sorted(p.name for p in root.iterdir() if p.name.startswith(".tissuestress-edges"))


def test_on_disk_run_is_identical(movie, small_groups, tmp_path):
    """Forced to disk (every frame its own row group), the run gives the same numbers bit for
    bit: edge table, R map, intervals, significance, C*(t), R(σ, C*), stress map, warnings."""
    a = pipeline.run(movie, _opts(), stress=_stress(len(movie)))
    b = pipeline.run(movie, _opts(max_table_mb=0), stress=_stress(len(movie)),
                     spill_dir=tmp_path)
    assert a.edge_file is None and b.edge_file is not None
    assert b.edge_file.n_row_groups >= len(movie) - 1  # really read in chunks
    pd.testing.assert_frame_equal(b.table, a.table)
    assert b.n_edge_rows == a.n_edge_rows == len(a.table)
    ia, ib = a.inference, b.inference
    assert (ib.l_star, ib.omega_star, ib.r_max, ib.p_value) == (ia.l_star, ia.omega_star,
                                                               ia.r_max, ia.p_value)
    assert ib.l_star_interval == ia.l_star_interval and ib.r_max_interval == ia.r_max_interval
    np.testing.assert_array_equal(ib.r_map, ia.r_map)
    np.testing.assert_array_equal(ib.cumulative, ia.cumulative)
    np.testing.assert_array_equal(ib.significance.null, ia.significance.null)
    pd.testing.assert_frame_equal(b.frames, a.frames)
    assert ib.stress["sigma_xy"].to_dict() == ia.stress["sigma_xy"].to_dict()
    assert a.local is not None and len(a.local.table) > 0
    pd.testing.assert_frame_equal(b.local.table, a.local.table)
    assert b.local.windows == a.local.windows and b.local.warnings == a.local.warnings
    assert b.warnings == a.warnings
    assert b.summary["edge_table"] == {"rows": len(a.table), "on_disk": True}
    # both read in chunks here (a long table in memory too): the same as infer on the table
    assert edgestore.frame_groups(a.table) is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = inference.infer(a.table, **_opts().infer_kwargs())
        plain = pipeline.run(movie, _opts(), stress=None)
    assert (direct.l_star, direct.r_max, direct.p_value) == (ia.l_star, ia.r_max, ia.p_value)
    np.testing.assert_array_equal(direct.r_map, ia.r_map)
    np.testing.assert_array_equal(direct.c_star_interval, ia.c_star_interval)
    assert direct.warnings == plain.inference.warnings
    pd.testing.assert_frame_equal(direct.frames, plain.inference.frames)


def test_on_disk_bundle_and_load(movie, small_groups, tmp_path):
    """The saved bundle has the same content (edges.parquet included); load gives the table
    back lazily; a loaded bundle saves again; no working folder is left behind."""
    a = pipeline.run(movie, _opts(figures=False), stress=_stress(len(movie)))
    b = pipeline.run(movie, _opts(figures=False, max_table_mb=0), stress=_stress(len(movie)),
                     spill_dir=tmp_path)
    a.save(tmp_path / "a")
    b.save(tmp_path / "b")
    assert os.stat(tmp_path / "b" / "edges.parquet").st_nlink == 2  # linked, not copied
    for name in ("edges.parquet", "stress_map.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "b" / name),
                                      pd.read_parquet(tmp_path / "a" / name))
    assert (tmp_path / "b" / "frames.csv").read_text() == (tmp_path / "a" / "frames.csv"
                                                           ).read_text()
    sa, sb = (json.loads((tmp_path / d / "summary.json").read_text()) for d in "ab")
    for s in (sa, sb):
        for k in ("timings", "edge_table", "output_bytes"):
            s.pop(k)
        s["parameters"].pop("max_table_mb")
    assert sb == sa
    back = pipeline.MovieResult.load(tmp_path / "b")
    assert back.edge_file is not None  # larger than the run's max_table_mb = 0: stays on disk
    pd.testing.assert_frame_equal(back.table, a.table)
    f = int(a.table["frame"].iloc[-1])
    pd.testing.assert_frame_equal(back.table_of([f]),
                                  a.table[a.table["frame"] == f].reset_index(drop=True))
    back.save(tmp_path / "c")
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "c" / "edges.parquet"), a.table)
    assert pipeline.MovieResult.load(tmp_path / "a").edge_file is None  # small: in memory
    del b
    gc.collect()
    assert _spill_dirs(tmp_path) == []  # the run's working folder went with its result
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "b" / "edges.parquet"), a.table)


def test_figures_from_disk(movie, small_groups, tmp_path):
    """Figures of an on-disk result read only the frames they draw; the same files appear."""
    a = pipeline.run(movie, _opts())
    b = pipeline.run(movie, _opts(max_table_mb=0), spill_dir=tmp_path)
    assert pipeline.write_figures(b, tmp_path / "fb") == pipeline.write_figures(a, tmp_path / "fa")


def test_tracking_skipped_with_a_warning(movie, tmp_path):
    res = pipeline.run(movie, pipeline.Options(n_boot=0, n_surrogates=0, max_table_mb=0),
                       spill_dir=tmp_path)
    assert res.t1 is None and "n_t1" not in res.frames.columns
    msg = [w for w in res.warnings if w.startswith("tracking skipped")]
    assert len(msg) == 1 and "max_table_mb" in msg[0] and "t1_events" in msg[0]
    tracked = pipeline.run(movie, pipeline.Options(n_boot=0, n_surrogates=0))
    assert tracked.t1 is not None and not any("tracking skipped" in w for w in tracked.warnings)


def test_failed_run_leaves_nothing(movie, tmp_path):
    """A run that fails mid-movie removes its working folder at once; nothing looks like a
    result."""
    def boom(fr):
        if fr.frame == 3:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        pipeline.run(movie, _opts(max_table_mb=0), on_frame=boom, spill_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []
    gen = pipeline.run_iter(movie, _opts(max_table_mb=0), spill_dir=tmp_path)
    next(gen), next(gen)
    assert len(_spill_dirs(tmp_path)) == 1
    gen.close()  # abandoned (a GUI cancels)
    assert list(tmp_path.iterdir()) == []


def test_interrupted_save_leaves_no_partial_edges(movie, tmp_path, monkeypatch):
    """Linking and copying both fail (e.g. a full disk): no edges.parquet, no temporary file,
    and the result can still be saved afterwards."""
    res = pipeline.run(movie, _opts(max_table_mb=0, figures=False), spill_dir=tmp_path / "s")

    def fail(*a, **k):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "link", fail)
        m.setattr(shutil, "copyfile", fail)
        with pytest.raises(OSError):
            res.save(tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == []
    with monkeypatch.context() as m:  # another file system: a streamed copy
        m.setattr(os, "link", fail)
        res.save(tmp_path / "copy")
    assert os.stat(tmp_path / "copy" / "edges.parquet").st_nlink == 1
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "copy" / "edges.parquet"),
                                  res.table)
    res.save(tmp_path / "out")
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "out" / "edges.parquet"),
                                  res.table)


def _awkward_table():
    """Frames out of order, NaN rows, border rows, negative angles, angles >= 180 and exact
    duplicate rows."""
    rng = np.random.default_rng(8)
    parts = []
    for f in (3, 0, 7, 5):
        n = 40
        df = pd.DataFrame({
            "frame": np.full(n, f, np.int64), "cell_i": np.arange(n), "cell_j": np.arange(n) + 1,
            "x0": rng.normal(size=n), "y0": rng.normal(size=n), "x1": rng.normal(size=n),
            "y1": rng.normal(size=n), "length": rng.gamma(3.0, 1.0, n),
            "angle": rng.uniform(-200, 400, n), "interior": rng.random(n) > 0.2})
        df.loc[[2, 9], "length"] = np.nan
        parts.append(pd.concat([df, df.iloc[[4, 5]]], ignore_index=True))  # two duplicates
    return pd.concat(parts, ignore_index=True)


def _frame_chunks(tab):
    bounds = np.flatnonzero(np.r_[True, np.diff(tab["frame"].to_numpy()) != 0, True])
    return [tab.iloc[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


@pytest.mark.parametrize("order", ["shuffled", "sorted", "split"])
def test_edge_arrays_from_chunks_equals_whole_table(order):
    tab = _awkward_table()
    if order != "shuffled":
        tab = tab.sort_values("frame", kind="stable").reset_index(drop=True)
    chunks = _frame_chunks(tab)
    if order == "split":  # a frame cut across two chunks
        chunks = [tab.iloc[:50], tab.iloc[50:70], tab.iloc[70:]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        whole = edges.edge_arrays(tab)
        part = edges.edge_arrays_from_chunks(iter(chunks), len(tab) + 5)
    for f in ("frames", "index", "length", "angle", "n_edges", "mean_length", "row"):
        np.testing.assert_array_equal(getattr(part, f), getattr(whole, f), err_msg=f)
    assert part.warnings == whole.warnings and part.index.dtype == np.int32
    if order != "shuffled":
        return
    chunks = _frame_chunks(tab)
    # with the duplicates dropped chunk by chunk, infer sees exactly what it makes of the table
    drop = inference.DuplicateDropper()
    ea = edges.edge_arrays_from_chunks(iter(chunks), len(tab), warn=False, prepare=drop)
    assert drop.n == 8 and "dropped 8 duplicated row(s)" in drop.message
    from dataclasses import replace

    ea = replace(ea, warnings=(drop.message, *ea.warnings))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ra = inference.infer(tab, n_boot=10, n_surrogates=0, min_edges=5)
        rb = inference.infer(ea, n_boot=10, n_surrogates=0, min_edges=5)
    assert ra.warnings == rb.warnings
    np.testing.assert_array_equal(ra.c_star, rb.c_star)
    np.testing.assert_array_equal(ra.c_star_interval, rb.c_star_interval)
    with pytest.raises(ValueError, match="more than n_rows"):
        edges.edge_arrays_from_chunks(iter(chunks), 10)


def test_iter_chunks_never_splits_a_frame(tmp_path):
    """A file whose row groups cut frames in two (pandas' writer) is still read by whole
    frames, every row once, in order."""
    tab = _awkward_table()
    tab.to_parquet(tmp_path / "e.parquet", index=False, row_group_size=7)
    ef = edgefile.EdgeFile(tmp_path / "e.parquet")
    chunks = list(ef.iter_chunks(["length"]))
    assert len(chunks) > 1
    pd.testing.assert_frame_equal(pd.concat(chunks), tab[["frame", "length"]])
    seen = [set(c["frame"]) for c in chunks]
    assert all(not (a & b) for i, a in enumerate(seen) for b in seen[i + 1:])


def _traced(movie, opts):
    """(traced memory at frame 10, at the last frame, peak of the whole run), bytes."""
    at = {}
    last = len(movie) - 1

    def sample(fr):
        if fr.frame in (10, last):
            at[fr.frame] = tracemalloc.get_traced_memory()[0]

    gc.collect()
    tracemalloc.start()
    try:
        res = pipeline.run(movie, opts, on_frame=sample)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return at[10], at[last], peak, res.n_edge_rows


def test_memory_does_not_grow_with_the_movie(small_groups):
    """On disk, memory while the frames stream stays flat (the in-memory table grows ~110 B
    a row), and the whole run's peak grows by a quarter of the in-memory run's or less.
    (Row groups of one frame here: by default up to ROW_GROUP_ROWS rows wait in memory.)"""
    long = voronoi_movie(n_frames=40, shape=(240, 240), n_cells=260, shear=0.004, seed=2)
    common = dict(n_boot=0, n_surrogates=0, track=False, figures=False, map_window=0)
    disk = pipeline.Options(max_table_mb=0, **common)
    mem = pipeline.Options(max_table_mb=None, **common)
    for o in (disk, mem):  # imports and numba compilation outside the measurement
        pipeline.run(long[:11], o)
    d10, d40, dpeak40, rows40 = _traced(long, disk)
    m10, m40, mpeak40, _ = _traced(long, mem)
    _, _, dpeak10, rows10 = _traced(long[:11], disk)
    _, _, mpeak10, _ = _traced(long[:11], mem)
    extra_rows = rows40 - rows10
    assert extra_rows > 20000
    assert (m40 - m10) / extra_rows > 80  # the in-memory table: ~110 B a row
    assert (d40 - d10) / extra_rows < 5  # on disk: per-frame records only
    assert (mpeak40 - mpeak10) / extra_rows > 150  # table + concat + inference copies
    # the inference's compact arrays (32 B a row while built, then its median filter's
    # sort) and its per-frame curves: measured 51 B a row here, against 337 in memory
    disk_slope = (dpeak40 - dpeak10) / extra_rows
    assert disk_slope < 64 and disk_slope < 0.25 * (mpeak40 - mpeak10) / extra_rows


def test_tracking_without_labels_gives_the_same_events(movie):
    """The pipeline tracks without keeping the relabelled movie (T x H x W int32): the same
    tracks, T1s and divisions as with it."""
    from tissuestress.junctions import graph, tracking

    table = graph.edge_table(movie)
    a = tracking.track(movie, kind="labels")
    b = tracking.track(movie, kind="labels", keep_labels=False)
    assert a.labels.shape == movie.shape and b.labels is None
    pd.testing.assert_frame_equal(b.tracks, a.tracks)
    pd.testing.assert_frame_equal(tracking.t1_events(b, edges=table),
                                  tracking.t1_events(a, edges=table))
    pd.testing.assert_frame_equal(tracking.divisions(b), tracking.divisions(a))
    with pytest.raises(ValueError, match="keep_labels=False"):
        tracking.neighbour_pairs(b)


def test_length_filter_in_chunks_is_the_same(monkeypatch):
    """The absurd-length filter's per-frame medians, sorted a few frames at a time, exclude
    exactly the edges the one-sort version excludes (tiny chunks: many frames per cut, and
    frames larger than a chunk)."""
    tab = _awkward_table().sort_values("frame", kind="stable").reset_index(drop=True)
    tab.loc[[3, 50, 51, 130], "length"] = [400.0, 900.0, 0.0, 1e4]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ea = edges.edge_arrays(tab)
        ref = inference.frame_medians(ea)
        whole = [np.median(ea.length[ea.index == k]) for k in range(ea.n_frames)]
        np.testing.assert_array_equal(ref, whole)
        a = inference.infer(tab, n_boot=0, n_surrogates=0, min_edges=5)
        for chunk in (7, 30, 45):
            monkeypatch.setattr(edges, "CHUNK", chunk)
            np.testing.assert_array_equal(inference.frame_medians(ea), ref)
            b = inference.infer(tab, n_boot=0, n_surrogates=0, min_edges=5)
            assert b.warnings == a.warnings and any("longer than" in w for w in a.warnings)
            np.testing.assert_array_equal(b.c_star, a.c_star)
            np.testing.assert_array_equal(b.cumulative, a.cumulative)


def test_spills_from_the_first_frame_when_the_movie_predicts_it(movie, tmp_path):
    """The decision uses the rows per frame so far x the movie's frames: a movie predicted to
    outgrow max_table_mb is on disk from its first frame; one predicted to fit never is."""
    full = pipeline.run(movie, _opts(max_table_mb=None, n_boot=0, n_surrogates=0))
    mb = edgefile.table_nbytes(full.table) / 1e6
    seen = {}

    def look(fr):
        seen.setdefault(fr.frame, len(_spill_dirs(tmp_path)))

    res = pipeline.run(movie, _opts(max_table_mb=mb / 3, n_boot=0, n_surrogates=0),
                       on_frame=look, spill_dir=tmp_path)
    assert seen[0] == 1 and res.edge_file is not None
    res = pipeline.run(movie, _opts(max_table_mb=2 * mb, n_boot=0, n_surrogates=0),
                       spill_dir=tmp_path)
    assert res.edge_file is None and res.summary["edge_table"]["on_disk"] is False


def test_cli_flag(tmp_path):
    import argparse

    from tissuestress.cli import infer as cmd

    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    opts = [cmd.options_from_args(p.parse_args(["x", "-o", "o", *a])) for a in
            ([], ["--max-table-mb", "0"], ["--max-table-mb", "inf"])]
    assert [o.max_table_mb for o in opts] == [256.0, 0.0, None]
    with pytest.raises(ValueError, match="--max-table-mb must be"):
        cmd.options_from_args(p.parse_args(["x", "-o", "o", "--max-table-mb", "-1"]))


def test_long_table_stress_map_in_chunks_is_the_same(movie, small_groups):
    """A long in-memory table gets its stress map a few frames at a time (the Gaussian
    windows' edge-window pairs of a whole movie take GBs): the same table, windows and
    warnings as one local_c_star call, NaN lengths and a zero-length frame included."""

    from tissuestress.junctions import graph
    from tissuestress.stress import stressmap

    tab = graph.edge_table(movie)
    tab.loc[[5, 40, 700], "length"] = np.nan
    tab.loc[tab["frame"] == 6, "length"] = 0.0
    assert edgestore.frame_groups(tab) is not None and len(edgestore.frame_groups(tab)) > 4
    opts = pipeline.Options(map_window=2.0)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        lc = stages.stress_map(edgestore.as_edge_store(tab), 0.7, opts)
    with warnings.catch_warnings(record=True) as ref_w:
        warnings.simplefilter("always")
        ref = stressmap.local_c_star(tab, 0.7, window=2.0, kind=opts.map_kind,
                                     min_edges=opts.min_edges)
    pd.testing.assert_frame_equal(lc.table, ref.table)
    assert lc.windows == ref.windows and lc.params == ref.params
    assert lc.warnings == ref.warnings and len(ref.warnings) >= 2
    assert [str(w.message) for w in got] == [str(w.message) for w in ref_w]


def test_farmed_chunks_joined_on_disk(tmp_path, small_groups):
    """A movie farmed in chunks of frames (``infer --chunk-frames``) whose parts together
    outgrow max_table_mb is joined a part at a time into one Parquet file: the same result
    folder as the serial run (tracking skipped, warned, and nothing left behind)."""
    import tifffile

    from tests._batch_data import hidden_leftovers, label_movie, result_fingerprint
    from tissuestress.workflow import batch, farm, runner

    (tmp_path / "data").mkdir()
    tifffile.imwrite(tmp_path / "data" / "long.tif", label_movie(T=12, size=64, n=40, seed=3))
    for name, mt in (("serial", None), ("farmed", 0)):
        opts = pipeline.Options(n_boot=10, n_surrogates=19, figures=False, max_table_mb=mt)
        spec = batch.discover([tmp_path / "data" / "long.tif"], tmp_path / name)[0]
        prov = batch.provenance(spec, opts)
        if name == "serial":
            _, summary, err = runner.run_one(spec, opts, prov=prov)
            assert summary["edge_table"]["on_disk"] is False and summary["tracking"]
            continue
        recs = [farm.graph_chunk(spec, opts, prov, a, b) for a, b in farm.plan(spec, opts, 5)]
        _, summary, err = farm.finish_chunks(spec, opts, prov, recs)
        assert err is None and summary["edge_table"]["on_disk"] is True
        assert any(w.startswith("tracking skipped") for w in summary["warnings"])
    a, b = (result_fingerprint(tmp_path / n / "long") for n in ("serial", "farmed"))
    for name in ("edges.parquet", "stress_map.parquet"):
        pd.testing.assert_frame_equal(b[name], a[name])
    fa = pd.read_csv(tmp_path / "serial" / "long" / "frames.csv")
    fb = pd.read_csv(tmp_path / "farmed" / "long" / "frames.csv")
    assert list(fb.columns) == [c for c in fa.columns if c not in ("n_t1", "n_divisions")]
    pd.testing.assert_frame_equal(fb, fa[fb.columns])
    assert a["summary.json"]["l_star"] == b["summary.json"]["l_star"]
    assert a["summary.json"]["r_max"] == b["summary.json"]["r_max"]
    assert a["summary.json"]["p_value"] == b["summary.json"]["p_value"]
    for k in a["maps.npz"]:
        np.testing.assert_array_equal(a["maps.npz"][k], b["maps.npz"][k])
    assert hidden_leftovers(tmp_path) == []
