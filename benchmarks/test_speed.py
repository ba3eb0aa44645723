"""Speed of fantrack against OpenCV, measured side by side in one session.

    python -m pytest benchmarks/test_speed.py

Ratios, not absolute times, are what to read: the machines are shared and noisy.
"""
import tracemalloc

import cv2
import numpy as np
import pytest

import fantrack
from fantrack.method import motion
from fantrack.method.similarity import cut_template, phi_patch

import compression
import peers


# ------------------------------------------------------------------- kernel
def _fan_case(half):
    rng = np.random.default_rng(0)
    frame = cv2.GaussianBlur(rng.uniform(0, 255, (512, 512)), (0, 0), 1.5).astype(np.uint8)
    region, template = _fan_at(frame, 256, 256, half)
    return frame, region, template


def _fan_at(frame, x, y, half):
    """The fan and template of a point at (x, y) moving 4 px/frame to the right
    (beta = 120 deg, R = 4 + 3 = 7)."""
    hist = np.array([(x - 8.0, y), (x - 4.0, y), (float(x), float(y))])
    p_vel, p_acc, m = motion.predict(hist)
    beta = motion.vertex_angle(4.0, 12.0, 40.0, 360.0)
    radius = motion.search_radius(hist[-1], p_vel, p_acc, m, 12.0, 3.0)
    region = motion.fan_region(hist[-1], m, beta, radius, frame.shape, half, half)
    return region, cut_template(frame, (float(x), float(y)), half, half)


@pytest.mark.parametrize("half", [4, 7, 10], ids=["9x9", "15x15", "21x21"])
def test_kernel_fan_ncc(benchmark, half):
    frame, region, template = _fan_case(half)
    benchmark.group = f"kernel {2 * half + 1}x{2 * half + 1}"
    benchmark.extra_info.update(role="ours", fan_pixels=len(region))
    benchmark(phi_patch, template, frame, region)


#: Where the 7-point cases' points are: spread over the frame, so that each
#: search reads its own part of it, not one fan's pixels kept in cache.
SEVEN_PLACES = [(70, 60), (300, 90), (450, 200), (130, 260), (256, 256), (380, 400), (90, 450)]


def _step_case(half, n):
    """The compiled frame step of n points (the fan case's motion, 4 px/frame to the
    right; one point at the fan case's place, seven at SEVEN_PLACES), the anchor off."""
    from fantrack.matching.engines import CompiledMatcher
    frame, _, _ = _fan_case(half)
    places = [(256, 256)] if n == 1 else SEVEN_PLACES[:n]
    matcher = CompiledMatcher(fantrack.Params(u=half, v=half, anchor_threshold=1.0))
    templates = np.ascontiguousarray(
        np.stack([cut_template(frame, (float(x), float(y)), half, half) for x, y in places]))
    history = np.ascontiguousarray(
        [[(x - 8.0, y), (x - 4.0, y), (float(x), float(y))] for x, y in places])
    args = (templates, templates, np.zeros((n, 2)), templates[:, None], frame, history)
    return matcher, args


def _seven_boxes(half):
    """The peer's share of the 7-point case: each point's fan box and template."""
    frame, _, _ = _fan_case(half)
    boxes = []
    for x, y in SEVEN_PLACES:
        region, template = _fan_at(frame, x, y, half)
        x0, y0 = region.min(axis=0) - half
        x1, y1 = region.max(axis=0) + half + 1
        boxes.append((frame[y0:y1, x0:x1].astype(np.float32), template.astype(np.float32)))
    return boxes


@pytest.mark.parametrize("half", [4, 7, 10], ids=["9x9", "15x15", "21x21"])
def test_kernel_fan_ncc_with_fan_pixels(benchmark, half):
    """One point's whole step: the fan enumerated, NCC over it, candidates, F, window."""
    matcher, args = _step_case(half, 1)
    benchmark.group = f"kernel {2 * half + 1}x{2 * half + 1}"
    benchmark.extra_info.update(role="ours")
    assert benchmark(matcher.step, *args).n_keep[0] > 0


@pytest.mark.parametrize("half", [4, 7, 10], ids=["9x9", "15x15", "21x21"])
def test_kernel_fans_of_7_points_in_one_call(benchmark, half):
    """What tracking runs, less the anchor: the matcher's step over 7 points' fans at
    7 places: prediction, fan layout, NCC, best candidates and their neighbours, F,
    choice, next window; timed per point."""
    matcher, args = _step_case(half, 7)
    benchmark.group = f"kernel {2 * half + 1}x{2 * half + 1}, 7 points"
    benchmark.extra_info.update(role="ours", point_frames=7)
    out = benchmark(matcher.step, *args)
    assert np.all(out.n_keep > 0)            # every point found its match


@pytest.mark.parametrize("half", [4, 7, 10], ids=["9x9", "15x15", "21x21"])
def test_kernel_matchtemplate_bbox_7_points(benchmark, half):
    boxes = _seven_boxes(half)
    benchmark.group = f"kernel {2 * half + 1}x{2 * half + 1}, 7 points"
    benchmark.extra_info.update(role="peer", point_frames=7)

    def seven():
        for box32, tmpl in boxes:
            cv2.matchTemplate(box32, tmpl, cv2.TM_CCOEFF_NORMED)
    benchmark(seven)


@pytest.fixture(scope="module")
def runner_steps(runner300):
    """The kernel calls of tracking the 7-joint runner (anchor on, the run's own
    fans, doubts and all), captured as made: each frame a new array, so the
    replay reads frames out of cache as tracking does. Captured with the
    tracker judging every frame itself (``step_points`` each frame): its
    compiled common frame (``_lean.LeanStep``) runs the same steps."""
    from fantrack.matching import engines as matching
    frames, truth = runner300
    calls, kernel = [], matching._step.step_points

    def capture(config, *args, **kwargs):
        calls.append((config, [a.copy() if isinstance(a, np.ndarray) and a.ndim < 4 and
                               a.size < 10_000 else a for a in args], kwargs))
        return kernel(config, *args, **kwargs)
    matching._step.step_points = capture
    try:
        tracker = fantrack.Tracker()
        tracker.start(frames[:3], truth[:3])
        tracker._lean = None
        for frame in frames[3:]:
            tracker.update(frame)
    finally:
        matching._step.step_points = kernel
    assert len(calls) >= len(frames) - 3
    return calls


def test_kernel_a_runs_own_steps(benchmark, runner_steps):
    """The 7-joint run's 297 steps replayed: what the tracker's kernel call costs on
    cold frames (the rows above reuse one frame, in cache)."""
    from fantrack import _step
    benchmark.group = "kernel, a run's own steps"
    benchmark.extra_info.update(role="ours", point_frames=sum(
        int(np.count_nonzero(args[7])) for _, args, _ in runner_steps))

    def replay():
        for config, args, kwargs in runner_steps:
            _step.step_points(config, *args, **kwargs)
    benchmark.pedantic(replay, rounds=5, iterations=1)


def test_kernel_matchtemplate_a_runs_own_boxes(benchmark, runner_steps):
    """The box tracker's share of the same frames: each searched point's window
    matched over its own +-12 px box (made float32, as the box tracker does)."""
    half = runner_steps[0][1][0].shape[1] // 2
    work = []
    for _, args, _ in runner_steps:
        templates, frame, history, searched = args[0], args[4], args[5], args[7]
        for a in np.flatnonzero(searched):
            x, y = np.rint(history[a, -1]).astype(int)
            work.append((frame, max(y - 12 - half, 0), max(x - 12 - half, 0),
                         templates[a].astype(np.float32)))
    benchmark.group = "kernel, a run's own steps"
    benchmark.extra_info.update(role="peer", point_frames=len(work))

    def boxes():
        for frame, y0, x0, tmpl in work:
            box = frame[y0:y0 + 25 + 2 * half, x0:x0 + 25 + 2 * half].astype(np.float32)
            cv2.matchTemplate(box, tmpl, cv2.TM_CCOEFF_NORMED)
    benchmark.pedantic(boxes, rounds=5, iterations=1)


@pytest.mark.parametrize("half", [4, 7, 10], ids=["9x9", "15x15", "21x21"])
def test_kernel_matchtemplate_bbox(benchmark, half):
    frame, region, template = _fan_case(half)
    x0, y0 = region.min(axis=0) - half
    x1, y1 = region.max(axis=0) + half + 1
    box = frame[y0:y1, x0:x1]
    tmpl = template.astype(np.float32)
    box32 = box.astype(np.float32)
    benchmark.group = f"kernel {2 * half + 1}x{2 * half + 1}"
    benchmark.extra_info.update(role="peer")
    benchmark(cv2.matchTemplate, box32, tmpl, cv2.TM_CCOEFF_NORMED)


# -------------------------------------------------------------- wide search
def _wide_case():
    """A lost point's wide search: five 9x9 references over +-96 px of a
    512x512 texture (the point at (250, 250), the box centred at (260, 240))."""
    rng = np.random.default_rng(0)
    frame = cv2.GaussianBlur(rng.uniform(0, 255, (512, 512)), (0, 0), 1.0).astype(np.uint8)
    refs = np.stack([frame[246:255, 246:255]] * 5).astype(np.float64)
    contexts = np.stack([frame[242:259, 242:259]] * 5).astype(np.float64)
    return frame, refs, contexts


@pytest.mark.parametrize("levels", ["coarse to fine", "one level"])
def test_wide_search(benchmark, levels):
    from fantrack.matching.engines import make_matcher
    from fantrack.tracking import reacquire
    frame, refs, contexts = _wide_case()
    matcher = make_matcher(fantrack.Params())
    benchmark.group = "wide search, 5 references, +-96 px"
    benchmark.extra_info.update(role="ours")
    found = benchmark(reacquire.search, frame, refs, (260, 240), 96,
                      contexts if levels == "coarse to fine" else None, matcher.ncc_map,
                      matcher.refine_coarse_peaks)
    assert found.point.tolist() == [250, 250]


def test_wide_search_matchtemplate(benchmark):
    frame, refs, _ = _wide_case()
    box = frame[240 - 96 - 4:240 + 96 + 5, 260 - 96 - 4:260 + 96 + 5].astype(np.float32)
    refs32 = refs.astype(np.float32)
    benchmark.group = "wide search, 5 references, +-96 px"
    benchmark.extra_info.update(role="peer")
    benchmark(lambda: [cv2.matchTemplate(box, r, cv2.TM_CCOEFF_NORMED) for r in refs32])


# ------------------------------------------------------------------ tracker
def _pf(frames, truth):
    return (len(frames) - 3) * truth.shape[1]


def test_tracker_fantrack(benchmark, runner300):
    frames, truth = runner300
    benchmark.group = "tracker 7 joints x 300"
    benchmark.extra_info.update(role="ours", point_frames=_pf(frames, truth))
    benchmark.pedantic(fantrack.track, args=(frames, truth[:3]), rounds=3, iterations=1)


def test_tracker_klt(benchmark, runner300):
    frames, truth = runner300
    benchmark.group = "tracker 7 joints x 300"
    benchmark.extra_info.update(role="peer", point_frames=_pf(frames, truth))
    benchmark.pedantic(peers.klt, args=(frames, truth[:3]), rounds=3, iterations=1)


def _track_judging_every_frame(frames, init):
    """The tracker as it was before its compiled common frame: every frame
    judged by its own Python (the same results, to the bit)."""
    tracker = fantrack.Tracker()
    tracker.start(frames[:3], init)
    tracker._lean = None
    for frame in frames[3:]:
        tracker.update(frame)
    return tracker.result()


@pytest.mark.parametrize("lean", [True, False], ids=["common-frame-compiled", "judged-in-python"])
def test_tracker_common_frame(benchmark, runner300, lean):
    """What the compiled common frame (``_lean.LeanStep``) saves: the same run
    with the tracker judging every frame itself as the baseline."""
    frames, truth = runner300
    benchmark.group = "common frame, 7 joints x 300"
    benchmark.extra_info.update(role="ours" if lean else "peer", point_frames=_pf(frames, truth))
    run = fantrack.track if lean else _track_judging_every_frame
    benchmark.pedantic(run, args=(frames, truth[:3]), rounds=5, iterations=1)


def _two_trackers(frames, truth, threaded):
    """Two runs of the same tracking, in two threads at once or one after the other."""
    import threading
    if not threaded:
        for _ in range(2):
            fantrack.track(frames, truth[:3])
        return
    workers = [threading.Thread(target=fantrack.track, args=(frames, truth[:3]))
               for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()


@pytest.mark.parametrize("threaded", [True, False], ids=["threads", "one-after-the-other"])
def test_two_trackers(benchmark, runner300, threaded):
    """Whether two trackers in two threads use both cores: the ratio is how much faster
    than running them one after the other (the Python of each frame holds the GIL)."""
    frames, truth = runner300
    benchmark.group = "two trackers, 7 joints x 300"
    benchmark.extra_info.update(role="ours" if threaded else "peer",
                                point_frames=2 * _pf(frames, truth))
    benchmark.pedantic(_two_trackers, args=(frames, truth, threaded), rounds=3, iterations=1)


def _hash_twice(data, threaded):
    """SHA-256 of ``data``, twice: work that runs without the GIL throughout."""
    import hashlib
    import threading
    if not threaded:
        for _ in range(2):
            hashlib.sha256(data).digest()
        return
    workers = [threading.Thread(target=hashlib.sha256, args=(data,)) for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()


@pytest.mark.parametrize("threaded", [True, False], ids=["threads", "one-after-the-other"])
def test_two_threads_without_the_gil(benchmark, threaded):
    """What two threads gain on this machine when nothing holds the GIL: the
    ceiling for the two trackers above (a shared host's two cores give less
    than 2x)."""
    data = np.random.default_rng(0).integers(0, 256, 32 << 20, dtype=np.uint8).tobytes()
    benchmark.group = "two threads, GIL-free work"
    benchmark.extra_info.update(role="ours" if threaded else "peer")
    benchmark.pedantic(_hash_twice, args=(data, threaded), rounds=3, iterations=1)


def test_tracker_box_predict(benchmark, runner300):
    frames, truth = runner300
    benchmark.group = "tracker 7 joints x 300"
    benchmark.extra_info.update(role="peer", point_frames=_pf(frames, truth))
    half = fantrack.Params().u
    benchmark.pedantic(peers.box_tracker, args=(frames, truth[:3], 12, half, True),
                       rounds=3, iterations=1)


# ------------------------------------------------------------ points lost
@pytest.fixture(scope="module")
def runner_one_lost():
    """A 300-frame runner in which one joint of seven (the shoulder) is lost
    from the start for 99% of the run: 14% of the point-frames lost."""
    from fantrack import synthetic
    import suite
    seq = synthetic.runner(**dict(suite.CONDITIONS["plain"], length=300, seed=12))
    return list(seq.frames), seq.points


@pytest.mark.parametrize("tracker", ["fantrack", "klt", "box"])
def test_tracker_with_a_point_lost(benchmark, runner_one_lost, tracker):
    frames, truth = runner_one_lost
    benchmark.group = "tracker 7 joints x 300, one lost"
    benchmark.extra_info.update(role="ours" if tracker == "fantrack" else "peer",
                                point_frames=_pf(frames, truth))
    run = {"fantrack": lambda: fantrack.track(frames, truth[:3]),
           "klt": lambda: peers.klt(frames, truth[:3]),
           "box": lambda: peers.box_tracker(frames, truth[:3], 12, fantrack.Params().u, True)}
    benchmark.pedantic(run[tracker], rounds=3, iterations=1)


def _quarter_lost(n_frames=40, n_points=200):
    """The scaling scene's texture with 200 points, a quarter of them on a
    strip that turns flat grey after frame 3 (lost there for good)."""
    frames = [f.copy() for f in _texture_sequence(n_frames)]
    side = int(np.ceil(np.sqrt(n_points)))
    g = np.linspace(60, 440, side)
    pts = np.array([(x, y) for y in g for x in g][:n_points])
    strip = pts[:, 1] >= np.quantile(pts[:, 1], 0.75)          # the bottom quarter's rows
    top = int(pts[strip, 1].min()) - 12
    for f in frames[4:]:
        f[top:] = 128
    return frames, np.stack([pts + (3.0 * t, 0.0) for t in range(3)]), int(strip.sum())


@pytest.mark.parametrize("tracker", ["fantrack", "klt"])
def test_scaling_200_points_a_quarter_lost(benchmark, tracker):
    frames, init, lost = _quarter_lost()
    benchmark.group = "scaling: 200 points, a quarter lost"
    benchmark.extra_info.update(role="ours" if tracker == "fantrack" else "peer",
                                point_frames=37 * init.shape[1], lost_points=lost)
    run = fantrack.track if tracker == "fantrack" else peers.klt
    benchmark.pedantic(run, args=(frames, init), rounds=2, iterations=1)


# -------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def runner_video(tmp_path_factory, runner300):
    frames, truth = runner300
    path = str(tmp_path_factory.mktemp("video") / "runner.mp4")
    compression.write_mp4v(frames, path)        # (100 fps, the frames' 512x512)
    return path, truth


def _decode(path):
    cap = cv2.VideoCapture(path)
    n = 0
    while True:
        ok, _ = cap.read()
        if not ok:
            break
        n += 1
    return n


def _decode_luma(path):
    import av
    with av.open(path) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        # the luma plane as an array, as fantrack takes it (no conversion)
        return sum(1 for frame in container.decode(stream)
                   if np.frombuffer(frame.planes[0], np.uint8).size)


def test_video_decode_only(benchmark, runner_video):
    path, truth = runner_video
    benchmark.group = "video 512x512 x 300"
    benchmark.extra_info.update(role="peer")
    assert benchmark.pedantic(_decode, args=(path,), rounds=3, iterations=1) == 300


def test_video_decode_luma_only_pyav(benchmark, runner_video):
    """PyAV decoding the luma plane alone: what fantrack's own reading does
    before tracking, the floor of decoding + tracking."""
    path, truth = runner_video
    benchmark.group = "video 512x512 x 300"
    benchmark.extra_info.update(role="peer")
    assert benchmark.pedantic(_decode_luma, args=(path,), rounds=3, iterations=1) == 300


def test_video_decode_and_track(benchmark, runner_video):
    from fantrack.io.sources import open_frames
    path, truth = runner_video
    benchmark.group = "video 512x512 x 300"
    benchmark.extra_info.update(role="ours", point_frames=297 * 7)
    # As `fantrack track` reads a video: decoded and made grey ahead, in a second thread.
    benchmark.pedantic(lambda: fantrack.track(open_frames(path).grey_frames(), truth[:3]),
                       rounds=3, iterations=1)


# ------------------------------------------------------------------ scaling
def _texture_sequence(n_frames, shift=3):
    rng = np.random.default_rng(1)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (512, 512 + shift * n_frames)), (0, 0), 1.5)
    tex = tex.astype(np.uint8)
    return [np.ascontiguousarray(tex[:, shift * t:shift * t + 512][:, ::-1]) for t in range(n_frames)]


@pytest.mark.parametrize("tracker", ["fantrack", "klt"])
@pytest.mark.parametrize("n_points", [1, 7, 50, 200])
def test_scaling_points(benchmark, n_points, tracker):
    frames = _texture_sequence(40)
    side = int(np.ceil(np.sqrt(n_points)))
    g = np.linspace(60, 440, side)
    pts = np.array([(x, y) for y in g for x in g][:n_points])
    init = np.stack([pts + (3.0 * t, 0.0) for t in range(3)])
    benchmark.group = f"scaling: {n_points} points"
    benchmark.extra_info.update(role="ours" if tracker == "fantrack" else "peer",
                                point_frames=37 * n_points)
    run = fantrack.track if tracker == "fantrack" else peers.klt
    benchmark.pedantic(run, args=(frames, init), rounds=2, iterations=1)


@pytest.mark.parametrize("tracker", ["fantrack", "box"])
@pytest.mark.parametrize("half", [4, 7, 10], ids=["9x9", "15x15", "21x21"])
def test_scaling_window(benchmark, runner300, half, tracker):
    frames, truth = runner300
    frames = frames[:100]
    benchmark.group = f"scaling: window {2 * half + 1}x{2 * half + 1}"
    benchmark.extra_info.update(role="ours" if tracker == "fantrack" else "peer",
                                point_frames=97 * 7)
    if tracker == "fantrack":
        run, kwargs = fantrack.track, dict(params=fantrack.Params(u=half, v=half))
    else:
        run, kwargs = peers.box_tracker, dict(reach=12, half=half, predict=True)
    benchmark.pedantic(run, args=(frames, truth[:3]), kwargs=kwargs, rounds=2, iterations=1)


# ------------------------------------------------------------------- memory
def _traced_growth(tracker, base, n_frames, marks):
    """Traced memory (bytes) at each of ``marks`` while ``n_frames`` stream
    through ``tracker`` (content moving 1 px/frame, wrapping every 50)."""
    tracemalloc.start()
    seen = {}
    try:
        for t in range(1, n_frames + 1):
            tracker.update(np.roll(base, t % 50, axis=1))
            if t in marks:
                seen[t] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    return seen


def test_memory_stays_flat_when_streaming_100000_frames_to_disk(tmp_path):
    """Not timed: traced memory growth while frames stream, kept in memory
    (5,000 frames) and streamed to disk (100,000 frames)."""
    base = _texture_sequence(1, shift=0)[0][:200, :400]
    init = np.array([(60.0 + 40 * j, 100.0) for j in range(7)])
    kept = fantrack.Tracker()
    kept.start(base, init)
    m = _traced_growth(kept, base, 5_000, (1_000, 5_000))
    in_memory = (m[5_000] - m[1_000]) / 4_000
    streamed = fantrack.Tracker(store=tmp_path / "frames")
    streamed.start(base, init)
    marks = (2_000, 100_000)
    m = _traced_growth(streamed, base, 100_000, marks)
    growth = m[100_000] - m[2_000]
    print(f"\ntraced memory, 7 points: kept in memory {in_memory:.0f} bytes per frame; streamed "
          f"to disk {growth / 1e6:.2f} MB from frame 2,000 to 100,000 "
          f"({growth / 98_000:.1f} bytes per frame)")
    assert in_memory < 1_000
    assert growth < 10e6
