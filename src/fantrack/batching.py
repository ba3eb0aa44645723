"""Many inputs at once: each tracked as `fantrack track` would, in its own
process, into ``DIR/<name>/``, with one table of how each went.

Nobody is asked in a batch: the points the tracker would have asked a person
about (lost, or doubtful) are queued in ``DIR/review.csv`` instead. An input
that fails fails alone; a re-run skips inputs whose outputs are complete.
"""
from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import json
import multiprocessing
import os
import time

from fantrack._atomic import atomic_open
from fantrack.io.export import prepare_out_dir
from fantrack.io.run_folder import made_from
from fantrack.progress import Progress
from fantrack.run import InternalError, RunOptions, UserError, track_input

__all__ = ["batch", "run_batch", "start_points_for", "BATCH_COLUMNS", "REVIEW_COLUMNS"]

BATCH_COLUMNS = ("input", "status", "frames", "points", "seconds", "error")
REVIEW_COLUMNS = ("input", "frame", "point", "reason")


def start_points_for(path, init=None):
    """The points file for input ``path``: ``init`` when given, else
    ``X.points.csv`` or ``X.json`` beside input ``X.ext``; None when none is there.

    Examples
    --------
    >>> start_points_for("clips/run1.mp4", "all.csv")
    'all.csv'
    """
    if init is not None:
        return os.fspath(init)
    stem = os.path.splitext(os.fspath(path).rstrip(os.sep))[0]
    for candidate in (stem + ".points.csv", stem + ".json"):
        if os.path.isfile(candidate):
            return candidate
    return None


def _name(path):
    return os.path.splitext(os.path.basename(os.fspath(path).rstrip(os.sep)))[0]


def _complete(run_dir, path, init, options):
    """The result.json of a complete run in ``run_dir`` of input ``path`` as
    it is now, with start points ``init`` as they are now and ``options``;
    else None (also when the run was made from anything else)."""
    try:
        with open(os.path.join(run_dir, "result.json")) as fh:
            info = json.load(fh)
        done = (isinstance(info, dict) and info.get("complete") is True
                and info.get("input_path") == os.path.abspath(path) and init is not None
                and all(os.path.isfile(os.path.join(run_dir, f)) for f in info.get("files", [])))
        return info if done and info.get("made_from") == made_from(path, init, options) else None
    except (OSError, ValueError, TypeError):
        return None


#: A worker process's state: Ctrl-C met (start no other input), its parent
#: gone (exit once the input in hand is saved), an input in hand.
_worker = {"stopping": False, "orphaned": False, "busy": False}
#: Seconds a worker whose parent died gives the input in hand to save itself.
ORPHAN_GRACE = 60.0


def _one_of_many(job):
    """:func:`_one` in a worker process or task that runs beside others: one
    thread each for OpenCV and the frame step (no oversubscription). After a
    Ctrl-C it starts no other input; orphaned, it exits once this one is saved."""
    from fantrack.matching import threads
    threads.set_num_threads(1)
    try:
        import cv2
        cv2.setNumThreads(1)
    except ImportError:
        pass
    if _worker["stopping"]:
        return ({"input": job[1], "status": "failed", "frames": "", "points": "",
                 "seconds": "", "error": "not started: the batch was interrupted"}, [])
    _worker["busy"] = True
    try:
        return _one(job)
    except KeyboardInterrupt:
        _worker["stopping"] = True
        raise
    finally:
        _worker["busy"] = False
        if _worker["orphaned"]:
            os._exit(1)


def _watch_parent(parent):
    """In a worker process: when the batch's process ``parent`` is gone
    (killed), stop as Ctrl-C would (the input in hand keeps its frames) and exit."""
    import _thread
    import threading

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        _worker["orphaned"] = True
        if not _worker["busy"]:
            os._exit(1)
        _thread.interrupt_main()
        time.sleep(ORPHAN_GRACE)
        os._exit(1)
    threading.Thread(target=watch, name="fantrack-parent-watch", daemon=True).start()


def _one(job):
    """Track one input: the batch.csv row and the review rows."""
    options, path, init, run_dir = job
    row = {"input": path, "status": "failed", "frames": "", "points": "", "seconds": "",
           "error": ""}
    if not os.path.exists(path) and not any(c in path for c in "*?["):
        row["error"] = f"input {path!r} does not exist"
        return row, []
    if init is None:
        row["error"] = (f"no start points: give --init, or put {_name(path)}.points.csv or "
                        f"{_name(path)}.json beside it")
        return row, []
    review = []

    def queue(event):
        review.append({"input": path, "frame": event.frame_index, "point": event.point_name,
                       "reason": event.reason})
        return None                      # nobody answers: the policy goes on
    start = time.perf_counter()
    try:
        track_input(path, init, run_dir, dataclasses.replace(options, quiet=True), on_lost=queue)
    except BaseException as exc:        # this input fails alone
        cause = exc.__cause__ if isinstance(exc, InternalError) else exc
        row["error"] = (f"{type(cause).__name__}: {cause}" if isinstance(exc, InternalError)
                        else str(exc) or type(exc).__name__)
        if isinstance(exc, KeyboardInterrupt):
            raise
        return row, review
    with open(os.path.join(run_dir, "result.json")) as fh:
        info = json.load(fh)
    row.update(status="ok", frames=info["frames"], points=len(info["points"]),
               seconds=f"{time.perf_counter() - start:.2f}")
    return row, review


def run_batch(inputs, out, options, *, init=None, jobs=None, force=False, scheduler=None,
              progress=None):
    """Every input of ``inputs`` into ``out/<name>/``, tracked with ``options``
    (a :class:`~fantrack.run.RunOptions`); what ``fantrack batch`` and
    :func:`batch` do.

    Returns the batch.csv rows (dicts of BATCH_COLUMNS), in input order.

    Examples
    --------
    >>> import tempfile
    >>> from fantrack.run import RunOptions
    >>> rows = run_batch(["missing.mp4"], tempfile.mkdtemp(), RunOptions.of(quiet=True))
    >>> [(r["status"], r["error"]) for r in rows]
    [('failed', "input 'missing.mp4' does not exist")]
    """
    inputs = [os.fspath(i) for i in inputs]
    init = None if init is None else os.fspath(init)
    if jobs is not None and jobs < 1:
        raise UserError(f"--jobs {jobs}: give 1 or more")
    names = {}
    for path in inputs:
        names.setdefault(_name(path), []).append(path)
    clash = {n: p for n, p in names.items() if len(p) > 1}
    if clash:
        n, paths = next(iter(clash.items()))
        raise UserError(f"inputs {', '.join(paths)} would share the folder {n!r}: rename one")
    options.check()                    # a bad option stops the batch before it starts
    client = _dask_client(scheduler) if scheduler else None
    out = prepare_out_dir(out)
    work, rows, reviews = [], {}, {}
    for path in inputs:
        run_dir = os.path.join(out, _name(path))
        points = start_points_for(path, init)
        info = None if force else _complete(run_dir, path, points, options)
        if info is not None:
            rows[path] = {"input": path, "status": "skipped", "frames": info["frames"],
                          "points": len(info["points"]), "seconds": "", "error": ""}
            continue
        work.append((options, path, points, run_dir))
    bar = progress or Progress(len(inputs), enabled=not options.quiet)
    done = len(rows)
    bar(done)
    workers = min(jobs or os.cpu_count() or 1, max(len(work), 1))
    pool = None
    if client is not None:
        # The same work on a Dask cluster: each input one task, results in input order.
        futures = client.map(_one_of_many, work, pure=False)
        results = (f.result() for f in futures)
    elif workers == 1:
        results = map(_one, work)
    else:
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_watch_parent, initargs=(os.getpid(),))
        results = pool.map(_one_of_many, work)
    try:
        for row, review in results:
            rows[row["input"]] = row
            reviews[row["input"]] = review
            done += 1
            bar(done)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        if client is not None:
            client.close()
        if progress is None:
            bar.close()
        ordered = [rows[p] for p in inputs if p in rows]
        _update_tables(out, ordered, reviews)
    return ordered


def _update_tables(out, rows, reviews):
    """batch.csv and review.csv of ``out`` with this run's ``rows`` (in input
    order) and review queues (input -> rows, for the inputs tracked now): every
    input the folder ever held keeps its row and its queue, those of this run
    replaced."""
    table = {r["input"]: r for r in _read_table(os.path.join(out, "batch.csv"), BATCH_COLUMNS)}
    for row in rows:
        if row["status"] == "skipped" and row["input"] in table:
            row = dict(table[row["input"]], status="skipped")   # keep how long it took then
        table[row["input"]] = row
    queue = [r for r in _read_table(os.path.join(out, "review.csv"), REVIEW_COLUMNS)
             if r["input"] not in reviews]
    queue += [r for path, queued in reviews.items() for r in queued]
    _write_table(os.path.join(out, "batch.csv"), BATCH_COLUMNS, list(table.values()))
    _write_table(os.path.join(out, "review.csv"), REVIEW_COLUMNS, queue)


def _read_table(path, columns):
    """The rows of a batch table written before (none when it is not there or
    not one of ours)."""
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != columns:
                return []
            return [dict(r) for r in reader]
    except (OSError, csv.Error, UnicodeDecodeError):
        return []


def _dask_client(address):
    """A client of the Dask scheduler at ``address``, or UserError saying why not."""
    try:
        from distributed import Client
    except ImportError:
        raise UserError(f"--scheduler {address}: needs Dask's distributed scheduler: "
                        f"pip install \"fantrack[dask]\"") from None
    try:
        return Client(address, timeout=5)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {address}: cannot reach it ({exc})") from None


def _write_table(path, columns, rows):
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def batch(inputs, out, *, init=None, jobs=None, force=False, params=None, fps=None,
          capture_fps=None, scale=None, cutoff=None, max_gap=0, pictures=True, quiet=True,
          scheduler=None):
    """Track every input into ``out/<name>/`` as ``fantrack batch`` does.

    Parameters
    ----------
    inputs : sequence of path
    out : path
    init : path, optional
        One points file for all inputs; else each input's ``X.points.csv``
        or ``X.json`` beside it.
    jobs : int, optional
        Processes at once (default one per core).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``) to send
        the same work to instead (``fantrack[dask]``).
    params : Params, optional
    fps, capture_fps, scale, cutoff, max_gap, pictures
        As the command line's options.

    Returns
    -------
    list of dict
        One row per input: BATCH_COLUMNS (status 'ok', 'failed' or 'skipped').

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from fantrack import synthetic
    >>> from fantrack.io.pointfiles import write_points_json
    >>> d = tempfile.mkdtemp()
    >>> seq = synthetic.runner(length=6, seed=1, size=(128, 128), figure_height=60.0)
    >>> np.save(os.path.join(d, "run.npy"), seq.frames)
    >>> write_points_json(os.path.join(d, "run.json"), seq.points[:3], seq.names)
    >>> [r["status"] for r in batch([os.path.join(d, "run.npy")], os.path.join(d, "out"),
    ...                             jobs=1, pictures=False)]
    ['ok']
    """
    return run_batch(inputs, out, RunOptions.of(params, fps=fps, capture_fps=capture_fps,
                                                scale=scale, cutoff=cutoff, max_gap=max_gap,
                                                pictures=pictures, quiet=quiet),
                     init=init, jobs=jobs, force=force, scheduler=scheduler)
