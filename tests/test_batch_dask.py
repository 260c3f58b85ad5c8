"""``infer --scheduler``: movies and chunks of frames farmed to dask.distributed workers
on a LocalCluster of two worker processes, one of them killed during a run."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from tests._batch_data import FAST, assert_same_result, infer, label_movie, write_tables
from tissuestress.workflow import batch, pipeline

distributed = pytest.importorskip("dask.distributed", reason="dask.distributed is not installed")


@pytest.fixture(scope="module")
def cluster():
    cl = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0")
    yield cl
    cl.close()


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A 12-frame label movie, two edge tables, and their results run serially."""
    import tifffile

    root = tmp_path_factory.mktemp("farm")
    (root / "data").mkdir()
    tifffile.imwrite(root / "data" / "long.tif", label_movie(T=12, size=48, seed=3))
    write_tables(root / "data", 2)
    assert infer(root / "data", "-o", root / "ref", *FAST) == 0
    return root


def test_cluster_result_equals_the_serial_one(cluster, data, tmp_path, capsys):
    out = tmp_path / "out"
    assert infer(data / "data", "-o", out, *FAST, "--scheduler", cluster.scheduler_address,
                 "--chunk-frames", "5") == 0  # long.tif: chunks 0-5, 5-10, 10-12
    assert "3 done" in capsys.readouterr().out
    for m in ("long", "m00", "m01"):
        assert_same_result(out / m, data / "ref" / m)
    assert not [p for p in out.iterdir() if ".chunks-" in p.name]  # parts removed
    # resumable like a local batch
    assert infer(data / "data", "-o", out, *FAST, "--scheduler", cluster.scheduler_address,
                 "--resume") == 0
    assert "0 done, 3 skipped" in capsys.readouterr().out


def test_chunk_parts_are_reused_by_a_later_run(cluster, data, tmp_path):
    """A long movie's finished chunks (parts on disk) are not recomputed by the next run."""
    from tissuestress.workflow import farm

    specs = batch.discover([data / "data" / "long.tif"], tmp_path / "out")
    opts = pipeline.Options(n_boot=0, figures=False)
    prov = batch.provenance(specs[0], opts)
    first = Path(farm.graph_chunk(specs[0], opts, prov, 0, 5))
    rec = json.loads(first.read_text())
    rec["graph_s"] = 12345.0  # a mark: it shows up in the timings only if the part is reused
    first.write_text(json.dumps(rec))
    report = batch.run_batch(specs, opts, scheduler=cluster.scheduler_address, chunk_frames=5)
    assert not report.failed and len(report.results) == 1
    timings = report.results[0]["timings"]
    assert timings["chunks"] == 3 and timings["graph_s"] >= 12345.0
    assert_same_result(tmp_path / "out" / "long", data / "ref" / "long")
    assert not first.exists()  # cleaned up with the others once the result is written


def test_unreachable_scheduler_is_a_clear_error(data, tmp_path, capsys):
    assert infer(data / "data" / "m00.parquet", "-o", tmp_path / "out", *FAST,
                 "--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "1") == 2
    err = capsys.readouterr().err
    assert "--scheduler tcp://127.0.0.1:9: no dask scheduler answers there" in err


@pytest.mark.slow  # a cluster restarts a worker: ~10-30 s on a loaded machine
def test_a_worker_killed_mid_movie_costs_only_its_part(cluster, tmp_path):
    import tifffile

    (tmp_path / "data").mkdir()
    tifffile.imwrite(tmp_path / "data" / "big.tif", label_movie(T=40, size=96, n=100, seed=5))
    assert infer(tmp_path / "data", "-o", tmp_path / "ref", *FAST) == 0
    specs = batch.discover([tmp_path / "data"], tmp_path / "out")
    opts = pipeline.Options(n_boot=0, figures=False)
    parts = batch.provenance(specs[0], opts)["source"]["digest"][:12]
    parts = tmp_path / "out" / f".big.chunks-{parts}"
    seen_at_end: dict = {}

    def on_done(spec, summary, err):  # the parts still exist when a movie is reported
        seen_at_end.update({p.name: p.stat().st_mtime_ns for p in parts.glob("*.json")})

    box: dict = {}
    runner = threading.Thread(target=lambda: box.update(report=batch.run_batch(
        specs, opts, scheduler=cluster.scheduler_address, chunk_frames=4, on_done=on_done)))
    runner.start()
    client = distributed.Client(cluster.scheduler_address)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and len(list(parts.glob("*.json"))) < 2:
            time.sleep(0.01)
        before = {p.name: p.stat().st_mtime_ns for p in parts.glob("*.json")}
        busy = [w for w, keys in client.processing().items()
                if any(str(k).startswith("chunk-") for k in keys)]
        assert busy, "no worker was computing a chunk"
        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)  # lost mid-chunk
        runner.join(300)
    finally:
        client.close()
    report = box["report"]
    assert not report.failed, report.failed
    assert_same_result(tmp_path / "out" / "big", tmp_path / "ref" / "big")
    assert 2 <= len(before) < 10
    # the chunks finished before the kill were not computed again
    assert all(seen_at_end[name] == stamp for name, stamp in before.items())
    assert len(seen_at_end) == 10


def test_a_farmed_run_leaves_the_callers_dask_config_alone(cluster, data, tmp_path):
    """The farm's client is not made dask's global default: a caller's own client opened and
    closed around a run used to leave ``scheduler = dask.distributed`` with no client behind it
    (later dask computations then failed: "no Client active")."""
    import dask

    specs = batch.discover([data / "data" / "long.tif"], tmp_path / "out")
    opts = pipeline.Options(n_boot=0, figures=False)
    before = dask.config.get("scheduler", None)
    seen = []
    report = batch.run_batch(specs, opts, scheduler=cluster.scheduler_address, chunk_frames=5,
                             on_done=lambda *a: seen.append(dask.config.get("scheduler", None)))
    assert not report.failed and seen == [before]
    assert dask.config.get("scheduler", None) == before
