import numpy as np
import pytest

from fantrack import synthetic


def test_shapes_and_determinism():
    a = synthetic.runner(length=12, seed=3)
    b = synthetic.runner(length=12, seed=3)
    c = synthetic.runner(length=12, seed=4)
    assert a.frames.shape == (12, 512, 512) and a.frames.dtype == np.uint8
    assert a.points.shape == (12, 7, 2) and a.names == synthetic.JOINTS and a.fps == 100.0
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.points, b.points)
    assert not np.array_equal(a.frames, c.frames)


def test_streaming_generator_matches_the_batch():
    seq = synthetic.runner(length=6, seed=1, noise=3.0)
    for t, (frame, pts) in enumerate(synthetic.iter_runner(length=6, seed=1, noise=3.0)):
        assert np.array_equal(frame, seq.frames[t]) and np.array_equal(pts, seq.points[t])


def test_motion_is_like_the_papers_experiment(runner_seq):
    step = np.hypot(*np.diff(runner_seq.points, axis=0).transpose(2, 0, 1))   # (T-1, 7)
    hip = list(synthetic.JOINTS).index("hip")
    ankle = list(synthetic.JOINTS).index("ankle")
    # about 3-4 px of body motion per frame relative to the scene (3.5 px, some of it panned)
    assert 2.5 <= np.median(step[:, hip]) <= 4.0
    # limbs are faster, but stay under the default V_max of 12 px/frame
    assert step[:, ankle].max() > 2 * np.median(step[:, hip])
    assert step.max() < 12.0
    # every joint stays inside the frame with room for a 15x15 window
    assert runner_seq.points.min() >= 7 and runner_seq.points.max() <= 504


def test_the_runner_is_drawn_where_the_truth_says(runner_seq):
    # the body has texture at its joints: the 15x15 window there is not flat
    f, pts = runner_seq.frames[10].astype(float), runner_seq.points[10]
    for x, y in np.rint(pts).astype(int):
        assert f[y - 7:y + 8, x - 7:x + 8].std() > 8


@pytest.mark.parametrize("option", [dict(noise=15.0), dict(illumination=0.3), dict(blur=0.8),
                                    dict(pan=1.0), dict(figure_height=70.0), dict(contrast=0.4),
                                    dict(clutter=False), dict(markers=True)])
def test_options_change_the_frames(option):
    base = synthetic.runner(length=3, seed=2)
    other = synthetic.runner(length=3, seed=2, **option)
    assert not np.array_equal(base.frames, other.frames)


def test_full_pan_holds_the_runner_in_place():
    seq = synthetic.runner(length=30, seed=0, pan=1.0)
    hip = seq.points[:, list(synthetic.JOINTS).index("hip"), 0]
    assert np.ptp(hip) < 1e-9


def test_long_runs_pan_automatically_to_stay_in_view():
    pts = np.stack([p for _, p in synthetic.iter_runner(length=700, seed=0)])
    assert pts.min() >= 7 and pts[..., 0].max() <= 504


@pytest.mark.parametrize("bad", [dict(length=0), dict(noise=-1.0), dict(pan=2.0),
                                 dict(figure_height=600.0), dict(size=(10, 10)),
                                 dict(speed=float("nan"))])
def test_bad_options(bad):
    with pytest.raises(ValueError):
        synthetic.runner(**bad)


def test_a_very_long_runner_starts_at_once_in_bounded_memory():
    import tracemalloc
    from fantrack import synthetic
    from fantrack.synthetic import scenes
    tracemalloc.start()
    try:
        frames = synthetic.iter_runner(length=50_000, seed=2)
        first, _ = next(frames)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert first.shape == (512, 512) and peak < 150e6, peak
    # far into the pan, past the widest background, frames still render
    scene = scenes._Scene(synthetic.RunnerConfig(length=50_000, seed=2))
    assert scene.background.shape[1] == synthetic.MAX_BACKGROUND_WIDTH
    late = scene.render(40_000)
    assert late.shape == (512, 512) and late.std() > 10
