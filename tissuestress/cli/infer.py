"""Infer tissue stress from segmented movies: C(l), F(ω), the R_{C,F} map, l*, ω* and C*(t).

PATHs are movie files, edge tables, folders of frames or folders of movies (below).
Every movie gets its own result folder OUTDIR/<name>/ with edges.parquet, frames.csv, maps.npz,
t1.parquet and divisions.parquet (cells followed from frame to frame; --no-tracking skips
it), summary.json and figures (r_map.png, c_star.png, c_of_l.png, polar_first.png,
polar_last.png, t1.png).
The folder is written whole into a hidden temporary folder and renamed into place, so it is
always the complete result of one run. summary.json records what made it (a fingerprint of the
input files, every option, the version): --resume skips exactly the movies finished with the
same inputs and options and redoes the others; without --resume or --force, existing result
folders are refused. A known stress next to a movie (stress.csv in a frames folder or in a
folder holding one movie, or <movie>.stress.csv / <movie>_stress.csv beside a movie file;
columns frame, sigma_xy and optionally sigma_e_xy and gamma) adds R_{σ,C*} and the stress-based
l* to the report. One bad movie is reported (OUTDIR/<name>/failed.json) and the others go on;
the exit code is 1 if any failed, 130 after Ctrl-C (finished movies are kept and listed).
OUTDIR/index.html, rebuilt after every run from the result folders in OUTDIR, is the batch
report for a browser: a row per movie (verdict, p, power, l*, ω*, R_max, a C*(t) sparkline, T1
rate, warnings; failed movies with their error) and a page per movie (OUTDIR/<name>.html) with
every figure, the frames table and the parameters.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tissuestress.cli.inputs import (
    READ_OPTIONS,
    add_input_arguments,
    add_option_arguments,
    find_movies,
    options_from_args,
    output_folder,
    words_of,
)
from tissuestress.io import write_json
from tissuestress.junctions import graph_kernels, tracking_kernels
from tissuestress.report.figures import difference_test_text
from tissuestress.report.html import INDEX, write_report
from tissuestress.stress import kernels as stress_kernels
from tissuestress.util import jit
from tissuestress.util.scheduler import CONNECT_TIMEOUT, check_address, check_timeout
from tissuestress.workflow import batch, stages
from tissuestress.workflow.options import Options

HELP = "infer l*, ω*, R_max and the stress proxy C*(t) from segmented movies (batch)"

#: The options with a flag of their own (after the reading flags): every one that has a flag.
INFER_OPTIONS = tuple(name for name, p in Options.params().items()
                      if p.cli and name not in READ_OPTIONS)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``tissuestress infer`` to its sub-parser."""

    add_input_arguments(parser)
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                        help="result folder (one sub-folder per movie: OUTDIR/<movie>/)")
    add_option_arguments(parser, INFER_OPTIONS)
    parser.add_argument("--jobs", type=int, default=1,
                        help="movies processed in parallel processes; one movie (or fewer "
                        "movies than jobs): its frames in parallel threads")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="farm the movies (and chunks of frames of long movies) to the "
                             "workers of a dask scheduler, e.g. tcp://host:8786; OUTDIR must "
                             "be on a filesystem the workers share")
    parser.add_argument("--scheduler-timeout", type=float, default=CONNECT_TIMEOUT,
                        metavar="SECONDS",
                        help="with --scheduler: give up when the scheduler has not answered "
                             f"within SECONDS ({CONNECT_TIMEOUT:g})")
    parser.add_argument("--chunk-frames", type=int, default=None, metavar="K",
                        help="with --scheduler: split movies longer than K frames into "
                             "chunks of K frames (default 16)")
    parser.add_argument("--resume", action="store_true",
                        help="skip movies finished with the same inputs and options; redo "
                             "the others")
    parser.add_argument("--force", action="store_true",
                        help="overwrite existing result folders")


# ----------------------------------------------------------------------------- printing

#: Warnings printed per movie (all are in summary.json).
MAX_WARNINGS_SHOWN = 6


def _fmt(x, spec=".2f"):
    return "—" if x is None else format(x, spec)


def _interval(iv, spec=".2f"):
    if not iv or iv[0] is None:
        return ""
    return f" [{format(iv[0], spec)}, {format(iv[1], spec)}]"


def _with_interval(key, spec=".2f"):
    return lambda s: _fmt(s.get(key), spec) + _interval(s.get(f"{key}_interval"), spec)


#: Columns of the summary table after the movie name: (header, width, align, cell), with
#: ``align`` "<" or ">" and ``cell(summary) -> str``. Add a column by appending here.
COLUMNS = [
    ("frames", 6, ">", lambda s: str(s["n_frames_used"])),
    ("edges/fr", 8, ">", lambda s: f"{s['mean_edges_per_frame']:.0f}"),
    ("l*", 18, "<", _with_interval("l_star")),
    ("ω* (deg)", 18, "<", _with_interval("omega_star", ".0f")),
    ("R_max", 18, "<", _with_interval("r_max")),
    ("p", 6, ">", lambda s: _fmt(s.get("p_value"), ".3f")),
]


def _test_p(test) -> str:
    """`` (first differences: R = 0.45, p = 0.001)`` of a trend-robust pair test in
    summary.json ("" when absent): the correlation the test is about, and its p."""
    if not test:
        return ""
    if test.get("p_value") is None:
        return " (too short to test)"
    return f" ({difference_test_text(test)})"


def _stress_lines(s) -> list[str]:
    return [f"{name}: R(σ,C*) = {_fmt(st['r_sigma_c_star'])}"
            f"{_test_p(st.get('r_sigma_c_star_test'))}; stress-based l* = "
            f"{_fmt(st['l_star'])} (R = {_fmt(st['r_c_max'])}), ω* = "
            f"{_fmt(st['omega_star'], '.0f')} (R = {_fmt(st['r_f_max'])})"
            for name, st in s.get("stress", {}).items()]


def _pair_text(test) -> str:
    """``0.64 [0.53, 0.74] (first differences: R = 0.47, p = 0.002)`` of a pair test in
    summary.json."""
    if not test or test.get("r") is None:
        return "— (too few frames, or a constant series)"
    return f"{_fmt(test['r'])}{_interval(test.get('interval'))}{_test_p(test)}"


def _forces_lines(s) -> list[str]:
    """With ``--forces``: frames inferred, median mu and residual, R(σ_FI,xy, C*) and
    R(σ_FI,xy, σ) of each known stress."""
    f = s.get("forces")
    if not f:
        return []
    line = (f"forces: {f['frames_inferred']} frame(s) inferred, median mu = "
            f"{_fmt(f.get('median_mu'), '.3g')}, median residual = "
            f"{_fmt(f.get('median_residual'), '.2g')}; R(σ_FI,xy, C*) = "
            f"{_pair_text(f.get('r_sigma_fi_xy_c_star'))}")
    known = [f"R(σ_FI,xy, {k[len('r_sigma_fi_xy_'):]}) = {_pair_text(v)}"
             for k, v in f.items() if k.startswith("r_sigma_fi_xy_") and k != "r_sigma_fi_xy_c_star"]
    return [line] + [f"forces: {k}" for k in known]


def _warning_lines(s) -> list[str]:
    w = s.get("warnings") or []
    lines = [f"warning: {x[:160]}" for x in w[:MAX_WARNINGS_SHOWN]]
    if len(w) > MAX_WARNINGS_SHOWN:
        lines.append(f"(+{len(w) - MAX_WARNINGS_SHOWN} more warning(s) in summary.json)")
    return lines


def _read_note_lines(s) -> list[str]:
    notes = (s.get("read") or {}).get("notes") or []
    return [f"read: {n}" for n in notes]


#: Lines printed under a movie's row, indented: functions summary -> list of str.
DETAIL_LINES = [_stress_lines, _forces_lines, _read_note_lines, _warning_lines]

#: Widest movie-name column; longer names get a line of their own above their numbers.
NAME_WIDTH_MAX = 32


def print_summary(results, failed, skipped, outdir, elapsed, stream=None, *,
                  report=None, words=None) -> None:
    """One screen: a line per movie (full names), stress checks, warning counts, failures.

    Parameters
    ----------
    results, failed, skipped
        As in :class:`tissuestress.workflow.batch.BatchReport`.
    outdir : path
    elapsed : float
        Seconds.
    stream : file, optional
        Default ``sys.stdout``.
    report : tissuestress.workflow.batch.BatchReport, optional
        Adds what was redone and why, and, after Ctrl-C, what was not run.
    words : callable, optional
        Rewrites library messages in the command line's words (:func:`tissuestress.cli.cli_words`).
    """
    words = words or (lambda m: m)
    stream = sys.stdout if stream is None else stream
    p = lambda line: print(line.rstrip(), file=stream)  # noqa: E731
    redone = report.redone if report is not None else []
    head = (f"\ntissuestress infer: {len(results)} done, {len(skipped)} skipped (--resume), "
            f"{len(failed)} failed")
    if report is not None and report.interrupted:
        head += f", {len(report.not_run)} not run (interrupted)"
    p(f"{head}, {elapsed:.1f} s -> {outdir}")
    if results:
        width = max(5, min(NAME_WIDTH_MAX, max(len(s["name"]) for s in results)))
        pad = " " * width
        p(f"{'movie':<{width}} " + " ".join(f"{h:{a}{w}}" for h, w, a, _ in COLUMNS))
        for s in results:
            cells = " ".join(f"{cell(s):{a}{w}}" for _, w, a, cell in COLUMNS)
            if len(s["name"]) > width:
                p(s["name"])
                p(f"{pad} {cells}")
            else:
                p(f"{s['name']:<{width}} {cells}")
            for detail in DETAIL_LINES:
                for line in detail(s):
                    p(f"{pad}   {line}")
        p("verdict (α = 0.05; p from surrogates that keep each series' autocorrelation, "
          "docs/inference.md):")
        for s in results:
            p(f"  {s['name']}: {s.get('verdict') or 'not tested'}")
    singles = [s["name"] for s in results if s["n_frames"] == 1]
    if len(singles) >= 3:
        p(f"note: {len(singles)} movies have a single frame ({', '.join(singles[:4])}…); if "
          "they are the frames of one movie, pass them with --one-movie or put them in a "
          "folder of their own")
    for spec, why in redone:
        p(f"redone {spec.name}: {why}")
    for spec, err in failed:
        p(f"FAILED {spec.name}: {words(err)}")
    if report is not None and report.interrupted and report.not_run:
        names = [s.name for s in report.not_run]
        p(f"interrupted: not run: {', '.join(names[:10])}{' …' if len(names) > 10 else ''}; "
          "run again with --resume to finish")


# ----------------------------------------------------------------------------- entry point


#: The tracking kernels a run calls after its junction graphs, with the signatures it calls
#: them with (:data:`tissuestress.junctions.tracking_kernels.FOLLOW_KERNELS`): on a first run
#: they compile in the background process while this one compiles the rest.
TRACKING_KERNELS = tracking_kernels.FOLLOW_KERNELS


#: The junction-graph kernels of a label movie, split between the two cores on a first run:
#: this process compiles the larger one while the background process compiles the other.
GRAPH_KERNELS_HERE = ((graph_kernels.trace_paths,
                       "(int32[:, ::1], int64[::1], int64[::1], boolean, int64)"),)
GRAPH_KERNELS_THERE = ((graph_kernels.find_corners, "(int32[:, ::1],)"),)


def later_kernels(opts: Options, *, movies: bool = True) -> tuple[list, list]:
    """The kernels that a run with these options calls after the graphs, split between the
    two cores of a first run: ``(there, here)``, (kernel, signature) pairs. Without
    ``movies`` (edge tables only: nothing to track) no tracking kernel.

    ``there``, for the background process in the order they are needed: the kernels that
    follow the cells (:data:`TRACKING_KERNELS`; :func:`tissuestress.junctions.tracking.track`
    waits for them), then two small T1 kernels (the T1 search waits for them). ``here``, for
    this process before the graphs: the bootstrap kernel (the background one is busy until
    about when the inference needs it). The other T1 kernels compile in this process after
    the graphs (:func:`tissuestress.workflow.stages.start_tracking`) while the cells are
    followed in a forked one (otherwise when called). The kernels of
    large frames and movies only (``tracking_kernels.LARGE_FRAME_KERNELS`` and
    ``EVENT_KERNELS``, above ``tracking.KERNEL_MIN_CELLS`` cells and
    ``tracking.KERNEL_MIN_ROWS`` junctions) compile when called."""
    tracked = bool(opts.track and movies)
    there = list(TRACKING_KERNELS) if tracked else []
    here = []
    if int(opts.n_boot):  # in the background when it follows no cells
        (here if tracked else there).append(
            (stress_kernels.boot_cstar_kernel, stress_kernels.BOOT_CSTAR_SIGNATURE))
    if tracked:  # two small T1 kernels, to end with this process; the T1 search waits
        there += [(d, sig) for d, sig in stages.T1_KERNELS if d in _T1_THERE]
    return there, here


#: The T1 kernels of :data:`tissuestress.workflow.stages.T1_KERNELS` that the background
#: process compiles after the cells' kernels (so that both processes end about together).
_T1_THERE = (tracking_kernels.was_settled, tracking_kernels.gain_runs)


def precompile(opts: Options, specs):
    """A first run's kernels on two cores (:func:`tissuestress.util.jit.compile_split`): the
    junction-graph kernels split between this process and a background one (when some input
    is a movie; with ``--forces`` the background also compiles the LDL^T kernels of the force
    inference, which runs with the graphs), then the kernels called later
    (:func:`later_kernels`); returns the background process (or None)."""
    movies = any(getattr(s, "kind", None) != "table" for s in specs)
    there, here = later_kernels(opts, movies=movies)
    if movies:  # force inference runs frame by frame with the graphs: its kernels first
        first = [*GRAPH_KERNELS_THERE, *(stress_kernels.LDL_KERNELS if opts.forces else ())]
        return jit.compile_split([*GRAPH_KERNELS_HERE, *here], [*first, *there],
                                 wait_for=first)
    return jit.precompile_in_background(there)  # edge tables: later_kernels puts all there


def run(args: argparse.Namespace) -> int:
    """Run ``tissuestress infer`` with the parsed flags; returns the exit code (0 = success)."""

    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.chunk_frames is not None and args.chunk_frames < 1:
        raise ValueError(f"--chunk-frames must be >= 1, got {args.chunk_frames}")
    if args.scheduler is not None:  # before the inputs are listed
        check_address(args.scheduler)
        check_timeout(args.scheduler_timeout)
    if args.resume and args.force:
        raise ValueError("--resume and --force exclude each other (--force redoes every movie)")
    opts = options_from_args(args)
    outdir = output_folder(args.output)
    inputs: list[dict] = []
    specs = find_movies(args, outdir, inputs=inputs)
    if args.force:
        n = sum(Path(s.outdir).exists() for s in specs)
        if n:
            print(f"note: --force: {n} existing result folder(s) in {outdir} will be replaced",
                  file=sys.stderr)
    quiet = args.quiet
    serial = args.jobs == 1 and args.scheduler is None
    compiling = precompile(opts, specs) if serial else None  # a first run: on both cores

    def on_done(spec, summary, err):
        if not quiet and not serial:
            print(f"{'FAILED' if err else 'done'} {spec.name}", file=sys.stderr)

    t0 = time.perf_counter()
    report = batch.run_batch(
        specs, opts, jobs=args.jobs, resume=args.resume, force=args.force,
        progress=not quiet, on_done=on_done, scheduler=args.scheduler,
        scheduler_timeout=args.scheduler_timeout,
        chunk_frames=args.chunk_frames)
    if outdir.is_dir():  # what became of every input, beside the results
        write_json({"inputs": batch.inputs_report(inputs, report)}, outdir / "inputs.json")
    print_summary(report.results, report.failed, report.skipped, outdir,
                  time.perf_counter() - t0, report=report, words=words_of(args))
    try:
        page = write_report(outdir)
        if not quiet:
            print(f"report: {page} (open it in a browser)")
    except OSError as exc:  # the results are written; a report that cannot be is not fatal
        print(f"warning: could not write {Path(outdir) / INDEX}: {exc}", file=sys.stderr)
    if compiling is not None:
        compiling.poll()  # reaped if done (its CPU time then counts in this process's children)
    if report.interrupted:
        return 130
    return 1 if report.failed else 0
