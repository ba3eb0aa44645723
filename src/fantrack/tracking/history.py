"""Everything a tracking run has recorded, frame by frame, and its one writer.

Each frame holds, per point: the position tracking runs on, the position
reported, the status, Phi, F, the frame's N-set (candidate set) and which of
its rows was chosen. Correction and smoothing revise earlier frames, but only
through :meth:`History.take_row`; N-sets older than smoothing can reach are
dropped, so that memory grows by the result arrays alone.
"""
from __future__ import annotations

import numpy as np

from fantrack.params import Params
from fantrack.result import Result
from fantrack.status import Status
from fantrack.record import FrameRecord
from fantrack.tracking.settled import SettledFrames

__all__ = ["History"]


class History:
    """The frames of one tracking run, appended one at a time.

    The latest ``horizon`` frames are records that correction, smoothing and
    tracking back may revise; older ones are settled (``fantrack.tracking.settled``):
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
    >>> from fantrack.record import FrameRecord
    >>> h = History(1, keep_nsets=4)
    >>> h.append(FrameRecord.placed([(3.0, 4.0)]))
    >>> len(h), h.recent([0]).tolist()
    (1, [[[3.0, 4.0]]])
    """

    def __init__(self, n_points, keep_nsets, horizon=None, store=None):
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
