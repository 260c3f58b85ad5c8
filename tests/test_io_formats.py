"""Tests of the lazy movie reader: formats, units, Cellpose, OME-Zarr, streaming, bad input."""

from __future__ import annotations

import os
import pickle
import threading
import tracemalloc
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import tifffile

from tissuestress import io
from tissuestress.io.cellpose import read_seg_npy
from tissuestress.io.formats import length_to_um, parse_quantity, time_to_s


def _grid_labels(h=48, w=64, cell=8, offset=0):
    """Square cells of ``cell`` px, ids 1.. in raster order (shifted by ``offset``)."""
    r, c = np.mgrid[0:h, 0:w]
    return ((r // cell) * (w // cell) + (c // cell) + 1 + offset).astype(np.uint16)


def _movie(t=6, h=48, w=64):
    return np.stack([_grid_labels(h, w, offset=k) for k in range(t)])


def _skeleton(h=60, w=80):
    sk = np.zeros((h, w), np.uint8)
    for r in (10, 23, 36, 50):
        sk[r, 10:71] = 255
    for c in (10, 25, 40, 55, 70):
        sk[10:51, c] = 255
    return sk


# ----------------------------------------------------------------------------- units


def test_unit_conversions():
    assert length_to_um(250, "nm") == pytest.approx(0.25)
    assert length_to_um(0.5, "\\u00B5m") == 0.5  # ImageJ's escaped micro sign
    assert length_to_um(0.5, "micrometer") == 0.5  # NGFF name
    assert length_to_um(1, "pixel") is None
    assert time_to_s(2, "min") == 120 and time_to_s(1.5, "hour") == 5400
    assert parse_quantity("200nm", "length") == pytest.approx(0.2)
    assert parse_quantity("5 min", "time") == 300
    assert parse_quantity("0.3", "length") == 0.3
    with pytest.raises(ValueError, match="unknown time unit"):
        parse_quantity("5 parsecs", "time")
    with pytest.raises(ValueError, match="> 0"):
        parse_quantity("-1", "length")


def test_imagej_tiff_units(tmp_path):
    movie = _movie()
    p = tmp_path / "ij.tif"
    tifffile.imwrite(p, movie, imagej=True, resolution=(1 / 0.25, 1 / 0.25),
                     metadata={"axes": "TYX", "unit": "um", "finterval": 1.5, "tunit": "min"})
    with io.open_movie(p) as m:
        assert m.info.format == "imagej-tiff"
        assert m.info.pixel_size == pytest.approx(0.25)
        assert m.info.frame_interval == pytest.approx(90.0)
        np.testing.assert_allclose(m.times, 90.0 * np.arange(len(movie)))
        u = m.info.units
        assert u["length_unit"] == "µm" and u["time_unit"] == "s"
        assert "ImageJ" in u["pixel_size_from"] and "ImageJ" in u["frame_interval_from"]
        np.testing.assert_array_equal(m.read(), movie)


def test_imagej_stack_without_frames_axis_is_time(tmp_path):
    # ImageJ stacks of plain images come back from tifffile with a 'C' axis
    p = tmp_path / "ij_c.tif"
    tifffile.imwrite(p, _movie(5), imagej=True)
    with io.open_movie(p) as m:
        assert len(m) == 5 and m.info.pixel_size is None
        assert m.info.units["length_unit"] == "pixel"


def test_ome_tiff_units_and_delta_t(tmp_path):
    movie = _movie(3)
    p = tmp_path / "a.ome.tif"
    tifffile.imwrite(p, movie, ome=True, metadata={
        "axes": "TYX", "PhysicalSizeX": 250, "PhysicalSizeXUnit": "nm",
        "PhysicalSizeY": 250, "PhysicalSizeYUnit": "nm", "TimeIncrement": 2.0,
        "TimeIncrementUnit": "min"})
    info = io.open_movie(p).info
    assert info.format == "ome-tiff"
    assert info.pixel_size == pytest.approx(0.25) and info.frame_interval == 120.0
    # no TimeIncrement: the planes' DeltaT give the step
    q = tmp_path / "b.ome.tif"
    tifffile.imwrite(q, movie, ome=True, metadata={
        "axes": "TYX", "PhysicalSizeX": 0.4, "PhysicalSizeY": 0.4,
        "Plane": {"DeltaT": [0.0, 2.5, 5.0], "DeltaTUnit": ["min"] * 3}})
    info = io.open_movie(q).info
    assert info.pixel_size == pytest.approx(0.4)  # default unit µm
    assert info.frame_interval == pytest.approx(150.0)
    assert "DeltaT" in info.frame_interval_from


def test_plain_tiff_resolution_rules(tmp_path):
    lab = _grid_labels()
    tifffile.imwrite(tmp_path / "cm.tif", lab, resolution=(20000, 20000), resolutionunit="CENTIMETER")
    tifffile.imwrite(tmp_path / "dpi.tif", lab, resolution=(72, 72), resolutionunit="INCH")
    assert io.open_movie(tmp_path / "cm.tif").info.pixel_size == pytest.approx(0.5)
    info = io.open_movie(tmp_path / "dpi.tif").info
    assert info.pixel_size is None and any("dpi" in n for n in info.notes)


def test_overrides_win_and_are_noted(tmp_path):
    p = tmp_path / "ij.tif"
    tifffile.imwrite(p, _movie(), imagej=True, resolution=(4, 4),
                     metadata={"axes": "TYX", "unit": "um", "finterval": 30})
    with io.open_movie(p, pixel_size="100nm", frame_interval=10) as m:
        assert m.info.pixel_size == pytest.approx(0.1) and m.info.pixel_size_from == "given"
        assert m.info.frame_interval == 10.0
        assert any("0.25 µm" in n for n in m.info.notes)
        assert any("30 s" in n for n in m.info.notes)
    with pytest.raises(ValueError, match="pixel_size"):
        io.open_movie(p, pixel_size=0)


def test_override_notes_word_for_word(tmp_path):
    p = tmp_path / "ij.tif"
    tifffile.imwrite(p, _movie(), imagej=True, resolution=(4, 4),
                     metadata={"axes": "TYX", "unit": "um", "finterval": 30})
    with io.open_movie(p, pixel_size=0.1, frame_interval=10) as m:
        assert (m.info.frame_interval, m.info.frame_interval_from) == (10.0, "given")
        notes = [n for n in m.info.notes if n.startswith("the file gives")]
    assert notes == [
        "the file gives 0.25 µm per pixel (ImageJ resolution (unit um)); 0.1 µm was given "
        "and is used",
        "the file gives 30 s between frames (ImageJ finterval (sec)); 10 s was given and is "
        "used",
    ]
    with io.open_movie(p, pixel_size=0.25, frame_interval=30) as m:  # agreeing: no note
        assert m.info.pixel_size_from == m.info.frame_interval_from == "given"
        assert not any(n.startswith("the file gives") for n in m.info.notes)


# ----------------------------------------------------------------------------- laziness


class CountingArray:
    """An array-like that counts which frames were read."""

    def __init__(self, arr):
        self.arr, self.shape, self.dtype = arr, arr.shape, arr.dtype
        self.reads: list[int] = []
        self.lock = threading.Lock()

    def __getitem__(self, idx):
        with self.lock:
            self.reads.append(int(idx[0]))
        return self.arr[idx]


def test_kind_decided_on_a_sample_and_frames_read_one_at_a_time():
    sk = np.stack([_skeleton()] * 40)
    src = CountingArray(sk)
    m = io.open_movie(src)
    assert m.info.kind == "skeleton"
    assert m.info.sampled_frames == (0, 10, 20, 29, 39)
    assert sorted(src.reads) == [0, 10, 20, 29, 39]  # nothing else read at open
    src.reads.clear()
    f = m[7]
    assert src.reads == [7] and f.dtype == np.int32 and f.max() == 12  # 3 x 4 cells


def test_streaming_memory_does_not_grow_with_frames(tmp_path):
    t, h, w = 64, 256, 256
    p = tmp_path / "long.tif"
    with tifffile.TiffWriter(p) as tw:
        tw.write((_grid_labels(h, w, 16, k) for k in range(t)), shape=(t, h, w),
                 dtype=np.uint16, compression="zlib")
    m = io.open_movie(p)
    assert len(m) == t and m.info.kind == "labels"
    tracemalloc.start()
    total = 0
    for k, frame in enumerate(m):
        total += int(frame[0, 0])
        assert frame[0, 0] == 1 + k
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    frame_bytes = h * w * 4
    assert peak < 6 * frame_bytes, (peak, frame_bytes)  # the movie would be 64 frames
    assert total == sum(range(1, t + 1))


def test_frame_ranges_pickle_and_threads(tmp_path):
    movie = _movie(12)
    p = tmp_path / "m.tif"
    tifffile.imwrite(p, movie, compression="zlib")
    m = io.open_movie(p)
    chunk = m[4:9]
    assert len(chunk) == 5 and chunk.frame_numbers.tolist() == [4, 5, 6, 7, 8]
    np.testing.assert_array_equal(chunk.read(), movie[4:9])
    back = pickle.loads(pickle.dumps(chunk))
    assert back.info.kind == "labels" and back.frame_numbers.tolist() == [4, 5, 6, 7, 8]
    np.testing.assert_array_equal(back[0], movie[4])
    same = io.open_movie(p, frames=range(4, 9))
    np.testing.assert_array_equal(same.read(), movie[4:9])
    with pytest.raises(ValueError, match="out of"):
        io.open_movie(p, frames=range(10, 14))
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(m.frame, range(12)))
    np.testing.assert_array_equal(np.stack(got), movie)
    with pytest.raises(IndexError):
        m[12]


def test_dask_array_source():
    da = pytest.importorskip("dask.array")
    movie = _movie(8)
    lazy = da.from_array(movie, chunks=(1, 48, 64))
    m = io.open_movie(lazy)
    assert m.shape == (8, 48, 64)
    np.testing.assert_array_equal(m[5], movie[5])


# ----------------------------------------------------------------------------- Cellpose


def _seg_dict(masks):
    return {"masks": masks, "outlines": np.zeros_like(masks), "filename": "img_001.tif",
            "flows": [np.zeros((*masks.shape, 3), np.uint8), np.zeros(masks.shape, np.float32)],
            "chan_choose": [0, 0], "ismanual": np.zeros(int(masks.max()), bool),
            "est_diam": np.float64(17.5), "diameter": 17.5,
            "normalize_params": {"lowhigh": None, "percentile": [1.0, 99.0]}}


def test_cellpose_seg_npy(tmp_path):
    masks = _grid_labels()
    np.save(tmp_path / "img_001_seg.npy", _seg_dict(masks), allow_pickle=True)
    np.testing.assert_array_equal(read_seg_npy(tmp_path / "img_001_seg.npy"), masks)
    m = io.open_movie(tmp_path / "img_001_seg.npy")
    assert m.info.format == "cellpose-seg" and m.info.kind == "labels"
    np.testing.assert_array_equal(m[0], masks)


class _RunsCode:
    def __init__(self, sentinel):
        self.sentinel = sentinel

    def __reduce__(self):
        return (os.system, (f"touch {self.sentinel}",))


def test_cellpose_pickle_that_runs_code_is_refused(tmp_path):
    sentinel = tmp_path / "pwned"
    evil = _seg_dict(_grid_labels())
    evil["model_path"] = _RunsCode(sentinel)
    np.save(tmp_path / "evil_seg.npy", np.array(evil, dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match=r"refusing to load .*(posix|os|nt)\.system"):
        io.open_movie(tmp_path / "evil_seg.npy")
    assert not sentinel.exists()
    # the same file loaded with numpy's pickle would have run the command
    np.load(tmp_path / "evil_seg.npy", allow_pickle=True)
    assert sentinel.exists()


def test_pickle_that_is_not_cellpose(tmp_path):
    np.save(tmp_path / "list.npy", np.array([[1, 2], "a"], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="not a Cellpose _seg.npy file.*ndarray|list"):
        io.open_movie(tmp_path / "list.npy")
    np.save(tmp_path / "x_seg.npy", {"outlines": np.zeros((4, 4))}, allow_pickle=True)
    with pytest.raises(ValueError, match="no 'masks' entry"):
        io.open_movie(tmp_path / "x_seg.npy")
    (tmp_path / "junk_seg.npy").write_bytes(b"\x93NUMPY\x01\x00" + b"garbage" * 20)
    with pytest.raises(ValueError, match="junk_seg.npy"):
        io.open_movie(tmp_path / "junk_seg.npy")


def test_cellpose_folder_uses_masks_only(tmp_path):
    import skimage.io

    frames = [_grid_labels(offset=k) for k in range(3)]
    for k, f in enumerate(frames):
        name = f"img_{k + 1}"
        tifffile.imwrite(tmp_path / f"{name}.tif", (f * 37 % 251).astype(np.uint8))  # raw
        skimage.io.imsave(tmp_path / f"{name}_cp_outlines.png", (f % 2 * 255).astype(np.uint8),
                          check_contrast=False)
        np.save(tmp_path / f"{name}_seg.npy", _seg_dict(f), allow_pickle=True)
        if k != 1:  # masks PNG for two of three images: the _seg.npy stands in for the other
            skimage.io.imsave(tmp_path / f"{name}_cp_masks.png", f, check_contrast=False)
    files = io.frame_files(tmp_path)
    assert [p.name for p in files] == ["img_1_cp_masks.png", "img_2_seg.npy",
                                       "img_3_cp_masks.png"]
    movie = io.read_frames(tmp_path)
    np.testing.assert_array_equal(movie, np.stack(frames))


# ----------------------------------------------------------------------------- OME-Zarr


def _ngff_image(root, data, axes, scale, units, version):
    attrs = {"multiscales": [{
        "version": version,
        "axes": [{"name": a, "type": {"t": "time", "c": "channel"}.get(a, "space"),
                  **({"unit": u} if u else {})} for a, u in zip(axes, units, strict=True)],
        "datasets": [{"path": "0", "coordinateTransformations": [
            {"type": "scale", "scale": scale}]}],
    }]}
    arr = root.create_array("0", shape=data.shape, chunks=(1,) * (data.ndim - 2) + data.shape[-2:],
                            dtype=data.dtype)
    arr[...] = data
    return attrs


@pytest.mark.parametrize("zarr_format", [2, 3])
def test_ome_zarr_labels(tmp_path, zarr_format):
    zarr = pytest.importorskip("zarr")
    labels = _movie(4)
    raw = np.random.default_rng(0).integers(0, 4000, (4, 1, 48, 64)).astype(np.uint16)
    path = tmp_path / "movie.ome.zarr"
    root = zarr.open_group(str(path), mode="w", zarr_format=zarr_format)
    version = "0.4" if zarr_format == 2 else "0.5"
    img_attrs = _ngff_image(root, raw, "tcyx", [30.0, 1.0, 0.5, 0.5],
                            ["second", None, "micrometer", "micrometer"], version)
    lab_group = root.create_group("labels")
    cells = lab_group.create_group("cells")
    lab_attrs = _ngff_image(cells, labels, "tyx", [0.5, 500.0, 500.0],
                            ["minute", "nanometer", "nanometer"], version)
    lab_attrs["image-label"] = {"version": version}
    if zarr_format == 3:  # NGFF 0.5 keeps its metadata under "ome"
        root.attrs["ome"] = img_attrs
        lab_group.attrs["ome"] = {"labels": ["cells"]}
        cells.attrs["ome"] = lab_attrs
    else:
        root.attrs.update(img_attrs)
        lab_group.attrs["labels"] = ["cells"]
        cells.attrs.update(lab_attrs)
    m = io.open_movie(path)
    assert m.info.format == "ome-zarr" and m.info.source.endswith("labels/cells")
    assert m.info.pixel_size == pytest.approx(0.5) and m.info.frame_interval == 30.0
    np.testing.assert_array_equal(m.read(), labels)
    # the label image itself can be opened too
    m2 = io.open_movie(path / "labels" / "cells")
    np.testing.assert_array_equal(m2[3], labels[3])


def test_ome_zarr_without_labels(tmp_path):
    zarr = pytest.importorskip("zarr")
    raw = np.random.default_rng(1).integers(0, 4000, (3, 48, 64)).astype(np.uint16)
    path = tmp_path / "raw.ome.zarr"
    root = zarr.open_group(str(path), mode="w", zarr_format=2)
    root.attrs.update(_ngff_image(root, raw, "tyx", [1.0, 0.3, 0.3],
                                  ["second", "micrometer", "micrometer"], "0.4"))
    with pytest.raises(ValueError, match="OME-Zarr image with no labels/ group.*intensit"):
        io.open_movie(path)
    # an OME-Zarr image that holds integer labels itself is read, with a note
    path2 = tmp_path / "labels_as_image.ome.zarr"
    root2 = zarr.open_group(str(path2), mode="w", zarr_format=2)
    root2.attrs.update(_ngff_image(root2, _movie(3), "tyx", [1.0, 0.3, 0.3],
                                   ["second", "micrometer", "micrometer"], "0.4"))
    m = io.open_movie(path2)
    assert m.info.kind == "labels" and any("no labels/ group" in n for n in m.info.notes)
    assert m.info.pixel_size == pytest.approx(0.3)


# ----------------------------------------------------------------------------- bad input


def test_truncated_tiff_is_a_clear_error(tmp_path):
    good = tmp_path / "good.tif"
    tifffile.imwrite(good, _movie(10), compression="zlib", tile=(16, 16))
    data = good.read_bytes()
    for frac in (0.5, 0.97):
        bad = tmp_path / f"bad_{frac}.tif"
        bad.write_bytes(data[: int(len(data) * frac)])
        with pytest.raises(ValueError, match=r"bad_.*(truncated|damaged)"):
            io.read_frames(bad)
    plain = tmp_path / "plain.tif"
    tifffile.imwrite(plain, _movie(10))
    cut = tmp_path / "cut.tif"
    cut.write_bytes(plain.read_bytes()[:-100])
    with pytest.raises(ValueError, match=r"cut.tif.*(truncated|damaged)"):
        io.read_frames(cut)


def test_truncated_tiff_in_a_folder_of_movies_the_others_go_on(tmp_path, capsys):
    from tissuestress.cli import main

    movies = tmp_path / "movies"
    movies.mkdir()
    rng = np.random.default_rng(3)
    from tests._helpers import render_voronoi

    for k in range(3):
        lab = render_voronoi(60, 12, seed=k).labels
        stack = np.stack([lab] * 4).astype(np.uint16)
        tifffile.imwrite(movies / f"m{k}.tif", stack, compression="zlib")
    data = (movies / "m1.tif").read_bytes()
    (movies / "m1.tif").write_bytes(data[: len(data) // 2])
    del rng
    code = main(["infer", str(movies), "-o", str(tmp_path / "out"), "--n-boot", "0",
                 "--no-figures", "--quiet", "--min-edges", "3"])
    out = capsys.readouterr().out
    assert code == 1
    assert "2 done" in out and "1 failed" in out
    assert "FAILED m1" in out and "truncated" in out
    assert (tmp_path / "out" / "m0" / "summary.json").exists()
    assert (tmp_path / "out" / "m2" / "summary.json").exists()
    assert not (tmp_path / "out" / "m1" / "summary.json").exists()


def test_changing_frame_size(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    tifffile.imwrite(folder / "t_1.tif", _grid_labels(48, 64))
    tifffile.imwrite(folder / "t_2.tif", _grid_labels(48, 64))
    tifffile.imwrite(folder / "t_10.tif", _grid_labels(40, 64))
    with pytest.raises(ValueError, match=r"different shapes: t_1.tif is 48x64, t_10.tif is 40x64"):
        io.open_movie(folder)
    one = tmp_path / "pages.tif"
    with tifffile.TiffWriter(one) as tw:
        tw.write(_grid_labels(48, 64))
        tw.write(_grid_labels(40, 64))
    with pytest.raises(ValueError, match="changing frame size"):
        io.open_movie(one)


def test_16_bit_image_with_65535_labels(tmp_path):
    from tissuestress.junctions import graph

    # 65,535 square cells of 4 x 4 px with ids 1..65535 (the largest uint16) and one
    # background square (0)
    r, c = np.mgrid[0:1024, 0:1024]
    lab = ((r // 4) * 256 + (c // 4)).astype(np.int64)
    lab = np.where(lab == 0, 0, lab).astype(np.uint16)
    lab[:4, :4] = 0
    assert lab.max() == 65535 and lab.dtype == np.uint16
    tifffile.imwrite(tmp_path / "many.tif", lab, compression="zlib")
    m = io.open_movie(tmp_path / "many.tif")
    frame = m[0]
    assert frame.dtype == np.int32 and frame.max() == 65535
    assert np.unique(frame).size == 65536  # 65,535 cells + background
    g = graph.extract(frame, refine=False)
    assert g.n_cells == 65535
    # a grid of squares: every interior cell has 4 edges, each shared by two cells
    assert g.n_edges > 2 * 65535 * 0.97


def test_untracked_label_ids_are_fine(tmp_path):
    """Frames whose ids are not tracked (renumbered every frame) give the same edge table."""
    from tests._helpers import render_voronoi
    from tissuestress.junctions import graph

    lab = render_voronoi(80, 10, seed=5).labels
    rng = np.random.default_rng(0)
    perm = np.concatenate([[0], rng.permutation(np.arange(1, lab.max() + 1)) + 1000])
    movie = np.stack([lab, perm[lab]]).astype(np.uint32)
    tifffile.imwrite(tmp_path / "untracked.tif", movie)
    table = graph.edge_table(io.open_movie(tmp_path / "untracked.tif"))
    a = table[table.frame == 0].sort_values(["x0", "y0", "x1", "y1"])
    b = table[table.frame == 1].sort_values(["x0", "y0", "x1", "y1"])
    np.testing.assert_allclose(a[["length", "angle"]].to_numpy(), b[["length", "angle"]].to_numpy())
    assert not set(a.cell_i) & set(b.cell_i)  # the ids really differ


def test_tiff_with_two_stack_axes_and_planar_pages(tmp_path):
    p = tmp_path / "tc.tif"
    tifffile.imwrite(p, _movie(6).reshape(3, 2, 48, 64), imagej=True,
                     metadata={"axes": "TCYX"})
    with pytest.raises(ValueError, match="more than one stack axis.*C=2"):
        io.open_movie(p)
    q = tmp_path / "three.tif"
    tifffile.imwrite(q, _movie(3))  # one planar 'RGB' page by tifffile's default
    np.testing.assert_array_equal(io.read_frames(q), _movie(3))


# ----------------------------------------------------------------------------- parallel frames


def test_frames_in_threads_give_the_serial_edge_table(tmp_path):
    """Frame parallelism in one process: the reader and the numba kernels (compiled with
    ``nogil=True``) used from 2 threads give exactly the serial result."""
    import pandas as pd

    from tests._helpers import render_voronoi
    from tissuestress.junctions import graph
    from tissuestress.junctions import graph_kernels as K

    for kernel in (K.fill_lines, K.find_corners, K.trace_paths):
        assert kernel.targetoptions.get("nogil") is True, kernel
    frames = np.stack([render_voronoi(150, 10, seed=s).labels for s in range(6)])
    tifffile.imwrite(tmp_path / "m.tif", frames.astype(np.uint16), compression="zlib")
    movie = io.open_movie(tmp_path / "m.tif")

    def rows(i):
        return graph.to_table(graph.extract(movie[i]), frame=int(movie.frame_numbers[i]))

    serial = pd.concat([rows(i) for i in range(len(movie))], ignore_index=True)
    with ThreadPoolExecutor(2) as ex:
        threaded = pd.concat(list(ex.map(rows, range(len(movie)))), ignore_index=True)
    pd.testing.assert_frame_equal(serial, threaded)
    assert serial.frame.nunique() == 6


def test_cli_reads_a_cellpose_folder_as_one_movie(tmp_path, capsys):
    """A folder of Cellpose results (raw images, *_seg.npy, *_cp_masks.png, outlines) is one
    movie whose frames are the masks."""
    import json

    import skimage.io

    from tests._helpers import render_voronoi
    from tissuestress.cli import main

    folder = tmp_path / "cellpose"
    folder.mkdir()
    for k in range(4):
        lab = render_voronoi(80, 12, seed=k).labels.astype(np.uint16)
        tifffile.imwrite(folder / f"img_{k}.tif", (lab * 37 % 251).astype(np.uint8))
        np.save(folder / f"img_{k}_seg.npy", _seg_dict(lab), allow_pickle=True)
        skimage.io.imsave(folder / f"img_{k}_cp_outlines.png", (lab % 2 * 255).astype(np.uint8),
                          check_contrast=False)
        if k % 2:
            skimage.io.imsave(folder / f"img_{k}_cp_masks.png", lab, check_contrast=False)
    code = main(["infer", str(folder), "-o", str(tmp_path / "out"), "--n-boot", "0",
                 "--no-figures", "--quiet", "--min-edges", "3"])
    assert code == 0, capsys.readouterr()
    summary = json.loads((tmp_path / "out" / "cellpose" / "summary.json").read_text())
    assert summary["n_frames"] == 4 and summary["read"]["kind"] == "labels"


def test_tiff_frames_read_from_two_threads_are_exact(tmp_path):
    """Regression: decoding ImageJ TIFF frames outside the source's lock raced (empty or
    wrong frames in most runs of this loop); every frame read from 2 threads equals the file."""
    rng = np.random.default_rng(0)
    frames = rng.integers(1, 200, (12, 300, 300)).astype(np.uint16)
    path = tmp_path / "m.tif"
    tifffile.imwrite(path, frames, imagej=True, metadata={"axes": "TYX"})
    for _ in range(10):
        movie = io.open_movie(path, kind="labels")
        with ThreadPoolExecutor(2) as ex:
            got = list(ex.map(lambda t, m=movie: m[t], range(len(movie))))
        for a, b in zip(got, frames, strict=True):
            np.testing.assert_array_equal(a, b)


def test_movie_select_takes_the_files_frames(tmp_path):
    """``Movie.select`` picks frames by the file's indices (also from a selected view), keeps
    the timing of those frames, and refuses frames outside the file."""
    movie = _movie()
    p = tmp_path / "sel.tif"
    tifffile.imwrite(p, movie, imagej=True, metadata={"axes": "TYX", "finterval": 2.0})
    with io.open_movie(p) as m:
        sub = m.select(range(1, 3))
        np.testing.assert_array_equal(sub.read(), movie[1:3])
        np.testing.assert_array_equal(sub.frame_numbers, [1, 2])
        np.testing.assert_array_equal(sub.select(slice(0, 2)).read(), movie[0:2])
        with pytest.raises(ValueError, match="out of the movie"):
            m.select(range(0, len(movie) + 1))
