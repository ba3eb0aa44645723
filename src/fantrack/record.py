"""One frame's record of a tracking run: the columns of an N-set row, a
frame's N-sets and :class:`FrameRecord`, the per-point arrays every stage
reads and :class:`~fantrack.tracking.history.History` keeps."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fantrack.status import Status

__all__ = ["TX", "TY", "RX", "RY", "PHI", "SCORE", "FrameRecord", "NSets"]

#: Columns of an N-set row: tracking x, y; reported x, y; Phi; F.
TX, TY, RX, RY, PHI, SCORE = range(6)


class NSets:
    """A frame's N-sets, one per point, as a step kept them: point a's is
    ``rows[a, :n_keep[a]]``, or None where it kept none. Made into a list of
    those views when first read or written (most frames never are: their
    N-sets are dropped unread once smoothing cannot reach them).

    Parameters
    ----------
    rows : ndarray, shape (J, n_max, 6)
    n_keep : ndarray of int, shape (J,)
        Neither is changed afterwards (a step's own output arrays).

    Examples
    --------
    >>> rows = np.arange(24.0).reshape(2, 2, 6)
    >>> ns = NSets(rows, np.array([1, 0]))
    >>> len(ns), ns[0].tolist(), ns[1] is None
    (2, [[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]], True)
    >>> ns[0] = None; [n is None for n in ns]
    [True, True]
    """

    __slots__ = ("_rows", "_keep", "_made")

    def __init__(self, rows, n_keep):
        self._rows, self._keep, self._made = rows, n_keep, None

    def _list(self):
        if self._made is None:
            rows = self._rows
            self._made = [rows[a, :k] if k else None for a, k in enumerate(self._keep.tolist())]
        return self._made

    def __len__(self):
        return len(self._keep)

    def __getitem__(self, j):
        return self._list()[j]

    def __setitem__(self, j, nset):
        self._list()[j] = nset

    def __iter__(self):
        return iter(self._list())


#: FrameRecord.empty's blank arrays, by number of points (copied, never handed out).
_BLANKS = {}


class FrameRecord(NamedTuple):
    """One frame of J points, as :meth:`FrameRecord.empty` lays it out.

    Attributes
    ----------
    tracked, reported : ndarray, shape (J, 2)
        (x, y) tracking and reported positions, NaN where there is none.
    status : ndarray of int8, shape (J,)
    phi, score : ndarray, shape (J,)
    nsets : list or NSets of (ndarray of shape (n, 6) or None), length J
    chosen : ndarray of intp, shape (J,)
        The N-set row each point took, -1 where it has no N-set.
    reference_phi : ndarray, shape (J,)
        How much the matched window looks like the point's references
        (``StepOutcome.reference_phi``); NaN where not measured.

    Examples
    --------
    >>> rec = FrameRecord.empty(2)
    >>> rec.set_point(1, 3, (5.0, 6.0))
    >>> rec.status.tolist(), rec.reported[1].tolist(), bool(np.isnan(rec.phi[1]))
    ([0, 3], [5.0, 6.0], True)
    """

    tracked: np.ndarray
    reported: np.ndarray
    status: np.ndarray
    phi: np.ndarray
    score: np.ndarray
    nsets: list            # (or NSets, or History's shared tuple of Nones once dropped)
    chosen: np.ndarray
    reference_phi: np.ndarray

    @classmethod
    def empty(cls, n_points):
        """A frame with no position, Phi or N-set for any point (status to be set).

        Examples
        --------
        >>> FrameRecord.empty(2).tracked.shape
        (2, 2)
        """
        blank = _BLANKS.get(n_points)
        if blank is None:       # copies of one blank a size are cheaper than np.full's
            blank = _BLANKS[n_points] = (
                np.full((n_points, 2), np.nan), np.zeros(n_points, dtype=np.int8),
                np.full(n_points, np.nan), np.full(n_points, -1, dtype=np.intp))
        nan2, zeros, nan1, minus = blank
        return cls(nan2.copy(), nan2.copy(), zeros.copy(), nan1.copy(), nan1.copy(),
                   [None] * n_points, minus.copy(), nan1.copy())

    @classmethod
    def placed(cls, points):
        """Points placed by hand: both positions ``points`` (J, 2), status MANUAL.

        Examples
        --------
        >>> FrameRecord.placed([(1.0, 2.0)]).status.tolist()
        [0]
        """
        rec = cls.empty(len(points))
        rec.set_point(slice(None), Status.MANUAL, points)
        return rec

    def set_point(self, j, status, position=None):
        """Point j's entry without a match: a status and, where it has one, its
        (x, y) position (both tracking and reported)."""
        self.status[j] = status
        if position is not None:
            self.tracked[j] = position
            self.reported[j] = position

    def clear_point(self, j, status):
        """Point(s) j with ``status`` and nothing else: no position, Phi, F or N-set."""
        self.status[j] = status
        for values in (self.tracked, self.reported, self.phi, self.score, self.reference_phi):
            values[j] = np.nan
        self.chosen[j] = -1
        for k in np.arange(len(self.status))[j].ravel().tolist():
            self.nsets[k] = None

    def take_matches(self, points, tracked, reported, phi, score, chosen, nsets, reference_phi,
                     status=None):
        """Points matched in this frame, their fields given one array each.

        Parameters
        ----------
        points : ndarray of int, shape (K,), or slice
        tracked, reported : ndarray, shape (K, 2)
        phi, score : ndarray, shape (K,)
        chosen : ndarray of int, shape (K,)
            The N-set row each took.
        nsets : sequence of ndarray, length K
        reference_phi : float or ndarray, shape (K,)
            The matches' likeness to the references; NaN where it was not
            measured for them.
        status : Status, optional
            The points' new status; None keeps it.
        """
        if status is not None:
            self.status[points] = status
        self.tracked[points] = tracked
        self.reported[points] = reported
        self.phi[points] = phi
        self.score[points] = score
        self.chosen[points] = chosen
        self.reference_phi[points] = reference_phi
        if isinstance(points, slice):
            self.nsets[points] = nsets
        else:
            for j, nset in zip(np.asarray(points).tolist(), nsets):
                self.nsets[j] = nset

    def take_rows(self, points, rows, chosen, nsets, status=None, reference_phi=np.nan):
        """Points that took a member of their N-set: :meth:`take_matches` from
        the members ``rows`` (K, 6) themselves (N-set rows), ``chosen`` their
        indices in their N-sets."""
        self.take_matches(points, rows[:, TX:TY + 1], rows[:, RX:RY + 1], rows[:, PHI],
                          rows[:, SCORE], chosen, nsets, reference_phi, status)
