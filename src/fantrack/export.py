"""Files a run writes: points, arrays, metadata, DeepLabCut-style CSV, kinematics, pictures."""
from __future__ import annotations

import csv
import glob
import json
import math
import os
import shutil
from dataclasses import dataclass, field

import numpy as np

from . import ecosystem
from ._atomic import atomic_open, atomic_path
from .figures import figure_frames, save_kinematics_png, save_trajectories_png, write_overlay
from .kinematics import (DEFAULT_ANGLES, butterworth_lowpass, derivatives, fill_gaps,
                         joint_angle, residual_cutoff)
from .result import csv_number
from .status import Status

__all__ = ["KinematicsTable", "kinematics_table", "write_dlc_csv", "write_kinematics_csv",
           "write_frame_pictures", "write_outputs", "dlc_likelihood", "check_output_options",
           "prepare_out_dir", "OUTPUT_FILES", "OVERLAY_MAX_FPS", "STORE_PREFIX"]

#: Every file a run may write into its output folder.
OUTPUT_FILES = ("points.csv", "result.npz", "points_dlc.csv", "points_dlc.h5",
                "points.analysis.h5", "points.nwb", "kinematics.csv", "kinematics.png", "overlay.mp4",
                "trajectories.png", "edits.csv", "input.mkv", "result.json")
#: The overlay video plays at the footage's frame rate up to this; faster
#: (high-speed) footage is shown slowed down to it. Kinematics use the true rate.
OVERLAY_MAX_FPS = 240.0
#: Hidden folder in ``--out`` the frames of a running run stream to (its pid follows).
STORE_PREFIX = ".frames-"
#: Frame rates above this are taken for a typing error (the fastest cameras
#: record a few million frames per second).
MAX_FPS = 1e7


def check_output_options(fps=None, scale=None, cutoff=None, max_gap=0):
    """Raise ValueError, naming the option, unless the frame rate (Hz), scale
    (m/px), low-pass cut-off (Hz, or 'auto') and the longest gap to fill
    (frames) can be used for kinematics; called before anything is tracked
    or written.

    Examples
    --------
    >>> check_output_options(fps=100.0, scale=0.002, cutoff=12.0)
    >>> check_output_options(fps=100.0, cutoff=50.0)
    Traceback (most recent call last):
    ...
    ValueError: cutoff=50 Hz is too high for 100 frames/s: it must be below the Nyquist frequency, 50 Hz
    """
    for name, value in (("fps", fps), ("scale", scale), ("cutoff", cutoff)):
        if value is None or (name == "cutoff" and value == "auto"):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}={value!r} must be a finite positive number")
    if isinstance(max_gap, bool) or not isinstance(max_gap, int) or max_gap < 0:
        raise ValueError(f"max_gap={max_gap!r} must be a whole number of frames, 0 or more")
    if fps is not None and fps > MAX_FPS:
        raise ValueError(f"fps={fps:g} is more than {MAX_FPS:g} frames per second")
    if cutoff is not None:
        if fps is None:
            raise ValueError("a low-pass cutoff in Hz needs the frame rate: give fps")
        if cutoff != "auto" and cutoff >= fps / 2:
            raise ValueError(f"cutoff={cutoff:g} Hz is too high for {fps:g} frames/s: it must "
                             f"be below the Nyquist frequency, {fps / 2:g} Hz")
    if scale is not None and fps is None:
        raise ValueError("a scale in m/px gives m/s only with the frame rate: give fps too")


def prepare_out_dir(out_dir):
    """Make ``out_dir`` ready for a run's files before the run starts: create
    it, prove it writable, and remove what killed runs left there (hidden
    ``.part`` files of fantrack's outputs, and the frames they streamed to a
    hidden ``.frames-<pid>`` folder). Raises OSError naming the folder.

    Examples
    --------
    >>> import os, tempfile
    >>> out = os.path.join(tempfile.mkdtemp(), "run")
    >>> prepare_out_dir(out) == os.path.abspath(out), os.path.isdir(out)
    (True, True)
    """
    out_dir = os.path.abspath(os.fspath(out_dir))
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise OSError(f"--out {out_dir}: exists and is not a folder")
    try:
        os.makedirs(out_dir, exist_ok=True)
        probe = os.path.join(out_dir, f".fantrack-write-test-{os.getpid()}")
        with open(probe, "w"):
            pass
        os.unlink(probe)
    except OSError as exc:
        raise OSError(f"--out {out_dir}: cannot write there ({exc.strerror or exc})") from None
    for name in OUTPUT_FILES:
        base, ext = os.path.splitext(name)
        for stale in glob.glob(os.path.join(glob.escape(out_dir), f".{base}-*.part{ext}")):
            try:
                os.unlink(stale)
            except OSError:
                pass        # another run's file in use, or gone already
    for stale in glob.glob(os.path.join(glob.escape(out_dir), f"{STORE_PREFIX}*")):
        pid = os.path.basename(stale)[len(STORE_PREFIX):]
        if pid.isdigit() and not _running(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)     # a killed run's streamed frames
    return out_dir


def _running(pid):
    """Whether another process ``pid`` runs (a run still streaming its frames);
    this process's own folder is from a run that has ended."""
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass
class KinematicsTable:
    """Per-frame kinematics of every point (see :func:`kinematics_table`).

    Arrays are (T, J) or (T, J, 2); NaN wherever a point has no measured
    position (not tracked, lost, out of frame, or only predicted) or a
    neighbouring frame is missing, unless a short gap was filled
    (``interpolated``, (T, J) bool). ``cutoff`` is the low-pass cut-off used
    (Hz), chosen by residual analysis where ``cutoff_chosen``.

    Examples
    --------
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=10, seed=2)
    >>> table = kinematics_table(track(seq.frames, seq.points[:3], names=seq.names), fps=100.0)
    >>> table.speed.shape, table.speed_unit, sorted(table.angles)
    ((10, 7), 'px/s', ['elbow', 'hip', 'knee'])
    """

    names: tuple
    frame: np.ndarray
    time: np.ndarray
    time_unit: str
    positions: np.ndarray
    velocity: np.ndarray
    speed: np.ndarray
    acceleration_vector: np.ndarray
    acceleration: np.ndarray
    speed_unit: str
    acceleration_unit: str
    angles: dict = field(default_factory=dict)
    cutoff: float | None = None
    interpolated: np.ndarray = None
    cutoff_chosen: bool = False


def measured_positions(result):
    """Positions a person or the matcher placed; predictions and losses become NaN."""
    measured = np.isin(result.status, [Status.MANUAL, Status.TRACKED, Status.CORRECTED,
                                       Status.RECOVERED])
    return np.where(measured[..., None], result.points, np.nan)


def kinematics_table(result, fps=None, scale=None, cutoff=None, max_gap=0):
    """Velocity, acceleration and joint angles of a result.

    Parameters
    ----------
    result : Result
    fps : float, optional
        Frames per second; needed for per-second units and for ``cutoff``.
    scale : float, optional
        Metres per pixel; with ``fps`` gives m/s and m/s^2.
    cutoff : float, optional
        Zero-lag Butterworth low-pass cut-off in Hz applied to the positions
        first (requires ``fps``).

    Examples
    --------
    >>> from fantrack import Params, Result, Status
    >>> pts = np.array([[[0.0, 0.0]], [[2.0, 0.0]], [[4.0, 0.0]], [[6.0, 0.0]]])
    >>> r = Result(pts, np.full((4, 1), Status.TRACKED, np.int8), np.ones((4, 1)),
    ...            np.ones((4, 1)), ("p0",), Params())
    >>> kinematics_table(r, fps=10.0).speed[:, 0].tolist()
    [nan, 20.0, 20.0, nan]
    """
    if cutoff is not None and fps is None:
        raise ValueError("a low-pass cutoff in Hz needs the frame rate: give fps")
    if scale is not None and fps is None:
        raise ValueError("a scale in m/px gives m/s only with the frame rate: give fps too")
    pos = measured_positions(result)
    interpolated = np.zeros(result.status.shape, dtype=bool)
    if max_gap > 0:
        pos, interpolated = fill_gaps(pos, max_gap)
    chosen = cutoff == "auto"
    if chosen:
        flat = pos.reshape(len(pos), -1)
        cutoff = residual_cutoff(flat, fps)[0] if np.isfinite(flat).any() else None
    if cutoff is not None:
        pos = butterworth_lowpass(pos.reshape(len(pos), -1), cutoff, fps).reshape(pos.shape)
    vel, acc = derivatives(pos, fps=fps, scale=scale)
    if fps is None:
        units = ("px/frame", "px/frame^2")
    elif scale is None:
        units = ("px/s", "px/s^2")
    else:
        units = ("m/s", "m/s^2")
    frames = np.arange(result.n_frames)
    index = {n: j for j, n in enumerate(result.names)}
    angles = {}
    for name, (a, b, c) in DEFAULT_ANGLES:
        if a in index and b in index and c in index:
            angles[name] = joint_angle(pos[:, index[a]], pos[:, index[b]], pos[:, index[c]])
    return KinematicsTable(
        names=result.names, frame=frames,
        time=frames / fps if fps else frames.astype(float),
        time_unit="time (s)" if fps else "frame",
        positions=pos, velocity=vel, speed=np.hypot(vel[..., 0], vel[..., 1]),
        acceleration_vector=acc, acceleration=np.hypot(acc[..., 0], acc[..., 1]),
        speed_unit=units[0], acceleration_unit=units[1], angles=angles, cutoff=cutoff,
        interpolated=interpolated, cutoff_chosen=chosen)


def write_kinematics_csv(path, table):
    """One row per frame: time, then per point x, y, vx, vy, speed, ax, ay, |a|,
    then the joint angles; units in the column names, empty fields in gaps.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import Params, Result, Status
    >>> r = Result(np.zeros((3, 1, 2)), np.zeros((3, 1), np.int8), np.ones((3, 1)),
    ...            np.ones((3, 1)), ("p0",), Params())
    >>> path = os.path.join(tempfile.mkdtemp(), "kinematics.csv")
    >>> write_kinematics_csv(path, kinematics_table(r))
    >>> open(path).readline().split(",")[:3]
    ['frame', 'p0_x[px]', 'p0_y[px]']
    """
    v, a = table.speed_unit, table.acceleration_unit
    header = ["frame"] + (["time[s]"] if table.time_unit.startswith("time") else [])
    for n in table.names:
        header += [f"{n}_x[px]", f"{n}_y[px]", f"{n}_vx[{v}]", f"{n}_vy[{v}]", f"{n}_speed[{v}]",
                   f"{n}_ax[{a}]", f"{n}_ay[{a}]", f"{n}_acceleration[{a}]", f"{n}_interpolated"]
    header += [f"{name}_angle[deg]" for name in table.angles]
    filled = (table.interpolated if table.interpolated is not None
              else np.zeros(table.speed.shape, dtype=bool))
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for t in range(len(table.frame)):
            row = [t] + ([csv_number(table.time[t])] if "time[s]" in header else [])
            for j in range(len(table.names)):
                p, vel, acc = table.positions[t, j], table.velocity[t, j], table.acceleration_vector[t, j]
                row += [csv_number(p[0]), csv_number(p[1]), csv_number(vel[0]), csv_number(vel[1]),
                        csv_number(table.speed[t, j]), csv_number(acc[0]), csv_number(acc[1]),
                        csv_number(table.acceleration[t, j]), int(filled[t, j])]
            row += [csv_number(values[t]) for values in table.angles.values()]
            writer.writerow(row)


def dlc_likelihood(result):
    """(T, J) likelihood for DeepLabCut-style files: the result's confidence,
    so 1 where placed by hand and 0 where there is no position.

    Examples
    --------
    >>> from fantrack import Params, Result, Status
    >>> status = np.array([[Status.MANUAL, Status.TRACKED, Status.LOST]], np.int8)
    >>> r = Result(np.zeros((1, 3, 2)), status, np.array([[np.nan, 0.8, np.nan]]),
    ...            np.zeros((1, 3)), ("a", "b", "c"), Params(), np.array([[np.nan, 0.95, np.nan]]))
    >>> like = dlc_likelihood(r)
    >>> float(like[0, 0]), bool(0 < like[0, 1] < 1), float(like[0, 2])
    (1.0, True, 0.0)
    """
    no_position = np.isnan(result.points).any(axis=-1)
    return np.where(no_position, 0.0, result.confidence)


def write_dlc_csv(path, result, scorer="fantrack"):
    """DeepLabCut's CSV layout: header rows scorer / bodyparts / coords, then one
    row per frame with x, y, likelihood per point (empty x, y without position).

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((2, 1, 2)), np.zeros((2, 1), np.int8), np.ones((2, 1)),
    ...            np.ones((2, 1)), ("head",), Params())
    >>> path = os.path.join(tempfile.mkdtemp(), "points_dlc.csv")
    >>> write_dlc_csv(path, r)
    >>> [line.split(",")[:2] for line in open(path).read().split()[:3]]
    [['scorer', 'fantrack'], ['bodyparts', 'head'], ['coords', 'x']]
    """
    like = dlc_likelihood(result)
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["scorer"] + [scorer] * (3 * len(result.names)))
        writer.writerow(["bodyparts"] + [n for n in result.names for _ in range(3)])
        writer.writerow(["coords"] + ["x", "y", "likelihood"] * len(result.names))
        for t in range(result.n_frames):
            row = [t]
            for j in range(len(result.names)):
                x, y = result.points[t, j]
                row += [csv_number(x), csv_number(y), csv_number(like[t, j])]
            writer.writerow(row)


def write_lossless_video(path, frames, fps):
    """Write grey uint8 ``frames`` (T, H, W) to ``path`` as FFV1 in Matroska:
    lossless, so that reading it back gives exactly these frames (the demo's
    input, for ``fantrack review``). Written atomically.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack.sources import open_frames
    >>> frames = np.random.default_rng(0).integers(0, 255, (3, 16, 24), np.uint8)
    >>> path = os.path.join(tempfile.mkdtemp(), "input.mkv")
    >>> write_lossless_video(path, frames, 100.0)
    >>> all(np.array_equal(a, b) for a, b in zip(open_frames(path).grey_frames(), frames))
    True
    """
    import av
    from fractions import Fraction
    with atomic_path(path) as tmp:
        with av.open(tmp, "w", format="matroska") as container:
            stream = container.add_stream("ffv1", rate=Fraction(fps).limit_denominator(1001))
            stream.height, stream.width = frames.shape[1:3]
            stream.pix_fmt = "gray"
            for frame in frames:
                for packet in stream.encode(av.VideoFrame.from_ndarray(
                        np.ascontiguousarray(frame), format="gray")):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)


def write_frame_pictures(out_dir, result, frames, fps):
    """overlay.mp4 and trajectories.png from one pass over the input frames.

    Returns their paths; raises ValueError when ``frames`` ends before the
    frames that trajectories.png shows.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=6, seed=1)
    >>> out = tempfile.mkdtemp()
    >>> paths = write_frame_pictures(out, track(seq.frames, seq.points[:3]), seq.frames, 25.0)
    >>> [os.path.basename(p) for p in paths]
    ['overlay.mp4', 'trajectories.png']
    """
    wanted = set(figure_frames(result.n_frames))
    kept = {}

    missing = set()

    def tap():
        for t, f in enumerate(frames):
            if t in wanted:
                if f is None:
                    missing.add(t)      # a frame the input lacks
                else:
                    kept[t] = np.array(f)   # the reader may reuse its buffer
            yield f

    overlay = os.path.join(out_dir, "overlay.mp4")
    write_overlay(overlay, result, tap(), fps=fps)
    if missing and kept:
        blank = np.zeros_like(next(iter(kept.values())))
        kept.update((t, blank) for t in missing)     # shown black, its points have no position
    if len(kept) < len(wanted):
        raise ValueError(f"the frames end before frame {max(wanted)}, which the result has; "
                         f"is this the input of that run?")
    trajectories = os.path.join(out_dir, "trajectories.png")
    save_trajectories_png(trajectories, result, kept)
    return [overlay, trajectories]


def write_outputs(out_dir, result, frames, *, source, fps=None, scale=None, cutoff=None,
                  video_fps=None, elapsed=None, extra=None, pictures=True, max_gap=0,
                  extra_files=()):
    """Write every output file of a run into ``out_dir``; returns their paths.

    Parameters
    ----------
    frames : iterable of ndarray or None
        The input frames again (for the overlay video and trajectories.png);
        None writes no pictures of frames.
    source : str
        Description of the input, for result.json.
    fps, scale, cutoff : float, optional
        Frame rate (Hz: the capture rate), metres per pixel and low-pass
        cut-off (Hz, or 'auto' for residual analysis) for kinematics,
        checked (:func:`check_output_options`) before anything is written.
    video_fps : float, optional
        Frame rate of the overlay video (the file's own); defaults to
        ``fps``; at most OVERLAY_MAX_FPS; 25 without either.
    max_gap : int
        Kinematics fill gaps of up to this many frames (``fill_gaps``).
    extra_files : sequence of str
        Names of files of the run the caller wrote into ``out_dir`` itself
        (``edits.csv`` of a review), listed in result.json with the others.

    Files an earlier run wrote into ``out_dir`` (listed in its result.json)
    that this run does not write are removed, so that the folder never mixes
    two runs.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((3, 1, 2)), np.zeros((3, 1), np.int8), np.ones((3, 1)),
    ...            np.ones((3, 1)), ("p0",), Params())
    >>> paths = write_outputs(tempfile.mkdtemp(), r, None, source="by hand", pictures=False)
    >>> sorted(os.path.basename(p) for p in paths)    # with the formats extra installed
    ['kinematics.csv', 'points.analysis.h5', 'points.csv', 'points.nwb', 'points_dlc.csv', 'points_dlc.h5', 'result.json', 'result.npz']
    """
    check_output_options(fps, scale, cutoff, max_gap)
    out_dir = prepare_out_dir(out_dir)
    path = lambda name: os.path.join(out_dir, name)
    earlier = _files_of_earlier_run(path("result.json"))
    written = []
    result.to_csv(path("points.csv"))
    written.append(path("points.csv"))
    table = kinematics_table(result, fps=fps, scale=scale, cutoff=cutoff, max_gap=max_gap)
    meta = {"input": source, "fps": fps, "scale_m_per_px": scale, "cutoff_hz": table.cutoff,
            "cutoff_chosen_by_residual_analysis": table.cutoff_chosen, "max_gap": max_gap,
            "interpolated_point_frames": int(np.count_nonzero(table.interpolated))}
    result.save(path("result.npz"), **meta)
    written.append(path("result.npz"))
    write_dlc_csv(path("points_dlc.csv"), result)
    written.append(path("points_dlc.csv"))
    not_written = {}
    video = (extra or {}).get("input_path", source)      # the input's path where known
    for name, write in (("points_dlc.h5", lambda p: ecosystem.write_dlc_h5(p, result)),
                        ("points.analysis.h5",
                         lambda p: ecosystem.write_sleap_analysis_h5(p, result, video)),
                        ("points.nwb", lambda p: ecosystem.write_nwb(
                            p, result, video, fps, result.params.links))):
        missing = ecosystem.missing_libraries(name)
        if missing:
            not_written[name] = (f"needs {', '.join(missing)}: pip install "
                                 f"\"fantrack[{ecosystem.EXTRAS[name]}]\"")
            continue
        write(path(name))
        written.append(path(name))
    write_kinematics_csv(path("kinematics.csv"), table)
    written.append(path("kinematics.csv"))
    if pictures:
        save_kinematics_png(path("kinematics.png"), table)
        written.append(path("kinematics.png"))
        if frames is not None:
            written += write_frame_pictures(out_dir, result, frames,
                                            min(video_fps or fps or 25.0, OVERLAY_MAX_FPS))
    from . import __version__
    info = dict(meta, complete=True, fantrack_version=__version__, frames=int(result.n_frames),
                points=list(result.names), params=result.params.to_dict(),
                status_counts=result.counts(),
                status_counts_per_point={
                    n: {s.label: int(np.count_nonzero(result.status[:, j] == s)) for s in Status}
                    for j, n in enumerate(result.names)},
                elapsed_s=elapsed, files=[os.path.basename(p) for p in written] + list(extra_files)
                + ["result.json"],
                not_written=not_written)
    if extra:
        info.update(extra)
    with atomic_open(path("result.json"), "w") as fh:
        json.dump(info, fh, indent=2)
    written.append(path("result.json"))
    for name in earlier - {os.path.basename(p) for p in written} - set(extra_files):
        if os.path.realpath(path(name)) == os.path.realpath(os.fspath(video)):
            continue        # the input of this very run (a demo's input.mkv tracked again)
        try:
            os.unlink(path(name))
        except FileNotFoundError:
            pass
    return written


def _files_of_earlier_run(result_json):
    """fantrack's own outputs that an earlier run's result.json lists."""
    try:
        with open(result_json) as fh:
            files = json.load(fh).get("files", [])
    except (OSError, ValueError, AttributeError):
        return set()
    return {f for f in files if isinstance(f, str) and f in OUTPUT_FILES}

