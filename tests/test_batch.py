"""Batch runs that never mix, lose or silently distort results, through the CLI.

Each test is one way a careless (or unlucky) user could get a result that is not the one asked
for: resume trusting a folder it should not, two runs into one output, the output read back as
input, symbolic-link loops, a full disk.
"""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests._batch_data import (
    FAST,
    assert_same_result,
    hidden_leftovers,
    infer,
    tiny_table,
    write_tables,
)
from tissuestress import io
from tissuestress.workflow import batch, pipeline


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


# ------------------------------------------------------------------------------ resume


def test_resume_redoes_another_movie_of_the_same_name(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    tiny_table(0).to_parquet(a / "m.parquet")
    tiny_table(1, T=5).to_parquet(b / "m.parquet")  # another movie, same name
    out = tmp_path / "out"
    assert infer(a, "-o", out, *FAST) == 0
    assert infer(b, "-o", out, *FAST, "--resume") == 0
    text = capsys.readouterr().out
    assert "1 done, 0 skipped" in text and "redone m: the input files changed" in text
    assert _summary(out / "m")["n_frames"] == 5  # the result is b's movie, not a's
    ref = tmp_path / "ref"
    assert infer(b, "-o", ref, *FAST) == 0
    assert_same_result(out / "m", ref / "m")


def test_resume_redoes_a_result_made_with_other_options(tmp_path, capsys):
    data = tmp_path / "data"
    write_tables(data, 2)
    out = tmp_path / "out"
    assert infer(data, "-o", out, *FAST, "--delta-omega", "12") == 0
    assert infer(data, "-o", out, *FAST, "--resume") == 0  # default Δω 18: not the same result
    text = capsys.readouterr().out
    assert "2 done, 0 skipped" in text and "delta_omega 12.0 -> 18.0" in text
    for m in ("m00", "m01"):
        assert _summary(out / m)["parameters"]["delta_omega"] == 18.0
    assert infer(data, "-o", out, *FAST, "--resume") == 0  # now everything matches
    assert "0 done, 2 skipped" in capsys.readouterr().out


def test_resume_redoes_a_folder_whose_files_were_changed(tmp_path, capsys):
    """A summary.json beside an edges.parquet of another run (what an interrupted rewrite used
    to leave) is not a finished result."""
    data = tmp_path / "data"
    write_tables(data, 1)
    out = tmp_path / "out"
    assert infer(data, "-o", out, *FAST) == 0
    ref = tmp_path / "ref"
    assert infer(data, "-o", ref, *FAST) == 0
    tiny_table(7, T=6, E=40).to_parquet(out / "m00" / "edges.parquet")
    assert infer(data, "-o", out, *FAST, "--resume") == 0
    assert "redone m00: edges.parquet is missing or was changed" in capsys.readouterr().out
    assert_same_result(out / "m00", ref / "m00")


def test_existing_results_are_refused_without_resume_or_force(tmp_path, capsys):
    data = tmp_path / "data"
    write_tables(data, 1)
    out = tmp_path / "out"
    assert infer(data, "-o", out, *FAST) == 0
    stamp = (out / "m00" / "summary.json").stat().st_mtime_ns
    assert infer(data, "-o", out, *FAST) == 2
    err = capsys.readouterr().err
    assert "results exist already" in err and "--resume" in err and "--force" in err
    assert "resume=True" not in err  # CLI words, not Python's
    assert (out / "m00" / "summary.json").stat().st_mtime_ns == stamp
    assert infer(data, "-o", out, *FAST, "--force") == 0
    assert "will be replaced" in capsys.readouterr().err
    assert (out / "m00" / "summary.json").stat().st_mtime_ns != stamp


# ------------------------------------------------------------------------ concurrent runs


def _slow_run(args, delay, start):  # in a forked process: summary.json takes `delay` s
    time.sleep(start)
    real_json = io.write_json

    def slow_json(obj, dest):
        time.sleep(delay)
        return real_json(obj, dest)

    io.write_json = slow_json
    os._exit(infer(*args))


def test_two_runs_into_one_output_never_mix(tmp_path):
    """Two batches write the same movie names into one output at the same time, from
    different inputs: every result folder is entirely one run's."""
    a, b = tmp_path / "a", tmp_path / "b"
    write_tables(a, 3, seed0=0, T=4)
    write_tables(b, 3, seed0=10, T=6)  # same names, other movies (6 frames)
    assert infer(a, "-o", tmp_path / "warm", *FAST) == 0  # compile before forking
    out = tmp_path / "out"
    ctx = mp.get_context("fork")
    # run a waits 1 s before each summary.json; run b, started 0.2 s later, writes all of
    # its movies meanwhile (this left b's tables under a's summaries before)
    procs = [ctx.Process(target=_slow_run, args=((src, "-o", out, *FAST), d, s))
             for src, d, s in ((a, 1.0, 0.0), (b, 0.0, 0.2))]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    for m in ("m00", "m01", "m02"):
        s = _summary(out / m)
        n = s["n_frames"]
        src = a if n == 4 else b
        assert s["source"] == str(src / f"{m}.parquet")
        edges = pd.read_parquet(out / m / "edges.parquet")
        frames = pd.read_csv(out / m / "frames.csv")
        assert edges["frame"].nunique() == n and len(frames) == n
        pd.testing.assert_frame_equal(edges, pd.read_parquet(src / f"{m}.parquet"))
    assert not hidden_leftovers(out)


# --------------------------------------------------------------------- input never output


def test_output_inside_the_input_is_never_read_back(tmp_path, capsys):
    data = tmp_path / "data"
    write_tables(data, 3)
    out = data / "results"
    assert infer(data, "-o", out, *FAST) == 0
    assert infer(data, "-o", out, *FAST, "--resume") == 0  # the same output again
    text = capsys.readouterr()
    assert "0 done, 3 skipped (--resume), 0 failed" in text.out
    assert "the output folder, not read as input" in text.err
    # result folders (beside them the batch page, index.html, and a page per movie)
    assert sorted(p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")) \
        == ["m00", "m01", "m02"]
    # another output: the first one is a result folder, not movies
    assert infer(data, "-o", data / "again", *FAST) == 0
    text = capsys.readouterr()
    assert "3 done" in text.out and "tissuestress result folder" in text.err
    assert sorted(p.name for p in (data / "again").iterdir()
                  if p.is_dir() and not p.name.startswith(".")) == ["m00", "m01", "m02"]


def test_output_that_is_the_input_is_refused(tmp_path, capsys, monkeypatch):
    data = tmp_path / "data"
    write_tables(data, 1)
    monkeypatch.chdir(data)
    assert infer(".", "-o", ".", *FAST) == 2
    assert "is the input folder" in capsys.readouterr().err
    assert sorted(p.name for p in data.iterdir()) == ["m00.parquet"]


def _run_and_exit(args):  # in a forked process
    os._exit(infer(*args))


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="no symbolic links")
def test_symlink_loops_read_each_movie_once(tmp_path):
    data = tmp_path / "data"
    write_tables(data / "sub", 2)
    write_tables(data, 1, seed0=5)
    os.symlink(".", data / "self")
    os.symlink("..", data / "sub" / "up")
    os.symlink("sub", data / "again")  # the same folder under two names
    out = tmp_path / "out"
    p = mp.get_context("fork").Process(target=_run_and_exit, args=((data, "-o", out, *FAST),))
    p.start()
    p.join(60)  # the scan used to blow up with two links
    if p.exitcode is None:
        p.kill()
        p.join()
    assert p.exitcode == 0
    done = sorted(q.name for q in out.iterdir() if q.is_dir() and not q.name.startswith("."))
    assert len(done) == 3  # m00 of data, m00 and m01 of sub: each once
    sources = {Path(_summary(out / n)["source"]).resolve() for n in done}
    assert sources == {(data / "m00.parquet").resolve(), (data / "sub" / "m00.parquet").resolve(),
                       (data / "sub" / "m01.parquet").resolve()}
    notes: list[str] = []
    batch.discover([data], out, notes=notes)
    assert any("loop" in n for n in notes) and any("already read" in n for n in notes)


# ------------------------------------------------------------------------------ disk full


def test_a_full_disk_never_leaves_a_result_looking_complete(tmp_path, monkeypatch, capsys):
    data = tmp_path / "data"
    write_tables(data, 2)
    out = tmp_path / "out"
    assert infer(data, "-o", out, *FAST) == 0
    real = io.write_table
    calls = {"n": 0}

    def full(df, dest):
        calls["n"] += 1
        if calls["n"] == 2:  # the second table of the first movie
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dest))
        return real(df, dest)

    monkeypatch.setattr(io, "write_table", full)
    assert infer(data, "-o", out, *FAST, "--delta-omega", "10", "--force") == 1
    text = capsys.readouterr().out
    assert "FAILED m00" in text and "No space left on device" in text
    # m00: no summary.json of either run, a record of the failure; m01 finished
    assert not (out / "m00" / "summary.json").exists()
    assert "No space left" in json.loads((out / "m00" / "failed.json").read_text())["error"]
    assert _summary(out / "m01")["parameters"]["delta_omega"] == 10
    assert not hidden_leftovers(out)
    monkeypatch.setattr(io, "write_table", real)
    assert infer(data, "-o", out, *FAST, "--delta-omega", "10", "--resume") == 0
    assert "1 done, 1 skipped" in capsys.readouterr().out


# ------------------------------------------------------------------- atomic folder (unit)


def test_atomic_dir_replaces_a_folder_whole_or_not_at_all(tmp_path):
    dest = tmp_path / "r"
    with io.atomic_dir(dest) as tmp:
        (tmp / "a.txt").write_text("1")
        (tmp / "b.txt").write_text("1")
    assert sorted(p.name for p in dest.iterdir()) == ["a.txt", "b.txt"]
    with pytest.raises(RuntimeError), io.atomic_dir(dest) as tmp:
        (tmp / "a.txt").write_text("2")
        raise RuntimeError("killed half way")
    assert (dest / "a.txt").read_text() == "1" and (dest / "b.txt").is_file()
    with io.atomic_dir(dest) as tmp:
        (tmp / "c.txt").write_text("3")
    assert sorted(p.name for p in dest.iterdir()) == ["c.txt"]  # no stale a.txt, b.txt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError), io.atomic_dir(tmp_path / "file"):
        pass


def test_clean_partial_removes_only_dead_writers(tmp_path):
    ctx = mp.get_context("fork")
    p = ctx.Process(target=os._exit, args=(0,))
    p.start()
    p.join()
    host = io.atomic.host_name()
    dead = tmp_path / f".m.partial-{host}-{p.pid}-ab12"
    alive = tmp_path / f".m.partial-{host}-{os.getppid()}-cd34"
    other = tmp_path / f".m.partial-otherhost-{p.pid}-ef56"
    for d in (dead, alive, other):
        d.mkdir()
    assert io.clean_partial(tmp_path) == [dead]
    assert alive.is_dir() and other.is_dir()


def test_fingerprint_sees_a_changed_file_of_the_same_size(tmp_path):
    f = tmp_path / "m.npy"
    np.save(f, np.zeros((50, 50), np.int32))
    spec = batch.MovieSpec("m", [str(f)], "movie")
    fp0 = batch.fingerprint(batch.spec_files(spec))
    st = f.stat()
    arr = np.zeros((50, 50), np.int32)
    arr[-1, -1] = 1  # the last bytes change, the size does not
    np.save(f, arr)
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))  # even with the old time
    fp1 = batch.fingerprint(batch.spec_files(spec))
    assert fp1["bytes"] == fp0["bytes"] and fp1["digest"] != fp0["digest"]


# ---------------------------------------------------------------------- Ctrl-C, --jobs 2


def _interrupted_jobs(data, out, log, pids):  # the forked process running the batch
    sys.stdout = sys.stderr = open(log, "w", buffering=1)
    batch.MP_CONTEXT = "fork"  # workers are forks of this process (and see the patch below)
    real = pipeline.run

    def slow(*a, **k):
        with open(pids, "a") as fh:
            fh.write(f"{os.getpid()}\n")
        time.sleep(0.4)
        return real(*a, **k)

    pipeline.run = slow
    os._exit(infer(data, "-o", out, *FAST, "--jobs", "2"))


def test_ctrl_c_with_jobs_2_cancels_pending_work_and_reports_what_finished(tmp_path):
    data = tmp_path / "data"
    names = write_tables(data, 10)
    assert infer(data, "-o", tmp_path / "warm", *FAST) == 0  # compile before forking
    out, log, pids = tmp_path / "out", tmp_path / "log.txt", tmp_path / "pids.txt"
    p = mp.get_context("fork").Process(target=_interrupted_jobs, args=(data, out, log, pids))
    p.start()
    deadline = time.monotonic() + 120
    def finished():  # result folders in place (not the hidden ones still being written)
        return sorted(q.name for q in out.iterdir()
                      if not q.name.startswith(".") and (q / "summary.json").is_file())

    while time.monotonic() < deadline and not (out.is_dir() and finished()):
        time.sleep(0.02)
    os.kill(p.pid, signal.SIGINT)
    t_int = time.monotonic()
    p.join(60)
    stopped_after = time.monotonic() - t_int
    assert p.exitcode == 130
    done = finished()
    text = log.read_text()
    assert 1 <= len(done) < len(names), text  # pending movies were not run
    m = re.search(r"(\d+) done, 0 skipped \(--resume\), 0 failed, (\d+) not run \(interrupted\)",
                  text)
    assert m and int(m[1]) == len(done) and int(m[2]) == len(names) - len(done), text
    for name in done:  # the finished ones are listed in the table
        assert re.search(rf"^{name}\s", text, re.M)
    assert "run again with --resume" in text
    assert stopped_after < 30  # not the whole queue: 10 movies × 0.4 s / 2 workers
    print(f"Ctrl-C: {len(done)} of {len(names)} done, exit {stopped_after:.2f} s after SIGINT")
    for pid in {int(x) for x in pids.read_text().split()}:  # no worker left running
        for _ in range(100):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            raise AssertionError(f"worker {pid} still runs")
    assert not [q for q in out.iterdir() if q.name.startswith(".") and q.name != batch.MARKER
                and ".partial-" not in q.name]  # killed workers' partial folders: next run
    assert infer(data, "-o", out, *FAST, "--resume") == 0
    assert len([q for q in out.iterdir() if (q / "summary.json").is_file()]) == len(names)
    assert not hidden_leftovers(out)


def test_jobs_on_one_movie_runs_its_frames_in_threads_with_the_same_result(tmp_path, capsys):
    """``--jobs 2`` with a single movie parallelises its frames (threads); the result equals a
    one-job run and ``--resume`` with another ``--jobs`` keeps it (threads are not provenance)."""
    from tests._helpers import voronoi_movie

    data = tmp_path / "data"
    data.mkdir()
    np.save(data / "movie.npy", voronoi_movie(n_frames=6, shape=(90, 100), n_cells=40))
    out, ref = tmp_path / "out", tmp_path / "ref"
    assert infer(data / "movie.npy", "-o", out, *FAST, "--jobs", "2", "--no-tracking") == 0
    assert infer(data / "movie.npy", "-o", ref, *FAST, "--no-tracking") == 0
    got, want = _summary(out / "movie"), _summary(ref / "movie")
    assert got["parameters"]["threads"] == 2 and want["parameters"]["threads"] == 1
    assert got["provenance"] == want["provenance"]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "movie" / "edges.parquet"),
                                  pd.read_parquet(ref / "movie" / "edges.parquet"))
    pd.testing.assert_frame_equal(pd.read_csv(out / "movie" / "frames.csv"),
                                  pd.read_csv(ref / "movie" / "frames.csv"))
    for key in ("l_star", "omega_star", "r_max", "p_value"):
        assert got[key] == want[key]
    capsys.readouterr()
    assert infer(data / "movie.npy", "-o", out, *FAST, "--no-tracking", "--resume") == 0
    assert "0 done, 1 skipped" in capsys.readouterr().out
