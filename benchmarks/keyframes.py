"""Accuracy with a first and a last placement, fantrack against KLT given the same.

    python benchmarks/keyframes.py                 # report seeds, every condition, both clips
    python benchmarks/keyframes.py --seeds 0,1,2   # the tuning seeds
    python benchmarks/keyframes.py --no-suite      # the two fly clips only

Each sequence ends at its last frame in which every point is labelled; the
points are placed in the first three frames and in that last one. fantrack
tracks with ``keyframes={last: truth[last]}`` (forwards, backwards from the
last placement, fused); KLT tracks forwards from the start and backwards from
the last placement, each direction kept up to the middle frame. Also shown:
fantrack forwards only (no last placement). PCK@4 over the frames between the
placements (frames 3 to last - 1), as fantrack.metrics.summary defines it; the
second clip with one group per fly, as a user would give them.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fantrack  # noqa: E402
from fantrack.metrics import point_errors, summary  # noqa: E402
import peers  # noqa: E402
import suite  # noqa: E402


def last_labelled(truth):
    """The last frame in which every point has a position."""
    every = np.isfinite(truth).all(axis=(1, 2))
    return int(np.flatnonzero(every)[-1])


def measure(frames, truth, names, params):
    """PCK@4 between the placements: fantrack forwards, fantrack with the last
    placement, KLT from both ends split at the middle; and fantrack's seconds."""
    last = last_labelled(truth)
    frames, truth = frames[:last + 1], truth[:last + 1]
    forwards = fantrack.track(frames, truth[:3], params=params, names=names).points
    t0 = time.perf_counter()
    both = fantrack.track(frames, truth[:3], params=params, names=names,
                          keyframes={last: truth[last]}).points
    seconds = time.perf_counter() - t0
    klt_f = peers.klt(frames, truth[:3])
    klt_b = peers.klt(frames[::-1], truth[last][None])[::-1]
    middle = last // 2
    klt = np.concatenate([klt_f[:middle], klt_b[middle:]])

    def pck(points):
        return summary(point_errors(points[3:last], truth[3:last]))["within_4"]

    return dict(forwards=pck(forwards), keyframes=pck(both), klt=pck(klt), seconds=seconds)


def row(name, m):
    return (f"| {name:<26} | {m['forwards']:8.3f} | {m['keyframes']:9.3f} | {m['klt']:8.3f} |"
            f" {m['keyframes'] - m['klt']:+7.3f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default=",".join(map(str, suite.REPORT_SEEDS)))
    ap.add_argument("--conditions", default=",".join(suite.CONDITIONS))
    ap.add_argument("--no-suite", action="store_true")
    ap.add_argument("--no-flies", action="store_true")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    print("| sequence                   | forwards | keyframes |      KLT |  margin |")
    print("|----------------------------|----------|-----------|----------|---------|")
    pooled = []
    if not args.no_suite:
        for condition in args.conditions.split(","):
            for seed in seeds:
                frames, truth, names = suite.runner_case(condition, seed)
                m = measure(frames, truth, names, fantrack.Params())
                pooled.append(m)
                print(row(f"{condition} seed {seed}", m), flush=True)
        mean = {k: float(np.mean([m[k] for m in pooled])) for k in pooled[0]}
        print(row("suite, mean", mean))
        print(f"\nsuite: keyframes above KLT on {sum(m['keyframes'] > m['klt'] for m in pooled)} "
              f"of {len(pooled)} sequences, below forwards on "
              f"{sum(m['keyframes'] < m['forwards'] - 0.005 for m in pooled)}")
    if not args.no_flies:
        for title, load, grouped in (("fly clip", suite.flies_case, False),
                                     ("fly clip, groups", suite.flies_case, True),
                                     ("second clip, groups", suite.pair_case, True)):
            case = load()
            if case is None:
                print(f"| {title:<26} | (clip not found under {suite.DATA}) |")
                continue
            frames, truth, names = case
            params = fantrack.Params()
            if grouped:
                params = params.replace(groups=suite.animal_groups(names))
            m = measure(frames, truth, names, params)
            print(row(title, m) + f" {m['seconds']:.1f} s", flush=True)


if __name__ == "__main__":
    main()
