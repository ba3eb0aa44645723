import math

import numpy as np
import pytest

from fantrack import evaluate

W = dict(w1=0.25, w2=0.25, w3=0.5, v0=12.0)


def test_moving_and_moving():
    # d1 = 3 (along x), q: d2 = 5 at direction (3, 4)/5 -> cos = 0.6
    f = evaluate((0, 0), (3, 0), [(6, 4)], [0.8], **W)
    speed = 2 * math.sqrt(3 * 5) / 8
    assert f[0] == pytest.approx(0.25 * 0.6 + 0.25 * speed + 0.5 * 0.8)


def test_at_rest_then_moving():
    # d1 = 0, d2 = 3: (W1 + W2)(1 - d2/V0) + W3 Phi
    f = evaluate((5, 5), (5, 5), [(8, 5)], [0.9], **W)
    assert f[0] == pytest.approx(0.5 * (1 - 3 / 12) + 0.5 * 0.9)


def test_moving_then_stopping():
    # d1 = 4, d2 = 0: W2 (1 - d1/V0) + (W1 + W3) Phi
    f = evaluate((1, 5), (5, 5), [(5, 5)], [0.9], **W)
    assert f[0] == pytest.approx(0.25 * (1 - 4 / 12) + 0.75 * 0.9)


def test_at_rest_and_staying():
    f = evaluate((5, 5), (5, 5), [(5, 5)], [0.9], **W)
    assert f[0] == pytest.approx(0.9)


def test_vectorised_mixture_of_cases():
    q = np.array([(5, 5), (8, 5), (2, 5)])
    f = evaluate((2, 5), (5, 5), q, [0.9, 0.8, 0.7], **W)
    assert f[0] == pytest.approx(0.25 * (1 - 3 / 12) + 0.75 * 0.9)
    assert f[1] == pytest.approx(0.25 * 1 + 0.25 * 1 + 0.5 * 0.8)     # same step: cos = 1, speed = 1
    assert f[2] == pytest.approx(0.25 * -1 + 0.25 * 1 + 0.5 * 0.7)    # reversal: cos = -1
    assert f[1] > f[0] > f[2]


def test_weights_sum_makes_perfect_candidate_score_one():
    f = evaluate((0, 0), (3, 1), [(6, 2)], [1.0], **W)
    assert f[0] == pytest.approx(1.0)
