"""Greedy-exchange smoothing of a trajectory around a hand-placed point.

In the manner of Sethi and Jain: each frame in a window may swap its point for
another member of its stored N-set whenever that lowers the trajectory's total
path deviation; swaps are made best first until none lowers it. Fixed points
(placed by hand) never move.
"""
from __future__ import annotations

import math

import numpy as np

from fantrack.method.evaluation import ZERO_MOTION
from fantrack.record import TX, TY

__all__ = ["triple_deviation", "path_deviation", "smooth_trajectory", "SmoothingSchedule",
           "join_backwards", "JOIN_PX"]


def triple_deviation(a, b, c, w1, w2, v0):
    """Deviation of the step b -> c from the step a -> b.

    w1 (1 - cos) + w2 (1 - 2 sqrt(d1 d2) / (d1 + d2)) with d1 = |b - a|,
    d2 = |c - b|. The zero-motion cases follow the evaluation function:
    (w1 + w2) minus its motion part, so a point at rest that stays at rest
    deviates by 0 and a start or stop deviates in proportion to the speed
    relative to ``v0``. NaN when any point is NaN.

    Examples
    --------
    >>> triple_deviation((0, 0), (1, 0), (2, 0), 0.5, 0.5, 12.0), triple_deviation((0, 0), (1, 0), (1, 1), 0.5, 0.5, 12.0)
    (0.0, 0.5)
    """
    e1x, e1y = b[0] - a[0], b[1] - a[1]
    e2x, e2y = c[0] - b[0], c[1] - b[1]
    d1 = math.hypot(e1x, e1y)
    d2 = math.hypot(e2x, e2y)
    if d1 > ZERO_MOTION and d2 > ZERO_MOTION:
        cos = (e1x * e2x + e1y * e2y) / (d1 * d2)
        return w1 * (1.0 - cos) + w2 * (1.0 - 2.0 * math.sqrt(d1 * d2) / (d1 + d2))
    if d1 > ZERO_MOTION:
        return w1 + w2 * d1 / v0
    if d2 > ZERO_MOTION:
        return (w1 + w2) * d2 / v0
    if math.isnan(d1) or math.isnan(d2):
        return math.nan
    return 0.0


def path_deviation(points, w1=0.5, w2=0.5, v0=12.0):
    """Total deviation of a trajectory: the sum over interior frames.

    Parameters
    ----------
    points : array_like, shape (T, 2)
        (x, y) per frame; triples touching a NaN are left out.

    Examples
    --------
    >>> float(path_deviation([(0, 0), (1, 0), (2, 0), (2, 1)]))
    0.5
    """
    p = np.asarray(points, dtype=np.float64)
    total = 0.0
    for k in range(1, len(p) - 1):
        d = triple_deviation(p[k - 1], p[k], p[k + 1], w1, w2, v0)
        if not math.isnan(d):
            total += d
    return total


def smooth_trajectory(points, alternatives, fixed, start, stop, w1=0.5, w2=0.5, v0=12.0):
    """Greedy exchange over frames ``start`` to ``stop - 1``.

    Parameters
    ----------
    points : ndarray, shape (T, 2)
        The trajectory (x, y); not modified.
    alternatives : sequence of ndarray, length T, each of shape (n_k, 2)
        Each frame's N-set; a frame may take any of its members.
    fixed : ndarray of bool, shape (T,)
        Frames whose point never moves (hand-placed points).
    start, stop : int
        The window of frames that may change.
    w1, w2, v0 : float
        Weights and speed scale of :func:`triple_deviation`.

    Returns
    -------
    smoothed : ndarray, shape (T, 2)
    swapped : list of int
        Frames whose point changed.

    Examples
    --------
    >>> track = np.array([(0.0, 0.0), (1.0, 0.0), (2.0, 3.0), (3.0, 0.0), (4.0, 0.0)])
    >>> alternatives = [np.empty((0, 2))] * 2 + [np.array([(2.0, 3.0), (2.0, 0.0)])] + [np.empty((0, 2))] * 2
    >>> fixed = np.array([True, False, False, False, True])
    >>> smoothed, swapped = smooth_trajectory(track, alternatives, fixed, 0, 5)
    >>> smoothed[2].tolist(), swapped
    ([2.0, 0.0], [2])
    """
    p = np.array(points, dtype=np.float64)
    pts = [tuple(row) for row in p]
    n_frames = len(pts)
    start, stop = max(start, 0), min(stop, n_frames)

    def local_cost(k, candidate):
        saved = pts[k]
        pts[k] = candidate
        cost = 0.0
        for c in (k - 1, k, k + 1):
            if 1 <= c < n_frames - 1:
                d = triple_deviation(pts[c - 1], pts[c], pts[c + 1], w1, w2, v0)
                if not math.isnan(d):
                    cost += d
        pts[k] = saved
        return cost

    options = {}
    for k in range(start, stop):
        alts = np.asarray(alternatives[k], dtype=np.float64).reshape(-1, 2)
        if not fixed[k] and len(alts) > 1 and not math.isnan(pts[k][0]):
            options[k] = [tuple(a) for a in alts]
    swapped = set()
    # Each accepted swap lowers the total strictly, so this ends; the bound only
    # guards against float ties that could otherwise flip back and forth.
    for _ in range(10 * sum(len(o) for o in options.values()) + 1):
        best = None
        for k, alts in options.items():
            here = local_cost(k, pts[k])
            for a in alts:
                if a == pts[k]:
                    continue
                gain = here - local_cost(k, a)
                if gain > 1e-12 and (best is None or gain > best[0]):
                    best = (gain, k, a)
        if best is None:
            break
        _, k, a = best
        pts[k] = a
        swapped.add(k)
    return np.array(pts, dtype=np.float64).reshape(p.shape), sorted(swapped)


class SmoothingSchedule:
    """When to smooth around the points a person placed, and doing it.

    A point placed in frame m is smoothed over frames m - w .. m + w
    (w = ``smooth_window``) once frame m + w exists, or at the end of the run;
    each frame of that span may take another member of its N-set.

    Parameters
    ----------
    params : fantrack.Params
        ``smooth_window``, ``smooth_w1``, ``smooth_w2`` and the speed scale.

    Examples
    --------
    >>> from fantrack import Params
    >>> s = SmoothingSchedule(Params(smooth_window=3))
    >>> s.add(0, 8)
    >>> s.pending
    [(0, 8)]
    """

    def __init__(self, params):
        self.window = params.smooth_window
        self._weights = (params.smooth_w1, params.smooth_w2, params.speed_scale)
        self.pending = []          # (point index, frame index of a manual point)

    def add(self, j, frame_index):
        """Point j was placed by hand in frame ``frame_index``."""
        self.pending.append((j, frame_index))

    def run_due(self, history, final):
        """Smooth every pending span whose later half exists (all when ``final``).

        Swaps go into ``history`` through its ``take_row``.

        Returns
        -------
        list of int
            Points whose latest frame now stands at another N-set member.
        """
        w = self.window
        last = len(history) - 1
        due = [(j, m) for j, m in self.pending if final or m + w <= last]
        if not due:
            return []
        self.pending = [e for e in self.pending if e not in due]
        if w == 0:
            return []
        moved = []
        for j, m in due:
            start, stop = max(0, m - w), min(last, m + w) + 1
            tracked, placed, nsets = history.span(j, start, stop)
            smoothed, swapped = smooth_trajectory(tracked, [ns[:, TX:TY + 1] for ns in nsets],
                                                  placed, 0, len(tracked), *self._weights)
            for i in swapped:
                row = int(np.argmin(np.hypot(*(nsets[i][:, TX:TY + 1] - smoothed[i]).T)))
                history.take_row(start + i, j, row)
                if start + i == last:
                    moved.append(j)
        return moved


#: Backward and forward trajectories within this many px agree: they join there.
JOIN_PX = 2.0


def join_backwards(history, j, placed_at, backward):
    """Mend point j before the frame a person placed it in, from a backward run.

    Going back from frame ``placed_at``, each earlier frame takes the backward
    run's position until the two trajectories agree (within JOIN_PX), the
    backward run has no match, or a frame holds a point placed by hand.

    Parameters
    ----------
    history : fantrack.tracking.history.History
    j : int
    placed_at : int
    backward : fantrack.Result
        One point tracked from ``placed_at`` back: its frame k is frame
        ``placed_at - k``.

    Returns
    -------
    int
        Frames mended (status CORRECTED).

    Examples
    --------
    Tracking had the point drift 3 px a frame from frame 1 on; a person
    placed it in frame 5 (at x = 22), and tracking back from there found it
    at x = 10 in every earlier frame, where the forward run had it from frame
    1 back:

    >>> from fantrack import Params, Result, Status
    >>> from fantrack.tracking.history import History
    >>> from fantrack.record import FrameRecord
    >>> h = History(1, keep_nsets=2, horizon=6)
    >>> for t in range(6):
    ...     h.append(FrameRecord.placed([(10.0 + 3 * max(t - 1, 0), 5.0)]))
    >>> back = Result(np.array([[[10.0, 5.0]]] * 6), np.full((6, 1), Status.TRACKED, np.int8),
    ...               np.ones((6, 1)), np.ones((6, 1)), ("p0",), Params())
    >>> for t in range(1, 5):                   # they were tracked, not placed
    ...     h.frame(t).status[0] = Status.TRACKED
    >>> join_backwards(h, 0, 5, back), [float(h.frame(t).reported[0, 0]) for t in range(6)]
    (3, [10.0, 10.0, 10.0, 10.0, 10.0, 22.0])
    """
    from fantrack.status import Status
    mended = 0
    for k in range(1, backward.n_frames):
        t = placed_at - k
        if backward.status[k, 0] not in (Status.TRACKED, Status.CORRECTED):
            break
        forward = history.frame(t)
        if forward.status[j] == Status.MANUAL:
            break
        b = backward.points[k, 0]
        f = forward.reported[j]
        if np.all(np.isfinite(f)) and math.hypot(*(b - f)) <= JOIN_PX:
            break
        history.revise(t, j, Status.CORRECTED, b, backward.phi[k, 0], backward.score[k, 0],
                       backward.reference_phi[k, 0])
        mended += 1
    return mended
