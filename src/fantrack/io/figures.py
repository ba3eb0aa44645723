"""Pictures of a result: the paper's Fig. 1 view and kinematics plots (the overlay video is
:mod:`fantrack.io.overlay`)."""
from __future__ import annotations

import cv2
import numpy as np

from fantrack._atomic import atomic_path
from fantrack.io.display import to_8bit
from fantrack.status import Status

__all__ = ["figure_frames", "save_trajectories_png", "save_kinematics_png", "confidence_bgr",
           "point_colours"]

_PAPER_FRAMES = (0, 3, 6, 10, 14)   # the paper's frames 1, 4, 7, 11 and 15


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def point_colours(n):
    """``n`` distinct RGBA colours, one per point: tab10/tab20 while they last,
    then an even spread of turbo.

    Examples
    --------
    >>> len(point_colours(3)), len(set(point_colours(30)))
    (3, 30)
    """
    plt = _mpl()
    if n <= 20:
        cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
        return [cmap(i) for i in range(n)]
    cmap = plt.get_cmap("turbo")
    return [cmap(v) for v in np.linspace(0.05, 0.95, n)]


def figure_frames(n_frames):
    """Frames shown in trajectories.png: the paper's 1, 4, 7, 11, 15 when the sequence
    has 15-29 frames, else five evenly spaced ones (fewer when it is shorter).

    Examples
    --------
    >>> figure_frames(20), figure_frames(100), figure_frames(3)
    ([0, 3, 6, 10, 14], [0, 25, 50, 74, 99], [0, 1, 2])
    """
    if 15 <= n_frames < 30:
        return list(_PAPER_FRAMES)
    return sorted(set(np.linspace(0, n_frames - 1, min(5, n_frames)).round().astype(int).tolist()))


def _crop_box(points, shape, margin=40):
    finite = points[np.isfinite(points).all(axis=-1)]
    h, w = shape
    if len(finite) == 0:
        return 0, w, 0, h
    x0, y0 = np.floor(finite.min(axis=0) - margin).astype(int)
    x1, y1 = np.ceil(finite.max(axis=0) + margin).astype(int)
    return max(x0, 0), min(x1, w), max(y0, 0), min(y1, h)


def _grey(frame):
    f = np.asarray(frame)
    if f.ndim == 3:
        f = cv2.cvtColor(np.ascontiguousarray(f[..., :3]), cv2.COLOR_BGR2GRAY)
    return f


def save_trajectories_png(path, result, frames_by_index):
    """The paper's Fig. 1: five frames with the tracked points, then all trajectories.

    Frame numbers are 0-based, as in every file fantrack writes; squares mark
    hand-placed points, discs the others.

    Parameters
    ----------
    path : str
    result : Result
    frames_by_index : dict of int -> ndarray
        At least the frames named by :func:`figure_frames` (grey or BGR).

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=6, seed=1)
    >>> r = track(seq.frames, seq.points[:3])
    >>> path = os.path.join(tempfile.mkdtemp(), "trajectories.png")
    >>> save_trajectories_png(path, r, {t: seq.frames[t] for t in figure_frames(6)})
    >>> os.path.getsize(path) > 1000
    True
    """
    plt = _mpl()
    shown = figure_frames(result.n_frames)
    shape = _grey(frames_by_index[shown[0]]).shape
    x0, x1, y0, y1 = _crop_box(result.points, shape)
    colours = point_colours(len(result.names))
    aspect = (y1 - y0) / max(x1 - x0, 1)
    # Panels take the crop's shape, so the figure holds no empty bands.
    fig, axes = plt.subplots(2, 3, figsize=(12, 2 * 4 * aspect + 1.6), constrained_layout=True)
    letters = "abcdef"
    for ax, t, letter in zip(axes.flat, shown, letters):
        ax.imshow(_shown(frames_by_index[t]), cmap="gray", vmin=0, vmax=255)
        for j, name in enumerate(result.names):
            x, y = result.points[t, j]
            if np.isfinite(x):
                marker = "s" if result.status[t, j] == Status.MANUAL else "o"
                ax.plot(x, y, marker, ms=6, mfc=colours[j], mec="white", mew=0.8)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y1, y0)
        ax.set_title(f"({letter}) frame {t}")
        ax.set_xticks([])
        ax.set_yticks([])
    traj_ax = axes.flat[len(shown)]
    last = shown[-1]
    traj_ax.imshow(_shown(frames_by_index[last]), cmap="gray", vmin=0, vmax=255, alpha=0.45)
    for j, name in enumerate(result.names):
        traj_ax.plot(result.points[:, j, 0], result.points[:, j, 1], "-", lw=1.4,
                     color=colours[j], label=name)   # NaN gaps stay gaps
    traj_ax.set_xlim(x0, x1)
    traj_ax.set_ylim(y1, y0)
    traj_ax.set_title(f"({letters[len(shown)]}) trajectories, frames 0-{result.n_frames - 1}")
    traj_ax.set_xticks([])
    traj_ax.set_yticks([])
    fig.legend(*traj_ax.get_legend_handles_labels(), loc="outside lower center",
               ncol=min(len(result.names), 7 if len(result.names) <= 7 else 5), fontsize=9,
               frameon=False)
    for ax in list(axes.flat)[len(shown) + 1:]:
        ax.axis("off")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def _shown(frame):
    """A frame's grey image at 8 bits as the figures show it (deep ones stretched)."""
    return to_8bit(_grey(frame))


def save_kinematics_png(path, table):
    """Speed, acceleration and joint angles over time.

    Parameters
    ----------
    table : KinematicsTable
        From :func:`fantrack.io.kinematics_table.kinematics_table`.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> from fantrack.io.kinematics_table import kinematics_table
    >>> seq = synthetic.runner(length=6, seed=1)
    >>> path = os.path.join(tempfile.mkdtemp(), "kinematics.png")
    >>> save_kinematics_png(path, kinematics_table(track(seq.frames, seq.points[:3])))
    >>> os.path.getsize(path) > 1000
    True
    """
    plt = _mpl()
    n_panels = 3 if table.angles else 2
    fig, axes = plt.subplots(n_panels, 1, figsize=(11, 3.2 * n_panels), sharex=True,
                             constrained_layout=True)
    colours = point_colours(len(table.names))
    t = table.time
    for j, name in enumerate(table.names):
        axes[0].plot(t, table.speed[:, j], color=colours[j], lw=1.2, label=name)
        axes[1].plot(t, table.acceleration[:, j], color=colours[j], lw=1.2, label=name)
    axes[0].set_ylabel(f"speed ({table.speed_unit})")
    axes[1].set_ylabel(f"acceleration ({table.acceleration_unit})")
    if len(table.names) <= 10:
        axes[0].legend(fontsize=8, ncol=min(7, len(table.names)), loc="upper right")
    else:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right upper", fontsize=7,
                   frameon=False)
    if table.angles:
        for name, values in table.angles.items():
            axes[2].plot(t, values, lw=1.4, label=f"{name} angle")
        axes[2].set_ylabel("joint angle (deg)")
        axes[2].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel(table.time_unit)
    title = "kinematics"
    if table.cutoff:
        title += f" (zero-lag Butterworth low-pass, {table.cutoff:g} Hz)"
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(alpha=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def confidence_bgr(confidence):
    """The overlay's ring colour for a confidence in [0, 1]: red (0) through
    yellow (0.5) to green (1), as BGR.

    Examples
    --------
    >>> confidence_bgr(0.0), confidence_bgr(0.5), confidence_bgr(1.0)
    ((0, 0, 255), (0, 255, 255), (0, 255, 0))
    """
    c = float(np.clip(confidence, 0.0, 1.0))
    return (0, int(round(255 * min(1.0, 2 * c))), int(round(255 * min(1.0, 2 * (1 - c)))))
