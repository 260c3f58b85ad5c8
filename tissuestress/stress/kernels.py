"""numba kernels of :mod:`tissuestress.stress` (numpy and numba only, so that a second
process can compile them without importing the package: :mod:`tissuestress.util.jit`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["boot_cstar_kernel", "BOOT_CSTAR_SIGNATURE", "ldl_pattern", "ldl_supernodes", "ldl_numeric",
           "ldl_solve", "ldl_forward", "LDL_KERNELS"]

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


# ----------------------------------------------------------------------------- sparse LDL^T
# A sparse symmetric matrix H (n, n) in CSC with sorted row indices (both triangles stored,
# already permuted by a fill-reducing ordering) is factored as H = L D L^T with L unit lower
# triangular and D diagonal, without pivoting (H symmetric positive definite or nearly so:
# the same pivots as an LU factorisation in natural order with diagonal pivots). The pattern
# of L depends only on the pattern of H (:func:`ldl_pattern`, once per pattern); the values
# (:func:`ldl_numeric`) are recomputed for each new set of values in that pattern, stored by
# supernodes (:func:`ldl_supernodes`: columns that share their rows).


@njit(cache=True, nogil=True)
def ldl_pattern(n, Ap, Ai):
    """Pattern of the factor L of a symmetric sparse matrix (symbolic factorisation).

    n : int, the order; Ap : (n + 1,) int64, Ai : (nnz,) int64, CSC of the pattern of H
    (both triangles, rows sorted within each column).
    Returns (Lp (n + 1,) int64, Li (nnz(L),) int64): CSC of L's pattern, the diagonal first
    in each column and rows ascending. The elimination tree is found with Liu's ancestor
    links; row k of L is the union of the tree paths from each i < k with H[i, k] != 0 up to
    k (row subtrees), so the cost is O(nnz(L)).
    """
    parent = np.full(n, -1, np.int64)
    anc = np.full(n, -1, np.int64)
    for k in range(n):
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i != -1 and i < k:
                nxt = anc[i]
                anc[i] = k
                if nxt == -1:
                    parent[i] = k
                i = nxt
    mark = np.full(n, -1, np.int64)
    cnt = np.ones(n, np.int64)
    for k in range(n):
        mark[k] = k
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i < k and mark[i] != k:
                cnt[i] += 1
                mark[i] = k
                i = parent[i]
    Lp = np.zeros(n + 1, np.int64)
    for j in range(n):
        Lp[j + 1] = Lp[j] + cnt[j]
    Li = np.empty(Lp[n], np.int64)
    pos = Lp[:n].copy()
    mark[:] = -1
    for k in range(n):  # rows k in increasing order: each column's rows come out sorted
        mark[k] = k
        Li[pos[k]] = k
        pos[k] += 1
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i < k and mark[i] != k:
                Li[pos[i]] = k
                pos[i] += 1
                mark[i] = k
                i = parent[i]
    return Lp, Li


@njit(cache=True, nogil=True)
def ldl_supernodes(Lp, Li):
    """Supernodes of a factor pattern (:func:`ldl_pattern`) and the layout of its values.

    Consecutive columns j, j + 1 with L[j + 1, j] != 0 and the pattern of j + 1 that of j
    without row j share their rows below the supernode. Returns (sn (S + 1,): first column
    of each supernode; rp (S + 1,), Ri: the rows of each supernode (those of its first
    column, ascending); bp (S + 1,): where each supernode's dense block (its rows x its
    columns, row-major) starts in the values array of size bp[S]).
    """
    n = Lp.size - 1
    start = np.empty(n + 1, np.int64)
    start[0] = 0
    ns = 0
    for j in range(n - 1):
        cj = Lp[j + 1] - Lp[j]
        joins = cj > 1 and Li[Lp[j] + 1] == j + 1 and Lp[j + 2] - Lp[j + 1] == cj - 1
        if not joins:
            ns += 1
            start[ns] = j + 1
    ns += 1
    start[ns] = n
    sn = np.empty(ns + 1, np.int64)
    for k in range(ns + 1):
        sn[k] = start[k]
    rp = np.empty(ns + 1, np.int64)
    bp = np.empty(ns + 1, np.int64)
    rp[0] = 0
    bp[0] = 0
    for s in range(ns):
        j0 = sn[s]
        nr = Lp[j0 + 1] - Lp[j0]
        rp[s + 1] = rp[s] + nr
        bp[s + 1] = bp[s] + nr * (sn[s + 1] - j0)
    Ri = np.empty(rp[ns], np.int64)
    for s in range(ns):
        j0 = sn[s]
        for q in range(rp[s + 1] - rp[s]):
            Ri[rp[s] + q] = Li[Lp[j0] + q]
    return sn, rp, Ri, bp


@njit(cache=True, nogil=True)
def ldl_numeric(Ap, Ai, Ax, sn, rp, Ri, bp, Lx, D):
    """Values of H = L D L^T in the supernodal layout of :func:`ldl_supernodes`.

    Left-looking, one column at a time, each update from a finished supernode a dense
    matrix-vector product over its columns (row-major blocks: contiguous inner loops);
    linked lists keep, for each row, the supernodes whose next row it is.
    Ap, Ai, Ax : CSC of H (both triangles; only rows >= the column are read).
    Lx : (bp[S],) float64, out: L (unit diagonal stored). D : (n,) float64, out: the pivots.
    Returns -1, or the first column whose pivot is zero or not finite (the factor stops).
    """
    n = Ap.size - 1
    ns = sn.size - 1
    w = np.zeros(n)
    wmax = 1
    for s in range(ns):
        wmax = max(wmax, sn[s + 1] - sn[s])
    g = np.empty(wmax)
    head = np.full(n, -1, np.int64)
    link = np.full(ns, -1, np.int64)
    nxt = np.zeros(ns, np.int64)
    for J in range(ns):
        j0 = sn[J]
        nJ = sn[J + 1] - j0
        r0 = rp[J]
        nr = rp[J + 1] - r0
        b0 = bp[J]
        for cj in range(nJ):
            j = j0 + cj
            for p in range(Ap[j], Ap[j + 1]):
                i = Ai[p]
                if i >= j:
                    w[i] += Ax[p]
            K = head[j]
            while K != -1:
                Knext = link[K]
                a = nxt[K]
                k0 = sn[K]
                nK = sn[K + 1] - k0
                kr0 = rp[K]
                knr = rp[K + 1] - kr0
                kb = bp[K]
                for c in range(nK):
                    g[c] = Lx[kb + a * nK + c] * D[k0 + c]
                for r in range(a, knr):
                    s = 0.0
                    base = kb + r * nK
                    for c in range(nK):
                        s += Lx[base + c] * g[c]
                    w[Ri[kr0 + r]] -= s
                a += 1
                nxt[K] = a
                if a < knr:
                    row = Ri[kr0 + a]
                    link[K] = head[row]
                    head[row] = K
                K = Knext
            if cj > 0:
                for c in range(cj):
                    g[c] = Lx[b0 + cj * nJ + c] * D[j0 + c]
                for r in range(cj, nr):
                    s = 0.0
                    base = b0 + r * nJ
                    for c in range(cj):
                        s += Lx[base + c] * g[c]
                    w[Ri[r0 + r]] -= s
            d = w[j]
            w[j] = 0.0
            if d == 0.0 or not np.isfinite(d):
                return j
            D[j] = d
            inv = 1.0 / d
            Lx[b0 + cj * nJ + cj] = 1.0
            for c in range(cj + 1, nJ):
                Lx[b0 + cj * nJ + c] = 0.0
            for r in range(cj + 1, nr):
                i = Ri[r0 + r]
                Lx[b0 + r * nJ + cj] = w[i] * inv
                w[i] = 0.0
        if nr > nJ:
            nxt[J] = nJ
            row = Ri[r0 + nJ]
            link[J] = head[row]
            head[row] = J
    return -1


@njit(cache=True, nogil=True)
def ldl_forward(sn, rp, Ri, bp, Lx, B):
    """Solve L Y = B in place (forward substitution only; ``sum(Y**2 / D)`` is then
    B^T H^-1 B); B (n, k) float64, C-contiguous."""
    ns = sn.size - 1
    k = B.shape[1]
    for J in range(ns):
        j0 = sn[J]
        nJ = sn[J + 1] - j0
        r0 = rp[J]
        nr = rp[J + 1] - r0
        b0 = bp[J]
        for cj in range(nJ):
            j = j0 + cj
            for r in range(cj + 1, nr):
                i = Ri[r0 + r]
                lij = Lx[b0 + r * nJ + cj]
                for c in range(k):
                    B[i, c] -= lij * B[j, c]
    return B


@njit(cache=True, nogil=True)
def ldl_solve(sn, rp, Ri, bp, Lx, D, B):
    """Solve L D L^T X = B in place for a factor of :func:`ldl_numeric`; B (n, k) float64,
    C-contiguous (k right-hand sides)."""
    ns = sn.size - 1
    k = B.shape[1]
    ldl_forward(sn, rp, Ri, bp, Lx, B)
    for j in range(B.shape[0]):
        inv = 1.0 / D[j]
        for c in range(k):
            B[j, c] *= inv
    for J in range(ns - 1, -1, -1):
        j0 = sn[J]
        nJ = sn[J + 1] - j0
        r0 = rp[J]
        nr = rp[J + 1] - r0
        b0 = bp[J]
        for cj in range(nJ - 1, -1, -1):
            j = j0 + cj
            for r in range(cj + 1, nr):
                i = Ri[r0 + r]
                lij = Lx[b0 + r * nJ + cj]
                for c in range(k):
                    B[j, c] -= lij * B[i, c]
    return B


_I1 = "int64[::1]"
_F1 = "float64[::1]"
#: The sparse LDL^T kernels in the order force inference first calls them, each with the one
#: signature :class:`tissuestress.stress.abic.Posterior` calls it with (for
#: :func:`tissuestress.util.jit.precompile_in_background`: about 3-4 s of compiling on a first
#: run with force inference).
LDL_KERNELS = (
    (ldl_pattern, f"(int64, {_I1}, {_I1})"),
    (ldl_supernodes, f"({_I1}, {_I1})"),
    (ldl_numeric, f"({_I1}, {_I1}, {_F1}, {_I1}, {_I1}, {_I1}, {_I1}, {_F1}, {_F1})"),
    (ldl_forward, f"({_I1}, {_I1}, {_I1}, {_I1}, {_F1}, float64[:, ::1])"),
    (ldl_solve, f"({_I1}, {_I1}, {_I1}, {_I1}, {_F1}, {_F1}, float64[:, ::1])"),
)
