"""End-to-end tests of `tissuestress infer` (discovery, outputs, resume, failures, real data)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests._helpers import stress_table, voronoi_movie
from tissuestress import cli
from tissuestress.stress import inference
from tissuestress.workflow import batch
from tissuestress.workflow import result as bundle

FIGS = ("r_map.png", "c_star.png", "c_of_l.png", "polar_first.png", "polar_last.png")


def run_cli(*args) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cli.main(["infer", *map(str, args), "--quiet"])


def no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


# ------------------------------------------------------------------------------ discovery


def _write_png(path, arr):
    from PIL import Image

    Image.fromarray(arr.astype(np.uint8)).save(path)


def test_discovery_rules(tmp_path):
    import tifffile

    frames = tmp_path / "frames"
    frames.mkdir()
    for t in (10, 2, 1):
        _write_png(frames / f"t_{t}.png", np.full((20, 30), t))
    (frames / "stress.csv").write_text("frame,sigma_xy\n0,1\n1,2\n2,3\n")
    kind, files = batch.classify_folder(frames)
    assert kind == "frames" and [f.name for f in files] == ["t_1.png", "t_2.png", "t_10.png"]

    mixed = tmp_path / "mixed"
    mixed.mkdir()
    _write_png(mixed / "a.png", np.ones((20, 30)))
    _write_png(mixed / "b.png", np.ones((25, 30)))
    assert batch.classify_folder(mixed)[0] == "movies"

    stacks = tmp_path / "stacks"
    stacks.mkdir()
    tifffile.imwrite(stacks / "m1.tif", np.ones((3, 20, 20), np.uint16))
    tifffile.imwrite(stacks / "m2.tif", np.ones((3, 20, 20), np.uint16))
    assert batch.classify_folder(stacks)[0] == "movies"

    nested = tmp_path / "nested"
    (nested / "sub").mkdir(parents=True)
    _write_png(nested / "sub" / "f0.png", np.ones((20, 30)))
    _write_png(nested / "f0.png", np.ones((20, 30)))
    assert batch.classify_folder(nested)[0] == "movies"

    single = tmp_path / "single"
    single.mkdir()
    tifffile.imwrite(single / "movie.tif", np.ones((3, 20, 20), np.uint16))
    (single / "stress.csv").write_text("frame,sigma_xy\n0,1\n")

    specs = batch.discover([frames, mixed, stacks, nested, single], tmp_path / "out")
    by = {s.name: s for s in specs}
    assert by["frames"].stress == str(frames / "stress.csv") and by["frames"].kind == "movie"
    # a (sub-)folder holding a single movie file is that movie, named after the file
    assert {"a", "b", "m1", "m2", "f0", "f0_2", "movie"} <= set(by)
    assert by["movie"].stress == str(single / "stress.csv")  # a folder holding one movie
    assert by["m1"].stress is None
    assert len({s.outdir for s in specs}) == len(specs)  # unique result folders
    with pytest.raises(ValueError, match="no such file"):
        batch.discover([tmp_path / "absent"], tmp_path / "out")


# --------------------------------------------------------------------- edge-table input


def test_edge_table_input_end_to_end(tmp_path, capsys):
    tab, sigma = stress_table(T=12, E_per=150)
    data = tmp_path / "data"
    data.mkdir()
    tab.to_parquet(data / "sim.parquet")
    pd.DataFrame({"frame": np.arange(len(sigma)), "sigma_xy": sigma,
                  "sigma_e_xy": 3 * sigma}).to_csv(data / "sim.stress.csv", index=False)
    out = tmp_path / "out"
    assert run_cli(data, "-o", out, "--n-boot", "30") == 0
    res = out / "sim"
    summary = json.loads((res / "summary.json").read_text())
    for f in ("edges.parquet", "frames.csv", *FIGS):
        assert (res / f).is_file(), f
    frames = pd.read_csv(res / "frames.csv")
    assert {"frame", "n_cells", "n_edges", "mean_length", "c_star", "c_star_low",
            "c_star_high", "sigma_xy", "sigma_e_xy"} <= set(frames.columns)
    # the summary agrees with an independent call of the library on the same table
    from tissuestress.stress import inference

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = inference.infer(tab, n_boot=30, stress=pd.read_csv(data / "sim.stress.csv"))
    assert summary["l_star"] == pytest.approx(direct.l_star)
    assert summary["omega_star"] == pytest.approx(direct.omega_star)
    assert summary["l_star_interval"] == pytest.approx(list(direct.l_star_interval))
    np.testing.assert_allclose(frames["c_star"], direct.c_star)
    st = summary["stress"]
    assert set(st) == {"sigma_xy", "sigma_e_xy"}
    assert st["sigma_xy"]["r_sigma_c_star"] == pytest.approx(st["sigma_e_xy"]["r_sigma_c_star"])
    assert st["sigma_xy"]["r_sigma_c_star"] > 0.8
    assert "versions" in summary and summary["versions"]["numpy"] == np.__version__
    text = capsys.readouterr().out
    assert "sigma_xy: R(σ,C*)" in text and "1 done" in text
    # the p printed is that of the correlation of first differences, printed beside it
    t = st["sigma_xy"]["r_sigma_c_star_test"]
    assert (f"sigma_xy: R(σ,C*) = {st['sigma_xy']['r_sigma_c_star']:.2f} (first differences: "
            f"R = {t['r_diff']:.2f}, p = {t['p_value']:.2g})") in text
    # significance: a p column, the same p as the library, a verdict per movie at the end
    assert summary["p_value"] == pytest.approx(direct.p_value) and summary["p_value"] <= 0.05
    assert summary["verdict"] == direct.verdict
    lines = text.splitlines()
    assert lines[[i for i, x in enumerate(lines) if x.startswith("movie ")][0]].rstrip() \
        .endswith(" p")
    assert lines[-1] == f"  sim: {direct.verdict}"
    assert no_temp_files(out)


def test_resume_skips_finished_and_redoes_interrupted(tmp_path, monkeypatch, capsys):
    tab, _ = stress_table(T=6, E_per=60)
    data = tmp_path / "data"
    data.mkdir()
    for name in ("a", "b"):
        tab.to_parquet(data / f"{name}.parquet")
    out = tmp_path / "out"
    # b crashes while writing its figures: no summary.json, so it is not "finished"
    real = bundle.write_figures

    def flaky(res, outdir):
        if res.name == "b":
            raise RuntimeError("disk full (simulated)")
        return real(res, outdir)

    monkeypatch.setattr(bundle, "write_figures", flaky)  # as MovieResult.save finds it
    assert run_cli(data, "-o", out, "--n-boot", "5") == 1
    assert (out / "a" / "summary.json").is_file()
    assert not (out / "b" / "summary.json").exists()
    assert json.loads((out / "b" / "failed.json").read_text())["error"].endswith(
        "disk full (simulated)")  # the failure is recorded, and nothing else is there
    assert sorted(p.name for p in (out / "b").iterdir()) == ["failed.json"]
    assert "FAILED b" in capsys.readouterr().out
    assert no_temp_files(out)
    monkeypatch.setattr(bundle, "write_figures", real)
    stamp = (out / "a" / "summary.json").stat().st_mtime_ns
    assert run_cli(data, "-o", out, "--n-boot", "5", "--resume") == 0
    assert (out / "a" / "summary.json").stat().st_mtime_ns == stamp  # skipped
    assert (out / "b" / "summary.json").is_file()
    assert not (out / "b" / "failed.json").exists()
    text = capsys.readouterr().out
    assert "1 done, 1 skipped" in text and "redone b: it failed before" in text


def test_bad_movie_is_reported_and_others_go_on(tmp_path, capsys):
    tab, _ = stress_table(T=5, E_per=50)
    data = tmp_path / "data"
    data.mkdir()
    tab.to_parquet(data / "good.parquet")
    (data / "broken.tif").write_bytes(b"not a tiff at all")
    tab.drop(columns=["length"]).assign(length=np.nan).to_parquet(data / "empty.parquet")
    out = tmp_path / "out"
    assert run_cli(data, "-o", out, "--n-boot", "5", "--no-figures") == 1
    text = capsys.readouterr().out
    assert "FAILED broken" in text and "FAILED empty" in text and "1 done" in text
    assert (out / "good" / "summary.json").is_file()


@pytest.mark.slow  # two spawned worker processes import the package: ~10-25 s here
def test_jobs_in_parallel_give_the_same_result(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for seed in (0, 1):
        stress_table(T=8, E_per=80, seed=seed)[0].to_parquet(data / f"m{seed}.parquet")
    out1, out2 = tmp_path / "serial", tmp_path / "parallel"
    assert run_cli(data, "-o", out1, "--n-boot", "10", "--no-figures") == 0
    assert run_cli(data, "-o", out2, "--n-boot", "10", "--no-figures", "--jobs", "2") == 0
    for m in ("m0", "m1"):
        a = json.loads((out1 / m / "summary.json").read_text())
        b = json.loads((out2 / m / "summary.json").read_text())
        for k in ("l_star", "omega_star", "r_max", "l_star_interval", "r_max_interval"):
            assert a[k] == b[k]


def test_cli_argument_errors(tmp_path, capsys):
    assert cli.main(["infer", str(tmp_path / "nothing"), "-o", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli.main(["infer", str(tmp_path), "-o", str(tmp_path / "o"), "--jobs", "0"]) == 2


# --------------------------------------------------------------------- images (graph)


def test_label_movie_end_to_end(tmp_path, capsys):
    import tifffile

    movie = voronoi_movie(n_frames=6, shape=(96, 96), n_cells=64, shear=0.08, seed=0)
    data = tmp_path / "data"
    data.mkdir()
    tifffile.imwrite(data / "shear.tif", movie)
    pd.DataFrame({"frame": np.arange(len(movie)),
                  "sigma_xy": np.linspace(0, 1, len(movie))}).to_csv(data / "stress.csv",
                                                                    index=False)
    out = tmp_path / "out"
    assert run_cli(data, "-o", out, "--n-boot", "20", "--no-refine") == 0
    res = out / "shear"
    summary = json.loads((res / "summary.json").read_text())
    assert summary["read"]["kind"] == "labels" and summary["n_frames"] == len(movie)
    assert summary["stress_file"] == str(data / "stress.csv")
    frames = pd.read_csv(res / "frames.csv")
    ncells = [np.unique(f).size for f in movie]
    assert frames["n_cells"].tolist() == ncells
    edges = pd.read_parquet(res / "edges.parquet")
    assert set(edges["frame"]) == set(range(len(movie)))
    for f in FIGS:
        assert (res / f).stat().st_size > 1000
    assert no_temp_files(out)


def test_real_forsys_in_vivo_movie(real_data, tmp_path):
    files = [real_data / "forsys_in_vivo" / f"t_{i}.tif" for i in range(5)]
    out = tmp_path / "out"
    assert run_cli(*files, "--one-movie", "-o", out, "--n-boot", "50") == 0
    summary = json.loads((out / "forsys_in_vivo" / "summary.json").read_text())
    assert summary["read"]["kind"] == "skeleton"
    assert summary["n_frames"] == 5 and summary["n_frames_used"] == 5
    frames = pd.read_csv(out / "forsys_in_vivo" / "frames.csv")
    assert (frames["n_cells"] >= 40).all()
    # the summary's map maximum is that of the written edge table
    edges = pd.read_parquet(out / "forsys_in_vivo" / "edges.parquet")
    direct = inference.infer(edges, n_boot=0, n_surrogates=0)
    assert np.isfinite(direct.l_star) and summary["l_star"] == direct.l_star
    assert summary["r_max"] == pytest.approx(direct.r_max, abs=1e-12)
    # 5 frames: too short to test, said so, never an exception
    assert summary["p_value"] is None and "too short" in summary["verdict"]
    assert any("too short to test" in w for w in summary["warnings"])


def test_real_epitools_wingdisc_movie(real_data, tmp_path):
    path = real_data / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif"
    out = tmp_path / "out"
    assert run_cli(path, "-o", out, "--n-boot", "50") == 0
    summary = json.loads((out / "benchmark_CLabels_8frames" / "summary.json").read_text())
    assert summary["read"]["kind"] == "labels" and summary["n_frames"] == 8
    frames = pd.read_csv(out / "benchmark_CLabels_8frames" / "frames.csv")
    assert frames["n_cells"].tolist() == [90, 80, 83, 82, 81, 80, 77, 69]
    assert (frames["n_edges"] > 50).all()
    assert os.path.getsize(out / "benchmark_CLabels_8frames" / "r_map.png") > 1000
    # l* below the shortest edge of most frames: a degenerate C*, and no significant signal
    assert any("degenerate C*" in w for w in summary["warnings"])
    assert summary["p_value"] > 0.05 and summary["verdict"].startswith("inconclusive: too short")
    assert summary["power"]["min_detectable_r"] > 0.5
