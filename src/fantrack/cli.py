"""The ``fantrack`` command line: demo, track, plot."""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shutil
import sys
import time
import traceback
import warnings

from . import __version__, synthetic
from .export import (OVERLAY_MAX_FPS, STORE_PREFIX, check_output_options, kinematics_table,
                     prepare_out_dir, write_frame_pictures, write_kinematics_csv,
                     write_lossless_video, write_outputs)
from .figures import save_kinematics_png
from .metrics import accuracy_table, point_errors
from .params import Params
from .pointfiles import read_groups, read_links, read_points
from .result import Result
from .sources import open_frames
from ._validation import InputError, InputTypeError
from .tracker import SKELETON, TrackingLost, track

__all__ = ["main"]


class UserError(Exception):
    """Bad input from the command line: reported in one line, exit code 2."""


class InternalError(Exception):
    """An error from inside fantrack while tracking (a bug, not bad input):
    reported with its traceback, exit code 1. Its message says what work was
    kept."""


#: Errors reported in one line with exit code 2. Before tracking starts any
#: ValueError or TypeError is about the input; while it runs only these are.
_REPORTED = (UserError, ValueError, TypeError, OSError, TrackingLost)
_INPUT_ERRORS = (InputError, InputTypeError, OSError, TrackingLost)


def main(argv=None) -> int:
    """Entry point of the ``fantrack`` console script; returns the exit code.

    Examples
    --------
    >>> main(["track", "no-such-video.mp4", "--init", "points.csv"])
    2
    """
    parser = _parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            # fantrack's own (a start point too near the border, a damaged video) as
            # one line each; anything a library says, as Python shows it
            if issubclass(category, UserWarning) and not issubclass(category, DeprecationWarning):
                print(f"fantrack: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, filename, lineno, file, line)
        warnings.showwarning = show
        return _dispatch(parser, args)


def _dispatch(parser, args):
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.func(args)
    except _REPORTED as exc:
        print(f"fantrack: error: {exc}", file=sys.stderr)
        return 2
    except InternalError as exc:
        cause = exc.__cause__
        traceback.print_exception(type(cause), cause, cause.__traceback__, file=sys.stderr)
        print(f"fantrack: internal error: {type(cause).__name__}: {cause}. This is a bug in "
              f"fantrack, not in the input; please report it with the traceback above."
              + (f" {str(exc)[0].upper()}{str(exc)[1:]}." if str(exc) else ""), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("fantrack: interrupted; every file written is complete (atomic writes)",
              file=sys.stderr)
        return 130


# ---------------------------------------------------------------------------- parser
def _thread_count(text):
    """``--threads``: a whole number of 1 or more."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a thread count (1 or more)")
    return n


class _Threads(argparse.Action):
    """--threads N: set as soon as it is read (so that --version after it shows it)."""

    def __call__(self, parser, namespace, values, option_string=None):
        from . import threads
        threads.set_num_threads(values)
        setattr(namespace, self.dest, values)


class _Version(argparse.Action):
    """--version: the version, and how the frame step runs on this machine."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show the version, how many threads a frame step uses and "
                              "which instruction set its NCC sums take")

    def __call__(self, parser, namespace, values, option_string=None):
        from . import simd, threads
        print(f"fantrack {__version__}; {threads.describe()}; {simd.describe()}")
        parser.exit()


def _parser():
    parser = argparse.ArgumentParser(
        prog="fantrack",
        description="Track hand-picked points (body joints) through high-speed image sequences.")
    parser.add_argument("--version", action=_Version)
    parser.add_argument("--threads", type=_thread_count, action=_Threads, metavar="N",
                        help="threads a frame step may use (default: the cores, or "
                             "OMP_NUM_THREADS; batch's worker processes use 1 each)")
    sub = parser.add_subparsers(dest="command", metavar="{demo,track,batch,review,plot}")

    demo = sub.add_parser(
        "demo", help="track the built-in synthetic runner, print accuracy, write all outputs",
        description="Generate the built-in synthetic runner (512x512 frames at 100 fps), track "
                    "its seven joints from the true positions in frames 0-2, print per-joint "
                    "accuracy, and write every output file, and the frames as input.mkv "
                    "(lossless) for `fantrack review`.")
    demo.add_argument("--out", default="fantrack-demo", help="output folder (default: %(default)s)")
    demo.add_argument("--frames", type=int, default=120, help="sequence length (default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    _common_outputs(demo)
    demo.set_defaults(func=_demo)

    tr = sub.add_parser(
        "track", help="track points through a video, an image folder or glob, or a .npy array",
        description="Track the points of --init through INPUT and write points.csv, result.npz, "
                    "result.json, points_dlc.csv, kinematics.csv/.png, trajectories.png and "
                    "overlay.mp4 into --out; with the formats and nwb extras also "
                    "points_dlc.h5, points.analysis.h5 and points.nwb.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    tr.add_argument("input", metavar="INPUT",
                    help="video file, folder of images, quoted glob such as 'frames/*.png', or .npy")
    tr.add_argument("--init", required=True, metavar="POINTS",
                    help="starting points: CSV frame,point,x,y (frame 0, or frames 0-2; a "
                         "points.csv of a run works) or JSON {\"name\": [[x, y], ...]}")
    tr.add_argument("--out", default="fantrack-out", help="output folder")
    _track_options(tr)
    tr.set_defaults(func=_track)

    ba = sub.add_parser(
        "batch", help="track many inputs, one per process, into one folder each",
        description="Track each INPUT into DIR/<its name>/ with the same files as `track`; its "
                    "start points from --init, else from X.points.csv or X.json beside input X. "
                    "Writes DIR/batch.csv (input,status,frames,points,seconds,error) and "
                    "DIR/review.csv (the points a person would have been asked about). An input "
                    "that fails fails alone; a re-run skips inputs whose outputs are complete.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ba.add_argument("inputs", nargs="+", metavar="INPUT", help="videos, image folders or .npy")
    ba.add_argument("--out", required=True, metavar="DIR", help="folder of the results")
    ba.add_argument("--init", default=None, metavar="POINTS",
                    help="one points file for every input (default: each input's own)")
    ba.add_argument("--jobs", type=int, default=None, metavar="N",
                    help="processes at once (default: one per core, at most one per input)")
    ba.add_argument("--force", action="store_true", help="redo inputs whose outputs are complete")
    ba.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="send the work to the Dask distributed scheduler at ADDRESS "
                         "(tcp://host:port; needs fantrack[dask]) instead of local processes")
    _track_options(ba)
    ba.set_defaults(func=_batch)

    rv = sub.add_parser(
        "review", help="look through a run in the browser, correct points, re-track, save",
        description="Serve a page on 127.0.0.1 to review RUN_DIR (a folder `track` wrote): the "
                    "frames with the points, their trails and confidence, a timeline of the "
                    "flagged frames per point; drag a point to correct it, re-track from "
                    "there forward or backward, undo, and save back into the folder (with "
                    "edits.csv). Given a video, image folder or .npy INPUT instead, place the "
                    "start points on frame 0 and track it into --out from the page. The "
                    "address printed holds a random token; Ctrl-C stops the server.")
    rv.add_argument("target", metavar="RUN_DIR|INPUT",
                    help="a run folder (with result.npz), or an input to place points on")
    rv.add_argument("--video", metavar="INPUT", default=None,
                    help="the run's frames (default: the input its result.json records)")
    rv.add_argument("--out", default="fantrack-out",
                    help="for a new INPUT: the folder to track into (default: %(default)s)")
    rv.add_argument("--port", type=int, default=0,
                    help="port on 127.0.0.1 (default 0: any free one)")
    rv.add_argument("--no-browser", action="store_true",
                    help="print the address only; do not open a browser")
    rv.set_defaults(func=_review)

    plot = sub.add_parser(
        "plot", help="redraw the figures from a saved result",
        description="Redraw kinematics.csv/.png from RESULT (a result.npz, or the folder "
                    "holding it); with --video also trajectories.png and overlay.mp4.")
    plot.add_argument("result", metavar="RESULT", help="result.npz or the output folder of a run")
    plot.add_argument("--video", metavar="INPUT", default=None,
                      help="the run's input again, for the pictures of frames")
    plot.add_argument("--out", default=None, help="output folder (default: RESULT's folder)")
    _common_outputs(plot, with_quiet=False)
    plot.set_defaults(func=_plot)
    return parser


def _track_options(p):
    """The options of `track` that `batch` shares: rates, frames, every tracker
    parameter, the outputs."""
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate in Hz for kinematics (default: the video's own, if any)")
    p.add_argument("--capture-fps", type=float, default=None, metavar="HZ",
                   help="the rate the footage was recorded at, for high-speed cameras whose "
                        "files store the playback rate: kinematics use it, the overlay plays "
                        "at the file's rate")
    p.add_argument("--max-frames", type=int, default=None, help="track only the first N frames")
    params = p.add_argument_group("tracker parameters (fantrack.Params)")
    described = Params.describe()
    for f in dataclasses.fields(Params):
        flag = "--" + f.name.replace("_", "-")
        help_text = f"{described[f.name]}"
        if f.name in Params._CHOICES:
            params.add_argument(flag, dest=f.name, choices=Params._CHOICES[f.name],
                                default=f.default, help=help_text)
        elif f.name == "groups":
            params.add_argument(flag, dest=f.name, type=parse_groups, default=(),
                                metavar="A,B;C,D",
                                help="points that belong together: names separated by commas, "
                                     "groups by semicolons (default: none)")
        elif f.name == "links":
            params.add_argument(flag, dest=f.name, type=parse_links, default=(),
                                metavar="A-B,B-C",
                                help="points joined by a segment: pairs of names joined by '-', "
                                     "separated by commas, or 'skeleton' for the seven joints' "
                                     "(head-shoulder, shoulder-elbow, elbow-wrist, shoulder-hip, "
                                     "hip-knee, knee-ankle; default: none)")
        else:
            kind = int if isinstance(f.default, int) and not isinstance(f.default, bool) else float
            if f.name == "v0":
                help_text += " (default None: v_max)"
            if f.name == "presmooth":
                help_text += " (default None: 0.7 on noisy or faint footage, else 0)"
            params.add_argument(flag, dest=f.name, type=kind, default=f.default,
                                metavar=kind.__name__.upper(), help=help_text)
    _common_outputs(p)


def _common_outputs(p, with_quiet=True):
    p.add_argument("--scale", type=float, default=None, metavar="M_PER_PX",
                   help="metres per pixel: kinematics in m/s and m/s^2 (needs a frame rate)")
    p.add_argument("--cutoff", type=parse_cutoff, default=None, metavar="HZ|auto",
                   help="zero-lag Butterworth low-pass cut-off for kinematics (needs a frame "
                        "rate); 'auto' chooses it by Winter's residual analysis")
    p.add_argument("--max-gap", type=int, default=0, metavar="N",
                   help="kinematics fill gaps of up to N frames between measured positions "
                        "(cubic through two frames each side; flagged as interpolated, never "
                        "extrapolated; default 0: none)")
    p.add_argument("--no-pictures", action="store_true",
                   help="skip overlay.mp4, trajectories.png and kinematics.png")
    if with_quiet:
        p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


# ------------------------------------------------------------------------ commands
def _demo(args) -> int:
    if args.frames < 4:
        raise UserError(f"--frames {args.frames}: need at least 4 frames")
    _check_outputs(synthetic.FPS, args, rate_from="the runner")
    prepare_out_dir(args.out)
    seq = synthetic.runner(length=args.frames, seed=args.seed)
    progress = Progress(len(seq.frames), enabled=not args.quiet)
    start = time.perf_counter()
    result = track(seq.frames, seq.points[:3], names=seq.names, progress=progress)
    elapsed = time.perf_counter() - start
    progress.close()
    errors = point_errors(result.points[3:], seq.points[3:])
    n_pf = (len(seq.frames) - 3) * len(seq.names)
    if not args.quiet:
        print(f"synthetic runner: {len(seq.frames)} frames of {seq.frames.shape[2]}x"
              f"{seq.frames.shape[1]}, seed {args.seed}; tracked from the true joints in "
              f"frames 0-2")
    print(f"{'point':<10} {'<=2px':>7} {'<=4px':>7} {'median px':>10}")
    for name, w2, w4, med in accuracy_table(errors, seq.names):
        print(f"{name:<10} {w2:>7.2f} {w4:>7.2f} {med:>10.2f}")
    # The frames too, losslessly, so that `fantrack review` can open the run.
    video = os.path.join(os.path.abspath(args.out), "input.mkv")
    write_lossless_video(video, seq.frames, seq.fps)
    written = write_outputs(args.out, result, seq.frames, source=f"synthetic runner seed {args.seed}",
                            fps=seq.fps, scale=args.scale, cutoff=args.cutoff, elapsed=elapsed,
                            pictures=not args.no_pictures, max_gap=args.max_gap,
                            extra={"input_path": video}, extra_files=("input.mkv",))
    if not args.quiet:
        print(f"tracking took {elapsed:.2f} s, {elapsed / n_pf * 1e6:.0f} us per point-frame")
        print(f"wrote {', '.join(os.path.basename(p) for p in written)} to {args.out}")
    return 0


def parse_cutoff(text):
    """``--cutoff``: a frequency in Hz, or 'auto'."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a frequency in Hz nor 'auto'")


def parse_groups(text):
    """``--groups`` as Params takes it: 'a,b;c,d' -> (('a', 'b'), ('c', 'd'))."""
    return tuple(tuple(n.strip() for n in group.split(",") if n.strip())
                 for group in text.split(";") if group.strip())


def parse_links(text):
    """``--links`` as Params takes it: 'hip-knee,knee-ankle' ->
    (('hip', 'knee'), ('knee', 'ankle')); 'skeleton': the seven joints'
    segments (``fantrack.SKELETON``)."""
    if text.strip() == "skeleton":
        return SKELETON
    # Anything but two names is left for Params to refuse with the others' errors.
    return tuple(tuple(n.strip() for n in item.split("-"))
                 for item in text.split(",") if item.strip())


def _track(args) -> int:
    source = open_frames(args.input, max_frames=args.max_frames)
    init, names = read_points(args.init)
    param_values = {f.name: getattr(args, f.name) for f in dataclasses.fields(Params)}
    if not param_values["groups"]:
        param_values["groups"] = read_groups(args.init)     # a `group` column of the file
    if not param_values["links"]:
        param_values["links"] = read_links(args.init)       # a `link` column of the file
    params = Params(**param_values)
    _check_rates(args)
    video_fps = args.fps if args.fps is not None else source.fps
    fps = args.capture_fps if args.capture_fps is not None else video_fps   # for kinematics
    _check_outputs(fps, args, rate_from="--capture-fps" if args.capture_fps is not None else
                   "--fps" if args.fps is not None else "the video")
    prepare_out_dir(args.out)
    extra_rates = {"video_fps": video_fps, "capture_fps": args.capture_fps}
    progress = Progress(source.expected_frames, enabled=not args.quiet)
    start = time.perf_counter()
    extra = {"input_path": os.path.abspath(args.input), "init_file": os.path.abspath(args.init),
             **extra_rates}
    # Frames stream to disk as they settle, so that memory stays flat.
    store = os.path.join(os.path.abspath(args.out), f"{STORE_PREFIX}{os.getpid()}")
    try:
        result = track(source.grey_frames(), init, params=params, names=names, progress=progress,
                       store=store, on_lost=getattr(args, "on_lost", None))
    except BaseException as exc:
        progress.close()
        kept = _keep_partial(args, exc, source, fps, time.perf_counter() - start, extra)
        shutil.rmtree(store, ignore_errors=True)
        if isinstance(exc, _INPUT_ERRORS):          # the input's fault: still one line
            raise UserError(f"{exc}; {kept}" if kept else str(exc)) from None
        if isinstance(exc, Exception):
            raise InternalError(kept) from exc
        if kept:
            print(f"fantrack: {kept}", file=sys.stderr)
        raise
    elapsed = time.perf_counter() - start
    progress.close()
    shutil.rmtree(store, ignore_errors=True)        # the result holds its own arrays
    if source.damage is not None:
        extra.update(source.damage.as_dict())
    written = write_outputs(args.out, result, source, source=source.description, fps=fps,
                            scale=args.scale, cutoff=args.cutoff, elapsed=elapsed,
                            pictures=not args.no_pictures, extra=extra, video_fps=video_fps,
                            max_gap=args.max_gap)
    if not args.quiet:
        counts = ", ".join(f"{k} {v}" for k, v in result.counts().items() if v)
        print(f"tracked {len(names)} points through {result.n_frames} frames in {elapsed:.1f} s "
              f"({counts})")
        print(f"wrote {', '.join(os.path.basename(p) for p in written)} to {args.out}")
    return 0


def _check_options_once(args):
    """What can be checked of `batch`'s options before any input is opened:
    the tracker parameters, the rates given, the outputs' options."""
    Params(**{f.name: getattr(args, f.name) for f in dataclasses.fields(Params)})
    _check_rates(args)
    rate = args.capture_fps if args.capture_fps is not None else args.fps
    _check_outputs(rate, args, rate_from="--capture-fps" if args.capture_fps else "--fps",
                   rate_later=rate is None)


def _check_rates(args):
    """--fps and --capture-fps, where given."""
    for flag, name in (("--fps", "fps"), ("--capture-fps", "capture_fps")):
        value = getattr(args, name)
        if value is not None:
            _check_option(flag, value, check_output_options, fps=value)


def _keep_partial(args, exc, source, fps, elapsed, extra):
    """A run stopped midway (Ctrl-C, TrackingLost, a damaged frame): write the
    frames it tracked (no pictures), marked ``"complete": false``; returns the
    sentence that says so (None when there was nothing to keep)."""
    partial = getattr(exc, "partial_result", None)
    if partial is None:
        return None
    reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
    if source.damage is not None:
        extra = dict(extra, **source.damage.as_dict())
    written = write_outputs(args.out, partial, None, source=source.description, fps=fps,
                            scale=args.scale, cutoff=args.cutoff, elapsed=elapsed, pictures=False,
                            max_gap=args.max_gap,
                            extra=dict(extra, complete=False, frames_done=partial.n_frames,
                                       stopped_by=reason))
    return (f"kept the {partial.n_frames} frames tracked before it stopped: "
            f"{', '.join(os.path.basename(p) for p in written)} in {args.out} "
            f"(result.json: complete false)")


def _check_option(flag, value, check, **kwargs):
    """``check(**kwargs)``, its ValueError reported against the flag."""
    try:
        check(**kwargs)
    except ValueError as exc:
        raise UserError(f"{flag} {value!r}: {exc}") from None


def _check_outputs(fps, args, rate_from, rate_later=False):
    """--scale, --cutoff and --max-gap against the frame rate, before any frame
    is tracked; with ``rate_later`` (each video's own rate, not known yet)
    scale and cut-off only as numbers."""
    _check_option("--max-gap", args.max_gap, check_output_options, max_gap=args.max_gap)
    for flag, name in (("--scale", "scale"), ("--cutoff", "cutoff")):
        value = getattr(args, name)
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


def _batch(args) -> int:
    from .batching import batch_from_args
    rows = batch_from_args(args)
    failed = sum(r["status"] == "failed" for r in rows)
    if not args.quiet:
        done = {k: sum(r["status"] == k for r in rows) for k in ("ok", "skipped", "failed")}
        print(f"batch: {done['ok']} tracked, {done['skipped']} skipped (complete already), "
              f"{failed} failed; see {os.path.join(args.out, 'batch.csv')}")
    return 1 if failed else 0


def _review(args) -> int:
    from .reviewserver import ReviewServer
    from .reviewsession import AUTOSAVE, ReviewSession
    target = args.target
    if os.path.isdir(target) and os.path.isfile(os.path.join(target, "result.npz")):
        session = ReviewSession.of_run(target, args.video)
    else:
        if args.video is not None:
            raise UserError(f"--video is for a run folder; {target!r} holds no result.npz")
        if os.path.isfile(os.path.join(args.out, "result.npz")):
            raise UserError(f"--out {args.out} holds a run already: `fantrack review "
                            f"{args.out}` reviews it, or give another --out")
        prepare_out_dir(args.out)
        session = ReviewSession.of_input(target, args.out)
    try:
        server = ReviewServer(session, port=args.port)
    except BaseException:
        session.store.close()
        raise
    what = session.run_dir if session.mode == "review" else f"{target} (new run into {args.out})"
    print(f"fantrack review: {what}\n  open {server.url}\n  (Ctrl-C stops the server)",
          flush=True)
    if not args.no_browser:
        import webbrowser
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    job = session.job
    if job is not None and job.state == "running":
        if job.kind in ("save", "writing files"):
            print("fantrack review: finishing the save before stopping ...", file=sys.stderr)
        else:
            job.cancel.set()            # a re-track keeps what it did; tracking stops
        try:
            session.wait()
        except KeyboardInterrupt:
            pass
    session.store.close()
    if session.dirty:
        print(f"fantrack review: stopped with unsaved changes; they are kept in "
              f"{os.path.join(session.run_dir, AUTOSAVE)} and offered back "
              f"when you review this run again", file=sys.stderr)
    else:
        print("fantrack review: stopped", file=sys.stderr)
    return 0


def _plot(args) -> int:
    path = args.result
    if os.path.isdir(path):
        path = os.path.join(path, "result.npz")
    if not os.path.isfile(path):
        raise UserError(f"{args.result}: no result.npz there")
    result, meta = Result.load(path)
    out = args.out or os.path.dirname(os.path.abspath(path))
    fps = meta.get("fps")
    _check_outputs(fps, args, rate_from="the saved result")
    out = prepare_out_dir(out)
    scale = args.scale if args.scale is not None else meta.get("scale_m_per_px")
    cutoff = args.cutoff if args.cutoff is not None else meta.get("cutoff_hz")
    table = kinematics_table(result, fps=fps, scale=scale, cutoff=cutoff, max_gap=args.max_gap)
    write_kinematics_csv(os.path.join(out, "kinematics.csv"), table)
    written = ["kinematics.csv"]
    if not args.no_pictures:
        save_kinematics_png(os.path.join(out, "kinematics.png"), table)
        written.append("kinematics.png")
        if args.video:
            source = open_frames(args.video, max_frames=result.n_frames)
            write_frame_pictures(out, result, source, min(fps or 25.0, OVERLAY_MAX_FPS))
            written += ["overlay.mp4", "trajectories.png"]
    print(f"wrote {', '.join(written)} to {out}")
    return 0


# ------------------------------------------------------------------------ progress
class Progress:
    """A one-line progress bar with frames per second on stderr.

    Silent unless enabled and stderr is a terminal; redraws at most 10 times a
    second so that it costs nothing next to tracking.
    """

    def __init__(self, total=None, enabled=True, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.total = total
        self.start = time.perf_counter()
        self.last = 0.0
        self.done = 0

    def __call__(self, frames_done):
        self.done = frames_done
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.1:
            return
        self.last = now
        self.stream.write("\r" + self.line(now))
        self.stream.flush()

    def line(self, now=None):
        """The text of the bar at time ``now`` (for tests)."""
        elapsed = max((now or time.perf_counter()) - self.start, 1e-9)
        rate = self.done / elapsed
        if self.total:
            frac = min(self.done / self.total, 1.0)
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            eta = (self.total - self.done) / rate if rate > 0 else float("inf")
            return (f"[{bar}] {self.done}/{self.total} frames  {rate:6.1f} fps  "
                    f"ETA {eta:5.0f} s")
        return f"{self.done} frames  {rate:6.1f} fps"

    def close(self):
        if self.enabled:
            self.stream.write("\r" + self.line() + "\n")
            self.stream.flush()
