"""overlay.mp4: H.264 that browsers play, any frame size, labels that never
sit on each other, progress while it is written."""
import io

import av
import cv2
import numpy as np
import pytest

import fantrack
from fantrack import synthetic
from fantrack.io.overlay import place_labels, write_overlay


def test_an_odd_sized_input_gives_an_h264_video_of_every_frame(tmp_path):
    seq = synthetic.runner(length=9, seed=2, size=(161, 127), figure_height=70.0)
    result = fantrack.track(seq.frames, seq.points[:3])
    done = []
    write_overlay(tmp_path / "overlay.mp4", result, seq.frames, fps=1000.0, progress=done.append)
    with av.open(str(tmp_path / "overlay.mp4")) as video:
        stream = video.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
        assert float(stream.average_rate) == pytest.approx(1000.0)
        frames = [f.to_ndarray(format="bgr24") for f in video.decode(stream)]
    assert seq.frames.shape[1:] == (127, 161)
    assert len(frames) == 9 and frames[0].shape[:2] == (128, 162)     # grown to even sizes
    assert done == list(range(1, 10))
    # the picture is the input's (a point's marker aside)
    grey = cv2.cvtColor(frames[4], cv2.COLOR_BGR2GRAY)[:127, :161].astype(float)
    assert np.median(np.abs(grey - seq.frames[4])) < 6


def _boxes(points, names, spots, scale=1):
    out = []
    for (x, y), name, corner in zip(points, names, spots):
        if corner is None:
            continue
        (tw, th), base = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale, scale)
        out.append((corner[0], corner[1] - th, corner[0] + tw, corner[1] + base))
    return out


@pytest.mark.parametrize("n, spread", [(7, 200), (40, 60), (200, 80)])
def test_labels_never_cover_each_other_or_a_marker(n, spread):
    rng = np.random.default_rng(n)
    points = rng.uniform(100, 100 + spread, (n, 2))
    names = [f"point{j}" for j in range(n)]
    spots = place_labels(points, names, (400, 400))
    boxes = _boxes(points, names, spots)
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            A, B = boxes[a], boxes[b]
            assert not (A[0] < B[2] and B[0] < A[2] and A[1] < B[3] and B[1] < A[3])
    for box in boxes:
        assert box[0] >= 0 and box[1] >= 0 and box[2] < 400 and box[3] < 400
        for x, y in points:                               # no marker (4 px) under a label
            assert not (box[0] < x + 4 and x - 4 < box[2] and box[1] < y + 4 and y - 4 < box[3])
    if n == 7:
        assert all(s is not None for s in spots)           # seven spread points: every label


def test_writing_pictures_shows_progress_and_the_closing_lines_time_it(tmp_path, capsys,
                                                                       monkeypatch):
    from fantrack.cli import main
    from fantrack.io.pointfiles import write_points_json
    from fantrack import progress as progress_module
    seq = synthetic.runner(length=12, seed=3, size=(160, 160), figure_height=80.0)
    np.save(tmp_path / "run.npy", seq.frames)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    bars = io.StringIO()
    bars.isatty = lambda: True                              # as on a terminal
    real = progress_module.Progress.__init__

    def on_terminal(self, *args, **kwargs):
        real(self, *args, **dict(kwargs, stream=bars))
    monkeypatch.setattr(progress_module.Progress, "__init__", on_terminal)
    assert main(["track", str(tmp_path / "run.npy"), "--init", str(tmp_path / "run.json"),
                 "--out", str(tmp_path / "out")]) == 0
    assert "writing overlay.mp4 [" in bars.getvalue() and "12/12 frames" in bars.getvalue()
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("tracked 7 points through 12 frames in ")
    wrote = [line for line in lines if line.startswith("wrote ")]
    assert len(wrote) == 1 and wrote[0].endswith(" s") and "overlay.mp4" in wrote[0]
