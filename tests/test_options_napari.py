"""The napari controls of the options start at the options' defaults and ranges (run offscreen)."""

from __future__ import annotations

import pytest

napari = pytest.importorskip("napari")
pytest.importorskip("pytestqt")

from napari_tissuestress import widgets  # noqa: E402

from tissuestress.workflow.options import Options  # noqa: E402


def _controls(widget) -> dict:
    """The widget's controls that are Options fields, by field name."""
    names = set(Options.params())
    return {c.name: c for c in widget.controls if getattr(c, "name", None) in names}


@pytest.mark.parametrize("cls", ["JunctionsWidget", "StressWidget"])
def test_widget_defaults_are_the_options(make_napari_viewer_proxy, cls):
    viewer = make_napari_viewer_proxy()
    widget = getattr(widgets, cls)(viewer)
    controls = _controls(widget)
    assert controls, f"{cls} has no option controls"
    defaults = Options()
    for name, control in controls.items():
        p = Options.params()[name]
        expected = widgets.WIDGET_DEFAULTS.get((cls, name), (getattr(defaults, name), ""))[0]
        assert control.value == expected, name
        if p.type in (int, float) and p.default is not None:
            # the spin box stays inside the valid range, and reaches its closed ends
            assert p.check(control.min, name) == control.min
            assert p.check(control.max, name) == control.max
            if p.high is not None and not p.high_open:
                assert control.max == p.high
            if p.low is not None and not p.low_open:
                assert control.min == p.low
        if p.choices:
            assert tuple(control.choices) == p.choices


def test_stress_widget_runs_with_the_values_shown(make_napari_viewer_proxy):
    """The Options of a run are the controls' values (the defaults when untouched)."""
    viewer = make_napari_viewer_proxy()
    widget = widgets.StressWidget(viewer)
    widget.delta_omega.value = 12.0
    widget.n_boot.value = 50
    widget.pixel_size.value = 0.25
    got = widget.options()  # what run() passes to the pipeline
    assert (got.delta_omega, got.n_boot, got.pixel_size) == (12.0, 50, 0.25)
    assert got.n_surrogates == Options().n_surrogates
