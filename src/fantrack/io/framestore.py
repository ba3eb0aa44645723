"""Random access to the frames of an input: any frame by its index, at once.

:func:`fantrack.io.sources.open_frames` streams an input from its start, which is
what tracking needs. Reviewing a run needs the opposite: frame 8,312 now, then
8,313, then 120, without reading the video up to there or holding it in
memory. A :class:`FrameStore` gives that for the same inputs (video files,
image folders or globs, ``.npy`` arrays), with the same frame numbering: a
video's frame index comes from its timestamp (or, in an intra-coded AVI, from
the file's own index), exactly as when it was tracked, so frame k here is the
frame k of the run's ``points.csv``.
"""
from __future__ import annotations

import collections
import threading

import av
import cv2
import numpy as np

from fantrack._validation import InputError, InputTypeError, as_gray_frame
from fantrack.io.camera import camera_frames
from fantrack.io.sources import input_kind
from fantrack.io.video import avi_index, indexed_frames, pixels, timestamp_indexer

__all__ = ["FrameStore", "open_store"]

#: Decoded frames kept for the frames asked for again (about 1.5 MB each at 1024x1024).
CACHE_FRAMES = 32

#: A frame up to this many past the last one decoded is decoded to, not sought.
DECODE_AHEAD = 48

#: Frames read backwards are decoded forwards in blocks of this many.
BACKWARD_BLOCK = 32


class FrameStore:
    """The frames of one input, by index.

    Parameters are given by :func:`open_store`.

    Attributes
    ----------
    description : str
    n_frames : int
        Number of frames (a video's from its stream, counted when the file
        does not say).
    shape : tuple of int
        (H, W) of every frame.
    fps : float or None
        The video's frame rate, else None.

    Notes
    -----
    :meth:`frame` may be called from several threads (one decoder, behind a
    lock); :meth:`frames` opens a decoder of its own for each call.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, np.arange(4 * 20 * 30, dtype=np.uint16).reshape(4, 20, 30))
    >>> store = open_store(path)
    >>> store.n_frames, store.shape, int(store.frame(3)[0, 0])
    (4, (20, 30), 1800)
    >>> [int(f[0, 0]) for f in store.frames(3, -1, step=-1)]
    [1800, 1200, 600, 0]
    """

    def __init__(self, description, n_frames, shape, fps, backend):
        self.description = description
        self.n_frames = n_frames
        self.shape = shape
        self.fps = fps
        self._backend = backend
        self._lock = threading.Lock()

    def frame(self, index, grey=True):
        """Frame ``index`` as an array: grey (H, W) or as stored (grey or BGR
        colour, 8 or 16 bits); None where a video's frame cannot be decoded.

        Raises
        ------
        InputError
            When ``index`` is not a frame of this input.
        """
        index = self._check_index(index, "index")
        with self._lock:
            frame = self._backend.frame(index, grey)
        return None if frame is None else self._as_asked(frame, grey, index)

    def frames(self, start, stop, step=1, grey=True):
        """Frames ``start, start + step, ...`` up to ``stop`` (exclusive), as
        :meth:`frame` gives them; ``step`` is 1 or -1. Read with a decoder
        of their own, forwards through a video even when ``step`` is -1."""
        start = self._check_index(start, "start")
        if step not in (1, -1):
            raise InputError(f"step={step!r}: 1 (forwards) or -1 (backwards)")
        if not isinstance(stop, (int, np.integer)) or isinstance(stop, bool):
            raise InputTypeError(f"stop must be an integer, got {type(stop).__name__}")
        stop = int(min(max(stop, -1), self.n_frames))
        if step == 1:
            blocks = [(start, stop)] if stop > start else []
        else:
            blocks = [(max(b - BACKWARD_BLOCK, stop + 1), b) for b in
                      range(start + 1, stop + 1, -BACKWARD_BLOCK)]
        for a, b in blocks:
            reader = self._backend.read(a, b, grey)
            if step == 1:
                chunk = reader
            else:
                chunk = list(reader)[::-1]
            for offset, frame in enumerate(chunk):
                index = a + offset if step == 1 else b - 1 - offset
                yield None if frame is None else self._as_asked(frame, grey, index)

    def head(self, n):
        """The first ``n`` frames (all when there are fewer) as a FrameStore
        reading the same input; closing either closes both.

        Examples
        --------
        >>> store = FrameStore("array", 5, (2, 2), None, _Array(np.zeros((5, 2, 2), np.uint8)))
        >>> store.head(3).n_frames, store.head(9).n_frames
        (3, 5)
        """
        head = FrameStore(self.description, min(int(n), self.n_frames), self.shape, self.fps,
                          self._backend)
        head._lock = self._lock
        return head

    def close(self):
        """Release the input (a video's decoder)."""
        with self._lock:
            self._backend.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _check_index(self, index, name):
        if not isinstance(index, (int, np.integer)) or isinstance(index, bool):
            raise InputTypeError(f"{name} must be an integer frame index, got "
                                 f"{type(index).__name__}")
        if not 0 <= index < self.n_frames:
            raise InputError(f"{name}={index}: frames are 0 to {self.n_frames - 1}")
        return int(index)

    def _as_asked(self, frame, grey, index):
        if frame.shape[:2] != self.shape:
            raise InputError(f"frame {index} of {self.description} is {frame.shape[1]}x"
                             f"{frame.shape[0]}, frame 0 {self.shape[1]}x{self.shape[0]}")
        return as_gray_frame(frame, f"frame {index}") if grey else frame


def open_store(path) -> FrameStore:
    """Open a video file, an image folder, a glob of images or a ``.npy`` array
    for reading frames by index.

    Raises
    ------
    InputError
        When nothing readable is there, with what was tried.

    Examples
    --------
    >>> import os, tempfile
    >>> folder = tempfile.mkdtemp()
    >>> for t in range(3):
    ...     _ = cv2.imwrite(os.path.join(folder, f"img{t}.png"), np.full((6, 8), 50 * t, np.uint8))
    >>> store = open_store(folder)
    >>> store.description.startswith("3 images"), int(store.frame(2)[0, 0])
    (True, 100)
    """
    kind, path, files, description = input_kind(path)
    if kind == "images":
        return _store(description, _Images(files), None)
    if kind == "npy":
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise InputError(f"cannot read {path!r} as a NumPy array: {exc}") from None
        if arr.ndim not in (3, 4) or len(arr) == 0:
            raise InputError(f"{path}: array of shape {arr.shape}; need (T, H, W) or "
                             f"(T, H, W, 3) with T >= 1")
        return _store(f"array {path} {arr.shape}", _Array(arr), None)
    if kind == "camera":
        frames, numbers = camera_frames(path)
        return _store(frames.description, _Array(frames), numbers.get("record_rate_hz"))
    video = _Video(path)
    return _store(f"video {path}", video, video.fps)


def _store(description, backend, fps):
    first = backend.frame(0, grey=True)
    if first is None:
        backend.close()
        raise InputError(f"{description}: frame 0 cannot be read")
    return FrameStore(description, backend.n_frames, first.shape[:2], fps, backend)


class _Array:
    """A (T, H, W[, C]) array, memory-mapped: a frame is read when asked for."""

    def __init__(self, arr):
        self._arr = arr
        self.n_frames = len(arr)

    def frame(self, index, grey):
        return np.array(self._arr[index])

    def read(self, start, stop, grey):
        return (np.array(self._arr[i]) for i in range(start, stop))

    def close(self):
        pass


class _Images:
    """One image file per frame."""

    def __init__(self, files):
        self._files = files
        self.n_frames = len(files)

    def frame(self, index, grey):
        img = cv2.imread(self._files[index], cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(f"cannot read image {self._files[index]!r}")
        return img

    def read(self, start, stop, grey):
        return (self.frame(i, grey) for i in range(start, stop))

    def close(self):
        pass


class _Video:
    """A video decoded by PyAV, sought to the keyframe before the frame asked
    for and decoded up to it; decoding carries on, without seeking, for a
    frame a little ahead (stepping or playing), and recent frames are kept."""

    def __init__(self, path, like=None):
        """Open ``path``; ``like``, a _Video of the same file, lends its frame
        rate, count and AVI index instead of reading them again."""
        self._path = path
        try:
            self._container = av.open(path)
        except av.error.FFmpegError as exc:
            raise InputError(f"cannot open {path!r}: not a video FFmpeg can read, an image "
                             f"folder, a glob of images or a .npy array ({exc})") from None
        if not self._container.streams.video:
            self._container.close()
            raise InputError(f"{path!r} holds no video stream")
        self._stream = self._container.streams.video[0]
        if like is not None:
            self.fps, self._by_position, self.n_frames = like.fps, like._by_position, like.n_frames
        else:
            rate = self._stream.average_rate or self._stream.guessed_rate
            self.fps = float(rate) if rate else None
            self._by_position = avi_index(path, self._container, self._stream)
            self.n_frames = self._stream.frames or self._count()
        self._cache = collections.OrderedDict()
        self._decoding = None           # (iterator, index of the last frame it gave)

    def _count(self):
        """Frames in a stream whose header does not say: the last index its
        packets' timestamps give, plus one (demuxed, not decoded)."""
        last = -1
        with av.open(self._path) as container:
            stream = container.streams.video[0]
            index_of = timestamp_indexer(stream)
            n = 0
            for packet in container.demux(stream):
                if packet.size == 0:
                    continue
                n += 1
                index = index_of(packet.pts)
                if index is not None:
                    last = max(last, index)
        if last < 0:
            last = n - 1
        if last < 0:
            raise InputError(f"{self._path!r} opens as a video but holds no frame")
        return last + 1

    def frame(self, index, grey):
        found = self._cache.get(index)
        if found is None:
            found = self._decode_to(index)
        else:
            self._cache.move_to_end(index)
        return None if found is _MISSING else pixels(found, grey)

    def _decode_to(self, index):
        if self._decoding is not None and self._decoding[1] < index <= \
                self._decoding[1] + DECODE_AHEAD:
            found = self._advance(index)
            if found is not None:
                return found
        # Seek to the keyframe before: earlier still if the container lands past it.
        for back in (0, 1, 4, 16):
            self._seek(max(index - back * DECODE_AHEAD, 0))
            found = self._advance(index)
            if found is not None:
                return found
        return _MISSING

    def _seek(self, index):
        stream = self._stream
        if index == 0 or not self.fps or not stream.time_base:
            self._container.seek(0, stream=stream, backward=True, any_frame=False)
        else:
            pts = (stream.start_time or 0) + int(index / self.fps / float(stream.time_base))
            self._container.seek(pts, stream=stream, backward=True, any_frame=False)
        self._decoding = (indexed_frames(self._container, stream, self._by_position), -1)

    def _advance(self, index):
        """Decode on to frame ``index``: the frame, _MISSING where the stream
        passes over it, or None when decoding began past it (seek earlier)."""
        frames, last = self._decoding
        first = last < 0
        for got, frame in frames:
            self._keep(got, frame)
            self._decoding = (frames, got)
            if got == index:
                return frame
            if got > index:
                if first:
                    return None
                return _MISSING
            first = False
        self._decoding = None
        return _MISSING

    def _keep(self, index, frame):
        self._cache[index] = frame
        self._cache.move_to_end(index)
        while len(self._cache) > CACHE_FRAMES:
            self._cache.popitem(last=False)

    def read(self, start, stop, grey):
        """Frames start..stop-1 with a decoder of their own; None for a frame
        the stream passes over."""
        reader = _Video(self._path, like=self)
        reader._stream.thread_type = "AUTO"     # FFmpeg's own threads, outside the GIL
        try:
            for index in range(start, stop):
                yield reader.frame(index, grey)
        finally:
            reader.close()

    def close(self):
        self._decoding = None
        self._cache.clear()
        self._container.close()


#: A frame the stream has no picture for (damaged, or past its end).
_MISSING = object()
