"""Frame sources: read ahead in a second thread without losing, reordering or
hiding anything."""
import threading
from fractions import Fraction
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from fantrack.io.frame_source import read_ahead
from fantrack.io.sources import open_frames
from scenes import write_mp4


def _reader_threads():
    return [t for t in threading.enumerate() if t.name == "fantrack-read-ahead"]


def test_read_ahead_keeps_every_item_in_order():
    assert list(read_ahead(iter(range(1000)), depth=3)) == list(range(1000))
    assert list(read_ahead(iter([]))) == []
    assert not _reader_threads()


def test_an_error_while_reading_is_raised_where_reading_stopped():
    def frames():
        yield 1
        yield 2
        raise ValueError("cannot read image 'x.png'")
    got = []
    with pytest.raises(ValueError, match="x.png"):
        for item in read_ahead(frames()):
            got.append(item)
    assert got == [1, 2] and not _reader_threads()


def test_leaving_early_stops_the_reader_and_closes_the_source():
    closed = threading.Event()

    def endless():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()
    for item in read_ahead(endless(), depth=2):
        if item == 5:
            break
    # The generator above is closed once the loop's iterator is collected.
    import gc
    gc.collect()
    assert closed.wait(2.0) and not _reader_threads()


def _video(path, frames):
    write_mp4(path, frames, 25.0)


def test_sources_give_colour_as_stored_and_grey_on_request(tmp_path):
    rng = np.random.default_rng(0)
    frames = [cv2.GaussianBlur(rng.integers(0, 256, (48, 64), dtype=np.uint8), (0, 0), 2)
              for _ in range(12)]
    _video(tmp_path / "clip.mp4", frames)
    src = open_frames(tmp_path / "clip.mp4", max_frames=10)
    colour = list(src)
    grey = list(src.grey_frames())
    assert len(colour) == len(grey) == 10
    assert colour[0].shape == (48, 64, 3) and grey[0].shape == (48, 64)
    for c, g in zip(colour, grey):
        # grey is the decoded luma plane; converting the colour frame gives it
        # back but for rounding
        assert np.max(np.abs(cv2.cvtColor(c, cv2.COLOR_BGR2GRAY).astype(int) - g)) <= 2
    assert not _reader_threads()
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"f{i}.png"), f)
    assert all(np.array_equal(a, b) for a, b in zip(open_frames(folder).grey_frames(), frames))


def test_a_source_left_early_is_closed_at_once():
    from fantrack.io.frame_source import FrameSource
    closed = threading.Event()

    def frames(grey):
        try:
            for i in range(100):
                yield np.full((4, 4), i, dtype=np.uint8)
        finally:
            closed.set()
    source = FrameSource("test frames", 100, None, frames, max_frames=50)
    for i, frame in enumerate(source.grey_frames()):
        if i == 3:
            break
    assert closed.is_set() and not _reader_threads()
    assert [int(f[0, 0]) for f in source] == list(range(50))
    assert closed.is_set()


# ------------------------------------------------------------------ damaged video
def _mjpeg(path, frames, fps=25.0):
    """An MJPEG AVI of grey frames; returns the byte offset of each frame's JPEG."""
    h, w = frames[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for f in frames:
        writer.write(cv2.cvtColor(np.clip(f, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    writer.release()
    data = path.read_bytes()
    starts = [i for i in range(len(data) - 2) if data[i:i + 3] == b"\xff\xd8\xff"]
    assert len(starts) == len(frames)
    return starts


def damaged_video(tmp_path, frames, spoil=(), cut_at=None, spoil_headers=()):
    """The frames as an MJPEG AVI with the JPEG data of frames ``spoil``
    overwritten, the chunk headers of frames ``spoil_headers`` broken (the
    demuxer then loses count), or the file cut short in frame ``cut_at``."""
    path = tmp_path / "clip.avi"
    starts = _mjpeg(path, frames)
    data = bytearray(path.read_bytes())
    for t in spoil:
        data[starts[t] + 200:starts[t] + 400] = bytes(200)
    for t in spoil_headers:
        data[starts[t] - 8:starts[t] - 4] = b"xxxx"
    if cut_at is not None:
        data = data[:starts[cut_at] + 100]
    path.write_bytes(bytes(data))
    return path


def _numbered_frames(n=24):
    """Textured frames (so that each JPEG is a few kB) whose mean level is 8 t."""
    rng = np.random.default_rng(0)
    noise = cv2.GaussianBlur(rng.normal(0, 20, (96, 128)), (0, 0), 1.0)
    return [np.clip(40 + 6 * t + noise, 0, 255).astype(np.uint8) for t in range(n)]


@pytest.mark.parametrize("damage", ["frame data", "chunk headers"])
def test_a_frame_that_cannot_be_decoded_is_a_gap_at_its_own_index(tmp_path, damage):
    frames = _numbered_frames()
    spoilt = (10, 11, 12)
    path = (damaged_video(tmp_path, frames, spoil=spoilt) if damage == "frame data" else
            damaged_video(tmp_path, frames, spoil_headers=spoilt))
    source = open_frames(path)
    with pytest.warns(UserWarning, match=r"3 frame\(s\) could not be decoded \(10, 11, 12\)"):
        got = list(source.grey_frames())
    assert len(got) == 24
    assert [t for t, f in enumerate(got) if f is None] == [10, 11, 12]
    # every later frame is the one at its index, not shifted by the gap
    levels = [float(np.mean(f)) if f is not None else None for f in got]
    assert all(abs(levels[t] - np.mean(frames[t])) < 1.5 for t in range(24)
               if levels[t] is not None), levels
    assert source.damage.as_dict() == {"frames_expected": 24, "frames_decoded": 21,
                                       "frames_missing": [10, 11, 12], "decoding_ended_at": None,
                                       # intra-coded: no frame is predicted from a lost one
                                       "frames_corrupt": [], "frames_suspect": []}


def test_a_video_cut_short_says_where_decoding_stopped(tmp_path):
    frames = _numbered_frames()
    path = damaged_video(tmp_path, frames, cut_at=15)
    source = open_frames(path)
    with pytest.warns(UserWarning, match="decoding stopped at frame 1[45] of the 24"):
        got = list(source.grey_frames())
    assert len(got) in (14, 15) and source.damage.ended_at == len(got)
    # asked for no more than it holds, it has nothing to say
    short = open_frames(path, max_frames=10)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(list(short.grey_frames())) == 10


@pytest.mark.parametrize("rate, base", [(Fraction(25), Fraction(1, 12800)),
                                         (Fraction(30000, 1001), Fraction(1, 90000)),
                                         (Fraction(60), Fraction(1, 1000)),
                                         (Fraction(24000, 1001), Fraction(1001, 24000))])
def test_a_timestamp_gives_the_nearest_frame_exactly(rate, base):
    """The index is (pts - start) * time base * rate to the nearest frame, in
    exact arithmetic, a half frame to even (as round() of the fraction)."""
    from fantrack.io.video import timestamp_index, timestamp_indexer
    stream = SimpleNamespace(average_rate=rate, guessed_rate=None, time_base=base,
                             start_time=1234)
    index_of = timestamp_indexer(stream)
    rng = np.random.default_rng(5)
    frame = 1 / (base * rate)                        # a frame's length in ticks
    for pts in [int(p) for p in rng.integers(-10 ** 6, 10 ** 8, 3000)]:
        assert index_of(pts) == round((pts - 1234) * base * rate)
    for k in (0, 1, 7, 1000, 123456):                # the frames' own timestamps
        pts = 1234 + round(k * frame)
        assert index_of(pts) == k == timestamp_index(pts, stream)
    half = 1234 + Fraction(3, 2) * frame             # a half-way tick, where it is one
    if half.denominator == 1:
        assert index_of(int(half)) == 2
    assert index_of(None) is None
    assert timestamp_indexer(SimpleNamespace(average_rate=None, guessed_rate=None,
                                             time_base=base, start_time=0))(100) is None


def test_the_luma_stretch_is_the_full_range_table():
    """The compiled stretch of limited-range luma (vector lanes and the
    scalar tail) gives _FULL_RANGE for every input, in rows a line size apart."""
    from fantrack import _runtime
    from fantrack.io.video import _FULL_RANGE
    every = np.tile(np.arange(256, dtype=np.uint8), 3)[None]       # 768: lanes and a tail
    out = np.empty((1, 768 - 5), np.uint8)
    _runtime.full_range_luma(every, out)
    np.testing.assert_array_equal(out[0], _FULL_RANGE[every[0, :763]])
    rng = np.random.default_rng(4)
    rows = rng.integers(0, 256, (37, 64), dtype=np.uint8)           # line size 64, width 41
    out = np.empty((35, 41), np.uint8)
    _runtime.full_range_luma(rows, out)
    np.testing.assert_array_equal(out, _FULL_RANGE[rows[:35, :41]])
    with pytest.raises(ValueError, match="must hold"):
        _runtime.full_range_luma(rows[:10], out)


def test_a_limited_range_video_reads_as_its_luma_stretched(tmp_path):
    """Lossless yuv420p (limited range, as most cameras write): each frame as
    read is _FULL_RANGE of the luma that was written."""
    import av
    from fantrack.io.video import _FULL_RANGE
    rng = np.random.default_rng(2)
    lumas = [rng.integers(0, 256, (48, 70), dtype=np.uint8) for _ in range(4)]
    path = str(tmp_path / "limited.mkv")
    with av.open(path, "w") as container:
        stream = container.add_stream("ffv1", rate=25)
        stream.width, stream.height, stream.pix_fmt = 70, 48, "yuv420p"
        for k, luma in enumerate(lumas):
            yuv = np.full((72, 70), 128, np.uint8)
            yuv[:48] = luma
            picture = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
            picture.pts = k
            for packet in stream.encode(picture):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    got = list(open_frames(path).grey_frames())
    assert len(got) == 4
    for frame, luma in zip(got, lumas):
        np.testing.assert_array_equal(frame, _FULL_RANGE[luma])


@pytest.fixture(scope="module")
def damaged_mp4(tmp_path_factory):
    """A runner as MPEG-4 Part 2 with 10 KB overwritten in the middle (decoded,
    partly, with the decoder's corrupt mark), its truth and start points."""
    from fantrack import synthetic
    from fantrack.io.pointfiles import write_points_json
    d = tmp_path_factory.mktemp("damaged")
    seq = synthetic.runner(length=300, seed=2, size=(256, 256), figure_height=120.0)
    path = d / "clip.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 100.0, (256, 256), False)
    for f in seq.frames:
        w.write(f)
    w.release()
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 10_000] = np.random.default_rng(5).integers(0, 256, 10_000, np.uint8).tobytes()
    path.write_bytes(bytes(data))
    write_points_json(d / "clip.json", seq.points[:1], seq.names)
    return path, seq


def test_frames_decoded_damaged_are_gaps_and_those_after_them_are_doubted(damaged_mp4,
                                                                          tmp_path, capsys):
    import json
    from fantrack.cli import main
    from fantrack.io.frame_source import SUSPECT_CONFIDENCE
    from fantrack.result import Result
    from fantrack.status import Status
    path, seq = damaged_mp4
    out = tmp_path / "out"
    assert main(["track", str(path), "--init", str(path.with_suffix(".json")),
                 "--out", str(out), "--quiet", "--no-pictures"]) == 0
    assert "frame(s) decoded damaged" in capsys.readouterr().err
    info = json.loads((out / "result.json").read_text())
    corrupt, suspect = info["frames_corrupt"], info["frames_suspect"]
    assert corrupt and suspect, info
    result, _ = Result.load(out / "result.npz")
    gaps = sorted(set(corrupt) | set(info["frames_missing"]))
    in_frame = (result.status[gaps[0] - 1] != Status.OUT_OF_FRAME)   # points there before
    assert in_frame.any()
    assert (result.status[gaps][:, in_frame] == Status.NO_FRAME).all()
    assert np.isnan(result.points[gaps]).all()
    assert (np.nan_to_num(result.confidence[suspect]) <= SUSPECT_CONFIDENCE).all()
    # every point-frame of the damaged stretch with a point in view is flagged
    from fantrack.review.flags import flagged
    marked = flagged(result.status, result.confidence, result.points)
    shown = result.status[gaps + suspect] != Status.OUT_OF_FRAME
    assert marked[gaps + suspect][shown].all()


def test_a_gap_in_the_timestamps_alone_doubts_no_frame(tmp_path):
    """A recording that skipped frames (timestamps 10 and 11 absent, every
    packet whole) has a gap there, and no frame after it is taken for one
    decoded from damage."""
    import av
    from fractions import Fraction
    path = tmp_path / "skipped.mp4"
    frames = _numbered_frames()
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=25)
        stream.height, stream.width = frames[0].shape
        stream.pix_fmt = "yuv420p"
        stream.codec_context.time_base = Fraction(1, 25)
        for t, f in enumerate(frames):
            if t in (10, 11):
                continue
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="gray")
            frame.pts = t
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    source = open_frames(path)
    with pytest.warns(UserWarning, match="could not be decoded"):
        got = list(source.grey_frames())
    assert source.damage.suspect == [] and source.damage.corrupt == []
    assert 10 in [t for t, f in enumerate(got) if f is None]      # the gap is there


def test_glitches_are_found_alike_in_8_bit_and_float_frames():
    """The glitch filter (fantrack.io.glitches) on slowly moving frames with
    some turned negative: those are found, and the 8-bit frames (their
    differences summed exactly) give the same as the same values as float32
    (summed by NumPy), gaps included."""
    from fantrack.io.glitches import without_glitches
    rng = np.random.default_rng(5)
    found_some = 0
    for case in range(60):
        n, h, w = int(rng.integers(12, 50)), int(rng.integers(16, 70)), int(rng.integers(16, 70))
        base = np.add.outer(np.arange(h), np.arange(w + n)) * (150.0 / (h + w + n))
        frames = [(base[:, k:k + w] + rng.normal(0, 0.8, (h, w))).clip(0, 255).astype(np.uint8)
                  for k in range(n)]
        planted = sorted(int(k) for k in rng.choice(np.arange(8, n - 1), 2, replace=False))
        if planted[1] - planted[0] < 3:
            planted = planted[:1]
        for k in planted:
            frames[k] = 255 - frames[k]
        gap = int(rng.integers(1, n))
        if gap not in planted and gap - 1 not in planted and gap + 1 not in planted:
            frames[gap] = None
        as_float = [None if f is None else f.astype(np.float32) for f in frames]
        found_u8, found_f32 = [], []
        kept = list(without_glitches(frames, found_u8))
        list(without_glitches(as_float, found_f32))
        assert found_u8 == found_f32, case
        assert set(found_u8) == set(planted), (case, planted, found_u8)
        assert [f is None for f in kept] == [f is None or i in planted
                                             for i, f in enumerate(frames)]
        found_some += len(found_u8)
    assert found_some > 60
