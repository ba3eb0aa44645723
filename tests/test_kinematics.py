import numpy as np
import pytest

from fantrack.io.kinematics import butterworth_lowpass, derivatives, joint_angle, runs_of_finite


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


# ---------------------------------------------------------------- residual analysis
def _noisy_motion(noise, fs=200.0, seconds=3.0, seed=0):
    t = np.arange(int(fs * seconds)) / fs
    clean = 40 * np.sin(2 * np.pi * 1.5 * t) + 15 * np.sin(2 * np.pi * 4.0 * t + 1.0)
    return clean, clean + np.random.default_rng(seed).normal(0, noise, t.size)


def test_residual_analysis_chooses_a_cutoff_above_the_motion_and_below_the_noise():
    from fantrack.io.kinematics import residual_cutoff
    clean, noisy = _noisy_motion(noise=1.0)
    cutoff, (candidates, residuals, noise_level) = residual_cutoff(noisy, 200.0)
    assert 4.0 < cutoff < 25.0, cutoff                  # the motion reaches 4 Hz
    assert len(candidates) == len(residuals) and 0.5 < noise_level < 1.5
    # filtered there, the positions are nearer the clean motion than the raw ones
    smooth = butterworth_lowpass(noisy, cutoff, 200.0)
    assert np.std((smooth - clean)[20:-20]) < 0.6 * np.std((noisy - clean)[20:-20])
    # more noise: a cut-off no higher
    assert residual_cutoff(_noisy_motion(noise=4.0)[1], 200.0)[0] <= cutoff
    with pytest.raises(ValueError, match="every sample is a gap"):
        residual_cutoff(np.full(50, np.nan), 100.0)


# --------------------------------------------------------------------- gap filling
def test_short_gaps_are_filled_by_a_cubic_and_flagged_long_and_end_gaps_are_not():
    from fantrack.io.kinematics import fill_gaps
    t = np.arange(30, dtype=float)
    cubic = 0.01 * t ** 3 - 0.2 * t ** 2 + t
    pos = np.stack([cubic, 2 * cubic], axis=1)[:, None, :]      # (T, 1 point, x y)
    holed = pos.copy()
    holed[[0, 10, 11, 12, 20, 21, 22, 23, 24, 29]] = np.nan     # start, 3 frames, 5 frames, end
    filled, where = fill_gaps(holed, max_gap=3)
    assert where[:, 0].tolist() == [t in (10, 11, 12) for t in range(30)]
    assert np.allclose(filled[10:13], pos[10:13])               # exact on a cubic
    assert np.all(np.isnan(filled[[0, 20, 24, 29]]))            # never extrapolated, long kept
    assert np.array_equal(filled[~where[:, 0]], holed[~where[:, 0]], equal_nan=True)
    # a gap with one measured frame on a side is filled linearly from what there is
    edge = pos.copy()
    edge[[1, 2]] = np.nan
    filled, where = fill_gaps(edge, max_gap=2)
    assert where[1:3, 0].all() and np.all(np.isfinite(filled[1:3]))
