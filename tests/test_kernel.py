"""The compiled NCC kernel against the plain NumPy reference, and its guards."""
import numpy as np
import pytest

import fantrack
from fantrack._reference import ncc_reference

DTYPES = [np.uint8, np.uint16, np.float32, np.float64]


def _frame(rng, shape, dtype):
    if dtype == np.uint8:
        return rng.integers(0, 256, shape).astype(np.uint8)
    if dtype == np.uint16:
        return rng.integers(0, 65536, shape).astype(np.uint16)
    return (rng.random(shape) * 1000 - 300).astype(dtype)


def _random_case(rng, dtype):
    h, w = rng.integers(8, 60, 2)
    u = int(rng.integers(1, max(2, (w - 1) // 2)))
    v = int(rng.integers(1, max(2, (h - 1) // 2)))
    u, v = min(u, (w - 1) // 2), min(v, (h - 1) // 2)
    a, b = _frame(rng, (h, w), dtype), _frame(rng, (h, w), dtype)
    # b partly correlated with a so that values span [-1, 1]
    if rng.random() < 0.5:
        b = (0.7 * a.astype(np.float64) + 0.3 * b).astype(dtype)
    # template anywhere, often hugging a border
    edges_x = [u, w - 1 - u, int(rng.integers(u, w - u))]
    edges_y = [v, h - 1 - v, int(rng.integers(v, h - v))]
    p = (edges_x[rng.integers(0, 3)], edges_y[rng.integers(0, 3)])
    xs, ys = np.meshgrid(np.arange(u, w - u), np.arange(v, h - v))
    valid = np.stack([xs.ravel(), ys.ravel()], axis=1)
    k = int(rng.integers(1, len(valid) + 1))
    cands = valid[rng.choice(len(valid), size=k, replace=False)]
    return a, b, p, cands, u, v


@pytest.mark.parametrize("dtype", DTYPES)
def test_kernel_matches_reference_on_random_cases(dtype):
    rng = np.random.default_rng(7 + DTYPES.index(dtype))
    worst = 0.0
    for _ in range(100):
        a, b, p, cands, u, v = _random_case(rng, dtype)
        got = fantrack.ncc(a, b, p, cands, u=u, v=v)
        ref = ncc_reference(a, b, p, cands, u, v)
        worst = max(worst, float(np.max(np.abs(got - ref))))
    assert worst < 1e-9


def test_every_border_pixel_and_corner(rng):
    h, w, u, v = 23, 31, 4, 3
    a, b = _frame(rng, (h, w), np.float64), _frame(rng, (h, w), np.float64)
    border = [(x, y) for x in range(u, w - u) for y in range(v, h - v)
              if x in (u, w - 1 - u) or y in (v, h - 1 - v)]
    for p in [(u, v), (w - 1 - u, v), (u, h - 1 - v), (w - 1 - u, h - 1 - v)]:
        got = fantrack.ncc(a, b, p, border, u=u, v=v)
        assert np.max(np.abs(got - ncc_reference(a, b, p, np.array(border), u, v))) < 1e-9


def test_identical_window_gives_one_and_brightness_contrast_invariance(rng):
    a = _frame(rng, (40, 40), np.float64)
    b = 3.0 * a + 50.0
    assert fantrack.ncc(a, b, (20, 20), [(20, 20)])[0] == pytest.approx(1.0, abs=1e-12)
    assert fantrack.ncc(a, -a, (20, 20), [(20, 20)])[0] == pytest.approx(-1.0, abs=1e-12)


def test_shifted_pattern_is_found(rng):
    a = _frame(rng, (64, 64), np.uint8)
    b = np.roll(a, (3, -2), axis=(0, 1))      # content moves by dx=-2, dy=+3
    cands = [(x, y) for x in range(25, 40) for y in range(25, 40)]
    phi = fantrack.ncc(a, b, (32, 30), cands)
    assert tuple(cands[int(np.argmax(phi))]) == (30, 33)


def test_flat_windows_give_zero_not_nan():
    a = np.zeros((30, 30))
    a[10:20, 10:20] = np.arange(100).reshape(10, 10)
    b = np.full((30, 30), 7.0)
    assert fantrack.ncc(a, b, (15, 15), [(15, 15), (10, 10)], u=3, v=3).tolist() == [0.0, 0.0]
    flat = np.full((30, 30), 200, dtype=np.uint8)
    assert fantrack.ncc(flat, flat, (15, 15), [(15, 15)], u=3, v=3).tolist() == [0.0]


def test_candidates_outside_give_nan(rng):
    a = _frame(rng, (30, 30), np.uint8)
    got = fantrack.ncc(a, a, (15, 15), [(15, 15), (2, 15), (15, 29), (-100, 5), (10**12, 3)],
                       u=3, v=3)
    assert got[0] == pytest.approx(1.0) and np.all(np.isnan(got[1:]))


def test_no_candidates(rng):
    a = _frame(rng, (30, 30), np.uint8)
    assert fantrack.ncc(a, a, (15, 15), np.empty((0, 2), dtype=int)).shape == (0,)


@pytest.mark.parametrize("p", [(2, 15), (15, 2), (27, 15), (15, 27), (-1, 15)])
def test_template_window_leaving_frame_raises(rng, p):
    a = _frame(rng, (30, 30), np.uint8)
    with pytest.raises(ValueError, match="window leaves frame_a"):
        fantrack.ncc(a, a, p, [(15, 15)], u=3, v=3)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(frame_b=np.zeros((20, 30))), ValueError, "must match"),
    (dict(frame_a=np.zeros((30, 30, 3))), ValueError, "shape"),
    (dict(frame_a=np.array([["a"] * 30] * 30)), TypeError, "dtype"),
    (dict(frame_a=np.full((30, 30), np.nan)), ValueError, "NaN"),
    (dict(p=(15.5, 15)), ValueError, "integer"),
    (dict(p=(15, 15, 1)), ValueError, "shape"),
    (dict(candidates=[1, 2, 3]), ValueError, "shape"),
    (dict(u=0), ValueError, "u=0"),
    (dict(v=2.5), TypeError, "v=2.5"),
])
def test_bad_arguments(kwargs, exc, match):
    args = dict(frame_a=np.zeros((30, 30)), frame_b=np.zeros((30, 30)), p=(15, 15),
                candidates=[(15, 15)], u=3, v=3)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        fantrack.ncc(**args)


def test_mixed_dtypes_and_other_integer_types(rng):
    a = _frame(rng, (30, 30), np.uint8)
    b = a.astype(np.int32) * 2
    assert fantrack.ncc(a, b, (15, 15), [(15, 15)], u=3, v=3)[0] == pytest.approx(1.0)


def test_concurrent_calls_from_threads():
    """The kernel runs without the GIL; calls from several threads must not interfere."""
    import threading
    rng = np.random.default_rng(1)
    a = _frame(rng, (200, 200), np.float64)
    cands = np.array([(x, y) for x in range(20, 180, 2) for y in range(20, 180, 2)])
    ref = ncc_reference(a, a, (100, 100), cands, 7, 7)
    results = []
    threads = [threading.Thread(target=lambda: results.append(fantrack.ncc(a, a, (100, 100), cands)))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.max(np.abs(r - ref)) < 1e-9 for r in results)


@pytest.mark.parametrize("dtype", DTYPES)
def test_sub_pixel_window_cut_matches_reference(dtype):
    from fantrack._reference import cut_patch_reference
    from fantrack.similarity import cut_template
    rng = np.random.default_rng(3 + DTYPES.index(dtype))
    worst = 0.0
    for _ in range(100):
        h, w = rng.integers(12, 40, 2)
        u, v = int(rng.integers(1, (w - 1) // 2)), int(rng.integers(1, (h - 1) // 2))
        f = _frame(rng, (h, w), dtype)
        # anywhere the window fits, the exact border positions included
        x = float(rng.choice([u, w - 1 - u, rng.uniform(u, w - 1 - u)]))
        y = float(rng.choice([v, h - 1 - v, rng.uniform(v, h - 1 - v)]))
        got = cut_template(f, (x, y), u, v)
        worst = max(worst, float(np.max(np.abs(got - cut_patch_reference(f, x, y, u, v)))))
        assert got.shape == (2 * v + 1, 2 * u + 1)
    assert worst < 1e-9


def test_sub_pixel_cut_at_integer_positions_is_the_window():
    from fantrack.similarity import cut_template
    f = np.arange(100, dtype=np.uint8).reshape(10, 10)
    assert np.array_equal(cut_template(f, (4, 5), 2, 1), f[4:7, 2:7])
    # half-way between two columns: their mean
    assert np.allclose(cut_template(f, (4.5, 5), 2, 1), (f[4:7, 2:7] + f[4:7, 3:8]) / 2)


def test_whole_fan_search_matches_the_step_by_step_reference():
    """search_fan (one call: fan, NCC, best above T, neighbours) against fan_region,
    the NumPy NCC and a sort, on random frames, fans and windows."""
    from fantrack import _ncc, motion
    from fantrack._reference import ncc_patch_reference
    rng = np.random.default_rng(11)
    for case in range(150):
        h, w = rng.integers(30, 70, 2)
        half = int(rng.integers(1, 6))
        f = _frame(rng, (h, w), DTYPES[case % 4])
        p_k = rng.uniform(0, [w - 1, h - 1])             # anywhere, borders included
        m = p_k + rng.normal(0, 5, 2) * (case % 3 != 0)  # a third with M = P_k: a disc
        beta, radius = float(rng.uniform(20, 360)), float(rng.uniform(0, 12))
        tmpl = rng.uniform(0, 255, (2 * half + 1, 2 * half + 1))
        threshold, n_top = float(rng.uniform(-0.2, 0.3)), int(rng.integers(1, 6))
        region = motion.fan_region(p_k, m, beta, radius, f.shape, half, half)
        phi = ncc_patch_reference(tmpl, f, region)
        above = np.flatnonzero(phi > threshold)
        order = above[np.argsort(-phi[above], kind="stable")[:n_top]]
        xy, top, neigh = np.empty((n_top, 2), np.intp), np.empty(n_top), np.empty((n_top, 4))
        bounds = motion.fan_bounds(p_k, m, beta, radius, f.shape, half, half)
        n_region, n_above, phi_max = _ncc.search_fan(tmpl, f, *bounds, threshold, xy, top, neigh)
        assert n_region == len(region) and n_above == len(above)
        assert phi_max == pytest.approx(phi.max() if len(phi) else -np.inf, abs=1e-9)
        k = len(order)
        assert np.array_equal(xy[:k], region[order]) and np.allclose(top[:k], phi[order], atol=1e-9)
        for (x, y), row in zip(region[order], neigh[:k]):
            for (dx, dy), got in zip([(-1, 0), (1, 0), (0, -1), (0, 1)], row):
                nx, ny = x + dx, y + dy
                if half <= nx <= w - 1 - half and half <= ny <= h - 1 - half:
                    ref = ncc_patch_reference(tmpl, f, np.array([[nx, ny]]))[0]
                    assert got == pytest.approx(ref, abs=1e-9)
                else:
                    assert np.isnan(got)


def _anchor_reading(anchor, f, x, y, r, threshold, refine=True):
    """The drift correction spelled out in NumPy: (taken, pixel, refined position)."""
    from fantrack._reference import ncc_patch_reference
    from fantrack.subpixel import parabola_offset
    v, u = anchor.shape[0] // 2, anchor.shape[1] // 2
    h, w = f.shape
    cx, cy = int(np.rint(x)), int(np.rint(y))
    if not (u + r <= cx <= w - 1 - u - r and v + r <= cy <= h - 1 - v - r):
        return False, None, None
    d = np.arange(-r, r + 1)
    grid = np.array([(cx + i, cy + j) for j in d for i in d])
    phi = ncc_patch_reference(anchor, f, grid).reshape(2 * r + 1, 2 * r + 1)
    iy, ix = np.unravel_index(np.argmax(phi), phi.shape)
    spot = np.array([cx + ix - r, cy + iy - r], dtype=float)
    fine = spot.copy()
    if refine and 0 < ix < 2 * r and 0 < iy < 2 * r:
        fine += [parabola_offset(phi[iy, ix - 1], phi[iy, ix], phi[iy, ix + 1]),
                 parabola_offset(phi[iy - 1, ix], phi[iy, ix], phi[iy + 1, ix])]
    taken = phi[iy, ix] >= threshold and np.hypot(*(fine - (x, y))) <= r
    return bool(taken), spot, fine


def test_anchor_pull_matches_a_numpy_reading():
    """The drift correction's kernel: best of the (2r+1)^2 grid, threshold, parabola, reach."""
    from fantrack import _ncc
    rng = np.random.default_rng(5)
    for case in range(60):
        f = cv2_blur(rng.uniform(0, 255, (60, 60)))
        r, half = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        points = rng.uniform(0, 59, (4, 2))
        anchors = np.stack([f[int(y) - half:int(y) + half + 1, int(x) - half:int(x) + half + 1]
                            if half <= int(x) <= 59 - half and half <= int(y) <= 59 - half
                            else rng.uniform(0, 255, (2 * half + 1, 2 * half + 1))
                            for x, y in points + rng.normal(0, 1.5, (4, 2))])
        threshold = float(rng.uniform(0.3, 0.9))
        found, fine = np.empty((4, 2)), np.empty((4, 2))
        taken = np.empty(4, dtype=np.int8)
        _ncc.anchor_pull(np.ascontiguousarray(anchors), f, points, r, threshold, True,
                         found, fine, taken)
        for a, (x, y) in enumerate(points):
            expect, spot, ref = _anchor_reading(anchors[a], f, x, y, r, threshold)
            assert bool(taken[a]) == expect
            if expect:
                assert np.array_equal(found[a], spot) and np.allclose(fine[a], ref, atol=1e-9)


def test_frame_step_matches_the_python_layer_step_by_step():
    """step_points (the whole frame step of A points in one call) against the
    Python layer's functions one by one: prediction, fan, NCC, adaptive N,
    parabola, F, choice, anchor, the next window."""
    from fantrack import _ncc, motion
    from fantrack._reference import cut_patch_reference, ncc_patch_reference
    from fantrack.candidates import select_candidates
    from fantrack.evaluation import evaluate
    from fantrack.subpixel import parabola_offset
    rng = np.random.default_rng(17)
    sides = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    for case in range(120):
        h, w = rng.integers(30, 70, 2)
        half, r_anchor = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        f = _frame(rng, (h, w), DTYPES[case % 4])
        if case % 2:
            f = cv2_blur(f.astype(np.float64)).astype(f.dtype)   # smooth: parabolas, anchors
        n_points, depth, n_max = int(rng.integers(1, 5)), int(rng.integers(1, 4)), int(rng.integers(1, 6))
        mode = ["off", "report", "track"][case % 3]
        last = rng.uniform(half, [w - 1 - half, h - 1 - half], (n_points, 2))
        history = last[:, None, :] + np.cumsum(rng.normal(0, 2, (n_points, depth, 2)), axis=1)
        history = np.ascontiguousarray(history - history[:, -1:] + last[:, None, :])
        if mode != "track":
            history[:, -1] = np.rint(history[:, -1])
        templates = rng.uniform(0, 255, (n_points, 2 * half + 1, 2 * half + 1))
        anchors = np.stack([cut_patch_reference(f, *np.clip(np.rint(p + rng.normal(0, 1, 2)),
                                                            half, [w - 1 - half, h - 1 - half]),
                                                half, half) for p in last])
        offsets = rng.uniform(-0.5, 0.5, (n_points, 2))
        threshold, theta = float(rng.uniform(-0.3, 0.5)), float(rng.uniform(0.5, 1.0))
        v_max, beta_min, r_min = float(rng.uniform(2, 15)), float(rng.uniform(10, 90)), float(rng.uniform(0, 5))
        w1, w2 = rng.uniform(0, 0.4, 2)
        w3, v0 = 1.0 - w1 - w2, float(rng.uniform(2, 20))
        anchor_threshold = float(rng.choice([0.3, 0.7, 1.0]))
        settings = np.array([threshold, theta, v_max, beta_min, 360.0, r_min, w1, w2, w3, v0,
                             anchor_threshold])
        rows = np.full((n_points, n_max, 6), np.nan)
        n_keep, best = np.empty(n_points, np.intp), np.empty(n_points, np.intp)
        fresh = np.empty_like(templates)
        _ncc.step_points(templates, anchors, offsets, f, history, settings, r_anchor,
                         ["off", "report", "track"].index(mode), rows, n_keep, best, fresh)
        for a in range(n_points):
            hist = history[a]
            p_vel, p_acc, m = motion.predict(hist)
            p_k, p_km1 = hist[-1], hist[-2] if depth >= 2 else hist[-1]
            speed = np.hypot(*(p_k - p_km1))
            beta = motion.vertex_angle(speed, v_max, beta_min, 360.0)
            radius = motion.search_radius(p_k, p_vel, p_acc, m, v_max, r_min) if depth >= 2 else v_max
            region = motion.fan_region(p_k, m, beta, radius, f.shape, half, half)
            phi = ncc_patch_reference(templates[a], f, region)
            cands, cphi = select_candidates(region, phi, threshold, theta, n_max)
            assert n_keep[a] == len(cands), case
            if len(cands) == 0:
                assert best[a] == -1
                continue
            neigh = np.array([[ncc_patch_reference(templates[a], f, np.array([c + d]))[0]
                               if half <= c[0] + d[0] <= w - 1 - half
                               and half <= c[1] + d[1] <= h - 1 - half else np.nan
                               for d in sides] for c in cands])
            refined = cands + (0.0 if mode == "off" else np.stack(
                [parabola_offset(neigh[:, 0], cphi, neigh[:, 1]),
                 parabola_offset(neigh[:, 2], cphi, neigh[:, 3])], axis=1))
            use = refined if mode == "track" else cands.astype(float)
            score = evaluate(p_km1, p_k, use, cphi, w1, w2, w3, v0)
            k = int(np.argmax(score))
            assert best[a] == k, case
            got = rows[a, :len(cands)]
            expect_rows = np.column_stack([use, refined, cphi, score])
            expect_rows[k] = got[k]          # the chosen row, checked against the anchor below
            assert np.allclose(got, expect_rows, atol=1e-9), case
            point = use[k]
            taken = False
            if anchor_threshold < 1.0:
                taken, spot, fine = _anchor_reading(anchors[a], f, *point, r_anchor,
                                                    anchor_threshold, mode != "off")
            if taken:
                point = fine if mode == "track" else spot
                shown = fine + (offsets[a] if mode == "report" else 0.0)
            else:
                shown = refined[k]
            assert np.allclose(got[k, 0:2], point, atol=1e-9), case
            assert np.allclose(got[k, 2:4], shown, atol=1e-9), case
            assert np.allclose(got[k, 4:6], [cphi[k], score[k]], atol=1e-9)
            where = point if mode == "track" else np.rint(point)
            assert np.allclose(fresh[a], cut_patch_reference(f, *where, half, half), atol=1e-9)


def cv2_blur(img):
    import cv2
    return cv2.GaussianBlur(img, (0, 0), 1.2)
