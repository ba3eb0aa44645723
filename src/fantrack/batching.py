"""Many inputs at once: each tracked as `fantrack track` would, in its own
process, into ``DIR/<name>/``, with one table of how each went.

Nobody is asked in a batch: the points the tracker would have asked a person
about (lost, or doubtful) are queued in ``DIR/review.csv`` instead. An input
that fails fails alone; a re-run skips inputs whose outputs are complete.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import multiprocessing
import os
import time

from ._atomic import atomic_open

__all__ = ["batch", "batch_from_args", "start_points_for", "BATCH_COLUMNS", "REVIEW_COLUMNS"]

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


def _complete(run_dir, path):
    """The result.json of a complete run of input ``path`` in ``run_dir``, else None."""
    try:
        with open(os.path.join(run_dir, "result.json")) as fh:
            info = json.load(fh)
    except (OSError, ValueError):
        return None
    done = (info.get("complete") is True and info.get("input_path") == os.path.abspath(path)
            and all(os.path.isfile(os.path.join(run_dir, f)) for f in info.get("files", [])))
    return info if done else None


def _one_of_many(job):
    """:func:`_one` in a worker process or task that runs beside others: one
    thread each for OpenCV and the frame step (no oversubscription)."""
    from . import threads
    threads.set_num_threads(1)
    try:
        import cv2
        cv2.setNumThreads(1)
    except ImportError:
        pass
    return _one(job)


def _one(job):
    """Track one input: the batch.csv row and the review rows."""
    from . import cli
    args, path, init, run_dir = job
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
    ns = argparse.Namespace(**dict(vars(args), input=path, init=init, out=run_dir, quiet=True,
                                   on_lost=queue))
    start = time.perf_counter()
    try:
        cli._track(ns)
    except BaseException as exc:        # this input fails alone
        cause = exc.__cause__ if isinstance(exc, cli.InternalError) else exc
        row["error"] = (f"{type(cause).__name__}: {cause}" if isinstance(exc, cli.InternalError)
                        else str(exc) or type(exc).__name__)
        if isinstance(exc, KeyboardInterrupt):
            raise
        return row, review
    with open(os.path.join(run_dir, "result.json")) as fh:
        info = json.load(fh)
    row.update(status="ok", frames=info["frames"], points=len(info["points"]),
               seconds=f"{time.perf_counter() - start:.2f}")
    return row, review


def batch_from_args(args, progress=None):
    """``fantrack batch``: every input of ``args.inputs`` into ``args.out``, the
    command line's parsed options in ``args`` (:func:`batch` builds them).

    Returns the batch.csv rows (dicts of BATCH_COLUMNS), in input order.

    Examples
    --------
    >>> import tempfile
    >>> from fantrack.cli import _parser
    >>> d = tempfile.mkdtemp()
    >>> args = _parser().parse_args(["batch", "missing.mp4", "--out", d, "--quiet"])
    >>> [(r["status"], r["error"]) for r in batch_from_args(args)]
    [('failed', "input 'missing.mp4' does not exist")]
    """
    from .cli import Progress, UserError, _check_options_once
    from .export import prepare_out_dir
    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs {args.jobs}: give 1 or more")
    names = {}
    for path in args.inputs:
        names.setdefault(_name(path), []).append(path)
    clash = {n: p for n, p in names.items() if len(p) > 1}
    if clash:
        n, paths = next(iter(clash.items()))
        raise UserError(f"inputs {', '.join(paths)} would share the folder {n!r}: rename one")
    _check_options_once(args)          # a bad option stops the batch before it starts
    client = _dask_client(args.scheduler) if getattr(args, "scheduler", None) else None
    out = prepare_out_dir(args.out)
    jobs, rows, reviews = [], {}, {}
    for path in args.inputs:
        run_dir = os.path.join(out, _name(path))
        info = None if args.force else _complete(run_dir, path)
        if info is not None:
            rows[path] = {"input": path, "status": "skipped", "frames": info["frames"],
                          "points": len(info["points"]), "seconds": "", "error": ""}
            continue
        jobs.append((args, path, start_points_for(path, args.init), run_dir))
    bar = progress or Progress(len(args.inputs), enabled=not args.quiet)
    done = len(rows)
    bar(done)
    workers = min(args.jobs or os.cpu_count() or 1, max(len(jobs), 1))
    pool = None
    if client is not None:
        # The same work on a Dask cluster: each input one task, results in input order.
        futures = client.map(_one_of_many, jobs, pure=False)
        results = (f.result() for f in futures)
    elif workers == 1:
        results = map(_one, jobs)
    else:
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        results = pool.map(_one_of_many, jobs)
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
        ordered = [rows[p] for p in args.inputs if p in rows]
        _write_table(os.path.join(out, "batch.csv"), BATCH_COLUMNS, ordered)
        _write_table(os.path.join(out, "review.csv"), REVIEW_COLUMNS,
                     [r for p in args.inputs for r in reviews.get(p, [])])
    return ordered


def _dask_client(address):
    """A client of the Dask scheduler at ``address``, or UserError saying why not."""
    from .cli import UserError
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
    """Track every input into ``out/<name>/`` as :func:`batch_from_args` does.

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
    >>> from fantrack.pointfiles import write_points_json
    >>> d = tempfile.mkdtemp()
    >>> seq = synthetic.runner(length=6, seed=1, size=(128, 128), figure_height=60.0)
    >>> np.save(os.path.join(d, "run.npy"), seq.frames)
    >>> write_points_json(os.path.join(d, "run.json"), seq.points[:3], seq.names)
    >>> [r["status"] for r in batch([os.path.join(d, "run.npy")], os.path.join(d, "out"),
    ...                             jobs=1, pictures=False)]
    ['ok']
    """
    import dataclasses
    from .params import Params
    p = params or Params()
    values = {f.name: getattr(p, f.name) for f in dataclasses.fields(Params)}
    args = argparse.Namespace(inputs=[os.fspath(i) for i in inputs], out=os.fspath(out),
                              init=None if init is None else os.fspath(init), jobs=jobs,
                              force=force, fps=fps, capture_fps=capture_fps, max_frames=None,
                              scheduler=scheduler,
                              scale=scale, cutoff=cutoff, max_gap=max_gap,
                              no_pictures=not pictures, quiet=quiet, **values)
    return batch_from_args(args)
