"""Frames no revision can reach any more, kept compactly or streamed to disk.

Correction, smoothing and tracking back from a placed point revise only the
latest frames (``fantrack.tracking.history`` keeps those as records); everything older
is settled: five small arrays per frame, appended here. In memory they take
about 50 bytes per point and frame; given a folder, they go to disk as they
come, so that memory stays flat however long the recording.
"""
from __future__ import annotations

import bisect
import os
import shutil

import numpy as np

from fantrack.record import FrameRecord

__all__ = ["SettledFrames", "FIELDS"]

#: What a settled frame keeps, per point: name, dtype, trailing shape.
FIELDS = (("reported", np.float64, (2,)), ("status", np.int8, ()), ("phi", np.float64, ()),
          ("score", np.float64, ()), ("reference_phi", np.float64, ()))
#: Frames in the first in-memory chunk; each next one is twice as long, up to CHUNK.
FIRST_CHUNK = 64
#: Frames per in-memory chunk, at most.
CHUNK = 4096


class SettledFrames:
    """Settled frames of J points, appended in order.

    Parameters
    ----------
    n_points : int
    folder : str or path-like, optional
        Stream them to files in this folder (created; removed by
        :meth:`close` with ``remove=True``); None keeps them in memory.

    Examples
    --------
    >>> from fantrack.record import FrameRecord
    >>> s = SettledFrames(2)
    >>> s.append(FrameRecord.placed([(1.0, 2.0), (3.0, 4.0)]))
    >>> len(s), s.frame(0).reported.tolist(), s.arrays()["status"].shape
    (1, [[1.0, 2.0], [3.0, 4.0]], (1, 2))
    """

    def __init__(self, n_points, folder=None):
        self.n_points = n_points
        self.folder = None if folder is None else os.fspath(folder)
        self._count = 0
        self._shapes = {name: (n_points,) + tail for name, _, tail in FIELDS}
        self._dtypes = {name: np.dtype(dtype) for name, dtype, _ in FIELDS}
        if self.folder is None:
            self._chunks, self._starts, self._filled = [], [], 0
        else:
            os.makedirs(self.folder, exist_ok=True)
            self._files = {name: open(self._path(name), "w+b", buffering=1 << 16)
                           for name, _, _ in FIELDS}

    def __len__(self):
        return self._count

    def _path(self, name):
        return os.path.join(self.folder, f"{name}.bin")

    def append(self, record):
        """Settle the next frame (a ``fantrack.tracking.history.FrameRecord``)."""
        if self.folder is None:
            if not self._chunks or self._filled == len(self._chunks[-1]["status"]):
                size = min(FIRST_CHUNK << len(self._chunks), CHUNK)
                self._chunks.append({name: np.empty((size,) + self._shapes[name], dtype)
                                     for name, dtype, _ in FIELDS})
                self._starts.append(self._count)
                self._filled = 0
            # (FIELDS written out: this runs every frame.)
            chunk, k = self._chunks[-1], self._filled
            chunk["reported"][k] = record.reported
            chunk["status"][k] = record.status
            chunk["phi"][k] = record.phi
            chunk["score"][k] = record.score
            chunk["reference_phi"][k] = record.reference_phi
            self._filled = k + 1
        else:
            for name, _, _ in FIELDS:
                self._files[name].write(np.ascontiguousarray(
                    getattr(record, name), dtype=self._dtypes[name]).tobytes())
        self._count += 1

    def frame(self, t):
        """Settled frame t as a read-only FrameRecord (its tracking positions
        are not kept: they are its reported ones)."""
        if not 0 <= t < self._count:
            raise IndexError(f"frame {t} is not settled (0..{self._count - 1})")
        values = {}
        for name, dtype, _ in FIELDS:
            if self.folder is None:
                c = bisect.bisect_right(self._starts, t) - 1
                values[name] = self._chunks[c][name][t - self._starts[c]].copy()
            else:
                fh = self._files[name]
                fh.flush()
                size = int(np.prod(self._shapes[name])) * self._dtypes[name].itemsize
                raw = os.pread(fh.fileno(), size, t * size)
                values[name] = np.frombuffer(raw, self._dtypes[name]).reshape(
                    self._shapes[name]).copy()
        n = self.n_points
        return FrameRecord(values["reported"].copy(), values["reported"], values["status"],
                           values["phi"], values["score"], [None] * n,
                           np.full(n, -1, dtype=np.intp), values["reference_phi"])

    def arrays(self):
        """Every settled frame's fields as (T, J, ...) arrays: in memory, a copy;
        on disk, read-only memory maps of the files."""
        out = {}
        for name, dtype, _ in FIELDS:
            shape = (self._count,) + self._shapes[name]
            if self.folder is None:
                parts = [c[name] for c in self._chunks[:-1]]
                if self._chunks:
                    parts.append(self._chunks[-1][name][:self._filled])
                out[name] = np.concatenate(parts) if parts else np.empty(shape, dtype)
            elif self._count == 0:
                out[name] = np.empty(shape, dtype)
            else:
                self._files[name].flush()
                out[name] = np.memmap(self._path(name), dtype=dtype, mode="r", shape=shape)
        return out

    def close(self, remove=False):
        """Close the files (a disk store); ``remove`` deletes the folder too."""
        if self.folder is None:
            return
        for fh in self._files.values():
            fh.close()
        if remove:
            shutil.rmtree(self.folder, ignore_errors=True)
