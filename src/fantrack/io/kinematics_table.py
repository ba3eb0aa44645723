"""Kinematics of a result as a table: per frame and point, position, velocity,
speed and acceleration, and the joint angles; and its CSV file."""
from __future__ import annotations

import csv
from dataclasses import dataclass, field

import numpy as np

from fantrack._atomic import atomic_open
from fantrack.io.kinematics import (DEFAULT_ANGLES, butterworth_lowpass, derivatives,
                                    derivatives_at, fill_gaps, joint_angle, residual_cutoff)
from fantrack.result import csv_number
from fantrack.status import Status

__all__ = ["KinematicsTable", "kinematics_table", "write_kinematics_csv"]


@dataclass
class KinematicsTable:
    """Per-frame kinematics of every point (see :func:`kinematics_table`).

    Arrays are (T, J) or (T, J, 2); NaN wherever a point has no measured
    position (not tracked, lost, out of frame, or only predicted) or a
    neighbouring frame is missing, unless a short gap was filled
    (``interpolated``, (T, J) bool). ``cutoff`` is the low-pass cut-off used
    (Hz), chosen by residual analysis where ``cutoff_chosen``; ``own_times``
    where ``time`` is the frames' own (a camera file's), not the rate's.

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
    position_unit: str = "px"
    own_times: bool = False


def measured_positions(result):
    """Positions a person or the matcher placed; predictions and losses become NaN."""
    measured = np.isin(result.status, [Status.MANUAL, Status.TRACKED, Status.CORRECTED,
                                       Status.RECOVERED])
    return np.where(measured[..., None], result.points, np.nan)


def kinematics_table(result, fps=None, scale=None, cutoff=None, max_gap=0, calibration=None,
                     times=None):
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
    calibration : Calibration, optional
        A frame of reference on the image (:class:`fantrack.io.calibration.Calibration`):
        positions in its lab frame, in mm where it has a scale (mm/s, mm/s^2);
        not with ``scale``.
    times : array_like, shape (>= T,), optional
        Each frame's time in seconds (a camera file's own time stamps): the
        time column, and the derivatives over the frames' true intervals; the
        low-pass runs at the mean rate. Needs ``fps`` (the nominal rate).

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
    if scale is not None and calibration is not None:
        raise ValueError("give a scale in m/px or a calibration, not both")
    if times is not None and (fps is None or len(times) < result.n_frames
                              or not np.all(np.diff(np.asarray(times)[:result.n_frames]) > 0)):
        raise ValueError("times must give every frame an increasing time, with fps")
    pos = measured_positions(result)
    if calibration is not None:
        pos = calibration.to_lab(pos)
    interpolated = np.zeros(result.status.shape, dtype=bool)
    if max_gap > 0:
        pos, interpolated = fill_gaps(pos, max_gap)
    chosen = cutoff == "auto"
    if chosen:
        flat = pos.reshape(len(pos), -1)
        cutoff = residual_cutoff(flat, fps)[0] if np.isfinite(flat).any() else None
    if cutoff is not None:
        pos = butterworth_lowpass(pos.reshape(len(pos), -1), cutoff, fps).reshape(pos.shape)
    if times is not None:
        times = np.asarray(times, dtype=np.float64)[:result.n_frames]
        vel, acc = derivatives_at(pos, times, scale=scale)
    else:
        vel, acc = derivatives(pos, fps=fps, scale=scale)
    length = calibration.unit if calibration is not None else "m" if scale is not None else "px"
    per = "s" if fps is not None else "frame"
    units = (f"{length}/{per}", f"{length}/{per}^2")
    frames = np.arange(result.n_frames)
    index = {n: j for j, n in enumerate(result.names)}
    angles = {}
    for name, (a, b, c) in DEFAULT_ANGLES:
        if a in index and b in index and c in index:
            angles[name] = joint_angle(pos[:, index[a]], pos[:, index[b]], pos[:, index[c]])
    return KinematicsTable(
        names=result.names, frame=frames,
        time=times if times is not None else frames / fps if fps else frames.astype(float),
        time_unit="time (s)" if fps else "frame",
        positions=pos, velocity=vel, speed=np.hypot(vel[..., 0], vel[..., 1]),
        acceleration_vector=acc, acceleration=np.hypot(acc[..., 0], acc[..., 1]),
        speed_unit=units[0], acceleration_unit=units[1], angles=angles, cutoff=cutoff,
        interpolated=interpolated, cutoff_chosen=chosen,
        position_unit=calibration.unit if calibration is not None else "px",
        own_times=times is not None)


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
    v, a, p = table.speed_unit, table.acceleration_unit, table.position_unit
    header = ["frame"] + (["time[s]"] if table.time_unit.startswith("time") else [])
    for n in table.names:
        header += [f"{n}_x[{p}]", f"{n}_y[{p}]", f"{n}_vx[{v}]", f"{n}_vy[{v}]", f"{n}_speed[{v}]",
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
