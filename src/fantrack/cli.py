"""The ``fantrack`` command line: its parser, and the exit codes and messages of errors
(what each command does is in :mod:`fantrack.commands`)."""
from __future__ import annotations

import argparse
import dataclasses
import sys
import traceback
import warnings

from fantrack import commands
from fantrack._version import __version__
from fantrack.io.calibration import parse_numbers
from fantrack.params import CHOICES, Params
from fantrack.run import InternalError, UserError
from fantrack.tracking.round_trip import ROUND_TRIP_FRAMES
from fantrack.tracking.tracker import SKELETON, TrackingLost

__all__ = ["main"]


#: Errors reported in one line with exit code 2. Before tracking starts any
#: ValueError or TypeError is about the input; while it runs only these are.
_REPORTED = (UserError, ValueError, TypeError, OSError, TrackingLost)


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
        from fantrack.matching import threads
        threads.set_num_threads(values)
        setattr(namespace, self.dest, values)


class _Version(argparse.Action):
    """--version: the version, and how the frame step runs on this machine."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show the version, how many threads a frame step uses and "
                              "which instruction set its NCC sums take")

    def __call__(self, parser, namespace, values, option_string=None):
        from fantrack.matching import simd
        from fantrack.matching import threads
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

    for add in (_add_demo, _add_track, _add_batch, _add_review, _add_plot):
        add(sub)
    return parser


def _add_demo(sub):
    """The ``demo`` subcommand: the built-in example end to end."""
    demo = sub.add_parser(
        "demo", help="track the built-in synthetic runner, print accuracy, write all outputs",
        description="Generate the built-in synthetic runner (512x512 frames at 100 fps), track "
                    "its seven joints from the true positions in frames 0-2, print per-joint "
                    "accuracy, and write every output file, and the frames as input.mkv "
                    "(lossless) for `fantrack review`.")
    demo.add_argument("--out", type=parse_folder, default="fantrack-demo", help="output folder (default: %(default)s)")
    demo.add_argument("--frames", type=int, default=120, help="sequence length (default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    _common_outputs(demo)
    demo.set_defaults(func=commands.demo)


def _add_track(sub):
    """The ``track`` subcommand: one input into one folder."""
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
    tr.add_argument("--out", type=parse_folder, default="fantrack-out", help="output folder")
    _track_options(tr)
    tr.set_defaults(func=commands.track_command)


def _add_batch(sub):
    """The ``batch`` subcommand: many inputs, a folder each."""
    ba = sub.add_parser(
        "batch", help="track many inputs, one per process, into one folder each",
        description="Track each INPUT into DIR/<its name>/ with the same files as `track`; its "
                    "start points from --init, else from X.points.csv or X.json beside input X. "
                    "Writes DIR/batch.csv (input,status,frames,points,seconds,error) and "
                    "DIR/review.csv (the points a person would have been asked about). An input "
                    "that fails fails alone; a re-run skips inputs whose outputs are complete.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ba.add_argument("inputs", nargs="+", metavar="INPUT", help="videos, image folders or .npy")
    ba.add_argument("--out", type=parse_folder, required=True, metavar="DIR", help="folder of the results")
    ba.add_argument("--init", default=None, metavar="POINTS",
                    help="one points file for every input (default: each input's own)")
    ba.add_argument("--jobs", type=int, default=None, metavar="N",
                    help="processes at once (default: one per core, at most one per input)")
    ba.add_argument("--force", action="store_true", help="redo inputs whose outputs are complete")
    ba.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="send the work to the Dask distributed scheduler at ADDRESS "
                         "(tcp://host:port; needs fantrack[dask]) instead of local processes")
    _track_options(ba)
    ba.set_defaults(func=commands.batch_command)


def _add_review(sub):
    """The ``review`` subcommand: the browser page."""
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
    rv.add_argument("--out", type=parse_folder, default="fantrack-out",
                    help="for a new INPUT: the folder to track into (default: %(default)s)")
    rv.add_argument("--port", type=int, default=0,
                    help="port on 127.0.0.1 (default 0: any free one)")
    rv.add_argument("--no-browser", action="store_true",
                    help="print the address only; do not open a browser")
    rv.set_defaults(func=commands.review)


def _add_plot(sub):
    """The ``plot`` subcommand: figures redrawn from a saved result."""
    plot = sub.add_parser(
        "plot", help="redraw the figures from a saved result",
        description="Redraw kinematics.csv/.png from RESULT (a result.npz, or the folder "
                    "holding it); with --video also trajectories.png and overlay.mp4.")
    plot.add_argument("result", metavar="RESULT", help="result.npz or the output folder of a run")
    plot.add_argument("--video", metavar="INPUT", default=None,
                      help="the run's input again, for the pictures of frames")
    plot.add_argument("--out", type=parse_folder, default=None, help="output folder (default: RESULT's folder)")
    _common_outputs(plot, with_quiet=False)
    plot.set_defaults(func=commands.plot)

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
    p.add_argument("--round-trip", type=int, default=ROUND_TRIP_FRAMES, metavar="N",
                   help="after tracking, track each point back over N frames from every N-th "
                        "frame and flag it 'unconfirmed' where it does not come back to the run "
                        f"(default {ROUND_TRIP_FRAMES}; 0: no check)")
    params = p.add_argument_group("tracker parameters (fantrack.Params)")
    described = Params.describe()
    for f in dataclasses.fields(Params):
        flag = "--" + f.name.replace("_", "-")
        help_text = f"{described[f.name]}"
        if f.name in CHOICES:
            params.add_argument(flag, dest=f.name, choices=CHOICES[f.name],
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
    p.add_argument("--scale-bar", type=_numbers(5, "--scale-bar"), default=None,
                   metavar="X1,Y1,X2,Y2,MM",
                   help="two pixel positions a known length (mm) apart: kinematics in mm, "
                        "mm/s and mm/s^2 (not with --scale)")
    p.add_argument("--origin", type=_numbers(2, "--origin"), default=None, metavar="X,Y",
                   help="pixel position of the lab frame's origin for kinematics")
    p.add_argument("--x-axis", type=_numbers(4, "--x-axis"), default=None,
                   metavar="X1,Y1,X2,Y2", help="two pixel positions along the lab's x axis "
                   "(its y axis a quarter turn anticlockwise on the screen)")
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


def _numbers(count, flag):
    """An argparse type: ``count`` comma-separated numbers."""
    def parse(text):
        try:
            return parse_numbers(text, count, flag)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[1]) from None
    parse.__name__ = flag.lstrip("-").replace("-", "_")
    return parse


def parse_folder(text):
    """``--out``: a folder's path, never empty (an empty one would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; give the folder to write into")
    return text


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
