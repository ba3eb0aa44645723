"""Frame sources: read ahead in a second thread without losing, reordering or
hiding anything."""
import threading

import cv2
import numpy as np
import pytest

from fantrack.sources import open_frames, read_ahead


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
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, frames[0].shape[::-1])
    for f in frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    w.release()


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
        assert np.array_equal(cv2.cvtColor(c, cv2.COLOR_BGR2GRAY), g)
    assert not _reader_threads()
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"f{i}.png"), f)
    assert all(np.array_equal(a, b) for a, b in zip(open_frames(folder).grey_frames(), frames))


def test_a_source_left_early_is_closed_at_once():
    from fantrack.sources import FrameSource
    closed = threading.Event()

    def frames():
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
