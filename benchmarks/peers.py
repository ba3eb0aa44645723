"""The trackers our users would pick instead, run the same way as fantrack.

Each function takes frames (an iterable of 2-D uint8 arrays) and starting points
(J, 2) in frame ``start`` (the last hand-placed frame) and returns (T, J, 2)
positions for every frame, the hand-placed frames included.
"""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["klt", "box_tracker"]


def _start(frames, init):
    """Hand-placed frames: (starts (S, J, 2), output list, frame iterator, last start frame)."""
    init = np.asarray(init, dtype=np.float64)
    starts = init if init.ndim == 3 else init[None]
    it = iter(frames)
    prev = None
    for _ in range(len(starts)):
        prev = next(it)
    return starts, [s for s in starts], it, prev


def klt(frames, init, win=21, levels=3):
    """OpenCV pyramidal Lucas-Kanade, frame to frame (21x21 window, 3 levels).

    A point whose status comes back 0 keeps its last position from then on,
    as a user of a GUI tool would see it stop.
    """
    starts, out, it, prev = _start(frames, init)
    pts = starts[-1].astype(np.float32).reshape(-1, 1, 2)
    alive = np.ones(len(pts), dtype=bool)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    for frame in it:
        new, status, _ = cv2.calcOpticalFlowPyrLK(prev, frame, pts, None, winSize=(win, win),
                                                  maxLevel=levels, criteria=criteria)
        ok = (status.ravel() == 1) & alive
        pts = np.where(ok[:, None, None], new, pts)
        alive = ok
        out.append(pts.reshape(-1, 2).astype(np.float64))
        prev = frame
    return np.array(out)


def _parabola(fm, f0, fp):
    den = fm - 2 * f0 + fp
    return 0.0 if den >= 0 else float(np.clip(0.5 * (fm - fp) / den, -0.5, 0.5))


def box_tracker(frames, init, reach=12, half=7, predict=False):
    """NCC window tracking with cv2.matchTemplate(TM_CCOEFF_NORMED).

    The (2*half+1)^2 window around each point in the previous frame is searched
    in a square box of +-``reach`` px around the last position (``predict``
    False, as Kinovea does) or around the constant-velocity prediction (True, as
    OSP Tracker's look-ahead does). Sub-pixel peak by a parabola per axis; the
    template is re-cut at the refined position every frame. A point whose box
    leaves the frame keeps its last position.
    """
    starts, out, it, prev = _start(frames, init)
    pos = starts[-1].copy()
    vel = (starts[-1] - starts[-2]) if len(starts) >= 2 else np.zeros_like(pos)
    size = 2 * half + 1
    for frame in it:
        h, w = frame.shape
        new = pos.copy()
        for j, (x, y) in enumerate(pos):
            tmpl = cv2.getRectSubPix(prev, (size, size), (float(x), float(y)))
            cx, cy = (x + vel[j, 0], y + vel[j, 1]) if predict else (x, y)
            cx, cy = int(round(cx)), int(round(cy))
            x0, y0 = cx - reach - half, cy - reach - half
            x1, y1 = cx + reach + half + 1, cy + reach + half + 1
            if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
                continue
            res = cv2.matchTemplate(frame[y0:y1, x0:x1], tmpl.astype(frame.dtype),
                                    cv2.TM_CCOEFF_NORMED)
            _, _, _, (bx, by) = cv2.minMaxLoc(res)
            dx = _parabola(res[by, bx - 1], res[by, bx], res[by, bx + 1]) if 0 < bx < res.shape[1] - 1 else 0.0
            dy = _parabola(res[by - 1, bx], res[by, bx], res[by + 1, bx]) if 0 < by < res.shape[0] - 1 else 0.0
            new[j] = (x0 + half + bx + dx, y0 + half + by + dy)
        vel = new - pos
        pos = new
        out.append(pos.copy())
        prev = frame
    return np.array(out)
