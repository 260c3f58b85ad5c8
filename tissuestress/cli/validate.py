"""Scaled-down reproduction of the paper's results -> docs/validation.md, figures, summary JSON.

Runs (or resumes) sweeps of quasi-static shear simulations into RUN_DIR (see `tissuestress
sweep`): the main grid (N, p0 x seeds) and optionally other N (`--compare-n-cells`, with their
own seeds, p0 and strain) for the finite-size table. Every number comes from
`tissuestress.sim.reproduction.validation_summary`, the page and its figures from
`tissuestress.report.validation`, every value of the paper from `tissuestress.theory.paper`.
The summary JSON holds all numbers and the data of every figure: `--from-json` remakes the
report and figures without the runs. This module only turns the flags into those calls.

Paper scale on a cluster (see the report for the estimated CPU hours):
  tissuestress validate --n-cells 400 --seeds 0-83 --gamma-max 6 --scheduler tcp://HOST:8786
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import matplotlib

from tissuestress import io
from tissuestress.report import validation
from tissuestress.sim import reproduction
from tissuestress.sim.sweep import parse_seeds, run_sweep

HELP = "reproduction of the paper's results (sweeps + report with figures)"

DEFAULT_P0 = [3.70, 3.75, 3.80, 3.85, 3.90, 3.95, 4.00]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``tissuestress validate`` to its sub-parser."""
    parser.add_argument("--run-dir", default="validation_run/sweep",
                        help="sweep folder (resumable; keep it outside the repository)")
    parser.add_argument("--docs", default="docs", help="folder for validation.md and figures")
    parser.add_argument("--summary", default="benchmarks/results/validation.json",
                        help="summary JSON to write (or read, with --from-json)")
    parser.add_argument("--from-json", action="store_true",
                        help="no runs, no analysis: remake the report and figures from --summary")
    parser.add_argument("--protocol", default="benchmarks/results/protocol.json",
                        help="results of scripts/protocol_study.py to include, if present")
    parser.add_argument("--p0", type=float, nargs="+", default=DEFAULT_P0)
    parser.add_argument("--seeds", nargs="+", default=["0-15"])
    parser.add_argument("--n-cells", type=int, default=64)
    parser.add_argument("--gamma-max", type=float, default=2.0)
    parser.add_argument("--dgamma", type=float, default=2e-3)
    parser.add_argument("--f-tol", type=float, default=1e-12)
    parser.add_argument("--modulus-every", type=int, default=20)
    parser.add_argument("--positions-every", type=int, default=1,
                        help="store centres every K steps (1: the moduli of every pre-yield "
                             "state and C* of every failure state can be computed)")
    parser.add_argument("--gamma-ss", type=float, default=1.0,
                        help="start of the steady-shear window (default 1)")
    parser.add_argument("--inference-p0-max", type=float, default=3.85,
                        help="pool R_sigma,C(l) over p0 up to this (default 3.85)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS")
    parser.add_argument("--serial", action="store_true")
    parser.add_argument("--report-only", action="store_true",
                        help="no new runs: report on the finished runs in RUN_DIR")
    parser.add_argument("--compare-n-cells", type=int, nargs="*", default=[],
                        help="also sweep these N for the finite-size table")
    parser.add_argument("--compare-seeds", nargs="+", default=["0-7"])
    parser.add_argument("--compare-p0", type=float, nargs="+", default=None,
                        help="p0 of the other N (default --p0)")
    parser.add_argument("--compare-gamma-max", type=float, default=None,
                        help="strain of the other N (default --gamma-max)")
    parser.add_argument("--compare-intra-t1", action="store_true",
                        help="record T1s inside minimisations for the other N (propagation)")
    parser.add_argument("--command", default=None,
                        help="command line to print in the report as the way to regenerate it")


def _grid(args, n_cells=None, seeds=None, p0=None, gamma_max=None, intra=False) -> dict:
    return {"p0": list(p0 or args.p0), "seed": parse_seeds(seeds or args.seeds),
            "n_cells": n_cells or args.n_cells, "gamma_max": gamma_max or args.gamma_max,
            "dgamma": args.dgamma, "f_tol": args.f_tol, "modulus_every": args.modulus_every,
            "positions_every": args.positions_every, "record_intra_t1": bool(intra)}


def _grids(args) -> tuple[dict, list[dict]]:
    """The main grid and those of the other N (``--compare-n-cells``)."""
    others = [_grid(args, n, args.compare_seeds, args.compare_p0, args.compare_gamma_max,
                    args.compare_intra_t1) for n in args.compare_n_cells if n != args.n_cells]
    return _grid(args), others


def analyse(args) -> dict:
    """Run/resume the sweeps and compute the summary (JSON-friendly)."""
    grid, others = _grids(args)
    if not args.report_only:
        for g in [grid, *others]:
            table = run_sweep(g, args.run_dir, backend="serial" if args.serial else "dask",
                              scheduler=args.scheduler, n_workers=args.workers, progress=True)
            n_err = int((table["status"] == "error").sum())
            if n_err:
                print(f"{n_err} runs failed (see error.json in {args.run_dir}); reporting the "
                      "rest", file=sys.stderr)
    pfile = Path(args.protocol)
    protocol = json.loads(pfile.read_text()) if pfile.is_file() else None
    return reproduction.validation_summary(args.run_dir, grid, others, gamma_ss=args.gamma_ss,
                                           inference_p0_max=args.inference_p0_max,
                                           protocol=protocol)


def run(args: argparse.Namespace) -> int:
    """Run ``tissuestress validate`` with the parsed flags; returns the exit code (0 = success)."""
    matplotlib.use("Agg")
    summary_path = Path(args.summary)
    if args.from_json:
        if not summary_path.is_file():
            raise ValueError(f"--from-json: {summary_path} does not exist (run without "
                             "--from-json first)")
        summary = json.loads(summary_path.read_text())
    else:
        summary = analyse(args)
        summary["command"] = args.command or "tissuestress validate " + " ".join(
            shlex.quote(a) for a in sys.argv[2:])
        summary["versions"] = io.versions()
        io.write_json(summary, summary_path)
    docs = Path(args.docs)
    validation.write(summary, docs, summary.get("command", "tissuestress validate"))
    print(f"wrote {docs / 'validation.md'}, figures and {summary_path}")
    return 0
