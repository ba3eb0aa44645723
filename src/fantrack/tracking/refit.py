"""A point's other frames moved onto the windows a person placed it with.

A bending limb looks different at each phase of its movement, and a
window's best match slides off the joint as it bends: the run, tracked from
the start windows, is then off by a few pixels at every stride's same phase,
however confident. A correction at that phase is a window exact there. In
each frame of the point's trajectory near the correction, the windows where
a person placed the point are matched on the pixels around its position;
where one of them matches somewhere there better than any matches at the
position, by more than REFIT_MARGIN, the point moves to that match. Its
status, confidence and the rest of the frame's row stay as they are.
"""
from __future__ import annotations

import numpy as np

from fantrack._validation import InputError
from fantrack.method.similarity import kernel_frame
from fantrack.method.subpixel import parabola_offset
from fantrack.status import Status
from fantrack.tracking.placed_windows import placed_references
from fantrack.tracking.retrack import (FIELDS, Patch, _check_frame, _check_point, apply_patch,
                                       result_arrays, result_from, retrack)

__all__ = ["retrack_refitted", "refit_to_placements", "REFIT_RADIUS", "REFIT_MARGIN",
           "REFIT_FRAMES"]

#: The point's placed windows are matched this far (px) around its position in a frame.
REFIT_RADIUS = 3
#: A match there must beat the best match at the position by this much NCC. Of
#: the radii and margins tried on the review benchmark's tuning runs (``python
#: benchmarks/review_effort.py --seeds 0,1,2 --no-mp4 --no-flies``), moving the
#: frames on both sides of a correction once its two re-tracks were done, 3 px
#: and 0.1 ended most accurate (PCK@4 after review 0.954; 2 px 0.952; 4 px and
#: 0.15 0.944). Moving those on each re-track's side: 0.953, against 0.950
#: without moving any.
REFIT_MARGIN = 0.1
#: Frames this far from the correction, at most, are looked at (each one read).
REFIT_FRAMES = 300

_MATCHED = (Status.TRACKED, Status.CORRECTED, Status.RECOVERED)


def retrack_refitted(result, store, point, frame, *, direction="forward", limit=None,
                     progress=None, cancelled=None):
    """:func:`~fantrack.tracking.retrack.retrack`, and then the point's frames
    around ``frame`` moved onto its placed windows (:func:`refit_to_placements`),
    as the review page re-tracks a correction.

    Returns
    -------
    patch : Patch
        The re-track's.
    refits : list of Patch
        The frames moved afterwards (none when cancelled).

    Examples
    --------
    The knee put back in frame 10 and re-tracked forwards:

    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> from fantrack.io.framestore import open_store
    >>> from fantrack.tracking.retrack import result_arrays, result_from
    >>> seq = synthetic.runner(length=30, seed=2)
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, seq.frames)
    >>> run = track(seq.frames, seq.points[:3])
    >>> arrays = result_arrays(run)
    >>> arrays["points"][10, 5], arrays["status"][10, 5] = seq.points[10, 5], Status.MANUAL
    >>> patch, refits = retrack_refitted(result_from(arrays, run), open_store(path), "knee", 10)
    >>> patch.start, all(q.start > 10 and q.reason == "refit" for q in refits)
    (11, True)
    """
    patch = retrack(result, store, point, frame, direction=direction, limit=limit,
                    progress=progress, cancelled=cancelled)
    if cancelled is not None and cancelled():
        return patch, []
    arrays = result_arrays(result)
    apply_patch(arrays, patch)
    return patch, refit_to_placements(result_from(arrays, result), store, point, frame,
                                      direction=direction, progress=progress,
                                      cancelled=cancelled)


def refit_to_placements(result, store, point, frame, *, direction=None, progress=None,
                        cancelled=None):
    """Move point ``point`` onto its placed windows in the frames around ``frame``.

    Parameters
    ----------
    result : Result
        The run, with the point's placements (status MANUAL).
    store : fantrack.io.framestore.FrameStore
        The run's frames, by index.
    point : int or str
        Index or name of the point.
    frame : int
        The correction: the matched frames within REFIT_FRAMES of it are looked at.
    direction : {None, 'forward', 'backward'}
        Those after it (a forward re-track's side), before it, or both (None).
    progress : callable, optional
        ``progress(done, total)`` after each frame looked at.
    cancelled : callable, optional
        Asked after each frame; True stops (the frames moved until then are kept).

    Returns
    -------
    list of Patch
        One per run of consecutive frames moved (reason 'refit'); none where
        the point has no placement besides the run's start.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> from fantrack.io.framestore import open_store
    >>> seq = synthetic.runner(length=30, seed=2)
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, seq.frames)
    >>> run = track(seq.frames, seq.points[:3])
    >>> refit_to_placements(run, open_store(path), 4, 20)      # nothing placed but the start
    []
    """
    j, frame, p = _check_point(result, point), _check_frame(result, frame, "frame"), result.params
    if direction not in (None, "forward", "backward"):
        raise InputError(f"direction={direction!r}: None, 'forward' or 'backward'")
    placed = np.flatnonzero(result.status[:, j] == Status.MANUAL)
    lead = 0                         # the run's start: placed in frames 0, 1, ...
    while lead < len(placed) and placed[lead] == lead:
        lead += 1
    if lead == len(placed):
        return []                    # (the run's own windows: it was tracked with them)
    references = placed_references(placed.tolist(), frame,
                                   lambda t: _window_at(result, store, j, t), p.u, p.v, count=None)
    if len(references) == 0:
        return []
    lo = frame + 1 if direction == "forward" else max(0, frame - REFIT_FRAMES)
    hi = frame if direction == "backward" else min(result.n_frames, frame + REFIT_FRAMES + 1)
    look = [t for t in range(lo, hi) if result.status[t, j] in _MATCHED
            and np.all(np.isfinite(result.points[t, j]))]
    moved = {}
    for done, t in enumerate(look, 1):
        image = store.frame(t)
        if image is not None:
            found = _better(references, kernel_frame(image), result.points[t, j], p.u, p.v)
            if found is not None:
                moved[t] = found
        if progress is not None:
            progress(done, len(look))
        if cancelled is not None and cancelled():
            break
    return _patches(result, j, moved)


def _window_at(result, store, j, t):
    """Frame ``t`` in the kernel's layout (None where it cannot be read) and
    point ``j``'s position there, as ``placed_references`` reads them."""
    image = store.frame(t)
    return None if image is None else kernel_frame(image), result.points[t, j]


def _better(references, frame, xy, u, v):
    """Where, within REFIT_RADIUS of (x, y) ``xy`` on whole pixels, a placed
    window matches better than any does at ``xy``'s pixel by more than
    REFIT_MARGIN (refined to a fraction of a pixel): (x, y), or None."""
    r = REFIT_RADIUS
    cx, cy = (int(c) for c in np.rint(xy))
    h, w = frame.shape
    if not (u + r <= cx < w - u - r and v + r <= cy < h - v - r):
        return None
    box = frame[cy - v - r:cy + v + r + 1, cx - u - r:cx + u + r + 1]
    windows = np.lib.stride_tricks.sliding_window_view(box, (2 * v + 1, 2 * u + 1))
    windows = windows.reshape(2 * r + 1, 2 * r + 1, -1)
    centred = windows - windows.mean(axis=-1, keepdims=True)
    norm = np.linalg.norm(centred, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        best = np.max(centred @ references.T, axis=-1) / norm
    # A flat window matches nothing (NaN: the sub-pixel fit leaves it out too).
    best = np.where(norm > 0, best, np.nan)
    if not np.isfinite(best[r, r]):
        return None                  # (nothing to compare with)
    iy, ix = np.unravel_index(int(np.nanargmax(best)), best.shape)
    if not best[iy, ix] > best[r, r] + REFIT_MARGIN:
        return None
    fine = np.array([ix, iy], dtype=np.float64)
    if 0 < ix < 2 * r:
        fine[0] += parabola_offset(best[iy, ix - 1], best[iy, ix], best[iy, ix + 1])
    if 0 < iy < 2 * r:
        fine[1] += parabola_offset(best[iy - 1, ix], best[iy, ix], best[iy + 1, ix])
    return fine + (cx - r, cy - r)


def _patches(result, j, moved):
    """A Patch per run of consecutive frames of ``moved`` (frame -> (x, y))."""
    out, frames = [], sorted(moved)
    runs = np.split(np.array(frames, dtype=int), np.flatnonzero(np.diff(frames) != 1) + 1)
    for run in runs if frames else []:
        a, b = int(run[0]), int(run[-1]) + 1
        values = {name: np.array(np.asarray(getattr(result, name))[a:b, j]) for name in FIELDS}
        values["points"] = np.array([moved[t] for t in range(a, b)], dtype=np.float64)
        out.append(Patch(j, a, b, values, "refit"))
    return out
