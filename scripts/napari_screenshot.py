"""Make docs/napari_screenshot.png: the viewer with the junction graph and the Stress dock.

Opens the bundled sample (``sample_data/movie.tif``; a synthetic sheared Voronoi movie when it
is absent), runs the Junctions widget on all frames and the Stress widget, moves the time
slider to the middle frame and saves a screenshot of the whole window (canvas and docks).

It needs a real OpenGL canvas, so run it under a virtual X server::

    xvfb-run -a python scripts/napari_screenshot.py [--out docs/napari_screenshot.png]

(system packages: xvfb libxcb-icccm4 libxcb-keysyms1 libxcb-image0 libxcb-render-util0
libxcb-xkb1 libxkbcommon-x11-0 libxcb-cursor0 libegl1 libgl1, as in .ci/run).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def synthetic_movie(n_frames=12, shape=(220, 260), n_cells=150, shear=0.03, seed=3):
    """(T, H, W) labels: nearest-centre Voronoi of jittered centres under simple shear."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    h, w = shape
    centres = rng.uniform([0, 0], [h, w], (n_cells, 2))
    rr, cc = np.mgrid[0:h, 0:w]
    pix = np.column_stack([rr.ravel(), cc.ravel()]).astype(float)
    frames = []
    for t in range(n_frames):
        c = centres.copy()
        c[:, 1] += shear * t * (c[:, 0] - h / 2)
        _, idx = cKDTree(c).query(pix)
        frames.append((idx + 1).reshape(h, w).astype(np.int32))
    return np.stack(frames)


def wait(worker, app, timeout=600.0):
    """Process Qt events until ``worker`` has finished; returns the wall time in seconds."""
    t0 = time.perf_counter()
    done = []
    worker.finished.connect(lambda: done.append(True))
    t0 = time.monotonic()
    while not done:
        app.processEvents()
        time.sleep(0.02)
        if time.monotonic() - t0 > timeout:
            raise TimeoutError("the widget's worker did not finish")
    for _ in range(5):
        app.processEvents()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "napari_screenshot.png"))
    parser.add_argument("--size", default="1800x1150", help="window size WxH in pixels")
    parser.add_argument("--n-boot", type=int, default=200, help="bootstrap resamples")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run each widget this many times and print its wall times")
    args = parser.parse_args(argv)
    if not os.environ.get("DISPLAY"):
        print("no DISPLAY: run this under xvfb-run -a (the GL canvas needs X)", file=sys.stderr)
        return 2

    import napari
    from napari_tissuestress.samples import sample_folder, simulated_movie
    from napari_tissuestress.widgets import JunctionsWidget, StressWidget
    from qtpy.QtWidgets import QApplication

    viewer = napari.Viewer(title="tissuestress", show=True)
    app = QApplication.instance()
    if sample_folder() is not None:
        data, kwargs, _ = simulated_movie()[0]
        source = "sample_data/movie.tif"
    else:
        data, kwargs = synthetic_movie(), {"name": "synthetic sheared tissue"}
        source = "synthetic Voronoi movie (sample_data/movie.tif absent)"
    labels = viewer.add_labels(data, **kwargs)
    labels.opacity = 0.45

    junctions = JunctionsWidget(viewer)
    viewer.window.add_dock_widget(junctions, name="Junctions", area="right")
    junctions.reset_choices()
    junctions.frames_combo.value = "all frames"
    times = {"Junctions, all frames": [wait(junctions.run(), app) for _ in range(args.repeat)]}

    stress = StressWidget(viewer)
    viewer.window.add_dock_widget(stress, name="Stress", area="right")
    stress.reset_choices()
    stress.layer_combo.value = labels
    stress.n_boot.value = args.n_boot
    times[f"Stress, n_boot={args.n_boot}"] = [wait(stress.run(), app) for _ in range(args.repeat)]
    for layer in viewer.layers:
        if layer.name.endswith("short edges (l ≤ l*)"):
            layer.visible = True

    slider = []
    for t in range(data.shape[0]):
        t0 = time.perf_counter()
        viewer.dims.set_current_step(0, t)
        app.processEvents()
        slider.append(time.perf_counter() - t0)
    times["time-slider step (all frames)"] = slider
    w, h = (int(v) for v in args.size.lower().split("x"))
    viewer.window._qt_window.resize(w, h)
    viewer.dims.set_current_step(0, data.shape[0] // 2)
    viewer.reset_view()
    for _ in range(20):
        app.processEvents()
        time.sleep(0.05)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    viewer.screenshot(path=str(out), canvas_only=False)
    print(f"{out}: {source}, {data.shape}; {stress.status.text()}")
    print(f"{'step':32s} {'min s':>8s} {'median s':>9s} {'n':>4s}")
    for name, values in times.items():
        print(f"{name:32s} {min(values):8.3f} {float(np.median(values)):9.3f} {len(values):4d}")
    viewer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
