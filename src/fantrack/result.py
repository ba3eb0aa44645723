"""The outcome of a tracking run: arrays per frame and point, and CSV export."""
from __future__ import annotations

import csv
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from .params import Params
from .status import Status

__all__ = ["Result", "CSV_COLUMNS"]

CSV_COLUMNS = ("frame", "point", "x", "y", "status", "phi", "score")


@dataclass(frozen=True)
class Result:
    """Tracked positions of J named points over T frames.

    Attributes
    ----------
    points : ndarray of float64, shape (T, J, 2)
        (x, y) in pixels; NaN where a point has no position (lost, out of frame).
    status : ndarray of int8, shape (T, J)
        :class:`Status` values; compare with e.g. ``result.status == Status.TRACKED``.
    phi : ndarray of float64, shape (T, J)
        NCC of the chosen point against the previous frame's window; NaN where
        no match was made (initial and predicted frames, no position).
    score : ndarray of float64, shape (T, J)
        Evaluation value F of the chosen point; NaN where none was computed.
    names : tuple of str, length J
    params : Params
    """

    points: np.ndarray
    status: np.ndarray
    phi: np.ndarray
    score: np.ndarray
    names: tuple
    params: Params

    @property
    def n_frames(self) -> int:
        return self.points.shape[0]

    def counts(self) -> dict:
        """Number of point-frames with each status, keyed by status label."""
        return {s.label: int(np.count_nonzero(self.status == s)) for s in Status}

    def trajectory(self, name):
        """The (T, 2) trajectory of the point called ``name``."""
        try:
            j = self.names.index(name)
        except ValueError:
            raise KeyError(f"no point named {name!r}; points are {', '.join(self.names)}") from None
        return self.points[:, j]

    def to_csv(self, path):
        """Write the long format ``frame,point,x,y,status,phi,score``.

        One row per frame and point, frame-major, never a frame skipped;
        empty fields where a value is NaN. The file is written to a temporary
        name and renamed into place, so an interrupted write never leaves a
        partial file behind.
        """
        path = os.fspath(path)
        directory = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(prefix=".fantrack-", suffix=".csv", dir=directory)
        try:
            with os.fdopen(fd, "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(CSV_COLUMNS)
                for t in range(self.n_frames):
                    for j, name in enumerate(self.names):
                        x, y = self.points[t, j]
                        writer.writerow((t, name, _num(x), _num(y),
                                         Status(int(self.status[t, j])).label,
                                         _num(self.phi[t, j]), _num(self.score[t, j])))
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise


def _num(value) -> str:
    return "" if not np.isfinite(value) else repr(float(value))
