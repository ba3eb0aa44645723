"""Tracking with placements on any frames (keyframes), both ways between them.

A person who places the points in a later frame too (the last one, say, or
wherever a point was seen to go wrong) gives every stretch between two
placements of a point two ends to be tracked from. :func:`track_keyframes`
tracks the whole sequence forwards with the points standing where they were
placed, then backwards from the last placement with the same placements,
and for each point and each stretch between two of its placements takes,
frame by frame, the forward or the backward position along the one path
that keeps the most evidence (:func:`~fantrack.tracking.fusion.fuse_paths`): each position scored by
its window's likeness to the point's placed windows and by the confidence
of the run that found it, less a cost for every jump a change of direction
makes. Where the two directions agree the path changes freely; where they
part, it keeps the direction that looks more like the point, and a
stretch that either direction lost is taken from the other.
"""
from __future__ import annotations

import itertools
import warnings

import numpy as np

from fantrack._validation import (InputError, InputTypeError, as_gray_frame, as_points,
                                  check_names, check_placements)
from fantrack.method.similarity import kernel_frame, window_inside
from fantrack.result import Result
from fantrack.status import Status
from fantrack.tracking.feeding import advance_frames
from fantrack.tracking.frame_reader import FrameReader
from fantrack.tracking.fusion import fuse_paths
from fantrack.tracking.groups import for_members
from fantrack.tracking.placed_windows import likeness, placed_references
from fantrack.tracking.tracker import JOINT_NAMES, Tracker

__all__ = ["track_keyframes", "check_keyframes", "CONFIDENCE_WEIGHT"]

#: Weight of a run's confidence beside the likeness of a position to the
#: point's placed windows (chosen on the suite's tuning seeds).
CONFIDENCE_WEIGHT = 0.5

#: The per-frame arrays of a Result taken from the direction chosen.
_FIELDS = ("points", "status", "phi", "score", "reference_phi", "confidence")


def check_keyframes(keyframes, n_frames, n_points, n_start):
    """Validate ``keyframes``: a dict of frame index to (J, 2) (x, y), NaN rows
    for the points not placed there, on frames after the ``n_start`` start
    frames. Returns it as a dict of int to float64 arrays, by frame.

    Examples
    --------
    >>> checked = check_keyframes({9: [(1, 2), (np.nan, np.nan)], 5: [(3, 4), (5, 6)]}, 10, 2, 3)
    >>> list(checked), checked[9].shape
    ([5, 9], (2, 2))
    >>> check_keyframes({2: [(1, 2), (3, 4)]}, 10, 2, 3)
    Traceback (most recent call last):
    ...
    fantrack.InputError: keyframes has frame 2: placements go on frames 3 to 9 (the start frames are init's)
    """
    if not isinstance(keyframes, dict):
        raise InputTypeError(f"keyframes must be a dict of frame index to (J, 2) positions, "
                             f"got {type(keyframes).__name__}")
    checked = {}
    for frame, placed in keyframes.items():
        if not isinstance(frame, (int, np.integer)) or isinstance(frame, bool):
            raise InputTypeError(f"keyframes' frame indices must be integers, got {frame!r}")
        if not n_start <= frame < n_frames:
            raise InputError(f"keyframes has frame {frame}: placements go on frames "
                             f"{n_start} to {n_frames - 1} (the start frames are init's)")
        try:
            arr = np.asarray(placed, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputTypeError(f"keyframes[{frame}] must be (J, 2) numeric (x, y)") from None
        if arr.shape != (n_points, 2):
            raise InputError(f"keyframes[{frame}] must have shape ({n_points}, 2), one (x, y) "
                             f"per point (NaN for those not placed), got {arr.shape}")
        checked[int(frame)] = arr
    return dict(sorted(checked.items()))


def track_keyframes(frames, init, keyframes, *, params, names=None, on_lost=None,
                    progress=None, backward_frames=None) -> Result:
    """Track with placements on any frames: forwards, backwards, fused.

    Parameters
    ----------
    frames : ndarray, shape (T, H, W) or (T, H, W, 3), sequence of frames, or FrameStore
        Read forwards and then backwards from the last placement, so not a
        one-pass iterator unless ``backward_frames`` is given.
    init : array_like, shape (J, 2) or (3, J, 2)
        (x, y) in frame 0, or in frames 0-2.
    keyframes : dict of int to array_like of shape (J, 2)
        Frame index (after the start frames) to the (x, y) placed there, NaN
        rows for points not placed in that frame.
    params : Params
    names : sequence of str, optional
    on_lost : callable, optional
        Asked in the forward run as :class:`~fantrack.tracking.tracker.Tracker`
        asks; its answers are placements like the keyframes'.
    progress : callable, optional
        ``progress(done)`` after each frame of either run; there are
        T + (last placement + 1) in all.
    backward_frames : FrameStore or sequence, optional
        The same frames by index (a :class:`~fantrack.io.framestore.FrameStore`
        reads a video backwards in blocks), where ``frames`` can be read once
        only.

    Returns
    -------
    Result
        Placements have status MANUAL.

    Raises
    ------
    Exception
        What stops the runs midway carries the frames tracked so far (the
        forward run's) as its ``partial_result`` attribute.

    Examples
    --------
    >>> import fantrack
    >>> from fantrack import synthetic
    >>> seq = synthetic.runner(length=40, seed=4)
    >>> r = fantrack.track(seq.frames, seq.points[:3], keyframes={39: seq.points[39]})
    >>> fantrack.Status(r.status[39, 0]).label, r.points[39, 0].tolist() == seq.points[39, 0].tolist()
    ('manual', True)
    """
    reader = FrameReader(frames if backward_frames is None else backward_frames,
                         "tracking with keyframes")
    start = as_points(init, "init")
    starts = start if start.ndim == 3 else start[None]
    placed = check_keyframes(keyframes, len(reader), starts.shape[-2], len(starts))
    _check_windows(placed, reader, params, names, starts.shape[-2])
    counter = _Counter(progress)
    forward_frames = reader.run(0, len(reader)) if backward_frames is None else iter(frames)
    forward = _forward(forward_frames, starts, placed, params, names, on_lost, counter)
    try:
        if forward.n_frames != len(reader):
            raise InputError(f"{forward.n_frames} frames were tracked forwards, but {len(reader)} "
                             f"can be read by index for the backward run: not the same frames")
        everywhere = _placements(forward, starts)
        if len(everywhere) == len(starts):
            return forward
        backward, members = _backward(reader, forward, everywhere, params, counter)
        return _fused(reader, forward, backward, members, everywhere)
    except BaseException as exc:
        exc.partial_result = forward
        raise


def _check_windows(placed, reader, params, names, n_points):
    """Refuse, before any tracking, a placement whose window leaves the frame."""
    first = reader.at(0) if placed else None
    if first is None:
        return                      # (no placements, or no frame 0: the start refuses it)
    shape = np.shape(first)[:2]
    names = check_names(names, n_points, JOINT_NAMES)
    for frame, rows in placed.items():
        check_placements(rows, n_points, shape, params.u, params.v, names, frame)


class _Counter:
    """Frames done over both runs, told to ``progress``."""

    def __init__(self, progress):
        self.progress, self.done = progress, 0

    def __call__(self):
        self.done += 1
        if self.progress is not None:
            self.progress(self.done)


def _forward(frames, starts, placed, params, names, on_lost, counter):
    """The forward run, the points standing where they were placed."""
    tracker = Tracker(params=params, names=names, on_lost=on_lost)
    first = [frame for _, frame in zip(starts, frames)]
    tracker.start(first, starts if len(starts) == 3 else starts[0])
    for _ in starts:
        counter()
    try:
        _feed(tracker, frames, itertools.count(len(starts)), placed, counter)
        return tracker.result()
    except BaseException as exc:
        if not hasattr(exc, "partial_result"):
            exc.partial_result = tracker.result()
        raise
    finally:
        tracker.close()


def _placements(forward, starts):
    """Every placement of the forward run, frame -> (J, 2) with NaN rows for
    the points not placed there: the start frames', the keyframes' and a
    person's answers (status MANUAL)."""
    everywhere = dict(enumerate(starts))
    manual = forward.status == Status.MANUAL
    for t in np.flatnonzero(manual[len(starts):].any(axis=1)) + len(starts):
        everywhere[int(t)] = np.where(manual[t][:, None], forward.points[t], np.nan)
    return dict(sorted(everywhere.items()))


def _backward(reader, forward, everywhere, params, counter):
    """The backward run from the last placement down to frame 0, with every
    placement: the points placed there, and the others from where the
    forward run has them (those without a position there are left out).
    Returns its arrays in forward frame order and the points it holds."""
    last = max(everywhere)
    at = np.where(np.isfinite(everywhere[last]), everywhere[last], forward.points[last])
    frames = reader.run(last, -1, -1)
    first = next(frames)
    if first is None:
        raise InputError(f"frame {last}, where points were placed, cannot be read")
    members = np.flatnonzero(window_inside(np.nan_to_num(at, nan=-1e9), np.shape(first)[:2],
                                           params.u, params.v))
    names = [forward.names[j] for j in members]
    tracker = Tracker(params=for_members(params, names), names=names)
    tracker.start(first, at[members])
    counter()
    placed = {t: rows[members] for t, rows in everywhere.items() if t < last}
    try:
        _feed(tracker, frames, itertools.count(last - 1, -1), placed, counter)
        result = tracker.result()
    finally:
        tracker.close()
    return {name: np.asarray(getattr(result, name))[::-1] for name in _FIELDS}, members


def _feed(tracker, frames, indices, placed, counter):
    """Feed ``tracker`` the ``frames`` (an iterator), whose indices ``indices``
    gives in the same order, the placements ``placed`` (frame -> (J, 2))
    with their frames; a few frames at a time, so that common frames settle
    several in one compiled call."""
    chunk = []
    for t, frame in zip(indices, frames):
        here = placed.get(t)
        if here is not None and frame is None:
            warnings.warn(f"frame {t} cannot be read: the points placed there are not used",
                          stacklevel=4)
            here = None
        chunk.append(frame)
        if here is not None or len(chunk) >= tracker._common.frames_to_read():
            for _ in advance_frames(tracker, chunk, here):
                counter()
            chunk = []
    for _ in advance_frames(tracker, chunk):
        counter()


def _stretches(members, everywhere):
    """(column, point, a, b) for each member's stretch between two of its
    placements a < b with frames between them, and each member's placement
    frames by point."""
    out, placed_of = [], {}
    for column, j in enumerate(members.tolist()):
        placed_at = [t for t, rows in everywhere.items() if np.all(np.isfinite(rows[j]))]
        placed_of[j] = placed_at
        out += [(column, j, a, b) for a, b in zip(placed_at, placed_at[1:]) if b - a >= 2]
    return out, placed_of


def _fused(reader, forward, backward, members, everywhere):
    """``forward`` with each member's stretches between two placements taken,
    frame by frame, from the direction :func:`fuse_paths` chooses."""
    arrays = {name: np.array(getattr(forward, name)) for name in _FIELDS + ("disagreement",)}
    stretches, placed_of = _stretches(members, everywhere)
    tracks = [np.stack([arrays["points"][a + 1:b, j], backward["points"][a + 1:b, column]])
              for column, j, a, b in stretches]
    likeness = _likeness(reader, forward.params, stretches, tracks, everywhere, placed_of)
    for (column, j, a, b), pair, like in zip(stretches, tracks, likeness):
        arrays["disagreement"][a + 1:b, j] = _apart(pair[0], pair[1])
        confidence = np.stack([arrays["confidence"][a + 1:b, j],
                               backward["confidence"][a + 1:b, column]])
        evidence = like + CONFIDENCE_WEIGHT * np.nan_to_num(confidence)
        back = a + 1 + np.flatnonzero(
            fuse_paths(pair, evidence, everywhere[a][j], everywhere[b][j]) == 1)
        for name in _FIELDS:
            arrays[name][back, j] = backward[name][back, column]
    return Result(names=forward.names, params=forward.params, **arrays)


def _apart(a, b):
    """How far apart (x, y) rows ``a`` and ``b`` are: inf where only one has a
    position, NaN where neither has."""
    d = np.hypot(*(a - b).T)
    one = np.isfinite(a).all(axis=1) != np.isfinite(b).all(axis=1)
    return np.where(one, np.inf, d)


def _likeness(reader, params, stretches, tracks, everywhere, placed_of):
    """For each stretch, the likeness (2, b - a - 1) of both directions'
    positions to the point's placed windows nearest to the stretch's middle
    (:func:`~fantrack.tracking.placed_windows.placed_references`): the best
    NCC of a position's window against them, 0 without a position, a window
    inside the frame or a textured window. The frames are read once, in
    order."""
    if not stretches:
        return []
    u, v = params.u, params.v
    placed_frames = {}

    def placed_frame(t):
        if t not in placed_frames:
            image = reader.at(t)
            placed_frames[t] = None if image is None else kernel_frame(
                as_gray_frame(image, f"frame {t}"))
        return placed_frames[t]

    references = [placed_references(placed_of[j], (a + b) / 2,
                                    lambda t, j=j: (placed_frame(t), everywhere[t][j]), u, v)
                  for _, j, a, b in stretches]
    placed_frames.clear()
    scores = [np.zeros((2, b - a - 1)) for _, _, a, b in stretches]
    # The stretches in the order they start; those covering a frame are at
    # most one per point.
    order = sorted(range(len(stretches)), key=lambda k: stretches[k][2])
    first, stop = stretches[order[0]][2] + 1, max(b for _, _, _, b in stretches)
    covering, nxt = [], 0
    for t, image in zip(range(first, stop), reader.run(first, stop)):
        while nxt < len(order) and stretches[order[nxt]][2] + 1 <= t:
            covering.append(order[nxt])
            nxt += 1
        covering = [k for k in covering if t < stretches[k][3]]
        if image is None:
            continue
        here = kernel_frame(as_gray_frame(image, f"frame {t}"))
        for k in covering:
            i = t - stretches[k][2] - 1
            for d in (0, 1):
                scores[k][d, i] = likeness(references[k], here, tracks[k][d, i], u, v)
    return scores
