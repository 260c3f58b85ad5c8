"""The command line's first hour: one input model for infer and graph, CLI words in errors,
refused values, names in full, failure records, progress off a terminal."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pandas as pd
import pytest

from tests._batch_data import FAST, infer, label_movie, tiny_table, write_tables
from tissuestress import cli
from tissuestress.cli import app, words
from tissuestress.junctions import graph


def run_graph(*args) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cli.main(["graph", *map(str, args)])


@pytest.fixture(scope="module")
def movies(tmp_path_factory):
    """Two tiny label movies as TIFF stacks in one folder, and one as a folder of frames."""
    import tifffile

    root = tmp_path_factory.mktemp("movies")
    (root / "stacks").mkdir()
    for seed in (0, 1):
        tifffile.imwrite(root / "stacks" / f"mov{seed}.tif", label_movie(T=3, seed=seed))
    frames = root / "frames"
    frames.mkdir()
    for t, f in enumerate(label_movie(T=3, seed=2)):
        tifffile.imwrite(frames / f"t_{t}.tif", f)
    return root


# ------------------------------------------------------------- graph takes what infer takes


def test_graph_takes_several_paths_and_folders_of_movies(movies, tmp_path, capsys):
    out = tmp_path / "edges"
    assert run_graph(movies / "stacks", movies / "frames", "-o", out, "--quiet") == 0
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert names == ["frames.parquet", "frames.parquet.json", "inputs.json", "mov0.parquet",
                     "mov0.parquet.json", "mov1.parquet", "mov1.parquet.json"]
    rows = json.loads((out / "inputs.json").read_text())["inputs"]
    assert {r["movie"] for r in rows if r.get("result") == "done"} == {"frames", "mov0", "mov1"}
    # each table is the library's edge table of that movie
    import tifffile

    direct = graph.edge_table(tifffile.imread(movies / "stacks" / "mov1.tif"))
    pd.testing.assert_frame_equal(pd.read_parquet(out / "mov1.parquet"), direct)
    rec = json.loads((out / "mov1.parquet.json").read_text())
    assert rec["provenance"]["source"]["n_files"] == 1 and len(rec["frames"]) == 3
    # ... and `infer` reads that folder of tables as movies
    capsys.readouterr()
    assert infer(out, "-o", tmp_path / "res", *FAST) == 0
    assert "3 done" in capsys.readouterr().out


def test_graph_one_movie_from_frame_files(movies, tmp_path, capsys):
    files = sorted((movies / "frames").glob("t_*.tif"))
    out = tmp_path / "one.parquet"
    assert run_graph(*files, "--one-movie", "-o", out, "--quiet") == 0
    table = pd.read_parquet(out)
    assert sorted(table["frame"].unique()) == [0, 1, 2]
    # an existing table is not overwritten unasked
    assert run_graph(*files, "--one-movie", "-o", out, "--quiet") == 2
    assert "--force" in capsys.readouterr().err
    assert run_graph(*files, "--one-movie", "-o", out, "--quiet", "--force") == 0


def test_graph_one_file_for_several_movies_is_refused(movies, tmp_path, capsys):
    assert run_graph(movies / "stacks", "-o", tmp_path / "e.parquet") == 2
    err = capsys.readouterr().err
    assert "hold 2 movies" in err and "folder" in err


@pytest.mark.parametrize("bad", ["0", "nan", "inf", "-1"])
@pytest.mark.parametrize("command", ["graph", "infer"])
def test_pixel_size_that_can_only_distort_is_refused(movies, tmp_path, capsys, bad, command):
    out = tmp_path / ("e.parquet" if command == "graph" else "res")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = cli.main([command, str(movies / "stacks" / "mov0.tif"), "-o", str(out),
                         f"--pixel-size={bad}", "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert re.search(r"error: --pixel-size\b.*(must be|is not a number)", err), err
    assert not out.exists()


@pytest.mark.parametrize("bad", [0.0, float("nan"), float("inf"), -1.0])
def test_pixel_size_refused_by_every_table_writer(bad):
    g = graph.extract(label_movie(T=1)[0])
    for call in (lambda: graph.to_table(g, pixel_size=bad), lambda: g.table(pixel_size=bad),
                 lambda: graph.edge_table(label_movie(T=1), pixel_size=bad)):
        with pytest.raises(ValueError, match="pixel_size must be a finite number > 0"):
            call()


def test_float_label_beyond_2_53_is_refused_not_dropped():
    frame = np.ones((30, 30))
    frame[:, 10:20] = 2
    frame[:, 20:] = 2.0**63  # used to wrap to -2**63 and vanish with its edges
    frame[10:20, 10:20] = 3
    with pytest.raises(ValueError, match=r"beyond 2\*\*53"):
        graph.extract(frame)
    ok = frame.copy()
    ok[ok == 2.0**63] = 4
    assert graph.extract(ok).n_cells == 4


def test_float_label_beyond_2_53_is_refused_by_the_reader(tmp_path):
    from tissuestress import io

    frame = np.ones((30, 30))
    frame[:, 15:] = 2.0**63
    np.save(tmp_path / "f.npy", frame)
    with pytest.raises(ValueError, match=r"float label .* beyond 2\*\*53"):
        io.read_frames(tmp_path / "f.npy", kind="labels")


def test_a_last_axis_of_3_read_as_rgb_is_said(tmp_path, capsys):
    """A (T, H, 3) stack is ambiguous with one RGB image: the reading is said, and where it
    cannot be an RGB skeleton the error says how to pass a stack."""
    sk = np.zeros((6, 40, 3), np.uint8)  # a binary 'RGB' image: white lines every 7 px
    sk[::7] = 255
    sk[:, ::7] = 255
    np.save(tmp_path / "ambiguous.npy", sk)
    assert run_graph(tmp_path / "ambiguous.npy", "-o", tmp_path / "e.parquet", "--quiet") == 0
    assert "last axis (3 values) is read as RGB colour channels" in capsys.readouterr().out
    stack = np.random.default_rng(0).integers(1, 9, (40, 40, 3)).astype(np.int32)
    np.save(tmp_path / "stack.npy", stack)
    assert infer(tmp_path / "stack.npy", "-o", tmp_path / "out", *FAST) == 1
    assert "if that axis is time, put it first" in capsys.readouterr().out


# ------------------------------------------------------------------- edge tables as CSV


@pytest.mark.parametrize("style", ["bom", "quoted", "bom+quoted+spaces"])
def test_edge_table_csv_with_bom_or_quoted_header(tmp_path, capsys, style):
    tab = tiny_table(0)
    text = tab.to_csv(index=False)
    header, body = text.split("\n", 1)
    if "quoted" in style:
        header = ",".join(f'"{c}"' for c in header.split(","))
    if "spaces" in style:
        header = ", ".join(header.split(","))
    path = tmp_path / "edges.csv"
    path.write_bytes(("\ufeff" if "bom" in style else "").encode() + (header + "\n" + body)
                     .encode())
    assert infer(path, "-o", tmp_path / "out", *FAST) == 0
    assert "1 done" in capsys.readouterr().out
    summary = json.loads((tmp_path / "out" / "edges" / "summary.json").read_text())
    assert summary["n_frames"] == tab["frame"].nunique()


def test_csv_that_is_not_an_edge_table_names_the_missing_columns(tmp_path, capsys):
    path = tmp_path / "cells.csv"
    pd.DataFrame({"frame": [0, 1], "length": [1.0, 2.0], "area": [3.0, 4.0]}).to_csv(
        path, index=False)
    assert infer(path, "-o", tmp_path / "out", *FAST) == 1
    out = capsys.readouterr().out
    assert "missing column(s) angle" in out and "unknown file type" not in out
    rec = json.loads((tmp_path / "out" / "cells" / "failed.json").read_text())
    assert "missing column(s) angle" in rec["error"]


# --------------------------------------------------------------------------- CLI words


def test_errors_speak_cli_not_python(tmp_path, capsys):
    import tifffile

    noise = np.random.default_rng(0).integers(0, 60000, (2, 40, 40)).astype(np.uint16)
    tifffile.imwrite(tmp_path / "raw.tif", noise)  # an intensity image, not labels
    assert infer(tmp_path / "raw.tif", "-o", tmp_path / "out", *FAST) == 1
    out = capsys.readouterr().out
    assert "--kind labels" in out and "kind='labels'" not in out
    # -o under a file: the OS error in words, not NotADirectoryError
    (tmp_path / "afile").write_text("x")
    write_tables(tmp_path / "data", 1)
    assert infer(tmp_path / "data", "-o", tmp_path / "afile" / "sub", *FAST) == 2
    err = capsys.readouterr().err
    assert "Not a directory" in err or "not a folder" in err
    assert "Error" not in err.split("error:", 1)[1]
    assert words.cli_words("pass backend='serial'", app.subparser(app.build_parser(),
                                                                 "sweep")) == "pass --serial"


def test_output_naming_a_file_is_refused(tmp_path, capsys):
    write_tables(tmp_path / "data", 1)
    (tmp_path / "out.txt").write_text("keep me")
    assert infer(tmp_path / "data", "-o", tmp_path / "out.txt", *FAST) == 2
    assert "-o names a folder" in capsys.readouterr().err
    assert (tmp_path / "out.txt").read_text() == "keep me"
    assert infer(tmp_path / "data", "-o", tmp_path / "results.csv", *FAST) == 2
    assert "looks like a file name" in capsys.readouterr().err


# --------------------------------------------------------------------------- the table


def test_long_movie_names_are_printed_in_full(tmp_path, capsys):
    data = tmp_path / "data"
    data.mkdir()
    long = "embryo_2024-03-11_stage13_ventral_position07_cellpose"
    tiny_table(0).to_parquet(data / f"{long}.parquet")
    tiny_table(1).to_parquet(data / "short.parquet")
    assert infer(data, "-o", tmp_path / "out", *FAST) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    i = lines.index(long)  # alone on its line, its numbers on the next
    assert re.match(r"^\s+4\s+30\s", lines[i + 1])
    assert any(re.match(r"^short\s+4\s+30\s", ln) for ln in lines)


# ------------------------------------------------------------------ progress off a tty


def test_progress_bar_off_a_terminal_writes_a_line_per_10_s_at_most(monkeypatch):
    """Frames of a movie through graph.edge_table(progress=True) with stderr a file (not a
    terminal) and a clock that runs 1,000 times fast: at most one line per 10 s of it, and
    no carriage returns."""
    import io as _io
    import sys

    from tissuestress.util import progress

    class Clock:  # each call advances the fake clock: the run "lasts" many minutes
        now = 0.0

        def monotonic(self):
            self.now += 2.0
            return self.now

    clock = Clock()
    monkeypatch.setattr(progress, "time", clock)
    err = _io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    movie = np.repeat(label_movie(T=1, size=24, n=6), 120, axis=0)
    graph.edge_table(movie, progress=True, refine=False)
    fake_seconds = clock.now
    assert "\r" not in err.getvalue()
    updates = err.getvalue().count("junction graph")
    assert fake_seconds > 100  # the test means something: many would-be refreshes
    assert 1 <= updates <= fake_seconds / 10 + 3, (updates, fake_seconds)
