"""One frame's step of every point, judged: the matches taken, the doubtful
ones doubted, the ones without a match corrected or recovered.

Every rule of when a match is doubted lives here (:meth:`FrameStep.judge`):
a confidence under ``doubt_below``, a likeness fallen from its level after
the point was placed, a point that left its group or its neighbours; a point
leaving the frame goes out of it. The compiled common frame
(:mod:`fantrack.tracking.common_frames`) settles only frames in which none of
them applies.
"""
from __future__ import annotations

import numpy as np

from fantrack.method import motion
from fantrack.status import Status
from fantrack.record import PHI, FrameRecord
from fantrack.tracking.likeness import fell_from_likeness

__all__ = ["FrameStep"]


class FrameStep:
    """The step of every point into a frame and the judging of its matches.

    Parameters
    ----------
    params : Params
    points : fantrack.tracking.pointstate.PointStates
    history : fantrack.tracking.history.History
    matcher : fantrack.matching.engines.Matcher
    recovery : fantrack.tracking.recovery.Recovery
    shape : tuple of int
        (H, W) of the frames.

    Examples
    --------
    A tracker's frames that are not common are stepped and judged here:

    >>> import fantrack
    >>> from fantrack import synthetic
    >>> seq = synthetic.runner(length=6, seed=1)
    >>> tracker = fantrack.Tracker(params=fantrack.Params(template_blend=0.5))
    >>> _ = tracker.start(seq.frames[0], seq.points[0])
    >>> points, status = tracker.update(seq.frames[1])
    >>> fantrack.Status(status[0]).label
    'tracked'
    """

    def __init__(self, params, points, history, matcher, recovery, shape):
        self.params = params
        self.recovery = recovery
        self._points = points
        self._history = history
        self._matcher = matcher
        self._shape = shape
        self._every = np.arange(len(points.active))      # every point, in order
        self._every.flags.writeable = False

    def blank_record(self):
        """This frame's record before any point is placed in it: no positions;
        statuses (LOST, OUT_OF_FRAME) carried over from the frame before."""
        record = FrameRecord.empty(self._history.n_points)
        record.status[:] = self._history.last().status
        return record

    def missing_frame(self):
        """The record of a missing frame: no positions; points still searched
        are NO_FRAME and carry on from their predictions (which the next
        frame's motion history holds as their tracking positions)."""
        record = self.blank_record()
        active = self._points.active_points()
        hist = self._history.recent(self._every, 3)
        depth = self._points.depths(len(self._history))
        for j in active.tolist():
            record.tracked[j] = motion.predict(hist[j, hist.shape[1] - depth[j]:])[2]
        record.status[active] = Status.NO_FRAME
        return record

    def cut_short(self, frames, record):
        """``record`` of a frame whose step was cut short (an error, Ctrl-C):
        the points still searched that it left without a position become LOST."""
        unplaced = [j for j in range(len(record.status))
                    if self._points.active[j] and not np.all(np.isfinite(record.tracked[j]))]
        for j in unplaced:
            self.recovery.went(j, frames.index)
            record.clear_point(j, Status.LOST)
        return record

    def match(self, frames):
        """The matcher's step of every point into ``frames.current``, those not
        searched (lost, out of frame) skipped.

        Returns
        -------
        outcome : StepOutcome
        hist : ndarray, shape (J, m, 2)
            The points' last m <= 3 tracking positions.
        depth : ndarray of intp, shape (J,)
            How many of them are each point's motion history.
        ok : ndarray of bool, shape (J,)
            Matched: a candidate found (and confirmed by the forward-backward check).
        """
        pts = self._points
        depth = pts.depths(frames.index)
        hist = self._history.recent(self._every, 3)
        # The frame presmoothed only around the points searched (what the step reads).
        current = frames.current_frame.around(hist[:, -1], self._matcher.reach, pts.active)
        outcome = self._matcher.step(pts.templates, pts.anchors, pts.anchor_offsets,
                                     pts.references, current, hist, depth, pts.active,
                                     pts.earlier)
        ok = outcome.n_keep > 0
        if self.params.fb_tolerance > 0:
            for a in np.flatnonzero(ok):
                ok[a] = self._matcher.consistent(outcome.fresh[a], frames.previous, hist[a, -1])
        return outcome, hist, depth, ok

    def record_of(self, outcome, ok, every):
        """This frame's record from the step of every point: the step's own
        arrays, not copied. Points that matched (``ok``; ``every``: all of
        them) are TRACKED; the others have no position and keep the status of
        the frame before, for recovery to settle."""
        if every:
            status = _tracked_status(len(ok))
        else:
            before = self._history.last().status
            status = np.where(ok, np.int8(Status.TRACKED), before)
        record = FrameRecord(outcome.tracked, outcome.reported, status, outcome.phi,
                             outcome.score, outcome.nsets(), outcome.best, outcome.reference_phi)
        if not every and self.params.fb_tolerance > 0:
            # (Without the check, ok is exactly "found a candidate".)
            refused = ~ok & (outcome.n_keep > 0)       # found, but refused by the check
            if refused.any():
                record.clear_point(np.flatnonzero(refused), status[refused])
        return record

    def take_step(self, frames, record, outcome, hist, depth, ok, every):
        """The step of every point (:meth:`match`; ``every``: all matched) into
        ``record`` (:meth:`record_of`): the matches taken and judged, the
        points without one recovered."""
        pts = self._points
        if every:                           # every point matched
            pts.matched(slice(None), outcome.fresh, self.params.template_blend)
            self.judge(self._every, outcome, None, _own_history(hist, depth), frames, record)
        else:
            failed = np.flatnonzero(pts.active & ~ok)     # (before any is judged away)
            matched = np.flatnonzero(ok)
            if len(matched):
                pts.matched(matched, outcome.fresh[matched], self.params.template_blend)
                self.judge(matched, outcome, matched, _own_history(hist, depth, matched),
                            frames, record)
            m = hist.shape[1]
            for j in failed.tolist():
                self.recover(j, hist[j, m - depth[j]:], outcome, j, frames, record)

    def accept(self, points, outcome, rows, hists, frames, record):
        """``points`` take their chosen candidates (outcome rows ``rows``) into
        ``record``, then are judged (:meth:`judge`; ``hists`` as it takes them)."""
        self._points.matched(points, outcome.fresh[rows], self.params.template_blend)
        record.take_matches(points, outcome.tracked[rows], outcome.reported[rows],
                            outcome.phi[rows], outcome.score[rows], outcome.best[rows],
                            outcome.nsets(rows), outcome.reference_phi[rows], Status.TRACKED)
        self.judge(points, outcome, rows, hists, frames, record)

    def judge(self, points, outcome, rows, hists, frames, record):
        """Matched ``points`` (outcome rows ``rows``, None for all in order) that
        are leaving the frame go out of it; those whose confidence is below
        ``doubt_below``, or (when a person can be asked) whose likeness fell
        from its level just after they were placed
        (:func:`~fantrack.tracking.recovery.fell_from_likeness`), or that left their
        group or their neighbours (``fantrack.tracking.neighbours``), are doubted
        (re-acquisition, then a person).
        ``hists(k)`` is the motion history (m, 2) of ``points[k]``."""
        pick = slice(None) if rows is None else rows
        gone = outcome.near_edge[pick]
        any_gone = np.count_nonzero(gone) > 0
        if any_gone:
            tracked = outcome.tracked[pick]
            gone = np.array([bool(near) and bool(motion.leaving_frame(
                hists(k)[None], tracked[k][None], self._shape, self.params.u,
                self.params.v)[0]) for k, near in enumerate(gone.tolist())])
            for j in points[gone].tolist():
                self.recovery.went(int(j), frames.index)
                record.clear_point(j, Status.OUT_OF_FRAME)
        if self.params.doubt_below <= 0:
            return
        sure = outcome.confidence[pick]
        doubtful = sure < self.params.doubt_below
        if self.recovery.on_lost is not None:
            # (Only worth a question: without a person, searching for such
            # points cost a third more time per frame and found none of them.)
            doubtful |= fell_from_likeness(self._points, points, outcome.reference_phi[pick],
                                           frames.index)
        if self.recovery.groups.any:
            doubtful |= self.recovery.groups.off(points, record)
        if self.recovery.neighbours.any:
            doubtful |= self.recovery.neighbours.strayed(points, record, frames.index)
        if any_gone:
            doubtful &= ~gone             # (a point gone is not doubted)
        if np.count_nonzero(self._points.doubted):
            self._points.doubted[points[~doubtful]] = False
        if not np.count_nonzero(doubtful):
            return
        for k in np.flatnonzero(doubtful).tolist():
            self.recovery.doubt(int(points[k]), hists(k), outcome, k if rows is None else
                                 int(rows[k]), frames, record, float(sure[k]))

    def recover(self, j, hist, outcome, a, frames, record):
        """Point j's match failed: correction where it found no candidate, then
        the forward-backward check again, then asking or the policy."""
        best_phi = float(outcome.phi_max[a])
        if outcome.n_keep[a] == 0:
            retry, retry_phi = self.recovery.correct(j, hist, frames)
            best_phi = max(best_phi, retry_phi)
            if retry is not None:
                hist, outcome, a = retry.history, retry.outcome, 0
        if outcome.n_keep[a] > 0:
            if self._matcher.consistent(outcome.fresh[a], frames.previous, hist[-1]):
                self.accept(np.array([j]), outcome, np.array([a]), lambda k: hist, frames,
                             record)
                return
            # Matched forward but not back: treat as no match at all.
            best_phi = min(best_phi, float(outcome.rows[a, outcome.best[a], PHI]))
        self.recovery.give_up(j, hist, int(outcome.n_region[a]), best_phi, frames, record)


def _own_history(hist, depth, points=None):
    """``hists(k)`` for :meth:`Tracker._judge`: the motion history (m, 2) of
    ``points[k]`` (point k when None) from the frame's ``hist`` (J, 3, 2) and
    ``depth`` (J,): only its own last positions (before a re-acquisition the
    motion is not the point's)."""
    m = hist.shape[1]

    def own(k):
        j = k if points is None else int(points[k])
        return hist[j, m - int(depth[j]):]
    return own


def _tracked_status(n, _cache={}):
    """A new (n,) status array, every point TRACKED."""
    blank = _cache.get(n)
    if blank is None:
        blank = _cache[n] = np.full(n, Status.TRACKED, dtype=np.int8)
    return blank.copy()
