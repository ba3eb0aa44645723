"""Smoothing noisy frames before matching, and deciding when to.

NCC of a 9x9 window follows the noise once the window's own contrast is only a
few times the noise: the frame-to-frame templates then random-walk. A light
Gaussian blur (sigma 0.7 px) restores the match on such footage and costs
accuracy on clean footage (runner suite, tuning seeds: noise 0.61 -> 0.76,
low contrast 0.77 -> 0.81 delta_avg; plain 0.79 -> 0.78, long 0.72 -> 0.69),
so by default it is applied only where the contrast-to-noise ratio at the
hand-placed points is low, or the windows are faint, or coarse-grained
noise (what a video codec leaves of sensor noise) is strong.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["estimate_noise", "contrast_to_noise", "window_spread", "coarse_noise",
           "auto_sigma", "smooth_frame", "AUTO_SIGMA", "AUTO_BELOW", "AUTO_SPREAD_BELOW",
           "AUTO_COARSE_NOISE_ABOVE", "NOISE_PATCH"]

#: Gaussian sigma (px) applied when the automatic rule decides to smooth.
AUTO_SIGMA = 0.7
#: Smooth when the median window contrast at the points is below this many noise sigmas.
AUTO_BELOW = 5.0
#: ... or below this many grey levels of an 8-bit scale: compressed video has
#: had its sensor noise removed by the codec, so the ratio above no longer
#: shows how faint the texture is (runner suite, tuning seeds, mp4v: low
#: contrast 6.3-10.3 grey levels, every other condition 12.4 or more).
AUTO_SPREAD_BELOW = 11.0
#: ... or where the noise at half resolution (:func:`coarse_noise`) is at least
#: this many grey levels of an 8-bit scale. H.264 removes the pixel-fine part
#: of sensor noise, so the ratio above passes, but leaves its coarser part,
#: which is what a 9x9 window's NCC follows; white noise halves at half
#: resolution. Runner suite, tuning seeds 0-2, raw, mp4v and H.264 CRF 23:
#: the noise condition on H.264 4.3-5.4; every sequence the blur was off on
#: 3.1 or less; the turning-body sequences (white noise sigma 3) 1.9-2.1.
AUTO_COARSE_NOISE_ABOVE = 3.7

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
    """The second-difference response at every interior pixel, (H - 2, W - 2)."""
    return cv2.filter2D(image, -1, _MASK)[1:-1, 1:-1]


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
    frame = np.asarray(frame)
    placed = np.rint(np.asarray(points, dtype=np.float64)).astype(int)
    height, width = frame.shape
    # Only the patches and windows are converted: a start on a large frame stays cheap.
    noise = _pooled_noise((np.asarray(frame[y0:y1, x0:x1], dtype=np.float64)
                           for y0, y1, x0, x1 in _patch_boxes(placed, NOISE_PATCH, height, width)),
                          grid=1.0 if frame.dtype == np.uint8 else None)
    contrast = float(np.median(_window_stds(frame, placed, u, v)))
    return math.inf if noise <= 0.0 else contrast / noise


def _patch_boxes(placed, patch, height, width):
    """(y0, y1, x0, x1), clipped to a height x width frame, of the
    (2 patch + 1)^2 patches around at most NOISE_POINTS of the (J, 2) integer
    (x, y) ``placed`` points, spread over the list: enough for a median of the
    noise, and a start with hundreds of points stays quick."""
    keep = np.linspace(0, len(placed) - 1, min(len(placed), NOISE_POINTS)).round().astype(int)
    return [(max(y - patch, 0), min(y + patch + 1, height), max(x - patch, 0),
             min(x + patch + 1, width)) for x, y in placed[np.unique(keep)].tolist()]


def _pooled_noise(patches, grid=None):
    """The noise estimate of :func:`estimate_noise` pooled over float64
    ``patches`` (those with an interior pixel); 0.0 when none has one.
    ``grid``: a step every residual is a whole multiple of (1 for an 8-bit
    frame's pixels), for an exact median by counting instead of sorting."""
    residuals = [_residuals(p) for p in patches if min(p.shape) >= 3]
    if not residuals:
        return 0.0
    # Their absolute values written straight into one array (no temporaries:
    # at many points they are megabytes).
    pooled = np.empty(sum(r.size for r in residuals))
    start = 0
    for r in residuals:
        np.abs(r, out=pooled[start:start + r.size].reshape(r.shape))
        start += r.size
    if grid is None:
        return float(np.median(pooled, overwrite_input=True)) * _MAD_TO_SIGMA
    return _median_on_grid(pooled, grid) * _MAD_TO_SIGMA


def _median_on_grid(values, grid):
    """``np.median(values)`` for non-negative ``values`` that are whole
    multiples of ``grid``: from their counts (a smooth frame's residuals take
    a few values, many times over, which sorting handles slowly)."""
    steps = values if grid == 1.0 else values * (1.0 / grid)     # whole numbers, exactly
    counts = np.cumsum(np.bincount(steps.astype(np.intp)))
    n = int(counts[-1])
    # The values of rank (n - 1) // 2 and n // 2 (0-based): one and the same when n is odd.
    low, high = np.searchsorted(counts, [(n - 1) // 2, n // 2], side="right")
    return float((low + high) * grid / 2.0)


def coarse_noise(frame, points):
    """The noise around the points at half resolution, in grey levels of an
    8-bit scale (as :func:`window_spread`).

    The frame is halved by 2 x 2 means (``cv2.INTER_AREA`` at half size)
    and the noise measured as :func:`contrast_to_noise` does, on patches
    of half its size around the halved points. White noise of standard
    deviation s reads as s / 2 there; noise a codec has thinned to its coarse
    grain reads as much as at full resolution or more.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    points : ndarray, shape (J, 2)
        (x, y) positions inside the frame.

    Returns
    -------
    float
        0.0 for a frame too small to halve and measure (under 6 px a side).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> grey = lambda f: np.clip(128 + f, 0, 255).round().astype(np.uint8)
    >>> white = grey(rng.normal(0, 6, (100, 100)))                     # pixel-fine
    >>> grain = grey(np.kron(rng.normal(0, 6, (50, 50)), np.ones((2, 2))))  # 2x2 blocks
    >>> round(coarse_noise(white, [(50, 50)])), round(coarse_noise(grain, [(50, 50)]))
    (3, 6)
    """
    frame = np.asarray(frame)
    height, width = frame.shape[0] // 2, frame.shape[1] // 2      # the halved frame's size
    if min(height, width) < 3:
        return 0.0
    placed = np.rint(np.asarray(points, dtype=np.float64)).astype(int) // 2
    placed = np.clip(placed, 0, [width - 1, height - 1])
    to_eight_bit = _eight_bit_scaling(frame)

    def halved(y0, y1, x0, x1):
        # The halved frame's [y0:y1, x0:x1], from the full-resolution pixels it averages.
        return cv2.resize(to_eight_bit(frame[2 * y0:2 * y1, 2 * x0:2 * x1]), (x1 - x0, y1 - y0),
                          interpolation=cv2.INTER_AREA)
    # (Means of four 8-bit pixels are quarters, and so are their residuals.)
    return _pooled_noise((halved(*box)
                          for box in _patch_boxes(placed, NOISE_PATCH // 2, height, width)),
                         grid=0.25 if frame.dtype == np.uint8 else None)


def _eight_bit_scaling(frame):
    """A function that puts pixels of ``frame`` on an 8-bit grey scale as
    float64: uint8 as they are, uint16 divided by 257, other types scaled by
    the same factor that makes the whole frame's range span 255."""
    if frame.dtype == np.uint8:
        return lambda pixels: np.asarray(pixels, dtype=np.float64)
    if frame.dtype == np.uint16:
        return lambda pixels: np.asarray(pixels, dtype=np.float64) / 257.0
    span = float(np.max(frame)) - float(np.min(frame))
    factor = 255.0 / span if span > 0 else 1.0
    return lambda pixels: np.asarray(pixels, dtype=np.float64) * factor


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
    frame = np.asarray(frame)
    return float(np.median(_window_stds(frame, points, u, v, _eight_bit_scaling(frame))))


def _window_stds(frame, points, u, v, scaling=None):
    """Standard deviation of the (2v+1) x (2u+1) window of ``frame`` around
    each of the (J, 2) (x, y) ``points`` (rounded to pixels), shape (J,), on
    the pixels as float64 (or as ``scaling`` makes them): one NumPy call for
    all, so that a start with hundreds of points stays quick."""
    placed = np.rint(np.asarray(points, dtype=np.float64)).astype(int)
    dy, dx = np.mgrid[-v:v + 1, -u:u + 1]
    windows = frame[placed[:, 1, None, None] + dy, placed[:, 0, None, None] + dx]
    return (np.asarray(windows, dtype=np.float64) if scaling is None
            else scaling(windows)).std(axis=(1, 2))


def auto_sigma(frame, points, u, v):
    """The presmoothing sigma the default ``presmooth=None`` picks: AUTO_SIGMA
    when :func:`contrast_to_noise` is below AUTO_BELOW, :func:`window_spread`
    below AUTO_SPREAD_BELOW or :func:`coarse_noise` at least
    AUTO_COARSE_NOISE_ABOVE, else 0.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> blobs = np.kron(rng.uniform(0, 255, (10, 10)), np.ones((10, 10)))
    >>> auto_sigma(blobs, [(50, 50)], 4, 4), auto_sigma(blobs + rng.normal(0, 40, blobs.shape), [(50, 50)], 4, 4)
    (0.0, 0.7)
    """
    faint = (contrast_to_noise(frame, points, u, v) < AUTO_BELOW
             or window_spread(frame, points, u, v) < AUTO_SPREAD_BELOW
             or coarse_noise(frame, points) >= AUTO_COARSE_NOISE_ABOVE)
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
