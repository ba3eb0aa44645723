"""Prediction and the fan-shaped search region.

All points are (x, y) float pairs; arrays of points have shape (..., 2).
"""
from __future__ import annotations

import math

import numpy as np

from fantrack.method.similarity import window_inside

__all__ = ["predict", "vertex_angle", "search_radius", "fan_geometry", "fan_region",
           "near_border", "leaving_frame"]


def predict(history):
    """Constant-velocity and constant-acceleration predictions of the next position.

    Parameters
    ----------
    history : array_like, shape (m, 2) or (A, m, 2), m >= 1
        The last positions (x, y), oldest first, of one point or of A points;
        only the last three are used. With fewer than three, the missing
        terms are taken as zero: one position predicts no motion, two predict
        constant velocity.

    Returns
    -------
    p_vel : ndarray, shape (2,) or (A, 2)
        P' = 2 P_k - P_{k-1}.
    p_acc : ndarray, shape (2,) or (A, 2)
        P'' = 3 P_k - 3 P_{k-1} + P_{k-2}.
    m : ndarray, shape (2,) or (A, 2)
        M = (P' + P'') / 2, the fan's aim point.

    Examples
    --------
    >>> p_vel, p_acc, m = predict([(0, 0), (1, 0), (3, 0)])
    >>> p_vel.tolist(), p_acc.tolist(), m.tolist()
    ([5.0, 0.0], [6.0, 0.0], [5.5, 0.0])
    """
    h = np.asarray(history, dtype=np.float64)
    depth = h.shape[-2]
    p_k = h[..., -1, :]
    p_km1 = h[..., -2, :] if depth >= 2 else p_k
    p_km2 = h[..., -3, :] if depth >= 3 else 2.0 * p_km1 - p_k  # zero acceleration
    p_vel = 2.0 * p_k - p_km1
    p_acc = 3.0 * p_k - 3.0 * p_km1 + p_km2
    return p_vel, p_acc, 0.5 * (p_vel + p_acc)


def vertex_angle(speed, v_max, beta_min, beta_max):
    """The fan's vertex angle in degrees, inversely proportional to speed.

    beta(V) = clamp(beta_min * v_max / V, beta_min, beta_max); beta(0) = beta_max.
    ``speed`` may be an array; the result then has its shape.

    Examples
    --------
    >>> vertex_angle(0.0, 12, 40, 360), vertex_angle(4.0, 12, 40, 360), vertex_angle(24.0, 12, 40, 360)
    (360.0, 120.0, 40.0)
    """
    v = np.asarray(speed, dtype=np.float64)
    with np.errstate(divide="ignore"):
        beta = np.where(v > 0.0, np.clip(beta_min * v_max / v, beta_min, beta_max), beta_max)
    return float(beta) if beta.ndim == 0 else beta


def search_radius(p_k, p_vel, p_acc, m, v_max, r_min):
    """``R = min(v_max, |M - P_k| + max(r_min, |P' - P''|))`` in pixels.

    Points may be (2,) or (A, 2); the result is a float or an (A,) array.

    Examples
    --------
    >>> search_radius((8, 0), (12, 0), (12, 0), (12, 0), v_max=12, r_min=3)
    7.0
    """
    p_k, p_vel, p_acc, m = (np.asarray(a, dtype=np.float64) for a in (p_k, p_vel, p_acc, m))
    reach = np.hypot(m[..., 0] - p_k[..., 0], m[..., 1] - p_k[..., 1])
    slack = np.maximum(r_min, np.hypot(p_vel[..., 0] - p_acc[..., 0], p_vel[..., 1] - p_acc[..., 1]))
    radius = np.minimum(v_max, reach + slack)
    return float(radius) if radius.ndim == 0 else radius


def fan_geometry(history, v_max, beta_min, beta_max, r_min):
    """The fan a point is searched in next: vertex, aim, vertex angle, radius.

    Parameters
    ----------
    history : array_like, shape (m, 2), m = 1..3
        The point's last positions (x, y), oldest first.
    v_max, beta_min, beta_max, r_min : float
        As in :class:`fantrack.Params`.

    Returns
    -------
    tuple
        ``(p_k, m, beta, radius)``, the arguments of :func:`fan_region`
        before ``shape``. With one position the speed is unknown, not zero,
        so the fan is the disc of radius ``v_max``.

    Examples
    --------
    >>> p_k, m, beta, radius = fan_geometry([(0, 0), (4, 0), (8, 0)], 12.0, 40.0, 360.0, 3.0)
    >>> p_k.tolist(), m.tolist(), beta, radius
    ([8.0, 0.0], [12.0, 0.0], 120.0, 7.0)
    """
    hist = np.asarray(history, dtype=np.float64)
    p_vel, p_acc, m = predict(hist)
    p_k = hist[-1]
    if len(hist) >= 2:
        speed = math.hypot(*(hist[-1] - hist[-2]))
        radius = search_radius(p_k, p_vel, p_acc, m, v_max, r_min)
    else:
        speed, radius = 0.0, float(v_max)
    return p_k, m, vertex_angle(speed, v_max, beta_min, beta_max), radius


def fan_region(p_k, m, beta, radius, shape, u, v):
    """Integer pixels of the fan-shaped search region.

    Parameters
    ----------
    p_k : array_like, shape (2,)
        The fan's vertex (x, y), the point's current position.
    m : array_like, shape (2,)
        The aim point; the fan's axis runs from ``p_k`` to ``m``. When
        ``m == p_k`` the region is the disc of ``radius``.
    beta : float
        Vertex angle in degrees; 360 gives the full disc.
    radius : float
        Fan radius in pixels.
    shape : tuple of int
        (H, W) of the frame.
    u, v : int
        Window half-width (x) and half-height (y): pixels whose window would
        leave the frame are excluded.

    Returns
    -------
    ndarray of intp, shape (K, 2)
        (x, y) of every pixel q with ``|q - p_k| <= radius`` and
        angle(q - p_k, m - p_k) <= beta / 2, in row-major order, after the
        pixel nearest ``p_k`` when the fan does not hold it; K may be 0 when
        every such pixel is too close to the border.

    Examples
    --------
    >>> fan_region((10, 10), (12, 10), 90.0, 2.0, (40, 40), 3, 3).tolist()
    [[11, 9], [10, 10], [11, 10], [12, 10], [11, 11]]
    """
    height, width = shape
    px, py = float(p_k[0]), float(p_k[1])
    r = max(float(radius), 0.0)
    ax, ay = float(m[0]) - px, float(m[1]) - py
    axis_len = math.sqrt(ax * ax + ay * ay)
    full = beta >= 360.0 or axis_len <= 1e-12
    if not full:
        ax, ay = ax / axis_len, ay / axis_len
    cos_half = math.cos(math.radians(beta) / 2.0)
    xs = np.arange(max(math.ceil(px - r), u), min(math.floor(px + r), width - 1 - u) + 1)
    ys = np.arange(max(math.ceil(py - r), v), min(math.floor(py + r), height - 1 - v) + 1)
    gx, gy = np.meshgrid(xs, ys)
    dx, dy = gx.ravel() - px, gy.ravel() - py
    dist2 = dx * dx + dy * dy
    inside = dist2 <= r * r + 1e-9
    if not full:
        # angle <= beta/2  <=>  cos(angle) >= cos(beta/2)
        inside &= dx * ax + dy * ay >= cos_half * np.sqrt(dist2) - 1e-9
    pts = np.stack([gx.ravel()[inside], gy.ravel()[inside]], axis=1).astype(np.intp)
    vx, vy = round(px), round(py)
    vertex_ok = u <= vx <= width - 1 - u and v <= vy <= height - 1 - v
    if vertex_ok and not np.any((pts[:, 0] == vx) & (pts[:, 1] == vy)):
        # The vertex has no direction; it always belongs to the region.
        pts = np.concatenate([np.array([(vx, vy)], dtype=np.intp), pts])
    return pts


def near_border(positions, shape, u, v):
    """Which (x, y) ``positions`` (A, 2) lie within 1 px of the border of where
    (2u+1) x (2v+1) windows fit in a frame of ``shape`` (H, W): where a
    clipped search pins a point that is leaving.

    Examples
    --------
    >>> near_border(np.array([(5.0, 20.0), (20.0, 20.0)]), (40, 40), 4, 4).tolist()
    [True, False]
    """
    height, width = shape
    x, y = positions[:, 0], positions[:, 1]
    return (x <= u + 1) | (x >= width - 2 - u) | (y <= v + 1) | (y >= height - 2 - v)


def leaving_frame(history, positions, shape, u, v):
    """Which matched points are leaving the image: their (x, y) ``positions``
    sit on the border of where windows fit while the prediction from their
    ``history`` (A, m, 2) lies beyond it. The search is clipped to where
    windows fit, so such a match only pins a look-alike to the edge.

    Returns
    -------
    ndarray of bool, shape (A,)

    Examples
    --------
    >>> hist = np.array([[(8.0, 20.0), (6.0, 20.0), (4.0, 20.0)]])      # moving left
    >>> leaving_frame(hist, np.array([(4.0, 20.0)]), (40, 40), 4, 4).tolist()
    [True]
    >>> leaving_frame(hist[:, ::-1], np.array([(8.0, 20.0)]), (40, 40), 4, 4).tolist()
    [False]
    """
    gone = np.zeros(len(positions), dtype=bool)
    edge = near_border(positions, shape, u, v)
    if edge.any():
        _, _, m = predict(history[edge])
        gone[edge] = ~window_inside(m, shape, u, v)
    return gone
