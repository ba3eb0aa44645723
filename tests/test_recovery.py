"""Knowing when a point is wrong and getting it back: scenarios with known answers,
on both backends."""

import numpy as np
import pytest

import fantrack
from fantrack import Params, Status, track
from fantrack.metrics import auroc, point_errors
from scenes import frame_with, moving_patch, patch


def test_a_start_point_too_near_the_border_starts_out_of_frame_and_the_others_go_on(backend):
    truth = [(30 + 3 * t, 40) for t in range(8)]
    frames = moving_patch(truth)
    with pytest.warns(UserWarning, match=r"'edge'.*too close to the border"):
        r = track(frames, [truth[0], (2.0, 40.0)], names=["moving", "edge"],
                  params=Params(backend=backend))
    assert np.all(r.status[:, 1] == Status.OUT_OF_FRAME) and np.all(np.isnan(r.points[:, 1]))
    assert np.all(r.confidence[:, 1] == 0.0)
    assert np.all(r.status[1:, 0] == Status.TRACKED)
    assert np.max(np.abs(r.points[:, 0] - np.array(truth))) < 0.5


def test_a_point_leaving_slowly_is_never_tracked_pinned_to_the_border(backend):
    # The texture leaves at 1.5 px/frame; the search is clipped to where
    # windows fit, so the best match there is a part of the texture on the edge.
    rng = np.random.default_rng(8)
    import cv2
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (80, 400)), (0, 0), 1.5)
    xs = [30.0 - 1.5 * t for t in range(40)]
    frames = np.stack([cv2.warpAffine(tex, np.float32([[1, 0, x - 30.0], [0, 1, 0]]), (140, 80),
                                      flags=cv2.INTER_CUBIC) for x in xs])
    r = track(frames, [(xs[0], 40.0)], params=Params(backend=backend))
    tracked = np.isin(r.status[:, 0], [Status.TRACKED, Status.CORRECTED, Status.RECOVERED])
    err = np.abs(r.points[:, 0, 0] - np.array(xs))
    assert np.all(err[tracked] < 2.0), err[tracked]
    assert r.status[-1, 0] == Status.OUT_OF_FRAME


def test_a_point_that_jumps_beyond_its_fan_is_found_again(backend):
    # 3 px/frame, then in frame 6 a jump of 20 px up: outside any fan, inside
    # the re-acquisition box; the texture is unique in the frame.
    truth = [(30 + 3 * t, 50) for t in range(6)] + [(48 + 3 * t, 30) for t in range(6)]
    frames = moving_patch(truth)
    r = track(frames, [truth[0]], params=Params(presmooth=0.0, backend=backend))
    assert r.status[6, 0] == Status.RECOVERED
    assert np.max(np.abs(r.points[6:, 0] - np.array(truth[6:]))) < 0.6
    assert np.all(r.status[7:, 0] == Status.TRACKED)
    # and without re-acquisition it is not found
    off = track(frames, [truth[0]], params=Params(presmooth=0.0, reacquire_radius=0,
                                                     backend=backend))
    assert not np.any(np.abs(off.points[6:, 0, 1] - 30) < 2)


def test_a_look_alike_in_the_box_is_not_taken():
    # Two copies of the texture after the jump: re-acquisition must not pick one.
    truth = [(30 + 3 * t, 50) for t in range(6)]
    rng = np.random.default_rng(1)
    frames = [frame_with(rng, [p]) for p in truth]
    frames += [frame_with(rng, [(50, 28), (70, 28)]) for _ in range(3)]
    r = track(np.stack(frames), [truth[0]], params=Params(presmooth=0.0))
    assert not np.any(r.status[6:, 0] == Status.RECOVERED)


def _turning_texture(centres, start, stop, change=1.0, noise=5.0, seed=3):
    """Frames with the patch at integer (x, y) ``centres[t]`` whose texture turns
    by ``change`` (1: wholly) towards another one, evenly from frame ``start``
    to ``stop``: too smoothly for frame-to-frame matching to notice."""
    rng = np.random.default_rng(seed)
    a, b = patch(0), patch(99)
    frames = []
    for t, centre in enumerate(centres):
        w = change * float(np.clip((t - start) / (stop - start), 0.0, 1.0))
        frames.append(frame_with(rng, [centre], noise=noise, tex=(1 - w) * a + w * b))
    return np.stack(frames)


def _morphing(n=14):
    """A patch moving 3 px/frame whose texture turns into another one from frame
    4 to 10: frame to frame it matches well, but it stops looking as placed."""
    truth = [(30 + 3 * t, 40) for t in range(n)]
    return _turning_texture(truth, 4, 10), truth


def _fading(change, n=30):
    """A still patch, nearly noiseless (its windows look just like their
    references), turning by ``change`` towards another texture from frame 14
    to 22."""
    return _turning_texture([(70, 40)] * n, 14, 22, change, noise=1.0, seed=4)


def test_a_point_that_stops_looking_as_it_did_when_placed_is_asked_about(backend):
    # Half-way to the other texture the likeness falls from 1.0 to ~0.77 while
    # the confidence stays ~0.77-0.95, above doubt_below: only the fall from
    # the level of the frames after placement says the point changed.
    asked = []

    def person(event):
        asked.append(event)
        return (70.0, 40.0)
    p = Params(presmooth=0.0, backend=backend)
    track(_fading(0.5), [(70.0, 40.0)], params=p, on_lost=person)
    assert [e.reason for e in asked] == ["doubtful"], [(e.frame_index, e.reason) for e in asked]
    e = asked[0]
    assert 14 < e.frame_index <= 22 and e.confidence > p.doubt_below
    alone = track(_fading(0.5), [(70.0, 40.0)], params=p)
    # (without a person the rule is not applied: the point is simply tracked)
    assert np.all(alone.status[1:, 0] == Status.TRACKED)
    assert np.all(alone.confidence[1:, 0] > p.doubt_below)
    assert alone.reference_phi[e.frame_index, 0] < 0.95 < np.min(alone.reference_phi[1:11, 0])
    # a quarter of the way (likeness ~0.96, within 0.05 of its level): not asked
    asked.clear()
    track(_fading(0.25), [(70.0, 40.0)], params=p, on_lost=person)
    assert asked == []


def test_a_doubtful_match_is_asked_about_once_with_candidates(backend):
    frames, truth = _morphing()
    events = []

    def person(event):
        events.append(event)
        return truth[event.frame_index]
    r = track(frames, [truth[0]], params=Params(presmooth=0.0, backend=backend),
              on_lost=person)
    doubtful = [e for e in events if e.reason == "doubtful"]
    assert len(doubtful) == 1, [(e.frame_index, e.reason) for e in events]
    e = doubtful[0]
    assert 0.0 < e.confidence < fantrack.Params().doubt_below
    assert e.candidates.ndim == 2 and e.candidates.shape[1] == 2 and len(e.candidates) >= 1
    assert np.allclose(e.position, r.points[e.frame_index - 1, 0], atol=8)  # near the point
    assert r.status[e.frame_index, 0] == Status.MANUAL
    assert r.confidence[e.frame_index, 0] == 1.0
    # without a person nobody is asked, and the match's confidence says it is doubtful
    alone = track(frames, [truth[0]], params=Params(presmooth=0.0, backend=backend))
    assert np.min(alone.confidence[4:, 0]) < fantrack.Params().doubt_below


def test_confidence_separates_right_from_wrong_on_an_untuned_runner():
    """Fitted on seeds 0-2; seed 10 of the cluttered runner was never seen."""
    from fantrack import synthetic
    seq = synthetic.runner(length=120, seed=10)
    r = track(seq.frames, seq.points[:3], names=seq.names)
    err = point_errors(r.points[3:], seq.points[3:])
    matched = np.isin(r.status[3:], [Status.TRACKED, Status.CORRECTED, Status.RECOVERED])
    wrong = err > 4
    assert 0.05 < wrong[matched].mean() < 0.5           # both kinds are there to separate
    assert auroc(-r.confidence[3:][matched], wrong[matched]) > 0.85
    assert np.all((r.confidence >= 0) & (r.confidence <= 1))
    assert np.all(r.confidence[:3] == 1.0)


def _body(n=16, shape=(100, 400), seed=2, comes_back_as=12):
    """Three textures moving as one body, 2 px/frame, then 18 px/frame from frame 5;
    the third is hidden in frames 5-11, so its own motion model falls far behind,
    and where it was last seen is beyond any search box when it is back (as the
    texture ``patch(comes_back_as)``)."""
    rng = np.random.default_rng(seed)
    textures = [patch(10), patch(11), patch(12)]
    x = [30 + 2 * t if t < 5 else 40 + 18 * (t - 5) for t in range(n)]
    offsets = [(0, 20), (0, 70), (30, 45)]
    truth = np.array([[(xt + dx, dy) for dx, dy in offsets] for xt in x], dtype=float)
    frames = []
    for t in range(n):
        img = rng.uniform(0, 255, shape)
        for k, tex in enumerate(textures):
            if k == 2 and 5 <= t <= 11:
                continue
            if k == 2 and t > 11:
                tex = patch(comes_back_as)
            cx, cy = truth[t, k].astype(int)
            img[cy - 10:cy + 11, cx - 10:cx + 11] = tex + rng.normal(0, 10, tex.shape)
        frames.append(np.clip(img, 0, 255))
    return np.stack(frames), truth


def test_a_group_finds_a_point_its_own_motion_lost(backend):
    grouped, err_grouped, err_alone = _grouped_and_alone(backend)
    assert Status.RECOVERED in grouped.status[12:, 2]
    assert np.all(err_grouped[-2:] < 1.0), err_grouped
    assert not np.any(err_alone < 4.0), err_alone


def _grouped_and_alone(backend, comes_back_as=12):
    """The body tracked with its three points as one group and without: the
    grouped result, and the hidden point's errors from frame 12 on, grouped and
    alone. The two visible points are tracked all along either way."""
    frames, truth = _body(comes_back_as=comes_back_as)
    names = ("a", "b", "c")
    base = Params(presmooth=0.0, v_max=20.0, backend=backend)
    grouped = track(frames, truth[0], names=names, params=base.replace(groups=(names,)))
    alone = track(frames, truth[0], names=names, params=base)
    assert np.max(np.hypot(*(grouped.points[:, :2] - truth[:, :2]).T)) < 1.0
    return (grouped, np.hypot(*(grouped.points[12:, 2] - truth[12:, 2]).T),
            np.hypot(*(alone.points[12:, 2] - truth[12:, 2]).T))


def test_a_group_carries_a_point_it_cannot_find_by_its_looks(backend):
    # The hidden point comes back looking otherwise (say, turned): no search
    # for its reference windows finds it, but its group puts it where it is,
    # and it is tracked on from there.
    grouped, err_grouped, err_alone = _grouped_and_alone(backend, comes_back_as=13)
    status = grouped.status[5:, 2]
    assert Status.RECOVERED not in status and Status.PREDICTED in status, status
    assert np.all(err_grouped[-3:] < 1.0), err_grouped
    assert not np.any(err_alone < 4.0), err_alone


def test_links_carry_a_point_hidden_and_changed(backend):
    # The same, the hidden point joined by segments to the two others: while
    # hidden and after, it is carried where the segments put it, then tracked.
    frames, truth = _body(comes_back_as=13)
    names = ("a", "b", "c")
    p = Params(presmooth=0.0, v_max=20.0, backend=backend, links=(("a", "c"), ("b", "c")))
    r = track(frames, truth[0], names=names, params=p)
    err = np.hypot(*(r.points[:, 2] - truth[:, 2]).T)
    assert Status.PREDICTED in r.status[5:12, 2]
    assert np.all(err[12:] < 1.0), err
    assert np.all(r.status[-2:, 2] == Status.TRACKED)


def test_a_link_finds_a_point_its_own_motion_lost(backend):
    # The same body, the hidden point joined to one visible point only: it is
    # looked for at the segment's length from it.
    frames, truth = _body()
    names = ("a", "b", "c")
    base = Params(presmooth=0.0, v_max=20.0, backend=backend)
    linked = track(frames, truth[0], names=names, params=base.replace(links=(("a", "c"),)))
    err = np.hypot(*(linked.points[12:, 2] - truth[12:, 2]).T)
    assert Status.RECOVERED in linked.status[12:, 2]
    assert np.all(err[-2:] < 1.0), err


def test_a_point_placed_again_keeps_its_earlier_windows_newest_last():
    from fantrack.tracking.pointstate import EARLIER_ANCHORS, PointStates
    start = np.stack([np.full((3, 3), 1.0), np.full((3, 3), 2.0)])
    pts = PointStates(start, np.array([(0.1, 0.2), (0.0, 0.0)]), np.zeros((2, 1, 3, 3)),
                      np.zeros((2, 1, 5, 5)))
    assert pts.earlier is None and pts.earlier_of(0) is None      # nobody placed twice yet
    placed = []
    for k in range(EARLIER_ANCHORS + 2):
        window = np.full((3, 3), 10.0 + k)
        pts.placed(1, window, np.array([0.01 * k, 0.0]), np.zeros((1, 3, 3)),
                   np.zeros((1, 5, 5)), frame_index=5 * (k + 1))
        placed.append(window)
    anchors, offsets, counts = pts.earlier
    assert counts.tolist() == [0, EARLIER_ANCHORS]
    # The start window and the first answers were dropped, oldest first; the
    # latest answer is the anchor, not an earlier window.
    kept = [np.full((3, 3), 2.0)] + placed[:-1]
    assert np.array_equal(anchors[1], np.stack(kept[-EARLIER_ANCHORS:]))
    kept_offsets = [0.0] + [0.01 * k for k in range(EARLIER_ANCHORS + 1)]
    assert np.allclose(offsets[1, :, 0], kept_offsets[-EARLIER_ANCHORS:])
    assert np.array_equal(pts.anchors[1], placed[-1])
    one = pts.earlier_of(1)
    assert [a.shape[0] for a in one] == [1, 1, 1] and one[2].tolist() == [EARLIER_ANCHORS]
    # The first placement of point 0 keeps its start window and offset.
    pts.placed(0, np.full((3, 3), 7.0), np.zeros(2), np.zeros((1, 3, 3)), np.zeros((1, 5, 5)),
               frame_index=3)
    assert counts[0] == 1 and np.all(anchors[0, 0] == 1.0)
    assert offsets[0, 0].tolist() == [0.1, 0.2]


def test_a_placement_elsewhere_joins_the_points_earlier_windows_and_leaves_its_anchor():
    from fantrack import InputError, synthetic
    from fantrack.tracking.tracker import Tracker
    seq = synthetic.runner(length=12, seed=3)
    p = Params(presmooth=0.0)
    tracker = Tracker(p)
    tracker.start(seq.frames[0], seq.points[0])
    pts = tracker._points
    anchor, offset = pts.anchors[2].copy(), pts.anchor_offsets[2].copy()
    xy = seq.points[9, 2]
    tracker._remember(2, 9, seq.frames[9], xy)
    anchors, offsets, counts = pts.earlier
    assert counts.tolist() == [0, 0, 1, 0, 0, 0, 0]
    # The window on the placement's nearest pixel, and the placement's offset from it.
    cx, cy = np.rint(xy).astype(int)
    window = seq.frames[9][cy - p.v:cy + p.v + 1, cx - p.u:cx + p.u + 1].astype(np.float64)
    assert np.array_equal(anchors[2, 0], window)
    assert np.allclose(offsets[2, 0], xy - (cx, cy))
    assert np.array_equal(pts.anchors[2], anchor) and np.array_equal(pts.anchor_offsets[2], offset)
    with pytest.raises(InputError, match="frame 9 has shape"):
        tracker._remember(2, 9, seq.frames[9][:-1], xy)
    points, _ = tracker.update(seq.frames[1])          # and tracking goes on
    assert np.all(np.hypot(*(points - seq.points[1]).T) < 2.0)


def test_a_match_off_its_segment_length_is_doubtful():
    from fantrack.tracking.history import History
    from fantrack.record import FrameRecord
    from fantrack.tracking.pointstate import PointStates
    from fantrack.tracking.groups import Groups
    h = History(2, keep_nsets=1)
    h.append(FrameRecord.placed([(0.0, 0.0), (30.0, 0.0)]))
    pts = PointStates(np.zeros((2, 1, 1)), np.zeros((2, 2)), np.zeros((2, 1, 1, 1)),
                      np.zeros((2, 1, 1, 1)))
    g = Groups((), ("knee", "ankle"), pts, h, links=(("knee", "ankle"),))
    assert g.any
    near = FrameRecord.placed([(5.0, 5.0), (5.0, 36.0)])     # 31 px: the segment holds
    far = FrameRecord.placed([(5.0, 5.0), (5.0, 60.0)])      # 55 px: it does not
    assert g.off(np.array([1]), near).tolist() == [False]
    assert g.off(np.array([1]), far).tolist() == [True]
    assert np.allclose(g.prediction(1, far), (5.0, 35.0))


def test_links_that_name_unknown_points_or_join_a_point_to_itself_are_refused():
    frames, truth = _body(n=4)
    with pytest.raises(ValueError, match="'d'"):
        track(frames, truth[0], names=("a", "b", "c"), params=Params(links=(("a", "d"),)))
    with pytest.raises(ValueError, match="itself"):
        Params(links=(("a", "a"),))
    with pytest.raises(ValueError, match="twice"):
        Params(links=(("a", "b"), ("b", "a")))
    with pytest.raises(TypeError, match="pair"):
        Params(links=(("a", "b", "c"),))


def test_groups_that_name_unknown_points_are_refused():
    frames, truth = _body(n=4)
    with pytest.raises(ValueError, match="'d'"):
        track(frames, truth[0], names=("a", "b", "c"), params=Params(groups=(("a", "d"),)))


def test_a_point_that_left_the_image_is_found_when_it_comes_back(backend):
    # Out over the left edge at 6 px/frame, back in from frame 9 on.
    xs = [40 - 6 * t for t in range(8)] + [-20 + 8 * t for t in range(1, 12)]
    truth = [(x, 40) if x >= 10 else None for x in xs]
    frames = moving_patch(truth, shape=(80, 160))
    r = track(frames, [truth[0]], params=Params(presmooth=0.0, backend=backend))
    status = r.status[:, 0]
    out = np.flatnonzero(status == Status.OUT_OF_FRAME)
    back = np.flatnonzero(status == Status.RECOVERED)
    assert len(out) and len(back) and back[0] > out[0]
    later = np.arange(back[0], len(xs))
    err = np.abs(r.points[later, 0, 0] - np.array(xs)[later])
    assert np.all(err < 1.0), err


def test_after_coming_back_a_point_is_judged_on_its_own_motion_since(backend):
    # As above, with every match doubtful and a person asked (who does not
    # answer): in the frames just after the point is found again, what it is
    # judged and asked about comes from its positions since, never from the
    # frames it had none.
    xs = [40 - 6 * t for t in range(8)] + [-20 + 8 * t for t in range(1, 12)]
    truth = [(x, 40) if x >= 10 else None for x in xs]
    frames = moving_patch(truth, shape=(80, 160))
    events = []
    r = track(frames, [truth[0]], params=Params(presmooth=0.0, backend=backend,
                                                 doubt_below=0.999), on_lost=events.append)
    back = np.flatnonzero(r.status[:, 0] == Status.RECOVERED)
    assert len(back)
    after = [e for e in events if e.frame_index > back[0]]
    assert after and all(np.isfinite(e.prediction).all() and len(e.region) for e in after)
    soon = [e for e in after if e.frame_index <= back[0] + 2]
    assert soon
    for e in soon:     # moving right at 8 px/frame: predicted at or ahead of the last position
        last = r.points[e.frame_index - 1, 0, 0]
        assert e.prediction[0] > last if e.frame_index == back[0] + 2 else e.prediction[0] == last


@pytest.mark.parametrize("speed", [30, 55, 80])
def test_a_limb_that_starts_suddenly_is_found_by_the_coarse_level(backend, speed):
    # Still for six frames, then speed px/frame: far outside any fan (v_max
    # 12); only the wide search of a lost point, coarse to fine, reaches it.
    truth = [(30, 40)] * 6 + [(30 + speed * t, 40) for t in range(1, 6)]
    frames = moving_patch(truth, shape=(80, 30 + 5 * speed + 30))
    p = Params(presmooth=0.0, backend=backend)
    from fantrack.tracking.recovery import LOST_BOX
    assert LOST_BOX * p.reacquire_radius > fantrack.tracking.reacquire.COARSE_RADIUS
    r = track(frames, [truth[0]], params=p)
    assert np.all(r.status[6:, 0] == Status.RECOVERED), r.status[:, 0]
    assert np.max(np.abs(r.points[:, 0] - np.array(truth))) < 0.6


def _texture(seed, shape=(300, 300), sigma=1.0):
    import cv2
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.uniform(0, 255, shape), (0, 0), sigma).astype(np.float32)


def _banks(frame, x, y):
    from fantrack.method.references import context_bank, reference_bank
    return (reference_bank(frame, frame[y - 4:y + 5, x - 4:x + 5], (x, y)),
            context_bank(frame, (x, y), 4, 4))


@pytest.mark.parametrize("sigma", [0.5, 1.0, 1.5])
def test_the_coarse_search_finds_what_the_full_search_finds_and_never_takes_a_miss(sigma):
    from fantrack.tracking import reacquire
    rng = np.random.default_rng(5)
    found = {"coarse": 0, "full": 0}
    for trial in range(50):
        frame = _texture(trial, sigma=sigma)
        x, y = (int(c) for c in rng.integers(110, 190, 2))
        refs, contexts = _banks(frame, x, y)
        centre = (x + rng.integers(-80, 81), y + rng.integers(-80, 81))
        noisy = frame + rng.normal(0, 3, frame.shape).astype(np.float32)
        for how, ctx in (("coarse", contexts), ("full", None)):
            m = reacquire.search(noisy, refs, centre, 96, ctx)
            taken = m.phi >= 0.8 and m.phi - m.second >= 0.1
            right = m.point.tolist() == [x, y]
            assert right or not taken, (trial, how, m)
            found[how] += right and taken
    assert found["coarse"] >= found["full"] and found["coarse"] >= 35, found


def test_two_copies_far_apart_in_a_wide_box_are_not_unique():
    from fantrack.tracking import reacquire
    frame = _texture(1)
    frame[196:213, 36:53] = frame[96:113, 96:113]      # a copy 60 px left, 100 px down
    refs, contexts = _banks(frame, 104, 104)
    m = reacquire.search(frame, refs, (100, 150), 96, contexts)
    assert m.phi > 0.99 and m.second > 0.99 and m.point.tolist() in ([104, 104], [44, 204])


def test_contexts_are_made_when_first_needed_from_the_start_frame_as_it_was():
    # The wide search's contexts are left until a point needs them, then cut
    # from the start frame as it was when tracking began, even if the caller
    # has since written over their array.
    from fantrack import synthetic
    from fantrack.matching import engines as matching
    from fantrack.method import references
    seq = synthetic.runner(length=5, seed=5)
    frames = seq.frames.copy()
    p = Params(presmooth=0.0)
    tracker = fantrack.Tracker(params=p)
    tracker.start(frames[:3], seq.points[:3])
    eager = matching.make_matcher(p).placed_windows(seq.frames[2], seq.points[2, 3])[3]
    frames[2] = 0                                       # the caller reuses its buffer
    for frame in frames[3:]:
        tracker.update(frame)
    assert np.array_equal(tracker._points.context(3), eager)
    assert eager.shape[1:] == references.context_shape(p.u, p.v) and eager.std() > 0


def test_a_point_no_window_can_follow_is_asked_about_at_doubling_gaps(backend):
    # Fresh noise every frame: no match ever passes T, however often the
    # point is placed. A person is asked again at once three times, then
    # after 2, 4, 8... frames, never every frame; in between it is held.
    rng = np.random.default_rng(5)
    frames = rng.uniform(0, 255, (60, 80, 100))
    asked = []

    def person(event):
        asked.append(event.frame_index)
        return (50.0, 40.0)
    r = track(frames, [(50.0, 40.0)], params=Params(presmooth=0.0, backend=backend),
              on_lost=person)
    assert asked == [1, 2, 3, 4, 6, 10, 18, 34]
    status = r.status[1:, 0]
    manual = np.flatnonzero(status == Status.MANUAL) + 1
    assert manual.tolist() == asked
    assert np.all((status == Status.MANUAL) | (status == Status.PREDICTED)), status
    assert np.allclose(r.points[1:, 0], (50.0, 40.0))
