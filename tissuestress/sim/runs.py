"""The on-disk format of one simulator run, written by ``simulate`` and by sweeps.

A run folder (:meth:`ShearResult.save <tissuestress.sim.ShearResult.save>`, read back by
:func:`load_run` as a :class:`~tissuestress.sim.ShearResult`)::

    steps.parquet      the per-step table (sim.shear STEP_COLUMNS)
    t1.parquet         the T1 events (T1_COLUMNS)
    final.parquet      cell, x, y: the centres of the last state (model units)
    positions.parquet  step, cell, x, y: centres of the recorded states (only if recorded)
    params.json        written last: {"format", "format_version", "params", "box",
                       "final_gamma", "versions", ...}

``params`` is :attr:`ShearResult.params` (the protocol: N, box, p0, kappa_a, strain, FIRE
options, ...); writers add their own top-level keys (a sweep: ``run_id``, ``run`` (its run
parameters) and ``results``), which :func:`load_run` returns in :attr:`ShearResult.meta`.
Tables, not ``.npy`` arrays, so that a run folder that also holds a rendered ``movie.tif`` is
read as that one movie (``tissuestress infer run/``). Every write is atomic
(:mod:`tissuestress.io`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress.io import read_table, versions, write_json, write_table
from tissuestress.sim.state import State

__all__ = ["ShearResult", "FORMAT", "FORMAT_VERSION", "save_run", "load_run"]

FORMAT = "tissuestress.sim.run"
FORMAT_VERSION = 1

_RESERVED = ("format", "format_version", "params", "box", "final_gamma", "versions")


def _positions_table(positions: np.ndarray, steps: np.ndarray) -> pd.DataFrame:
    s, n, _ = positions.shape
    return pd.DataFrame(
        {
            "step": np.repeat(np.asarray(steps, dtype=np.int64), n),
            "cell": np.tile(np.arange(n, dtype=np.int64), s),
            "x": positions[:, :, 0].ravel(),
            "y": positions[:, :, 1].ravel(),
        }
    )


@dataclass(frozen=True, eq=False)
class ShearResult:
    """Result of :func:`shear`.

    Attributes
    ----------
    steps : DataFrame
        One row per minimised state (step 0 = the initial state), columns ``STEP_COLUMNS``:
        step, gamma (accumulated), gamma_box, energy, sigma_xy (the paper's tension stress,
        eq. def:stress), sigma_e_xy (energy stress (1/A) d eps/d gamma), sigma_xx, sigma_yy
        (tension stress diagonal), n_iter, residual, converged, n_retriangulations, n_t1 (pairs
        lost since the previous step, the paper's S), n_gained, G (Born-Huang modulus, NaN when
        not computed).
    t1 : DataFrame
        T1 events, columns ``T1_COLUMNS``: step, iteration (-1 for between-step events; the
        FIRE iteration for intra-minimisation events), lost_i, lost_j, gained_i, gained_j, x, y.
    positions : (S, N, 2) float64 or None
        Centres of the recorded states (``record_positions=True``: every step).
    final : State
        The last state.
    params : dict
        The parameters of the run.
    position_steps : (S,) int64 or None
        The step of each recorded state in ``positions``.
    meta : dict
        What a run folder holds besides the parameters (:func:`~tissuestress.sim.load_run`:
        versions, a sweep's run_id and results, ...); empty for a fresh result.
    """

    steps: pd.DataFrame
    t1: pd.DataFrame
    positions: np.ndarray | None
    final: State
    params: dict = field(default_factory=dict)
    position_steps: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.positions is not None and self.position_steps is None:
            object.__setattr__(self, "position_steps", self.steps["step"].to_numpy(np.int64))

    def states(self) -> list[State]:
        """The recorded states (needs ``record_positions=True``)."""
        if self.positions is None:
            raise ValueError("positions were not recorded (use record_positions=True)")
        box = self.final.box
        gam = self.steps.set_index("step")["gamma"].loc[self.position_steps].to_numpy(float)
        return [State(p, box, g) for p, g in zip(self.positions, gam, strict=True)]

    def save(self, folder, *, positions_every: int | None = 1, extra: dict | None = None):
        """Write the run folder of :mod:`tissuestress.sim.runs` (read it with ``sim.load_run``).

        steps.parquet, t1.parquet, final.parquet, positions.parquet (every
        ``positions_every``-th recorded state, if positions were recorded) and params.json
        (last; ``extra`` adds top-level keys). Returns the folder.
        """
        return save_run(self, folder, positions_every=positions_every, extra=extra)


def save_run(result, folder, *, positions_every: int | None = 1, extra: dict | None = None):
    """Write a :class:`~tissuestress.sim.ShearResult` into ``folder`` (see module docstring).

    Parameters
    ----------
    result : ShearResult
    folder : path
        Created if needed; existing run files in it are replaced.
    positions_every : int or None
        Store every k-th recorded state's centres (1: all; None: none). Ignored when the
        result recorded no positions.
    extra : dict, optional
        More top-level keys of params.json (JSON-serialisable; not the reserved ones).

    Returns
    -------
    Path
        The folder.
    """

    extra = dict(extra or {})
    clash = sorted(set(extra) & set(_RESERVED))
    if clash:
        raise ValueError(f"extra keys {clash} are reserved in params.json")
    if positions_every is not None and int(positions_every) < 1:
        raise ValueError(f"positions_every must be >= 1 or None, got {positions_every}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_table(result.steps, folder / "steps.parquet")
    write_table(result.t1, folder / "t1.parquet")
    fin = result.final
    write_table(
        pd.DataFrame(
            {
                "cell": np.arange(fin.n, dtype=np.int64),
                "x": fin.positions[:, 0],
                "y": fin.positions[:, 1],
            }
        ),
        folder / "final.parquet",
    )
    pos_file = folder / "positions.parquet"
    if result.positions is not None and positions_every is not None:
        keep = np.arange(0, result.positions.shape[0], int(positions_every))
        write_table(
            _positions_table(result.positions[keep], result.position_steps[keep]), pos_file
        )
    else:
        pos_file.unlink(missing_ok=True)
    rec = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "params": result.params,
        "box": [fin.box.lx, fin.box.ly],
        "final_gamma": fin.gamma,
        "versions": versions(),
        **extra,
    }
    write_json(rec, folder / "params.json")
    return folder


def load_run(folder):
    """Read a run folder written by ``simulate``, a sweep or :meth:`ShearResult.save`.

    Parameters
    ----------
    folder : path

    Returns
    -------
    ShearResult
        ``steps``, ``t1``, ``final`` (the last state), ``params``, ``positions`` (S, N, 2)
        and ``position_steps`` (S,) when stored (else None), and ``meta``: the other keys of
        params.json (``versions``; a sweep's ``run_id``, ``run``, ``results``; ...).

    Raises
    ------
    FileNotFoundError
        No params.json (not a run folder, or the run did not finish).
    ValueError
        params.json is not of this format, or the files do not fit together.
    """

    folder = Path(folder)
    pj = folder / "params.json"
    if not pj.is_file():
        raise FileNotFoundError(f"{folder}: no params.json (not a run folder, or unfinished)")
    rec = json.loads(pj.read_text())
    if rec.get("format") != FORMAT:
        raise ValueError(f"{pj}: not a simulator run (format {rec.get('format')!r})")
    if rec.get("format_version", 0) > FORMAT_VERSION:
        raise ValueError(
            f"{pj}: run format version {rec['format_version']} is newer than this tissuestress "
            f"reads ({FORMAT_VERSION})"
        )
    box = tuple(float(v) for v in rec["box"])
    fin = read_table(folder / "final.parquet").sort_values("cell")
    final = State(fin[["x", "y"]].to_numpy(np.float64), box, float(rec["final_gamma"]))
    positions = position_steps = None
    pos_file = folder / "positions.parquet"
    if pos_file.is_file():
        tab = read_table(pos_file).sort_values(["step", "cell"], kind="stable")
        position_steps = np.unique(tab["step"].to_numpy(np.int64))
        if len(tab) != position_steps.size * final.n:
            raise ValueError(f"{pos_file}: expected {final.n} cells per recorded step")
        positions = tab[["x", "y"]].to_numpy(np.float64).reshape(-1, final.n, 2)
    meta = {k: v for k, v in rec.items() if k not in ("format", "format_version", "params",
                                                       "box", "final_gamma")}
    return ShearResult(
        steps=read_table(folder / "steps.parquet"),
        t1=read_table(folder / "t1.parquet"),
        positions=positions,
        final=final,
        params=rec.get("params", {}),
        position_steps=position_steps,
        meta=meta,
    )
