"""Frames as the tracker takes them: checked, grey, presmoothed, in the kernel's layout.

The first frame fixes the size and pixel type of a run and, with the placed
points, the presmoothing (``fantrack.tracking.prefilter``); every later frame is checked
against them.
"""
from __future__ import annotations

import math

import numpy as np

from fantrack.tracking import prefilter
from fantrack.method.similarity import kernel_frame
from fantrack._validation import InputError, as_gray_frame

__all__ = ["FramePreparation", "MatchedFrame", "pixel_type"]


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
    >>> grey.shape, matched.whole().dtype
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
        if type(frame) is np.ndarray and frame.dtype == self.dtype and frame.shape == self.shape \
                and self.dtype.kind == "u":
            # The common case, a grey frame of the run's integer type (every
            # check below passes for it): nothing to convert.
            return frame, MatchedFrame(frame, self.sigma)
        grey = as_gray_frame(frame, f"frame {index}")
        self.check(grey, index)
        return self.prepare_grey(grey)

    def prepare_grey(self, grey):
        """A checked grey frame in the run's pixel type, and as matched
        (a :class:`MatchedFrame`, presmoothed where it is read)."""
        grey = grey.astype(self.dtype, copy=False)
        return grey, MatchedFrame(grey, self.sigma)


class MatchedFrame:
    """A frame as the kernel matches it: ``grey`` presmoothed by ``sigma`` px,
    in the kernel's layout, smoothed only where it is read.

    Smoothing a whole frame costs more than a frame step of a few points, which
    reads only boxes around them. The step asks for its points' surroundings
    (:meth:`around`); everything else (recovery, correction, the
    forward-backward check, windows placed by a person) for the whole frame
    (:meth:`whole`), made once. Both give the pixels a whole-frame smoothing
    gives, wherever they are read (bit for bit: float frames, whose filter
    rounds by position, are always smoothed whole).

    Parameters
    ----------
    grey : ndarray, shape (H, W)
        In the run's pixel type (:func:`pixel_type`).
    sigma : float
        Presmoothing sigma (px); 0 for none.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> grey = rng.integers(0, 256, (200, 300)).astype(np.uint8)
    >>> frame = MatchedFrame(grey, 0.7)
    >>> part = frame.around(np.array([(40.0, 50.0)]), reach=10)
    >>> whole = frame.whole()
    >>> bool((part[40:61, 30:51] == whole[40:61, 30:51]).all())
    True
    """

    #: Boxes larger than this share of the frame: the whole frame is smoothed
    #: at once (one call; several boxes would cost more).
    WHOLE_ABOVE = 0.5

    def __init__(self, grey, sigma):
        self.shape = grey.shape
        self._grey = grey
        self._sigma = float(sigma)
        self._whole = kernel_frame(grey) if self._sigma <= 0.0 else None

    def whole(self):
        """The whole frame, smoothed (made on the first call), shape (H, W)."""
        if self._whole is None:
            self._whole = kernel_frame(prefilter.smooth_frame(self._grey, self._sigma))
        return self._whole

    def around(self, points, reach, among=None):
        """The frame, smoothed as :meth:`whole` at least within ``reach`` px
        (a square) of each of ``points``; other pixels may be unset.

        Parameters
        ----------
        points : ndarray, shape (K, 2)
            (x, y) positions, finite where read.
        reach : int
            How far from them (px) anything will be read.
        among : ndarray of bool, shape (K,), optional
            Only these of ``points`` are read from (picked out only when the
            whole frame is not made already: a step's every frame asks).

        Returns
        -------
        ndarray, shape (H, W)
        """
        # Float frames are smoothed whole: OpenCV's float filters round a
        # pixel differently by where it falls in a vector, so a box would
        # differ from the whole frame in the last bit. Integer ones are exact.
        if self._whole is not None or self._grey.dtype.kind == "f":
            return self.whole()
        if among is not None:
            points = points[among]
        if len(points) == 0:
            return self.whole()
        height, width = self.shape
        lo = np.floor(points.min(axis=0)) - reach
        hi = np.ceil(points.max(axis=0)) + reach + 1
        x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
        x1, y1 = min(int(hi[0]), width), min(int(hi[1]), height)
        if x0 >= x1 or y0 >= y1 or (x1 - x0) * (y1 - y0) > self.WHOLE_ABOVE * width * height:
            return self.whole()
        # The box smoothed with the pixels around it that its filter reads (a
        # Gaussian reaches at most 4 sigma), clipped where the frame ends, so
        # that the frame's own border rule applies there.
        m = math.ceil(4.0 * self._sigma) + 1
        bx0, by0, bx1, by1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, width), min(y1 + m, height)
        smoothed = prefilter.smooth_frame(np.ascontiguousarray(self._grey[by0:by1, bx0:bx1]),
                                          self._sigma)
        part = np.empty(self.shape, dtype=smoothed.dtype)     # (uint8 or uint16: kernel types)
        part[y0:y1, x0:x1] = smoothed[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]
        return part
