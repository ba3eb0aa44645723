"""Track one point again from a frame a person corrected, forwards or backwards.

A person who fixes a point in frame t wants the frames after it (or before it)
to follow the fix, but not everything else undone: re-tracking runs the
library's tracker on that point from its position in frame t and replaces
its trajectory only as far as it needs to. A point with a group or links
(``Params.groups``, ``Params.links``) is tracked with them, starting where
they stand in frame t, so that its body carries it where its own window
cannot be matched, as in the run; only its own trajectory changes. Its
matches are pulled by its windows where a person placed it in other frames
(the ``EARLIER_ANCHORS`` nearest to frame t) besides the correction's, as
the run's are by its earlier placements: a limb looks different at each
phase of its movement, and each placement is exact at its own. It stops

* at the next frame where the point was placed by hand (a person's placement
  is never overwritten),
* where the new trajectory rejoins the old one (``REJOIN_FRAMES`` frames in a
  row within ``smoothing.JOIN_PX``, the old one matched there): from there on
  the two are the same,
* where the new run loses the point (its frames from the last match on keep
  the old values, to be looked at),
* at ``limit`` frames, at the end of the frames, or when cancelled.

Of the frames re-tracked, it takes over only those that look more like the
point than the old ones: each old and new position is scored by its window's
likeness to the point's windows where a person placed it (the
``LIKENESS_REFERENCES`` placements nearest to the correction, the correction
included), and each frame takes the new or the old position along the one
path from the correction to the old frame after the span that keeps the most
likeness, less a cost for every jump it makes
(:func:`fantrack.tracking.fusion.fuse_paths`). So a re-track does not replace
a stretch of old positions that looked more like the point than what would
replace them; where the old frames after the last new one taken stay, the
patch's reason is 'kept'.

In a run checked by round trips (:mod:`fantrack.tracking.round_trip`), the
frames re-tracked are checked as the run was: the point is tracked back from
every ``ROUND_TRIP_FRAMES``-th of them, a forward re-track's no further back
than the correction, so that the review flags where the new stretch went wrong.

The outcome is a :class:`Patch`: the point's new rows over a span of frames,
applied with :func:`apply_patch`, so that the caller can keep the old rows for
undo.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fantrack._validation import InputError, InputTypeError
from fantrack.method.similarity import kernel_frame, window_inside
from fantrack.result import Result
from fantrack.method.smoothing import JOIN_PX
from fantrack.status import Status
from fantrack.tracking.fusion import fuse_paths
from fantrack.tracking.groups import check_groups, check_links, for_members
from fantrack.tracking.placed_windows import likeness, placed_references
from fantrack.tracking.round_trip import patch_round_trips
from fantrack.tracking.pointstate import EARLIER_ANCHORS
from fantrack.tracking.tracker import Tracker

__all__ = ["Patch", "retrack", "apply_patch", "REJOIN_FRAMES", "FIELDS"]

#: The new and old trajectories agree in this many frames in a row: rejoined.
REJOIN_FRAMES = 5

#: The per-frame arrays of a Result a patch carries, by field name.
FIELDS = ("points", "status", "phi", "score", "reference_phi", "confidence", "disagreement",
          "round_trip")

#: Positions before the start this confident give the re-track its speed.
TRUSTED = 0.5

#: Old statuses a new trajectory can rejoin (a position that was matched).
_MATCHED = (Status.TRACKED, Status.CORRECTED, Status.RECOVERED)
#: New statuses that end a re-track (the point is gone).
_GONE = (Status.LOST, Status.OUT_OF_FRAME)


@dataclass(frozen=True)
class Patch:
    """New rows of one point over frames ``start`` to ``stop - 1``.

    Attributes
    ----------
    point : int
        Index of the point (column of the Result).
    start, stop : int
        The span of frames replaced (``stop`` exclusive); empty when
        ``start == stop``.
    values : dict of str to ndarray
        For each of :data:`FIELDS`, the new values over the span: points
        shape (stop - start, 2) in (x, y), the others (stop - start,).
    reason : str
        Why it ended: 'end', 'manual', 'rejoined', 'lost', 'limit',
        'cancelled', or 'kept' (the old frames after it look more like the
        point than the new ones).

    Examples
    --------
    >>> values = {name: np.zeros((2, 2) if name == "points" else 2) for name in FIELDS}
    >>> Patch(point=1, start=5, stop=7, values=values, reason="end").n_frames
    2
    """

    point: int
    start: int
    stop: int
    values: dict
    reason: str

    @property
    def n_frames(self) -> int:
        return self.stop - self.start


def retrack(result, store, point, frame, *, direction="forward", limit=None, progress=None,
            cancelled=None) -> Patch:
    """Track ``point`` again from its position in ``frame``.

    Parameters
    ----------
    result : Result
        The run; its parameters are used. The point's group and links are
        tracked with it from where they stand in ``frame`` (those with a
        position whose window fits the frame), for its body's sake; their
        own trajectories are left as they are.
    store : fantrack.io.framestore.FrameStore
        The run's frames, by index.
    point : int or str
        Index or name of the point.
    frame : int
        Where to start: the point's position there (a correction, usually)
        is kept and tracking goes on from it.
    direction : {'forward', 'backward'}
    limit : int, optional
        At most this many frames are tracked.
    progress : callable, optional
        ``progress(done, total)`` after each frame.
    cancelled : callable, optional
        Asked after each frame; True stops the re-track (what was tracked
        until then is kept).

    Returns
    -------
    Patch
        Over the frames after ``frame`` (forward) or before it (backward).

    Examples
    --------
    The knee slipped in frame 10; a person put it back and re-tracked:

    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> from fantrack.io.framestore import open_store
    >>> seq = synthetic.runner(length=30, seed=2)
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, seq.frames)
    >>> run = track(seq.frames, seq.points[:3])
    >>> patch = retrack(run, open_store(path), "knee", 10)
    >>> patch.start, patch.reason in ("end", "rejoined")
    (11, True)
    """
    j = _check_point(result, point)
    frame = _check_frame(result, frame, "frame")
    _check_request(result, store, j, frame, direction, limit)
    step = 1 if direction == "forward" else -1
    end, reason = _span(result, j, frame, step, limit)
    if abs(end - frame) - 1 <= 0:
        return _patch(j, frame + step, frame + step, step, [], reason, result)
    lead = _lead_in(result, j, frame, step)
    likeness = _Likeness(result, store, j, frame)
    new, done, reason = _track_span(result, store, j, frame, end, step, lead, reason,
                                    progress, cancelled, likeness)
    first = len(lead)                # the new run's row of frame + step
    keep = _kept(new, first, done, reason)
    replaced = frame + step * np.arange(1, keep + 2)
    inside = (replaced >= 0) & (replaced < result.n_frames)
    old_xy = np.full((keep + 1, 2), np.nan)
    old_xy[inside] = result.points[replaced[inside], j]
    # The new (0) or the old (1) position, frame by frame: the path from the
    # correction to the old track after the span that keeps the most likeness.
    path = fuse_paths(np.stack([new.points[first:first + keep, 0], old_xy[:keep]]),
                      np.stack([likeness.new[:keep], likeness.old[:keep]]),
                      result.points[frame, j], old_xy[keep])
    taken = np.flatnonzero(path == 0)
    last = int(taken[-1]) + 1 if taken.size else 0
    if last < keep:
        keep, reason = last, "kept"
    rows = list(range(first, first + keep))
    patch = _patch(j, frame + step, frame + step * (keep + 1), step, rows, reason, new)
    kept_old = replaced[:keep][path[:keep] == 1]
    for name in FIELDS:
        patch.values[name][kept_old - patch.start] = np.asarray(getattr(result, name))[kept_old, j]
    checked = np.isfinite(np.asarray(result.round_trip)).any()
    if patch.n_frames and checked and (cancelled is None or not cancelled()):
        # The new stretch of a checked run is checked as the run was, with its companions.
        patch.values["round_trip"][:] = patch_round_trips(
            result, store, patch, _partners(result, j), floor=frame if step == 1 else 0)
    return patch


def _kept(new, first, done, reason):
    """How many of the ``done`` re-tracked frames (rows ``first`` on of the
    run ``new``, the point its first column) replace the old ones."""
    if reason == "rejoined":
        return done - REJOIN_FRAMES  # from the first agreeing frame on, the old rows stay
    if reason == "lost":
        keep = done - 1
        while keep > 0 and new.status[first + keep - 1, 0] == Status.PREDICTED:
            keep -= 1                # predictions that led to the loss: the old rows stay
        return keep
    return done


class _Likeness:
    """Each re-tracked frame's old and new position scored against the
    point's hand-placed windows (the LIKENESS_REFERENCES placements nearest
    to the correction): the best NCC of its window against any of them, 0
    without a position, a window inside the frame or a textured window."""

    def __init__(self, result, store, j, frame):
        p = result.params
        self.u, self.v = p.u, p.v

        def window_at(t):
            image = store.frame(t)
            return None if image is None else kernel_frame(image), result.points[t, j]

        placed = np.flatnonzero(result.status[:, j] == Status.MANUAL).tolist()
        self.references = placed_references(placed, frame, window_at, self.u, self.v)
        self.old, self.new = [], []

    def add(self, image, old, new):
        """Score the old and the new (x, y) in the frame ``image`` (None: a
        frame that could not be decoded, where neither is scored)."""
        frame = None if image is None else kernel_frame(image)
        self.old.append(likeness(self.references, frame, old, self.u, self.v))
        self.new.append(likeness(self.references, frame, new, self.u, self.v))


def _check_request(result, store, j, frame, direction, limit):
    """Raise for a direction, limit, frame store or start retrack cannot use."""
    if direction not in ("forward", "backward"):
        raise InputError(f"direction={direction!r}: 'forward' or 'backward'")
    if limit is not None:
        if not isinstance(limit, (int, np.integer)) or isinstance(limit, bool):
            raise InputTypeError(f"limit must be an integer or None, got {type(limit).__name__}")
        if limit < 1:
            raise InputError(f"limit={limit}: at least 1 frame")
    if store.n_frames < result.n_frames:
        raise InputError(f"{store.description} has {store.n_frames} frames, the run "
                         f"{result.n_frames}: is it this run's input?")
    if not np.all(np.isfinite(result.points[frame, j])):
        raise InputError(f"point {result.names[j]!r} has no position in frame {frame} to "
                         f"track from: place it there first")


def _span(result, j, frame, step, limit):
    """Where a re-track from ``frame`` in direction ``step`` must stop
    (exclusive) and why: the run's end, the point's next hand-placed frame,
    or ``limit``."""
    end = result.n_frames if step == 1 else -1
    reason = "end"
    for t in range(frame + step, end, step):
        if result.status[t, j] == Status.MANUAL:
            end, reason = t, "manual"
            break
    if limit is not None and abs(end - frame) - 1 > limit:
        end, reason = frame + step * (limit + 1), "limit"
    return end, reason


def _track_span(result, store, j, frame, end, step, lead, reason, progress, cancelled,
                likeness):
    """Track point ``j`` from ``lead`` (its positions up to ``frame``), with
    its :func:`_companions` from where they stand in ``frame``, towards
    ``end``; stop where it is lost, where it has rejoined the old track for
    REJOIN_FRAMES frames, or when cancelled. ``likeness`` scores the old and
    new position of each frame tracked.

    Returns the run (point ``j`` its first column), the number of frames
    tracked after ``frame`` and the reason the span ended."""
    total = abs(end - frame) - 1
    frames = store.frames(frame - step * (len(lead) - 1), end, step=step)
    try:
        first = [next(frames) for _ in lead]
        members = _companions(result, j, frame, first[-1])
        names = [result.names[k] for k in members]
        tracker = Tracker(for_members(result.params.replace(policy="predict"), names),
                          names=names)
    except BaseException:
        frames.close()
        raise
    start = np.repeat(result.points[frame, members][None], len(lead), axis=0)
    start[:, 0] = lead                    # (the others stand where they are in ``frame``)
    done = agree = 0
    try:
        tracker.start(first if len(lead) > 1 else first[0], start if len(lead) > 1 else start[0])
        _recall_placements(tracker, result, store, j, frame)
        for t, image in zip(range(frame + step, end, step), frames):
            positions, status = tracker.update(image)
            done += 1
            likeness.add(image, result.points[t, j], positions[0])
            if progress is not None:
                progress(done, total)
            if Status(int(status[0])) in _GONE:
                reason = "lost"
                break
            old = result.points[t, j]
            near = (result.status[t, j] in _MATCHED and status[0] in _MATCHED
                    and np.all(np.isfinite(old))
                    and math.hypot(*(positions[0] - old)) <= JOIN_PX)
            agree = agree + 1 if near else 0
            if agree >= REJOIN_FRAMES:
                reason = "rejoined"
                break
            if cancelled is not None and cancelled():
                reason = "cancelled" if done < total else reason
                break
    finally:
        frames.close()
        tracker.close()
    return tracker.result(), done, reason


def _recall_placements(tracker, result, store, j, frame):
    """The point's windows where a person placed it in other frames (the
    EARLIER_ANCHORS nearest to ``frame``) pull the re-track's matches as
    they pulled the run's: a limb looks different at each phase of its
    movement, and each placement is exact at its own."""
    others = np.flatnonzero(result.status[:, j] == Status.MANUAL)
    others = others[(others != frame) & np.isfinite(result.points[others, j]).all(axis=1)]
    nearest = sorted(others.tolist(), key=lambda t: abs(t - frame))[:EARLIER_ANCHORS]
    for t in reversed(nearest):      # (the nearest last: the newest, kept longest)
        image = store.frame(t)
        if image is not None and window_inside(result.points[t, j][None], np.shape(image)[:2],
                                               result.params.u, result.params.v)[0]:
            tracker._remember(0, t, image, result.points[t, j])


def _companions(result, j, frame, image):
    """Point ``j`` and the points of its group and links (``Params.groups``,
    ``Params.links``) that stand in ``frame`` (the frame ``image``) with
    their windows inside it: indices, ``j`` first."""
    p = result.params
    others = _partners(result, j)
    if not others or np.ndim(image) < 2:
        return [j]                   # (an undecodable frame: the start refuses it)
    xy = result.points[frame, others]
    fits = np.isfinite(xy).all(axis=1)
    fits[fits] = window_inside(xy[fits], np.shape(image)[:2], p.u, p.v)
    return [j] + [k for k, ok in zip(others, fits) if ok]


def _partners(result, j):
    """The points of point j's group and links, by index (j not among them)."""
    p, names = result.params, list(result.names)
    return sorted(set(check_groups(p.groups, names)[j].tolist())
                  | set(check_links(p.links, names)[j].tolist()))


def _lead_in(result, j, frame, step):
    """The point's positions in the two frames before ``frame`` (in the
    direction of tracking) and in ``frame``, when those two are trustworthy
    (matched or placed, confident, and no faster than ``v_max``), so that the
    re-track starts with the point's speed and acceleration; else just its
    position in ``frame``."""
    before = (frame - 2 * step, frame - step)
    if not all(0 <= t < result.n_frames for t in before):
        return [result.points[frame, j]]
    trusted = (Status.MANUAL,) + _MATCHED
    path = [result.points[t, j] for t in before] + [result.points[frame, j]]
    for t in before:
        if result.status[t, j] not in trusted or not result.confidence[t, j] >= TRUSTED:
            return [path[-1]]
    steps = [math.hypot(*(b - a)) for a, b in zip(path, path[1:])]
    if not all(np.isfinite(steps)) or max(steps) > result.params.v_max:
        return [path[-1]]
    return path


def _patch(j, first, past, step, rows, reason, new):
    """A Patch from ``rows`` of the run ``new`` (the point its first column), frames ``first``
    onwards in the direction ``step`` (``past`` exclusive)."""
    values = {name: np.asarray(getattr(new, name))[rows, 0] if rows else
              np.empty((0, 2) if name == "points" else (0,))
              for name in FIELDS}
    if step == 1:
        return Patch(j, first, past, values, reason)
    values = {name: v[::-1].copy() for name, v in values.items()}
    return Patch(j, past + 1, first + 1, values, reason)


def apply_patch(arrays, patch):
    """Write ``patch`` into ``arrays`` (a dict of the writable (T, J[, 2])
    arrays named in :data:`FIELDS`); returns the rows it replaced, as a Patch
    (apply that to undo).

    Examples
    --------
    >>> arrays = {name: np.zeros((4, 1, 2) if name == "points" else (4, 1)) for name in FIELDS}
    >>> new = {name: np.ones((2, 2) if name == "points" else 2) for name in FIELDS}
    >>> undo = apply_patch(arrays, Patch(0, 1, 3, new, "end"))
    >>> arrays["points"][:, 0, 0].tolist()
    [0.0, 1.0, 1.0, 0.0]
    >>> _ = apply_patch(arrays, undo)
    >>> arrays["points"][:, 0, 0].tolist()
    [0.0, 0.0, 0.0, 0.0]
    """
    j, a, b = patch.point, patch.start, patch.stop
    before = {name: arrays[name][a:b, j].copy() for name in FIELDS}
    for name in FIELDS:
        arrays[name][a:b, j] = patch.values[name]
    return Patch(j, a, b, before, patch.reason)


def result_arrays(result):
    """Writable copies of ``result``'s per-frame arrays, by field name."""
    return {name: np.array(getattr(result, name)) for name in FIELDS}


def result_from(arrays, like):
    """A Result of ``arrays`` (by field name), named and parametrised as ``like``."""
    return Result(names=like.names, params=like.params,
                  **{name: np.array(arrays[name]) for name in FIELDS})


def _check_point(result, point):
    if isinstance(point, str):
        if point not in result.names:
            raise InputError(f"point={point!r}: the points are {', '.join(result.names)}")
        return result.names.index(point)
    if not isinstance(point, (int, np.integer)) or isinstance(point, bool):
        raise InputTypeError(f"point must be a name or an index, got {type(point).__name__}")
    if not 0 <= point < len(result.names):
        raise InputError(f"point={point}: indices are 0 to {len(result.names) - 1}")
    return int(point)


def _check_frame(result, frame, name):
    if not isinstance(frame, (int, np.integer)) or isinstance(frame, bool):
        raise InputTypeError(f"{name} must be an integer, got {type(frame).__name__}")
    if not 0 <= frame < result.n_frames:
        raise InputError(f"{name}={frame}: frames are 0 to {result.n_frames - 1}")
    return int(frame)
