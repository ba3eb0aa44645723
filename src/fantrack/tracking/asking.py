"""Asking a person about a point: the question (:class:`LostEvent`), how often
it may be asked, and the answer taken as a point placed by hand."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fantrack._validation import InputError, InputTypeError
from fantrack.method import motion
from fantrack.method.smoothing import JOIN_PX
from fantrack.status import Status

__all__ = ["LostEvent", "TrackingLost", "Asking", "ASK_STREAK", "ASK_GAP_MAX"]

#: A point that fails again right after an answer is asked about again at
#: once until ASK_STREAK answers in a row were each followed by a failure
#: within the gap (at first 1 frame); from then on the gap before the next
#: question doubles (2, 4, 8 ... up to ASK_GAP_MAX frames) each time, so that
#: a point its window cannot follow (a flat patch, say) is not asked about
#: every frame. Meanwhile it is held where it was. A failure after a longer
#: stretch starts again at once.
ASK_STREAK = 3
ASK_GAP_MAX = 32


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


class Asking:
    """Whether, what and when to ask ``on_lost`` about a point, and its answer
    taken.

    Parameters
    ----------
    params : Params
    names : tuple of str
    on_lost : callable or None
        ``on_lost(event) -> (x, y) or None``.
    matcher : fantrack.matching.engines.Matcher
    points : fantrack.tracking.pointstate.PointStates
    neighbours : fantrack.tracking.neighbours.Neighbours
        Forget a point a person placed.
    schedule : fantrack.method.smoothing.SmoothingSchedule
        Told about every point a person places.

    Examples
    --------
    >>> import fantrack
    >>> frames = np.zeros((6, 30, 40)); frames[:4, 10:15, 10:15] = np.arange(25.0).reshape(5, 5)
    >>> asked = []
    >>> r = fantrack.track(frames, [(12, 12)], params=fantrack.Params(u=2, v=2),
    ...                    on_lost=lambda e: asked.append(e.reason) or (20, 20))
    >>> asked[0], fantrack.Status(r.status[4, 0]).label
    ('lost', 'manual')
    """

    def __init__(self, params, names, on_lost, matcher, points, neighbours, schedule):
        self.params = params
        self.names = names
        self.on_lost = on_lost
        self._matcher = matcher
        self._points = points
        self._neighbours = neighbours
        self._schedule = schedule

    def event(self, j, hist, frames, best_phi, reason, position, confidence, candidates):
        p = self.params
        p_vel, p_acc, m = motion.predict(hist)
        geometry = motion.fan_geometry(hist, p.v_max, p.beta_min, p.beta_max, p.r_min)
        return LostEvent(frame_index=frames.index, point_name=self.names[j], point_index=j,
                         p_velocity=p_vel, p_acceleration=p_acc, prediction=m,
                         region=motion.fan_region(*geometry, frames.current.shape, p.u, p.v),
                         best_phi=float(best_phi) if np.isfinite(best_phi) else np.nan,
                         previous_frame=frames.previous_grey, frame=frames.grey, reason=reason,
                         position=position, confidence=confidence, candidates=candidates)

    def may_ask(self, j, frame_index):
        """Whether a person may be asked about point j now: ``on_lost`` is
        given and the point's asking gap since the last answer is over."""
        pts = self._points
        return self.on_lost is not None and frame_index - pts.answered_at[j] >= pts.ask_gap[j]

    def answer(self, j, event, frames, record):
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
        self.place(j, point, frames, record)
        return True

    def place_all(self, placed, frames, record):
        """Points a person placed in this frame ((J, 2) (x, y), NaN rows for
        those not placed) stand there (:meth:`place`), whatever the step
        found; a point lost is searched again. A point moved further than
        ``JOIN_PX`` from where the step had it (or that had no position)
        starts its motion there: the jump is not its speed."""
        for j in np.flatnonzero(np.isfinite(placed).all(axis=1)).tolist():
            point = placed[j]
            here = record.tracked[j]
            if not (self._points.active[j] and np.all(np.isfinite(here))
                    and np.hypot(*(here - point)) <= JOIN_PX):
                self._points.recovered(j, self._matcher.cut(frames.current, point)[0],
                                       frames.index)
            self.place(j, point, frames, record)

    def place(self, j, point, frames, record):
        """Point j placed by a person at (x, y) ``point`` in this frame (status
        MANUAL): its windows there join its references, its neighbours'
        distances are taken afresh and the trajectory is smoothed again
        around it."""
        self._points.placed(j, *self._matcher.placed_windows(frames.current, point), frames.index)
        self._neighbours.forget(j)
        self._schedule.add(j, frames.index)
        record.clear_point(j, Status.MANUAL)
        record.set_point(j, Status.MANUAL, point)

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
