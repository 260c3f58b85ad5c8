"""How well does stress inference work on a realistic movie?

Simulator shear movies with known stress, imaged the way a microscope and a segmentation would
(``tissuestress.sim.imaging``), measured against: pixels per cell, boundary jitter, missed and
spurious boundaries, dropped or duplicated frames, a field of view inside the tissue, frames per
movie, departures from the ideal model (p0 from 3.70 to 3.95, a spread of p0 between cells,
kappa_A > 0), and the cost per frame. Then stress maps: C* in windows
(:func:`tissuestress.stress.stressmap.local_c_star`) against the true local tension stress.

Seeds are drawn at run time (from fresh entropy) unless ``--seeds`` gives them, so nothing is
tuned on the movies measured; calibrations are fitted on other seeds ("calibration seeds") than
the ones measured ("test seeds"). Shear runs are cached (positions of every frame) under
``--cache`` so that the many imaging conditions reuse one simulation and a rerun with the same
seeds costs no simulation.

Usage::

    python benchmarks/bench_stress.py                 # reduced run (a few minutes)
    python benchmarks/bench_stress.py --full          # N = 400, more seeds (about an hour)
    python benchmarks/bench_stress.py --seeds 11 12 13 14 15   # reuse seeds (cached runs)

Writes ``benchmarks/results/stress_benchmark[_full].json`` and the tables of
``docs/stress_benchmark.md`` (between its ``bench:`` markers; ``--no-doc`` to skip);
``--report JSON`` rewrites them from a saved run without computing anything.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress.stress.stressmap import window_pairs

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RESULTS = HERE / "results"
DOC = REPO / "docs" / "stress_benchmark.md"
sys.path.insert(0, str(REPO))


def log(*a):
    print(*a, flush=True)


# ----------------------------------------------------------------------------- simulations


@dataclass(frozen=True)
class SimSpec:
    """One quasi-static shear run (model units; p0 given per cell by ``p0_kind``)."""

    n: int
    p0: float
    gamma_max: float
    every: int
    kappa_a: float = 0.0
    dgamma: float = 2e-3
    # "uniform", "spread" (Gaussian, sd p0_sd), "stripes" (p0 for x < L/2, p0_b beyond: side
    # by side along the shear, so they share the strain, not the stress), "bands" (p0 for
    # y < L/2: stacked across the shear)
    p0_kind: str = "uniform"
    p0_sd: float = 0.0
    p0_b: float = 0.0  # p0 of the other region (p0_kind = "stripes" or "bands")

    def label(self) -> str:
        s = f"N{self.n}_p{self.p0:.2f}"
        if self.kappa_a:
            s += f"_k{self.kappa_a:g}"
        if self.p0_kind == "spread":
            s += f"_sd{self.p0_sd:g}"
        if self.p0_kind in ("stripes", "bands"):
            s += f"_{self.p0_kind}{self.p0_b:.2f}"
        return s


def cell_p0(spec: SimSpec, seed: int, raw_positions, lx) -> np.ndarray:
    """Per-cell p0 of a run: uniform, a seeded Gaussian spread, or two vertical stripes."""
    n = spec.n
    if spec.p0_kind == "uniform":
        return np.full(n, spec.p0)
    if spec.p0_kind == "spread":
        rng = np.random.default_rng([seed, 7])
        return spec.p0 + spec.p0_sd * rng.standard_normal(n)
    if spec.p0_kind == "stripes":
        return np.where(raw_positions[:, 0] < 0.5 * lx, spec.p0, spec.p0_b)
    if spec.p0_kind == "bands":  # the box is square: ly = lx
        return np.where(raw_positions[:, 1] < 0.5 * lx, spec.p0, spec.p0_b)
    raise ValueError(spec.p0_kind)


def simulate(spec: SimSpec, seed: int, cache: Path | None) -> dict:
    """Run (or load from the cache) one shear movie: positions, gamma and stress per frame."""
    key = hashlib.sha1(json.dumps([asdict(spec), int(seed), 2]).encode()).hexdigest()[:16]
    path = None if cache is None else cache / f"{spec.label()}_s{seed}_{key}.npz"
    if path is not None and path.exists():
        z = np.load(path)
        return {k: z[k] for k in z.files} | {"cached": True}
    from tissuestress import sim

    raw = sim.random_state(spec.n, seed=int(seed))
    p0 = cell_p0(spec, seed, raw.positions, raw.box.lx)
    t0 = time.process_time()
    res = sim.shear(raw, sim.ShearConfig(p0=p0, gamma_max=spec.gamma_max, dgamma=spec.dgamma,
                                         kappa_a=spec.kappa_a, record_positions=True))
    cpu = time.process_time() - t0
    st = res.steps
    keep = np.arange(0, len(st), spec.every)
    out = dict(
        positions=res.positions[keep], gamma=st["gamma"].to_numpy()[keep],
        sigma_xy=st["sigma_xy"].to_numpy()[keep], sigma_e_xy=st["sigma_e_xy"].to_numpy()[keep],
        n_t1=st["n_t1"].to_numpy(), converged=st["converged"].to_numpy(),
        p0=p0, box=np.array([res.final.box.lx, res.final.box.ly]), cpu_s=np.array(cpu),
        seed=np.array(seed),
    )
    if path is not None:
        from tissuestress.io import atomic_path

        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **out)
    return out | {"cached": False}


def states_of(run: dict):
    from tissuestress import sim

    box = sim.Box(*run["box"])
    return [sim.State(p, box, g) for p, g in zip(run["positions"], run["gamma"], strict=True)]


# ----------------------------------------------------------------------------- imaging


@dataclass(frozen=True)
class Imaging:
    """How a movie is made from a shear run: exact geometry (px = 0) or a degraded render."""

    name: str
    px: float = 20.0
    boundary_width: int = 0
    warp: float = 0.0
    merge: float = 0.0
    split: float = 0.0
    fov_cells: float = 0.0  # 0: the whole box; else a centred window of about this many cells
    frames: int = 0  # 0: every frame; else this many frames evenly spaced over the run
    frame_error: str = ""  # "drop" or "duplicate" (the middle frame), the stress not shifted

    @property
    def exact(self) -> bool:
        return self.px == 0

    def render_key(self):
        return (self.px, self.boundary_width)


def _stream(seed: int, name: str) -> np.random.SeedSequence:
    import zlib

    return np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])


class Renders:
    """Clean renders of one run, kept while its imaging conditions are measured."""

    def __init__(self, run):
        self.run, self.cache, self.cpu = run, {}, {}

    def get(self, px, boundary_width):
        key = (px, boundary_width)
        if key not in self.cache:
            from tissuestress.sim import render

            t = time.process_time()
            self.cache[key] = np.stack([render(s, px, boundary_width=boundary_width)
                                        for s in states_of(self.run)])
            self.cpu[key] = (time.process_time() - t) / len(self.cache[key])
        return self.cache[key]


def frame_subset(n_frames: int, k: int) -> np.ndarray:
    """``k`` frame indices evenly spaced over ``n_frames`` (all if k = 0 or k >= n)."""
    if k <= 0 or k >= n_frames:
        return np.arange(n_frames)
    return np.unique(np.round(np.linspace(0, n_frames - 1, k)).astype(int))


#: imaging conditions on which force inference is run as well (it costs ~10x the graph)
FORCE_CONDITIONS = ("exact geometry", "5 px", "10 px", "20 px", "40 px", "jitter 1 px",
                    "merged 5 %", "split 5 %", "view 50 cells", "view 100 cells")


def force_series(items, to_model: float):
    """Force inference on each frame (graphs or states): sigma_FI,xy per frame in mean tension
    per model length unit (the pixel unit converted with ``to_model`` px per unit), the
    results, and the CPU time per frame."""
    from tissuestress.stress import forces

    t = time.process_time()
    res = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for it in items:
            res.append(forces.infer(it, warn=False))
    cpu = (time.process_time() - t) / max(len(items), 1)
    sig = np.array([r.sigma_xy for r in res]) * to_model
    return sig, res, cpu


def make_movie(run, im: Imaging, renders: Renders, seed: int, want_graphs=False):
    """Edge table of one movie and the true frame behind each of its frames.

    Returns a dict: table, truth (index into the run's frames of the *nominal* time of each
    movie frame, -1 if none), shown (the run frame actually shown), cpu per frame of each
    stage, geometry for stress maps (pixel size, crop origin, image shape), graphs (optional).
    """
    from tissuestress import sim
    from tissuestress.junctions import graph
    from tissuestress.sim import imaging

    T = len(run["gamma"])
    sel = frame_subset(T, im.frames)
    cpu = {}
    out = {"geometry": None, "graphs": None}
    do_forces = im.name in FORCE_CONDITIONS
    if im.exact:
        t = time.process_time()
        tab = sim.edges([states_of(run)[k] for k in sel], p0=run["p0"])
        cpu["geometry"] = (time.process_time() - t) / len(sel)
        shown = sel
        if do_forces:
            sts = states_of(run)
            out["sigma_fi"], out["fi"], cpu["forces"] = force_series([sts[k] for k in sel], 1.0)
    else:
        clean = renders.get(im.px, im.boundary_width)
        cpu["render"] = renders.cpu[im.render_key()]
        movie = clean[sel]
        origin = (0, 0)
        if im.fov_cells:
            origin, shape = imaging.centred_window(movie.shape[1:], im.px, im.fov_cells)
            movie = imaging.crop(movie, origin, shape)
        t = time.process_time()
        if im.warp or im.merge or im.split:
            movie = imaging.degrade_movie(
                movie, warp=im.warp, merge=im.merge, split=im.split,
                line_width=im.boundary_width, seed=_stream(seed, im.name))
        shown = sel
        if im.frame_error == "drop":
            movie, src = imaging.drop_frame(movie, len(sel) // 2)
            shown = sel[src]
        elif im.frame_error == "duplicate":
            movie, src = imaging.duplicate_frame(movie, len(sel) // 2)
            shown = sel[src]
        cpu["degrade"] = (time.process_time() - t) / len(movie)
        t = time.process_time()
        graphs = [graph.extract(f) for f in movie]
        parts = [g.table(frame=k) for k, g in enumerate(graphs) if g.n_edges]
        tab = pd.concat(parts, ignore_index=True)
        cpu["graph"] = (time.process_time() - t) / len(movie)
        if want_graphs:
            out["graphs"] = graphs
        from tissuestress.sim import pixel_size

        st0 = states_of(run)[0]
        out["geometry"] = dict(s=pixel_size(st0, im.px), origin=origin,
                               full_shape=clean.shape[1:], shape=movie.shape[1:])
        if do_forces:
            out["sigma_fi"], out["fi"], cpu["forces"] = force_series(
                graphs, 1.0 / out["geometry"]["s"])
        del movie
    n = len(shown)
    # the user believes movie frame k is time point k of the run's sampling: truth = sel[k]
    truth = np.where(np.arange(n) < len(sel), sel[np.minimum(np.arange(n), len(sel) - 1)], -1)
    out.update(table=tab, truth=truth, shown=shown, cpu=cpu, n_frames=n)
    return out


# ----------------------------------------------------------------------------- measures


STRESS = ("sigma_xy", "sigma_e_xy")


def corr(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return float("nan")
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def c_star_series(table, n_frames, l_star=None):
    """Image-only inference of one movie: l*, R_max and C*(t) on frames 0..n_frames-1."""
    from tissuestress.stress import inference

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.process_time()
        res = inference.infer(table, n_boot=0, l_star=l_star)
        cpu = time.process_time() - t
    c = np.full(n_frames, np.nan)
    fr = res.frames
    ok = fr["used"].to_numpy()
    c[fr["frame"].to_numpy()[ok]] = fr["c_star"].to_numpy()[ok]
    return dict(l_star=float(res.l_star), r_max=float(res.r_max), c_star=c,
                n_edges=float(fr["n_edges"].mean()), cpu_infer=cpu / max(n_frames, 1))


def fit_calibration(cal_movies, stress):
    """Calibration on calibration movies (known stress): l* = the maximiser of the mean over
    those movies of R(sigma, C(l)) (the stress-based l*), then the better (lower mse) of the
    exponential and power-law fits of sigma against C*(l*)."""
    from tissuestress.stress import inference

    curves = []
    for m in cal_movies:
        sig = pd.Series(m["run"][stress][m["truth"]], index=np.arange(m["n_frames"]),
                        name=stress)[m["truth"] >= 0]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = inference.stress_correlations(m["table"], sig)[stress]
        curves.append(sc.r_sigma_c)
        grid = sc.l_grid
    mean_r = np.nanmean(np.vstack(curves), axis=0)
    if not np.isfinite(mean_r).any():
        return None
    ls = float(grid[int(np.nanargmax(mean_r))])
    cs, ss = [], []
    for m in cal_movies:
        c = c_star_series(m["table"], m["n_frames"], l_star=ls)["c_star"]
        s = m["run"][stress][m["truth"]]
        ok = np.isfinite(c) & (m["truth"] >= 0)
        cs.append(c[ok])
        ss.append(s[ok])
    fits = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for fn in (inference.fit_exponential, inference.fit_power_law):
            try:
                fits.append(fn(cs, ss, l_star=ls, stress_name=stress))
            except ValueError:
                pass
    if not fits:
        return None
    return min(fits, key=lambda c: c.mse)


def plateau(run, stress):
    g = run["gamma"]
    return float(np.mean(run[stress][g >= 0.5 * g.max()]))


def fit_fi_calibration(cal_movies, stress):
    """Linear calibration sigma = a sigma_FI,xy + b pooled over calibration movies (force
    inference fixes tensions only up to a factor per frame, so a scale is fitted)."""
    x, y = [], []
    for m in cal_movies:
        if "sigma_fi" not in m:
            return None
        ok = (m["truth"] >= 0) & np.isfinite(m["sigma_fi"])
        x.append(m["sigma_fi"][ok])
        y.append(m["run"][stress][m["truth"][ok]])
    x, y = np.concatenate(x), np.concatenate(y)
    if x.size < 3 or np.ptp(x) == 0:
        return None
    a, b = np.polyfit(x, y, 1)
    return float(a), float(b)


def measure(movie, cals: dict, scale: dict, fi_cals: dict | None = None) -> dict:
    """R(sigma, C*) for both stress measures, at the movie's own l* and at the reference
    calibration's fixed l*; the calibrated error; the same for force inference if run.

    ``cals[stress][kind]`` are C* calibrations (kind "matched", "reference" or "base"; the
    fixed l* is that of "reference", else "base"); errors are r.m.s. over frames, relative to
    ``scale[stress]`` (the calibration runs' mean plateau stress)."""
    run = movie["run"]
    n = movie["n_frames"]
    inf = c_star_series(movie["table"], n)
    tab = movie["table"]
    scale_px = 1.0 if movie["geometry"] is None else movie["geometry"]["s"]
    out = {"l_star": inf["l_star"], "r_max": inf["r_max"], "n_edges": inf["n_edges"],
           "frames": n, "cpu": movie["cpu"] | {"infer": inf["cpu_infer"]},
           "mean_length": float(tab.loc[tab["interior"], "length"].mean()) * scale_px}
    ok = movie["truth"] >= 0
    for s in STRESS:
        sig = np.full(n, np.nan)
        sig[ok] = run[s][movie["truth"][ok]]
        out[f"R_{s}"] = corr(sig, inf["c_star"])
        mine = cals.get(s, {})
        fixed = mine.get("reference") or mine.get("base")
        for kind, cal in mine.items():
            if cal is None:
                continue
            c = c_star_series(movie["table"], n, l_star=cal.l_star)["c_star"]
            if cal is fixed:
                out[f"R_fixed_{s}"] = corr(sig, c)
                out["l_fixed"] = cal.l_star
                out[f"c_fixed_{s}"] = [None if not np.isfinite(v) else float(v) for v in c]
            err = cal.predict(c) - sig
            rmse = float(np.sqrt(np.nanmean(err**2)))
            out[f"rmse_{s}_{kind}"] = rmse
            out[f"rel_{s}_{kind}"] = rmse / scale[s]
        if "sigma_fi" in movie:
            fi = movie["sigma_fi"]
            out[f"R_fi_{s}"] = corr(sig, fi)
            for kind, ab in (fi_cals or {}).get(s, {}).items():
                if ab is not None:
                    rmse = float(np.sqrt(np.nanmean((ab[0] * fi + ab[1] - sig) ** 2)))
                    out[f"rel_fi_{s}_{kind}"] = rmse / scale[s]
    return out


# ----------------------------------------------------------------------------- the plan

REF = "20 px"  # the reference imaging: a clean render at 20 px per cell


def conditions(full: bool, n_cells: int | None = None) -> list[tuple[str, Imaging]]:
    """(group, imaging) of the benchmark, in table order (views larger than 3/4 of the
    ``n_cells`` of the box left out)."""
    I = Imaging
    c = [("geometry", I("exact geometry", px=0)),
         ("resolution", I("5 px", px=5)), ("resolution", I("10 px", px=10)),
         ("resolution", I(REF, px=20)), ("resolution", I("40 px", px=40)),
         ("resolution", I("20 px, 1-px lines", px=20, boundary_width=1)),
         ("jitter", I("jitter 0.5 px", warp=0.5)), ("jitter", I("jitter 1 px", warp=1.0)),
         ("jitter", I("jitter 2 px", warp=2.0)),
         ("merged", I("merged 2 %", merge=0.02)), ("merged", I("merged 5 %", merge=0.05)),
         ("merged", I("merged 10 %", merge=0.10)),
         ("merged", I("merged 5 %, 1-px lines", merge=0.05, boundary_width=1)),
         ("split", I("split 2 %", split=0.02)), ("split", I("split 5 %", split=0.05)),
         ("frames", I("dropped frame", frame_error="drop")),
         ("frames", I("duplicated frame", frame_error="duplicate")),
         ("frames", I("10 frames", frames=10)), ("frames", I("25 frames", frames=25)),
         ("frames", I("50 frames", frames=50)),
         ("view", I("view 25 cells", fov_cells=25)), ("view", I("view 50 cells", fov_cells=50)),
         ("view", I("view 100 cells", fov_cells=100)),
         ("typical", I("typical: 10 px, jitter 1 px, 2 % merged, 1 % split, 100 cells",
                       px=10, warp=1.0, merge=0.02, split=0.01, fov_cells=100))]
    if full:
        c.insert(-1, ("view", I("view 200 cells", fov_cells=200)))
        c.insert(c.index(("frames", I("50 frames", frames=50))) + 1,
                 ("frames", I("100 frames", frames=100)))
    if n_cells:
        c = [x for x in c if x[1].fov_cells <= 0.75 * n_cells]
    return c


@dataclass
class Plan:
    full: bool
    n: int
    gamma_max: float
    every: int
    n_cal: int
    n_test: int
    n_model: int  # seeds per departure from the ideal model
    n_regions: int  # seeds per two-region movie (stripes, bands)
    map_sizes: tuple
    base_p0: float = 3.75
    departures: list = field(default_factory=list)

    @classmethod
    def make(cls, full: bool, smoke: bool = False) -> Plan:
        if smoke:  # a check that the script runs end to end (seconds; no numbers to keep)
            p = cls(False, 64, 0.2, 10, 1, 1, 1, 1, (2, 3))
            b = dict(n=p.n, gamma_max=p.gamma_max, every=p.every)
            p.departures = [("p0 3.85", SimSpec(p0=3.85, **b))]
            return p
        if full:
            p = cls(True, 400, 2.0, 5, 3, 5, 3, 3, (1.5, 2, 3, 4, 6, 8))
        else:
            p = cls(False, 200, 1.0, 5, 2, 3, 1, 2, (2, 3, 4, 6))
        b = dict(n=p.n, gamma_max=p.gamma_max, every=p.every)
        p.departures = [("p0 3.70", SimSpec(p0=3.70, **b)), ("p0 3.80", SimSpec(p0=3.80, **b)),
                        ("p0 3.85", SimSpec(p0=3.85, **b)), ("p0 3.95", SimSpec(p0=3.95, **b)),
                        ("p0 spread sd 0.05", SimSpec(p0=3.75, p0_kind="spread", p0_sd=0.05, **b)),
                        ("p0 spread sd 0.10", SimSpec(p0=3.75, p0_kind="spread", p0_sd=0.10, **b)),
                        ("kappa_A = 1", SimSpec(p0=3.75, kappa_a=1.0, **b))]
        return p

    @property
    def base(self) -> SimSpec:
        return SimSpec(n=self.n, p0=self.base_p0, gamma_max=self.gamma_max, every=self.every)

    def regions(self, kind: str) -> SimSpec:
        """Two regions of p0 = 3.70 and 3.85: ``kind`` "stripes" or "bands"."""
        return SimSpec(n=self.n, p0=3.70, gamma_max=self.gamma_max, every=self.every,
                       p0_kind=kind, p0_b=3.85)

    def n_seeds(self) -> int:
        return (self.n_cal + self.n_test + self.n_model * len(self.departures)
                + 2 * self.n_regions)


def draw_seeds(k: int, given=None) -> list[int]:
    """``k`` seeds: the given ones (reused), then fresh ones from OS entropy."""
    given = [int(s) for s in (given or [])]
    rng = np.random.default_rng()  # fresh entropy: nothing here is chosen by hand
    fresh = [int(s) for s in rng.integers(1, 2**31 - 1, size=max(0, k - len(given)))]
    return (given + fresh)[:k]


# ----------------------------------------------------------------------------- benchmark


def collect(run, seed, conds, group_of=None):
    """Movies of one run under every imaging condition (renders shared)."""
    rend = Renders(run)
    out = {}
    for _, im in conds:
        m = make_movie(run, im, rend, seed)
        m["run"] = run
        out[im.name] = m
    return out


def part_benchmark(plan: Plan, seeds: dict, cache, runs_log: list) -> dict:
    conds = conditions(plan.full, plan.n)
    t0 = time.perf_counter()

    def sim_run(spec, seed):
        r = simulate(spec, seed, cache)
        runs_log.append({"spec": spec.label(), "seed": int(seed), "cpu_s": float(r["cpu_s"]),
                         "cached": bool(r["cached"]), "n_frames": int(len(r["gamma"])),
                         "converged": float(np.mean(r["converged"]))})
        log(f"  sim {spec.label()} seed {seed}: {float(r['cpu_s']):.0f} CPU s"
            + (" (cached)" if r["cached"] else ""))
        return r

    # calibration movies, every condition
    log("calibration seeds", seeds["cal"])
    cal_movies = {im.name: [] for _, im in conds}
    for sd in seeds["cal"]:
        run = sim_run(plan.base, sd)
        for name, m in collect(run, sd, conds).items():
            cal_movies[name].append(m)
        log(f"  calibration movies of seed {sd} ({time.perf_counter() - t0:.0f} s)")
    cals = {name: {s: fit_calibration(ms, s) for s in STRESS} for name, ms in cal_movies.items()}
    fi_cals = {name: {s: fit_fi_calibration(ms, s) for s in STRESS}
               for name, ms in cal_movies.items() if name in FORCE_CONDITIONS}
    cal_runs = [m["run"] for m in cal_movies[REF]]
    scale = {s: float(np.mean([plateau(r, s) for r in cal_runs])) for s in STRESS}
    cal_info = {name: {s: (c.to_dict() if c is not None else None) for s, c in d.items()}
                for name, d in cals.items()}
    cal_info["force inference (a, b)"] = fi_cals
    cal_info["stress scale (plateau of the calibration runs)"] = scale
    del cal_movies
    log(f"  calibrations fitted ({time.perf_counter() - t0:.0f} s)")

    rows = []
    baselines = []
    # what an error means: predictions that use no image at all
    mean_curve = {s: np.mean([r[s] for r in cal_runs], axis=0) for s in STRESS}
    log("test seeds", seeds["test"])
    for sd in seeds["test"]:
        run = sim_run(plan.base, sd)
        for s in STRESS:
            const = float(np.mean([np.mean(r[s]) for r in cal_runs]))
            baselines.append({"seed": sd, "stress": s,
                              "constant": float(np.sqrt(np.mean((run[s] - const) ** 2)))
                              / scale[s],
                              "strain_curve": float(np.sqrt(np.mean((run[s] - mean_curve[s])
                                                                    ** 2))) / scale[s]})
        movies = collect(run, sd, conds)
        for group, im in conds:
            use = {s: {"matched": cals[im.name][s], "reference": cals[REF][s]} for s in STRESS}
            fi = {s: {"matched": fi_cals.get(im.name, {}).get(s),
                      "reference": fi_cals.get(REF, {}).get(s)} for s in STRESS}
            r = measure(movies[im.name], use, scale, fi)
            rows.append({"group": group, "condition": im.name, "seed": sd, **r})
        ref = next(r for r in rows[-len(conds):] if r["condition"] == REF)
        log(f"  seed {sd}: {len(conds)} conditions ({time.perf_counter() - t0:.0f} s); "
            f"R(sigma_xy, C*) at {REF} = {ref['R_sigma_xy']:.3f}")
        del movies

    dep_rows = []
    log("departures from the ideal model", seeds["model"])
    pairs = [c for c in conds if c[1].name in ("exact geometry", REF)]
    for k, (label, spec) in enumerate(plan.departures):
        for sd in seeds["model"][k]:
            run = sim_run(spec, sd)
            movies = collect(run, sd, pairs)
            for _, im in pairs:
                use = {s: {"base": cals[im.name][s]} for s in STRESS}
                fi = {s: {"base": fi_cals.get(im.name, {}).get(s)} for s in STRESS}
                r = measure(movies[im.name], use, scale, fi)
                dep_rows.append({"model": label, "condition": im.name, "seed": sd, **r})
    # the base p0 itself, from the test rows, for the departures table
    return {"rows": rows, "departures": dep_rows, "calibrations": cal_info,
            "baselines": baselines,
            "conditions": [{"group": g, **asdict(im)} for g, im in conds],
            "wall_s": time.perf_counter() - t0}


# ----------------------------------------------------------------------------- stress maps


MAP_MIN_EDGES = 5  # windows with fewer edges are left out (the library default is 10)


def truth_edges(run):
    """Exact edges of every frame with tensions, each edge moved so its midpoint is in the box."""
    from tissuestress import sim
    from tissuestress.sim import wrap as wrap_positions

    states = states_of(run)
    parts = []
    for k, st in enumerate(states):
        tab = sim.edges(st, p0=run["p0"], frame=k)
        mid = np.column_stack([(tab.x0 + tab.x1) / 2, (tab.y0 + tab.y1) / 2])
        d = wrap_positions(mid, st.box, st.gamma) - mid
        tab["x0"] += d[:, 0]
        tab["x1"] += d[:, 0]
        tab["y0"] += d[:, 1]
        tab["y1"] += d[:, 1]
        parts.append(tab)
    return pd.concat(parts, ignore_index=True)


def to_pixels(tab, s, full_shape):
    """Model coordinates -> the render's image frame (x = column, y = -row), pixels."""
    H = full_shape[0]
    out = tab.copy()
    for c in ("x0", "x1"):
        out[c] = tab[c] / s - 0.5
    for c in ("y0", "y1"):
        out[c] = tab[c] / s - (H - 0.5)
    out["length"] = tab["length"] / s
    return out


def map_sources(run, seed, plan):
    """Per source: (name, table, truth table, bounds, cell size, to-model stress factor,
    force-inference results per frame, cell centres per frame indexed by cell id)."""
    truth = truth_edges(run)
    L = float(run["box"][0])
    states = states_of(run)
    pos = [st.positions for st in states]  # wrapped into the box (model units)
    fi = force_series(states, 1.0)[1]
    yield ("exact geometry", truth, truth, (0.0, L, 0.0, float(run["box"][1])), 1.0, 1.0,
           fi, pos)
    m = make_movie(run, Imaging(REF), Renders(run), seed)
    g = m["geometry"]
    H, W = g["full_shape"]
    s = g["s"]
    # image labels are cell index + 1: centres of label k at row k of this (pixels)
    pix = [np.vstack([[np.nan, np.nan], np.column_stack([p[:, 0] / s - 0.5,
                                                           p[:, 1] / s - (H - 0.5)])])
           for p in pos]
    yield (REF, m["table"], to_pixels(truth, s, g["full_shape"]),
           (-0.5, W - 0.5, -(H - 0.5), 0.5), 1.0 / s, 1.0 / s, m.get("fi"), pix)


def fi_local(fi, centres, win):
    """Force inference's per-cell sigma_xy averaged in windows (square: cells whose centre is
    inside; Gaussian: weighted by the window), per frame; NaN with fewer than 3 cells."""

    rows = []
    for t, (r, cen) in enumerate(zip(fi, centres, strict=True)):
        ids = r.cell_ids
        sxy = r.cell_stress[:, 0, 1]
        ok = np.isfinite(sxy) & (ids >= 0) & (ids < len(cen))
        pts = cen[ids[ok]]
        e, k, w = window_pairs(win, pts)
        sw = np.bincount(k, w, win.n)
        sv = np.bincount(k, w * sxy[ok][e], win.n)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.where(sw >= 3, sv / sw, np.nan)
        rows.append(pd.DataFrame({"frame": t, "window": np.arange(win.n), "value": v,
                                  "n_edges": sw}))
    return pd.concat(rows, ignore_index=True)


def map_scores(est, truth, run, y, n_null=20):
    """Per-window R over frames against local and global stress, spatial R per frame (and
    its permutation null: windows shuffled within frames); ``est`` has frame, window, value,
    n_edges; ``y`` the windows' centre y."""
    est = est[["frame", "window", "value", "n_edges"]]
    tru = truth[["frame", "window", "sigma_xy"]]
    j = est.merge(tru, on=["frame", "window"], how="inner")
    j["global"] = run["sigma_xy"][j["frame"].to_numpy()]
    j["y"] = y[j["window"].to_numpy()]
    T = j.frame.nunique()
    r_loc, r_glob, r_true = [], [], []
    for _, w in j.groupby("window"):
        if w.value.notna().sum() < 0.8 * T:
            continue
        r_loc.append(corr(w.value, w.sigma_xy))
        r_glob.append(corr(w.value, w["global"]))
        r_true.append(corr(w.sigma_xy, w["global"]))
    rng = np.random.default_rng(0)
    sp, null = [], []
    for _, f in j.groupby("frame"):
        if f.value.notna().sum() >= 4:
            sp.append(corr(f.value, f.sigma_xy))
            v = f.value.to_numpy()
            null.append([corr(rng.permutation(v), f.sigma_xy) for _ in range(n_null)])
    r_loc = np.array(r_loc, float)
    q = np.nanpercentile(r_loc, [25, 50, 75]) if r_loc.size else [np.nan] * 3
    null_means = np.nanmean(np.array(null), axis=0) if null else np.array([np.nan])
    # bottom half minus top half of the field of view (the two bands of the bands movie)
    low = j.y < np.median(np.unique(j.y))
    high = j.y > np.median(np.unique(j.y))
    d_c = float(j.value[low].mean() - j.value[high].mean())
    d_s = float((j.sigma_xy[low].mean() - j.sigma_xy[high].mean()) / j.sigma_xy.mean())
    return {"n_windows": int(r_loc.size), "edges_per_window": float(j.n_edges.mean()),
            "R_local_median": float(q[1]), "R_local_q25": float(q[0]),
            "R_local_q75": float(q[2]),
            "R_global_median": float(np.nanmedian(r_glob)) if r_glob else float("nan"),
            "R_truth_local_global": float(np.nanmedian(r_true)) if r_true else float("nan"),
            "R_spatial_mean": float(np.nanmean(sp)) if sp else float("nan"),
            "R_spatial_null_sd": float(np.nanstd(null_means)),
            "dC_bottom_top": d_c, "dsigma_bottom_top_rel": d_s}


def map_movie(run, seed, plan, movie_kind, figure=None):
    from tissuestress.stress import stressmap

    rows = []
    for source, tab, truth, bounds, cs, to_model, fi, centres in map_sources(run, seed, plan):
        inf = c_star_series(tab, int(tab["frame"].max()) + 1)
        for size in plan.map_sizes:
            for kind in stressmap.KINDS:
                try:
                    win = stressmap.make_windows(None, size, kind=kind, cell_size=cs,
                                                 bounds=bounds)
                except ValueError:
                    continue
                loc_t = stressmap.local_tension_stress(truth, win)
                y = win.centres()[:, 1]
                base = {"movie": movie_kind, "seed": seed, "source": source, "size": size,
                        "kind": kind, "n_grid": win.n, "l_star": inf["l_star"]}
                for norm in stressmap.NORMALISE:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        loc = stressmap.local_c_star(tab, inf["l_star"], window=win,
                                                     normalise=norm, min_edges=MAP_MIN_EDGES)
                    est = loc.table.rename(columns={"c_star": "value"})
                    half = float(np.nanmedian(loc.table.c_star_high - loc.table.c_star_low)) / 2
                    rows.append(base | {"estimate": f"C*, {norm} norm.", "ci_half": half}
                                | map_scores(est, loc_t, run, y))
                    if figure and source == REF and size == 3 and kind == "gaussian" \
                            and norm == "window":
                        map_figure(loc, loc_t, run, figure, to_model)
                if fi is not None:
                    rows.append(base | {"estimate": "σ_FI per cell"}
                                | map_scores(fi_local(fi, centres, win), loc_t, run, y))
    return rows


def map_figure(loc, truth, run, path, to_model=1.0):
    """True local stress and local C*, mean over the flowing regime, and their scatter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = run["gamma"]
    late = np.flatnonzero(g >= 0.5 * g.max())
    est = loc.table[loc.table.frame.isin(late)]
    tru = truth[truth.frame.isin(late)]
    W = loc.windows
    c_map = est.groupby("window").c_star.mean().reindex(range(W.n)).to_numpy()
    s_map = tru.groupby("window").sigma_xy.mean().reindex(range(W.n)).to_numpy() * to_model
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.8))
    for a, m, title in ((ax[0], s_map, "true local σ_xy (tension stress)"),
                        (ax[1], c_map, f"local C* (l* = {loc.l_star:.2f})")):
        im = a.imshow(m.reshape(W.ny, W.nx)[::-1], cmap="viridis")
        a.set_title(title, fontsize=10)
        a.set_xticks([])
        a.set_yticks([])
        fig.colorbar(im, ax=a, shrink=0.8)
    ax[2].plot(s_map, c_map, "o", ms=4)
    ax[2].set_xlabel("true local σ_xy (mean, γ ≥ γmax/2)")
    ax[2].set_ylabel("local C*")
    ax[2].set_title(f"windows of {W.size_cells:g} cells: R = {corr(s_map, c_map):.2f}",
                    fontsize=10)
    fig.suptitle("Two stripes of p0 = 3.70 (left) and 3.85 (right) under shear, 20 px per cell",
                 fontsize=10)
    fig.tight_layout()
    from tissuestress.io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def part_maps(plan: Plan, seeds: dict, cache, runs_log: list) -> dict:
    t0 = time.perf_counter()
    rows = []
    todo = [("stripes", plan.regions("stripes"), s) for s in seeds["stripes"]] + \
        [("bands", plan.regions("bands"), s) for s in seeds["bands"]] + \
        [("homogeneous (calibration seeds)", plan.base, s) for s in seeds["cal"]] + \
        [("homogeneous", plan.base, s) for s in seeds["test"]]
    for k, (kind, spec, sd) in enumerate(todo):
        r = simulate(spec, sd, cache)
        runs_log.append({"spec": spec.label(), "seed": int(sd), "cpu_s": float(r["cpu_s"]),
                         "cached": bool(r["cached"]), "n_frames": int(len(r["gamma"])),
                         "converged": float(np.mean(r["converged"]))})
        fig = REPO / "docs" / "stress_map_stripes.png" if k == 0 else None
        rows += map_movie(r, sd, plan, kind, figure=fig)
        log(f"  maps {kind} seed {sd} ({time.perf_counter() - t0:.0f} s)")
    return {"rows": rows, "min_edges": MAP_MIN_EDGES, "wall_s": time.perf_counter() - t0}


def _pivot(df, value_fmt, sizes):
    lines = []
    for key, sub in df.groupby(["movie", "source", "kind", "estimate"], sort=False):
        cells = []
        for sz in sizes:
            x = sub[sub["size"] == sz]
            txt = value_fmt(x) if len(x) else "–"
            cells.append("–" if txt.startswith("nan") else txt)
        lines.append("| " + " | ".join(list(key) + cells) + " |")
    return lines


def map_table(m: dict) -> str:
    df = pd.DataFrame(m["rows"])
    sizes = sorted(df["size"].unique())
    cs = df[df.estimate.str.startswith("C*")]
    epw = cs.groupby("size").edges_per_window.mean()
    ci = cs[cs.kind == "gaussian"].groupby("size").ci_half.median()
    head = ("| movie | imaging | window | estimate | "
            + " | ".join(f"{s:g} cells (~{epw[s]:.0f} edges, ±{ci.get(s, np.nan):.2f})"
                         for s in sizes) + " |")
    sep = "|---" * (4 + len(sizes)) + "|"
    out = ["Per-window R over frames between the local estimate and the true local tension "
           "stress, median over windows [interquartile range], mean over seeds (σ_FI per cell: "
           "force inference's per-cell Batchelor stress averaged in the same windows). The "
           "header gives the mean edges per window and the median half-width of a Gaussian "
           "window's 95 % interval on C*:", "",
           head, sep]
    out += _pivot(df, lambda x: f"{x.R_local_median.mean():.2f} [{x.R_local_q25.mean():.2f}, "
                  f"{x.R_local_q75.mean():.2f}]", sizes)
    out += ["", "The same windows against the *global* stress σ(t): R(estimate_w, σ) / how "
            "closely the true local stress itself follows the global one, R(σ_w, σ) (medians "
            "over windows):", "", head, sep]
    out += _pivot(df, lambda x: f"{x.R_global_median.mean():.2f} / "
                  f"{x.R_truth_local_global.mean():.2f}", sizes)
    out += ["", "Spatial R: correlation across windows, within each frame, of the local "
            "estimate and the true local stress (mean over frames and seeds; in brackets the "
            "sd of the same mean with the windows shuffled within each frame, the chance "
            "level around 0):", "", head, sep]
    out += _pivot(df, lambda x: f"{x.R_spatial_mean.mean():.2f} (±{x.R_spatial_null_sd.mean():.2f})",
                  sizes)
    sz = 3 if 3 in sizes else sizes[len(sizes) // 2]
    out += ["", f"Bottom half minus top half of the field of view ({sz:g}-cell windows, mean "
            "over frames and seeds): the local estimate and the true local stress (relative "
            "to its mean). In the bands movie the bottom half has p0 = 3.70, the top 3.85:", "",
            "| movie | imaging | window | estimate | estimate bottom − top | σ bottom − top |",
            "|---" * 6 + "|"]
    sub = df[df["size"] == sz]
    for key, x in sub.groupby(["movie", "source", "kind", "estimate"], sort=False):
        out.append("| " + " | ".join(list(key) + [f"{x.dC_bottom_top.mean():+.3g}",
                                                  f"{100 * x.dsigma_bottom_top_rel.mean():+.0f} %"])
                   + " |")
    return "\n".join(out)


# ----------------------------------------------------------------------------- real movies


REAL = [("ishihara_wt3", "skeleton_wt3.tif", "a growing pupal-wing epithelium (skeletons)"),
        ("epitools_wingdisc", "benchmark_CLabels_8frames.tif",
         "a wing disc, automatic watershed labels")]


def part_real() -> dict:
    """What the real movies beside the project look like in the benchmark's terms: frames,
    cells in view, pixels per cell (stressmap.estimate_cell_size) in the first and last
    frame. Skipped when ../shared/data/real is absent."""
    from tissuestress import io
    from tissuestress.junctions import graph
    from tissuestress.stress import stressmap

    root = Path(os.environ.get("TISSUESTRESS_REAL_DATA", REPO.parent / "shared" / "data"
                               / "real"))
    rows = []
    for folder, name, what in REAL:
        path = root / folder / name
        if not path.exists():
            continue
        movie = io.open_movie(path)
        n = len(movie)
        rec = {"movie": folder, "what": what, "frames": n}
        for tag, k in (("first", 0), ("last", n - 1)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                tab = graph.edge_table(np.asarray(movie[k])[None])
            cells = np.unique(np.concatenate([tab.cell_i, tab.cell_j])).size
            rec |= {f"cells_{tag}": int(cells), f"px_per_cell_{tag}":
                    stressmap.estimate_cell_size(tab), f"edges_{tag}": int(tab.interior.sum())}
        rows.append(rec)
    return {"rows": rows, "root": str(root)}


def real_table(r: dict) -> str:
    lines = ["| movie | what | frames | cells in view (first / last) | px per cell (first / "
             "last) | interior edges (first / last) |", "|---" * 6 + "|"]
    for x in r["rows"]:
        lines.append(f"| {x['movie']} | {x['what']} | {x['frames']} | {x['cells_first']} / "
                     f"{x['cells_last']} | {x['px_per_cell_first']:.0f} / "
                     f"{x['px_per_cell_last']:.0f} | {x['edges_first']} / {x['edges_last']} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- report


def _ms(x, nd=3, pct=False):
    x = np.asarray([v for v in x if v is not None and np.isfinite(v)], float)
    if x.size == 0:
        return "–"
    f = 100.0 if pct else 1.0
    if x.size == 1:
        return f"{f * x[0]:.{nd}f}"
    return f"{f * x.mean():.{nd}f} ± {f * x.std(ddof=1):.{nd}f}"


ANALYSIS = ("graph", "infer", "forces")  # what a user's movie costs (not making it)


def _cpu_total(r):
    return sum(v for k, v in r["cpu"].items() if k in ANALYSIS)


def _delta(sub, ref, col):
    return (sub[col] - ref[col].reindex(sub.index)).to_numpy()


def bench_tables(b: dict) -> str:
    rows = pd.DataFrame(b["rows"])
    ref = rows[rows.condition == REF].set_index("seed")
    a = ["Correlation over frames with the true stress: R(σ, C*) at the movie's own image-only "
         "l*, and R(σ, C*(l*_cal)) at the fixed l* of the 20-px calibration; ΔR = paired "
         "difference from the clean 20 px movie of the same run:", "",
         "| condition | frames | edges / frame | l* | R(σ_xy, C*) | ΔR | R(σ_xy, C*(l*_cal)) | "
         "ΔR | R(σᴱ_xy, C*) | ΔR | R(σᴱ_xy, C*(l*_cal)) | ΔR |", "|---" * 12 + "|"]
    c = ["", "Calibrated error (r.m.s. over frames, % of the calibration runs' plateau stress; "
         "calibration on the calibration seeds imaged the same way, or at clean 20 px), force "
         "inference (σ_FI,xy with a linear calibration, on a subset of conditions) and the "
         "analysis cost (junction graph + inference; force inference apart):", "",
         "| condition | C*: σ_xy, matched | σ_xy, 20-px cal. | σᴱ_xy, matched | σᴱ_xy, 20-px cal. "
         "| R(σ_xy, σ_FI) | R(σᴱ_xy, σ_FI) | σ_FI: σ_xy error | σᴱ_xy error "
         "| C* ms / frame | σ_FI ms / frame |", "|---" * 11 + "|"]
    for cond in dict.fromkeys(rows.condition):
        sub = rows[rows.condition == cond].set_index("seed")
        is_ref = cond == REF
        cells = [cond, f"{sub.frames.mean():.0f}", f"{sub.n_edges.mean():.0f}", _ms(sub.l_star, 2)]
        for s in STRESS:
            for col in (f"R_{s}", f"R_fixed_{s}"):
                cells += [_ms(sub[col]), "" if is_ref else _ms(_delta(sub, ref, col))]
        a.append("| " + " | ".join(cells) + " |")
        has_fi = "R_fi_sigma_xy" in sub and sub["R_fi_sigma_xy"].notna().any()
        recs = [r for r in b["rows"] if r["condition"] == cond]
        fi_ms = np.mean([r["cpu"].get("forces", np.nan) for r in recs]) * 1e3
        cells = [cond] + [_ms(sub[f"rel_{s}_{k}"], 0, True) + " %" for s in STRESS
                          for k in ("matched", "reference")]
        cells += ([_ms(sub[f"R_fi_{s}"]) for s in STRESS]
                  + [_ms(sub[f"rel_fi_{s}_matched"], 0, True) + " %" for s in STRESS]
                  if has_fi else ["–"] * 4)
        cells += [f"{1e3 * np.mean([_cpu_total(r) for r in recs]) - (0 if np.isnan(fi_ms) else fi_ms):.1f}",
                  "–" if np.isnan(fi_ms) else f"{fi_ms:.0f}"]
        c.append("| " + " | ".join(cells) + " |")
    return "\n".join(a + c)


def departure_table(b: dict) -> str:
    dep = pd.DataFrame(b["departures"])
    base = pd.DataFrame(b["rows"])
    base = base[base.condition.isin(["exact geometry", REF])].assign(model="p0 3.75 (base)")
    ren = {c: c.replace("_matched", "_base") for c in base.columns if c.endswith("_matched")}
    allr = pd.concat([base.rename(columns=ren), dep], ignore_index=True)
    lines = ["| model | imaging | seeds | l* | R(σ_xy, C*) | R(σ_xy, C*(l*_cal)) | R(σᴱ_xy, C*) "
             "| C* error σ_xy, base cal. | C* error σᴱ_xy | R(σ_xy, σ_FI) | σ_FI error σ_xy |",
             "|---" * 11 + "|"]
    for (model, cond), sub in allr.groupby(["model", "condition"], sort=False):
        fi = "R_fi_sigma_xy" in sub and sub["R_fi_sigma_xy"].notna().any()
        lines.append("| " + " | ".join([
            model, cond, str(len(sub)), _ms(sub.l_star, 2), _ms(sub.R_sigma_xy),
            _ms(sub.R_fixed_sigma_xy), _ms(sub.R_sigma_e_xy),
            _ms(sub.rel_sigma_xy_base, 0, True) + " %",
            _ms(sub.rel_sigma_e_xy_base, 0, True) + " %",
            _ms(sub.R_fi_sigma_xy) if fi else "–",
            (_ms(sub.rel_fi_sigma_xy_base, 0, True) + " %") if fi else "–"]) + " |")
    return "\n".join(lines)


def cost_table(b: dict) -> str:
    rows = [r for r in b["rows"] if r["group"] in ("geometry", "resolution", "view")
            or r["condition"] in ("merged 5 %", "jitter 1 px", "split 5 %")]
    making = ["geometry", "render", "degrade"]
    analysis = [s for s in ANALYSIS if any(s in r["cpu"] for r in rows)]
    lines = ["| condition | edges / frame | " + " | ".join(making) + " | "
             + " | ".join(analysis) + " | C* analysis (graph + infer) |",
             "|---" * (len(making) + len(analysis) + 3) + "|"]
    for cond in dict.fromkeys(r["condition"] for r in rows):
        sub = [r for r in rows if r["condition"] == cond]
        mk = [np.mean([r["cpu"].get(s, 0.0) for r in sub]) * 1e3 for s in making]
        an = [np.mean([r["cpu"].get(s, 0.0) for r in sub]) * 1e3 for s in analysis]
        c_star = sum(v for k, v in zip(analysis, an, strict=True) if k != "forces")
        lines.append(f"| {cond} | {np.mean([r['n_edges'] for r in sub]):.0f} | "
                     + " | ".join(f"{v:.1f}" if v else "–" for v in mk + an)
                     + f" | {c_star:.1f} |")
    return "\n".join(lines)


def paired_drop(b: dict, cond: str, stress: str, ref: str = REF):
    """R(ref) - R(cond) per test seed: mean, sd, n and the two-sided paired t-test p."""
    from scipy import stats

    rows = pd.DataFrame(b["rows"])
    a = rows[rows.condition == ref].set_index("seed")[f"R_{stress}"]
    c = rows[rows.condition == cond].set_index("seed")[f"R_{stress}"]
    d = (a - c.reindex(a.index)).dropna().to_numpy()
    p = float(stats.ttest_1samp(d, 0.0).pvalue) if d.size >= 2 and np.ptp(d) > 0 else np.nan
    return float(d.mean()), float(d.std(ddof=1)) if d.size > 1 else np.nan, int(d.size), p


def merge_mechanism(b: dict, cond: str = "merged 5 %") -> str:
    """How the missed boundaries change C*(l*_cal): offset, per-frame noise, mean length."""
    rows = pd.DataFrame(b["rows"])
    ref = rows[rows.condition == REF].set_index("seed")
    sub = rows[rows.condition == cond].set_index("seed")
    if "c_fixed_sigma_xy" not in sub or sub.empty:
        return ""
    off, noise, spread, ratio = [], [], [], []
    for sd in sub.index:
        a = np.array(ref.loc[sd, "c_fixed_sigma_xy"], float)
        c = np.array(sub.loc[sd, "c_fixed_sigma_xy"], float)
        m = min(a.size, c.size)
        d = c[:m] - a[:m]
        off.append(np.nanmean(d))
        noise.append(np.nanstd(d))
        spread.append(np.nanstd(a))
        ratio.append(sub.loc[sd, "mean_length"] / ref.loc[sd, "mean_length"] - 1)
    return (f"Why ({cond}, at l*_cal, mean over {len(off)} seeds): the mean edge length grows "
            f"by {100 * np.mean(ratio):+.0f} % (each missed boundary removes one edge and "
            "joins the two pairs of edges at its ends into two longer, bent ones), which "
            f"shifts C* by {np.mean(off):+.3f} on average; the frame-to-frame scatter of the "
            f"shift is {np.mean(noise):.3f}, against a spread of C* over the movie of "
            f"{np.mean(spread):.3f} (sd; ratio {np.mean(noise) / np.mean(spread):.2f}).")


def floor_statement(b: dict) -> str:
    parts = []
    for s, name in (("sigma_xy", "σ_xy"), ("sigma_e_xy", "σᴱ_xy")):
        for col, what in ((s, "at the movie's own l*"), (f"fixed_{s}", "at the fixed l*_cal")):
            m, sd, n, p = paired_drop(b, "merged 5 %", col)
            parts.append(f"R({name}, C*) {what}: {m:+.3f} ± {sd:.3f} (sd over {n} seeds, "
                         f"paired t-test p = {p:.2g})")
    return ("**Floor: 20 px per cell with 5 % of the boundaries missed (merged cells).** Drop "
            "of R against the clean 20 px movie of the same run (positive = worse): "
            + "; ".join(parts) + ". " + merge_mechanism(b))


def report(out: dict) -> str:
    parts = [f"Command: `{out['command']}`; rerun exactly: `{out['rerun']}`.",
             f"Run time: {out['wall_s'] / 60:.1f} min wall, {out['cpu_s'] / 60:.1f} min CPU "
             f"({out['machine']}; shared machine: upper bounds).",
             f"Plan: N = {out['plan']['n']} cells, γ = 0 → {out['plan']['gamma_max']} at Δγ = "
             f"2e-3, a frame every {out['plan']['every']} steps; seeds: calibration "
             f"{out['seeds']['cal']}, test {out['seeds']['test']}."]
    sims = out["sims"]
    if sims:
        new = [s for s in sims if not s["cached"]]
        parts.append(f"Shear runs: {len(sims)} ({len(new)} simulated, "
                     f"{sum(s['cpu_s'] for s in new) / 60:.1f} CPU min; the others from the "
                     "cache).")
    b = out.get("benchmark")
    if b:
        parts += ["", floor_statement(b)]
        if b.get("baselines"):
            bl = pd.DataFrame(b["baselines"])
            sc = b["calibrations"].get("stress scale (plateau of the calibration runs)", {})
            if sc:
                parts += ["", "Errors are in % of the calibration runs' plateau stress (mean σ "
                          f"for γ ≥ γmax/2): σ_xy = {sc['sigma_xy']:.4f}, σᴱ_xy = "
                          f"{sc['sigma_e_xy']:.4f} in model units (K_P; lengths in sqrt(A0)); "
                          "the JSON also has every r.m.s. error in these units (rmse_*)."]
            txt = []
            for s, name in (("sigma_xy", "σ_xy"), ("sigma_e_xy", "σᴱ_xy")):
                x = bl[bl.stress == s]
                txt.append(f"{name}: {_ms(x.constant, 0, True)} % for a constant (the "
                           f"calibration runs' mean stress), {_ms(x.strain_curve, 0, True)} % "
                           "for the calibration runs' mean σ(γ) (knowing the strain)")
            parts += ["", "**Scale of the errors below** (no image used): " + "; ".join(txt)
                      + "."]
        parts += ["", "### Imaging and segmentation (test seeds, mean ± sd over seeds)", "",
                  bench_tables(b), "", "### Departures from the ideal model", "",
                  departure_table(b), "", "### Cost per frame (CPU ms per frame, one core; making the movie vs analysing it)", "",
                  cost_table(b)]
    m = out.get("maps")
    if m:
        parts += ["", "### Stress maps", "", map_table(m)]
    r = out.get("real")
    if r and r["rows"]:
        parts += ["", "### The real movies beside the project, in these terms", "",
                  real_table(r)]
    return "\n".join(parts)


DOC_BEGIN = "<!-- bench:{tag}:begin -->"
DOC_END = "<!-- bench:{tag}:end -->"


def write_doc(text: str, full: bool) -> None:
    """Replace the tables between the doc's markers for this run (reduced or full)."""
    from tissuestress.io import atomic_path

    tag = "full" if full else "reduced"
    b, e = DOC_BEGIN.format(tag=tag), DOC_END.format(tag=tag)
    doc = DOC.read_text() if DOC.exists() else ""
    block = f"{b}\n{text}\n{e}"
    if b in doc and e in doc:
        doc = doc[: doc.index(b)] + block + doc[doc.index(e) + len(e):]
    else:
        doc = doc + "\n" + block + "\n"
    with atomic_path(DOC) as tmp:
        Path(tmp).write_text(doc)
    log(f"updated {DOC.relative_to(REPO)} ({tag} tables)")


# ----------------------------------------------------------------------------- main


def seed_plan(plan: Plan, given) -> dict:
    flat = draw_seeds(plan.n_seeds(), given)
    it = iter(flat)
    take = lambda k: [next(it) for _ in range(k)]  # noqa: E731
    return {"cal": take(plan.n_cal), "test": take(plan.n_test),
            "model": [take(plan.n_model) for _ in plan.departures],
            "stripes": take(plan.n_regions), "bands": take(plan.n_regions), "all": flat}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--full", action="store_true", help="the full run (N = 400, more seeds)")
    ap.add_argument("--seeds", type=int, nargs="*", help="reuse these seeds (in plan order: "
                    "calibration, test, departures, stripes); the rest are drawn fresh")
    ap.add_argument("--cache", default=str(HERE / "cache"),
                    help="folder caching shear runs ('' for none)")
    ap.add_argument("--parts", nargs="*", default=["benchmark", "maps", "real"],
                    choices=["benchmark", "maps", "real"])
    ap.add_argument("--no-doc", action="store_true", help="do not rewrite the doc's tables")
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    ap.add_argument("--report", metavar="JSON",
                    help="only rewrite the report (and the doc's block) from a saved run")
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny plan that checks the script end to end (no doc, tag 'smoke')")
    args = ap.parse_args(argv)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if args.report:
        out = json.loads(Path(args.report).read_text())
        text = report(out)
        print(text)
        if not args.no_doc:
            write_doc(text, full=bool(out["plan"].get("full")))
        return out
    plan = Plan.make(args.full, smoke=args.smoke)
    if args.smoke:
        args.no_doc, args.tag = True, args.tag or "smoke"
    seeds = seed_plan(plan, args.seeds)
    cache = Path(args.cache) if args.cache else None
    command = "python benchmarks/bench_stress.py" + (" --full" if args.full else "")
    log(f"{command}: N = {plan.n}, gamma 0..{plan.gamma_max}, every {plan.every} steps; "
        f"seeds {seeds['all']}")
    t0, c0 = time.perf_counter(), time.process_time()
    out = {"command": command, "rerun": f"{command} --seeds {' '.join(map(str, seeds['all']))}",
           "plan": asdict(plan) | {"departures": [(k, asdict(v)) for k, v in plan.departures]},
           "seeds": seeds, "sims": []}
    if "benchmark" in args.parts:
        out["benchmark"] = part_benchmark(plan, seeds, cache, out["sims"])
    if "maps" in args.parts:
        out["maps"] = part_maps(plan, seeds, cache, out["sims"])
    if "real" in args.parts:
        out["real"] = part_real()
    from tissuestress.io import versions, write_json

    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0
    out["versions"] = versions()
    out["machine"] = f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end"
    name = "stress_benchmark" + ("_full" if args.full else "") + (f"_{args.tag}" if args.tag
                                                                   else "")
    path = write_json(out, RESULTS / f"{name}.json")
    log(f"wrote {path.relative_to(REPO)} ({out['wall_s']:.0f} s wall, {out['cpu_s']:.0f} s CPU)")
    text = report(out)
    print(text)
    if not args.no_doc and not args.tag:
        write_doc(text, full=args.full)
    return out


if __name__ == "__main__":
    main()
