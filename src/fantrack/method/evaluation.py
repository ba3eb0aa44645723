"""The evaluation function F: direction, speed and grey level."""
from __future__ import annotations

import numpy as np

__all__ = ["evaluate", "motion_similarity"]

# Displacements shorter than this count as "no motion" (the zero cases of F).
ZERO_MOTION = 1e-9


def motion_similarity(p_km1, p_k, q, w1, w2, v0):
    """Direction and speed agreement of the step P_k -> q with P_{k-1} -> P_k.

    Returns, per q, the motion part of F (the terms without Phi) and the weight
    that the Phi term gets in each case, so that ``F = motion + phi_weight*Phi``
    once multiplied out with W3.

    Parameters
    ----------
    p_km1, p_k : array_like, shape (2,) or (A, 2)
        Previous and current positions (x, y), of one point or of A points.
    q : ndarray, shape (K, 2) or (A, K, 2)
        Candidate positions (x, y).
    w1, w2 : float
        Direction and speed weights.
    v0 : float
        Speed scale V0 of the zero-motion cases.

    Returns
    -------
    motion : ndarray, shape (K,) or (A, K)
    extra_phi_weight : ndarray, shape (K,) or (A, K)
        Weight added to W3 on Phi: W1 when d2 = 0 < d1; W1 + W2 when both are 0.

    Examples
    --------
    >>> motion, extra = motion_similarity((0, 0), (4, 0), [(8, 0), (4, 0)], 0.25, 0.25, 12.0)
    >>> motion.round(4).tolist(), extra.tolist()
    ([0.5, 0.1667], [0.0, 0.25])
    """
    p_km1 = np.asarray(p_km1, dtype=np.float64)
    p_k = np.asarray(p_k, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if p_k.ndim == 1:
        q = q.reshape(-1, 2)
    step_prev = (p_k - p_km1)[..., None, :]        # (..., 1, 2)
    step = q - p_k[..., None, :]                  # (..., K, 2)
    d1 = np.hypot(step_prev[..., 0], step_prev[..., 1])
    d2 = np.hypot(step[..., 0], step[..., 1])
    was_moving = d1 > ZERO_MOTION
    moving = d2 > ZERO_MOTION
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.sum(step * step_prev, axis=-1) / (d1 * d2)
        speed = 2.0 * np.sqrt(d1 * d2) / (d1 + d2)
    # The four cases: moving on, stopping, starting, staying at rest.
    motion = np.where(was_moving,
                      np.where(moving, w1 * cos + w2 * speed, w2 * (1.0 - d1 / v0)),
                      np.where(moving, (w1 + w2) * (1.0 - d2 / v0), 0.0))
    extra = np.where(moving, 0.0, np.where(was_moving, w1, w1 + w2))
    return motion, extra


def evaluate(p_km1, p_k, q, phi, w1, w2, w3, v0):
    """F for each candidate q (all four cases).

    ``d1 = |P_k - P_{k-1}|``, ``d2 = |q - P_k|``, ``cos = (P_k - P_{k-1}).(q - P_k)/(d1 d2)``:

    - d1 > 0, d2 > 0: F = W1 cos + W2 * 2 sqrt(d1 d2)/(d1 + d2) + W3 Phi
    - d1 = 0, d2 > 0: F = (W1 + W2)(1 - d2/V0) + W3 Phi
    - d1 > 0, d2 = 0: F = W2 (1 - d1/V0) + (W1 + W3) Phi
    - d1 = 0, d2 = 0: F = (W1 + W2 + W3) Phi

    Parameters
    ----------
    p_km1, p_k : array_like, shape (2,) or (A, 2)
        P_{k-1} and P_k as (x, y), of one point or of A points.
    q : array_like, shape (K, 2) or (A, K, 2)
        Candidates (x, y).
    phi : array_like, shape (K,) or (A, K)
        Their NCC.

    Returns
    -------
    ndarray, shape (K,) or (A, K)

    Examples
    --------
    >>> evaluate((0, 0), (4, 0), [(8, 0), (4, 4)], [0.9, 0.9], 0.25, 0.25, 0.5, 12.0).round(4).tolist()
    [0.95, 0.7]
    """
    motion, extra = motion_similarity(p_km1, p_k, q, w1, w2, v0)
    return motion + (w3 + extra) * np.asarray(phi, dtype=np.float64)
