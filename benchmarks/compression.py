"""How much encoding a sequence to video changes fantrack's accuracy.

    python benchmarks/compression.py                 # report seeds, every condition
    python benchmarks/compression.py --seeds 0,1,2   # the tuning seeds
    python benchmarks/compression.py --codecs mp4v   # OpenCV's MPEG-4 Part 2 only
    python benchmarks/compression.py --crf 18        # H.264 at a higher quality
    python benchmarks/compression.py --klt           # OpenCV's KLT on the same files too

Each synthetic suite condition is written to an .mp4 with OpenCV's ``mp4v``
and (through PyAV, whose wheels bundle FFmpeg) with H.264 (``libx264``, by
default at its own default quality, CRF 23), read back with
``fantrack.io.sources.open_frames`` as a user's video would be, and tracked from
the same true start points as the raw frames.
Prints delta_avg of the raw frames and of each encoding (report seeds never
tuned on), the difference per condition, and the presmoothing each run chose.
"""
from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fantrack  # noqa: E402
import peers  # noqa: E402
from fantrack.metrics import point_errors, summary  # noqa: E402
from fantrack.io.sources import open_frames  # noqa: E402
import suite  # noqa: E402

FPS = 100.0


def write_mp4v(frames, path):
    """Grey frames (T, H, W) uint8 to ``path`` with OpenCV's mp4v encoder."""
    h, w = frames[0].shape
    out = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), FPS, (w, h))
    if not out.isOpened():
        raise RuntimeError("OpenCV cannot write mp4v here")
    for f in frames:
        out.write(cv2.cvtColor(np.asarray(f), cv2.COLOR_GRAY2BGR))
    out.release()


def write_h264(frames, path, crf=23):
    """Grey frames to ``path`` as H.264 (libx264, yuv420p, constant rate factor
    ``crf``: 23 is libx264's default, lower is better) through PyAV."""
    import av
    h, w = frames[0].shape
    with av.open(path, "w") as container:
        stream = container.add_stream("libx264", rate=int(FPS), options={"crf": str(crf)})
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for f in frames:
            frame = av.VideoFrame.from_ndarray(np.asarray(f), format="gray")
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


WRITERS = {"mp4v": write_mp4v, "h264": write_h264}


def tracked_delta_avg(frames, truth, names, tracker="fantrack"):
    """(delta_avg over frames 3.., the presmoothing sigma the run chose; 0 for KLT)."""
    if tracker == "klt":
        points, sigma = peers.klt(frames, truth[:3]), 0.0
    else:
        result = fantrack.track(frames, truth[:3], names=names)
        points, sigma = result.points, result.params.presmooth
    return summary(point_errors(points[3:], truth[3:]))["delta_avg"], sigma


def pooled(runs):
    """Of a list of (delta_avg, sigma) over seeds: their mean delta_avg, and
    the sigmas as "s1/s2/..."."""
    deltas, sigmas = zip(*runs)
    return float(np.mean(deltas)), "/".join(f"{s:g}" for s in sigmas)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default=",".join(map(str, suite.REPORT_SEEDS)))
    ap.add_argument("--conditions", default=",".join(suite.CONDITIONS))
    ap.add_argument("--codecs", default=",".join(WRITERS))
    ap.add_argument("--crf", type=int, default=23, help="H.264's constant rate factor (0-51)")
    ap.add_argument("--klt", action="store_true", help="also OpenCV's KLT (benchmarks/peers.py)")
    args = ap.parse_args(argv)
    if not 0 <= args.crf <= 51:
        ap.error(f"--crf: {args.crf} is not in 0-51")
    seeds = [int(s) for s in args.seeds.split(",")]
    conditions = args.conditions.split(",")
    codecs = args.codecs.split(",")
    for c in codecs:
        if c not in WRITERS:
            ap.error(f"--codecs: {c!r} is not one of {', '.join(WRITERS)}")
    print(f"fantrack {fantrack.__version__}; seeds {seeds}; H.264 CRF {args.crf}; "
          "delta_avg (presmooth sigma chosen)\n")
    writers = dict(WRITERS, h264=functools.partial(write_h264, crf=args.crf))
    trackers = ["fantrack"] + (["klt"] if args.klt else [])
    print("| tracker | condition | raw | " + " | ".join(f"{c} | {c} − raw" for c in codecs) + " |")
    print("|---|---|---|" + "---|---|" * len(codecs))
    worst = {(t, c): 0.0 for t in trackers for c in codecs}
    with tempfile.TemporaryDirectory() as tmp:
        for cond in conditions:
            # (delta_avg, presmoothing sigma) per seed, of each tracker on each input.
            runs = {(t, source): [] for t in trackers for source in ["raw"] + codecs}
            for seed in seeds:
                frames, truth, names = suite.runner_case(cond, seed)
                inputs = {"raw": frames}
                for c in codecs:
                    path = os.path.join(tmp, f"{cond}-{seed}-{c}.mp4")
                    writers[c](frames, path)
                    inputs[c] = list(open_frames(path).grey_frames())
                    if len(inputs[c]) != len(frames):
                        raise RuntimeError(f"{path}: {len(inputs[c])} frames read back of "
                                           f"{len(frames)}")
                for t in trackers:
                    for source, seen in inputs.items():
                        runs[t, source].append(tracked_delta_avg(seen, truth, names, t))
            for t in trackers:
                raw, raw_sigmas = pooled(runs[t, "raw"])
                cells = [f"{raw:.3f} ({raw_sigmas})"]
                for c in codecs:
                    coded, sigmas = pooled(runs[t, c])
                    worst[t, c] = max(worst[t, c], abs(coded - raw))
                    cells += [f"{coded:.3f} ({sigmas})", f"{coded - raw:+.3f}"]
                print(f"| {t} | {cond} | " + " | ".join(cells) + " |", flush=True)
    print()
    for (t, c), w in worst.items():
        print(f"{t}, {c}: largest |encoded − raw| over the conditions {w:.3f}")


if __name__ == "__main__":
    main()
