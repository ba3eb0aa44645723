"""Fit the confidence model on the tuning seeds; report it where it was not fitted.

    python benchmarks/fit_confidence.py            # fit, print coefficients, report
    python benchmarks/fit_confidence.py --report   # only report the model in the code
    python benchmarks/fit_confidence.py --checked  # fit only the checked confidence's model

The model (fantrack.method.confidence): for matched points, a logistic regression of
"within 4 px of the truth" on the likeness to the references and Phi; constants
for predicted, re-acquired, and matched points whose likeness was not measured.
Each constant is the fraction of such point-frames within 4 px. Then, on the
same runs checked by round trips, the model of the checked confidence
(``CHECKED_COEFFICIENTS``): a logistic regression of the same on the logit of
the confidence and the round trips of the check covering the frame and of the
one before.
Fitted on seeds 0-2 of every synthetic condition (the tuning seeds); reported
as AUROC (confidence against "more than 4 px off") and a reliability curve on
the report seeds 10-12 and on both fly clips (also with one group per fly),
none of which it saw.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fantrack  # noqa: E402
from fantrack import Status  # noqa: E402
from fantrack.method import confidence
from fantrack.metrics import auroc, point_errors, reliability  # noqa: E402
import suite  # noqa: E402


def evidence(case, params=None):
    """Per scored point-frame: status, phi, reference_phi, confidence, correct
    (<= 4 px), and of the run checked by round trips: the round trip of the
    check covering the frame, of the check before, and the checked confidence."""
    frames, truth, names = case
    r = fantrack.check_round_trip(fantrack.track(frames, truth[:3], params=params, names=names),
                                  frames)
    err = point_errors(r.points[3:], truth[3:])
    keep = ~np.isnan(err)
    span, before = confidence.round_trip_evidence(r.status, r.round_trip)
    cols = (r.status[3:], r.phi[3:], r.reference_phi[3:], r.confidence[3:], err <= 4,
            span[3:], before[3:], r.checked_confidence[3:])
    return [c[keep] for c in cols]


def gather(cases, params=None):
    parts = [evidence(c, params) for c in cases]
    return [np.concatenate([p[k] for p in parts]) for k in range(len(parts[0]))]


def logistic(x, y, ridge=1e-4, steps=50):
    """Newton's method for a logistic regression with an intercept; returns coefficients."""
    z = np.column_stack([np.ones(len(x)), x])
    w = np.zeros(z.shape[1])
    for _ in range(steps):
        p = 1.0 / (1.0 + np.exp(-z @ w))
        grad = z.T @ (p - y) + ridge * np.r_[0.0, w[1:]]
        hess = (z * (p * (1 - p))[:, None]).T @ z + ridge * np.eye(len(w))
        w -= np.linalg.solve(hess, grad)
    return w


def fit(data):
    status, phi, ref, _, correct = data[:5]
    matched = np.isin(status, [Status.TRACKED, Status.CORRECTED])
    measured = matched & np.isfinite(ref) & np.isfinite(phi)
    w = logistic(np.column_stack([ref[measured], phi[measured]]), correct[measured])
    rate = lambda where: round(float(correct[where].mean()), 3) if np.any(where) else 0.5
    return (tuple(round(float(v), 3) for v in w), rate(status == Status.PREDICTED),
            rate(matched & ~measured), rate(status == Status.RECOVERED))


def fit_checked(data):
    """CHECKED_COEFFICIENTS from the checked runs' matched, covered point-frames."""
    _, _, _, conf, correct, span, before, _ = data
    covered = ~np.isnan(span)
    w = logistic(confidence.checked_logit_features(conf[covered], span[covered],
                                                   before[covered]), correct[covered])
    return tuple(round(float(v), 3) for v in w)


def report(label, data):
    status, _, _, conf, correct, _, _, checked = data
    scored = status != Status.MANUAL
    a = auroc(-conf[scored], ~correct[scored])
    b = auroc(-checked[scored], ~correct[scored])
    print(f"\n{label}: {scored.sum()} point-frames, {np.mean(~correct[scored]):.2f} more than "
          f"4 px off; AUROC of 1 - confidence for that: {a:.4f}; of 1 - the checked "
          f"confidence: {b:.4f}")
    for name, values in (("confidence", conf), ("checked confidence", checked)):
        print(f"  {name} bin: mean -> fraction within 4 px (count)")
        for mean, frac, n in reliability(values[scored], correct[scored]):
            print(f"  {mean:5.2f} -> {frac:5.2f} ({n})")
    return a, b


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--report", action="store_true", help="skip the fit")
    ap.add_argument("--checked", action="store_true",
                    help="fit only CHECKED_COEFFICIENTS, on the confidence model in the code")
    ap.add_argument("--no-flies", action="store_true")
    args = ap.parse_args(argv)
    if not args.report:
        tuning = gather([suite.runner_case(c, s) for c in suite.CONDITIONS for s in suite.TUNE_SEEDS])
        print("fitted on the tuning seeds; for src/fantrack/method/confidence.py:")
        if not args.checked:
            fitted = fit(tuning)
            for name, value in zip(("COEFFICIENTS", "PREDICTED", "UNMEASURED", "RECOVERED"),
                                   fitted):
                print(f"{name} = {value}")
                setattr(confidence, name, value)
        # (On the confidences the runs had: the model in the code. After a
        # refit of that model, put it in the code and fit this with --checked.)
        confidence.CHECKED_COEFFICIENTS = fit_checked(tuning)
        print(f"CHECKED_COEFFICIENTS = {confidence.CHECKED_COEFFICIENTS}")
    print(f"model: COEFFICIENTS = {confidence.COEFFICIENTS}, PREDICTED = {confidence.PREDICTED}, "
          f"UNMEASURED = {confidence.UNMEASURED}, RECOVERED = {confidence.RECOVERED}, "
          f"CHECKED_COEFFICIENTS = {confidence.CHECKED_COEFFICIENTS}")
    report("synthetic suite, report seeds",
           gather([suite.runner_case(c, s) for c in suite.CONDITIONS for s in suite.REPORT_SEEDS]))
    if not args.no_flies:
        for label, case in (("fly clip", suite.flies_case()), ("second fly clip", suite.pair_case())):
            if case is not None:
                report(label, gather([case]))
                # As the accuracy benchmark runs them too: one group per fly.
                groups = fantrack.Params(groups=suite.animal_groups(case[2]))
                report(f"{label}, one group per fly", gather([case], groups))


if __name__ == "__main__":
    main()
