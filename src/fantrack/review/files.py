"""A reviewed run's files: its outputs written again from the corrected
points, ``edits.csv`` (every point a person moved or removed) and the
autosave of unsaved changes."""
from __future__ import annotations

import csv
import datetime
import json
import os
import warnings

import numpy as np

from fantrack._atomic import atomic_open
from fantrack._validation import InputError
from fantrack.io.calibration import Calibration
from fantrack.io.export import WRITTEN_KEYS, write_outputs
from fantrack.io.run_folder import check_same_frames, locked
from fantrack.io.sources import open_frames
from fantrack.result import Result
from fantrack.review.edits import Change, Conflict
from fantrack.tracking.retrack import FIELDS, Patch

__all__ = ["EDITS_COLUMNS", "AUTOSAVE", "fingerprint", "read_json", "read_edits", "write_edits",
           "write_autosave", "read_autosave", "remove_autosave", "check_unchanged", "listed"]

EDITS_COLUMNS = ("frame", "point", "old_x", "old_y", "new_x", "new_y", "time")
AUTOSAVE = ".review-autosave.npz"


def fingerprint(path):
    """[size, modification time in ns] of ``path``, None when it is not there:
    whether a file was rewritten since it was read.

    Examples
    --------
    >>> fingerprint("no-such-file") is None
    True
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return [st.st_size, st.st_mtime_ns]


def read_json(path):
    """A result.json as a dict ({} when it is not there); InputError when it
    cannot be read.

    Examples
    --------
    >>> read_json("no-such-folder/result.json")
    {}
    """
    try:
        with open(path) as fh:
            info = json.load(fh)
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} cannot be read: {exc}") from None
    return info if isinstance(info, dict) else {}


def read_edits(path):
    """The rows of an edits.csv (tuples of EDITS_COLUMNS), [] when it is not there.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "edits.csv")
    >>> write_edits(path, [("3", "knee", "1", "2", "3", "4", "now")])
    >>> read_edits(path)
    [('3', 'knee', '1', '2', '3', '4', 'now')]
    """
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        return []
    if not rows or tuple(rows[0]) != EDITS_COLUMNS:
        raise InputError(f"{path}: not an edits file (its header should be "
                         f"{','.join(EDITS_COLUMNS)})")
    return [tuple(r) for r in rows[1:] if r]


def write_edits(path, edits):
    """Write edits.csv (atomically): the header, then one row per edit.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "edits.csv")
    >>> write_edits(path, [])
    >>> open(path).read().strip() == ",".join(EDITS_COLUMNS)
    True
    """
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(EDITS_COLUMNS)
        writer.writerows(edits)


def write_autosave(run_dir, run_fingerprint, edits, arrays):
    """Keep unsaved ``edits`` and the ``arrays`` they made beside the run,
    with the fingerprint of the result.npz they were made on.

    Examples
    --------
    >>> import tempfile
    >>> run = tempfile.mkdtemp()
    >>> write_autosave(run, [10, 20], [("3", "knee", "", "", "1", "2", "now")],
    ...                {"status": np.zeros((4, 1), np.int8)})
    >>> fingerprint, edits, arrays = read_autosave(run, ["status"])
    >>> fingerprint, len(edits), arrays["status"].shape
    ([10, 20], 1, (4, 1))
    >>> remove_autosave(run); read_autosave(run, ["status"]) is None
    True
    """
    with atomic_open(os.path.join(run_dir, AUTOSAVE), "wb") as fh:
        np.savez_compressed(fh, fingerprint=np.array(json.dumps(run_fingerprint)),
                            edits=np.array(json.dumps(edits)), **arrays)


def read_autosave(run_dir, fields):
    """(fingerprint, edits, arrays of ``fields``) of the autosave in
    ``run_dir`` (a field it does not hold, written before the field
    existed, is left out); None when there is none. Raises KeyError,
    ValueError or OSError when it cannot be read.

    Examples
    --------
    >>> import tempfile
    >>> read_autosave(tempfile.mkdtemp(), ["status"]) is None
    True
    """
    path = os.path.join(run_dir, AUTOSAVE)
    if not os.path.isfile(path):
        return None
    with np.load(path, allow_pickle=False) as data:
        return (json.loads(str(data["fingerprint"])),
                [tuple(e) for e in json.loads(str(data["edits"]))],
                {name: np.array(data[name]) for name in fields if name in data.files})


def remove_autosave(run_dir):
    """Remove the autosave of ``run_dir``, if any.

    Examples
    --------
    >>> import tempfile
    >>> remove_autosave(tempfile.mkdtemp())      # none there: nothing to do
    """
    try:
        os.unlink(os.path.join(run_dir, AUTOSAVE))
    except FileNotFoundError:
        pass


def write_reviewed(run_dir, info, result, edits, frames):
    """Write the run in ``run_dir`` again from the corrected ``result``: the
    files its result.json ``info`` lists (pictures only where it had them,
    ``frames`` for the overlay or None), with the same options, and
    ``edits.csv`` from ``edits``; returns the new result.json."""
    listed = info.get("files", [])
    write_edits(os.path.join(run_dir, "edits.csv"), edits)
    cutoff = "auto" if info.get("cutoff_chosen_by_residual_analysis") else info.get("cutoff_hz")
    extra = {k: v for k, v in info.items() if k not in WRITTEN_KEYS}
    extra["edits"] = len(edits)
    extra["reviewed_at"] = datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec="seconds")
    with locked(run_dir):
        write_outputs(run_dir, result, frames, source=info.get("input", ""),
                      fps=info.get("fps"), scale=info.get("scale_m_per_px"), cutoff=cutoff,
                      video_fps=info.get("video_fps"), elapsed=info.get("elapsed_s"), extra=extra,
                      pictures="kinematics.png" in listed or "overlay.mp4" in listed,
                      max_gap=info.get("max_gap") or 0,
                      calibration=Calibration.from_dict(info.get("calibration")),
                      extra_files=("edits.csv",) + tuple(f for f in listed if f == "input.mkv"))
    return read_json(os.path.join(run_dir, "result.json"))


def autosaved_change(run_dir, run_fingerprint, arrays):
    """The unsaved changes an earlier review of ``run_dir`` left, as one
    :class:`~fantrack.review.edits.Change` onto ``arrays`` (the run's as
    loaded); None when there are none, or (with a warning) when they cannot
    be read or belong to an older result.npz than ``run_fingerprint``'s."""
    path = os.path.join(run_dir, AUTOSAVE)
    try:
        saved = read_autosave(run_dir, FIELDS)
    except (KeyError, ValueError, OSError) as exc:
        warnings.warn(f"{path}: unsaved changes of an earlier review cannot be read "
                      f"({exc}); left there", stacklevel=4)
        return None
    if saved is None:
        return None
    fingerprint_then, edits, saved_arrays = saved
    saved_arrays = {n: saved_arrays.get(n, arrays[n]) for n in FIELDS}   # (older: the run's)
    if fingerprint_then != run_fingerprint or any(
            saved_arrays[n].shape != arrays[n].shape for n in FIELDS):
        warnings.warn(f"{path}: unsaved changes of an earlier review, but result.npz was "
                      f"written since; left there, not applied", stacklevel=4)
        return None
    n_frames, n_points = arrays["status"].shape
    patches = [Patch(j, 0, n_frames, {n: saved_arrays[n][:, j] for n in FIELDS}, "restored")
               for j in range(n_points)]
    return Change(f"restore {len(edits)} unsaved edits of an earlier review", patches,
                  edits=edits)


def read_run(run_dir, video=None):
    """The :class:`~fantrack.result.Result` and result.json of the run in
    ``run_dir``, and its input: ``video``, by default the input its
    result.json records; InputError when any of them is not there."""
    npz = os.path.join(run_dir, "result.npz")
    if not os.path.isfile(npz):
        raise InputError(f"{run_dir!r} holds no result.npz: not a fantrack run folder")
    result, _ = Result.load(npz)
    info = read_json(os.path.join(run_dir, "result.json"))
    if video is not None:
        check_same_frames(info, open_frames(video))
    else:
        video = info.get("input_path")
        if not video:
            raise InputError(f"{run_dir}/result.json records no input file (input: "
                             f"{info.get('input')!r}); give it with --video")
        if not os.path.exists(video):
            raise InputError(f"the run's input {video!r} is not there any more; give it "
                             f"with --video")
    return result, info, video


def check_unchanged(path, seen):
    """Raise :class:`~fantrack.review.edits.Conflict` when ``path`` was
    rewritten since its :func:`fingerprint` was ``seen``.

    Examples
    --------
    >>> check_unchanged("no-such-file", None)
    >>> check_unchanged("no-such-file", [120, 1700000000000000000])
    Traceback (most recent call last):
    ...
    fantrack.review.edits.Conflict: no-such-file was rewritten by someone else since this review opened it (a second fantrack review or track?); not overwritten
    """
    if fingerprint(path) != seen:
        raise Conflict(f"{path} was rewritten by someone else since this review opened "
                       f"it (a second fantrack review or track?); not overwritten")


def listed(run_dir, info):
    """The files of ``run_dir`` that its result.json ``info`` lists and that are there.

    Examples
    --------
    >>> listed(".", {"files": ["no-such-file.csv", 3]})
    []
    """
    return [f for f in info.get("files", [])
            if isinstance(f, str) and os.path.isfile(os.path.join(run_dir, f))]
