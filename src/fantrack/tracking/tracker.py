"""The streaming :class:`Tracker`, one frame at a time.

Each frame: every active point is stepped into it by the matcher
(``fantrack.matching.engines``: prediction, fan, NCC, N-set, F, anchor); matches that
fail go to recovery (``fantrack.tracking.recovery``: correction, asking, policy); the
frame is recorded (``fantrack.tracking.history``) and smoothing runs around points a
person placed (``fantrack.method.smoothing``). A frame that needs none of recovery is
settled by the matcher's compiled common frame (``_lean.LeanStep``: the step,
the statuses, templates, counters and record in one call;
:func:`fantrack.tracking.sequence.track` hands it runs of such frames at once); any other is judged
here, with the same results either way. This module only orchestrates.
"""
from __future__ import annotations

import collections
from typing import Callable, Optional

import numpy as np

from fantrack.tracking.bodies import Bodies
from fantrack.tracking.history import History
from fantrack.record import FrameRecord
from fantrack.matching.engines import make_matcher
from fantrack.params import Params
from fantrack.tracking.pointstate import placed_states
from fantrack.tracking.preparation import FramePreparation
from fantrack.tracking.asking import LostEvent, TrackingLost
from fantrack.tracking.common_frames import CommonFrames
from fantrack.tracking.frame_pair import FramePair
from fantrack.tracking.frame_step import FrameStep
from fantrack.tracking.recovery import Recovery
from fantrack.result import Result
from fantrack.method.smoothing import SmoothingSchedule
from fantrack.tracking.backtrack import track_back
from fantrack.status import Status
from fantrack._validation import (InputError, InputTypeError, as_gray_frame, check_names,
                                  check_placements, check_start_points, check_window_fits,
                                  start_frames)

#: Status.MANUAL as a plain int: quicker to compare with the status array every frame.
_MANUAL = int(Status.MANUAL)

__all__ = ["Tracker", "LostEvent", "TrackingLost", "JOINT_NAMES", "SKELETON"]

#: The paper's seven joints of the visible side, the default point names.
JOINT_NAMES = ("head", "shoulder", "elbow", "wrist", "hip", "knee", "ankle")
#: The segments joining them, as ``Params.links`` takes them (``--links skeleton``):
#: head-shoulder, the arm, the trunk, the leg.
SKELETON = (("head", "shoulder"), ("shoulder", "elbow"), ("elbow", "wrist"),
            ("shoulder", "hip"), ("hip", "knee"), ("knee", "ankle"))


class Tracker:
    """Streaming tracker: call :meth:`start` once, then :meth:`update` per frame.

    Parameters
    ----------
    params : Params, optional
        Defaults to ``Params()``.
    names : sequence of str, optional
        One unique name per point; defaults to the seven joint names when there
        are seven points, else ``p0, p1, ...``.
    on_lost : callable, optional
        ``on_lost(event: LostEvent) -> (x, y) or None``, asked when a point is
        lost; a returned point is taken as placed by hand (status MANUAL) and
        the trajectory around it is smoothed. None falls back to
        ``params.policy``.
    store : str or path-like, optional
        A folder to stream the frames to as they settle (past the reach of
        correction, smoothing and tracking back), so that memory stays flat
        however long the recording; None keeps them in memory (about 50
        bytes per point and frame). The folder is the caller's to remove.

    Notes
    -----
    Correction and smoothing revise earlier frames: the arrays returned by
    :meth:`update` are that frame's positions at the time; :meth:`result`
    gives the final ones.

    Examples
    --------
    >>> from fantrack import synthetic
    >>> seq = synthetic.runner(length=8, seed=1)
    >>> tracker = Tracker()
    >>> points, status = tracker.start(seq.frames[0], seq.points[0])
    >>> for frame in seq.frames[1:]:
    ...     points, status = tracker.update(frame)
    >>> points.shape, tracker.result().points.shape
    ((7, 2), (8, 7, 2))
    """

    def __init__(self, params: Optional[Params] = None, names=None,
                 on_lost: Optional[Callable[[LostEvent], object]] = None, store=None):
        if params is None:
            params = Params()
        if not isinstance(params, Params):
            raise InputTypeError(f"params must be a fantrack.Params, got {type(params).__name__}")
        if on_lost is not None and not callable(on_lost):
            raise InputTypeError(f"on_lost must be callable or None, got {type(on_lost).__name__}")
        self.params = params
        self.on_lost = on_lost
        self._names_arg = names
        self._store = store
        self._started = False

    def start(self, frames, init):
        """Begin with the hand-placed points.

        Parameters
        ----------
        frames : ndarray or sequence of ndarray
            The frame (H, W) or (H, W, 3) where ``init`` has shape (J, 2), or
            the three frames 0-2 where it has shape (3, J, 2).
        init : array_like, shape (J, 2) or (3, J, 2)
            Hand-placed (x, y) positions.

        Returns
        -------
        points : ndarray, shape (J, 2)
            Positions in the last start frame.
        status : ndarray of int8, shape (J,)
        """
        p = self.params
        placed, frame_list = start_frames(frames, init)
        self.names = check_names(self._names_arg, placed.shape[1], JOINT_NAMES)
        grey = [as_gray_frame(f, f"frame {i}") for i, f in enumerate(frame_list)]
        self._prep = FramePreparation(grey[0])
        check_window_fits(self._prep.shape, p.u, p.v)
        for i, g in enumerate(grey):
            self._prep.check(g, i)
        fits = check_start_points(placed, self._prep.shape, p.u, p.v, self.names)
        last_grey = grey[-1].astype(self._prep.dtype, copy=False)
        self._prep.choose_sigma(last_grey, placed[-1][fits], p)
        self._grey, self._frame = self._prep.prepare_grey(last_grey)
        self._make_parts(grey, placed, fits)
        self._started = True
        return self._latest()

    def _make_parts(self, grey, placed, fits):
        """The run's parts, from the start frames ``grey`` (as given) and the
        points ``placed`` in them ((K, J, 2); ``fits``: those whose window fits)."""
        p = self.params
        # Revisable: the smoothing's span around a placed point, and how far
        # tracking back from one mends.
        self._history = History(placed.shape[1], keep_nsets=2 * p.smooth_window + 1,
                                horizon=max(2 * p.smooth_window + 1, p.backtrack_window + 1) + 1,
                                store=self._store)
        for points in placed:
            record = FrameRecord.placed(points)
            record.clear_point(~fits, Status.OUT_OF_FRAME)
            self._history.append(record)
        self._matcher = make_matcher(p)
        self._points = placed_states(p, self._matcher, self._frame.whole(), placed[-1], fits,
                                     len(self._history) - 1)
        self._every = np.arange(placed.shape[1])      # every point, in order
        self._schedule = SmoothingSchedule(p)
        # Frames as given, newest last, for tracking back from a point a person
        # placed: kept only when a person can be asked.
        keep = p.backtrack_window + 1 if self.on_lost is not None else 1
        self._recent = collections.deque(grey, maxlen=keep)
        # Each group matched also as one body (``fantrack.tracking.bodies``).
        self._bodies = None
        if p.groups and p.body_size > 0:
            self._bodies = Bodies(p.groups, self.names, p, self._points, self._history,
                                  self._matcher)
            self._bodies.start(grey[-1], placed[-1], fits, len(self._history) - 1)
        self._recovery = Recovery(p, self.names, self.on_lost, self._matcher, self._points,
                                  self._history, self._schedule, self._bodies)
        self._step = FrameStep(p, self._points, self._history, self._matcher, self._recovery,
                               self._prep.shape)
        # The common frame in one compiled call, where nothing it skips applies.
        self._common = CommonFrames(
            p, placed.shape[1], self.on_lost is None and self._bodies is None
            and not self._recovery.groups.any, self._matcher, self._points, self._history,
            self._prep, self._schedule, self._recovery.neighbours, self._bodies)

    def update(self, frame, placed=None):
        """Track every active point into the next frame.

        Parameters
        ----------
        frame : ndarray, shape (H, W) or (H, W, 3), or None
            None for a frame that is missing (a video frame that could not be
            decoded): it gets a row in which every point still searched has
            status NO_FRAME and no position, and their motion carries on
            across it.
        placed : array_like, shape (J, 2), optional
            (x, y) where a person placed points in this frame, NaN rows for
            the others: those stand there (status MANUAL) and are tracked on
            from there, a lost one too. Not with a missing frame.

        Returns
        -------
        points : ndarray, shape (J, 2)
            (x, y) per point in this frame; NaN where it has none.
        status : ndarray of int8, shape (J,)
        """
        self._advance(frame, placed)
        return self._latest()

    def _advance(self, frame, placed=None):
        """:meth:`update` without making its return value (the batch call
        reads only the result at the end)."""
        if not self._started:
            raise RuntimeError("call start(frames, init) before update(frame)")
        index = len(self._history)
        if placed is not None:
            if frame is None:
                raise InputError(f"points placed in frame {index}, which is missing: a point "
                                 f"can be placed only where there is a frame")
            placed = check_placements(placed, len(self.names), self._prep.shape,
                                      self.params.u, self.params.v, self.names, index)
        if frame is None:          # (a missing frame: FrameStep.missing_frame)
            self._history.append(self._step.missing_frame())
            self._recent.clear()         # tracking back from a placed point stops at a gap
            return
        grey, current = self._prep.prepare(frame, index)     # a bad frame is refused whole
        frames = FramePair(index, self._grey, self._frame, grey, current)
        pts = self._points
        record = None
        try:
            if self._bodies is not None:
                self._bodies.follow(grey, index)
            # One step for every point (those lost or out of frame not searched),
            # a common frame settled by it in compiled code.
            if self._common.lean is not None:
                record, stepped = self._common.match(frames)
            else:
                record, stepped = None, self._step.match(frames)
            if record is None:
                outcome, hist, depth, ok = stepped
                every = np.count_nonzero(ok) == len(ok)     # (quicker than .all())
                # (Made first: what recovery raises leaves the matches in it.)
                record = self._step.record_of(outcome, ok, every)
                self._step.take_step(frames, record, outcome, hist, depth, ok, every)
            if self._bodies is not None:
                self._bodies.hold(frames, record)
            if not pts.all_active() and self.params.reacquire_radius > 0:
                self._recovery.look_for_due(frames, record)
            if placed is not None:
                self._recovery.asking.place_all(placed, frames, record)
        except BaseException:
            # TrackingLost, an error in on_lost, Ctrl-C: the frame still gets its
            # row, so that rows keep matching the frames fed; the points it
            # left without a position are lost (and looked for again later).
            self._close_frame(frames, self._step.blank_record() if record is None else record)
            raise
        self._history.append(record)
        self._grey, self._frame = grey, current
        self._recent.append(grey)
        # (Only a person's answer places a point by hand.)
        if self._recovery.on_lost is not None and _MANUAL in record.status:
            for j in np.flatnonzero(record.status == _MANUAL).tolist():
                self._backtrack(j, index)
        if self._schedule.pending:
            self._smooth(final=False)

    def close(self):
        """Close the files of a ``store`` folder (the frames so far stay there);
        further frames cannot be added."""
        if self._started:
            self._history.close()

    def result(self) -> Result:
        """All frames so far as a :class:`Result` (pending smoothing is applied)."""
        if not self._started:
            raise RuntimeError("call start(frames, init) before result()")
        self._smooth(final=True)
        return self._history.result(self.names, self.params.replace(presmooth=self._prep.sigma))

    # -------------------------------------------------------------- internals
    def _remember(self, j, index, frame, xy):
        """Point ``j`` placed at (x, y) ``xy`` in frame ``index`` (``frame``), elsewhere: that
        window pulls its matches as its earlier placements' do (a re-track's; it checks the fit)."""
        current = self._prep.prepare(frame, index)[1].whole()
        self._points.remember(j, *self._matcher.cut(current, xy))

    def _close_frame(self, frames, record):
        """Append ``record`` for a frame whose step was cut short
        (:meth:`FrameStep.cut_short`)."""
        self._history.append(self._step.cut_short(frames, record))
        self._grey, self._frame = frames.grey, frames.current_frame
        self._recent.append(frames.grey)

    def _latest(self):
        last = self._history.last()
        return last.reported.copy(), last.status.copy()

    def _settle_common(self, frames, start):
        """Settle ``frames[start:]`` while each is a common frame
        (:meth:`CommonFrames.settle`); how many it settled."""
        settled = self._common.settle(frames, start)
        for grey, current, record in settled:
            self._history.append(record)
            self._grey, self._frame = grey, current
            self._recent.append(grey)
        return len(settled)

    # The compiled common frame's step, or None where the tracker judges every
    # frame itself (the same results, to the bit).
    _lean = property(lambda self: self._common.lean,
                     lambda self, lean: setattr(self._common, "lean", lean))

    def _backtrack(self, j, index):
        """Point j was placed by hand in frame ``index``: mend the trajectory
        before it (:func:`~fantrack.tracking.backtrack.track_back`)."""
        if self.params.backtrack_window > 0 and len(self._recent) >= 2:
            track_back(Tracker, self.params, self._prep.sigma, self.names[j], self._recent,
                       self._history, j, index)

    def _smooth(self, final):
        """Run due smoothing; a point whose latest frame moved gets the template there."""
        last = self._history.last()
        for j in self._schedule.run_due(self._history, final):
            if last.status[j] in (Status.TRACKED, Status.CORRECTED):
                self._points.templates[j] = self._matcher.cut(self._frame.whole(),
                                                              last.tracked[j])[0]
