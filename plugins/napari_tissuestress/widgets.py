"""The "Junctions" and "Stress" dock widgets.

Both act on a Labels layer, a single ``(H, W)`` segmentation or a ``(T, H, W)`` movie whose
first axis is time (from this plugin's reader, the sample, Cellpose, any source). The science is
in :mod:`tissuestress`; these classes run it in a worker thread, turn the results into layers
with :mod:`._core`, dock matplotlib plots and export files.
"""

from __future__ import annotations

import logging
from pathlib import Path

import napari.viewer
import numpy as np
from magicgui.widgets import (
    CheckBox,
    ComboBox,
    Container,
    FloatSpinBox,
    PushButton,
    SpinBox,
    create_widget,
)
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.figure import Figure
from napari.layers import Labels, Layer
from napari.qt.threading import create_worker
from napari.utils.notifications import show_error, show_info, show_warning
from qtpy.QtCore import QTimer
from qtpy.QtWidgets import (
    QFileDialog,
    QLabel,
    QProgressBar,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from napari_tissuestress import core as _core
from napari_tissuestress import plots as _plots
from tissuestress.junctions import edges
from tissuestress.report.figures import save, test_text
from tissuestress.stress.inference import MIN_FRAMES
from tissuestress.workflow import pipeline
from tissuestress.workflow.pipeline import Options

log = logging.getLogger("tissuestress.napari")

#: Controls whose starting value differs on purpose from the default of their option, and why.
#: Every other control made by :func:`option_widget` starts at the option's default.
WIDGET_DEFAULTS = {
    ("JunctionsWidget", "forces"): (True, "one frame at a time: tensions cost little here"),
    ("StressWidget", "pixel_size"): (1.0, "taken from the layer's pixel scale (1 when unset)"),
}


def option_widget(name: str, **overrides):
    """A magicgui control for the :class:`~tissuestress.workflow.options.Options` field
    ``name``, made from its :class:`~tissuestress.util.params.Param`: a check box (bool), a
    combo box (choices) or a spin box with the option's default, valid range, step, label and
    help (as tooltip). ``overrides`` replace any of those keywords (e.g. ``value``)."""
    p = Options.params()[name]
    kw = {"name": name, "label": p.label or name.replace("_", " "), "tooltip": p.help,
          "value": p.default}
    if p.type is bool:
        return CheckBox(**{**kw, **overrides})
    if p.choices:
        return ComboBox(**{"choices": list(p.choices), **kw, **overrides})
    step = p.step if p.step is not None else (1 if p.type is int else 0.1)
    lo = -1e9 if p.low is None else p.low + (step if p.low_open else 0)
    hi = p.high if p.high is not None else (p.gui_max if p.gui_max is not None else 1e9)
    kw.update(min=lo, max=hi, step=step)
    box = SpinBox if p.type is int else FloatSpinBox
    return box(**{**kw, **overrides})


class _Failed:
    """Returned by a worker instead of raising: a message for the user (bad input)."""

    def __init__(self, message: str):
        self.message = message


def labels_movie(layer) -> tuple[np.ndarray, bool] | str:
    """(movie, is_2d) of a layer, or a message saying why it cannot be used."""
    if layer is None:
        return "No layer chosen: open a segmentation (a Labels layer) first."
    if not isinstance(layer, Labels):
        kind = type(layer).__name__
        hint = (
            " If it holds integer cell labels, right-click it and choose 'Convert to Labels'."
            if kind == "Image" else ""
        )
        return (
            f"Layer {layer.name!r} is a {kind} layer; tissuestress needs a Labels layer "
            f"(a segmentation with one integer id per cell).{hint}"
        )
    try:
        return _core.layer_movie(layer.data, layer.name)
    except ValueError as exc:
        return str(exc)


class _LayerWidget(QWidget):
    """Common parts: the layer chooser, a status line, a progress bar, the running worker."""

    def __init__(self, napari_viewer: napari.viewer.Viewer):
        super().__init__()
        self.viewer = napari_viewer
        self.worker = None
        self._worker_done = True
        self._picked_labels = False
        self.layer_combo = create_widget(annotation=Layer, label="labels layer")
        self.controls = Container(widgets=[self.layer_combo])
        self.progress = QProgressBar()
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.setLayout(QVBoxLayout())
        self.layout().addWidget(self.controls.native)
        self.layout().addWidget(self.progress)
        self.layout().addWidget(self.status)

    def _mark_done(self):
        self._worker_done = True

    def reset_choices(self, *_):
        """Refresh the layer list (napari calls this when layers change).

        The first time a Labels layer exists it is chosen (the top-most one), so opening a
        dock over a segmentation needs no extra click; later the user's choice is kept while
        its layer exists.
        """
        self.controls.reset_choices()
        layers = list(self.viewer.layers)
        current = self.layer_combo.value
        labels = [la for la in layers if isinstance(la, Labels)]
        if labels and (current is None or current not in layers or not self._picked_labels):
            if not isinstance(current, Labels) or current not in layers:
                self.layer_combo.value = labels[-1]
            self._picked_labels = True

    def _fail(self, message: str) -> None:
        self.status.setText(message)
        show_error(message)

    def _busy(self) -> bool:
        """True (and a warning) while the previous job of this widget has not finished."""
        if self.worker is not None and (self.worker.is_running or not self._worker_done):
            show_warning("tissuestress is still working on the previous request; wait for it")
            return True
        return False

    def _chosen_movie(self):
        """``(layer, movie, is_2d)`` of the chosen layer, or None (busy, or not a labels movie:
        the reason is shown)."""
        if self._busy():
            return None
        layer = self.layer_combo.value
        got = labels_movie(layer)
        if isinstance(got, str):
            self._fail(got)
            return None
        return (layer, *got)

    def _start(self, gen_func, total: int, desc: str, on_done, *args):
        self.progress.setRange(0, max(total, 1))
        self.progress.setValue(0)
        worker = create_worker(
            gen_func, *args, _progress={"total": total, "desc": desc}, _start_thread=False
        )
        worker.yielded.connect(lambda _: self.progress.setValue(self.progress.value() + 1))
        worker.returned.connect(on_done)
        self._worker_done = False
        worker.finished.connect(self._mark_done)
        self.worker = worker
        # start on the next turn of the event loop: the caller can connect to the worker's
        # signals first (a one-frame job may otherwise finish before anyone listens)
        QTimer.singleShot(0, worker.start)
        return worker


# ----------------------------------------------------------------------------- Junctions


def _extract_frames(movie: np.ndarray, frames: list[int], refine: bool, forces: bool = False):
    """Worker body: the pipeline's per-frame stage for each frame (yields once per frame)."""

    opts = pipeline.Options(refine=refine, forces=forces)
    graphs, tables = [], []
    t = frames[0] if frames else 0
    try:
        for fr in pipeline.iter_frames(movie, opts, which=frames):
            t = fr.frame
            graphs.append((t, fr.graph))
            tables.append(pipeline.frame_table(fr, opts))
            yield t
    except ValueError as exc:
        return _Failed(f"frame {t}: {exc}")
    except Exception as exc:  # a bug or a broken install: say so, keep the traceback in the log
        log.exception("junction graph failed")
        return _Failed(f"frame {t}: unexpected {type(exc).__name__}: {exc} (traceback in log)")
    return graphs, _core.concat_tables(tables)


class JunctionsWidget(_LayerWidget):
    """Extract the junction graph of a Labels layer and draw it.

    Adds a Points layer ``"<name> vertices"`` and a Vectors layer ``"<name> edges"`` (one line
    per cell-cell junction; interior edges coloured by length or orientation, border/background
    edges grey) over the Labels layer; the edge table is the Vectors layer's ``features``.
    """

    def __init__(self, napari_viewer: napari.viewer.Viewer):
        super().__init__(napari_viewer)
        self.frames_combo = ComboBox(
            choices=["current frame", "all frames"], value="current frame", label="frames"
        )
        self.color_combo = ComboBox(choices=list(_core.COLOR_BY), value="length", label="colour by")
        self.refine = option_widget("refine")
        self.forces = option_widget("forces", label="infer tensions",
                                    value=WIDGET_DEFAULTS["JunctionsWidget", "forces"][0])
        self.run_button = PushButton(text="Extract junctions")
        self.run_button.changed.connect(self.run)
        self.controls.extend([self.frames_combo, self.color_combo, self.refine, self.forces,
                              self.run_button])
        self.color_combo.changed.connect(self._recolor)
        self.graphs: list = []
        self.table = None
        self._source = None
        self.reset_choices()

    def run(self, *_):
        """Extract the graph of the chosen frames in a worker thread; returns the worker."""
        chosen = self._chosen_movie()
        if chosen is None:
            return None
        layer, movie, is_2d = chosen
        if is_2d or self.frames_combo.value == "current frame":
            t = 0 if is_2d else _core.frame_index(layer, self.viewer.dims.point, len(movie))
            frames = [t]
        else:
            frames = list(range(len(movie)))
        self._source = (layer, is_2d)
        self.status.setText(f"extracting {len(frames)} frame(s) of {layer.name!r} ...")
        return self._start(
            _extract_frames, len(frames), "junction graph", self._done, movie, frames,
            bool(self.refine.value), bool(self.forces.value),
        )

    def _done(self, out):
        if isinstance(out, _Failed):
            self._fail(out.message)
            return
        layer, is_2d = self._source
        self.graphs, self.table = out
        messages = [f"frame {t}: {g.message}" for t, g in self.graphs if g.message]
        if messages:
            show_warning("; ".join(messages[:3]) + (" ..." if len(messages) > 3 else ""))
        placement = _core.layer_placement(layer, is_2d)
        points = _core.vertices_layer(
            self.graphs, is_2d, f"{layer.name} vertices", placement=placement
        )
        vectors = _core.edges_layer(
            self.table, is_2d, f"{layer.name} edges", color_by=self.color_combo.value,
            placement=placement,
        )
        self.points_layer = _replace_layer(self.viewer, points)
        self.edges_layer = _replace_layer(self.viewer, vectors)
        self.viewer.layers.selection.active = layer
        n_int = int(self.table["interior"].sum()) if len(self.table) else 0
        self.status.setText(
            f"{len(self.graphs)} frame(s): {len(points[0])} vertices, {len(self.table)} edges "
            f"({n_int} interior, {len(self.table) - n_int} border/background, grey)"
        )

    def _recolor(self, *_):
        layer = getattr(self, "edges_layer", None)
        if layer is None or layer not in self.viewer.layers:
            return
        if self.table is None or len(self.table) == 0:
            return
        layer.edge_color = _core.edge_colors(self.table, self.color_combo.value)


def _replace_layer(viewer, layer_data: tuple):
    """Add a layer from ``(data, kwargs, type)``, replacing a layer of the same name."""
    data, kwargs, kind = layer_data
    name = kwargs["name"]
    if name in viewer.layers:
        viewer.layers.remove(name)
    return getattr(viewer, f"add_{kind}")(data, **kwargs)


# ----------------------------------------------------------------------------- Stress


def _infer_movie(movie: np.ndarray, options, stress):
    """Worker body: :func:`tissuestress.workflow.pipeline.run_iter` (one yield per frame, one at the
    end); returns the :class:`~tissuestress.workflow.pipeline.MovieResult` or a :class:`_Failed`."""

    try:
        result = yield from pipeline.run_iter(movie, options, stress=stress)
        yield len(movie)
    except ValueError as exc:
        return _Failed(f"stress inference failed: {exc}")
    except Exception as exc:  # a bug or a broken install: say so, keep the traceback in the log
        log.exception("stress inference failed")
        return _Failed(
            f"stress inference failed: unexpected {type(exc).__name__}: {exc} (traceback in log)"
        )
    return result


class StressWidget(_LayerWidget):
    """Infer stress over the time axis of a Labels movie; dock C*(t), the R map and C(l).

    The edge table is made with :func:`tissuestress.junctions.graph.edge_table` and the inference with
    :func:`tissuestress.stress.inference.infer`, in a worker thread with a progress bar. Results: a
    Vectors layer ``"<name> short edges"`` of the edges with normalised length ``l <= l*``
    (the edges counted by C*) carrying the edge table as ``features``, a table of C*(t) with
    its interval, and three plots; the C(l) plot follows the time slider.
    """

    def __init__(self, napari_viewer: napari.viewer.Viewer):
        super().__init__(napari_viewer)
        self.delta_omega = option_widget("delta_omega")
        self.n_boot = option_widget("n_boot")
        self.pixel_size = option_widget(
            "pixel_size", value=WIDGET_DEFAULTS["StressWidget", "pixel_size"][0], min=1e-6,
            max=1e6)
        self.run_button = PushButton(text="Infer stress")
        self.run_button.changed.connect(self.run)
        self.export_button = PushButton(text="Export tables and figures ...")
        self.export_button.changed.connect(self._export_dialog)
        #: The controls that are options of the run, as they are (pixel size: from the layer).
        self.option_controls = [self.delta_omega, self.n_boot]
        self.controls.extend(
            [self.delta_omega, self.n_boot, self.pixel_size, self.run_button, self.export_button]
        )
        self.layer_combo.changed.connect(self._pixel_size_from_layer)

        self.figure = Figure(figsize=(4.6, 9.0), constrained_layout=True)
        self.axes = self.figure.subplots(3, 1)
        self.canvas = FigureCanvasQTAgg(self.figure)
        self.canvas.setMinimumSize(440, 640)
        self.frames_table = QTableWidget(0, 4)
        self.frames_table.setHorizontalHeaderLabels(["frame", "C*", "C* low", "C* high"])
        self.frames_table.setMaximumHeight(110)
        self.layout().addWidget(self.canvas)
        self.layout().addWidget(self.frames_table)
        self.table = None
        self.result = None
        self.bundle = None
        self._n_frames = 0
        self._source = None
        self._frame = 0
        self.viewer.dims.events.current_step.connect(self._on_step)
        self.reset_choices()
        self._pixel_size_from_layer()

    def _pixel_size_from_layer(self, *_):
        """Take the pixel size from the layer's (square) pixel scale, e.g. micrometres."""
        layer = self.layer_combo.value
        if isinstance(layer, Labels) and layer.ndim >= 2:
            sy, sx = (float(v) for v in layer.scale[-2:])
            if sx == sy and sx > 0:
                self.pixel_size.value = sx


    def options(self) -> Options:
        """The Options of a run: the controls' values, the pixel size shown, labels input.

        Raises
        ------
        ValueError
            A control's value is outside its parameter's range.
        """
        return Options(pixel_size=float(self.pixel_size.value), kind="labels",
                       **{w.name: w.value for w in self.option_controls})

    def run(self, *_):
        """Run edge table + inference over the layer's frames in a worker; returns the worker."""
        chosen = self._chosen_movie()
        if chosen is None:
            return None
        layer, movie, _ = chosen

        if len(movie) < MIN_FRAMES:
            self._fail(
                f"Layer {layer.name!r} has {len(movie)} frame(s); the stress inference "
                f"correlates C(l) with F(ω) over time and needs a movie of at least "
                f"{MIN_FRAMES} frames (T, H, W)."
            )
            return None

        self._source = layer
        self._movie = movie
        self._n_frames = len(movie)
        self._pixel_size = float(self.pixel_size.value)
        try:
            options = self.options()
        except ValueError as exc:
            self._fail(str(exc))
            return None
        # known stress (the sample): adds R(σ, C*) to the result
        truth = _core.ground_truth_stress(layer.metadata.get("ground_truth"))
        self.status.setText(f"inferring stress over {len(movie)} frames of {layer.name!r} ...")
        return self._start(
            _infer_movie, len(movie) + 1, "stress inference", self._done, movie, options, truth,
        )

    def _done(self, out):
        if isinstance(out, _Failed):
            self._fail(out.message)
            return
        layer = self._source
        self.bundle = out
        self.table, self.result = out.table, out.inference
        r = self.result
        empty = [f"frame {t}: no edges ({m})" for t, m in
                 zip(out.frames["frame"], out.frames.get("message", []), strict=False) if m]
        if empty:
            show_warning(f"{len(empty)} frame(s) without edges, left out: " + "; ".join(empty[:3]))
        if r.warnings:
            show_warning("; ".join(r.warnings))
        self._fill_frames_table()
        self.short_layer = _replace_layer(self.viewer, self._short_edges_layer(layer))
        self.map_layer = None
        if out.local is not None:
            self.map_layer = _replace_layer(self.viewer, self._stress_map_layer(layer))
        self.t1_layer = None
        if out.t1 is not None:  # cells were tracked: T1 sites as points over the movie
            self.t1_layer = _replace_layer(self.viewer, _core.t1_points_layer(
                out.t1, f"{layer.name} T1 sites", _core.layer_placement(layer, False),
                pixel_size=self._pixel_size))
        self.viewer.layers.selection.active = layer
        self._frame = _core.frame_index(layer, self.viewer.dims.point, self._n_frames)
        self.draw()
        text = (
            f"l* = {r.l_star:.3f}, ω* = {r.omega_star:.0f}°, R = {r.r_max:.3f} over "
            f"{self._n_frames} frames, {len(self.table)} edges"
        )
        for name in r.stress:  # with the trend-robust test of that R (in every summary)
            text += "; ground truth " + test_text(
                f"{name}: R(σ, C*)", out.summary["stress"][name]["r_sigma_c_star_test"])
        if out.t1 is not None:
            text += f"; {len(out.t1)} T1s"
        # the verdict of the significance test (is there a stress signal at all?)
        text += f"\nverdict: {r.verdict}"
        self.status.setText(text)

    def _short_edges_layer(self, layer) -> tuple:

        table = self.table.copy()
        table["l"] = edges.normalised_lengths(table)
        table["short"] = table["interior"].to_numpy(bool) & (
            table["l"].to_numpy() <= self.result.l_star
        )
        short = table[table["short"]].reset_index(drop=True)
        data, kwargs, kind = _core.edges_layer(
            short, False, f"{layer.name} short edges (l ≤ l*)",
            placement=_core.layer_placement(layer, False),
            pixel_size=self._pixel_size, width=3.0,
        )
        if len(short):
            kwargs["edge_color"] = np.tile(_core.SHORT_RGBA, (len(short), 1))
        kwargs["metadata"] = {"frames": self.result.frames, "inference": self.result.to_dict()}
        return data, kwargs, kind

    def _stress_map_layer(self, layer) -> tuple:
        """A Labels layer colouring every cell by the local C* of its window (stress map);
        the level -> C* scale is in the layer's metadata."""
        from napari.utils.colormaps import CyclicLabelColormap

        local = self.bundle.local
        data, colors, (lo, hi) = _core.stress_map_labels(self._movie, self.table, local)
        levels = np.arange(1, _core.MAP_LEVELS + 1)
        kwargs = {"name": f"{layer.name} local C*", "opacity": 0.6,
                  # a cyclic map of exactly L + 1 colours: level k -> colour k (no GL needed)
                  "colormap": CyclicLabelColormap(colors=colors),
                  "metadata": {"stress_map": local.to_dict(), "c_star_range": (lo, hi),
                               "level_c_star": lo + (levels - 0.5) / levels.size * (hi - lo)},
                  **_core.layer_placement(layer, False)}
        return data, kwargs, "labels"

    def _fill_frames_table(self):
        frames = self.result.frames
        cols = ["frame", "c_star", "c_star_low", "c_star_high"]
        self.frames_table.setRowCount(len(frames))
        for i, row in enumerate(frames[cols].itertuples(index=False)):
            for j, value in enumerate(row):
                text = f"{int(value)}" if j == 0 else f"{float(value):.4f}"
                self.frames_table.setItem(i, j, QTableWidgetItem(text))

    def _on_step(self, *_):
        if self.result is None or self._source is None or self._source not in self.viewer.layers:
            return
        t = _core.frame_index(self._source, self.viewer.dims.point, self._n_frames)
        if t != self._frame:
            self._frame = t
            try:
                _plots.set_frame(self.axes, self.result, t)
                # redraw with the layout frozen: only line data changed, and constrained layout
                # (text extents of every tick label) is most of the cost of a draw
                engine = self.figure.get_layout_engine()
                self.figure.set_layout_engine("none")
                try:
                    self.canvas.draw()
                finally:
                    self.figure.set_layout_engine(engine)
            except RuntimeError:  # the dock was closed: its Qt canvas is gone
                self.viewer.dims.events.current_step.disconnect(self._on_step)

    def draw(self):
        """Redraw the three plots (C*(t) with its band, R map, C(l) of the current frame)."""

        truth = None
        if self._source is not None:
            truth = _core.ground_truth_stress(self._source.metadata.get("ground_truth"))
        self.figure.clear()  # also drops the R map's colour bar and the truth twin axis
        self.axes = self.figure.subplots(3, 1)
        _plots.cstar_panel(self.axes[0], self.result, self._frame, truth)
        _plots.rmap_panel(self.axes[1], self.result)
        _plots.cl_panel(self.axes[2], self.result, self._frame)
        self.canvas.draw_idle()

    def export(self, folder) -> list[Path]:
        """Write the result into ``folder``, as ``tissuestress infer`` writes a movie's folder.

        Files: those of :meth:`tissuestress.workflow.pipeline.MovieResult.save` (``edges.parquet``,
        ``frames.csv``, ``maps.npz``, the figures, ``summary.json`` last; readable with
        ``MovieResult.load``), plus ``stress_plots.png`` and ``stress_plots.svg`` (the docked
        figure).

        Returns
        -------
        list of Path
            The files written.
        """

        if self.result is None:
            raise ValueError("nothing to export yet: run the stress inference first")
        folder = Path(folder)
        self.bundle.summary["source"] = f"napari layer {getattr(self._source, 'name', '?')!r}"
        written = []
        for ext in ("png", "svg"):
            written.append(save(self.figure, folder / f"stress_plots.{ext}", dpi=150))
        return written + self.bundle.save(folder)

    def _export_dialog(self, *_):
        if self.result is None:
            self._fail("Nothing to export yet: run 'Infer stress' first.")
            return
        folder = QFileDialog.getExistingDirectory(self, "Export tissuestress results to")
        if folder:
            files = self.export(folder)
            show_info(f"wrote {len(files)} files to {folder}")
