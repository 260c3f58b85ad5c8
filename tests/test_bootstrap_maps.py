"""The weighted R-map maxima behind the frame bootstrap and jackknife of ``infer``."""

from __future__ import annotations

import numpy as np

from tissuestress.stress import inference


def _direct(C, F):
    """Argmax of correlation_map with NaN skipped, ties to the first grid point."""
    R = inference.correlation_map(C, F)
    if not np.isfinite(R).any():
        return -1, -1, np.nan
    flat = np.where(np.isfinite(R), R, -np.inf).ravel()
    k = int(np.argmax(flat))
    return k // R.shape[1], k % R.shape[1], flat[k]


def test_bootstrap_weights_are_the_map_of_the_repeated_frames():
    rng = np.random.default_rng(2)
    T = 17
    C = np.cumsum(rng.random((T, 9)), axis=0) / T
    F = rng.random((T, 6))
    C[:, 0] = 0.25  # a constant column: undefined everywhere in its row
    picks = rng.integers(0, T, size=(40, T))
    W = np.stack([np.bincount(p, minlength=T) / T for p in picks])
    il, iw, r = inference.weighted_map_maxima(C, F, W)
    for b, p in enumerate(picks):
        i, j, rr = _direct(C[p], F[p])
        assert (il[b], iw[b]) == (i, j)
        np.testing.assert_allclose(r[b], rr, atol=1e-12)


def test_jackknife_weights_leave_one_frame_out_and_undefined_maps():
    rng = np.random.default_rng(3)
    T = 9
    C = rng.random((T, 4))
    F = rng.random((T, 5))
    il, iw, r = inference.weighted_map_maxima(C, F, (1.0 - np.eye(T)) / (T - 1))
    for t in range(T):
        keep = np.arange(T) != t
        i, j, rr = _direct(C[keep], F[keep])
        assert (il[t], iw[t]) == (i, j)
        np.testing.assert_allclose(r[t], rr, atol=1e-12)
    # a resample of one frame drawn T times: every variance is zero, no maximum
    W = np.zeros((2, T))
    W[0, 3] = 1.0
    W[1, :] = 1.0 / T
    il, iw, r = inference.weighted_map_maxima(C, F, W)
    assert (il[0], iw[0]) == (-1, -1) and np.isnan(r[0])
    assert il[1] >= 0 and np.isfinite(r[1])


def test_ties_go_to_the_first_grid_point():
    T = 8
    t = np.arange(T, dtype=float)
    C = np.column_stack([t, t * 2.0, np.sin(t)])   # columns 0 and 1 tie (r = 1)
    F = np.column_stack([np.cos(t), t + 1.0, t * 3.0])
    il, iw, r = inference.weighted_map_maxima(C, F, np.full((1, T), 1.0 / T))
    assert (il[0], iw[0]) == (0, 1)
    np.testing.assert_allclose(r[0], 1.0)
