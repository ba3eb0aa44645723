import numpy as np
import pytest

from fantrack import path_deviation, smooth_trajectory
from fantrack.method.smoothing import triple_deviation


def test_triple_deviation_hand_values():
    # straight, same speed: no deviation
    assert triple_deviation((0, 0), (3, 0), (6, 0), 0.5, 0.5, 12) == pytest.approx(0.0)
    # right angle, same speed: w1 * (1 - 0)
    assert triple_deviation((0, 0), (3, 0), (3, 3), 0.5, 0.5, 12) == pytest.approx(0.5)
    # straight, speed 1 then 4: w2 * (1 - 2*sqrt(4)/5) = 0.5 * 0.2
    assert triple_deviation((0, 0), (1, 0), (5, 0), 0.5, 0.5, 12) == pytest.approx(0.1)
    # stop after moving 3 px: w1 + w2 * 3/12
    assert triple_deviation((0, 0), (3, 0), (3, 0), 0.5, 0.5, 12) == pytest.approx(0.625)
    # start from rest with 6 px: (w1 + w2) * 6/12
    assert triple_deviation((0, 0), (0, 0), (6, 0), 0.5, 0.5, 12) == pytest.approx(0.5)
    assert triple_deviation((1, 1), (1, 1), (1, 1), 0.5, 0.5, 12) == 0.0


def test_noisy_trajectory_gets_smoother_and_manual_points_stay(rng):
    t = np.arange(30, dtype=float)
    truth = np.stack([3.5 * t + 20, 0.05 * t ** 2 + 40], axis=1)
    # each frame's N-set: the truth plus two decoys; the chosen point is a decoy
    alternatives, chosen = [], truth.copy()
    for k in range(30):
        decoys = truth[k] + rng.normal(0, 2.0, (2, 2))
        alternatives.append(np.vstack([decoys, truth[k]]))
        chosen[k] = decoys[0]
    fixed = np.zeros(30, dtype=bool)
    fixed[[0, 15, 29]] = True
    chosen[fixed] = truth[fixed] + (0.7, -0.4)       # hand-placed, slightly off the truth
    before = path_deviation(chosen)
    smoothed, swapped = smooth_trajectory(chosen, alternatives, fixed, 5, 25)
    after = path_deviation(smoothed)
    assert after < 0.5 * before
    assert np.array_equal(smoothed[fixed], chosen[fixed])                # manual points fixed
    assert np.array_equal(smoothed[:5], chosen[:5]) and np.array_equal(smoothed[25:], chosen[25:])
    assert swapped and all(5 <= k < 25 for k in swapped)
    # the result is a local optimum: no single swap lowers the deviation further
    for k in range(5, 25):
        if fixed[k]:
            continue
        for alt in alternatives[k]:
            trial = smoothed.copy()
            trial[k] = alt
            assert path_deviation(trial) >= after - 1e-12
    # and most frames went back to the true point
    assert np.mean(np.all(smoothed[5:25] == truth[5:25], axis=1)) > 0.6


def test_smoothing_leaves_an_already_smooth_trajectory_alone():
    traj = np.stack([np.arange(10.0) * 3, np.zeros(10)], axis=1)
    alts = [np.vstack([p, p + (0, 2)]) for p in traj]
    smoothed, swapped = smooth_trajectory(traj, alts, np.zeros(10, bool), 0, 10)
    assert swapped == [] and np.array_equal(smoothed, traj)
