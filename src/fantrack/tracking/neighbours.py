"""A point's nearest neighbours where it started, and whether it has left them.

Without a group or links a point has nothing it is checked against but its own
match, and a point that slid onto the background or another body matches
there with full confidence (the wrist that stays on a shirt's edge while the
arm swings on). Yet the points placed nearest to it usually stay near it: a
wrist within about a forearm of its elbow, a leg tip within a leg of its fly.
So each point keeps its NEAREST neighbours of the start and their distances
then; a matched point now more than ``Params.stray_ratio`` times as far from
every one of them that is confident has strayed. It is doubtful, whatever its
own match says: searched for again and, with ``on_lost`` given, asked about.

The ratio is loose on purpose: limbs swing, bodies turn and come nearer to
the camera, and a point is only doubted when it has clearly left all of them
(on the benchmark's tuning seeds, a ratio of 2 flagged a fifth of the
point-frames more than 8 px off and none within 8 px). Points with a group or
links are left to those, which say more.
"""
from __future__ import annotations

import math

import numpy as np

from fantrack.method.confidence import confidence_of

__all__ = ["Neighbours", "NEAREST", "NEIGHBOUR_CONFIDENT", "SAME_PLACE", "CHECK_EVERY"]

#: How many of a point's nearest neighbours of the start it is checked against.
NEAREST = 2
#: Neighbours at least this confident count (those less so may have strayed themselves).
NEIGHBOUR_CONFIDENT = 0.5
#: Points nearer than this (px) at the start are not each other's neighbours.
SAME_PLACE = 1.0
#: The points are tested every this many frames: a point strays over tens of
#: frames (the long runner's wrist took about 20 to double its distance), and
#: a test through NumPy every frame took the speed benchmark's frame step to
#: 1.7 times its time, every 4th frame to 1.15 times (this way, 1.03).
CHECK_EVERY = 8


class Neighbours:
    """Each point's nearest neighbours at the start and what they say of it.

    Parameters
    ----------
    start : ndarray, shape (J, 2)
        (x, y) of every point where tracking starts; NaN for a point that has
        none (it neither has nor is a neighbour).
    ratio : float
        ``Params.stray_ratio``; 0 turns the check off.
    checked : ndarray of bool, shape (J,), optional
        The points to check (default all): those with a group or links are
        left out by the tracker.

    Examples
    --------
    >>> from fantrack.record import FrameRecord
    >>> n = Neighbours(np.array([(0.0, 0.0), (10.0, 0.0), (0.0, 12.0)]), 2.0)
    >>> n.nearest.tolist()                   # by distance, nearest first
    [[1, 2], [0, 2], [0, 1]]
    >>> now = FrameRecord.placed([(0.0, 0.0), (14.0, 3.0), (0.0, 40.0)])
    >>> n.strayed(np.arange(3), now).tolist()   # 3.3 and 2.5 times as far as at the start
    [False, False, True]
    """

    def __init__(self, start, ratio, checked=None):
        start = np.asarray(start, dtype=np.float64)
        n = len(start)
        self.ratio = float(ratio)
        gaps = np.hypot(start[:, None, 0] - start[None, :, 0],
                        start[:, None, 1] - start[None, :, 1])
        # (A point placed on another, nearer than SAME_PLACE, gives no distance
        # to compare with.)
        gaps[~np.isfinite(gaps) | (gaps < SAME_PLACE)] = np.inf
        k = min(NEAREST, max(n - 1, 0))
        #: (J, k) each point's nearest neighbours at the start, nearest first
        #: (-1 where it has fewer).
        self.nearest = np.argsort(gaps, axis=1, kind="stable")[:, :k].astype(np.intp)
        distance = np.take_along_axis(gaps, self.nearest, axis=1)
        self.nearest[~np.isfinite(distance)] = -1
        # The quick test's (point, neighbour, squared distance it may reach)
        # triples as Python numbers: for a few points a loop over them is
        # quicker than any NumPy expression.
        limit_sq = distance * distance * (self.ratio * self.ratio)
        # (Each neighbour by its x's index in the flattened (J, 2) positions.)
        self._pairs = [[(2 * int(self.nearest[j, c]), float(limit_sq[j, c])) for c in range(k)
                        if self.nearest[j, c] >= 0] for j in range(n)]
        has = np.isfinite(start).all(axis=1) & (self.nearest >= 0).any(axis=1)
        if checked is not None:
            has &= np.asarray(checked, dtype=bool)
        self._checked = has.tolist()
        # Points found strayed when last tested (and as bytes, for ``known``).
        self._strayed = np.zeros(n, dtype=bool)
        self._strayed_bytes = self._strayed.view(np.uint8)
        self._none = np.zeros(n, dtype=np.uint8)
        self._none.flags.writeable = False
        #: Whether any point is checked at all.
        self.any = self.ratio > 0 and bool(has.any())

    def strayed(self, points, record, frame_index=0):
        """Which of the matched ``points`` (intp (A,)) lie more than ``ratio``
        times their start distance from every confident neighbour that has a
        position in ``record`` (a ``fantrack.tracking.history.FrameRecord``) and have one
        such neighbour at least: bool (A,).

        They are tested in frames whose ``frame_index`` is a multiple of
        CHECK_EVERY; the frames between keep what the last test found
        (until :meth:`forget`).
        """
        points = np.asarray(points, dtype=np.intp)
        if not self.any or len(points) == 0:
            return np.zeros(len(points), dtype=bool)
        if frame_index % CHECK_EVERY:
            if not np.count_nonzero(self._strayed):
                return np.zeros(len(points), dtype=bool)
            return self._strayed[points]
        where = record.reported.ravel().tolist()
        out = self._far_from_all(where, points)
        if np.count_nonzero(out):
            # The exact test, of those far from all: only neighbours that are
            # confident and have a position count.
            status, phi = record.status.tolist(), record.phi.tolist()
            likeness = record.reference_phi.tolist()
            for a in np.flatnonzero(out).tolist():
                j = 2 * int(points[a])
                x, y = where[j], where[j + 1]
                far = [(where[k] - x) ** 2 + (where[k + 1] - y) ** 2 > limit
                       for k, limit in self._pairs[j // 2]
                       if math.isfinite(where[k]) and math.isfinite(where[k + 1])
                       and confidence_of(status[k // 2], phi[k // 2], likeness[k // 2])
                       >= NEIGHBOUR_CONFIDENT]
                out[a] = len(far) > 0 and all(far)
        self._strayed[points] = out
        return out

    def known(self, frame_index=0):
        """What :meth:`strayed` finds of every point in frame ``frame_index``
        without testing, as uint8 (J,) (1: strayed; read it only), or None in
        a frame it tests."""
        if not self.any:
            return self._none
        return None if frame_index % CHECK_EVERY == 0 else self._strayed_bytes

    def forget(self, j):
        """Point j was placed again (by a person, or found by re-acquisition):
        what the last test found of it no longer holds."""
        self._strayed[j] = False

    def _far_from_all(self, where, points):
        """(A,) bool: which checked ``points`` are not near any of their
        neighbours, given every point's position as the flat list ``where``
        (x0, y0, x1, ...); one without a position counts as far."""
        pairs, checked = self._pairs, self._checked
        out = np.zeros(len(points), dtype=bool)
        for a, j in enumerate(points.tolist()):
            if not checked[j]:
                continue
            x, y = where[2 * j], where[2 * j + 1]
            for k, limit in pairs[j]:
                dx, dy = where[k] - x, where[k + 1] - y
                if dx * dx + dy * dy <= limit:       # (NaN compares False: not near)
                    break
            else:
                out[a] = True
        return out
