"""numba kernels of :mod:`tissuestress.stress` (numpy and numba only, so that a second
process can compile them without importing the package: :mod:`tissuestress.util.jit`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["boot_cstar_kernel", "BOOT_CSTAR_SIGNATURE"]

#: The one signature :func:`tissuestress.stress.inference.bootstrap_c_star` calls
#: :func:`boot_cstar_kernel` with.
BOOT_CSTAR_SIGNATURE = "(float64[::1], int64[::1], float64, int64, int64)"


@njit(cache=True, nogil=True, inline="always")
def _splitmix64(state):
    state = state + np.uint64(0x9E3779B97F4A7C15)
    z = state
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return state, z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def boot_cstar_kernel(lengths, offsets, l_star, n_boot, seed):
    """C(l*) of ``n_boot`` within-frame resamples of the edges of every frame (numba kernel of
    :func:`tissuestress.stress.inference.bootstrap_c_star`, which validates its arguments).

    lengths : (E,) float64, grouped by frame (any order within a frame)
    offsets : (T + 1,) int64, frame t is lengths[offsets[t]:offsets[t + 1]]
    Returns (T, n_boot) float64. Each frame has its own random stream (seed, t), so a frame's
    interval does not depend on the other frames.
    """
    T = offsets.size - 1
    out = np.empty((T, n_boot))
    m32 = np.uint64(0xFFFFFFFF)
    s32 = np.uint64(32)
    for t in range(T):
        s = offsets[t]
        n = offsets[t + 1] - s
        un = np.uint64(n)
        state = np.uint64(seed) * np.uint64(0x2545F4914F6CDD1D) + np.uint64(t + 1)
        state, _ = _splitmix64(state)
        buf = np.empty(n + 1)
        half = n // 2
        for b in range(n_boot):
            tot0 = 0.0
            tot1 = 0.0
            for k in range(half):
                # two indices in [0, n) from one 64-bit draw (multiply-shift, n < 2**32)
                state, z = _splitmix64(state)
                v0 = lengths[s + np.int64(((z & m32) * un) >> s32)]
                v1 = lengths[s + np.int64(((z >> s32) * un) >> s32)]
                buf[2 * k] = v0
                buf[2 * k + 1] = v1
                tot0 += v0
                tot1 += v1
            if n % 2:
                state, z = _splitmix64(state)
                v0 = lengths[s + np.int64(((z & m32) * un) >> s32)]
                buf[n - 1] = v0
                tot0 += v0
            mean = (tot0 + tot1) / n
            if not mean > 0.0:
                out[t, b] = np.nan
                continue
            cnt = 0
            for k in range(n):  # the resample's own normalisation: l = L / mean_b
                if buf[k] / mean <= l_star:
                    cnt += 1
            out[t, b] = cnt / n
    return out
