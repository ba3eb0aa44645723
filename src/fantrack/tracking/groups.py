"""Points that belong together: one body, one animal, one limb.

A point whose match is doubtful, or that has none, is looked for where its
group puts it: where the group's body (``fantrack.tracking.bodies``, matched as a whole)
has carried it since the point was last placed, or, where the body's pose is
unsure or bodies are off, where the confident points of its group put it: the
similarity transform (rotation, uniform scale, shift) that carries them from
where they were when the point was last placed to where they are now, applied
to the point's position then.
Without such a group, a point linked to confident partners (joints joined by
a segment) is looked for at the segment's length from each, in the direction
its own estimate lies.
"""
from __future__ import annotations

import numpy as np

from fantrack.method.confidence import confidence
from fantrack._validation import InputError

__all__ = ["similarity_transform", "predict_member", "on_segment", "check_groups", "check_links",
           "group_members", "for_members",
           "Groups",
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


def on_segment(partner, length, estimate, fallback):
    """The point at ``length`` px from ``partner`` (x, y) nearest to ``estimate``:
    the estimate moved along the line from the partner until the segment has
    its length; ``fallback`` gives the direction where the estimate is the
    partner itself.

    Examples
    --------
    >>> on_segment((0.0, 0.0), 10.0, (3.0, 4.0), (1.0, 0.0)).tolist()
    [6.0, 8.0]
    >>> on_segment((0.0, 0.0), 10.0, (0.0, 0.0), (0.0, -1.0)).tolist()
    [0.0, -10.0]
    """
    partner = np.asarray(partner, dtype=np.float64)
    direction = np.asarray(estimate, dtype=np.float64) - partner
    norm = float(np.hypot(*direction))
    if not norm > 1e-9:
        direction = np.asarray(fallback, dtype=np.float64)
        norm = float(np.hypot(*direction)) or 1.0
    return partner + length * direction / norm


def _index(names, given, what):
    index = {n: j for j, n in enumerate(names)}
    unknown = [n for n in given if n not in index]
    if unknown:
        raise InputError(f"{what} name unknown point(s) {', '.join(map(repr, unknown))}; "
                         f"the points are {', '.join(names)}")
    return index


def check_links(links, names):
    """Partner indices per point: for each of the J ``names``, the indices of
    the points linked to it (an empty array where it has none).

    Raises
    ------
    ValueError
        When a link names an unknown point.

    Examples
    --------
    >>> [m.tolist() for m in check_links((("hip", "knee"), ("knee", "ankle")),
    ...                                  ("hip", "knee", "ankle"))]
    [[1], [0, 2], [1]]
    """
    index = _index(names, [n for pair in links for n in pair], "links")
    partners = [[] for _ in names]
    for a, b in links:
        partners[index[a]].append(index[b])
        partners[index[b]].append(index[a])
    return [np.array(sorted(p), dtype=np.intp) for p in partners]


def group_members(groups, names):
    """Each group's point indices (into ``names``), the groups and their
    members in the order given.

    Raises
    ------
    ValueError
        When a group names an unknown point.

    Examples
    --------
    >>> [m.tolist() for m in group_members((("c", "a"),), ("a", "b", "c"))]
    [[2, 0]]
    """
    index = _index(names, [n for group in groups for n in group], "groups")
    return [np.array([index[n] for n in group], dtype=np.intp) for group in groups]


def for_members(params, names):
    """``params`` with its groups and links cut to the points ``names`` (a
    group left with fewer than two of them is dropped): for a run that
    tracks some of the points only.

    Examples
    --------
    >>> import fantrack
    >>> p = fantrack.Params(groups=(("a", "b", "c"), ("d", "e")), links=(("a", "d"),))
    >>> cut = for_members(p, ["a", "b", "d"])
    >>> cut.groups, cut.links
    ((('a', 'b'),), (('a', 'd'),))
    """
    kept = set(names)
    groups = tuple(g for g in (tuple(n for n in group if n in kept) for group in params.groups)
                   if len(g) >= 2)
    links = tuple(link for link in params.links if set(link) <= kept)
    return params.replace(groups=groups, links=links)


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
    others = [np.empty(0, dtype=np.intp) for _ in names]
    for members in group_members(groups, names):
        for j in members:
            others[j] = members[members != j]
    return others


class Groups:
    """The groups and links of one tracking run and what they say about their members.

    Parameters
    ----------
    groups : tuple of tuple of str
        ``Params.groups``.
    names : tuple of str
    points : fantrack.tracking.pointstate.PointStates
        For the frame each point was last placed in.
    history : fantrack.tracking.history.History
        For the positions in that frame.
    links : tuple of tuple of str
        ``Params.links``.
    bodies : fantrack.tracking.bodies.Bodies, optional
        The groups' bodies, followed into the frame of the record asked about.

    Examples
    --------
    >>> from fantrack.tracking.history import History
    >>> from fantrack.record import FrameRecord
    >>> from fantrack.tracking.pointstate import PointStates
    >>> h = History(3, keep_nsets=1)
    >>> h.append(FrameRecord.placed([(0.0, 0.0), (10.0, 0.0), (5.0, 5.0)]))
    >>> pts = PointStates(np.zeros((3, 1, 1)), np.zeros((3, 2)), np.zeros((3, 1, 1, 1)),
    ...                   np.zeros((3, 1, 1, 1)))
    >>> g = Groups((("a", "b", "c"),), ("a", "b", "c"), pts, h)
    >>> now = FrameRecord.placed([(3.0, 4.0), (13.0, 4.0), (np.nan, np.nan)])
    >>> g.prediction(2, now).tolist()       # a and b moved by (3, 4); so must c
    [8.0, 9.0]
    >>> g = Groups((), ("a", "b", "c"), pts, h, links=(("a", "c"),))
    >>> g.prediction(2, now).round(3).tolist()  # 7.07 px from a, where c's shift puts it
    [8.0, 9.0]
    """

    def __init__(self, groups, names, points, history, links=(), bodies=None):
        self._others = check_groups(groups, names)
        self._partners = check_links(links, names)
        self._points = points
        self._history = history
        self._bodies = bodies
        #: (J,) bool: which points have a group or a link.
        self.joined = np.array([len(m) > 0 or len(k) > 0
                                for m, k in zip(self._others, self._partners)], dtype=bool)
        #: Whether any point has a group or a link.
        self.any = bool(self.joined.any())

    def _sure(self, members, record, then):
        """Which ``members`` are confident in ``record`` and had a position
        in ``then``."""
        sure = confidence(record.status[members], record.phi[members],
                          record.reference_phi[members]) >= GROUP_CONFIDENT
        # Members not yet stepped this frame have no position in the record.
        sure &= np.isfinite(record.reported[members]).all(axis=1)
        return sure & np.isfinite(then[members]).all(axis=1)

    def prediction(self, j, record):
        """Where point j's group puts it in the frame of ``record``: by its body
        (``bodies``) where that is sure, else by the group's confident members,
        or else its links (None without either, or without confident members
        and partners that had a position where j was last placed)."""
        members = self._others[j]
        if len(members) == 0 and len(self._partners[j]) == 0:
            return None                 # (before reading the frame it was placed in)
        if self._bodies is not None:
            by_body = self._bodies.prediction(j)
            if by_body is not None:
                return by_body
        then = self._history.frame(self._points.placed_at[j]).reported
        if not np.isfinite(then[j]).all():
            return None
        if len(members):
            sure = self._sure(members, record, then)
            if np.count_nonzero(sure) >= 2:
                helpers = members[sure]
                return predict_member(then[helpers], record.reported[helpers], then[j])
        partners = self._partners[j]
        if len(partners) == 0:
            return None
        partners = partners[self._sure(partners, record, then)]
        if len(partners) == 0:
            return None
        here = record.reported[j]
        found = []
        for k in partners.tolist():
            now_k, segment = record.reported[k], then[j] - then[k]
            # Where the point is thought to be: its own match, else carried with the partner.
            estimate = here if np.isfinite(here).all() else now_k + segment
            found.append(on_segment(now_k, float(np.hypot(*segment)), estimate, segment))
        return np.mean(found, axis=0)

    def off(self, points, record):
        """Which of the matched ``points`` lie further than GROUP_TOLERANCE px
        from where their group puts them: doubtful however well they match."""
        off = np.zeros(len(points), dtype=bool)
        for k, j in enumerate(np.asarray(points).tolist()):
            predicted = self.prediction(j, record)
            if predicted is not None:
                off[k] = np.hypot(*(record.reported[j] - predicted)) > GROUP_TOLERANCE
        return off
