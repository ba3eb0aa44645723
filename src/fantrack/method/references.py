"""What a point looked like where a person placed it: its reference windows.

The window cut at the placed point and copies of it rotated about the point,
for limbs and bodies that turn. Each frame's match is compared against them
(``StepOutcome.reference_phi``): a point that has slipped onto other texture
stops looking like any of them, which frame-to-frame similarity cannot tell.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["ROTATIONS", "reference_bank", "context_bank", "context_shape", "turned_bank",
           "turn_matrix"]

#: Rotations (degrees) of the placed window kept besides the window itself.
ROTATIONS = (-40.0, -20.0, 20.0, 40.0)


def reference_bank(frame, window, centre, rotations=ROTATIONS):
    """The placed ``window`` and the frame's windows rotated about ``centre``.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
        The frame the point was placed in, as matched.
    window : ndarray, shape (2v+1, 2u+1)
        The window cut there (its centre is ``centre``).
    centre : array_like, shape (2,)
        (x, y) of the window's centre in ``frame``.
    rotations : sequence of float
        Angles in degrees (counter-clockwise as OpenCV turns them).

    Returns
    -------
    ndarray, shape (1 + len(rotations), 2v+1, 2u+1)
        ``window`` first, then one rotated copy per angle; pixels beyond the
        frame are mirrored in.

    Examples
    --------
    >>> f = np.zeros((40, 40)); f[20, 14:27] = 1.0          # a horizontal bar
    >>> bank = reference_bank(f, f[14:27, 14:27], (20, 20), rotations=(90.0,))
    >>> bank.shape, bool(bank[1][:, 6].sum() > 10)        # the copy stands upright
    ((2, 13, 13), True)
    """
    wv, wu = window.shape
    v, u = wv // 2, wu // 2
    cx, cy = float(centre[0]), float(centre[1])
    src = frame if frame.dtype in (np.uint8, np.float32) else frame.astype(np.float32)
    out = np.empty((1 + len(rotations), wv, wu))
    out[0] = window
    for k, angle in enumerate(rotations, start=1):
        out[k] = cv2.warpAffine(src, _rotation_about(cx, cy, float(angle), u, v), (wu, wv),
                                flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    return out


def _rotation_about(cx, cy, angle, u, v):
    """``cv2.getRotationMatrix2D((cx, cy), angle, 1)`` bit for bit (it takes the
    centre as float32), shifted so that the centre lands on the window's
    centre (u, v): made here, a call's overhead is most of its cost."""
    alpha, beta = _cos_sin(angle)
    fx, fy = float(np.float32(cx)), float(np.float32(cy))
    return np.array([[alpha, beta, ((1.0 - alpha) * fx - beta * fy) + (u - cx)],
                     [-beta, alpha, (beta * fx + (1.0 - alpha) * fy) + (v - cy)]])


def _cos_sin(angle, _cache={}):
    """cos and sin of ``angle`` degrees as OpenCV computes them (libm, CV_PI)."""
    found = _cache.get(angle)
    if found is None:
        radians = angle * (math.pi / 180.0)
        found = _cache[angle] = (math.cos(radians), math.sin(radians))
    return found


def context_shape(u, v):
    """Shape (rows, columns) of a point's context windows: twice the NCC
    window's side less one, so that halved it is the window's size again.

    Examples
    --------
    >>> context_shape(4, 4), context_shape(7, 3)
    ((17, 17), (13, 29))
    """
    return 4 * v + 1, 4 * u + 1


def context_bank(frame, centre, u, v, rotations=ROTATIONS):
    """The wider neighbourhood of a placed point, unrotated and rotated alike:
    what a coarse (halved) search level matches, where the NCC window itself
    would be too small to tell places apart.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    centre : array_like, shape (2,)
        (x, y), whole pixels or not; pixels beyond the frame are mirrored in.
    u, v : int
        The NCC window's half-sizes.

    Returns
    -------
    ndarray, shape (1 + len(rotations), 4v+1, 4u+1)

    Examples
    --------
    >>> f = np.arange(1600.0).reshape(40, 40)
    >>> bank = context_bank(f, (20, 20), 2, 2, rotations=(90.0,))
    >>> bank.shape, bool(bank[0, 4, 4] == f[20, 20]), bool(bank[0, 0, 0] == f[16, 16])
    ((2, 9, 9), True, True)
    """
    rows, cols = context_shape(u, v)
    cx, cy = float(centre[0]), float(centre[1])
    src = frame if frame.dtype in (np.uint8, np.float32) else frame.astype(np.float32)
    out = []
    for angle in (0.0,) + tuple(rotations):
        m = cv2.getRotationMatrix2D((cx, cy), float(angle), 1.0)
        m[:, 2] += (cols // 2 - cx, rows // 2 - cy)
        out.append(cv2.warpAffine(src, m, (cols, rows), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_REFLECT_101).astype(np.float64))
    return np.stack(out)


def turned_bank(context, turn, u, v, rotations=ROTATIONS):
    """A point's references as they look once its body turned by ``turn``
    degrees (counter-clockwise as seen): its unrotated context turned about
    its centre by ``turn`` and by ``turn`` plus each of ``rotations``, the
    window's size cut from the middle.

    Parameters
    ----------
    context : ndarray, shape (4v+1, 4u+1)
        The point's unrotated context (:func:`context_bank`'s first); a
        window's corners stay inside it at any angle.
    turn : float
    u, v : int

    Returns
    -------
    ndarray, shape (1 + len(rotations), 2v+1, 2u+1)

    Examples
    --------
    >>> c = np.zeros((17, 17)); c[8, 4:13] = 1.0                # a horizontal bar
    >>> bank = turned_bank(c, 90.0, 4, 4, rotations=())
    >>> bank.shape, bool(bank[0][:, 4].sum() > 8)               # stands upright
    ((1, 9, 9), True)
    """
    src = np.ascontiguousarray(context, dtype=np.float32)
    out = np.empty((1 + len(rotations), 2 * v + 1, 2 * u + 1))
    for k, angle in enumerate((0.0,) + tuple(rotations)):
        m = cv2.getRotationMatrix2D((2.0 * u, 2.0 * v), float(turn + angle), 1.0)
        m[:, 2] -= (u, v)
        out[k] = cv2.warpAffine(src, m, (2 * u + 1, 2 * v + 1), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REFLECT_101)
    return out


def turn_matrix(angle):
    """The 2x2 matrix turning (dx, dy) by ``angle`` degrees counter-clockwise as
    the image is seen (y down), as OpenCV's ``getRotationMatrix2D`` turns a
    picture: the way :func:`turned_bank` turns a point's references.

    Examples
    --------
    >>> (turn_matrix(90.0) @ (1.0, 0.0)).round(12).tolist()     # right turns to up
    [0.0, -1.0]
    """
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    return np.array([[c, s], [-s, c]])
