"""Frame sources for the command line: video files, image folders or globs, .npy arrays.

Every source is read lazily, one frame at a time, so that long sequences
stream through the tracker without being held in memory. Videos are decoded
by FFmpeg through PyAV: each frame's index comes from its timestamp, so a
frame that cannot be decoded is a gap (None) at its true index, never a shift
of every later frame, and a file that ends before its header says is told.
"""
from __future__ import annotations

import glob
import itertools
import os
import queue
import re
import threading
from dataclasses import dataclass, field

import warnings

import av
import cv2
import numpy as np

from . import _ncc
from ._validation import InputError, as_gray_frame

__all__ = ["FrameSource", "Damage", "open_frames", "input_kind", "IMAGE_EXTENSIONS"]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")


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

    def messages(self, what, max_frames=None):
        """One sentence per kind of damage, naming the frames (none when intact)."""
        out = []
        if self.missing:
            shown = ", ".join(map(str, self.missing[:10])) + (" ..." if len(self.missing) > 10 else "")
            out.append(f"{what}: {len(self.missing)} frame(s) could not be decoded ({shown}); "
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
                "frames_missing": list(self.missing), "decoding_ended_at": self.ended_at}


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
    damage: Damage | None = None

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
    if max_frames is not None and max_frames < 1:
        raise InputError(f"max_frames={max_frames!r} must be at least 1")
    kind, path, files, description = input_kind(path)
    if kind == "images":
        return _image_files(files, description, max_frames)
    if kind == "npy":
        return _npy(path, max_frames)
    return _video(path, max_frames)


def input_kind(path):
    """What ``path`` names, for :func:`open_frames` and
    ``fantrack.framestore.open_store``: ``(kind, path, files, description)``
    with kind 'images' (``files`` the images in natural order), 'npy' or
    'video' (``files`` and ``description`` None).

    Raises
    ------
    InputError
        When nothing is there: no such file, a folder or glob without images.

    Examples
    --------
    >>> input_kind("no/such/clip.mp4")
    Traceback (most recent call last):
    ...
    fantrack.InputError: input 'no/such/clip.mp4' does not exist
    """
    path = os.fspath(path)
    if any(c in path for c in "*?[") and not os.path.exists(path):
        files = sorted((f for f in glob.glob(path) if f.lower().endswith(IMAGE_EXTENSIONS)),
                       key=natural_key)
        if not files:
            raise InputError(f"no images ({', '.join(IMAGE_EXTENSIONS)}) match {path!r}")
        return "images", path, files, f"{len(files)} images matching {path}"
    if os.path.isdir(path):
        files = sorted((os.path.join(path, f) for f in os.listdir(path)
                        if f.lower().endswith(IMAGE_EXTENSIONS)), key=natural_key)
        if not files:
            raise InputError(f"folder {path!r} holds no images ({', '.join(IMAGE_EXTENSIONS)})")
        return "images", path, files, f"{len(files)} images in {path}"
    if not os.path.exists(path):
        raise InputError(f"input {path!r} does not exist")
    return ("npy" if path.lower().endswith(".npy") else "video"), path, None, None


def _image_files(files, description, max_frames):
    def read(grey):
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
                       lambda grey: (np.asarray(f) for f in arr), max_frames)


def _video(path, max_frames):
    try:
        with av.open(path) as container:
            if not container.streams.video:
                raise InputError(f"{path!r} holds no video stream")
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
            fps = float(rate) if rate else None
            count = stream.frames or None
            if count is None and stream.duration and fps and stream.time_base:
                count = int(round(float(stream.duration * stream.time_base) * fps)) or None
            first = next(_decoded(container, stream, Damage(), grey=True), None)
    except av.error.FFmpegError as exc:
        raise InputError(f"cannot open {path!r}: not a video FFmpeg can read, an image "
                         f"folder, a glob of images or a .npy array ({exc})") from None
    if first is None:
        raise InputError(f"{path!r} opens as a video but no frame can be decoded")
    source = FrameSource(f"video {path}", count, fps, None, max_frames, Damage(expected=count))

    def read(grey):
        source.damage = Damage(expected=count)
        container = av.open(path)
        try:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"       # FFmpeg's own threads, outside the GIL
            yield from _decoded(container, stream, source.damage, grey, _avi_index(path, container,
                                                                                   stream))
        finally:
            container.close()
    source._open = read
    return source


def _avi_index(path, container, stream):
    """For an AVI of intra-coded frames, frame index by byte position of each
    frame's data, from the file's own index (``idx1``): where a damaged chunk
    header makes FFmpeg's demuxer lose count, the positions still tell each
    frame's index. None for other files (their timestamps are used)."""
    if container.format.name != "avi" or stream.codec_context.has_b_frames:
        return None
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
            if head[:4] != b"RIFF" or head[8:12] != b"AVI ":
                return None
            end = os.fstat(fh.fileno()).st_size
            movi = idx1 = None
            at = 12
            while at + 12 <= end:                  # the top-level chunks, by their headers
                fh.seek(at)
                header = fh.read(12)
                size = int.from_bytes(header[4:8], "little")
                if header[:4] == b"LIST" and header[8:12] == b"movi":
                    movi = at + 8
                elif header[:4] == b"idx1":
                    idx1 = (at + 8, size)
                at += 8 + size + (size & 1)
            if movi is None or idx1 is None:
                return None
            fh.seek(idx1[0])
            entries = fh.read(idx1[1])
    except OSError:
        return None
    ids = (f"{stream.index:02d}dc".encode(), f"{stream.index:02d}db".encode())
    index, k = {}, 0
    for start in range(0, len(entries) - 15, 16):
        if entries[start:start + 4] in ids:
            offset = int.from_bytes(entries[start + 8:start + 12], "little")
            # An entry's offset is that of the chunk's header, from 'movi' (or
            # from the file's start in some writers); the data follow 8 bytes on.
            index[movi + offset + 8] = k
            index.setdefault(offset + 8, k)
            k += 1
    return index or None


def _decoded(container, stream, damage, grey, by_position=None):
    """The stream's frames in order, each at the index its timestamp gives (or,
    with ``by_position``, its packet's byte position); None for each index a
    damaged packet left without a frame. Records in ``damage`` what was
    missing and where decoding stopped early."""
    position = 0
    for index, frame in indexed_frames(container, stream, by_position):
        if index < position:            # a repeated or reordered timestamp: keep order
            index = position
        for gap in range(position, index):
            damage.missing.append(gap)
            yield None
        damage.decoded += 1
        position = index + 1
        yield _pixels(frame, grey)
    if damage.expected is not None and position < damage.expected:
        damage.ended_at = position


def indexed_frames(container, stream, by_position=None):
    """``(index, frame)`` for each frame the stream decodes from where the
    container stands, the index from the frame's timestamp (or, with
    ``by_position``, its packet's byte position); None as the index where
    neither tells. Damaged packets are skipped; a damaged container ends it."""
    packets = container.demux(stream)
    index_of = timestamp_indexer(stream)
    counted = -1
    while True:
        try:
            packet = next(packets)
        except StopIteration:
            break
        except av.error.FFmpegError:        # the container itself is damaged from here
            break
        known = by_position.get(packet.pos) if by_position is not None else None
        try:
            frames = packet.decode()
        except av.error.FFmpegError:
            continue                        # its frames are missing: the next timestamp says
        for frame in frames:
            index = known if known is not None else index_of(frame.pts)
            if index is None:
                index = counted + 1         # neither tells: the next in order
            counted = index
            yield index, frame


def timestamp_index(pts, stream):
    """The frame index a timestamp ``pts`` of ``stream`` stands for (its time
    since the stream's start, at the stream's frame rate, to the nearest
    frame); None where the timestamp or the rate is unknown."""
    return timestamp_indexer(stream)(pts)


def timestamp_indexer(stream):
    """:func:`timestamp_index` for ``stream`` as a function of ``pts`` alone:
    the rate, time base and start read once, the index computed exactly in
    integers (nearest, a half to even, as ``round`` does).

    Examples
    --------
    >>> from fractions import Fraction
    >>> from types import SimpleNamespace
    >>> stream = SimpleNamespace(average_rate=Fraction(30000, 1001), guessed_rate=None,
    ...                          time_base=Fraction(1, 90000), start_time=0)
    >>> index_of = timestamp_indexer(stream)
    >>> index_of(3003 * 7), index_of(3003 * 7 + 1400), index_of(None)
    (7, 7, None)
    """
    rate = stream.average_rate or stream.guessed_rate
    base = stream.time_base
    if not rate or not base:
        return lambda pts: None
    start = stream.start_time or 0
    # index = (pts - start) * base * rate, a fraction: its numerator and denominator.
    num = base.numerator * rate.numerator
    den = base.denominator * rate.denominator

    def index_of(pts):
        if pts is None:
            return None
        whole, rest = divmod((pts - start) * num, den)
        if 2 * rest > den or (2 * rest == den and whole & 1):
            whole += 1
        return whole
    return index_of


#: 8-bit formats whose first plane is the luma (Y) or grey image itself.
_LUMA_FIRST = frozenset({"yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv444p", "yuvj444p",
                         "yuv411p", "yuv410p", "yuv440p", "nv12", "nv21", "gray"})


#: Limited-range ("TV", 16-235) luma to full range (0-255), as image files and
#: OpenCV's conversions have it.
_FULL_RANGE = np.clip(np.rint((np.arange(256) - 16) * (255.0 / 219.0)), 0, 255).astype(np.uint8)


def _pixels(frame, grey):
    """A decoded frame as an array: its luma plane (8 or 16 bits, full range) or
    BGR colour."""
    if grey and frame.format.name in _LUMA_FIRST:
        # The luma plane as decoded, without a colour conversion: rows are
        # line_size apart; limited-range luma is stretched to full range.
        plane = frame.planes[0]
        rows = np.frombuffer(plane, np.uint8).reshape(-1, plane.line_size)
        full = frame.format.name.startswith("yuvj") or frame.format.name == "gray" \
            or frame.color_range == 2
        if full:
            return np.ascontiguousarray(rows[:frame.height, :frame.width])
        # _FULL_RANGE, computed (one thread, vector lanes, the GIL held for
        # its ~40 us a 512x512 frame): cv2.LUT's threads cost a decoding +
        # tracking run 15-20% on two cores.
        stretched = np.empty((frame.height, frame.width), np.uint8)
        _ncc.full_range_luma(rows, stretched)
        return stretched
    deep = max(c.bits for c in frame.format.components) > 8
    if grey:
        return frame.to_ndarray(format="gray16le" if deep else "gray")
    return frame.to_ndarray(format="bgr48le" if deep else "bgr24")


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
