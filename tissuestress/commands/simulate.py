"""Run the bundled Voronoi vertex-model simulator under quasi-static Lees-Edwards shear.

A random tissue of N cells (seeded) is minimised with FIRE at gamma = 0 and sheared in steps of
DGAMMA up to GAMMA_MAX, minimising after every step. Written to OUTPUT (a folder):
steps.parquet (one row per minimised state: gamma, energy, the paper's tension stress
sigma_xy, the energy stress sigma_e_xy, iterations, residual, converged, T1 count, ...),
t1.parquet (T1 events: cell pairs lost and gained, positions), params.json (parameters and
versions), positions.npy (T, N, 2) with --save-positions or --render, and movie.tif (a labelled
movie drawn by sim.render, PX pixels per cell) with --render PX.
"""

from __future__ import annotations

import argparse

HELP = "quasi-static shear of a Voronoi tissue -> stress/strain table, T1 events"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n-cells", type=int, default=400, help="number of cells N (400)")
    parser.add_argument("--p0", type=float, required=True, help="preferred shape index p0")
    parser.add_argument("--kappa-a", type=float, default=0.0, help="area stiffness (0)")
    parser.add_argument("--gamma-max", type=float, default=1.0, help="strain to apply (1)")
    parser.add_argument("--dgamma", type=float, default=2e-3, help="strain step (2e-3)")
    parser.add_argument("--seed", type=int, default=0, help="random initial state seed (0)")
    parser.add_argument(
        "--f-tol",
        type=float,
        default=1e-12,
        help="FIRE stops when the residual force is below this (1e-12)",
    )
    parser.add_argument(
        "--criterion",
        choices=("max", "mean"),
        default="max",
        help="residual: max |F_i| (default) or mean |F_i| (paper's code)",
    )
    parser.add_argument(
        "--algorithm",
        choices=("fire2", "fire"),
        default="fire2",
        help="FIRE 2.0 (default) or FIRE (Bitzek 2006)",
    )
    parser.add_argument(
        "--max-iter", type=int, default=100_000, help="FIRE iteration cap per step (100000)"
    )
    parser.add_argument(
        "--modulus-every",
        type=int,
        default=None,
        metavar="K",
        help="Born-Huang shear modulus G every K steps",
    )
    parser.add_argument(
        "--intra-t1",
        action="store_true",
        help="also record T1s inside each minimisation (iteration index)",
    )
    parser.add_argument(
        "--save-positions", action="store_true", help="write positions.npy (T, N, 2)"
    )
    parser.add_argument(
        "--render",
        type=float,
        default=None,
        metavar="PX",
        help="write movie.tif, a labelled movie with PX pixels per cell",
    )
    parser.add_argument(
        "--render-every", type=int, default=1, metavar="K", help="render every K-th step (1)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-o", "--output", required=True, metavar="OUTPUT",
                        help="output folder")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import sys
    import time
    from pathlib import Path

    import numpy as np

    from .. import sim

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder")
    if args.n_cells < 4:
        raise ValueError(f"--n-cells must be >= 4, got {args.n_cells}")
    if args.render is not None and not args.render > 0:
        raise ValueError(f"--render PX must be positive, got {args.render}")
    if args.render_every < 1:
        raise ValueError(f"--render-every must be >= 1, got {args.render_every}")
    render = None
    if args.render is not None:
        try:
            from ..sim.render import render_movie as render
        except ImportError as exc:
            print(f"tissuestress simulate: --render skipped, sim.render is not available ({exc})",
                  file=sys.stderr)  # fmt: skip
    t0 = time.perf_counter()
    mkw = dict(
        f_tol=args.f_tol, max_iter=args.max_iter, criterion=args.criterion,
        algorithm=args.algorithm,
    )  # fmt: skip
    state = sim.random_state(args.n_cells, seed=args.seed)
    state, info = sim.minimize(state, args.p0, args.kappa_a, **mkw)
    if not info.converged:
        print(f"tissuestress simulate: warning: initial minimisation did not converge "
              f"(residual {info.residual:.2e} after {info.n_iter} iterations)", file=sys.stderr)  # fmt: skip
    res = sim.shear(
        state, args.p0, args.gamma_max, dgamma=args.dgamma, kappa_a=args.kappa_a,
        modulus_every=args.modulus_every, record_intra_t1=args.intra_t1,
        record_positions=args.save_positions or render is not None,
        progress=not args.no_progress, **mkw,
    )  # fmt: skip
    res.params.update(seed=args.seed, command="simulate", wall_seconds=time.perf_counter() - t0)
    res.save(out)
    if render is not None:
        import tifffile

        from ..io import atomic_path

        states = res.states()[:: args.render_every]
        movie = render(states, args.render)
        with atomic_path(out / "movie.tif") as tmp:
            tifffile.imwrite(tmp, movie, compression="zlib")
        if not args.save_positions:
            (out / "positions.npy").unlink(missing_ok=True)
    steps = res.steps
    n_bad = int((~steps["converged"]).sum())
    print(f"{len(steps) - 1} steps to gamma = {steps['gamma'].iloc[-1]:.4g}: mean sigma_xy "
          f"{steps['sigma_xy'].mean():+.4g}, {int(steps['n_t1'].sum())} T1s, "
          f"{np.mean(steps['n_iter']):.0f} FIRE iterations per step, {n_bad} not converged; "
          f"wrote {out}/")  # fmt: skip
    return 0
