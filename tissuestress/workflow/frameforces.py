"""Force inference of a movie's frames, chained in time and run beside the junction graphs.

Each frame's Bayesian force inference (:func:`tissuestress.stress.forces.infer`) takes the
frame before it as its start: the previous tensions, carried by cell pair, are its prior mean
on a tracked movie, and the previous mu is the warm start of its ABIC search
(:class:`ForcesInOrder`). The chain runs in a second process while this one extracts the
graphs (:class:`ForceJob`, on :class:`tissuestress.util.fork.Stream`). Where no tension can
be carried at 60 % of the frames (fewer than half of that frame's junctions have the cell pair
of a junction of the frame before: the cells are not tracked, or the frame before is empty),
the chain is cut in two there (:func:`split_frame`), and each part runs in its own process:
the cut costs only the warm start of one frame's mu search. A tracked movie's chain is never cut, because its
tensions are carried from frame to frame. The cut depends on the frames only, never on the
machine: forked, serial and threaded runs give the same tensions.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from tissuestress.stress import forces as _forces
from tissuestress.util import fork
from tissuestress.util.progress import progress_bar

__all__ = ["FORCE_COLUMNS", "CARRIED_FRACTION", "FIRST_CHAIN", "FORCES_AHEAD", "frame_forces", "time_prior",
           "ForcesInOrder", "FrameForces", "ChainStep", "split_frame", "shares_cell_pairs",
           "force_record", "ForceJob"]

#: Per-frame columns added by force inference (``Options.forces``), see :func:`force_record`.
FORCE_COLUMNS = ("sigma_fi_xx", "sigma_fi_yy", "sigma_fi_xy", "sigma_fi_xy_std", "fi_mu",
                 "fi_abic_edge", "fi_residual", "fi_n_tensions", "fi_message", "fi_chain_start")


#: Least fraction of a frame's junctions with a tension carried from the frame before for
#: the carried tensions to be its prior (:func:`time_prior`); the chain's cut
#: (:func:`shares_cell_pairs`) uses the same rule, so a cut frame never loses a prior.
CARRIED_FRACTION = 0.5


def frame_forces(graph, prior=None, start_mu=None):
    """Force inference of one frame's junction graph, or None when it has no junction.

    Parameters
    ----------
    graph : tissuestress.junctions.graph.JunctionGraph
    prior : (E,) array or None
        Prior mean tension of each junction (see :func:`time_prior`), None: uniform.
    start_mu : float or None
        Warm start of the ABIC search (the previous frame's mu).

    Returns
    -------
    tissuestress.stress.forces.ForceResult or None
    """
    if not graph.n_edges:
        return None
    return _forces.infer(graph, warn=False, prior_tension=prior, start_mu=start_mu)


def time_prior(graph, previous_cells, previous_forces):
    """(prior tensions or None, start mu or None) of a frame from the frame before.

    Parameters
    ----------
    graph : tissuestress.junctions.graph.JunctionGraph
        This frame's graph.
    previous_cells : (E', 2) int array or None
        The previous frame's ``edge_cells``.
    previous_forces : tissuestress.stress.forces.ForceResult or None
        The previous frame's force inference.

    Returns
    -------
    prior : (E,) array or None
        The previous tensions carried by cell pair
        (:func:`tissuestress.stress.forces.carry_tensions`) when at least half of this
        frame's junctions have a cell pair of the previous frame (a tracked movie), else None.
    start_mu : float or None
        The previous mu (the warm start of the ABIC search, which checks its bracket and
        falls back to the grid).
    """
    pf = previous_forces
    if pf is None or not graph.n_edges or not np.isfinite(pf.tension).any():
        return None, None
    start = float(pf.mu) if np.isfinite(pf.mu) and pf.mu > 0 else None
    prior = _forces.carry_tensions(previous_cells, pf.tension, graph.edge_cells)
    tracked = np.isfinite(prior).sum() >= CARRIED_FRACTION * graph.n_edges  # else: mu only
    return (prior if tracked else None), start


class ForcesInOrder:
    """Force inference frame after frame, each frame's prior and warm start from the one
    before (:func:`time_prior`), as a stateful callable ``step(graph) -> ForceResult or
    None`` called on the frames in order.

    Attributes
    ----------
    fresh : bool
        The last frame took nothing from the frame before (no carried tensions, no mu warm
        start: the first frame, or one after a frame without a result) and has junctions.
    """

    def __init__(self, previous=(None, None)):
        self.previous = previous  # (edge_cells, ForceResult) of the last frame
        self.fresh = False

    def __call__(self, graph):
        prior, start = time_prior(graph, *self.previous)
        self.fresh = bool(graph.n_edges) and prior is None and start is None
        fres = frame_forces(graph, prior, start)
        self.previous = (graph.edge_cells, fres)
        return fres


@dataclass(frozen=True)
class FrameForces:
    """One frame's force inference as :class:`ForceJob` returns it.

    Attributes
    ----------
    record : dict
        Its :data:`FORCE_COLUMNS` (:func:`force_record`).
    tension : (E,) float64 array or None
        One tension per junction of the frame's graph (mean 1), None without junctions.
    result : tissuestress.stress.forces.ForceResult or None
        The whole result, only when the job keeps them (``keep_results``).
    """

    record: dict
    tension: np.ndarray | None
    result: object = None


class ChainStep:
    """:class:`ForcesInOrder` answering :class:`FrameForces` (what a chain's process sends
    back: the whole result only with ``keep_results``, else the record and the tensions);
    ``previous``: ``(edge_cells, ForceResult)`` of the frame before the first one, if any."""

    def __init__(self, length_scale: float, keep_results: bool, previous=(None, None)):
        self.step = ForcesInOrder(previous)
        self.length_scale = float(length_scale)
        self.keep = bool(keep_results)

    def __call__(self, graph) -> FrameForces:
        fres = self.step(graph)
        record = force_record(fres, self.length_scale, chain_start=self.step.fresh)
        return FrameForces(record, None if fres is None else fres.tension,
                           fres if self.keep else None)


#: Where the chain may be cut (:func:`split_frame`), as a fraction of the frames. The second
#: part can start only once the graphs have reached its first frame, and a growing tissue's
#: later frames cost more (WT3: 1,500 cells at the end against 870 at the start), so the
#: first part takes more than half for the two to end together.
FIRST_CHAIN = 0.6


def split_frame(n_frames: int) -> int | None:
    """Position (0-based, in the order processed) at which :class:`ForceJob` may start a
    second chain, ``ceil(FIRST_CHAIN * n)``, or None for fewer than 2 frames."""
    n = int(n_frames)
    return min(math.ceil(FIRST_CHAIN * n), n - 1) if n > 1 else None


def shares_cell_pairs(previous_cells, cells) -> bool:
    """True when at least half of the junctions ``cells`` ((E, 2) cell ids) have the cell pair
    of a junction in ``previous_cells`` ((E', 2)): a tracked movie, on which
    :func:`time_prior` may carry tensions (it needs at least half with a carried tension)."""
    cells = np.asarray(cells).reshape(-1, 2)
    if not len(cells) or previous_cells is None or not len(previous_cells):
        return False
    hit = _forces.carry_tensions(previous_cells, np.ones(len(previous_cells)), cells)
    return bool(np.isfinite(hit).sum() >= CARRIED_FRACTION * len(cells))


def force_record(fres, length_scale: float, chain_start: bool = False) -> dict:
    """The :data:`FORCE_COLUMNS` of one frame (``frames.csv``) from its force inference.

    Parameters
    ----------
    fres : tissuestress.stress.forces.ForceResult or None
        None: the frame has no junction (NaN numbers, message "no junctions").
    length_scale : float
        Length unit per pixel (µm, or 1 for pixels): the stress is the mean tension per
        length unit, the per-pixel value divided by it.
    chain_start : bool
        The frame took nothing from the frame before (``fi_chain_start``: uniform prior and
        a full ABIC search; :attr:`ForcesInOrder.fresh`).

    Returns
    -------
    dict
    """
    ps = float(length_scale)
    st = fres.stress / ps if fres is not None else np.full((2, 2), np.nan)
    sd = fres.stress_std / ps if fres is not None else np.full((2, 2), np.nan)
    return {
        "sigma_fi_xx": float(st[0, 0]), "sigma_fi_yy": float(st[1, 1]),
        "sigma_fi_xy": float(st[0, 1]), "sigma_fi_xy_std": float(sd[0, 1]),
        "fi_mu": float(fres.mu) if fres is not None else float("nan"),
        # "upper" / "lower": ABIC lowest at that end of the mu range (its rule applied)
        "fi_abic_edge": fres.abic_edge if fres is not None else "",
        "fi_residual": float(fres.residual) if fres is not None else float("nan"),
        "fi_n_tensions": int(fres.n_tensions) if fres is not None else 0,
        "fi_message": "; ".join(([fres.message] if fres is not None and fres.message
                                 else []) + (list(fres.warnings) if fres is not None
                                             else ["no junctions"])),
        "fi_chain_start": bool(chain_start),
    }


#: Frames sent to a :class:`ForceJob` whose answers may be outstanding before :meth:`ForceJob.put`
#: waits for one (the graphs wait, pickled, in the pipes: about 0.4 MB per 1,400 cells).
FORCES_AHEAD = 64


class ForceJob:
    """The force inference of a movie's frames in second processes: one chain of
    :class:`ChainStep` in a :class:`tissuestress.util.fork.Stream`, cut in two at
    :func:`split_frame` when no tension can be carried there (:func:`shares_cell_pairs` of
    that frame and the one before is False: an untracked movie, or an empty frame before),
    the second part in its own process (serially, with the same answers, when forking is
    off).

    Parameters
    ----------
    n_frames : int
        How many graphs :meth:`put` will send (it fixes where the chain may be cut).
    length_scale : float
        Length unit per pixel, for the records' stress (:func:`force_record`).
    keep_results : bool
        Answer the whole :class:`tissuestress.stress.forces.ForceResult` of each frame
        (memory grows with the frames), not only its record and tensions.

    Attributes
    ----------
    starts : list of int
        Positions (in the order of :meth:`put`) at which a process's chain starts.
    """

    def __init__(self, n_frames: int, length_scale: float = 1.0, keep_results: bool = False):
        self.split = split_frame(n_frames)
        self.length_scale, self.keep = float(length_scale), bool(keep_results)
        self.streams: list = []
        self.answers: list[deque] = []
        self.order: deque = deque()  # the stream of each graph whose answer is not taken
        self.starts: list[int] = []
        self.n_put = 0
        self._last_cells = None

    def put(self, graph) -> None:
        """Send the next frame's graph; waits only while more than :data:`FORCES_AHEAD`
        answers are outstanding (their answers are kept for :meth:`next`)."""
        i = self.n_put
        if not self.streams or (i == self.split
                                and not shares_cell_pairs(self._last_cells, graph.edge_cells)):
            self.streams.append(fork.Stream(ChainStep(self.length_scale, self.keep)))
            self.answers.append(deque())
            self.starts.append(i)
        k = len(self.streams) - 1
        self.streams[k].put(graph)
        self.order.append(k)
        self._last_cells = graph.edge_cells
        self.n_put += 1
        while self._outstanding() > FORCES_AHEAD:
            self._wait_one()

    def _outstanding(self) -> int:
        for k, st in enumerate(self.streams):
            self.answers[k].extend(st.poll())
        return len(self.order) - sum(len(a) for a in self.answers)

    def _wait_one(self) -> None:
        """Wait for the answer of the earliest frame whose answer is not in yet."""
        arrived = [len(a) for a in self.answers]
        for k in self.order:
            if arrived[k]:
                arrived[k] -= 1
                continue
            self.answers[k].append(self.streams[k].get())
            return

    def next(self, wait: bool = True):
        """``(True, answer)`` of the earliest frame not taken yet, or ``(False, None)`` when
        it is not in and ``wait`` is False."""
        for k, st in enumerate(self.streams):
            self.answers[k].extend(st.poll())
        if not self.order:
            raise RuntimeError("no force answer is due")
        k = self.order[0]
        if not self.answers[k]:
            if not wait:
                return False, None
            self.answers[k].append(self.streams[k].get())
        self.order.popleft()
        return True, self.answers[k].popleft()

    def results(self, progress: bool = False) -> list:
        """Every answer not taken yet, in frame order (waits; with ``progress``, a bar over
        the frames still due); the processes then end."""
        out = []
        while self.order:  # the answers in already
            ok, fres = self.next(wait=False)
            if not ok:
                break
            out.append(fres)
        due = range(len(self.order))
        if progress and len(due):  # a bar only when something is still being inferred
            due = progress_bar(due, desc="force inference", unit="frame", initial=len(out),
                               total=len(out) + len(due))
        out += [self.next()[1] for _ in due]
        for st in self.streams:
            st.close()
        return out

    def cancel(self) -> None:
        """Stop the processes and forget the answers."""
        for st in self.streams:
            st.cancel()
        self.order.clear()
