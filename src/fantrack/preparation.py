"""Frames as the tracker takes them: checked, grey, presmoothed, in the kernel's layout.

The first frame fixes the size and pixel type of a run and, with the placed
points, the presmoothing (``fantrack.prefilter``); every later frame is checked
against them.
"""
from __future__ import annotations

import numpy as np

from . import prefilter
from .similarity import kernel_frame
from ._validation import InputError, as_gray_frame

__all__ = ["FramePreparation", "pixel_type"]


def pixel_type(grey):
    """The dtype a run keeps: uint8 and uint16 as they are, anything else float64.

    Examples
    --------
    >>> pixel_type(np.zeros((3, 3), np.uint16)), pixel_type(np.zeros((3, 3), np.float32))
    (dtype('uint16'), dtype('float64'))
    """
    return grey.dtype if grey.dtype in (np.uint8, np.uint16) else np.dtype(np.float64)


class FramePreparation:
    """One run's frames: the first sets size and dtype, each later one is checked.

    Parameters
    ----------
    first : ndarray, shape (H, W)
        A grey start frame (``_validation.as_gray_frame``).
    sigma : float
        Presmoothing sigma (px), 0 for none; see :meth:`choose_sigma`.

    Examples
    --------
    >>> prep = FramePreparation(np.zeros((20, 30), np.uint8), sigma=0.0)
    >>> grey, matched = prep.prepare(np.ones((20, 30, 3), np.uint8), 1)
    >>> grey.shape, matched.dtype
    ((20, 30), dtype('uint8'))
    >>> prep.prepare(np.zeros((20, 31)), 2)
    Traceback (most recent call last):
    ...
    fantrack.InputError: frame 2 has shape (20, 31), but the sequence started with (20, 30); all frames must have one size
    """

    def __init__(self, first, sigma=0.0):
        self.shape = first.shape
        self.dtype = pixel_type(first)
        self.sigma = float(sigma)

    def choose_sigma(self, grey, points, params):
        """Set the presmoothing from ``params.presmooth``, or when that is None
        from the start frame ``grey`` and the (J, 2) ``points`` placed in it."""
        self.sigma = (float(params.presmooth) if params.presmooth is not None
                      else prefilter.auto_sigma(grey, points, params.u, params.v))

    def check(self, grey, index):
        """Raise ValueError unless ``grey`` has the run's size and pixel type."""
        if grey.shape != self.shape:
            raise InputError(f"frame {index} has shape {grey.shape}, but the sequence started "
                             f"with {self.shape}; all frames must have one size")
        if pixel_type(grey) != self.dtype:
            # Converting would truncate (uint16 -> uint8) or silently rescale.
            raise InputError(f"frame {index} has dtype {grey.dtype}, but the sequence started "
                             f"with {self.dtype}; all frames must have one pixel type")

    def prepare(self, frame, index):
        """Frame ``index`` as given (grey) and as matched (presmoothed, kernel layout)."""
        grey = as_gray_frame(frame, f"frame {index}")
        self.check(grey, index)
        return self.prepare_grey(grey)

    def prepare_grey(self, grey):
        """A checked grey frame in the run's pixel type, and as matched."""
        grey = grey.astype(self.dtype, copy=False)
        return grey, kernel_frame(prefilter.smooth_frame(grey, self.sigma))
