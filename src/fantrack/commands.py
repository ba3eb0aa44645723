"""What each ``fantrack`` command does with its parsed arguments: demo, track,
batch, review, plot (the parser is :mod:`fantrack.cli`)."""
from __future__ import annotations

import os
import sys
import time

from fantrack import synthetic
from fantrack.io.calibration import Calibration
from fantrack.io.export import (OVERLAY_MAX_FPS, frame_times, not_written, prepare_out_dir,
                                run_record, write_frame_pictures, write_lossless_video,
                                write_outputs)
from fantrack.io.figures import save_kinematics_png
from fantrack.io.kinematics_table import kinematics_table, write_kinematics_csv
from fantrack.io.run_folder import check_same_frames, locked
from fantrack.io.sources import open_frames
from fantrack.metrics import accuracy_table, point_errors
from fantrack.progress import Progress
from fantrack.review.flags import flag_summary
from fantrack.result import Result
from fantrack.run import RunOptions, UserError, calibration_of, check_outputs, track_input
from fantrack.tracking.round_trip import ROUND_TRIP_FRAMES, checked_run
from fantrack.tracking.sequence import track

# The command line's own: each takes the parsed arguments; the API is fantrack.track & co.
__all__ = []


def demo(args) -> int:
    if args.frames < 4:
        raise UserError(f"--frames {args.frames}: need at least 4 frames")
    _check_outputs(synthetic.FPS, args, rate_from="the runner")
    with locked(prepare_out_dir(args.out, clean=False)):
        prepare_out_dir(args.out)
        return _demo(args)


def _demo(args):
    seq = synthetic.runner(length=args.frames, seed=args.seed)
    progress = Progress(len(seq.frames), enabled=not args.quiet)
    start = time.perf_counter()
    result = track(seq.frames, seq.points[:3], names=seq.names, progress=progress)
    elapsed = time.perf_counter() - start
    progress.close()
    # Checked as `fantrack track` checks a run, so that review flags the same.
    checking = Progress(len(seq.frames), enabled=not args.quiet, label="checking round trips")
    result = checked_run(result, seq.frames, ROUND_TRIP_FRAMES, checking)
    checking.close()
    errors = point_errors(result.points[3:], seq.points[3:])
    n_pf = (len(seq.frames) - 3) * len(seq.names)
    if not args.quiet:
        print(f"synthetic runner: {len(seq.frames)} frames of {seq.frames.shape[2]}x"
              f"{seq.frames.shape[1]}, seed {args.seed}; tracked from the true joints in "
              f"frames 0-2")
    print(f"{'point':<10} {'<=2px':>7} {'<=4px':>7} {'median px':>10}")
    for name, w2, w4, med in accuracy_table(errors, seq.names):
        print(f"{name:<10} {w2:>7.2f} {w4:>7.2f} {med:>10.2f}")
    # The frames too, losslessly, so that `fantrack review` can open the run.
    video = os.path.join(os.path.abspath(args.out), "input.mkv")
    write_lossless_video(video, seq.frames, seq.fps)
    written = write_outputs(args.out, result, seq.frames, source=f"synthetic runner seed {args.seed}",
                            fps=seq.fps, scale=args.scale, cutoff=args.cutoff, elapsed=elapsed,
                            pictures=not args.no_pictures, max_gap=args.max_gap,
                            extra={"input_path": video}, extra_files=("input.mkv",),
                            calibration=calibration_of(args))
    if not args.quiet:
        print(f"tracking took {elapsed:.2f} s, {elapsed / n_pf * 1e6:.0f} us per point-frame")
        print(flag_summary(result.status, result.confidence, result.points, args.out,
                           result.disagreement, result.reference_phi, result.round_trip))
        print(f"wrote {', '.join(os.path.basename(p) for p in written)} to {args.out}")
        for name, why in not_written(args.out).items():
            print(f"not written: {name}: {why}")
    return 0


def track_command(args) -> int:
    track_input(args.input, args.init, args.out, RunOptions.from_args(args),
                on_lost=getattr(args, "on_lost", None))
    return 0


def _check_outputs(fps, args, rate_from):
    """The kinematics options of ``demo`` and ``plot`` against their frame rate."""
    check_outputs(fps, args.scale, args.cutoff, args.max_gap, rate_from=rate_from)


def batch_command(args) -> int:
    from fantrack.batching import run_batch
    rows = run_batch(args.inputs, args.out, RunOptions.from_args(args), init=args.init,
                     jobs=args.jobs, force=args.force, scheduler=args.scheduler)
    failed = sum(r["status"] == "failed" for r in rows)
    if not args.quiet:
        done = {k: sum(r["status"] == k for r in rows) for k in ("ok", "skipped", "failed")}
        print(f"batch: {done['ok']} tracked, {done['skipped']} skipped (complete already), "
              f"{failed} failed; see {os.path.join(args.out, 'batch.csv')}")
    return 1 if failed else 0


def review(args) -> int:
    from fantrack.review.server import ReviewServer
    from fantrack.review.files import AUTOSAVE
    from fantrack.review.session import ReviewSession
    target = args.target
    if os.path.isdir(target) and os.path.isfile(os.path.join(target, "result.npz")):
        session = ReviewSession.of_run(target, args.video)
    else:
        if args.video is not None:
            raise UserError(f"--video is for a run folder; {target!r} holds no result.npz")
        if os.path.isfile(os.path.join(args.out, "result.npz")):
            raise UserError(f"--out {args.out} holds a run already: `fantrack review "
                            f"{args.out}` reviews it, or give another --out")
        prepare_out_dir(args.out)
        session = ReviewSession.of_input(target, args.out)
    try:
        server = ReviewServer(session, port=args.port)
    except BaseException:
        session.store.close()
        raise
    what = session.run_dir if session.mode == "review" else f"{target} (new run into {args.out})"
    print(f"fantrack review: {what}\n  open {server.url}\n  (Ctrl-C stops the server)",
          flush=True)
    if not args.no_browser:
        import webbrowser
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    job = session.job
    if job is not None and job.state == "running":
        if job.kind in ("save", "writing files"):
            print("fantrack review: finishing the save before stopping ...", file=sys.stderr)
        else:
            job.cancel.set()            # a re-track keeps what it did; tracking stops
        try:
            session.wait()
        except KeyboardInterrupt:
            pass
    session.store.close()
    if session.dirty:
        print(f"fantrack review: stopped with unsaved changes; they are kept in "
              f"{os.path.join(session.run_dir, AUTOSAVE)} and offered back "
              f"when you review this run again", file=sys.stderr)
    else:
        print("fantrack review: stopped", file=sys.stderr)
    return 0


def plot(args) -> int:
    path = args.result
    if os.path.isdir(path):
        path = os.path.join(path, "result.npz")
    if not os.path.isfile(path):
        raise UserError(f"{args.result}: no result.npz there")
    result, meta = Result.load(path)
    out = args.out or os.path.dirname(os.path.abspath(path))
    fps = meta.get("fps")
    _check_outputs(fps, args, rate_from="the saved result")
    # The run's result.json, where it has one: its frame times, the frames it saw.
    info = run_record(os.path.dirname(os.path.abspath(path)))
    with locked(prepare_out_dir(out, clean=False)):
        return _plot(args, result, meta, info, prepare_out_dir(out), fps)


def _plot(args, result, meta, info, out, fps):
    calibration = calibration_of(args)
    if calibration is None and args.scale is None:     # the run's own, where it has one
        calibration = Calibration.from_dict(meta.get("calibration"))
    scale = args.scale if args.scale is not None else (
        meta.get("scale_m_per_px") if calibration is None else None)
    cutoff = args.cutoff if args.cutoff is not None else meta.get("cutoff_hz")
    table = kinematics_table(result, fps=fps, scale=scale, cutoff=cutoff, max_gap=args.max_gap,
                             calibration=calibration, times=frame_times(info, result, fps))
    write_kinematics_csv(os.path.join(out, "kinematics.csv"), table)
    written = ["kinematics.csv"]
    if not args.no_pictures:
        save_kinematics_png(os.path.join(out, "kinematics.png"), table)
        written.append("kinematics.png")
        if args.video:
            source = open_frames(args.video, max_frames=result.n_frames)
            check_same_frames(info, source)
            write_frame_pictures(out, result, source, min(fps or 25.0, OVERLAY_MAX_FPS))
            written += ["overlay.mp4", "trajectories.png"]
    print(f"wrote {', '.join(written)} to {out}")
    return 0

