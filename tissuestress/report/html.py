"""The batch report in the browser: ``OUT/index.html`` and one page per movie.

Built from the saved result folders alone (``summary.json``, ``frames.csv``, the figures, or
``failed.json``), so it can be rebuilt at any time (:func:`write_report`) and needs nothing
from the run that made them. The pages are self-contained: no script, style sheet, font or
image is fetched from the network; the figures are the PNG files of the result folders,
linked by relative paths, and the C*(t) sparklines are inline SVG.

``index.html`` has a row per movie (failed movies included, with their error): the verdict and
p of the significance test of R_max, the smallest correlation of frame-to-frame changes the
test detects at 80 % power, l*, ω*, R_max, a C*(t) sparkline, the T1 rate and the warnings.
The columns sort on a click (a few lines of inline JavaScript). Each name links to
``OUT/<name>.html``: every figure, the numbers with their intervals, the per-frame table and
the parameters of the run.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pandas as pd

from tissuestress.io import atomic_path
from tissuestress.report.figures import is_significant

__all__ = ["INDEX", "collect", "sparkline_svg", "t1_rate", "index_page", "movie_page",
           "page_name", "write_report"]

#: File name of the batch page in the output folder.
INDEX = "index.html"
#: Order and captions of the figures on a movie's page (others follow, by name).
FIGURE_CAPTIONS = {
    "c_star.png": "C*(t), the stress proxy, with its 95 % edge-bootstrap band",
    "significance.png": "significance of R_max: the statistic (first differences) against "
                        "the surrogate null",
    "r_map.png": "the R_{C(l),F(ω)} map with (ω*, l*)",
    "c_of_l.png": "C(l) of a selection of frames",
    "t1.png": "C*(t) beside T1 transitions and divisions per frame",
    "sigma_fi.png": "force-inference stress σ_FI(t) beside C*(t)",
    "stress_map.png": "local C* over the field of view (mean over frames)",
    "tension_map.png": "inferred junction tensions, last frame",
    "polar_first.png": "edge vectors, first frame",
    "polar_last.png": "edge vectors, last frame",
}
#: Columns of the index table: (header, tooltip).
COLUMNS = [
    ("movie", "result folder; the link opens the movie's page"),
    ("verdict", "significance test of R_max at α = 0.05 (first differences against AAFT "
                "surrogates, docs/inference.md)"),
    ("p", "p-value of that test"),
    ("detectable R", "smallest correlation of frame-to-frame changes the test detects at "
                     "80 % power"),
    ("l*", "normalised length at the maximum of the R map (95 % interval)"),
    ("ω* (deg)", "orientation at the maximum (95 % interval)"),
    ("R_max", "maximum of the R map (95 % interval)"),
    ("C*(t)", "C*(t) over the used frames (grey: not significant)"),
    ("T1 rate", "T1 transitions per cell per hour (per frame when the frame interval is "
                "unknown)"),
    ("frames", "frames used / frames"),
    ("warnings", "warnings of the run (all of them are in summary.json)"),
]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;margin:16px auto;
max-width:1400px;padding:0 12px;color:#222;font-size:14px}
h1{font-size:20px;margin:4px 0}h2{font-size:16px;margin:18px 0 6px}
table{border-collapse:collapse;width:100%}th,td{border-bottom:1px solid #ddd;padding:4px 6px;
text-align:left;vertical-align:top}th{background:#f3f3f3;position:sticky;top:0}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th[aria-sort=ascending]::after{content:' \\25B2'}
table.sortable th[aria-sort=descending]::after{content:' \\25BC'}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
tr.failed td{background:#fdecec}.sig{color:#0b6e2e;font-weight:600}.ns{color:#666}
.inc{color:#9a6700}.small{font-size:12px;color:#555}details summary{cursor:pointer}
td.verdict{min-width:15em}
.figs{display:grid;grid-template-columns:repeat(auto-fill,minmax(420px,1fr));gap:12px}
figure{margin:0;border:1px solid #ddd;padding:6px}figure img{max-width:100%;height:auto}
figcaption{font-size:12px;color:#444}.scroll{max-height:480px;overflow:auto}
"""

_SORT_JS = """
document.querySelectorAll('table.sortable').forEach(function(t){
  t.querySelectorAll('th').forEach(function(th,i){
    th.addEventListener('click',function(){
      var asc=th.getAttribute('aria-sort')!=='ascending';
      t.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});
      th.setAttribute('aria-sort',asc?'ascending':'descending');
      var body=t.tBodies[0],rows=Array.prototype.slice.call(body.rows);
      rows.sort(function(a,b){
        var x=a.cells[i].getAttribute('data-sort'),y=b.cells[i].getAttribute('data-sort');
        if(x===''&&y==='')return 0;if(x==='')return 1;if(y==='')return -1;
        var nx=parseFloat(x),ny=parseFloat(y),c;
        if(!isNaN(nx)&&!isNaN(ny))c=nx-ny;else c=x.localeCompare(y);
        return asc?c:-c;});
      rows.forEach(function(r){body.appendChild(r);});});});});
"""


# ----------------------------------------------------------------------------- reading

def collect(outdir) -> list[dict]:
    """The result folders of a batch output folder, by name.

    Parameters
    ----------
    outdir : path
        A ``tissuestress infer`` output folder (``OUT/``).

    Returns
    -------
    list of dict
        One per sub-folder holding ``summary.json`` (``status`` "done", ``summary``,
        ``frames``: the ``frames.csv`` DataFrame or None) or ``failed.json`` (``status``
        "failed", ``error``), with ``name`` and ``folder``; hidden folders (partial results)
        and unreadable JSON (reported as failed) are handled, never raised.
    """
    out = []
    for folder in sorted(Path(outdir).iterdir(), key=lambda p: p.name.lower()):
        if not folder.is_dir() or folder.name.startswith("."):
            continue
        entry = {"name": folder.name, "folder": folder}
        if (folder / "summary.json").is_file():
            try:
                entry["summary"] = json.loads((folder / "summary.json").read_text())
            except (OSError, ValueError) as exc:
                out.append({**entry, "status": "failed",
                            "error": f"summary.json unreadable: {exc}", "failure": {}})
                continue
            frames = folder / "frames.csv"
            entry["frames"] = pd.read_csv(frames) if frames.is_file() else None
            entry["name"] = str(entry["summary"].get("name", folder.name))
            out.append({**entry, "status": "done"})
        elif (folder / "failed.json").is_file():
            try:
                failure = json.loads((folder / "failed.json").read_text())
            except (OSError, ValueError) as exc:
                failure = {"error": f"failed.json unreadable: {exc}"}
            out.append({**entry, "status": "failed", "failure": failure,
                        "error": str(failure.get("error", "unknown error"))})
    return out


def t1_rate(frames: pd.DataFrame | None) -> tuple[float, str]:
    """T1 transitions per cell and per hour (or per frame), from a ``frames.csv`` table.

    Parameters
    ----------
    frames : DataFrame or None
        With ``n_t1``, ``n_cells`` and optionally ``time_s`` (seconds).

    Returns
    -------
    (rate, unit) : (float, str)
        Total T1s / mean cell count / duration (hours from ``time_s``, else frames - 1);
        NaN and "" when the movie was not tracked or has one frame.
    """
    if frames is None or "n_t1" not in frames.columns or len(frames) < 2:
        return float("nan"), ""
    cells = float(frames["n_cells"].mean()) if "n_cells" in frames.columns else float("nan")
    if not cells > 0:
        return float("nan"), ""
    total = float(frames["n_t1"].sum())
    if "time_s" in frames.columns and frames["time_s"].notna().sum() >= 2:
        hours = float(frames["time_s"].max() - frames["time_s"].min()) / 3600.0
        if hours > 0:
            return total / cells / hours, "/cell/h"
    return total / cells / (len(frames) - 1), "/cell/frame"


def sparkline_svg(values, *, significant: bool = False, width: int = 120,
                  height: int = 30) -> str:
    """An inline SVG line of a series (e.g. C*(t)); grey unless ``significant``.

    Parameters
    ----------
    values : array_like, shape (T,)
        NaN values are skipped (the line is broken there).
    significant : bool
        Blue line when True, grey when False.
    width, height : int
        Pixels.

    Returns
    -------
    str
        ``<svg>...</svg>`` with a ``<title>`` giving the range; an empty SVG for fewer than
        two finite values.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    ok = np.isfinite(v)
    colour = "#1f77b4" if significant else "#999999"
    head = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" role="img">')
    if ok.sum() < 2:
        return head + "<title>no series</title></svg>"
    lo, hi = float(v[ok].min()), float(v[ok].max())
    span = hi - lo if hi > lo else 1.0
    x = np.linspace(2, width - 2, v.size)
    y = height - 2 - (v - lo) / span * (height - 4)
    runs, cur = [], []
    for xi, yi, good in zip(x, y, ok, strict=True):
        if good:
            cur.append(f"{xi:.1f},{yi:.1f}")
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    lines = "".join(f'<polyline fill="none" stroke="{colour}" stroke-width="1.5" '
                    f'points="{" ".join(r)}"/>' for r in runs if len(r) > 1)
    return head + f"<title>{lo:.3g} to {hi:.3g}</title>" + lines + "</svg>"


# ----------------------------------------------------------------------------- pages

def _num(x, spec: str = ".2f") -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        format(x, spec)


def _sort_key(x) -> str:
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else str(x)


def _with_interval(s: dict, key: str, spec: str = ".2f") -> str:
    iv = s.get(f"{key}_interval") or [None, None]
    tail = "" if iv[0] is None or iv[1] is None else \
        f' <span class="small">[{format(iv[0], spec)}, {format(iv[1], spec)}]</span>'
    return html.escape(_num(s.get(key), spec)) + tail


def _verdict_class(s: dict) -> str:
    if is_significant(s.get("p_value")):
        return "sig"
    return "inc" if str(s.get("verdict", "")).startswith("inconclusive") else "ns"


def page_name(entry: dict) -> str:
    """File name of a movie's page beside ``index.html`` (``<folder>.html``)."""
    stem = entry["folder"].name
    return f"{stem}.movie.html" if f"{stem}.html" == INDEX else f"{stem}.html"


def _cell(text: str, sort=None, cls: str = "") -> str:
    c = f' class="{cls}"' if cls else ""
    return f'<td{c} data-sort="{html.escape(_sort_key(sort))}">{text}</td>'


def _warnings_cell(warnings: list) -> str:
    if not warnings:
        return _cell("0", 0, "num")
    items = "".join(f"<li>{html.escape(str(w))}</li>" for w in warnings)
    return _cell(f"<details><summary>{len(warnings)}</summary><ul class=\"small\">{items}"
                 "</ul></details>", len(warnings))


def _row(entry: dict) -> str:
    link = f'<a href="{quote(page_name(entry))}">{html.escape(entry["name"])}</a>'
    cells = [_cell(link, entry["name"].lower())]
    if entry["status"] != "done":
        err = html.escape(entry.get("error", ""))
        cells.append(_cell(f"<b>FAILED</b>: {err}", "FAILED " + entry.get("error", ""),
                           "verdict"))
        cells += [_cell("—", None)] * (len(COLUMNS) - 2)
        return '<tr class="failed">' + "".join(cells) + "</tr>"
    s = entry["summary"]
    fr = entry.get("frames")
    pw = (s.get("power") or {}).get("min_detectable_r")
    c_star = np.zeros(0)
    if fr is not None and "c_star" in fr.columns:
        used = fr["used"].astype(bool) if "used" in fr.columns else slice(None)
        c_star = fr.loc[used, "c_star"].to_numpy(np.float64)
    rate, unit = t1_rate(fr)
    cls = _verdict_class(s)
    cells += [
        _cell(f'<span class="{cls}">{html.escape(str(s.get("verdict", "not tested")))}</span>',
              {"sig": "0", "ns": "1", "inc": "2"}[cls] + str(s.get("verdict", "")), "verdict"),
        _cell(_num(s.get("p_value"), ".3g"), s.get("p_value"), "num"),
        _cell(_num(pw), pw, "num"),
        _cell(_with_interval(s, "l_star"), s.get("l_star"), "num"),
        _cell(_with_interval(s, "omega_star", ".0f"), s.get("omega_star"), "num"),
        _cell(_with_interval(s, "r_max"), s.get("r_max"), "num"),
        _cell(sparkline_svg(c_star, significant=cls == "sig"), None),
        _cell(_num(rate, ".3g") + (f' <span class="small">{unit}</span>' if unit else ""),
              rate, "num"),
        _cell(f"{s.get('n_frames_used', '—')} / {s.get('n_frames', '—')}",
              s.get("n_frames_used"), "num"),
        _warnings_cell(list(s.get("warnings") or [])),
    ]
    return "<tr>" + "".join(cells) + "</tr>"


def _page(title: str, body: str, script: str = "") -> str:
    js = f"<script>{script}</script>" if script else ""
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>"
            f"<body>{body}{js}</body></html>\n")


def index_page(entries: list[dict], title: str = "tissuestress report") -> str:
    """The HTML of ``index.html`` for :func:`collect` output.

    Parameters
    ----------
    entries : list of dict
    title : str

    Returns
    -------
    str
    """
    n_fail = sum(e["status"] != "done" for e in entries)
    head = "".join(f'<th title="{html.escape(tip)}">{html.escape(h)}</th>' for h, tip in COLUMNS)
    rows = "".join(_row(e) for e in entries)
    body = (f"<h1>{html.escape(title)}</h1>"
            f'<p class="small">{len(entries)} movie(s), {n_fail} failed. Verdict at α = 0.05 '
            "from a test that keeps each series' autocorrelation and trend (first differences "
            "against AAFT surrogates); “detectable R”: the smallest correlation of "
            "frame-to-frame changes of C(l) and F(ω) that the test finds with 80 % "
            "probability at this movie's length. Click a column to sort.</p>"
            f'<table class="sortable" id="movies"><thead><tr>{head}</tr></thead>'
            f"<tbody>{rows}</tbody></table>")
    return _page(title, body, _SORT_JS)


def _kv_table(pairs) -> str:
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{v}</td></tr>" for k, v in pairs)
    return f"<table>{rows}</table>"


def _test_line(d: dict | None) -> str:
    """A correlation with its trend-robust test (``pair_correlation_test`` dicts)."""
    if not d or d.get("r") is None:
        return "—"
    iv = d.get("interval") or [None, None]
    ivs = "" if iv[0] is None else f" [{iv[0]:.2f}, {iv[1]:.2f}]"
    p = d.get("p_value")
    ps = "p not computed" if p is None else f"p = {p:.3g}"
    extra = []
    if d.get("r_diff") is not None:
        extra.append(f"R of first differences {d['r_diff']:.2f}")
    if d.get("min_detectable_r") is not None:
        extra.append(f"detectable at 80 % power: R ≥ {d['min_detectable_r']:.2f}")
    tail = f" ({'; '.join(extra)})" if extra else ""
    return html.escape(f"R = {d['r']:.2f}{ivs}, {ps}{tail}")


def _numbers(s: dict) -> str:
    sig = s.get("significance") or {}
    pw = (s.get("power") or {}).get("min_detectable_r")
    units = s.get("units") or {}
    pairs = [
        ("verdict", f'<span class="{_verdict_class(s)}">{html.escape(str(s.get("verdict")))}'
                    "</span>"),
        ("l*", _with_interval(s, "l_star")), ("ω* (deg)", _with_interval(s, "omega_star", ".0f")),
        ("R_max", _with_interval(s, "r_max")),
        ("p (R_max)", html.escape(f"{_num(s.get('p_value'), '.3g')}: {sig.get('surrogate', '')} "
                                  f"surrogates ({sig.get('n_surrogates', '—')}), detrend "
                                  f"{sig.get('detrend', '—')}; statistic (max R of the "
                                  f"detrended series) {_num(sig.get('statistic'))}")),
        ("detectable R (80 % power)", html.escape(_num(pw))),
        ("frames used / frames", f"{s.get('n_frames_used')} / {s.get('n_frames')}"),
        ("edges per frame (mean)", _num(s.get("mean_edges_per_frame"), ".0f")),
        ("units", html.escape(f"length: {units.get('length_unit', '—')} "
                              f"({units.get('pixel_size_from', '')}); time: "
                              f"{units.get('time_unit', '—')} "
                              f"({units.get('frame_interval_from', '')})")),
    ]
    for name, st in (s.get("stress") or {}).items():
        pairs.append((f"R(σ, C*), {name}", _test_line(st.get("r_sigma_c_star_test")) if
                      st.get("r_sigma_c_star_test") else html.escape(
                          f"R = {_num(st.get('r_sigma_c_star'))} (no p)")))
    for key, d in (s.get("forces") or {}).items():
        if key.startswith("r_sigma_fi_xy_"):
            pairs.append((f"R(σ_FI,xy, {key[len('r_sigma_fi_xy_'):]})", _test_line(d)))
    return _kv_table(pairs)


def _figures(entry: dict) -> str:
    folder = entry["folder"]
    pngs = sorted(p.name for p in folder.glob("*.png"))
    order = [f for f in FIGURE_CAPTIONS if f in pngs] + [f for f in pngs
                                                          if f not in FIGURE_CAPTIONS]
    figs = "".join(
        f'<figure><img src="{quote(folder.name)}/{quote(f)}" alt="{html.escape(f)}">'
        f"<figcaption>{html.escape(f)}: {html.escape(FIGURE_CAPTIONS.get(f, ''))}"
        "</figcaption></figure>" for f in order)
    return f'<div class="figs">{figs}</div>' if figs else "<p>no figures</p>"


def _frames_table(frames: pd.DataFrame | None) -> str:
    if frames is None:
        return "<p>no frames.csv</p>"
    return '<div class="scroll">' + frames.to_html(
        index=False, na_rep="", float_format=lambda v: f"{v:.4g}", border=0,
        classes="small") + "</div>"


def movie_page(entry: dict) -> str:
    """The HTML of one movie's page (:func:`page_name`) for a :func:`collect` entry.

    Parameters
    ----------
    entry : dict

    Returns
    -------
    str
    """
    name = html.escape(entry["name"])
    back = f'<p><a href="{INDEX}">← all movies</a></p>'
    if entry["status"] != "done":
        f = entry.get("failure") or {}
        body = (back + f"<h1>{name}: failed</h1>" + _kv_table([
            ("error", html.escape(entry.get("error", ""))),
            ("error type", html.escape(str(f.get("error_type", "")))),
            ("source", html.escape(str(f.get("source", ""))))]))
        return _page(f"{entry['name']} (failed)", body)
    s = entry["summary"]
    warn = "".join(f"<li>{html.escape(str(w))}</li>" for w in s.get("warnings") or [])
    params = _kv_table((k, html.escape(json.dumps(v))) for k, v in
                       (s.get("parameters") or {}).items())
    body = (back + f"<h1>{name}</h1><p class=\"small\">source: "
            f"{html.escape(str(s.get('source', '')))}</p>" + _numbers(s)
            + (f"<h2>warnings</h2><ul>{warn}</ul>" if warn else "")
            + "<h2>figures</h2>" + _figures(entry)
            + "<h2>frames (frames.csv)</h2>" + _frames_table(entry.get("frames"))
            + "<h2>parameters (summary.json)</h2>" + params)
    return _page(entry["name"], body)


def write_report(outdir, title: str | None = None) -> Path:
    """Write ``OUT/index.html`` and a page per movie from the result folders in ``outdir``.

    Parameters
    ----------
    outdir : path
        A batch output folder (``tissuestress infer -o OUT``).
    title : str, optional
        Page title (default "tissuestress report: <folder name>").

    Returns
    -------
    Path
        ``OUT/index.html``. Every page is written atomically.
    """
    outdir = Path(outdir)
    if not outdir.is_dir():
        raise FileNotFoundError(f"{outdir}: no such output folder")
    entries = collect(outdir)
    for e in entries:
        _write_text(movie_page(e), outdir / page_name(e))
    return _write_text(index_page(entries, title or f"tissuestress report: {outdir.name}"),
                       outdir / INDEX)


def _write_text(text: str, path: Path) -> Path:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return path
