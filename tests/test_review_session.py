"""The review's state (fantrack.review.session) and re-tracking
(fantrack.tracking.retrack): changes, undo and redo, versions, saving, re-tracking
against ground truth."""
import csv
import json
import os

import numpy as np
import pytest

from fantrack import InputError, InputTypeError, Result, Status
from fantrack.io.framestore import open_store
from fantrack.tracking.retrack import REJOIN_FRAMES, apply_patch, result_arrays, result_from, retrack
from fantrack.review.edits import Conflict
from fantrack.review.files import AUTOSAVE
from fantrack.review.flags import flagged
from fantrack.review.session import Busy, ReviewSession

from review_runs import SLIP_AT, SLIP_POINT, SLIP_PX, slipped_run, tracked_run


@pytest.fixture
def slipped(tmp_path):
    return slipped_run(str(tmp_path))


def read_points_csv(path):
    with open(path, newline="") as fh:
        return {(int(r["frame"]), r["point"]): r for r in csv.DictReader(fh)}


def errors(points, truth):
    return np.hypot(*(points - truth).T)


def test_the_slip_is_flagged_and_nothing_before_it(slipped):
    run, seq = slipped
    session = ReviewSession.of_run(run)
    j = session.names.index(SLIP_POINT)
    flags = flagged(session.arrays["status"], session.arrays["confidence"],
                    session.arrays["points"])
    assert set(flags[SLIP_AT:, j]) == {"doubtful"}
    assert "" == "".join(flags[3:SLIP_AT, j])


def test_a_correction_and_a_retrack_forward_bring_the_point_back(slipped):
    run, seq = slipped
    session = ReviewSession.of_run(run)
    j = session.names.index(SLIP_POINT)
    before = session.arrays["points"].copy()
    assert errors(before[SLIP_AT:, j], seq.points[SLIP_AT:, j]).min() > SLIP_PX - 1
    x, y = seq.points[SLIP_AT, j]
    v = session.move(0, SLIP_AT, SLIP_POINT, float(x), float(y))
    assert v == 1 and session.dirty
    assert session.arrays["status"][SLIP_AT, j] == Status.MANUAL
    assert session.arrays["confidence"][SLIP_AT, j] == 1.0
    job = session.retrack(v, SLIP_AT, SLIP_POINT)
    session.wait(60)
    assert job.state == "done", job.message
    after = session.arrays["points"]
    err = errors(after[SLIP_AT + 1:, j], seq.points[SLIP_AT + 1:, j])
    assert np.median(err) < 1.5 and np.percentile(err, 90) < 3.0
    # nothing else moved: every other point, and the frames before the correction
    others = [k for k in range(len(session.names)) if k != j]
    np.testing.assert_array_equal(after[:, others], before[:, others])
    np.testing.assert_array_equal(after[:SLIP_AT, j], before[:SLIP_AT, j])
    assert "re-track ankle forward from frame 24" in session.state()["undo"]
    # The page's message says how far it went and what is left to look at.
    left = int(np.count_nonzero(flagged(session.arrays["status"], session.arrays["confidence"],
                                        session.arrays["points"])[:, j] != ""))
    assert job.message.startswith("re-track ankle forward from frame 24: ")
    assert job.message.endswith(f"; ankle: {left if left else 'no'} frame"
                                f"{'' if left == 1 else 's'} still flagged")


def test_undo_and_redo_walk_back_and_forth_through_the_changes(slipped):
    run, seq = slipped
    session = ReviewSession.of_run(run)
    start = result_arrays(session.result)
    v = session.move(0, 30, "knee", 100.0, 120.0)
    v = session.remove(v, 31, "knee")
    j = session.names.index("knee")
    assert np.isnan(session.arrays["points"][31, j]).all()
    assert session.arrays["status"][31, j] == Status.LOST
    v = session.undo(v)
    assert session.arrays["status"][31, j] == start["status"][31, j]
    assert session.state()["redo"] == "remove knee in frame 31"
    v = session.undo(v)
    for name in start:
        np.testing.assert_array_equal(session.arrays[name], start[name])
    assert not session.dirty
    v = session.redo(session.redo(v))
    assert session.arrays["points"][30, j].tolist() == [100.0, 120.0]
    assert session.arrays["status"][31, j] == Status.LOST
    # a new change after undo drops what could be redone
    v = session.undo(v)
    v = session.move(v, 5, "head", 50.0, 50.0)
    assert session.state()["redo"] is None
    with pytest.raises(InputError, match="nothing to redo"):
        session.redo(v)


def test_a_change_from_a_stale_version_is_refused(slipped):
    run, _ = slipped
    session = ReviewSession.of_run(run)
    v = session.move(0, 10, "hip", 50.0, 60.0)
    with pytest.raises(Conflict, match="changed since version 0"):
        session.move(0, 11, "hip", 51.0, 61.0)     # another tab still on version 0
    assert session.version == v
    j = session.names.index("hip")
    assert session.arrays["status"][11, j] != Status.MANUAL


@pytest.mark.parametrize("call, message", [
    (lambda s: s.move(0, 10, "nose", 1.0, 1.0), "the points are head"),
    (lambda s: s.move(0, 48, "hip", 1.0, 1.0), "frames are 0 to 47"),
    (lambda s: s.move(0, -1, "hip", 1.0, 1.0), "frames are 0 to 47"),
    (lambda s: s.move(0, 10, "hip", 1e9, 1.0), "outside the frame"),
    (lambda s: s.move(0, 10, "hip", float("nan"), 1.0), "finite"),
    (lambda s: s.move(0, 10, True, 1.0, 1.0), "the points are"),
    (lambda s: s.move(0, 1.5, "hip", 1.0, 1.0), "frames are"),
    (lambda s: s.undo(0), "nothing to undo"),
    (lambda s: s.retrack(0, 10, "hip", direction="sideways"), "'forward' or 'backward'"),
    (lambda s: s.cancel(), "no job is running"),
])
def test_bad_changes_are_refused_naming_what_is_wrong(slipped, call, message):
    session = ReviewSession.of_run(slipped[0])
    with pytest.raises(InputError, match=message):
        call(session)
        session.wait(30)
        raise InputError(session.job.message)      # a job's own refusal
    assert session.version in (0, 1)


def test_wrong_types_are_type_errors(slipped):
    session = ReviewSession.of_run(slipped[0])
    with pytest.raises(InputTypeError, match="x must be a number"):
        session.move(0, 3, "hip", "12", 4.0)
    with pytest.raises(InputTypeError, match="version must be an integer"):
        session.move("0", 3, "hip", 12.0, 4.0)


def test_saving_writes_the_corrections_and_edits_and_keeps_the_runs_settings(slipped):
    run, seq = slipped
    info_before = json.load(open(os.path.join(run, "result.json")))
    rows_before = read_points_csv(os.path.join(run, "points.csv"))
    session = ReviewSession.of_run(run)
    v = session.move(0, 30, "knee", 101.25, 120.5)
    v = session.move(v, 31, "knee", 102.0, 121.0)
    v = session.undo(v)                                 # an undone edit is not recorded
    job = session.save(v)
    session.wait(60)
    assert job.state == "done", job.message
    assert not session.dirty and not os.path.exists(os.path.join(run, AUTOSAVE))
    rows = read_points_csv(os.path.join(run, "points.csv"))
    changed = {k for k in rows if rows[k] != rows_before[k]}
    assert changed == {(30, "knee")}
    assert rows[30, "knee"]["status"] == "manual"
    assert (rows[30, "knee"]["x"], rows[30, "knee"]["y"]) == ("101.25", "120.5")
    with open(os.path.join(run, "edits.csv"), newline="") as fh:
        edits = list(csv.DictReader(fh))
    assert len(edits) == 1
    assert (edits[0]["frame"], edits[0]["point"], edits[0]["new_x"], edits[0]["new_y"]) == \
        ("30", "knee", "101.25", "120.5")
    assert float(edits[0]["old_x"]) == float(rows_before[30, "knee"]["x"])
    info = json.load(open(os.path.join(run, "result.json")))
    assert info["fps"] == info_before["fps"] == 100.0
    assert info["input_path"] == info_before["input_path"]
    assert info["edits"] == 1 and "edits.csv" in info["files"]
    saved, _ = Result.load(os.path.join(run, "result.npz"))
    np.testing.assert_array_equal(saved.points, session.arrays["points"])
    # a second review adds its edits to the first's
    again = ReviewSession.of_run(run)
    assert again.state()["edits"] == 1
    again.move(0, 40, "head", 10.0, 10.0)
    again.save(1)
    again.wait(60)
    with open(os.path.join(run, "edits.csv"), newline="") as fh:
        assert [r["frame"] for r in csv.DictReader(fh)] == ["30", "40"]


def test_a_run_rewritten_by_someone_else_is_not_overwritten(slipped):
    run, _ = slipped
    first, second = ReviewSession.of_run(run), ReviewSession.of_run(run)
    first.move(0, 10, "hip", 50.0, 60.0)
    first.save(1)
    assert first.wait(60).state == "done"
    second.move(0, 12, "hip", 52.0, 62.0)
    with pytest.raises(Conflict, match="rewritten by someone else"):
        second.save(1)
    rows = read_points_csv(os.path.join(run, "points.csv"))
    assert rows[10, "hip"]["status"] == "manual" and rows[12, "hip"]["status"] != "manual"


def test_unsaved_changes_come_back_when_the_run_is_opened_again(slipped):
    run, _ = slipped
    session = ReviewSession.of_run(run)
    session.move(0, 10, "hip", 50.0, 60.0)
    session.store.close()                 # the server stopped without saving
    assert os.path.isfile(os.path.join(run, AUTOSAVE))
    with pytest.warns(UserWarning, match="restored 1 unsaved edits"):
        again = ReviewSession.of_run(run)
    j = again.names.index("hip")
    assert again.arrays["points"][10, j].tolist() == [50.0, 60.0] and again.dirty
    again.undo(again.version)             # undo drops them
    assert not again.dirty and not os.path.exists(os.path.join(run, AUTOSAVE))


def test_an_autosave_older_than_the_run_is_left_alone(slipped):
    run, seq = slipped
    session = ReviewSession.of_run(run)
    session.move(0, 10, "hip", 50.0, 60.0)
    os.utime(os.path.join(run, "result.npz"), ns=(1, 1))     # the run was written since
    with pytest.warns(UserWarning, match="left there, not applied"):
        again = ReviewSession.of_run(run)
    assert not again.dirty and os.path.isfile(os.path.join(run, AUTOSAVE))


def test_a_busy_session_refuses_changes_until_its_job_ends(slipped, monkeypatch):
    import threading
    import fantrack.review.session as rs
    release = threading.Event()
    real = rs.retrack_refitted

    def slow(*args, **kwargs):
        release.wait(30)
        return real(*args, **kwargs)
    monkeypatch.setattr(rs, "retrack_refitted", slow)
    session = ReviewSession.of_run(slipped[0])
    session.retrack(0, 10, "hip")
    with pytest.raises(Busy, match="re-track forward is running"):
        session.move(0, 11, "hip", 1.0, 1.0)
    with pytest.raises(Busy):
        session.save(0)
    release.set()
    assert session.wait(60).state == "done"
    session.move(session.version, 11, "hip", 1.0, 1.0)


def test_a_run_without_its_input_asks_for_it(slipped, tmp_path):
    run, _ = slipped
    os.rename(os.path.join(os.path.dirname(run), "frames.npy"), str(tmp_path / "moved.npy"))
    with pytest.raises(InputError, match="not there any more; give it with --video"):
        ReviewSession.of_run(run)
    assert ReviewSession.of_run(run, video=str(tmp_path / "moved.npy")).n_frames == 48
    with pytest.raises(InputError, match="no result.npz"):
        ReviewSession.of_run(str(tmp_path))


def test_a_video_shorter_than_the_run_is_refused(slipped, tmp_path):
    short = str(tmp_path / "short.npy")
    np.save(short, np.zeros((10, 512, 512), np.uint8))
    with pytest.raises(InputError, match="has 10 frames, the run 48"):
        ReviewSession.of_run(slipped[0], video=short)


def test_a_new_input_is_tracked_from_the_points_placed(tmp_path):
    from fantrack import synthetic
    seq = synthetic.runner(length=30, seed=9)
    np.save(tmp_path / "in.npy", seq.frames)
    session = ReviewSession.of_input(str(tmp_path / "in.npy"), str(tmp_path / "out"))
    assert session.state()["mode"] == "place" and session.tracks()["points"] == []
    with pytest.raises(InputError, match="no run to change yet"):
        session.move(0, 0, "head", 1.0, 1.0)
    with pytest.raises(InputError, match="names must differ"):
        session.start_tracking({"a": [1, 2], "a ": [3, 4]})
    placed = {n: [float(x), float(y)] for n, (x, y) in zip(seq.names, seq.points[0])}
    job = session.start_tracking(placed)
    assert session.wait(120).state == "done", job.message
    assert session.mode == "review" and session.names == tuple(seq.names)
    err = errors(session.arrays["points"][:, 0], seq.points[:, 0])
    assert np.median(err) < 2.0
    files = json.load(open(tmp_path / "out" / "result.json"))["files"]
    assert {"points.csv", "result.npz", "overlay.mp4"} <= set(files)
    # checked by round trips as `fantrack track` checks a run
    assert np.flatnonzero(np.isfinite(session.arrays["round_trip"]).any(axis=1)).tolist() == [9, 29]


def test_a_placed_runs_job_names_each_pass_it_is_in():
    import threading
    from types import SimpleNamespace
    from fantrack.review.placing import StoreSource
    job = SimpleNamespace(kind="tracking", cancel=threading.Event(), seen=[])
    job.progress = lambda done, total: job.seen.append((job.kind, done, total))
    store = SimpleNamespace(description="frames", frames=lambda *a, **k: iter(()))
    source = StoreSource(store, job, 10, 35, [(10, "tracking backwards"),
                                              (25, "checking round trips")])
    for done in (10, 11, 25, 26, 35):
        source.progress(done)
    assert job.seen == [("tracking", 10, 35), ("tracking backwards", 11, 35),
                        ("tracking backwards", 25, 35), ("checking round trips", 26, 35),
                        ("checking round trips", 35, 35)]
    list(source)
    assert job.kind == "writing files"


# ------------------------------------------------------------------ retrack
def test_retracking_stops_before_the_next_point_placed_by_hand(slipped):
    run, seq = slipped
    result, _ = Result.load(os.path.join(run, "result.npz"))
    arrays = result_arrays(result)
    j = result.names.index(SLIP_POINT)
    for t in (SLIP_AT, 36):
        arrays["points"][t, j] = seq.points[t, j]
        arrays["status"][t, j] = Status.MANUAL
    run_result = result_from(arrays, result)
    with open_store(os.path.join(os.path.dirname(run), "frames.npy")) as store:
        patch = retrack(run_result, store, SLIP_POINT, SLIP_AT)
        assert (patch.start, patch.stop, patch.reason) == (SLIP_AT + 1, 36, "manual")
        limited = retrack(run_result, store, j, SLIP_AT, limit=4)
        assert (limited.start, limited.stop, limited.reason) == (SLIP_AT + 1, SLIP_AT + 5, "limit")
        back = retrack(run_result, store, j, 36, direction="backward")
        assert back.stop == 36 and back.start > SLIP_AT and back.reason == "manual"
        with pytest.raises(InputError, match="no position in frame"):
            arrays["points"][5, j] = np.nan
            retrack(result_from(arrays, result), store, j, 5)


def test_a_retrack_is_pulled_by_the_points_other_placements_nearest_last(slipped, monkeypatch):
    # A limb looks different at each phase of its movement: the re-track's
    # matches are pulled by every window where the point was placed, not
    # only by the correction's.
    from fantrack.tracking.pointstate import EARLIER_ANCHORS
    from fantrack.tracking.tracker import Tracker
    run, seq = slipped
    result, _ = Result.load(os.path.join(run, "result.npz"))
    arrays = result_arrays(result)
    j = result.names.index(SLIP_POINT)
    placed = [4, 6, 8, 10, 12, 14, 16, 18, 20, SLIP_AT, 40]
    for t in placed:
        arrays["points"][t, j] = seq.points[t, j]
        arrays["status"][t, j] = Status.MANUAL
    recalled = []
    remember = Tracker._remember

    def spy(self, k, index, frame, xy):
        recalled.append((k, index, tuple(xy)))
        remember(self, k, index, frame, xy)

    monkeypatch.setattr(Tracker, "_remember", spy)
    with open_store(os.path.join(os.path.dirname(run), "frames.npy")) as store:
        retrack(result_from(arrays, result), store, j, SLIP_AT)
    # Of the others (frames 0-2 too), the EARLIER_ANCHORS nearest, the nearest last.
    others = sorted((t for t in [0, 1, 2] + placed if t != SLIP_AT),
                    key=lambda t: abs(t - SLIP_AT))[:EARLIER_ANCHORS]
    assert [index for _, index, _ in recalled] == others[::-1]
    assert all(k == 0 for k, _, _ in recalled)                # the point is the run's first
    assert all(xy == tuple(arrays["points"][t, j]) for _, t, xy in recalled)


def test_retracking_backward_ends_where_it_rejoins_the_old_track(tmp_path):
    run, seq = tracked_run(str(tmp_path))
    result, _ = Result.load(os.path.join(run, "result.npz"))
    p90 = [np.percentile(errors(result.points[3:, k], seq.points[3:, k]), 90)
           for k in range(len(result.names))]
    j = int(np.argmin(p90))
    assert p90[j] < 2.0            # the point tracked best: there is nothing to mend
    with open_store(str(tmp_path / "frames.npy")) as store:
        patch = retrack(result, store, j, 40, direction="backward")
    assert patch.reason == "rejoined" and patch.n_frames < REJOIN_FRAMES + 2
    arrays = result_arrays(result)
    undo = apply_patch(arrays, patch)
    apply_patch(arrays, undo)
    for name in arrays:
        np.testing.assert_array_equal(arrays[name], getattr(result, name))


def test_the_demo_run_is_reviewed_and_saved_with_its_frames_kept(tmp_path):
    from fantrack.cli import main
    out = str(tmp_path / "demo")
    assert main(["demo", "--out", out, "--frames", "20", "--quiet", "--no-pictures"]) == 0
    session = ReviewSession.of_run(out)             # its frames are its own input.mkv
    assert session.store.description.endswith("input.mkv") and session.n_frames == 20
    session.move(0, 10, "hip", 200.0, 300.0)
    session.save(1)
    assert session.wait(60).state == "done"
    assert os.path.isfile(os.path.join(out, "input.mkv"))
    assert "input.mkv" in json.load(open(os.path.join(out, "result.json")))["files"]
    # tracking the demo's own frames again into its folder keeps them too
    assert main(["track", os.path.join(out, "input.mkv"), "--init", os.path.join(out, "points.csv"),
                 "--out", out, "--quiet", "--no-pictures"]) == 0
    assert os.path.isfile(os.path.join(out, "input.mkv"))
    assert not os.path.exists(os.path.join(out, "edits.csv"))     # they were the old run's


def test_the_page_can_fetch_only_what_each_change_touched(slipped):
    run, seq = slipped
    session = ReviewSession.of_run(run)
    v = session.move(0, 30, "knee", 100.0, 120.0)
    v = session.remove(v, 31, "hip")
    assert session.changes_since(0) == {"version": 2, "spans": [["knee", 30, 31],
                                                                 ["hip", 31, 32]]}
    assert session.changes_since(1)["spans"] == [["hip", 31, 32]]
    assert session.changes_since(2)["spans"] == []
    v = session.undo(v)
    assert session.changes_since(2)["spans"] == [["hip", 31, 32]]
    job = session.retrack(v, SLIP_AT, SLIP_POINT)
    session.wait(60)
    (name, start, stop), = session.changes_since(v)["spans"]
    assert (name, start) == (SLIP_POINT, SLIP_AT + 1) and stop > start, job.message
    part = session.tracks(SLIP_POINT, start, stop)
    j = session.names.index(SLIP_POINT)
    assert part["start"] == start and len(part["points"]) == 1
    assert part["points"][0]["x"] == [round(float(x), 2) for x in
                                      session.arrays["points"][start:stop, j, 0]]
    assert session.changes_since(session.version + 5)["spans"] is None     # unknown: all
    with pytest.raises(InputError, match="frames 0 to 48"):
        session.tracks("knee", 0, 49)
    with pytest.raises(InputError, match="before start"):
        session.tracks("knee", 9, 3)


def test_the_first_tracking_of_a_new_input_can_be_cancelled(tmp_path, monkeypatch):
    import fantrack.run as rs              # where every run's tracking is called
    from fantrack import synthetic
    seq = synthetic.runner(length=40, seed=9)
    np.save(tmp_path / "in.npy", seq.frames)
    session = ReviewSession.of_input(str(tmp_path / "in.npy"), str(tmp_path / "out"))
    real = rs.track

    def cancelled_at_frame_10(frames, init, progress, **kwargs):
        def on(done):
            if done == 10:
                session.cancel()
            progress(done)
        return real(frames, init, progress=on, **kwargs)
    monkeypatch.setattr(rs, "track", cancelled_at_frame_10)
    session.start_tracking({n: [float(x), float(y)] for n, (x, y) in zip(seq.names, seq.points[0])})
    job = session.wait(60)
    assert job.state == "cancelled" and job.message == "tracking cancelled; nothing written"
    assert session.mode == "place" and not (tmp_path / "out" / "result.npz").exists()


def test_a_point_that_jumps_away_from_its_neighbours_is_flagged_strayed():
    """Three points placed in frame 0; in frames 1-2 the third moves 20 px
    away from both others while it matches confidently: strayed. The first
    two keep their distance to each other, so each vouches for the other."""
    pts = np.array([[[50.0, 50.0], [60.0, 50.0], [50.0, 60.0]],
                    [[51.0, 50.0], [61.0, 50.0], [51.0, 61.0]],
                    [[52.0, 50.0], [62.0, 50.0], [52.0, 82.0]]])
    status = np.array([[Status.MANUAL] * 3] + [[Status.TRACKED] * 3] * 2, dtype=np.int8)
    conf = np.array([[1.0] * 3, [0.9] * 3, [0.9] * 3])
    flags = flagged(status, conf, pts)
    assert flags[:, 2].tolist() == ["", "", "strayed"]
    assert "" == "".join(flags[:, 0]) == "".join(flags[:, 1])
    # A fourth point outside the frame at the start changes nothing.
    outside = np.concatenate([pts, np.full((3, 1, 2), np.nan)], axis=1)
    status4 = np.concatenate([status, np.full((3, 1), Status.OUT_OF_FRAME, np.int8)], axis=1)
    conf4 = np.concatenate([conf, np.zeros((3, 1))], axis=1)
    assert flagged(status4, conf4, outside)[:, 2].tolist() == ["", "", "strayed"]
    # Neighbours without positions neither vouch for a point nor accuse it.
    alone = pts.copy()
    alone[2, :2] = np.nan
    status[2, :2] = Status.LOST
    assert flagged(status, conf, alone)[2].tolist() == ["lost", "lost", ""]
    # All three placed again in frame 1, the third where it went: distances count from there.
    pts[1, 2] = (51.0, 81.0)
    status[1], conf[1] = Status.MANUAL, 1.0
    assert flagged(status, conf, pts)[:, 2].tolist() == ["", "", ""]
    # The third alone corrected there: its neighbours' distances still count from frame 0.
    status[1, :2], conf[1, :2] = Status.TRACKED, 0.9
    assert flagged(status, conf, pts)[:, 2].tolist() == ["", "", "strayed"]


def test_a_point_whose_likeness_fell_from_its_level_is_flagged_faded():
    """Placed in frame 0: its level is the mean likeness of frames 1-10 (0.9);
    more than FADED_BY below it is faded, matched frames only. Placed again in
    frame 14, the level is measured afresh after it (0.5 there), and a point
    whose likeness was measured in fewer than half of those frames has none."""
    from fantrack.review.flags import FADED_BY, LEVEL_FRAMES, faded, flag_summary
    assert LEVEL_FRAMES == 10
    n = 30
    status = np.full((n, 2), Status.TRACKED, dtype=np.int8)
    status[0] = Status.MANUAL
    likeness = np.full((n, 2), 0.9)
    likeness[0] = np.nan
    likeness[11, 0] = 0.9 - FADED_BY + 0.01         # within the drop
    likeness[12, 0] = 0.9 - FADED_BY - 0.01         # beyond it
    likeness[13, 0] = np.nan                        # not measured: not faded
    status[14, 0], likeness[14, 0] = Status.MANUAL, np.nan
    likeness[15:25, 0] = 0.5                        # the new level
    likeness[25, 0] = 0.5 - FADED_BY - 0.01
    status[26, 0] = Status.PREDICTED                # unmatched: lost, not faded
    likeness[26:, 0] = 0.0
    likeness[1:7, 1] = np.nan                       # 4 of 10 measured: no level
    likeness[20:, 1] = 0.1
    got = faded(status, likeness)
    assert np.flatnonzero(got[:, 0]).tolist() == [12, 25, 27, 28, 29]
    assert not got[:, 1].any()
    conf = np.where(status == Status.MANUAL, 1.0, 0.9)
    flags = flagged(status, conf, likeness=likeness)
    assert flags[12, 0] == "faded" and flags[26, 0] == "lost"
    # A doubtful match is flagged as doubtful, whatever its likeness did.
    conf[12, 0] = 0.3
    assert flagged(status, conf, likeness=likeness)[12, 0] == "doubtful"
    assert "faded 4" in flag_summary(status, conf, np.zeros((n, 2, 2)), "run",
                                     likeness=likeness)


def test_a_stretch_where_its_body_holds_a_point_is_flagged_held_where_it_starts():
    """Matched positions whose likeness was not measured (moved by the body:
    NaN) are flagged at the first frame of each stretch of them only; a
    placement, a prediction or a measured frame ends a stretch."""
    from fantrack.review.flags import flag_summary, held
    n = 12
    status = np.full((n, 2), Status.TRACKED, dtype=np.int8)
    status[0] = Status.MANUAL
    likeness = np.full((n, 2), 0.9)
    likeness[0] = np.nan
    likeness[2:5, 0] = np.nan                       # held in 2-4
    likeness[6:8, 0] = np.nan                       # and 6-9, a prediction in 8
    status[8, 0] = Status.PREDICTED
    likeness[8:10, 0] = np.nan
    likeness[10:, 1] = np.nan                       # the other point: from 10 on
    assert np.flatnonzero(held(status, likeness)[:, 0]).tolist() == [2, 6, 9]
    assert np.flatnonzero(held(status, likeness)[:, 1]).tolist() == [10]
    conf = np.where(status == Status.MANUAL, 1.0, 0.9)
    conf[np.isnan(likeness) & (status == Status.TRACKED)] = 0.5    # (even odds)
    conf[8, 0] = 0.06
    flags = flagged(status, conf, likeness=likeness)
    assert flags[:, 0].tolist() == ["", "", "held", "", "", "", "held", "", "lost", "held",
                                    "", ""]
    assert flagged(status, conf)[2, 0] == ""        # (without the likeness: not known)
    assert "held 4" in flag_summary(status, conf, np.zeros((n, 2, 2)), "run",
                                    likeness=likeness)


def test_a_backward_retrack_keeps_the_old_frames_that_look_more_like_the_point(tmp_path):
    """The runner's wrist at low contrast, corrected in frame 36 and re-tracked
    backwards: followed back to the start, the new track leaves the wrist near
    frame 28 for the shirt's edge (35-44 px off where the old one is within
    2.5 px). It takes over only the frames where it looks more like the wrist."""
    from fantrack import synthetic, track
    seq = synthetic.runner(length=120, seed=1, contrast=0.4)
    run = track(seq.frames, seq.points[:3], names=seq.names)
    np.save(tmp_path / "frames.npy", seq.frames)
    j = seq.names.index("wrist")
    arrays = result_arrays(run)
    arrays["points"][36, j] = seq.points[36, j]
    arrays["status"][36, j], arrays["confidence"][36, j] = Status.MANUAL, 1.0
    with open_store(str(tmp_path / "frames.npy")) as store:
        patch = retrack(result_from(arrays, run), store, j, 36, direction="backward")
    assert patch.reason == "kept" and patch.stop == 36 and 20 < patch.start < 36
    new = errors(patch.values["points"], seq.points[patch.start:36, j])
    old = errors(run.points[3:36, j], seq.points[3:36, j])
    assert new.max() < 4.0 and old.max() < 4.0


class _StoreWithAGap:
    """A frame store over an array whose frame ``gap`` cannot be decoded."""

    def __init__(self, frames, gap):
        self._frames, self._gap = frames, gap
        self.n_frames, self.description = len(frames), "frames with a gap"

    def frame(self, index, grey=True):
        return None if index == self._gap else self._frames[index]

    def frames(self, start, stop, step=1, grey=True):
        return (self.frame(t) for t in range(start, stop, step))


def test_a_retrack_over_a_frame_that_cannot_be_decoded_goes_on_past_it():
    from fantrack import synthetic, track
    seq = synthetic.runner(length=40, seed=2)
    run = track(seq.frames, seq.points[:3], names=seq.names)
    j = seq.names.index("knee")
    arrays = result_arrays(run)
    arrays["points"][20, j] = seq.points[20, j]
    arrays["status"][20, j], arrays["confidence"][20, j] = Status.MANUAL, 1.0
    patch = retrack(result_from(arrays, run), _StoreWithAGap(seq.frames, 25), j, 20)
    assert patch.start == 21 and patch.stop > 25
    assert patch.values["status"][25 - 21] == Status.NO_FRAME


def test_a_retrack_that_strays_and_comes_back_keeps_the_old_frames_between(tmp_path,
                                                                            monkeypatch):
    """A re-track that is right after the correction, strays 12 px for frames
    16-20 and comes back takes over the frames where it is right (where the old
    track slipped, 11-13 and 25-28) and leaves the old ones where it strayed:
    one path through both, not one crossover."""
    from fantrack import synthetic, track
    from fantrack.tracking import retrack as retrack_module
    seq = synthetic.runner(length=40, seed=3)
    np.save(tmp_path / "frames.npy", seq.frames)
    run = track(seq.frames, seq.points[:3], names=seq.names)
    j = seq.names.index("knee")
    arrays = result_arrays(run)
    arrays["points"][3:40, j] = seq.points[3:40, j]           # the old track: right...
    arrays["points"][11:14, j] += (9.0, 0.0)                  # ...but where it slipped
    arrays["points"][25:29, j] += (9.0, 0.0)                  # (twice)
    arrays["points"][10, j] = seq.points[10, j]
    arrays["status"][10, j], arrays["confidence"][10, j] = Status.MANUAL, 1.0
    old = result_from(arrays, run)
    def straying(result, store, jj, frame, end, step, lead, reason, progress, cancelled, likeness):
        # The re-track's frames, as a one-point run after its lead-in rows.
        n, first = end - frame - 1, len(lead)
        points = np.full((first + n, 1, 2), np.nan)
        points[:first, 0] = lead
        points[first:, 0] = seq.points[frame + 1:end, jj]
        points[first + 5:first + 10, 0] += (0.0, 12.0)        # frames 16-20
        for k, t in enumerate(range(frame + 1, end)):
            likeness.add(store.frame(t), result.points[t, jj], points[first + k, 0])
        ones = np.ones((first + n, 1))
        new = Result(points=points, status=np.full((first + n, 1), Status.TRACKED,
                                                  np.int8),
                    phi=ones, score=ones, names=(result.names[jj],),
                    params=result.params, reference_phi=ones, confidence=ones)
        return new, n, reason

    monkeypatch.setattr(retrack_module, "_track_span", straying)
    with open_store(str(tmp_path / "frames.npy")) as store:
        patch = retrack(old, store, j, 10, direction="forward")
    got = np.array(arrays["points"][:, j])
    got[patch.start:patch.stop] = patch.values["points"]
    assert errors(got[11:14], seq.points[11:14, j]).max() < 0.5        # the slips mended
    assert errors(got[25:29], seq.points[25:29, j]).max() < 0.5
    assert np.array_equal(got[16:21], seq.points[16:21, j])             # the old frames kept


@pytest.mark.parametrize("keyframes, message", [
    ({"0": {"head": [10, 10]}}, "frame 0 is the start's"),
    ({"99": {"head": [10, 10]}}, "frames are 0 to"),
    ({"x": {"head": [10, 10]}}, "not a frame number"),
    ({"5": {"tail": [10, 10]}}, "not placed on frame 0"),
    ({"5": {"head": [10, 10, 3]}}, r"\[x, y\]"),
    ({"5": {"head": [1e6, 10]}}, "outside the frame"),
    ({"5": {}}, "object"),
    ([5], "object"),
])
def test_later_placements_that_cannot_be_used_are_refused_before_tracking(tmp_path, keyframes,
                                                                           message):
    np.save(tmp_path / "clip.npy", np.zeros((8, 40, 50), np.uint8))
    session = ReviewSession.of_input(str(tmp_path / "clip.npy"), str(tmp_path / "run"))
    try:
        with pytest.raises(InputError, match=message):
            session.start_tracking({"head": [20, 20]}, keyframes=keyframes)
        assert session.mode == "place" and not os.path.exists(tmp_path / "run" / "result.json")
    finally:
        session.store.close()


def _body_with_a_covered_point(n=40):
    """A textured body that moves 2 px a frame right and, from frame 15, 2 px
    a frame down; points a, b and c on it, c covered by a flat patch in frames
    12-22 (its window cannot be matched there)."""
    import cv2
    rng = np.random.default_rng(5)
    texture = cv2.GaussianBlur(rng.normal(0.0, 1.0, (400, 460)), (0, 0), 2.0)
    texture = np.clip(128 + 60 * texture / texture.std(), 0, 255)
    start = np.array([(80.0, 70.0), (110.0, 70.0), (95.0, 100.0)])
    frames, truth = [], []
    for t in range(n):
        shift = np.array((2.0 * t, 0.0)) if t <= 14 else np.array((28.0, 2.0 * (t - 14)))
        dx, dy = int(shift[0]), int(shift[1])
        frame = texture[100 - dy:300 - dy, 100 - dx:360 - dx].copy()
        if 12 <= t <= 22:
            x, y = (start[2] + shift).astype(int)
            frame[y - 10:y + 11, x - 10:x + 11] = 128.0
        frames.append(frame.astype(np.uint8))
        truth.append(start + shift)
    return np.array(frames), np.array(truth)


@pytest.mark.parametrize("grouped", [True, False])
def test_a_point_of_a_group_is_retracked_with_its_group(tmp_path, grouped):
    """Point c slipped 12 px from frame 6 on and is put back in frame 5. Re-
    tracked with its group, the body carries it through the frames where it
    is covered and it is right to the end; alone (no group) its prediction
    leaves it while covered and the re-track stops where the old frames look
    more like it."""
    from fantrack import Params, track
    frames, truth = _body_with_a_covered_point()
    np.save(tmp_path / "frames.npy", frames)
    params = Params(groups=(("a", "b", "c"),) if grouped else ())
    run = track(frames, truth[:3], params=params, names=["a", "b", "c"])
    arrays = result_arrays(run)
    arrays["points"][6:, 2] = truth[6:, 2] + (12.0, 0.0)
    arrays["status"][6:, 2] = Status.TRACKED
    arrays["points"][5, 2] = truth[5, 2]
    arrays["status"][5, 2], arrays["confidence"][5, 2] = Status.MANUAL, 1.0
    others = arrays["points"][:, :2].copy()
    with open_store(str(tmp_path / "frames.npy")) as store:
        patch = retrack(result_from(arrays, run), store, 2, 5)
    new = errors(patch.values["points"], truth[patch.start:patch.stop, 2])
    if grouped:
        assert (patch.start, patch.stop, patch.reason) == (6, 40, "end")
        assert new.max() < 1.0
        assert Status.PREDICTED in patch.values["status"][12 - 6:23 - 6]     # (carried)
    else:
        assert patch.stop < 25 and new.max() > 8.0
    _ = apply_patch(arrays, patch)
    np.testing.assert_array_equal(arrays["points"][:, :2], others)     # only c changed


def test_the_page_shows_the_checked_confidence_of_a_checked_run():
    import fantrack
    from fantrack import synthetic
    from fantrack.review.views import tracks
    seq = synthetic.runner(length=45, seed=5)
    run = fantrack.check_round_trip(fantrack.track(seq.frames, seq.points[:3], names=seq.names),
                                    seq.frames)
    arrays = result_arrays(run)
    shown = tracks(run.names, arrays, range(len(run.names)), 0, run.n_frames)
    for j, point in enumerate(shown):
        assert point["confidence"] == [round(float(c), 3) for c in run.checked_confidence[:, j]]
    assert not np.allclose(run.checked_confidence, run.confidence)
    # the flags stay with the run's own confidence
    assert [p["flag"] for p in shown] == flagged(
        run.status, run.confidence, run.points, run.disagreement, run.reference_phi,
        run.round_trip).T.tolist()
