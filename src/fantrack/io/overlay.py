"""``overlay.mp4``: the input with each point, its recent trail, its status and
confidence drawn on it, as H.264 (yuv420p, the moov atom first) so that
browsers play it; labels placed where they cover no other label or point.
"""
from __future__ import annotations

from fractions import Fraction

import cv2
import numpy as np

from fantrack._atomic import atomic_path
from fantrack.io.display import display_range, to_8bit
from fantrack.io.figures import confidence_bgr, point_colours
from fantrack.status import Status

__all__ = ["write_overlay", "place_labels", "STATUS_BGR", "CODECS"]

#: Status colours of the overlay video (BGR, as OpenCV draws).
STATUS_BGR = {
    Status.MANUAL: (255, 255, 255),
    Status.TRACKED: (60, 220, 60),
    Status.CORRECTED: (230, 200, 40),
    Status.PREDICTED: (0, 160, 255),
    Status.RECOVERED: (255, 120, 255),
}
#: Encoders tried in turn: H.264 plays in every browser; MPEG-4 Part 2 is the
#: last resort of an FFmpeg built without libx264.
CODECS = ("libx264", "mpeg4")
#: A missing frame of the input is shown as a grey frame saying so.
MISSING_GREY = 64
#: Frames of trail behind each point.
TRAIL = 15
#: Where a label may sit, tried in turn: offsets of its lower-left corner from
#: the point, in units of the marker's size.
LABEL_SPOTS = ((1.5, -1.5), (-1.5, -1.5), (1.5, 2.5), (-1.5, 2.5), (2.0, 0.5), (-2.0, 0.5))


def write_overlay(path, result, frames, fps=25.0, progress=None):
    """Write the overlay video of ``result`` over the input ``frames``.

    Parameters
    ----------
    path : str
        ``.mp4`` file to write (H.264 through PyAV; MPEG-4 Part 2 where the
        FFmpeg build has no libx264), atomically.
    frames : iterable of ndarray or None
        The input frames again, in order (grey or BGR, 8 or 16 bits; deep
        frames share one contrast stretch); None for a frame the input lacks.
    fps : float
        The video's rate.
    progress : callable, optional
        Called with the number of frames written so far.

    Examples
    --------
    >>> import os, tempfile
    >>> import av
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=6, seed=1)
    >>> path = os.path.join(tempfile.mkdtemp(), "overlay.mp4")
    >>> write_overlay(path, track(seq.frames, seq.points[:3]), seq.frames)
    >>> with av.open(path) as video:
    ...     video.streams.video[0].codec_context.name, video.streams.video[0].frames
    ('h264', 6)
    """
    import av
    colours = [tuple(int(255 * c) for c in rgba[2::-1]) for rgba in point_colours(len(result.names))]
    confidence = result.checked_confidence
    shape = shown = container = stream = None
    with atomic_path(path) as tmp:
        try:
            for t, frame in enumerate(frames):
                if t >= result.n_frames:
                    break
                if frame is None:            # a frame the input lacks: say so, keep the timing
                    if shape is None:
                        continue
                    img = _missing_frame(shape, t)
                else:
                    if shown is None:        # one stretch for the whole video: no flicker
                        shown = display_range(frame)
                    img = _even(_to_bgr8(frame, shown))
                    shape = img.shape
                if container is None:
                    container, stream = _open_video(av, tmp, img.shape, fps)
                draw_frame(img, result, t, colours, confidence)
                for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                    container.mux(packet)
                if progress is not None:
                    progress(t + 1)
            if stream is not None:
                for packet in stream.encode():
                    container.mux(packet)
        finally:
            if container is not None:
                container.close()


def _open_video(av, path, shape, fps):
    """An mp4 container at ``path`` and its video stream, in the first codec of CODECS
    this FFmpeg has."""
    rate = Fraction(float(fps)).limit_denominator(1001)
    container = av.open(path, "w", format="mp4", options={"movflags": "+faststart"})
    for codec in CODECS:
        try:
            stream = container.add_stream(codec, rate=rate)
        except (av.error.FFmpegError, ValueError):
            continue
        stream.height, stream.width = shape[:2]
        stream.pix_fmt = "yuv420p"
        if codec == "libx264":
            # superfast: as quick as MPEG-4 Part 2 was, at a sixth of its size
            stream.options = {"crf": "20", "preset": "superfast"}
        return container, stream
    container.close()
    raise OSError(f"this FFmpeg can encode none of {', '.join(CODECS)}: no overlay video")


def _even(img):
    """``img`` grown by a row or column where its size is odd (yuv420p needs even sizes)."""
    h, w = img.shape[:2]
    if h % 2 or w % 2:
        img = cv2.copyMakeBorder(img, 0, h % 2, 0, w % 2, cv2.BORDER_REPLICATE)
    return img


def _to_bgr8(frame, value_range=None):
    """A frame as 8-bit BGR; deep frames stretched over ``value_range``
    (:func:`fantrack.io.display.display_range`)."""
    f = to_8bit(frame, value_range)
    if f.ndim == 2:
        return cv2.cvtColor(f, cv2.COLOR_GRAY2BGR)
    return np.ascontiguousarray(f[..., :3])


def _missing_frame(shape, t):
    """A grey BGR frame of ``shape`` that says frame t is missing from the input."""
    img = np.full(shape, MISSING_GREY, np.uint8)
    cv2.putText(img, f"frame {t} missing (not decoded)", (10, shape[0] // 2),
                cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def draw_frame(img, result, t, colours, confidence):
    """Draw frame t's points, trails, rings and labels, and the frame number, on
    ``img``; the rings' colours say ``confidence`` (T, J)."""
    scale = max(1, img.shape[0] // 512)
    shown = []
    for j in range(len(result.names)):
        trail = result.points[max(0, t - TRAIL):t + 1, j]
        good = np.isfinite(trail).all(axis=1)
        for a, b, ok_a, ok_b in zip(trail[:-1], trail[1:], good[:-1], good[1:]):
            if ok_a and ok_b:
                cv2.line(img, _px(a), _px(b), colours[j], scale, cv2.LINE_AA, 4)
        status = Status(int(result.status[t, j]))
        if status in STATUS_BGR and good[-1]:
            centre = _px(trail[-1])
            cv2.circle(img, centre, 4 * scale * 16, STATUS_BGR[status], -1, cv2.LINE_AA, 4)
            cv2.circle(img, centre, 4 * scale * 16, colours[j], scale, cv2.LINE_AA, 4)
            cv2.circle(img, centre, 7 * scale * 16, confidence_bgr(confidence[t, j]),
                       scale, cv2.LINE_AA, 4)
            shown.append(j)
    points = result.points[t, shown]
    names = [result.names[j] for j in shown]
    for j, corner in zip(shown, place_labels(points, names, img.shape, scale)):
        if corner is not None:
            cv2.putText(img, result.names[j], corner, cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale,
                        colours[j], scale, cv2.LINE_AA)
    cv2.putText(img, f"frame {t}", (8, 18 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale,
                (255, 255, 255), scale, cv2.LINE_AA)


def place_labels(points, names, shape, scale=1):
    """Where each point's label goes: the lower-left corner (x, y) of its text,
    the first of LABEL_SPOTS around the point whose box stays in the image
    and covers no label placed before it nor any point's marker; None where
    every spot is taken (a crowded frame shows fewer labels, never labels
    on top of each other).

    Parameters
    ----------
    points : ndarray, shape (K, 2)
        (x, y) of the points shown.
    names : sequence of str, length K
    shape : tuple
        The image's (H, W, ...).

    Examples
    --------
    >>> spots = place_labels(np.array([[50.0, 50.0], [52.0, 50.0]]), ["knee", "ankle"], (100, 100))
    >>> spots[0], spots[1] is not None and spots[1] != spots[0]
    ((56, 44), True)
    """
    h, w = shape[:2]
    marker = 4 * scale
    taken = [(x - marker, y - marker, x + marker, y + marker) for x, y in np.asarray(points)]
    out = []
    for (x, y), name in zip(np.asarray(points), names):
        (tw, th), base = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale, scale)
        corner = None
        for dx, dy in LABEL_SPOTS:
            left = x + dx * marker if dx > 0 else x + dx * marker - tw
            bottom = y + dy * marker
            box = (left, bottom - th, left + tw, bottom + base)
            inside = box[0] >= 0 and box[1] >= 0 and box[2] < w and box[3] < h
            if inside and not any(_overlap(box, other) for other in taken):
                corner = (int(round(left)), int(round(bottom)))
                taken.append(box)
                break
        out.append(corner)
    return out


def _overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _px(p):
    return (int(round(p[0] * 16)), int(round(p[1] * 16)))
