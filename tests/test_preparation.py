"""Frames as matched: presmoothed only around the points a step reads, the same pixels
as a whole-frame smoothing wherever they are read."""
import numpy as np
import pytest

import fantrack
from fantrack.tracking import prefilter
from fantrack.matching.engines import CompiledMatcher, ReferenceMatcher
from fantrack.tracking.preparation import MatchedFrame
from fantrack.method.similarity import kernel_frame


def _grey(rng, shape, dtype):
    if dtype == np.uint8:
        return rng.integers(0, 256, shape).astype(np.uint8)
    if dtype == np.uint16:
        return rng.integers(0, 65536, shape).astype(np.uint16)
    return rng.normal(100.0, 40.0, shape)


def _inside(shape, points, reach):
    """Pixels within ``reach`` (a square) of any point, (H, W) bool."""
    ys, xs = np.mgrid[:shape[0], :shape[1]]
    near = np.zeros(shape, bool)
    for x, y in points:
        near |= (np.abs(xs - x) <= reach) & (np.abs(ys - y) <= reach)
    return near


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float64])
@pytest.mark.parametrize("sigma", [0.5, 0.7, 1.5, 3.0])
def test_around_gives_the_whole_frames_pixels_within_reach(dtype, sigma):
    # Bit for bit (float frames are smoothed whole, where a box would differ
    # from the whole frame in the last bit).
    rng = np.random.default_rng(int(sigma * 10))
    grey = _grey(rng, (120, 170), dtype)
    whole = kernel_frame(prefilter.smooth_frame(grey, sigma))
    # Points anywhere, corners and borders included.
    for points in ([(0.0, 0.0)], [(169.0, 119.0)], [(3.2, 60.7), (20.0, 10.4)],
                   [(90.5, 118.0), (150.0, 100.0)], rng.uniform(0, 60, (3, 2))):
        points = np.asarray(points, dtype=np.float64)
        part = MatchedFrame(grey, sigma).around(points, reach=9)
        near = _inside(grey.shape, points, 9)
        assert part.dtype == whole.dtype
        np.testing.assert_array_equal(part[near], whole[near])


def test_the_whole_frame_is_made_only_when_asked_and_once():
    grey = np.random.default_rng(1).integers(0, 256, (300, 400)).astype(np.uint8)
    frame = MatchedFrame(grey, 0.7)
    frame.around(np.array([(50.0, 60.0)]), reach=20)
    assert frame._whole is None
    whole = frame.whole()
    assert frame.whole() is whole
    assert frame.around(np.array([(50.0, 60.0)]), reach=20) is whole
    np.testing.assert_array_equal(whole, prefilter.smooth_frame(grey, 0.7))
    floating = MatchedFrame(grey.astype(np.float64), 0.7)
    assert floating.around(np.array([(50.0, 60.0)]), reach=20) is floating.whole()


def test_without_smoothing_and_for_points_all_over_the_frame_it_is_one_array():
    grey = np.random.default_rng(2).integers(0, 256, (100, 100)).astype(np.uint8)
    plain = MatchedFrame(grey, 0.0)
    assert plain.around(np.array([(5.0, 5.0)]), 3) is plain.whole()
    spread = MatchedFrame(grey, 0.7)           # a box over half the frame: smoothed whole
    assert spread.around(np.array([(10.0, 10.0), (90.0, 90.0)]), 5) is spread.whole()
    empty = MatchedFrame(grey, 0.7)
    assert empty.around(np.empty((0, 2)), 5) is empty.whole()


@pytest.mark.parametrize("matcher_class", [CompiledMatcher, ReferenceMatcher])
def test_a_step_reads_the_frame_only_within_the_matchers_reach(matcher_class):
    """The step on a frame whose every pixel beyond the reach is wrong gives what it
    gives on the whole frame: points found at the edge of the widest search (one
    position known: the disc of V_max), points by the border, anchors on."""
    import cv2
    rng = np.random.default_rng(5)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (160, 220)), (0, 0), 2.0)
    params = fantrack.Params(v_max=14.0, anchor_radius=4)
    m = matcher_class(params)
    lo, hi = (params.u, params.v), (219 - params.u, 159 - params.v)
    for trial, shift in enumerate([(9, 10), (-10, -9), (13, 0), (0, -13), (3, 5), (-2, 1)] * 2):
        before = base.astype(np.uint8)
        after = np.roll(base, (shift[1], shift[0]), axis=(0, 1)).astype(np.uint8)
        n = 3
        last = np.clip(np.column_stack([rng.uniform(5, 214, n), rng.uniform(5, 154, n)]), lo, hi)
        hist = np.clip(np.stack([last - 2 * np.asarray(shift), last - shift, last], axis=1), lo, hi)
        depth = np.full(n, 1 if trial % 2 else 3, dtype=np.intp)
        cuts = [m.placed_windows(before, p, contexts=False) for p in hist[:, -1]]
        windows, offsets, refs = (np.stack([c[i] for c in cuts]) for i in range(3))
        whole = m.step(windows, windows, offsets, refs, after, hist, depth)
        spoiled = after.copy()
        spoiled[~_inside(after.shape, hist[:, -1], m.reach)] = 255 * (trial % 2)
        part = m.step(windows, windows, offsets, refs, spoiled, hist, depth)
        np.testing.assert_array_equal(part.n_keep, whole.n_keep)
        kept = whole.n_keep > 0
        for name in ("tracked", "reported", "phi", "score", "reference_phi", "confidence"):
            np.testing.assert_array_equal(getattr(part, name), getattr(whole, name), err_msg=name)
        np.testing.assert_array_equal(part.fresh[kept], whole.fresh[kept])


def test_only_the_points_among_those_read_set_the_box():
    grey = np.random.default_rng(3).integers(0, 256, (120, 160)).astype(np.uint8)
    frame = MatchedFrame(grey, 0.7)
    points = np.array([(40.0, 50.0), (np.nan, np.nan), (150.0, 110.0)])
    part = frame.around(points, 6, among=np.array([True, False, False]))
    whole = frame.whole()
    assert part is not whole                          # a box around (40, 50) alone
    np.testing.assert_array_equal(part[44:57, 34:47], whole[44:57, 34:47])
    assert frame.around(points, 6, among=np.zeros(3, bool)) is whole   # none read
