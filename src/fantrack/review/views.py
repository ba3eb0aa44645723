"""What the review page is sent: a session's state, the points' tracks and
frames as JPEG, all JSON-ready or bytes."""
from __future__ import annotations

import math

import cv2
import numpy as np

from fantrack._validation import InputError
from fantrack.io.display import to_8bit
from fantrack.method.confidence import checked_confidence
from fantrack.review.flags import flagged_in
from fantrack.status import Status
from fantrack.tracking.tracker import JOINT_NAMES

__all__ = ["frame_span", "retrack_label"]


def state(session):
    """What the page shows of ``session`` (a
    :class:`~fantrack.review.session.ReviewSession`) besides frames and tracks."""
    h, w = session.store.shape
    links = session.result.params.links if session.result is not None else ()
    return {
        "mode": session.mode, "version": session.version, "names": list(session.names),
        "n_frames": session.n_frames, "width": w, "height": h,
        "fps": session.info.get("fps") or session.store.fps,
        "input": session.info.get("input", session.store.description),
        "run_dir": session.run_dir, "dirty": session.dirty,
        "undo": session.edits.undo_label, "redo": session.edits.redo_label,
        "edits": session.edit_count,
        "links": [list(link) for link in links],
        "job": session.job.as_dict() if session.job is not None else None,
        "message": session.message, "joint_names": list(JOINT_NAMES),
        "statuses": [s.label for s in Status], "files": session.files(),
        "changed": session.edits.last_moved(),
        "calibration": session.info.get("calibration"),
    }


def tracks(names, arrays, which, start, stop):
    """Points ``which`` over frames ``start`` to ``stop - 1`` of ``arrays``
    (the points (T, J, 2) as (x, y), status and confidence (T, J)): per point
    its name, x and y (None where no position, 0.01 px), status codes,
    confidence (0.001; the checked confidence where the arrays have round
    trips, as the files written give it) and flags
    (:func:`fantrack.review.flags.flagged_in`)."""
    conf = arrays["confidence"]
    if arrays.get("round_trip") is not None:
        conf = checked_confidence(arrays["status"], conf, arrays["round_trip"])
    status, conf = arrays["status"][start:stop], conf[start:stop]
    # Over the whole run: whether a point strayed depends on where it was placed before.
    flags = flagged_in(arrays)[start:stop]
    return [{"name": names[j], "x": _rounded(arrays["points"][start:stop, j, 0], 2),
             "y": _rounded(arrays["points"][start:stop, j, 1], 2),
             "status": status[:, j].astype(int).tolist(),
             "confidence": _rounded(conf[:, j], 3), "flag": flags[:, j].tolist()}
            for j in which]


def jpeg(frame, index, quality):
    """Frame ``index`` (grey or BGR, 8 or 16 bits) as JPEG bytes."""
    frame = to_8bit(frame)                  # deep frames: stretched to 8 bits
    ok, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise InputError(f"frame {index} cannot be encoded as JPEG")
    return data.tobytes()


def _rounded(values, digits):
    return [None if not math.isfinite(v) else round(v, digits) for v in values.tolist()]


def frame_span(start, stop, n_frames):
    """``(start, stop)`` checked as a span of frames 0 to ``n_frames``; stop
    None means ``n_frames``.

    Examples
    --------
    >>> frame_span(3, None, 10)
    (3, 10)
    >>> frame_span(5, 4, 10)
    Traceback (most recent call last):
    ...
    fantrack.InputError: stop=4 is before start=5
    """
    if stop is None:
        stop = n_frames
    for name, value in (("start", start), ("stop", stop)):
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= n_frames:
            raise InputError(f"{name}={value!r}: frames 0 to {n_frames}")
    if stop < start:
        raise InputError(f"stop={stop} is before start={start}")
    return start, stop


#: How far a re-track went, by the reason it stopped.
_HOW_FAR = {"end": "to the end", "manual": "up to the next point placed by hand",
            "rejoined": "until it rejoined the old track", "lost": "until it lost the point",
            "limit": "as far as asked", "cancelled": "until cancelled",
            "kept": "up to where the old frames look more like the point"}


def still_flagged(arrays, j, name):
    """How many of point ``j``'s frames are still flagged, for the page's
    message after a change.

    Examples
    --------
    >>> from fantrack.status import Status
    >>> arrays = {"status": np.array([[Status.MANUAL], [Status.LOST]], np.int8),
    ...           "confidence": np.array([[1.0], [0.0]]), "points": np.zeros((2, 1, 2))}
    >>> still_flagged(arrays, 0, "knee")
    'knee: 1 frame still flagged'
    """
    n = int(np.count_nonzero(flagged_in(arrays)[:, j] != ""))
    return f"{name}: {n if n else 'no'} frame{'' if n == 1 else 's'} still flagged"


def retrack_label(name, direction, frame, patch, refits=()):
    """What a re-track of point ``name`` from ``frame`` did, for the undo
    list: how many frames it changed and why it stopped, and how many more
    its placed windows moved (``refits``: patches of
    :func:`~fantrack.tracking.refit.refit_to_placements`).

    Examples
    --------
    >>> from fantrack.tracking.retrack import Patch
    >>> retrack_label("knee", "forward", 4, Patch(0, 5, 9, {}, "rejoined"))
    're-track knee forward from frame 4: 4 frames, until it rejoined the old track'
    >>> moved = [Patch(0, 60, 63, {}, "refit")]
    >>> retrack_label("knee", "forward", 4, Patch(0, 5, 9, {}, "end"), moved).split(", ")[-1]
    'to the end; 3 more moved onto its placed windows'
    """
    moved = sum(q.n_frames for q in refits)
    return (f"re-track {name} {direction} from frame {frame}: {patch.n_frames} frames, "
            f"{_HOW_FAR[patch.reason]}"
            + (f"; {moved} more moved onto its placed windows" if moved else ""))
