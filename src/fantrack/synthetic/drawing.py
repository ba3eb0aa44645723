"""Anti-aliased drawing at sub-pixel precision, and the cluttered backgrounds
the synthetic scenes stand on."""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["background", "disc", "segment"]

_FIXED_POINT = 4          # OpenCV drawing: coordinates in 1/16 px
_SCALE = 1 << _FIXED_POINT


def _fixed(p):
    return (int(round(p[0] * _SCALE)), int(round(p[1] * _SCALE)))


def segment(img, a, b, thickness, grey):
    """A line from ``a`` to ``b`` ((x, y), px) into float image ``img``.

    Examples
    --------
    >>> img = np.zeros((10, 10), np.float32)
    >>> segment(img, (1.5, 2.0), (8.0, 2.0), 1, 200.0)
    >>> bool(img[2, 5] > 100), float(img[7, 5])
    (True, 0.0)
    """
    cv2.line(img, _fixed(a), _fixed(b), grey, max(1, int(round(thickness))), cv2.LINE_AA,
             _FIXED_POINT)


def disc(img, c, radius, grey):
    """A filled disc at ``c`` ((x, y), px) into float image ``img``.

    Examples
    --------
    >>> img = np.zeros((10, 10), np.float32)
    >>> disc(img, (5.0, 4.0), 2.0, 100.0)
    >>> float(img[4, 5]), float(img[9, 9])
    (100.0, 0.0)
    """
    cv2.circle(img, _fixed(c), int(round(radius * _SCALE)), grey, -1, cv2.LINE_AA, _FIXED_POINT)


def background(rng, height, width, clutter):
    """Float32 background: smooth shading, plus clutter shapes and texture.

    Examples
    --------
    >>> img = background(np.random.default_rng(0), 64, 96, clutter=True)
    >>> img.shape, img.dtype
    ((64, 96), dtype('float32'))
    """
    coarse = rng.uniform(70, 170, (max(2, height // 64), max(2, width // 64))).astype(np.float32)
    img = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    if not clutter:
        return img
    for _ in range(int(width * height / 1800)):
        grey = float(rng.uniform(20, 235))
        x, y = rng.uniform(0, width), rng.uniform(0, height)
        kind = rng.integers(0, 3)
        s = rng.uniform(4, 40)
        if kind == 0:
            p2 = (x + rng.uniform(-3, 3) * s, y + rng.uniform(-3, 3) * s)
            cv2.line(img, _fixed((x, y)), _fixed(p2), grey, int(rng.integers(1, 5)),
                     cv2.LINE_AA, _FIXED_POINT)
        elif kind == 1:
            cv2.rectangle(img, (int(x), int(y)), (int(x + s), int(y + rng.uniform(0.3, 2) * s)),
                          grey, -1)
        else:
            cv2.ellipse(img, (int(x), int(y)), (int(s), int(rng.uniform(0.3, 1) * s)),
                        float(rng.uniform(0, 180)), 0, 360, grey, -1, cv2.LINE_AA)
    texture = rng.normal(0, 10, (height, width)).astype(np.float32)
    img += cv2.GaussianBlur(texture, (0, 0), 1.2)
    return img
