"""Placements on any frames: the fused path, a placement in the frame step,
and tracking with keyframes end to end."""
import numpy as np
import pytest

import fantrack
from fantrack import Status, synthetic
from fantrack.tracking.fusion import fuse_paths

NAN = np.nan


# ------------------------------------------------------------------ the path
def test_the_path_changes_track_where_they_meet():
    a = np.array([[0, 0], [1, 0], [2, 0], [12, 0], [22, 0]], float)
    b = np.array([[30, 0], [20, 0], [2, 0], [3, 0], [4, 0]], float)
    path = fuse_paths(np.stack([a, b]), np.full((2, 5), 0.5), (-1, 0), (5, 0))
    assert path.tolist() == [0, 0, 1, 1, 1]          # (in frame 2 they are one place)


def test_a_change_costs_a_unit_per_two_px_beyond_two():
    # The tracks are 6 px apart throughout: a change costs (6 - 2) / 2 = 2.
    a = np.zeros((4, 2))
    b = np.full((4, 2), [6.0, 0.0])
    tracks = np.stack([a, b])
    # Track 1 is worth 0.6 more per frame in the last three frames: 1.8 < 2, no change.
    evidence = np.array([[0.5, 0.2, 0.2, 0.2], [0.5, 0.8, 0.8, 0.8]])
    assert fuse_paths(tracks, evidence, (0, 0), (NAN, NAN)).tolist() == [0, 0, 0, 0]
    # 0.7 more per frame: 2.1 > 2, the path changes at the second frame.
    evidence[1, 1:] = 0.9
    assert fuse_paths(tracks, evidence, (0, 0), (NAN, NAN)).tolist() == [0, 1, 1, 1]
    # Both ends pinned at track 0's place: changing there and back costs 4.
    evidence[1, 1:] = 1.5                                    # 3 more in all: not worth 4
    assert fuse_paths(tracks, evidence, (0, 0), (0, 0)).tolist() == [0, 0, 0, 0]


def test_a_missing_position_is_free_to_leave_and_worth_nothing():
    a = np.array([[0, 0], [NAN, NAN], [NAN, NAN], [50, 0]], float)
    b = np.array([[40, 0], [45, 0], [48, 0], [50, 0]], float)
    # Track 0 starts at the pinned start; its gap lets the path move to
    # track 1 for free, which is worth more there.
    path = fuse_paths(np.stack([a, b]), np.array([[1.0, 0, 0, 0.5], [0.2, 0.6, 0.6, 0.5]]),
                      (0, 0), (51, 0))
    assert path.tolist() == [0, 1, 1, 0]


def test_an_empty_stretch_has_an_empty_path():
    assert fuse_paths(np.zeros((2, 0, 2)), np.zeros((2, 0)), (0, 0), (0, 0)).shape == (0,)


# ------------------------------------------------------ placing while tracking
def _runner(length=40, seed=4, **kw):
    return synthetic.runner(length=length, seed=seed, **kw)


def test_a_placed_point_stands_there_and_a_lost_one_is_tracked_again():
    seq = _runner(length=30)
    frames = np.array(seq.frames)
    hidden = frames.copy()
    hidden[10:20] = 128                      # every point is lost in the grey frames
    tracker = fantrack.Tracker()
    tracker.start(list(hidden[:3]), seq.points[:3])
    for t in range(3, 20):
        tracker.update(hidden[t])
    assert np.all(tracker.result().status[19] != Status.TRACKED)
    placed = np.full((7, 2), NAN)
    placed[2] = seq.points[20, 2]
    points, status = tracker.update(hidden[20], placed=placed)
    assert status[2] == Status.MANUAL and points[2].tolist() == seq.points[20, 2].tolist()
    for t in range(21, 30):
        points, status = tracker.update(hidden[t])
    assert status[2] == Status.TRACKED
    assert np.hypot(*(points[2] - seq.points[29, 2])) < 3.0


@pytest.mark.parametrize("placed, message", [
    (np.zeros((6, 2)), r"shape \(7, 2\)"),
    (np.array([[100.0, NAN]] + [[NAN, NAN]] * 6), "one coordinate"),
    (np.array([[1.0, 100.0]] + [[NAN, NAN]] * 6), "window leaves"),
])
def test_placements_that_cannot_stand_are_refused_by_name(placed, message):
    seq = _runner(length=6)
    tracker = fantrack.Tracker(names=seq.names)
    tracker.start(seq.frames[:3], seq.points[:3])
    with pytest.raises(ValueError, match=message):
        tracker.update(seq.frames[3], placed=placed)
    with pytest.raises(ValueError, match="missing"):
        tracker.update(None, placed=np.full((7, 2), NAN))
    with pytest.raises(TypeError, match="numeric"):
        tracker.update(seq.frames[3], placed="here")


# ------------------------------------------------------------- end to end
def _within(points, truth, start, stop):
    err = np.hypot(*(points[start:stop] - truth[start:stop]).transpose(2, 0, 1))
    return float(np.mean(err < 4.0))


def test_a_last_placement_mends_what_forwards_alone_lost():
    # Tuning seed 0 of the suite's long runner: forwards alone keeps about two
    # thirds of the point-frames within 4 px, with the last frame placed most.
    seq = synthetic.runner(length=600, seed=0)
    frames, truth = seq.frames, seq.points
    last = len(frames) - 1
    forwards = fantrack.track(frames, truth[:3])
    both = fantrack.track(frames, truth[:3], keyframes={last: truth[last]})
    assert _within(both.points, truth, 3, last) > _within(forwards.points, truth, 3, last) + 0.1
    assert np.all(both.status[last] == Status.MANUAL)
    assert np.array_equal(both.points[last], truth[last])
    # Every fused position is one a run found: the forward run's or the
    # backward run's (both pass through the placements).
    backward = fantrack.track(frames[::-1], truth[last]).points[::-1]
    same = np.isclose(both.points, forwards.points).all(-1) | \
        np.isclose(both.points, backward).all(-1) | np.isnan(both.points).all(-1)
    assert same[3:last].mean() > 0.99


def test_keyframes_anywhere_and_for_some_points_only():
    seq = _runner(length=60, seed=5)
    frames, truth = seq.frames, seq.points
    some = np.full((7, 2), NAN)
    some[[1, 4]] = truth[30, [1, 4]]
    r = fantrack.track(frames, truth[0], keyframes={30: some, 59: truth[59]})
    manual = r.status == Status.MANUAL
    assert manual[30].tolist() == [j in (1, 4) for j in range(7)]
    assert manual[59].all() and manual[0].all()
    assert not manual[1:30].any() and not manual[31:59].any()


def test_a_persons_answers_are_placements_for_the_backward_run_too():
    seq = _runner(length=40, seed=6)
    frames = np.array(seq.frames)
    frames[15:18] = 128
    asked = []

    def answer(event):
        asked.append(event.frame_index)
        return seq.points[event.frame_index, event.point_index]

    r = fantrack.track(frames, seq.points[:3], on_lost=answer, keyframes={39: seq.points[39]})
    assert asked
    for t in asked:
        assert np.any(r.status[t] == Status.MANUAL)


@pytest.mark.parametrize("keyframes, error, message", [
    ([(10, None)], TypeError, "dict"),
    ({1: np.zeros((7, 2))}, ValueError, "start frames"),
    ({40: np.zeros((7, 2))}, ValueError, "frames 3 to 39"),
    ({10.0: np.zeros((7, 2))}, TypeError, "integers"),
    ({10: np.zeros((6, 2))}, ValueError, r"shape \(7, 2\)"),
    ({10: "here"}, TypeError, "numeric"),
])
def test_keyframes_that_cannot_be_used_are_refused(keyframes, error, message):
    seq = _runner(length=40)
    with pytest.raises(error, match=message):
        fantrack.track(seq.frames, seq.points[:3], keyframes=keyframes)


def test_keyframes_need_frames_that_can_be_read_twice():
    seq = _runner(length=10)
    with pytest.raises(TypeError, match="read more than once"):
        fantrack.track(iter(seq.frames), seq.points[:3], keyframes={9: seq.points[9]})
    with pytest.raises(ValueError, match="store"):
        fantrack.track(seq.frames, seq.points[:3], keyframes={9: seq.points[9]}, store="x")


def test_progress_counts_both_runs():
    seq = _runner(length=20)
    done = []
    fantrack.track(seq.frames, seq.points[:3], keyframes={15: seq.points[15]},
                   progress=done.append)
    assert done == list(range(1, 20 + 16 + 1))


def test_the_command_line_reads_a_video_backwards_for_its_keyframes(tmp_path):
    from fantrack.cli import main
    from scenes import write_mp4
    from fantrack.io.framestore import open_store
    seq = synthetic.runner(length=50, seed=7, size=(192, 192), figure_height=90.0)
    video = tmp_path / "run.mp4"
    write_mp4(video, seq.frames, 100.0)
    init = tmp_path / "init.csv"
    rows = ["frame,point,x,y"] + [f"{t},{n},{x},{y}" for t in (0, 39)
                                  for n, (x, y) in zip(seq.names, seq.points[t])]
    init.write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    assert main(["track", str(video), "--init", str(init), "--out", str(out), "--quiet",
                 "--no-pictures", "--max-frames", "40"]) == 0
    result, _ = fantrack.Result.load(out / "result.npz")
    assert result.n_frames == 40 and np.all(result.status[39] == Status.MANUAL)
    # The same as tracking the decoded frames, read forwards and backwards, in memory.
    with open_store(str(video)) as store:
        frames = np.array([store.frame(t) for t in range(40)])
    expected = fantrack.track(frames, seq.points[0], names=seq.names,
                              keyframes={39: seq.points[39]})
    np.testing.assert_allclose(result.points, expected.points, atol=1e-9)
    assert np.array_equal(result.status, expected.status)


def test_a_placement_that_moves_a_point_does_not_become_its_speed():
    # The long runner's hip (tuning seed 0) is 6 px off in frame 27; placed
    # back there, it is tracked on from there (kept in its motion, the 6 px
    # jump sent the next frame's search 13 px astray).
    seq = synthetic.runner(length=600, seed=0)
    frames, truth = seq.frames[:40], seq.points[:40]
    hip = seq.names.index("hip")
    forwards = fantrack.track(frames, truth[:3])
    assert np.hypot(*(forwards.points[27, hip] - truth[27, hip])) > 5.0
    placed = np.full((7, 2), NAN)
    placed[hip] = truth[27, hip]
    r = fantrack.track(frames, truth[:3], keyframes={27: placed})
    err = np.hypot(*(r.points[28:36, hip] - truth[28:36, hip]).T)
    assert err.max() < 2.0


def test_the_two_runs_disagreement_is_kept_and_flagged_where_they_part():
    from fantrack.review.flags import DISPUTED_BEYOND, flag_summary, flagged
    seq = synthetic.runner(length=600, seed=0)
    frames, truth = seq.frames[:120], seq.points[:120]
    r = fantrack.track(frames, truth[:3], keyframes={119: truth[119]})
    forwards = fantrack.track(frames, truth[:3]).points
    backward = fantrack.track(frames[::-1], truth[119]).points[::-1]
    # (Beyond the smoothing around the placements, each run is the one-way run.)
    mid = slice(3 + 11, 119 - 11)
    apart = np.hypot(*(forwards[mid] - backward[mid]).transpose(2, 0, 1))
    one = np.isfinite(forwards[mid, :, 0]) != np.isfinite(backward[mid, :, 0])
    np.testing.assert_allclose(r.disagreement[mid], np.where(one, np.inf, apart), atol=1e-9)
    assert not np.isnan(r.disagreement[3:119]).any()
    assert np.isnan(r.disagreement[:3]).all() and np.isnan(r.disagreement[119]).all()
    flags = flagged(r.status, r.confidence, r.points, r.disagreement)
    disputed = flags == "disputed"
    assert disputed.any() and np.all(r.disagreement[disputed] > DISPUTED_BEYOND)
    plain = flagged(r.status, r.confidence, r.points)
    assert np.array_equal(flags != "", (plain != "") | disputed)       # the weakest flag
    assert "disputed" in flag_summary(r.status, r.confidence, r.points, "run", r.disagreement)
    # Kept in result.npz; a run tracked one way has none.
    import tempfile, os
    path = os.path.join(tempfile.mkdtemp(), "r.npz")
    r.save(path)
    back, _ = fantrack.Result.load(path)
    np.testing.assert_array_equal(back.disagreement, r.disagreement)
    assert np.isnan(fantrack.track(frames[:10], truth[:3]).disagreement).all()


def test_a_correction_and_a_retrack_settle_the_dispute_where_they_change_the_point(tmp_path):
    from fantrack.io.framestore import open_store
    from fantrack.review.edits import Change, EditModel
    from fantrack.tracking.retrack import result_from
    seq = synthetic.runner(length=600, seed=0)
    frames, truth = seq.frames[:120], seq.points[:120]
    np.save(tmp_path / "f.npy", frames)
    r = fantrack.track(frames, truth[:3], keyframes={119: truth[119]})
    t, j = [int(k) for k in np.argwhere(r.disagreement[3:119] > 8.0)[0]]
    t += 3
    model = EditModel()
    model.load(r)
    model.move(j, t, *map(float, truth[t, j]))
    assert np.isnan(model.arrays["disagreement"][t, j])
    with open_store(str(tmp_path / "f.npy")) as store:
        patch = fantrack.retrack(result_from(model.arrays, r), store, j, t)
    model.commit(Change("re-track", [patch]))
    if patch.n_frames:
        assert np.isnan(model.arrays["disagreement"][patch.start:patch.stop, j]).all()
    model.undo()
    model.undo()
    np.testing.assert_array_equal(model.arrays["disagreement"], r.disagreement)


def test_a_keyframe_whose_window_leaves_the_frame_is_refused_before_tracking():
    seq = _runner(length=30)
    placed = np.full((7, 2), NAN)
    placed[3] = (1.0, 50.0)
    done = []
    with pytest.raises(ValueError, match=r"'wrist' in frame 20 .* window leaves"):
        fantrack.track(seq.frames, seq.points[:3], keyframes={20: placed}, progress=done.append)
    assert done == []                               # nothing tracked before the refusal


def test_a_keyframe_next_to_the_start_leaves_no_stretch_to_solve():
    seq = _runner(length=20)
    r = fantrack.track(seq.frames, seq.points[:3], keyframes={3: seq.points[3]})
    assert np.all(r.status[3] == Status.MANUAL) and np.array_equal(r.points[3], seq.points[3])
    assert np.isnan(r.disagreement).all()
