"""Front-end speed against error: the junction graph vs exact periodic Voronoi geometry.

Run from the repository root::

    python benchmarks/bench_graph.py            # full run (a few minutes on 2 busy cores)
    python benchmarks/bench_graph.py --quick    # fewer seeds and repeats

It prints tables and writes ``benchmarks/results/graph.json``, ``docs/frontend_accuracy.md``
and ``docs/real_graph.png`` (the extracted graph over a real frame).

Accuracy: N random points in a periodic square box are rendered by nearest-centre assignment at
10, 20 and 40 pixels per cell diameter (pixels per sqrt(mean cell area)); the extracted edges
are matched one to one to the exact Voronoi edges lying inside the image (same cell pair,
nearest midpoint). "snapped" is the reference the issue quotes: the exact vertices snapped to
the nearest pixel corner.

Speed: one 1024 x 1024 frame with 2000 cells, after compilation, minimum over repeats of
``graph.edge_table`` (the pixel work plus building the table); in the same run skan's skeleton
analysis (``skan.Skeleton`` + ``skan.summarize``) on ``skimage.segmentation.find_boundaries``
of the same frame. Timings on a shared machine are noisy: the minimum of several repeats is
reported, single-threaded (NUMBA_NUM_THREADS does not matter: the kernels are serial).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests._helpers import (  # noqa: E402
    angle_error,
    ks_distance,
    match_edges,
    render_voronoi,
)
from tissuestress import io
from tissuestress.junctions import graph

REAL = ROOT.parent / "shared" / "data" / "real"
METHODS = {"corner test": {"refine": False}, "refined": {"refine": True},
           "refined + polish": {"refine": True, "polish": True}}


def best_time(fn, repeats):
    """Minimum wall time over repeats (s)."""
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def best_cpu(fn, repeats):
    """Minimum process CPU time over repeats (s): less sensitive to other jobs on the machine."""
    ts = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    return min(ts)


def errors(R, table):
    """Found fraction (true > 2 px), median relative length error, median angle error (>= 5 px),
    Kolmogorov distance of C(l) (normalised lengths, interior edges)."""
    m = match_edges(R, table, min_length=2.0)
    f = m["found"]
    rel = np.abs(m["length"][f] / m["true_length"][f] - 1)
    l5 = f & (m["true_length"] >= 5)
    ang = angle_error(m["angle"][l5], m["true_angle"][l5])
    tl = R.length[R.interior_mask()]
    el = np.asarray(table["length"][table["interior"]])
    ks = ks_distance(tl / tl.mean(), el / el.mean())
    return {"found": float(f.mean()), "n_true": int(f.size), "rel_length": float(np.median(rel)),
            "angle_deg": float(np.median(ang)), "ks": ks}


def snapped_errors(R):
    """The same errors for exact vertices snapped to the nearest pixel corner."""
    e = R.edges.copy()
    e = np.floor(e + 0.5) - 0.5  # corners at half-integers in x and y
    sel = R.interior_mask() & (R.length > 2.0)
    d = e[:, 2:] - e[:, :2]
    L = np.hypot(d[:, 0], d[:, 1])
    A = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180
    rel = np.abs(L[sel] / R.length[sel] - 1)
    l5 = sel & (R.length >= 5)
    return {"rel_length": float(np.median(rel)),
            "angle_deg": float(np.median(angle_error(A[l5], R.angle[l5])))}


def accuracy(seeds, repeats, n_cells=400):
    rows = []
    for s in (10, 20, 40):
        Rs = [render_voronoi(n_cells, s, seed=seed) for seed in seeds]
        snap = [snapped_errors(R) for R in Rs]
        rows.append({"px_per_cell": s, "method": "snapped exact vertices",
                     "rel_length": float(np.mean([x["rel_length"] for x in snap])),
                     "angle_deg": float(np.mean([x["angle_deg"] for x in snap]))})
        for method, kw in METHODS.items():
            res = [errors(R, graph.edge_table(R.labels, **kw)) for R in Rs]
            t = best_time(lambda R=Rs[0], kw=kw: graph.edge_table(R.labels, **kw), repeats)
            row = {"px_per_cell": s, "method": method,
                   "image": list(Rs[0].labels.shape), "ms_per_frame": 1e3 * t}
            for k in ("found", "rel_length", "angle_deg", "ks"):
                row[k] = float(np.mean([r[k] for r in res]))
            row["rel_length_worst_seed"] = float(max(r["rel_length"] for r in res))
            row["ks_worst_seed"] = float(max(r["ks"] for r in res))
            row["n_true_edges"] = int(sum(r["n_true"] for r in res))
            rows.append(row)
    return rows


def lined_accuracy(seeds):
    """Accuracy at 20 px/cell when cells are separated by 0-valued lines."""
    from scipy import ndimage
    from scipy.spatial import cKDTree
    from skimage.morphology import skeletonize
    from skimage.segmentation import find_boundaries

    rows = []
    for seed in seeds:
        R = render_voronoi(400, 20.0, seed=seed)
        lab = R.labels
        n = lab.shape[0]
        one = np.zeros(lab.shape, bool)
        one[:, :-1] |= lab[:, :-1] != lab[:, 1:]
        one[:-1] |= lab[:-1] != lab[1:]
        box = np.sqrt(len(R.points))
        c = (np.arange(n) + 0.5) / R.scale
        xx, yy = np.meshgrid(c, box - c)
        q = np.column_stack([xx.ravel(), yy.ravel()])
        d, idx = cKDTree(R.points, boxsize=box).query(q, k=2)
        sep = R.points[idx[:, 1]] - R.points[idx[:, 0]]
        sep -= box * np.round(sep / box)
        dist = ((d[:, 1] ** 2 - d[:, 0] ** 2) / (2 * np.hypot(*sep.T)) * R.scale).reshape(n, n)
        sk = skeletonize(find_boundaries(np.tile(lab, (3, 3)), mode="thick"))[n:2 * n, n:2 * n]
        variants = {
            "touching labels": lab,
            "1-px lines, 4-connected, one-sided": np.where(one, 0, lab),
            "3-px lines (within 1.5 px of the boundary)": np.where(dist < 1.5, 0, lab),
            "8-connected skeleton lines": np.where(sk, 0, lab),
            "3-px lines, dilated skeleton": np.where(
                ndimage.binary_dilation(sk, np.ones((3, 3), bool)), 0, lab),
        }
        for name, v in variants.items():
            rows.append({"variant": name, "seed": seed, **errors(R, graph.edge_table(v))})
    out = []
    for name in dict.fromkeys(r["variant"] for r in rows):
        sel = [r for r in rows if r["variant"] == name]
        out.append({"variant": name, **{k: float(np.mean([r[k] for r in sel]))
                                          for k in ("found", "rel_length", "angle_deg", "ks")}})
    return out


def speed(repeats):
    n_cells = 2000
    R = render_voronoi(n_cells, 1024 / np.sqrt(n_cells), seed=0)
    lab = R.labels
    assert lab.shape == (1024, 1024)
    out = {"image": list(lab.shape), "cells": n_cells}
    for key, kw in (("raw", {"refine": False}), ("refined", {}), ("polished", {"polish": True})):
        graph.edge_table(lab, **kw)  # compile / warm
        out[f"edge_table_{key}_ms"] = 1e3 * best_time(
            lambda kw=kw: graph.edge_table(lab, **kw), repeats)
        out[f"edge_table_{key}_cpu_ms"] = 1e3 * best_cpu(
            lambda kw=kw: graph.edge_table(lab, **kw), repeats)
    t = graph.edge_table(lab)
    out["edges"] = len(t)
    out["interior_edges"] = int(t.interior.sum())
    # a stage breakdown of the default path
    from tissuestress.junctions import graph_kernels as K

    l32 = np.ascontiguousarray(lab, dtype=np.int32)
    gi, gj, _, _ = K.find_corners(l32)
    out["stage_ms"] = {
        "int32 copy": 1e3 * best_time(lambda: np.array(lab, dtype=np.int32), repeats),
        "corner test": 1e3 * best_time(lambda: K.find_corners(l32), repeats),
        "edge tracing": 1e3 * best_time(lambda: K.trace_edges(l32, gi, gj, False, 10), repeats),
        "extract (all)": 1e3 * best_time(lambda: graph.extract(lab), repeats),
    }
    g = graph.extract(lab)
    out["stage_ms"]["table"] = 1e3 * best_time(lambda: g.table(), repeats)
    # the same frame with 1-px boundary lines (line filling adds to the pixel work)
    one = np.zeros(lab.shape, bool)
    one[:, :-1] |= lab[:, :-1] != lab[:, 1:]
    one[:-1] |= lab[:-1] != lab[1:]
    lined = np.where(one, 0, lab)
    graph.edge_table(lined)
    out["edge_table_1px_lines_ms"] = 1e3 * best_time(lambda: graph.edge_table(lined), repeats)
    out["edge_table_1px_lines_cpu_ms"] = 1e3 * best_cpu(lambda: graph.edge_table(lined), repeats)
    try:
        import skan
        from skimage.segmentation import find_boundaries

        def run_skan():
            sk = skan.Skeleton(find_boundaries(lab))
            return skan.summarize(sk, separator="_")

        run_skan()  # compile skan's numba code
        bnd = find_boundaries(lab)
        out["skan_version"] = skan.__version__
        out["find_boundaries_ms"] = 1e3 * best_time(lambda: find_boundaries(lab), repeats)
        out["skan_skeleton_summarize_ms"] = 1e3 * best_time(
            lambda: skan.summarize(skan.Skeleton(bnd), separator="_"), max(3, repeats // 3))
        out["skan_total_ms"] = out["find_boundaries_ms"] + out["skan_skeleton_summarize_ms"]
        out["skan_total_cpu_ms"] = 1e3 * best_cpu(run_skan, max(3, repeats // 3))
        # the same on 1-px lines: find_boundaries(mode="inner") of the cells is 1 px on each
        # side; a skeletonised boundary is what skan is made for
        from skimage.morphology import skeletonize

        thin = skeletonize(bnd)
        out["skeletonize_ms"] = 1e3 * best_time(lambda: skeletonize(bnd), max(3, repeats // 3))
        out["skan_on_skeleton_ms"] = 1e3 * best_time(
            lambda: skan.summarize(skan.Skeleton(thin), separator="_"), max(3, repeats // 3))
    except ImportError as exc:  # pragma: no cover
        out["skan_note"] = f"skan not importable: {exc}"
    return out


def real_counts(repeats):
    out = {}
    files = [REAL / "forsys_in_vivo" / f"t_{i}.tif" for i in range(5)]
    movies = {}
    if all(f.exists() for f in files):
        movies["forsys_in_vivo t_0..t_4 (skeleton)"] = io.read_frames(files)
    ep = REAL / "epitools_wingdisc" / "benchmark_CLabels_8frames.tif"
    if ep.exists():
        movies["epitools_wingdisc benchmark_CLabels_8frames (labels)"] = io.read_frames(ep)
    for name, movie in movies.items():
        frames = []
        for t, lab in enumerate(movie):
            g = graph.extract(lab)
            inner = ~(g.vertex_border | g.vertex_background)
            frames.append({
                "frame": t, "cells": g.n_cells, "vertices": g.n_vertices,
                "interior_vertices": int(inner.sum()),
                "mean_interior_degree": float(g.vertex_degree[inner].mean()),
                "edges": g.n_edges, "interior_edges": int(g.interior.sum()),
                "merged": g.n_merged, "ms": 1e3 * best_time(lambda lab=lab: graph.extract(lab),
                                                            repeats),
            })
        out[name] = {"shape": list(movie.shape), "frames": frames}
    return out, movies


def plot_real(movies, dest):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from skimage.segmentation import find_boundaries

    items = list(movies.items())
    if not items:
        return None
    fig, axes = plt.subplots(len(items), 1, figsize=(11, 4.2 * len(items)),
                             gridspec_kw={"height_ratios": [1] * len(items)})
    axes = np.atleast_1d(axes)
    for ax, (name, movie) in zip(axes, items, strict=True):
        lab = movie[0]
        g = graph.extract(lab)
        h, w = lab.shape
        ax.imshow(find_boundaries(lab, mode="inner") | (lab == 0), cmap="Greys", alpha=0.35,
                  extent=(-0.5, w - 0.5, -(h - 0.5), 0.5), interpolation="nearest")
        seg = g.vertices[g.edges]
        colours = np.where(g.interior[:, None], [[0.85, 0.1, 0.1, 1]], [[0.1, 0.3, 0.9, 1]])
        ax.add_collection(LineCollection(seg, colors=colours, linewidths=1.4))
        inner = ~(g.vertex_border | g.vertex_background)
        ax.scatter(*g.vertices[inner].T, s=9, c="k", zorder=3)
        ax.scatter(*g.vertices[~inner].T, s=9, c="tab:orange", zorder=3)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(-(h - 0.5), 0.5)
        ax.set_aspect("equal")
        ax.set_title(f"{name}, frame 0: {g.n_cells} cells, {g.n_vertices} vertices, "
                     f"{int(g.interior.sum())} interior edges (red; blue: touching "
                     "background/border)", fontsize=9)
        ax.set_xlabel("x = column (px)")
        ax.set_ylabel("y = -row (px)")
    fig.tight_layout()
    fig.savefig(dest, dpi=130)
    plt.close(fig)
    return dest


def fmt_table(rows, cols, heads):
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = []
        for c, f in cols:
            v = r.get(c, "")
            cells.append(f.format(v) if v != "" else "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and repeats")
    ap.add_argument("--no-docs", action="store_true", help="do not rewrite docs/")
    args = ap.parse_args(argv)
    seeds = (1, 2) if args.quick else (1, 2, 3, 4)
    repeats = 5 if args.quick else 15
    graph.extract(np.kron(np.arange(1, 10).reshape(3, 3), np.ones((4, 4), int)))  # compile
    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.1f} on {os.cpu_count()} cores (timings are noisier above 1)")

    t0 = time.time()
    acc = accuracy(seeds, max(3, repeats // 3))
    lined = lined_accuracy(seeds[:2])
    spd = speed(repeats)
    real, movies = real_counts(max(3, repeats // 3))
    result = {"accuracy": acc, "lined_20px": lined, "speed_1024": spd, "real": real,
              "seeds": list(seeds), "n_cells_accuracy": 400, "versions": io.versions(),
              "load_average_at_start": load,
              "wall_seconds": time.time() - t0}
    out = ROOT / "benchmarks" / "results" / "graph.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    io.write_json(result, out)

    acc_tab = fmt_table(acc, [("px_per_cell", "{}"), ("method", "{}"), ("image", "{}"),
                              ("found", "{:.4f}"), ("rel_length", "{:.2%}"),
                              ("angle_deg", "{:.2f}"), ("ks", "{:.4f}"),
                              ("ms_per_frame", "{:.1f}")],
                        ["px/cell", "method", "image", "found (true > 2 px)",
                         "median rel. length error", "median angle error (deg, >= 5 px)",
                         "KS distance of C(l)", "ms/frame"])
    lined_tab = fmt_table(lined, [("variant", "{}"), ("found", "{:.4f}"),
                                  ("rel_length", "{:.2%}"), ("angle_deg", "{:.2f}"),
                                  ("ks", "{:.4f}")],
                          ["20 px/cell, refined", "found", "median rel. length error",
                           "median angle error (deg)", "KS of C(l)"])
    floors = []
    for r in acc:
        if r["px_per_cell"] != 20 or r["method"] == "snapped exact vertices":
            continue
        checks = [("found >= 0.99", r["found"] >= 0.99),
                  ("rel. length <= 3 %", r["rel_length"] <= 0.03),
                  ("angle <= 2 deg", r["angle_deg"] <= 2.0),
                  ("KS <= 0.03", r["ks"] <= 0.03)]
        if r["method"].startswith("refined"):
            checks += [("aim: rel. length <= 1 %", r["rel_length"] <= 0.01),
                       ("aim: angle <= 0.5 deg", r["angle_deg"] <= 0.5)]
        floors.append(f"- 20 px/cell, {r['method']}: " + ", ".join(
            f"{name} {'PASS' if ok else 'FAIL'}" for name, ok in checks))
    floors = "\n".join(floors)
    real_rows = []
    for name, rec in real.items():
        for f in rec["frames"]:
            real_rows.append({"movie": name, **f})
    real_tab = fmt_table(real_rows, [("movie", "{}"), ("frame", "{}"), ("cells", "{}"),
                                     ("vertices", "{}"), ("interior_vertices", "{}"),
                                     ("mean_interior_degree", "{:.3f}"), ("edges", "{}"),
                                     ("interior_edges", "{}"), ("merged", "{}"),
                                     ("ms", "{:.1f}")],
                         ["movie", "frame", "cells", "vertices", "interior vertices",
                          "mean interior degree", "edges", "interior edges", "merged", "ms"])
    spd_lines = [
        f"- machine load average at the start of the run: {load:.1f} on {os.cpu_count()} cores "
        "(other jobs share the cores; wall times are minima over repeats, CPU times are the "
        "process's own).",
        f"- `graph.edge_table` on one 1024 x 1024 frame, {spd['cells']} cells "
        f"({spd['edges']} edges): **{spd['edge_table_refined_ms']:.1f} ms refined** "
        f"(CPU {spd['edge_table_refined_cpu_ms']:.1f} ms), {spd['edge_table_raw_ms']:.1f} ms "
        f"corner test only (CPU {spd['edge_table_raw_cpu_ms']:.1f} ms), "
        f"{spd['edge_table_polished_ms']:.1f} ms refined + polish "
        f"(CPU {spd['edge_table_polished_cpu_ms']:.1f} ms); with 1-px boundary "
        f"lines (line filling) {spd['edge_table_1px_lines_ms']:.1f} ms "
        f"(CPU {spd['edge_table_1px_lines_cpu_ms']:.1f} ms).",
        "- stages (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in spd["stage_ms"].items()) + ".",
    ]
    if "skan_total_ms" in spd:
        spd_lines.append(
            f"- skan {spd['skan_version']} on the same frame: find_boundaries "
            f"{spd['find_boundaries_ms']:.1f} ms + Skeleton + summarize "
            f"{spd['skan_skeleton_summarize_ms']:.1f} ms = {spd['skan_total_ms']:.1f} ms "
            f"(CPU {spd['skan_total_cpu_ms']:.1f} ms) "
            "(skan gives pixel paths between junction pixels, not cell pairs); on the "
            f"skeletonised boundaries (skeletonize {spd['skeletonize_ms']:.1f} ms) skan takes "
            f"{spd['skan_on_skeleton_ms']:.1f} ms.")
    else:
        spd_lines.append(f"- skan: {spd['skan_note']}")
    print(f"\nAccuracy against exact periodic Voronoi geometry (N = 400, seeds {seeds})")
    print(acc_tab)
    print(floors)
    print("\nBoundary-line styles at 20 px/cell")
    print(lined_tab)
    print("\nSpeed")
    print("\n".join(spd_lines))
    print("\nReal data")
    print(real_tab)
    print(f"\nwrote {out}")
    if not args.no_docs:
        fig = plot_real(movies, ROOT / "docs" / "real_graph.png")
        write_doc(acc_tab, lined_tab, real_tab, spd_lines, seeds, fig is not None, floors)
    return 0


DOC = """# Front-end accuracy and speed: label images to junction graphs

Made by `python benchmarks/bench_graph.py` (numbers in `benchmarks/results/graph.json`); do
not edit the tables by hand. Method: see the docstring of `tissuestress/junctions/graph.py`.

## Method in short
- **Boundary lines.** 0-valued pixels are background when they belong to the opening of the
  0-set by a 7 x 7 square (0-regions at least 7 px wide somewhere, for `max_line_width=3`),
  otherwise boundary-line pixels. Line pixels are handed to the neighbouring cells by rounds of
  label propagation (majority of already-assigned 4-neighbours, else diagonal neighbours; ties
  broken by a pixel hash so a symmetric line is split on average along its middle). The corner
  test then looks *through* the lines; a line's pixels are never background.
- **Vertices** are pixel corners whose 2 x 2 window holds >= 3 labels (background and the
  outside of the image count as labels): half-integer positions, no skeleton.
- **Edges** are crack paths (pixel sides between the same two cells) from vertex to vertex,
  followed in a numba kernel that also sums the crack midpoints' first and second moments.
- **Refinement** (default): a total-least-squares line per edge through its crack midpoints
  (for a curved edge, whose line passes more than 1 px from one of its end corners, the
  line through the 10 cracks nearest to each end instead); each vertex moves to the
  sample-weighted least-squares intersection of the lines its edges offer it.
  Costs ~1 ms per 1024 x 1024 frame because the sums come out of the tracing pass.
- **Polish** (`polish=True`, off by default): the vertices are then fitted jointly so that
  each edge's crack midpoints lie as close as possible to the straight chord between its two
  vertices (3 Gauss-Seidel sweeps of Gauss-Newton steps).
- **Merging**: vertices joined by an edge no longer than `merge_distance` (after refinement;
  default 0.5 px refined, 1 px raw) are merged (4-fold vertices, clusters).

## Accuracy against exact periodic Voronoi geometry
N = 400 uniform random points (Poisson Voronoi, many short edges), seeds {seeds}, mean over
seeds. Rendered by nearest-centre assignment (touching labels); *px/cell* = pixels per
sqrt(mean cell area). Exact edges lying inside the image and at least 1.5 px from its border
are matched one to one (same cell pair, nearest midpoint) to the extracted edges. "found":
fraction of exact edges longer than 2 px that have a match; relative length error over found
edges > 2 px; angle error over found edges >= 5 px; KS: Kolmogorov distance between the
c.d.f.s C(l) of normalised lengths l = L / mean(L) of all exact interior edges and all
extracted interior edges (so edges lost to merging count against it). "snapped exact
vertices": the exact vertices moved to the nearest pixel corner (the issue's reference floor).
Times: minimum over repeats of `graph.edge_table` on one frame, one core, noisy shared
machine.

{acc}

Issue floors at 20 px/cell: found >= 99 %, median relative length error <= 3 %, median angle
error <= 2 deg, KS <= 0.03; the refinement aims at <= 1 % and <= 0.5 deg.

{floors}

Reading the table: the raw corner test is slightly worse than snapping the exact vertices to
their nearest corner, because the corner where three labels meet is not always the nearest
one, and its C(l) is further off (it also merges every one-crack edge). The refinement removes
most of the pixel error; what remains (about 0.14 px median vertex error at 20 px/cell) is
close to what a digitised straight boundary of 10-20 px can tell: a maximum-margin line fit
(tried) did not improve on the least-squares fit. KS is dominated by the true edges shorter
than about 1 px that a pixel grid cannot resolve (Poisson Voronoi has many of them).

## Boundary-line styles
The same tessellations with 0-valued lines between the cells (labels of the cells kept), refined.
Lines hide the true boundary inside a band 1-3 px wide, so errors are larger than for touching
labels; the skeleton from `skimage.morphology.skeletonize` is not centred on the true boundary.

{lined}

## Speed (1024 x 1024, 2000 cells, after compilation)
{speed}

Floor: <= 30 ms. The reference peer tool (ForSys 1.1.6) needs 5-6.6 s for one 48-cell frame.

## Real data
Per-frame counts on the real movies of `../shared/data/real/` (third-party, not copied into
the repository; see its README). Interior vertices: not touching background or the border.

{real}

{figure}

## Limits worth knowing
- Refinement treats a curved edge by its local direction at each end (10 cracks), which is
  noisier than a whole-edge fit. Polish assumes straight edges everywhere: on the curved
  junctions of the forsys movie it drags vertices towards the best-fitting chords (moves of
  up to its 1.5 px cap), so do not use `polish=True` on curved tissue.
- A pixelated 4-fold vertex and a true edge shorter than about 0.5 px cannot be told apart
  from the pixels; with the defaults most 4-fold vertices merge (95 of 98 in the rotated
  square lattice of the tests) and the rest stay as two 3-fold vertices joined by a sub-pixel
  edge
  (`refine=False`, or a larger `merge_distance`, merges them all).
- 0-regions narrower than `2 max_line_width + 1` px everywhere count as lines: a 4-6 px gap
  between two tissue pieces is bridged with the default 3. Where a line meets a background
  region its last pixels join the background (the opening), so that rim vertex sits about
  1 px inside the tissue.
- Ties across a symmetric line are split by a pixel hash: the filled boundary is unbiased on
  average but ragged, which is why lines cost accuracy (table above).
- Vertices on the image border stay on it (not refined); edges touching the border or the
  background are flagged and excluded from `interior`.
"""


def write_doc(acc, lined, real, speed_lines, seeds, have_fig, floors):
    fig = ("![extracted junction graph over real frames](real_graph.png)\n\n"
           "`docs/real_graph.png`: the graph extracted from frame 0 of each real movie "
           "(red: interior edges, blue: edges touching background or the image border; black "
           "dots: interior vertices; orange: vertices on the rim) over the label boundaries."
           if have_fig else "(real data absent: no figure)")
    text = DOC.format(seeds=list(seeds), acc=acc, lined=lined, speed="\n".join(speed_lines),
                      real=real, figure=fig, floors=floors)
    dest = ROOT / "docs" / "frontend_accuracy.md"
    with io.atomic_path(dest) as tmp:
        tmp.write_text(text)
    print(f"wrote {dest}")


if __name__ == "__main__":
    sys.exit(main())
