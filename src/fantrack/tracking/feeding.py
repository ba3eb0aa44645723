"""Feeding a started tracker a list of frames, common frames several at a time."""
from __future__ import annotations

__all__ = ["advance_frames"]


def advance_frames(tracker, frames, placed=None):
    """``tracker._advance`` of each of ``frames`` (a list, in order), yielding
    after each; runs of common frames settled several at a time in one
    compiled call (``Tracker._settle_common``), the same to the bit as one
    at a time. What ``_advance`` raises for a frame is raised there, the
    frames before it taken.

    ``placed``, when given, is the (J, 2) of points a person placed in the
    last of ``frames`` (:meth:`Tracker.update <fantrack.tracking.tracker.Tracker.update>`).

    Examples
    --------
    >>> import fantrack
    >>> from fantrack import synthetic
    >>> seq = synthetic.runner(length=12, seed=1)
    >>> tracker = fantrack.Tracker()
    >>> _ = tracker.start(seq.frames[:3], seq.points[:3])
    >>> sum(1 for _ in advance_frames(tracker, list(seq.frames[3:])))
    9
    >>> tracker.result().n_frames
    12
    """
    i, n = 0, len(frames)
    # (The frame with placements goes through the tracker's own step.)
    common = frames if placed is None else frames[:-1]
    while i < n:
        settled = tracker._settle_common(common, i) if i < len(common) else 0
        for _ in range(settled):
            yield
        i += settled
        if i < n:
            tracker._advance(frames[i], placed if i == n - 1 else None)
            i += 1
            yield
