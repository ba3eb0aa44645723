"""The kernel's instruction-set paths: every one gives the bits the baseline gives."""
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

import fantrack
from fantrack import _runtime, _step, synthetic
from fantrack.matching import simd
from fantrack.metrics import point_errors
from fantrack.method.confidence import COEFFICIENTS
from fantrack.matching.engines import CompiledMatcher, StepOutcome

PATHS = simd.paths()


@pytest.fixture
def restore_path():
    before = simd.path()
    yield
    simd.use_path(before)


def test_the_paths_this_cpu_runs():
    assert simd.path() in PATHS
    assert PATHS[-1] in ("sse2", "baseline")
    if sys.platform == "linux" and "avx2" in open("/proc/cpuinfo").read().split():
        # x86-64 with AVX2 (this project's machines): it is the default.
        assert PATHS[0] == "avx2" and "sse2" in PATHS


def _step_case(seed, half, dtype, n_points=40):
    """A step of ``n_points`` with varied speeds (fans from narrow wedges to
    whole discs: rows of 1 to 25 candidates, so every path's full blocks and
    short tails run), windows of ``half``, frames of ``dtype``, anchor on."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (160, 200)), (0, 0), 1.2)
    if dtype == np.uint16:
        tex = tex * 250.0
    elif dtype in (np.float32, np.float64):
        tex = tex * 3.7 - 200.0
    tex = tex.astype(dtype)
    before, after = np.ascontiguousarray(tex[:, 3:]), np.ascontiguousarray(tex[:, :-3])
    m = CompiledMatcher(fantrack.Params(u=half, v=half, v_max=12.0))
    lo = half + 14
    pts = np.column_stack([rng.uniform(lo, before.shape[1] - lo, n_points),
                           rng.uniform(lo, before.shape[0] - lo, n_points)])
    cuts = [m.placed_windows(before, p, contexts=False) for p in pts]
    windows, offsets, refs = (np.stack([c[i] for c in cuts]) for i in range(3))
    speed = rng.uniform(0.0, 8.0, (n_points, 1))
    angle = rng.uniform(0, 2 * np.pi, (n_points, 1))
    step = speed * np.hstack([np.cos(angle), np.sin(angle)])
    hist = np.stack([pts - 2 * step, pts - step, pts], axis=1)
    depth = rng.integers(1, 4, n_points).astype(np.intp)
    searched = np.ones(n_points, dtype=np.uint8)
    return m, (windows, windows, offsets, refs, after, hist, depth, searched)


def _run(matcher, args):
    windows, anchors, offsets, refs, frame, hist, depth, searched = args
    out = StepOutcome.blank(len(windows), matcher.params.n_max, windows.shape[1:])
    out.rows[:] = np.nan
    out.fresh[:] = np.nan
    _step.step_points(matcher._config, windows, anchors, offsets, refs, frame, hist, depth,
                     searched, **out.kernel_arrays())
    return out


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("seed, half, dtype", [(0, 4, np.uint8), (1, 1, np.uint8),
                                               (2, 7, np.uint16), (3, 2, np.float32),
                                               (4, 10, np.float64), (5, 3, np.uint8)])
def test_every_path_gives_the_baselines_bits(restore_path, path, seed, half, dtype):
    m, args = _step_case(seed, half, dtype)
    simd.use_path(PATHS[-1])
    base = _run(m, args)
    simd.use_path(path)
    got = _run(m, args)
    assert np.count_nonzero(base.n_keep) > 20      # most points found: a real test
    assert base.n_region.max() > 200 and base.n_region.min() < 40   # discs and wedges
    for name, a, b in zip(base._fields, base, got):
        np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.parametrize("path", PATHS)
def test_every_path_tracks_the_same(restore_path, path):
    seq = synthetic.runner(length=25, seed=3)
    simd.use_path(PATHS[-1])
    base = fantrack.track(seq.frames, seq.points[:3])
    simd.use_path(path)
    got = fantrack.track(seq.frames, seq.points[:3])
    np.testing.assert_array_equal(base.points, got.points)
    np.testing.assert_array_equal(base.confidence, got.confidence)
    errors = point_errors(got.points, seq.points)
    assert np.mean(errors <= 4.0) > 0.8             # and it tracks


def test_use_path_names_what_is_allowed(restore_path):
    with pytest.raises(ValueError, match=r"name='avx1024' must be one of"):
        simd.use_path("avx1024")
    with pytest.raises(TypeError, match="name=2 must be a str"):
        simd.use_path(2)
    assert simd.path() in PATHS                   # unchanged by the refusals


def _path_in_fresh_process(value):
    return subprocess.run([sys.executable, "-c", "import fantrack; print(fantrack.matching.simd.path())"],
                          capture_output=True, text=True,
                          env={**os.environ, "FANTRACK_SIMD": value})


def test_the_environment_picks_a_path_and_a_wrong_name_warns():
    for name in PATHS:
        run = _path_in_fresh_process(name)
        assert run.returncode == 0 and run.stdout.strip() == name
    bad = _path_in_fresh_process("neon9")
    assert bad.returncode == 0 and bad.stdout.strip() == PATHS[0]
    assert "FANTRACK_SIMD='neon9' is not a path this CPU runs" in bad.stderr


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float64])
def test_every_fan_pixel_scores_as_the_single_window_ncc(restore_path, path, dtype):
    """The step scores a fan's pixels a row at a time (the vector normalisation
    of cross.h, then each window as the single-window NCC decides it): every
    kept pixel's Phi against ncc_patch at that pixel, over a frame holding
    plain texture, a bright faint texture (window variances near the integral
    images' rounding: summed again) and a flat patch (Phi 0)."""
    from fantrack.method.similarity import phi_patch
    rng = np.random.default_rng(11)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (80, 80)), (0, 0), 1.0)
    high = {np.uint8: 200.0, np.uint16: 65000.0, np.float64: 1e9}[dtype]
    frame = tex.copy()
    frame[:, 40:] = high + (tex[:, 40:] - tex[:, 40:].min()) * 0.02   # bright and faint
    frame[30:50, 20:40] = 77.0                                           # flat
    if dtype != np.float64:
        frame = np.round(frame)
    frame = np.ascontiguousarray(frame.astype(dtype))
    half, n_max = 3, 700
    from fantrack import _config, _step
    config = _config.StepConfig(
        threshold=-1.0, theta=1e9, v_max=14.0, beta_min=10.0, beta_max=360.0, r_min=1.0,
        w1=0.15, w2=0.15, w3=0.7, v0=5.0, anchor_threshold=1.0, n_max=n_max,
        anchor_radius=1, subpixel="off", confidence=COEFFICIENTS)
    simd.use_path(path)
    for centre in [(30, 30), (40, 40), (50, 25)]:
        template = np.ascontiguousarray(frame[centre[1] - half:centre[1] + half + 1,
                                              centre[0] - half + 1:centre[0] + half + 2],
                                        dtype=np.float64)[None]
        hist = np.array([[centre]], dtype=np.float64)
        out = StepOutcome.blank(1, n_max, template.shape[1:])
        _step.step_points(config, template, template, np.zeros((1, 2)), template[:, None], frame,
                         hist, np.ones(1, np.intp), np.ones(1, np.uint8), **out.kernel_arrays())
        k = int(out.n_keep[0])
        assert k == out.n_region[0] > 300            # the whole disc kept
        pixels = out.rows[0, :k, :2].astype(np.intp)
        expect = phi_patch(template[0], frame, pixels)
        np.testing.assert_allclose(out.rows[0, :k, 4], expect, rtol=0, atol=1e-12)
        assert np.any(out.rows[0, :k, 4] == 0.0) or centre != (30, 30)   # flat windows: 0


@pytest.mark.parametrize("path", PATHS)
def test_every_path_stretches_luma_to_the_full_range_table(restore_path, path):
    """The video reader's stretch on each path (AVX2: 32 pixels at once, then
    the baseline's 16 and its scalar tail) is _FULL_RANGE for every input."""
    from fantrack.io.video import _FULL_RANGE
    simd.use_path(path)
    every = np.tile(np.arange(256, dtype=np.uint8), 3)[None]
    for width in (768, 767, 737, 31, 17, 15, 1):            # blocks of 32 and 16, tails
        out = np.empty((1, width), np.uint8)
        _runtime.full_range_luma(every, out)
        np.testing.assert_array_equal(out[0], _FULL_RANGE[every[0, :width]])
    rows = np.random.default_rng(9).integers(0, 256, (40, 96), dtype=np.uint8)
    out = np.empty((37, 75), np.uint8)                     # rows a line size (96) apart
    _runtime.full_range_luma(rows, out)
    np.testing.assert_array_equal(out, _FULL_RANGE[rows[:37, :75]])
