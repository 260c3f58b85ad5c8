"""Run an ensemble of quasi-static shear simulations over p0 x seeds (x N).

Every run (random centres minimised at gamma = 0, its start-up modulus G0, then shear to
GAMMA_MAX) is written as it finishes into OUTDIR/<run_id>/ (the run format of simulate, read
by sim.load_run: steps.parquet, t1.parquet, final.parquet, optional positions.parquet,
params.json); run again on the same OUTDIR to resume: finished runs
are skipped, failed ones (error.json) retried. Runs go to a dask LocalCluster of --workers
processes (one thread each) by default, to a running dask scheduler with --scheduler, or run
one after the other in this process with --serial.

Example: tissuestress sweep --p0 3.7 3.8 3.9 --seeds 0-3 --n-cells 100 --gamma-max 2 -o sweep/
"""

from __future__ import annotations

import argparse

from tissuestress.cli.fire_flags import add_fire_arguments, fire_options
from tissuestress.sim.sweep import parse_seeds, run_sweep
from tissuestress.util.scheduler import CONNECT_TIMEOUT

HELP = "ensemble of shear runs over p0 x seeds (dask or serial), resumable"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``tissuestress sweep`` to its sub-parser."""
    parser.add_argument("--p0", type=float, nargs="+", required=True, help="shape indices")
    parser.add_argument("--seeds", nargs="+", default=["0"],
                        help="seeds: ranges and lists, e.g. 0-3 or 0,4,7 (default 0)")
    parser.add_argument("--n-cells", type=int, nargs="+", default=[100], help="N (default 100)")
    parser.add_argument("--gamma-max", type=float, default=1.0, help="strain (default 1)")
    parser.add_argument("--dgamma", type=float, default=2e-3, help="strain step (default 2e-3)")
    parser.add_argument("--modulus-every", type=int, default=None, metavar="K",
                        help="Born-Huang G every K steps (default: only G0)")
    parser.add_argument("--positions-every", type=int, default=None, metavar="K",
                        help="store the centres every K steps")
    parser.add_argument("--dgamma-min", type=float, default=None, metavar="DG",
                        help="backtracking strain step: halve a step whose affine part would "
                             "flip an edge, down to DG (default: fixed steps, the paper's)")
    parser.add_argument("--pre-p0", type=float, default=None, metavar="P",
                        help="minimise the random centres at shape index P first, then at "
                             "p0 (e.g. 3.0; avoids the ~1-3 %% of starts that stall on a T1 "
                             "cusp at p0 >= 3.95; default: raw centres, the paper's protocol)")
    parser.add_argument("--intra-t1", action="store_true",
                        help="record T1s inside each minimisation (avalanche propagation)")
    parser.add_argument("-o", "--outdir", required=True, help="sweep folder")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="dask scheduler address, e.g. tcp://host:8786")
    parser.add_argument("--scheduler-timeout", type=float, default=CONNECT_TIMEOUT,
                        metavar="SECONDS",
                        help="give up when the scheduler has not answered within SECONDS "
                             f"({CONNECT_TIMEOUT:g})")
    parser.add_argument("--workers", type=int, default=None,
                        help="LocalCluster processes (default: CPU count)")
    parser.add_argument("--serial", action="store_true", help="no dask: run in this process")
    parser.add_argument("--no-resume", action="store_true", help="recompute finished runs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_fire_arguments(parser)


def grid_from_args(args: argparse.Namespace) -> dict:
    """The parameter grid of :func:`tissuestress.sim.sweep.run_sweep` from parsed arguments."""

    return {
        "p0": list(args.p0),
        "seed": parse_seeds(args.seeds),
        "n_cells": list(args.n_cells),
        "gamma_max": args.gamma_max,
        "dgamma": args.dgamma,
        "modulus_every": args.modulus_every,
        "positions_every": args.positions_every,
        "record_intra_t1": bool(args.intra_t1),
        "dgamma_min": args.dgamma_min,
        "pre_p0": args.pre_p0,
        **fire_options(args).to_dict(),
    }


def run(args: argparse.Namespace) -> int:
    """Run ``tissuestress sweep`` with the parsed flags; returns the exit code (0 = success)."""

    table = run_sweep(
        grid_from_args(args),
        args.outdir,
        backend="serial" if args.serial else "dask",
        scheduler=args.scheduler,
        n_workers=args.workers,
        progress=not args.no_progress,
        resume=not args.no_resume,
        scheduler_timeout=args.scheduler_timeout,
    )
    counts = table["status"].value_counts().to_dict()
    print(f"{len(table)} runs in {args.outdir}: "
          + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    failed = table[table["status"] == "error"]
    for _, r in failed.iterrows():
        print(f"  failed {r['run_id']}: {r['error']}")
    return 1 if len(failed) else 0
