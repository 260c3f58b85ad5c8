"""Speed (and speed against error) of the numba Voronoi simulator core.

Sections (all single-threaded; numba kernels are serial):

1. ``force``: microseconds per force evaluation at N = 400 (Python call into the kernel, and
   inside the FIRE kernel = CPU time of a minimisation / its iterations, no re-triangulation),
   the full qhull re-triangulation, and the scipy reference (``tests/_scipy_reference.py``,
   re-triangulating every call) for the ratio.
2. ``noise``: round-off floor of the forces at a force-balanced N = 400 state.
3. ``fire``: FIRE iterations and seconds per strain step (dgamma = 2e-3) at p0 = 3.7 and 3.85
   for FIRE / FIRE 2.0 and several dt0, over the first steps of shear from a minimised state.
4. ``full``: a measured gamma = 0 -> GAMMA_FULL run at N = 400, p0 = 3.7 (default 6).
5. ``grid``: speed against error, f_tol x dgamma, on a smaller system (default N = 100,
   gamma 0 -> 1): wall time, error of the mean stress, RMS stress difference on the common
   strain grid, T1 count and G at the last state, each against the tightest setting.
6. ``reference``: one strain step with the scipy reference (same state, same FIRE constants).

Timings use ``time.process_time`` (CPU seconds of this process) as well as wall time: the
machine is shared, and CPU time is the less noisy of the two (still inflated when the other
hyper-thread is busy). Micro-benchmarks report the minimum over repeats.

Usage::

    python benchmarks/bench_sim.py                  # everything (~10-20 min on a busy machine)
    python benchmarks/bench_sim.py --quick          # small sizes, a minute
    python benchmarks/bench_sim.py --only force fire

Writes benchmarks/results/sim.json (sim_quick.json with --quick).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from tissuestress import sim
from tissuestress.io import versions

RESULTS = Path(__file__).resolve().parent / "results"
# the scipy reference implementation is test code (tests/_scipy_reference.py)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _timer():
    return time.process_time(), time.perf_counter()


def _since(t):
    c, w = _timer()
    return c - t[0], w - t[1]


def bench_force(n, repeats):
    from tissuestress.sim.energy import Evaluator

    st = sim.random_state(n, seed=0, p0=3.7)
    topo = sim.triangulate(st)
    ev = Evaluator(topo, 3.7, 0.0, n)
    pos = np.ascontiguousarray(st.positions)
    vecs = st.box_vectors
    ev.evaluate(pos, vecs)
    best_call = np.inf
    for _ in range(repeats):
        t = _timer()
        for _ in range(200):
            ev.evaluate(pos, vecs)
        best_call = min(best_call, _since(t)[0] / 200)
    best_stress = np.inf
    for _ in range(repeats):
        t = _timer()
        for _ in range(200):
            ev.evaluate(pos, vecs, check=False)
        best_stress = min(best_stress, _since(t)[0] / 200)
    # inside FIRE: one strain step from a relaxed state, topology carried (no re-triangulation)
    cur = sim.shear(st, sim.ShearConfig(p0=3.7, gamma_max=0.01)).final
    best_fire, iters = np.inf, 0
    topo = sim.triangulate(cur)
    from tissuestress.sim.geometry import carry_topology

    nxt = cur.sheared(2e-3)
    carried = carry_topology(
        topo, cur.positions, cur.box_vectors, nxt.positions, nxt.box_vectors,
        np.array([[1.0, 2e-3], [0.0, 1.0]]),
    )  # fmt: skip
    for _ in range(max(3, repeats // 5)):
        t = _timer()
        _, info = sim.minimize(nxt, 3.7, topology=carried)
        cpu = _since(t)[0]
        if info.n_retriangulations == 0 and info.n_iter > 0:
            best_fire = min(best_fire, cpu / info.n_iter)
            iters = info.n_iter
    best_tri = np.inf
    for _ in range(repeats):
        t = _timer()
        sim.triangulate(st)
        best_tri = min(best_tri, _since(t)[0])
    out = dict(
        n=n,
        us_per_eval_python_call=best_call * 1e6,
        us_per_eval_with_stress=best_stress * 1e6,
        us_per_fire_iteration=best_fire * 1e6,
        fire_iterations_timed=iters,
        ms_full_triangulation=best_tri * 1e3,
    )
    try:
        import _scipy_reference as ref

        ref.energy_and_forces(st, 3.7)
        best_ref = np.inf
        for _ in range(max(3, repeats // 5)):
            t = _timer()
            ref.energy_and_forces(st, 3.7)
            best_ref = min(best_ref, _since(t)[0])
        out["ms_per_eval_scipy_reference"] = best_ref * 1e3
        out["speedup_vs_reference"] = best_ref / best_fire
        e0, f0 = sim.energy_and_forces(st, 3.7)
        e1, f1 = ref.energy_and_forces(st, 3.7)
        out["max_force_difference_vs_reference"] = float(np.abs(f1 - f0).max())
    except ImportError as exc:  # pragma: no cover
        out["scipy_reference"] = f"not available: {exc}"
    return out


def bench_noise(n):
    st = sim.random_state(n, seed=3, p0=3.7, f_tol=1e-13)
    return dict(
        n=n,
        max_force=float(np.hypot(*sim.forces(st, 3.7).T).max()),
        noise_permute=sim.force_noise(st, 3.7, n_trials=8),
        noise_translate=sim.force_noise(st, 3.7, n_trials=8, mode="translate"),
    )


def bench_fire(n, n_steps, p0s=(3.7, 3.85), dt0s=(0.01, 0.02, 0.03, 0.04), algs=("fire", "fire2")):
    rows = []
    for p0 in p0s:
        st0 = sim.random_state(n, seed=0, p0=p0)
        for alg in algs:
            for dt0 in dt0s:
                t = _timer()
                res = sim.shear(st0, sim.ShearConfig(
                    p0=p0, gamma_max=n_steps * 2e-3, dgamma=2e-3,
                    fire=sim.FireOptions(algorithm=alg, dt0=dt0)))
                cpu, wall = _since(t)
                s = res.steps.iloc[1:]
                rows.append(
                    dict(
                        p0=p0,
                        algorithm=alg,
                        dt0=dt0,
                        steps=len(s),
                        mean_iter=float(s.n_iter.mean()),
                        median_iter=float(s.n_iter.median()),
                        max_iter=int(s.n_iter.max()),
                        all_converged=bool(s.converged.all()),
                        cpu_s_per_step=cpu / len(s),
                        wall_s_per_step=wall / len(s),
                        n_t1=int(s.n_t1.sum()),
                        retri_per_step=float(s.n_retriangulations.mean()),
                    )  # fmt: skip
                )
                r = rows[-1]
                print(f"  p0={p0} {alg:5s} dt0={dt0:<5} iter {r['mean_iter']:7.1f} "
                      f"cpu {r['cpu_s_per_step'] * 1e3:7.2f} ms/step  T1 {r['n_t1']}")  # fmt: skip
    for p0 in p0s:
        st0 = sim.random_state(n, seed=0, p0=p0)
        runs = {}
        for pred in (False, True):
            t = _timer()
            runs[pred] = sim.shear(st0, sim.ShearConfig(
                p0=p0, gamma_max=n_steps * 2e-3, dgamma=2e-3, predictor=pred))
            cpu, wall = _since(t)
            s = runs[pred].steps.iloc[1:]
            rows.append(
                dict(
                    p0=p0,
                    algorithm="fire2 (default)",
                    dt0=sim.fire.DT0,
                    predictor=pred,
                    steps=len(s),
                    mean_iter=float(s.n_iter.mean()),
                    median_iter=float(s.n_iter.median()),
                    max_iter=int(s.n_iter.max()),
                    all_converged=bool(s.converged.all()),
                    cpu_s_per_step=cpu / len(s),
                    wall_s_per_step=wall / len(s),
                    n_t1=int(s.n_t1.sum()),
                    retri_per_step=float(s.n_retriangulations.mean()),
                )  # fmt: skip
            )
        d = np.abs(runs[True].steps.sigma_xy - runs[False].steps.sigma_xy).max()
        rows[-1]["max_abs_sigma_difference_vs_no_predictor"] = float(d)
        print(f"  p0={p0} predictor: iter {rows[-2]['mean_iter']:.1f} -> "
              f"{rows[-1]['mean_iter']:.1f}, max |d sigma| {d:.2e}")  # fmt: skip
    return rows


def bench_full(n, gamma, p0=3.7, dt0=None, algorithm="fire2"):
    from tissuestress.sim.fire import DT0

    st0 = sim.random_state(n, seed=0, p0=p0)
    kw = {"dt0": DT0 if dt0 is None else dt0}
    t = _timer()
    res = sim.shear(st0, sim.ShearConfig(p0=p0, gamma_max=gamma, dgamma=2e-3,
                                         fire=sim.FireOptions(algorithm=algorithm, **kw)))
    cpu, wall = _since(t)
    s = res.steps.iloc[1:]
    return dict(
        n=n, p0=p0, gamma_max=gamma, steps=len(s), algorithm=algorithm,
        dt0=kw["dt0"], cpu_s=cpu, wall_s=wall,
        mean_iter=float(s.n_iter.mean()), all_converged=bool(s.converged.all()),
        n_not_converged=int((~s.converged).sum()), n_t1=int(s.n_t1.sum()),
        mean_sigma_xy_gamma_ge_1=float(s.sigma_xy[s.gamma >= 1].mean()) if gamma > 1 else None,
        projected_gamma6_cpu_s=cpu / len(s) * 3000,
    )  # fmt: skip


def bench_grid(n, gamma, p0, f_tols=(1e-8, 1e-10, 1e-12, 1e-14), dgammas=(1e-2, 2e-3, 5e-4)):
    st0 = sim.random_state(n, seed=1, p0=p0, f_tol=1e-14)
    runs = {}
    for dg in dgammas:
        for ft in f_tols:
            t = _timer()
            res = sim.shear(st0, sim.ShearConfig(p0=p0, gamma_max=gamma, dgamma=dg,
                                             fire=sim.FireOptions(f_tol=ft)))
            cpu, wall = _since(t)
            runs[(ft, dg)] = (res, cpu, wall)
            s = res.steps
            print(f"  f_tol={ft:.0e} dgamma={dg:.0e}: cpu {cpu:7.1f} s, T1 {int(s.n_t1.sum())}, "
                  f"mean sigma {s.sigma_xy.mean():+.5f}")  # fmt: skip
    ref_res = runs[(min(f_tols), min(dgammas))][0]
    grid = np.round(np.arange(0, gamma + 1e-9, max(dgammas)), 10)

    def on_grid(res):
        g = np.round(res.steps.gamma.to_numpy(), 10)
        idx = np.searchsorted(g, grid)
        return res.steps.sigma_xy.to_numpy()[idx], res.steps.sigma_e_xy.to_numpy()[idx]

    ref_t, ref_e = on_grid(ref_res)

    def window_mean(res):
        # strain average (trapezoid), comparable between step sizes
        s = res.steps
        return float(np.trapezoid(s.sigma_xy, s.gamma) / (s.gamma.iloc[-1] - s.gamma.iloc[0]))

    ref_mean = window_mean(ref_res)
    ref_t1 = int(ref_res.steps.n_t1.sum())
    gmod = None
    try:
        from tissuestress.sim.modulus import shear_modulus as gmod
    except ImportError:
        pass
    g_ref = float(gmod(ref_res.final, p0)) if gmod else None
    rows = []
    for (ft, dg), (res, cpu, wall) in runs.items():
        st_, se_ = on_grid(res)
        g = float(gmod(res.final, p0)) if gmod else None
        rows.append(
            dict(
                f_tol=ft,
                dgamma=dg,
                cpu_s=cpu,
                wall_s=wall,
                mean_iter=float(res.steps.n_iter.iloc[1:].mean()),
                all_converged=bool(res.steps.converged.all()),
                mean_sigma=window_mean(res),
                err_mean_sigma=window_mean(res) - ref_mean,
                rms_sigma_on_grid=float(np.sqrt(np.mean((st_ - ref_t) ** 2))),
                rms_sigma_e_on_grid=float(np.sqrt(np.mean((se_ - ref_e) ** 2))),
                n_t1=int(res.steps.n_t1.sum()),
                t1_minus_ref=int(res.steps.n_t1.sum()) - ref_t1,
                G_final=g,
                G_final_minus_ref=(g - g_ref) if gmod else None,
            )  # fmt: skip
        )
    return dict(n=n, gamma_max=gamma, p0=p0, reference=f"f_tol={min(f_tols)}, "
                f"dgamma={min(dgammas)}", rows=rows)  # fmt: skip


def bench_reference_step(n, p0=3.7):
    import _scipy_reference as ref

    from tissuestress.sim.fire import DT0

    st = sim.shear(sim.random_state(n, seed=0, p0=p0), sim.ShearConfig(p0=p0, gamma_max=0.01)).final
    t = _timer()
    _, info_core = sim.minimize(st.sheared(2e-3), p0)
    core_cpu, core_wall = _since(t)
    t = _timer()
    _, g, info = ref.shear_step(st, p0, 2e-3, f_tol=1e-12, dt0=DT0)
    ref_cpu, ref_wall = _since(t)
    return dict(
        n=n, p0=p0, core_cpu_s=core_cpu, core_iter=info_core.n_iter, ref_cpu_s=ref_cpu,
        ref_wall_s=ref_wall, ref_iter=info["iterations"], ref_converged=info["converged"],
        step_speedup=ref_cpu / core_cpu,
    )  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    ap.add_argument(
        "--only",
        nargs="*",
        default=None,
        choices=["force", "noise", "fire", "full", "grid", "reference"],
    )
    ap.add_argument("--gamma-full", type=float, default=6.0)
    ap.add_argument("--grid-n", type=int, default=100)
    ap.add_argument("--grid-gamma", type=float, default=1.0)
    args = ap.parse_args(argv)
    parts = set(args.only or ["force", "noise", "fire", "full", "grid", "reference"])
    n = 100 if args.quick else 400
    out = {"versions": versions(), "quick": args.quick, "timer": "process_time (CPU s)"}
    import os

    out["load_average_start"] = os.getloadavg()
    if "force" in parts:
        print("force evaluation")
        out["force"] = r = bench_force(n, 5 if args.quick else 30)
        for k, v in r.items():
            print(f"  {k:36s} {v}")
    if "noise" in parts:
        print("round-off floor")
        out["noise"] = r = bench_noise(n)
        for k, v in r.items():
            print(f"  {k:36s} {v}")
    if "fire" in parts:
        print("FIRE per strain step (dgamma = 2e-3)")
        out["fire"] = bench_fire(n, 10 if args.quick else 50)
    if "full" in parts:
        gam = 0.2 if args.quick else args.gamma_full
        print(f"full run gamma 0 -> {gam}")
        out["full"] = r = bench_full(n, gam)
        for k, v in r.items():
            print(f"  {k:36s} {v}")
    if "grid" in parts:
        gn, gg = (36, 0.2) if args.quick else (args.grid_n, args.grid_gamma)
        print(f"speed against error, N = {gn}, gamma 0 -> {gg}")
        out["grid"] = r = bench_grid(gn, gg, 3.75)
        print(f"  {'f_tol':>7s} {'dgamma':>7s} {'cpu s':>8s} {'iter':>7s} {'d<sigma>':>10s} "
              f"{'rms dsig':>10s} {'T1':>5s} {'dT1':>5s} {'dG':>10s}")  # fmt: skip
        for row in r["rows"]:
            dg_ = row["G_final_minus_ref"]
            print(f"  {row['f_tol']:7.0e} {row['dgamma']:7.0e} {row['cpu_s']:8.1f} "
                  f"{row['mean_iter']:7.1f} {row['err_mean_sigma']:10.2e} "
                  f"{row['rms_sigma_on_grid']:10.2e} {row['n_t1']:5d} {row['t1_minus_ref']:5d} "
                  f"{dg_ if dg_ is None else format(dg_, '10.2e')}")  # fmt: skip
    if "reference" in parts:
        print("one strain step with the scipy reference")
        try:
            out["reference"] = r = bench_reference_step(n)
            for k, v in r.items():
                print(f"  {k:36s} {v}")
        except ImportError as exc:
            print(f"  skipped: {exc}")
    out["load_average_end"] = os.getloadavg()
    RESULTS.mkdir(parents=True, exist_ok=True)
    name = "sim_quick.json" if args.quick else "sim.json"
    if args.only:
        name = name.replace(".json", "_" + "_".join(sorted(parts)) + ".json")
    (RESULTS / name).write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(f"wrote {RESULTS / name}")


if __name__ == "__main__":
    main()
