"""The common frame: one in which every point searched matches surely, settled
whole by the compiled kernel (``_lean.LeanStep``: the step, the statuses,
templates, counters and record in one call), and runs of such frames
settled several in one call. Any other frame goes back to the tracker's own
step (:mod:`fantrack.tracking.frame_step`), with the same results either way.
"""
from __future__ import annotations

import numpy as np

from fantrack.matching import threads
from fantrack.matching.engines import run_common_frames

__all__ = ["CommonFrames"]


class CommonFrames:
    """A tracking run's compiled common frames, where they apply: no template
    blending, no forward-backward check, nobody to ask (and so no tracking
    back from an answer), no groups, links or bodies.

    Parameters
    ----------
    params : Params
    n_points : int
    applies : bool
        Whether the run's other parts allow it (nobody to ask, no groups,
        links or bodies).
    matcher, points, history, prep, schedule, neighbours, bodies
        The run's matcher, point states, history, frame preparation,
        smoothing schedule, neighbours and bodies (or None).

    Examples
    --------
    >>> import fantrack
    >>> from fantrack import synthetic
    >>> seq = synthetic.runner(length=6, seed=1)
    >>> tracker = fantrack.Tracker()
    >>> _ = tracker.start(seq.frames[0], seq.points[0])
    >>> tracker._common.lean is not None, tracker._common.settles_several()
    (True, True)
    """

    def __init__(self, params, n_points, applies, matcher, points, history, prep, schedule,
                 neighbours, bodies):
        self.params = params
        self.lean = None
        if applies and params.template_blend >= 1.0 and params.fb_tolerance <= 0:
            self.lean = matcher.lean_step(n_points)
        self._matcher = matcher
        self._points = points
        self._history = history
        self._prep = prep
        self._schedule = schedule
        self._neighbours = neighbours
        self._bodies = bodies

    def match(self, frames):
        """The matcher's step of every point (:meth:`FrameStep.match <fantrack.tracking.frame_step.FrameStep.match>`) through its
        compiled common frame (``_lean.LeanStep``): ``(record, None)`` when that
        settled the frame, else ``(None, (outcome, hist, depth, ok))`` as
        :meth:`FrameStep.match <fantrack.tracking.frame_step.FrameStep.match>` returns them, nothing taken yet."""
        pts, last = self._points, self._history.last()
        # (The last tracking positions are the step's; presmoothed only around them.)
        current = frames.current_frame.around(last.tracked, self._matcher.reach, pts.active)
        strayed = self._neighbours.known(frames.index)
        common, got = self.lean.run(pts, self._history.last_tracked(3), current, frames.index,
                                     threads.step_threads(len(last.status)), last.status,
                                     strayed, None if strayed is not None else
                                     lambda record: self._neighbours_test(record, frames.index))
        if common:
            return got, None
        outcome, hist, depth = got
        return None, (outcome, hist, depth, outcome.n_keep > 0)

    def _neighbours_test(self, record, index):
        """The neighbours' test of a frame whose every searched point matched
        (``record``), as :meth:`FrameStep.judge <fantrack.tracking.frame_step.FrameStep.judge>` runs it: uint8 (J,), 1 where strayed."""
        pts = self._points
        points = np.arange(len(pts.active)) if pts.all_active() else pts.active_points()
        found = np.zeros(len(pts.active), np.uint8)
        found[points] = self._neighbours.strayed(points, record, index)
        return found

    def settles_several(self):
        """Whether runs of common frames can go to one compiled call
        (:meth:`settle`): a compiled lean step, no bodies, a frame's
        smoothing independent of the points (none, or float frames, smoothed
        whole) and a step in one thread (fewer than its split's points)."""
        prep = self._prep
        return (self.lean is not None and self._bodies is None
                and not (prep.sigma > 0 and prep.dtype.kind != "f")
                and threads.step_threads(len(self._points.active)) == 1)

    def frames_to_read(self):
        """How many frames the batch call should read before taking them
        (``fantrack.tracking.feeding.advance_frames``): up to and including the next frame in
        which the neighbours are tested (settled several at a time are only
        the frames between tests), at most the compiled call's
        ``max_frames`` + 1; 1 when frames cannot be settled several at a
        time."""
        if not self.settles_several():
            return 1
        index, most = len(self._history), self.lean.max_frames
        known = self._neighbours.known
        if known(index) is None:
            return 1                    # this frame is tested: one at a time
        k = 1                           # (k frames from index are not tested)
        while k <= most and known(index + k) is not None:
            k += 1
        return k + 1 if k <= most else most

    def settle(self, frames, start):
        """Settle ``frames[start:]`` from the first while each is a common frame
        (``fantrack.matching.engines.run_common_frames``): a list of (grey, matched frame, record) of
        those it settled, for the tracker to take in order; empty where it
        cannot (not :meth:`settles_several`, a smoothing pending, a test of
        the neighbours due, a frame missing or refused, which the tracker's
        own step then takes)."""
        if self._schedule.pending or not self.settles_several():
            return []
        pts, prep = self._points, self._prep
        index = len(self._history)
        strayed = self._neighbours.known(index)
        if strayed is None:
            return []
        prepared = []
        for frame in frames[start:start + self.lean.max_frames]:
            at = index + len(prepared)
            if frame is None or self._neighbours.known(at) is None:
                break
            try:
                prepared.append(prep.prepare(frame, at))
            except (ValueError, TypeError):
                break                   # (refused: _advance raises it in its turn)
        if not prepared:
            return []
        records = run_common_frames(self.lean, pts, self._history.last_tracked(3),
                                    [current.whole() for _, current in prepared], index,
                                    self._history.last().status, strayed,
                                    self.params.reacquire_radius > 0)
        return [(grey, current, record) for (grey, current), record in zip(prepared, records)]
