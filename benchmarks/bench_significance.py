"""How far a stress estimate can be trusted: false positives, power, coverage, speed.

Parts (``--part``):

``cache``
    Simulator movies, cached as parquet edge tables in ``benchmarks/cache/`` (gitignored):
    a pool of independent random tissues (N = 100, p0 = 3.75, one seed per tissue: any 20 of
    them are a no-signal movie) and quasi-static shear runs (N = 100 and 400, p0 = 3.75,
    γ = 0 → 2, Δγ = 2e-3, the edge table of every step).
``fpr``
    False-positive rate at α = 0.05 on no-signal movies of 20 frames, for every detrending and
    surrogate construction: (a) independent random tissues, (b) the same with a slow,
    area-preserving affine stretch x → s x, y → y / s (anisotropy drifting without shear
    stress: s = 1 → 1 + a, a = 0.2, 0.5, 1, linear or saturating in t), (c) a slowly wandering tissue (each
    frame the previous one with centres displaced by N(0, 0.1²) cell spacings, re-minimised:
    autocorrelated frames, lag-1 autocorrelation of C and F ≈ 0.6, no applied stress), and
    (d) that wandering tissue with the stretch of (b), a = 0.5. Every detrending x surrogate
    construction on (a), (c) and the a = 0.5 linear stretch; the first of ``--surrogates``
    (AAFT by default) on the rest.
``floor``
    The issue's floor: false-positive rate of the default test exactly as ``infer`` runs it
    (999 surrogates) on every disjoint 20-frame movie of the pool.
``power``
    Detection probability (p <= 0.05) on windows of the shear runs against frames T, edges per
    frame E (N = 100: 300 edges, subsampled to 100 and 30; N = 400: 1,200) and strain per
    frame Δγ (the stress amplitude of a movie; its median standard deviation of σ_xy is
    reported), for every detrending.
``xsec``
    Detection probability on movies of T *independent* tissues (N = 100, 300 edges, or 100
    subsampled) at strains 0 … γ_a of their own quasi-static shear runs: the tissue-to-tissue
    noise of the no-signal pool plus a stress signal of known amplitude; the strains either
    ramp (a stress trend) or are random (stress fluctuations, no trend).
``coverage``
    Coverage of the frame-bootstrap intervals (percentile, basic, bias-corrected, BCa) of l*, ω*,
    R_max: movies of T frames drawn independently from a pool of shear-run frames, whose pooled
    map gives the true values.
``speed``
    The test (999 surrogates, default grid) for 100 frames x 3,600 edges on one core (the
    issue's floor is 2 s), CPU time, minimum over repeats.
``sample``
    The p-value of the bundled sample movie (floor: p < 0.01).

Each part prints a table and writes ``benchmarks/results/significance_<part>.json``.

Usage::

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 \\
        python benchmarks/bench_significance.py --part cache
    python benchmarks/bench_significance.py --part fpr --movies 500
    python benchmarks/bench_significance.py --part power
    python benchmarks/bench_significance.py --part coverage
    python benchmarks/bench_significance.py --part speed
    python benchmarks/bench_significance.py --part sample
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
CACHE = HERE / "cache"
P0 = 3.75
ALPHA = 0.05
IID_SEED0 = 10_000          # pool tissue k has seed IID_SEED0 + k (fresh: not used elsewhere)
WALK_SEED0 = 50_000
STRAIN_SEED0 = 20_000
SHEAR_SEEDS = {100: list(range(8)), 400: [0, 1, 2]}
SHEAR_GAMMA = 2.0
DETRENDS = ("none", "diff", "linear", "smooth")
SURROGATES = ("aaft", "phase", "shift", "block")


# ----------------------------------------------------------------------------- data


def _lean(e: pd.DataFrame, frame: int, coords: bool) -> pd.DataFrame:
    cols = ["length", "angle"] + (["x0", "y0", "x1", "y1"] if coords else [])
    out = e[cols].copy()
    out.insert(0, "frame", np.int32(frame))
    out["interior"] = True
    return out


def make_iid_pool(n_tissues: int, n_cells: int = 100, log=print) -> None:
    """Independent minimised random tissues, in files of 1,000 (resumable)."""
    from tissuestress import sim

    for start in range(0, n_tissues, 1000):
        path = CACHE / f"iid_N{n_cells}_{start:05d}.parquet"
        if path.exists():
            continue
        t0 = time.process_time()
        parts, rows = [], []
        for k in range(start, min(start + 1000, n_tissues)):
            st = sim.random_state(n_cells, seed=IID_SEED0 + k, p0=P0)
            parts.append(_lean(sim.edges(st), k, True))
            ts = sim.tension_stress(st, P0)
            rows.append({"frame": k, "sigma_xy": ts[0, 1]})
        _write(pd.concat(parts, ignore_index=True), path)
        pd.DataFrame(rows).to_csv(path.with_suffix(".stress.csv"), index=False)
        log(f"iid pool {path.name}: {time.process_time() - t0:.0f} s CPU")


def make_walk_movies(n_movies: int, T: int = 20, step: float = 0.1, n_cells: int = 100,
                     log=print) -> None:
    """Slowly wandering tissues: frame t = frame t-1 with centres moved by N(0, step²), minimised."""
    from tissuestress import sim

    path = CACHE / f"walk_N{n_cells}_T{T}_{n_movies}.parquet"
    if path.exists():
        return
    t0 = time.process_time()
    parts = []
    for m in range(n_movies):
        rng = np.random.default_rng(WALK_SEED0 + m)
        st = sim.random_state(n_cells, seed=WALK_SEED0 + m, p0=P0)
        for t in range(T):
            if t:
                pos = st.positions + step * rng.standard_normal(st.positions.shape)
                st, _ = sim.minimize(sim.State(pos, st.box, st.gamma), P0)
            parts.append(_lean(sim.edges(st), m * T + t, True))
    _write(pd.concat(parts, ignore_index=True), path)
    log(f"walk movies {path.name}: {time.process_time() - t0:.0f} s CPU")


def make_shear_runs(n_cells: int, seeds, log=print) -> None:
    """Quasi-static shear runs with the edge table of every step (frame = step)."""
    from tissuestress import sim

    for seed in seeds:
        path = CACHE / f"shear_N{n_cells}_s{seed}.parquet"
        if path.exists():
            continue
        t0 = time.process_time()
        st = sim.random_state(n_cells, seed=seed, p0=P0)
        parts = []

        def cb(k, state, row, parts=parts):
            parts.append(_lean(sim.edges(state), k, False))

        res = sim.shear(st, sim.ShearConfig(p0=P0, gamma_max=SHEAR_GAMMA), callback=cb)
        _write(pd.concat(parts, ignore_index=True), path)
        steps = res.steps.copy()
        steps.insert(0, "frame", steps["step"])
        steps.to_csv(path.with_suffix(".stress.csv"), index=False)
        log(f"shear N={n_cells} seed {seed}: {len(parts)} steps, "
            f"{time.process_time() - t0:.0f} s CPU")


def make_strained_pool(n_runs: int, n_cells: int = 100, gamma_max: float = 0.3,
                       log=print) -> None:
    """Independent tissues under quasi-static shear to a small strain (frame = run x 1000 + step).

    Frames of different runs are independent tissues at known strain and stress: a movie
    built from them has the tissue-to-tissue noise of the no-signal pool plus a stress signal
    whose amplitude is set by the strains chosen.
    """
    from tissuestress import sim

    path = CACHE / f"strained_N{n_cells}_{n_runs}.parquet"
    if path.exists():
        return
    t0 = time.process_time()
    parts, rows = [], []
    for r in range(n_runs):
        st = sim.random_state(n_cells, seed=STRAIN_SEED0 + r, p0=P0)
        parts.append(_lean(sim.edges(st), r * 1000, False))
        rows.append({"frame": r * 1000, "run": r, "step": 0, "gamma": 0.0,
                     "sigma_xy": float(sim.tension_stress(st, P0)[0, 1])})

        def cb(k, state, row, r=r):
            parts.append(_lean(sim.edges(state), r * 1000 + k, False))
            rows.append({"frame": r * 1000 + k, "run": r, "step": k, "gamma": row["gamma"],
                         "sigma_xy": row["sigma_xy"]})

        sim.shear(st, sim.ShearConfig(p0=P0, gamma_max=gamma_max), callback=cb)
    _write(pd.concat(parts, ignore_index=True), path)
    pd.DataFrame(rows).to_csv(path.with_suffix(".stress.csv"), index=False)
    log(f"strained pool {path.name}: {time.process_time() - t0:.0f} s CPU")


def _write(df: pd.DataFrame, path: Path) -> None:
    from tissuestress import io

    CACHE.mkdir(parents=True, exist_ok=True)
    io.write_table(df, path)


def _cf(table: pd.DataFrame):
    """C(l, t), F(ω, t) on the default grids, and the frame ids."""
    from tissuestress.junctions import edges as E

    ea = E.edge_arrays(table, warn=False)
    return (E.cumulative(ea, E.DEFAULT_L_GRID), E.orientation(ea, E.DEFAULT_OMEGA_GRID, 18.0),
            ea.frames)


def iid_pool():
    files = sorted(CACHE.glob("iid_N100_*.parquet"))
    if not files:
        raise SystemExit("no cached pool: run --part cache first")
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)


def shear_runs(n_cells: int, edges: int | None = None):
    """[(C, F, sigma_xy, gamma)] per cached run; ``edges``: a fixed random subset per frame."""
    out = []
    for seed in SHEAR_SEEDS[n_cells]:
        path = CACHE / f"shear_N{n_cells}_s{seed}.parquet"
        if not path.exists():
            continue
        tab = pd.read_parquet(path)
        if edges is not None:
            rng = np.random.default_rng(seed)
            key = rng.random(len(tab))
            rank = pd.Series(key).groupby(tab["frame"].to_numpy()).rank(method="first")
            tab = tab[rank.to_numpy() <= edges]
        C, F, frames = _cf(tab)
        st = pd.read_csv(path.with_suffix(".stress.csv")).set_index("frame")
        out.append((C, F, st["sigma_xy"].reindex(frames).to_numpy(),
                    st["gamma"].reindex(frames).to_numpy()))
    return out


def stretched(table: pd.DataFrame, s_of_frame: dict) -> pd.DataFrame:
    """Area-preserving affine stretch x -> s x, y -> y / s of every frame's edges."""
    s = table["frame"].map(s_of_frame).to_numpy()
    dx = (table["x1"] - table["x0"]).to_numpy() * s
    dy = (table["y1"] - table["y0"]).to_numpy() / s
    out = table[["frame", "interior"]].copy()
    out["length"] = np.hypot(dx, dy)
    out["angle"] = np.mod(np.degrees(np.arctan2(dy, dx)), 180.0)
    return out


# ----------------------------------------------------------------------------- helpers


def _test(C, F, detrend, surrogate, B, seed):
    from tissuestress.stress import significance as S

    return S.max_correlation_test(C, F, detrend=detrend, surrogate=surrogate, n_surrogates=B,
                                  seed=seed).p_value


def _rate(ps, alpha=ALPHA):
    ps = np.asarray(ps, float)
    ps = ps[np.isfinite(ps)]
    k, n = int((ps <= alpha).sum()), ps.size
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(0.95) if n else None
    return {"rate": k / n if n else np.nan, "k": k, "n": n,
            "ci95": [ci.low, ci.high] if ci else [np.nan, np.nan]}


def _save(name: str, payload: dict) -> None:
    from tissuestress import io

    payload = {**payload, "load_average": list(os.getloadavg()), "cpu_count": os.cpu_count(),
               "argv": sys.argv}
    io.write_json(payload, RESULTS / f"significance_{name}.json")
    print(f"-> {RESULTS / f'significance_{name}.json'}")


# ----------------------------------------------------------------------------- parts


def part_cache(args):
    make_iid_pool(args.pool)
    make_walk_movies(args.walk_movies)
    for n, seeds in SHEAR_SEEDS.items():
        make_shear_runs(n, seeds)
    make_strained_pool(args.strained_runs)


def part_fpr(args):
    pool = iid_pool()
    C_all, F_all, frames = _cf(pool)
    T = args.frames
    n_mov = min(args.movies, frames.size // T)
    designs = {}
    designs["iid"] = [(C_all[m * T:(m + 1) * T], F_all[m * T:(m + 1) * T]) for m in range(n_mov)]
    u = np.linspace(0.0, 1.0, T)
    shapes = {"linear": u, "saturating": (1 - np.exp(-3 * u)) / (1 - np.exp(-3))}
    for shape, g in shapes.items():
        for a in args.stretch:
            movies = []
            for m in range(n_mov):
                ids = frames[m * T:(m + 1) * T]
                sub = pool[pool["frame"].isin(ids)]
                s = dict(zip(ids, 1.0 + a * g, strict=True))
                C, F, _ = _cf(stretched(sub, s))
                movies.append((C, F))
            designs[f"stretch_{shape}_{a:g}"] = movies
    walk = sorted(CACHE.glob(f"walk_N100_T{T}_*.parquet"))
    if walk:
        wtab = pd.read_parquet(walk[0])
        C_w, F_w, wf = _cf(wtab)
        nw = C_w.shape[0] // T
        designs["walk"] = [(C_w[m * T:(m + 1) * T], F_w[m * T:(m + 1) * T]) for m in range(nw)]
        for shape, g in shapes.items():
            a = 0.5 if 0.5 in args.stretch else max(args.stretch)
            movies = []
            for m in range(nw):
                ids = wf[m * T:(m + 1) * T]
                sub = wtab[wtab["frame"].isin(ids)]
                C, F, _ = _cf(stretched(sub, dict(zip(ids, 1.0 + a * g, strict=True))))
                movies.append((C, F))
            designs[f"walk_stretch_{shape}_{a:g}"] = movies
    out = {"frames": T, "alpha": ALPHA, "n_surrogates": args.n_surrogates, "designs": {},
           "surrogates": args.surrogates}
    print(f"\nfalse-positive rate at α = {ALPHA} (p <= α), no-signal movies of {T} frames, "
          f"{args.n_surrogates} surrogates; [95 % Clopper-Pearson]")
    print(f"{'design':<26} {'movies':>6} " + " ".join(f"{d + '/' + s:>13}" for d in DETRENDS
                                                      for s in args.surrogates))
    all_sur = {"iid", "walk", "stretch_linear_0.5"}
    for name, movies in designs.items():
        row = {}
        surs = args.surrogates if name in all_sur else args.surrogates[:1]
        for d in DETRENDS:
            for s in surs:
                ps = [_test(C, F, d, s, args.n_surrogates, k) for k, (C, F) in enumerate(movies)]
                row[f"{d}/{s}"] = _rate(ps)
        out["designs"][name] = {"movies": len(movies), "rates": row}
        print(f"{name:<26} {len(movies):>6} " + " ".join(
            f"{100 * row[f'{d}/{s}']['rate']:>12.1f}%" if f"{d}/{s}" in row else f"{'':>13}"
            for d in DETRENDS for s in args.surrogates), flush=True)
    _save("fpr" + (f"_{args.tag}" if args.tag else ""), out)


def part_floor(args):
    """The issue's floor: FPR of the default test (as ``infer`` runs it) on disjoint movies."""
    from tissuestress.stress import inference as I

    pool = iid_pool()
    C_all, F_all, frames = _cf(pool)
    T = args.frames
    n_mov = frames.size // T
    ps = [_test(C_all[m * T:(m + 1) * T], F_all[m * T:(m + 1) * T], I.DEFAULT_DETREND,
                I.DEFAULT_SURROGATE, 999, m) for m in range(n_mov)]
    r = _rate(ps)
    r10 = _rate(ps, 0.10)
    print(f"\nfloor: default test (detrend={I.DEFAULT_DETREND}, {I.DEFAULT_SURROGATE}, 999 "
          f"surrogates) on "
          f"{n_mov} disjoint no-signal movies of {T} independent random tissues:")
    print(f"  FPR at α = 0.05: {100 * r['rate']:.1f} % [{100 * r['ci95'][0]:.1f}, "
          f"{100 * r['ci95'][1]:.1f}] ({r['k']} of {r['n']});  at α = 0.10: "
          f"{100 * r10['rate']:.1f} %;  mean p {np.mean(ps):.3f}")
    _save("floor", {"frames": T, "movies": n_mov, "alpha_05": r, "alpha_10": r10,
                    "p_values": [float(p) for p in ps]})


def _windows(runs, T, k, n_per_run, rng):
    """Random windows of T frames every k steps: [(C, F, sigma, gamma)]."""
    out = []
    for C, F, sig, gam in runs:
        S = C.shape[0]
        span = (T - 1) * k + 1
        if span > S:
            continue
        starts = rng.integers(0, S - span + 1, size=n_per_run)
        for s0 in starts:
            idx = s0 + k * np.arange(T)
            out.append((C[idx], F[idx], sig[idx], gam[idx]))
    return out


def part_power(args):
    rng = np.random.default_rng(1)
    makers = {"N100_E300": lambda: shear_runs(100),
              "N100_E100": lambda: shear_runs(100, edges=100),
              "N100_E30": lambda: shear_runs(100, edges=30),
              "N400_E1200": lambda: shear_runs(400)}
    sets = {k: makers[k]() for k in (args.sets or makers)}
    out = {"alpha": ALPHA, "n_surrogates": args.n_surrogates, "rows": [],
           "surrogate": args.surrogate}
    print(f"\ndetection probability (p <= {ALPHA}) on shear-run windows, {args.surrogate}, "
          f"{args.n_surrogates} surrogates")
    print(f"{'set':<11} {'T':>4} {'Δγ/fr':>6} {'sd σ':>8} {'n':>4} "
          + " ".join(f"{d:>7}" for d in DETRENDS))
    for name, runs in sets.items():
        if not runs:
            continue
        n_per = max(1, args.windows // len(runs))
        for k in args.every:
            for T in args.frames_list:
                win = _windows(runs, T, k, n_per, rng)
                if not win:
                    continue
                sd = float(np.median([np.std(w[2]) for w in win]))
                row = {"set": name, "frames": T, "every": k, "dgamma_per_frame": 2e-3 * k,
                       "median_sd_sigma": sd, "windows": len(win)}
                for d in DETRENDS:
                    ps = [_test(C, F, d, args.surrogate, args.n_surrogates, i)
                          for i, (C, F, _, _) in enumerate(win)]
                    row[d] = _rate(ps)
                out["rows"].append(row)
                print(f"{name:<11} {T:>4} {2e-3 * k:>6.3f} {sd:>8.4f} {len(win):>4} "
                      + " ".join(f"{100 * row[d]['rate']:>6.0f}%" for d in DETRENDS), flush=True)
    _save("power" + (f"_{args.tag}" if args.tag else ""), out)


def strained_pool(edges: int | None = None):
    """C, F of the strained pool (one row per frame), and its stress table aligned to them."""
    files = sorted(CACHE.glob("strained_N100_*.parquet"))
    if not files:
        raise SystemExit("no strained pool: run --part cache first")
    tab = pd.read_parquet(files[0])
    if edges is not None:
        rng = np.random.default_rng(7)
        rank = pd.Series(rng.random(len(tab))).groupby(tab["frame"].to_numpy()) \
            .rank(method="first")
        tab = tab[rank.to_numpy() <= edges]
    C, F, frames = _cf(tab)
    st = pd.read_csv(files[0].with_suffix(".stress.csv")).set_index("frame").reindex(frames)
    return C, F, st.reset_index()


def xsec_movies(C, F, st, T, gamma_a, protocol, n, rng):
    """Movies of T independent tissues (distinct runs) at strains 0..gamma_a.

    ``protocol``: ``"ramp"`` (γ_t = γ_a t / (T - 1), a stress trend) or ``"random"`` (γ_t
    uniform in [0, γ_a], frames in random order: stress fluctuations without a trend).
    Returns [(C, F, sigma)].
    """
    runs = st["run"].to_numpy()
    steps = st["step"].to_numpy()
    n_runs = int(runs.max()) + 1
    index = {(int(r), int(k)): i for i, (r, k) in enumerate(zip(runs, steps, strict=True))}
    dg = float(np.median(np.diff(np.sort(st["gamma"].unique()))))
    out = []
    for _ in range(n):
        pick = rng.choice(n_runs, size=T, replace=T > n_runs)
        g = gamma_a * (np.arange(T) / (T - 1) if protocol == "ramp" else rng.random(T))
        rows = [index.get((int(r), int(round(gg / dg)))) for r, gg in zip(pick, g, strict=True)]
        if any(i is None for i in rows):
            continue
        out.append((C[rows], F[rows], st["sigma_xy"].to_numpy()[rows]))
    return out


def part_xsec(args):
    """Power on movies of independent strained tissues (the hard case: tissue noise)."""
    rng = np.random.default_rng(3)
    out = {"alpha": ALPHA, "n_surrogates": args.n_surrogates, "rows": [],
           "surrogate": args.surrogate}
    print(f"\ndetection probability (p <= {ALPHA}), {args.surrogate}, movies of T independent "
          f"N = 100 tissues at "
          f"strains 0..γ_a (ramp: a stress trend; random: fluctuations), {args.n_surrogates} "
          "surrogates")
    print(f"{'E/fr':>5} {'protocol':<8} {'γ_a':>5} {'T':>4} {'sd σ':>8} {'n':>4} "
          + " ".join(f"{d:>7}" for d in DETRENDS))
    for E in args.xsec_edges:
        C, F, st = strained_pool(None if E >= 300 else E)
        for protocol in ("ramp", "random"):
            for ga in args.amplitudes:
                for T in args.frames_list:
                    movies = xsec_movies(C, F, st, T, ga, protocol, args.windows, rng)
                    sd = float(np.median([np.std(m[2]) for m in movies]))
                    row = {"edges_per_frame": E, "protocol": protocol, "gamma_a": ga,
                           "frames": T, "median_sd_sigma": sd, "movies": len(movies)}
                    for d in DETRENDS:
                        row[d] = _rate([_test(c, f, d, args.surrogate, args.n_surrogates, i)
                                        for i, (c, f, _) in enumerate(movies)])
                    out["rows"].append(row)
                    print(f"{E:>5} {protocol:<8} {ga:>5.2f} {T:>4} {sd:>8.4f} {len(movies):>4} "
                          + " ".join(f"{100 * row[d]['rate']:>6.0f}%" for d in DETRENDS),
                          flush=True)
    _save("xsec" + (f"_{args.tag}" if args.tag else ""), out)


def part_coverage(args):
    from tissuestress.junctions import edges as E
    from tissuestress.stress import inference as I

    runs = shear_runs(100)
    lg, og = E.DEFAULT_L_GRID, E.DEFAULT_OMEGA_GRID
    pops = {"all": [(C, F) for C, F, _, _ in runs],
            "flow": [(C[g > 0.5], F[g > 0.5]) for C, F, _, g in runs]}
    if args.edges_subsample:
        sub = shear_runs(100, edges=args.edges_subsample)
        pops[f"flow_E{args.edges_subsample}"] = [(C[g > 0.5], F[g > 0.5]) for C, F, _, g in sub]
    rng = np.random.default_rng(2)
    out = {"ci": 0.95, "n_boot": args.n_boot, "rows": []}
    print(f"\ncoverage of 95 % frame-bootstrap intervals ({args.n_boot} resamples), movies "
          f"of T frames drawn independently from a pool of shear-run frames")
    print(f"{'pool':<10} {'T':>4} {'true l*':>7} {'ω*':>5} {'R_max':>6} {'movies':>6}  "
          + " ".join(f"{q + ' ' + m:>14}" for q in ('l*', 'ω*', 'R') for m in I.INTERVAL_METHODS))
    for name, parts in pops.items():
        C_pool = np.concatenate([p[0] for p in parts])
        F_pool = np.concatenate([p[1] for p in parts])
        R = I.correlation_map(C_pool, F_pool)
        k = I.argmax_finite(R)
        true_l, true_w, true_r = lg[k[0]], og[k[1]], R[k]
        for T in args.frames_list:
            hits = {f"{q}/{m}": 0 for q in ("l", "w", "r") for m in I.INTERVAL_METHODS}
            est_r, widths = [], {m: [] for m in I.INTERVAL_METHODS}
            for _ in range(args.movies):
                idx = rng.choice(C_pool.shape[0], size=T, replace=False)
                C, F = C_pool[idx], F_pool[idx]
                Rm = I.correlation_map(C, F)
                kk = I.argmax_finite(Rm)
                ls, ws, rmax = lg[kk[0]], og[kk[1]], Rm[kk]
                est_r.append(rmax)
                il, iw, rb = I.boot_frame_maps(C, F, args.n_boot, rng)
                jl, jw, jr = I.jackknife_maps(C, F)
                dev = (og[iw] - ws + 90.0) % 180.0 - 90.0
                jdev = (og[jw] - ws + 90.0) % 180.0 - 90.0
                tdev = (true_w - ws + 90.0) % 180.0 - 90.0
                for m in I.INTERVAL_METHODS:
                    lo, hi = I.interval(lg[il], ls, 0.95, m, lg[jl])
                    hits[f"l/{m}"] += lo - 1e-9 <= true_l <= hi + 1e-9
                    lo, hi = I.interval(dev, 0.0, 0.95, m, jdev)
                    hits[f"w/{m}"] += lo - 1e-9 <= tdev <= hi + 1e-9
                    lo, hi = I.interval(rb, rmax, 0.95, m, jr, "fisher")
                    hits[f"r/{m}"] += lo <= true_r <= hi
                    widths[m].append(hi - lo)
            cov = {k2: v / args.movies for k2, v in hits.items()}
            row = {"pool": name, "frames": T, "true_l_star": float(true_l),
                   "true_omega_star": float(true_w), "true_r_max": float(true_r),
                   "pool_frames": int(C_pool.shape[0]), "movies": args.movies,
                   "median_r_max_estimate": float(np.median(est_r)),
                   "median_r_width": {m: float(np.median(v)) for m, v in widths.items()},
                   "coverage": cov}
            out["rows"].append(row)
            print(f"{name:<10} {T:>4} {true_l:>7.2f} {true_w:>5.0f} {true_r:>6.3f} "
                  f"{args.movies:>6}  " + " ".join(
                      f"{100 * cov[f'{q}/{m}']:>13.0f}%" for q in ("l", "w", "r")
                      for m in I.INTERVAL_METHODS), flush=True)
    _save("coverage", out)


def part_speed(args):
    sys.path.insert(0, str(HERE))
    from bench_inference import synthetic_table

    from tissuestress.junctions import edges as E
    from tissuestress.stress import significance as S

    tab, _ = synthetic_table(100, 3600)
    ea = E.edge_arrays(tab, warn=False)
    rows = []
    warm = np.random.default_rng(0).random((10, 9))
    S.max_correlation_test(warm[:, :5], warm[:, 5:], n_surrogates=5)
    for detrend in DETRENDS:
        best_cf, best_t = np.inf, np.inf
        for _ in range(args.repeats):
            c0 = time.process_time()
            C = E.cumulative(ea, E.DEFAULT_L_GRID)
            F = E.orientation(ea, E.DEFAULT_OMEGA_GRID, 18.0)
            c1 = time.process_time()
            res = S.max_correlation_test(C, F, detrend=detrend, n_surrogates=999)
            c2 = time.process_time()
            best_cf, best_t = min(best_cf, c1 - c0), min(best_t, c2 - c1)
        rows.append({"detrend": detrend, "frames": 100, "edges_per_frame": 3600,
                     "n_surrogates": 999, "c_and_f_cpu_s": best_cf, "test_cpu_s": best_t,
                     "p_value": res.p_value})
    print(f"\nsignificance test, 100 frames x 3,600 edges, 999 surrogates, grid 99 x 180, "
          f"CPU seconds (min of {args.repeats}; OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, load {os.getloadavg()[0]:.1f})")
    for r in rows:
        print(f"  detrend={r['detrend']:<7} C,F {r['c_and_f_cpu_s']:.3f} s   test "
              f"{r['test_cpu_s']:.3f} s   (floor 2 s: "
              f"{'met' if r['c_and_f_cpu_s'] + r['test_cpu_s'] <= 2 else 'NOT met'})")
    _save("speed", {"rows": rows, "repeats": args.repeats})


def part_sample(args):
    from tissuestress import io
    from tissuestress.junctions import graph
    from tissuestress.stress import inference as I

    movie = io.read_frames(HERE.parent / "sample_data")
    table = graph.edge_table(movie)
    rows = []
    for d in DETRENDS:
        res = I.infer(table, detrend=d, n_boot=0)
        rows.append({"detrend": d, "p_value": res.p_value, "r_max": res.r_max,
                     "statistic": res.significance.statistic, "verdict": res.verdict})
        print(f"sample_data detrend={d:<7} p = {res.p_value:.4f}  statistic "
              f"{res.significance.statistic:.3f}  {res.verdict}")
    _save("sample", {"rows": rows})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", required=True,
                    choices=("cache", "fpr", "floor", "power", "xsec", "coverage", "speed",
                             "sample"))
    ap.add_argument("--pool", type=int, default=10_000, help="independent tissues to cache")
    ap.add_argument("--walk-movies", type=int, default=100)
    ap.add_argument("--strained-runs", type=int, default=100)
    ap.add_argument("--movies", type=int, default=500)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--frames-list", type=int, nargs="+", default=[8, 10, 15, 20, 30, 50])
    ap.add_argument("--every", type=int, nargs="+", default=[1, 5, 20],
                    help="steps between frames (Δγ = 2e-3 x this)")
    ap.add_argument("--windows", type=int, default=200, help="windows per (set, T, Δγ)")
    ap.add_argument("--stretch", type=float, nargs="+", default=[0.2, 0.5, 1.0])
    ap.add_argument("--surrogates", nargs="+", default=list(SURROGATES),
                    help="fpr: constructions (the first one on every design, all of them on "
                         "iid, walk and the a = 0.5 linear stretch)")
    ap.add_argument("--surrogate", default="aaft", help="power, xsec: the construction")
    ap.add_argument("--n-surrogates", type=int, default=199)
    ap.add_argument("--n-boot", type=int, default=200)
    ap.add_argument("--edges-subsample", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sets", nargs="*", default=None,
                    help="power: movie sets (N100_E300 N100_E100 N100_E30 N400_E1200)")
    ap.add_argument("--tag", default="", help="suffix of the result file")
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3],
                    help="xsec: strain amplitudes γ_a")
    ap.add_argument("--xsec-edges", type=int, nargs="+", default=[300, 100])
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    RESULTS.mkdir(parents=True, exist_ok=True)
    globals()[f"part_{args.part}"](args)


if __name__ == "__main__":
    main()
