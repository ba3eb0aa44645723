"""Grid search of fantrack's defaults on the tuning seeds (never the report seeds).

    python benchmarks/tune.py "anchor_threshold=[0.7,0.8,0.9]" "u=v=[5,7,10]"

Each argument is NAME=[values] or NAME=NAME2=[values] (tied parameters); every
combination is run over all synthetic conditions with the tuning seeds, and
the suite's pooled delta_avg (and within-4px) is printed, best last.
"""
from __future__ import annotations

import ast
import itertools
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fantrack  # noqa: E402
from fantrack.metrics import point_errors, summary  # noqa: E402
import suite  # noqa: E402


def parse(arg):
    *names, values = arg.split("=")
    return names, ast.literal_eval(values)


def main(argv):
    axes = [parse(a) for a in argv]
    cases = [(c, s, *suite.runner_case(c, s)) for c in suite.CONDITIONS for s in suite.TUNE_SEEDS]
    results = []
    for combo in itertools.product(*[vals for _, vals in axes]):
        changes = {}
        for (names, _), value in zip(axes, combo):
            for n in names:
                changes[n] = value
        if "w1" in changes and "w3" not in changes:
            changes["w3"] = 1.0 - changes["w1"] - changes.get("w2", 0.25)
        params = fantrack.Params().replace(**changes)
        start = time.time()
        errs, per = [], {}
        for cond, seed, frames, truth, names in cases:
            r = fantrack.track(frames, truth[:3], params=params, names=names)
            e = point_errors(r.points[3:], truth[3:])
            errs.append(e.ravel())
            per.setdefault(cond, []).append(e.ravel())
        s = summary(np.concatenate(errs)[:, None])
        conds = " ".join(f"{c}:{summary(np.concatenate(v)[:, None])['delta_avg']:.2f}"
                         for c, v in per.items())
        results.append((s["delta_avg"], changes, s["within_4"], conds))
        print(f"d_avg {s['delta_avg']:.3f} <=4 {s['within_4']:.3f} {changes} "
              f"({time.time() - start:.0f} s) {conds}", flush=True)
    print("\nbest:")
    for d, ch, w4, conds in sorted(results, key=lambda r: r[0])[-3:]:
        print(f"d_avg {d:.3f} <=4 {w4:.3f} {ch} {conds}")


if __name__ == "__main__":
    main(sys.argv[1:])
