"""Points that belong together: one body, one animal.

A point whose match is doubtful, or that has none, is looked for where the
confident points of its group put it: the similarity transform (rotation,
uniform scale, shift) that carries them from where they were when the point
was last placed to where they are now, applied to the point's position then.
"""
from __future__ import annotations

import numpy as np

from .confidence import confidence

__all__ = ["similarity_transform", "predict_member", "check_groups", "Groups",
           "GROUP_CONFIDENT", "GROUP_TOLERANCE"]

#: Group members at least this confident place a doubtful or lost point.
GROUP_CONFIDENT = 0.8
#: A matched point further than this (px) from where its group puts it is doubtful.
GROUP_TOLERANCE = 12.0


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


class Groups:
    """The groups of one tracking run and what they say about their members.

    Parameters
    ----------
    groups : tuple of tuple of str
        ``Params.groups``.
    names : tuple of str
    points : fantrack.pointstate.PointStates
        For the frame each point was last placed in.
    history : fantrack.history.History
        For the positions in that frame.

    Examples
    --------
    >>> from fantrack.history import FrameRecord, History
    >>> from fantrack.pointstate import PointStates
    >>> h = History(3, keep_nsets=1)
    >>> h.append(FrameRecord.placed([(0.0, 0.0), (10.0, 0.0), (5.0, 5.0)]))
    >>> pts = PointStates(np.zeros((3, 1, 1)), np.zeros((3, 2)), np.zeros((3, 1, 1, 1)))
    >>> g = Groups((("a", "b", "c"),), ("a", "b", "c"), pts, h)
    >>> now = FrameRecord.placed([(3.0, 4.0), (13.0, 4.0), (np.nan, np.nan)])
    >>> g.prediction(2, now).tolist()       # a and b moved by (3, 4); so must c
    [8.0, 9.0]
    """

    def __init__(self, groups, names, points, history):
        self._others = check_groups(groups, names)
        self._points = points
        self._history = history
        #: Whether any point has a group.
        self.any = any(len(m) for m in self._others)

    def prediction(self, j, record):
        """Where point j's group puts it in the frame of ``record`` (None
        without a group, or with fewer than two confident members that had a
        position where j was last placed)."""
        members = self._others[j]
        if len(members) == 0:
            return None
        then = self._history.frame(self._points.placed_at[j]).reported
        sure = confidence(record.status[members], record.phi[members],
                          record.reference_phi[members]) >= GROUP_CONFIDENT
        # Members not yet stepped this frame have no position in the record.
        sure &= np.isfinite(record.reported[members]).all(axis=1)
        sure &= np.isfinite(then[members]).all(axis=1) & np.isfinite(then[j]).all()
        if np.count_nonzero(sure) < 2:
            return None
        helpers = members[sure]
        return predict_member(then[helpers], record.reported[helpers], then[j])

    def off(self, points, record):
        """Which of the matched ``points`` lie further than GROUP_TOLERANCE px
        from where their group puts them: doubtful however well they match."""
        off = np.zeros(len(points), dtype=bool)
        for k, j in enumerate(np.asarray(points).tolist()):
            predicted = self.prediction(j, record)
            if predicted is not None:
                off[k] = np.hypot(*(record.reported[j] - predicted)) > GROUP_TOLERANCE
        return off
