"""The compiled NCC kernel against the plain NumPy reference, and its guards."""
import numpy as np
import pytest

import fantrack
from fantrack.matching._numpy_kernel import ncc_reference
from fantrack.method.confidence import COEFFICIENTS, point_confidence
from fantrack.matching.engines import StepOutcome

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


def _black_and_saturated(rng, frame):
    """Paint a black (0) and a saturated (dtype's top) rectangle into ``frame``:
    windows inside them are flat at level 0 and at the top."""
    top = np.iinfo(frame.dtype).max if frame.dtype.kind == "u" else 1000.0
    h, w = frame.shape
    for level in (0, top):
        y, x = int(rng.integers(0, h // 2)), int(rng.integers(0, w // 2))
        frame[y:y + int(rng.integers(h // 4, h // 2 + 1)),
              x:x + int(rng.integers(w // 4, w // 2 + 1))] = level


@pytest.mark.parametrize("dtype", DTYPES)
def test_black_and_saturated_windows_score_as_the_reference(dtype):
    """A window inside a black or saturated region of a textured frame is flat
    (Phi 0), in the NCC at given pixels and in the wide searches' map, whatever
    level the frame's other values sit at."""
    from fantrack.matching._numpy_kernel import ncc_map_reference
    from fantrack.method.similarity import ncc_map
    rng = np.random.default_rng(31 + DTYPES.index(dtype))
    flat_seen = 0
    for _ in range(60):
        a, b, p, cands, u, v = _random_case(rng, dtype)
        _black_and_saturated(rng, b)
        got = fantrack.ncc(a, b, p, cands, u=u, v=v)
        assert np.allclose(got, ncc_reference(a, b, p, cands, u, v), atol=1e-9)
        template = a[p[1] - v:p[1] + v + 1, p[0] - u:p[0] + u + 1].astype(np.float64)
        scores = ncc_map(template[None], b)
        expected = ncc_map_reference(template[None], b)
        assert np.allclose(scores, expected, atol=1e-9)
        flat_seen += int(np.count_nonzero(expected == 0.0))
    assert flat_seen > 100, flat_seen     # black and saturated windows were met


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
    from fantrack.matching._numpy_kernel import cut_patch_reference
    from fantrack.method.similarity import cut_template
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
    from fantrack.method.similarity import cut_template
    f = np.arange(100, dtype=np.uint8).reshape(10, 10)
    assert np.array_equal(cut_template(f, (4, 5), 2, 1), f[4:7, 2:7])
    # half-way between two columns: their mean
    assert np.allclose(cut_template(f, (4.5, 5), 2, 1), (f[4:7, 2:7] + f[4:7, 3:8]) / 2)


def _config(**changes):
    """A kernel StepConfig from Params fields (``n_max`` may exceed Params' range)."""
    from fantrack._config import StepConfig
    p = fantrack.Params()
    fields = dict(threshold=p.threshold, theta=p.theta, v_max=p.v_max, beta_min=p.beta_min,
                  beta_max=p.beta_max, r_min=p.r_min, w1=p.w1, w2=p.w2, w3=p.w3,
                  v0=p.speed_scale, anchor_threshold=p.anchor_threshold, n_max=p.n_max,
                  anchor_radius=p.anchor_radius, subpixel=p.subpixel, confidence=COEFFICIENTS)
    fields.update(changes)
    return StepConfig(**fields)


def _step(config, templates, anchors, offsets, frame, history, n_max, references=None):
    from fantrack import _step
    n = len(templates)
    references = np.ascontiguousarray(templates[:, None] if references is None else references)
    out = StepOutcome.blank(n, n_max, templates.shape[1:]).kernel_arrays()
    _step.step_points(config, templates, anchors, offsets, references, frame, history,
                     np.full(n, history.shape[1], np.intp), np.ones(n, np.uint8), **out)
    return out


def test_kernel_fans_hold_the_same_pixels_as_the_numpy_fans():
    """The kernel's fan (its size, and every member where all of them are kept)
    against motion.fan_region, which is NumPy only: vertices anywhere, borders
    included, discs and narrow fans, one to three positions of history."""
    from fantrack.method import motion
    from fantrack.matching._numpy_kernel import ncc_patch_reference
    rng = np.random.default_rng(11)
    whole = 0
    for case in range(300):
        h, w = rng.integers(20, 50, 2)
        half = int(rng.integers(1, 4))
        f = _frame(rng, (h, w), DTYPES[case % 4])
        depth = int(rng.integers(1, 4))
        p_k = rng.uniform(-2, [w + 1, h + 1])             # anywhere, outside included
        steps = rng.normal(0, 2.5, (depth - 1, 2)) * (case % 3 != 0)
        history = np.vstack([p_k - np.cumsum(steps[::-1], axis=0)[::-1], p_k])
        v_max, beta_min, r_min = float(rng.uniform(1, 6)), float(rng.uniform(10, 120)), 0.5
        tmpl = rng.uniform(0, 255, (2 * half + 1, 2 * half + 1))
        geometry = motion.fan_geometry(history, v_max, beta_min, 360.0, r_min)
        region = motion.fan_region(*geometry, f.shape, half, half)
        n_max = 200
        config = _config(threshold=-1.0, theta=1.0, v_max=v_max, beta_min=beta_min,
                         r_min=r_min, anchor_threshold=1.0, n_max=n_max, subpixel="off")
        out = _step(config, tmpl[None], tmpl[None], np.zeros((1, 2)), f,
                    np.ascontiguousarray(history[None]), n_max)
        assert out["n_region"][0] == len(region), case
        phi = ncc_patch_reference(tmpl, f, region)
        assert out["phi_max"][0] == pytest.approx(phi.max() if len(phi) else -np.inf, abs=1e-9)
        kept = out["n_keep"][0]
        got = out["rows"][0, :kept, :2].astype(np.intp)
        order = np.argsort(-phi, kind="stable")[:kept]
        assert np.array_equal(got, region[order]), case
        if kept == len(region):
            whole += 1
            assert {tuple(q) for q in got} == {tuple(q) for q in region}
    assert whole > 100        # most cases compare every member


def test_frame_step_matches_the_numpy_reference_step():
    """step_points (the whole frame step of A points in one call) against
    _reference.step_point_reference, which shares no code with it: prediction,
    fan, NCC, adaptive N, parabola, F, choice, anchor, the next window."""
    from fantrack.matching._numpy_kernel import cut_patch_reference, step_point_reference
    rng = np.random.default_rng(17)
    anchored = edges = 0
    for case in range(150):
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
        w1, w2 = rng.uniform(0, 0.4, 2)
        params = fantrack.Params(
            u=half, v=half, threshold=float(rng.uniform(-0.3, 0.5)),
            theta=float(rng.uniform(0.5, 1.0)), v_max=float(rng.uniform(2, 15)),
            beta_min=float(rng.uniform(10, 90)), r_min=float(rng.uniform(0, 5)), w1=w1, w2=w2,
            w3=1.0 - w1 - w2, v0=float(rng.uniform(2, 20)), n_max=n_max,
            anchor_threshold=float(rng.choice([0.3, 0.7, 1.0])), anchor_radius=r_anchor,
            subpixel=mode)
        config = _config(threshold=params.threshold, theta=params.theta, v_max=params.v_max,
                         beta_min=params.beta_min, r_min=params.r_min, w1=w1, w2=w2,
                         w3=params.w3, v0=params.v0, anchor_threshold=params.anchor_threshold,
                         n_max=n_max, anchor_radius=r_anchor, subpixel=mode)
        references = np.stack([anchors, templates, rng.uniform(0, 255, templates.shape)], axis=1)
        out = _step(config, templates, anchors, offsets, f, history, n_max, references)
        for a in range(n_points):
            ref = step_point_reference(params, templates[a], anchors[a], offsets[a],
                                       references[a], f, history[a])
            k = len(ref.rows)
            assert out["n_keep"][a] == k and out["best"][a] == ref.best, case
            assert out["n_region"][a] == ref.n_region, case
            assert out["phi_max"][a] == pytest.approx(ref.phi_max, abs=1e-9)
            assert np.allclose(out["rows"][a, :k], ref.rows, atol=1e-9), case
            assert np.allclose(out["reference_phi"][a], ref.reference_phi, atol=1e-9,
                               equal_nan=True), case
            assert np.isnan(ref.reference_phi) == (k == 0)
            if k:
                assert np.allclose(out["fresh"][a], ref.fresh, atol=1e-9), case
                # The chosen row's fields as a frame's record holds them.
                row = ref.rows[ref.best]
                assert np.allclose(out["tracked"][a], row[:2], atol=1e-9), case
                assert np.allclose(out["reported"][a], row[2:4], atol=1e-9), case
                assert np.allclose([out["phi"][a], out["score"][a]], row[4:], atol=1e-9), case
                assert out["confidence"][a] == pytest.approx(
                    point_confidence(ref.reference_phi, row[4]), abs=1e-9)
                x, y = out["tracked"][a]
                assert out["near_edge"][a] == (min(x, y) <= half + 1 or x >= w - 2 - half
                                               or y >= h - 2 - half), case
                edges += int(out["near_edge"][a])
                plain = step_point_reference(params.replace(anchor_threshold=1.0), templates[a],
                                             anchors[a], offsets[a], references[a], f,
                                             history[a])
                anchored += not np.allclose(plain.rows[ref.best], ref.rows[ref.best])
            else:
                assert np.isnan(out["tracked"][a]).all() and np.isnan(out["confidence"][a])
                assert out["near_edge"][a] == 0
    assert anchored > 40, anchored     # the anchor moved the chosen point in that many cases
    assert edges > 10, edges           # and that many chosen points lay by the border


def test_anchor_reference_on_a_known_shift():
    """The reference's anchor pull on a blob moved by a known amount: the pixel, the
    parabola's refinement towards the true sub-pixel spot, the threshold, the reach."""
    import cv2
    from fantrack.matching._numpy_kernel import anchor_pull_reference
    base = np.zeros((40, 40))
    base[20, 20] = 255.0
    base = cv2.GaussianBlur(base, (0, 0), 1.5)
    anchor = base[16:25, 16:25].copy()
    moved = cv2.warpAffine(base, np.float32([[1, 0, 2.3], [0, 1, -1.2]]), (40, 40),
                           flags=cv2.INTER_CUBIC)
    taken, spot, fine = anchor_pull_reference(anchor, moved, (20.0, 20.0), 4, 0.6, True)
    assert taken and spot.tolist() == [22.0, 19.0]
    assert np.allclose(fine, (22.3, 18.8), atol=0.15)
    # Asked too far off (the match lies 3.5 px beyond a 2 px reach), or too strictly.
    assert not anchor_pull_reference(anchor, moved, (19.0, 21.0), 2, 0.6, True)[0]
    assert not anchor_pull_reference(anchor, moved * 0 + np.arange(40.0), (20, 20), 4, 0.6,
                                     True)[0]


@pytest.mark.parametrize("change, match", [
    (dict(n_max=0), "n_max"),
    (dict(anchor_radius=-1), "anchor_radius"),
    (dict(subpixel="fine"), "subpixel"),
    (dict(v_max=float("nan")), "v_max"),
    (dict(v0=0.0), "v0"),
])
def test_step_config_refuses_what_the_kernel_cannot_use(change, match):
    with pytest.raises(ValueError, match=match):
        _config(**change)


def _good_step_arrays(n=2, half=2, depth=3, n_max=5):
    rng = np.random.default_rng(0)
    side = 2 * half + 1
    return dict(templates=rng.random((n, side, side)), anchors=rng.random((n, side, side)),
                anchor_offsets=np.zeros((n, 2)), references=rng.random((n, 3, side, side)),
                frame=rng.random((30, 30)),
                history=np.tile([(10.0, 10.0), (11.0, 10.0), (12.0, 10.0)][-depth:], (n, 1, 1)),
                depth=np.full(n, depth, np.intp), searched=np.ones(n, np.uint8),
                **StepOutcome.blank(n, n_max, (side, side)).kernel_arrays())


@pytest.mark.parametrize("name, bad, match", [
    ("history", np.zeros((2, 0, 2)), "1 to 3 positions"),
    ("history", np.zeros((2, 4, 2)), "1 to 3 positions"),
    ("history", np.full((2, 3, 2), np.nan), "finite"),
    ("history", np.full((2, 3, 2), 1e300), "finite"),
    ("anchors", np.zeros((2, 7, 7)), "anchors must have shape"),
    ("fresh", np.zeros((2, 3, 3)), "fresh must have shape"),
    ("templates", np.zeros((2, 4, 5)), "odd"),
    ("rows", np.zeros((2, 4, 6)), "n_max"),
    ("rows", np.zeros((1, 5, 6)), "rows"),
    ("n_keep", np.zeros(1, np.intp), "n_keep"),
    ("phi_max", np.zeros(3), "phi_max"),
    ("anchor_offsets", np.zeros((2, 3)), "anchor_offsets"),
    ("frame", np.zeros((3, 30)), "smaller than"),
    ("references", np.zeros((2, 0, 5, 5)), "references"),
    ("references", np.zeros((2, 3, 5, 3)), "references"),
    ("references", np.zeros((1, 3, 5, 5)), "references"),
    ("reference_phi", np.zeros(1), "reference_phi"),
    ("depth", np.array([3, 4], np.intp), "depth"),
    ("depth", np.array([0, 3], np.intp), "depth"),
    ("depth", np.full(3, 3, np.intp), "depth"),
    ("searched", np.ones(1, np.uint8), "searched"),
    ("confidence", np.zeros(3), "confidence"),
    ("tracked", np.zeros((2, 3)), "tracked"),
])
def test_step_points_checks_what_it_indexes(name, bad, match):
    from fantrack import _step
    arrays = _good_step_arrays()
    arrays[name] = bad
    if name == "templates":
        arrays["anchors"] = arrays["fresh"] = np.zeros_like(bad)
        arrays["references"] = np.zeros((2, 1) + bad.shape[1:])
    with pytest.raises(ValueError, match=match):
        _step.step_points(_config(), **arrays)
    _step.step_points(_config(), **_good_step_arrays())      # and the good case runs


def _earlier(n=2, slots=2, side=5, counts=(1, 2)):
    rng = np.random.default_rng(2)
    return dict(earlier_anchors=rng.random((n, slots, side, side)),
                earlier_offsets=np.zeros((n, slots, 2)),
                earlier_counts=np.array(counts, np.intp))


@pytest.mark.parametrize("name, bad, match", [
    ("earlier_anchors", np.zeros((2, 2, 5, 3)), "earlier_anchors must have shape"),
    ("earlier_anchors", np.zeros((1, 2, 5, 5)), "earlier_anchors must have shape"),
    ("earlier_offsets", np.zeros((2, 3, 2)), "earlier_offsets must have shape"),
    ("earlier_offsets", np.zeros((2, 2, 3)), "earlier_offsets must have shape"),
    ("earlier_counts", np.array([1], np.intp), "earlier_counts"),
    ("earlier_counts", np.array([0, 3], np.intp), r"earlier_counts\[1\] = 3"),
    ("earlier_counts", np.array([-1, 0], np.intp), r"earlier_counts\[0\] = -1"),
    ("earlier_offsets", None, "all three or none"),
])
def test_step_points_checks_the_earlier_anchors(name, bad, match):
    from fantrack import _step
    earlier = _earlier()
    earlier[name] = bad
    with pytest.raises(ValueError, match=match):
        _step.step_points(_config(), **_good_step_arrays(), **earlier)
    _step.step_points(_config(), **_good_step_arrays(), **_earlier())   # the good case runs


def test_an_earlier_anchor_that_matches_best_pulls_with_its_own_offset():
    """A point placed twice: its window from the first placement matches this
    frame exactly, the anchor (the second's) does not; the pull lands on the
    match, moved by that window's own offset, and the likeness counts it."""
    from fantrack import _step
    import cv2
    rng = np.random.default_rng(5)
    frame = cv2.GaussianBlur(rng.uniform(0, 255, (40, 40)), (0, 0), 1.2)
    here = frame[18:23, 18:23].copy()                # the window at (20, 20)
    other = np.ascontiguousarray(here[::-1, ::-1])   # what the anchor looks like: not this
    config = _config(subpixel="report", anchor_threshold=0.6)

    def step(anchor, earlier=None):
        arrays = _good_step_arrays(n=1, half=2)
        arrays.update(templates=here[None], anchors=anchor[None], frame=frame,
                      anchor_offsets=np.array([[0.1, 0.1]]), references=other[None, None],
                      history=np.array([[(20.0, 20.0)] * 3]))
        _step.step_points(config, **arrays, **(earlier or {}))
        return arrays["reported"][0].copy(), arrays["reference_phi"][0]

    alone, phi_alone = step(other)
    pulled_by_anchor, _ = step(here)
    earlier = dict(earlier_anchors=np.stack([here, other])[None],
                   earlier_offsets=np.array([[(0.3, -0.2), (0.0, 0.0)]]),
                   earlier_counts=np.array([1], np.intp))   # the second slot unused
    pulled, phi = step(other, earlier)
    assert np.allclose(pulled - pulled_by_anchor, [0.3 - 0.1, -0.2 - 0.1], atol=1e-12)
    assert not np.allclose(alone, pulled)
    assert phi == pytest.approx(1.0) and phi_alone < 0.9
    # An earlier window no better than the anchor leaves the pull to the anchor.
    same = dict(earlier, earlier_anchors=np.stack([here, here])[None])
    assert np.array_equal(step(here, same)[0], pulled_by_anchor)


def test_ncc_patch_and_cut_patch_check_what_they_index():
    from fantrack import _ncc
    f = np.random.default_rng(1).random((20, 20))
    t = np.ones((5, 5)) + np.eye(5)
    with pytest.raises(ValueError, match="leaves"):
        _ncc.ncc_patch(t, f, np.array([[1, 10]], dtype=np.intp), np.empty(1))
    with pytest.raises(ValueError, match="out"):
        _ncc.ncc_patch(t, f, np.array([[10, 10]], dtype=np.intp), np.empty(2))
    with pytest.raises(ValueError, match="odd"):
        _ncc.ncc_patch(np.ones((4, 5)), f, np.array([[10, 10]], dtype=np.intp), np.empty(1))
    with pytest.raises(ValueError, match="leaves"):
        _ncc.cut_patch(f, 17.5, 10.0, np.empty((5, 5)))
    with pytest.raises(ValueError, match="leaves"):
        _ncc.cut_patch(f, float("nan"), 10.0, np.empty((5, 5)))
    with pytest.raises(ValueError, match="odd"):
        _ncc.cut_patch(f, 10.0, 10.0, np.empty((5, 4)))


def cv2_blur(img):
    import cv2
    return cv2.GaussianBlur(img, (0, 0), 1.2)


def test_step_points_skips_points_not_searched_and_reads_only_their_depth():
    """A point not searched gets nothing and its history is not read (NaN there
    is no error); a searched one reads only its last ``depth`` positions: the
    same step as with that history alone."""
    from fantrack import _step
    arrays = _good_step_arrays(n=3)
    arrays["history"][0] = np.nan                       # not searched: never read
    arrays["history"][2, 0] = np.nan                    # before its depth of 2
    arrays["searched"] = np.array([0, 1, 1], np.uint8)
    arrays["depth"] = np.array([3, 3, 2], np.intp)
    config = _config(threshold=-1.0)          # keep candidates however weak
    _step.step_points(config, **arrays)
    assert arrays["n_keep"][0] == 0 and arrays["best"][0] == -1
    assert arrays["n_region"][0] == 0 and arrays["phi_max"][0] == -np.inf
    assert np.isnan(arrays["tracked"][0]).all() and np.isnan(arrays["reference_phi"][0])
    alone = _good_step_arrays(n=1, depth=2)
    for name in ("templates", "anchors", "anchor_offsets", "references"):
        alone[name] = np.ascontiguousarray(arrays[name][2:])
    alone["frame"] = arrays["frame"]
    alone["history"] = np.ascontiguousarray(arrays["history"][2:, 1:])
    _step.step_points(config, **alone)
    assert arrays["n_region"][2] == alone["n_region"][0] > 0
    assert arrays["n_keep"][2] > 0 and np.array_equal(arrays["rows"][2, :arrays["n_keep"][2]],
                          alone["rows"][0, :alone["n_keep"][0]])
    assert np.array_equal(arrays["tracked"][2], alone["tracked"][0])
    # And the two engines agree on it.
    from fantrack import Params
    from fantrack.matching.engines import CompiledMatcher, ReferenceMatcher
    step_args = [arrays[k] for k in ("templates", "anchors", "anchor_offsets", "references",
                                     "frame", "history")]
    kw = dict(depth=arrays["depth"], searched=arrays["searched"].astype(bool))
    ours, kernel = ReferenceMatcher(Params(u=2, v=2, threshold=-1.0)).step(*step_args, **kw), \
        CompiledMatcher(Params(u=2, v=2, threshold=-1.0)).step(*step_args, **kw)
    assert np.array_equal(ours.n_keep, kernel.n_keep) and ours.n_keep.tolist()[0] == 0
    assert kernel.n_keep[2] > 0
    assert np.allclose(ours.tracked, kernel.tracked, equal_nan=True)
    assert np.allclose(ours.confidence, kernel.confidence, equal_nan=True)


def test_the_step_outcome_lists_the_kernels_outputs_in_its_order():
    # CompiledMatcher.step passes the outcome's arrays by position.
    from fantrack import _step
    code = _step.step_points.__code__
    parameters = code.co_varnames[:code.co_argcount]
    start = parameters.index("rows")
    assert parameters[start:start + len(StepOutcome._fields)] == StepOutcome._fields
    assert parameters[start + len(StepOutcome._fields):] == (
        "threads", "earlier_anchors", "earlier_offsets", "earlier_counts")


def test_peaks_match_the_numpy_reference_on_random_maps():
    """_peaks.peaks (a wide search's separate maxima) against
    _numpy_kernel.peaks_reference: ties, NaN, -inf and scores at or below -1
    on maps of one cell and more, any count and spacing."""
    from fantrack._peaks import peaks
    from fantrack.matching._numpy_kernel import peaks_reference
    rng = np.random.default_rng(23)
    ended_by_nan = ties = 0
    for case in range(2000):
        h, w = rng.integers(1, 14, 2)
        scores = rng.uniform(-1.5, 1.0, (h, w))
        if case % 3 == 0:
            scores = np.round(scores, 1)                  # ties
            ties += 1
        if case % 7 == 0:
            scores[rng.random((h, w)) < 0.1] = np.nan
        if case % 5 == 0:
            scores[rng.random((h, w)) < 0.2] = -np.inf
        count, apart = int(rng.integers(0, 7)), int(rng.integers(1, 5))
        got = peaks(scores, count, apart)
        assert got == peaks_reference(scores, count, apart), case
        ended_by_nan += bool(np.isnan(scores).any()) and len(got) < count
    assert ended_by_nan > 20 and ties > 600
    with pytest.raises(ValueError, match="apart"):
        peaks(np.zeros((2, 2)), 1, 0)
    with pytest.raises(ValueError, match="count"):
        peaks(np.zeros((2, 2)), -1, 1)
    assert peaks(np.zeros((0, 3)), 2, 1) == []
    # A count beyond the map's cells asks for no more room than they need.
    assert len(peaks(np.arange(6.0).reshape(2, 3), 2 ** 62, 1)) == 6
