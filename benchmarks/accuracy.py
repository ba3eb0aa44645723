"""Accuracy of fantrack and its peers on the synthetic suite and real footage.

    python benchmarks/accuracy.py                  # report seeds, every condition, flies
    python benchmarks/accuracy.py --seeds 0,1,2    # the tuning seeds
    python benchmarks/accuracy.py --quick          # 2 conditions, 1 seed, 300 fly frames
    python benchmarks/accuracy.py --no-suite       # the two fly clips only

Prints one table per condition (trackers as rows), the synthetic suite as a whole,
and the fly clips; fantrack also runs with the structure a user gives in the points
file: on the runner the seven joints' skeleton as links (``fantrack.SKELETON``), on
the clips one group per fly (its points' names start with the fly's);
figures as fantrack.metrics.summary defines them.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fantrack  # noqa: E402
from fantrack.metrics import summary  # noqa: E402
import suite  # noqa: E402

COLUMNS = ("within_1", "within_2", "within_4", "within_8", "within_16", "delta_avg",
           "median_px", "survival", "calls_per_1000")
HEAD = ("<=1", "<=2", "<=4", "<=8", "<=16", "d_avg", "median", "surv", "calls/1k")


def fmt_row(name, s):
    cells = []
    for c in COLUMNS:
        v = s[c]
        # NaN: not defined for this table (survival pooled over the suite).
        cells.append(f"{v:7.2f}" if np.isfinite(v) else "    n/a" if np.isnan(v) else "    inf")
    return f"| {name:<23} |" + "|".join(cells) + "|"


def header(title):
    print(f"\n{title}\n")
    print(f"| {'tracker':<23} |" + "|".join(f"{h:>7}" for h in HEAD) + "|")
    print("|" + "-" * 25 + "|" + "|".join(["-------"] * len(HEAD)) + "|")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default=",".join(map(str, suite.REPORT_SEEDS)))
    ap.add_argument("--conditions", default=",".join(suite.CONDITIONS))
    ap.add_argument("--trackers", default=",".join(suite.TRACKERS))
    ap.add_argument("--fly-frames", type=int, default=None, help="first N frames of the clip")
    ap.add_argument("--no-flies", action="store_true")
    ap.add_argument("--no-suite", action="store_true")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    conditions = args.conditions.split(",")
    trackers = args.trackers.split(",")
    if args.quick:
        seeds, conditions, args.fly_frames = seeds[:1], conditions[:2], args.fly_frames or 300
    params = fantrack.Params()
    print(f"fantrack {fantrack.__version__}; seeds {seeds}; defaults {params}")
    # Rows: (name, tracker, params); fantrack also with the structure a user
    # gives: the seven joints' skeleton as links on the runner.
    rows = [(t, t, params) for t in trackers] + [
        (t + ", skeleton", t, params.replace(links=fantrack.SKELETON))
        for t in trackers if t.startswith("fantrack")]
    pooled = {name: [] for name, _, _ in rows}
    calls = {name: [0, 0] for name, _, _ in rows}
    start = time.time()
    for cond in ([] if args.no_suite else conditions):
        per = {name: [] for name, _, _ in rows}
        for seed in seeds:
            frames, truth, names = suite.runner_case(cond, seed)
            for name, t, p in rows:
                s, err = suite.evaluate(t, frames, truth, names, p)
                per[name].append((s, err))
        header(f"synthetic runner, condition '{cond}' ({len(frames)} frames, seeds {seeds})")
        for t, _, _ in rows:
            errs = np.concatenate([e for _, e in per[t]], axis=1)
            s = summary(errs)
            c = sum(x["calls"] for x, _ in per[t])
            s["calls_per_1000"] = 1000.0 * c / s["n"]
            calls[t][0] += c
            calls[t][1] += s["n"]
            pooled[t].append(errs.ravel())
            print(fmt_row(t, s))
    if not args.no_suite:
        header(f"synthetic suite as a whole ({len(conditions)} conditions x {len(seeds)} seeds)")
        for t, _, _ in rows:
            s = summary(np.concatenate(pooled[t])[:, None])
            s["survival"] = np.nan  # survival is per point; see the tables above
            s["calls_per_1000"] = 1000.0 * calls[t][0] / max(calls[t][1], 1)
            print(fmt_row(t, s))
    if not args.no_flies:
        for title, load, where in (("two flies", suite.flies_case, suite.FLIES),
                                   ("two flies touching (a model's predictions as truth)",
                                    suite.pair_case, suite.PAIR)):
            case = load(args.fly_frames)
            if case is None:
                print(f"\nreal footage: {where} not found; skipped")
                continue
            frames, truth, names = case
            header(f"real footage: {title}, {len(frames)} frames, {len(names)} points "
                   f"labelled in frames 0-2")
            for t in trackers:
                s, _ = suite.evaluate(t, frames, truth, names, params)
                print(fmt_row(t, s))
            grouped = params.replace(groups=suite.animal_groups(names))
            for t in trackers:
                if t.startswith("fantrack"):
                    s, _ = suite.evaluate(t, frames, truth, names, grouped)
                    print(fmt_row(t + ", groups", s))
    print(f"\n({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
