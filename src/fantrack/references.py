"""What a point looked like where a person placed it: its reference windows.

The window cut at the placed point and copies of it rotated about the point,
for limbs and bodies that turn. Each frame's match is compared against them
(``StepOutcome.reference_phi``): a point that has slipped onto other texture
stops looking like any of them, which frame-to-frame similarity cannot tell.
"""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["ROTATIONS", "reference_bank", "context_bank", "context_shape"]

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
    out = [np.asarray(window, dtype=np.float64)]
    for angle in rotations:
        m = cv2.getRotationMatrix2D((cx, cy), float(angle), 1.0)
        m[:, 2] += (u - cx, v - cy)         # the centre lands on the window's centre
        out.append(cv2.warpAffine(src, m, (wu, wv), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_REFLECT_101).astype(np.float64))
    return np.stack(out)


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
