"""Sub-pixel refinement by a quadratic fit to Phi (beyond the paper)."""
from __future__ import annotations

import numpy as np

__all__ = ["parabola_offset"]


def parabola_offset(f_minus, f_0, f_plus):
    """Offset of the vertex of the parabola through (-1, f_minus), (0, f_0), (1, f_plus).

    Applied per axis to Phi at a pixel and its two neighbours. Where the
    three values do not form a peak (curvature >= 0), where a neighbour is NaN
    (unknown), the offset is 0. The result is clipped to [-0.5, 0.5], the
    pixel's own extent.

    Parameters
    ----------
    f_minus, f_0, f_plus : array_like, shape (K,)

    Returns
    -------
    ndarray, shape (K,)

    Examples
    --------
    >>> (parabola_offset([0.5, 0.8], [1.0, 1.0], [0.5, 0.4]) + 0.0).round(6).tolist()   # towards the higher side
    [0.0, -0.25]
    """
    fm = np.asarray(f_minus, dtype=np.float64)
    f0 = np.asarray(f_0, dtype=np.float64)
    fp = np.asarray(f_plus, dtype=np.float64)
    curvature = fm - 2.0 * f0 + fp
    # NaN neighbours make the curvature NaN, which fails the peak test too.
    peak = curvature < 0.0
    offset = np.zeros(np.broadcast(fm, f0, fp).shape)
    np.divide(0.5 * (fm - fp), curvature, out=offset, where=peak)
    return np.clip(offset, -0.5, 0.5)
