"""The presmoothing decision's statistics against plain whole-frame
computations of the same definitions (``fantrack.tracking.prefilter`` measures them on
patches cut from the frame, for speed on large frames and many points)."""
import math

import cv2
import numpy as np
import pytest

from fantrack.tracking import prefilter

MASK = np.array([[1.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 1.0]])
MAD_TO_SIGMA = 1.0 / (0.6745 * 6.0)


def eight_bit(frame):
    f = frame.astype(np.float64)
    if frame.dtype == np.uint16:
        return f / 257.0
    if frame.dtype != np.uint8:
        return f * (255.0 / (f.max() - f.min()))
    return f


def noise_on_patches(f, placed, patch):
    """The second-difference noise estimate on the patches of at most 64 of
    the points (every point's when there are fewer), the whole frame ``f``
    given as float64."""
    height, width = f.shape
    sampled = sorted(set(np.linspace(0, len(placed) - 1, min(len(placed), 64)).round()
                         .astype(int).tolist()))
    residuals = []
    for k in sampled:
        x, y = placed[k]
        cut = f[max(y - patch, 0):min(y + patch + 1, height),
                max(x - patch, 0):min(x + patch + 1, width)]
        if min(cut.shape) >= 3:
            residuals.append(cv2.filter2D(cut, -1, MASK)[1:-1, 1:-1].ravel())
    if not residuals:
        return 0.0
    return float(np.median(np.abs(np.concatenate(residuals)))) * MAD_TO_SIGMA


def window_stds(f, placed, u, v):
    return np.array([f[y - v:y + v + 1, x - u:x + u + 1].std() for x, y in placed])


def reference_contrast_to_noise(frame, points, u, v):
    f = frame.astype(np.float64)
    placed = np.rint(points).astype(int)
    noise = noise_on_patches(f, placed, 24)
    return math.inf if noise == 0.0 else float(np.median(window_stds(f, placed, u, v))) / noise


def reference_coarse_noise(frame, points):
    f = eight_bit(frame)
    f = f[:f.shape[0] // 2 * 2, :f.shape[1] // 2 * 2]
    half = cv2.resize(f, (f.shape[1] // 2, f.shape[0] // 2), interpolation=cv2.INTER_AREA)
    placed = np.rint(points).astype(int) // 2
    placed = np.clip(placed, 0, [half.shape[1] - 1, half.shape[0] - 1])
    return noise_on_patches(half, placed, 12)


def random_case(rng, dtype):
    height, width = rng.integers(23, 140, size=2)
    texture = cv2.GaussianBlur(rng.uniform(0, 1, (height, width)), (0, 0),
                               float(rng.uniform(0.5, 3)))
    noisy = texture + rng.normal(0, float(rng.uniform(0, 0.1)), texture.shape)
    top = {np.uint8: 255, np.uint16: 65535}.get(dtype, 1.0)
    frame = np.clip(noisy, 0, 1) * top
    frame = frame.round().astype(dtype) if dtype in (np.uint8, np.uint16) else frame.astype(dtype)
    n = int(rng.choice([1, 3, 7, 80]))            # 80: more than the 64 the noise is sampled at
    points = np.column_stack([rng.uniform(4, width - 5, n), rng.uniform(4, height - 5, n)])
    return frame, points


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_the_decisions_statistics_match_their_whole_frame_definitions(dtype):
    rng = np.random.default_rng(5)
    for _ in range(40):
        frame, points = random_case(rng, dtype)
        placed = np.rint(points).astype(int)
        got = (prefilter.contrast_to_noise(frame, points, 4, 4),
               prefilter.window_spread(frame, points, 4, 4),
               prefilter.coarse_noise(frame, points))
        want = (reference_contrast_to_noise(frame, points, 4, 4),
                float(np.median(window_stds(eight_bit(frame), placed, 4, 4))),
                reference_coarse_noise(frame, points))
        if dtype is np.uint8:      # integers: every sum is exact, whatever its order
            assert got == want
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12)


def test_a_noise_free_frame_reads_as_infinitely_clean():
    flat = np.full((40, 50), 7, np.uint8)
    assert prefilter.contrast_to_noise(flat, [(20, 20)], 4, 4) == math.inf
    assert prefilter.coarse_noise(flat, [(20, 20)]) == 0.0
    assert prefilter.auto_sigma(flat, [(20, 20)], 4, 4) == prefilter.AUTO_SIGMA   # faint windows
