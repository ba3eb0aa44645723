"""A textured animal seen from above that walks and turns: :func:`turning_body`."""
from __future__ import annotations

import math

import cv2
import numpy as np

from fantrack.synthetic.drawing import background
from fantrack.synthetic.scenes import FPS, SyntheticSequence

__all__ = ["turning_body", "BODY_POINTS"]


#: The points of :func:`turning_body`: name -> (x, y) offset from the body's
#: centre (px) when it faces right; marks on the body, and places inside its
#: uniform parts (the centre, the rear) that only the body as a whole fixes.
BODY_POINTS = {"front": (34.0, 0.0), "eye_left": (26.0, -9.0), "eye_right": (26.0, 9.0),
               "centre": (0.0, 0.0), "mark": (-8.0, -10.0), "rear": (-32.0, 0.0)}


def turning_body(length=120, seed=0, turn=180.0, speed=1.5, size=(320, 240), noise=3.0):
    """An animal seen from above that walks and turns, with known points.

    A bright elongated body (semi-axes 42 x 18 px), uniform but for a dark
    head end with two eyes and a mark, on a dark cluttered floor. Its centre
    walks a quarter circle at ``speed`` px/frame while it turns
    counter-clockwise (as seen) by ``turn`` degrees in all. Each frame is the
    body's picture turned and shifted (bilinear), plus Gaussian noise.

    Parameters
    ----------
    length : int
    seed : int
        Seeds the floor, the body's texture and the noise.
    turn : float
        Degrees turned from the first frame to the last.
    speed : float
        Px/frame.
    size : (int, int)
        (W, H) of the frames.
    noise : float
        Standard deviation of the noise, grey levels.

    Returns
    -------
    SyntheticSequence
        ``names`` are :data:`BODY_POINTS`' keys; ``config`` is None.

    Examples
    --------
    >>> seq = turning_body(length=3)
    >>> seq.frames.shape, seq.points.shape, seq.names[0]
    ((3, 240, 320), (3, 6, 2), 'front')
    """
    checks = {"length": (length, 1, 10**6), "turn": (turn, -10**4, 10**4),
              "speed": (speed, 0, 50), "noise": (noise, 0, 255)}
    for name, (value, lo, hi) in checks.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"{name}={value!r} must be a number in [{lo}, {hi}]")
    if isinstance(length, float) and not length.is_integer():
        raise ValueError(f"length={length!r} must be a whole number of frames")
    width, height = size
    if not (100 <= width <= 8192 and 100 <= height <= 8192):
        raise ValueError(f"size={size!r} must be (W, H) with each in [100, 8192]")
    length = int(length)
    rng = np.random.default_rng(seed)
    floor = 0.35 * background(rng, height, width, True) + 10.0
    half = 48
    sprite = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
    cv2.ellipse(sprite, (half, half), (42, 18), 0.0, 0.0, 360.0, 1.0, -1)
    mask = cv2.GaussianBlur(sprite, (0, 0), 1.0)
    grain = cv2.GaussianBlur(rng.normal(0.0, 1.0, sprite.shape).astype(np.float32), (0, 0), 4.0)
    body = 200.0 + 60.0 * grain
    cv2.ellipse(body, (half + 30, half), (12, 15), 0.0, 0.0, 360.0, 120.0, -1)
    for name in ("eye_left", "eye_right", "mark"):
        dx, dy = BODY_POINTS[name]
        cv2.circle(body, (half + int(dx), half + int(dy)), 3, 40.0, -1)
    body = cv2.GaussianBlur(body, (0, 0), 0.8)
    offsets = np.array(list(BODY_POINTS.values()))
    radius = speed * max(length - 1, 1) / (0.5 * math.pi)
    start = np.array([0.5 * width - 0.5 * radius, 0.5 * height + 0.35 * radius])
    frames, points = [], []
    for t in range(length):
        phase = 0.5 * math.pi * t / max(length - 1, 1)
        centre = start + radius * np.array([math.sin(phase), 1.0 - math.cos(phase)]) * (1, -1)
        angle = turn * t / max(length - 1, 1)
        m = cv2.getRotationMatrix2D((float(half), float(half)), angle, 1.0)
        m[:, 2] += centre - half
        placed_body = cv2.warpAffine(body, m, (width, height), flags=cv2.INTER_LINEAR)
        placed_mask = cv2.warpAffine(mask, m, (width, height), flags=cv2.INTER_LINEAR)
        img = floor * (1.0 - placed_mask) + placed_body * placed_mask
        img += rng.normal(0.0, noise, img.shape).astype(np.float32)
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        c, sn = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        points.append(centre + offsets @ np.array([[c, sn], [-sn, c]]).T)
    return SyntheticSequence(np.stack(frames), np.stack(points), tuple(BODY_POINTS), FPS, None)
