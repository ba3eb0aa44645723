"""Frame sources for the command line: video files, image folders or globs, .npy arrays.

Every source is read lazily, one frame at a time, so that long sequences
stream through the tracker without being held in memory.
"""
from __future__ import annotations

import glob
import itertools
import os
import queue
import re
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from ._validation import InputError, as_gray_frame

__all__ = ["FrameSource", "open_frames", "IMAGE_EXTENSIONS"]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")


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

    Examples
    --------
    >>> import os, tempfile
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

    def __iter__(self):
        """The frames as stored (grey or BGR colour), read ahead in a second thread."""
        return read_ahead(self._read(grey=False))

    def grey_frames(self):
        """The frames converted to grey, the conversion done by the reading thread too."""
        return read_ahead(self._read(grey=True))

    def _read(self, grey):
        frames = self._open()
        try:
            for i, frame in enumerate(itertools.islice(frames, self.max_frames)):
                yield as_gray_frame(frame, f"frame {i}") if grey else frame
        finally:
            frames.close()      # a video's capture is released now, not when collected

    @property
    def expected_frames(self):
        """Frames this source will yield, as far as known (for progress display)."""
        if self.n_frames is None:
            return self.max_frames
        return self.n_frames if self.max_frames is None else min(self.n_frames, self.max_frames)


def natural_key(text):
    """Sort key that orders 'img2' before 'img10'."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", text)]


def open_frames(path, max_frames=None) -> FrameSource:
    """Open a video file, an image folder, a glob of images or a ``.npy`` array.

    Parameters
    ----------
    path : str or path-like
    max_frames : int, optional
        Read at most this many frames.

    Raises
    ------
    ValueError
        When nothing readable is there, with what was tried.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, np.zeros((4, 20, 30), np.uint8))
    >>> sum(1 for _ in open_frames(path, max_frames=3))
    3
    >>> open_frames("no/such/file.mp4")
    Traceback (most recent call last):
    ...
    fantrack.InputError: input 'no/such/file.mp4' does not exist
    """
    path = os.fspath(path)
    if max_frames is not None and max_frames < 1:
        raise InputError(f"max_frames={max_frames!r} must be at least 1")
    if any(c in path for c in "*?[") and not os.path.exists(path):
        files = sorted((f for f in glob.glob(path) if f.lower().endswith(IMAGE_EXTENSIONS)),
                       key=natural_key)
        if not files:
            raise InputError(f"no images ({', '.join(IMAGE_EXTENSIONS)}) match {path!r}")
        return _image_files(files, f"{len(files)} images matching {path}", max_frames)
    if os.path.isdir(path):
        files = sorted((os.path.join(path, f) for f in os.listdir(path)
                        if f.lower().endswith(IMAGE_EXTENSIONS)), key=natural_key)
        if not files:
            raise InputError(f"folder {path!r} holds no images ({', '.join(IMAGE_EXTENSIONS)})")
        return _image_files(files, f"{len(files)} images in {path}", max_frames)
    if not os.path.exists(path):
        raise InputError(f"input {path!r} does not exist")
    if path.lower().endswith(".npy"):
        return _npy(path, max_frames)
    return _video(path, max_frames)


def _image_files(files, description, max_frames):
    def read():
        for f in files:
            img = cv2.imread(f, cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputError(f"cannot read image {f!r}")
            yield img
    return FrameSource(description, len(files), None, read, max_frames)


def _npy(path, max_frames):
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise InputError(f"cannot read {path!r} as a NumPy array: {exc}") from None
    if arr.ndim not in (3, 4):
        raise InputError(f"{path}: array of shape {arr.shape}; need (T, H, W) or (T, H, W, 3)")
    return FrameSource(f"array {path} {arr.shape}", arr.shape[0], None,
                       lambda: (np.asarray(f) for f in arr), max_frames)


def _video(path, max_frames):
    cap = cv2.VideoCapture(path)
    if not cap.isOpened():
        raise InputError(f"cannot open {path!r}: not a video OpenCV can read, an image "
                         f"folder, a glob of images or a .npy array")
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    fps = cap.get(cv2.CAP_PROP_FPS) or None
    ok, _ = cap.read()
    cap.release()
    if not ok:
        raise InputError(f"{path!r} opens as a video but no frame can be decoded")

    def read():
        capture = cv2.VideoCapture(path)
        try:
            while True:
                ok, frame = capture.read()
                if not ok:
                    return
                yield frame
        finally:
            capture.release()
    return FrameSource(f"video {path}", count, fps, read, max_frames)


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
