"""The round trip: each point tracked back from where the run has it, to see
whether it comes back.

A point that slid onto something else (the edge of a limb beside it, a
uniform body it slides along, a look-alike) often keeps matching its own
window well: nothing in the frame where it went wrong tells. Tracked
backwards from a wrong position, though, it follows what it slid onto, and
over a few dozen frames that leads away from where the run had the point; a
right position leads back along the run. So from every ROUND_TRIP_FRAMES-th
frame, counted back from the last, each matched point is tracked backwards
with the points matched beside it (its group and links as in the run) over
the ROUND_TRIP_FRAMES frames before, and the largest distance between that
backward run and the run is recorded at the frame it started from
(:attr:`Result.round_trip <fantrack.Result.round_trip>`); the review flags a
distance beyond ``fantrack.review.flags.ROUND_TRIP_BEYOND`` px there.

Where the run and the backward run both went the same wrong way (a point
that has been on the wrong thing for a whole stretch), they agree: such a
stretch is flagged at the first checked frame after it went wrong, whose
backward run leads back to where the point was right.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import warnings

import numpy as np

from fantrack._validation import InputError, InputTypeError
from fantrack.method.similarity import window_inside
from fantrack.status import Status
from fantrack.tracking.frame_reader import FrameReader
from fantrack.tracking.groups import for_members
from fantrack.tracking.tracker import Tracker

__all__ = ["check_round_trip", "checked_run", "patch_round_trips", "round_trips",
           "checked_frames", "check_span", "ROUND_TRIP_FRAMES"]

#: Frames each backward run goes back, and frames between two checks. Of the
#: spans tried on the review benchmark's tuning runs (10, 15, 20, 30, 40
#: frames: PCK@4 after review 0.937, 0.944, 0.947, 0.943, 0.935; without
#: round trips 0.932), the most accurate.
ROUND_TRIP_FRAMES = 20

#: The statuses of a position that is checked (a match: placed points are right).
_MATCHED = (Status.TRACKED, Status.CORRECTED, Status.RECOVERED)
#: The statuses of a point that can start a backward run beside one checked.
_STANDING = _MATCHED + (Status.MANUAL,)


def check_span(span, name="span"):
    """Refuse a ``span`` that is not a whole number of frames, 1 or more.

    Examples
    --------
    >>> check_span(0)
    Traceback (most recent call last):
    ...
    ValueError: span must be a whole number of frames, 1 or more, got 0
    """
    if isinstance(span, bool) or not isinstance(span, (int, np.integer)) or span < 1:
        raise ValueError(f"{name} must be a whole number of frames, 1 or more, got {span!r}")


def checked_frames(start, stop, span=ROUND_TRIP_FRAMES):
    """The frames a round trip starts from, of the frames ``start`` to
    ``stop - 1``: every ``span``-th, counted back from the last (the first
    one's backward run reaches the frames before ``start``: where the run
    was placed, when ``start`` follows the start frames).

    Examples
    --------
    >>> checked_frames(3, 70, 20)
    [9, 29, 49, 69]
    >>> checked_frames(3, 10, 20)
    [9]
    >>> checked_frames(5, 5, 20)
    []
    """
    return list(range(stop - 1, start - 1, -span))[::-1]


def round_trips(frames, points, status, params, names, ends, *, only=None,
                span=ROUND_TRIP_FRAMES, floor=0, progress=None):
    """The round trip from each frame of ``ends``.

    Parameters
    ----------
    frames : FrameReader
        The run's frames.
    points : ndarray, shape (T, J, 2)
        The run's positions (x, y).
    status : ndarray, shape (T, J)
        Their statuses.
    params : Params
        The run's parameters (groups and links are kept among the points
        tracked back together).
    names : sequence of str, length J
    ends : sequence of int
        The frames to start from, ascending.
    only : sequence of int, optional
        Track back only these points (a point and its companions), and
        record only the first; default every point.
    span : int
        Frames each backward run goes back.
    floor : int
        Nor does any go back before this frame.
    progress : callable, optional
        ``progress(frames_done)`` after each backward run: the frames up to
        its start frame are checked (``ends`` in order).

    Returns
    -------
    ndarray, shape (len(ends), J)
        Per start frame and point the largest distance (px) between the run
        and the backward run over the frames between (inf where the backward
        run lost a point the run has); NaN for the points not checked there
        (not matched, window not inside the frame, or not asked for).

    Examples
    --------
    >>> from fantrack import Params, synthetic, track
    >>> seq = synthetic.runner(length=30, seed=3)
    >>> run = track(seq.frames, seq.points[:3])
    >>> found = round_trips(FrameReader(seq.frames, "the example"), run.points, run.status,
    ...                     Params(), run.names, [29])
    >>> found.shape, bool(found[0, 0] < 4)          # the head comes back
    ((1, 7), True)
    """
    out = np.full((len(ends), points.shape[1]), np.nan)
    asked = np.arange(points.shape[1]) if only is None else np.asarray(only, dtype=np.intp)
    recorded = asked if only is None else asked[:1]
    params = params.replace(policy="predict")       # (a backward run asks nobody)
    for row, t, images in _windows(frames, ends, span, floor):
        lo = t - len(images) + 1
        members = _standing(points[t], status[t], asked, images[0], params)
        checked = np.isin(members, recorded) & np.isin(status[t, members], _MATCHED)
        if checked.any():
            back = _backward(images, points[t, members], params, [names[k] for k in members])
            run = points[lo:t + 1, members][::-1]
            apart = np.hypot(*(back - run).transpose(2, 0, 1))
            # (a frame the run has no position in says nothing; one the
            # backward run lost the point in, that it did not come back)
            apart[np.isnan(apart) & np.isfinite(run).all(axis=2)] = math.inf
            apart = np.where(np.isnan(apart), 0.0, apart).max(axis=0)
            out[row, members[checked]] = apart[checked]
        if progress is not None:
            progress(t + 1)
    return out


def _windows(frames, ends, span, floor):
    """``(row, t, images)`` for each frame ``t`` of ``ends`` (ascending): the
    frames from ``t`` back to ``max(t - span, floor)``, ``t`` first. The
    frames are read once, forwards (a video is decoded once, not once a
    check), the last ``span + 1`` of them kept."""
    if not len(ends):
        return
    start = max(ends[0] - span, floor)
    kept = collections.deque(maxlen=span + 1)
    row = 0
    reading = frames.run(start, ends[-1] + 1)
    try:
        for t, image in zip(range(start, ends[-1] + 1), reading):
            kept.append((t, image))
            if t == ends[row]:
                lo = max(t - span, floor)
                yield row, t, [picture for s, picture in reversed(kept) if s >= lo]
                row += 1
    finally:
        close = getattr(reading, "close", None)
        if close is not None:
            close()


def _standing(at, status, asked, image, params):
    """Of the points ``asked``, those with a position in the frame ``image``
    (their (J, 2) positions ``at``) to start a backward run from: matched or
    placed, their windows inside it."""
    if image is None or np.ndim(image) < 2:
        return np.empty(0, dtype=np.intp)
    xy = at[asked]
    ok = np.isin(status[asked], _STANDING) & np.isfinite(xy).all(axis=1)
    ok[ok] = window_inside(xy[ok], np.shape(image)[:2], params.u, params.v)
    return asked[ok]


def _backward(images, start, params, names):
    """Positions (len(images), M, 2) of the M points started at ``start`` in
    ``images[0]`` and tracked through the rest (NaN where a frame cannot be read)."""
    tracker = Tracker(params=for_members(params, names), names=names)
    try:
        tracker.start(images[0], start)
        for image in images[1:]:
            tracker.update(image)
        return np.asarray(tracker.result().points)
    finally:
        tracker.close()


def check_round_trip(result, frames, *, span=ROUND_TRIP_FRAMES, progress=None):
    """``result`` with its round trips (:attr:`Result.round_trip
    <fantrack.Result.round_trip>`) measured from every ``span``-th frame.

    Parameters
    ----------
    result : Result
        The run (its parameters are used for the backward runs).
    frames : ndarray, sequence or FrameStore
        The frames it was tracked on, read again by index.
    span : int
        Frames each backward run goes back and frames between two checks.
    progress : callable, optional
        ``progress(frames_done)``: the run's frames checked so far.

    Returns
    -------
    Result
        A copy with ``round_trip`` measured at the frames checked, NaN elsewhere.

    Examples
    --------
    A point put on the wrong place in the run's last 15 frames: the round
    trip from the last frame does not lead back to where it was right.

    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=60, seed=3)
    >>> run = track(seq.frames, seq.points[:3], names=seq.names)
    >>> moved = run.points.copy()
    >>> moved[45:, 0] += (12.0, 0.0)
    >>> checked = check_round_trip(dataclasses.replace(run, points=moved), seq.frames)
    >>> np.flatnonzero(np.isfinite(checked.round_trip[:, 0])).tolist()
    [19, 39, 59]
    >>> bool(checked.round_trip[59, 0] > 8), bool(checked.round_trip[39, 0] < 4)
    (True, True)
    """
    check_span(span)
    reader = FrameReader(frames, "the round trip")
    if len(reader) != result.n_frames:
        raise InputError(f"frames has {len(reader)} frames but the run has {result.n_frames}")
    placed = np.flatnonzero((result.status == Status.MANUAL).all(axis=1))
    first = int(placed[placed == np.arange(placed.size)].size)   # the start frames
    ends = checked_frames(first, result.n_frames, span)
    found = round_trips(reader, result.points, result.status, result.params, result.names,
                        ends, span=span, progress=progress)
    trips = np.full(result.status.shape, np.nan)
    trips[ends] = found
    return dataclasses.replace(result, round_trip=trips)


def patch_round_trips(result, frames, patch, companions=(), floor=0, span=ROUND_TRIP_FRAMES):
    """The round trips of a re-tracked stretch: ``patch``
    (:class:`~fantrack.tracking.retrack.Patch`) applied to ``result``, its
    point tracked back with its ``companions`` (indices) from the frames
    :func:`checked_frames` picks in the stretch, no further back than frame
    ``floor`` (a forward re-track's correction: the frames before it may
    be re-tracked next).

    Returns
    -------
    ndarray, shape (patch.n_frames,)
        The point's round trip at those frames, NaN at the others.

    Examples
    --------
    >>> from fantrack import Patch, synthetic, track
    >>> seq = synthetic.runner(length=30, seed=3)
    >>> run = track(seq.frames, seq.points[:3])
    >>> patch = Patch(0, 20, 30, {"points": run.points[20:, 0], "status": run.status[20:, 0]},
    ...               "end")
    >>> trips = patch_round_trips(run, seq.frames, patch, floor=19)
    >>> np.flatnonzero(np.isfinite(trips)).tolist(), bool(trips[9] < 4)
    ([9], True)
    """
    j, start, stop = patch.point, patch.start, patch.stop
    points, status = np.array(result.points), np.array(result.status)
    points[start:stop, j] = patch.values["points"]
    status[start:stop, j] = patch.values["status"]
    ends = checked_frames(start, stop, span)
    found = round_trips(FrameReader(frames, "the round trip"), points, status, result.params,
                        result.names, ends, only=[j] + [k for k in companions if k != j],
                        span=span, floor=floor)
    out = np.full(stop - start, np.nan)
    out[np.asarray(ends, dtype=np.intp) - start] = found[:, j]
    return out


def checked_run(result, frames, span, progress=None):
    """:func:`check_round_trip` of a finished run, which never loses it: where
    the frames cannot be read again or the check is interrupted (Ctrl-C),
    ``result`` comes back unchecked, with a warning that says why.

    Examples
    --------
    >>> import warnings
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=30, seed=3)
    >>> run = track(seq.frames, seq.points[:3])
    >>> np.flatnonzero(np.isfinite(checked_run(run, seq.frames, 20).round_trip).any(axis=1))
    array([ 9, 29])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     kept = checked_run(run, seq.frames[:10], 20)
    >>> kept is run, str(caught[0].message)[:60]
    (True, 'round trips not checked (frames has 10 frames but the run ha')
    """
    try:
        return check_round_trip(result, frames, span=span, progress=progress)
    except (InputError, InputTypeError, OSError, KeyboardInterrupt) as exc:
        why = "interrupted" if isinstance(exc, KeyboardInterrupt) else str(exc)
        warnings.warn(f"round trips not checked ({why}): the run is kept without them, and "
                      f"the review flags only what the run itself found", stacklevel=2)
        return result
