"""Tests of tissuestress.io: formats, skeleton conversion, error messages, atomic writes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import tifffile
from scipy import ndimage
from skimage.segmentation import relabel_sequential

from tissuestress import io


def _labels(h=40, w=50):
    lab = np.zeros((h, w), np.uint16)
    lab[:, : w // 2] = 3
    lab[:, w // 2 :] = 7
    lab[h // 2 :, : w // 3] = 11
    return lab


def _skeleton(h=60, w=80):
    """1-px lines on black: a frame, a grid of cells and an outside region."""
    sk = np.zeros((h, w), np.uint8)
    sk[0, :] = sk[-1, :] = sk[:, 0] = sk[:, -1] = 255  # frame
    # tissue island: rows 10..50, cols 10..70, a 3x4 grid of cells
    for r in (10, 23, 36, 50):
        sk[r, 10:71] = 255
    for c in (10, 25, 40, 55, 70):
        sk[10:51, c] = 255
    return sk


def test_2d_tiff_roundtrip(tmp_path):
    lab = _labels()
    tifffile.imwrite(tmp_path / "a.tif", lab)
    movie, info = io.read_frames(tmp_path / "a.tif", return_info=True)
    assert movie.shape == (1, *lab.shape)
    assert movie.dtype == np.int32
    np.testing.assert_array_equal(movie[0], lab)
    assert info.kind == "labels"


def test_stack_npy_npz_png_folder(tmp_path):
    import skimage.io

    stack = np.stack([_labels(), _labels()[:, ::-1]])
    tifffile.imwrite(tmp_path / "s.tif", stack)
    np.save(tmp_path / "s.npy", stack)
    np.savez(tmp_path / "s.npz", labels=stack)
    for name in ("s.tif", "s.npy", "s.npz"):
        np.testing.assert_array_equal(io.read_frames(tmp_path / name), stack)
    folder = tmp_path / "frames"
    folder.mkdir()
    # natural sort: f2 before f10
    skimage.io.imsave(folder / "f10.png", stack[1].astype(np.uint8), check_contrast=False)
    skimage.io.imsave(folder / "f2.png", stack[0].astype(np.uint8), check_contrast=False)
    movie, info = io.read_frames(folder, return_info=True)
    np.testing.assert_array_equal(movie, stack)
    assert [p.rsplit("/", 1)[-1] for p in info.files] == ["f2.png", "f10.png"]


def test_zarr(tmp_path):
    zarr = pytest.importorskip("zarr")
    stack = np.stack([_labels(), _labels()])
    z = zarr.open(str(tmp_path / "m.zarr"), mode="w", shape=stack.shape, dtype=stack.dtype)
    z[...] = stack
    np.testing.assert_array_equal(io.read_frames(tmp_path / "m.zarr"), stack)


def test_uint32_ids_kept():
    lab = _labels().astype(np.uint32)
    lab[lab == 7] = 4_000_000_000
    movie, _ = io.as_label_movie(lab)
    assert movie.dtype == np.int64
    assert movie.max() == 4_000_000_000


def test_skeleton_rgb_auto(tmp_path):
    sk = _skeleton()
    rgb = np.repeat(sk[..., None], 3, axis=2)
    tifffile.imwrite(tmp_path / "sk.tif", rgb)
    movie, info = io.read_frames(tmp_path / "sk.tif", return_info=True)
    assert info.kind == "skeleton"
    # 3 x 4 = 12 cells; frame lines and the outside region are 0
    assert len(np.unique(movie[0])) - 1 == 12
    assert movie[0, 5, 5] == 0 and movie[0, 0, 0] == 0
    assert movie[0, 15, 15] > 0


def test_skeleton_8_connected_lines_separate_cells():
    sk = np.zeros((30, 30), bool)
    idx = np.arange(30)
    sk[idx, idx] = True  # an 8-connected diagonal line
    lab = io.skeleton_to_labels(sk, drop_outside=False)
    assert lab.max() == 2


def test_skeleton_outside_dropped_and_cells_renumbered_in_order():
    """Dropping the outside renumbers the remaining cells 1..n in their order, as skimage's
    relabel_sequential does (the reference), on random skeletons with several large border
    regions, a frame of lines and none."""
    rng = np.random.default_rng(3)
    for trial in range(40):
        h, w = rng.integers(40, 160, 2)
        sk = np.zeros((h, w), bool)
        step = int(rng.integers(5, 12))
        sk[:, ::step] = sk[::step, :] = True
        sk[rng.random((h, w)) < 0.03] = True
        if trial % 3 == 0:  # open regions along the border, larger than 5 median cells
            sk[: h // 3, : w // 3] = False
            sk[-h // 4:, w // 2:] = False
        if trial % 3 == 1:  # a frame of lines
            sk[0] = sk[-1] = sk[:, 0] = sk[:, -1] = True
            sk[1: h // 2, 1: w // 2] = False
        got = io.skeleton_to_labels(sk)
        ref, n = ndimage.label(~sk)
        areas = np.bincount(ref.ravel(), minlength=n + 1)
        inner = ref[1:-1, 1:-1] if sk[0].all() and sk[-1].all() and sk[:, 0].all() and \
            sk[:, -1].all() else ref
        ring = np.unique(np.r_[ref[0], ref[-1], ref[:, 0], ref[:, -1], inner[0], inner[-1],
                               inner[:, 0], inner[:, -1]])
        ring = ring[ring > 0]
        big = ring[areas[ring] > 5.0 * np.median(areas[1:])]
        ref[np.isin(ref, big)] = 0
        ref = relabel_sequential(ref)[0]
        assert got.dtype == np.int32
        np.testing.assert_array_equal(got, ref)
        if trial % 3 == 0:
            assert big.size >= 1


def test_binary_single_cell_is_labels():
    lab = np.zeros((20, 20), np.uint8)
    lab[2:18, 2:18] = 1  # one cell, large foreground
    kind, _ = io.detect_kind(lab[None])
    assert kind == "labels"


@pytest.mark.parametrize(
    "arr, match",
    [
        (np.full((10, 10), 0.5), "non-integer"),
        (np.array([[np.nan, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]), "NaN"),
        (-np.ones((10, 10), np.int16), "negative"),
        (np.zeros((2, 3, 10, 10, 2), np.uint8), "more dimensions"),
        (np.zeros((0, 10)), "empty"),
    ],
)
def test_bad_arrays(arr, match):
    with pytest.raises(ValueError, match=match):
        io.as_label_movie(arr)


def test_rgb_not_binary():
    rgb = np.zeros((20, 20, 3), np.uint8)
    rgb[..., 0] = 200
    with pytest.raises(ValueError, match="not binary"):
        io.as_label_movie(rgb)


def test_bad_files(tmp_path):
    (tmp_path / "empty.tif").write_bytes(b"")
    with pytest.raises(ValueError, match="empty"):
        io.read_frames(tmp_path / "empty.tif")
    (tmp_path / "junk.tif").write_bytes(b"not a tiff at all")
    with pytest.raises(ValueError, match="could not be read"):
        io.read_frames(tmp_path / "junk.tif")
    with pytest.raises(ValueError, match="no such file"):
        io.read_frames(tmp_path / "missing.tif")
    (tmp_path / "emptydir").mkdir()
    with pytest.raises(ValueError, match="no image"):
        io.read_frames(tmp_path / "emptydir")


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    dest = tmp_path / "t.parquet"
    with pytest.raises(RuntimeError):
        with io.atomic_path(dest) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert not dest.exists()
    assert list(tmp_path.iterdir()) == []
    df = pd.DataFrame({"a": [1, 2]})
    io.write_table(df, dest)
    assert dest.stat().st_mode & 0o044  # readable by others, like a plain open()
    pd.testing.assert_frame_equal(io.read_table(dest), df)


def test_real_skeleton_movie(real_data):
    files = [real_data / "forsys_in_vivo" / f"t_{i}.tif" for i in range(5)]
    movie, info = io.read_frames(files, kind="auto", return_info=True)
    assert info.kind == "skeleton"
    assert movie.shape == (5, 441, 1416)
    # README of the data: 48 cells, an island surrounded by (dropped) background
    n_cells = [len(np.unique(f[f > 0])) for f in movie]
    assert all(40 <= n <= 56 for n in n_cells), n_cells
    # the folder mixes movies of different sizes: that is an error naming the problem
    with pytest.raises(ValueError, match="different shapes"):
        io.read_frames(real_data / "forsys_in_vivo")


def test_real_label_movie(real_data):
    movie = io.read_frames(real_data / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif")
    assert movie.shape == (8, 199, 206)
    counts = [len(np.unique(f[f > 0])) for f in movie]
    assert counts == [90, 80, 83, 82, 81, 80, 77, 69]


def test_intensity_image_refused_in_auto_mode(rng):
    noisy = rng.integers(0, 255, size=(64, 64)).astype(np.uint8)
    with pytest.raises(ValueError, match="intensity image"):
        io.as_label_movie(noisy)
    movie, info = io.as_label_movie(noisy, kind="labels")  # forcing is allowed
    assert info.kind == "labels" and movie.shape == (1, 64, 64)
    assert io.neighbour_agreement(_labels()) > 0.9


def test_real_raw_intensity_movie_refused(real_data):
    with pytest.raises(ValueError, match="intensity image"):
        io.read_frames(real_data / "epitools_wingdisc" / "benchmark_RegIm_8frames.tif")
