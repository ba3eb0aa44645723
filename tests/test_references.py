"""A placed point's reference windows: the rotated copies are what OpenCV's own rotation gives."""
import cv2
import numpy as np
import pytest

from fantrack.method.references import ROTATIONS, _rotation_about, reference_bank


def _opencv_rotation(cx, cy, angle, u, v):
    m = cv2.getRotationMatrix2D((cx, cy), angle, 1.0)
    m[:, 2] += (u - cx, v - cy)
    return m


def test_the_rotation_is_opencvs_bit_for_bit():
    rng = np.random.default_rng(0)
    for cx, cy in rng.uniform(0, 3000, (2000, 2)):
        for angle in ROTATIONS + (90.0, -7.5, 33.3):
            u, v = (int(h) for h in rng.integers(1, 12, 2))
            assert np.array_equal(_rotation_about(cx, cy, angle, u, v),
                                  _opencv_rotation(cx, cy, angle, u, v)), (cx, cy, angle)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float64])
def test_the_bank_is_the_window_and_its_warped_copies(dtype):
    rng = np.random.default_rng(1)
    frame = (rng.uniform(0, 250, (60, 80)) * (200 if dtype == np.uint16 else 1)).astype(dtype)
    src = frame if frame.dtype == np.uint8 else frame.astype(np.float32)
    for x, y in [(40.0, 30.0), (4.0, 4.0), (75.5, 55.25)]:
        window = rng.uniform(0, 1, (9, 11))
        bank = reference_bank(frame, window, (x, y))
        assert bank.shape == (1 + len(ROTATIONS), 9, 11) and bank.dtype == np.float64
        np.testing.assert_array_equal(bank[0], window)
        for k, angle in enumerate(ROTATIONS, start=1):
            expect = cv2.warpAffine(src, _opencv_rotation(x, y, angle, 5, 4), (11, 9),
                                    flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            np.testing.assert_array_equal(bank[k], expect.astype(np.float64))
