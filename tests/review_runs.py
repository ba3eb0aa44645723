"""Run folders with a known answer for the review tests: a synthetic runner
tracked by `fantrack track`, then one point made to slip from a frame on, as
tracking does on real footage: the ankle 18 px off, reported as tracked with
low confidence."""
import os

import numpy as np

from fantrack import Result, Status, synthetic
from fantrack.cli import main
from fantrack.io.export import write_outputs

SLIP_POINT = "ankle"
SLIP_AT = 24
SLIP_PX = 18.0


def write_init(path, seq):
    with open(path, "w") as fh:
        fh.write("frame,point,x,y\n")
        for t in range(3):
            for j, name in enumerate(seq.names):
                fh.write(f"{t},{name},{seq.points[t, j, 0]},{seq.points[t, j, 1]}\n")


def tracked_run(folder, length=48, seed=4, pictures=False):
    """``folder``/frames.npy and the run ``folder``/run tracked from it; the sequence."""
    seq = synthetic.runner(length=length, seed=seed)
    frames = os.path.join(folder, "frames.npy")
    np.save(frames, seq.frames)
    write_init(os.path.join(folder, "init.csv"), seq)
    run = os.path.join(folder, "run")
    args = ["track", frames, "--init", os.path.join(folder, "init.csv"), "--out", run,
            "--quiet", "--fps", "100"]
    assert main(args + ([] if pictures else ["--no-pictures"])) == 0
    return run, seq


def slipped_run(folder, length=48, seed=4, pictures=False):
    """A tracked run whose ankle slips SLIP_PX to the right from SLIP_AT on
    (written with the run's own files); returns (run folder, sequence)."""
    run, seq = tracked_run(folder, length, seed, pictures)
    result, meta = Result.load(os.path.join(run, "result.npz"))
    j = result.names.index(SLIP_POINT)
    points = result.points.copy()
    points[SLIP_AT:, j] = seq.points[SLIP_AT:, j] + (SLIP_PX, 0.0)
    status = result.status.copy()
    status[SLIP_AT:, j] = Status.TRACKED
    conf = result.confidence.copy()
    conf[SLIP_AT:, j] = 0.2
    conf[:SLIP_AT, j] = np.maximum(conf[:SLIP_AT, j], 0.9)     # only the slip is flagged
    slipped = Result(points, status, result.phi, result.score, result.names, result.params,
                     result.reference_phi, conf)
    import json
    with open(os.path.join(run, "result.json")) as fh:
        info = json.load(fh)
    write_outputs(run, slipped, frames=seq.frames if pictures else None,
                  source=info["input"], fps=100.0, pictures=pictures,
                  extra={"input_path": info["input_path"]})
    return run, seq
