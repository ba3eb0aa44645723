"""Frames by index (fantrack.io.framestore): the same frame k as tracking read,
at once, in any order, from every kind of input."""
import resource

import av
import cv2
import numpy as np
import pytest

from fantrack import InputError, InputTypeError
from fantrack.io.framestore import open_store
from fantrack.io.sources import open_frames

from test_sources import _numbered_frames, damaged_video


def _stamped(n, w=160, h=120, seed=0):
    """Frames that differ everywhere from each other: a texture moving 3 px a frame."""
    rng = np.random.default_rng(seed)
    base = cv2.resize(rng.integers(0, 255, (h // 4, w // 2), np.uint8), (2 * w, h))
    return [np.ascontiguousarray(base[:, (3 * t) % w:(3 * t) % w + w]) for t in range(n)]


def _encode(path, frames, codec, fps=25, **options):
    h, w = frames[0].shape
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {k: str(v) for k, v in options.items()}
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(f, format="gray")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


@pytest.fixture(params=["h264 with B-frames", "mpeg4", "mjpeg avi", "png folder", "npy"])
def stored(request, tmp_path):
    frames = _stamped(90)
    kind = request.param
    if kind == "h264 with B-frames":
        path = _encode(tmp_path / "clip.mp4", frames, "libx264", g=15, bf=3, crf=18)
    elif kind == "mpeg4":
        path = _encode(tmp_path / "clip.mp4", frames, "mpeg4", g=12, qscale=2)
    elif kind == "mjpeg avi":
        path = damaged_video(tmp_path, frames)
    elif kind == "png folder":
        path = tmp_path / "frames"
        path.mkdir()
        for t, f in enumerate(frames):
            cv2.imwrite(str(path / f"f{t}.png"), f)
    else:
        path = tmp_path / "frames.npy"
        np.save(path, np.stack(frames))
    return str(path)


def test_any_frame_in_any_order_is_the_frame_tracking_reads(stored):
    sequential = list(open_frames(stored).grey_frames())
    assert len(sequential) == 90
    store = open_store(stored)
    assert store.n_frames == 90 and store.shape == (120, 160)
    order = list(np.random.default_rng(3).integers(0, 90, 60)) + [89, 0, 45, 46, 47, 12, 11, 10]
    for t in order:
        np.testing.assert_array_equal(store.frame(int(t)), sequential[t], err_msg=f"frame {t}")
    store.close()


def test_frames_read_forwards_and_backwards_in_order(stored):
    sequential = list(open_frames(stored).grey_frames())
    with open_store(stored) as store:
        forward = list(store.frames(17, 80))
        backward = list(store.frames(70, 3, step=-1))
        to_start = list(store.frames(40, -1, step=-1))
    assert len(forward) == 63 and len(backward) == 67 and len(to_start) == 41
    for k, f in enumerate(forward):
        np.testing.assert_array_equal(f, sequential[17 + k])
    for k, f in enumerate(backward):
        np.testing.assert_array_equal(f, sequential[70 - k])
    np.testing.assert_array_equal(to_start[-1], sequential[0])


def test_colour_is_given_as_stored_when_asked(tmp_path):
    colour = np.zeros((3, 40, 60, 3), np.uint8)
    colour[..., 2] = 200                       # red, as OpenCV orders it
    np.save(tmp_path / "c.npy", colour)
    store = open_store(str(tmp_path / "c.npy"))
    assert store.frame(1, grey=False).shape == (40, 60, 3)
    assert store.frame(1).shape == (40, 60)


def test_a_damaged_frame_is_none_at_its_own_index_and_its_neighbours_are_right(tmp_path):
    frames = _numbered_frames()
    path = damaged_video(tmp_path, frames, spoil=(10, 11))
    store = open_store(str(path))
    assert store.frame(10) is None and store.frame(11) is None
    for t in (12, 9, 23, 0, 13):
        assert abs(float(np.mean(store.frame(t))) - np.mean(frames[t])) < 1.5, t
    got = list(store.frames(8, 14))
    assert [f is None for f in got] == [False, False, True, True, False, False]


@pytest.mark.parametrize("call, error, message", [
    (lambda s: s.frame(90), InputError, "frames are 0 to 89"),
    (lambda s: s.frame(-1), InputError, "frames are 0 to 89"),
    (lambda s: s.frame(2.0), InputTypeError, "integer frame index"),
    (lambda s: s.frame(True), InputTypeError, "integer frame index"),
    (lambda s: list(s.frames(0, 5, step=2)), InputError, "1 \\(forwards\\) or -1"),
    (lambda s: list(s.frames(0, "5")), InputTypeError, "stop must be an integer"),
])
def test_bad_indices_are_refused(tmp_path, call, error, message):
    np.save(tmp_path / "f.npy", np.zeros((90, 8, 8), np.uint8))
    with pytest.raises(error, match=message):
        call(open_store(str(tmp_path / "f.npy")))


def test_what_cannot_be_opened_says_why(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        open_store(str(tmp_path / "none.mp4"))
    (tmp_path / "junk.mp4").write_bytes(b"not a video at all" * 100)
    with pytest.raises(InputError, match="not a video FFmpeg can read"):
        open_store(str(tmp_path / "junk.mp4"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no images"):
        open_store(str(tmp_path / "empty"))
    np.save(tmp_path / "flat.npy", np.zeros((5, 5)))
    with pytest.raises(InputError, match="need \\(T, H, W\\)"):
        open_store(str(tmp_path / "flat.npy"))


def test_a_long_large_video_opens_and_seeks_without_being_read_whole(tmp_path):
    """10,000 frames of 512x512 (2.6 GB as grey frames, 6.5 times the memory
    allowed to grow): opening it and going anywhere in it reads a few
    keyframe intervals, not the file. (At 1024x1024 making the file took
    45 s of the suite's time; what is tested is the same.)"""
    n, size = 10_000, 512
    path = str(tmp_path / "long.mp4")
    with av.open(path, "w") as container:
        stream = container.add_stream("libx264", rate=100)
        stream.width = stream.height = size
        stream.pix_fmt = "yuv420p"
        stream.options = {"g": "250", "preset": "ultrafast", "crf": "40", "tune": "zerolatency"}
        # a bright block that steps down 4 px every 25 frames: the frame tells its index
        pictures = []
        for k in range(125):
            yuv = np.full((size * 3 // 2, size), 128, np.uint8)
            yuv[:size] = 30
            yuv[4 * k:4 * k + 12, 224:284] = 230
            pictures.append(av.VideoFrame.from_ndarray(yuv, format="yuv420p"))
        for t in range(n):
            picture = pictures[(t // 25) % 125]
            picture.pts = t
            for packet in stream.encode(picture):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    store = open_store(path)
    assert store.n_frames == n and store.shape == (size, size)

    def block_row(t):
        column = store.frame(t)[:, 244:264].mean(axis=1)
        return int(np.argmax(column > 130))
    for t in (9_999, 5_012, 7, 3_125, 3_126, 9_998, 0):
        assert block_row(t) == 4 * ((t // 25) % 125), t
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024
    assert grown_mb < 400, f"{grown_mb:.0f} MB"
    store.close()
