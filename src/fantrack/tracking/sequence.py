"""Tracking a whole sequence in one call: :func:`track`.

It starts a :class:`~fantrack.tracking.tracker.Tracker`, feeds it the frames a
few at a time (so that runs of common frames settle in one compiled call) and
hands back the :class:`~fantrack.result.Result`; whatever stops it midway
carries the frames tracked so far.
"""
from __future__ import annotations

import numpy as np

from fantrack.result import Result
from fantrack.params import Params
from fantrack.tracking.feeding import advance_frames
from fantrack.tracking.keyframes import track_keyframes
from fantrack.tracking.tracker import Tracker
from fantrack._validation import InputError, InputTypeError, as_points

__all__ = ["track"]


def track(frames, init, *, params=None, names=None, on_lost=None, progress=None,
          store=None, keyframes=None) -> Result:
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
        Stream settled frames to this folder (see :class:`Tracker`); not
        with ``keyframes``.
    keyframes : dict of int to array_like of shape (J, 2), optional
        Points placed in later frames (frame index -> (x, y) per point, NaN
        rows for those not placed there), the last frame for example: each
        stretch between two placements of a point is tracked both ways and
        the directions fused
        (:func:`~fantrack.tracking.keyframes.track_keyframes`). ``frames``
        must then be an array or a sequence (it is read twice).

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
    if keyframes is not None:
        if store is not None:
            raise InputError("store cannot be used with keyframes: the frames between two "
                             "placements are revised after the whole sequence is tracked")
        return track_keyframes(frames, init, keyframes, params=params or Params(), names=names,
                               on_lost=on_lost, progress=progress)
    tracker = Tracker(params=params, names=names, on_lost=on_lost, store=store)
    init_arr = as_points(init, "init")
    n_start = 3 if init_arr.ndim == 3 else 1
    iterator, first = _split_start(frames, n_start)
    tracker.start(first, init_arr)
    del first
    try:
        if _track_all(tracker, iterator, n_start, progress) == n_start:
            raise InputError(f"frames holds {n_start} frame(s); tracking from {n_start} initial "
                             f"frame(s) needs at least {n_start + 1}")
        return tracker.result()
    except BaseException as exc:
        _attach_partial(exc, tracker)
        raise
    finally:
        tracker.close()


def _track_all(tracker, iterator, done, progress):
    """Feed the started ``tracker`` every frame of ``iterator`` (``done``
    frames in already); returns the frames done."""
    ended = False
    while not ended:
        # A few frames read at a time, so that common frames are settled
        # several in one compiled call; a frame that cannot be read
        # stops the run after those read before it are tracked.
        chunk, ended, error = _read_some(iterator, tracker._common.frames_to_read())
        for _ in advance_frames(tracker, chunk):
            done += 1
            if progress is not None:
                progress(done)
        if error is not None:
            raise error
    return done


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
