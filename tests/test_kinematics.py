import numpy as np
import pytest

from fantrack.kinematics import butterworth_lowpass, derivatives, joint_angle, runs_of_finite


def _amplitude(y, t, f):
    """Least-squares amplitude of the f-Hz component of y."""
    basis = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(*coef))


@pytest.mark.parametrize("f, expected", [
    (1.0, 1.0),        # pass band
    (10.0, 0.7071),    # -3 dB at the cut-off, both passes together
    (30.0, None),      # stop band
])
def test_butterworth_gain(f, expected):
    fs, cutoff = 100.0, 10.0
    t = np.arange(3000) / fs
    y = butterworth_lowpass(np.sin(2 * np.pi * f * t), cutoff, fs)
    mid = slice(500, 2500)
    gain = _amplitude(y[mid], t[mid], f)
    # exact digital response of the forward-backward pair
    ratio = np.tan(np.pi * f / fs) / np.tan(np.pi * cutoff / fs)
    theory = 1.0 / (1.0 + (np.sqrt(2) - 1) * ratio ** 4)
    assert gain == pytest.approx(theory, abs=2e-3)
    if expected is not None:
        assert gain == pytest.approx(expected, abs=2e-3)
    else:
        assert gain < 0.02


def test_butterworth_has_no_lag_and_keeps_gaps():
    fs = 100.0
    t = np.arange(400) / fs
    x = np.sin(2 * np.pi * 2 * t)
    x[150:160] = np.nan
    y = butterworth_lowpass(x, 8.0, fs)
    assert np.all(np.isnan(y[150:160])) and np.all(np.isfinite(y[:150])) and np.all(np.isfinite(y[160:]))
    # zero lag: the filtered sine stays in phase with the input, away from the ends
    assert np.max(np.abs(y[30:120] - x[30:120])) < 0.01


def test_butterworth_leaves_runs_too_short_to_filter():
    x = np.array([1.0, 5.0, 2.0, np.nan, 3.0, 9.0])
    assert np.array_equal(butterworth_lowpass(x, 5.0, 100.0), x, equal_nan=True)


@pytest.mark.parametrize("cutoff, fs", [(50.0, 100.0), (0.0, 100.0), (5.0, float("nan"))])
def test_butterworth_bad_arguments(cutoff, fs):
    with pytest.raises(ValueError):
        butterworth_lowpass(np.zeros(50), cutoff, fs)


def test_runs_of_finite():
    assert runs_of_finite(np.array([np.nan, 1, 2, np.nan, 3])) == [(1, 3), (4, 5)]


def test_derivatives_on_a_parabola_with_units():
    t = np.arange(10.0)
    p = np.stack([t ** 2, 3 * t], axis=1)              # px
    v, a = derivatives(p)
    assert np.allclose(v[1:-1, 0], 2 * t[1:-1]) and np.allclose(v[1:-1, 1], 3)
    assert np.allclose(a[1:-1, 0], 2) and np.allclose(a[1:-1, 1], 0)
    assert np.all(np.isnan(v[[0, -1]])) and np.all(np.isnan(a[[0, -1]]))
    v2, a2 = derivatives(p, fps=100.0, scale=0.01)     # 1 px = 1 cm, 100 fps
    assert np.allclose(v2[1:-1], v[1:-1] * 1.0) and np.allclose(a2[1:-1], a[1:-1] * 100.0)


def test_derivatives_do_not_bridge_gaps():
    p = np.stack([np.arange(8.0), np.zeros(8)], axis=1)
    p[4] = np.nan
    v, a = derivatives(p)
    assert np.all(np.isnan(v[3:6])) and np.allclose(v[1:3, 0], 1) and np.allclose(v[6, 0], 1)


def test_joint_angle():
    assert joint_angle((0, 0), (1, 0), (2, 0)) == pytest.approx(180.0)
    assert joint_angle((0, 0), (1, 0), (1, 5)) == pytest.approx(90.0)
    assert joint_angle((0, 0), (1, 0), (0, 0.0001)) == pytest.approx(0.0, abs=0.01)
    got = joint_angle(np.array([[0, 0], [np.nan, 0]]), np.array([[1, 1], [1, 1]]),
                      np.array([[2, 0], [2, 0]]))
    assert got[0] == pytest.approx(90.0) and np.isnan(got[1])
    assert np.isnan(joint_angle((1, 1), (1, 1), (2, 0)))
