"""Points that belong together: one body, one animal.

A point whose match is doubtful, or that has none, is looked for where the
confident points of its group put it: the similarity transform (rotation,
uniform scale, shift) that carries them from where they were when the point
was last placed to where they are now, applied to the point's position then.
"""
from __future__ import annotations

import numpy as np

__all__ = ["similarity_transform", "predict_member", "check_groups"]


def similarity_transform(src, dst):
    """Least-squares similarity transform taking (K, 2) ``src`` onto ``dst``.

    Returns
    -------
    scale : float
    rotation : ndarray, shape (2, 2)
    shift : ndarray, shape (2,)
        So that ``dst ~ scale * src @ rotation.T + shift``.

    Examples
    --------
    >>> src = np.array([(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)])
    >>> dst = 2 * src @ np.array([[0.0, -1.0], [1.0, 0.0]]).T + (5.0, 3.0)   # x2, 90 deg
    >>> s, r, t = similarity_transform(src, dst)
    >>> round(s, 6), (r.round(6) + 0.0).tolist(), t.round(6).tolist()
    (2.0, [[0.0, -1.0], [1.0, 0.0]], [5.0, 3.0])
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    u, sv, vt = np.linalg.svd(b.T @ a / len(src))
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ d @ vt
    spread = float(np.sum(a * a) / len(src))
    scale = float(np.trace(np.diag(sv) @ d) / spread) if spread > 0 else 1.0
    return scale, rotation, mu_d - scale * rotation @ mu_s


def predict_member(then, now, point_then):
    """Where ``point_then`` goes when the points ``then`` (K, 2) moved to ``now``.

    Needs two points or more; with one, the shift alone.

    Examples
    --------
    >>> then = np.array([(0.0, 0.0), (10.0, 0.0)])
    >>> predict_member(then, then + (3.0, 4.0), (5.0, 5.0)).tolist()
    [8.0, 9.0]
    """
    then = np.asarray(then, dtype=np.float64)
    now = np.asarray(now, dtype=np.float64)
    if len(then) == 1:
        return np.asarray(point_then, dtype=np.float64) + (now[0] - then[0])
    scale, rotation, shift = similarity_transform(then, now)
    return scale * rotation @ np.asarray(point_then, dtype=np.float64) + shift


def check_groups(groups, names):
    """Member indices per point: for each of the J ``names``, the indices of the
    other points of its group (an empty array where it has none).

    Raises
    ------
    ValueError
        When a group names an unknown point.

    Examples
    --------
    >>> [m.tolist() for m in check_groups((("a", "b"),), ("a", "b", "c"))]
    [[1], [0], []]
    """
    index = {n: j for j, n in enumerate(names)}
    others = [np.empty(0, dtype=np.intp) for _ in names]
    for group in groups:
        unknown = [n for n in group if n not in index]
        if unknown:
            raise ValueError(f"groups name unknown point(s) {', '.join(map(repr, unknown))}; "
                             f"the points are {', '.join(names)}")
        members = np.array([index[n] for n in group], dtype=np.intp)
        for j in members:
            others[j] = members[members != j]
    return others
