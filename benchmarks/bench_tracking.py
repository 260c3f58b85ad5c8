"""Cell tracking and T1 detection on rendered simulator movies: accuracy and cost.

Run from the repository root::

    python benchmarks/bench_tracking.py --cache /work/scratch/tracking    # 15 seeds + noise + 1024²
    python benchmarks/bench_tracking.py --quick                         # 3 seeds, no noise run
    python benchmarks/bench_tracking.py --cache ... --first-seed 16 --seeds 5 --no-noise \
        --no-large -o benchmarks/results/tracking_fresh.json             # fresh seeds

**Movies.** ``sim.shear`` of N = 100 cells at p0 = 3.72 from γ = 0 to 1 (Δγ = 2·10⁻³: 501
states), every state rendered (``sim.render``, 16 px per cell diameter: 160 × 160 px, one frame
per strain step); each frame is split into connected components (the periodic box wraps cells
across the image border: the image is a field of view) and its label ids are scrambled. The
imaging-noise run adds smooth boundary jitter (``sim.imaging.warp_boundaries`` through
``render(warp=0.5, warp_correlation=3)``: 0.5 px r.m.s. over 3 px) to every frame. Simulations
and renders are cached in ``--cache`` (default ``benchmarks/cache``, ignored by git).

**Truth and scoring.** The simulator's T1 list between consecutive states
(``sim.simulated_t1``: Delaunay neighbour exchanges, cells named by render label). Detected
T1s (``tracking.t1_events`` on ``tracking.track``) are renamed to simulator cells and matched to
the true ones with ``tracking.match_t1(tolerance=2)`` (same lost and gained pairs, the true
step within 2 frames of the detected four-fold phase ``frame_lost .. frame``) over the whole
image; recall counts the true T1s whose site lies at least one cell diameter inside the image,
precision the detections whose site does. *Avalanche frames*: steps with more than 10
simulator T1s. When the detector marks T1s ``uncertain`` (frames where the link confidence
collapsed), recall and precision are also given on the certain ones (truth in flagged frames
left out of that recall).

**Identity breaks.** Between consecutive frames, a true cell that does not touch the image
border in either frame and is one component in both, whose track id changes (a lost link or a
swap), or a track id that passes to another true cell. Counted overall and in avalanche frames.

**Cost.** CPU seconds (``time.process_time``, one process) of ``track`` and of the junction
graphs (``graph.edge_table``) of the same frames, in ms per frame, on the simulator movies and
on a 1024 × 1024 synthetic movie of about 2,000 cells (nearest-seed Voronoi over seeds that
follow a shear flow of 0.3 px per frame per 100 px, a drift of 2 px per frame and a random walk
of 0.3 px; ids scrambled per frame; 30 frames; ``track(keep_labels=False)`` as ``infer`` runs
it, and with the relabelled movie kept; minimum of 3 interleaved runs). The machine is shared (2 cores, many users):
timings are upper bounds, and only their ratio within one run is meaningful.

Prints a table and writes ``benchmarks/results/tracking.json``. ``--speed``: only the cost of
the tracking stage (``track`` + ``t1_events`` from the edge table) against the junction graphs
on the real WT3 movie (when ``$TISSUESTRESS_REAL_DATA`` or ``../shared/data/real`` holds it), the 1024² movie and simulator
seeds 1-5, minimum of 3 interleaved runs: ``benchmarks/results/tracking_speed.json``
(``--before FILE`` keeps the same measurement of older code, run in the same session).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tissuestress import io, sim  # noqa: E402
from tissuestress.junctions import graph, tracking  # noqa: E402

N_CELLS, P0, GAMMA, DGAMMA, PX, BIG = 100, 3.72, 1.0, 2e-3, 16, 10


def simulate(seed: int, cache: Path):
    """The cached shear run of one seed (positions of every step)."""
    d = cache / "sims" / f"n{N_CELLS}_p{round(P0 * 100)}_s{seed}"
    if not (d / "done").exists():
        st = sim.random_state(N_CELLS, seed=seed, p0=P0)
        res = sim.shear(st, sim.ShearConfig(p0=P0, gamma_max=GAMMA, dgamma=DGAMMA,
                                            record_positions=True))
        res.save(d)
        (d / "done").write_text("ok\n")
    return sim.load_run(d)


def movie_of(seed: int, cache: Path, noise: bool):
    """(scrambled movie, per-frame true label of each id, true T1 table) of one seed."""
    f = cache / "renders" / f"s{seed}_px{PX}{'_noise' if noise else ''}.npz"
    truth_file = cache / "renders" / f"s{seed}_t1.parquet"
    if f.exists() and truth_file.exists():
        z = np.load(f, allow_pickle=True)
        return z["movie"], list(z["truth_cc"]), pd.read_parquet(truth_file)
    f.parent.mkdir(parents=True, exist_ok=True)
    states = simulate(seed, cache).states()
    kw = {"warp": 0.5, "warp_correlation": 3.0} if noise else {}
    movie = sim.render_movie(states, PX, seed=seed, **kw)
    scr, truth = sim.scrambled_ids(movie, np.random.default_rng(seed + 777))
    t1 = sim.simulated_t1(states, PX)
    t1.to_parquet(truth_file)
    arr = np.empty(len(truth), object)
    arr[:] = truth
    np.savez_compressed(f, movie=scr, truth_cc=arr)
    return scr, truth, t1


def identity_breaks(tr, truth, big):
    """(breaks, breaks in avalanche frames) as defined in the module docstring."""
    tk = tr.tracks[["index", "id", "label", "border"]].copy()
    tk["true"] = [truth[i][lab] for i, lab in zip(tk["index"], tk["label"], strict=True)]
    single = ~tk.duplicated(["index", "true"], keep=False)
    inner = tk[single & ~tk["border"]]
    by_t = {t: g.set_index("true")["id"] for t, g in inner.groupby("index")}
    owner = {t: g.groupby("id")["true"].first() for t, g in tk.groupby("index")}
    n = n_big = 0
    for t in range(1, int(tk["index"].max()) + 1):
        a, b = by_t.get(t - 1), by_t.get(t)
        if a is None or b is None:
            continue
        common = a.index.intersection(b.index)
        lost = int((a.loc[common].to_numpy() != b.loc[common].to_numpy()).sum())
        ob, oa = owner[t], owner[t - 1]
        ids = ob.index.intersection(oa.index)
        swap = int((ob.loc[ids].to_numpy() != oa.loc[ids].to_numpy()).sum())
        n += lost + swap
        n_big += (lost + swap) * (t in big)
    return n, n_big


def score(det, truth_t1, shape, big):
    """Counts (true, detected, found, matched) overall, in avalanche frames and on the
    certain T1s (when the detector marks ``uncertain`` ones)."""
    h, w = shape

    def inside(df):
        return ((df["x"] > PX) & (df["x"] < w - PX) & (-df["y"] > PX)
                & (-df["y"] < h - PX)).to_numpy()

    r = tracking.match_t1(det, truth_t1, tolerance=2)
    ti, di = inside(truth_t1), inside(det)
    tb, db = truth_t1["frame"].isin(big).to_numpy(), det["frame"].isin(big).to_numpy()
    unc = det["uncertain"].to_numpy(bool) if "uncertain" in det else np.zeros(len(det), bool)
    flagged = set(det.attrs.get("uncertain_frames", ()))
    tf = truth_t1["frame"].isin(flagged).to_numpy()
    out = {}
    for part, ts, ds in (("all", ti, di), ("avalanche", ti & tb, di & db),
                         ("certain", ti & ~tf, di & ~unc),
                         ("certain_avalanche", ti & tb & ~tf, di & db & ~unc)):
        out[part] = np.array([ts.sum(), ds.sum(), r["found"][ts].sum(), r["matched"][ds].sum()])
    out["uncertain"] = np.array([int((unc & di).sum()), int((unc & di & r["matched"]).sum()),
                                 int((ti & tf).sum()), 0])
    return out


def cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def run_seed(seed, cache, noise):
    movie, truth, truth_t1 = movie_of(seed, cache, noise)
    n_step = truth_t1.groupby("frame").size()
    big = set(n_step.index[n_step > BIG].tolist())
    t_track, tr = cpu(lambda: tracking.track(movie))
    t_graph, table = cpu(lambda: graph.edge_table(movie))
    t_t1, t1 = cpu(lambda: tracking.t1_events(tr, edges=table))
    det = sim.t1_in_true_ids(t1, tr, truth)
    det.attrs.update(t1.attrs)
    sc = score(det, truth_t1, movie.shape[1:], big)
    br, br_big = identity_breaks(tr, truth, big)
    return sc, {"seed": seed, "frames": len(movie), "avalanche_frames": len(big),
                "breaks": br, "breaks_avalanche": br_big, "track_s": t_track,
                "graphs_s": t_graph, "t1_s": t_t1}


def rates(counts):
    nt, nd, nf, nm = (int(v) for v in counts)
    return {"n_true": nt, "n_detected": nd, "recall": nf / nt if nt else float("nan"),
            "precision": nm / nd if nd else float("nan")}


def accuracy(seeds, cache, noise):
    tot: dict = {}
    rows = []
    for s in seeds:
        sc, row = run_seed(s, cache, noise)
        rows.append(row)
        for k, v in sc.items():
            tot[k] = tot.get(k, 0) + v
        print(f"  seed {s:3d}: true {sc['all'][0]:3d} found {sc['all'][2]:3d} detected "
              f"{sc['all'][1]:3d} matched {sc['all'][3]:3d}  breaks {row['breaks']:3d}",
              flush=True)
    frames = sum(r["frames"] for r in rows)
    res = {k: rates(tot[k]) for k in ("all", "avalanche", "certain", "certain_avalanche")}
    res["uncertain"] = {"n_detected": int(tot["uncertain"][0]),
                        "n_matched": int(tot["uncertain"][1]),
                        "n_true_in_flagged_frames": int(tot["uncertain"][2])}
    res.update({
        "noise": noise, "seeds": list(seeds), "frames": frames,
        "avalanche_frames": sum(r["avalanche_frames"] for r in rows),
        "identity_breaks": sum(r["breaks"] for r in rows),
        "identity_breaks_avalanche": sum(r["breaks_avalanche"] for r in rows),
        "track_ms_per_frame": 1e3 * sum(r["track_s"] for r in rows) / frames,
        "graphs_ms_per_frame": 1e3 * sum(r["graphs_s"] for r in rows) / frames,
        "t1_ms_per_frame": 1e3 * sum(r["t1_s"] for r in rows) / frames,
        "stage_over_graphs": sum(r["track_s"] + r["t1_s"] for r in rows)
        / sum(r["graphs_s"] for r in rows), "per_seed": rows})
    return res


def synthetic_movie(n_cells=2300, shape=(1024, 1024), n_frames=30, seed=0):
    """Nearest-seed Voronoi movie of seeds in a flow (module docstring), ids scrambled."""
    rng = np.random.default_rng(seed)
    h, w = shape
    pad = 30.0
    pts = np.column_stack([rng.uniform(-pad, h + pad, n_cells),
                           rng.uniform(-pad, w + pad, n_cells)])
    rr, cc = np.mgrid[0:h, 0:w]
    pix = np.column_stack([rr.ravel(), cc.ravel()])
    movie = np.zeros((n_frames, h, w), np.int32)
    for t in range(n_frames):
        _, idx = cKDTree(pts).query(pix)
        movie[t] = (rng.permutation(n_cells) + 1)[idx.reshape(shape)]
        pts[:, 1] += 2.0 + 0.003 * (pts[:, 0] - h / 2)
        pts += rng.normal(0, 0.3, pts.shape)
        pts[:, 1] = np.mod(pts[:, 1] + pad, w + 2 * pad) - pad
    return movie


def cost_large(repeats=3):
    """CPU ms per frame of ``track`` (as ``infer`` runs it: ``keep_labels=False``; and with
    the relabelled movie kept) and of the junction graphs on the 1024² movie; the minimum
    over ``repeats`` interleaved runs (the machine is shared)."""
    movie = synthetic_movie()
    tracking.track(movie[:3])  # compile
    graph.edge_table(movie[:1])
    best = {"track": np.inf, "track_keep_labels": np.inf, "graphs": np.inf}
    for _ in range(repeats):
        t, tr = cpu(lambda: tracking.track(movie, keep_labels=False))
        best["track"] = min(best["track"], t)
        best["track_keep_labels"] = min(best["track_keep_labels"],
                                        cpu(lambda: tracking.track(movie))[0])
        best["graphs"] = min(best["graphs"], cpu(lambda: graph.edge_table(movie))[0])
    cells = int(np.median([len(np.unique(f)) for f in movie[:3]]))
    n = len(movie)
    return {"frames": n, "shape": list(movie.shape[1:]), "cells": cells, "repeats": repeats,
            "track_ms_per_frame": 1e3 * best["track"] / n,
            "track_keep_labels_ms_per_frame": 1e3 * best["track_keep_labels"] / n,
            "graphs_ms_per_frame": 1e3 * best["graphs"] / n, "n_tracks": tr.n_tracks}


def stage_cost(movie, repeats=3):
    """CPU ms per frame (minimum over ``repeats`` interleaved runs) of ``track`` (as ``infer``
    runs it, ``keep_labels=False``), of the junction graphs (``graph.edge_table``) and of
    ``t1_events`` from that edge table, and the tracking stage (track + T1s) over the
    graphs."""
    tracking.track(movie[:3])  # compile
    graph.edge_table(movie[:2])
    best = [np.inf] * 3
    for _ in range(repeats):
        t_track, tr = cpu(lambda: tracking.track(movie, keep_labels=False))
        t_graph, table = cpu(lambda: graph.edge_table(movie))
        t_t1, t1 = cpu(lambda tr=tr, table=table: tracking.t1_events(tr, edges=table))
        best = [min(b, v) for b, v in zip(best, (t_track, t_graph, t_t1), strict=True)]
    n = len(movie)
    return {"frames": n, "shape": list(movie.shape[1:]),
            "cells_first_last": [int(tr.tracks["index"].eq(0).sum()),
                                 int(tr.tracks["index"].eq(n - 1).sum())],
            "track_ms_per_frame": 1e3 * best[0] / n, "graphs_ms_per_frame": 1e3 * best[1] / n,
            "t1_ms_per_frame": 1e3 * best[2] / n,
            "stage_over_graphs": (best[0] + best[2]) / best[1], "n_tracks": tr.n_tracks,
            "n_t1": int(len(t1))}


def speed(cache, seeds, repeats=3):
    """The tracking stage against the graphs (``stage_cost``) on the real WT3 movie (when
    present), the 1024² synthetic movie and the simulator movies of ``seeds`` (each run
    over their frames concatenated movie by movie: the sums of the per-movie times)."""
    rows = {}
    real = Path(os.environ.get("TISSUESTRESS_REAL_DATA", ROOT.parent / "shared" / "data" / "real"))
    wt3 = real / "ishihara_wt3" / "skeleton_wt3.tif"
    if wt3.exists():
        rows["ishihara_wt3"] = stage_cost(np.asarray(io.read_frames(wt3)), repeats)
    rows["synthetic_1024"] = stage_cost(synthetic_movie(), repeats)
    sims = [stage_cost(movie_of(s, cache, False)[0], repeats) for s in seeds]
    frames = sum(r["frames"] for r in sims)
    tot = {k: sum(r[k] * r["frames"] for r in sims) / frames
           for k in ("track_ms_per_frame", "graphs_ms_per_frame", "t1_ms_per_frame")}
    rows["simulator_160"] = {"seeds": list(seeds), "frames": frames, **tot,
                             "stage_over_graphs": (tot["track_ms_per_frame"]
                                                   + tot["t1_ms_per_frame"])
                             / tot["graphs_ms_per_frame"]}
    return rows


def print_speed(rows):
    print(f"\n{'movie':16s} {'frames':>6s} {'track':>6s} {'T1s':>6s} {'graphs':>6s} "
          f"{'stage/graphs':>12s}   (CPU ms per frame)")
    for name, r in rows.items():
        print(f"{name:16s} {r['frames']:6d} {r['track_ms_per_frame']:6.2f} "
              f"{r['t1_ms_per_frame']:6.2f} {r['graphs_ms_per_frame']:6.2f} "
              f"{r['stage_over_graphs']:12.2f}")


def print_table(name, r):
    print(f"\n{name}: {len(r['seeds'])} seeds, {r['frames']} frames, "
          f"{r['avalanche_frames']} avalanche frames")
    print(f"  {'frames':22s} {'true':>5s} {'detected':>8s} {'recall':>7s} {'precision':>9s}")
    for k in ("all", "avalanche", "certain", "certain_avalanche"):
        v = r[k]
        print(f"  {k:22s} {v['n_true']:5d} {v['n_detected']:8d} {v['recall']:7.3f} "
              f"{v['precision']:9.3f}")
    u = r["uncertain"]
    print(f"  uncertain T1s: {u['n_detected']} ({u['n_matched']} of them true); true T1s in "
          f"flagged frames: {u['n_true_in_flagged_frames']}")
    print(f"  identity breaks: {r['identity_breaks']} ({r['identity_breaks_avalanche']} in "
          f"avalanche frames)")
    print(f"  CPU ms per frame: track {r['track_ms_per_frame']:.1f}, junction graphs "
          f"{r['graphs_ms_per_frame']:.1f}, T1s from the edge table {r['t1_ms_per_frame']:.1f} "
          f"(tracking stage / graphs: {r['stage_over_graphs']:.2f})")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=15, help="number of seeds (at least 12)")
    p.add_argument("--first-seed", type=int, default=1,
                   help="seeds FIRST..FIRST+SEEDS-1 (16 and up: fresh seeds, not used while "
                        "the rules and the tracker were tuned)")
    p.add_argument("--noise-seeds", type=int, default=12)
    p.add_argument("--cache", type=Path, default=ROOT / "benchmarks" / "cache" / "tracking")
    p.add_argument("--quick", action="store_true", help="3 seeds, no noise run")
    p.add_argument("--no-noise", action="store_true", help="skip the imaging-noise run")
    p.add_argument("--no-large", action="store_true", help="skip the 1024² cost run")
    p.add_argument("-o", "--out", type=Path, default=ROOT / "benchmarks" / "results" /
                   "tracking.json")
    p.add_argument("--speed", action="store_true",
                   help="only the cost of the tracking stage against the graphs (WT3, 1024², "
                        "simulator seeds 1-5): writes benchmarks/results/tracking_speed.json")
    p.add_argument("--before", type=Path, help="with --speed: a tracking_speed.json of the "
                   "code before, measured in the same session, kept under 'before'")
    a = p.parse_args(argv)
    if a.seeds < 1:
        p.error("--seeds must be >= 1")
    if a.speed:
        return run_speed(a)
    n = 3 if a.quick else a.seeds
    out = {"clean": accuracy(range(a.first_seed, a.first_seed + n), a.cache, False)}
    print_table("clean renders", out["clean"])
    if not (a.quick or a.no_noise):
        out["noise"] = accuracy(range(a.first_seed, a.first_seed + a.noise_seeds), a.cache,
                                True)
        print_table("boundary jitter 0.5 px", out["noise"])
    if not a.no_large:
        out["large"] = cost_large()
        g = out["large"]
        print(f"\n1024² synthetic, {g['cells']} cells, {g['frames']} frames: CPU ms per frame "
              f"(min of {g['repeats']}) track {g['track_ms_per_frame']:.1f} (keeping the "
              f"relabelled movie {g['track_keep_labels_ms_per_frame']:.1f}), junction graphs "
              f"{g['graphs_ms_per_frame']:.1f}")
    out.update({"machine": platform.processor() or platform.machine(),
                "load_average": os.getloadavg(), "python": platform.python_version()})
    io.write_json(out, a.out)
    print(f"wrote {a.out}")
    return 0


def run_speed(a):
    rows = speed(a.cache, range(a.first_seed, a.first_seed + min(a.seeds, 5)))
    print_speed(rows)
    out = {"rows": rows, "repeats": 3, "machine": platform.processor() or platform.machine(),
           "load_average": os.getloadavg(), "python": platform.python_version()}
    if a.before is not None:
        before = json.loads(a.before.read_text())
        out["before"] = before["rows"]
        print("before:")
        print_speed(before["rows"])
    dest = a.out if a.out.name != "tracking.json" else a.out.with_name("tracking_speed.json")
    io.write_json(out, dest)
    print(f"wrote {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
