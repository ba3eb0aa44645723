"""Property-based tests (hypothesis) of every compiled kernel entry point against
the plain NumPy reference: every pixel type, bright offsets up to 1e8 and bright
blocks inside the searched box, where integral images lose their precision."""
import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

import fantrack
from fantrack import _ncc, _step
from fantrack._config import StepConfig
from fantrack.method import motion
from fantrack.method.confidence import COEFFICIENTS
from fantrack.matching.engines import StepOutcome
from fantrack.matching._numpy_kernel import (FLAT_DEVIATION, anchor_match_reference, cut_patch_reference,
                                 ncc_patch_reference, step_point_reference)

DTYPES = ("uint8", "uint16", "float32", "float64")
# Reproducible in CI; each test runs its examples in a few seconds.
SETTINGS = settings(max_examples=300, deadline=None, derandomize=True)
TOLERANCE = 1e-6


@st.composite
def frames(draw, min_side=12, max_side=36):
    """A frame of one pixel type: a smooth or rough texture of some contrast
    at some level (offsets up to 1e8 for floats), sometimes with a block far
    brighter than the rest."""
    dtype = draw(st.sampled_from(DTYPES))
    h = draw(st.integers(min_side, max_side))
    w = draw(st.integers(min_side, max_side))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    texture = rng.normal(0.0, 1.0, (h, w))
    if draw(st.booleans()):
        import cv2
        texture = cv2.GaussianBlur(texture, (0, 0), draw(st.floats(0.5, 3.0)))
        texture /= texture.std() or 1.0
    if dtype == "uint8":
        level, contrast, top = draw(st.floats(20, 235)), draw(st.floats(0.5, 60)), 255
    elif dtype == "uint16":
        level, contrast, top = draw(st.floats(100, 65400)), draw(st.floats(0.5, 3000)), 65535
    else:
        level = draw(st.sampled_from([0.0, 1.0, 1e3, 6e4, 1e6, 1e8, -1e8]))
        # float32 keeps 24 bits: contrast well above its step at that level
        least = 1e-3 if dtype == "float64" else max(1e-3, abs(level) * 2e-6)
        contrast, top = draw(st.floats(least, max(least * 10, 1e3))), None
    frame = level + contrast * texture
    if draw(st.booleans()):
        y0, x0 = draw(st.integers(0, h - 4)), draw(st.integers(0, w - 4))
        frame[y0:y0 + draw(st.integers(2, 10)), x0:x0 + draw(st.integers(2, 10))] = (
            top if top is not None else level + 1e8)
    if top is not None:
        frame = np.clip(np.rint(frame), 0, top)
    return np.ascontiguousarray(frame.astype(dtype))


def _clearly_flat_or_not(window):
    """False for windows whose spread is within a factor 100 of the flatness
    bound: there the two implementations may rightly round either way."""
    w = np.asarray(window, dtype=np.float64)
    spread = float(np.sqrt(np.mean((w - w.mean()) ** 2)))
    bound = FLAT_DEVIATION * abs(float(w.mean()))
    return not (bound / 100 < spread < bound * 100)


@SETTINGS
@given(frame=frames(), data=st.data())
def test_ncc_patch_matches_the_reference(frame, data):
    h, w = frame.shape
    u = data.draw(st.integers(1, min(5, (w - 1) // 2)))
    v = data.draw(st.integers(1, min(5, (h - 1) // 2)))
    tx, ty = data.draw(st.integers(u, w - 1 - u)), data.draw(st.integers(v, h - 1 - v))
    template = frame[ty - v:ty + v + 1, tx - u:tx + u + 1].astype(np.float64)
    k = data.draw(st.integers(1, 12))
    xs = data.draw(st.lists(st.integers(u, w - 1 - u), min_size=k, max_size=k))
    ys = data.draw(st.lists(st.integers(v, h - 1 - v), min_size=k, max_size=k))
    cands = np.ascontiguousarray(np.column_stack([xs, ys]), dtype=np.intp)
    windows = [frame[y - v:y + v + 1, x - u:x + u + 1] for x, y in cands]
    assume(_clearly_flat_or_not(template) and all(map(_clearly_flat_or_not, windows)))
    got = np.empty(k)
    _ncc.ncc_patch(np.ascontiguousarray(template), frame, cands, got)
    ref = ncc_patch_reference(template, frame, cands)
    assert np.max(np.abs(got - ref)) <= TOLERANCE, (got, ref)


@SETTINGS
@given(frame=frames(), data=st.data())
def test_cut_patch_matches_the_reference(frame, data):
    h, w = frame.shape
    u = data.draw(st.integers(1, min(5, (w - 1) // 2)))
    v = data.draw(st.integers(1, min(5, (h - 1) // 2)))
    x = data.draw(st.floats(u, w - 1 - u))
    y = data.draw(st.floats(v, h - 1 - v))
    out = np.empty((2 * v + 1, 2 * u + 1))
    _ncc.cut_patch(frame, x, y, out)
    ref = cut_patch_reference(frame, x, y, u, v)
    scale = max(1.0, float(np.max(np.abs(frame.astype(np.float64)))))
    assert np.max(np.abs(out - ref)) <= 1e-12 * scale


def _config(params):
    return StepConfig(
        threshold=params.threshold, theta=params.theta, v_max=params.v_max,
        beta_min=params.beta_min, beta_max=params.beta_max, r_min=params.r_min, w1=params.w1,
        w2=params.w2, w3=params.w3, v0=params.speed_scale,
        anchor_threshold=params.anchor_threshold, n_max=params.n_max,
        anchor_radius=params.anchor_radius, subpixel=params.subpixel, confidence=COEFFICIENTS)


def _step_case(frame, data):
    """A drawn one-point step: (params, history (1, 3, 2), template, references
    (1, 2, 2v+1, 2u+1)), the template cut at or next to the last position."""
    h, w = frame.shape
    half = data.draw(st.integers(1, 4))
    mode = data.draw(st.sampled_from(["off", "report", "track"]))
    params = fantrack.Params(u=half, v=half, threshold=data.draw(st.floats(-0.5, 0.6)),
                             v_max=data.draw(st.floats(2, 10)), n_max=data.draw(st.integers(1, 5)),
                             anchor_threshold=data.draw(st.sampled_from([0.3, 0.7, 1.0])),
                             anchor_radius=data.draw(st.integers(1, 3)), subpixel=mode)
    lo, hi = half + 4, (w - 1 - half - 4, h - 1 - half - 4)
    p = np.array([data.draw(st.integers(lo, hi[0])), data.draw(st.integers(lo, hi[1]))], float)
    step = np.array([data.draw(st.floats(-3, 3)), data.draw(st.floats(-3, 3))])
    history = np.ascontiguousarray(np.stack([p - 2 * step, p - step, p])[None])
    if mode != "track":
        history = np.rint(history)
    template = cut_patch_reference(frame, *(p + data.draw(st.sampled_from([0.0, 1.0]))), half,
                                   half)
    assume(_clearly_flat_or_not(template))
    references = np.ascontiguousarray(np.stack([template, template[::-1]])[None])
    return params, history, template, references


def _assume_no_near_ties(params, frame, history, template, ref):
    """Near-ties could rightly go either way: Phi values at the threshold or
    next to each other anywhere in the fan, F values among those kept."""
    geometry = motion.fan_geometry(history[0], params.v_max, params.beta_min,
                                   params.beta_max, params.r_min)
    phis = np.sort(ncc_patch_reference(template, frame,
                                       motion.fan_region(*geometry, frame.shape, params.u,
                                                         params.v)))
    assume(not np.any(np.abs(phis - params.threshold) < 1e-6))
    assume(not np.any(np.diff(phis) < 1e-6))
    if len(ref.rows) > 1:
        assume(np.min(np.diff(np.sort(ref.rows[:, 5]))) > 1e-6)


def _assert_same_step(out, ref):
    k = len(ref.rows)
    assert out["n_region"][0] == ref.n_region
    assert out["n_keep"][0] == k and out["best"][0] == ref.best
    if k:
        assert np.allclose(out["rows"][0, :k], ref.rows, rtol=0, atol=TOLERANCE)
        assert abs(out["reference_phi"][0] - ref.reference_phi) <= TOLERANCE


@SETTINGS
@given(frame=frames(min_side=24, max_side=48), data=st.data())
def test_step_points_matches_the_reference_step(frame, data):
    params, history, template, references = _step_case(frame, data)
    ref = step_point_reference(params, template, template, np.zeros(2), references[0], frame,
                               history[0])
    _assume_no_near_ties(params, frame, history, template, ref)
    out = StepOutcome.blank(1, params.n_max, template.shape).kernel_arrays()
    _step.step_points(_config(params), np.ascontiguousarray(template[None]),
                     np.ascontiguousarray(template[None]), np.zeros((1, 2)), references, frame,
                     history, np.array([3], np.intp), np.ones(1, np.uint8), **out)
    _assert_same_step(out, ref)


@SETTINGS
@given(frame=frames(min_side=24, max_side=48), data=st.data())
def test_step_points_with_earlier_anchors_matches_the_reference_step(frame, data):
    """Windows where the point was placed before pull when they match best,
    with their own offsets, and count towards the likeness."""
    params, history, template, references = _step_case(frame, data)
    u, p = params.u, history[0, -1]
    slots = data.draw(st.integers(1, 3))
    count = data.draw(st.integers(0, slots))
    windows = np.zeros((1, slots, 2 * u + 1, 2 * u + 1))
    # The point's window as it looked at other placements: one exact cut
    # near it, others turned (they match less well); the anchor flipped.
    turns = (lambda w: w, np.transpose, np.fliplr)
    for e in range(count):
        shift = [data.draw(st.integers(-2, 2)), data.draw(st.integers(-2, 2))]
        windows[0, e] = turns[e](cut_patch_reference(frame, *(np.rint(p) + shift), u, u))
    offsets = np.ascontiguousarray(data.draw(st.lists(st.floats(-0.5, 0.5), min_size=2 * slots,
                                                      max_size=2 * slots)), float)
    offsets = offsets.reshape(1, slots, 2)
    anchor = np.flipud(cut_patch_reference(frame, *(np.rint(p) + (1, -1)), u, u)).copy()
    assume(all(map(_clearly_flat_or_not, [anchor] + list(windows[0, :count]))))
    earlier = list(zip(windows[0, :count], offsets[0, :count]))
    ref = step_point_reference(params, template, anchor, np.array([0.25, -0.25]),
                               references[0], frame, history[0], earlier)
    _assume_no_near_ties(params, frame, history, template, ref)
    if params.anchor_threshold < 1.0 and ref.best >= 0:
        # Which anchor pulls must not hang on rounding: their best NCCs apart
        # and away from the threshold.
        unpulled = step_point_reference(params.replace(anchor_threshold=1.0), template, anchor,
                                        np.zeros(2), references[0], frame, history[0])
        at = unpulled.rows[unpulled.best, 0:2]
        bests = [anchor_match_reference(w, frame, at, params.anchor_radius,
                                        params.subpixel != "off")[0]
                 for w in [anchor] + list(windows[0, :count])]
        finite = np.sort([b for b in bests if np.isfinite(b)])
        assume(not np.any(np.diff(finite) < 1e-6))
        assume(not np.any(np.abs(finite - params.anchor_threshold) < 1e-6))
    out = StepOutcome.blank(1, params.n_max, template.shape).kernel_arrays()
    _step.step_points(_config(params), np.ascontiguousarray(template[None]),
                     np.ascontiguousarray(anchor[None]), np.array([[0.25, -0.25]]), references,
                     frame, history, np.array([3], np.intp), np.ones(1, np.uint8), **out,
                     earlier_anchors=windows, earlier_offsets=offsets,
                     earlier_counts=np.array([count], np.intp))
    _assert_same_step(out, ref)


def test_a_flat_anchor_never_pulls_in_either_engine():
    """At anchor_threshold 0 a flat anchor's best NCC (0 everywhere) would reach
    the threshold: neither engine takes it, so the step is the unpulled one;
    an earlier window that does match still pulls, in both."""
    import cv2
    rng = np.random.default_rng(5)
    frame = np.ascontiguousarray(cv2.GaussianBlur(rng.uniform(0, 255, (40, 40)), (0, 0), 1.2))
    params = fantrack.Params(u=3, v=3, anchor_threshold=0.0, anchor_radius=2, subpixel="report")
    history = np.array([[(14.0, 20.0), (17.0, 20.0), (20.0, 20.0)]])
    template = cut_patch_reference(frame, 23.0, 20.0, 3, 3)
    references = np.ascontiguousarray(template[None, None])
    flat = np.full_like(template, 100.0)
    match = cut_patch_reference(frame, 24.0, 21.0, 3, 3)       # one pixel off the best spot
    unpulled = step_point_reference(params.replace(anchor_threshold=1.0), template, flat,
                                    np.zeros(2), references[0], frame, history[0])
    for earlier in ([], [(match, np.array([0.25, 0.0]))]):
        ref = step_point_reference(params, template, flat, np.zeros(2), references[0], frame,
                                   history[0], earlier)
        out = StepOutcome.blank(1, params.n_max, template.shape).kernel_arrays()
        extra = {} if not earlier else dict(
            earlier_anchors=np.ascontiguousarray(match[None, None]),
            earlier_offsets=np.array([[[0.25, 0.0]]]), earlier_counts=np.array([1], np.intp))
        _step.step_points(_config(params), np.ascontiguousarray(template[None]),
                         np.ascontiguousarray(flat[None]), np.zeros((1, 2)), references, frame,
                         history, np.array([3], np.intp), np.ones(1, np.uint8), **out, **extra)
        _assert_same_step(out, ref)
        chosen = ref.rows[ref.best]
        if not earlier:
            assert np.array_equal(ref.rows, unpulled.rows)
        else:         # pulled to the earlier window's spot, reported with its offset
            assert chosen[2:4] == pytest.approx((24.25, 21.0), abs=0.3)
            assert not np.allclose(ref.rows[ref.best], unpulled.rows[unpulled.best])


def test_the_precision_findings_are_answered():
    """The two cases found by hand: a faint texture at a high level, and a
    bright block inside the searched box."""
    rng = np.random.default_rng(0)
    f16 = np.round(60000 + rng.normal(0, 0.5, (60, 60))).astype(np.uint16)
    template = np.ascontiguousarray(f16[26:35, 26:35], dtype=np.float64)
    out = np.empty(1)
    _ncc.ncc_patch(template, f16, np.array([[30, 30]], np.intp), out)
    assert out[0] == pytest.approx(1.0, abs=1e-12)
    f = rng.uniform(0, 255, (60, 60))
    f[5:15, 5:15] = 1e8
    template = np.ascontiguousarray(f[36:45, 36:45])
    cands = np.array([[40, 40], [10, 10], [38, 41], [45, 30]], np.intp)
    out = np.empty(4)
    _ncc.ncc_patch(template, f, cands, out)
    assert np.allclose(out, ncc_patch_reference(template, f, cands), atol=1e-9)
    assert out[0] == pytest.approx(1.0) and out[1] == 0.0      # the block itself is flat
