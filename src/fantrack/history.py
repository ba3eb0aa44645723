"""Everything a tracking run has recorded, frame by frame, and its one writer.

Each frame holds, per point: the position tracking runs on, the position
reported, the status, Phi, F, the frame's N-set (candidate set) and which of
its rows was chosen. Correction and smoothing revise earlier frames, but only
through :meth:`History.take_row`; N-sets older than smoothing can reach are
dropped, so that memory grows by the result arrays alone.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .params import Params
from .result import Result
from .status import Status

__all__ = ["TX", "TY", "RX", "RY", "PHI", "SCORE", "FrameRecord", "History", "NSets"]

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


class History:
    """The frames of one tracking run, appended one at a time.

    The latest ``horizon`` frames are records that correction, smoothing and
    tracking back may revise; older ones are settled (``fantrack.settled``):
    kept compactly, or streamed to ``store`` on disk.

    Parameters
    ----------
    n_points : int
    keep_nsets : int
        How many of the latest frames keep their N-sets (older ones are
        dropped; nothing reaches back further).
    horizon : int, optional
        How many of the latest frames stay revisable; at least ``keep_nsets``
        (the default).
    store : str or path-like, optional
        A folder to stream settled frames to; None keeps them in memory.

    Examples
    --------
    >>> h = History(1, keep_nsets=4)
    >>> h.append(FrameRecord.placed([(3.0, 4.0)]))
    >>> len(h), h.recent([0]).tolist()
    (1, [[[3.0, 4.0]]])
    """

    def __init__(self, n_points, keep_nsets, horizon=None, store=None):
        from .settled import SettledFrames
        self.n_points = n_points
        self._keep = keep_nsets
        self._horizon = max(keep_nsets, 3, horizon or 0)
        self._frames: list[FrameRecord] = []        # the revisable ones, oldest first
        self._settled = SettledFrames(n_points, store)
        # What frames past smoothing's reach hold instead of N-sets: shared, so
        # that they cost nothing until they settle.
        self._pruned = ((None,) * n_points, np.full(n_points, -1, dtype=np.intp))
        self._pruned[1].flags.writeable = False

    def __len__(self):
        return len(self._settled) + len(self._frames)

    def append(self, record: FrameRecord):
        """Add the next frame; the oldest revisable one settles when the
        horizon is full."""
        self._frames.append(record)
        old = len(self._frames) - 1 - self._keep
        if old >= 0:
            nsets, chosen = self._pruned
            f = self._frames[old]
            # (FrameRecord's fields in order: quicker than _replace)
            self._frames[old] = FrameRecord(f[0], f[1], f[2], f[3], f[4], nsets, chosen, f[7])
        if len(self._frames) > self._horizon:
            self._settled.append(self._frames.pop(0))

    def _revisable(self, t):
        k = t - len(self._settled) if t >= 0 else len(self._frames) + t
        if not 0 <= k < len(self._frames):
            raise IndexError(f"frame {t} is settled: no revision reaches it")
        return self._frames[k]

    def frame(self, t) -> FrameRecord:
        """Frame t (read it; revise it only through :meth:`take_row` and
        :meth:`revise`). A settled frame comes back as a copy."""
        if 0 <= t < len(self._settled):
            return self._settled.frame(t)
        return self._revisable(t)

    def last(self) -> FrameRecord:
        """The latest frame (read it; revise it only through :meth:`take_row`)."""
        return self._frames[-1]

    def recent(self, points, depth=3):
        """The last ``depth`` tracking positions of ``points``: (A, m, 2), oldest first."""
        frames = self._frames[-depth:]
        stacked = np.empty((self.n_points, len(frames), 2))
        for k, f in enumerate(frames):          # (cheaper than np.stack's checks)
            stacked[:, k] = f.tracked
        return stacked if len(points) == self.n_points else stacked[points]

    def last_tracked(self, depth=3):
        """The tracking positions (J, 2) of the last ``depth`` frames (fewer
        at the start), oldest first: the arrays themselves, to be read only."""
        return [f.tracked for f in self._frames[-depth:]]

    def close(self, remove=False):
        """Close a store on disk (``remove``: delete it)."""
        self._settled.close(remove)

    def take_row(self, t, j, row, status=None):
        """Point j in frame t takes row ``row`` of that frame's N-set (and ``status``)."""
        rec = self._revisable(t)
        nset = rec.nsets[j]
        rec.take_rows([j], nset[row][None], [row], [nset], status)

    def revise(self, t, j, status, position, phi, score, reference_phi):
        """Point j in frame t moves to ``position`` (x, y), found otherwise than
        through its N-set (which no longer applies and is dropped)."""
        rec = self._revisable(t)
        rec.set_point(j, status, position)
        rec.phi[j], rec.score[j], rec.reference_phi[j] = phi, score, reference_phi
        if not isinstance(rec.nsets, tuple):       # (dropped ones are a shared tuple)
            rec.nsets[j] = None
            rec.chosen[j] = -1

    def span(self, j, start, stop):
        """Point j over frames start..stop-1, as smoothing reads it.

        Returns
        -------
        tracked : ndarray, shape (n, 2)
        placed : ndarray of bool, shape (n,)
            Frames where it was placed by hand.
        nsets : list of ndarray, each (n_k, 6)
            Each frame's N-set, empty where there is none.
        """
        frames = [self._revisable(t) for t in range(start, stop)]
        tracked = np.array([f.tracked[j] for f in frames])
        placed = np.array([f.status[j] == Status.MANUAL for f in frames])
        nsets = [np.empty((0, 6)) if f.nsets[j] is None else f.nsets[j] for f in frames]
        return tracked, placed, nsets

    def result(self, names, params: Params) -> Result:
        """The reported positions, statuses, Phi and F of every frame as a :class:`Result`."""
        settled = self._settled.arrays()
        whole = {name: np.concatenate([settled[name], np.array(
                     [getattr(f, name) for f in self._frames], dtype=settled[name].dtype
                 ).reshape((len(self._frames),) + settled[name].shape[1:])])
                 for name in settled}
        return Result(points=whole["reported"], status=whole["status"], phi=whole["phi"],
                      score=whole["score"], names=tuple(names), params=params,
                      reference_phi=whole["reference_phi"])
