"""What each point carries from one frame to the next, as (J, ...) arrays.

Kept as arrays so that a frame's kernel call reads every point's windows
without gathering them. The N-set and the chosen row live in the history,
which they are part of.
"""
from __future__ import annotations

import numpy as np

from fantrack.method.references import ROTATIONS, context_shape, turn_matrix

__all__ = ["PointStates", "EARLIER_ANCHORS", "placed_states"]

#: How many windows of its earlier placements a point keeps besides its
#: anchor (the oldest go first): ``PointStates.earlier``.
EARLIER_ANCHORS = 8


class PointStates:
    """Templates, anchors and counters of J points.

    Parameters
    ----------
    windows : ndarray, shape (J, 2v+1, 2u+1)
        Each point's window where it was placed; the first template and anchor.
    offsets : ndarray, shape (J, 2)
        Each placed point less its window's centre (x, y).
    references : ndarray, shape (J, K, 2v+1, 2u+1)
        Each point's reference windows where it was placed
        (``fantrack.method.references.reference_bank``).
    contexts : ndarray, shape (J, K, 4v+1, 4u+1)
        The wider neighbourhoods alike (``fantrack.method.references.context_bank``),
        which a wide search matches at its coarse level; placeholders where
        ``make_context`` makes them.
    make_context : callable, optional
        ``make_context(j) -> (K, 4v+1, 4u+1)``: point j's contexts, made when
        :meth:`context` first asks for them (most points are never searched
        for that widely; a start with hundreds of points stays quick).

    Attributes
    ----------
    templates : ndarray, shape (J, 2v+1, 2u+1)
        The window each point is matched with in the next frame.
    anchors : ndarray, shape (J, 2v+1, 2u+1)
        The window cut where a person last placed the point, which pulls it
        back when frame-to-frame matching drifts off it.
    anchor_offsets : ndarray, shape (J, 2)
        That placed point less the anchor's centre (x, y): non-zero when the
        anchor was cut on the nearest whole pixel.
    earlier : tuple or None
        The windows where a person placed each point before its anchor was cut
        (at the start, or by an earlier answer), each with its offset, up to
        EARLIER_ANCHORS a point, newest last: ``(anchors, offsets, counts)``
        of shapes (J, EARLIER_ANCHORS, 2v+1, 2u+1), (J, EARLIER_ANCHORS, 2)
        and (J,), point j's in its first ``counts[j]`` slots; None while no
        point was placed twice. A body's limb looks different at each phase
        of its movement, and its window's best match slides off the joint as
        it bends: each placed window is exact at its own phase, so the anchor
        pull takes the best match of them all (``Matcher.step``).
    references : ndarray, shape (J, K, 2v+1, 2u+1)
        The windows a match is compared against to judge it.
    contexts : ndarray, shape (J, K, 4v+1, 4u+1)
    active : ndarray of bool, shape (J,), read-only
        False once a point is lost or out of frame (:meth:`went`): it is not
        searched again until :meth:`recovered`.
    n_predicted : ndarray of int, shape (J,)
        Predicted frames in a row.
    history_from : ndarray of int, shape (J,)
        The frame each point's motion history starts at: motion before a
        re-acquisition is not the point's.
    doubted : ndarray of bool, shape (J,)
        The point's latest match was doubtful (a person is asked once per
        stretch of doubt).
    placed_at : ndarray of int, shape (J,)
        The frame each point was last placed in (by hand, or at the start).
    answered_at, ask_gap, ask_streak : ndarray of int, shape (J,)
        The frame a person last placed each point in (far in the past when
        never), how many frames after it they may be asked again, and how
        many answers in a row the point failed again soon after.
    last_seen : ndarray, shape (J, 2)
        Where each lost point was last seen (x, y): where it is looked for.
    likeness_sum, likeness_count : ndarray, shape (J,)
        The sum and number of each point's likenesses to its references
        (``reference_phi``) in the frames just after it was placed: its level
        when surely right (``fantrack.tracking.likeness.fell_from_likeness``).
    searched_at, search_gap : ndarray of int, shape (J,)
        The frame a doubtful point was last searched for (re-acquisition), and
        the frames until the next search.

    Examples
    --------
    >>> s = PointStates(np.zeros((2, 3, 3)), np.zeros((2, 2)), np.zeros((2, 1, 3, 3)),
    ...                 np.zeros((2, 1, 5, 5)))
    >>> s.active.tolist(), s.templates is s.anchors
    ([True, True], False)
    """

    def __init__(self, windows, offsets, references, contexts, make_context=None):
        self.templates = np.array(windows, dtype=np.float64)
        self.anchors = self.templates.copy()
        self.anchor_offsets = np.array(offsets, dtype=np.float64)
        self._placed_offsets = self.anchor_offsets.copy()
        self.earlier = None
        self.references = np.array(references, dtype=np.float64)
        self.contexts = np.array(contexts, dtype=np.float64)
        n = len(self.templates)
        self._make_context = make_context
        self._unmade = np.full(n, make_context is not None)
        self._active = np.ones(n, dtype=bool)
        self.active = self._active.view()
        self.active.flags.writeable = False
        # The latest frame a searched point's history restarts at, until a
        # point goes or comes back (None: to be found again).
        self._restart = None
        self._full_depth = np.full(n, 3, dtype=np.intp)
        self._full_depth.flags.writeable = False
        self.n_predicted = np.zeros(n, dtype=np.intp)
        self.history_from = np.zeros(n, dtype=np.intp)
        self.doubted = np.zeros(n, dtype=bool)
        self.searched_at = np.zeros(n, dtype=np.intp)
        self.search_gap = np.ones(n, dtype=np.intp)
        self.placed_at = np.zeros(n, dtype=np.intp)
        # When a person last placed each point, the frames until they may be
        # asked about it again, and the answers in a row it failed again soon
        # after (``fantrack.tracking.recovery``).
        self.answered_at = np.full(n, -(2 ** 40), dtype=np.int64)
        self.ask_gap = np.ones(n, dtype=np.int64)
        self.ask_streak = np.zeros(n, dtype=np.int64)
        #: How far (degrees) each point's anchor and references are turned
        #: from the window where it was placed (``turned``).
        self.turn = np.zeros(n)
        self.last_seen = np.full((n, 2), np.nan)
        self.likeness_sum = np.zeros(n)
        self.likeness_count = np.zeros(n, dtype=np.intp)

    def active_points(self):
        """Indices of the points still searched, ascending."""
        return np.flatnonzero(self.active)

    def context(self, j):
        """Point j's contexts (K, 4v+1, 4u+1), made now if they were left to
        ``make_context``."""
        if self._unmade[j]:
            self.contexts[j] = self._make_context(j)
            self._unmade[j] = False
        return self.contexts[j]

    def went(self, j):
        """Point(s) j are lost or out of frame: no longer searched."""
        self._active[j] = False
        self._restart = None

    def all_active(self):
        """Whether every point is searched."""
        self._refresh()
        return self._all_active

    def _refresh(self):
        if self._restart is None:
            self._all_active = bool(self.active.all())
            self._restart = int(self.history_from[self.active].max()) if self.active.any() else 0

    def depths(self, frame_index):
        """How many positions of motion history each point has in frame
        ``frame_index``: 1 to 3 (it restarts at a re-acquisition).

        Returns
        -------
        ndarray of intp, shape (J,), read-only
            Meaningful for the points searched (:attr:`active`).
        """
        self._refresh()
        if frame_index - self._restart >= 3:      # the common case: everyone's history is full
            return self._full_depth
        return np.clip(frame_index - self.history_from, 1, 3)

    def matched(self, points, fresh, blend):
        """Points matched this frame: their templates move towards ``fresh``
        (A, 2v+1, 2u+1) by ``blend`` (1 replaces them). ``points`` may be
        ``slice(None)``, every point: ``fresh``, the step's own new array, is
        then taken as it is."""
        if blend >= 1.0 and isinstance(points, slice) and points == slice(None) \
                and fresh.flags.c_contiguous and fresh.shape == self.templates.shape \
                and fresh.dtype == np.float64:
            self.templates = fresh
        else:
            self.templates[points] = fresh if blend >= 1.0 else (
                (1.0 - blend) * self.templates[points] + blend * fresh)
        self.n_predicted[points] = 0

    def placed(self, j, window, offset, references, contexts, frame_index):
        """Point j placed by a person in frame ``frame_index``: its template and
        anchor become ``window``, its references and contexts the ones given."""
        self.placed_at[j] = frame_index
        self._keep_earlier(j)
        self.templates[j] = window
        self.anchors[j] = window
        self.anchor_offsets[j] = offset
        self._placed_offsets[j] = offset
        self.references[j] = references
        self.contexts[j] = contexts
        self._unmade[j] = False
        self.n_predicted[j] = 0
        self.doubted[j] = False
        self.turn[j] = 0.0
        self.likeness_sum[j] = 0.0
        self.likeness_count[j] = 0

    def earlier_of(self, j):
        """:attr:`earlier` of point j alone (shapes with A = 1), or None."""
        return None if self.earlier is None else tuple(e[j:j + 1] for e in self.earlier)

    def _keep_earlier(self, j):
        """Point j's anchor and offset join its earlier windows (the oldest
        dropped beyond EARLIER_ANCHORS)."""
        self.remember(j, self.anchors[j], self.anchor_offsets[j])

    def remember(self, j, window, offset):
        """A window (2v+1, 2u+1) where a person placed point j elsewhere in
        the sequence, with its offset (2,), joins its earlier windows as the
        newest (the oldest dropped beyond EARLIER_ANCHORS): it pulls the
        point's matches as they do, and its anchor stays as it is."""
        if self.earlier is None:
            n, wv, wu = self.anchors.shape
            self.earlier = (np.zeros((n, EARLIER_ANCHORS, wv, wu)),
                            np.zeros((n, EARLIER_ANCHORS, 2)), np.zeros(n, dtype=np.intp))
        anchors, offsets, counts = self.earlier
        k = counts[j]
        if k == EARLIER_ANCHORS:
            anchors[j, :-1], offsets[j, :-1] = anchors[j, 1:].copy(), offsets[j, 1:].copy()
            k -= 1
        anchors[j, k], offsets[j, k] = window, offset
        counts[j] = k + 1

    def turned(self, j, turn, references):
        """Point j's body turned by ``turn`` degrees since it was placed: its
        anchor and references become the placed ones turned alike
        (``references``, the anchor first), the anchor's offset from the
        point turned too."""
        self.turn[j] = turn
        self.anchors[j] = references[0]
        self.references[j] = references
        self.anchor_offsets[j] = turn_matrix(turn) @ self._placed_offsets[j]

    def recovered(self, j, window, frame_index):
        """Point j found again in frame ``frame_index``: matched next with
        ``window``, its motion history starting there."""
        self._active[j] = True
        self._restart = None
        self.templates[j] = window
        self.n_predicted[j] = 0
        self.history_from[j] = frame_index


def placed_states(params, matcher, start, points, fits, placed_at):
    """Point states from the (J, 2) ``points`` placed (x, y) in the matched
    start frame ``start`` (H, W), in frame ``placed_at``; those that do not
    ``fit`` get empty windows and are not searched. Their contexts are made
    from (a copy of) the start frame when a wide search first needs them.

    Examples
    --------
    >>> from fantrack import Params
    >>> from fantrack.matching.engines import make_matcher
    >>> frame = np.random.default_rng(0).random((40, 40))
    >>> states = placed_states(Params(u=2, v=2), make_matcher(Params(u=2, v=2)), frame,
    ...                        np.array([[20.0, 20.0], [1.0, 1.0]]), np.array([True, False]), 0)
    >>> states.active.tolist(), states.templates.shape
    ([True, False], (2, 5, 5))
    """
    side = (2 * params.v + 1, 2 * params.u + 1)
    k = 1 + len(ROTATIONS)
    contexts = np.zeros((len(points), 1) + context_shape(params.u, params.v))
    empty = (np.zeros(side), np.zeros(2), np.zeros((k,) + side), None)
    windows, offsets, references, _ = zip(*(
        matcher.placed_windows(start, point, contexts=False) if ok else empty
        for point, ok in zip(points, fits)))
    # A copy: the caller may reuse the start frame's array.
    start, centres = start.copy(), np.asarray(points) - np.asarray(offsets)

    def make_context(j):
        return matcher.context_of(start, centres[j]) if fits[j] else contexts[j]
    states = PointStates(windows, offsets, references, contexts, make_context)
    states.went(~fits)
    states.placed_at[:] = placed_at
    states.last_seen[:] = np.where(fits[:, None], points, np.nan)   # the start's misfits: NaN
    return states
