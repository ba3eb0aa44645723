"""The ``fantrack`` command line."""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from . import __version__, synthetic
from .metrics import accuracy_table, point_errors
from .params import Params
from .tracker import track

__all__ = ["main"]


class UserError(Exception):
    """Bad input from the command line: reported in one line, exit code 2."""


def main(argv=None) -> int:
    """Entry point of the ``fantrack`` console script; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except (UserError, ValueError, TypeError, OSError) as exc:
        print(f"fantrack: error: {exc}", file=sys.stderr)
        return 2


def _parser():
    parser = argparse.ArgumentParser(
        prog="fantrack",
        description="Track hand-picked points through high-speed image sequences.")
    parser.add_argument("--version", action="version", version=f"fantrack {__version__}")
    sub = parser.add_subparsers(dest="command")
    demo = sub.add_parser(
        "demo", help="track the built-in synthetic runner and print its accuracy",
        description="Generate the built-in synthetic runner (512x512, 100 fps), track its seven "
                    "joints from the true positions in frames 0-2, and print per-joint accuracy.")
    demo.add_argument("--out", default="fantrack-demo", help="output folder (default: %(default)s)")
    demo.add_argument("--frames", type=int, default=120, help="sequence length (default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    demo.add_argument("--quiet", action="store_true", help="print only the table")
    demo.set_defaults(func=_demo)
    return parser


def _demo(args) -> int:
    if args.frames < 4:
        raise UserError(f"--frames {args.frames}: need at least 4 frames")
    seq = synthetic.runner(length=args.frames, seed=args.seed)
    params = Params()
    start = time.perf_counter()
    result = track(seq.frames, seq.points[:3], params=params, names=seq.names)
    elapsed = time.perf_counter() - start
    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "points.csv")
    result.to_csv(csv_path)
    errors = point_errors(result.points[3:], seq.points[3:])
    n_pf = (len(seq.frames) - 3) * len(seq.names)
    if not args.quiet:
        print(f"synthetic runner: {len(seq.frames)} frames of {seq.frames.shape[2]}x"
              f"{seq.frames.shape[1]}, seed {args.seed}; tracked from frames 0-2")
    print(f"{'point':<10} {'<=2px':>7} {'<=4px':>7} {'median px':>10}")
    for name, w2, w4, med in accuracy_table(errors, seq.names):
        print(f"{name:<10} {w2:>7.2f} {w4:>7.2f} {med:>10.2f}")
    if not args.quiet:
        print(f"tracking took {elapsed:.2f} s, {elapsed / n_pf * 1e6:.0f} us per point-frame")
        print(f"wrote {csv_path}")
    return 0
