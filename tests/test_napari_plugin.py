"""Tests of the napari plugin (plugins/napari_tissuestress): manifest, reader, sample, widgets.

Viewer tests run offscreen (tests/conftest.py sets QT_QPA_PLATFORM=offscreen without a
DISPLAY) with napari's ``make_napari_viewer_proxy`` fixture; the synthetic movies are rendered
here by nearest-centre Voronoi assignment, independently of tissuestress.sim.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

napari = pytest.importorskip("napari")
npe2 = pytest.importorskip("npe2")
pytest.importorskip("pytestqt")

from napari_tissuestress import core as _core  # noqa: E402
from napari_tissuestress import reader as _reader  # noqa: E402
from napari_tissuestress import samples as _sample_data  # noqa: E402

from tests._helpers import voronoi_movie  # noqa: E402

MANIFEST = Path(_core.__file__).with_name("napari.yaml")
WAIT_MS = 60_000


# ----------------------------------------------------------------------------- helpers


def skeleton_of(labels):
    """Binary junction lines (1 px wide) drawn where a pixel differs from its right/down pixel."""
    lines = np.zeros(labels.shape, bool)
    lines[:, :-1] |= labels[:, :-1] != labels[:, 1:]
    lines[:-1, :] |= labels[:-1, :] != labels[1:, :]
    return lines


@pytest.fixture
def errors(monkeypatch):
    """Record the messages the widgets send to napari's show_error / show_warning."""
    from napari_tissuestress import widgets as _widgets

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
    return pytest.importorskip("tissuestress.junctions.graph")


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
    from_file = npe2.PluginManifest.from_file(MANIFEST)
    assert [c.id for c in manifest.contributions.commands] == [
        c.id for c in from_file.contributions.commands
    ]
    assert {w.display_name for w in manifest.contributions.widgets} == {"Junctions", "Stress"}
    # napari finds our reader for a .tif and for a folder among its readers
    readers = [r.command for r in pm.iter_compatible_readers(["movie.tif"])]
    assert "tissuestress.get_reader" in readers
    folder = [r.command for r in pm.iter_compatible_readers([str(MANIFEST.parent)])]
    assert "tissuestress.get_reader" in folder


def test_init_imports_no_qt():
    import subprocess
    import sys

    code = (
        "import sys, napari_tissuestress, napari_tissuestress.reader, "
        "napari_tissuestress.samples, napari_tissuestress.core;"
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
        _core.edge_colors(table, "pressure")
    # by tension: every edge with a tension is coloured (border ones too), NaN is grey, and
    # without a tension column everything is grey
    np.testing.assert_array_equal(_core.edge_colors(table, "tension"),
                                  [_core.BORDER_RGBA] * 3)
    table["tension"] = [0.5, np.nan, 1.5]
    by_t = _core.edge_colors(table, "tension")
    np.testing.assert_array_equal(by_t[1], _core.BORDER_RGBA)
    assert not np.allclose(by_t[0], by_t[2]) and not np.allclose(by_t[2], _core.BORDER_RGBA)


def test_layer_movie_validation():
    movie, is_2d = _core.layer_movie(np.ones((5, 6), np.uint16))
    assert movie.shape == (1, 5, 6) and is_2d
    data = np.ones((2, 5, 6), np.int32)  # already the library's dtype: must still be copied
    movie, _ = _core.layer_movie(data)
    assert not np.shares_memory(movie, data)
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
    params = kwargs["metadata"].get("params")
    if params and "pixel_size" in params:
        assert kwargs["scale"] == (1.0, params["pixel_size"], params["pixel_size"])
        # labels are cell index + 1 (params.json): ids fit the number of cells
        assert data.max() <= params["n_cells"]


def test_sample_through_stress_widget(make_napari_viewer_proxy, qtbot, errors):
    """The bundled sample end to end: opened from napari's sample menu, then the Stress widget
    correlates C*(t) with the ground-truth shear stresses of the sample."""
    if _sample_data.sample_folder() is None:
        pytest.skip("sample_data/movie.tif not produced yet")
    _graph()
    from napari_tissuestress.widgets import StressWidget

    npe2.PluginManager.instance()  # make sure the plugin is known (entry point)
    viewer = make_napari_viewer_proxy()
    viewer.open_sample("tissuestress", "simulated_movie")
    [layer] = viewer.layers
    n = layer.data.shape[0]
    widget = _dock(viewer, StressWidget(viewer))
    assert widget.pixel_size.value == pytest.approx(layer.scale[-1], abs=1e-4)
    widget.n_boot.value = 0
    _run(qtbot, widget)
    assert errors["error"] == []
    assert widget.frames_table.rowCount() == n
    truth = _core.ground_truth_stress(layer.metadata["ground_truth"])
    assert set(widget.result.stress) == set(truth.columns) - {"frame", "gamma"}
    # R(σ, C*) reported for the truth equals a Pearson correlation computed here
    used = widget.result.frames["used"].to_numpy()
    sig = truth.set_index("frame").loc[widget.result.frames["frame"][used], "sigma_xy"]
    r = np.corrcoef(sig.to_numpy(), widget.result.c_star)[0, 1]
    assert widget.result.stress["sigma_xy"].r_sigma_c_star == pytest.approx(r, abs=1e-9)
    assert "R(σ, C*)" in widget.status.text()
    # beside it, the trend-robust test of that correlation (first differences), as the CLI's
    t = widget.bundle.summary["stress"]["sigma_xy"]["r_sigma_c_star_test"]
    assert f"first differences: R = {t['r_diff']:.2f}, p = {t['p_value']:.2g}" in \
        widget.status.text()
    # the significance verdict is a line of its own: the sample movie carries a stress signal
    assert widget.result.p_value < 0.01
    assert f"verdict: {widget.result.verdict}" in widget.status.text().splitlines()
    # the stress map: a layer colouring each cell by its window's local C* (binned levels)
    local = widget.bundle.local
    img = np.asarray(widget.map_layer.data)
    assert img.shape == layer.data.shape and img.max() >= 1
    from tissuestress.stress import stressmap

    cells = stressmap.cell_values(widget.table, local)
    one = cells[(cells.frame == n - 1) & cells.c_star.notna()].iloc[0]
    level = widget.map_layer.metadata["level_c_star"]
    lo, hi = widget.map_layer.metadata["c_star_range"]
    got = level[img[n - 1][np.asarray(layer.data[n - 1]) == one.cell] - 1]
    assert np.allclose(got, one.c_star, atol=(hi - lo) / len(level))


def test_sample_missing_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("TISSUESTRESS_SAMPLE_DATA", str(tmp_path))
    monkeypatch.setattr(_sample_data, "__file__", str(tmp_path / "a" / "b" / "x.py"))
    with pytest.raises(FileNotFoundError, match="TISSUESTRESS_SAMPLE_DATA"):
        _sample_data.simulated_movie()


# ----------------------------------------------------------------------------- widgets


def _dock(viewer, widget):
    viewer.window.add_dock_widget(widget)
    widget.reset_choices()
    return widget


def _run(qtbot, widget):
    worker = widget.run()
    assert worker is not None, "the widget refused to run"
    with qtbot.waitSignal(worker.finished, timeout=WAIT_MS):
        pass
    return worker


def test_junctions_current_frame_matches_extract(make_napari_viewer_proxy, qtbot, errors):
    graph = _graph()
    from napari_tissuestress.widgets import JunctionsWidget

    movie = voronoi_movie(n_frames=3)
    viewer = make_napari_viewer_proxy()
    layer = viewer.add_labels(movie, name="cells", scale=(1, 0.5, 0.5))
    viewer.dims.set_current_step(0, 2)
    widget = _dock(viewer, JunctionsWidget(viewer))
    assert widget.layer_combo.value.name == "cells"
    _run(qtbot, widget)
    assert [la.name for la in viewer.layers] == ["cells", "cells vertices", "cells edges"]
    points, vectors = viewer.layers["cells vertices"], viewer.layers["cells edges"]

    g = graph.extract(movie[2], refine=True)
    expected = np.column_stack([np.full(g.n_vertices, 2.0), -g.vertices[:, 1], g.vertices[:, 0]])
    np.testing.assert_allclose(points.data, expected)
    assert vectors.data.shape == (g.n_edges, 2, 3)
    # each vector runs from vertex v0 to vertex v1 of the graph, in (t, row, col)
    np.testing.assert_allclose(vectors.data[:, 0], expected[g.edges[:, 0]])
    np.testing.assert_allclose(vectors.data[:, 0] + vectors.data[:, 1], expected[g.edges[:, 1]])
    # the edge table is the layer's features, and it is graph.to_table of that frame plus the
    # tensions of force inference ("infer tensions" is on by default)
    from tissuestress.stress import forces

    feats = vectors.features
    pd.testing.assert_frame_equal(feats.drop(columns=["tension"]), graph.to_table(g, frame=2),
                                  check_dtype=False)
    np.testing.assert_allclose(feats["tension"], forces.infer(g, warn=False).tension)
    # the derived layers overlay the labels: same scale
    np.testing.assert_allclose(points.scale, layer.scale)
    np.testing.assert_allclose(vectors.scale, layer.scale)
    # border edges are grey, interior ones coloured
    border = ~vectors.features["interior"].to_numpy()
    assert border.any() and (~border).any()
    np.testing.assert_allclose(vectors.edge_color[border], [_core.BORDER_RGBA] * border.sum())
    assert not np.allclose(vectors.edge_color[~border], _core.BORDER_RGBA)
    # recolouring by orientation changes the interior colours only
    before = vectors.edge_color.copy()
    widget.color_combo.value = "orientation"
    np.testing.assert_allclose(vectors.edge_color[border], before[border])
    assert not np.allclose(vectors.edge_color[~border], before[~border])
    # colour by tension: junctions with an inferred tension get magma colours
    widget.color_combo.value = "tension"
    has = np.isfinite(feats["tension"].to_numpy())
    grey = np.tile(_core.BORDER_RGBA, ((~has).sum(), 1))  # (0, 4) when every tension is inferred
    np.testing.assert_allclose(vectors.edge_color[~has].reshape(-1, 4), grey)
    assert has.any() and not np.allclose(vectors.edge_color[has], _core.BORDER_RGBA)
    assert errors["error"] == []


def test_junctions_all_frames_and_2d(make_napari_viewer_proxy, qtbot, errors):
    graph = _graph()
    from napari_tissuestress.widgets import JunctionsWidget

    movie = voronoi_movie(n_frames=3)
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(movie, name="movie")
    widget = _dock(viewer, JunctionsWidget(viewer))
    widget.frames_combo.value = "all frames"
    _run(qtbot, widget)
    points = viewer.layers["movie vertices"]
    graphs = [graph.extract(f) for f in movie]
    counts = np.bincount(points.data[:, 0].astype(int), minlength=3)
    np.testing.assert_array_equal(counts, [g.n_vertices for g in graphs])
    np.testing.assert_array_equal(points.features["frame"], points.data[:, 0])
    table = viewer.layers["movie edges"].features
    np.testing.assert_array_equal(np.bincount(table["frame"]), [g.n_edges for g in graphs])

    # a 2-D layer (one frame) gives 2-D layers; running again replaces, not duplicates
    viewer.add_labels(movie[1], name="single")
    widget.reset_choices()
    widget.layer_combo.value = viewer.layers["single"]
    _run(qtbot, widget)
    _run(qtbot, widget)
    assert [la.name for la in viewer.layers].count("single vertices") == 1
    assert viewer.layers["single vertices"].data.shape == (graphs[1].n_vertices, 2)
    assert viewer.layers["single edges"].data.shape == (graphs[1].n_edges, 2, 2)
    assert errors["error"] == []


def test_junctions_degenerate_single_cell(make_napari_viewer_proxy, qtbot, errors):
    """One cell on background: no junctions. Empty layers and a warning, not a crash."""
    _graph()
    from napari_tissuestress.widgets import JunctionsWidget

    frame = np.zeros((40, 40), np.int32)
    frame[10:30, 10:30] = 7
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(frame, name="one")
    widget = _dock(viewer, JunctionsWidget(viewer))
    _run(qtbot, widget)
    assert len(viewer.layers["one edges"].data) == 0
    assert errors["warning"], "an empty graph must say why"
    assert errors["error"] == []


def test_message_for_image_and_other_layers():
    from napari_tissuestress.widgets import labels_movie

    raw = (np.random.default_rng(0).random((3, 30, 30)) * 4000).astype(np.uint16)
    msg = labels_movie(napari.layers.Image(raw, name="raw"))
    assert isinstance(msg, str) and "'raw' is a Image layer" in msg
    assert "Convert to Labels" in msg
    msg = labels_movie(napari.layers.Points(np.zeros((2, 2)), name="pts"))
    assert "'pts' is a Points layer" in msg and "Labels layer" in msg
    assert "No layer" in labels_movie(None)
    movie, is_2d = labels_movie(napari.layers.Labels(np.ones((4, 5), np.int32)))
    assert movie.shape == (1, 4, 5) and is_2d


def test_widgets_reject_non_labels_layer(make_napari_viewer_proxy, errors):
    """The widget path: a Points layer chosen instead of labels; nothing runs, one message."""
    from napari_tissuestress.widgets import JunctionsWidget, StressWidget

    viewer = make_napari_viewer_proxy()
    viewer.add_points(np.array([[1.0, 2.0], [3.0, 4.0]]), name="spots")
    for cls in (JunctionsWidget, StressWidget):
        widget = _dock(viewer, cls(viewer))
        widget.layer_combo.value = viewer.layers["spots"]
        assert widget.run() is None
        assert "'spots' is a Points layer" in widget.status.text()
    assert len(viewer.layers) == 1
    assert len(errors["error"]) == 2


@pytest.mark.gl
@pytest.mark.skipif(os.environ.get("QT_QPA_PLATFORM") == "offscreen",
                    reason="Image layers need a GL context (run under xvfb-run)")
def test_widgets_reject_image_layer(make_napari_viewer_proxy, errors):
    from napari_tissuestress.widgets import JunctionsWidget, StressWidget

    viewer = make_napari_viewer_proxy()
    viewer.add_image(np.random.default_rng(0).random((3, 30, 30)), name="raw")
    for cls in (JunctionsWidget, StressWidget):
        widget = _dock(viewer, cls(viewer))
        widget.layer_combo.value = viewer.layers["raw"]
        assert widget.run() is None
    assert len(viewer.layers) == 1
    assert len(errors["error"]) == 2
    assert all("'raw' is a Image layer" in m and "Labels" in m for m in errors["error"])


def test_stress_rejects_too_few_frames(make_napari_viewer_proxy, errors):
    from napari_tissuestress.widgets import StressWidget

    viewer = make_napari_viewer_proxy()
    viewer.add_labels(voronoi_movie(n_frames=2), name="short")
    widget = _dock(viewer, StressWidget(viewer))
    assert widget.run() is None
    assert len(errors["error"]) == 1 and "2 frame(s)" in errors["error"][0]
    assert "at least 3 frames" in errors["error"][0]


def test_stress_widget_end_to_end(make_napari_viewer_proxy, qtbot, errors, tmp_path):
    graph = _graph()
    inference = pytest.importorskip("tissuestress.stress.inference")
    edges = pytest.importorskip("tissuestress.junctions.edges")
    from napari_tissuestress.widgets import StressWidget

    movie = voronoi_movie(n_frames=5, shear=0.1)
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(movie, name="tissue")
    widget = _dock(viewer, StressWidget(viewer))
    widget.n_boot.value = 20
    _run(qtbot, widget)
    assert errors["error"] == []
    assert widget.progress.value() == widget.progress.maximum() == len(movie) + 1

    # the same numbers as the library called directly
    table = graph.edge_table(movie)
    pd.testing.assert_frame_equal(widget.table, table)
    direct = inference.infer(table, delta_omega=18.0, n_boot=20, seed=0)
    assert widget.result.l_star == direct.l_star
    assert widget.result.omega_star == direct.omega_star
    np.testing.assert_allclose(widget.result.c_star, direct.c_star)

    # the frames table of the dock lists C*(t)
    assert widget.frames_table.rowCount() == len(movie)
    shown = [float(widget.frames_table.item(i, 1).text()) for i in range(len(movie))]
    np.testing.assert_allclose(shown, direct.c_star, atol=5e-5)

    # the result layer: interior edges with l <= l*, its features carry l
    short = viewer.layers["tissue short edges (l ≤ l*)"]
    feats = short.features
    assert len(feats) > 0 and feats["interior"].all()
    assert (feats["l"] <= direct.l_star).all()
    ltab = edges.normalised_lengths(table)
    n_short = int((ltab <= direct.l_star).sum())
    assert len(short.data) == n_short
    # per frame the count of short edges / interior edges is C*(t)
    per_frame = feats.groupby("frame").size().reindex(range(len(movie)), fill_value=0)
    n_int = table[table["interior"]].groupby("frame").size()
    np.testing.assert_allclose(per_frame / n_int, direct.c_star)

    # the C(l) panel follows the time slider: its current-frame curve is C(l, t) of that frame
    for t in (3, 1):
        viewer.dims.set_current_step(0, t)
        current = [ln for ln in widget.axes[2].lines if ln.get_gid() == "current_frame"]
        assert len(current) == 1
        expected = edges.cumulative_length(table[table["frame"] == t], direct.l_grid)[0]
        np.testing.assert_allclose(current[0].get_ydata(), expected)
        assert f"frame {t}" in widget.axes[2].get_title()
        marker = [ln for ln in widget.axes[0].lines if ln.get_gid() == "current_frame"]
        assert len(marker) == 1 and marker[0].get_xdata()[0] == t

    # export: the folder `tissuestress infer` writes; tables read back equal, figures written
    files = widget.export(tmp_path / "out")
    names = {p.name for p in files}
    assert {"edges.parquet", "frames.csv", "maps.npz", "summary.json",
            "stress_plots.png"} <= names
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "out" / "edges.parquet"), table)
    frames = pd.read_csv(tmp_path / "out" / "frames.csv")
    np.testing.assert_allclose(frames["c_star"], direct.c_star)
    assert (tmp_path / "out" / "stress_plots.png").stat().st_size > 10_000
    from tissuestress.workflow.pipeline import MovieResult

    back = MovieResult.load(tmp_path / "out")
    assert back.inference.l_star == direct.l_star
    np.testing.assert_allclose(back.inference.r_map, direct.r_map, equal_nan=True)


def test_stress_movie_with_blank_frame(make_napari_viewer_proxy, qtbot, errors):
    """Hard case: one frame of the movie is empty (all background). It is left out with a
    warning; the others are inferred and the C(l) panel says the blank frame is unused."""
    _graph()
    from napari_tissuestress.widgets import StressWidget

    movie = voronoi_movie(n_frames=5)
    movie[2] = 0
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(movie, name="gappy")
    widget = _dock(viewer, StressWidget(viewer))
    widget.n_boot.value = 0
    _run(qtbot, widget)
    assert errors["error"] == []
    assert any("frame 2" in m for m in errors["warning"])
    assert sorted(widget.result.frames["frame"]) == [0, 1, 3, 4]
    assert widget.frames_table.rowCount() == 4
    viewer.dims.set_current_step(0, 2)
    assert "frame 2" in widget.axes[2].get_title() and "not used" in widget.axes[2].get_title()
    assert not [ln for ln in widget.axes[2].lines
                if ln.get_gid() == "current_frame" and ln.get_visible()]


def test_frame_index_follows_scale_and_translate():
    layer = napari.layers.Labels(np.zeros((6, 4, 4), np.int32), scale=(2.0, 1, 1),
                                 translate=(10.0, 0, 0))
    assert _core.frame_index(layer, (14.0, 0, 0), 6) == 2
    assert _core.frame_index(layer, (100.0, 0, 0), 6) == 5  # clipped
    flat = napari.layers.Labels(np.zeros((4, 4), np.int32))
    assert _core.frame_index(flat, (3.0, 1.0, 1.0), 1) == 0


def test_work_runs_off_the_main_thread(make_napari_viewer_proxy, qtbot, monkeypatch, errors):
    """The viewer stays responsive: extraction and inference run in the worker thread, and
    run() returns before any frame is processed."""
    import threading

    graph = _graph()
    inference = pytest.importorskip("tissuestress.stress.inference")
    from napari_tissuestress.widgets import JunctionsWidget, StressWidget

    seen = []
    real_extract, real_infer = graph.extract, inference.infer

    def extract(*a, **k):
        seen.append(("extract", threading.current_thread() is threading.main_thread()))
        return real_extract(*a, **k)

    def infer(*a, **k):
        seen.append(("infer", threading.current_thread() is threading.main_thread()))
        return real_infer(*a, **k)

    monkeypatch.setattr(graph, "extract", extract)
    monkeypatch.setattr(inference, "infer", infer)
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(voronoi_movie(n_frames=3), name="m")
    for cls in (JunctionsWidget, StressWidget):
        widget = _dock(viewer, cls(viewer))
        if cls is StressWidget:
            widget.n_boot.value = 0
        else:
            widget.frames_combo.value = "all frames"
        n_before = len(seen)
        worker = widget.run()
        assert len(seen) == n_before  # run() returned before any work was done
        with qtbot.waitSignal(worker.finished, timeout=WAIT_MS):
            pass
        assert len(seen) > n_before
    assert [name for name, _ in seen] == ["extract"] * 6 + ["infer"]
    assert not any(on_main for _, on_main in seen)
    assert errors["error"] == []


# ----------------------------------------------------------------------------- real data


def test_real_forsys_skeletons_in_viewer(real_data, make_napari_viewer_proxy, qtbot, errors):
    """Five in-vivo skeleton frames (white lines, RGB) opened together and graphed."""
    graph = _graph()
    from napari_tissuestress.widgets import JunctionsWidget

    files = [str(real_data / "forsys_in_vivo" / f"t_{t}.tif") for t in range(5)]
    [(data, kwargs, kind)] = _reader.get_reader(files)(files)
    assert kind == "labels" and kwargs["metadata"]["kind"] == "skeleton"
    assert data.shape == (5, 441, 1416)
    # the data README: 48 cells per frame
    assert [len(np.unique(f[f > 0])) for f in data] == [48] * 5

    viewer = make_napari_viewer_proxy()
    viewer.add_labels(data, **kwargs)
    widget = _dock(viewer, JunctionsWidget(viewer))
    widget.frames_combo.value = "all frames"
    _run(qtbot, widget)
    table = viewer.layers[f"{kwargs['name']} edges"].features
    for t in (0, 4):
        g = graph.extract(data[t])
        assert (table["frame"] == t).sum() == g.n_edges
    # the tissue is an island in background: its rim edges touch background, the rest do not
    assert table["background"].any() and table["interior"].sum() > 60
    cells = np.union1d(table["cell_i"], table["cell_j"])
    assert set(cells) <= set(np.unique(data[data > 0]))
    assert errors["error"] == []


def test_real_epitools_movie_stress(real_data, make_napari_viewer_proxy, qtbot, errors):
    """The 8-frame wing-disc label movie through the Stress widget: one C* per frame."""
    _graph()
    from napari_tissuestress.widgets import StressWidget

    path = str(real_data / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif")
    [(data, kwargs, _)] = _reader.read_segmentation(path)
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(data, **kwargs)
    widget = _dock(viewer, StressWidget(viewer))
    widget.n_boot.value = 20
    _run(qtbot, widget)
    assert errors["error"] == []
    frames = widget.result.frames
    assert list(frames["frame"]) == list(range(8))
    used = frames["used"].to_numpy()
    c = frames.loc[used, "c_star"].to_numpy()
    assert np.all((c >= 0) & (c <= 1))
    assert widget.frames_table.rowCount() == 8
    shown = np.array([float(widget.frames_table.item(i, 1).text()) for i in range(8)])
    np.testing.assert_allclose(shown[used], c, atol=5e-5)


def test_widgets_open_from_plugin_menu(make_napari_viewer_proxy, plugin_registered):
    """napari builds both docks itself (viewer injected), as from Plugins → tissuestress."""
    from napari_tissuestress.widgets import JunctionsWidget, StressWidget

    viewer = make_napari_viewer_proxy()
    viewer.add_labels(voronoi_movie(n_frames=3), name="m")
    for name, cls in (("Junctions", JunctionsWidget), ("Stress", StressWidget)):
        dock, widget = viewer.window.add_plugin_dock_widget("tissuestress", name)
        assert isinstance(widget, cls)
        assert widget.layer_combo.value is not None and widget.layer_combo.value.name == "m"


def test_ground_truth_columns():
    truth = pd.DataFrame({"frame": [0, 1, 2], "gamma": [0.0, 0.002, 0.004],
                          "sigma": [0.1, 0.2, 0.3], "stress_energy": [1, 2, 3],
                          "label": ["a", "b", "c"]})
    got = _core.ground_truth_stress(truth)
    assert list(got.columns) == ["frame", "gamma", "sigma", "stress_energy"]
    assert got["stress_energy"].dtype == np.float64
    no_frame = _core.ground_truth_stress(truth.drop(columns="frame").iloc[::-1])
    np.testing.assert_array_equal(no_frame["frame"], [0, 1, 2])  # row order is the frame
    assert _core.ground_truth_stress(truth[["frame", "gamma"]]) is None
    assert _core.ground_truth_stress(None) is None
    sim = pd.DataFrame({"frame": [0, 1], "sigma_xy": [1.0, 2.0], "sigma_e_xy": [3.0, 4.0],
                        "sigma_xx": [5.0, 6.0], "energy": [0.1, 0.2]})
    assert list(_core.ground_truth_stress(sim).columns) == ["frame", "sigma_xy", "sigma_e_xy"]


def test_stress_with_known_truth(make_napari_viewer_proxy, qtbot, errors):
    """Known answer: a ground truth that is an affine function of C*(t) gives R(σ, C*) = 1;
    the strain column of the truth table is not taken for a stress."""
    _graph()
    from napari_tissuestress.widgets import StressWidget

    movie = voronoi_movie(n_frames=5, shear=0.1)
    viewer = make_napari_viewer_proxy()
    layer = viewer.add_labels(movie, name="sim")
    widget = _dock(viewer, StressWidget(viewer))
    widget.n_boot.value = 0
    _run(qtbot, widget)
    c_star = widget.result.c_star.copy()
    assert np.ptp(c_star) > 0

    layer.metadata["ground_truth"] = pd.DataFrame(
        {"frame": np.arange(5), "gamma": np.arange(5) * 0.1, "sigma_xy": 3.0 * c_star - 0.5}
    )
    _run(qtbot, widget)
    assert set(widget.result.stress) == {"sigma_xy"}
    assert widget.result.stress["sigma_xy"].r_sigma_c_star == pytest.approx(1.0, abs=1e-9)
    assert "sigma_xy: R(σ, C*) = 1.00 (too short to test)" in widget.status.text()
    assert "verdict: not testable: movie too short (5 usable frames" in widget.status.text()
    twins = [ax for ax in widget.figure.axes if ax.get_ylabel().startswith("ground truth")]
    assert len(twins) == 1
    np.testing.assert_allclose(twins[0].lines[0].get_ydata(), 3.0 * c_star - 0.5)
    assert errors["error"] == []


def test_stress_pixel_size_from_layer_scale(make_napari_viewer_proxy, qtbot, errors):
    """A layer with 0.25 µm pixels: the table is in µm, the drawn edges still land on the
    pixel corners of the graph (data coordinates), scaled like the labels."""
    graph = _graph()
    from napari_tissuestress.widgets import StressWidget

    movie = voronoi_movie(n_frames=3)
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(movie, name="um", scale=(1.0, 0.25, 0.25))
    widget = _dock(viewer, StressWidget(viewer))
    assert widget.pixel_size.value == 0.25
    widget.n_boot.value = 0
    _run(qtbot, widget)
    px = graph.edge_table(movie)
    np.testing.assert_allclose(widget.table["length"], 0.25 * px["length"])
    short = viewer.layers["um short edges (l ≤ l*)"]
    np.testing.assert_allclose(short.scale, (1.0, 0.25, 0.25))
    keep = short.features[["x0", "y0"]].to_numpy() / 0.25  # back to pixels
    np.testing.assert_allclose(short.data[:, 0, 1:], np.column_stack([-keep[:, 1], keep[:, 0]]))
    assert errors["error"] == []


def test_unexpected_failure_is_one_clear_message(make_napari_viewer_proxy, qtbot, monkeypatch,
                                                 errors):
    """A failure deep in the library (here a RuntimeError) reaches the user as one message,
    not as a traceback from the worker thread; no layer is added."""
    graph = _graph()
    from napari_tissuestress.widgets import JunctionsWidget, StressWidget

    def broken(*a, **k):
        raise RuntimeError("kernel exploded")

    monkeypatch.setattr(graph, "extract", broken)
    viewer = make_napari_viewer_proxy()
    viewer.add_labels(voronoi_movie(n_frames=3), name="m")
    for cls in (JunctionsWidget, StressWidget):
        _run(qtbot, _dock(viewer, cls(viewer)))
    assert len(viewer.layers) == 1
    assert len(errors["error"]) == 2
    assert all("unexpected RuntimeError: kernel exploded" in m for m in errors["error"])


def test_second_run_while_busy_is_refused(make_napari_viewer_proxy, qtbot, errors):
    """Pressing the button again before the job finished: a warning, the first job's
    results are drawn for the first layer, the busy press changes nothing."""
    _graph()
    from napari_tissuestress.widgets import JunctionsWidget

    viewer = make_napari_viewer_proxy()
    viewer.add_labels(voronoi_movie(n_frames=2), name="a")
    viewer.add_labels(voronoi_movie(n_frames=2, seed=5), name="b")
    widget = _dock(viewer, JunctionsWidget(viewer))
    widget.layer_combo.value = viewer.layers["a"]
    worker = widget.run()
    widget.layer_combo.value = viewer.layers["b"]
    assert widget.run() is None
    assert any("still working" in m for m in errors["warning"])
    with qtbot.waitSignal(worker.finished, timeout=WAIT_MS):
        pass
    names = [la.name for la in viewer.layers]
    assert "a edges" in names and "b edges" not in names
    _run(qtbot, widget)  # free again
    assert "b edges" in [la.name for la in viewer.layers]
