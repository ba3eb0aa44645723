import math

import numpy as np
import pytest

from fantrack import fan_region, predict, search_radius, vertex_angle


def test_predictions_on_a_parabola():
    # P(t) = (t^2, 2t + 1): constant acceleration in x, constant velocity in y.
    hist = [(0.0, 1.0), (1.0, 3.0), (4.0, 5.0)]
    p_vel, p_acc, m = predict(hist)
    assert np.allclose(p_vel, (7.0, 7.0))      # 2*P2 - P1
    assert np.allclose(p_acc, (9.0, 7.0))      # 3*P2 - 3*P1 + P0 = P(3) exactly
    assert np.allclose(m, (8.0, 7.0))


def test_predictions_with_short_history():
    p_vel, p_acc, m = predict([(5.0, 5.0)])
    assert np.allclose(p_vel, (5, 5)) and np.allclose(p_acc, (5, 5)) and np.allclose(m, (5, 5))
    p_vel, p_acc, m = predict([(5.0, 5.0), (7.0, 4.0)])
    assert np.allclose(p_vel, (9, 3)) and np.allclose(p_acc, (9, 3)) and np.allclose(m, (9, 3))


@pytest.mark.parametrize("speed, expected", [(0.0, 360.0), (1.0, 360.0), (2.0, 240.0),
                                             (6.0, 80.0), (12.0, 40.0), (30.0, 40.0)])
def test_vertex_angle(speed, expected):
    assert vertex_angle(speed, v_max=12.0, beta_min=40.0, beta_max=360.0) == pytest.approx(expected)


def test_search_radius():
    p_k = np.array([10.0, 10.0])
    # |M - P_k| = 4, |P' - P''| = 2 < r_min = 3  ->  R = 4 + 3
    assert search_radius(p_k, (14.0, 11.0), (14.0, 9.0), (14.0, 10.0), 12.0, 3.0) == pytest.approx(7.0)
    # |P' - P''| = 6 > r_min  ->  R = 4 + 6
    assert search_radius(p_k, (14.0, 13.0), (14.0, 7.0), (14.0, 10.0), 12.0, 3.0) == pytest.approx(10.0)
    # capped at v_max
    assert search_radius(p_k, (24.0, 10.0), (24.0, 10.0), (24.0, 10.0), 12.0, 3.0) == pytest.approx(12.0)


def _brute_fan(p_k, m, beta, radius, shape, u, v):
    h, w = shape
    out = set()
    axis = np.subtract(m, p_k)
    for y in range(v, h - v):
        for x in range(u, w - u):
            d = np.array([x, y]) - p_k
            dist = math.hypot(*d)
            if dist > radius + 1e-9:
                continue
            if beta < 360 and np.hypot(*axis) > 0 and dist > 0:
                ang = math.degrees(math.acos(np.clip(d @ axis / (dist * np.hypot(*axis)), -1, 1)))
                if ang > beta / 2 + 1e-7:
                    continue
            out.add((x, y))
    vx, vy = round(p_k[0]), round(p_k[1])
    if u <= vx < w - u and v <= vy < h - v:
        out.add((vx, vy))
    return out


@pytest.mark.parametrize("p_k, m, beta, radius", [
    ((30.0, 30.0), (30.0, 30.0), 40.0, 5.0),     # M = P_k: a disc
    ((30.0, 30.0), (34.0, 30.0), 360.0, 7.0),    # full angle: a disc
    ((30.0, 30.0), (34.0, 33.0), 80.0, 9.0),
    ((30.3, 29.6), (25.0, 20.0), 40.0, 12.0),    # fractional vertex
    ((9.0, 9.0), (4.0, 4.0), 120.0, 8.0),        # clipped by the border
])
def test_fan_region_matches_brute_force(p_k, m, beta, radius):
    got = fan_region(p_k, m, beta, radius, (60, 70), 7, 7)
    assert got.dtype == np.intp and got.shape[1] == 2
    assert len(set(map(tuple, got))) == len(got)
    assert set(map(tuple, got)) == _brute_fan(np.array(p_k), m, beta, radius, (60, 70), 7, 7)


def test_fan_region_narrow_fan_lies_along_axis():
    got = fan_region((30.0, 30.0), (40.0, 30.0), 40.0, 10.0, (60, 70), 7, 7)
    dx, dy = got[:, 0] - 30, got[:, 1] - 30
    assert np.all(dx >= 0)
    assert np.all(np.abs(dy) <= np.tan(np.radians(20)) * dx + 1e-9)
    assert (40, 30) in set(map(tuple, got)) and (30, 30) in set(map(tuple, got))


def test_fan_region_excludes_pixels_whose_window_leaves_the_image():
    got = fan_region((8.0, 8.0), (8.0, 8.0), 360.0, 6.0, (40, 40), 7, 7)
    assert got[:, 0].min() >= 7 and got[:, 1].min() >= 7
    assert len(fan_region((2.0, 2.0), (2.0, 2.0), 360.0, 3.0, (40, 40), 7, 7)) == 0


def test_parabola_offset():
    from fantrack.method.subpixel import parabola_offset
    # samples of f(x) = 1 - (x - 0.3)^2 at -1, 0, 1: vertex at 0.3
    f = lambda x: 1 - (x - 0.3) ** 2
    assert parabola_offset([f(-1)], [f(0)], [f(1)])[0] == pytest.approx(0.3)
    # no peak (a valley or a line), or an unknown neighbour: no offset
    assert parabola_offset([0.5, 0.2, np.nan], [0.4, 0.3, 0.9], [0.5, 0.4, 0.8]).tolist() == [0, 0, 0]
    # clipped to the pixel
    assert parabola_offset([0.0], [0.5], [0.6])[0] == pytest.approx(0.5)
