"""The files of a run's folder: checked options, the folder made ready, every output written."""
from __future__ import annotations

import glob
import json
import math
import os
import shutil

import numpy as np

from fantrack.io import ecosystem
from fantrack.io.dlc import write_dlc_csv
from fantrack._atomic import atomic_open, atomic_path, uninterrupted
from fantrack._version import __version__
from fantrack.io.figures import figure_frames, save_kinematics_png, save_trajectories_png
from fantrack.io.overlay import write_overlay
from fantrack.io.kinematics_table import kinematics_table, write_kinematics_csv
from fantrack.status import Status

__all__ = ["write_frame_pictures", "write_outputs", "check_output_options", "not_written",
           "run_record", "frame_times",
           "prepare_out_dir", "OUTPUT_FILES", "WRITTEN_KEYS", "OVERLAY_MAX_FPS", "STORE_PREFIX"]

#: Every file a run may write into its output folder.
OUTPUT_FILES = ("points.csv", "result.npz", "points_dlc.csv", "points_dlc.h5",
                "points.analysis.h5", "points.nwb", "kinematics.csv", "kinematics.png", "overlay.mp4",
                "trajectories.png", "edits.csv", "input.mkv", "result.json")
#: The overlay video plays at the footage's frame rate up to this; faster
#: (high-speed) footage is shown slowed down to it. Kinematics use the true rate.
OVERLAY_MAX_FPS = 240.0
#: Hidden folder in ``--out`` the frames of a running run stream to (its pid follows).
STORE_PREFIX = ".frames-"
#: The keys of result.json that :func:`write_outputs` writes itself; the
#: others are its caller's (``extra``), which a rewrite of the run carries over.
WRITTEN_KEYS = frozenset({
    "input", "fps", "scale_m_per_px", "calibration", "cutoff_hz", "cutoff_chosen_by_residual_analysis",
    "max_gap", "interpolated_point_frames", "complete", "fantrack_version", "frames", "points",
    "params", "status_counts", "status_counts_per_point", "elapsed_s", "files", "not_written"})
#: Frame rates above this are taken for a typing error (the fastest cameras
#: record a few million frames per second).
MAX_FPS = 1e7
#: And below this (a frame every 11.6 days; slower time-lapses are days, not
#: rates, and their kinematics' filters would not be defined).
MIN_FPS = 1e-6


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
    if fps is not None and fps < MIN_FPS:
        raise ValueError(f"fps={fps:g} is less than {MIN_FPS:g} frames per second")
    if cutoff is not None:
        if fps is None:
            raise ValueError("a low-pass cutoff in Hz needs the frame rate: give fps")
        if cutoff != "auto" and cutoff >= fps / 2:
            raise ValueError(f"cutoff={cutoff:g} Hz is too high for {fps:g} frames/s: it must "
                             f"be below the Nyquist frequency, {fps / 2:g} Hz")
    if scale is not None and fps is None:
        raise ValueError("a scale in m/px gives m/s only with the frame rate: give fps too")


def prepare_out_dir(out_dir, clean=True):
    """Make ``out_dir`` ready for a run's files before the run starts: create
    it, prove it writable, and (with ``clean``, by the holder of its lock,
    :func:`fantrack.io.run_folder.locked`) remove what killed runs left there
    (hidden ``.part`` files of fantrack's outputs, and the frames they streamed
    to a hidden ``.frames-<pid>`` folder). Raises OSError naming the folder.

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
    if not clean:
        return out_dir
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


def write_lossless_video(path, frames, fps):
    """Write grey uint8 ``frames`` (T, H, W) to ``path`` as FFV1 in Matroska:
    lossless, so that reading it back gives exactly these frames (the demo's
    input, for ``fantrack review``). Written atomically.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack.io.sources import open_frames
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


def write_frame_pictures(out_dir, result, frames, fps, progress=None):
    """overlay.mp4 and trajectories.png from one pass over the input frames
    (``progress`` called with the frames written).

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
    with atomic_path(overlay) as tmp:      # under its name only when the frames were enough
        write_overlay(tmp, result, tap(), fps=fps, progress=progress)
        if missing and kept:
            blank = np.zeros_like(next(iter(kept.values())))
            kept.update((t, blank) for t in missing)  # shown black, its points have no position
        if len(kept) < len(wanted):
            raise ValueError(f"the frames end before frame {max(wanted)}, which the result "
                             f"has; is this the input of that run?")
    trajectories = os.path.join(out_dir, "trajectories.png")
    save_trajectories_png(trajectories, result, kept)
    return [overlay, trajectories]


def write_outputs(out_dir, result, frames, *, source, fps=None, scale=None, cutoff=None,
                  video_fps=None, elapsed=None, extra=None, pictures=True, max_gap=0,
                  extra_files=(), progress=None, calibration=None):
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
    progress : callable, optional
        Called with the frames of the overlay video written so far.
    calibration : Calibration, optional
        Kinematics in its lab frame (mm with a scale bar), recorded in
        result.json as ``calibration``.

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
    >>> sorted(os.path.basename(p) for p in paths if not p.endswith((".h5", ".nwb")))
    ['kinematics.csv', 'points.csv', 'points_dlc.csv', 'result.json', 'result.npz']
    """
    check_output_options(fps, scale, cutoff, max_gap)
    out_dir = prepare_out_dir(out_dir)
    path = lambda name: os.path.join(out_dir, name)
    earlier = _files_of_earlier_run(out_dir)
    table = kinematics_table(result, fps=fps, scale=scale, cutoff=cutoff, max_gap=max_gap,
                             calibration=calibration, times=frame_times(extra, result, fps))
    meta = {"input": source, "fps": fps, "scale_m_per_px": scale,
            "calibration": None if calibration is None else calibration.as_dict(),
            "cutoff_hz": table.cutoff,
            "cutoff_chosen_by_residual_analysis": table.cutoff_chosen, "max_gap": max_gap,
            "interpolated_point_frames": int(np.count_nonzero(table.interpolated))}
    video = (extra or {}).get("input_path", source)      # the input's path where known
    written, not_written = [], {}
    done = lambda: [os.path.basename(p) for p in written] + list(extra_files) + ["result.json"]
    try:
        with uninterrupted():
            # From here until the last result.json the folder is marked as being
            # rewritten: never an earlier run's record beside this run's files.
            _mark_rewriting(out_dir, earlier)
            written, not_written = _write_data_files(out_dir, result, table, meta, video, fps)
        if pictures:
            save_kinematics_png(path("kinematics.png"), table)
            written.append(path("kinematics.png"))
        if pictures and frames is not None:
            written += write_frame_pictures(out_dir, result, frames,
                                            min(video_fps or fps or 25.0, OVERLAY_MAX_FPS),
                                            progress=progress)
    except KeyboardInterrupt:
        with uninterrupted():      # the files written are whole: say the others are not
            _write_result_json(path("result.json"), result, dict(
                meta, elapsed_s=elapsed, files=done(), not_written=not_written), dict(
                    extra or {}, complete=False, frames_done=int(result.n_frames),
                    stopped_by="interrupted while the files were written"))
        raise
    files = done()
    with uninterrupted():
        _write_result_json(path("result.json"), result, dict(meta, elapsed_s=elapsed, files=files,
                                                             not_written=not_written), extra)
        _remove_stale(out_dir, earlier - set(files), video)
    written.append(path("result.json"))
    return written


def frame_times(record, result, fps):
    """The frames' own times a run keeps (``frame_times_s`` of its result.json
    ``record``: a camera file's), where they cover ``result``'s frames and a
    rate is known; else None.

    Examples
    --------
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((3, 1, 2)), np.zeros((3, 1), np.int8), np.ones((3, 1)),
    ...            np.ones((3, 1)), ("p0",), Params())
    >>> frame_times({"frame_times_s": [0.0, 0.1, 0.25, 0.3]}, r, 10.0).tolist()
    [0.0, 0.1, 0.25]
    >>> frame_times({"frame_times_s": [0.0, 0.1]}, r, 10.0) is None     # too few
    True
    """
    times = (record or {}).get("frame_times_s")
    if fps is None or not isinstance(times, list) or len(times) < result.n_frames:
        return None
    return np.asarray(times[:result.n_frames], dtype=np.float64)


def _write_data_files(out_dir, result, table, meta, video, fps):
    """Every file of the run's numbers (no pictures); their paths and, for the
    ones not written, why."""
    path = lambda name: os.path.join(out_dir, name)
    result.to_csv(path("points.csv"))
    result.save(path("result.npz"), **meta)
    write_dlc_csv(path("points_dlc.csv"), result)
    written = [path("points.csv"), path("result.npz"), path("points_dlc.csv")]
    more, not_written = _write_ecosystem_files(out_dir, result, video, fps, table)
    write_kinematics_csv(path("kinematics.csv"), table)
    return written + more + [path("kinematics.csv")], not_written


def _mark_rewriting(out_dir, earlier):
    """Mark the run in a folder as incomplete before its files are replaced
    (a result.json that says so and lists every file of the earlier run, for
    the next run to remove); nothing when the folder holds no run."""
    info = run_record(out_dir)
    if not info:
        return
    info.update(complete=False, stopped_by="stopped while a new run's files were written",
                files=sorted(earlier))
    with atomic_open(os.path.join(out_dir, "result.json"), "w") as fh:
        json.dump(info, fh, indent=2)


def _write_ecosystem_files(out_dir, result, video, fps, table):
    """The DLC HDF5, SLEAP analysis and NWB files whose libraries are
    installed (the NWB file timed as ``table``, the kinematics, are); returns
    their paths and, for the others, why not."""
    times = table.time if table.own_times else None
    written, not_written = [], {}
    for name, write in (("points_dlc.h5", lambda p: ecosystem.write_dlc_h5(p, result)),
                        ("points.analysis.h5",
                         lambda p: ecosystem.write_sleap_analysis_h5(p, result, video)),
                        ("points.nwb", lambda p: ecosystem.write_nwb(
                            p, result, video, fps, result.params.links,
                            times=times))):
        missing = ecosystem.missing_libraries(name)
        if missing:
            not_written[name] = (f"needs {', '.join(missing)}: pip install "
                                 f"\"fantrack[{ecosystem.EXTRAS[name]}]\"")
            continue
        try:
            write(os.path.join(out_dir, name))
        except Exception as exc:     # one format's library failing loses no other file
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            not_written[name] = f"could not be written: {type(exc).__name__}: {first}"
            continue
        written.append(os.path.join(out_dir, name))
    return written, not_written


def _write_result_json(path, result, meta, extra):
    """result.json: ``meta``, the run's counts and parameters, then ``extra``
    (which may override any of them)."""
    info = dict(meta, complete=True, fantrack_version=__version__, frames=int(result.n_frames),
                points=list(result.names), params=result.params.to_dict(),
                status_counts=result.counts(),
                status_counts_per_point={
                    n: {s.label: int(np.count_nonzero(result.status[:, j] == s)) for s in Status}
                    for j, n in enumerate(result.names)})
    if extra:
        info.update(extra)
    with atomic_open(path, "w") as fh:
        json.dump(info, fh, indent=2)


def _remove_stale(out_dir, names, video):
    """Remove the files ``names`` an earlier run wrote into ``out_dir``."""
    for name in names:
        path = os.path.join(out_dir, name)
        if os.path.realpath(path) == os.path.realpath(os.fspath(video)):
            continue        # the input of this very run (a demo's input.mkv tracked again)
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


def run_record(out_dir):
    """The result.json of the run in ``out_dir`` as a dict; {} where there is
    none or it cannot be read (a folder without a run, or a damaged record).

    Examples
    --------
    >>> import tempfile
    >>> run_record(tempfile.mkdtemp())
    {}
    """
    try:
        with open(os.path.join(out_dir, "result.json")) as fh:
            info = json.load(fh)
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def not_written(out_dir):
    """The files the result.json in ``out_dir`` says were not written, and
    why (a name -> reason dict; empty when there is none).

    Examples
    --------
    >>> import tempfile
    >>> not_written(tempfile.mkdtemp())
    {}
    """
    reasons = run_record(out_dir).get("not_written")
    return dict(reasons) if isinstance(reasons, dict) else {}


def _files_of_earlier_run(out_dir):
    """fantrack's own outputs that an earlier run's result.json lists."""
    files = run_record(out_dir).get("files", [])
    if not isinstance(files, list):
        return set()
    return {f for f in files if isinstance(f, str) and f in OUTPUT_FILES}

