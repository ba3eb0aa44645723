"""The compiled common frame (``_lean.LeanStep``): the same step as
``step_points``, the same decisions and state changes as the tracker's own
judging of a frame, and the same tracking results with it as without it."""
import functools

import numpy as np
import pytest

import fantrack
from fantrack import Params, Status, Tracker, _frames, synthetic
from fantrack.record import FrameRecord, NSets
from fantrack.matching.engines import StepOutcome, make_matcher
from fantrack.tracking.pointstate import PointStates

DTYPES = (np.uint8, np.uint16, np.float32, np.float64)


def _frame(rng, shape, dtype):
    import cv2
    f = cv2.GaussianBlur(rng.uniform(0, 250, shape), (0, 0), 1.2)
    return f.astype(dtype)


def _case(rng, dtype, params):
    """Random point states, the last m frames' positions and a frame, as a
    tracker's step would see them (some points not searched, some doubted)."""
    u, v = params.u, params.v
    h, w = (int(s) for s in rng.integers(40, 90, 2))
    frame = _frame(rng, (h, w), dtype)
    n = int(rng.integers(1, 9))
    m = int(rng.integers(1, 4))
    last = rng.uniform([u + 2, v + 2], [w - 3 - u, h - 3 - v], (n, 2))
    steps = rng.normal(0, 2, (n, m, 2))
    steps[:, -1] = 0
    history = last[:, None, :] - np.cumsum(steps[:, ::-1], axis=1)[:, ::-1]
    history[:, -1] = np.rint(history[:, -1])
    side = (2 * v + 1, 2 * u + 1)
    # Windows cut where the points are (most match well), or noise (most fail).
    x, y = np.rint(last).astype(int).T
    windows = np.stack([frame[b - v:b + v + 1, a - u:a + u + 1] for a, b in zip(x, y)])
    windows = windows.astype(np.float64) + rng.normal(0, 2, windows.shape)
    lost = rng.random(n) < 0.1
    windows[lost] = rng.uniform(0, 250, (int(lost.sum()),) + side)
    references = np.stack([windows, rng.uniform(0, 250, (n,) + side)], axis=1)
    pts = PointStates(windows, rng.uniform(-0.5, 0.5, (n, 2)), references,
                      np.zeros((n, 2, 4 * v + 1, 4 * u + 1)))
    pts.templates = np.ascontiguousarray(windows + rng.normal(0, 5, windows.shape))
    index = 50
    # Each point's motion history: its own last 1..m positions.
    pts.history_from[:] = index - rng.integers(1, m + 1, n)
    off = rng.random(n) < 0.2
    pts.went(off)
    history[off] = np.nan                # (not searched: never read)
    pts.doubted[:] = rng.random(n) < 0.5
    pts.searched_at[:] = index - rng.integers(0, 12, n)
    pts.search_gap[:] = rng.choice([4, 8, 16], n)
    pts.n_predicted[:] = rng.integers(0, 3, n)
    tracked = [np.ascontiguousarray(history[:, k]) for k in range(m)]
    last_status = rng.choice([int(s) for s in Status], n).astype(np.int8)
    strayed = None if rng.random() < 0.1 else (rng.random(n) < 0.05).astype(np.uint8)
    return pts, tracked, frame, index, last_status, strayed


def _expected_step(matcher, pts, tracked, frame, index):
    """step_points on the same inputs, through the matcher's own wrapper."""
    history = np.stack(tracked, axis=1)
    depth = np.clip(index - pts.history_from, 1, 3)
    return matcher.step(pts.templates, pts.anchors, pts.anchor_offsets, pts.references, frame,
                        history, depth, pts.active.copy(), pts.earlier), history, depth


def _common(out, pts, index, strayed, doubt_below):
    """The tracker's rule for a frame it need not judge, restated in NumPy
    (``strayed`` None: the neighbours' finding is not known; without doubt
    it is never asked)."""
    act = pts.active
    if (act & (out.n_keep == 0)).any() or (act & out.near_edge).any():
        return False
    if doubt_below <= 0:
        return True
    if strayed is None:
        return False
    doubtful = act & ((out.confidence < doubt_below) | (strayed > 0))
    goes_on = pts.doubted & (index - pts.searched_at < pts.search_gap)
    return not (doubtful & ~goes_on).any()


@pytest.mark.parametrize("threads", [1, 2])
def test_a_lean_step_steps_as_step_points_and_settles_as_the_tracker(threads):
    rng = np.random.default_rng(41)
    outcomes = {True: 0, False: 0}
    tested = 0
    for case in range(160):
        dtype = DTYPES[case % 4]
        params = Params(u=int(rng.integers(1, 5)), v=int(rng.integers(1, 5)),
                        doubt_below=float(rng.choice([0.0, 0.5, 0.9])),
                        subpixel=["off", "report", "track"][case % 3])
        matcher = make_matcher(params)
        pts, tracked, frame, index, last_status, strayed = _case(rng, dtype, params)
        expected, history, depth = _expected_step(matcher, pts, tracked, frame, index)
        before = {name: getattr(pts, name).copy() for name in
                  ("templates", "n_predicted", "doubted", "searched_at", "search_gap")}
        old_templates = pts.templates
        lean = matcher.lean_step(len(last_status))
        # A frame that tests the neighbours: their finding asked of its record
        # (once it is common but for that), or left to the tracker.
        asked, test = [], None
        if strayed is None and case % 3:
            found = (rng.random(len(last_status)) < 0.05).astype(np.uint8)

            def test(record):
                asked.append(record)
                return found
        common, got = lean.run(pts, tracked, frame, index, threads, last_status, strayed, test)
        if asked:
            assert asked == [got] if common else len(asked) == 1
            strayed = found
        elif test is not None:          # not asked: not common before the finding, or no doubt
            assert not common or params.doubt_below <= 0
            tested += 1
        assert common == _common(expected, pts, index, strayed, params.doubt_below), case
        outcomes[common] += 1
        act = pts.active
        if not common:
            outcome, hist, dep = got
            for name in StepOutcome._fields:
                a, b = getattr(outcome, name), getattr(expected, name)
                if name == "fresh":             # (set only where a point kept rows)
                    a, b = a[expected.n_keep > 0], b[expected.n_keep > 0]
                if name != "rows":
                    assert np.array_equal(a, b, equal_nan=True), (case, name)
            for j in range(len(act)):           # (rows past n_keep are not set)
                assert np.array_equal(outcome.nset(j), expected.nset(j)), case
            assert np.array_equal(hist[act], history[act]) and np.array_equal(dep[act], depth[act])
            assert pts.templates is old_templates        # nothing taken
            for name, values in before.items():
                assert np.array_equal(getattr(pts, name), values), (case, name)
            continue
        record = got
        assert isinstance(record, FrameRecord) and isinstance(record.nsets, NSets)
        for name in ("tracked", "reported", "phi", "score", "reference_phi"):
            assert np.array_equal(getattr(record, name), getattr(expected, name),
                                  equal_nan=True), (case, name)
        assert np.array_equal(record.chosen, expected.best)
        for j in range(len(act)):
            assert (record.nsets[j] is None) == (expected.n_keep[j] == 0)
            if expected.n_keep[j]:
                assert np.array_equal(record.nsets[j], expected.nset(j))
        # Matched points are TRACKED, with their new windows and no prediction;
        # the others keep their status, template and count.
        assert np.array_equal(record.status, np.where(act, np.int8(Status.TRACKED), last_status))
        assert np.array_equal(pts.templates[act], expected.fresh[act])
        assert np.array_equal(pts.templates[~act], before["templates"][~act])
        assert np.array_equal(pts.n_predicted, np.where(act, 0, before["n_predicted"]))
        # Doubt ends where a match is sure (not of low confidence, not strayed).
        if params.doubt_below > 0:
            sure = act & ~((expected.confidence < params.doubt_below) | (strayed > 0))
            assert np.array_equal(pts.doubted, before["doubted"] & ~sure), case
        else:
            assert np.array_equal(pts.doubted, before["doubted"])
    assert min(outcomes.values()) > 30, outcomes     # both kinds of frame, many times


def test_a_lean_step_with_earlier_anchors_pulls_as_step_points():
    rng = np.random.default_rng(5)
    params = Params(u=3, v=3)
    matcher = make_matcher(params)
    for case in range(30):
        pts, tracked, frame, index, last_status, strayed = _case(rng, np.uint8, params)
        n = len(last_status)
        pts.earlier = (rng.uniform(0, 250, (n, 2, 7, 7)), rng.uniform(-0.5, 0.5, (n, 2, 2)),
                       rng.integers(0, 3, n).astype(np.intp))
        expected, _, _ = _expected_step(matcher, pts, tracked, frame, index)
        lean = matcher.lean_step(n)
        common, got = lean.run(pts, tracked, frame, index, 1, last_status, None)
        assert not common
        assert np.array_equal(got[0].reference_phi, expected.reference_phi, equal_nan=True)
        assert np.array_equal(got[0].tracked, expected.tracked, equal_nan=True)


def _good_run(n=3):
    """A LeanStep and run()'s arguments for a common frame: n points at rest on
    a texture, their windows cut there."""
    rng = np.random.default_rng(0)
    params = Params(u=2, v=2)
    frame = _frame(rng, (30, 30), np.uint8)
    window = frame[8:13, 10:15].astype(np.float64)
    windows = np.repeat(window[None], n, axis=0)
    pts = PointStates(windows, np.zeros((n, 2)), np.stack([windows, windows], axis=1),
                      np.zeros((n, 2, 9, 9)))
    tracked = [np.tile([12.0, 10.0], (n, 1)) for k in range(3)]
    args = dict(pts=pts, tracked=tracked, frame=frame, index=10, threads=1,
                last_status=np.zeros(n, np.int8), strayed=np.zeros(n, np.uint8))
    return make_matcher(params).lean_step(n), args


def test_the_good_run_is_a_common_frame():
    lean, args = _good_run()
    common, record = lean.run(**args)
    assert common and np.allclose(record.tracked, [(12, 10)] * 3)


@pytest.mark.parametrize("name, bad, error, match", [
    ("tracked", [], ValueError, "1 to 3 frames"),
    ("tracked", [np.zeros((3, 2))] * 4, ValueError, "1 to 3 frames"),
    ("tracked", [np.zeros((2, 2))] * 3, ValueError, "tracked"),
    ("tracked", [np.zeros((3, 3))] * 3, ValueError, "tracked's second axis"),
    ("tracked", [np.full((3, 2), np.nan)] * 3, ValueError, "finite"),
    ("tracked", [np.zeros((3, 2), np.float32)] * 3, ValueError, "dtype"),
    ("tracked", (np.zeros((3, 2)),) * 3, TypeError, "list"),
    ("frame", np.zeros((4, 30), np.uint8), ValueError, "smaller than"),
    ("frame", np.zeros((30, 30), np.int32), ValueError, "dtype"),
    ("frame", np.zeros((30, 30, 2), np.uint8), ValueError, "2-dimensional"),
    ("frame", np.zeros(30, np.uint8), ValueError, "2-dimensional"),
    ("frame", [[0] * 30] * 30, ValueError, "2-dimensional"),
    ("threads", 0, ValueError, "threads"),
    ("last_status", np.zeros(2, np.int8), ValueError, "last_status"),
    ("last_status", np.zeros(3, np.int64), ValueError, "dtype"),
    ("strayed", np.zeros(4, np.uint8), ValueError, "strayed"),
    ("strayed", np.zeros(3), ValueError, "dtype"),
    ("test", lambda record: np.zeros(2, np.uint8), ValueError, "strayed"),
    ("test", lambda record: 1 / 0, ZeroDivisionError, None),
    ("index", 2 ** 70, OverflowError, None),
])
def test_a_lean_step_checks_what_it_indexes(name, bad, error, match):
    lean, args = _good_run()
    pts = args["pts"]
    templates = pts.templates
    args[name] = bad
    if name == "test":
        args["strayed"] = None          # (a frame that tests the neighbours)
    with pytest.raises(error, match=match):
        lean.run(**args)
    assert pts.templates is templates and not pts.n_predicted.any()     # nothing taken
    lean, args = _good_run()
    assert lean.run(**args)[0] in (True, False)          # and the good case runs


def test_a_lean_step_checks_the_point_states_it_reads():
    lean, args = _good_run()
    pts = args["pts"]
    pts.anchors = np.zeros((3, 7, 7))
    with pytest.raises(ValueError, match="anchors must have shape"):
        lean.run(**args)
    lean, args = _good_run()
    args["pts"].templates = np.zeros((3, 5, 3))
    with pytest.raises(ValueError, match="templates"):
        lean.run(**args)
    lean, args = _good_run()
    args["pts"].references = np.zeros((3, 0, 5, 5))
    with pytest.raises(ValueError, match="references"):
        lean.run(**args)
    with pytest.raises(ValueError, match="n_points"):
        make_matcher(Params()).lean_step(0)


def test_a_refused_state_array_is_never_read_later():
    """An array refused by its check is not kept: the one before it, given
    again, is read (not the refused one); counts of earlier windows changed in
    place are checked every frame (they index)."""
    lean, args = _good_run()
    plain, plain_args = _good_run()               # the same, without the refusal
    good = args["pts"].anchors
    assert lean.run(**args)[0] and plain.run(**plain_args)[0]
    args["pts"].anchors = np.zeros((3, 9, 9))     # refused: a larger window
    with pytest.raises(ValueError, match="anchors"):
        lean.run(**args)
    args["pts"].anchors = good                    # the one taken before, given again
    common, record = lean.run(**args)
    plain_common, plain_record = plain.run(**plain_args)
    assert common and plain_common
    assert np.array_equal(record.tracked, plain_record.tracked)
    assert np.array_equal(record.reference_phi, plain_record.reference_phi)
    pts = args["pts"]
    pts.earlier = (np.zeros((3, 2, 5, 5)), np.zeros((3, 2, 2)), np.ones(3, np.intp))
    lean.run(**args)
    pts.earlier[2][1] = 5                         # beyond the two slots, changed in place
    with pytest.raises(ValueError, match=r"earlier_counts\[1\] = 5"):
        lean.run(**args)


# ------------------------------------------------------------- whole runs
@functools.lru_cache(maxsize=1)
def _scenarios():
    """Runs to track with and without the lean step (made once: the long one
    takes seconds)."""
    runner = synthetic.runner(length=60, seed=3)
    # (The speed benchmark's runner: one point is tracked out of the frame at 188.)
    long = synthetic.runner(length=300, seed=10)
    return {
        "runner": (list(runner.frames), runner.points[:3], Params()),
        "a point out of frame": (list(long.frames), long.points[:3], Params()),
        "presmoothed": (list(runner.frames), runner.points[:3], Params(presmooth=1.0)),
        "16-bit": ([f.astype(np.uint16) * 200 for f in runner.frames], runner.points[:3],
                   Params()),
        "float": ([f.astype(np.float32) / 255 for f in runner.frames], runner.points[:3],
                  Params()),
        "no doubt": (list(runner.frames), runner.points[:3], Params(doubt_below=0.0)),
        "sub-pixel tracking": (list(runner.frames), runner.points[:3],
                               Params(subpixel="track")),
        "one start frame": (list(runner.frames), runner.points[0], Params()),
    }


@pytest.mark.parametrize("name", list(_scenarios()))
def test_tracking_gives_the_same_with_and_without_the_lean_step(name):
    frames, init, params = _scenarios()[name]
    results, common = [], 0
    for lean in (True, False):
        tracker = Tracker(params=params)
        tracker.start(frames[:len(init)] if init.ndim == 3 else frames[0], init)
        if lean:
            assert tracker._lean is not None
            run = tracker._lean.run

            class Counting:
                def run(self, *args):
                    nonlocal common
                    settled, got = run(*args)
                    common += settled
                    return settled, got
            tracker._lean = Counting()
        else:
            tracker._lean = None
        start = len(init) if init.ndim == 3 else 1
        for frame in frames[start:]:
            tracker.update(frame)
        results.append(tracker.result())
    lean, judged = results
    if name == "a point out of frame":
        assert (lean.status == Status.OUT_OF_FRAME).any()
    for field in ("points", "status", "phi", "score", "reference_phi"):
        assert np.array_equal(getattr(lean, field), getattr(judged, field), equal_nan=True), field
    assert common > len(frames) // 3, common         # the lean step settled that many frames


@pytest.mark.parametrize("params", [
    Params(template_blend=0.5), Params(fb_tolerance=1.0), Params(groups=(("a", "b"),)),
    Params(backend="numpy")], ids=["blend", "forward-backward", "groups", "numpy"])
def test_a_tracker_judges_every_frame_itself_where_the_lean_step_does_not_apply(params):
    seq = synthetic.runner(length=8, seed=1)
    names = ["a", "b"] + [f"p{k}" for k in range(seq.points.shape[1] - 2)]
    tracker = Tracker(params=params, names=names)
    tracker.start(list(seq.frames[:3]), seq.points[:3])
    assert tracker._lean is None
    tracker = Tracker(on_lost=lambda event: None, names=names)
    tracker.start(list(seq.frames[:3]), seq.points[:3])
    assert tracker._lean is None                     # a person may be asked


# ------------------------------------------------- several frames in one call
def _good_frames(count, n=3):
    """The good run's LeanStep and run_frames' arguments for ``count`` copies
    of its frame (each a common frame)."""
    lean, args = _good_run(n)
    frames = [args["frame"].copy() for _ in range(count)]
    return lean, dict(pts=args["pts"], tracked=args["tracked"], frames=frames,
                      index=args["index"], last_status=args["last_status"],
                      strayed=args["strayed"], searches_due=True)


def _states(pts):
    return {name: getattr(pts, name).copy() for name in
            ("templates", "n_predicted", "doubted")}


def test_frames_settled_in_one_call_are_those_of_one_call_each():
    """run_frames of k frames gives the records and point states that k calls of
    run give, frame after frame (each call fed the records before it)."""
    rng = np.random.default_rng(4)
    lean, args = _good_frames(6)
    # Frames that differ a little (noise), so that each step has its own work.
    for frame in args["frames"]:
        frame[:] = np.clip(frame + rng.integers(-3, 4, frame.shape), 0, 255)
    one, one_args = _good_frames(1)
    records = _frames.run_frames(lean, **args)
    assert len(records) == 6
    tracked, status = list(one_args["tracked"]), one_args["last_status"]
    for k, frame in enumerate(args["frames"]):
        common, record = one.run(one_args["pts"], tracked[-3:], frame, one_args["index"] + k,
                                 1, status, one_args["strayed"])
        assert common
        for field in ("tracked", "reported", "status", "phi", "score", "chosen",
                      "reference_phi"):
            assert np.array_equal(getattr(record, field), getattr(records[k], field),
                                  equal_nan=True), (k, field)
        assert all(np.array_equal(a, b) for a, b in zip(record.nsets, records[k].nsets))
        tracked.append(record.tracked)
        status = record.status
    mine, theirs = _states(args["pts"]), _states(one_args["pts"])
    for name in mine:
        assert np.array_equal(mine[name], theirs[name]), name


def test_frames_are_settled_until_one_is_not_common():
    """The first frame that is not a common frame (here a blank one: nothing
    matches) and those after it are left as they were, for run: the states
    are those of the frames before it, taken one at a time."""
    lean, args = _good_frames(5)
    args["frames"][2][:] = 0
    one, one_args = _good_frames(1)
    assert len(_frames.run_frames(lean, **args)) == 2
    tracked, status = list(one_args["tracked"]), one_args["last_status"]
    for k in range(2):
        common, record = one.run(one_args["pts"], tracked[-3:], args["frames"][k],
                                 one_args["index"] + k, 1, status, one_args["strayed"])
        tracked.append(record.tracked)
        status = record.status
    mine, theirs = _states(args["pts"]), _states(one_args["pts"])
    for name in mine:
        assert np.array_equal(mine[name], theirs[name]), name
    lean, args = _good_frames(5)
    args["frames"][0][:] = 0
    before = _states(args["pts"])
    assert _frames.run_frames(lean, **args) == []
    for name, value in _states(args["pts"]).items():
        assert np.array_equal(value, before[name]), name         # nothing taken


def test_a_frame_where_a_lost_point_is_due_a_search_is_left_to_the_tracker():
    lean, args = _good_frames(5)
    pts = args["pts"]
    pts.went(0)
    pts.searched_at[0] = args["index"] - 6
    pts.search_gap[0] = 8            # due in the third frame (index + 2)
    assert len(_frames.run_frames(lean, **args)) == 2
    lean, args = _good_frames(5)
    pts = args["pts"]
    pts.went(0)
    pts.searched_at[0] = args["index"] - 6
    pts.search_gap[0] = 8
    args["searches_due"] = False     # (a tracker that never searches: all settled)
    assert len(_frames.run_frames(lean, **args)) == 5


@pytest.mark.parametrize("change, error, match", [
    (lambda a: a.update(frames=[]), ValueError, "1 to 7 frames"),
    (lambda a: a.update(frames=a["frames"] * 8), ValueError, "1 to 7 frames"),
    (lambda a: a["frames"].append(np.zeros((31, 30), np.uint8)), ValueError, "one shape"),
    (lambda a: a["frames"].append(np.zeros((30, 30), np.uint16)), ValueError, "pixel type"),
    (lambda a: a.update(frames=[np.zeros((30, 30, 3), np.uint8)]), ValueError, "2-dimensional"),
    (lambda a: a.update(frames=[np.zeros((4, 4), np.uint8)]), ValueError, "smaller than"),
    (lambda a: a.update(frames=[np.zeros((30, 30), np.int32)]), ValueError, "dtype"),
    (lambda a: a.update(frames=[np.zeros((30, 60), np.uint8)[:, ::2]]), ValueError,
     "contiguous"),
    (lambda a: a.update(frames=(np.zeros((30, 30), np.uint8),)), TypeError, "list"),
    (lambda a: a.update(strayed=np.zeros(2, np.uint8)), ValueError, "strayed"),
    (lambda a: a.update(strayed=None), TypeError, "strayed"),
    (lambda a: a.update(last_status=np.zeros(4, np.int8)), ValueError, "last_status"),
    (lambda a: a.update(tracked=[]), ValueError, "1 to 3 frames"),
    (lambda a: a.update(tracked=[np.zeros((2, 2))]), ValueError, "tracked"),
])
def test_frames_in_one_call_are_checked_before_any_is_read(change, error, match):
    lean, args = _good_frames(3)
    before = _states(args["pts"])
    templates = args["pts"].templates
    change(args)
    with pytest.raises(error, match=match):
        _frames.run_frames(lean, **args)
    assert args["pts"].templates is templates
    for name, value in _states(args["pts"]).items():
        assert np.array_equal(value, before[name]), name         # nothing taken


@pytest.mark.parametrize("name", list(_scenarios()))
def test_tracking_gives_the_same_one_frame_at_a_time_and_several_at_once(name, monkeypatch):
    """The batch call (track) settles runs of common frames several at a time;
    Tracker.update takes them one at a time: the same results to the bit."""
    frames, init, params = _scenarios()[name]
    settled = 0
    original = Tracker._settle_common

    def counting(self, frames, start):
        nonlocal settled
        k = original(self, frames, start)
        settled += k
        return k
    monkeypatch.setattr(Tracker, "_settle_common", counting)
    several = fantrack.track(frames, init, params=params)
    tracker = Tracker(params=params)
    start = len(init) if init.ndim == 3 else 1
    tracker.start(frames[:start] if init.ndim == 3 else frames[0], init)
    for frame in frames[start:]:
        tracker.update(frame)
    one = tracker.result()
    for field in ("points", "status", "phi", "score", "reference_phi"):
        assert np.array_equal(getattr(several, field), getattr(one, field), equal_nan=True), field
    if name == "presmoothed":
        assert settled == 0           # (smoothed around the points: one frame at a time)
    else:
        assert settled > len(frames) // 2, settled
