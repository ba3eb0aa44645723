"""How much a position looks like a point where a person placed it: the best
NCC of its window against the point's placed windows, as re-tracks and
keyframes score the positions they choose between."""
from __future__ import annotations

import numpy as np

from fantrack.matching._numpy_kernel import is_flat
from fantrack.method.similarity import cut_template, window_inside

__all__ = ["unit_window", "likeness", "placed_references", "LIKENESS_REFERENCES"]

#: A position is scored against at most this many of the point's placements,
#: the nearest in time to the frames being scored.
LIKENESS_REFERENCES = 8


def unit_window(frame, xy, u, v):
    """The (2v+1, 2u+1) window of ``frame`` at (x, y) ``xy``, less its mean and
    scaled to unit length, as a row; None where there is no frame or
    position, the window leaves the frame or it is flat.

    Examples
    --------
    >>> f = np.arange(100.0).reshape(10, 10)
    >>> row = unit_window(f, (5, 5), 1, 1)
    >>> row.shape, round(float(row @ row), 6)
    ((9,), 1.0)
    >>> unit_window(f, (0, 5), 1, 1) is None, unit_window(np.ones((10, 10)), (5, 5), 1, 1) is None
    (True, True)
    """
    if frame is None or not np.all(np.isfinite(xy)) or not window_inside(
            np.asarray(xy, dtype=np.float64)[None], frame.shape, u, v)[0]:
        return None
    window = cut_template(frame, xy, u, v)
    if is_flat(window):
        return None
    row = (window - window.mean()).ravel()
    return row / np.linalg.norm(row)


def likeness(references, frame, xy, u, v):
    """The best NCC of the window at ``xy`` against ``references`` (K, n) unit
    rows (:func:`unit_window`); 0 where there are none or the window has
    none (:func:`unit_window` is None).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> f = rng.random((20, 20))
    >>> refs = np.array([unit_window(f, (8, 9), 2, 2)])
    >>> round(likeness(refs, f, (8, 9), 2, 2), 6), likeness(refs, f, (0, 0), 2, 2)
    (1.0, 0.0)
    """
    if len(references) == 0:
        return 0.0
    row = unit_window(frame, xy, u, v)
    return 0.0 if row is None else float(np.clip(np.max(references @ row), -1.0, 1.0))


def placed_references(placed, near, window_at, u, v, count=LIKENESS_REFERENCES):
    """The unit rows (:func:`unit_window`) of a point's windows where a person
    placed it, at the ``count`` frames of ``placed`` nearest to frame
    ``near`` (None: at all of them); ``window_at(t)`` gives (frame, (x, y)) for frame t (the
    frame None where it cannot be read). Flat or unreadable ones are left out.

    Returns
    -------
    ndarray, shape (K, (2v+1) * (2u+1))

    Examples
    --------
    >>> f = np.random.default_rng(1).random((30, 30))
    >>> refs = placed_references([0, 40, 9], 10, lambda t: (f, (10 + t % 7, 12)), 2, 2)
    >>> refs.shape
    (3, 25)
    >>> placed_references([5], 0, lambda t: (None, (3, 3)), 2, 2).shape
    (0, 25)
    """
    nearest = sorted(placed, key=lambda t: abs(t - near))[:count]
    rows = [unit_window(*window_at(t), u, v) for t in nearest]
    return np.array([r for r in rows if r is not None]).reshape(-1, (2 * u + 1) * (2 * v + 1))
