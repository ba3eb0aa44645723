"""Frames a decoder gave back damaged without saying so: a frame that differs
from both its neighbours far more than frames there differ from each other,
while those neighbours agree with one another, is a decoding artefact (or a
flash) rather than motion. Such frames become gaps, so that no point moves
onto what is not there.
"""
from __future__ import annotations

import bisect
import collections

import cv2
import numpy as np

__all__ = ["without_glitches", "GLITCH_FACTOR", "GLITCH_FLOOR"]

#: A frame is a glitch when it differs from each neighbour by more than this
#: times the recent frames' typical change ...
GLITCH_FACTOR = 3.0
#: ... and by more than this many grey levels (8-bit scale) on average ...
GLITCH_FLOOR = 2.0
#: ... while its two neighbours differ by less than this share of that.
NEIGHBOURS_AGREE = 0.5
#: Frames whose change sets the typical change (their median).
RECENT = 31
#: Every STRIDE-th pixel of every STRIDE-th row is compared.
STRIDE = 4


def _small(frame):
    """Every STRIDE-th pixel of every STRIDE-th row: 8-bit frames as they are
    (their differences are summed exactly), others as float32."""
    sub = frame[::STRIDE, ::STRIDE]
    return np.ascontiguousarray(sub) if frame.dtype == np.uint8 else sub.astype(np.float32)


def _change(a, b, scale):
    """The mean absolute difference of two small copies, on the 8-bit scale;
    None where the frames differ in size (nothing to compare: what follows
    says what is wrong with such input)."""
    if a.shape != b.shape:
        return None
    if a.dtype == np.uint8 and b.dtype == np.uint8:
        # (Summed in float64 by OpenCV: every 8-bit sum is exact.)
        return cv2.norm(a, b, cv2.NORM_L1) / a.size * scale
    return float(np.mean(np.abs(np.asarray(a, np.float32) - np.asarray(b, np.float32)))) * scale


class _Median:
    """The median of the last RECENT values, kept sorted as they come and go."""

    def __init__(self):
        self.order, self.sorted = collections.deque(), []

    def __len__(self):
        return len(self.sorted)

    def append(self, value):
        if len(self.order) == RECENT:
            del self.sorted[bisect.bisect_left(self.sorted, self.order.popleft())]
        self.order.append(value)
        bisect.insort(self.sorted, value)

    def value(self):
        n, s = len(self.sorted), self.sorted
        return s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2.0


def without_glitches(frames, found):
    """``frames`` (grey arrays, or None for gaps) with each glitch replaced by
    None and its index appended to ``found``; one frame of lookahead.

    Examples
    --------
    >>> base = np.add.outer(np.arange(32), np.arange(64)) * 2
    >>> frames = [base[:, k:k + 32].astype(np.uint8) for k in range(12)]   # moving slowly
    >>> frames[6] = 255 - frames[6]                      # a damaged frame
    >>> found = []
    >>> [f is None for f in without_glitches(frames, found)].count(True), found
    (1, [6])
    """
    recent = _Median()
    # Frames waiting for a neighbour: [index, frame, its small copy, its change
    # from the frame before (None where either has no picture)]; each change
    # between neighbours is measured once.
    held = []
    for index, frame in enumerate(frames):
        small = into = None
        if frame is not None:
            scale = 255.0 / np.iinfo(frame.dtype).max if frame.dtype.kind == "u" else 1.0
            small = _small(frame)
            if held and held[-1][2] is not None:
                into = _change(held[-1][2], small, scale)
        if len(held) == 2 and into is not None and held[1][3] is not None:
            (_, _, before, _), (mid_index, _, _, mid_into) = held
            typical = recent.value() if len(recent) >= 5 else None
            if typical is not None and min(mid_into, into) > max(GLITCH_FACTOR * typical,
                                                                 GLITCH_FLOOR) \
                    and _change(before, small, scale) < NEIGHBOURS_AGREE * min(mid_into, into):
                found.append(mid_index)
                held[1] = [mid_index, None, None, None]
                into = None              # no picture before this frame to compare with now
            else:
                recent.append(mid_into)
        if len(held) == 2:
            yield held[0][1]
            held.pop(0)
        held.append([index, frame, small, into])
    for _, frame, _, _ in held:
        yield frame
