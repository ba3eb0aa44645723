"""How much review it takes to end with a correct trajectory.

    python benchmarks/review_effort.py                   # report seeds, raw and mp4, both clips
    python benchmarks/review_effort.py --seeds 0,1,2     # the tuning seeds
    python benchmarks/review_effort.py --quick           # 2 conditions, 1 seed, 300 fly frames
    python benchmarks/review_effort.py --figure docs/review_effort.png
    python benchmarks/review_effort.py --last-placed     # the last frame placed first too
    python benchmarks/review_effort.py --rows a.json ...; --figure F --figure-from a.json,b.json

fantrack is reviewed as its review page shows a run: a simulated reviewer sees
only each point-frame's flag (``fantrack.review.flags.flagged_in``: lost,
doubtful, faded, held, strayed, disputed, unconfirmed, recovered), the run
checked by round trips as ``fantrack track`` checks it, steps through the frames in
order, and at every flagged point-frame more than ``TOLERANCE`` px from the
truth (or without a position where the truth has one) drags the point to the
truth and re-tracks from it, forwards and backwards, as the page's F and B do
(``fantrack.tracking.refit.retrack_refitted``: the re-track, then the point's
frames near the correction moved onto its placed windows), applied through
the page's edit model. Flags
are read as they stand after the re-tracks before. Point-frames that are not
flagged are never looked at, however wrong.

KLT and the box tracker have no flags: their reviewer looks at every frame,
puts every point more than ``TOLERANCE`` px off back on the truth and the
tracker goes on from there.

The fly clip is reviewed as given and with one group per fly (as a user
tracking two animals gives them, and as the second clip always is).

Per sequence the table gives: the share of point-frames flagged in the
automatic run, the wrong point-frames (more than ``TOLERANCE`` px off) of the
automatic run and the share of them flagged, the corrections per 1,000
point-frames, PCK@4 and delta_avg before and after review, and the wrong
point-frames left after review, unflagged, as a share of all.
Point-frames are those after the hand-placed frames with a true position
inside the image.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fantrack  # noqa: E402
from fantrack.io.framestore import open_store  # noqa: E402
from fantrack.metrics import point_errors, summary  # noqa: E402
from fantrack.review.edits import Change, EditModel  # noqa: E402
from fantrack.review.flags import flagged_in  # noqa: E402
from fantrack.tracking.refit import retrack_refitted  # noqa: E402
from fantrack.tracking.retrack import result_from  # noqa: E402
import compression  # noqa: E402
import peers  # noqa: E402
import suite  # noqa: E402

#: A point-frame further than this from the truth (px) is wrong: the reviewer fixes it.
TOLERANCE = 4.0
#: Frames placed by hand at the start (the points file's frames 0-2).
PLACED = 3

REVIEWED = ("fantrack", "klt", "box-predict")


class Outcome:
    """What one review of one sequence cost and gave.

    ``before`` and ``after`` are the positions (T, J, 2) of the automatic run
    and after review; ``flags_before`` and ``flags_after`` the page's flags
    (T, J) of each, None for a peer (every frame looked at)."""

    def __init__(self, truth, before, after, flags_before, flags_after, corrections):
        self.n = int(np.count_nonzero(np.isfinite(truth[PLACED:, :, 0])))
        self.corrections = corrections
        err0 = point_errors(before[PLACED:], truth[PLACED:])
        err1 = point_errors(after[PLACED:], truth[PLACED:])
        labelled = ~np.isnan(err0)
        wrong0 = labelled & ~(err0 <= TOLERANCE)
        self.auto, self.reviewed = summary(err0), summary(err1)
        if flags_before is None:
            self.flagged = self.wrong_flagged = 1.0
            self.left_unflagged = 0.0
        else:
            auto_flags = flags_before[PLACED:] != ""
            self.flagged = float(np.count_nonzero(auto_flags & labelled)) / max(self.n, 1)
            self.wrong_flagged = (float(np.count_nonzero(auto_flags & wrong0))
                                  / max(np.count_nonzero(wrong0), 1))
            now = flags_after[PLACED:] != ""
            wrong1 = labelled & ~(err1 <= TOLERANCE)
            self.left_unflagged = float(np.count_nonzero(wrong1 & ~now)) / max(self.n, 1)
        self.wrong = float(np.count_nonzero(wrong0)) / max(self.n, 1)

    @property
    def per_1000(self):
        return 1000.0 * self.corrections / max(self.n, 1)

    def row(self, name):
        a, r = self.auto, self.reviewed
        return (f"| {name:<34} | {100 * self.flagged:6.1f} | {100 * self.wrong:6.1f} | "
                f"{100 * self.wrong_flagged:6.1f} | {self.per_1000:7.1f} | "
                f"{a['within_4']:5.3f} | {r['within_4']:5.3f} | {a['delta_avg']:5.3f} | "
                f"{r['delta_avg']:5.3f} | {100 * self.left_unflagged:6.2f} |")


HEAD = ("| sequence, tracker                  | flag % | wrong% | w.flg% | corr/1k | "
        "pck4a | pck4r | d_avg | d_rev | left % |")


def _wrong(p, q):
    """Position ``p`` (x, y) is further than TOLERANCE from a known truth ``q`` (or has none)."""
    if not np.all(np.isfinite(q)):
        return False
    return not (np.all(np.isfinite(p)) and np.hypot(*(p - q)) <= TOLERANCE)


def last_labelled(truth):
    """The last frame in which every point has a true position."""
    return int(np.flatnonzero(np.isfinite(truth).all(axis=(1, 2)))[-1])


def review_fantrack(frames, truth, names, params, directions=("forward", "backward"),
                    last_placed=False, round_trip=True):
    """The flagged-only review: an :class:`Outcome`. With ``last_placed`` the
    reviewer first places every point in the last frame where all are
    labelled too (counted as that many corrections) and the run is tracked
    with it as a keyframe. With ``round_trip`` the run is checked by round
    trips, and so its re-tracks are, as ``fantrack track`` does by default."""
    keyframes, placed = None, 0
    if last_placed:
        last = last_labelled(truth)
        keyframes, placed = {last: truth[last]}, len(names)
    result = fantrack.track(frames, truth[:PLACED], params=params, names=names,
                            keyframes=keyframes)
    if round_trip:
        result = fantrack.check_round_trip(result, frames)      # as `fantrack track` does
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "frames.npy")
        np.save(path, np.stack(frames))
        store = open_store(path)
        model = EditModel()
        model.load(result)
        corrections = placed
        shown = flags_before = flagged_in(model.arrays)
        try:
            for t in range(PLACED, result.n_frames):
                for j in range(len(names)):
                    if not shown[t, j] or not _wrong(model.arrays["points"][t, j], truth[t, j]):
                        continue
                    corrections += 1
                    model.move(j, t, *map(float, truth[t, j]))
                    for direction in directions:
                        # As the page's F and B do: the re-track, then the point's frames
                        # around the correction moved onto its placed windows.
                        patches = retrack_refitted(result_from(model.arrays, result), store, j,
                                                   t, direction=direction)
                        patches = [q for q in [patches[0], *patches[1]] if q.n_frames]
                        if patches:
                            model.commit(Change(f"re-track {direction}", patches))
                    shown = flagged_in(model.arrays)     # as the page shows them after the change
        finally:
            store.close()
    return Outcome(truth, result.points, model.arrays["points"], flags_before, shown,
                   corrections)


def review_peer(name, frames, truth, params):
    """A peer reviewed at every frame: positions after review and corrections."""
    starts = truth[:PLACED]
    half = params.u
    if name == "klt":
        tracker = peers.KLT(frames[PLACED - 1], starts[-1])
    else:
        tracker = peers.BoxTracker(starts, frames[PLACED - 1], suite.REACH, half, predict=True)
    out = [s for s in starts]
    corrections = 0
    for t in range(PLACED, len(frames)):
        pos = tracker.step(frames[t])
        for j in range(pos.shape[0]):
            if _wrong(pos[j], truth[t, j]):
                corrections += 1
                pos[j] = truth[t, j]
                tracker.place(j, truth[t, j])
        out.append(pos.copy())
    return np.array(out), corrections


def review(name, frames, truth, names, params, directions, last_placed=False, round_trip=True):
    if name == "fantrack":
        return review_fantrack(frames, truth, names, params, directions, last_placed,
                               round_trip)
    auto, _ = suite.run_tracker("klt" if name == "klt" else "box-predict", frames, truth,
                                names, params)
    after, corrections = review_peer(name, frames, truth, params)
    return Outcome(truth, auto, after, None, None, corrections)


def visible(truth, shape):
    """``truth`` with the positions outside the image (H, W) unlabelled: no
    reviewer can place a point there."""
    h, w = shape[:2]
    out = np.array(truth, dtype=np.float64)
    x, y = out[..., 0], out[..., 1]
    out[~((x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1))] = np.nan
    return out


def sequences(args):
    """(label, kind, frames, truth, names, params) of every sequence asked for."""
    params = fantrack.Params()
    if not args.no_suite:
        for cond in args.conditions:
            for seed in args.seeds:
                frames, truth, names = suite.runner_case(cond, seed)
                truth = visible(truth, frames[0].shape)
                yield f"{cond} s{seed}", "raw", frames, truth, names, params
                if args.mp4:
                    with tempfile.TemporaryDirectory() as tmp:
                        path = os.path.join(tmp, "run.mp4")
                        compression.write_h264(np.stack(frames), path)
                        encoded = list(fantrack.open_frames(path).grey_frames())
                    yield f"{cond} s{seed} h264", "h264", encoded, truth, names, params
    if not args.no_flies:
        for label, load in (("flies", suite.flies_case), ("flies, groups", suite.flies_case),
                            ("pair, groups", suite.pair_case)):
            case = load(args.fly_frames)
            if case is None:
                print(f"({label}: clip not found under {suite.DATA}; skipped)")
                continue
            frames, truth, names = case
            truth = visible(truth, frames[0].shape)
            # One group per fly, as a user tracking two animals gives them.
            p = params.replace(groups=suite.animal_groups(names)) if "groups" in label else params
            yield label, "clip", frames, truth, names, p


def pooled(outcomes):
    """Totals over several outcomes, weighted by point-frames: the share
    flagged, corrections per 1,000, PCK@4 before and after, delta_avg after,
    the share left wrong and unflagged, and how many got worse."""
    n = np.array([o.n for o in outcomes], float)
    w = n / n.sum()
    return dict(
        flagged=float(np.dot(w, [o.flagged for o in outcomes])),
        per_1000=1000.0 * sum(o.corrections for o in outcomes) / n.sum(),
        pck4_auto=float(np.dot(w, [o.auto["within_4"] for o in outcomes])),
        pck4=float(np.dot(w, [o.reviewed["within_4"] for o in outcomes])),
        delta_avg=float(np.dot(w, [o.reviewed["delta_avg"] for o in outcomes])),
        left=float(np.dot(w, [o.left_unflagged for o in outcomes])),
        worse=sum(o.reviewed["within_4"] < o.auto["within_4"] - 1e-12 for o in outcomes))


def as_rows(results):
    """The figure's figures of each outcome: dicts of label, kind, tracker,
    corrections per 1,000 and PCK@4 after review."""
    return [dict(label=label, kind=kind, tracker=tracker, per_1000=float(o.per_1000),
                 pck4=float(o.reviewed["within_4"]))
            for (label, kind, tracker), o in results.items()]


def figure(rows, path):
    """Accuracy after review against corrections, one marker per sequence and
    tracker (``rows`` as :func:`as_rows` gives them)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    colours = {"fantrack": "tab:blue", "klt": "tab:orange", "box-predict": "tab:green"}
    for ax, kinds, title in ((axes[0], ("raw", "h264"), "synthetic runner (report seeds)"),
                             (axes[1], ("clip",), "fly clips")):
        for tracker, colour in colours.items():
            pts = [(r["per_1000"], r["pck4"], r["label"])
                   for r in rows if r["kind"] in kinds and r["tracker"] == tracker]
            if pts:
                x, y, labels = zip(*pts)
                ax.scatter(x, y, s=22, color=colour, label=tracker, alpha=0.8)
                if kinds == ("clip",):       # few points: say which clip each is
                    for xi, yi, text in zip(x, y, labels):
                        ax.annotate(text, (xi, yi), textcoords="offset points", xytext=(4, 4),
                                    fontsize=8, color=colour)
        ax.set_title(title)
        ax.set_xlabel("corrections per 1,000 point-frames")
        ax.set_xscale("symlog", linthresh=1.0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"PCK@{TOLERANCE:g} after review")
    axes[0].legend(loc="lower right")
    fig.suptitle("fantrack reviewed at its flags only; KLT and the box tracker at every frame")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default=",".join(map(str, suite.REPORT_SEEDS)))
    ap.add_argument("--conditions", default=",".join(suite.CONDITIONS))
    ap.add_argument("--trackers", default=",".join(REVIEWED))
    ap.add_argument("--directions", default="forward,backward",
                    help="the re-tracks after a correction: forward,backward or one of them")
    ap.add_argument("--fly-frames", type=int, default=None, help="first N frames of each clip")
    ap.add_argument("--no-mp4", dest="mp4", action="store_false",
                    help="raw frames only (no H.264 copy of each synthetic sequence)")
    ap.add_argument("--no-flies", action="store_true")
    ap.add_argument("--no-suite", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--figure", default=None, help="write the accuracy-against-effort figure")
    ap.add_argument("--rows", default=None, metavar="PATH",
                    help="append each sequence's figure figures to PATH (JSON lines)")
    ap.add_argument("--figure-from", default=None, metavar="PATH[,PATH...]",
                    help="draw --figure from rows saved with --rows, without reviewing")
    ap.add_argument("--last-placed", action="store_true",
                    help="fantrack's reviewer also places every point in the last labelled "
                         "frame first (a keyframe), counted as corrections")
    ap.add_argument("--no-round-trip", dest="round_trip", action="store_false",
                    help="fantrack's runs unchecked by round trips (`fantrack track "
                         "--round-trip 0`)")
    args = ap.parse_args(argv)
    args.seeds = [int(s) for s in args.seeds.split(",")]
    args.conditions = args.conditions.split(",")
    trackers = args.trackers.split(",")
    directions = tuple(args.directions.split(","))
    if args.quick:
        args.seeds, args.conditions = args.seeds[:1], args.conditions[:2]
        args.fly_frames = args.fly_frames or 300
    if args.figure_from:
        rows = [json.loads(line) for path in args.figure_from.split(",")
                for line in open(path) if line.strip()]
        figure(rows, args.figure or "review_effort.png")
        return
    print(f"fantrack {fantrack.__version__}; seeds {args.seeds}; re-tracks {directions}; "
          f"wrong = more than {TOLERANCE:g} px off"
          + ("; fantrack's reviewer places the last frame first" if args.last_placed else "")
          + ("" if args.round_trip else "; no round trips"))
    print("\n" + HEAD)
    print("|" + "|".join("-" * (len(c)) for c in HEAD.split("|")[1:-1]) + "|")
    start = time.time()
    results = {}
    for label, kind, frames, truth, names, params in sequences(args):
        for tracker in trackers:
            if tracker != "fantrack" and params.groups and label.startswith("flies"):
                continue                 # (the peers have no groups: as the row before)
            outcome = review(tracker, frames, truth, names, params, directions,
                             args.last_placed, args.round_trip)
            results[(label, kind, tracker)] = outcome
            print(outcome.row(f"{label}, {tracker}"), flush=True)
    print("\npooled (weighted by point-frames):")
    for kinds, title in ((("raw",), "synthetic, raw"), (("h264",), "synthetic, H.264"),
                         (("clip",), "clips")):
        for tracker in trackers:
            group = [o for (lab, k, t), o in results.items() if k in kinds and t == tracker]
            if group:
                p = pooled(group)
                print(f"  {title:<16} {tracker:<12} flagged {100 * p['flagged']:5.1f}%  "
                      f"corrections/1k {p['per_1000']:6.1f}  PCK@4 {p['pck4_auto']:.3f} -> "
                      f"{p['pck4']:.3f}  delta_avg {p['delta_avg']:.3f}  left unflagged "
                      f"{100 * p['left']:.2f}%  worse after review: {p['worse']} of {len(group)}")
    if args.rows:
        with open(args.rows, "a") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in as_rows(results))
    if args.figure:
        figure(as_rows(results), args.figure)
    print(f"\n({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
