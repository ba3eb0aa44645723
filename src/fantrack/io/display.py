"""Deep frames (12 to 16 bits a pixel, or floats) shown at 8 bits: stretched
between low and high percentiles of their values, so that a 12-bit camera's
frames (values up to 4,095 in 16-bit words) are not shown nearly black."""
from __future__ import annotations

import numpy as np

__all__ = ["display_range", "to_8bit", "LOW_PERCENTILE", "HIGH_PERCENTILE"]

#: Values at or below this percentile are shown black, at or above the high one white.
LOW_PERCENTILE, HIGH_PERCENTILE = 0.5, 99.5
#: Every SAMPLE-th pixel of every SAMPLE-th row sets the percentiles.
SAMPLE = 4


def display_range(frame):
    """(low, high) values of ``frame`` shown black and white: (0, 255) for
    uint8, else the LOW_PERCENTILE and HIGH_PERCENTILE of its values.

    Examples
    --------
    >>> display_range(np.zeros((4, 4), np.uint8))
    (0.0, 255.0)
    >>> lo, hi = display_range(np.arange(4096, dtype=np.uint16).reshape(64, 64))
    >>> 0 < lo < 100, 3800 < hi < 4095
    (True, True)
    """
    f = np.asarray(frame)
    if f.dtype == np.uint8:
        return 0.0, 255.0
    sample = f[::SAMPLE, ::SAMPLE]
    finite = sample[np.isfinite(sample)] if sample.dtype.kind == "f" else sample.ravel()
    if finite.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(finite, [LOW_PERCENTILE, HIGH_PERCENTILE])
    return float(lo), float(max(hi, lo + 1e-9))


def to_8bit(frame, value_range=None):
    """``frame`` (grey or colour) as uint8, ``value_range`` (low, high) stretched
    to 0-255 (default: :func:`display_range` of the frame itself).

    Examples
    --------
    >>> to_8bit(np.array([[0, 2048, 4095]], np.uint16), (0, 4095)).tolist()
    [[0, 128, 255]]
    """
    f = np.asarray(frame)
    if f.dtype == np.uint8 and value_range is None:
        return f
    lo, hi = display_range(f) if value_range is None else value_range
    scaled = (f.astype(np.float32) - np.float32(lo)) * np.float32(255.0 / (hi - lo))
    return np.clip(np.rint(np.nan_to_num(scaled)), 0, 255).astype(np.uint8)
