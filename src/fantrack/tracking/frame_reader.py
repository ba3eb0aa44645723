"""Frames read by index and in runs either way, for the work that reads a
sequence more than once: the backward run between keyframes, and the round
trip's backward runs."""
from __future__ import annotations

from fantrack._validation import InputTypeError

__all__ = ["FrameReader"]


class FrameReader:
    """Frames by index and in runs either way.

    Parameters
    ----------
    frames : ndarray, sequence or FrameStore
        A (T, H, W[, 3]) array, a sequence of frames, or a
        :class:`~fantrack.io.framestore.FrameStore` (anything with ``frame``,
        ``frames`` and ``n_frames``).
    purpose : str
        What the frames are read for, in the error for other input.

    Examples
    --------
    >>> import numpy as np
    >>> reader = FrameReader(np.arange(12).reshape(3, 2, 2), "the example")
    >>> len(reader), [int(f[0, 0]) for f in reader.run(2, -1, -1)]
    (3, [8, 4, 0])
    >>> FrameReader(iter([]), "the example")
    Traceback (most recent call last):
    ...
    fantrack.InputTypeError: frames must be an array, a sequence of frames or a FrameStore for the example (they are read more than once), got list_iterator
    """

    def __init__(self, frames, purpose):
        self._store = frames if all(hasattr(frames, a) for a in ("frame", "frames", "n_frames")) \
            else None
        if self._store is None and not (hasattr(frames, "__len__") and
                                        hasattr(frames, "__getitem__")):
            raise InputTypeError(f"frames must be an array, a sequence of frames or a FrameStore "
                                 f"for {purpose} (they are read more than once), got "
                                 f"{type(frames).__name__}")
        self._frames = frames

    def __len__(self):
        return self._store.n_frames if self._store is not None else len(self._frames)

    def at(self, t):
        """Frame ``t``, grey or as given (None where it cannot be decoded)."""
        return self._store.frame(t) if self._store is not None else self._frames[t]

    def run(self, start, stop, step=1):
        """Frames ``start, start + step, ...`` before ``stop``, in that order."""
        if self._store is not None:
            return self._store.frames(start, stop, step)
        return (self._frames[t] for t in range(start, stop, step))
