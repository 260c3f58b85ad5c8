#!/usr/bin/env python3
"""Regenerate ``sample_data/``: a rendered quasi-static shear movie with its ground truth.

A seeded random Voronoi tissue (N cells, solid p0) is minimised and sheared quasi-statically
with the numba simulator (``tissuestress.sim.shear``); every ``--every``-th strain step is
rendered as a label frame (``tissuestress.sim.render``) and the exact stress, energy, T1
count and Born-Huang shear modulus of that state are written beside it. See
docs/sample_data.md for the files and their columns.

Usage (the defaults made the bundled files; about a minute on one core)::

    python scripts/make_sample_data.py                     # -> sample_data/
    python scripts/make_sample_data.py -o /tmp/big --n-cells 400 --gamma-max 3

``--engine reference`` runs the same protocol with the slow scipy reference implementation
of the test suite (``tests/_scipy_reference.py``) instead of the numba core.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
# the scipy reference implementation is test code (tests/_scipy_reference.py)
sys.path.insert(0, str(REPO / "tests"))


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", default=str(REPO / "sample_data"), help="output folder")
    p.add_argument("--n-cells", type=int, default=121)
    p.add_argument("--p0", type=float, default=3.75)
    p.add_argument("--kappa-a", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--gamma-max", type=float, default=1.5)
    p.add_argument("--dgamma", type=float, default=2e-3)
    p.add_argument("--every", type=int, default=10, help="render every k-th strain step")
    p.add_argument("--px", type=float, default=20, help="pixels per cell diameter sqrt(A0)")
    p.add_argument("--boundary-width", type=float, default=0, help="0-valued lines, pixels")
    p.add_argument("--jitter", type=float, default=0.0, help="boundary jitter, pixels")
    p.add_argument("--f-tol", type=float, default=1e-12)
    p.add_argument("--no-modulus", action="store_true", help="skip G per frame")
    p.add_argument("--engine", choices=("numba", "reference"), default="numba")
    return p.parse_args(argv)


def run_numba(a):
    from tissuestress import sim

    st = sim.random_state(a.n_cells, seed=a.seed)
    cfg = sim.ShearConfig(p0=a.p0, kappa_a=a.kappa_a, gamma_max=a.gamma_max, dgamma=a.dgamma,
                          fire=sim.FireOptions(f_tol=a.f_tol), record_positions=True)
    res = sim.shear(st, cfg, progress=sys.stderr.isatty())
    steps = res.steps.copy()
    box = (res.final.box.lx, res.final.box.ly)
    return steps, res.positions, box


def run_reference(a):
    import _scipy_reference as ref

    from tissuestress import sim

    n = a.n_cells
    box = (float(np.sqrt(n)),) * 2
    pos = np.array(sim.random_state(n, seed=a.seed).positions)  # the same random start
    # dt0 = 0.1: with smaller steps FIRE can stall at a cusp of the energy next to a close
    # pair of random centres (seen for N = 25, seed 0, dt0 = 0.02)
    mkw = dict(f_tol=a.f_tol, dt0=0.1, max_iter=50_000)
    pos, info = ref.minimize(pos, a.p0, a.kappa_a, box=box, gamma=0.0, **mkw)
    gamma, rows, traj = 0.0, [], []

    def pairs(p, g):
        el = ref.edge_list(p, box=box, gamma=g)
        return set(zip(el["cell_i"].tolist(), el["cell_j"].tolist(), strict=True))

    prev = pairs(pos, gamma)
    n_steps = int(round(a.gamma_max / a.dgamma))
    for k in range(n_steps + 1):
        if k:
            pos, gamma, info = ref.shear_step(
                pos, a.p0, a.dgamma, a.kappa_a, box=box, gamma=gamma, **mkw
            )
        cur = pairs(pos, gamma)
        ts = ref.tension_stress(pos, a.p0, a.kappa_a, box=box, gamma=gamma)
        se = ref.energy_stress(pos, a.p0, a.kappa_a, box=box, gamma=gamma)
        rows.append(dict(
            step=k, gamma=gamma, gamma_box=ref.tilt(gamma, box), energy=info["energy"],
            sigma_xy=ts[0, 1], sigma_e_xy=se[0, 1], sigma_xx=ts[0, 0], sigma_yy=ts[1, 1],
            n_iter=info["iterations"], residual=info["residual"], converged=info["converged"],
            n_t1=len(prev - cur), n_gained=len(cur - prev),
        ))  # fmt: skip
        traj.append(pos.copy())
        prev = cur
    return pd.DataFrame(rows), np.stack(traj), box


def main(argv=None) -> int:
    a = parse_args(argv)
    if a.every < 1:
        raise SystemExit("--every must be >= 1")
    import tifffile

    from tissuestress import io, sim

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    steps, traj, box = (run_numba if a.engine == "numba" else run_reference)(a)
    t_sim = time.perf_counter() - t0
    if not steps["converged"].all():
        bad = steps.loc[~steps["converged"], "step"].tolist()
        print(f"warning: {len(bad)} steps not converged (first: {bad[:5]})", file=sys.stderr)

    frame_steps = np.arange(0, len(steps), a.every)
    st_frames = []
    table = steps.iloc[frame_steps].reset_index(drop=True)
    # T1s (pairs lost) accumulated over the steps since the previous frame
    cum = steps["n_t1"].cumsum().to_numpy()
    table["n_t1_since_prev"] = np.diff(cum[frame_steps], prepend=0)
    table["n_t1_step"] = table.pop("n_t1")
    table.insert(0, "frame", np.arange(len(frame_steps)))

    for s in frame_steps:
        st_frames.append(sim.State(traj[s], box, float(steps["gamma"].iloc[s])))

    t1 = time.perf_counter()
    movie = sim.render_movie(
        st_frames, a.px, boundary_width=a.boundary_width, jitter=a.jitter, seed=a.seed
    )
    t_render = time.perf_counter() - t1

    g_col = np.full(len(frame_steps), np.nan)
    t2 = time.perf_counter()
    if not a.no_modulus:
        model = "core"
        if a.engine == "reference":
            import _scipy_reference as ref

            model = ref.ReferenceModel
        for k, s in enumerate(st_frames):
            g_col[k] = sim.shear_modulus(s, a.p0, a.kappa_a, model=model)
    table["G"] = g_col
    t_mod = time.perf_counter() - t2
    cols = [
        "frame", "step", "gamma", "gamma_box", "sigma_xy", "sigma_e_xy", "sigma_xx", "sigma_yy",
        "energy", "G", "n_t1_since_prev", "n_t1_step", "n_iter", "residual", "converged",
    ]  # fmt: skip
    table = table[cols]

    # ---- write
    if movie.max() > np.iinfo(np.uint16).max:
        raise SystemExit("more than 65535 cells: labels do not fit uint16")
    with io.atomic_path(out / "movie.tif") as tmp:
        tifffile.imwrite(tmp, movie.astype(np.uint16), compression="zlib",
                         metadata={"axes": "TYX"})
    io.write_table(table, out / "stress.csv")
    n = traj.shape[1]
    pos_df = pd.DataFrame({
        "frame": np.repeat(np.arange(len(frame_steps)), n),
        "cell": np.tile(np.arange(n), len(frame_steps)),
        "label": np.tile(np.arange(n), len(frame_steps)) + 1,
        "x": traj[frame_steps, :, 0].ravel(),
        "y": traj[frame_steps, :, 1].ravel(),
    })  # fmt: skip
    io.write_table(pos_df, out / "positions.csv")
    s_px = sim.pixel_size(st_frames[0], a.px)
    params = {
        "command": "python scripts/make_sample_data.py " + shlex.join(argv or sys.argv[1:]),
        "engine": a.engine,
        "n_cells": n,
        "box": list(box),
        "p0": a.p0,
        "kappa_a": a.kappa_a,
        "seed": a.seed,
        "gamma_max": a.gamma_max,
        "dgamma": a.dgamma,
        "f_tol": a.f_tol,
        "criterion": "max |F_i|",
        "every": a.every,
        "n_frames": int(movie.shape[0]),
        "px_per_cell": a.px,
        "pixel_size": s_px,
        "image_shape": list(movie.shape[1:]),
        "boundary_width": a.boundary_width,
        "jitter": a.jitter,
        "labels": "label = cell index + 1; 0 = boundary line (only if boundary_width > 0)",
        "pixel_to_model": "pixel (row r, col c) samples x = (c + 0.5) * pixel_size, "
        "y = (H - r - 0.5) * pixel_size (y up; image frame x = col, y = -row)",
        "initial_state": "uniform random centres (numpy default_rng(seed)) in the square box "
        "L = sqrt(N), minimised by FIRE at gamma = 0",
        "seconds": {"simulate": t_sim, "render": t_render, "modulus": t_mod},
        "versions": io.versions(),
        "reference_module": "tests/_scipy_reference.py",
    }
    io.write_json(params, out / "params.json")

    # ---- check what was written
    back = io.read_frames(out)
    assert back.shape == movie.shape and np.array_equal(back, movie), "read_frames mismatch"
    sizes = {p.name: p.stat().st_size for p in sorted(out.iterdir()) if p.is_file()}
    print(f"wrote {out}: {movie.shape[0]} frames of {movie.shape[1]}x{movie.shape[2]} px, "
          f"N = {n}, gamma 0 -> {table['gamma'].iloc[-1]:.3f}")
    for name, size in sizes.items():
        print(f"  {name:16s} {size / 1e6:7.3f} MB")
    print(f"  simulate {t_sim:.1f} s, render {t_render:.1f} s, modulus {t_mod:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
