"""The outcome of a tracking run: arrays per frame and point, and CSV export."""
from __future__ import annotations

import csv
import json
import os
import zipfile
from dataclasses import dataclass

import numpy as np

from fantrack._atomic import atomic_open
from fantrack._validation import InputError
from fantrack.method.confidence import checked_confidence, confidence
from fantrack.params import Params
from fantrack.status import Status

__all__ = ["Result", "CSV_COLUMNS"]

CSV_COLUMNS = ("frame", "point", "x", "y", "status", "phi", "score", "confidence")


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
    reference_phi : ndarray of float64, shape (T, J)
        NCC of the matched window against the point's reference windows (cut
        where it was placed, and rotated copies); NaN where not measured.
        Optional: None gives all NaN.
    confidence : ndarray of float64, shape (T, J)
        The tracker's estimate (``fantrack.method.confidence``) that the point lies
        within 4 px of the truth: 1 where placed by hand, 0 without a
        position. Optional: None computes it from the other fields. A run
        checked by round trips has :attr:`checked_confidence` too.
    disagreement : ndarray of float64, shape (T, J)
        Where a point was tracked both ways between two placements
        (keyframes), how far apart the forward and the backward run put it
        (px; inf where only one of them has a position); NaN where it was
        tracked one way only. Optional: None gives all NaN.
    round_trip : ndarray of float64, shape (T, J)
        At the frames a round trip was started from
        (:func:`~fantrack.tracking.round_trip.check_round_trip`): the largest
        distance (px) between the run and the point tracked back from there
        over the frames before (inf where the backward run lost it); NaN at
        the other frames. Optional: None gives all NaN.

    Examples
    --------
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=8, seed=1)
    >>> r = track(seq.frames, seq.points[:3], names=seq.names)
    >>> r.n_frames, r.trajectory("knee").shape, r.counts()["manual"]
    (8, (8, 2), 21)
    """

    points: np.ndarray
    status: np.ndarray
    phi: np.ndarray
    score: np.ndarray
    names: tuple
    params: Params
    reference_phi: np.ndarray = None
    confidence: np.ndarray = None
    disagreement: np.ndarray = None
    round_trip: np.ndarray = None

    def __post_init__(self):
        if self.reference_phi is None:
            object.__setattr__(self, "reference_phi", np.full(self.status.shape, np.nan))
        for name in ("disagreement", "round_trip"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(self.status.shape, np.nan))
        if self.confidence is None:
            object.__setattr__(self, "confidence",
                               confidence(self.status, self.phi, self.reference_phi))

    @property
    def checked_confidence(self) -> np.ndarray:
        """(T, J) float64: the confidence with the round trips weighed in where
        the run was checked (``fantrack.method.confidence.checked_confidence``;
        the confidence itself where it was not). What the files written from
        a run give as its confidence."""
        return checked_confidence(self.status, self.confidence, self.round_trip)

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
        """Write the long format ``frame,point,x,y,status,phi,score,confidence``.

        One row per frame and point, frame-major, never a frame skipped;
        empty fields where a value is NaN; the confidence is
        :attr:`checked_confidence`. The file is written to a temporary
        name and renamed into place, so an interrupted write never leaves a
        partial file behind.
        """
        with atomic_open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_COLUMNS)
            conf = self.checked_confidence
            for t in range(self.n_frames):
                for j, name in enumerate(self.names):
                    x, y = self.points[t, j]
                    writer.writerow((t, name, csv_number(x), csv_number(y),
                                     Status(int(self.status[t, j])).label,
                                     csv_number(self.phi[t, j]), csv_number(self.score[t, j]),
                                     csv_number(conf[t, j])))

    def save(self, path, **metadata):
        """Write every array and the parameters to an ``.npz`` file (atomically).

        Keyword ``metadata`` (JSON-serialisable: fps, scale, input, ...) is
        stored with them and comes back from :meth:`load` as ``.metadata``.
        """
        with atomic_open(path, "wb") as fh:
            np.savez_compressed(
                fh, points=self.points, status=self.status, phi=self.phi, score=self.score,
                reference_phi=self.reference_phi, confidence=self.confidence,
                disagreement=self.disagreement, round_trip=self.round_trip,
                names=np.array(self.names, dtype=str),
                params=np.array(json.dumps(self.params.to_dict())),
                metadata=np.array(json.dumps(metadata)))

    @classmethod
    def load(cls, path):
        """Read a file written by :meth:`save`; returns ``(result, metadata dict)``."""
        try:
            with np.load(os.fspath(path), allow_pickle=False) as data:
                # Files written before confidence existed get it computed afresh.
                extra = {k: data[k] for k in ("reference_phi", "confidence", "disagreement",
                                              "round_trip") if k in data.files}
                result = cls(points=data["points"], status=data["status"], phi=data["phi"],
                             score=data["score"], names=tuple(str(n) for n in data["names"]),
                             params=Params(**json.loads(str(data["params"]))), **extra)
                metadata = json.loads(str(data["metadata"]))
        except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            # (a file cut short, or damaged, is one of these too)
            raise InputError(f"{os.fspath(path)} is not a fantrack result file, or is damaged: "
                             f"{type(exc).__name__}: {exc}") from None
        return result, metadata


def csv_number(value) -> str:
    """A float for CSV: its repr, or an empty field for NaN/inf."""
    return "" if not np.isfinite(value) else repr(float(value))
