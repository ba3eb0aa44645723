"""The trackers our users would pick instead, run the same way as fantrack.

Each function takes frames (an iterable of 2-D uint8 arrays) and starting points
(J, 2) in frame ``start`` (the last hand-placed frame) and returns (T, J, 2)
positions for every frame, the hand-placed frames included. The stepping
classes behind them (:class:`KLT`, :class:`BoxTracker`) take one frame at a
time and a correction between frames, as a person reviewing with the tool would
give one (``benchmarks/review_effort.py``).
"""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["klt", "box_tracker", "KLT", "BoxTracker"]


def _start(frames, init):
    """Hand-placed frames: (starts (S, J, 2), output list, frame iterator, last start frame)."""
    init = np.asarray(init, dtype=np.float64)
    starts = init if init.ndim == 3 else init[None]
    it = iter(frames)
    prev = None
    for _ in range(len(starts)):
        prev = next(it)
    return starts, [s for s in starts], it, prev


class KLT:
    """OpenCV pyramidal Lucas-Kanade, frame to frame (21x21 window, 3 levels).

    A point whose status comes back 0 keeps its last position from then on,
    as a user of a GUI tool would see it stop, until :meth:`place` puts it
    somewhere again.
    """

    def __init__(self, frame, points, win=21, levels=3):
        self.prev = frame
        self.pts = np.asarray(points, dtype=np.float32).reshape(-1, 1, 2)
        self.alive = np.ones(len(self.pts), dtype=bool)
        self.win, self.levels = win, levels
        self.criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)

    def step(self, frame):
        """Positions (J, 2) in ``frame``."""
        new, status, _ = cv2.calcOpticalFlowPyrLK(
            self.prev, frame, self.pts, None, winSize=(self.win, self.win),
            maxLevel=self.levels, criteria=self.criteria)
        ok = (status.ravel() == 1) & self.alive
        self.pts = np.where(ok[:, None, None], new, self.pts)
        self.alive = ok
        self.prev = frame
        return self.pts.reshape(-1, 2).astype(np.float64)

    def place(self, j, xy):
        """A person put point ``j`` at ``xy`` in the last frame stepped to."""
        self.pts[j, 0] = xy
        self.alive[j] = True


def klt(frames, init, win=21, levels=3):
    """:class:`KLT` over the whole sequence."""
    starts, out, it, prev = _start(frames, init)
    tracker = KLT(prev, starts[-1], win, levels)
    out.extend(tracker.step(frame) for frame in it)
    return np.array(out)


def _parabola(fm, f0, fp):
    den = fm - 2 * f0 + fp
    return 0.0 if den >= 0 else float(np.clip(0.5 * (fm - fp) / den, -0.5, 0.5))


class BoxTracker:
    """NCC window tracking with cv2.matchTemplate(TM_CCOEFF_NORMED).

    The (2*half+1)^2 window around each point in the previous frame is searched
    in a square box of +-``reach`` px around the last position (``predict``
    False, as Kinovea does) or around the constant-velocity prediction (True, as
    OSP Tracker's look-ahead does). Sub-pixel peak by a parabola per axis; the
    template is re-cut at the refined position every frame. A point whose box
    leaves the frame keeps its last position.
    """

    def __init__(self, starts, frame, reach=12, half=7, predict=False):
        self.pos = starts[-1].copy()
        self.vel = (starts[-1] - starts[-2]) if len(starts) >= 2 else np.zeros_like(self.pos)
        self.prev = frame
        self.reach, self.half, self.predict = reach, half, predict

    def step(self, frame):
        """Positions (J, 2) in ``frame``."""
        h, w = frame.shape
        half, reach = self.half, self.reach
        size = 2 * half + 1
        new = self.pos.copy()
        for j, (x, y) in enumerate(self.pos):
            tmpl = cv2.getRectSubPix(self.prev, (size, size), (float(x), float(y)))
            cx, cy = (x + self.vel[j, 0], y + self.vel[j, 1]) if self.predict else (x, y)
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
        self.vel = new - self.pos
        self.pos = new
        self.prev = frame
        return self.pos.copy()

    def place(self, j, xy):
        """A person put point ``j`` at ``xy`` in the last frame stepped to (its
        speed there is unknown: the step it was corrected on is forgotten)."""
        self.pos[j] = xy
        self.vel[j] = 0.0


def box_tracker(frames, init, reach=12, half=7, predict=False):
    """:class:`BoxTracker` over the whole sequence."""
    starts, out, it, prev = _start(frames, init)
    tracker = BoxTracker(starts, prev, reach, half, predict)
    out.extend(tracker.step(frame) for frame in it)
    return np.array(out)
