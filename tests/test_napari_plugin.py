"""Tests of the napari plugin (plugins/napari_tissuestress): manifest, reader, sample, widgets.

Viewer tests run offscreen (tests/conftest.py sets QT_QPA_PLATFORM=offscreen without a
DISPLAY) with napari's ``make_napari_viewer_proxy`` fixture; the synthetic movies are rendered
here by nearest-centre Voronoi assignment, independently of tissuestress.sim.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

napari = pytest.importorskip("napari")
npe2 = pytest.importorskip("npe2")
pytest.importorskip("pytestqt")

from napari_tissuestress import _core, _reader, _sample_data  # noqa: E402

MANIFEST = Path(_core.__file__).with_name("napari.yaml")
WAIT_MS = 60_000


# ----------------------------------------------------------------------------- helpers


def voronoi_movie(n_frames=4, shape=(96, 112), n_cells=45, shear=0.08, seed=1):
    """(T, H, W) int32 labels 1..n: nearest-centre Voronoi of jittered centres, sheared in t.

    Frame t moves every centre by ``shear * t * (row - H/2)`` along the columns (simple
    shear); every pixel belongs to a cell (gapless labels, no boundary pixels).
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    h, w = shape
    side = int(np.ceil(np.sqrt(n_cells)))
    gy, gx = np.meshgrid((np.arange(side) + 0.5) * h / side, (np.arange(side) + 0.5) * w / side,
                         indexing="ij")
    centres = np.column_stack([gy.ravel(), gx.ravel()])[:n_cells]
    centres += rng.uniform(-0.3, 0.3, centres.shape) * np.array([h, w]) / side
    rr, cc = np.mgrid[0:h, 0:w]
    pix = np.column_stack([rr.ravel(), cc.ravel()]).astype(float)
    frames = []
    for t in range(n_frames):
        c = centres.copy()
        c[:, 1] += shear * t * (c[:, 0] - h / 2)
        _, idx = cKDTree(c).query(pix)
        frames.append((idx + 1).reshape(h, w).astype(np.int32))
    return np.stack(frames)


def skeleton_of(labels):
    """Binary junction lines (1 px wide) drawn where a pixel differs from its right/down pixel."""
    lines = np.zeros(labels.shape, bool)
    lines[:, :-1] |= labels[:, :-1] != labels[:, 1:]
    lines[:-1, :] |= labels[:-1, :] != labels[1:, :]
    return lines


@pytest.fixture
def errors(monkeypatch):
    """Record the messages the widgets send to napari's show_error / show_warning."""
    from napari_tissuestress import _widgets

    got = {"error": [], "warning": []}
    monkeypatch.setattr(_widgets, "show_error", lambda m: got["error"].append(str(m)))
    monkeypatch.setattr(_widgets, "show_warning", lambda m: got["warning"].append(str(m)))
    return got


@pytest.fixture
def plugin_registered():
    """Make sure napari's plugin manager knows the manifest (entry point or direct register)."""
    pm = npe2.PluginManager.instance()
    if "tissuestress" not in pm.iter_manifests() and "tissuestress" not in {
        m.name for m in pm.iter_manifests()
    }:
        pm.register(npe2.PluginManifest.from_file(MANIFEST))
    return pm


def _graph():
    return pytest.importorskip("tissuestress.graph")


# ----------------------------------------------------------------------------- manifest


def test_manifest_validates_and_names_resolve():
    manifest = npe2.PluginManifest.from_file(MANIFEST)
    assert manifest.name == "tissuestress"
    commands = manifest.contributions.commands
    assert {c.id for c in commands} >= {
        "tissuestress.get_reader", "tissuestress.sample_movie",
        "tissuestress.junctions_widget", "tissuestress.stress_widget",
    }
    for command in commands:
        assert command.id.startswith("tissuestress.")
        module, attr = command.python_name.split(":")
        assert callable(getattr(importlib.import_module(module), attr)), command.python_name
    referenced = (
        [r.command for r in manifest.contributions.readers]
        + [w.command for w in manifest.contributions.widgets]
        + [s.command for s in manifest.contributions.sample_data]
    )
    assert set(referenced) <= {c.id for c in commands}


def test_plugin_discovered_through_entry_point():
    from importlib.metadata import entry_points

    eps = [ep for ep in entry_points(group="napari.manifest") if ep.name == "tissuestress"]
    if not eps:
        pytest.skip("entry point napari.manifest:tissuestress not installed (pyproject)")
    pm = npe2.PluginManager.instance()
    pm.discover()
    manifest = pm.get_manifest("tissuestress")
    assert Path(manifest.package_metadata and MANIFEST).exists()
    assert {w.display_name for w in manifest.contributions.widgets} == {"Junctions", "Stress"}


def test_init_imports_no_qt():
    import subprocess
    import sys

    code = (
        "import sys, napari_tissuestress, napari_tissuestress._reader, "
        "napari_tissuestress._sample_data, napari_tissuestress._core;"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('PyQt6', 'PyQt5', 'PySide6', "
        "'qtpy', 'napari')]; print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


# ----------------------------------------------------------------------------- core


def test_rowcol_is_minus_y_x():
    xy = np.array([[3.0, -2.0], [0.5, -10.25], [7.0, 0.0]])
    np.testing.assert_array_equal(_core.rowcol(xy), [[2.0, 3.0], [10.25, 0.5], [0.0, 7.0]])


def test_vertex_points_prepends_frames_and_keeps_order():
    g0 = SimpleNamespace(vertices=np.array([[1.0, -2.0], [3.0, -4.0]]))
    g1 = SimpleNamespace(vertices=np.zeros((0, 2)))
    g2 = SimpleNamespace(vertices=np.array([[5.0, -6.0]]))
    pts = _core.vertex_points([(0, g0), (1, g1), (4, g2)], is_2d=False)
    np.testing.assert_array_equal(pts, [[0, 2, 1], [0, 4, 3], [4, 6, 5]])
    assert _core.vertex_points([(0, g1)], is_2d=True).shape == (0, 2)


def _table(rows):
    cols = ["frame", "x0", "y0", "x1", "y1", "length", "angle", "interior"]
    return pd.DataFrame(rows, columns=cols)


def test_edge_vectors_reach_both_endpoints():
    table = _table([[2, 1.0, -1.0, 4.0, -5.0, 5.0, 306.87 % 180, True],
                    [3, 0.0, 0.0, 0.0, -3.0, 3.0, 90.0, False]])
    vec = _core.edge_vectors(table, is_2d=False)
    start, end = vec[:, 0], vec[:, 0] + vec[:, 1]
    np.testing.assert_allclose(start, [[2, 1, 1], [3, 0, 0]])
    np.testing.assert_allclose(end, [[2, 5, 4], [3, 3, 0]])
    # chord length of the vector equals the table's length (pixel units)
    np.testing.assert_allclose(np.linalg.norm(vec[:, 1], axis=1), table["length"])
    # a pixel size divides back to pixels
    scaled = table.copy()
    scaled[["x0", "y0", "x1", "y1"]] *= 0.25
    np.testing.assert_allclose(_core.edge_vectors(scaled, False, pixel_size=0.25), vec)


def test_edge_colors_grey_border_and_periodic_orientation():
    table = _table([
        [0, 0, 0, 1, 0, 1.0, 0.0, True],
        [0, 0, 0, 1, 0, 9.0, 179.9, True],
        [0, 0, 0, 1, 0, 5.0, 90.0, False],
    ])
    by_len = _core.edge_colors(table, "length")
    np.testing.assert_array_equal(by_len[2], _core.BORDER_RGBA)
    assert not np.allclose(by_len[0], by_len[1])  # shortest vs longest interior edge
    by_ang = _core.edge_colors(table, "orientation")
    assert np.abs(by_ang[0] - by_ang[1]).max() < 0.02  # 0° and 179.9° are the same orientation
    with pytest.raises(ValueError, match="color_by"):
        _core.edge_colors(table, "tension")


def test_layer_movie_validation():
    movie, is_2d = _core.layer_movie(np.ones((5, 6), np.uint16))
    assert movie.shape == (1, 5, 6) and is_2d
    movie, is_2d = _core.layer_movie([np.zeros((2, 5, 6), np.int64), np.zeros((2, 2, 3))])
    assert movie.shape == (2, 5, 6) and not is_2d
    with pytest.raises(ValueError, match="4 dimensions"):
        _core.layer_movie(np.zeros((2, 2, 5, 6), np.int32), "z-stack")
    with pytest.raises(ValueError, match="non-integer"):
        _core.layer_movie(np.full((5, 6), 0.5), "intensity")


# ----------------------------------------------------------------------------- reader


def test_reader_label_stack_skeleton_and_folder(tmp_path):
    import tifffile
    from skimage.io import imsave

    movie = voronoi_movie(n_frames=3)
    tifffile.imwrite(tmp_path / "movie.tif", movie, photometric="minisblack")
    reader = _reader.get_reader(str(tmp_path / "movie.tif"))
    assert reader is not None
    [(data, kwargs, kind)] = reader(str(tmp_path / "movie.tif"))
    assert kind == "labels" and kwargs["metadata"]["kind"] == "labels"
    np.testing.assert_array_equal(data, movie)

    # a binary skeleton image becomes labels with one id per enclosed cell
    skel = skeleton_of(movie[0])
    imsave(tmp_path / "skeleton.png", (skel * 255).astype(np.uint8), check_contrast=False)
    [(labels, kwargs, _)] = _reader.read_segmentation(str(tmp_path / "skeleton.png"))
    assert kwargs["metadata"]["kind"] == "skeleton"
    assert labels.ndim == 2  # one frame -> a 2-D layer
    assert np.all(labels[skel] == 0)
    n_inside = len(np.unique(labels[labels > 0]))
    assert abs(n_inside - len(np.unique(movie[0]))) <= 2  # outside region may be dropped

    # a folder of frames, natural order
    folder = tmp_path / "frames"
    folder.mkdir()
    for t in (2, 0, 1):
        tifffile.imwrite(folder / f"t_{t}.tif", movie[t])
    [(stack, _, _)] = _reader.get_reader(str(folder))(str(folder))
    np.testing.assert_array_equal(stack, movie)

    assert _reader.get_reader(str(tmp_path / "notes.txt")) is None


def test_reader_rejects_intensity_image(tmp_path):
    import tifffile

    tifffile.imwrite(tmp_path / "raw.tif", np.random.default_rng(0).random((20, 20)))
    with pytest.raises(ValueError, match="raw.tif.*not a segmentation|raw.tif.*non-integer"):
        _reader.read_segmentation(str(tmp_path / "raw.tif"))


def test_viewer_opens_with_plugin(make_napari_viewer_proxy, plugin_registered, tmp_path):
    import tifffile

    movie = voronoi_movie(n_frames=2)
    tifffile.imwrite(tmp_path / "movie.tif", movie, photometric="minisblack")
    viewer = make_napari_viewer_proxy()
    layers = viewer.open(str(tmp_path / "movie.tif"), plugin="tissuestress")
    assert len(viewer.layers) == 1 and len(layers) == 1
    assert isinstance(viewer.layers[0], napari.layers.Labels)
    np.testing.assert_array_equal(viewer.layers[0].data, movie)


# ----------------------------------------------------------------------------- sample


def test_sample_data():
    folder = _sample_data.sample_folder()
    if folder is None:
        pytest.skip("sample_data/movie.tif not produced yet")
    [(data, kwargs, kind)] = _sample_data.simulated_movie()
    assert kind == "labels" and data.ndim == 3 and data.shape[0] >= 3
    assert np.issubdtype(data.dtype, np.integer) and data.max() > 10
    truth = kwargs["metadata"].get("ground_truth")
    assert truth is not None, "sample_data/stress.csv missing"
    assert len(truth) == data.shape[0]


def test_sample_missing_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("TISSUESTRESS_SAMPLE_DATA", str(tmp_path))
    monkeypatch.setattr(_sample_data, "__file__", str(tmp_path / "a" / "b" / "x.py"))
    import tissuestress

    monkeypatch.setattr(tissuestress, "__file__", str(tmp_path / "c" / "__init__.py"))
    with pytest.raises(FileNotFoundError, match="TISSUESTRESS_SAMPLE_DATA"):
        _sample_data.simulated_movie()
