"""The batch report in the browser: OUT/index.html and a page per movie, written by `infer`
from the result folders on disk; checked as HTML and in a real headless Chromium."""

from __future__ import annotations

import json
import tempfile
import warnings
from html import escape
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests._batch_data import label_movie
from tissuestress import cli
from tissuestress.report import html as H

#: The Debian package's browser (`apt-get install chromium`), driven by playwright.
CHROMIUM = Path("/usr/bin/chromium")
#: Flags of a quiet, sandbox-free headless run that never reaches the network by itself.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def batch_out(tmp_path_factory):
    """`tissuestress infer` on a folder of two movies (one with a known stress) and a file
    that is not a movie: the output folder."""
    inp = tmp_path_factory.mktemp("movies")
    np.save(inp / "alpha.npy", label_movie(12, size=56, width=120, n=50, seed=1, shear=0.04))
    np.save(inp / "beta.npy", label_movie(14, size=56, width=120, n=50, seed=2, shear=0.04))
    pd.DataFrame({"frame": np.arange(12), "sigma_xy": np.linspace(0, 1, 12) ** 2}).to_csv(
        inp / "alpha.stress.csv", index=False)
    (inp / "broken.tif").write_bytes(b"this is not a TIFF file" * 8)
    out = tmp_path_factory.mktemp("out") / "report"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = cli.main(["infer", str(inp), "-o", str(out), "--n-boot", "20",
                         "--n-surrogates", "99", "--quiet"])
    assert code == 1  # one movie failed, the others were done
    return out


class _Table(HTMLParser):
    """Rows of the table ``id="movies"``: per row, its class and cells (text, data-sort)."""

    def __init__(self):
        super().__init__()
        self.rows, self.links, self.images, self._in = [], [], [], False
        self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and a.get("id") == "movies":
            self._in = True
        elif self._in and tag == "tr":
            self.rows.append({"class": a.get("class", ""), "cells": []})
        elif self._in and tag == "td" and self.rows:
            self._cell = {"text": "", "sort": a.get("data-sort")}
            self.rows[-1]["cells"].append(self._cell)
        if tag == "a":
            self.links.append(a.get("href"))
        if tag == "img":
            self.images.append(a.get("src"))

    def handle_endtag(self, tag):
        if tag == "table":
            self._in = False
        if tag == "td":
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data


def parse(path: Path) -> _Table:
    p = _Table()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_index_has_a_row_per_movie_including_the_failed_one(batch_out):
    page = parse(batch_out / H.INDEX)
    body = [r for r in page.rows if r["cells"]]
    names = [r["cells"][0]["text"] for r in body]
    assert names == ["alpha", "beta", "broken"]
    assert all(len(r["cells"]) == len(H.COLUMNS) for r in body)
    failed = body[2]
    assert failed["class"] == "failed" and failed["cells"][1]["text"].startswith("FAILED")
    err = json.loads((batch_out / "broken" / "failed.json").read_text())["error"]
    assert err in failed["cells"][1]["text"]
    # the numbers are summary.json's, the sort keys the raw values
    for row, name in zip(body[:2], names[:2], strict=True):
        s = json.loads((batch_out / name / "summary.json").read_text())
        cells = {h: c for (h, _), c in zip(H.COLUMNS, row["cells"], strict=True)}
        assert cells["verdict"]["text"] == s["verdict"]
        assert float(cells["p"]["sort"]) == pytest.approx(s["p_value"])
        assert float(cells["detectable R"]["sort"]) == pytest.approx(
            s["power"]["min_detectable_r"])
        assert float(cells["R_max"]["sort"]) == pytest.approx(s["r_max"])
        assert cells["frames"]["text"] == f"{s['n_frames_used']} / {s['n_frames']}"
    # every link is a file beside the index; no address off this disk
    for href in page.links:
        assert "://" not in href and (batch_out / href).is_file(), href


def test_movie_pages_show_every_figure_the_frames_and_the_parameters(batch_out):
    for name in ("alpha", "beta"):
        page_path = batch_out / f"{name}.html"
        text = page_path.read_text(encoding="utf-8")
        page = parse(page_path)
        pngs = sorted(p.name for p in (batch_out / name).glob("*.png"))
        assert len(pngs) >= 5
        assert sorted(Path(src).name for src in page.images) == pngs
        assert all((batch_out / src).is_file() for src in page.images)
        frames = pd.read_csv(batch_out / name / "frames.csv")
        table = text.split('<div class="scroll">', 1)[1].split("</div>", 1)[0]
        assert table.count("<tr") == len(frames) + 1  # the header and one row per frame
        assert all(f"<th>{c}</th>" in table for c in frames.columns)
        s = json.loads((batch_out / name / "summary.json").read_text())
        for key in s["parameters"]:
            assert f"<th>{key}</th>" in text
        assert escape(s["verdict"]) in text
    failed = (batch_out / "broken.html").read_text(encoding="utf-8")
    assert "failed" in failed and "not a TIFF" in failed.replace("TIFF file", "TIFF")


def test_summary_states_power_and_the_trend_robust_test_of_every_correlation(batch_out):
    s = json.loads((batch_out / "alpha" / "summary.json").read_text())
    pw = s["power"]
    assert pw["power"] == 0.8 and pw["statistic"] == "correlation of first differences"
    assert 0 < pw["min_detectable_r"] < 1
    test = s["stress"]["sigma_xy"]["r_sigma_c_star_test"]
    assert test["r"] == pytest.approx(s["stress"]["sigma_xy"]["r_sigma_c_star"], abs=1e-9)
    assert "first differences" in test["test"] and test["n_surrogates"] == 99
    assert test["p_value"] is None or 0 < test["p_value"] <= 1


def test_sparkline_is_the_series():
    v = np.array([0.2, 0.4, np.nan, 0.3, 0.1, 0.5])
    svg = H.sparkline_svg(v, significant=False, width=100, height=20)
    assert svg.startswith("<svg") and svg.endswith("</svg>")
    assert svg.count("<polyline") == 2          # broken at the NaN
    assert 'stroke="#999999"' in svg             # grey: not significant
    pts = [tuple(map(float, p.split(","))) for line in svg.split('points="')[1:]
           for p in line.split('"')[0].split()]
    ys = dict(zip([round(x) for x, _ in pts], [y for _, y in pts], strict=True))
    x = np.linspace(2, 98, v.size)
    assert ys[round(x[5])] == pytest.approx(2.0)   # the largest value at the top
    assert ys[round(x[4])] == pytest.approx(18.0)  # the smallest at the bottom
    assert 'stroke="#1f77b4"' in H.sparkline_svg(v, significant=True)
    assert "<polyline" not in H.sparkline_svg([np.nan, 1.0])


def test_t1_rate_per_cell_and_hour():
    fr = pd.DataFrame({"frame": range(4), "n_t1": [0, 2, 2, 2], "n_cells": [100] * 4,
                       "time_s": [0.0, 600.0, 1200.0, 1800.0]})
    assert H.t1_rate(fr) == (pytest.approx(6 / 100 / 0.5), "/cell/h")
    assert H.t1_rate(fr.drop(columns="time_s")) == (pytest.approx(6 / 100 / 3), "/cell/frame")
    assert np.isnan(H.t1_rate(fr.drop(columns="n_t1"))[0])


def test_collect_skips_partial_folders_and_reports_unreadable_ones(tmp_path):
    (tmp_path / ".partial-x").mkdir()
    (tmp_path / ".partial-x" / "summary.json").write_text("{}")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "summary.json").write_text("{not json")
    (tmp_path / "empty").mkdir()
    entries = H.collect(tmp_path)
    assert [e["name"] for e in entries] == ["bad"]
    assert entries[0]["status"] == "failed" and "unreadable" in entries[0]["error"]
    page = H.write_report(tmp_path)
    assert page == tmp_path / H.INDEX and "FAILED" in page.read_text(encoding="utf-8")
    with pytest.raises(FileNotFoundError, match="no such output folder"):
        H.write_report(tmp_path / "missing")


# ----------------------------------------------------------------------------- in a browser


def _browser():
    """playwright's sync API, or a skip with the reason."""
    api = pytest.importorskip("playwright.sync_api",
                              reason="playwright is not installed (pip install -e '.[test]')")
    if not CHROMIUM.is_file():
        pytest.skip(f"no browser: {CHROMIUM} is missing (apt-get install chromium)")
    return api


def _load(context, path: Path):
    """Open a page from disk; its console errors, page errors and requests."""
    page = context.new_page()
    errors, requests = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("requestfailed", lambda r: errors.append(f"failed: {r.url}"))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(path.resolve().as_uri())
    page.wait_for_load_state("load")
    return page, errors, requests


def test_report_in_headless_chromium(batch_out):
    api = _browser()
    with api.sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True,
            viewport={"width": 1280, "height": 900})
        try:
            page, errors, requests = _load(ctx, batch_out / H.INDEX)
            assert errors == []
            assert all(u.startswith("file://") for u in requests), requests
            rows = page.locator("#movies tbody tr")
            assert rows.count() == 3
            assert page.locator("#movies tbody tr.failed").count() == 1
            assert page.locator("#movies svg polyline").count() >= 2   # two sparklines
            # readable at 1280 px: no horizontal scrolling
            assert page.evaluate("document.documentElement.scrollWidth") <= 1280
            # sortable: the p column, ascending then descending (the failed movie last)
            col = [h for h, _ in H.COLUMNS].index("p")
            page.click(f"#movies th:nth-child({col + 1})")
            keys = page.eval_on_selector_all(
                f"#movies tbody tr td:nth-child({col + 1})", "els => els.map(e => e.dataset.sort)")
            vals = [float(k) for k in keys if k]
            assert vals == sorted(vals) and keys[-1] == ""
            page.click(f"#movies th:nth-child({col + 1})")
            keys = page.eval_on_selector_all(
                f"#movies tbody tr td:nth-child({col + 1})", "els => els.map(e => e.dataset.sort)")
            assert [float(k) for k in keys if k] == sorted(vals, reverse=True)
            for name in ("alpha", "beta", "broken"):
                movie, errors, _ = _load(ctx, batch_out / f"{name}.html")
                assert errors == []
                loaded = movie.evaluate(
                    "Array.from(document.images).map(i => i.complete && i.naturalWidth > 0)")
                assert all(loaded) and (len(loaded) >= 5 or name == "broken")
        finally:
            ctx.close()
