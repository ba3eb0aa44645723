"""Smoothing noisy frames before matching, and deciding when to.

NCC of a 9x9 window follows the noise once the window's own contrast is only a
few times the noise: the frame-to-frame templates then random-walk. A light
Gaussian blur (sigma 0.7 px) restores the match on such footage and costs
accuracy on clean footage (runner suite, tuning seeds: noise 0.61 -> 0.76,
low contrast 0.77 -> 0.81 delta_avg; plain 0.79 -> 0.78, long 0.72 -> 0.69),
so by default it is applied only where the contrast-to-noise ratio at the
hand-placed points is low.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["estimate_noise", "contrast_to_noise", "window_spread", "auto_sigma",
           "smooth_frame", "AUTO_SIGMA", "AUTO_BELOW", "AUTO_SPREAD_BELOW", "NOISE_PATCH"]

#: Gaussian sigma (px) applied when the automatic rule decides to smooth.
AUTO_SIGMA = 0.7
#: Smooth when the median window contrast at the points is below this many noise sigmas.
AUTO_BELOW = 5.0
#: ... or below this many grey levels of an 8-bit scale: compressed video has
#: had its sensor noise removed by the codec, so the ratio above no longer
#: shows how faint the texture is (runner suite, tuning seeds, mp4v: low
#: contrast 6.3-10.3 grey levels, every other condition 12.4 or more).
AUTO_SPREAD_BELOW = 11.0

# Second-difference mask: flat and linear ramps give 0, white noise of
# standard deviation s gives a response of standard deviation 6 s.
_MASK = np.array([[1.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 1.0]])
_MAD_TO_SIGMA = 1.0 / (0.6745 * 6.0)


def estimate_noise(frame):
    """Standard deviation of additive white noise in a grey frame.

    The median absolute response of a second-difference mask, which image
    structure (edges, ramps) disturbs far less than a plain standard deviation
    would.

    Parameters
    ----------
    frame : ndarray, shape (H, W), H, W >= 3

    Returns
    -------
    float
        In the frame's grey-level units.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> ramp = np.tile(np.linspace(0, 200, 200), (150, 1))
    >>> round(estimate_noise(ramp + rng.normal(0, 3.0, ramp.shape)), 1)
    3.0
    """
    return float(np.median(np.abs(_residuals(np.asarray(frame, dtype=np.float64))))
                 * _MAD_TO_SIGMA)


def _residuals(image):
    """The second-difference response at every interior pixel, flattened."""
    return cv2.filter2D(image, -1, _MASK)[1:-1, 1:-1].ravel()


#: Half-size (px) of the patch around each point the noise is measured on.
NOISE_PATCH = 24
#: Points whose patches the noise is measured on, at most.
NOISE_POINTS = 64


def contrast_to_noise(frame, points, u, v):
    """Median, over the points, of their window's standard deviation over the noise.

    The noise is measured on the (2 NOISE_PATCH + 1)^2 patches around the
    points (where they lie in the frame), not the whole frame: the noise that
    matters is there, and a start on a large frame stays cheap.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    points : ndarray, shape (J, 2)
        (x, y) positions whose (2v+1) x (2u+1) windows lie inside the frame.
    u, v : int

    Returns
    -------
    float
        inf for a noise-free frame.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> texture = rng.uniform(0, 255, (100, 100))
    >>> bool(contrast_to_noise(texture + rng.normal(0, 30, texture.shape), [(50, 50)], 4, 4) < 5)
    True
    """
    f = np.asarray(frame, dtype=np.float64)
    height, width = f.shape
    residuals = []
    placed = np.rint(np.asarray(points, dtype=np.float64)).astype(int)
    # The noise from at most NOISE_POINTS of them, spread over the list: enough
    # for its median, and a start with hundreds of points stays quick.
    sampled = set(np.linspace(0, len(placed) - 1, min(len(placed), NOISE_POINTS)).round()
                  .astype(int).tolist())
    for k, (x, y) in enumerate(placed):
        if k not in sampled:
            continue
        patch = f[max(y - NOISE_PATCH, 0):min(y + NOISE_PATCH + 1, height),
                  max(x - NOISE_PATCH, 0):min(x + NOISE_PATCH + 1, width)]
        residuals.append(_residuals(patch))
    noise = float(np.median(np.abs(np.concatenate(residuals)))) * _MAD_TO_SIGMA
    contrast = float(np.median(_window_stds(f, placed, u, v)))
    return math.inf if noise <= 0.0 else contrast / noise


def window_spread(frame, points, u, v):
    """Median, over the points, of their window's standard deviation, in grey
    levels of an 8-bit scale (uint16 divided by 257; float frames scaled so
    that their range spans 255).

    Examples
    --------
    >>> f = np.zeros((20, 20), np.uint8); f[:, 10:] = 20
    >>> float(window_spread(f, [(10, 10)], 2, 2))
    9.797958971132712
    """
    f = np.asarray(frame, dtype=np.float64)
    if frame.dtype == np.uint16:
        f = f / 257.0
    elif frame.dtype != np.uint8:
        span = float(f.max() - f.min())
        f = f * (255.0 / span) if span > 0 else f
    return float(np.median(_window_stds(f, points, u, v)))


def _window_stds(f, points, u, v):
    """Standard deviation of the (2v+1) x (2u+1) window of ``f`` around each
    of the (J, 2) (x, y) ``points`` (rounded to pixels), shape (J,): one NumPy
    call for all, so that a start with hundreds of points stays quick."""
    placed = np.rint(np.asarray(points, dtype=np.float64)).astype(int)
    dy, dx = np.mgrid[-v:v + 1, -u:u + 1]
    return f[placed[:, 1, None, None] + dy, placed[:, 0, None, None] + dx].std(axis=(1, 2))


def auto_sigma(frame, points, u, v):
    """The presmoothing sigma the default ``presmooth=None`` picks: AUTO_SIGMA
    when :func:`contrast_to_noise` is below AUTO_BELOW or :func:`window_spread`
    below AUTO_SPREAD_BELOW, else 0.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> blobs = np.kron(rng.uniform(0, 255, (10, 10)), np.ones((10, 10)))
    >>> auto_sigma(blobs, [(50, 50)], 4, 4), auto_sigma(blobs + rng.normal(0, 40, blobs.shape), [(50, 50)], 4, 4)
    (0.0, 0.7)
    """
    faint = (contrast_to_noise(frame, points, u, v) < AUTO_BELOW
             or window_spread(frame, points, u, v) < AUTO_SPREAD_BELOW)
    return AUTO_SIGMA if faint else 0.0


def smooth_frame(frame, sigma):
    """``frame`` blurred by a Gaussian of ``sigma`` px (same dtype; 0 returns it as is).

    Examples
    --------
    >>> f = np.zeros((9, 9), np.uint8); f[4, 4] = 255
    >>> smooth_frame(f, 0.0) is f, int(smooth_frame(f, 1.0)[4, 4]) < 255
    (True, True)
    """
    if sigma <= 0.0:
        return frame
    return cv2.GaussianBlur(frame, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
