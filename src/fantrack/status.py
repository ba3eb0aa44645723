"""Per-point, per-frame status codes of a tracking result."""
from __future__ import annotations

import enum

__all__ = ["Status"]


class Status(enum.IntEnum):
    """How a point's position in a frame came about.

    MANUAL: placed by a person (initial frames, or an ``on_lost`` answer).
    TRACKED: chosen by the evaluation function among the frame's candidates.
    CORRECTED: replaced afterwards by another member of its N-set, because the
    first choice led to no candidate in the next frame.
    PREDICTED: no match; the position is the motion prediction M, or (with
    groups or links) where the point's group or segments carry it.
    LOST: given up (after ``lost_after`` predictions, or by the 'stop'
    policy); no position until re-acquisition finds it again.
    OUT_OF_FRAME: the point left the image (its window no longer fits); no
    position until re-acquisition finds it again.
    RECOVERED: found again by re-acquisition (its reference windows searched
    over a wide box) after a doubtful match or none.
    NO_FRAME: the frame itself is missing (a video frame that could not be
    decoded); no position, and the motion carries on across the gap.

    Examples
    --------
    >>> Status.TRACKED.label, Status.from_label("out_of_frame") is Status.OUT_OF_FRAME
    ('tracked', True)
    """

    MANUAL = 0
    TRACKED = 1
    CORRECTED = 2
    PREDICTED = 3
    LOST = 4
    OUT_OF_FRAME = 5
    RECOVERED = 6
    NO_FRAME = 7

    @property
    def label(self) -> str:
        """Lower-case name as written in CSV files, e.g. 'out_of_frame'."""
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> "Status":
        """Inverse of :attr:`label`; raises ValueError for an unknown label."""
        try:
            return cls[label.strip().upper()]
        except KeyError:
            allowed = ", ".join(s.label for s in cls)
            raise ValueError(f"unknown status {label!r}; allowed: {allowed}") from None
