"""Kinematics from trajectories: low-pass filtering, velocity, acceleration, joint angles.

Gaps (NaN: a point not tracked in a frame) stay gaps: every contiguous run of
positions is filtered and differentiated on its own, and nothing is
interpolated across a gap.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["derivatives_at", "butterworth_lowpass", "residual_cutoff", "fill_gaps", "derivatives", "joint_angle",
           "DEFAULT_ANGLES", "runs_of_finite"]

#: Joint angles of the default skeleton: (name, (proximal, vertex, distal)).
DEFAULT_ANGLES = (
    ("elbow", ("shoulder", "elbow", "wrist")),
    ("knee", ("hip", "knee", "ankle")),
    ("hip", ("shoulder", "hip", "knee")),
)

# Two passes of a 2nd-order filter cut deeper than one: Winter's correction moves
# the design cutoff so that the zero-lag pair is down by 3 dB at the asked cutoff.
_TWO_PASS_CORRECTION = 1.0 / (math.sqrt(2.0) - 1.0) ** 0.25   # 1 / 0.802


def runs_of_finite(values):
    """(start, stop) of each run of consecutive finite entries of a 1-D array.

    Examples
    --------
    >>> runs_of_finite(np.array([1.0, 2.0, np.nan, 3.0])) == [(0, 2), (3, 4)]
    True
    """
    ok = np.isfinite(values)
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _biquad_coefficients(cutoff, fs):
    """2nd-order Butterworth low-pass by the bilinear transform.

    The prewarped analogue cutoff is raised by the two-pass correction, so that
    forward and backward passes together give |H| = 1 / (1 + (tan(pi f/fs) /
    tan(pi fc/fs))^4), which is 1/sqrt(2) at fc.
    """
    wc = math.tan(math.pi * cutoff / fs) * _TWO_PASS_CORRECTION
    k1 = math.sqrt(2.0) * wc
    k2 = wc * wc
    a0 = 1.0 + k1 + k2
    b = np.array([k2, 2.0 * k2, k2]) / a0
    a = np.array([1.0, 2.0 * (k2 - 1.0) / a0, (1.0 - k1 + k2) / a0])
    return b, a


def _biquad(x, b, a):
    y = np.empty_like(x)
    # Start in the steady state of the first sample, so the filter does not ring in.
    x1 = x2 = x[0]
    y1 = y2 = x[0]
    for i, xi in enumerate(x):
        yi = b[0] * xi + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2
        x2, x1, y2, y1 = x1, xi, y1, yi
        y[i] = yi
    return y


def butterworth_lowpass(values, cutoff, fs, pad=10):
    """Zero-lag (forward and backward) Butterworth low-pass, 4th order in effect.

    Parameters
    ----------
    values : array_like, shape (T,) or (T, D)
        Samples over time; NaN marks gaps.
    cutoff : float
        Cut-off frequency in Hz (-3 dB of the two passes together).
    fs : float
        Sampling rate in Hz (frames per second).
    pad : int
        Samples reflected at each end of a run, against edge transients.

    Returns
    -------
    ndarray, same shape
        Each run of finite samples filtered on its own; runs shorter than
        2 * pad + 1 samples are too short to filter and are kept as they are;
        gaps stay NaN.

    Raises
    ------
    ValueError
        When cutoff is not below the Nyquist frequency fs / 2.

    Examples
    --------
    >>> t = np.arange(200) / 100.0
    >>> slow, fast = np.sin(2 * np.pi * 1.0 * t), 0.5 * np.sin(2 * np.pi * 30.0 * t)
    >>> smooth = butterworth_lowpass(slow + fast, cutoff=6.0, fs=100.0)
    >>> bool(np.max(np.abs(smooth - slow)[20:-20]) < 0.05)
    True
    """
    if not (cutoff > 0 and fs > 0 and math.isfinite(cutoff) and math.isfinite(fs)):
        raise ValueError(f"cutoff={cutoff!r} Hz and fs={fs!r} Hz must be positive numbers")
    if cutoff >= fs / 2:
        raise ValueError(f"cutoff={cutoff:g} Hz is too high for {fs:g} frames/s: it must be "
                         f"below the Nyquist frequency, {fs / 2:g} Hz")
    arr = np.asarray(values, dtype=np.float64)
    flat = arr.reshape(len(arr), -1)
    out = flat.copy()
    b, a = _biquad_coefficients(cutoff, fs)
    for d in range(flat.shape[1]):
        for start, stop in runs_of_finite(flat[:, d]):
            seg = flat[start:stop, d]
            if len(seg) < 2 * pad + 1:
                continue
            # Odd reflection about the end samples keeps level and slope continuous.
            padded = np.concatenate([2 * seg[0] - seg[pad:0:-1], seg,
                                     2 * seg[-1] - seg[-2:-pad - 2:-1]])
            smooth = _biquad(_biquad(padded, b, a)[::-1], b, a)[::-1]
            out[start:stop, d] = smooth[pad:pad + len(seg)]
    return out.reshape(arr.shape)


def residual_cutoff(values, fs, n_candidates=60):
    """The low-pass cut-off (Hz) by Winter's residual analysis.

    For cut-offs from 2% to 90% of Nyquist, the RMS residual between the
    samples and their filtered copy (:func:`butterworth_lowpass`) is taken.
    Above the signal's bandwidth the residual is noise and falls linearly
    with the cut-off; the straight line fitted through the upper half of the
    range meets the axis at the noise's residual, and the cut-off chosen is
    the lowest at which the residual has fallen to that level (Winter,
    Biomechanics and Motor Control of Human Movement, 4th ed., 3.4.4.3).

    Parameters
    ----------
    values : array_like, shape (T,) or (T, D)
        Samples over time; NaN marks gaps (each run is filtered on its own).
    fs : float
        Sampling rate (frames per second).

    Returns
    -------
    cutoff : float
    curve : tuple of ndarray
        ``(candidates, residuals, noise_residual)``, for a plot.

    Examples
    --------
    >>> t = np.arange(400) / 200.0
    >>> rng = np.random.default_rng(0)
    >>> x = 50 * np.sin(2 * np.pi * 2.0 * t) + rng.normal(0, 1.0, t.size)
    >>> cutoff, _ = residual_cutoff(x, 200.0)
    >>> bool(3.0 < cutoff < 20.0)
    True
    """
    arr = np.asarray(values, dtype=np.float64)
    flat = arr.reshape(len(arr), -1)
    if not np.isfinite(flat).any():
        raise ValueError("residual analysis needs positions: every sample is a gap")
    nyquist = fs / 2.0
    candidates = np.linspace(0.02 * nyquist, 0.9 * nyquist, n_candidates)
    residuals = np.array([
        math.sqrt(float(np.nanmean((flat - butterworth_lowpass(flat, fc, fs)) ** 2)))
        for fc in candidates])
    upper = candidates >= 0.45 * nyquist
    slope, intercept = np.polyfit(candidates[upper], residuals[upper], 1)
    noise = max(float(intercept), 0.0)
    below = np.flatnonzero(residuals <= noise)
    cutoff = float(candidates[below[0]] if len(below) else candidates[-1])
    return cutoff, (candidates, residuals, noise)


def fill_gaps(positions, max_gap):
    """Gaps of at most ``max_gap`` frames between two measured positions, filled.

    Each coordinate's gap is interpolated by the cubic through the two
    samples on each side (linear where a side has only one); gaps at the
    start or end are never extrapolated, longer gaps stay gaps.

    Parameters
    ----------
    positions : ndarray, shape (T, ...)
        NaN marks gaps; the same gaps in every trailing column (x and y).
    max_gap : int

    Returns
    -------
    filled : ndarray, same shape
    interpolated : ndarray of bool, shape (T,) + positions.shape[1:-1]
        Where a value was filled in.

    Examples
    --------
    >>> x = np.array([0.0, 1.0, np.nan, np.nan, 4.0, 5.0, np.nan])
    >>> filled, where = fill_gaps(x[:, None], 2)
    >>> filled[:6, 0].round(9).tolist(), where.tolist()
    ([0.0, 1.0, 2.0, 3.0, 4.0, 5.0], [False, False, True, True, False, False, False])
    """
    pos = np.array(positions, dtype=np.float64)
    flat = pos.reshape(len(pos), -1, pos.shape[-1])          # (T, K, C)
    filled_at = np.zeros(flat.shape[:2], dtype=bool)
    for k in range(flat.shape[1]):
        ok = np.isfinite(flat[:, k]).all(axis=1)
        runs = runs_of_finite(np.where(ok, 0.0, np.nan))
        for (_, before_end), (after_start, after_end) in zip(runs, runs[1:]):
            gap = after_start - before_end
            if gap > max_gap:
                continue
            left = [t for t in (before_end - 2, before_end - 1) if t >= 0 and ok[t]]
            right = [t for t in (after_start, after_start + 1) if t < after_end]
            known = np.array(left + right)
            # Times relative to the gap's start keep the fit well conditioned.
            missing = np.arange(before_end, after_start) - before_end
            degree = min(3, len(known) - 1)
            for c in range(flat.shape[2]):
                coeffs = np.polyfit(known - before_end, flat[known, k, c], degree)
                flat[before_end:after_start, k, c] = np.polyval(coeffs, missing)
            filled_at[before_end:after_start, k] = True
    return flat.reshape(pos.shape), filled_at.reshape((len(pos),) + pos.shape[1:-1])


def derivatives_at(positions, times, scale=None):
    """:func:`derivatives` at the frames' own times (s): central differences
    over uneven steps, the same as :func:`derivatives` where they are even.

    Parameters
    ----------
    positions : array_like, shape (T, 2) or (T, J, 2)
    times : array_like, shape (T,)
        Increasing, in seconds.
    scale : float, optional
        Length per pixel (or 1 for positions already in their unit).

    Examples
    --------
    >>> p = np.array([(0.0, 0.0), (1.0, 0.0), (4.0, 0.0), (9.0, 0.0)])
    >>> vel, acc = derivatives_at(p, np.array([0.0, 0.1, 0.2, 0.3]))
    >>> np.round(vel[:, 0], 9).tolist(), np.round(acc[:, 0], 9).tolist()
    ([nan, 20.0, 40.0, nan], [nan, 200.0, 200.0, nan])
    """
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)[:len(p)]
    vel = np.full_like(p, np.nan)
    acc = np.full_like(p, np.nan)
    if len(p) >= 3:
        shape = (-1,) + (1,) * (p.ndim - 1)
        before = (t[1:-1] - t[:-2]).reshape(shape)
        after = (t[2:] - t[1:-1]).reshape(shape)
        vel[1:-1] = (p[2:] - p[:-2]) / (before + after) + 0.0 * p[1:-1]
        acc[1:-1] = 2.0 * ((p[2:] - p[1:-1]) / after - (p[1:-1] - p[:-2]) / before) \
            / (before + after)
    factor = 1.0 if scale is None else float(scale)
    return vel * factor, acc * factor


def derivatives(positions, fps=None, scale=None):
    """Velocity and acceleration by central differences, gaps kept.

    Parameters
    ----------
    positions : array_like, shape (T, 2) or (T, J, 2)
        (x, y) in pixels per frame; NaN in gaps.
    fps : float, optional
        Frames per second: with it, per-second units.
    scale : float, optional
        Metres per pixel: with it (and fps), m/s and m/s^2.

    Returns
    -------
    velocity, acceleration : ndarray, same shape as positions
        v_t = (p_{t+1} - p_{t-1}) / 2 and a_t = p_{t+1} - 2 p_t + p_{t-1}, per
        frame (px/frame, px/frame^2), times fps (fps^2) and scale when given;
        NaN where a neighbour is missing, at both ends included.

    Examples
    --------
    >>> vel, acc = derivatives(np.array([(0.0, 0.0), (1.0, 0.0), (4.0, 0.0), (9.0, 0.0)]), fps=10.0)
    >>> vel[:, 0].tolist(), acc[:, 0].tolist()
    ([nan, 20.0, 40.0, nan], [nan, 200.0, 200.0, nan])
    """
    p = np.asarray(positions, dtype=np.float64)
    vel = np.full_like(p, np.nan)
    acc = np.full_like(p, np.nan)
    if len(p) >= 3:
        # p_t itself enters only the acceleration; a frame without a position
        # gets no velocity either, though its neighbours would give one.
        vel[1:-1] = (p[2:] - p[:-2]) / 2.0 + 0.0 * p[1:-1]
        acc[1:-1] = p[2:] - 2.0 * p[1:-1] + p[:-2]
    factor = 1.0 if scale is None else float(scale)
    if fps is not None:
        return vel * factor * fps, acc * factor * fps * fps
    if scale is not None:
        return vel * factor, acc * factor
    return vel, acc


def joint_angle(proximal, vertex, distal):
    """Angle at ``vertex`` between the segments to ``proximal`` and ``distal``, degrees.

    Parameters
    ----------
    proximal, vertex, distal : array_like, shape (..., 2)

    Returns
    -------
    ndarray, shape (...)
        In [0, 180]; 180 for a straight limb; NaN where a point is missing or
        two coincide.

    Examples
    --------
    >>> float(joint_angle((0, 1), (0, 0), (1, 0))), float(joint_angle((0, 1), (0, 0), (0, -1)))
    (90.0, 180.0)
    """
    a = np.asarray(proximal, dtype=np.float64) - vertex
    b = np.asarray(distal, dtype=np.float64) - vertex
    na = np.hypot(a[..., 0], a[..., 1])
    nb = np.hypot(b[..., 0], b[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = (a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]) / (na * nb)
    cos = np.where((na > 0) & (nb > 0), cos, np.nan)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
