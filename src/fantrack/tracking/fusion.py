"""One path through two tracks of a point: where two runs (forwards and
backwards, or a re-track and the trajectory it would replace) disagree, the
frames to take from each, so that the evidence kept is the most, less what
the path's jumps cost."""
from __future__ import annotations

import numpy as np

from fantrack.method.smoothing import JOIN_PX

__all__ = ["fuse_paths"]


def fuse_paths(tracks, evidence, start, end, join_px=JOIN_PX):
    """The one path through two tracks that keeps the most evidence.

    Parameters
    ----------
    tracks : ndarray, shape (2, T, 2)
        Two candidate (x, y) positions per frame of a stretch (NaN where a
        track has none), in frame order.
    evidence : ndarray, shape (2, T)
        What each position is worth (0 for none).
    start, end : array_like, shape (2,)
        The placed (x, y) before the stretch's first frame and after its
        last (NaN: that end is free).
    join_px : float
        A change from one track to the other, and the join to ``start`` and
        ``end``, costs one unit of evidence for every ``join_px`` beyond
        ``join_px`` it jumps; where either position is missing it is free.

    Returns
    -------
    ndarray of int, shape (T,)
        Which track (0 or 1) the path takes in each frame; ties go to 0.

    Examples
    --------
    Track 0 is right until frame 2 and then leaves; track 1 is right from
    frame 2 on; they meet in frame 2:

    >>> a = np.array([[0, 0], [1, 0], [2, 0], [12, 0], [22, 0]], float)
    >>> b = np.array([[30, 0], [20, 0], [2, 0], [3, 0], [4, 0]], float)
    >>> fuse_paths(np.stack([a, b]), np.full((2, 5), 0.5), (-1, 0), (5, 0)).tolist()
    [0, 0, 1, 1, 1]
    """
    tracks = np.asarray(tracks, dtype=np.float64)
    evidence = np.nan_to_num(np.asarray(evidence, dtype=np.float64))
    n = tracks.shape[1]
    if n == 0:
        return np.zeros(0, dtype=int)
    swap = _jump_cost(tracks[0], tracks[1], join_px)
    score = evidence[:, 0] - _jump_cost(tracks[:, 0], np.asarray(start, float)[None], join_px)
    came = np.zeros((n, 2), dtype=np.int8)
    for t in range(1, n):
        stay, change = score, score[::-1] - swap[t]
        # (On a tie the path comes from track 0.)
        came[t] = (0 if stay[0] >= change[0] else 1, 1 if stay[1] > change[1] else 0)
        score = np.maximum(stay, change) + evidence[:, t]
    score = score - _jump_cost(tracks[:, -1], np.asarray(end, float)[None], join_px)
    path = np.empty(n, dtype=int)
    path[-1] = 0 if score[0] >= score[1] else 1
    for t in range(n - 1, 0, -1):
        path[t - 1] = came[t, path[t]]
    return path


def _jump_cost(a, b, join_px):
    """Cost of jumping between (x, y) rows ``a`` and ``b``: a unit per
    ``join_px`` beyond ``join_px``, 0 where either is missing."""
    d = np.hypot(*(np.asarray(a) - np.asarray(b)).T)
    return np.where(np.isfinite(d), np.maximum(d - join_px, 0.0) / join_px, 0.0)
