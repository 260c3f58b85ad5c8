"""Run the bundled Voronoi vertex-model simulator under quasi-static Lees-Edwards shear.

A random tissue of N cells (seeded) is minimised with FIRE at gamma = 0 and sheared in steps of
DGAMMA up to GAMMA_MAX, minimising after every step. Written to OUTPUT (a folder, the run
format that sim.load_run reads): steps.parquet (one row per minimised state: gamma, energy,
the paper's tension stress sigma_xy, the energy stress sigma_e_xy, iterations, residual,
converged, T1 count, ...), t1.parquet (T1 events: cell pairs lost and gained, positions),
final.parquet (the last centres), params.json (parameters and versions), positions.parquet
(step, cell, x, y of every step) with --save-positions; with --render PX also movie.tif (a
labelled movie drawn by sim.render, PX pixels per cell, every K-th step with --render-every K)
and stress.csv (frame, gamma, sigma_xy, sigma_e_xy of every rendered frame), so that
`tissuestress infer OUTPUT/` reports R(sigma, C*) on the simulator's own movie.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import tifffile

from tissuestress import sim
from tissuestress.cli.fire_flags import add_fire_arguments, fire_options
from tissuestress.io import atomic_dir, atomic_path, write_table
from tissuestress.sim.rendering import pixel_size
from tissuestress.sim.shear import MAX_HOURS, MAX_STEPS, MAX_UNCONVERGED, ShearConfig

HELP = "quasi-static shear of a Voronoi tissue -> stress/strain table, T1 events"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``tissuestress simulate`` to its sub-parser."""
    parser.add_argument("--n-cells", type=int, default=400, help="number of cells N (400)")
    parser.add_argument("--p0", type=float, required=True, help="preferred shape index p0")
    parser.add_argument("--kappa-a", type=float, default=0.0, help="area stiffness (0)")
    parser.add_argument("--gamma-max", type=float, default=1.0, help="strain to apply (1)")
    parser.add_argument("--dgamma", type=float, default=2e-3, help="strain step (2e-3)")
    parser.add_argument("--seed", type=int, default=0, help="random initial state seed (0)")
    parser.add_argument("--pre-p0", type=float, default=None, metavar="P",
                        help="minimise the random centres at shape index P first (e.g. 3.0; "
                             "avoids stalls of the first minimisation on T1 cusps at large p0; "
                             "default: raw centres, the paper's protocol)")
    parser.add_argument("--dgamma-min", type=float, default=None, metavar="DG",
                        help="backtracking strain step: halve a step whose affine part would "
                             "flip an edge, down to DG (default: fixed steps)")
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
        "--save-positions", action="store_true",
        help="write positions.parquet (step, cell, x, y of every step)"
    )
    parser.add_argument(
        "--render",
        type=float,
        default=None,
        metavar="PX",
        help="write movie.tif, a labelled movie with PX pixels per cell, and its stress.csv",
    )
    parser.add_argument(
        "--render-every", type=int, default=1, metavar="K", help="render every K-th step (1)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--max-steps", type=int, default=None, metavar="N",
                        help="refuse plans of more strain steps than N (default 10^6)")
    parser.add_argument("--max-unconverged", type=int, default=MAX_UNCONVERGED, metavar="K",
                        help="stop (exit 1) after K minimisations in a row that do not "
                             f"converge ({MAX_UNCONVERGED}); 0: never stop")
    parser.add_argument("--max-memory-gb", type=float, default=None, metavar="GB",
                        help="refuse a run estimated to need more memory (default: this "
                             "machine's)")
    parser.add_argument("--max-hours", type=float, default=MAX_HOURS, metavar="H",
                        help=f"refuse a run estimated to take more CPU hours ({MAX_HOURS:g})")
    parser.add_argument("--force-run", action="store_true",
                        help="run even beyond --max-memory-gb / --max-hours or at p0 above "
                             "the range where the model relaxes")
    parser.add_argument("-o", "--output", required=True, metavar="OUTPUT",
                        help="output folder (written whole; an earlier run in it is "
                             "replaced only with --force)")  # fmt: skip
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier run in OUTPUT")
    add_fire_arguments(parser)


def _check_output(out, *, force: bool):
    """The output folder: new, empty, or an earlier simulate run (replaced with --force)."""

    if out.exists() and not out.is_dir():
        raise ValueError(f"-o {out}: is a file; -o names a folder")
    if out.resolve() == Path.cwd().resolve() or out.resolve() in Path.cwd().resolve().parents:
        raise ValueError(f"-o {out}: the current folder (or one holding it); name a new "
                         "folder for the run")
    if out.is_dir() and any(out.iterdir()):
        if not (out / "params.json").is_file():
            raise ValueError(f"-o {out}: the folder holds other files, not an earlier "
                             "simulate run; name a new or empty folder")
        if not force:
            raise ValueError(f"-o {out}: holds an earlier run; pass --force to replace it")
    return out


def shear_config(args: argparse.Namespace) -> ShearConfig:
    """The :class:`~tissuestress.sim.ShearConfig` of the flags; bad values raise ValueError in
    the command line's words."""
    if args.max_unconverged < 0:
        raise ValueError(f"--max-unconverged must be >= 0 (0: never stop), got "
                         f"{args.max_unconverged}")
    try:
        return ShearConfig(
            p0=args.p0, kappa_a=args.kappa_a, gamma_max=args.gamma_max, dgamma=args.dgamma,
            fire=fire_options(args), dgamma_min=args.dgamma_min,
            modulus_every=args.modulus_every, record_intra_t1=args.intra_t1,
            record_positions=args.save_positions or args.render is not None,
            max_steps=MAX_STEPS if args.max_steps is None else args.max_steps,
            max_unconverged=args.max_unconverged or None, max_memory_gb=args.max_memory_gb,
            max_hours=args.max_hours, force=args.force_run)
    except ValueError as exc:  # force=True is --force-run here (--force replaces OUTPUT)
        raise ValueError(str(exc).replace("force=True", "--force-run")) from None


def check_plan(args: argparse.Namespace, cfg: ShearConfig) -> dict:
    """Refuse, before anything runs, every option that can only fail later; returns the
    run's estimate (:meth:`ShearConfig.estimate`)."""
    if args.n_cells < 4:
        raise ValueError(f"--n-cells must be >= 4, got {args.n_cells}")
    try:
        est = cfg.check_resources(args.n_cells)
    except ValueError as exc:
        raise ValueError(str(exc).replace("force=True", "--force-run")) from None
    if args.render_every < 1:
        raise ValueError(f"--render-every must be >= 1, got {args.render_every}")
    if args.render is not None:
        box = sim.State(np.random.default_rng(0).uniform(0, 1, (args.n_cells, 2)))
        try:  # the same check the renderer makes after the run
            pixel_size(box, args.render)
        except ValueError as exc:
            raise ValueError(f"--render {args.render:g}: {exc}".replace(
                "px_per_cell", "PX")) from None
    return est


def write_run(res, out: Path, args: argparse.Namespace) -> None:
    """The run folder, written whole (an earlier run in it is replaced as a whole: no stale
    movie.tif or stress.csv of another run beside the new tables)."""
    with atomic_dir(out) as tmp_dir:
        res.save(tmp_dir, positions_every=1 if args.save_positions else None)
        if args.render is not None:
            every = args.render_every
            movie = sim.render_movie(res.states()[::every], args.render)
            with atomic_path(tmp_dir / "movie.tif") as tmp:
                tifffile.imwrite(tmp, movie, compression="zlib")
            # the ground truth of every rendered frame, read by `tissuestress infer OUTPUT/`
            truth = res.steps.iloc[::every][["gamma", "sigma_xy", "sigma_e_xy"]]
            truth.insert(0, "frame", np.arange(len(truth), dtype=np.int64))
            write_table(truth.reset_index(drop=True), tmp_dir / "stress.csv")


def run(args: argparse.Namespace) -> int:
    """Run ``tissuestress simulate`` with the parsed flags; returns the exit code (0 = success,
    1 = the run stopped because the tissue did not relax)."""
    out = _check_output(Path(args.output), force=args.force)
    cfg = shear_config(args)
    est = check_plan(args, cfg)
    print(f"tissuestress simulate: {args.n_cells} cells, {cfg.n_steps} steps: about "
          f"{est['memory_bytes'] / 1e6:.0f} MB and {est['seconds']:.3g} s of CPU",
          file=sys.stderr)
    fire = cfg.fire
    t0 = time.perf_counter()
    if args.pre_p0 is None:
        state = sim.random_state(args.n_cells, seed=args.seed)
    else:
        state = sim.random_state(args.n_cells, seed=args.seed, p0=args.pre_p0,
                                 kappa_a=args.kappa_a, fire=fire)
    state, info = sim.minimize(state, args.p0, args.kappa_a, fire=fire)
    if not info.converged:
        print(f"tissuestress simulate: warning: initial minimisation did not converge "
              f"(residual {info.residual:.2e} after {info.n_iter} iterations)", file=sys.stderr)  # fmt: skip
    res = sim.shear(state, cfg, progress=not args.no_progress)
    res.params.update(seed=args.seed, command="simulate", wall_seconds=time.perf_counter() - t0)
    write_run(res, out, args)
    steps = res.steps
    n_bad = int((~steps["converged"]).sum())
    print(f"{len(steps) - 1} steps to gamma = {steps['gamma'].iloc[-1]:.4g}: mean sigma_xy "
          f"{steps['sigma_xy'].mean():+.4g}, {int(steps['n_t1'].sum())} T1s, "
          f"{np.mean(steps['n_iter']):.0f} FIRE iterations per step, {n_bad} not converged; "
          f"wrote {out}/")  # fmt: skip
    stopped = res.params.get("stopped")
    if stopped:
        print(f"tissuestress simulate: error: {stopped.replace('f_tol =', '--f-tol')}; the "
              f"steps so far are in {out}/ (--max-unconverged {args.max_unconverged}; if the "
              "steps only need more iterations, raise --max-iter)", file=sys.stderr)
        return 1
    return 0
