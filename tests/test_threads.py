"""A frame step split over OpenMP threads: the same results, clear errors, safe after fork."""
import multiprocessing

import cv2
import numpy as np
import pytest

import fantrack
from fantrack import _runtime, _step, synthetic
from fantrack.matching import threads
from fantrack.matching.engines import CompiledMatcher, StepOutcome


@pytest.fixture
def restore_threads():
    before = fantrack.get_num_threads()
    yield
    fantrack.set_num_threads(before)


def _many_points_step(seed, n_points):
    """Arguments of a step of ``n_points`` spread over a textured frame whose
    content moved 2 px right, some of them lost (not searched)."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (200, 260)), (0, 0), 1.5).astype(np.uint8)
    before, after = (np.ascontiguousarray(f) for f in (tex[:, 2:], tex[:, :-2]))
    m = CompiledMatcher(fantrack.Params())
    pts = np.column_stack([rng.uniform(30, 220, n_points), rng.uniform(30, 170, n_points)])
    cuts = [m.placed_windows(before, p, contexts=False) for p in pts]
    windows, offsets, refs = (np.stack([c[i] for c in cuts]) for i in range(3))
    hist = np.stack([pts - (4.0, 0.0), pts - (2.0, 0.0), pts], axis=1)
    searched = rng.random(n_points) > 0.1
    depth = rng.integers(1, 4, n_points).astype(np.intp)
    return m, (windows, windows, offsets, refs, after, hist, depth, searched)


def _kernel_step(matcher, args, n_threads):
    windows, anchors, offsets, refs, frame, hist, depth, searched = args
    out = StepOutcome.blank(len(windows), matcher.params.n_max, windows.shape[1:])
    out.rows[:] = np.nan            # (rows past n_keep and unmatched windows: not written)
    out.fresh[:] = np.nan
    _step.step_points(matcher._config, windows, anchors, offsets, refs, frame, hist, depth,
                     searched.view(np.uint8), threads=n_threads, **out.kernel_arrays())
    return out


@pytest.mark.parametrize("seed, n_points, n_threads", [(0, 120, 2), (1, 37, 3), (2, 5, 4),
                                                       (3, 2, 2), (4, 64, 64)])
def test_a_step_in_chunks_gives_what_one_chunk_gives(seed, n_points, n_threads):
    m, args = _many_points_step(seed, n_points)
    whole = _kernel_step(m, args, 1)
    split = _kernel_step(m, args, n_threads)
    assert np.count_nonzero(whole.n_keep) > 0.6 * n_points
    for name, a, b in zip(whole._fields, whole, split):
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_the_kernel_runs_chunks_in_threads_of_their_own():
    # Built with OpenMP: a region of n chunks runs in n threads.
    assert _runtime.parallel_threads(1) == 1
    assert _runtime.parallel_threads(2) == 2
    assert _runtime.parallel_threads(3) == 3


def test_the_tracker_splits_many_points_and_gives_the_same_track(restore_threads):
    seq = synthetic.runner(length=12, seed=1)
    # 49 points: the seven joints and six copies shifted down.
    init = np.concatenate([seq.points[:3] + (0.0, dy) for dy in range(0, 14, 2)], axis=1)
    assert threads.step_threads(49) == 1 or fantrack.get_num_threads() > 1
    fantrack.set_num_threads(2)
    assert threads.step_threads(49) == 2
    split = fantrack.track(seq.frames, init)
    fantrack.set_num_threads(1)
    whole = fantrack.track(seq.frames, init)
    np.testing.assert_array_equal(split.points, whole.points)
    np.testing.assert_array_equal(split.status, whole.status)
    np.testing.assert_array_equal(split.confidence, whole.confidence)


def test_few_points_stay_in_one_thread(restore_threads):
    fantrack.set_num_threads(8)
    assert [threads.step_threads(n) for n in (0, 1, 7, 31, 32, 47, 48, 500)] == \
        [1, 1, 1, 1, 2, 2, 3, 8]


@pytest.mark.parametrize("bad, exc", [(0, ValueError), (-2, ValueError), (2.0, TypeError),
                                      (True, TypeError), ("2", TypeError)])
def test_set_num_threads_refuses_what_is_not_a_count(bad, exc):
    before = fantrack.get_num_threads()
    with pytest.raises(exc, match=r"set_num_threads: n must be"):
        fantrack.set_num_threads(bad)
    assert fantrack.get_num_threads() == before


@pytest.mark.parametrize("bad", [0, -1])
def test_the_kernel_refuses_fewer_than_one_thread(bad):
    m, args = _many_points_step(0, 4)
    with pytest.raises(ValueError, match=rf"threads must be 1 or more, got {bad}"):
        _kernel_step(m, args, bad)
    with pytest.raises(ValueError, match="requested must be 1 or more"):
        _runtime.parallel_threads(bad)


def _track_in_child(queue):
    seq = synthetic.runner(length=6, seed=0)
    init = np.concatenate([seq.points[:3] + (0.0, dy) for dy in range(0, 14, 2)], axis=1)
    try:
        fantrack.set_num_threads(2)
        refused = None
    except RuntimeError as exc:
        refused = str(exc)
    queue.put((fantrack.get_num_threads(), refused,
               fantrack.track(seq.frames, init).points.shape))


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(),
                    reason="needs fork")
def test_a_forked_child_steps_in_one_thread_and_does_not_hang(restore_threads):
    # The parent has run parallel regions; GNU OpenMP's threads are not copied
    # into a forked child, which would wait for them in its first region.
    fantrack.set_num_threads(2)
    assert threads.step_threads(100) == 2          # (a step of 100 points would use 2)
    assert _runtime.parallel_threads(2) == 2
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_track_in_child, args=(queue,))
    child.start()
    child.join(120)
    if child.is_alive():
        child.kill()
    assert child.exitcode == 0
    count, refused, shape = queue.get(timeout=5)
    assert (count, shape) == (1, (6, 49, 2))
    assert "forked from one whose frame steps used threads" in refused


def _version(*args, env=None):
    import os
    import subprocess
    import sys
    full = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    full.update(env or {})
    return subprocess.run([sys.executable, "-m", "fantrack", *args, "--version"],
                          capture_output=True, text=True, env=full)


def test_threads_from_the_command_line_and_omp_num_threads():
    one = _version("--threads", "1")
    assert one.returncode == 0 and "frame step in up to 1 thread " in one.stdout
    three = _version("--threads", "3")
    assert "frame step in up to 3 threads" in three.stdout
    assert "up to 1 thread " in _version(env={"OMP_NUM_THREADS": "1"}).stdout
    assert "up to 3 threads" in _version(env={"OMP_NUM_THREADS": "3,1"}).stdout
    # Not a count: the cores, as without it.
    cores = threads._cores()
    assert f"up to {cores} thread" in _version(env={"OMP_NUM_THREADS": "many"}).stdout
    bad = _version("--threads", "0")
    assert bad.returncode == 2 and "'0' is not a thread count (1 or more)" in bad.stderr


def test_a_step_does_not_depend_on_the_steps_before_it_with_the_same_config():
    # The config keeps its scratch space between calls (grown to the largest
    # box): a step after a larger or smaller one gives what a fresh one gives.
    m, small = _many_points_step(5, 6)
    _, large = _many_points_step(6, 40)
    first = _kernel_step(m, small, 1)
    _kernel_step(m, large, 2)
    again = _kernel_step(m, small, 1)
    fresh = CompiledMatcher(fantrack.Params())
    for other in (again, _kernel_step(fresh, small, 1)):
        for name, a, b in zip(first._fields, first, other):
            np.testing.assert_array_equal(a, b, err_msg=name)


def test_steps_with_one_config_in_two_threads_at_once_give_their_own_results():
    import threading
    m, args = _many_points_step(7, 30)
    alone = _kernel_step(m, args, 1)
    results, errors = [], []

    def worker():
        try:
            for _ in range(30):
                results.append(_kernel_step(m, args, 1))
        except Exception as exc:            # (reported below, not lost in the thread)
            errors.append(exc)
    workers = [threading.Thread(target=worker) for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert not errors and len(results) == 60
    for got in results:
        for name, a, b in zip(alone._fields, alone, got):
            np.testing.assert_array_equal(a, b, err_msg=name)
