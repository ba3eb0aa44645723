"""Sequences and trackers of the benchmark suite (used by accuracy.py, the speed
benchmarks and a small slice in the tests)."""
from __future__ import annotations

import csv
import os
import pathlib

import cv2
import numpy as np

import fantrack
from fantrack import synthetic
from fantrack.metrics import point_errors, summary

import peers

#: Synthetic conditions a user meets: name -> runner options (120 frames unless set).
CONDITIONS = {
    "plain": dict(clutter=False),
    "clutter": dict(),
    "noise": dict(noise=12.0),
    "light": dict(illumination=0.3),
    "pan": dict(pan=1.0),
    "blur": dict(blur=0.8),
    "small": dict(figure_height=70.0),
    "low-contrast": dict(contrast=0.4),
    "long": dict(length=600),
}
#: Seeds the defaults were tuned on, and seeds kept apart for reporting.
TUNE_SEEDS = (0, 1, 2)
REPORT_SEEDS = (10, 11, 12)

#: The real clips (SLEAP's example data, never copied into the repository):
#: the folder FANTRACK_DATA names, by default ``shared/data`` beside the checkout.
DATA = pathlib.Path(os.environ.get("FANTRACK_DATA") or
                    pathlib.Path(__file__).resolve().parents[2] / "shared" / "data")
FLIES = DATA / "sleap_flies"
#: The second, harder clip: a model's predictions as pseudo ground truth.
PAIR = DATA / "sleap_centered_pair"

REACH = 12            # box trackers: the same reach as fantrack's V_max


def runner_case(condition, seed):
    opts = dict(length=120, seed=seed)
    opts.update(CONDITIONS[condition])
    seq = synthetic.runner(**opts)
    return list(seq.frames), seq.points, seq.names


def flies_case(max_frames=None):
    """The fly clip: grey frames, truth (T, J, 2) with NaN where unlabelled, names.

    Points are those labelled in each of frames 0-2 (the hand-placed ones).
    Returns None when the clips are not there (see DATA).
    """
    return _clip_case(FLIES / "clip.mp4", FLIES / "gt_13node.csv", "track_name", max_frames)


def pair_case(max_frames=None):
    """The second fly clip (two flies touching and turning), the same way; its
    'truth' is a pose model's predictions."""
    return _clip_case(PAIR / "clip.mp4", PAIR / "predictions_24node.csv", "track_id", max_frames)


def animal_groups(names):
    """One group per animal of a clip: the points whose names share the part
    before the first '_' (``female_head``, ``female_thorax``, ...)."""
    animals = sorted({n.split("_")[0] for n in names})
    return tuple(tuple(n for n in names if n.split("_")[0] == a) for a in animals)


def _clip_case(video, labels, track_column, max_frames):
    if not video.exists():
        return None
    rows = list(csv.DictReader(open(labels)))
    names = sorted({f"{r[track_column]}_{r['node']}" for r in rows})
    cap = cv2.VideoCapture(str(video))
    frames = []
    while max_frames is None or len(frames) < max_frames:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
    truth = np.full((len(frames), len(names), 2), np.nan)
    index = {n: j for j, n in enumerate(names)}
    for r in rows:
        t = int(r["frame"])
        if t < len(frames) and r["x"]:
            truth[t, index[f"{r[track_column]}_{r['node']}"]] = (float(r["x"]), float(r["y"]))
    keep = np.all(np.isfinite(truth[:3]).all(axis=-1), axis=0)
    return frames, truth[:, keep], tuple(n for n, k in zip(names, keep) if k)


class SimulatedUser:
    """An ``on_lost`` that answers with the true position and counts its calls."""

    def __init__(self, truth, names):
        self.truth = truth
        self.index = {n: j for j, n in enumerate(names)}
        self.calls = 0

    def __call__(self, event):
        p = self.truth[event.frame_index, self.index[event.point_name]]
        if not np.all(np.isfinite(p)):
            return None
        self.calls += 1
        return p


def run_tracker(name, frames, truth, names, params=None):
    """Positions (T, J, 2) from tracker ``name`` and the number of interventions.

    The box trackers use fantrack's window (2u+1 = 2 * params.u + 1).
    """
    init = truth[:3]
    half = (params or fantrack.Params()).u
    if name == "klt":
        return peers.klt(frames, init), 0
    if name == "box-last":
        return peers.box_tracker(frames, init, REACH, half, predict=False), 0
    if name == "box-predict":
        return peers.box_tracker(frames, init, REACH, half, predict=True), 0
    if name == "fantrack":
        r = fantrack.track(frames, init, params=params, names=names)
        return r.points, 0
    if name == "fantrack-ncc":
        p = (params or fantrack.Params()).replace(w1=0.0, w2=0.0, w3=1.0)
        return fantrack.track(frames, init, params=p, names=names).points, 0
    if name == "fantrack+user":
        # The defaults: the tracker asks when a point is lost or doubtful.
        p = params or fantrack.Params()
        user = SimulatedUser(truth, names)
        r = fantrack.track(frames, init, params=p, names=names, on_lost=user)
        return r.points, user.calls
    raise ValueError(f"unknown tracker {name!r}")


TRACKERS = ("klt", "box-last", "box-predict", "fantrack-ncc", "fantrack", "fantrack+user")


def evaluate(name, frames, truth, names, params=None):
    pts, calls = run_tracker(name, frames, truth, names, params)
    err = point_errors(pts[3:], truth[3:])
    out = summary(err)
    out["calls"] = calls
    out["calls_per_1000"] = 1000.0 * calls / max(out["n"], 1)
    return out, err
