import csv

import cv2
import numpy as np
import pytest

import fantrack
from fantrack import Params, Status, Tracker, TrackingLost, track
from scenes import frame_with, moving_patch

# Wide search, so that the hand-made scenes' steps of 16 px stay inside the fan.
WIDE = dict(r_min=20.0, v_max=40.0)


def test_straight_motion_is_tracked_to_subpixel_accuracy(backend):
    truth = [(30 + 4 * t, 40) for t in range(12)]
    frames = moving_patch(truth)
    r = track(frames, [truth[0]], params=Params(backend=backend))
    assert r.points.shape == (12, 1, 2) and r.status.shape == (12, 1)
    assert r.status[0, 0] == Status.MANUAL and np.all(r.status[1:, 0] == Status.TRACKED)
    assert np.max(np.abs(r.points[:, 0] - np.array(truth))) < 0.5
    assert np.all(r.phi[1:, 0] > 0.8) and np.isnan(r.phi[0, 0])
    assert np.all(np.isfinite(r.score[1:, 0]))


def test_start_from_three_frames(backend):
    truth = np.array([(30 + 4 * t, 40 + t) for t in range(10)], dtype=float)
    frames = moving_patch([tuple(map(int, p)) for p in truth])
    r = track(frames, truth[:3, None, :], params=Params(backend=backend))
    assert np.all(r.status[:3, 0] == Status.MANUAL) and np.all(r.status[3:, 0] == Status.TRACKED)
    assert np.max(np.abs(r.points[3:, 0] - truth[3:])) < 0.5


def test_correction_through_the_previous_n_set(backend):
    # Frame 1 shows two copies of the patch: the tracker keeps the one at rest
    # (P0). In frame 2 only the other copy's continuation exists, beyond reach
    # from P0: correction must switch frame 1 to the other copy and go on.
    rng = np.random.default_rng(3)
    p0, q, q2, q3 = (40, 40), (56, 40), (72, 40), (88, 40)
    frames = np.stack([frame_with(rng, [p0]), frame_with(rng, [p0, q]),
                       frame_with(rng, [q2]), frame_with(rng, [q3])])
    # presmooth=0: a frame of pixel-fine random texture reads as pure noise.
    r = track(frames, [p0], params=Params(presmooth=0.0, backend=backend, **WIDE))
    assert r.status[1, 0] == Status.CORRECTED
    assert np.allclose(r.points[1, 0], q, atol=0.5)
    assert r.status[2, 0] == Status.TRACKED and np.allclose(r.points[2, 0], q2, atol=0.5)
    assert r.status[3, 0] == Status.TRACKED and np.allclose(r.points[3, 0], q3, atol=0.5)


def test_intervention_asks_with_the_right_event_and_takes_the_answer(backend):
    # The patch changes its texture in frame 5: no match; a person places it.
    truth = [(30 + 4 * t, 40 + (t > 4) * 2) for t in range(11)]
    frames = moving_patch(truth, change_at=5)
    events = []

    def on_lost(event):
        events.append(event)
        return truth[event.frame_index]

    # subpixel="track": the positions reported are the ones the motion model uses
    r = track(frames, [truth[0]], names=["wrist"], on_lost=on_lost,
              params=Params(subpixel="track", presmooth=0.0, backend=backend))
    assert len(events) == 1
    e = events[0]
    assert e.frame_index == 5 and e.point_name == "wrist" and e.point_index == 0
    p2, p3, p4 = r.points[2, 0], r.points[3, 0], r.points[4, 0]
    assert np.allclose(e.p_velocity, 2 * p4 - p3)
    assert np.allclose(e.p_acceleration, 3 * p4 - 3 * p3 + p2)
    assert np.allclose(e.prediction, (e.p_velocity + e.p_acceleration) / 2)
    assert e.region.ndim == 2 and e.region.shape[1] == 2 and len(e.region) > 0
    assert e.best_phi < 0.7
    assert e.frame.shape == (80, 140) and e.previous_frame.shape == (80, 140)
    assert r.status[5, 0] == Status.MANUAL and np.array_equal(r.points[5, 0], truth[5])
    assert np.all(r.status[6:, 0] == Status.TRACKED)
    assert np.max(np.abs(r.points[6:, 0] - np.array(truth[6:]))) < 0.5


def test_manual_point_triggers_smoothing_over_the_window(monkeypatch, backend):
    calls = []
    real = fantrack.method.smoothing.smooth_trajectory

    def spy(points, alternatives, fixed, start, stop, *args):
        calls.append((len(points), fixed.copy()))
        return real(points, alternatives, fixed, start, stop, *args)

    monkeypatch.setattr(fantrack.method.smoothing, "smooth_trajectory", spy)
    truth = [(30 + 3 * t, 40) for t in range(20)]
    frames = moving_patch(truth, change_at=8)
    r = track(frames, [truth[0]], params=Params(smooth_window=3, backend=backend),
              on_lost=lambda e: truth[e.frame_index])
    assert r.status[8, 0] == Status.MANUAL
    # frames 5..11 (3 either side of frame 8); frame 8 is fixed
    assert len(calls) == 1 and calls[0][0] == 7
    assert calls[0][1].tolist() == [False, False, False, True, False, False, False]


@pytest.mark.parametrize("lost_after", [1, 3])
def test_predict_policy_then_lost(lost_after, backend):
    truth = [(30 + 4 * t, 40) for t in range(5)] + [None] * 6
    frames = moving_patch(truth)
    r = track(frames, [truth[0]], params=Params(lost_after=lost_after, subpixel="track",
                                                  backend=backend))
    assert np.all(r.status[5:5 + lost_after, 0] == Status.PREDICTED)
    assert np.all(r.status[5 + lost_after:, 0] == Status.LOST)
    assert np.all(np.isnan(r.points[5 + lost_after:, 0]))
    # the first prediction is M from the last three tracked positions
    _, _, m = fantrack.predict(r.points[2:5, 0])
    assert np.allclose(r.points[5, 0], m)


def test_stop_policy_and_callback_returning_none(backend):
    truth = [(30 + 4 * t, 40) for t in range(5)] + [None] * 3
    asked = []
    r = track(moving_patch(truth), [truth[0]], params=Params(policy="stop", backend=backend),
              on_lost=lambda e: asked.append(e.frame_index))
    assert asked == [5]
    assert np.all(r.status[5:, 0] == Status.LOST) and np.all(np.isnan(r.points[5:, 0]))


def test_raise_policy(backend):
    truth = [(30 + 4 * t, 40) for t in range(5)] + [None] * 3
    with pytest.raises(TrackingLost) as info:
        track(moving_patch(truth), [truth[0]], params=Params(policy="raise", backend=backend))
    assert info.value.event.frame_index == 5


def test_a_point_leaving_the_image_is_out_of_frame_and_others_go_on(backend):
    rng = np.random.default_rng(5)
    leaving = [(40 - 6 * t, 40) for t in range(8)]
    staying = [(100 + 2 * t, 40) for t in range(8)]
    frames = []
    for t in range(8):
        img = frame_with(rng, [staying[t]])
        x = leaving[t][0]
        tex = frame_with(np.random.default_rng(9), [(70, 40)])[30:51, 60:81]
        lo = max(x - 10, 0)
        if x + 10 >= 0:
            img[30:51, lo:x + 11] = tex[:, lo - (x - 10):]
        frames.append(img)
    r = track(np.stack(frames), [leaving[0], staying[0]], params=Params(backend=backend))
    out = np.flatnonzero(r.status[:, 0] == Status.OUT_OF_FRAME)
    assert len(out) > 0 and np.all(r.status[out[0]:, 0] == Status.OUT_OF_FRAME)
    assert np.all(np.isnan(r.points[out[0]:, 0]))
    assert np.all(r.status[1:, 1] == Status.TRACKED)
    assert np.max(np.abs(r.points[:, 1] - np.array(staying))) < 0.5


def test_streaming_equals_batch_and_iterables_equal_arrays(backend):
    truth = [(30 + 3 * t, 40 + t) for t in range(10)]
    frames = moving_patch(truth)
    params = Params(backend=backend)
    batch = track(frames, [truth[0]], params=params)
    gen = track((f for f in frames), [truth[0]], params=params)
    tr = Tracker(params)
    tr.start(frames[0], [truth[0]])
    for f in frames[1:]:
        pts, st = tr.update(f)
        assert pts.shape == (1, 2) and st.shape == (1,)
    stream = tr.result()
    for other in (gen, stream):
        assert np.array_equal(other.points, batch.points, equal_nan=True)
        assert np.array_equal(other.status, batch.status)


def test_colour_frames_are_converted_to_grey(backend):
    truth = [(30 + 3 * t, 40) for t in range(6)]
    grey = moving_patch(truth).astype(np.uint8)
    colour = np.repeat(grey[..., None], 3, axis=3)
    a = track(grey, [truth[0]], params=Params(backend=backend))
    b = track(colour, [truth[0]], params=Params(backend=backend))
    assert np.allclose(a.points, b.points)


def test_default_names_and_to_csv(tmp_path, backend):
    truth = [(30 + 3 * t, 40) for t in range(6)]
    frames = moving_patch(truth + [None] * 2)
    r = track(frames, [truth[0]] * 7, params=Params(policy="stop", backend=backend))
    assert r.names == fantrack.JOINT_NAMES
    path = tmp_path / "points.csv"
    r.to_csv(path)
    rows = list(csv.DictReader(open(path)))
    assert list(rows[0]) == ["frame", "point", "x", "y", "status", "phi", "score", "confidence"]
    assert len(rows) == 8 * 7
    assert [int(row["frame"]) for row in rows[::7]] == list(range(8))
    assert rows[0]["status"] == "manual" and rows[0]["phi"] == "" and rows[0]["confidence"] == "1.0"
    assert rows[7]["status"] == "tracked" and float(rows[7]["x"]) == pytest.approx(r.points[1, 0, 0])
    last = rows[-1]
    assert last["status"] == "lost" and last["x"] == "" and last["y"] == ""
    assert last["confidence"] == "0.0"
    assert r.counts()["lost"] == 14
    assert [p.name for p in tmp_path.iterdir()] == ["points.csv"]   # no temporary left


FRAMES = moving_patch([(30 + 3 * t, 40) for t in range(5)])


@pytest.mark.parametrize("frames, init, kwargs, exc, match", [
    (np.zeros((0, 80, 140)), [(40, 40)], {}, ValueError, "0 frame"),
    (FRAMES[:1], [(40, 40)], {}, ValueError, "1 frame"),
    (FRAMES[:3], [[(40, 40)]] * 3, {}, ValueError, "3 frame"),
    (iter([FRAMES[0]]), [(40, 40)], {}, ValueError, "1 frame"),
    ([FRAMES[0], FRAMES[1][:, :100]], [(40, 40)], {}, ValueError, "frame 1 has shape"),
    ([FRAMES[0], FRAMES[1].astype(np.uint16)], [(40, 40)], {}, ValueError, "dtype"),
    (FRAMES.astype(str), [(40, 40)], {}, TypeError, "dtype"),
    (FRAMES[0], [(40, 40)], {}, ValueError, "shape"),
    (42, [(40, 40)], {}, TypeError, "iterable"),
    (FRAMES, [(np.nan, 40)], {}, ValueError, "NaN"),
    (FRAMES, [(300, 40)], {}, ValueError, "outside"),
    (FRAMES, [(3, 40)], {}, ValueError, "border"),
    (FRAMES, [(40, 40, 1)], {}, ValueError, "pairs"),
    (FRAMES, [[(40, 40)]] * 2, {}, ValueError, r"\(3, J, 2\)"),
    (FRAMES, np.zeros((0, 2)), {}, ValueError, "no points"),
    (FRAMES, [("a", "b")], {}, TypeError, "numeric"),
    (FRAMES, [(40, 40)], dict(params=Params(u=7, v=64)), ValueError, "larger than"),
    (FRAMES, [(40, 40)], dict(names=["a", "b"]), ValueError, "names has 2"),
    (FRAMES, [(40, 40), (50, 40)], dict(names=["a", "a"]), ValueError, "unique"),
    (FRAMES, [(40, 40)], dict(on_lost=3), TypeError, "callable"),
    (FRAMES, [(40, 40)], dict(params={"u": 3}), TypeError, "Params"),
])
def test_bad_input_raises_clear_errors(frames, init, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        track(frames, init, **kwargs)


@pytest.mark.parametrize("answer, exc, match", [
    ((500.0, 40.0), ValueError, "window leaves"),
    ((np.nan, 40.0), ValueError, "finite"),
    ("here", TypeError, "pair"),
    ((1, 2, 3), ValueError, "pair"),
])
def test_bad_answers_from_on_lost(answer, exc, match):
    truth = [(30 + 4 * t, 40) for t in range(5)] + [None]
    with pytest.raises(exc, match=match):
        track(moving_patch(truth), [truth[0]], on_lost=lambda e: answer)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(v_max=float("inf")), ValueError, "v_max=inf"),
    (dict(threshold=float("nan")), ValueError, "threshold=nan"),
    (dict(w1=0.5), ValueError, "w1 \\+ w2 \\+ w3"),
    (dict(u=0), ValueError, "u=0"),
    (dict(n_max=2.0), TypeError, "n_max"),
    (dict(theta="0.9"), TypeError, "theta"),
    (dict(policy="ask"), ValueError, "policy"),
    (dict(beta_min=90.0, beta_max=60.0), ValueError, "beta_min"),
    (dict(subpixel=True), ValueError, "subpixel"),
    (dict(presmooth=-0.5), ValueError, "presmooth=-0.5"),
    (dict(presmooth="auto"), TypeError, "presmooth"),
])
def test_bad_params(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        Params(**kwargs)


def test_params_are_frozen_and_replace_validates():
    p = Params()
    with pytest.raises(Exception):
        p.u = 3
    assert p.replace(u=3).u == 3
    with pytest.raises(ValueError):
        p.replace(u=-1)


def test_update_before_start():
    with pytest.raises(RuntimeError, match="start"):
        Tracker().update(np.zeros((20, 20)))


@pytest.mark.parametrize("mode", ["off", "report", "track"])
def test_subpixel_modes(mode, backend):
    truth = [(30.0 + 3.5 * t, 40.0) for t in range(8)]
    rng = np.random.default_rng(2)
    tex = rng.uniform(0, 255, (80, 300))
    import cv2
    tex = cv2.GaussianBlur(tex, (0, 0), 1.5)
    frames = []
    for x, _ in truth:
        m = np.float32([[1, 0, x - 30.0], [0, 1, 0]])
        frames.append(cv2.warpAffine(tex, m, (140, 80), flags=cv2.INTER_CUBIC))
    r = track(np.stack(frames), [truth[0]], params=Params(subpixel=mode, backend=backend))
    err = np.abs(r.points[1:, 0, 0] - np.array(truth)[1:, 0])
    if mode == "off":
        # integer steps from the hand-placed position: 3 or 4 px
        steps = np.diff(r.points[:, 0, 0])
        assert np.allclose(steps, np.round(steps))
    elif mode == "report":
        assert np.any(np.diff(r.points[:, 0, 0]) != np.round(np.diff(r.points[:, 0, 0])))
    else:
        assert err.max() < 0.35


def test_compiled_and_numpy_paths_agree_on_random_configurations():
    """Random frames, dtypes, windows, thresholds, fans, anchors, modes and policies: the
    batched compiled path and the step-by-step NumPy path give the same result, and a
    result never holds a position for a lost point or NaN for a placed one."""
    rng = np.random.default_rng(2024)
    for case in range(40):
        h, w = rng.integers(14, 60, 2)
        n_frames = int(rng.integers(2, 9))
        dtype = [np.uint8, np.uint16, np.float32, np.float64][case % 4]
        base = rng.uniform(0, 200, (h, w + 3 * n_frames))
        step = int(rng.integers(-3, 4))
        frames = np.stack([np.roll(base, step * t, axis=1)[:, :w] for t in range(n_frames)])
        frames = frames.astype(dtype)
        u, v = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        params = Params(u=u, v=v, threshold=float(rng.uniform(-0.3, 0.9)),
                        v_max=float(rng.uniform(1, 30)), r_min=float(rng.uniform(0, 8)),
                        beta_min=float(rng.uniform(5, 90)),
                        anchor_threshold=float(rng.uniform(0.3, 1.0)),
                        anchor_radius=int(rng.integers(1, 6)),
                        subpixel=["off", "report", "track"][case % 3],
                        policy=["predict", "stop"][case % 2], lost_after=int(rng.integers(1, 3)),
                        fb_tolerance=float(rng.choice([0.0, 2.0])),
                        template_blend=float(rng.uniform(0.2, 1.0)))
        n_points = int(rng.integers(1, 5))
        shape = (3, n_points, 2) if case % 2 else (n_points, 2)
        init = rng.uniform([u, v], [w - 1 - u, h - 1 - v], shape)
        if n_frames <= (3 if case % 2 else 1):
            continue
        a = track(frames, init, params=params)
        b = track(frames, init, params=params.replace(backend="numpy"))
        assert np.array_equal(a.status, b.status), case
        assert np.allclose(a.points, b.points, atol=1e-6, equal_nan=True), case
        placed = np.isin(a.status, [Status.MANUAL, Status.TRACKED, Status.CORRECTED,
                                    Status.PREDICTED, Status.RECOVERED])
        assert np.all(np.isfinite(a.points[placed])) and np.all(np.isnan(a.points[~placed]))


def test_reported_positions_keep_the_placed_points_fraction_of_a_pixel(backend):
    # A person places the point between pixels; whole-pixel windows are cut on
    # its nearest pixel, so unless that fraction is carried the reported
    # track sits up to half a pixel off for the whole run.
    import cv2
    tex = cv2.GaussianBlur(np.random.default_rng(5).uniform(0, 255, (80, 300)), (0, 0), 1.5)
    start = np.array([30.4, 40.3])
    steps = [(2.5 * t, 0.25 * t) for t in range(10)]
    frames = np.stack([cv2.warpAffine(tex, np.float32([[1, 0, dx], [0, 1, dy]]), (140, 80),
                                      flags=cv2.INTER_CUBIC) for dx, dy in steps])
    truth = start + np.array(steps)
    r = track(frames, [start], params=Params(subpixel="report", backend=backend))
    assert np.all(r.status[1:, 0] == Status.TRACKED)
    bias = np.mean(r.points[1:, 0] - truth[1:], axis=0)
    assert np.all(np.abs(bias) < 0.15), bias


def test_presmoothing_is_chosen_from_the_noise_and_recorded(backend):
    from fantrack import synthetic
    from fantrack.tracking import prefilter
    rng = np.random.default_rng(4)
    # The estimator: white noise on a smooth image with a hard edge.
    ramp = np.tile(np.linspace(0, 200, 200), (150, 1))
    ramp[:, 100:] += 40.0
    for sigma in (0.0, 3.0, 12.0):
        noisy = ramp + rng.normal(0, sigma, ramp.shape) if sigma else ramp
        assert prefilter.estimate_noise(noisy) == pytest.approx(sigma, abs=0.05 * sigma + 0.05)
    clean = synthetic.runner(length=6, seed=3)
    noisy = synthetic.runner(length=6, seed=3, noise=12.0)
    a = track(clean.frames, clean.points[:3], params=Params(backend=backend))
    b = track(noisy.frames, noisy.points[:3], params=Params(backend=backend))
    assert a.params.presmooth == 0.0 and b.params.presmooth == prefilter.AUTO_SIGMA
    # An explicit value is used as given; what ran is what the result says.
    c = track(noisy.frames, noisy.points[:3], params=Params(presmooth=1.5, backend=backend))
    assert c.params.presmooth == 1.5
    blurred = np.stack([prefilter.smooth_frame(f, 1.5) for f in noisy.frames])
    d = track(blurred, noisy.points[:3], params=Params(presmooth=0.0, backend=backend))
    assert np.allclose(c.points, d.points, equal_nan=True)


def test_presmoothing_decides_from_contrast_to_noise_faint_windows_and_coarse_noise():
    """auto_sigma's three reasons to blur, each alone, and frames with none:
    white noise of a few grey levels on a contrasty texture is left as it is
    (README, "Noisy footage": blurring that lost on the turning-body
    sequences); the same noise in 2 x 2 grains (what H.264 leaves of sensor
    noise) is blurred."""
    from fantrack.tracking import prefilter
    rng = np.random.default_rng(11)
    blobs = cv2.resize(rng.uniform(0, 255, (12, 12)), (120, 120),
                       interpolation=cv2.INTER_CUBIC)           # smooth, contrasty texture

    def frame(texture_scale, noise, grain=1):
        grains = rng.normal(0, noise, (120 // grain, 120 // grain))
        f = 128 + texture_scale * (blobs - 128) + np.kron(grains, np.ones((grain, grain)))
        return np.clip(f, 0, 255).round().astype(np.uint8)

    points = [(40, 40), (60, 70), (80, 50)]
    cases = {                       # (texture scale, noise sigma, grain): expected sigma
        (1.0, 1.0, 1): 0.0,         # contrasty, little noise (ratio ~43)
        (1.0, 4.0, 1): 0.0,         # contrasty, 4 grey levels of noise (ratio ~11; 2 halved)
        (1.0, 30.0, 1): prefilter.AUTO_SIGMA,   # the noise drowns the texture (ratio < 5)
        (0.1, 0.5, 1): prefilter.AUTO_SIGMA,    # clean but faint windows (< 11 grey levels)
        (1.0, 4.5, 2): prefilter.AUTO_SIGMA,    # coarse noise: ratio > 5, but 4.5 halved
    }
    for (scale, noise, grain), expected in cases.items():
        f = frame(scale, noise, grain)
        assert prefilter.auto_sigma(f, points, 4, 4) == expected, (scale, noise, grain)
        if expected == 0.0 or grain == 2:
            # The unblurred cases, and the coarse one (its only reason), pass the other two.
            assert prefilter.contrast_to_noise(f, points, 4, 4) >= prefilter.AUTO_BELOW
            assert prefilter.window_spread(f, points, 4, 4) >= prefilter.AUTO_SPREAD_BELOW
    # The estimator itself: white noise halves at half resolution, 2 x 2 grains do not.
    assert prefilter.coarse_noise(frame(0.0, 6.0), points) == pytest.approx(3.0, abs=0.4)
    assert prefilter.coarse_noise(frame(0.0, 6.0, 2), points) == pytest.approx(6.0, abs=0.6)
    # Frames too small to halve and measure read as noise-free, never fail.
    assert prefilter.coarse_noise(np.zeros((5, 40), np.uint8), [(20, 2)]) == 0.0
    # The 8-bit scale of the faint-window test: the same frame as uint16 (x 257)
    # decides the same.
    faint = frame(0.1, 0.5)
    assert prefilter.auto_sigma(faint.astype(np.uint16) * 257, points, 4, 4) == prefilter.AUTO_SIGMA
    assert prefilter.window_spread(faint.astype(np.uint16) * 257, points, 4, 4) == pytest.approx(
        prefilter.window_spread(faint, points, 4, 4))


def test_a_person_is_shown_the_frames_as_given_not_as_presmoothed(backend):
    truth = [(30 + 4 * t, 40) for t in range(8)]
    frames = moving_patch(truth, change_at=5)
    events = []
    track(frames, [truth[0]], params=Params(presmooth=0.5, backend=backend),
          on_lost=lambda e: events.append(e) or truth[e.frame_index])
    assert events and events[0].frame_index == 5
    assert np.array_equal(events[0].frame, frames[5])
    assert np.array_equal(events[0].previous_frame, frames[4])


def test_refusing_the_kernel_stops_a_compiled_run(refuse_kernel):
    """What the NumPy goldens run under (tests/test_golden.py): with the kernel's
    entry points refused, the compiled backend cannot run, so a NumPy run that
    completes there called nothing compiled."""
    import golden
    refuse_kernel()
    with pytest.raises(AssertionError, match="compiled kernel"):
        golden.run("literal", "compiled")


# ------------------------------------------------------- stopped midway, nothing lost
def _two_points(n=12, vanish_at=5):
    """Two textures; the first disappears from frame ``vanish_at`` on."""
    from scenes import PATCH, patch
    rng = np.random.default_rng(3)
    a = [(30 + 3 * t, 25) for t in range(n)]
    b = [(60 + 2 * t, 55) for t in range(n)]
    h, tex_a = PATCH // 2, patch(7)
    frames = []
    for t in range(n):
        img = frame_with(rng, [b[t]])
        if t < vanish_at:
            x, y = a[t]
            img[y - h:y + h + 1, x - h:x + h + 1] = tex_a
        frames.append(img)
    return np.stack(frames), np.array([a[0], b[0]], dtype=float), b


@pytest.mark.parametrize("how", ["raise policy", "on_lost fails"])
def test_a_tracker_keeps_one_row_per_frame_fed_when_a_frame_fails(backend, how):
    frames, init, b = _two_points()

    def broken(event):
        raise RuntimeError("the person's callback broke")
    params = Params(backend=backend, presmooth=0.0,
                    policy="raise" if how == "raise policy" else "predict")
    tracker = Tracker(params=params, on_lost=None if how == "raise policy" else broken)
    tracker.start(frames[0], init)
    failed = []
    for t, frame in enumerate(frames[1:], start=1):
        try:
            tracker.update(frame)
        except (TrackingLost, RuntimeError):
            failed.append(t)
    assert failed and failed[0] == 5
    r = tracker.result()
    assert r.n_frames == len(frames)                 # the failing frames have their rows
    assert r.status[5, 0] == Status.LOST and np.isnan(r.points[5, 0]).all()
    # the other point is tracked in every frame, the failing ones included
    assert np.max(np.abs(r.points[:, 1] - np.array(b))) < 0.6


@pytest.mark.parametrize("stop", [KeyboardInterrupt, OSError])
def test_track_stopped_midway_raises_with_the_frames_done(stop):
    frames, init, b = _two_points(vanish_at=99)

    def source():
        for t, f in enumerate(frames):
            if t == 9:
                raise stop("stopped while reading frame 9")
            yield f
    with pytest.raises(stop) as info:
        track(source(), init, params=Params(presmooth=0.0))
    partial = info.value.partial_result
    assert partial.n_frames == 9 and partial.points.shape == (9, 2, 2)
    assert np.max(np.abs(partial.points[:, 1] - np.array(b[:9]))) < 0.6
    # TrackingLost carries it too, the failing frame included
    frames, init, b = _two_points()
    with pytest.raises(TrackingLost) as info:
        track(frames, init, params=Params(policy="raise", presmooth=0.0))
    assert info.value.partial_result.n_frames == 6


def test_track_reports_progress_after_every_frame_in_order():
    """Frames are read a few at a time (common frames settled several in one
    call), but progress still counts every frame once, in order, each after
    it is tracked."""
    from fantrack import synthetic
    seq = synthetic.runner(length=40, seed=2)
    seen = []
    result = track(seq.frames, seq.points[:3], progress=seen.append)
    assert seen == list(range(4, 41)) and result.n_frames == 40
    # A source failing at frame 20: every frame read before it is tracked.
    def source():
        for t, f in enumerate(seq.frames):
            if t == 20:
                raise OSError("frame 20 is unreadable")
            yield f
    seen.clear()
    with pytest.raises(OSError) as info:
        track(source(), seq.points[:3], progress=seen.append)
    assert seen == list(range(4, 21)) and info.value.partial_result.n_frames == 20
    whole = track(seq.frames[:20], seq.points[:3])
    assert np.array_equal(info.value.partial_result.points, whole.points, equal_nan=True)


@pytest.mark.parametrize("init", [np.array([[30 + 1j, 40]]), np.array([[True, False]])])
def test_complex_or_boolean_start_points_are_refused(init):
    frames = moving_patch([(30, 40)] * 4)
    with pytest.raises(TypeError, match="init must hold real"):
        track(frames, init)


def test_a_missing_frame_is_a_gap_and_the_motion_carries_on(backend):
    truth = [(30 + 3 * t, 40) for t in range(14)]
    frames = list(moving_patch(truth))
    frames[6] = frames[7] = None              # two frames that could not be decoded
    r = track(frames, [truth[0]], params=Params(backend=backend, presmooth=0.0))
    assert r.n_frames == 14
    assert list(r.status[6:8, 0]) == [Status.NO_FRAME] * 2
    assert np.all(np.isnan(r.points[6:8, 0])) and np.all(r.confidence[6:8, 0] == 0)
    assert np.all(r.status[8:, 0] == Status.TRACKED)
    assert np.max(np.abs(r.points[8:, 0] - np.array(truth[8:]))) < 0.6
    with pytest.raises(ValueError, match="start frame 0 is missing"):
        track([None] + frames[1:], [truth[0]])


# --------------------------------------------------------------- streaming to disk
def test_frames_streamed_to_disk_give_the_same_result(tmp_path):
    from fantrack import synthetic
    seq = synthetic.runner(length=90, seed=5)
    truth = seq.points
    answer = lambda e: truth[e.frame_index, seq.names.index(e.point_name)]   # smoothing, backtracking
    kept = track(seq.frames, truth[:3], names=seq.names, on_lost=answer)
    store = tmp_path / "frames"
    streamed = track(seq.frames, truth[:3], names=seq.names, on_lost=answer, store=store)
    for field in ("points", "status", "phi", "score", "reference_phi", "confidence"):
        assert np.array_equal(getattr(kept, field), getattr(streamed, field), equal_nan=True), field
    assert sorted(p.name for p in store.iterdir()) == [
        "phi.bin", "reference_phi.bin", "reported.bin", "score.bin", "status.bin"]
    # everything but the revisable frames went to disk as it settled
    assert (store / "status.bin").stat().st_size >= (90 - 40) * len(seq.names)


def test_memory_stays_flat_while_frames_stream_to_disk(tmp_path):
    import tracemalloc
    rng = np.random.default_rng(0)
    import cv2
    base = cv2.GaussianBlur(rng.uniform(0, 255, (96, 160)), (0, 0), 1.5).astype(np.uint8)
    init = np.array([(40.0 + 20 * j, 48.0) for j in range(5)])
    tracker = Tracker(store=tmp_path / "frames")
    tracker.start(base, init)
    tracemalloc.start()
    try:
        marks = {}
        for t in range(1, 5_001):
            tracker.update(np.roll(base, t % 40, axis=1))
            if t in (2_000, 5_000):
                marks[t] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    per_frame = (marks[5_000] - marks[2_000]) / 3_000
    # (after the first 2,000 frames, which fill NumPy's and Python's own caches)
    assert per_frame < 20, per_frame           # in memory it would be ~200 bytes per frame
    assert tracker.result().n_frames == 5_001


@pytest.mark.parametrize("on_disk", [False, True])
def test_settled_frames_read_back_across_chunks(tmp_path, on_disk):
    from fantrack.record import FrameRecord
    from fantrack.tracking.settled import FIELDS, FIRST_CHUNK, SettledFrames
    store = SettledFrames(3, tmp_path / "s" if on_disk else None)
    n = 4 * FIRST_CHUNK + 7                        # three chunks and a part (in memory)
    records = []
    for t in range(n):
        rec = FrameRecord.placed([(t, 0.5), (t, 1.5), (t, 2.5)])
        records.append(rec)
        rec.phi[:] = t / 1000
        rec.score[:] = t / 100
        rec.reference_phi[:] = -t / 1000
        rec.status[1] = Status.LOST
        store.append(rec)
    arrays = store.arrays()
    assert arrays["reported"].shape == (n, 3, 2) and arrays["status"].shape == (n, 3)
    assert np.array_equal(arrays["reported"][:, 0, 0], np.arange(n))
    assert np.allclose(arrays["phi"][:, 2], np.arange(n) / 1000)
    # every field a settled frame keeps (FIELDS) is written, whatever it holds
    assert sorted(arrays) == sorted(name for name, _, _ in FIELDS)
    for name, _, _ in FIELDS:
        kept = np.array([getattr(rec, name) for rec in records])
        assert np.array_equal(arrays[name], kept), name
    for t in (0, FIRST_CHUNK - 1, FIRST_CHUNK, 3 * FIRST_CHUNK, n - 1):
        frame = store.frame(t)
        assert frame.reported[2].tolist() == [t, 2.5] and frame.status.tolist() == [0, 4, 0]
    with pytest.raises(IndexError):
        store.frame(n)
    store.close(remove=True)
