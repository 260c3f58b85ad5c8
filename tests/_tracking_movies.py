"""Synthetic movies for the tracking tests: Voronoi tessellations of seed points rendered by
nearest seed over a field of view (seeds outside the image make cells cut by the border)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

SHAPE = (120, 160)
D = 16.0  # lattice spacing, pixels (cells of ~220 px)


def lattice(shape=SHAPE, d=D, jitter=0.3, seed=0, margin=2):
    """Hexagonal lattice of seeds (row, col) covering the image plus a margin of rows/cols,
    jittered a little so that no pixel is equidistant from two seeds."""
    h = d * np.sqrt(3) / 2
    pts = []
    for i in range(-margin, int(shape[0] / h) + margin + 1):
        for j in range(-margin, int(shape[1] / d) + margin + 1):
            pts.append((i * h, j * d + (d / 2 if i % 2 else 0.0)))
    pts = np.array(pts, dtype=float)
    if jitter:
        pts += np.random.default_rng(seed).normal(0, jitter, pts.shape)
    return pts


def render(seeds, shape=SHAPE):
    """Labels 1..N (seed index + 1) by nearest seed; pixels centred at integer (row, col)."""
    rr, cc = np.mgrid[0 : shape[0], 0 : shape[1]]
    _, idx = cKDTree(seeds).query(np.column_stack([rr.ravel(), cc.ravel()]))
    return (idx + 1).reshape(shape).astype(np.int32)


def scramble(movie, seed=0):
    """Per-frame random relabelling. Returns (scrambled, truth) with truth[t][raw] = true id."""
    rng = np.random.default_rng(seed)
    out = np.zeros_like(movie)
    truth = []
    for t, f in enumerate(movie):
        ids = np.unique(f[f > 0])
        new = rng.permutation(np.arange(1, ids.size + 1)) + rng.integers(0, 50)
        lut = np.zeros(f.max() + 1, np.int64)
        lut[ids] = new
        out[t] = lut[f]
        inv = np.zeros(new.max() + 1, np.int64)
        inv[new] = ids
        truth.append(inv)
    return out, truth


def quartet(seeds, centre=(60.0, 80.0)):
    """Indices of the four seeds nearest to ``centre`` arranged as a T1 quartet: i, j on one
    lattice edge crossing ``centre``, k, l its two common neighbours."""
    tree = cKDTree(seeds)
    _, near = tree.query(centre, k=2)
    i, j = int(near[0]), int(near[1])
    mid = 0.5 * (seeds[i] + seeds[j])
    _, cand = tree.query(mid, k=4)
    k, l = [int(c) for c in cand if c not in (i, j)][:2]
    return i, j, k, l


def t1_movie(n_frames=9, flip_at=(3, 6), shape=SHAPE, base=None):
    """Seeds with one T1 driven smoothly: i, j pulled apart along their edge and k, l pushed
    together, linear in time between frames flip_at[0] and flip_at[1]. ``base``: the seeds
    to start from (default the lattice of ``shape``)."""
    base = lattice(shape) if base is None else base
    i, j, k, l = quartet(base)
    frames = []
    for t in range(n_frames):
        s = np.clip((t - flip_at[0]) / (flip_at[1] - flip_at[0]), 0, 1)
        p = base.copy()
        u = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
        v = (p[l] - p[k]) / np.linalg.norm(p[l] - p[k])
        p[i] -= 0.25 * D * s * u
        p[j] += 0.25 * D * s * u
        p[k] += 0.3 * D * s * v
        p[l] -= 0.3 * D * s * v
        frames.append(p)
    return frames, (i + 1, j + 1, k + 1, l + 1)


