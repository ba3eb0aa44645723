"""Video files decoded by FFmpeg through PyAV, each frame at its true index.

A frame's index comes from its timestamp (or, in an AVI of intra-coded
frames, from the file's own index), so that a frame that cannot be decoded is
a gap (None) at its index, never a shift of every later frame; a file that
ends before its header says is told through :class:`~fantrack.io.frame_source.Damage`.
"""
from __future__ import annotations

import os

import av
import numpy as np

from fantrack import _runtime
from fantrack._validation import InputError
from fantrack.io.frame_source import Damage, FrameSource
from fantrack.io.glitches import without_glitches

__all__ = ["timestamp_indexer"]


def open_video(path, max_frames):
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
            frames = _decoded(container, stream, source.damage, grey,
                              avi_index(path, container, stream))
            yield from without_glitches(frames, source.damage.corrupt) if grey else frames
        finally:
            container.close()
    source._open = read
    return source


def avi_index(path, container, stream):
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
    position, tainted, failed = 0, False, []
    for index, frame in indexed_frames(container, stream, by_position, failed):
        if index < position:            # a repeated or reordered timestamp: keep order
            index = position
        if failed:
            # Packets that could not be decoded: the frames after them may be
            # predicted from what they held. (A gap in the timestamps alone, as
            # a variable-rate recording has, is no damage.)
            tainted = True
            failed.clear()
        for gap in range(position, index):
            damage.missing.append(gap)
            yield None
        damage.decoded += 1
        position = index + 1
        if frame.key_frame:
            tainted = False
        if frame.is_corrupt:
            damage.corrupt.append(index)
            tainted = True
            yield None
            continue
        if tainted:
            damage.suspect.append(index)
        yield pixels(frame, grey)
    if damage.expected is not None and position < damage.expected:
        damage.ended_at = position


def indexed_frames(container, stream, by_position=None, failed=None):
    """``(index, frame)`` for each frame the stream decodes from where the
    container stands, the index from the frame's timestamp (or, with
    ``by_position``, its packet's byte position); None as the index where
    neither tells. Damaged packets are skipped (their positions appended to
    the list ``failed``, where given); a damaged container ends it."""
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
            if failed is not None:
                failed.append(packet.pos)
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


def pixels(frame, grey):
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
        _runtime.full_range_luma(rows, stretched)
        return stretched
    deep = max(c.bits for c in frame.format.components) > 8
    if grey:
        return frame.to_ndarray(format="gray16le" if deep else "gray")
    return frame.to_ndarray(format="bgr48le" if deep else "bgr24")
