"""The pipeline with its second process (cells followed while the graphs are extracted, T1s
found while the stress is inferred, half the figures drawn beside the other half) gives exactly the serial result."""

from __future__ import annotations

import os

import pandas as pd
import pytest
import tifffile

from tests._helpers import voronoi_movie
from tissuestress import io
from tissuestress.junctions import tracking
from tissuestress.util import fork
from tissuestress.workflow import pipeline

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this system")


@pytest.fixture(scope="module")
def movie():
    return voronoi_movie(n_frames=8, shape=(160, 160), n_cells=70, shear=0.08, seed=4)


def _run(source, monkeypatch, on: bool):
    monkeypatch.setenv(fork.ENV, "1" if on else "0")
    return pipeline.run(source, pipeline.Options(n_boot=20, n_surrogates=49, seed=1))


def _same(a, b):
    for name in ("frames", "table", "t1", "divisions"):
        pd.testing.assert_frame_equal(getattr(a, name), getattr(b, name), check_exact=True)
    pd.testing.assert_frame_equal(a.local.table, b.local.table, check_exact=True)
    drop = ("timings", "versions")
    assert ({k: v for k, v in a.summary.items() if k not in drop}
            == {k: v for k, v in b.summary.items() if k not in drop})


@pytest.mark.parametrize("kind", ["file", "array"])
def test_forked_tracking_equals_serial(movie, tmp_path, monkeypatch, kind):
    """Same tables, T1s, divisions, summary and warnings (in order) from a file and from an
    array in memory; the forked run records the time it waited for the second process."""
    source = movie
    if kind == "file":
        source = tmp_path / "m.tif"
        tifffile.imwrite(source, movie)
    serial = _run(source, monkeypatch, on=False)
    forked = _run(source, monkeypatch, on=True)
    assert serial.t1 is not None and len(serial.t1)  # the movie has T1s to compare
    _same(serial, forked)
    assert "track_wait_s" in forked.summary["timings"]
    assert "track_wait_s" not in serial.summary["timings"]


def test_an_opened_movie_is_tracked_here(movie, tmp_path, monkeypatch):
    """An opened Movie shares its file with any fork: its cells are followed in this process
    (no wait recorded), with the result of a file path run."""
    path = tmp_path / "m.tif"
    tifffile.imwrite(path, movie)
    monkeypatch.setenv(fork.ENV, "1")
    by_path = pipeline.run(path, pipeline.Options(n_boot=0, n_surrogates=49))
    with io.open_movie(path) as opened:
        by_movie = pipeline.run(opened, pipeline.Options(n_boot=0, n_surrogates=49))
    assert "track_wait_s" not in by_movie.summary["timings"]
    pd.testing.assert_frame_equal(by_path.t1, by_movie.t1, check_exact=True)
    pd.testing.assert_frame_equal(by_path.frames, by_movie.frames, check_exact=True)


def test_tracking_error_in_the_child_reaches_the_caller(movie, monkeypatch):
    """A failure while following the cells in the second process is raised by the run, as
    on the serial path."""
    parent, track = os.getpid(), tracking.track

    def broken(*args, **kwargs):
        if os.getpid() != parent:
            raise ValueError("cannot follow the cells of frame 2")
        return track(*args, **kwargs)

    monkeypatch.setattr(tracking, "track", broken)
    monkeypatch.setenv(fork.ENV, "1")
    with pytest.raises(ValueError, match="cannot follow the cells of frame 2"):
        pipeline.run(movie, pipeline.Options(n_boot=0))


def test_figures_drawn_in_two_processes_are_the_serial_ones(movie, tmp_path, monkeypatch):
    """Half of the figures are drawn by a forked child while this process draws the others: the
    same files, byte for byte, and the same list of outputs in summary.json."""
    res = _run(movie, monkeypatch, on=False)
    outs = {}
    for on in (False, True):
        monkeypatch.setenv(fork.ENV, "1" if on else "0")
        d = tmp_path / f"fork{int(on)}"
        written = res.save(d)
        outs[on] = ([p.name for p in written],
                    {p.name: p.read_bytes() for p in sorted(d.glob("*.png"))})
    assert outs[True][0] == outs[False][0]
    assert len(outs[True][1]) >= 5 and outs[True][1] == outs[False][1]
