"""Candidate selection: threshold T and the adaptive count N."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["adaptive_count", "select_candidates"]


def adaptive_count(phi_max, theta=0.99, n_max=5):
    """N = 1 + floor(theta / phi_max**4), capped at ``n_max``.

    High similarity needs few candidates, low similarity more:
    phi_max = 1 gives 1, phi_max = 0.7 gives 5 (theta = 0.99).

    Examples
    --------
    >>> adaptive_count(1.0), adaptive_count(0.7), adaptive_count(0.9)
    (1, 5, 2)
    """
    if phi_max <= 0.0:
        return int(n_max)
    return int(min(n_max, 1 + math.floor(theta / phi_max ** 4)))


def select_candidates(region, phi, threshold=0.7, theta=0.99, n_max=5):
    """The frame's N-set: the N pixels of highest Phi among those above T.

    Parameters
    ----------
    region : ndarray, shape (K, 2)
        (x, y) of the search region's pixels.
    phi : ndarray, shape (K,)
        NCC at each pixel.

    Returns
    -------
    points : ndarray, shape (N, 2)
        The candidates (x, y), highest Phi first; N = 0 when no pixel has
        Phi > T.
    values : ndarray, shape (N,)
        Their Phi.

    Examples
    --------
    >>> region = np.array([(0, 0), (1, 0), (2, 0), (3, 0)])
    >>> points, values = select_candidates(region, np.array([0.2, 0.95, 0.8, 0.9]), threshold=0.7)
    >>> points.tolist(), values.tolist()
    ([[1, 0], [3, 0]], [0.95, 0.9])
    """
    above = np.flatnonzero(phi > threshold)
    if above.size == 0:
        return region[:0], phi[:0]
    n = adaptive_count(float(phi[above].max()), theta, n_max)
    # Stable order: ties keep the region's order, so results are reproducible.
    order = above[np.argsort(-phi[above], kind="stable")[:n]]
    return region[order], phi[order]
