import numpy as np
import pytest

from fantrack import adaptive_count, select_candidates


@pytest.mark.parametrize("phi_max, n", [(1.0, 1), (0.7, 5), (0.8, 3), (0.9, 2), (0.995, 2), (0.998, 1),
                                        (0.71, 4), (0.5, 5)])
def test_adaptive_count(phi_max, n):
    # N = 1 + floor(0.99 / phi^4): 0.8 -> 1 + floor(2.417) = 3; 0.9 -> 1 + floor(1.509) = 2
    assert adaptive_count(phi_max, theta=0.99, n_max=5) == n


def test_adaptive_count_cap():
    assert adaptive_count(0.7, theta=0.99, n_max=3) == 3
    assert adaptive_count(0.7, theta=0.99, n_max=10) == 5


def test_select_candidates_threshold_and_order():
    region = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [5, 0]])
    phi = np.array([0.69, 0.85, 0.75, 0.9, 0.2, 0.88])
    pts, vals = select_candidates(region, phi, threshold=0.7, theta=0.99, n_max=5)
    # phi_max = 0.9 -> N = 2
    assert pts.tolist() == [[3, 0], [5, 0]]
    assert vals.tolist() == [0.9, 0.88]


def test_select_candidates_none_above_threshold():
    region = np.array([[0, 0], [1, 0]])
    pts, vals = select_candidates(region, np.array([0.7, 0.1]), threshold=0.7)
    assert pts.shape == (0, 2) and vals.shape == (0,)


def test_select_candidates_keeps_all_when_fewer_than_n():
    region = np.array([[0, 0], [1, 0], [2, 0]])
    pts, vals = select_candidates(region, np.array([0.72, 0.71, 0.1]), threshold=0.7)
    assert pts.tolist() == [[0, 0], [1, 0]]
