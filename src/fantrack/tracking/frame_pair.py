"""The frame a step tracks into and the one before it, as given and as matched."""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from fantrack.tracking.preparation import MatchedFrame

__all__ = ["FramePair"]


class FramePair(NamedTuple):
    """The frame being tracked into and the one before it, each as given
    (grey) and as matched (``fantrack.tracking.preparation.MatchedFrame``).

    ``previous`` and ``current`` are the matched frames whole (presmoothed
    everywhere); the frame step reads ``current_frame.around(...)``.

    Examples
    --------
    >>> from fantrack.tracking.preparation import MatchedFrame
    >>> f = np.zeros((5, 5))
    >>> pair = FramePair(7, f, MatchedFrame(f, 0.0), f, MatchedFrame(f, 0.0))
    >>> pair.index, pair.current.shape
    (7, (5, 5))
    """

    index: int
    previous_grey: np.ndarray
    previous_frame: "MatchedFrame"
    grey: np.ndarray
    current_frame: "MatchedFrame"

    @property
    def previous(self):
        """The frame before, as matched, whole (H, W)."""
        return self.previous_frame.whole()

    @property
    def current(self):
        """The frame tracked into, as matched, whole (H, W)."""
        return self.current_frame.whole()
