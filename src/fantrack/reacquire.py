"""Finding a point again: its reference windows searched over a wide box.

Used when a match looks doubtful (low confidence) or a point is lost. The
box is searched with OpenCV's normalised correlation for every reference
window; a match is taken only when it is strong and unique, so that a
look-alike elsewhere in the box never wins.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import cv2
import numpy as np

__all__ = ["Match", "search"]

#: A second peak closer than this (px) to the best is the same peak.
SAME_PEAK = 3


class Match(NamedTuple):
    """The best match of a search: pixel (x, y), its NCC and the best NCC of
    any separate peak (-1 when there is none).

    Examples
    --------
    >>> m = Match(np.array([10, 12]), 0.93, 0.41)
    >>> m.phi - m.second > 0.5          # strong and unique
    True
    """

    point: np.ndarray
    phi: float
    second: float


def search(frame, references, centre, radius) -> Optional[Match]:
    """The references' best match within ``radius`` px (a square) of ``centre``.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    references : ndarray, shape (K, 2v+1, 2u+1)
    centre : array_like, shape (2,)
        (x, y) the box is centred on.
    radius : int

    Returns
    -------
    Match or None
        None when the box holds no window that fits the frame.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> f = rng.uniform(0, 255, (60, 60)).astype(np.float32)
    >>> m = search(f, f[None, 36:45, 16:25].astype(np.float64), (30, 30), 12)
    >>> m.point.tolist(), round(m.phi, 3), bool(m.second < 0.7)
    ([20, 40], 1.0, True)
    """
    k, wv, wu = references.shape
    v, u = wv // 2, wu // 2
    height, width = frame.shape
    cx, cy = int(round(float(centre[0]))), int(round(float(centre[1])))
    x0, x1 = max(cx - radius, u), min(cx + radius, width - 1 - u)
    y0, y1 = max(cy - radius, v), min(cy + radius, height - 1 - v)
    if x0 > x1 or y0 > y1:
        return None
    box = np.ascontiguousarray(frame[y0 - v:y1 + v + 1, x0 - u:x1 + u + 1], dtype=np.float32)
    scores = np.max([cv2.matchTemplate(box, r.astype(np.float32), cv2.TM_CCOEFF_NORMED)
                     for r in references], axis=0)
    # Flat windows give NaN or huge values in OpenCV: nothing to match there.
    scores = np.where(np.isfinite(scores) & (np.abs(scores) <= 1.0 + 1e-6), scores, -1.0)
    iy, ix = np.unravel_index(int(np.argmax(scores)), scores.shape)
    best = float(scores[iy, ix])
    # The best separate peak: the best outside the square around the best one.
    s = SAME_PEAK - 1
    scores[max(iy - s, 0):iy + s + 1, max(ix - s, 0):ix + s + 1] = -np.inf
    second = float(scores.max())
    second = second if np.isfinite(second) else -1.0
    return Match(np.array([x0 + ix, y0 + iy]), best, second)
