"""Tiny batch inputs and result comparisons for the batch tests (fast: edge tables, n_boot 0)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from tissuestress import cli

#: Options that keep a movie at a few tens of ms (no bootstrap, no figures).
FAST = ("--n-boot", "0", "--no-figures", "--quiet")


def tiny_table(seed: int = 0, T: int = 4, E: int = 30) -> pd.DataFrame:
    """An edge table (docs/data_model.md columns) whose short edges lean at 135° more often
    in some frames than in others (so that the inference has something to find)."""
    rng = np.random.default_rng(seed)
    p = np.linspace(0.1, 0.4, T)[rng.permutation(T)]
    parts = []
    for t in range(T):
        short = rng.random(E) < p[t]
        parts.append(pd.DataFrame({
            "frame": t, "cell_i": np.arange(E), "cell_j": np.arange(E) + 1,
            "x0": 0.0, "y0": 0.0, "x1": 0.0, "y1": 0.0,
            "length": np.where(short, rng.uniform(0.05, 0.5, E), rng.gamma(8, 0.15, E)),
            "angle": np.where(short, rng.normal(135, 8, E), rng.uniform(0, 180, E)) % 180,
            "interior": True}))
    return pd.concat(parts, ignore_index=True)


def write_tables(folder: Path, n: int, seed0: int = 0, **kw) -> list[str]:
    """``n`` tiny edge tables ``m00.parquet, m01.parquet, ...`` in ``folder``; their names."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for i in range(n):
        tiny_table(seed0 + i, **kw).to_parquet(folder / f"m{i:02d}.parquet")
        names.append(f"m{i:02d}")
    return names


def label_movie(T: int = 3, size: int = 48, n: int = 25, seed: int = 0, *,
                width: int | None = None, shear: float = 0.05) -> np.ndarray:
    """A (T, size, width) int32 Voronoi label movie of ``n`` random centres under simple shear
    (frame t moves each centre by ``shear * t`` times its height above the middle, px);
    ``width`` defaults to ``size``."""
    from scipy.spatial import cKDTree

    h, w = size, size if width is None else width
    rng = np.random.default_rng(seed)
    pts0 = rng.uniform(0, 1, (n, 2)) * [w, h]
    rr, cc = np.mgrid[0:h, 0:w]
    pix = np.column_stack([cc.ravel() + 0.5, rr.ravel() + 0.5])
    out = np.empty((T, h, w), np.int32)
    for t in range(T):
        pts = pts0.copy()
        pts[:, 0] += shear * t * (pts[:, 1] - h / 2)
        out[t] = (cKDTree(pts).query(pix)[1] + 1).reshape(h, w)
    return out


def infer(*args) -> int:
    """``tissuestress infer ARGS`` in this process (warnings silenced); the exit code."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cli.main(["infer", *map(str, args)])


def result_fingerprint(folder: Path) -> dict:
    """Everything a result folder holds, timings aside: JSON parsed (without ``timings``),
    tables as DataFrames, ``.npz`` arrays, other files as bytes."""
    folder = Path(folder)
    out: dict = {"files": sorted(p.name for p in folder.iterdir())}
    if "summary.json" not in out["files"]:
        raise AssertionError(f"{folder}: no summary.json (not a finished result)")
    for p in sorted(folder.iterdir()):
        if p.suffix == ".json":
            d = json.loads(p.read_text())
            d.pop("timings", None)
            out[p.name] = d
        elif p.suffix == ".parquet":
            out[p.name] = pd.read_parquet(p)
        elif p.suffix == ".npz":
            with np.load(p) as z:
                out[p.name] = {k: z[k] for k in z.files}
        else:
            out[p.name] = p.read_bytes()
    return out


def same_result(a: Path, b: Path) -> bool:
    """:func:`assert_same_result` as a yes/no."""
    try:
        assert_same_result(a, b)
    except AssertionError:
        return False
    return True


def assert_same_result(a: Path, b: Path) -> None:
    """Two result folders hold the same result (timings aside)."""
    fa, fb = result_fingerprint(a), result_fingerprint(b)
    assert fa["files"] == fb["files"], (a, fa["files"], fb["files"])
    for name in fa["files"]:
        x, y = fa[name], fb[name]
        if isinstance(x, pd.DataFrame):
            pd.testing.assert_frame_equal(x, y, obj=f"{a}/{name}")
        elif name.endswith(".npz"):
            assert x.keys() == y.keys(), (a, name)
            for k in x:
                np.testing.assert_array_equal(x[k], y[k], err_msg=f"{a}/{name}:{k}")
        else:
            assert x == y, (a, name)


def hidden_leftovers(folder: Path) -> list[str]:
    """Temporary files and folders of interrupted writers."""
    return [p.name for p in Path(folder).rglob("*")
            if p.name.endswith(".tmp") or ".partial-" in p.name or ".old-" in p.name]
