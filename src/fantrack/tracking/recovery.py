"""When a point finds no match, or a doubtful one: correction, re-acquisition,
its group's prediction, a person, then the policy.

Correction (:mod:`fantrack.tracking.correction`) retries the point from the
other candidates of the frame before. Re-acquisition searches its reference
windows over a wide box (:mod:`fantrack.tracking.reacquire`). When that fails
too, ``on_lost`` is asked (:mod:`fantrack.tracking.asking`); without an
answer, ``Params.policy`` decides: predict, stop, or raise
:class:`~fantrack.tracking.asking.TrackingLost`.
"""
from __future__ import annotations

import numpy as np

from fantrack.matching._numpy_kernel import best_reference_ncc
from fantrack.method import motion
from fantrack.method.similarity import window_inside
from fantrack.status import Status
from fantrack.tracking import reacquire
from fantrack.tracking.asking import Asking, TrackingLost
from fantrack.tracking.correction import correct
from fantrack.tracking.groups import GROUP_TOLERANCE, Groups
from fantrack.record import RX, RY
from fantrack.tracking.neighbours import Neighbours

__all__ = ["Recovery", "REACQUIRE_EVERY", "LOST_BOX"]

#: A lost point without a group is searched for in a box this many times as
#: wide as a doubtful one's.
LOST_BOX = 4
#: While a point stays doubtful it is searched for again after this many
#: frames, then after twice as many each time nothing was found.
REACQUIRE_EVERY = 8
class Recovery:
    """Correction, asking and the policy for one tracking run.

    Parameters
    ----------
    params : Params
    names : tuple of str
    on_lost : callable or None
        ``on_lost(event) -> (x, y) or None``.
    matcher : fantrack.matching.engines.Matcher
    points : fantrack.tracking.pointstate.PointStates
    history : fantrack.tracking.history.History
    schedule : fantrack.method.smoothing.SmoothingSchedule
        Told about every point a person places.
    bodies : fantrack.tracking.bodies.Bodies, optional
        The groups' bodies: where they put their members.

    Examples
    --------
    >>> import fantrack
    >>> frames = np.zeros((6, 30, 40)); frames[:4, 10:15, 10:15] = np.arange(25.0).reshape(5, 5)
    >>> asked = []
    >>> r = fantrack.track(frames, [(12, 12)], params=fantrack.Params(u=2, v=2),
    ...                    on_lost=lambda e: asked.append(e.frame_index) or (20, 20))
    >>> asked[0], fantrack.Status(r.status[4, 0]).label
    (4, 'manual')
    """

    def __init__(self, params, names, on_lost, matcher, points, history, schedule, bodies=None):
        self.params = params
        self.names = names
        #: Points that belong together (``fantrack.tracking.groups``).
        self.groups = Groups(params.groups, names, points, history, params.links, bodies)
        #: The points nearest each where tracking starts (``fantrack.tracking.neighbours``),
        #: for the points without a group or links.
        self.neighbours = Neighbours(history.last().reported, params.stray_ratio,
                                     checked=~self.groups.joined)
        self.on_lost = on_lost
        #: Asking a person (``fantrack.tracking.asking``).
        self.asking = Asking(params, names, on_lost, matcher, points, self.neighbours, schedule)
        self._matcher = matcher
        self._points = points
        self._history = history
        self._schedule = schedule

    def correct(self, j, hist, frames):
        """Correction (:func:`fantrack.tracking.correction.correct`) of point j."""
        return correct(j, hist, frames, self._history, self._points, self._matcher)

    def reacquire(self, j, centre, frames, record, radius=None):
        """Search point j's references within ``reacquire_radius`` (or ``radius``)
        px of ``centre``;
        where a strong, unique match lies more than a pixel from where the
        record has the point, take it (status RECOVERED).

        Returns
        -------
        taken : bool
        match : fantrack.tracking.reacquire.Match or None
            The search's best match (None when nothing was searched).
        """
        p = self.params
        if p.reacquire_radius <= 0:
            return False, None
        pts = self._points
        radius = p.reacquire_radius if radius is None else radius
        match = reacquire.search(frames.current, pts.references[j], centre, radius,
                                 lambda: pts.context(j), self._matcher.ncc_map,
                                 self._matcher.refine_coarse_peaks)
        if match is None or match.phi < p.reacquire_threshold \
                or match.phi - match.second < p.reacquire_margin:
            return False, match
        here = record.tracked[j]
        if np.all(np.isfinite(here)) and np.hypot(*(match.point - here)) <= 1.0:
            return False, match           # the same place: the match stands
        self._restart_at(j, match.point.astype(np.float64), Status.RECOVERED, frames, record)
        # Its likeness as a step measures a match's: the window at the point
        # against the references, in float64 (matchTemplate's float32 score
        # differs in its last bits from one instruction set to another).
        record.reference_phi[j] = best_reference_ncc(pts.references[j], pts.templates[j])
        return True, match

    def look_for_due(self, frames, record):
        """:meth:`look_for_lost` of the points lost before this frame whose next
        search is due (those that went in this frame were searched for in it)."""
        pts = self._points
        due = ~pts.active & (frames.index - pts.searched_at >= pts.search_gap)
        if np.count_nonzero(due):
            self.look_for_lost(np.flatnonzero(due), frames, record)

    def look_for_lost(self, lost, frames, record):
        """Points ``lost`` (lost or out of frame, not active) are searched for again, each
        REACQUIRE_EVERY frames after it went, then at doubling gaps: around its
        group's prediction, else a box LOST_BOX times as wide around where it
        was last seen. One found is ``recovered`` and tracked on."""
        p = self.params
        pts = self._points
        for j in np.asarray(lost).tolist():
            if frames.index - pts.searched_at[j] < pts.search_gap[j]:
                continue
            pts.searched_at[j] = frames.index
            pts.search_gap[j] *= 2
            predicted = self.groups.prediction(j, record)
            if predicted is not None:
                if not self.reacquire(j, predicted, frames, record)[0]:
                    self.carry(j, frames, record, predicted)
            elif np.all(np.isfinite(pts.last_seen[j])):
                self.reacquire(j, pts.last_seen[j], frames, record, LOST_BOX * p.reacquire_radius)

    def went(self, j, frame_index):
        """Point j is lost or out of frame from ``frame_index``: not searched by
        the frame step; :meth:`look_for_lost` looks for it from time to time."""
        pts = self._points
        pts.went(j)
        pts.searched_at[j] = frame_index
        pts.search_gap[j] = REACQUIRE_EVERY
        # Where it was last seen: the frame before, as the record of this one
        # has no position for it.
        pts.last_seen[j] = self._history.last().reported[j]

    def carry(self, j, frames, record, predicted=None):
        """Point j, doubtful or without a match, that re-acquisition did not find:
        taken to where its group's confident members put it (``predicted``, or
        :meth:`Groups.prediction`) when that lies more than GROUP_TOLERANCE px
        from where the record has it (or it has no position) and its window
        fits there. It is then PREDICTED, its template cut there, its motion
        history started again: matched on from the body's place rather than
        left on whatever it slipped onto. Returns whether it was carried."""
        if predicted is None:
            predicted = self.groups.prediction(j, record)
        if predicted is None:
            return False
        point = np.asarray(predicted, dtype=np.float64)
        p = self.params
        if not window_inside(point[None], frames.current.shape, p.u, p.v)[0]:
            return False
        here = record.reported[j]
        if np.all(np.isfinite(here)) and np.hypot(*(here - point)) <= GROUP_TOLERANCE:
            return False
        self._restart_at(j, point, Status.PREDICTED, frames, record)
        return True

    def _restart_at(self, j, point, status, frames, record):
        """Point j, found otherwise than by its match, stands at (x, y) ``point``
        in this frame with ``status``: matched on from the window there, its
        motion history starting again, no longer doubted."""
        record.clear_point(j, status)
        record.set_point(j, status, point)
        self._points.recovered(j, self._matcher.cut(frames.current, point)[0], frames.index)
        self.neighbours.forget(j)
        self._points.doubted[j] = False

    def _reacquire_near(self, j, fallback, frames, record, radius=None):
        """Re-acquisition around j's group prediction where it has one, else
        around ``fallback`` within ``radius`` (default ``reacquire_radius``)."""
        predicted = self.groups.prediction(j, record)
        if predicted is not None:
            return self.reacquire(j, predicted, frames, record)
        return self.reacquire(j, fallback, frames, record, radius)

    def doubt(self, j, hist, outcome, a, frames, record, sure):
        """Point j was matched with low confidence ``sure``: search for it again, then
        (once per stretch of doubt, with ``on_lost`` given) ask a person.

        The search is the costly part of a step: within a stretch of doubt it
        runs at its start, then REACQUIRE_EVERY frames later, and at twice
        the gap after each search that found nothing."""
        pts = self._points
        taken, match = False, None
        if not pts.doubted[j]:
            pts.search_gap[j] = REACQUIRE_EVERY
            pts.searched_at[j] = frames.index - REACQUIRE_EVERY
        if frames.index - pts.searched_at[j] >= pts.search_gap[j]:
            if pts.doubted[j]:
                pts.search_gap[j] *= 2
            pts.searched_at[j] = frames.index
            taken, match = self._reacquire_near(j, record.tracked[j], frames, record)
        if taken:
            return
        asked_already, pts.doubted[j] = pts.doubted[j], True
        if asked_already or not self.asking.may_ask(j, frames.index):
            self.carry(j, frames, record)
            return
        here = record.tracked[j].copy()
        offered = [outcome.nset(a)[:, RX:RY + 1]]
        if match is not None:
            offered.append(match.point[None].astype(np.float64))
        event = self.asking.event(j, hist, frames, float(outcome.phi_max[a]), "doubtful", here,
                            sure,
                            np.concatenate(offered))
        if not self.asking.answer(j, event, frames, record):
            self.carry(j, frames, record)

    def give_up(self, j, hist, n_region, best_phi, frames, record):
        """Point j has no match in ``frames.index``: out of frame, a person's
        answer, a prediction, or lost; written into ``record``.

        Parameters
        ----------
        hist : ndarray, shape (m, 2)
            The history the last search ran from.
        n_region : int
            Pixels in that search's fan.
        best_phi : float
            Highest Phi seen for it this frame.
        record : fantrack.tracking.history.FrameRecord
        """
        p = self.params
        _, _, m = motion.predict(hist)
        if n_region == 0 or not window_inside(m[None], frames.current.shape, p.u, p.v)[0]:
            self.went(j, frames.index)
            record.set_point(j, Status.OUT_OF_FRAME)
            return
        taken = match = None
        # The wide search, the costly part, at frames 0, 7, 15, 31, ... of a
        # stretch without a match (at 1 and 3 too it found nothing more on the
        # benchmark), and whenever a person is asked (offered what it found).
        k = int(self._points.n_predicted[j])
        if k == 0 or (k >= 7 and k & (k + 1) == 0) or (
                self.on_lost is not None and self.asking.may_ask(j, frames.index)):
            taken, match = self._reacquire_near(j, m, frames, record,
                                                LOST_BOX * p.reacquire_radius)
        if taken:
            return
        if self.on_lost is not None and not self.asking.may_ask(j, frames.index):
            # Its next question waits for the gap: carried by its group, else
            # held where it was until then, whatever the policy (which is for
            # no answer). Not moved by its motion: the jumps of a person's
            # corrections are in it.
            if not self.carry(j, frames, record):
                self._points.n_predicted[j] += 1
                record.set_point(j, Status.PREDICTED, hist[-1])
            return
        # (The question, with its fan, is made only for someone to read it.)
        event = None
        if self.on_lost is not None or p.policy == "raise":
            offered = np.empty((0, 2)) if match is None else match.point[None].astype(np.float64)
            event = self.asking.event(j, hist, frames, best_phi, "lost", np.full(2, np.nan), 0.0,
                                      offered)
        if (event is not None and self.asking.answer(j, event, frames, record)) \
                or self.carry(j, frames, record):
            return
        if p.policy == "raise":
            raise TrackingLost(event)
        if p.policy == "predict" and self._points.n_predicted[j] < p.lost_after:
            self._points.n_predicted[j] += 1
            record.set_point(j, Status.PREDICTED, m)
            return
        self.went(j, frames.index)
        record.set_point(j, Status.LOST)
