"""A point's nearest neighbours of the start: which points strayed from them,
and what the tracker does with a point that did."""
import numpy as np
import pytest

import fantrack
from fantrack import Params, synthetic
from fantrack.method.confidence import confidence, confidence_of
from fantrack.record import FrameRecord
from fantrack.tracking.neighbours import CHECK_EVERY, NEIGHBOUR_CONFIDENT, Neighbours
from fantrack.status import Status

# Four points: a square's corners 10 px apart and one 30 px off to the right.
START = np.array([(0.0, 0.0), (10.0, 0.0), (0.0, 10.0), (40.0, 0.0)])


def _record(points, status=Status.TRACKED, phi=0.95, reference_phi=0.95):
    """A frame record with these positions, matched with these scores."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    return FrameRecord(points.copy(), points.copy(), np.full(n, status, np.int8),
                       np.full(n, phi), np.full(n, 0.5), [None] * n, np.full(n, -1, np.intp),
                       np.full(n, reference_phi))


def test_the_nearest_neighbours_and_their_start_distances():
    n = Neighbours(START, 2.0)
    # (1 has 0 and 2 at 10 and 14.1 px; 3 has 1 at 30 and 0 at 40.)
    assert n.nearest.tolist() == [[1, 2], [0, 2], [0, 1], [1, 0]]
    assert n.any
    assert not Neighbours(START, 0.0).any              # 0 turns it off
    assert Neighbours(START[:1], 2.0).nearest.shape == (1, 0)
    assert not Neighbours(START[:1], 2.0).any          # a point alone has none


def test_strayed_means_beyond_the_ratio_from_every_counted_neighbour():
    n = Neighbours(START, 2.0)
    everyone = np.arange(4)
    assert not n.strayed(everyone, _record(START)).any()
    # Point 2 moved to (0, 19): 19 px from 0 (1.9 times its 10) is still near.
    moved = START.copy()
    moved[2] = (0.0, 19.0)
    assert not n.strayed(everyone, _record(moved)).any()
    # At (0, 21): 21 from 0 (2.1 times 10) and 23.3 from 1 (1.65 times 14.1): near 1.
    moved[2] = (0.0, 21.0)
    assert not n.strayed(everyone, _record(moved)).any()
    # At (0, 30): 3 and 2.2 times as far: strayed. Its neighbours did not
    # move, and are not.
    moved[2] = (0.0, 30.0)
    assert n.strayed(everyone, _record(moved)).tolist() == [False, False, True, False]
    # Asked about one point only, the answer is for that point.
    assert n.strayed(np.array([2]), _record(moved)).tolist() == [True]
    # A larger ratio tolerates it.
    assert not Neighbours(START, 3.5).strayed(everyone, _record(moved)).any()


def test_only_confident_neighbours_with_a_position_count():
    n = Neighbours(START, 2.0)
    moved = START.copy()
    moved[2] = (0.0, 30.0)
    record = _record(moved)
    # Neighbour 0 without a position: 1 alone still says point 2 strayed.
    record.reported[0] = np.nan
    assert n.strayed(np.array([2]), record).tolist() == [True]
    # Neither has one: nothing to tell by.
    record.reported[1] = np.nan
    assert n.strayed(np.array([2]), record).tolist() == [False]
    # Neighbours matched but unsure (confidence below NEIGHBOUR_CONFIDENT) do not count.
    unsure = _record(moved, reference_phi=0.3)
    sure = confidence(unsure.status, unsure.phi, unsure.reference_phi)
    assert np.all(sure < NEIGHBOUR_CONFIDENT)
    assert not n.strayed(np.array([2]), unsure).any()
    # One placed by hand counts whatever its scores.
    unsure.status[0] = Status.MANUAL
    assert n.strayed(np.array([2]), unsure).tolist() == [True]


def test_points_left_out_and_points_placed_on_each_other():
    moved = START.copy()
    moved[2] = (0.0, 30.0)
    left_out = Neighbours(START, 2.0, checked=np.array([True, True, False, True]))
    assert not left_out.strayed(np.arange(4), _record(moved)).any()
    # Two points placed on one spot are not each other's neighbours (no
    # distance to compare with).
    doubled = np.vstack([START, START[1:2]])
    n = Neighbours(doubled, 2.0)
    assert 4 not in n.nearest[1] and 1 not in n.nearest[4]
    # A point whose start is unknown neither has nor is a neighbour.
    unknown = START.copy()
    unknown[0] = np.nan
    n = Neighbours(unknown, 2.0)
    assert 0 not in n.nearest[1:].ravel()
    assert n.nearest[0].tolist() == [-1, -1]
    assert not n.strayed(np.array([0]), _record(START)).any()


@pytest.mark.parametrize("value, error", [(0.5, ValueError), (1.0, ValueError),
                                          (-1.0, ValueError), (1e3, ValueError),
                                          ("2", TypeError), (True, TypeError)])
def test_stray_ratio_is_validated(value, error):
    with pytest.raises(error, match="stray_ratio"):
        Params(stray_ratio=value)
    assert Params(stray_ratio=0).stray_ratio == 0 and Params(stray_ratio=1.5).stray_ratio == 1.5


def test_a_point_that_left_its_neighbours_is_asked_about():
    """The benchmark's long runner (seed 0, a tuning seed): the wrist slides off
    the arm around frame 30 and, matching as well as ever, is never asked
    about; once twice as far from its two nearest neighbours as at the start,
    it is, and the answers keep it on the arm."""
    seq = synthetic.runner(length=600, seed=0)
    index = {n: j for j, n in enumerate(seq.names)}

    def run(ratio):
        asked = []

        def answer(event):
            asked.append((event.point_name, event.reason))
            return seq.points[event.frame_index, index[event.point_name]]
        r = fantrack.track(seq.frames, seq.points[:3], names=seq.names, on_lost=answer,
                           params=Params(stray_ratio=ratio))
        err = np.hypot(*(r.points[3:, index["wrist"]] - seq.points[3:, index["wrist"]]).T)
        return asked, float(np.mean(np.nan_to_num(err, nan=1e9) <= 8))

    off_asked, off_within = run(0.0)
    on_asked, on_within = run(2.0)
    assert ("wrist", "doubtful") not in off_asked
    assert ("wrist", "doubtful") in on_asked
    assert on_within > off_within + 0.3, (on_within, off_within)


def test_between_tests_the_last_finding_holds_until_a_point_is_placed():
    n = Neighbours(START, 2.0)
    moved = START.copy()
    moved[2] = (0.0, 30.0)
    everyone = np.arange(4)
    # Not a testing frame and nothing found before: nobody strayed.
    assert not n.strayed(everyone, _record(moved), CHECK_EVERY + 1).any()
    assert n.strayed(everyone, _record(moved), 2 * CHECK_EVERY).tolist() == [
        False, False, True, False]
    # Until the next test, point 2 stays strayed, even back in place...
    assert n.strayed(everyone, _record(START), 2 * CHECK_EVERY + 1)[2]
    # ...unless it was placed again; the next test decides afresh.
    n.forget(2)
    assert not n.strayed(everyone, _record(moved), 2 * CHECK_EVERY + 2).any()
    assert not n.strayed(everyone, _record(START), 3 * CHECK_EVERY).any()


def test_known_tells_what_strayed_finds_without_a_test():
    """``known`` (what the compiled common frame reads) agrees with
    ``strayed`` in every frame it answers, and answers none that tests."""
    n = Neighbours(START, 2.0)
    moved = START.copy()
    moved[2] = (0.0, 30.0)
    everyone, some = np.arange(4), np.array([2, 3])
    for t in range(1, 4 * CHECK_EVERY):
        record = _record(moved if t < 2 * CHECK_EVERY + 3 else START)
        if t == 3 * CHECK_EVERY - 2:
            n.forget(2)
        known = n.known(t)
        if t % CHECK_EVERY == 0:
            assert known is None
            n.strayed(everyone, record, t)
            continue
        assert known.dtype == np.uint8 and known.shape == (4,)
        found = known.astype(bool).copy()
        assert np.array_equal(n.strayed(everyone, record, t), found), t
        assert np.array_equal(n.strayed(some, record, t), found[some]), t
        assert found[2] == (CHECK_EVERY < t < 3 * CHECK_EVERY - 2), t
    off = Neighbours(START, 0.0)
    assert [off.known(t).tolist() for t in (0, 1)] == [[0, 0, 0, 0]] * 2


def test_one_points_confidence_is_the_arrays_confidence():
    rng = np.random.default_rng(3)
    status = rng.integers(0, 8, 4000).astype(np.int8)
    phi, likeness = rng.uniform(-1, 1, (2, 4000))
    phi[rng.random(4000) < 0.1] = np.nan
    likeness[rng.random(4000) < 0.1] = np.nan
    phi[:3] = (np.inf, -np.inf, 40.0)
    status[:3], likeness[:3] = Status.TRACKED, 0.5
    with np.errstate(over="ignore"):         # (the model at an infinite phi)
        whole = confidence(status, phi, likeness)
    one = [confidence_of(int(s), float(p), float(r)) for s, p, r in zip(status, phi, likeness)]
    assert np.allclose(one, whole, rtol=0, atol=1e-12)
    assert set(np.unique(status)) >= {int(s) for s in Status}
