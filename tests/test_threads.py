"""A frame step split over threads: the same results, every chunk done, clear errors."""
import multiprocessing
import threading

import numpy as np
import pytest

import fantrack
from fantrack import synthetic, threads
from fantrack.matching import CompiledMatcher


@pytest.fixture
def two_threads():
    before = fantrack.get_num_threads()
    fantrack.set_num_threads(2)
    yield
    fantrack.set_num_threads(before)


def _many_points_step(n_points=120):
    """A step of ``n_points`` spread over a textured frame (moved 2 px right)."""
    rng = np.random.default_rng(3)
    import cv2
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (200, 260)), (0, 0), 1.5).astype(np.uint8)
    before, after = (np.ascontiguousarray(f) for f in (tex[:, 2:], tex[:, :-2]))  # 2 px right
    m = CompiledMatcher(fantrack.Params())
    pts = np.column_stack([rng.uniform(30, 220, n_points), rng.uniform(30, 170, n_points)])
    cuts = [m.placed_windows(before, p, contexts=False) for p in pts]
    windows = np.stack([c[0] for c in cuts])
    offsets = np.stack([c[1] for c in cuts])
    refs = np.stack([c[2] for c in cuts])
    hist = np.stack([pts - (4.0, 0.0), pts - (2.0, 0.0), pts], axis=1)
    searched = rng.random(n_points) > 0.1                # some lost: not searched
    depth = rng.integers(1, 4, n_points).astype(np.intp)
    return m, (windows, windows, offsets, refs, after, hist, depth, searched)


def test_a_step_split_over_threads_gives_what_one_thread_gives(two_threads):
    m, args = _many_points_step()
    seen = []
    original = threads.run_chunks

    def spy(work, n, *rest):
        def recorded(lo, hi):
            seen.append((lo, hi, threading.current_thread().name))
            work(lo, hi)
        original(recorded, n, *rest)
    threads.run_chunks = spy
    try:
        split = m.step(*args)
    finally:
        threads.run_chunks = original
    fantrack.set_num_threads(1)
    whole = m.step(*args)
    # It did split: two chunks covering every point, one in a worker thread.
    assert sorted((lo, hi) for lo, hi, _ in seen) == [(0, 60), (60, 120)]
    assert any(name.startswith("fantrack-step") for *_, name in seen)
    assert np.count_nonzero(whole.n_keep) > 50
    kept = whole.n_keep > 0
    for name, a, b in zip(whole._fields, whole, split):
        if name == "rows":              # only each point's first n_keep rows are written
            for x, y in zip(whole.nsets(), split.nsets()):
                assert (x is None and y is None) or np.array_equal(x, y)
        elif name == "fresh":           # written where a point matched
            np.testing.assert_array_equal(a[kept], b[kept], err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


def test_few_points_stay_in_the_calling_thread(two_threads):
    seen = []
    threads.run_chunks(lambda lo, hi: seen.append((lo, hi, threading.current_thread())),
                       threads.PARALLEL_MIN_POINTS - 1)
    assert seen == [(0, threads.PARALLEL_MIN_POINTS - 1, threading.current_thread())]


def test_every_chunk_finishes_before_an_error_is_raised(two_threads):
    done = []

    def work(lo, hi):
        if lo == 0:
            raise RuntimeError("chunk 0 failed")
        threading.Event().wait(0.05)
        done.append((lo, hi))
    with pytest.raises(RuntimeError, match="chunk 0 failed"):
        threads.run_chunks(work, 100)
    assert done == [(50, 100)]


@pytest.mark.parametrize("bad, exc", [(0, ValueError), (-2, ValueError), (2.0, TypeError),
                                      (True, TypeError), ("2", TypeError)])
def test_set_num_threads_refuses_what_is_not_a_count(bad, exc):
    before = fantrack.get_num_threads()
    with pytest.raises(exc, match=r"set_num_threads: n must be"):
        fantrack.set_num_threads(bad)
    assert fantrack.get_num_threads() == before


def _track_in_child(queue):
    seq = synthetic.runner(length=6, seed=0)
    pts = np.concatenate([seq.points[:3]] * 6, axis=1)        # 42 points: split
    queue.put(fantrack.track(seq.frames, pts).points.shape)


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(),
                    reason="needs fork")
def test_a_forked_child_gets_its_own_worker_threads(two_threads):
    # The parent's pool has live threads; a forked child has none of them.
    threads.run_chunks(lambda lo, hi: None, 100)
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_track_in_child, args=(queue,))
    child.start()
    child.join(60)
    assert child.exitcode == 0
    assert queue.get(timeout=5) == (6, 42, 2)
