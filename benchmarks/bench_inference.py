"""Speed and validation of the stress inference.

Parts (``--part``):

``speed``
    R map + bootstrap (frames and edges) for synthetic movies of T frames x E edges, the
    issue's floor being T = 500, E = 1000 in <= 1 s; each stage timed separately. Wall-clock
    times on a shared machine are noisy: every number is the minimum over ``--repeats`` runs.
``e2e``
    End-to-end ``infer`` seconds per frame on a 1024 x 1024 label movie (read, junction graph,
    inference, figures), the movie rendered by the simulator (or a nearest-centre Voronoi
    fallback when the simulator is absent).
``validate``
    Simulator movies under quasi-static shear at a solid p0: the stress-based l* (maximiser of
    R_{σ,C(l)}), ω*, the image-only l* from R_{C,F}, against both stress measures (tension
    stress sigma_xy and energy stress sigma_e_xy), from exact geometry and from movies rendered
    at 20 px per cell.

Each part prints a table and writes ``benchmarks/results/inference_<part>.json``.

Usage::

    python benchmarks/bench_inference.py --part speed
    python benchmarks/bench_inference.py --part e2e --frames 5
    python benchmarks/bench_inference.py --part validate --n-cells 400 --gamma-max 3 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def synthetic_table(T, E, seed=0):
    """T frames of E random edges; a short ~135° population grows with a known σ(t)."""
    rng = np.random.default_rng(seed)
    sigma = np.sin(np.linspace(0, 6, T)) + 0.1 * rng.standard_normal(T)
    p = 0.1 + 0.3 * (sigma - sigma.min()) / np.ptp(sigma)
    short = rng.random((T, E)) < p[:, None]
    ang = np.where(short, rng.normal(135, 8, (T, E)), rng.uniform(0, 180, (T, E))) % 180
    L = np.where(short, rng.uniform(0.05, 0.5, (T, E)), 1.2 * rng.gamma(8, 1 / 8, (T, E)))
    tab = pd.DataFrame({"frame": np.repeat(np.arange(T), E), "length": L.ravel(),
                        "angle": ang.ravel(), "interior": True})
    return tab, sigma


CPU = {}


def _best(fn, repeats, key=None):
    """Minimum wall time over ``repeats`` runs (and, under ``key``, the minimum CPU time)."""
    best, cpu, out = np.inf, np.inf, None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    if key is not None:
        CPU[key] = cpu
    return best, out


def _speed_row(T, Ne, args):
    from tissuestress.junctions import edges as E
    from tissuestress.stress import inference as I

    tab, _ = synthetic_table(T, Ne)
    ea = E.edge_arrays(tab, warn=False)
    lg, og = E.DEFAULT_L_GRID, E.DEFAULT_OMEGA_GRID
    t_arr, _ = _best(lambda: E.edge_arrays(tab, warn=False), args.repeats)
    t_c, C = _best(lambda: E.cumulative(ea, lg), args.repeats)
    t_f, F = _best(lambda: E.orientation(ea, og, 18.0), args.repeats)
    t_map, _ = _best(lambda: I.correlation_map(C, F), args.repeats)
    t_bf, _ = _best(lambda: I.boot_frame_maps(C, F, args.n_boot, np.random.default_rng(0)),
                    args.repeats)
    t_be, _ = _best(lambda: I.bootstrap_c_star(ea, 0.6, args.n_boot, 0), args.repeats)
    t_all, res = _best(lambda: I.infer(tab, n_boot=args.n_boot), args.repeats, "all")
    t_nob, _ = _best(lambda: I.infer(tab, n_boot=0), args.repeats)
    return {"frames": T, "edges_per_frame": Ne, "n_boot": args.n_boot,
            "grid": [lg.size, og.size], "table_to_arrays_s": t_arr, "C_s": t_c,
            "F_s": t_f, "r_map_s": t_map, "boot_frames_s": t_bf,
            "boot_edges_s": t_be, "infer_total_s": t_all,
            "infer_no_boot_s": t_nob, "infer_total_cpu_s": CPU["all"],
            "load_average": list(os.getloadavg()), "l_star": res.l_star}


def part_speed(args):
    from tissuestress.junctions import edges as E
    from tissuestress.stress import inference as I

    rows = []
    sizes = [(50, 200), (200, 500), (500, 1000), (1000, 1000)]
    warnings.simplefilter("ignore", I.InferenceWarning)
    # compile / load numba caches before timing
    I.infer(synthetic_table(10, 50)[0], n_boot=5)
    for T, Ne in sizes:
        rows.append(_speed_row(T, Ne, args))
    print(f"\nstress inference speed (min of {args.repeats} runs; n_boot = {args.n_boot}; "
          f"grid {E.DEFAULT_L_GRID.size} l x {E.DEFAULT_OMEGA_GRID.size} ω; noisy shared machine)")
    print(f"{'T':>5} {'E/frame':>8} {'C(l)':>7} {'F(ω)':>7} {'R map':>7} {'boot fr':>8} "
          f"{'boot edg':>8} {'infer':>7} {'(cpu)':>7} {'no boot':>8}  load")
    for r in rows:
        print(f"{r['frames']:>5} {r['edges_per_frame']:>8} {r['C_s']:>7.3f} {r['F_s']:>7.3f} "
              f"{r['r_map_s']:>7.3f} {r['boot_frames_s']:>8.3f} {r['boot_edges_s']:>8.3f} "
              f"{r['infer_total_s']:>7.3f} {r['infer_total_cpu_s']:>7.3f} "
              f"{r['infer_no_boot_s']:>8.3f}  {r['load_average'][0]:.1f}")
    floor = next(r for r in rows if r["frames"] == 500 and r["edges_per_frame"] == 1000)
    print(f"issue floor: 500 frames x 1000 edges, R map + bootstrap <= 1 s: "
          f"{floor['infer_total_s']:.3f} s wall, {floor['infer_total_cpu_s']:.3f} s CPU "
          f"({'met' if floor['infer_total_s'] <= 1 else 'NOT met'} in wall time; 1-min load "
          f"average {floor['load_average'][0]:.1f} on {os.cpu_count()} cores)")
    return {"rows": rows, "floor_s": floor["infer_total_s"], "repeats": args.repeats}


def _e2e_movie(n_frames, side):
    """A (T, side, side) label movie: random centres, affinely sheared, rendered at 20 px/cell.

    The geometry is not minimised (only the image size and the number of cells matter for
    the timing); the simulator's renderer draws it, or a nearest-centre Voronoi fallback.
    """
    n = int(round((side / 20.0) ** 2))
    rng = np.random.default_rng(0)
    L = np.sqrt(n)
    pos = rng.uniform(0, L, (n, 2))
    try:
        from tissuestress import sim
        from tissuestress.sim import render_movie

        states = []
        for t in range(n_frames):
            g = 0.02 * t
            p = pos.copy()
            p[:, 0] += g * p[:, 1]
            states.append(sim.State(p, L, g))
        movie = render_movie(states, px_per_cell=20)
        return movie, f"sim.render, N={n} random centres, 20 px per cell"
    except Exception as exc:  # pragma: no cover - fallback
        print(f"(simulator renderer unavailable: {exc}; nearest-centre Voronoi movie)")
        from scipy.spatial import cKDTree

        rr, cc = np.mgrid[0:side, 0:side]
        _, lab = cKDTree(pos * side / L).query(np.column_stack([cc.ravel(), rr.ravel()]))
        return np.repeat((lab + 1).reshape(1, side, side), n_frames, 0).astype(np.int32), \
            f"nearest-centre Voronoi, N={n}"


def part_e2e(args):
    import tempfile

    import tifffile

    from tissuestress import cli

    movie, what = _e2e_movie(args.frames, 1024)
    movie = movie[:, :1024, :1024]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "movie.tif"
        tifffile.imwrite(path, movie)
        for refine in (True, False):
            best = cpu = np.inf
            for r in range(args.repeats):
                out = Path(tmp) / f"out{r}{refine}"
                argv = ["infer", str(path), "-o", str(out), "--quiet"] + (
                    [] if refine else ["--no-refine"])
                t, c = time.perf_counter(), time.process_time()
                code = cli.main(argv)
                best = min(best, time.perf_counter() - t)
                cpu = min(cpu, time.process_time() - c)
                if code != 0:
                    raise SystemExit(f"infer failed with code {code}")
            summ = json.loads((out / "movie" / "summary.json").read_text())
            rows.append({"refine": refine, "frames": int(movie.shape[0]),
                         "shape": list(movie.shape[1:]), "total_s": best, "total_cpu_s": cpu,
                         "load_average": list(os.getloadavg()),
                         "s_per_frame": best / movie.shape[0], "stage_s": summ["timings"],
                         "edges_per_frame": summ["mean_edges_per_frame"]})
    print(f"\nend-to-end `tissuestress infer` on a {movie.shape[1]}x{movie.shape[2]} movie "
          f"({what}), min of {args.repeats} runs, noisy shared machine")
    print(f"{'refine':>7} {'frames':>6} {'edges/fr':>8} {'total s':>8} {'cpu s':>7} "
          f"{'s/frame':>8}  stages (wall s, last run)")
    for r in rows:
        st = ", ".join(f"{k[:-2]} {v:.2f}" for k, v in r["stage_s"].items())
        print(f"{str(r['refine']):>7} {r['frames']:>6} {r['edges_per_frame']:>8.0f} "
              f"{r['total_s']:>8.2f} {r['total_cpu_s']:>7.2f} {r['s_per_frame']:>8.3f}  {st}")
    return {"rows": rows, "movie": what}


def _maxima(res):
    out = {"image_l_star": res.l_star, "image_l_star_interval": list(res.l_star_interval),
           "image_omega_star": res.omega_star, "image_r_max": res.r_max}
    for name, sc in res.stress.items():
        out[name] = {"l_star": sc.l_star, "r_c_max": sc.r_c_max, "omega_star": sc.omega_star,
                     "r_f_max": sc.r_f_max, "r_sigma_c_star": sc.r_sigma_c_star}
    return out


def _calibrations(samples):
    """SI calibrations σ_xy = m e^{α C*} and m C*^β over (c_star, sigma, l_star) samples."""
    from tissuestress.stress import inference as I

    cs = [c for c, _, _ in samples]
    ss = [s for _, s, _ in samples]
    e = I.fit_exponential(cs, ss, l_star=samples[0][2], stress_name="sigma_xy")
    p = I.fit_power_law(cs, ss, l_star=samples[0][2], stress_name="sigma_xy")
    return {"exponential": e.to_dict(), "power": p.to_dict(),
            "mean_sigma_sq": float(np.mean(np.concatenate(ss) ** 2))}


def _shear_cached(sim, args, seed):
    """Quasi-static shear trajectory (steps table, states), cached under ``--cache``."""
    key = f"N{args.n_cells}_p{args.p0}_g{args.gamma_max}_s{seed}"
    folder = Path(args.cache) / key if args.cache else None
    if folder is not None and (folder / "positions.parquet").is_file():
        run = sim.load_run(folder)
        return run.steps, run.states()
    st = sim.random_state(args.n_cells, seed=seed, p0=args.p0)
    sh = sim.shear(st, sim.ShearConfig(p0=args.p0, gamma_max=args.gamma_max,
                                    record_positions=True))
    if folder is not None:
        sh.save(folder)
    return sh.steps, sh.states()


def part_validate(args):
    from tissuestress import sim
    from tissuestress.junctions import graph
    from tissuestress.stress import inference as I

    warnings.simplefilter("ignore")
    rows = []
    samples = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        all_steps, all_states = _shear_cached(sim, args, seed)
        t_sim = time.perf_counter() - t0
        steps = all_steps.iloc[::args.every]
        states = [all_states[i] for i in steps.index]
        stress = pd.DataFrame({"frame": np.arange(len(steps)),
                               "sigma_xy": steps["sigma_xy"].to_numpy(),
                               "sigma_e_xy": steps["sigma_e_xy"].to_numpy()})
        exact = sim.edges(states, p0=args.p0)
        r_exact = I.infer(exact, stress=stress, n_boot=args.n_boot)
        row = {"seed": seed, "n_cells": args.n_cells, "p0": args.p0,
               "gamma_max": args.gamma_max, "frames": len(states), "sim_s": t_sim,
               "exact": _maxima(r_exact)}
        samples.append((r_exact.c_star, stress["sigma_xy"].to_numpy(), r_exact.l_star))
        row["calibration"] = _calibrations([samples[-1]])
        if args.px_per_cell > 0:
            t1 = time.perf_counter()
            from tissuestress.sim import render_movie

            try:
                movie = render_movie(states, px_per_cell=args.px_per_cell)
                imaged = graph.edge_table(movie)
                r_img = I.infer(imaged, stress=stress, n_boot=args.n_boot)
                row["imaged"] = _maxima(r_img)
                row["imaged_edges_per_frame"] = float(imaged.groupby("frame")["interior"]
                                                      .sum().mean())
            except Exception as exc:  # report, keep the exact-geometry numbers
                row["imaged_error"] = f"{type(exc).__name__}: {exc}"
            row["render_graph_s"] = time.perf_counter() - t1
        row["exact_edges_per_frame"] = float(exact.groupby("frame").size().mean())
        rows.append(row)
        print(json.dumps(row, indent=1, default=float), flush=True)

    calib_all = _calibrations(samples) if len(samples) > 1 else None
    for r in rows:
        c = r["calibration"]
        print(f"seed {r['seed']}: σ_xy = m e^(α C*): α = {c['exponential']['exponent']:.2f}, "
              f"m = {c['exponential']['m']:.3g}, MSE = {c['exponential']['mse']:.2e}; "
              f"σ_xy = m C*^β: β = {c['power']['exponent']:.2f}, MSE = {c['power']['mse']:.2e};"
              f" mean σ_xy^2 = {c['mean_sigma_sq']:.2e}")
    if calib_all:
        print(f"all seeds: α = {calib_all['exponential']['exponent']:.2f} (MSE "
              f"{calib_all['exponential']['mse']:.2e}), β = {calib_all['power']['exponent']:.2f}"
              f" (MSE {calib_all['power']['mse']:.2e})")
    print(f"\nvalidation on simulator movies: N={args.n_cells}, p0={args.p0}, "
          f"gamma 0..{args.gamma_max} every {args.every} steps")
    print(f"{'seed':>4} {'source':>7} {'stress':>10} {'l*(σ)':>6} {'R(σ,C)':>7} {'ω*(σ)':>6} "
          f"{'R(σ,F)':>7} {'l*(img)':>7} {'R_CF':>6} {'R(σ,C*)':>8}")
    for r in rows:
        for src in ("exact", "imaged"):
            if src not in r:
                continue
            m = r[src]
            for name in ("sigma_xy", "sigma_e_xy"):
                s = m[name]
                print(f"{r['seed']:>4} {src:>7} {name:>10} {s['l_star']:>6.2f} "
                      f"{s['r_c_max']:>7.3f} {s['omega_star']:>6.0f} {s['r_f_max']:>7.3f} "
                      f"{m['image_l_star']:>7.2f} {m['image_r_max']:>6.3f} "
                      f"{s['r_sigma_c_star']:>8.3f}")
    return {"rows": rows, "calibration_all_seeds": calib_all, "params": vars(args)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=("speed", "e2e", "validate"), default="speed")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n-boot", type=int, default=200)
    ap.add_argument("--frames", type=int, default=5, help="e2e: frames of the 1024^2 movie")
    ap.add_argument("--n-cells", type=int, default=400)
    ap.add_argument("--p0", type=float, default=3.7)
    ap.add_argument("--gamma-max", type=float, default=2.0)
    ap.add_argument("--every", type=int, default=5, help="validate: use every k-th step")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    ap.add_argument("--cache", default="/tmp/tissuestress_bench_cache",
                    help="validate: folder caching shear trajectories ('' for none)")
    ap.add_argument("--px-per-cell", type=float, default=20.0,
                    help="validate: render at this many px per cell (0: exact only)")
    args = ap.parse_args(argv)
    out = {"speed": part_speed, "e2e": part_e2e, "validate": part_validate}[args.part](args)
    from tissuestress.io import versions, write_json

    out["versions"] = versions()
    out["command"] = "python benchmarks/bench_inference.py " + " ".join(argv or sys.argv[1:])
    tag = f"_{args.tag}" if args.tag else ""
    path = write_json(out, RESULTS / f"inference_{args.part}{tag}.json")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
