"""Track one input into a run folder: what ``fantrack track``, ``fantrack batch``
and ``fantrack review`` all do with an input and its start points.

A run folder holds every output file of one run and its ``result.json``; a
run stopped midway (Ctrl-C, a lost point, a damaged frame) still writes the
frames it tracked, marked ``"complete": false``.
"""
from __future__ import annotations

import dataclasses
import math
import os
import shutil
import sys
import time
import warnings

import numpy as np

from fantrack._validation import InputError, InputTypeError
from fantrack.io.calibration import Calibration
from fantrack.io.export import (STORE_PREFIX, check_output_options, not_written,
                                prepare_out_dir, write_outputs)
from fantrack.io.frame_source import SUSPECT_CONFIDENCE
from fantrack.io.framestore import open_store
from fantrack.io.pointfiles import read_groups, read_keyframes, read_links, read_points
from fantrack.io.run_folder import frames_record, locked, made_from
from fantrack.io.sources import open_frames
from fantrack.params import Params
from fantrack.progress import Progress
from fantrack.review.flags import flag_summary
from fantrack.tracking.asking import TrackingLost
from fantrack.tracking.keyframes import track_keyframes
from fantrack.tracking.round_trip import ROUND_TRIP_FRAMES, check_span, checked_run
from fantrack.tracking.sequence import track

__all__ = ["RunOptions", "UserError", "InternalError", "track_input", "track_into",
           "check_outputs"]


class UserError(Exception):
    """Bad input from the command line: reported in one line, exit code 2.

    Examples
    --------
    >>> from fantrack.cli import main
    >>> main(["track", "no-such-video.mp4", "--init", "points.csv"])
    2
    """


class InternalError(Exception):
    """An error from inside fantrack while tracking (a bug, not bad input):
    reported with its traceback, exit code 1. Its message says what work was
    kept; its cause is the error itself.

    Examples
    --------
    >>> try:
    ...     raise InternalError("kept the 8 frames tracked") from ZeroDivisionError("a bug")
    ... except InternalError as exc:
    ...     type(exc.__cause__).__name__
    'ZeroDivisionError'
    """


#: Errors of a run that are the input's fault, reported in one line.
INPUT_ERRORS = (InputError, InputTypeError, OSError, TrackingLost)


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How to track an input and what to write: the options ``track`` and
    ``batch`` share.

    Parameters
    ----------
    params : dict
        Values of :class:`~fantrack.Params` fields; empty ``groups`` and
        ``links`` are taken from the start-points file's columns.
    fps : float, optional
        Frame rate in Hz for kinematics (default: the video's own).
    capture_fps : float, optional
        The rate the footage was recorded at (high-speed cameras whose files
        store the playback rate): kinematics use it, the overlay plays at
        the file's rate.
    max_frames : int, optional
        Track only the first frames.
    scale, cutoff, max_gap
        Metres per pixel, the low-pass cut-off (Hz or 'auto') and the longest
        gap (frames) kinematics fill.
    calibration : Calibration, optional
        A scale bar, origin and x axis for kinematics in mm in the lab's axes
        (:class:`fantrack.io.calibration.Calibration`; not with ``scale``).
    pictures : bool
        Write overlay.mp4, trajectories.png and kinematics.png.
    round_trip : int
        Check each point by tracking it back over this many frames from every
        this many-th frame (:mod:`fantrack.tracking.round_trip`); 0: no check.
    quiet : bool
        No progress bar or summary.

    Examples
    --------
    >>> options = RunOptions.of(Params(threshold=0.6), fps=100.0)
    >>> options.params["threshold"], options.fps
    (0.6, 100.0)
    >>> options.check()
    """

    params: dict = dataclasses.field(default_factory=dict)
    fps: float | None = None
    capture_fps: float | None = None
    max_frames: int | None = None
    scale: float | None = None
    cutoff: float | str | None = None
    max_gap: int = 0
    pictures: bool = True
    round_trip: int = ROUND_TRIP_FRAMES
    quiet: bool = False
    calibration: Calibration | None = None

    @classmethod
    def of(cls, params=None, **options):
        """Options from a :class:`~fantrack.Params` (default ones) and keywords."""
        p = params or Params()
        return cls(params={f.name: getattr(p, f.name) for f in dataclasses.fields(Params)},
                   **options)

    @classmethod
    def from_args(cls, args):
        """Options from the command line's parsed arguments."""
        return cls(params={f.name: getattr(args, f.name) for f in dataclasses.fields(Params)},
                   fps=args.fps, capture_fps=args.capture_fps, max_frames=args.max_frames,
                   scale=args.scale, cutoff=args.cutoff, max_gap=args.max_gap,
                   pictures=not args.no_pictures, round_trip=args.round_trip,
                   quiet=args.quiet,
                   calibration=calibration_of(args))

    def check(self):
        """Raise UserError naming the option unless every option can be used,
        before any input is opened (each video's own rate is checked later)."""
        Params(**self.params)
        self.check_round_trip()
        self.check_rates()
        rate = self.capture_fps if self.capture_fps is not None else self.fps
        check_outputs(rate, self.scale, self.cutoff, self.max_gap,
                      rate_from="--capture-fps" if self.capture_fps else "--fps",
                      rate_later=rate is None)

    def check_round_trip(self):
        """--round-trip: 0 (no check) or a whole number of frames."""
        if self.round_trip != 0:
            _check_option("--round-trip", self.round_trip, check_span, span=self.round_trip,
                          name="the round trip (0: none)")

    def check_rates(self):
        """--fps and --capture-fps, where given."""
        for flag, value in (("--fps", self.fps), ("--capture-fps", self.capture_fps)):
            if value is not None:
                _check_option(flag, value, check_output_options, fps=value)


def calibration_of(args):
    """The :class:`~fantrack.io.calibration.Calibration` the options give, or
    None; UserError naming the option that cannot be used."""
    bar, origin, axis = args.scale_bar, args.origin, args.x_axis
    if bar is None and origin is None and axis is None:
        return None
    if bar is not None and args.scale is not None:
        raise UserError("--scale-bar and --scale: give one scale, not both")
    try:
        return Calibration.of(scale_bar=None if bar is None else (bar[:2], bar[2:4], bar[4]),
                              origin=origin, x_axis=None if axis is None else (axis[:2], axis[2:]))
    except ValueError as exc:
        raise UserError(f"--scale-bar/--origin/--x-axis: {exc}") from None


def _check_option(flag, value, check, **kwargs):
    """``check(**kwargs)``, its ValueError reported against the flag."""
    try:
        check(**kwargs)
    except ValueError as exc:
        raise UserError(f"{flag} {value!r}: {exc}") from None


def check_outputs(fps, scale, cutoff, max_gap, rate_from, rate_later=False):
    """--scale, --cutoff and --max-gap against the frame rate ``fps`` (taken
    from ``rate_from``), before any frame is tracked; with ``rate_later``
    (each video's own rate, not known yet) scale and cut-off only as numbers.
    Raises UserError naming the option.

    Examples
    --------
    >>> check_outputs(100.0, None, 50.0, 0, rate_from="--fps")
    Traceback (most recent call last):
    ...
    fantrack.run.UserError: --cutoff 50.0: cutoff=50 Hz is too high for 100 frames/s: it must be below the Nyquist frequency, 50 Hz (frame rate from --fps: 100)
    """
    _check_option("--max-gap", max_gap, check_output_options, max_gap=max_gap)
    for flag, name, value in (("--scale", "scale", scale), ("--cutoff", "cutoff", cutoff)):
        if rate_later and fps is None:
            if isinstance(value, float) and not (math.isfinite(value) and value > 0):
                raise UserError(f"{flag} {value!r}: must be a finite positive number")
            continue
        if value is not None:
            try:
                check_output_options(fps=fps, **{name: value})
            except ValueError as exc:
                where = f" (frame rate from {rate_from}: {fps:g})" if fps is not None else ""
                raise UserError(f"{flag} {value!r}: {exc}{where}") from None


def track_input(input, init, out, options, *, on_lost=None):
    """Track the points of start-points file ``init`` through ``input`` (a
    video, image folder or glob, or .npy) into the run folder ``out``.

    Returns the :class:`~fantrack.Result` and the paths written. Raises UserError for bad input (a partial run
    kept, its sentence in the message) and InternalError for a fault of
    fantrack's own (its cause chained); a KeyboardInterrupt keeps the frames
    done and goes on.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic
    >>> from fantrack.io.pointfiles import write_points_json
    >>> d = tempfile.mkdtemp()
    >>> seq = synthetic.runner(length=6, seed=1, size=(128, 128), figure_height=60.0)
    >>> np.save(os.path.join(d, "run.npy"), seq.frames)
    >>> write_points_json(os.path.join(d, "run.json"), seq.points[:3], seq.names)
    >>> result, written = track_input(os.path.join(d, "run.npy"), os.path.join(d, "run.json"),
    ...                               os.path.join(d, "out"), RunOptions.of(pictures=False, quiet=True))
    >>> result.n_frames, "result.json" in [os.path.basename(p) for p in written]
    (6, True)
    """
    source = open_frames(input, max_frames=options.max_frames)
    start_points, names = read_points(init)
    keyframes = read_keyframes(init)
    values = dict(options.params)
    if not values.get("groups"):
        values["groups"] = read_groups(init)     # a `group` column of the file
    if not values.get("links"):
        values["links"] = read_links(init)       # a `link` column of the file
    params = Params(**values)
    options.check_round_trip()
    options.check_rates()
    video_fps = options.fps if options.fps is not None else source.fps
    fps = options.capture_fps if options.capture_fps is not None else video_fps   # kinematics
    check_outputs(fps, options.scale, options.cutoff, options.max_gap,
                  rate_from="--capture-fps" if options.capture_fps is not None else
                  "--fps" if options.fps is not None else "the video")
    extra = {"input_path": os.path.abspath(input), "init_file": os.path.abspath(init),
             "video_fps": video_fps, "capture_fps": options.capture_fps,
             "made_from": made_from(input, init, options)}
    camera = getattr(source, "camera", None)
    if camera is not None:
        extra["camera"] = camera
        _say_overridden(camera, options)
    times = getattr(source, "frame_times", None)
    if times is not None and options.fps is None and options.capture_fps is None:
        # the camera's own time of each frame: kinematics over the true intervals
        extra["frame_times_s"] = np.round(times, 12).tolist()
    by_index = None
    if keyframes or options.round_trip:
        # The backward runs read the input again by index.
        by_index = open_store(input)
        if options.max_frames is not None:
            by_index = by_index.head(options.max_frames)
    try:
        return track_into(out, source, start_points, names=names, params=params,
                          options=options, fps=fps, video_fps=video_fps, extra=extra,
                          on_lost=on_lost, keyframes=keyframes, by_index=by_index)
    finally:
        if by_index is not None:
            by_index.close()


def _say_overridden(camera, options):
    """A warning where --fps or --capture-fps overrides a camera's record rate."""
    rate = camera.get("record_rate_hz")
    for flag, value in (("--capture-fps", options.capture_fps), ("--fps", options.fps)):
        if rate is not None and value is not None and value != rate:
            warnings.warn(f"{flag} {value:g} overrides the record rate of the camera's header, "
                          f"{rate:g} frames/s", stacklevel=3)
            return


def track_into(out, source, start_points, *, names, params, options, fps, video_fps, extra,
               on_lost=None, progress=None, keep_partial=True, keyframes=None, by_index=None):
    """Track ``start_points`` ((J, 2) or (K, J, 2), (x, y)) through ``source``
    and write every output into the run folder ``out``; returns the
    :class:`~fantrack.Result` and the paths written.

    ``source`` is a :class:`~fantrack.io.frame_source.FrameSource` or any object
    like it: ``grey_frames()`` for tracking, iteration for the pictures,
    ``description``, and optionally ``expected_frames`` and ``damage``. The
    frames tracked stream to a hidden folder in ``out`` as they settle, so
    that memory stays flat. ``progress`` (called with the frames done)
    defaults to a bar on the terminal; with ``keep_partial`` a run stopped
    midway writes the frames it tracked, marked incomplete, else the
    exception goes on unchanged. ``keyframes`` (frame -> (J, 2), NaN rows
    for points not placed there) are tracked both ways
    (:func:`~fantrack.tracking.keyframes.track_keyframes`), the backward run
    reading ``by_index`` (the same frames as a FrameStore).

    Examples
    --------
    >>> import tempfile
    >>> from fantrack import Params, synthetic
    >>> from fantrack.io.sources import open_frames
    >>> d = tempfile.mkdtemp()
    >>> seq = synthetic.runner(length=5, seed=1, size=(128, 128), figure_height=60.0)
    >>> np.save(f"{d}/run.npy", seq.frames)
    >>> options = RunOptions.of(pictures=False, quiet=True)
    >>> result, _ = track_into(f"{d}/out", open_frames(f"{d}/run.npy"), seq.points[0],
    ...                        names=seq.names, params=Params(), options=options, fps=100.0,
    ...                        video_fps=100.0, extra={})
    >>> result.points.shape
    (5, 7, 2)
    """
    with locked(prepare_out_dir(out, clean=False)):
        prepare_out_dir(out)
        return _track_unlocked(out, source, start_points, names=names, params=params,
                               options=options, fps=fps, video_fps=video_fps, extra=extra,
                               on_lost=on_lost, progress=progress, keep_partial=keep_partial,
                               keyframes=keyframes, by_index=by_index)


def _track_unlocked(out, source, start_points, *, names, params, options, fps, video_fps, extra,
                    on_lost, progress, keep_partial, keyframes, by_index):
    """:func:`track_into` once the folder is locked and cleaned."""
    expected = getattr(source, "expected_frames", None)
    if keyframes and expected is not None:
        expected += max(keyframes) + 1                    # and the backward run
    bar = progress or Progress(expected, enabled=not options.quiet)
    start = time.perf_counter()
    store = os.path.join(os.path.abspath(out), f"{STORE_PREFIX}{os.getpid()}")
    first = []
    try:
        frames = _first_kept(source.grey_frames(), first)
        if keyframes:
            result = track_keyframes(frames, start_points, keyframes, params=params, names=names,
                                     on_lost=on_lost, progress=bar, backward_frames=by_index)
        else:
            result = track(frames, start_points, params=params, names=names, progress=bar,
                           store=store, on_lost=on_lost)
    except BaseException as exc:
        if progress is None:
            bar.close()
        kept = (_keep_partial(out, exc, source, fps, time.perf_counter() - start, extra, options)
                if keep_partial else None)
        shutil.rmtree(store, ignore_errors=True)
        if isinstance(exc, INPUT_ERRORS):          # the input's fault: still one line
            raise UserError(f"{exc}; {kept}" if kept else str(exc)) from None
        if isinstance(exc, Exception) and keep_partial:
            raise InternalError(kept) from exc
        if kept:
            print(f"fantrack: {kept}", file=sys.stderr)
        raise
    elapsed = time.perf_counter() - start
    if progress is None:
        bar.close()
    shutil.rmtree(store, ignore_errors=True)        # the result holds its own arrays
    if options.round_trip and by_index is not None:
        result = _round_trips(result, by_index, options, progress, expected)
    damage = getattr(source, "damage", None)
    if damage is not None:
        extra = dict(extra, **damage.as_dict())
        _doubt_suspect_frames(result, damage.suspect)
    if first:
        extra = dict(extra, **frames_record(first[0], result.n_frames))
    drawing = Progress(result.n_frames, enabled=not options.quiet and options.pictures,
                       label="writing overlay.mp4")
    writing = time.perf_counter()
    written = write_outputs(out, result, source, source=source.description, fps=fps,
                            scale=options.scale, cutoff=options.cutoff, elapsed=elapsed,
                            pictures=options.pictures, extra=extra, video_fps=video_fps,
                            max_gap=options.max_gap, progress=drawing,
                            calibration=options.calibration)
    drawing.close()
    if not options.quiet:
        _say_done(out, result, names, elapsed, written, time.perf_counter() - writing)
    return result, written


def _round_trips(result, by_index, options, progress, tracked):
    """``result`` checked by round trips on the frames ``by_index``, with a bar
    of its own, or told to ``progress`` after the ``tracked`` frames."""
    checking = progress or Progress(result.n_frames, enabled=not options.quiet,
                                    label="checking round trips")
    done = (tracked or 0) if progress is not None else 0
    frames = by_index.head(result.n_frames) if by_index.n_frames > result.n_frames \
        else by_index                   # (a video whose decoding stopped early)
    result = checked_run(result, frames, options.round_trip, lambda n: checking(done + n))
    if progress is None:
        checking.close()
    return result


def _say_done(out, result, names, elapsed, written, writing):
    """The closing lines of a run: what was tracked, flagged and written."""
    counts = ", ".join(f"{k} {v}" for k, v in result.counts().items() if v)
    print(f"tracked {len(names)} points through {result.n_frames} frames in {elapsed:.1f} s "
          f"({counts})")
    print(flag_summary(result.status, result.confidence, result.points, out, result.disagreement,
                       result.reference_phi, result.round_trip))
    print(f"wrote {', '.join(os.path.basename(p) for p in written)} to {out} in {writing:.1f} s")
    for name, why in not_written(out).items():
        print(f"not written: {name}: {why}")


def _first_kept(frames, first):
    """``frames`` as they are, the first one that is there kept in ``first``."""
    for frame in frames:
        if frame is not None and not first:
            first.append(frame.copy())
        yield frame


def _doubt_suspect_frames(result, suspect):
    """Points in frames decoded from damaged ones keep at most
    SUSPECT_CONFIDENCE, so that review flags them."""
    frames = [t for t in suspect if t < result.n_frames]
    if frames:
        result.confidence[frames] = np.fmin(result.confidence[frames], SUSPECT_CONFIDENCE)


def _keep_partial(out, exc, source, fps, elapsed, extra, options):
    """A run stopped midway (Ctrl-C, TrackingLost, a damaged frame): write the
    frames it tracked (no pictures), marked ``"complete": false``; returns the
    sentence that says so (None when there was nothing to keep)."""
    partial = getattr(exc, "partial_result", None)
    if partial is None:
        return None
    reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
    damage = getattr(source, "damage", None)
    if damage is not None:
        extra = dict(extra, **damage.as_dict())
    written = write_outputs(out, partial, None, source=source.description, fps=fps,
                            scale=options.scale, cutoff=options.cutoff, elapsed=elapsed,
                            pictures=False, max_gap=options.max_gap,
                            calibration=options.calibration,
                            extra=dict(extra, complete=False, frames_done=partial.n_frames,
                                       stopped_by=reason))
    return (f"kept the {partial.n_frames} frames tracked before it stopped: "
            f"{', '.join(os.path.basename(p) for p in written)} in {out} "
            f"(result.json: complete false)")
