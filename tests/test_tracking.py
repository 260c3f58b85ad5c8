"""Tracking, T1 transitions, divisions and bursts (tissuestress.junctions.tracking).

Synthetic movies are Voronoi tessellations of seed points rendered by nearest seed (a field of
view: seeds outside the image make cells cut by the border); the expected neighbour changes
come from the *unscrambled* truth movie, independently of the tracker, which only ever sees
label ids scrambled in every frame.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree
from skimage.registration import phase_cross_correlation

from tests._tracking_movies import D, lattice, render, scramble, t1_movie
from tissuestress import sim
from tissuestress.junctions import graph, tracking
from tissuestress.junctions.tracking import max_weight_links


def true_ids(tr, truth):
    """Series of the true id of every row of tr.tracks."""
    tk = tr.tracks
    return np.array([truth[i][l] for i, l in zip(tk["index"], tk["label"], strict=True)])


def assert_links_correct(tr, truth):
    """Every link of a track joins the same true cell."""
    tk = tr.tracks.assign(true=true_ids(tr, truth)).sort_values(["id", "index"])
    same = tk["id"].to_numpy()[1:] == tk["id"].to_numpy()[:-1]
    ok = tk["true"].to_numpy()[1:] == tk["true"].to_numpy()[:-1]
    assert ok[same].all(), f"{(~ok[same]).sum()} wrong links"
    # and a true cell seen in consecutive frames keeps one track id
    tk = tk.sort_values(["true", "index"])
    cont = (tk["true"].to_numpy()[1:] == tk["true"].to_numpy()[:-1]) & (
        np.diff(tk["index"].to_numpy()) == 1)
    same_id = tk["id"].to_numpy()[1:] == tk["id"].to_numpy()[:-1]
    return float(same_id[cont].mean()) if cont.any() else 1.0


def map_t1(t1, tr, truth):
    """T1 table with track ids replaced by true ids (ids at frame_before)."""
    tk = tr.tracks
    key = {(int(f), int(i)): int(truth[x][l]) for f, i, x, l in
           zip(tk["frame"], tk["id"], tk["index"], tk["label"], strict=True)}
    out = t1.copy()
    for c in ("lost_i", "lost_j", "gained_i", "gained_j"):
        out[c] = [key[(int(f), int(v))] for f, v in zip(out["frame_before"], out[c],
                                                        strict=True)]
    return out


def truth_pairs(movie):
    pairs = tracking.neighbour_pairs(movie)
    return {u: set(zip(g["cell_i"], g["cell_j"], strict=True))
            for u, g in pairs.groupby("index")}


# ----------------------------------------------------------------------------- assignment


def test_max_weight_links_equals_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(200):
        na, nb = rng.integers(1, 5, 2)
        pairs = [(a, b) for a in range(na) for b in range(nb) if rng.random() < 0.6]
        if not pairs:
            continue
        a = np.array([p[0] for p in pairs]) + 7
        b = np.array([p[1] for p in pairs]) + 3
        w = rng.uniform(0.01, 1.0, len(pairs))
        ch = max_weight_links(a, b, w)
        assert len(set(a[ch])) == ch.size and len(set(b[ch])) == ch.size
        best = 0.0
        for r in range(len(pairs) + 1):
            for sub in itertools.combinations(range(len(pairs)), r):
                s = list(sub)
                if len(set(a[s])) == r and len(set(b[s])) == r:
                    best = max(best, float(w[s].sum()))
        assert w[ch].sum() == pytest.approx(best, abs=1e-12)


# ----------------------------------------------------------------------------- tracking


def test_already_tracked_movie_keeps_its_partition_and_scrambling_is_undone():
    frames, _ = t1_movie()
    movie = np.stack([render(p) for p in frames])
    scr, truth = scramble(movie, seed=1)
    tr = tracking.track(scr)
    assert tr.labels.shape == movie.shape
    assert assert_links_correct(tr, truth) == 1.0
    # one track per visible cell: ids are a bijection with the true cells
    ids = pd.Series(true_ids(tr, truth)).groupby(tr.tracks["id"]).nunique()
    assert (ids == 1).all()
    assert tr.lineage["origin"].eq("start").all() and tr.lineage["fate"].eq("end").all()


def test_cell_leaving_the_image():
    base = lattice()
    v = np.array([0.0, 0.3 * D])  # 0.3 cell diameters per frame to the right
    movie = np.stack([render(base + t * v) for t in range(10)])
    scr, truth = scramble(movie, seed=2)
    tr = tracking.track(scr)
    assert assert_links_correct(tr, truth) == 1.0
    lin = tr.lineage
    assert (lin["fate"] == "left").sum() >= 5  # cells leave through the right border
    assert (lin["origin"] == "entered").sum() >= 5
    assert not (lin["fate"] == "vanished").any()
    assert len(tracking.t1_events(tr)) == 0  # a translation exchanges no neighbours
    assert len(tracking.divisions(tr)) == 0


def test_labels_reused_for_different_cells_in_consecutive_frames():
    base = lattice(jitter=1.0)
    movie = np.stack([render(base + [0.0, 0.2 * D * t]) for t in range(6)])
    # frame t: the id that cell c had at frame t-1 now names cell c + 1 (every id reused)
    reused = movie.copy()
    n = movie.max()
    for t in range(1, len(movie)):
        reused[t] = (movie[t] - 1 + t) % n + 1
    tr = tracking.track(reused)
    truth = [np.r_[0, (np.arange(1, n + 1) - 1 - t) % n + 1] for t in range(len(movie))]
    assert assert_links_correct(tr, truth) == 1.0


def test_cell_vanishes_extrusion():
    base = lattice(jitter=1.0, seed=4)
    gone = int(cKDTree(base).query((60.0, 80.0))[1])
    frames = [base if t < 4 else np.delete(base, gone, axis=0) for t in range(8)]
    # keep true ids: seed index + 1 of the full lattice
    movie = []
    for t, p in enumerate(frames):
        lab = render(p)
        if t >= 4:
            keep = np.delete(np.arange(base.shape[0]), gone)
            lab = np.r_[0, keep + 1][lab]
        movie.append(lab)
    movie = np.stack(movie)
    scr, truth = scramble(movie, seed=5)
    tr = tracking.track(scr)
    assert assert_links_correct(tr, truth) == 1.0
    tid = true_ids(tr, truth)
    vid = tr.tracks.loc[tid == gone + 1, "id"].unique()
    assert vid.size == 1
    row = tr.lineage.set_index("id").loc[vid[0]]
    assert row["fate"] == "vanished" and row["last_frame"] == 3
    # its neighbours touch each other afterwards, but nobody lost a contact: no T1
    assert len(tracking.t1_events(tr)) == 0
    assert len(tracking.divisions(tr)) == 0


# ----------------------------------------------------------------------------- T1s


def test_t1_found_with_scrambled_ids_matches_truth_neighbour_change():
    frames, (i, j, k, l) = t1_movie()
    movie = np.stack([render(p) for p in frames])
    pairs = truth_pairs(movie)
    lost_frames = [u for u in range(1, len(movie))
                   if (min(i, j), max(i, j)) in pairs[u - 1] and
                   (min(i, j), max(i, j)) not in pairs[u]]
    gain_frames = [u for u in range(1, len(movie))
                   if (min(k, l), max(k, l)) in pairs[u] and
                   (min(k, l), max(k, l)) not in pairs[u - 1]]
    assert len(lost_frames) == 1 and len(gain_frames) == 1  # the truth has one clean T1
    scr, truth = scramble(movie, seed=6)
    tr = tracking.track(scr)
    raw = tracking.t1_events(tr)
    t1 = map_t1(raw, tr, truth)
    assert len(t1) == 1
    ids = ["lost_i", "lost_j", "gained_i", "gained_j"]  # the library's mapping, same answer
    np.testing.assert_array_equal(sim.t1_in_true_ids(raw, tr, truth)[ids].to_numpy(float),
                                  t1[ids].to_numpy(float))
    r = t1.iloc[0]
    assert {r.lost_i, r.lost_j} == {i, j} and {r.gained_i, r.gained_j} == {k, l}
    assert r.frame == gain_frames[0] and r.frame_lost == lost_frames[0]
    # the site is the new junction, between the four cells
    centre = np.mean([frames[0][c - 1] for c in (i, j, k, l)], axis=0)
    assert np.hypot(r.x - centre[1], -r.y - centre[0]) < 0.5 * D
    # the new junction is roughly perpendicular to the lost one
    d = abs(r.angle_lost - r.angle_gained) % 180
    assert 60 < d < 120


def test_coherent_jump_of_the_whole_tissue_in_the_t1_step():
    """The whole tissue jumps by 0.4 cell diameters along x in the very step of a T1 (no
    earlier motion predicts it): the first overlap pass leaves every interior cell without a
    confident link (the frame was flagged); one shift for all cells, from the phase
    correlation of the two frames, recovers them. Known answer: no link wrong, every true
    cell but a border one keeps its id, the one T1 with its true cells, no frame flagged."""
    jump = 0.4
    shape = (160, 200)
    frames, (i, j, k, l) = t1_movie(n_frames=9, flip_at=(4, 5), shape=shape)
    seeds = [p + np.array([0.0, jump * D]) * (t >= 4) for t, p in enumerate(frames)]
    movie = np.stack([render(p, shape) for p in seeds])
    scr, truth = scramble(movie, seed=3)
    tr = tracking.track(scr)
    assert assert_links_correct(tr, truth) > 0.99
    tk = tr.tracks
    assert (tk.loc[tk["index"] == 4, "link"] == "overlap").sum() > 150  # of ~175 cells
    assert not tr.frame_quality["flagged"].any()
    assert tr.frame_quality["unsure"].iloc[4] < 0.05  # confident links (without: all unsure)
    t1 = map_t1(tracking.t1_events(tr), tr, truth)
    assert len(t1) == 1
    r = t1.iloc[0]
    assert {r.lost_i, r.lost_j} == {i, j} and {r.gained_i, r.gained_j} == {k, l}


def test_four_fold_junction_resolving_over_two_frames():
    base = lattice()
    c = np.array([60.5, 80.5])  # a pixel corner: the 4-fold vertex is exact in the image
    base = base[np.hypot(*(base - c).T) > 0.8 * D]
    a = 0.5 * D

    def quart(r_ij, r_kl):
        # i, j on one diagonal, k, l on the other (rotated 45 deg to the pixel grid)
        e1, e2 = np.array([-1.0, -1.0]) / np.sqrt(2), np.array([-1.0, 1.0]) / np.sqrt(2)
        return np.array([c + r_ij * e1, c - r_ij * e1, c + r_kl * e2, c - r_kl * e2])

    quads = [quart(0.8 * a, 1.2 * a)] * 3 + [quart(a, a)] + [quart(1.2 * a, 0.8 * a)] * 4
    movie = np.stack([render(np.vstack([q, base])) for q in quads])
    pairs = truth_pairs(movie)
    assert (1, 2) in pairs[2] and (1, 2) not in pairs[3] and (3, 4) not in pairs[3]
    assert (3, 4) in pairs[4]  # four-fold at frame 3, resolved at frame 4
    scr, truth = scramble(movie, seed=7)
    tr = tracking.track(scr)
    raw = tracking.t1_events(tr)
    t1 = map_t1(raw, tr, truth)
    assert len(t1) == 1
    ids = ["lost_i", "lost_j", "gained_i", "gained_j"]  # the library's mapping, same answer
    np.testing.assert_array_equal(sim.t1_in_true_ids(raw, tr, truth)[ids].to_numpy(float),
                                  t1[ids].to_numpy(float))
    r = t1.iloc[0]
    assert {r.lost_i, r.lost_j} == {1, 2} and {r.gained_i, r.gained_j} == {3, 4}
    assert (r.frame_before, r.frame_lost, r.frame) == (2, 3, 4)
    # without the delay allowance the two-frame resolution is not paired
    assert len(tracking.t1_events(tr, max_delay=0)) == 0


def test_flicker_rule_contact_lost_for_one_frame_is_not_a_t1():
    frames, (i, j, k, l) = t1_movie(n_frames=8, flip_at=(2, 4))
    # frames 0..7 with the flip complete at 4; make it come back at 5: a one-frame flicker
    seq = [frames[0], frames[0], frames[1], frames[7], frames[0], frames[0], frames[0]]
    movie = np.stack([render(p) for p in seq])
    pairs = truth_pairs(movie)
    assert (min(k, l), max(k, l)) in pairs[3] and (min(i, j), max(i, j)) in pairs[4]
    scr, truth = scramble(movie, seed=8)
    tr = tracking.track(scr)
    assert len(tracking.t1_events(tr)) == 0
    # persist=1 (no flicker rule) sees the exchange and its reversal
    raw = map_t1(tracking.t1_events(tr, persist=1), tr, truth)
    assert len(raw) == 2
    assert {raw.iloc[0].lost_i, raw.iloc[0].lost_j} == {i, j}
    assert {raw.iloc[1].lost_i, raw.iloc[1].lost_j} == {k, l}


def test_division_at_the_same_frame_as_a_t1():
    frames, (i, j, k, l) = t1_movie(n_frames=9, flip_at=(3, 4))
    base = frames[0]
    # a cell away from the T1 divides at frame 4: its seed is replaced by two seeds
    m = int(cKDTree(base).query((60.0, 30.0))[1])
    movie = []
    nb = base.shape[0]
    for t, p in enumerate(frames):
        if t >= 4:
            q = np.vstack([np.delete(p, m, axis=0), p[m] + [0, -0.3 * D], p[m] + [0, 0.3 * D]])
            lab = render(q)
            ids = np.r_[0, np.delete(np.arange(nb), m) + 1, nb + 1, nb + 2]
            lab = ids[lab]
        else:
            lab = render(p)
        movie.append(lab)
    movie = np.stack(movie)
    pairs = truth_pairs(movie)
    gain = [u for u in range(1, 9) if (min(k, l), max(k, l)) in pairs[u]
            and (min(k, l), max(k, l)) not in pairs[u - 1]]
    assert gain == [4]
    scr, truth = scramble(movie, seed=9)
    tr = tracking.track(scr)
    div = tracking.divisions(tr)
    assert len(div) == 1
    d = div.iloc[0]
    tk = tr.tracks.assign(true=true_ids(tr, truth))
    assert set(tk.loc[tk["id"] == d.mother, "true"]) == {m + 1}
    assert set(tk.loc[tk["id"].isin([d.daughter_1, d.daughter_2]), "true"]) == {nb + 1, nb + 2}
    assert d.frame == 4
    assert abs(((d.angle + 90) % 180) - 90) < 10  # daughters side by side along x
    t1 = map_t1(tracking.t1_events(tr), tr, truth)
    assert len(t1) == 1 and t1.iloc[0].frame == 4
    assert {t1.iloc[0].gained_i, t1.iloc[0].gained_j} == {k, l}
    lin = tr.lineage.set_index("id")
    assert lin.loc[d.mother, "fate"] == "divided"
    assert lin.loc[d.daughter_1, "parent"] == d.mother


def test_t1_of_a_dividing_cell_is_named_by_the_mother():
    """A cell of the quartet divides in the frame of the exchange: the T1 is still found
    because daughters are compared as their mother."""
    frames, (i, j, k, l) = t1_movie(n_frames=10, flip_at=(1, 9))
    plain = np.stack([render(p) for p in frames])
    pairs = truth_pairs(plain)
    g = [u for u in range(1, 10) if (min(k, l), max(k, l)) in pairs[u]][0]
    nb = frames[0].shape[0]
    movie = []
    for t, p in enumerate(frames):
        if t >= g:  # cell k divides: two seeds side by side, across the direction to l
            v = (p[l - 1] - p[k - 1]) / np.linalg.norm(p[l - 1] - p[k - 1])
            w = np.array([-v[1], v[0]])
            q = np.vstack([np.delete(p, k - 1, axis=0), p[k - 1] + 0.2 * D * w,
                           p[k - 1] - 0.2 * D * w])
            ids = np.r_[0, np.delete(np.arange(nb), k - 1) + 1, nb + 1, nb + 2]
            movie.append(ids[render(q)])
        else:
            movie.append(plain[t])
    movie = np.stack(movie)
    scr, truth = scramble(movie, seed=10)
    tr = tracking.track(scr)
    div = tracking.divisions(tr)
    assert len(div) == 1 and div.iloc[0].frame == g
    t1 = tracking.t1_events(tr)
    assert len(t1) == 1 and t1.iloc[0].frame == g
    assert div.iloc[0].mother in (t1.iloc[0].gained_i, t1.iloc[0].gained_j)
    t1 = map_t1(t1, tr, truth)
    assert {t1.iloc[0].lost_i, t1.iloc[0].lost_j} == {i, j}


def test_frame_missing_from_a_folder(tmp_path):
    import tifffile

    from tissuestress import io

    frames, (i, j, k, l) = t1_movie(n_frames=10, flip_at=(3, 5))
    v = np.array([0.0, 0.3 * D])
    movie = np.stack([render(p + t * v) for t, p in enumerate(frames)])
    scr, truth = scramble(movie, seed=11)
    for t in range(10):
        if t != 4:
            tifffile.imwrite(tmp_path / f"t_{t}.tif", scr[t].astype(np.uint16))
    read, info = io.read_frames(tmp_path, return_info=True)
    fr = tracking.frame_numbers(info.files)
    assert fr.tolist() == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    tr = tracking.track(read, frames=fr)
    assert 4 not in set(tr.tracks["frame"])
    keep = [t for t in range(10) if t != 4]
    # across the gap cells move 0.6 diameters: the drift prediction is scaled by 2
    assert assert_links_correct(tr, [truth[t] for t in keep]) == 1.0
    t1 = map_t1(tracking.t1_events(tr), tr, [truth[t] for t in keep])
    assert len(t1) == 1
    assert {t1.iloc[0].gained_i, t1.iloc[0].gained_j} == {k, l}
    assert t1.iloc[0].frame_before < 5 <= t1.iloc[0].frame
    with pytest.raises(ValueError, match="increase"):
        tracking.track(read, frames=fr[::-1])
    with pytest.raises(ValueError, match="no frame number"):
        tracking.frame_numbers(["a.tif", "b.tif"])


# ----------------------------------------------------------------------------- divisions


def test_division_flicker_rule():
    base = lattice(jitter=0.5, seed=12)
    m = int(cKDTree(base).query((60.0, 80.0))[1])
    split = np.vstack([np.delete(base, m, axis=0), base[m] + [0, -0.3 * D],
                       base[m] + [0, 0.3 * D]])
    seq = [base, base, split, base, base]  # split for one frame by a segmentation error
    movie = np.stack([render(p) for p in seq])
    scr, _ = scramble(movie, seed=13)
    tr = tracking.track(scr)
    assert len(tr.division_events) == 1
    assert len(tracking.divisions(tr)) == 0
    assert len(tracking.divisions(tr, min_frames=1)) == 1


# ----------------------------------------------------------------------------- bursts


def test_bursts_group_in_space_and_time_with_avalanche_columns():
    from tissuestress.sim import avalanches

    t1 = pd.DataFrame({
        "frame": [5, 5, 6, 6, 20, 30, 30],
        "x": [0.0, 10.0, 20.0, 500.0, 0.0, 100.0, 112.0],
        "y": [0.0, 0.0, 5.0, 500.0, 0.0, 0.0, 0.0],
    })
    b = tracking.bursts(t1, radius=15.0, window=1)
    assert list(b.columns[:12]) == list(avalanches.find_avalanches(
        np.arange(3.0), np.array([1.0, 0.5, 0.2]), n_t1=[0, 1, 1]).columns)
    assert b["size"].tolist() == [3, 1, 1, 2]  # chain 0-10-20 at frames 5-6; alone; alone; pair
    assert b["frame_first"].tolist() == [5, 6, 20, 30]
    assert b.loc[0, "step_before"] == 4 and b.loc[0, "step_after"] == 6
    # radius inf, window 0: one event per frame, as the simulator's avalanches
    per = tracking.bursts(t1, radius=np.inf, window=0)
    assert per["size"].tolist() == [2, 2, 1, 2]
    # C* fills sigma_before/after; failure_states runs on the table
    c = np.linspace(1.0, 0.0, 40)
    b2 = tracking.bursts(t1, radius=15.0, window=1, c_star=c)
    assert b2.loc[0, "sigma_before"] == pytest.approx(c[4])
    fs = avalanches.failure_states(b2, c)
    assert fs["size"].tolist() == [3, 1, 1, 2]


# ----------------------------------------------------------------------------- scoring


def test_match_t1_counts():
    truth = pd.DataFrame({"frame": [3, 7], "lost_i": [1, 5], "lost_j": [2, 6],
                          "gained_i": [3, 7], "gained_j": [4, 8]})
    det = pd.DataFrame({"frame": [4, 7, 9], "lost_i": [2, 5, 1], "lost_j": [1, 6, 2],
                        "gained_i": [4, 8, 3], "gained_j": [3, 7, 9]})
    r = tracking.match_t1(det, truth, tolerance=1)
    assert (r["n_matched"], r["recall"], r["precision"]) == (2, 1.0, 2 / 3)
    assert tracking.match_t1(det, truth, tolerance=0)["n_matched"] == 1
    # with frame_lost the true exchange may lie anywhere in the four-fold phase
    det2 = det.assign(frame=[9, 7, 9], frame_lost=[2, 7, 9])
    assert tracking.match_t1(det2, truth, tolerance=0)["n_matched"] == 2
    assert tracking.match_t1(det2.assign(frame_lost=[5, 7, 9]), truth,
                             tolerance=1)["n_matched"] == 1


def test_bad_input_errors():
    with pytest.raises(ValueError, match="min_iou"):
        tracking.track(np.ones((2, 8, 8), int), min_iou=1.5)
    with pytest.raises(ValueError, match="one frame"):
        tracking.track(np.ones((8, 8), int))
    with pytest.raises(ValueError, match="frames"):
        tracking.track(np.ones((2, 8, 8), int), frames=[0])
    with pytest.raises(ValueError, match="persist"):
        tracking.t1_events(np.ones((2, 8, 8), int), persist=0)
    with pytest.raises(ValueError, match="radius"):
        tracking.bursts(pd.DataFrame({"frame": [1], "x": [0.0], "y": [0.0]}), radius=0)


def test_overlap_links_stay_one_to_one_when_two_pairs_exceed_one_half():
    """Candidates merged from two shifts can put two previous cells above IoU 1/2 on one current
    cell (seen in refinement passes of jumpy movies: cell 55 with 28 at 0.59 and 87 at 0.55):
    the links stay one-to-one and equal the solver's on all candidates; a one-to-one sure set is
    still linked outright."""
    a = np.array([28, 87, 87, 3])
    b = np.array([55, 55, 60, 9])
    iou = np.array([0.59, 0.55, 0.40, 0.8])
    la, lb, _ = tracking.overlap_links(a, b, iou, 0.1)
    assert len(set(la)) == la.size and len(set(lb)) == lb.size
    ch = max_weight_links(a, b, iou)
    assert sorted(zip(la, lb, strict=True)) == sorted(zip(a[ch], b[ch], strict=True))
    assert sorted(zip(la, lb, strict=True)) == [(3, 9), (28, 55), (87, 60)]
    la, lb, _ = tracking.overlap_links(a[[0, 2, 3]], b[[0, 2, 3]], iou[[0, 2, 3]], 0.1)
    assert sorted(zip(la, lb, strict=True)) == [(3, 9), (28, 55), (87, 60)]



def test_track_same_with_ids_up_to_2_31_and_already_dense_ids():
    """The same moving pattern with ids already 1..n in every frame (the frame is its own
    dense frame), with sparse small ids (one LUT pass), with ids up to 2**31 - 1 (the
    np.unique path) and with ids near twice the pixel count (a lookup table, then the
    moments of the dense frame) gives the same tracks, and each track row keeps its input id."""
    seeds = lattice(jitter=1.5, seed=3)
    base = np.stack([render(seeds + np.array([0.7, 0.4]) * t) for t in range(4)])
    dense = np.stack([np.unique(f, return_inverse=True)[1].reshape(f.shape) + 1 for f in base])
    assert all(f.max() == np.unique(f).size for f in dense)  # ids 1..n, all present
    mid = 2 * dense[0].size // int(dense.max())  # ids near twice the pixels: label_lut path
    movies = [dense.astype(np.int32), (3 * dense).astype(np.int32),
              (dense + (2**31 - 1 - int(dense.max()))).astype(np.int64),
              (mid * dense).astype(np.int64)]
    assert dense[0].size // 4 + 1024 < int(movies[3].max()) <= 4 * dense[0].size + 1024
    tables = [tracking.track(movie).tracks for movie in movies]
    assert np.array_equal(tables[3]["label"].to_numpy(np.int64), mid * tables[0]["label"])
    labels = [t["label"].to_numpy(np.int64) for t in tables]
    assert np.array_equal(labels[1], 3 * labels[0])
    assert np.array_equal(labels[2], labels[0] + (2**31 - 1 - int(dense.max())))
    assert labels[2].max() == 2**31 - 1
    assert (tables[0]["link"] == "overlap").mean() > 0.5  # the pattern is followed
    for t in tables[1:]:
        pd.testing.assert_frame_equal(t.drop(columns="label"), tables[0].drop(columns="label"))


@pytest.mark.parametrize("shift", [(0, 0), (7, -5), (-30, 41), (3, 150)])
def test_phase_shift_equals_scikit_image(shift):
    """The real-FFT cross-correlation peak equals scikit-image's unnormalised
    phase_cross_correlation, and recovers a circular shift exactly (odd width: the
    wrap-around of shifts past the midpoint)."""
    f = render(lattice(jitter=1.5, seed=6), shape=(90, 131))
    e = np.zeros(f.shape, np.float32)
    e[:, 1:] += f[:, 1:] != f[:, :-1]
    e[1:, :] += f[1:, :] != f[:-1, :]
    moved = np.roll(e, shift, axis=(0, 1))
    got = tracking.phase_shift(e, moved)
    want = phase_cross_correlation(e, moved, normalization=None)[0]
    assert np.array_equal(got, np.asarray(want, float))
    wrapped = (np.array(shift) + np.array(e.shape) // 2) % np.array(e.shape) \
        - np.array(e.shape) // 2
    assert np.array_equal(-got, wrapped)


def test_neighbour_pairs_same_through_the_kernels_and_numpy(monkeypatch):
    """Many junction rows go through the numba kernels (per-frame lookup tables of the track
    ids, counting sorts), few through numpy's binary search and lexsort: the same pairs, from
    the edges and from the tracked movie, with equally long junctions in a pair (ties broken
    by row order) and a NaN length."""
    seeds = lattice(jitter=1.5, seed=7)
    movie = np.stack([render(seeds + np.array([0.4, -0.3]) * t) for t in range(4)])
    tr = tracking.track(movie)
    edges = graph.edge_table(movie)
    dup = edges.iloc[::5].copy()  # a second junction as long as the first for some pairs
    edges = pd.concat([edges, dup], ignore_index=True)
    edges.loc[3, "length"] = np.nan
    assert len(edges) < tracking.KERNEL_MIN_ROWS  # numpy's path by default
    got = {}
    for rows in (tracking.KERNEL_MIN_ROWS, 0):
        monkeypatch.setattr(tracking, "KERNEL_MIN_ROWS", rows)
        got[rows] = (tracking.neighbour_pairs(tr, edges=edges), tracking.neighbour_pairs(tr))
    for a, b in zip(*got.values(), strict=True):
        assert len(a) > 0
        pd.testing.assert_frame_equal(a, b)


def test_neighbour_pairs_from_edges_same_with_large_ids(monkeypatch):
    """Input ids mapped to track ids through per-frame lookup tables (small ids, the kernel
    path: forced here, as a movie of 100,000 junction rows takes it) and through the binary
    search of (index, label) keys (ids near 2**31, and small movies) give the same pairs."""
    seeds = lattice(jitter=1.5, seed=5)
    small = np.stack([render(seeds + np.array([0.5, 0.3]) * t) for t in range(3)])
    big = np.where(small > 0, small + (2**31 - 1 - int(small.max())), 0).astype(np.int64)
    got = []
    for movie, rows in ((small, 0), (big, 0), (small, tracking.KERNEL_MIN_ROWS)):
        monkeypatch.setattr(tracking, "KERNEL_MIN_ROWS", rows)
        tr = tracking.track(movie, keep_labels=False)
        got.append(tracking.neighbour_pairs(tr, edges=graph.edge_table(movie)))
    pd.testing.assert_frame_equal(got[0], got[1])
    pd.testing.assert_frame_equal(got[0], got[2])
    assert len(got[0]) > 0 and (got[0]["cell_i"] < got[0]["cell_j"]).all()
    tr = tracking.track(small)  # and the pairs of the relabelled movie itself
    pd.testing.assert_frame_equal(tracking.neighbour_pairs(tr)[got[0].columns], got[0])
