"""The wide searches' NCC map (``_ncc.ncc_map`` through ``similarity.ncc_map``)
against the NumPy reference, the kernel's own NCC at given pixels, OpenCV's
matchTemplate, and every instruction-set path; the wide search's refinement in
one call (``_wide``) against its Python reading; and the searches on each engine."""
import cv2
import numpy as np
import pytest

import fantrack
from fantrack import _ncc, _wide
from fantrack.tracking import reacquire
from fantrack.matching import simd
from fantrack.matching._numpy_kernel import ncc_map_reference
from fantrack.matching.engines import make_matcher
from fantrack.method.similarity import ncc_map, phi_patch

DTYPES = (np.uint8, np.uint16, np.float32, np.float64)


def _texture(rng, shape, dtype, sigma=1.2):
    tex = cv2.GaussianBlur(rng.uniform(0, 255, shape), (0, 0), sigma)
    if dtype == np.uint16:
        tex = tex * 250.0
    elif dtype in (np.float32, np.float64):
        tex = tex * 3.7 - 200.0
    return tex.astype(dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_the_map_is_the_numpy_reference_on_random_cases(dtype):
    rng = np.random.default_rng(list(DTYPES).index(dtype))
    flat_seen = 0
    for case in range(40):
        H, W = (int(n) for n in rng.integers(2, 45, 2))
        h, w = int(rng.integers(1, min(H, 12) + 1)), int(rng.integers(1, min(W, 12) + 1))
        box = _texture(rng, (H, W), dtype)
        if case % 4 == 0:                                  # a flat band: windows score 0
            box[: H // 2] = box[0, 0]
        refs = rng.uniform(0, 255, (int(rng.integers(1, 6)), h, w))
        if case % 5 == 0:                                  # a flat reference scores 0
            refs[0] = 17.0
        got, want = ncc_map(refs, box), ncc_map_reference(refs, box)
        assert got.shape == want.shape == (H - h + 1, W - w + 1)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        assert np.all(np.abs(got) <= 1.0)
        flat_seen += int(np.count_nonzero(got == 0.0) > 0)
    assert flat_seen >= 10                                 # the flat cases did run


@pytest.mark.parametrize("dtype", DTYPES)
def test_one_valued_and_nearly_one_valued_windows_score_as_the_reference(dtype):
    # Patches of one value (found flat at once) beside patches where one pixel
    # differs by the least step (re-summed), across several tiles of the map.
    rng = np.random.default_rng(11 + list(DTYPES).index(dtype))
    step = 0.05 if dtype in (np.float32, np.float64) else 1      # (still well conditioned)
    for case in range(6):
        H, W = (int(n) for n in rng.integers(40, 110, 2))
        box = _texture(rng, (H, W), dtype)
        for _ in range(4):
            y, x = int(rng.integers(0, H - 12)), int(rng.integers(0, W - 12))
            box[y:y + 20, x:x + 25] = box[y, x]
            if case % 2:
                box[y + 5, x + 7] = box[y, x] + np.asarray(step, dtype=box.dtype)
        h, w = int(rng.integers(1, 10)), int(rng.integers(1, 10))
        refs = rng.uniform(0, 255, (int(rng.integers(1, 4)), h, w))
        got, want = ncc_map(refs, box), ncc_map_reference(refs, box)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        assert np.count_nonzero(got == 0.0) > 0


@pytest.mark.parametrize("dtype", DTYPES)
def test_flat_ends_of_rows_score_0_and_the_textured_middle_as_the_reference(dtype):
    # A textured island in a flat frame (a lost point's box over a saturated
    # or black background): the flat windows at the two ends of every row of
    # the map, and whole flat rows, are passed over; the island's are scored.
    rng = np.random.default_rng(23 + list(DTYPES).index(dtype))
    for case in range(8):
        H, W = (int(n) for n in rng.integers(50, 150, 2))
        box = np.full((H, W), _texture(rng, (1, 1), dtype)[0, 0])
        y0, x0 = int(rng.integers(0, H - 20)), int(rng.integers(0, W - 20))
        y1, x1 = y0 + int(rng.integers(3, 20)), min(x0 + int(rng.integers(3, 40)), W)
        box[y0:y1, x0:x1] = _texture(rng, (y1 - y0, x1 - x0), dtype)
        h, w = int(rng.integers(1, 12)), int(rng.integers(1, 12))
        refs = rng.uniform(0, 255, (int(rng.integers(1, 4)), h, w))
        got, want = ncc_map(refs, box), ncc_map_reference(refs, box)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        rows, cols = np.indices(got.shape)
        touches = (rows + h > y0) & (rows < y1) & (cols + w > x0) & (cols < x1)
        assert np.all(got[~touches] == 0.0)
        assert np.count_nonzero(got[touches] != 0.0) > 0


@pytest.mark.parametrize("dtype", DTYPES)
def test_each_window_scores_as_the_kernels_ncc_at_its_centre(dtype):
    rng = np.random.default_rng(7)
    box = _texture(rng, (40, 52), dtype)
    refs = np.stack([box[3:12, 5:16], box[20:29, 30:41]]).astype(np.float64) * 1.5 + 3.0
    rows, cols = np.mgrid[0:32, 0:42]
    centres = np.column_stack([cols.ravel() + 5, rows.ravel() + 4])
    each = [phi_patch(r, box, centres).reshape(32, 42) for r in refs]
    # One reference, one tile: its box's sums shifted as ncc_patch shifts them, to the bit.
    np.testing.assert_array_equal(ncc_map(refs[:1], box), each[0])
    # Two: the sums shifted by the first one's mean serve both (the shift drops out).
    got = ncc_map(refs, box)
    np.testing.assert_allclose(got, np.maximum(*each), rtol=0, atol=1e-12)
    assert got[3, 5] == pytest.approx(1.0, abs=1e-12)      # a reference's own place
    assert got[20, 30] == pytest.approx(1.0, abs=1e-12)


def test_faint_windows_beside_a_bright_one_are_summed_again_exactly():
    """A dark, nearly flat background (0.3 grey levels of noise) around a bright
    patch, as in footage of animals on a plain floor: the background windows'
    variance lies below the integral images' rounding, and their NCC must still
    be the reference's."""
    rng = np.random.default_rng(8)
    box = 20.0 + rng.normal(0, 0.3, (60, 90))
    box[20:35, 30:50] = 200.0 + _texture(rng, (15, 20), np.float64) * 0.2
    box = box.astype(np.float32)
    refs = np.stack([box[22:31, 33:42], box[5:14, 5:14], box[40:49, 60:69]]).astype(np.float64)
    got, want = ncc_map(refs, box), ncc_map_reference(refs, box)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert got[22, 33] == pytest.approx(1.0) and got[5, 5] == pytest.approx(1.0)


def test_the_map_agrees_with_opencvs_matchtemplate():
    rng = np.random.default_rng(2)
    box = _texture(rng, (70, 64), np.float32)
    refs = np.stack([box[10:19, 10:19], np.rot90(box[30:39, 40:49])]).astype(np.float64)
    opencv = np.max([cv2.matchTemplate(box, r.astype(np.float32), cv2.TM_CCOEFF_NORMED)
                     for r in refs], axis=0)
    # OpenCV scores in float32; ours in float64.
    np.testing.assert_allclose(ncc_map(refs, box), opencv, rtol=0, atol=5e-4)


def test_a_flat_reference_matches_nothing_where_opencv_matched_everything():
    box = _texture(np.random.default_rng(4), (30, 30), np.uint8)
    flat = np.full((1, 9, 9), 80.0)
    assert float(cv2.matchTemplate(box.astype(np.float32), flat[0].astype(np.float32),
                                   cv2.TM_CCOEFF_NORMED).min()) == 1.0
    assert np.all(ncc_map(flat, box) == 0.0)
    m = reacquire.search(box, flat, (15, 15), 6)
    assert m.phi == 0.0 and m.second == 0.0                # never strong and unique


@pytest.mark.parametrize("path", simd.paths())
def test_every_instruction_set_path_gives_the_same_bits(path):
    before = simd.path()
    rng = np.random.default_rng(5)
    box = _texture(rng, (61, 77), np.uint8)
    refs = rng.uniform(0, 255, (5, 9, 9))
    refs[1:] = [box[i * 9:i * 9 + 9, 20:29] for i in range(1, 5)]
    try:
        simd.use_path(simd.paths()[-1])
        base = ncc_map(refs, box)
        simd.use_path(path)
        np.testing.assert_array_equal(ncc_map(refs, box), base)
    finally:
        simd.use_path(before)


@pytest.mark.parametrize("call, match", [
    (lambda: _ncc.ncc_map(np.zeros((0, 3, 3)), np.zeros((5, 5)), np.zeros((3, 3))), "K, h, w"),
    (lambda: _ncc.ncc_map(np.ones((1, 6, 3)), np.zeros((5, 5)), np.zeros((0, 3))), "smaller"),
    (lambda: _ncc.ncc_map(np.ones((1, 3, 3)), np.zeros((5, 5)), np.zeros((3, 4))),
     r"out must have shape \(3, 3\)"),
    (lambda: ncc_map(np.ones((3, 3)), np.zeros((5, 5))), "references must have shape"),
    (lambda: ncc_map(np.ones((1, 3, 3)), np.zeros((5, 5, 3))), "box must have shape"),
    (lambda: ncc_map(np.ones((1, 3, 9)), np.zeros((5, 5))), "smaller"),
])
def test_bad_arguments_are_refused_by_name(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_search_is_the_same_on_both_engines():
    rng = np.random.default_rng(6)
    frame = _texture(rng, (160, 200), np.uint8, sigma=1.5)
    window, context = frame[70:79, 100:109], frame[66:83, 96:113]      # centred at (104, 74)
    refs = np.stack([window, np.rot90(window)]).astype(np.float64)
    contexts = np.stack([context, np.rot90(context)]).astype(np.float64)
    found = {}
    for backend in ("compiled", "numpy"):
        engine = make_matcher(fantrack.Params(backend=backend)).ncc_map
        found[backend] = (reacquire.search(frame, refs, (98, 78), 12, None, engine),
                          reacquire.search(frame, refs, (120, 90), 60, contexts, engine))
    for a, b in zip(found["compiled"], found["numpy"]):
        assert a.point.tolist() == b.point.tolist()
        assert a.phi == pytest.approx(b.phi, abs=1e-9)
        assert a.second == pytest.approx(b.second, abs=1e-9)
    near, wide = found["compiled"]
    assert near.point.tolist() == [104, 74] and near.phi == pytest.approx(1.0)
    assert wide.point.tolist() == [104, 74] and wide.phi == pytest.approx(1.0)


def _wide_case(rng):
    """A random wide search's refinement: its arguments as reacquire.search makes them."""
    while True:
        h, w = rng.integers(40, 170, 2)
        frame = rng.uniform(0, 255, (h, w))
        sigma = rng.choice([0.0, 1.0, 3.0])
        if sigma:
            frame = cv2.GaussianBlur(frame, (0, 0), sigma)
        if rng.random() < 0.3:
            frame[:h // 2] = 128.0                       # a flat half, as a lost point's box
        frame = (np.round(frame) if rng.random() < 0.5 else frame).astype(np.float32)
        v, u, k = (int(n) for n in rng.integers(1, 6, 3))
        refs = rng.uniform(0, 255, (k, 2 * v + 1, 2 * u + 1))
        if rng.random() < 0.2:
            refs[0] = 7.0                                # a flat reference
        context = rng.uniform(0, 255, (1, 4 * v + 1, 4 * u + 1)).astype(np.float32)
        found = reacquire._box(frame, 2 * v + 1, 2 * u + 1, int(rng.integers(0, w)),
                               int(rng.integers(0, h)), int(rng.integers(5, 70)))
        if found is None:
            continue
        box, x0, x1, y0, y1 = found
        level = reacquire._coarse_level(frame, context, x0, x1, y0, y1)
        if level is not None:
            return (refs, box, level[1], level[0], x0, x1, y0, y1, int(rng.integers(0, 7)),
                    int(rng.integers(1, 4)), int(rng.integers(0, 6)), int(rng.integers(1, 5)))


def test_the_wide_refinement_is_its_python_reading_in_any_number_of_threads():
    rng = np.random.default_rng(41)
    kept = 0
    for case in range(400):
        args = _wide_case(rng)
        expected = reacquire.refine_coarse_peaks(*args)
        assert _wide.refine_coarse_peaks(*args) == expected, case
        assert _wide.refine_coarse_peaks(*args, 2) == expected, case
        assert _wide.refine_coarse_peaks(*args, 3) == expected, case
        kept += expected is not None
    assert kept > 300                                    # most find something to compare


@pytest.mark.parametrize("change, match", [
    (lambda a: (a[0][:, :, :0],) + a[1:], "K, h, w"),
    (lambda a: (a[0], a[1][1:]) + a[2:], "does not hold the windows"),
    (lambda a: a[:3] + (a[3][:1, :1],) + a[4:], "smaller than the coarse"),
    (lambda a: a[:8] + (-1,) + a[9:], "guesses and reach"),
    (lambda a: a[:9] + (0,) + a[10:], "guess_apart"),
    (lambda a: a + (0,), "threads"),
])
def test_the_wide_refinement_refuses_bad_arguments_by_name(change, match):
    args = _wide_case(np.random.default_rng(5))
    with pytest.raises(ValueError, match=match):
        _wide.refine_coarse_peaks(*change(args))


def test_a_map_shared_among_threads_has_the_same_bits():
    rng = np.random.default_rng(43)
    for case in range(200):
        h, w = (int(n) for n in rng.integers(20, 150, 2))
        box = _texture(rng, (h, w), np.float32, sigma=float(rng.choice([0.6, 2.0])))
        if case % 3 == 0:
            box[:h // 3] = 100.0                           # flat rows
        v, u, k = (int(n) for n in rng.integers(1, 7, 3))
        if h < 2 * v + 1 or w < 2 * u + 1:
            continue
        refs = rng.uniform(0, 255, (k, 2 * v + 1, 2 * u + 1))
        one = ncc_map(refs, box)
        for threads in (1, 2, 3):
            shared = np.empty_like(one)
            _wide.ncc_map_bands(refs, box, shared, threads)
            assert np.array_equal(shared, one), (case, threads)
    # and the compiled engine's map, which shares a box of several rows of tiles
    box = _texture(rng, (120, 90), np.float32)
    refs = rng.uniform(0, 255, (3, 9, 9))
    before = fantrack.get_num_threads()
    try:
        fantrack.set_num_threads(2)
        shared = make_matcher(fantrack.Params()).ncc_map(refs, box)
        assert np.array_equal(shared, ncc_map(refs, box))
    finally:
        fantrack.set_num_threads(before)
    with pytest.raises(ValueError, match="threads"):
        _wide.ncc_map_bands(refs, box, np.empty((112, 82)), 0)
    with pytest.raises(ValueError, match=r"out must have shape \(112, 82\)"):
        _wide.ncc_map_bands(refs, box, np.empty((112, 81)), 2)
