"""Regenerate docs/validation.md: a scaled-down reproduction of the paper on this machine.

Runs (or resumes) the sweep into ../validation_run/sweep (outside the repository; raw runs are
never committed), then writes docs/validation.md, docs/validation_*.png and
benchmarks/results/validation.json. Any `tissuestress validate` option can be passed, e.g.

    python scripts/validation_report.py                      # the default machine-sized run
    python scripts/validation_report.py --report-only        # report on the finished runs
    python scripts/validation_report.py --n-cells 400 --seeds 0-83 --gamma-max 6 \\
        --scheduler tcp://HOST:8786 --run-dir /scratch/paper  # paper scale on a cluster
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    from tissuestress import cli

    argv = list(sys.argv[1:] if argv is None else argv)
    defaults = {
        "--run-dir": str(REPO.parent / "validation_run" / "sweep"),
        "--docs": str(REPO / "docs"),
        "--summary": str(REPO / "benchmarks" / "results" / "validation.json"),
    }
    extra = []
    for opt, val in defaults.items():
        if opt not in argv:
            extra += [opt, val]
    shown = " ".join(["python scripts/validation_report.py", *argv])
    if "--command" not in argv:
        extra += ["--command", shown]
    return cli.main(["validate", *argv, *extra])


if __name__ == "__main__":
    sys.exit(main())
