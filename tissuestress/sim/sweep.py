"""Ensembles of quasi-static shear runs over (p0, seed, N, ...), serial or on dask.distributed.

One *run* is: random centres (seeded) minimised at gamma = 0 (``random_state``), its
Born-Huang start-up modulus G0 (``shear_modulus``), then quasi-static shear to
``gamma_max`` (``sim_shear``). Every run is written, as soon as it finishes, into its own
folder ``outdir/<run_id>/``:

the run format of :mod:`tissuestress.sim.runs` (read one back with :func:`load_run
<tissuestress.sim.load_run>`, all with :func:`load_sweep`):

* ``steps.parquet`` -- the per-step table of :func:`tissuestress.sim.shear`;
* ``t1.parquet`` -- the T1 events;
* ``final.parquet`` -- the last centres;
* ``positions.parquet`` -- centres of every ``positions_every``-th step (only if asked);
* ``params.json`` -- written *last*: the run format's record plus ``run_id``, ``run`` (the
  run parameters below) and ``results``. Its presence with matching ``run`` marks the run as
  done, so an interrupted sweep resumes without recomputing;
* ``error.json`` -- instead of ``params.json`` when the run raised (the sweep goes on; the
  run is retried by the next ``run_sweep`` on the same folder).

``run_id`` is a deterministic function of the parameters (a readable prefix and a hash of
their canonical JSON). All writes are atomic (:mod:`tissuestress.io`).

dask.distributed is optional: it is imported only inside :func:`run_sweep` when
``backend="dask"``; ``backend="serial"`` needs nothing beyond the core package.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
import time
import traceback
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import io
from tissuestress.sim.fire import FireOptions, minimize
from tissuestress.sim.lattice import random_state
from tissuestress.sim.modulus import shear_modulus
from tissuestress.sim.shear import ShearConfig
from tissuestress.sim.shear import shear as sim_shear
from tissuestress.util import scheduler as dask_scheduler
from tissuestress.util.optional import optional_import
from tissuestress.util.progress import progress_bar

__all__ = [
    "DEFAULTS",
    "expand_grid",
    "normalise_params",
    "shear_config",
    "run_id",
    "run_one",
    "run_sweep",
    "load_sweep",
    "parse_seeds",
]

#: default parameters of one run; every key of a run's parameters must be one of these. The
#: FIRE settings are the fields of :class:`tissuestress.sim.FireOptions` with its defaults
#: (f_tol = 1e-12 on max |F_i|, paper 1e-14; max_iter, criterion, algorithm, dt0, ...).
DEFAULTS: dict = {
    "p0": None,  # required: preferred shape index
    "seed": 0,  # seed of the random initial centres
    "n_cells": 100,  # N (box side sqrt(N), A0 = 1)
    "gamma_max": 1.0,  # strain applied
    "dgamma": 2e-3,  # strain step (paper 2e-3)
    "kappa_a": 0.0,  # area stiffness (paper 0)
    "modulus_every": None,  # Born-Huang G every k steps (None: only G0)
    "positions_every": None,  # store centres every k steps (None: none)
    "record_intra_t1": False,  # T1s inside each minimisation (avalanche propagation)
    "dgamma_min": None,  # backtracking strain step (sim_shear dgamma_min); None: fixed steps
    "pre_p0": None,  # pre-relax the random centres at this p0 first (None: raw, the paper's)
    **FireOptions().to_dict(),  # FIRE settings of every minimisation
}

#: parameters added after runs were stored: left out of the run identity while at their
#: default None, so that the ids (and the resume) of existing runs do not change
_IDENTITY_OMIT_IF_NONE = ("dgamma_min", "pre_p0")


def identity(p: Mapping) -> dict:
    return {k: v for k, v in p.items() if not (k in _IDENTITY_OMIT_IF_NONE and v is None)}

_FLOAT_KEYS = ("p0", "gamma_max", "dgamma", "kappa_a")
_INT_KEYS = ("seed", "n_cells")
_OPT_INT_KEYS = ("modulus_every", "positions_every")
_OPT_FLOAT_KEYS = ("pre_p0", "dgamma_min")


def normalise_params(params: Mapping) -> dict:
    """Complete one run's parameters with :data:`DEFAULTS` and check them.

    Parameters
    ----------
    params : mapping
        Keys among :data:`DEFAULTS`; ``p0`` is required.

    Returns
    -------
    dict
        All keys of :data:`DEFAULTS`, with plain Python types (float, int, bool, None).

    Raises
    ------
    ValueError
        Unknown key, missing ``p0``, or a value of the wrong kind or range.
    """
    if not isinstance(params, Mapping):
        raise ValueError(f"run parameters must be a mapping, got {type(params).__name__}")
    unknown = sorted(set(params) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown run parameter(s) {unknown}; known: {sorted(DEFAULTS)}")
    p = dict(DEFAULTS)
    p.update(params)
    if p["p0"] is None:
        raise ValueError("every run needs a p0")
    out = {}
    for k in _FLOAT_KEYS:
        try:
            out[k] = float(p[k])
        except (TypeError, ValueError):
            raise ValueError(f"{k} must be a number, got {p[k]!r}") from None
        if not np.isfinite(out[k]):
            raise ValueError(f"{k} must be finite, got {p[k]!r}")
    for k in _INT_KEYS + _OPT_INT_KEYS:
        v = p[k]
        if v is None and k in _OPT_INT_KEYS:
            out[k] = None
            continue
        try:
            iv = int(v)
        except (TypeError, ValueError):
            raise ValueError(f"{k} must be an integer, got {v!r}") from None
        if iv != v:
            raise ValueError(f"{k} must be an integer, got {v!r}")
        out[k] = iv
    out["record_intra_t1"] = bool(p["record_intra_t1"])
    for k in _OPT_FLOAT_KEYS:
        try:
            out[k] = None if p[k] is None else float(p[k])
        except (TypeError, ValueError):
            raise ValueError(f"{k} must be a number, got {p[k]!r}") from None
    if out["dgamma_min"] is not None and not 0 < out["dgamma_min"] <= out["dgamma"]:
        raise ValueError(f"dgamma_min must be in (0, dgamma], got {p['dgamma_min']!r}")
    out.update(FireOptions(**{k: p[k] for k in FireOptions.fields()}).to_dict())
    if out["n_cells"] < 4:
        raise ValueError(f"n_cells must be >= 4, got {out['n_cells']}")
    for k in ("gamma_max", "dgamma"):
        if out[k] <= 0:
            raise ValueError(f"{k} must be positive, got {out[k]}")
    if out["kappa_a"] < 0:
        raise ValueError(f"kappa_a must be >= 0, got {out['kappa_a']}")
    if out["max_iter"] < 1:
        raise ValueError(f"max_iter must be >= 1, got {out['max_iter']}")
    for k in _OPT_INT_KEYS:
        if out[k] is not None and out[k] < 1:
            raise ValueError(f"{k} must be >= 1 or None, got {out[k]}")
    out = {k: out[k] for k in DEFAULTS}
    # the shear's own checks (p0 domain, strain plan, memory and time), before anything runs;
    # a sweep has no force=True, so its messages do not offer one
    try:
        shear_config(out, FireOptions(**{k: out[k] for k in FireOptions.fields()})
                     ).check_resources(out["n_cells"])
    except ValueError as exc:
        raise ValueError(re.sub(r"[,.]? (?:[Pp]ass |or )?force=True[^.;]*", "", str(exc))) \
            from None
    return out


def shear_config(p: dict, fire: FireOptions) -> ShearConfig:
    """The :class:`~tissuestress.sim.shear.ShearConfig` of a run's normalised parameters."""
    return ShearConfig(p0=p["p0"], kappa_a=p["kappa_a"], gamma_max=p["gamma_max"],
                       dgamma=p["dgamma"], fire=fire, modulus_every=p["modulus_every"],
                       record_intra_t1=p["record_intra_t1"],
                       record_positions=p["positions_every"] is not None,
                       dgamma_min=p["dgamma_min"])


def run_id(params: Mapping) -> str:
    """Deterministic folder name of a run: readable prefix + hash of the canonical parameters.

    Parameters
    ----------
    params : mapping
        Run parameters (completed with :data:`DEFAULTS` first).

    Returns
    -------
    str
        e.g. ``"N100_p3.8000_s0_3f2a9c1b7d"``; equal parameters give equal ids, any change in
        any parameter gives a different one.
    """
    p = identity(normalise_params(params))
    blob = json.dumps(p, sort_keys=True, separators=(",", ":"))
    h = hashlib.sha1(blob.encode()).hexdigest()[:10]
    return f"N{p['n_cells']}_p{p['p0']:.4f}_s{p['seed']}_{h}"


def expand_grid(grid) -> list[dict]:
    """Runs of a sweep from a grid (dict of lists: Cartesian product) or a list of dicts.

    Parameters
    ----------
    grid : mapping or iterable of mappings
        ``{"p0": [3.7, 3.8], "seed": range(4), "n_cells": 64}``: scalars are held fixed, lists
        are crossed. Or an explicit list of run-parameter dicts.

    Returns
    -------
    list of dict
        Normalised parameters, duplicates removed, in a deterministic order: seed-major (all
        p0 of seed 0 first), so a sweep cut short has every p0 at a few seeds.
    """
    if isinstance(grid, Mapping):
        keys = list(grid)
        values = []
        for k in keys:
            v = grid[k]
            if isinstance(v, str | bytes) or not isinstance(v, Iterable):
                v = [v]
            values.append(list(v))
        runs = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*values)]
    else:
        runs = list(grid)
    out, seen = [], set()
    for r in runs:
        p = normalise_params(r)
        rid = run_id(p)
        if rid not in seen:
            seen.add(rid)
            out.append(p)
    out.sort(key=lambda p: (p["seed"], p["n_cells"], p["p0"], p["gamma_max"], p["dgamma"]))
    return out


def parse_seeds(spec) -> list[int]:
    """Seeds from CLI text: ``"0-3"`` -> [0, 1, 2, 3], ``"0,5,7"``, ``"4"``, or a list of those."""
    if isinstance(spec, int | np.integer):
        return [int(spec)]
    if not isinstance(spec, str):
        return sorted({s for part in spec for s in parse_seeds(part)})
    seeds = []
    for part in spec.replace(" ", "").split(","):
        if not part:
            continue
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"bad seed specification {part!r} (use e.g. 0-3 or 0,2,5)") from None
    return sorted(set(seeds))


def _done(folder: Path, params: dict) -> bool:
    pj = folder / "params.json"
    if not pj.is_file():
        return False
    try:
        rec = json.loads(pj.read_text())
    except (OSError, json.JSONDecodeError):
        return False
    run = rec.get("run")
    return isinstance(run, dict) and identity(run) == identity(params)


def run_one(params: Mapping, outdir) -> dict:
    """Compute one run and write it into ``outdir/<run_id>/`` (see the module docstring).

    Exceptions inside the simulation are caught and written to ``error.json``; this function
    itself raises only for invalid parameters.

    Parameters
    ----------
    params : mapping
        Run parameters (:data:`DEFAULTS`).
    outdir : path
        Sweep folder.

    Returns
    -------
    dict
        ``run_id``, ``status`` ("done" or "error"), ``seconds``, ``error`` (message or None).
    """

    p = normalise_params(params)
    rid = run_id(p)
    folder = Path(outdir) / rid
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        fire = FireOptions(**{k: p[k] for k in FireOptions.fields()})
        if p["pre_p0"] is None:
            raw = random_state(p["n_cells"], seed=p["seed"])
        else:  # uniform centres minimised at pre_p0 first (avoids stalls on T1 cusps)
            raw = random_state(p["n_cells"], seed=p["seed"], p0=p["pre_p0"],
                                   kappa_a=p["kappa_a"], fire=fire)
        st, info0 = minimize(raw, p["p0"], p["kappa_a"], fire=fire)
        g0 = float(shear_modulus(st, p["p0"], kappa_a=p["kappa_a"]))
        res = sim_shear(st, shear_config(p, fire))
        res.params["seed"] = p["seed"]
        steps = res.steps
        seconds = time.perf_counter() - t0
        results = {
            "G0": g0,
            "init_converged": bool(info0.converged),
            "init_residual": float(info0.residual),
            "seconds": seconds,
            "n_steps": int(len(steps) - 1),
            "all_converged": bool(steps["converged"].all()),
            "n_not_converged": int((~steps["converged"].astype(bool)).sum()),
            "max_residual": float(steps["residual"].max()),
            "mean_iterations": float(steps["n_iter"].mean()),
            "n_t1": int(steps["n_t1"].sum()),
        }
        err = folder / "error.json"
        if err.exists():
            err.unlink()
        res.save(folder, positions_every=p["positions_every"],
                 extra={"run_id": rid, "run": p, "results": results})
        return {"run_id": rid, "status": "done", "seconds": seconds, "error": None}
    except Exception as exc:  # noqa: BLE001 - one failed run must not stop the sweep
        seconds = time.perf_counter() - t0
        io.write_json({"run_id": rid, "params": p, "error": f"{type(exc).__name__}: {exc}",
                       "traceback": traceback.format_exc(), "seconds": seconds},
                      folder / "error.json")
        return {"run_id": rid, "status": "error", "seconds": seconds,
                "error": f"{type(exc).__name__}: {exc}"}


def run_sweep(
    params_grid,
    outdir,
    *,
    backend: str = "dask",
    scheduler: str | None = None,
    n_workers: int | None = None,
    threads_per_worker: int = 1,
    progress: bool = True,
    resume: bool = True,
    scheduler_timeout: float = dask_scheduler.CONNECT_TIMEOUT,
) -> pd.DataFrame:
    """Run an ensemble of shear simulations, each stored as it finishes.

    Parameters
    ----------
    params_grid : mapping or list of mappings
        See :func:`expand_grid` (keys of :data:`DEFAULTS`: p0, seed, n_cells, gamma_max,
        dgamma, f_tol, modulus_every, positions_every, ...).
    outdir : path
        Sweep folder; one sub-folder per run.
    backend : {"dask", "serial"}
        ``"dask"``: dask.distributed, a ``LocalCluster`` of ``n_workers`` processes with
        ``threads_per_worker`` threads each, or the scheduler at ``scheduler``.
        ``"serial"``: in this process, one run after the other (no dask needed).
    scheduler : str, optional
        Address of a running dask scheduler (``"tcp://host:8786"``); implies the dask backend.
        The workers write the run folders themselves, so ``outdir`` must be on a filesystem
        they share with this process (and tissuestress installed on every worker).
    n_workers : int, optional
        LocalCluster size (default: the number of CPUs, at most the number of runs to do).
    threads_per_worker : int
    progress : bool
        tqdm progress bar over runs.
    resume : bool
        Skip runs whose ``params.json`` exists with the same parameters (default). With
        ``False`` every run is recomputed.
    scheduler_timeout : float
        Seconds to wait for the scheduler at ``scheduler`` to answer; then a ValueError names
        it (:func:`tissuestress.util.scheduler.connect`).

    Returns
    -------
    DataFrame
        One row per run: ``run_id``, ``status`` ("done", "skipped" or "error"), ``seconds``,
        ``error``, and the run's parameters.
    """
    if backend not in ("dask", "serial"):
        raise ValueError(f"backend must be 'dask' or 'serial', got {backend!r}")
    if scheduler is not None:
        backend = "dask"
        dask_scheduler.check_address(scheduler, "a sweep on dask")
        dask_scheduler.check_timeout(scheduler_timeout)
    runs = expand_grid(params_grid)
    if not runs:
        raise ValueError("the sweep has no runs")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    rows, todo = [], []
    for p in runs:
        rid = run_id(p)
        if resume and _done(outdir / rid, p):
            rows.append({"run_id": rid, "status": "skipped", "seconds": 0.0, "error": None})
        else:
            todo.append(p)

    bar = None
    if progress:
        bar = progress_bar(None, total=len(runs), initial=len(rows), desc="sweep", unit="run")

    def _tick(r):
        rows.append(r)
        if bar is not None:
            bar.update(1)
            n_err = sum(x["status"] == "error" for x in rows)
            bar.set_postfix(last=r["run_id"][:24], errors=n_err)

    try:
        if todo and backend == "serial":
            for p in todo:
                _tick(run_one(p, outdir))
        elif todo:
            _run_dask(todo, outdir, scheduler, n_workers, threads_per_worker, _tick,
                      scheduler_timeout)
    finally:
        if bar is not None:
            bar.close()
    by_id = {run_id(p): p for p in runs}
    table = pd.DataFrame(rows)
    params = pd.DataFrame([by_id[r] for r in table["run_id"]])
    out = pd.concat([table.reset_index(drop=True), params.reset_index(drop=True)], axis=1)
    order = {run_id(p): i for i, p in enumerate(runs)}
    return out.sort_values("run_id", key=lambda s: s.map(order)).reset_index(drop=True)


def _run_dask(todo, outdir, scheduler, n_workers, threads_per_worker, tick,
              scheduler_timeout=dask_scheduler.CONNECT_TIMEOUT):
    distributed = optional_import("dask.distributed", "the dask backend (or use backend='serial')")
    Client, LocalCluster, as_completed = (distributed.Client, distributed.LocalCluster,
                                          distributed.as_completed)

    cluster = None
    if scheduler is not None:
        # within a deadline, and not made the default (leave the caller's dask config)
        client = dask_scheduler.connect(scheduler, scheduler_timeout, "a sweep on dask")
    else:
        nw = int(n_workers) if n_workers else min(os.cpu_count() or 1, len(todo))
        if nw < 1:
            raise ValueError(f"n_workers must be >= 1, got {n_workers}")
        cluster = LocalCluster(n_workers=nw, threads_per_worker=int(threads_per_worker),
                               processes=True, dashboard_address=":0")
        client = Client(cluster, set_as_default=False)
    try:
        out = str(Path(outdir).resolve())
        futures = {client.submit(run_one, p, out, pure=False, key=f"run-{run_id(p)}"): p
                   for p in todo}
        for fut in as_completed(futures, loop=client.loop):
            p = futures[fut]
            try:
                r = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker died: record it, go on
                r = {"run_id": run_id(p), "status": "error", "seconds": np.nan,
                     "error": f"{type(exc).__name__}: {exc}"}

                io.write_json({"run_id": r["run_id"], "params": p, "error": r["error"]},
                              Path(outdir) / r["run_id"] / "error.json")
            tick(r)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def load_sweep(outdir, *, with_errors: bool = False):
    """Read every finished run of a sweep folder.

    Parameters
    ----------
    outdir : path
    with_errors : bool
        Also return the failed runs (third element: DataFrame of run_id, error).

    Returns
    -------
    runs : DataFrame
        One row per finished run: ``run_id``, the parameters of :data:`DEFAULTS`, and the
        results (``G0``, ``init_converged``, ``init_residual``, ``seconds``, ``n_steps``,
        ``all_converged``, ``n_not_converged``, ``max_residual``, ``mean_iterations``,
        ``n_t1``). One run with its states: ``load_run(outdir / run_id)``.
    steps : DataFrame
        All per-step tables concatenated, with columns ``run_id``, ``p0``, ``seed``,
        ``n_cells`` prepended.
    errors : DataFrame, only with ``with_errors``
    """
    outdir = Path(outdir)
    if not outdir.is_dir():
        raise FileNotFoundError(f"{outdir}: no such sweep folder")

    run_rows, step_parts, err_rows = [], [], []
    for folder in sorted(p for p in outdir.iterdir() if p.is_dir()):
        pj = folder / "params.json"
        if pj.is_file():
            rec = json.loads(pj.read_text())
            if "run" not in rec:
                continue  # a run folder, but not one of a sweep
            row = {"run_id": rec.get("run_id", folder.name), **rec["run"],
                   **rec.get("results", {})}
            run_rows.append(row)
            st = io.read_table(folder / "steps.parquet")
            st.insert(0, "n_cells", rec["run"]["n_cells"])
            st.insert(0, "seed", rec["run"]["seed"])
            st.insert(0, "p0", rec["run"]["p0"])
            st.insert(0, "run_id", row["run_id"])
            step_parts.append(st)
        elif (folder / "error.json").is_file():
            rec = json.loads((folder / "error.json").read_text())
            err_rows.append({"run_id": folder.name, "error": rec.get("error")})
    runs = pd.DataFrame(run_rows)
    steps = pd.concat(step_parts, ignore_index=True) if step_parts else pd.DataFrame()
    if with_errors:
        return runs, steps, pd.DataFrame(err_rows, columns=["run_id", "error"])
    return runs, steps
