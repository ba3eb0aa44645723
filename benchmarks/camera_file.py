"""Tracking from a high-speed camera file against reading it alone.

Writes a Photron file (``.cih`` + ``.mraw``, 16 bit, 512x512 by default,
10,000 frames: 5.2 GB) of a textured scene moving a few pixels a frame, then
in a fresh process reads every frame, and tracks seven points through every
frame, alternately (the fastest of --repeats runs of each counts); prints the
seconds, frames per second, their ratio and the process's peak resident memory.

    python benchmarks/camera_file.py [--frames 10000] [--size 512] [--keep DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

MEASURE = r"""
import json, resource, sys, time
import fantrack
from fantrack.io.sources import open_frames
path, init, repeats = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3])
source = open_frames(path)
best = {"read": float("inf"), "track": float("inf")}
for _ in range(repeats):            # alternately, so that both meet the same cache
    start = time.perf_counter()
    n = sum(1 for _ in source.grey_frames())
    best["read"] = min(best["read"], time.perf_counter() - start)
    start = time.perf_counter()
    tracked = fantrack.track(source.grey_frames(), init).n_frames
    best["track"] = min(best["track"], time.perf_counter() - start)
assert n == tracked
print(json.dumps({"frames": n, **best,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def write_file(folder, n_frames, size, rate=5000):
    """A 16-bit Photron file of a smooth texture drifting and swaying; its
    header's path and the seven start points."""
    import cv2
    rng = np.random.default_rng(0)
    big = cv2.GaussianBlur(rng.uniform(0, 1, (size + 64, size + 64)), (0, 0), 3.0)
    big = ((big - big.min()) / (big.max() - big.min()) * 60000 + 2000).astype(np.uint16)
    with open(os.path.join(folder, "run.mraw"), "wb") as fh:
        for t in range(n_frames):
            dx = int(round(16 + 12 * np.sin(t / 40.0)))
            dy = int(round(16 + 8 * np.cos(t / 55.0)))
            big[dy:dy + size, dx:dx + size].astype("<u2").tofile(fh)
    with open(os.path.join(folder, "run.cih"), "w") as fh:
        fh.write(f"Record Rate(fps) : {rate}\nTotal Frame : {n_frames}\nStart Frame : 0\n"
                 f"Image Width : {size}\nImage Height : {size}\nColor Type : Mono\n"
                 f"Color Bit : 16\nEffectiveBit Depth : 16\nFile Format : MRaw\n")
    centre = size / 2
    init = [[centre + 60 * np.cos(a), centre + 60 * np.sin(a)]
            for a in np.linspace(0, 2 * np.pi, 7, endpoint=False)]
    return os.path.join(folder, "run.cih"), init


def measure(path, init, repeats):
    argv = [sys.executable, "-c", MEASURE, path, json.dumps(init), str(repeats)]
    return json.loads(subprocess.run(argv, check=True, capture_output=True, text=True).stdout)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3, help="runs of each; the fastest counts")
    ap.add_argument("--keep", default=None, help="write the file here and keep it")
    args = ap.parse_args(argv)
    folder = args.keep or tempfile.mkdtemp(prefix="fantrack-camera-")
    os.makedirs(folder, exist_ok=True)
    start = time.perf_counter()
    path, init = write_file(folder, args.frames, args.size)
    gb = args.frames * args.size * args.size * 2 / 1e9
    print(f"wrote {args.frames} frames of {args.size}x{args.size} at 16 bit ({gb:.1f} GB) in "
          f"{time.perf_counter() - start:.0f} s: {path}")
    try:
        got = measure(path, init, args.repeats)
        for what, label in (("read", "reading the file alone"), ("track", "tracking 7 points")):
            print(f"{label:<24} {got[what]:7.2f} s  {got['frames'] / got[what]:8.0f} frames/s")
        print(f"tracking / reading: {got['track'] / got['read']:.2f}x; peak resident memory of "
              f"the process that did both: {got['peak_mb']:.0f} MB")
    finally:
        if args.keep is None:
            for name in ("run.mraw", "run.cih"):
                os.unlink(os.path.join(folder, name))
            os.rmdir(folder)


if __name__ == "__main__":
    main()
