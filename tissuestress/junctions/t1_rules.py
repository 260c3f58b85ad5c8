r"""The T1 rules: which contact changes of a tracked movie are neighbour exchanges.

Input: the neighbour pairs of every frame (cells sharing a junction, in track ids:
:func:`tissuestress.junctions.tracking.neighbour_pairs`) and the tracks table (ids, parents).
Output: one row per exchange, found by these rules (``persist`` = 3, ``min_length`` = 1.5 px,
``max_delay`` = 60 frames, ``min_flanks`` = 3 by default):

* **Loss.** A contact ``(i, j)`` is lost at frame ``u`` when it holds at ``u - 1`` and not at
  ``u``, both cells being present at ``u``, and it had *settled*: it held for the ``persist``
  frames up to ``u - 1`` (or since the movie or one of the cells started). Cells are named by their ids at ``u - 1`` (a
  daughter born later stands for its mother, so a division neither hides nor fakes a T1).
* **Settled gain.** A contact ``(k, l)`` is gained at ``v`` when it is absent at ``v - 1`` and
  present at ``v`` (both cells present at ``v - 1``), and it *settles*: it lasts ``persist``
  consecutive frames (or until the movie ends) and its junction is at least ``min_length``
  pixels long in some frame of that run (within 30 frames). A sub-pixel contact flickering at
  a four-fold vertex is no gain.
* **Pairing.** A loss of ``(i, j)`` at ``u`` and a settled gain of ``(k, l)`` at ``v``,
  ``u <= v <= u + max_delay``, form a T1 when

  - ``(k, l)`` do not touch at ``u - 1``;
  - of the four flank contacts ``i-k, i-l, j-k, j-l``, at least ``min_flanks`` hold in *every*
    frame ``u - 1 .. v`` (all four: a plain T1; three: a *compound* T1, a neighbouring
    exchange having taken one flank contact away);
  - ``(i, j)`` is absent at ``v`` and never back for ``persist`` consecutive frames in
    ``u .. v`` (a settled return cancels the loss; a shorter return is sub-pixel flicker, so
    the four-fold phase counts from the first loss);
  - the four cells are present throughout.

  Each loss and each gain serve at most one T1: losses are taken in time order, each with its
  earliest gain (the pair opposite the old junction, i.e. with all four flank contacts at
  ``u - 1``, first; then more flanks held; then the lower ids ``k`` common to both cells,
  then ``l``). The delay limit is long because a four-fold vertex can last tens of
  frames in an image (a junction shorter than a pixel is not seen).
* **One T1 per exchange.** A T1 of the same four cells in the same direction as the previous
  one reported for them is dropped, unless the reverse exchange was reported in between.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from tissuestress.junctions import tracking_kernels as TK

__all__ = ["ContactFrames", "isin_sorted", "settled_gains", "exchanges", "EXCHANGE_COLUMNS"]

#: columns of :func:`exchanges` (movie indices; cells in ids of ``index_lost - 1``)
EXCHANGE_COLUMNS = ("index_lost", "index_gained", "lost_i", "lost_j", "gained_i", "gained_j",
                    "n_flanks")

#: frames a new junction has to reach ``min_length`` in
_LENGTH_HORIZON = 30


def isin_sorted(values: np.ndarray, sorted_arr: np.ndarray) -> np.ndarray:
    """``numpy.isin(values, sorted_arr)`` for a sorted ``sorted_arr`` (binary search)."""
    if sorted_arr.size == 0:
        return np.zeros(values.size, bool)
    p = np.minimum(np.searchsorted(sorted_arr, values), sorted_arr.size - 1)
    return sorted_arr[p] == values


def _codes(a, b, K):
    return np.minimum(a, b) * K + np.maximum(a, b)


class ContactFrames:
    """Neighbour pairs per movie index, with daughters mapped to their mother on demand.

    Parameters
    ----------
    pairs : DataFrame
        ``index, cell_i, cell_j, x, y, angle, length, interior`` (one row per pair per frame,
        sorted by index; :func:`tissuestress.junctions.tracking.neighbour_pairs`).
    tracks : DataFrame
        ``index, id, parent`` per cell per frame (``Tracked.tracks``).
    n_index : int
        Number of movie frames.

    A pair is coded ``min * K + max`` of its two ids; :meth:`mapped` gives the pairs of frame
    ``u`` in the ids of an earlier frame ``ref`` (a daughter born after ``ref`` named by her
    ancestor alive at ``ref``), :meth:`has` tests contacts in those ids. The same histories
    flattened for the numba kernels of :mod:`tissuestress.junctions.tracking_kernels` (which
    walk down from a cell of ``ref`` to its daughters instead of up from the daughters):
    ``codes_flat[ptr[u]:ptr[u + 1]]`` (sorted codes of ``u``) with ``geo_flat`` /
    ``lens_flat`` (their geometry, junction lengths), ``ids_flat[iptr[u]:iptr[u + 1]]`` (sorted
    ids present at ``u``), ``first``, ``parent``, ``split_at`` (first index of a daughter,
    int64 max when none) per id, and the daughters of ``x`` ``cidx[cptr[x]:cptr[x + 1]]``.
    """

    def __init__(self, pairs: pd.DataFrame, tracks: pd.DataFrame, n_index: int):
        self.n_index = n_index
        max_id = int(max(tracks["id"].max() if len(tracks) else 0,
                         pairs[["cell_i", "cell_j"]].to_numpy().max() if len(pairs) else 0))
        self.K = max_id + 1
        lin = tracks.groupby("id")
        self.first = np.full(self.K, np.iinfo(np.int64).max, dtype=np.int64)
        self.parent = np.zeros(self.K, dtype=np.int64)
        f = lin["index"].min()
        self.first[f.index.to_numpy()] = f.to_numpy()
        p = lin["parent"].first()
        self.parent[p.index.to_numpy()] = p.to_numpy()
        births = np.zeros(n_index + 1, np.int64)
        born = self.first[(self.parent > 0) & (self.first < n_index)]
        np.add.at(births, born + 1, 1)
        self._births = np.cumsum(births)  # [v + 1] - [ref + 1]: daughters born in (ref, v]
        self.split_at = np.full(self.K, np.iinfo(np.int64).max, dtype=np.int64)
        d = np.flatnonzero(self.parent > 0)  # daughters: the mother splits at the first
        np.minimum.at(self.split_at, self.parent[d], self.first[d])
        ti = tracks["index"].to_numpy(np.int64)
        tid = tracks["id"].to_numpy(np.int64)
        o = np.lexsort((tid, ti))
        self.iptr = np.searchsorted(ti[o], np.arange(n_index + 1))
        self.ids_flat = np.ascontiguousarray(tid[o])
        self.ids = [self.ids_flat[self.iptr[u]:self.iptr[u + 1]] for u in range(n_index)]
        pi = pairs["index"].to_numpy(np.int64)
        ci = pairs["cell_i"].to_numpy(np.int64)
        cj = pairs["cell_j"].to_numpy(np.int64)
        o = np.lexsort((ci * self.K + cj, pi))  # by index, then code
        self.ptr = np.searchsorted(pi[o], np.arange(n_index + 1))
        self.codes_flat = np.ascontiguousarray((ci * self.K + cj)[o])
        self.geo_flat = pairs[["x", "y", "angle", "length", "interior"]].to_numpy(float)[o]
        self.lens_flat = np.ascontiguousarray(self.geo_flat[:, 3])
        self.code = [self.codes_flat[self.ptr[u]:self.ptr[u + 1]] for u in range(n_index)]
        self.geo = [self.geo_flat[self.ptr[u]:self.ptr[u + 1]] for u in range(n_index)]
        kids = d[np.argsort(self.parent[d], kind="stable")]
        self.cptr = np.searchsorted(self.parent[kids], np.arange(self.K + 1))
        self.cidx = kids
        self._cache: dict = {}

    def plain(self, u: int, ref: int) -> bool:
        """No daughter was born in ``(ref, u]``: the ids of ``u`` are those of ``ref``."""
        return bool(self._births[u + 1] == self._births[ref + 1])

    def ancestor(self, ids: np.ndarray, ref: int) -> np.ndarray:
        """Ids mapped to their ancestor alive at index ``ref`` (0 when there is none)."""
        out = np.array(ids, dtype=np.int64, copy=True)
        for _ in range(64):
            late = (out > 0) & (self.first[out] > ref)
            if not late.any():
                break
            out[late] = self.parent[out[late]]
        return out

    def _divided(self, u: int, ref: int, ids: np.ndarray) -> np.ndarray:
        """Which cells (ids of ``ref``) divided in ``(ref, u]`` (their first daughter was born
        then)."""
        if self.plain(u, ref):
            return np.zeros(ids.size, bool)
        t = self.split_at[ids]
        return (t > ref) & (t <= u)

    def present(self, u: int, ref: int, ids: np.ndarray) -> np.ndarray:
        """Which cells (ids of ``ref``) have their lineage present at ``u``."""
        return isin_sorted(ids, self.ids[u]) | self._divided(u, ref, ids)

    def mapped(self, u: int, ref: int):
        """(sorted codes, (n, 5) geometry ``x, y, angle, length, interior``) of the pairs of
        ``u`` in the ids of ``ref``."""
        if self.plain(u, ref):
            return self.code[u], self.geo[u]
        key = (u, ref)
        if key not in self._cache:
            c, g = self.code[u], self.geo[u]
            i, j = c // self.K, c % self.K
            late = (self.first[i] > ref) | (self.first[j] > ref)  # a cell born after ref
            if not late.any():
                res = (c, g)
            else:
                li, lj = self.ancestor(i[late], ref), self.ancestor(j[late], ref)
                ok = (li > 0) & (lj > 0) & (li != lj)
                lc, lg = _codes(li[ok], lj[ok], self.K), g[late][ok]
                o = np.lexsort((-lg[:, 3], lc))  # longest junction first within a code
                lc, lg = lc[o], lg[o]
                first = np.r_[True, lc[1:] != lc[:-1]] if lc.size else np.zeros(0, bool)
                # the ancestors are absent at u: their codes never meet the others'
                cc = np.concatenate([c[~late], lc[first]])
                o = np.argsort(cc, kind="stable")
                res = (cc[o], np.concatenate([g[~late], lg[first]])[o])
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[key] = res
        return self._cache[key]

    def _by_birth(self, u: int):
        """The pairs of ``u`` ordered by the later first frame of their two cells, latest
        first: (that frame, descending; cell i; cell j), cached."""
        key = ("birth", u)
        if key not in self._cache:
            c = self.code[u]
            i, j = c // self.K, c % self.K
            born = np.maximum(self.first[i], self.first[j])
            o = np.argsort(-born, kind="stable")
            self._cache[key] = (-born[o], i[o], j[o])
        return self._cache[key]

    def late_codes(self, u: int, ref: int) -> np.ndarray:
        """Sorted codes, in the ids of ``ref``, of the pairs of ``u`` that involve a cell born
        after ``ref`` (each such cell named by its ancestor alive at ``ref``)."""
        key = ("late", u, ref)
        if key not in self._cache:
            neg_born, i, j = self._by_birth(u)
            n = np.searchsorted(neg_born, -ref, side="left")  # the pairs born after ref
            li, lj = self.ancestor(i[:n], ref), self.ancestor(j[:n], ref)
            ok = (li > 0) & (lj > 0) & (li != lj)
            if len(self._cache) > 20000:
                self._cache.clear()
            self._cache[key] = np.unique(_codes(li[ok], lj[ok], self.K))
        return self._cache[key]

    def has(self, u: int, ref: int, codes: np.ndarray) -> np.ndarray:
        """Which pair ``codes`` (in the ids of ``ref``) are in contact at ``u`` (a cell that
        divided meanwhile touches through any of its descendants)."""
        out = isin_sorted(codes, self.code[u])
        if not self.plain(u, ref) and codes.size:
            out |= isin_sorted(codes, self.late_codes(u, ref))
        return out


def settled_gains(cf: ContactFrames, *, persist: int = 3, min_length: float = 1.5) -> list:
    """Per movie index ``v``: the sorted codes (ids of ``v - 1``) of the contacts gained at
    ``v`` that settle (module docstring); ``min_length`` in pixels."""
    K = cf.K
    g_all, v_all, len_all = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0)]
    for v in range(1, cf.n_index):
        ref = v - 1
        cur_c, cur_g = cf.mapped(v, ref)
        new = ~isin_sorted(cur_c, cf.code[ref])
        g, longest = cur_c[new], cur_g[new, 3]
        ok = isin_sorted(g // K, cf.ids[ref]) & isin_sorted(g % K, cf.ids[ref])
        g_all.append(g[ok])
        len_all.append(longest[ok])
        v_all.append(np.full(int(ok.sum()), v, np.int64))
    g, gv, longest = np.concatenate(g_all), np.concatenate(v_all), np.concatenate(len_all)
    n_run, longest = TK.gain_runs(g, gv, longest, _LENGTH_HORIZON, cf.n_index, cf.codes_flat,
                                  cf.ptr, cf.lens_flat, cf.first, cf.cptr, cf.cidx, K)
    to_end = gv + n_run >= cf.n_index
    keep = ((n_run >= persist) | to_end) & ((longest >= min_length) | to_end)
    cuts = np.searchsorted(gv, np.arange(cf.n_index + 1))
    return [np.sort(g[cuts[v]:cuts[v + 1]][keep[cuts[v]:cuts[v + 1]]])
            for v in range(cf.n_index)]


def _pair_losses(cf, u, gains, *, persist, max_delay, min_flanks):
    """All (row, gain index) candidates of the losses at ``u``: list of tuples
    ``(u, v, i, j, k, m, flanks held, opposite)``, in order of ``v``, then row."""
    ref, K = u - 1, cf.K
    prev_c = cf.code[ref]
    lost = prev_c[~cf.has(u, ref, prev_c)]
    lost = lost[cf.present(u, ref, lost // K) & cf.present(u, ref, lost % K)]
    lost = lost[TK.was_settled(lost, ref, persist, cf.codes_flat, cf.ptr, cf.ids_flat, cf.iptr,
                               cf.first, cf.parent, K)]
    if lost.size == 0:
        return []
    R, flanks, hold = TK.loss_candidates(lost, ref, cf.codes_flat, cf.ptr, K, min_flanks)
    if R.size == 0:
        return []
    opposite = hold.all(1)
    hit, nf = TK.scan_losses(R, flanks, hold, u, cf.n_index, max_delay, persist, min_flanks,
                             cf.codes_flat, cf.ptr, cf.ids_flat, cf.iptr, *gains,
                             cf.first, cf.split_at, cf.cptr, cf.cidx, K)
    rows = np.flatnonzero(hit >= 0)
    rows = rows[np.argsort(hit[rows], kind="stable")]
    return [(u, int(hit[r]), *R[r].tolist(), int(nf[r]), bool(opposite[r])) for r in rows]


def exchanges(cf: ContactFrames, *, persist: int = 3, max_delay: int = 60,
              min_length: float = 1.5, min_flanks: int = 3) -> pd.DataFrame:
    """The T1s of a movie by the rules of the module docstring.

    Parameters
    ----------
    cf : ContactFrames
    persist : int
        Frames a gained contact must last (and a lost one must be back to cancel the loss).
    max_delay : int
        Largest number of frames from the loss to the gain (a four-fold phase).
    min_length : float
        Length in pixels a gained junction must reach.
    min_flanks : int
        Flank contacts (of 4) that must hold from the loss to the gain: 4 for plain T1s
        only, 3 to accept compound ones.

    Returns
    -------
    DataFrame
        Columns :data:`EXCHANGE_COLUMNS`, movie indices and track ids (of ``index_lost - 1``),
        ``lost_i < lost_j``, ``gained_i < gained_j``, sorted by ``index_gained``;
        ``attrs["n_gained"]``: number of settled gains.
    """
    gains = settled_gains(cf, persist=persist, min_length=min_length)
    g = np.concatenate([np.zeros(0, np.int64), *gains])
    gv = np.repeat(np.arange(cf.n_index, dtype=np.int64), [a.size for a in gains])
    o = np.lexsort((gv, g))
    flat = (g, np.r_[0, np.cumsum([a.size for a in gains])].astype(np.int64), g[o], gv[o])
    cand = []
    for u in range(1, cf.n_index):
        cand.extend(_pair_losses(cf, u, flat, persist=persist, max_delay=max_delay,
                                 min_flanks=min_flanks))
    # earliest loss first; per loss its earliest gain, the opposite pair before the others
    cand.sort(key=lambda c: (c[0], c[1], not c[7], -c[6]))
    used_loss, used_gain, kept = set(), set(), []
    for u, v, i, j, k, m, nf, _ in cand:
        lk, gk = (u, i, j), (v, min(k, m), max(k, m))
        if lk in used_loss or gk in used_gain:
            continue
        used_loss.add(lk)
        used_gain.add(gk)
        kept.append((u, v, min(i, j), max(i, j), min(k, m), max(k, m), nf))
    kept.sort(key=lambda c: (c[1], c[0]))
    last: dict = {}
    out = []
    for c in kept:  # one T1 per exchange unless the reverse came in between
        quad = frozenset(c[2:6])
        if last.get(quad) == c[2:4]:
            continue
        last[quad] = c[2:4]
        out.append(c)
    table = pd.DataFrame(out, columns=list(EXCHANGE_COLUMNS)).astype(np.int64)
    table.attrs["n_gained"] = int(sum(g.size for g in gains))
    return table
