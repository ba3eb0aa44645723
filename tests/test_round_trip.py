"""The round trip: points tracked back from where a run has them, against the run."""
import os

import numpy as np
import pytest

import fantrack
from fantrack import Params, Result, Status
from fantrack.io.framestore import open_store
from fantrack.review.flags import ROUND_TRIP_BEYOND, flagged
from fantrack.tracking.retrack import apply_patch, result_arrays, result_from
from fantrack.tracking.round_trip import check_round_trip, checked_frames, checked_run

from scenes import frame_with, patch

T = 50
#: Two textures moving right 1 px a frame over a background of fresh noise each frame.
A0, B0 = np.array([20.0, 25.0]), np.array([70.0, 55.0])
JUMP = 35


def _two_patches():
    rng = np.random.default_rng(3)
    a, b = patch(0), patch(7)
    frames = []
    for t in range(T):
        img = frame_with(rng, [tuple((A0 + (t, 0)).astype(int))], tex=a)
        h = b.shape[0] // 2
        x, y = (B0 + (t, 0)).astype(int)
        img[y - h:y + h + 1, x - h:x + h + 1] = b + rng.normal(0, 20.0, b.shape)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    truth = np.stack([np.stack([A0 + (t, 0), B0 + (t, 0)]) for t in range(T)])
    return np.stack(frames), truth


def _run(points):
    status = np.full(points.shape[:2], Status.TRACKED, np.int8)
    status[:3] = Status.MANUAL
    nan = np.full(points.shape[:2], np.nan)
    return Result(points=points, status=status, phi=nan, score=nan, names=("a", "b"),
                  params=Params())


@pytest.fixture(scope="module")
def scene():
    return _two_patches()


def test_checked_frames_count_back_from_the_last():
    assert checked_frames(3, 50, 10) == [9, 19, 29, 39, 49]
    assert checked_frames(0, 5, 1) == [0, 1, 2, 3, 4]
    assert checked_frames(3, 13, 10) == [12]
    assert checked_frames(40, 41, 20) == [40]
    assert checked_frames(7, 7, 20) == []


def test_a_point_that_jumped_is_unconfirmed_at_the_first_check_after(scene):
    frames, truth = scene
    points = truth.copy()
    points[JUMP:, 0] = truth[JUMP:, 1]          # a jumps onto b's texture and stays there
    checked = check_round_trip(_run(points), frames, span=10)
    trips = checked.round_trip
    assert np.flatnonzero(np.isfinite(trips[:, 0])).tolist() == [9, 19, 29, 39, 49]
    # Tracked back from 39, a follows b back to where b was in 29-34, far from a.
    assert trips[39, 0] > 40
    # Before the jump it comes back; from 49 it follows b, as the run does there.
    assert trips[[9, 19, 29, 49], 0].max() < 1.5
    assert np.nanmax(trips[:, 1]) < 1.5                       # b is right throughout
    flags = flagged(checked.status, checked.confidence, round_trip=trips)
    assert np.argwhere(flags == "unconfirmed").tolist() == [[39, 0]]
    assert ROUND_TRIP_BEYOND < 40


def test_a_right_run_comes_back_everywhere(scene):
    frames, truth = scene
    trips = check_round_trip(_run(truth.copy()), frames, span=10).round_trip
    assert np.isfinite(trips).sum() == 10 and np.nanmax(trips) < 1.5


def test_only_matched_points_are_checked(scene):
    frames, truth = scene
    run = _run(truth.copy())
    run.status[29, 0] = Status.PREDICTED
    run.status[39, 1] = Status.MANUAL
    trips = check_round_trip(run, frames, span=10).round_trip
    assert np.isnan(trips[29, 0]) and np.isnan(trips[39, 1])
    assert np.isfinite(trips[29, 1]) and np.isfinite(trips[39, 0])


def test_a_retrack_checks_the_stretch_it_tracked_and_not_before_the_correction(scene, tmp_path):
    frames, truth = scene
    path = os.path.join(tmp_path, "frames.npy")
    np.save(path, frames)
    points = truth.copy()
    points[JUMP:, 0] = truth[JUMP:, 1]
    arrays = result_arrays(check_round_trip(_run(points), frames, span=10))
    arrays["points"][41, 0] = truth[41, 0]                      # a person puts a back at 41
    arrays["status"][41, 0] = Status.MANUAL
    store = open_store(path)
    try:
        forward = fantrack.retrack(result_from(arrays, _run(points)), store, 0, 41)
        # (35-40 are still on b: the forward stretch's check stops at the correction)
        assert (forward.start, forward.stop) == (42, 50)
        trips = forward.values["round_trip"]
        assert np.flatnonzero(np.isfinite(trips)).tolist() == [49 - 42]
        assert trips[49 - 42] < 1.5
        apply_patch(arrays, forward)
        backward = fantrack.retrack(result_from(arrays, _run(points)), store, 0, 41,
                                    direction="backward")
    finally:
        store.close()
    assert backward.stop == 41 and backward.start <= JUMP
    np.testing.assert_allclose(backward.values["points"][JUMP - backward.start:],
                               truth[JUMP:41, 0], atol=1.0)
    trips = backward.values["round_trip"]
    assert np.isfinite(trips).any() and np.nanmax(trips) < 1.5


def test_a_run_of_the_tracker_is_checked_where_it_went_wrong():
    from fantrack import synthetic
    seq = synthetic.runner(length=120, seed=3)
    run = fantrack.track(seq.frames, seq.points[:3], names=seq.names)
    trips = check_round_trip(run, seq.frames).round_trip
    ends = np.flatnonzero(np.isfinite(trips).any(axis=1))
    assert ends.tolist() == [19, 39, 59, 79, 99, 119]
    error = np.hypot(*(run.points - seq.points).transpose(2, 0, 1))
    assert np.nanmax(error[3:, 0]) < 1.5                       # the head is right throughout
    assert (trips[ends, 0] <= ROUND_TRIP_BEYOND).all()         # and comes back each time
    # and the wrist, 51 px off at frame 39, is flagged there
    assert error[39, 3] > 20 and trips[39, 3] > ROUND_TRIP_BEYOND


def test_bad_input_is_refused(scene):
    frames, truth = scene
    run = _run(truth.copy())
    with pytest.raises(ValueError, match="span must be a whole number of frames, 1 or more, got 0"):
        check_round_trip(run, frames, span=0)
    with pytest.raises(ValueError, match="frames has 49 frames but the run has 50"):
        check_round_trip(run, frames[:49])
    with pytest.raises(TypeError, match="read more than once"):
        check_round_trip(run, iter(frames))


class _Interrupting:
    """Frames whose reading is interrupted (Ctrl-C) midway."""

    def __init__(self, frames, after):
        self.frames, self.after, self.read = frames, after, 0

    def __len__(self):
        return len(self.frames)

    def __getitem__(self, t):
        self.read += 1
        if self.read > self.after:
            raise KeyboardInterrupt
        return self.frames[t]


def test_an_interrupted_check_keeps_the_run(scene):
    frames, truth = scene
    run = _run(truth.copy())
    with pytest.warns(UserWarning, match="round trips not checked \\(interrupted\\)"):
        kept = checked_run(run, _Interrupting(frames, 15), 10)
    assert kept is run


def test_round_trips_are_saved_and_loaded(scene, tmp_path):
    frames, truth = scene
    checked = check_round_trip(_run(truth.copy()), frames, span=10)
    checked.save(tmp_path / "r.npz")
    loaded, _ = Result.load(tmp_path / "r.npz")
    np.testing.assert_array_equal(loaded.round_trip, checked.round_trip)


# ------------------------------------------------------- checked confidence
def test_round_trip_evidence_takes_the_covering_check_and_the_one_before():
    from fantrack.method.confidence import ROUND_TRIP_CAP, round_trip_evidence
    status = np.full((6, 2), Status.TRACKED, np.int8)
    status[4, 1] = Status.PREDICTED                      # not a match: no evidence
    trips = np.full((6, 2), np.nan)
    trips[1, 0], trips[3, 0], trips[5, 0] = 2.0, np.inf, 0.5
    trips[2, 1] = 7.0                                    # point 1 checked once, at frame 2
    span, before = round_trip_evidence(status, trips)
    assert span[:, 0].tolist() == [2.0, 2.0, ROUND_TRIP_CAP, ROUND_TRIP_CAP, 0.5, 0.5]
    assert before[:, 0].tolist() == [0.0, 0.0, 2.0, 2.0, ROUND_TRIP_CAP, ROUND_TRIP_CAP]
    assert span[:3, 1].tolist() == [7.0] * 3 and before[:3, 1].tolist() == [0.0] * 3
    assert np.isnan(span[3:, 1]).all() and np.isnan(before[3:, 1]).all()


def test_the_checked_confidence_is_the_model_of_confidence_and_round_trips():
    from fantrack.method import confidence as model
    status = np.full((4, 1), Status.TRACKED, np.int8)
    status[0] = Status.MANUAL
    conf = np.array([[1.0], [0.8], [0.3], [0.6]])
    trips = np.array([[np.nan], [np.nan], [0.0], [12.0]])
    got = model.checked_confidence(status, conf, trips)[:, 0]
    b0, b_conf, b_span, b_before = model.CHECKED_COEFFICIENTS
    by_hand = lambda c, span, before: 1.0 / (1.0 + np.exp(-(
        b0 + b_conf * np.log(c / (1 - c)) + b_span * np.log1p(span) + b_before * np.log1p(before))))
    assert got[0] == 1.0                                 # placed: kept
    assert got[1] == pytest.approx(by_hand(0.8, 0.0, 0.0), abs=1e-12)
    assert got[2] == pytest.approx(by_hand(0.3, 0.0, 0.0), abs=1e-12)
    assert got[3] == pytest.approx(by_hand(0.6, 12.0, 0.0), abs=1e-12)
    # the model's signs: a round trip that came back raises the confidence; a
    # longer one, or a long one the check before, lowers it
    assert got[1] > 0.8
    assert by_hand(0.6, 12.0, 0.0) < by_hand(0.6, 0.0, 0.0)
    assert by_hand(0.6, 0.0, 12.0) < by_hand(0.6, 0.0, 0.0)
    # a run never checked keeps its confidence, bit for bit
    unchecked = model.checked_confidence(status, conf, np.full((4, 1), np.nan))
    assert np.array_equal(unchecked, conf)


@pytest.fixture(scope="module")
def checked_runners():
    """Five runners with clutter, of seeds never tuned on, tracked and checked."""
    from fantrack import synthetic
    runs = []
    for seed in (4, 5, 6, 7, 8):
        seq = synthetic.runner(length=120, seed=seed)
        run = fantrack.track(seq.frames, seq.points[:3], names=seq.names)
        runs.append((check_round_trip(run, seq.frames), seq.points))
    return runs


def test_the_checked_confidence_tells_right_from_wrong_better(checked_runners):
    from fantrack.metrics import auroc
    own, checked, wrong = [], [], []
    for run, truth in checked_runners:
        scored = run.status != Status.MANUAL
        own.append(run.confidence[scored])
        checked.append(run.checked_confidence[scored])
        wrong.append(~(np.hypot(*(run.points - truth).transpose(2, 0, 1)) <= 4.0)[scored])
        assert np.all((run.checked_confidence >= 0) & (run.checked_confidence <= 1))
    own, checked, wrong = map(np.concatenate, (own, checked, wrong))
    before, after = auroc(-own, wrong), auroc(-checked, wrong)
    assert after > before + 0.03, (before, after)         # 0.873 and 0.931


def test_files_written_from_a_checked_run_give_its_checked_confidence(checked_runners, tmp_path):
    import csv
    from fantrack.io.dlc import dlc_likelihood
    run, _ = checked_runners[0]
    assert not np.allclose(run.checked_confidence, run.confidence)
    run.to_csv(tmp_path / "points.csv")
    with open(tmp_path / "points.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    written = np.array([float(r["confidence"]) for r in rows]).reshape(run.status.shape)
    assert np.array_equal(written, run.checked_confidence)
    no_position = np.isnan(run.points).any(axis=-1)
    assert np.array_equal(dlc_likelihood(run), np.where(no_position, 0.0, run.checked_confidence))
