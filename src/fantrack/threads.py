"""How many threads one tracker's frame step may use.

A frame's step for many points is split into chunks of consecutive points that
the kernel searches at once, in this thread and in a small pool of worker
threads (the kernel releases the GIL, and every point's search is independent of
the others', so the results are the same as in one call). With few points the
hand-over costs more than it saves and the step stays in the calling thread.
OpenCV, which the peers run on, does the same with its own pool
(``cv2.setNumThreads``).

Examples
--------
>>> import fantrack
>>> previous = fantrack.get_num_threads()
>>> fantrack.set_num_threads(1)        # e.g. one tracker per process
>>> fantrack.get_num_threads()
1
>>> fantrack.set_num_threads(previous)
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["set_num_threads", "get_num_threads", "run_chunks", "PARALLEL_MIN_POINTS"]

#: Fewest points in one step before it is split over threads (below this, one
#: thread is faster: a hand-over costs some tens of microseconds).
PARALLEL_MIN_POINTS = 32


def _cores():
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):       # not on Linux
        return max(1, os.cpu_count() or 1)


_lock = threading.Lock()
_count = _cores()
_pool = None


def set_num_threads(n):
    """Let a frame step use up to ``n`` threads (1: only the calling one).

    The default is the number of cores this process may run on. Worker
    processes of :func:`fantrack.batch` use 1.

    Raises
    ------
    TypeError
        When ``n`` is not an int.
    ValueError
        When ``n`` is below 1.

    Examples
    --------
    >>> before = get_num_threads()
    >>> set_num_threads(0)
    Traceback (most recent call last):
    ...
    ValueError: set_num_threads: n must be 1 or more, got 0
    >>> set_num_threads(1); get_num_threads()
    1
    >>> set_num_threads(before)
    """
    global _count, _pool
    if isinstance(n, bool) or not isinstance(n, int):
        raise TypeError(f"set_num_threads: n must be an int, got {n!r} "
                        f"({type(n).__name__})")
    if n < 1:
        raise ValueError(f"set_num_threads: n must be 1 or more, got {n}")
    with _lock:
        _count = n
        old, _pool = _pool, None
    if old is not None:
        old.shutdown(wait=False)


def get_num_threads():
    """How many threads a frame step may use (see :func:`set_num_threads`).

    Examples
    --------
    >>> get_num_threads() >= 1
    True
    """
    return _count


def _workers():
    global _pool
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=_count - 1,
                                       thread_name_prefix="fantrack-step")
        return _pool


def _forget_pool():
    # A forked child has the pool object but not its threads.
    global _pool
    _pool = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def run_chunks(work, n_items, min_items=PARALLEL_MIN_POINTS):
    """Call ``work(lo, hi)`` over consecutive chunks that together cover
    ``range(n_items)``, at once in up to :func:`get_num_threads` threads.

    One call ``work(0, n_items)`` in this thread when there is one thread or
    fewer than ``min_items`` items. Every chunk is finished before this
    returns, also when one of them raises (the first error is raised).

    Examples
    --------
    >>> seen = []
    >>> run_chunks(lambda lo, hi: seen.append((lo, hi)), 10, min_items=100)
    >>> seen
    [(0, 10)]
    """
    count = min(_count, n_items // max(min_items // 2, 1)) if n_items >= min_items else 1
    if count <= 1:
        work(0, n_items)
        return
    bounds = [n_items * k // count for k in range(count + 1)]
    pool = _workers()
    futures = [pool.submit(work, lo, hi) for lo, hi in zip(bounds[1:-1], bounds[2:])]
    error = None
    try:
        work(bounds[0], bounds[1])
    except BaseException as exc:        # the others still finish before it is raised
        error = exc
    for f in futures:
        try:
            f.result()
        except BaseException as exc:
            error = error or exc
    if error is not None:
        raise error
