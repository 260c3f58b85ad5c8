"""The figures carry their verdict: title or legend name it, what is not significant is grey,
the statistic drawn is the one named, maps are in image orientation with a unit and a
colourbar as tall as the map."""

from __future__ import annotations

import dataclasses
import warnings

import matplotlib.colors as mcolors
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from tests._batch_data import label_movie
from tissuestress.report import figures
from tissuestress.stress import significance
from tissuestress.workflow import pipeline


@pytest.fixture(scope="module")
def result():
    """A small tracked, force-inferred pipeline result with a stress map (pixels) of a field
    of view three times wider than high."""
    movie = label_movie(12, size=48, width=150, n=60, seed=3)  # wide, like WT3
    opts = pipeline.Options(n_boot=20, n_surrogates=99, forces=True, figures=False,
                            map_window=3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pipeline.run(movie, opts, name="tiny")


def _significant(res):
    """The same result with its test made significant (p at its smallest value)."""
    return dataclasses.replace(res, p_value=1.0 / 100)


def _not_significant(res):
    return dataclasses.replace(res, p_value=0.5)


def _flat(text: str) -> str:
    return " ".join(text.split())


def _same_colour(a, b) -> bool:
    return np.allclose(mcolors.to_rgba(a), mcolors.to_rgba(b))


def test_c_star_names_the_verdict_and_greys_when_not_significant(result):
    res = result.inference
    for r, sig in ((_significant(res), True), (_not_significant(res), False)):
        fig = figures.c_star(r)
        ax = fig.axes[0]
        assert _flat(ax.get_title()) == _flat(r.verdict)
        (line,) = [ln for ln in ax.get_lines() if "C^*(t)" in ln.get_label()]
        assert np.allclose(line.get_ydata(), r.c_star, equal_nan=True)
        assert _same_colour(line.get_color(), "C0") is sig
        assert _same_colour(line.get_color(), figures.NOT_SIGNIFICANT) is not sig
        assert ("not significant" in line.get_label()) is not sig
    assert _flat(_significant(res).verdict).startswith("stress signal (p ≤ 0.01")


def test_significance_draws_the_statistic_it_names(result):
    res = result.inference
    sig = res.significance
    fig = figures.significance(res)
    ax = fig.axes[0]
    assert "first differences" in ax.get_xlabel()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    (movie,) = [ln for k, ln in lines.items() if k.startswith("this movie")]
    # the line is the test's statistic (first differences), labelled with its own value, and
    # the title says that R_max (raw series) is another number
    assert movie.get_xdata()[0] == pytest.approx(sig.statistic)
    assert f"{sig.statistic:.2f} (first differences)" in movie.get_label()
    assert f"R_max = {res.r_max:.2f} is the maximum of the raw series" in _flat(ax.get_title())
    (power,) = [ln for k, ln in lines.items() if k.startswith("detectable at 80 %")]
    assert power.get_xdata()[0] == pytest.approx(significance.min_detectable_r(sig))
    assert _flat(ax.get_title()).startswith(_flat(res.verdict))


def _heights(fig):
    """Drawn heights (pixels) of the map axes and of its colourbar, the tight box of the
    map axes (labels and title included) and the figure's box."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    main, bar = fig.axes[0], fig.axes[1]
    return (main.get_window_extent(r).height, bar.get_window_extent(r).height,
            main.get_tightbbox(r), fig.bbox)


@pytest.mark.parametrize("unit", ["µm", "pixel"])
def test_stress_map_image_orientation_units_and_colourbar(result, unit):
    res = result.inference
    fig = figures.stress_map(result.local, verdict=res.verdict, p_value=res.p_value,
                             length_unit=unit)
    ax = fig.axes[0]
    u = "px" if unit == "pixel" else unit
    assert ax.get_xlabel() == f"x ({u})" and ax.get_ylabel() == f"y ({u}, down)"
    lo, hi = ax.get_ylim()
    assert lo > hi >= 0 - 1e-9  # y grows downwards, rows are >= 0 (table y = -row)
    im = ax.get_images()[0]
    w = result.local.windows
    assert im.get_extent()[2] == pytest.approx(-w.y0)
    h_map, h_bar, tight, page = _heights(fig)
    assert abs(h_bar - h_map) <= 0.1 * h_map
    # nothing (title, labels) is cut off by the figure's edge
    assert tight.x0 >= page.x0 - 1 and tight.x1 <= page.x1 + 1 and tight.y1 <= page.y1 + 1
    assert _flat(res.verdict) in _flat(ax.get_title())


def test_tension_map_rows_down_and_colourbar_fits(result):
    tab = result.table
    last = int(tab.loc[tab["tension"].notna(), "frame"].max())
    test = {"r": -0.7, "p_value": 0.4}
    fig = figures.tension_map(tab[tab["frame"] == last], last, length_unit="µm",
                              verdict=figures.test_text("R(σ_FI,xy, C*)", test),
                              p_value=0.4)
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo > hi
    # a junction at table y = -row is drawn at +row
    segs = np.concatenate([c.get_segments() for c in ax.collections])
    rows = -tab.loc[tab["frame"] == last, ["y0", "y1"]].to_numpy().ravel()
    assert segs[:, :, 1].min() == pytest.approx(rows.min())
    assert segs[:, :, 1].max() == pytest.approx(rows.max())
    h_map, h_bar, tight, page = _heights(fig)
    assert abs(h_bar - h_map) <= 0.1 * h_map
    assert tight.x0 >= page.x0 - 1 and tight.x1 <= page.x1 + 1
    assert "p = 0.4" in ax.get_title() and "not significant" in ax.get_title()
    assert ax.get_ylabel() == "y (µm, down)"


def test_r_map_sigma_fi_and_stress_correlation_name_their_test(result):
    res = _not_significant(result.inference)
    ax = figures.r_map(res).axes[0]
    assert "not significant" in ax.get_title() and _flat(res.verdict) in _flat(ax.get_title())
    fi = result.summary["forces"]["r_sigma_fi_xy_c_star"]
    fig = figures.sigma_fi(result.frames, test=fi, p_value=res.p_value)
    title = _flat(fig.axes[0].get_title())
    assert f"p = {fi['p_value']:.2g}" in title and "first differences" in title
    assert any("not significant" in ln.get_label() for a in fig.axes for ln in a.get_lines())
    assert figures.test_text("R", {"r": 0.5, "p_value": None}) == "R = 0.50 (too short to test)"
    assert figures.test_text("R", None) == "R: not computed"
    assert (figures.test_text("R", {"r": -0.73, "r_diff": 0.02, "p_value": 0.85})
            == "R = -0.73; first differences: R = 0.02, p = 0.85: not significant")


def test_length_label():
    assert figures.length_label("x", None) == "x (px)"
    assert figures.length_label("y", "µm") == "y (µm, down)"


def test_one_frame_figures_say_what_is_undefined_and_show_the_frame(result):
    """A single image (a wing for force inference) has no C*(t) and no T1s: the figures say
    so in words instead of drawing empty axes; its sigma_FI is one visible point with its
    posterior error bar."""
    movie = label_movie(1, size=48, width=150, n=60, seed=5)
    opts = pipeline.Options(n_boot=20, n_surrogates=99, forces=True, figures=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = pipeline.run(movie, opts, name="one")
    res = one.inference
    assert not np.isfinite(res.c_star).any()
    ax = figures.c_star(res).axes[0]
    assert any("C*(t) undefined" in t.get_text() for t in ax.texts)
    assert ax.get_legend() is None  # no legend of lines that are not drawn
    fig = figures.c_star_t1(res, one.frames)
    assert any("two or more frames" in t.get_text() for t in fig.axes[1].texts)
    fr = one.frames
    assert np.isfinite(fr["sigma_fi_xy"]).sum() == 1
    ax = figures.sigma_fi(fr).axes[0]
    drawn = [ln for ln in ax.get_lines() if ln.get_marker() not in (None, "None", "")]
    xy = [ln for ln in drawn if np.allclose(ln.get_ydata(), fr["sigma_fi_xy"], equal_nan=True)]
    assert xy, "sigma_FI,xy of the one frame is drawn with a marker"
    bars = [c for c in ax.containers if hasattr(c, "has_yerr") and c.has_yerr]
    assert bars, "with its error bar"
    # a movie keeps its C*(t) legend, its sigma_FI band and no notes
    ax = figures.c_star(result.inference).axes[0]
    assert ax.get_legend() is not None and not ax.texts
    ax = figures.sigma_fi(result.frames).axes[0]
    assert ax.collections and not ax.containers
