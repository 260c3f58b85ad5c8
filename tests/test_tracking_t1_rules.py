"""The T1 rules (tissuestress.junctions.t1_rules) on hand-made contact histories and on
rendered four-fold vertices.

A contact history is a list of frames, each a dict {(a, b): junction length in px}; the
expected exchanges are written from the rules by hand, independently of the code.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests._tracking_movies import D, lattice, render, scramble, t1_movie
from tissuestress.junctions import t1_rules, tracking

FLANKS = {(1, 3): 5.0, (1, 4): 5.0, (2, 3): 5.0, (2, 4): 5.0}
# a ring of outer cells 5..8 keeps every cell present and gives them other neighbours
RING = {(1, 5): 5.0, (2, 6): 5.0, (3, 7): 5.0, (4, 8): 5.0, (5, 7): 5.0, (6, 8): 5.0}
OLD, NEW = (1, 2), (3, 4)


def history(*frames):
    """Frames from codes: 'o' old junction (1-2), 'n' new (3-4), '.' neither (four-fold),
    'f' new one flickering at 0.5 px; flank contacts and the ring always hold."""
    out = []
    for c in frames:
        f = {**FLANKS, **RING}
        if c == "o":
            f[OLD] = 4.0
        elif c == "n":
            f[NEW] = 4.0
        elif c == "f":
            f[NEW] = 0.5
        out.append(f)
    return out


def run(frames, parents=None, **kw):
    """t1_rules.exchanges on a contact history; parents {daughter: (mother, first index)}."""
    rows, tr = [], []
    parents = parents or {}
    for u, f in enumerate(frames):
        cells = sorted({c for p in f for c in p})
        for (a, b), ln in f.items():
            rows.append((u, min(a, b), max(a, b), 0.0, 0.0, 0.0, ln, True))
        tr.extend((u, c, parents.get(c, (0, 0))[0]) for c in cells)
    pairs = pd.DataFrame(rows, columns=["index", "cell_i", "cell_j", "x", "y", "angle",
                                        "length", "interior"]).sort_values(["index", "cell_i"])
    tracks = pd.DataFrame(tr, columns=["index", "id", "parent"])
    cf = t1_rules.ContactFrames(pairs.reset_index(drop=True), tracks, len(frames))
    return t1_rules.exchanges(cf, **kw)


def test_plain_t1_with_a_long_four_fold_phase():
    ev = run(history(*"ooo" + "." * 40 + "nnnn"))
    assert len(ev) == 1
    e = ev.iloc[0]
    assert (e.lost_i, e.lost_j, e.gained_i, e.gained_j) == (1, 2, 3, 4)
    assert (e.index_lost, e.index_gained, e.n_flanks) == (3, 43, 4)
    # the delay limit: a 40-frame four-fold phase is longer than 39
    assert len(run(history(*"ooo" + "." * 40 + "nnnn"), max_delay=39)) == 0


def test_compound_t1_three_flanks():
    frames = history(*"ooo...nnnn")
    for f in frames[4:]:  # a neighbouring exchange takes the contact 2-3 away at frame 4
        del f[(2, 3)]
    ev = run(frames)
    assert len(ev) == 1 and ev.iloc[0].n_flanks == 3
    assert len(run(frames, min_flanks=4)) == 0


def test_two_flank_contacts_lost_is_no_t1():
    frames = history(*"ooo...nnnn")
    for f in frames[4:]:
        del f[(2, 3)], f[(1, 4)]
    assert len(run(frames)) == 0


def test_two_equal_compound_gains_of_one_loss_the_lower_ids_win():
    """Loss of 1-2 (common neighbour 3; 5 touches 1 only, 6 touches 2 only); after two
    four-fold frames 3-5 and 3-6 appear together, each with three flank contacts: one loss
    serves one T1, the tie goes to the lower ids (3, 5); 3-6 stays a plain gain."""
    base = {(1, 3): 5.0, (2, 3): 5.0, (1, 5): 5.0, (2, 6): 5.0}
    frames = [{**base, (1, 2): 4.0}] * 3 + [dict(base)] * 2 + \
        [{**base, (3, 5): 4.0, (3, 6): 4.0}] * 4
    ev = run(frames)
    assert len(ev) == 1
    e = ev.iloc[0]
    assert (e.lost_i, e.lost_j, e.gained_i, e.gained_j) == (1, 2, 3, 5)
    assert (e.index_lost, e.index_gained, e.n_flanks) == (3, 5, 3)
    assert ev.attrs["n_gained"] == 2


def test_sub_pixel_flicker_of_the_new_contact_is_no_gain():
    # the new contact shows for two frames at 0.5 px, then for good: one T1 at the real gain,
    # its four-fold phase counted from the first loss
    ev = run(history(*"ooo..ff...nnnn"))
    assert len(ev) == 1
    assert (ev.iloc[0].index_lost, ev.iloc[0].index_gained) == (3, 10)
    # a gain that lasts two frames (at full length) is no gain with persist = 3 ...
    assert len(run(history(*"ooo..nn.....")[:-1] + history("o"))) == 0
    # ... and is one with persist = 2
    assert len(run(history(*"ooo..nn....."), persist=2)) == 1


def test_old_contact_back_briefly_keeps_the_first_loss_settled_return_cancels_it():
    ev = run(history(*"ooo..o...nnnn"))  # one frame back: flicker
    assert len(ev) == 1 and ev.iloc[0].index_lost == 3
    ev = run(history(*"ooo..ooo...nnnn"))  # three frames back: the loss at 8 is the one
    assert len(ev) == 1 and ev.iloc[0].index_lost == 8


def test_reversed_t1_is_reported_and_a_repeat_without_reverse_is_not():
    ev = run(history(*"ooo.nnnn.oooo.nnnn"))
    assert [(e.lost_i, e.lost_j) for e in ev.itertuples()] == [OLD, NEW, OLD]
    # the new contact lost and regained while the old one shows for one frame only
    ev = run(history(*"ooo.nnnn.o.nnnn"))
    assert len(ev) == 1


def test_division_between_loss_and_gain_names_the_mother():
    frames = history(*"ooo...nnnn")
    # cell 3 divides at frame 4 into 9 (keeps 1-3, 3-7) and 10 (keeps 2-3, gains 3-4)
    for u in range(4, len(frames)):
        f = frames[u]
        del f[(1, 3)], f[(2, 3)], f[(3, 7)]
        f.update({(1, 9): 5.0, (9, 7): 5.0, (2, 10): 5.0, (9, 10): 5.0})
        if (3, 4) in f:
            del f[(3, 4)]
            f[(4, 10)] = 4.0
    ev = run(frames, parents={9: (3, 4), 10: (3, 4)})
    assert len(ev) == 1
    e = ev.iloc[0]
    assert (e.lost_i, e.lost_j, e.gained_i, e.gained_j) == (1, 2, 3, 4)


def test_rendered_four_fold_vertex_held_for_twenty_frames():
    """A real image: two cells pulled apart, 20 frames of an exact four-fold vertex, then the
    other two cells pushed together; ids scrambled in every frame."""
    base = lattice()
    c = np.array([60.5, 80.5])  # a pixel corner: the 4-fold vertex is exact in the image
    base = base[np.hypot(*(base - c).T) > 0.8 * D]
    a = 0.5 * D
    e1, e2 = np.array([-1.0, -1.0]) / np.sqrt(2), np.array([-1.0, 1.0]) / np.sqrt(2)

    def quart(r_ij, r_kl):
        return np.array([c + r_ij * e1, c - r_ij * e1, c + r_kl * e2, c - r_kl * e2])

    quads = [quart(0.8 * a, 1.2 * a)] * 3 + [quart(a, a)] * 20 + [quart(1.2 * a, 0.8 * a)] * 4
    movie = np.stack([render(np.vstack([q, base])) for q in quads])
    scr, truth = scramble(movie, seed=7)
    tr = tracking.track(scr)
    t1 = tracking.t1_events(tr)
    assert len(t1) == 1
    r = t1.iloc[0]
    assert (r.frame_before, r.frame_lost, r.frame) == (2, 3, 23)
    assert not r.compound and not r.uncertain
    ids = tr.tracks.set_index(["index", "id"])["label"]
    names = {int(truth[2][ids.loc[(2, v)]]) for v in (r.lost_i, r.lost_j)}
    assert names == {1, 2}
    assert len(tracking.t1_events(tr, max_delay=10)) == 0


@pytest.mark.parametrize("kw", [{"persist": 0}, {"max_delay": -1}, {"min_flanks": 2},
                                {"min_flanks": 5}, {"min_length": -1.0}])
def test_bad_rule_parameters(kw):
    movie = np.stack([render(lattice())] * 2)
    with pytest.raises(ValueError):
        tracking.t1_events(movie, **kw)


def test_link_confidence_collapse_flags_the_frame_and_marks_its_t1s_uncertain():
    """Cells jump by up to 0.7 diameters in random directions between frames 3 and 4 (a
    shuffle no neighbour-based prediction can follow): frame 4 is flagged, a T1 completed
    across it is uncertain; the quiet frames around are not flagged."""
    base = lattice(jitter=0.3, seed=3)
    frames, (i, j, k, l) = t1_movie(n_frames=8, flip_at=(2, 5), base=base)
    rng = np.random.default_rng(4)
    jump = rng.normal(0, 0.35 * D, base.shape)
    jump[[i - 1, j - 1, k - 1, l - 1]] = 0.0  # the quartet itself stays put
    seeds = [p if t < 4 else p + jump for t, p in enumerate(frames)]
    movie = np.stack([render(p) for p in seeds])
    scr, truth = scramble(movie, seed=5)
    tr = tracking.track(scr)
    q = tr.frame_quality
    assert q["flagged"].tolist() == [False, False, False, False, True, False, False, False]
    assert q.loc[4, "unsure"] > 0.15 and (q.loc[1:3, "unsure"] < 0.05).all()
    quiet = tracking.track(scramble(np.stack([render(p) for p in frames]), seed=5)[0])
    assert not quiet.frame_quality["flagged"].any()
    t1 = tracking.t1_events(quiet)
    assert len(t1) == 1 and not t1["uncertain"].any()
    t1 = tracking.t1_events(tr)
    across = (t1["frame_before"] < 4) & (t1["frame"] >= 4)
    assert across.any() and t1.loc[across, "uncertain"].all()
    assert not t1.loc[~across, "uncertain"].any()
    assert t1.attrs["uncertain_frames"] == [4]


def test_frame_quality_has_a_row_for_an_empty_frame():
    movie = np.stack([render(lattice())] * 4)
    movie[2] = 0  # a frame without cells (a failed segmentation)
    tr = tracking.track(movie)
    q = tr.frame_quality
    assert q["index"].tolist() == [0, 1, 2, 3] and q["n_interior"].iloc[2] == 0
    assert not q["flagged"].iloc[2] and np.isnan(q["confidence"].iloc[2])
    assert len(tracking.t1_events(tr)) == 0
