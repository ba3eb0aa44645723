"""A sequence of frames read lazily, and what a video's decoding met.

:class:`FrameSource` is what :func:`fantrack.io.sources.open_frames` returns
for every kind of input; its frames are read ahead in a second thread
(:func:`read_ahead`) so that decoding overlaps with tracking.
"""
from __future__ import annotations

import itertools
import queue
import threading
import warnings
from dataclasses import dataclass, field

from fantrack._validation import as_gray_frame

__all__ = ["FrameSource", "Damage", "READ_AHEAD", "SUSPECT_CONFIDENCE"]

#: The most confidence a point in a suspect frame (Damage.suspect) keeps:
#: below review's doubt threshold, so that each is flagged.
SUSPECT_CONFIDENCE = 0.25


@dataclass
class Damage:
    """What a video's decoding met: filled in while it is read.

    Attributes
    ----------
    expected : int or None
        Frames the file's header announces.
    decoded : int
        Frames decoded so far.
    missing : list of int
        Indices of frames that could not be decoded (None in their place).
    ended_at : int or None
        Where decoding stopped before ``expected`` (the file is cut short or
        damaged from there), else None.
    corrupt : list of int
        Frames the decoder gave back marked corrupt, and frames that differ
        from both neighbours as no motion does (``fantrack.io.glitches``):
        gaps (None in their place), as the missing ones.
    suspect : list of int
        Frames decoded after a packet that could not be decoded or a corrupt
        frame, before the next key frame: tracked, their points' confidence
        lowered (``SUSPECT_CONFIDENCE``).

    Examples
    --------
    >>> d = Damage(expected=60)
    >>> d.decoded, d.missing, d.ended_at
    (0, [], None)
    """

    expected: int | None = None
    decoded: int = 0
    missing: list = field(default_factory=list)
    ended_at: int | None = None
    corrupt: list = field(default_factory=list)
    suspect: list = field(default_factory=list)

    def messages(self, what, max_frames=None):
        """One sentence per kind of damage, naming the frames (none when intact)."""
        out = []
        if self.corrupt:
            out.append(f"{what}: {len(self.corrupt)} frame(s) decoded damaged "
                       f"({_shown(self.corrupt)}); they are gaps")
        if self.suspect:
            out.append(f"{what}: {len(self.suspect)} frame(s) decoded from damaged ones "
                       f"({_shown(self.suspect)}); their points' confidence is lowered so "
                       f"that review shows them")
        if self.missing:
            out.append(f"{what}: {len(self.missing)} frame(s) could not be decoded "
                       f"({_shown(self.missing)}); "
                       f"they are gaps at their own indices, later frames keep theirs")
        if self.ended_at is not None and (max_frames is None or self.ended_at < max_frames):
            short = self.expected - self.ended_at
            out.append(f"{what}: decoding stopped at frame {self.ended_at} of the "
                       f"{self.expected} the file announces: it is cut short there, or damaged "
                       f"where the container itself lost count, and then frames after the "
                       f"damage may sit up to {short} frame(s) early")
        return out

    def as_dict(self):
        """For result.json."""
        return {"frames_expected": self.expected, "frames_decoded": self.decoded,
                "frames_missing": list(self.missing), "decoding_ended_at": self.ended_at,
                "frames_corrupt": list(self.corrupt), "frames_suspect": list(self.suspect)}


def _shown(frames):
    return ", ".join(map(str, frames[:10])) + (" ..." if len(frames) > 10 else "")


@dataclass
class FrameSource:
    """A sequence of frames that can be iterated, possibly more than once.

    Attributes
    ----------
    description : str
        What was opened, for messages and metadata.
    n_frames : int or None
        Number of frames when known beforehand (a video's count is OpenCV's
        estimate and may be off by a few).
    fps : float or None
        Frame rate stored in a video file, else None.
    max_frames : int or None
        Stop after this many frames.
    damage : Damage or None
        For a video, what its last reading met (frames missing, an early end).
    camera : dict or None
        For a camera file (``fantrack.io.camera``), the numbers of its header:
        record rate, resolution, bit depth, trigger frame.
    frame_times : ndarray or None
        Each frame's time in seconds since the first's, where the file keeps
        them (a CINE file's time block).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from fantrack.io.sources import open_frames
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, np.zeros((4, 20, 30), np.uint8))
    >>> source = open_frames(path)
    >>> source.n_frames, [f.shape for f in source.grey_frames()][:2]
    (4, [(20, 30), (20, 30)])
    """

    description: str
    n_frames: int | None
    fps: float | None
    _open: object
    max_frames: int | None = None
    damage: Damage | None = None
    camera: dict | None = None
    frame_times: object = None

    def __iter__(self):
        """The frames as stored (grey or BGR colour), read ahead in a second thread;
        None where a video's frame could not be decoded."""
        return read_ahead(self._read(grey=False))

    def grey_frames(self):
        """The frames converted to grey, the conversion done by the reading thread too
        (a video's luma plane as decoded); None where a frame could not be decoded.
        Damage met on the way is warned about when the frames run out."""
        return self._told(read_ahead(self._read(grey=True)))

    def _told(self, frames):
        yield from frames
        if self.damage is not None:
            for message in self.damage.messages(self.description, self.max_frames):
                warnings.warn(message, stacklevel=2)

    def _read(self, grey):
        frames = self._open(grey)
        try:
            for i, frame in enumerate(itertools.islice(frames, self.max_frames)):
                yield None if frame is None else (
                    as_gray_frame(frame, f"frame {i}") if grey else frame)
        finally:
            frames.close()      # a video's container is closed now, not when collected

    @property
    def expected_frames(self):
        """Frames this source will yield, as far as known (for progress display)."""
        if self.n_frames is None:
            return self.max_frames
        return self.n_frames if self.max_frames is None else min(self.n_frames, self.max_frames)


#: Frames decoded ahead of the tracker (a few MB at most for 1080p colour).
READ_AHEAD = 8
_DONE = object()


def read_ahead(frames, depth=READ_AHEAD):
    """Iterate ``frames`` with its reading done in a second thread.

    Decoding (OpenCV releases the GIL while it reads) then overlaps with
    tracking instead of adding to it. At most ``depth`` frames wait in
    between; an error while reading is raised here, at the frame it stopped
    at; leaving the loop early stops the reader.
    """
    ready = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def offer(item):
        while not stop.is_set():
            try:
                ready.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work():
        try:
            for frame in frames:
                if not offer(frame):
                    return
        except BaseException as exc:        # handed over, raised by the consumer
            offer(exc)
            return
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()         # runs the source's own clean-up (a generator's finally)
        offer(_DONE)

    reader = threading.Thread(target=work, name="fantrack-read-ahead", daemon=True)
    reader.start()
    try:
        while True:
            item = ready.get()
            if item is _DONE:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        reader.join()
