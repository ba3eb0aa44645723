"""Moving a point's frames onto its placed windows (fantrack.tracking.refit)."""
import os

import numpy as np
import pytest

from fantrack import InputError, InputTypeError, Params, Result, Status
from fantrack.io.framestore import open_store
from fantrack.tracking.refit import REFIT_FRAMES, refit_to_placements


def _texture(seed=3, shape=(100, 100)):
    import cv2
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.uniform(0, 255, shape), (0, 0), 1.2).astype(np.uint8)


def _run(tmp_path, positions, status):
    """A run of one point over frames of a still texture: (Result, FrameStore)."""
    n = len(positions)
    image = _texture()
    path = os.path.join(str(tmp_path), "frames.npy")
    np.save(path, np.repeat(image[None], n, axis=0))
    points = np.array(positions, float)[:, None]
    result = Result(points, np.array(status, np.int8)[:, None], np.zeros((n, 1)),
                    np.zeros((n, 1)), ["knee"], Params(), np.full((n, 1), 0.5),
                    np.full((n, 1), 0.9))
    return result, open_store(path)


FEATURE, OFF = (50.0, 50.0), (52.0, 49.0)
T, M = Status.TRACKED, Status.MANUAL


def test_frames_off_the_placed_window_move_onto_it_and_those_on_it_stay(tmp_path):
    status = [M] + [T] * 4 + [M] + [T] * 4
    positions = [FEATURE] + [OFF, OFF, FEATURE, OFF] + [FEATURE] + [OFF] * 4
    result, store = _run(tmp_path, positions, status)
    with store:
        patches = refit_to_placements(result, store, 0, 5)
    assert [(q.start, q.stop, q.reason) for q in patches] == [(1, 3, "refit"), (4, 5, "refit"),
                                                               (6, 10, "refit")]
    for q in patches:
        assert np.all(np.hypot(*(q.values["points"] - FEATURE).T) < 0.25)
        # Nothing else of the frames' rows changes.
        assert np.all(q.values["status"] == T) and np.all(q.values["confidence"] == 0.9)


@pytest.mark.parametrize("direction, spans", [("forward", [(6, 10)]), ("backward", [(1, 5)])])
def test_a_retrack_moves_frames_on_its_own_side_of_the_correction(tmp_path, direction, spans):
    status = [M] + [T] * 4 + [M] + [T] * 4
    result, store = _run(tmp_path, [FEATURE] + [OFF] * 4 + [FEATURE] + [OFF] * 4, status)
    with store:
        patches = refit_to_placements(result, store, 0, 5, direction=direction)
    assert [(q.start, q.stop) for q in patches] == spans


def test_only_the_runs_start_placed_nothing_moves_and_far_frames_are_left(tmp_path):
    result, store = _run(tmp_path, [FEATURE] * 3 + [OFF] * 5, [M] * 3 + [T] * 5)
    with store:
        assert refit_to_placements(result, store, 0, 5) == []
    n = REFIT_FRAMES + 8
    status = [M] + [T] * (n - 2) + [M]
    result, store = _run(tmp_path, [FEATURE] + [OFF] * (n - 2) + [FEATURE], status)
    with store:
        patches = refit_to_placements(result, store, 0, n - 1)
    assert [(q.start, q.stop) for q in patches] == [(n - 1 - REFIT_FRAMES, n - 1)]


def test_a_match_only_a_little_better_does_not_move_the_point(tmp_path):
    # Half a pixel off: the placed window matches its pixel nearly as well as the next.
    status = [M] + [T] * 3 + [M]
    result, store = _run(tmp_path, [FEATURE] + [(50.4, 50.0)] * 3 + [FEATURE], status)
    with store:
        assert refit_to_placements(result, store, 0, 4) == []


@pytest.mark.parametrize("seed", [32, 35])
def test_one_correction_at_the_hips_worst_phase_mends_its_other_strides(tmp_path, seed):
    # On these runners the hip's window slides off the joint at one phase of
    # every stride; a person puts it back once, where it is furthest off, and
    # re-tracks both ways, as the review page does.
    from fantrack import synthetic, track
    from fantrack.tracking.refit import retrack_refitted
    from fantrack.tracking.retrack import apply_patch, result_arrays, result_from, retrack
    seq = synthetic.runner(length=240, seed=seed, clutter=False)
    run = track(seq.frames, seq.points[:3])
    j = seq.names.index("hip")
    err = np.hypot(*(run.points[:, j] - seq.points[:, j]).T)
    t = int(np.argmax(err[3:])) + 3
    path = os.path.join(str(tmp_path), "frames.npy")
    np.save(path, seq.frames)
    within = {}
    for refitted in (False, True):
        arrays = result_arrays(run)
        arrays["points"][t, j] = seq.points[t, j]
        arrays["status"][t, j] = Status.MANUAL
        with open_store(path) as store:
            for direction in ("forward", "backward"):
                if refitted:
                    patch, more = retrack_refitted(result_from(arrays, run), store, j, t,
                                                   direction=direction)
                else:
                    patch, more = retrack(result_from(arrays, run), store, j, t,
                                          direction=direction), []
                for q in [patch, *more]:
                    apply_patch(arrays, q)
        within[refitted] = np.mean(np.hypot(*(arrays["points"][3:, j] - seq.points[3:, j]).T) <= 4)
    assert err[t] > 5.0 and within[False] < 0.8, (err[t], within)
    assert within[True] > within[False] + 0.05, within


def test_a_point_on_a_flat_window_is_left_where_it_is(tmp_path):
    # Nothing at the point's position to compare with: texture only from 5 px
    # to its right, where a placed window matches.
    image = np.full((100, 100), 100, np.uint8)
    image[48:53, 56:61] = np.random.default_rng(0).integers(0, 255, (5, 5))
    status = [M] + [T] * 3 + [M]
    result, textured = _run(tmp_path, [(58.0, 50.0)] + [(51.0, 50.0)] * 3 + [(58.0, 50.0)], status)
    textured.close()
    path = os.path.join(str(tmp_path), "frames.npy")
    np.save(path, np.repeat(image[None], 5, axis=0))
    with open_store(path) as store:
        assert refit_to_placements(result, store, 0, 4) == []


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(point=3), InputError, "point=3: indices are 0 to 0"),
    (dict(point="hip"), InputError, "the points are knee"),
    (dict(frame=12), InputError, "frame=12: frames are 0 to 4"),
    (dict(frame=2.0), InputTypeError, "frame must be an integer"),
    (dict(direction="up"), InputError, "direction='up'"),
])
def test_bad_requests_are_refused_naming_what_is_wrong(tmp_path, kwargs, error, message):
    result, store = _run(tmp_path, [FEATURE] * 5, [M] + [T] * 3 + [M])
    args = dict(point=0, frame=4) | kwargs
    with store, pytest.raises(error, match=message):
        refit_to_placements(result, store, args.pop("point"), args.pop("frame"), **args)
