"""A group followed as one turning body (fantrack.tracking.bodies): its pose against a
synthetic animal with known motion, the references it turns, the places it
holds its members to, and what it does to tracking."""
import math

import cv2
import numpy as np
import pytest

import fantrack
from fantrack import Params, synthetic, track
from fantrack.tracking.bodies import BODY_SURE, TEMPLATES_KEPT, Body
from fantrack.metrics import point_errors
from fantrack.tracking.reacquire import nearest_alike
from fantrack.method.references import context_bank, reference_bank, turned_bank


def _truth_pose(seq, t):
    """The body's centre (the mean of its points) and angle (degrees, as the
    sequence turns it) in frame t."""
    front, rear = seq.names.index("front"), seq.names.index("rear")
    axis = seq.points[t, front] - seq.points[t, rear]
    return seq.points[t].mean(axis=0), -math.degrees(math.atan2(axis[1], axis[0]))


@pytest.mark.parametrize("seed", [3, 4])
def test_a_body_is_followed_through_a_half_turn(seed):
    seq = synthetic.turning_body(length=90, seed=seed, turn=180.0)
    body = Body(seq.frames[0], seq.points[0], 0, 0.75)
    for t in range(1, len(seq.frames)):
        body.follow(seq.frames[t], t)
        x, y, angle, score = body.pose(t)
        centre, true_angle = _truth_pose(seq, t)
        assert score >= BODY_SURE
        assert np.hypot(x - centre[0], y - centre[1]) <= 1.5, t
        assert abs((angle - true_angle + 180.0) % 360.0 - 180.0) <= 3.0, t
        for k in range(len(seq.names)):
            assert np.hypot(*(body.where(0, seq.points[0, k]) - seq.points[t, k])) <= 2.5


def test_a_body_that_jumped_beyond_its_search_is_found_again_by_the_wide_search():
    # Frame 40 of a slow walk: 90 degrees turned, about 11 px away; the local
    # search (6 degrees a frame) cannot reach it, the wide one (every 10 degrees) does.
    seq = synthetic.turning_body(length=81, seed=5, turn=180.0, speed=0.3)
    body = Body(seq.frames[0], seq.points[0], 0, 0.75)
    body.follow(seq.frames[40], 1)
    x, y, angle, score = body.pose(1)
    centre, true_angle = _truth_pose(seq, 40)
    assert score >= BODY_SURE
    assert np.hypot(x - centre[0], y - centre[1]) <= 2.0
    assert abs((angle - true_angle + 180.0) % 360.0 - 180.0) <= 6.0


def test_a_body_not_in_the_frame_is_unsure_and_predicts_nothing():
    seq = synthetic.turning_body(length=3, seed=1)
    body = Body(seq.frames[0], seq.points[0], 0, 0.75)
    body.follow(np.zeros_like(seq.frames[0]), 1)            # a blank frame: flat, no NCC
    assert body.pose(1)[3] < BODY_SURE
    assert body.turn(0) is None and body.where(0, seq.points[0, 0]) is None
    body.follow(seq.frames[2], 2)                           # back: found again
    assert body.pose(2)[3] >= BODY_SURE and body.where(0, seq.points[0, 0]) is not None


def test_a_body_larger_than_the_frame_is_never_sure():
    f = np.random.default_rng(0).uniform(0, 255, (40, 40)).astype(np.float32)
    body = Body(f, np.array([(2.0, 20.0), (38.0, 20.0)]), 0, 2.0)
    body.follow(f, 1)
    assert body.pose(1)[3] < BODY_SURE and body.where(0, (20.0, 20.0)) is None


def test_a_body_that_turns_round_and_round_keeps_a_bounded_set_of_templates():
    seq = synthetic.turning_body(length=120, seed=3, turn=540.0)   # 4.5 degrees a frame
    body = Body(seq.frames[0], seq.points[0], 0, 0.75)
    for t in range(1, len(seq.frames)):
        body.follow(seq.frames[t], t)
        assert len(body._turned) <= TEMPLATES_KEPT and len(body._halved) <= TEMPLATES_KEPT
    _, true_angle = _truth_pose(seq, len(seq.frames) - 1)
    assert abs((body.pose(len(seq.frames) - 1)[2] - true_angle + 180.0) % 360.0 - 180.0) <= 3.0


def test_a_body_keeps_only_the_poses_asked_for():
    seq = synthetic.turning_body(length=12, seed=2)
    body = Body(seq.frames[0], seq.points[0], 0, 0.75)
    for t in range(1, 12):
        body.follow(seq.frames[t], t)
        body.forget({0, 5})
    assert body.pose(0) is not None and body.pose(5) is not None and body.pose(11) is not None
    assert body.pose(4) is None and body.pose(10) is None


@pytest.mark.parametrize("angle", [-90.0, -7.0, 25.0, 180.0])
def test_turned_references_are_the_placed_frame_turned(rng, angle):
    frame = cv2.GaussianBlur(rng.uniform(0, 255, (80, 90)), (0, 0), 1.5).astype(np.float32)
    u, v, centre = 4, 3, (41.0, 37.0)
    window = frame[37 - v:37 + v + 1, 41 - u:41 + u + 1].astype(np.float64)
    expect = reference_bank(frame, window, centre, rotations=(angle, angle + 20.0))[1:]
    got = turned_bank(context_bank(frame, centre, u, v)[0], angle, u, v, rotations=(20.0,))
    assert got.shape == (2, 2 * v + 1, 2 * u + 1)
    assert np.allclose(got, expect, atol=1e-3)


def test_nearest_alike_stays_on_a_sharp_peak_and_slides_along_a_ridge():
    f = np.zeros((60, 60), np.float32)
    cv2.circle(f, (30, 30), 2, 255.0, -1)                      # a spot: one place matches
    ref = f[None, 26:35, 26:35].astype(np.float64)
    point, score = nearest_alike(f, ref, (33.0, 28.0), 6, 0.05)
    assert point.tolist() == [30.0, 30.0] and score > 0.99
    g = np.zeros((60, 60), np.float32)
    g[:, 30] = 255.0                                           # a vertical line: any height
    point, _ = nearest_alike(g, g[None, 26:35, 26:35].astype(np.float64), (32.0, 21.0), 6, 0.05)
    assert point.tolist() == [30.0, 21.0]


def test_nearest_alike_finds_nothing_in_a_flat_box_or_off_the_frame():
    flat = np.full((40, 40), 7.0, np.float32)
    ref = np.random.default_rng(1).uniform(0, 1, (1, 9, 9))
    assert nearest_alike(flat, ref, (20.0, 20.0), 5, 0.05) is None
    assert nearest_alike(flat, ref, (-50.0, 20.0), 5, 0.05) is None
    assert nearest_alike(flat, ref, (np.nan, 20.0), 5, 0.05) is None


def _within_4(seq, params):
    r = track(seq.frames, seq.points[:3], params=params, names=seq.names)
    return float(np.mean(point_errors(r.points[3:], seq.points[3:]) <= 4.0))


def test_a_group_followed_as_a_body_tracks_a_turning_animal_better():
    # Seeds 3-5 were not looked at while the body's constants were chosen
    # (those came from the fly clips and seeds 0-2). One engine: the golden
    # 'body' scenario holds the NumPy one to the same results.
    with_body, without = [], []
    for seed in (3, 4, 5):
        for turn in (90.0, 180.0):
            seq = synthetic.turning_body(length=120, seed=seed, turn=turn)
            params = Params(groups=(seq.names,))
            with_body.append(_within_4(seq, params))
            without.append(_within_4(seq, params.replace(body_size=0.0)))
    assert np.mean(with_body) >= 0.9, with_body
    assert np.mean(with_body) >= np.mean(without) + 0.08, (with_body, without)


@pytest.mark.parametrize("bad, message", [(dict(length=0), "length=0"),
                                          (dict(noise=-1.0), "noise=-1.0"),
                                          (dict(size=(50, 240)), r"size=\(50, 240\)")])
def test_the_turning_animal_refuses_bad_options(bad, message):
    with pytest.raises(ValueError, match=message):
        synthetic.turning_body(**bad)


def test_body_size_is_validated_and_zero_turns_bodies_off():
    with pytest.raises(ValueError, match=r"body_size.*-1"):
        Params(body_size=-1.0)
    seq = synthetic.turning_body(length=8, seed=1)
    tracker = fantrack.Tracker(Params(groups=(seq.names,), body_size=0.0), names=seq.names)
    tracker.start(seq.frames[:3], seq.points[:3])
    assert tracker._bodies is None
    tracker = fantrack.Tracker(Params(groups=(seq.names,)), names=seq.names)
    tracker.start(seq.frames[:3], seq.points[:3])
    assert tracker._bodies is not None
