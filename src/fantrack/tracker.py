"""The tracker: the streaming :class:`Tracker` and the batch call :func:`track`.

Each frame: every active point is stepped into it by the matcher
(``fantrack.matching``: prediction, fan, NCC, N-set, F, anchor); matches that
fail go to recovery (``fantrack.recovery``: correction, asking, policy); the
frame is recorded (``fantrack.history``) and smoothing runs around points a
person placed (``fantrack.smoothing``). A frame that needs none of recovery is
settled by the matcher's compiled common frame (``_ncc.LeanStep``: the step,
the statuses, templates, counters and record in one call; the batch call
:func:`track` hands it runs of such frames at once); any other is judged
here, with the same results either way. This module only orchestrates.
"""
from __future__ import annotations

import collections
from typing import Callable, Optional

import numpy as np

from . import motion, threads
from .bodies import Bodies
from .history import PHI, FrameRecord, History
from .matching import make_matcher
from .params import Params
from .pointstate import PointStates
from .preparation import FramePreparation
from .recovery import FramePair, LostEvent, Recovery, TrackingLost, fell_from_likeness
from .references import ROTATIONS, context_shape
from .result import Result
from .smoothing import SmoothingSchedule, join_backwards
from .status import Status
from ._validation import (InputError, InputTypeError, as_gray_frame, as_points, check_names,
                          check_start_points, check_window_fits, start_frames)

#: Status.MANUAL as a plain int: quicker to compare with the status array every frame.
_MANUAL = int(Status.MANUAL)

__all__ = ["Tracker", "track", "LostEvent", "TrackingLost", "JOINT_NAMES", "SKELETON"]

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
        self._points = self._start_states(placed[-1], fits)
        self._every = np.arange(placed.shape[1])      # every point, in order
        self._every.flags.writeable = False
        self._schedule = SmoothingSchedule(p)
        # Frames as given, newest last, for tracking back from a point a person
        # placed: kept only when a person can be asked.
        keep = p.backtrack_window + 1 if self.on_lost is not None else 1
        self._recent = collections.deque(grey, maxlen=keep)
        # Each group matched also as one body (``fantrack.bodies``).
        self._bodies = None
        if p.groups and p.body_size > 0:
            self._bodies = Bodies(p.groups, self.names, p, self._points, self._history,
                                  self._matcher)
            self._bodies.start(grey[-1], placed[-1], fits, len(self._history) - 1)
        self._recovery = Recovery(p, self.names, self.on_lost, self._matcher, self._points,
                                  self._history, self._schedule, self._bodies)
        # The common frame in one compiled call, where nothing it skips applies:
        # template blending, the forward-backward check, asking a person
        # (and tracking back from an answer), groups and links.
        self._lean = None
        if p.template_blend >= 1.0 and p.fb_tolerance <= 0 and self.on_lost is None \
                and self._bodies is None and not self._recovery.groups.any:
            self._lean = self._matcher.lean_step(placed.shape[1])
        self._started = True
        return self._latest()

    def _start_states(self, points, fits):
        """Point states from the (J, 2) placed ``points``; those that do not
        ``fit`` get empty windows and are not searched. Their contexts are
        made from (a copy of) the start frame when a wide search first needs
        them."""
        side = (2 * self.params.v + 1, 2 * self.params.u + 1)
        k = 1 + len(ROTATIONS)
        contexts = np.zeros((len(points), k) + context_shape(self.params.u, self.params.v))
        empty = (np.zeros(side), np.zeros(2), np.zeros((k,) + side), None)
        start = self._frame.whole()
        windows, offsets, references, _ = zip(*(
            self._matcher.placed_windows(start, point, contexts=False) if ok else empty
            for point, ok in zip(points, fits)))
        # A copy: the caller may reuse the start frame's array.
        start, centres = start.copy(), np.asarray(points) - np.asarray(offsets)
        matcher = self._matcher

        def make_context(j):
            return matcher.context_of(start, centres[j]) if fits[j] else contexts[j]
        states = PointStates(windows, offsets, references, contexts, make_context)
        states.went(~fits)
        states.placed_at[:] = len(self._history) - 1
        states.last_seen[:] = np.where(fits[:, None], points, np.nan)   # the start's misfits: NaN
        return states

    def update(self, frame):
        """Track every active point into the next frame.

        Parameters
        ----------
        frame : ndarray, shape (H, W) or (H, W, 3), or None
            None for a frame that is missing (a video frame that could not be
            decoded): it gets a row in which every point still searched has
            status NO_FRAME and no position, and their motion carries on
            across it.

        Returns
        -------
        points : ndarray, shape (J, 2)
            (x, y) per point in this frame; NaN where it has none.
        status : ndarray of int8, shape (J,)
        """
        self._advance(frame)
        return self._latest()

    def _advance(self, frame):
        """:meth:`update` without making its return value (the batch call
        reads only the result at the end)."""
        if not self._started:
            raise RuntimeError("call start(frames, init) before update(frame)")
        index = len(self._history)
        if frame is None:
            self._skip()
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
            if self._lean is not None:
                record, stepped = self._lean_match(frames)
            else:
                record, stepped = None, self._match(frames)
            if record is None:
                outcome, hist, depth, ok = stepped
                every = np.count_nonzero(ok) == len(ok)     # (quicker than .all())
                # (Made first: what recovery raises leaves the matches in it.)
                record = self._record_of(outcome, ok, every)
                self._take_step(frames, record, outcome, hist, depth, ok, every)
            if self._bodies is not None:
                self._bodies.hold(frames, record)
            if not pts.all_active() and self.params.reacquire_radius > 0:
                # Points lost before this frame whose next search is due (those
                # that went in this frame were searched for in it).
                due = ~pts.active & (index - pts.searched_at >= pts.search_gap)
                if np.count_nonzero(due):
                    self._recovery.look_for_lost(np.flatnonzero(due), frames, record)
        except BaseException:
            # TrackingLost, an error in on_lost, Ctrl-C: the frame still gets its
            # row, so that rows keep matching the frames fed; the points it
            # left without a position are lost (and looked for again later).
            self._close_frame(frames, self._blank_record() if record is None else record)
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
    def _skip(self):
        """A missing frame: its row has no positions; points still searched are
        NO_FRAME and carry on from their predictions (which the next frame's
        motion history holds as their tracking positions)."""
        record = self._blank_record()
        active = self._points.active_points()
        hist = self._history.recent(self._every, 3)
        depth = self._points.depths(len(self._history))
        for j in active.tolist():
            record.tracked[j] = motion.predict(hist[j, hist.shape[1] - depth[j]:])[2]
        record.status[active] = Status.NO_FRAME
        self._history.append(record)
        self._recent.clear()         # tracking back from a placed point stops at a gap

    def _close_frame(self, frames, record):
        """Append ``record`` for a frame whose step was cut short: the points
        still searched that it left without a position become LOST."""
        unplaced = [j for j in range(len(record.status))
                    if self._points.active[j] and not np.all(np.isfinite(record.tracked[j]))]
        for j in unplaced:
            self._recovery.went(j, frames.index)
            record.clear_point(j, Status.LOST)
        self._history.append(record)
        self._grey, self._frame = frames.grey, frames.current_frame
        self._recent.append(frames.grey)

    def _latest(self):
        last = self._history.last()
        return last.reported.copy(), last.status.copy()

    def _blank_record(self):
        """This frame's record before any point is placed in it: no positions;
        statuses (LOST, OUT_OF_FRAME) carried over from the frame before."""
        record = FrameRecord.empty(self._history.n_points)
        record.status[:] = self._history.last().status
        return record

    def _match(self, frames):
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

    def _take_step(self, frames, record, outcome, hist, depth, ok, every):
        """The step of every point (:meth:`_match`; ``every``: all matched) into
        ``record`` (:meth:`_record_of`): the matches taken and judged, the
        points without one recovered."""
        pts = self._points
        if every:                           # every point matched
            pts.matched(slice(None), outcome.fresh, self.params.template_blend)
            self._judge(self._every, outcome, None, _own_history(hist, depth), frames, record)
        else:
            failed = np.flatnonzero(pts.active & ~ok)     # (before any is judged away)
            matched = np.flatnonzero(ok)
            if len(matched):
                pts.matched(matched, outcome.fresh[matched], self.params.template_blend)
                self._judge(matched, outcome, matched, _own_history(hist, depth, matched),
                            frames, record)
            m = hist.shape[1]
            for j in failed.tolist():
                self._recover(j, hist[j, m - depth[j]:], outcome, j, frames, record)

    def _lean_match(self, frames):
        """The matcher's step of every point (:meth:`_match`) through its
        compiled common frame (``_ncc.LeanStep``): ``(record, None)`` when that
        settled the frame, else ``(None, (outcome, hist, depth, ok))`` as
        :meth:`_match` returns them, nothing taken yet."""
        pts, last = self._points, self._history.last()
        # (The last tracking positions are the step's; presmoothed only around them.)
        current = frames.current_frame.around(last.tracked, self._matcher.reach, pts.active)
        strayed = self._recovery.neighbours.known(frames.index)
        common, got = self._lean.run(pts, self._history.last_tracked(3), current, frames.index,
                                     threads.step_threads(len(last.status)), last.status,
                                     strayed, None if strayed is not None else
                                     lambda record: self._neighbours_test(record, frames.index))
        if common:
            return got, None
        outcome, hist, depth = got
        return None, (outcome, hist, depth, outcome.n_keep > 0)

    def _neighbours_test(self, record, index):
        """The neighbours' test of a frame whose every searched point matched
        (``record``), as :meth:`_judge` runs it: uint8 (J,), 1 where strayed."""
        pts = self._points
        points = self._every if pts.all_active() else pts.active_points()
        found = np.zeros(len(self._every), np.uint8)
        found[points] = self._recovery.neighbours.strayed(points, record, index)
        return found

    def _settles_several(self):
        """Whether runs of common frames can go to one compiled call
        (:meth:`_settle_common`): a compiled lean step, no bodies, a frame's
        smoothing independent of the points (none, or float frames, smoothed
        whole) and a step in one thread (fewer than its split's points)."""
        prep = self._prep
        return (self._lean is not None and self._bodies is None
                and not (prep.sigma > 0 and prep.dtype.kind != "f")
                and threads.step_threads(len(self._points.active)) == 1)

    def _frames_to_read(self):
        """How many frames the batch call should read before taking them
        (:meth:`_advance_frames`): up to and including the next frame in
        which the neighbours are tested (settled several at a time are only
        the frames between tests), at most the compiled call's
        ``max_frames`` + 1; 1 when frames cannot be settled several at a
        time."""
        if not self._settles_several():
            return 1
        index, most = len(self._history), self._lean.max_frames
        known = self._recovery.neighbours.known
        if known(index) is None:
            return 1                    # this frame is tested: one at a time
        k = 1                           # (k frames from index are not tested)
        while k <= most and known(index + k) is not None:
            k += 1
        return k + 1 if k <= most else most

    def _advance_frames(self, frames):
        """:meth:`_advance` of each of ``frames`` (a list, in order), yielding
        after each; runs of common frames settled several at a time in one
        compiled call (:meth:`_settle_common`), the same to the bit as one
        at a time. What :meth:`_advance` raises for a frame is raised there,
        the frames before it taken."""
        i = 0
        while i < len(frames):
            settled = self._settle_common(frames, i)
            for _ in range(settled):
                yield
            i += settled
            if i < len(frames):
                self._advance(frames[i])
                i += 1
                yield

    def _settle_common(self, frames, start):
        """Settle ``frames[start:]`` from the first while each is a common frame
        (``LeanStep.run_frames``): how many it settled (0 where it cannot:
        not :meth:`_settles_several`, a smoothing pending, a test of the
        neighbours due, a frame missing or refused, which :meth:`_advance`
        then takes)."""
        if self._schedule.pending or not self._settles_several():
            return 0
        pts, prep = self._points, self._prep
        index = len(self._history)
        strayed = self._recovery.neighbours.known(index)
        if strayed is None:
            return 0
        prepared = []
        for frame in frames[start:start + self._lean.max_frames]:
            at = index + len(prepared)
            if frame is None or self._recovery.neighbours.known(at) is None:
                break
            try:
                prepared.append(prep.prepare(frame, at))
            except (ValueError, TypeError):
                break                   # (refused: _advance raises it in its turn)
        if not prepared:
            return 0
        records = self._lean.run_frames(pts, self._history.last_tracked(3),
                                        [current.whole() for _, current in prepared], index,
                                        self._history.last().status, strayed,
                                        self.params.reacquire_radius > 0)
        for (grey, current), record in zip(prepared, records):
            self._history.append(record)
            self._grey, self._frame = grey, current
            self._recent.append(grey)
        return len(records)

    def _record_of(self, outcome, ok, every):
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

    def _accept(self, points, outcome, rows, hists, frames, record):
        """``points`` take their chosen candidates (outcome rows ``rows``) into
        ``record``, then are judged (:meth:`_judge`; ``hists`` as it takes them)."""
        self._points.matched(points, outcome.fresh[rows], self.params.template_blend)
        record.take_matches(points, outcome.tracked[rows], outcome.reported[rows],
                            outcome.phi[rows], outcome.score[rows], outcome.best[rows],
                            outcome.nsets(rows), outcome.reference_phi[rows], Status.TRACKED)
        self._judge(points, outcome, rows, hists, frames, record)

    def _judge(self, points, outcome, rows, hists, frames, record):
        """Matched ``points`` (outcome rows ``rows``, None for all in order) that
        are leaving the frame go out of it; those whose confidence is below
        ``doubt_below``, or (when a person can be asked) whose likeness fell
        from its level just after they were placed
        (:func:`~fantrack.recovery.fell_from_likeness`), or that left their
        group or their neighbours (``fantrack.neighbours``), are doubted
        (re-acquisition, then a person).
        ``hists(k)`` is the motion history (m, 2) of ``points[k]``."""
        pick = slice(None) if rows is None else rows
        gone = outcome.near_edge[pick]
        any_gone = np.count_nonzero(gone) > 0
        if any_gone:
            tracked = outcome.tracked[pick]
            gone = np.array([bool(near) and bool(motion.leaving_frame(
                hists(k)[None], tracked[k][None], self._prep.shape, self.params.u,
                self.params.v)[0]) for k, near in enumerate(gone.tolist())])
            for j in points[gone].tolist():
                self._recovery.went(int(j), frames.index)
                record.clear_point(j, Status.OUT_OF_FRAME)
        if self.params.doubt_below <= 0:
            return
        sure = outcome.confidence[pick]
        doubtful = sure < self.params.doubt_below
        if self._recovery.on_lost is not None:
            # (Only worth a question: without a person, searching for such
            # points cost a third more time per frame and found none of them.)
            doubtful |= fell_from_likeness(self._points, points, outcome.reference_phi[pick],
                                           frames.index)
        if self._recovery.groups.any:
            doubtful |= self._recovery.groups.off(points, record)
        if self._recovery.neighbours.any:
            doubtful |= self._recovery.neighbours.strayed(points, record, frames.index)
        if any_gone:
            doubtful &= ~gone             # (a point gone is not doubted)
        if np.count_nonzero(self._points.doubted):
            self._points.doubted[points[~doubtful]] = False
        if not np.count_nonzero(doubtful):
            return
        for k in np.flatnonzero(doubtful).tolist():
            self._recovery.doubt(int(points[k]), hists(k), outcome, k if rows is None else
                                 int(rows[k]), frames, record, float(sure[k]))

    def _recover(self, j, hist, outcome, a, frames, record):
        """Point j's match failed: correction where it found no candidate, then
        the forward-backward check again, then asking or the policy."""
        best_phi = float(outcome.phi_max[a])
        if outcome.n_keep[a] == 0:
            retry, retry_phi = self._recovery.correct(j, hist, frames)
            best_phi = max(best_phi, retry_phi)
            if retry is not None:
                hist, outcome, a = retry.history, retry.outcome, 0
        if outcome.n_keep[a] > 0:
            if self._matcher.consistent(outcome.fresh[a], frames.previous, hist[-1]):
                self._accept(np.array([j]), outcome, np.array([a]), lambda k: hist, frames,
                             record)
                return
            # Matched forward but not back: treat as no match at all.
            best_phi = min(best_phi, float(outcome.rows[a, outcome.best[a], PHI]))
        self._recovery.give_up(j, hist, int(outcome.n_region[a]), best_phi, frames, record)

    def _backtrack(self, j, index):
        """Point j was placed by hand in frame ``index``: track it back through
        the recent frames and mend the earlier trajectory (``smoothing.join_backwards``)."""
        p = self.params
        if p.backtrack_window <= 0 or len(self._recent) < 2:
            return
        back = Tracker(p.replace(policy="stop", doubt_below=0.0, reacquire_radius=0,
                                 backtrack_window=0, smooth_window=0, groups=(), links=(),
                                 presmooth=self._prep.sigma), names=[self.names[j]])
        back.start(self._recent[-1], self._history.last().reported[j:j + 1])
        for g in reversed(list(self._recent)[:-1]):
            _, status = back.update(g)
            if status[0] not in (Status.TRACKED, Status.CORRECTED):
                break
        join_backwards(self._history, j, index, back.result())

    def _smooth(self, final):
        """Run due smoothing; a point whose latest frame moved gets the template there."""
        last = self._history.last()
        for j in self._schedule.run_due(self._history, final):
            if last.status[j] in (Status.TRACKED, Status.CORRECTED):
                self._points.templates[j] = self._matcher.cut(self._frame.whole(),
                                                              last.tracked[j])[0]


def track(frames, init, *, params=None, names=None, on_lost=None, progress=None,
          store=None) -> Result:
    """Track hand-placed points through a whole sequence.

    Parameters
    ----------
    frames : ndarray or iterable
        A (T, H, W) greyscale or (T, H, W, 3) colour (BGR) array, or any
        iterable of 2-D or colour frames, consumed a few at a time (at most
        eight read ahead: runs of common frames are settled in one compiled
        call); a frame that cannot be read stops the run after the frames
        read before it are tracked.
    init : array_like, shape (J, 2) or (3, J, 2)
        (x, y) of each point in frame 0, or in frames 0, 1 and 2.
    params : Params, optional
    names : sequence of str, optional
    on_lost : callable, optional
        See :class:`Tracker`.
    progress : callable, optional
        Called as ``progress(frames_done)`` after each frame.
    store : str or path-like, optional
        Stream settled frames to this folder (see :class:`Tracker`).

    Returns
    -------
    Result

    Raises
    ------
    Exception
        Whatever stops the run midway (``TrackingLost``, an error in
        ``on_lost`` or in reading a frame, ``KeyboardInterrupt``) carries the
        frames tracked until then as its ``partial_result`` attribute.

    Examples
    --------
    >>> from fantrack import synthetic
    >>> seq = synthetic.runner(length=20, seed=3)
    >>> result = track(seq.frames, seq.points[:3], names=seq.names)
    >>> result.points.shape, result.names[0]
    ((20, 7, 2), 'head')
    >>> bool(np.hypot(*(result.points[19, 0] - seq.points[19, 0])) < 2)
    True
    """
    tracker = Tracker(params=params, names=names, on_lost=on_lost, store=store)
    init_arr = as_points(init, "init")
    n_start = 3 if init_arr.ndim == 3 else 1
    iterator, first = _split_start(frames, n_start)
    tracker.start(first, init_arr)
    del first
    done = n_start
    try:
        ended = False
        while not ended:
            # A few frames read at a time, so that common frames are settled
            # several in one compiled call; a frame that cannot be read
            # stops the run after those read before it are tracked.
            chunk, ended, error = _read_some(iterator, tracker._frames_to_read())
            for _ in tracker._advance_frames(chunk):
                done += 1
                if progress is not None:
                    progress(done)
            if error is not None:
                raise error
        if done == n_start:
            raise InputError(f"frames holds {n_start} frame(s); tracking from {n_start} initial "
                             f"frame(s) needs at least {n_start + 1}")
        return tracker.result()
    except BaseException as exc:
        _attach_partial(exc, tracker)
        raise
    finally:
        tracker.close()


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


def _attach_partial(exc, tracker):
    """Give ``exc`` the frames tracked so far as ``exc.partial_result`` (a
    :class:`Result`), so that an error or Ctrl-C midway loses no work."""
    try:
        exc.partial_result = tracker.result()
    except Exception:            # never hide the original error behind a second one
        return
    if hasattr(exc, "add_note"):
        exc.add_note(f"fantrack: the {exc.partial_result.n_frames} frames tracked before this "
                     f"are in the exception's .partial_result")


def _split_start(frames, n_start):
    """The frames as an iterator past the first ``n_start``, and those as a list."""
    too_few = f"tracking from {n_start} initial frame(s) needs at least {n_start + 1}"
    if isinstance(frames, np.ndarray):
        if frames.ndim not in (3, 4):
            raise InputError(f"frames must be a (T, H, W) or (T, H, W, 3) array, got shape "
                             f"{frames.shape}")
        if not np.issubdtype(frames.dtype, np.number) or frames.dtype == bool:
            raise InputTypeError(f"frames must be a real-valued image array, got dtype {frames.dtype}")
        if len(frames) <= n_start:
            raise InputError(f"frames holds {len(frames)} frame(s); {too_few}")
    try:
        iterator = iter(frames)
    except TypeError:
        raise InputTypeError(f"frames must be an array or an iterable of frames, got "
                        f"{type(frames).__name__}") from None
    first = []
    for frame in iterator:
        first.append(frame)
        if len(first) == n_start:
            break
    if len(first) < n_start:
        raise InputError(f"frames holds {len(first)} frame(s); {too_few}")
    return iterator, first


def _read_some(iterator, count):
    """Up to ``count`` frames from ``iterator``: ``(frames, ended, error)``,
    ``ended`` when it is exhausted or failed, ``error`` what reading the
    next frame raised (None if nothing did)."""
    frames = []
    try:
        for frame in iterator:
            frames.append(frame)
            if len(frames) >= count:
                return frames, False, None
    except BaseException as exc:       # (Ctrl-C too: the frames read are tracked first)
        return frames, True, exc
    return frames, True, None
