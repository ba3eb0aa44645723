"""Starting a review from a bare input: the points a person placed, checked,
and the frame store read as a source to track, counted as the job's progress."""
from __future__ import annotations

import math

import numpy as np

from fantrack._validation import InputError, InputTypeError
from fantrack.params import Params
from fantrack.review.jobs import Cancelled
from fantrack.run import track_into

__all__ = ["placed_points", "placed_keyframes", "coordinate", "inside"]


class StoreSource:
    """A review's frame store as :func:`fantrack.run.track_into` reads a
    source: grey frames to track, colour ones for the pictures, both counted
    as the job's progress; cancelling the job stops the tracking."""

    damage = None

    def __init__(self, store, job, n, total=None, phases=()):
        self.store, self.job, self.n = store, job, n
        self.total = n if total is None else total       # (keyframes: both runs)
        self.description = store.description
        self.expected_frames = n
        #: (frames done, what the job does once past them): the later passes'
        #: names, as the job tells the page.
        self.phases = tuple(phases)

    def progress(self, done):
        for past, kind in self.phases:
            if done > past:
                self.job.kind = kind
        self.job.progress(done, self.total)
        if self.job.cancel.is_set():
            raise Cancelled()

    def grey_frames(self):
        frames = self.store.frames(0, self.n)
        try:
            yield from frames
            self.job.kind, self.job.done = "writing files", 0
        finally:
            frames.close()

    def __iter__(self):
        self.job.kind, self.job.total, self.job.done = "writing files", self.n, 0
        for t, frame in enumerate(self.store.frames(0, self.n, grey=False)):
            self.job.progress(t + 1, self.n)
            yield frame


def placed_points(points):
    """(names, (J, 2) positions as (x, y)) of the points placed on the page, checked.

    Examples
    --------
    >>> names, xy = placed_points({"knee": [10, 20.5], " ankle ": [12, 40]})
    >>> names, xy.tolist()
    (['knee', 'ankle'], [[10.0, 20.5], [12.0, 40.0]])
    """
    if not isinstance(points, dict) or not points:
        raise InputError("points must be a non-empty object {name: [x, y]}")
    names, xy = [], []
    for name, p in points.items():
        if not isinstance(name, str) or not name.strip() or "," in name:
            raise InputError(f"point name {name!r}: a non-empty name without commas")
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise InputError(f"point {name!r}: [x, y], got {p!r}")
        names.append(name.strip())
        xy.append((coordinate(p[0], f"{name}'s x"), coordinate(p[1], f"{name}'s y")))
    if len(set(names)) != len(names):
        raise InputError(f"point names must differ: {', '.join(names)}")
    return names, np.array(xy)


def placed_keyframes(keyframes, names, n_frames, shape):
    """The later placements made on the page, checked: ``{frame: {name: [x, y]}}``
    (frames as JSON keys) to ``{frame: (J, 2)}`` in ``names``' order, NaN rows
    for the points not placed in a frame.

    Examples
    --------
    >>> kf = placed_keyframes({"9": {"knee": [3, 4]}}, ["head", "knee"], 10, (20, 30))
    >>> list(kf), kf[9].tolist()
    ([9], [[nan, nan], [3.0, 4.0]])
    >>> placed_keyframes({"0": {"knee": [3, 4]}}, ["head", "knee"], 10, (20, 30))
    Traceback (most recent call last):
    ...
    fantrack.InputError: keyframes: frame 0 is the start's; later placements go on frames 1 to 9
    """
    if keyframes is None:
        return {}
    if not isinstance(keyframes, dict):
        raise InputError("keyframes must be an object {frame: {name: [x, y]}}")
    out = {}
    for key, points in keyframes.items():
        try:
            frame = int(key)
        except (TypeError, ValueError):
            raise InputError(f"keyframes: frame {key!r} is not a frame number") from None
        if not 1 <= frame < n_frames:
            raise InputError(f"keyframes: frame {frame} is the start's; later placements go on "
                             f"frames 1 to {n_frames - 1}" if frame == 0 else
                             f"keyframes: frame {frame}: frames are 0 to {n_frames - 1}")
        if not isinstance(points, dict) or not points:
            raise InputError(f"keyframes: frame {frame} must be an object {{name: [x, y]}}")
        rows = np.full((len(names), 2), np.nan)
        for name, p in points.items():
            if name not in names:
                raise InputError(f"keyframes: frame {frame} places {name!r}, which is not placed "
                                 f"on frame 0 (points: {', '.join(names)})")
            if not isinstance(p, (list, tuple)) or len(p) != 2:
                raise InputError(f"keyframes: {name!r} in frame {frame}: [x, y], got {p!r}")
            rows[names.index(name)] = inside(p[0], p[1], shape)
        out[frame] = rows
    return dict(sorted(out.items()))


def coordinate(value, name):
    """``value`` as a float, checked: a finite number (of pixels).

    Examples
    --------
    >>> coordinate(3, "x")
    3.0
    >>> coordinate(float("nan"), "x")
    Traceback (most recent call last):
    ...
    fantrack.InputError: x=nan: a finite number of pixels
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputTypeError(f"{name} must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name}={value}: a finite number of pixels")
    return value


def inside(x, y, shape):
    """``(x, y)`` checked as a position (px) inside a frame of ``shape`` (H, W).

    Examples
    --------
    >>> inside(29, 5.5, (20, 30))
    (29.0, 5.5)
    >>> inside(30, 5.5, (20, 30))
    Traceback (most recent call last):
    ...
    fantrack.InputError: (30.0, 5.5) is outside the frame: x from -0.5 to 29.5, y from -0.5 to 19.5
    """
    x, y = coordinate(x, "x"), coordinate(y, "y")
    h, w = shape
    if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
        raise InputError(f"({x}, {y}) is outside the frame: x from -0.5 to {w - 0.5}, "
                         f"y from -0.5 to {h - 0.5}")
    return x, y


def track_placed(store, job, run_dir, names, start_points, options, input_path,
                 keyframes=None):
    """Track ``start_points`` ((J, 2) as (x, y) in frame 0, named ``names``)
    through ``store`` into ``run_dir`` with ``options`` (a
    :class:`~fantrack.run.RunOptions`), as ``job``'s work, with the later
    placements ``keyframes`` (:func:`placed_keyframes`) tracked both ways; the
    Result, or None when the job was cancelled (then nothing is written)."""
    backward = max(keyframes) + 1 if keyframes else 0
    phases = [(store.n_frames, "tracking backwards")] if backward else []
    if options.round_trip:
        phases.append((store.n_frames + backward, "checking round trips"))
    total = store.n_frames + backward + (store.n_frames if options.round_trip else 0)
    job.total = total
    source = StoreSource(store, job, store.n_frames, total, phases)
    try:
        result, _ = track_into(run_dir, source, start_points, names=names,
                               params=Params(**options.params), options=options,
                               fps=store.fps, video_fps=store.fps,
                               extra={"input_path": input_path},
                               progress=source.progress, keep_partial=False,
                               keyframes=keyframes or None, by_index=store)
    except Cancelled:
        return None
    return result
