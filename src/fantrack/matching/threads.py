"""How many threads one tracker's frame step and wide searches may use.

The kernel's frame step (``fantrack._step.step_points``) splits its points into
chunks of consecutive points searched at once, each in an OpenMP thread of its
own with its own scratch space, outside the GIL. Every point's search reads only
its own inputs and writes only its own outputs, so the results are those of one
thread. A wide search (``fantrack._wide``) shares its maps' rows of tiles and
its guesses among the threads alike. OpenCV, which the peers run on, splits its work the same way
(``cv2.setNumThreads``).

Examples
--------
>>> import fantrack
>>> previous = fantrack.get_num_threads()
>>> fantrack.set_num_threads(1)        # e.g. one tracker per process, many processes
>>> fantrack.get_num_threads()
1
>>> fantrack.set_num_threads(previous)
"""
from __future__ import annotations

import os

__all__ = ["set_num_threads", "get_num_threads", "step_threads", "search_threads", "describe",
           "MIN_POINTS_PER_THREAD"]

#: Fewest points a thread is given: below this the hand-over costs more than
#: the thread saves.
MIN_POINTS_PER_THREAD = 16


def _cores():
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):       # not on Linux
        return max(1, os.cpu_count() or 1)


def _default_count():
    """The cores this process may use, or fewer where OMP_NUM_THREADS says so
    (its first number, as OpenMP reads it; ignored unless a count of 1 or more)."""
    value = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    try:
        asked = int(value)
    except ValueError:
        asked = 0
    return asked if asked >= 1 else _cores()


_count = _default_count()
#: Whether this process has asked the kernel for more than one thread (OpenMP
#: then holds threads that a forked child does not get).
_threads_used = False
_forked_after_threads = False


def set_num_threads(n):
    """Let a frame step and a wide search use up to ``n`` threads (1: only the calling one).

    The default is the number of cores this process may run on, or
    ``OMP_NUM_THREADS`` where that is set; ``fantrack --threads N`` sets the
    number for one command. Worker processes of :func:`fantrack.batch` use 1.
    So does a child forked from a process whose frame steps have used
    threads: GNU OpenMP's threads are not copied by ``fork()``, and a parallel
    region in the child would wait for them forever; start such children with
    multiprocessing's "spawn" or "forkserver" method to use more.

    Raises
    ------
    TypeError
        When ``n`` is not an int.
    ValueError
        When ``n`` is below 1.
    RuntimeError
        When ``n`` is above 1 in such a forked child.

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
    global _count
    if isinstance(n, bool) or not isinstance(n, int):
        raise TypeError(f"set_num_threads: n must be an int, got {n!r} "
                        f"({type(n).__name__})")
    if n < 1:
        raise ValueError(f"set_num_threads: n must be 1 or more, got {n}")
    if n > 1 and _forked_after_threads:
        raise RuntimeError(f"set_num_threads({n}): this process was forked from one whose frame "
                           "steps used threads, and OpenMP cannot start threads again after "
                           "fork(); start it with multiprocessing's 'spawn' or 'forkserver' "
                           "method to use more than 1")
    _count = n


def get_num_threads():
    """How many threads a frame step may use (see :func:`set_num_threads`).

    Examples
    --------
    >>> get_num_threads() >= 1
    True
    """
    return _count


def step_threads(n_points):
    """Threads for a step of ``n_points``: at most :func:`get_num_threads`,
    each given MIN_POINTS_PER_THREAD points or more.

    Examples
    --------
    >>> before = get_num_threads(); set_num_threads(4)
    >>> step_threads(7), step_threads(40), step_threads(200)
    (1, 2, 4)
    >>> set_num_threads(before)
    """
    global _threads_used
    n = max(1, min(_count, n_points // MIN_POINTS_PER_THREAD))
    _threads_used = _threads_used or n > 1
    return n


def search_threads():
    """Threads for one wide search (``fantrack._wide``): its coarse map's rows
    of tiles and its guesses are shared among up to :func:`get_num_threads`.

    Examples
    --------
    >>> search_threads() == get_num_threads()
    True
    """
    global _threads_used
    _threads_used = _threads_used or _count > 1
    return _count


def describe():
    """One line on how a frame step runs here, for ``fantrack --version``:
    the threads it may use and whether the kernel was built with OpenMP (it
    runs a parallel region of :func:`get_num_threads` chunks to see).

    Examples
    --------
    >>> describe().startswith("frame step in up to ")
    True
    """
    global _threads_used
    from fantrack import _runtime
    _threads_used = _threads_used or _count > 1
    ran = _runtime.parallel_threads(_count)
    if _count > 1 and ran == 1:
        return "frame step in up to 1 thread (the kernel was built without OpenMP)"
    return (f"frame step in up to {ran} thread{'s' if ran > 1 else ''} "
            f"(OpenMP; {MIN_POINTS_PER_THREAD} points or more each)")


def _one_thread_in_child():
    # GNU OpenMP's thread pool is not copied by fork(): a parallel region in
    # the child would wait for threads that do not exist.
    global _count, _forked_after_threads
    if _threads_used:
        _count = 1
        _forked_after_threads = True


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_one_thread_in_child)
