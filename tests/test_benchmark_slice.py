"""A slice of benchmarks/accuracy.py: one report seed (never tuned on), two conditions.

Measured (delta_avg): clutter — KLT 0.61, box-last 0.41, box-predict 0.44,
fantrack 0.83, with the simulated user 0.88 at 8.5 calls per 1000 point-frames;
noise — KLT 0.58, fantrack 0.54, with the user 0.75 at 67 calls per 1000.
"""
import numpy as np
import pytest

import fantrack
import suite


@pytest.fixture(scope="module")
def clutter():
    return suite.runner_case("clutter", 10)


def _score(name, case):
    frames, truth, names = case
    s, _ = suite.evaluate(name, frames, truth, names, fantrack.Params())
    return s


def test_fantrack_beats_every_peer_on_an_untuned_seed(clutter):
    ours = _score("fantrack", clutter)
    assert ours["delta_avg"] >= 0.78
    for peer in ("klt", "box-last", "box-predict"):
        theirs = _score(peer, clutter)
        assert ours["delta_avg"] > theirs["delta_avg"] + 0.15, (peer, theirs["delta_avg"])


def test_a_simulated_user_is_asked_rarely_and_lifts_accuracy(clutter):
    alone = _score("fantrack", clutter)
    helped = _score("fantrack+user", clutter)
    assert 1 <= helped["calls"] and helped["calls_per_1000"] <= 15
    assert helped["within_4"] >= alone["within_4"] + 0.03
    assert helped["within_4"] >= 0.95


def test_metrics_on_a_hand_made_case():
    from fantrack.metrics import point_errors, summary
    truth = np.zeros((4, 2, 2))
    pts = truth.copy()
    pts[:, 0, 0] = [0.5, 1.5, 3.0, 20.0]     # errors 0.5, 1.5, 3, 20
    pts[:, 1, 0] = [0.0, 0.0, np.nan, 0.0]   # a frame without position: infinitely wrong
    truth[3, 1] = np.nan                     # unlabelled: left out
    s = summary(point_errors(pts, truth))
    assert s["n"] == 7
    assert s["within_1"] == pytest.approx(3 / 7) and s["within_2"] == pytest.approx(4 / 7)
    assert s["within_16"] == pytest.approx(5 / 7)
    assert s["delta_avg"] == pytest.approx((3 + 4 + 5 + 5 + 5) / 35)
    # point 0 drifts past 10 px in its 4th frame, point 1 in its 3rd (no position)
    assert s["survival"] == pytest.approx((3 / 4 + 2 / 3) / 2)


@pytest.mark.parametrize("codec", ["mp4v", "h264"])
def test_the_compression_benchmark_reads_back_every_frame_in_place(codec, tmp_path):
    """benchmarks/compression.py's encoders: every frame comes back through
    open_frames, each nearer its own raw frame than either neighbour."""
    import compression
    from fantrack.io.sources import open_frames
    frames, _, _ = suite.runner_case("plain", 10)
    frames = frames[:12]
    path = str(tmp_path / f"clip-{codec}.mp4")
    compression.WRITERS[codec](frames, path)
    decoded = [np.asarray(f, float) for f in open_frames(path).grey_frames()]
    assert len(decoded) == len(frames)
    for t, d in enumerate(decoded):
        own = np.abs(d - frames[t]).mean()
        assert own < 4.0, (t, own)
        for n in (t - 1, t + 1):
            if 0 <= n < len(frames):
                assert own < np.abs(d - frames[n]).mean(), (t, n)


def test_reviewing_the_flags_only_lifts_accuracy_without_undoing_good_frames(clutter):
    """benchmarks/review_effort.py's reviewer, on the clutter runner of a report
    seed: each flagged point-frame more than 4 px off is corrected and re-tracked
    both ways; from 0.916 automatic it ends at 0.974. A re-track that replaced
    old frames looking more like the point than its own would end below 0.916."""
    import review_effort
    frames, truth, names = clutter
    outcome = review_effort.review("fantrack", frames, truth, names, fantrack.Params(),
                                   ("forward", "backward"))
    assert outcome.corrections >= 1 and outcome.per_1000 <= 15
    assert outcome.reviewed["within_4"] >= outcome.auto["within_4"] + 0.04
    assert outcome.reviewed["within_4"] >= 0.97


def test_a_peer_reviewed_at_every_frame_ends_right_at_many_corrections(clutter):
    import review_effort
    frames, truth, names = clutter
    outcome = review_effort.review("klt", frames, truth, names, fantrack.Params(), ())
    assert outcome.reviewed["within_4"] == 1.0 and outcome.per_1000 >= 30
