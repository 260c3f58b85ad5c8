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
  ``u - 1``, first). The delay limit is long because a four-fold vertex can last tens of
  frames in an image (a junction shorter than a pixel is not seen).
* **One T1 per exchange.** A T1 of the same four cells in the same direction as the previous
  one reported for them is dropped, unless the reverse exchange was reported in between.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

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
    ancestor alive at ``ref``), :meth:`has` tests contacts in those ids.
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
        self._split_at = np.full(self.K, np.iinfo(np.int64).max, dtype=np.int64)
        d = np.flatnonzero(self.parent > 0)  # daughters: the mother splits at the first
        np.minimum.at(self._split_at, self.parent[d], self.first[d])
        ti = tracks["index"].to_numpy(np.int64)
        tid = tracks["id"].to_numpy(np.int64)
        o = np.argsort(ti, kind="stable")
        cuts = np.searchsorted(ti[o], np.arange(n_index + 1))
        self.ids = [np.sort(tid[o][cuts[u]:cuts[u + 1]]) for u in range(n_index)]
        pi = pairs["index"].to_numpy(np.int64)
        cuts = np.searchsorted(pi, np.arange(n_index + 1))
        ci = pairs["cell_i"].to_numpy(np.int64)
        cj = pairs["cell_j"].to_numpy(np.int64)
        geo = pairs[["x", "y", "angle", "length", "interior"]].to_numpy(float)
        self.code, self.geo = [], []
        for u in range(n_index):
            s = slice(cuts[u], cuts[u + 1])
            c = ci[s] * self.K + cj[s]
            o = np.argsort(c)
            self.code.append(c[o])
            self.geo.append(geo[s][o])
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
        t = self._split_at[ids]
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

    def neighbours(self, u: int, cell: int) -> np.ndarray:
        """Neighbours of ``cell`` at ``u`` (ids of ``u``)."""
        key = ("adj", u)
        if key not in self._cache:
            c = self.code[u]
            src = np.concatenate([c // self.K, c % self.K])
            dst = np.concatenate([c % self.K, c // self.K])
            o = np.argsort(src, kind="stable")
            self._cache[key] = (np.searchsorted(src[o], np.arange(self.K + 1)), dst[o])
        indptr, dst = self._cache[key]
        return dst[indptr[cell]:indptr[cell + 1]]


def settled_gains(cf: ContactFrames, *, persist: int = 3, min_length: float = 1.5) -> list:
    """Per movie index ``v``: the sorted codes (ids of ``v - 1``) of the contacts gained at
    ``v`` that settle (module docstring); ``min_length`` in pixels."""
    out = [np.zeros(0, np.int64)] * cf.n_index
    K = cf.K
    for v in range(1, cf.n_index):
        ref = v - 1
        cur_c, cur_g = cf.mapped(v, ref)
        new = ~isin_sorted(cur_c, cf.code[ref])
        g, longest = cur_c[new], cur_g[new, 3]
        ok = isin_sorted(g // K, cf.ids[ref]) & isin_sorted(g % K, cf.ids[ref])
        g, longest = g[ok], longest[ok]
        run = np.ones(g.size, bool)
        n_run = np.ones(g.size, np.int64)
        for v2 in range(v + 1, min(v + _LENGTH_HORIZON, cf.n_index)):
            if not run.any():
                break
            run &= cf.has(v2, ref, g)
            c2, g2 = cf.code[v2], cf.geo[v2]  # lengths of the pairs whose cells are unchanged
            p = np.minimum(np.searchsorted(c2, g), max(c2.size - 1, 0))
            if c2.size:
                longest = np.where(run & (c2[p] == g), np.maximum(longest, g2[p, 3]), longest)
            n_run += run
        to_end = v + n_run >= cf.n_index
        keep = ((n_run >= persist) | to_end) & ((longest >= min_length) | to_end)
        out[v] = np.sort(g[keep])
    return out


def _was_settled(cf: ContactFrames, codes: np.ndarray, ref: int, persist: int) -> np.ndarray:
    """Which contacts (present at ``ref``, ids of ``ref``) had lasted ``persist`` frames up to
    ``ref``, or since their history starts (movie start, a cell's first frame)."""
    K = cf.K
    ok = np.ones(codes.size, bool)
    todo = np.ones(codes.size, bool)
    for w in range(ref - 1, max(-1, ref - persist), -1):
        i = cf.ancestor(codes // K, w)
        j = cf.ancestor(codes % K, w)
        start = (i == 0) | (j == 0) | (i == j) | ~isin_sorted(i, cf.ids[w]) | \
            ~isin_sorted(j, cf.ids[w])
        todo &= ~start
        ok &= ~todo | cf.has(w, w, _codes(i, j, K))
        todo &= ok
    return ok


def _candidates(cf: ContactFrames, u: int, lost: np.ndarray, min_flanks: int):
    """Rows (i, j, k, l) for the losses at ``u``: k a common neighbour of i and j at
    ``u - 1``, l any other neighbour of either, with ``min_flanks`` flank contacts then and
    (k, l) not touching then."""
    ref, K = u - 1, cf.K
    rows = []
    for code in lost:
        i, j = int(code // K), int(code % K)
        ni = set(cf.neighbours(ref, i).tolist())
        nj = set(cf.neighbours(ref, j).tolist())
        common = (ni & nj) - {i, j}
        other = (ni | nj) - {i, j}
        rows.extend((i, j, k, m) for k in common for m in other
                    if m != k and not (m in common and m < k))
    R = np.array(rows, np.int64).reshape(-1, 4)
    i, j, k, m = R.T
    flanks = np.column_stack([_codes(i, k, K), _codes(i, m, K), _codes(j, k, K),
                              _codes(j, m, K)])
    hold = cf.has(ref, ref, flanks.ravel()).reshape(flanks.shape)
    ok = (hold.sum(1) >= min_flanks) & ~cf.has(ref, ref, _codes(k, m, K))
    return R[ok], flanks[ok], hold[ok]


def _pair_losses(cf, u, gains, *, persist, max_delay, min_flanks):
    """All (row, gain index) candidates of the losses at ``u``: list of tuples."""
    ref, K = u - 1, cf.K
    prev_c = cf.code[ref]
    lost = prev_c[~cf.has(u, ref, prev_c)]
    lost = lost[cf.present(u, ref, lost // K) & cf.present(u, ref, lost % K)]
    lost = lost[_was_settled(cf, lost, ref, persist)]
    if lost.size == 0:
        return []
    R, flanks, hold = _candidates(cf, u, lost, min_flanks)
    if R.size == 0:
        return []
    opposite = hold.all(1)
    ij, kl = _codes(R[:, 0], R[:, 1], K), _codes(R[:, 2], R[:, 3], K)
    live = np.ones(len(R), bool)
    back = np.zeros(len(R), np.int64)  # consecutive frames with (i, j) back
    found = []
    for v in range(u, min(u + max_delay + 1, cf.n_index)):
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        alive = cf.present(v, ref, R[idx].T.ravel()).reshape(4, idx.size).all(0)
        hold[idx] &= cf.has(v, ref, flanks[idx].ravel()).reshape(idx.size, 4)
        hij = cf.has(v, ref, ij[idx])
        back[idx] = np.where(hij, back[idx] + 1, 0)
        live[idx] = alive & (hold[idx].sum(1) >= min_flanks) & (back[idx] < persist)
        idx = idx[live[idx] & ~hij]
        if idx.size and gains[v].size:
            g = gains[v]
            gk = g if cf.plain(v - 1, ref) else _codes(cf.ancestor(g // K, ref),
                                                       cf.ancestor(g % K, ref), K)
            hit = idx[isin_sorted(kl[idx], np.sort(gk))]
            live[hit] = False
            found.extend((u, v, *R[r].tolist(), int(hold[r].sum()), bool(opposite[r]))
                         for r in hit)
    return found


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
    cand = []
    for u in range(1, cf.n_index):
        cand.extend(_pair_losses(cf, u, gains, persist=persist, max_delay=max_delay,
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
