"""When a point finds no match: correction, then a person, then the policy.

Correction (SPEC D) retries the point from the other members of the previous
frame's N-set, through the same matcher step as every other search. When that
fails too, ``on_lost`` is asked with a :class:`LostEvent`; without an answer,
``Params.policy`` decides: predict, stop, or raise :class:`TrackingLost`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import motion, reacquire
from ._validation import InputError, InputTypeError
from .groups import GROUP_TOLERANCE, Groups
from .neighbours import Neighbours
from .similarity import window_inside
from .history import RX, RY, TX, TY
from ._reference import best_reference_ncc
from .status import Status

__all__ = ["LostEvent", "TrackingLost", "FramePair", "Retry", "Recovery", "REACQUIRE_EVERY",
           "fell_from_likeness"]

#: A lost point without a group is searched for in a box this many times as
#: wide as a doubtful one's.
LOST_BOX = 4
#: While a point stays doubtful it is searched for again after this many
#: frames, then after twice as many each time nothing was found.
REACQUIRE_EVERY = 8
#: A point that fails again right after an answer is asked about again at
#: once until ASK_STREAK answers in a row were each followed by a failure
#: within the gap (at first 1 frame); from then on the gap before the next
#: question doubles (2, 4, 8 ... up to ASK_GAP_MAX frames) each time, so that
#: a point its window cannot follow (a flat patch, say) is not asked about
#: every frame. Meanwhile it is held where it was. A failure after a longer
#: stretch starts again at once.
ASK_STREAK = 3
ASK_GAP_MAX = 32
#: A point's likeness to its references over the LIKENESS_FRAMES frames after
#: it was placed is its level when surely right. Where that level is above
#: LIKENESS_SURE (the window looks just like its references: a still start, a
#: rigid marker, an insect filmed from above) a fall of more than
#: LIKENESS_DROP below it makes the point doubtful whatever its confidence,
#: which was fitted on footage whose right points vary far more (on the fly
#: clip wrong points kept a median confidence of 0.82); only when a person can
#: be asked (``on_lost``): without one, searching for such points found none
#: and cost a third more time per frame on the speed benchmark. Chosen on the
#: benchmark's tuning seeds with a simulated person (0.95 against 0.9 and
#: 0.97: the most accuracy within 10 questions per 1,000 point-frames).
#: Since points keep their earlier placed windows (``PointStates.earlier``)
#: lower levels gain more (tuning seeds, delta_avg at calls per 1,000:
#: 0.816 at 5.2 here; (0.88, 0.08) 0.863 at 9.4; (0.9, 0.08) 0.854 at 8.1), but
#: on the report seeds (0.88, 0.08) asks 11.4 times per 1,000 and (0.9, 0.08)
#: loses on the fly clip (0.762 against 0.772): not kept.
LIKENESS_FRAMES = 10
LIKENESS_SURE = 0.95
LIKENESS_DROP = 0.05


@dataclass(frozen=True)
class LostEvent:
    """What ``on_lost`` is told when neither matching nor correction found a point.

    Attributes
    ----------
    frame_index : int
        Index of the frame the point is missing in.
    point_name : str
    point_index : int
    p_velocity, p_acceleration : ndarray, shape (2,)
        P' and P'', the constant-velocity and constant-acceleration
        predictions (x, y), offered as reference points; computed from the
        positions the tracker runs on (whole pixels unless
        ``subpixel='track'``).
    prediction : ndarray, shape (2,)
        M, the midpoint of the two, where the 'predict' policy would put it.
    region : ndarray of intp, shape (K, 2)
        (x, y) pixels of the search region.
    best_phi : float
        Highest NCC seen in the region and in the correction attempts (NaN if
        the region was empty).
    previous_frame, frame : ndarray, shape (H, W)
        Greyscale frames ``frame_index - 1`` and ``frame_index`` as given
        (before any ``presmooth``).
    reason : {'lost', 'doubtful'}
        'lost': no match and correction failed; 'doubtful': a match was made
        but its confidence is below ``Params.doubt_below`` and re-acquisition
        found nothing better.
    position : ndarray, shape (2,)
        Where the tracker has the point now (NaN when lost).
    confidence : float
        Its confidence there (0 when lost).
    candidates : ndarray, shape (K, 2)
        Positions worth offering: the frame's candidates (N-set) and the
        best re-acquisition match, best first.

    Examples
    --------
    >>> import fantrack
    >>> frames = np.zeros((4, 30, 30)); frames[:3, 10:15, 10:15] = np.arange(25.0).reshape(5, 5)
    >>> seen = []
    >>> r = fantrack.track(frames, [(12, 12)], params=fantrack.Params(u=2, v=2, policy="stop"),
    ...                    on_lost=seen.append)
    >>> seen[0].frame_index, seen[0].point_name, fantrack.Status(r.status[3, 0]).label
    (3, 'p0', 'lost')
    """

    frame_index: int
    point_name: str
    point_index: int
    p_velocity: np.ndarray
    p_acceleration: np.ndarray
    prediction: np.ndarray
    region: np.ndarray
    best_phi: float
    previous_frame: np.ndarray
    frame: np.ndarray
    reason: str = "lost"
    position: np.ndarray = None
    confidence: float = 0.0
    candidates: np.ndarray = None


class TrackingLost(RuntimeError):
    """Raised by the 'raise' policy; ``.event`` holds the :class:`LostEvent`.

    Examples
    --------
    >>> import fantrack
    >>> frames = np.zeros((4, 30, 30)); frames[:3, 10:15, 10:15] = np.arange(25.0).reshape(5, 5)
    >>> try:
    ...     fantrack.track(frames, [(12, 12)], params=fantrack.Params(u=2, v=2, policy="raise"))
    ... except TrackingLost as lost:
    ...     print(lost.event.frame_index)
    3
    """

    def __init__(self, event: LostEvent):
        self.event = event
        super().__init__(
            f"point {event.point_name!r} lost in frame {event.frame_index}: no pixel of the "
            f"search region has Phi above the threshold (best {event.best_phi:.3f}), "
            f"correction and re-acquisition failed")


def fell_from_likeness(states, matched, reference_phi, frame_index):
    """Which matched points fell from the likeness they had when surely right.

    A point's likenesses to its references (``reference_phi``) in the
    LIKENESS_FRAMES frames after it was placed add up to its level
    (``states.likeness_sum`` and ``likeness_count``, reset when it is placed
    again). Afterwards a point whose level is above LIKENESS_SURE and whose
    likeness is more than LIKENESS_DROP below it has fallen.

    Parameters
    ----------
    states : PointStates
    matched : ndarray of intp, shape (A,)
        The points matched in frame ``frame_index``.
    reference_phi : ndarray, shape (A,)
        Their likeness there (NaN where it was not measured).
    frame_index : int

    Returns
    -------
    ndarray of bool, shape (A,)

    Examples
    --------
    A point placed in frame 0 whose windows then look just like its references:

    >>> from fantrack.pointstate import PointStates
    >>> s = PointStates(np.zeros((1, 3, 3)), np.zeros((1, 2)), np.zeros((1, 1, 3, 3)),
    ...                 np.zeros((1, 1, 5, 5)))
    >>> def fell(t, r): return bool(fell_from_likeness(s, np.array([0]), np.array([r]), t)[0])
    >>> [fell(t, 0.99) for t in range(1, 11)] == [False] * 10
    True
    >>> fell(11, 0.95), fell(12, 0.9)
    (False, True)
    """
    since = frame_index - states.placed_at[matched]
    settling = since <= LIKENESS_FRAMES
    if np.count_nonzero(settling):
        adding = settling & np.isfinite(reference_phi)
        states.likeness_sum[matched[adding]] += reference_phi[adding]
        states.likeness_count[matched[adding]] += 1
    count = states.likeness_count[matched]
    known = ~settling & (count >= (LIKENESS_FRAMES + 1) // 2)
    if not np.count_nonzero(known):
        return known
    level = states.likeness_sum[matched] / np.maximum(count, 1)
    with np.errstate(invalid="ignore"):             # (NaN likeness: not fallen)
        return known & (level > LIKENESS_SURE) & (reference_phi < level - LIKENESS_DROP)


class FramePair(NamedTuple):
    """The frame being tracked into and the one before it, each as given
    (grey) and as matched (``fantrack.preparation.MatchedFrame``).

    ``previous`` and ``current`` are the matched frames whole (presmoothed
    everywhere); the frame step reads ``current_frame.around(...)``.

    Examples
    --------
    >>> from fantrack.preparation import MatchedFrame
    >>> f = np.zeros((5, 5))
    >>> pair = FramePair(7, f, MatchedFrame(f, 0.0), f, MatchedFrame(f, 0.0))
    >>> pair.index, pair.current.shape
    (7, (5, 5))
    """

    index: int
    previous_grey: np.ndarray
    previous_frame: "MatchedFrame"
    grey: np.ndarray
    current_frame: "MatchedFrame"

    @property
    def previous(self):
        """The frame before, as matched, whole (H, W)."""
        return self.previous_frame.whole()

    @property
    def current(self):
        """The frame tracked into, as matched, whole (H, W)."""
        return self.current_frame.whole()


class Retry(NamedTuple):
    """A correction that found candidates: the history it searched from, the
    template it used and the matcher's one-point outcome.

    Examples
    --------
    >>> Retry(np.zeros((3, 2)), np.zeros((3, 3)), None).history.shape
    (3, 2)
    """

    history: np.ndarray
    template: np.ndarray
    outcome: object


class Recovery:
    """Correction, asking and the policy for one tracking run.

    Parameters
    ----------
    params : Params
    names : tuple of str
    on_lost : callable or None
        ``on_lost(event) -> (x, y) or None``.
    matcher : fantrack.matching.Matcher
    points : fantrack.pointstate.PointStates
    history : fantrack.history.History
    schedule : fantrack.smoothing.SmoothingSchedule
        Told about every point a person places.
    bodies : fantrack.bodies.Bodies, optional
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
        #: Points that belong together (``fantrack.groups``).
        self.groups = Groups(params.groups, names, points, history, params.links, bodies)
        #: The points nearest each where tracking starts (``fantrack.neighbours``),
        #: for the points without a group or links.
        self.neighbours = Neighbours(history.last().reported, params.stray_ratio,
                                     checked=~self.groups.joined)
        self.on_lost = on_lost
        self._matcher = matcher
        self._points = points
        self._history = history
        self._schedule = schedule

    def correct(self, j, hist, frames):
        """SPEC D: retry point j from the other members of the previous N-set, nearest first.

        A point with an N-set was tracked into the previous frame, so its
        template frame is that frame. Where a retry finds candidates, the
        previous frame takes that member (status CORRECTED) and the point's
        template becomes the window there.

        Returns
        -------
        retry : Retry or None
        best_phi : float
            The highest Phi the retries saw (-inf when none ran).
        """
        previous = self._history.last()
        nset = previous.nsets[j]
        best_phi = -np.inf
        if nset is None:
            return None, best_phi
        chosen = nset[previous.chosen[j], TX:TY + 1]
        others = [r for r in range(len(nset)) if r != previous.chosen[j]]
        others.sort(key=lambda r: math.hypot(*(nset[r, TX:TY + 1] - chosen)))
        pts = self._points
        for r in others:
            alt_hist = hist.copy()
            alt_hist[-1] = nset[r, TX:TY + 1]
            template, _ = self._matcher.cut(frames.previous, alt_hist[-1])
            outcome = self._matcher.step(template[None], pts.anchors[j:j + 1],
                                         pts.anchor_offsets[j:j + 1], pts.references[j:j + 1],
                                         frames.current, alt_hist[None],
                                         earlier=pts.earlier_of(j))
            best_phi = max(best_phi, float(outcome.phi_max[0]))
            if outcome.n_keep[0] > 0:
                self._history.take_row(len(self._history) - 1, j, r, Status.CORRECTED)
                pts.templates[j] = template
                return Retry(alt_hist, template, outcome), best_phi
        return None, best_phi

    def reacquire(self, j, centre, frames, record, radius=None):
        """Search point j's references within ``reacquire_radius`` (or ``radius``)
        px of ``centre``;
        where a strong, unique match lies more than a pixel from where the
        record has the point, take it (status RECOVERED).

        Returns
        -------
        taken : bool
        match : fantrack.reacquire.Match or None
            The search's best match (None when nothing was searched).
        """
        p = self.params
        if p.reacquire_radius <= 0:
            return False, None
        pts = self._points
        radius = p.reacquire_radius if radius is None else radius
        match = reacquire.search(frames.current, pts.references[j], centre, radius,
                                 lambda: pts.context(j), self._matcher.ncc_map)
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
        if asked_already or not self._may_ask(j, frames.index):
            self.carry(j, frames, record)
            return
        here = record.tracked[j].copy()
        offered = [outcome.nset(a)[:, RX:RY + 1]]
        if match is not None:
            offered.append(match.point[None].astype(np.float64))
        event = self._event(j, hist, frames, float(outcome.phi_max[a]), "doubtful", here,
                            sure,
                            np.concatenate(offered))
        if not self._answer(j, event, frames, record):
            self.carry(j, frames, record)

    def _event(self, j, hist, frames, best_phi, reason, position, confidence, candidates):
        p = self.params
        p_vel, p_acc, m = motion.predict(hist)
        geometry = motion.fan_geometry(hist, p.v_max, p.beta_min, p.beta_max, p.r_min)
        return LostEvent(frame_index=frames.index, point_name=self.names[j], point_index=j,
                         p_velocity=p_vel, p_acceleration=p_acc, prediction=m,
                         region=motion.fan_region(*geometry, frames.current.shape, p.u, p.v),
                         best_phi=float(best_phi) if np.isfinite(best_phi) else np.nan,
                         previous_frame=frames.previous_grey, frame=frames.grey, reason=reason,
                         position=position, confidence=confidence, candidates=candidates)

    def _may_ask(self, j, frame_index):
        """Whether a person may be asked about point j now: ``on_lost`` is
        given and the point's asking gap since the last answer is over."""
        pts = self._points
        return self.on_lost is not None and frame_index - pts.answered_at[j] >= pts.ask_gap[j]

    def _answer(self, j, event, frames, record):
        """Ask ``on_lost``; a point it returns is placed (status MANUAL). Returns
        whether it answered."""
        answer = self.on_lost(event) if self.on_lost is not None else None
        if answer is None:
            return False
        point = self._check_answer(answer, event, frames.current.shape)
        pts = self._points
        # Failed again within the gap: once the streak is long, the next
        # question waits twice as long.
        soon = frames.index - pts.answered_at[j] <= pts.ask_gap[j]
        pts.ask_streak[j] = pts.ask_streak[j] + 1 if soon else 0
        pts.ask_gap[j] = 1 if pts.ask_streak[j] < ASK_STREAK else min(
            2 ** (pts.ask_streak[j] - ASK_STREAK + 1), ASK_GAP_MAX)
        pts.answered_at[j] = frames.index
        self._points.placed(j, *self._matcher.placed_windows(frames.current, point), frames.index)
        self.neighbours.forget(j)
        self._schedule.add(j, frames.index)
        record.clear_point(j, Status.MANUAL)
        record.set_point(j, Status.MANUAL, point)
        return True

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
        record : fantrack.history.FrameRecord
        """
        p = self.params
        _, _, m = motion.predict(hist)
        if n_region == 0 or not window_inside(m[None], frames.current.shape, p.u, p.v)[0]:
            self.went(j, frames.index)
            record.set_point(j, Status.OUT_OF_FRAME)
            return
        taken, match = self._reacquire_near(j, m, frames, record,
                                            LOST_BOX * p.reacquire_radius)
        if taken:
            return
        if self.on_lost is not None and not self._may_ask(j, frames.index):
            # Its next question waits for the gap: carried by its group, else
            # held where it was until then, whatever the policy (which is for
            # no answer). Not moved by its motion: the jumps of a person's
            # corrections are in it.
            if not self.carry(j, frames, record):
                self._points.n_predicted[j] += 1
                record.set_point(j, Status.PREDICTED, hist[-1])
            return
        offered = np.empty((0, 2)) if match is None else match.point[None].astype(np.float64)
        event = self._event(j, hist, frames, best_phi, "lost", np.full(2, np.nan), 0.0, offered)
        if self._answer(j, event, frames, record) or self.carry(j, frames, record):
            return
        if p.policy == "raise":
            raise TrackingLost(event)
        if p.policy == "predict" and self._points.n_predicted[j] < p.lost_after:
            self._points.n_predicted[j] += 1
            record.set_point(j, Status.PREDICTED, m)
            return
        self.went(j, frames.index)
        record.set_point(j, Status.LOST)

    def _check_answer(self, answer, event, shape):
        p = self.params
        try:
            point = np.asarray(answer, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InputTypeError(f"on_lost must return an (x, y) pair or None, got {answer!r}") from None
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise InputError(f"on_lost must return a finite (x, y) pair or None, got {answer!r}")
        height, width = shape
        x, y = point
        if not (p.u <= x <= width - 1 - p.u and p.v <= y <= height - 1 - p.v):
            raise InputError(
                f"on_lost returned ({x:g}, {y:g}) for point {event.point_name!r} in frame "
                f"{event.frame_index}: its window leaves the frame; x must be in "
                f"[{p.u}, {width - 1 - p.u}] and y in [{p.v}, {height - 1 - p.v}]")
        return point

