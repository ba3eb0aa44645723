"""One review of a run: its points as they are being corrected, undo and
redo, re-tracking, and saving back to the run folder.

This is the state behind ``fantrack review`` (``fantrack.reviewserver`` is
its web face), kept apart from HTTP so that it can be used and tested on its
own. Every change (a point dragged, removed, or re-tracked) is a
:class:`Change` on the undo stack; each bumps :attr:`ReviewSession.version`,
and a change made from an older version is refused (:class:`Conflict`), so
two browser tabs on one run never overwrite each other unseen. Unsaved
changes are kept beside the run (``.review-autosave.npz``) after each change
and offered back when the run is opened again; saving rewrites the run's
files (each atomically) and ``edits.csv``.
"""
from __future__ import annotations

import csv
import datetime
import itertools
import json
import math
import os
import threading
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._atomic import atomic_open
from ._validation import InputError, InputTypeError
from .export import write_outputs
from .framestore import open_store
from .params import Params
from .result import Result, csv_number
from .retrack import FIELDS, Patch, apply_patch, result_arrays, result_from, retrack
from .status import Status
from .tracker import JOINT_NAMES, track

__all__ = ["ReviewSession", "Conflict", "Busy", "EDITS_COLUMNS", "AUTOSAVE", "flagged"]

EDITS_COLUMNS = ("frame", "point", "old_x", "old_y", "new_x", "new_y", "time")
AUTOSAVE = ".review-autosave.npz"
#: Versions whose changes are remembered for the page to fetch only those.
KEEP_SPANS = 200
#: Below this confidence a matched point is flagged as doubtful.
DOUBTFUL_BELOW = 0.5


class Conflict(InputError):
    """A change asked for from a version of the run that is no longer current
    (another tab changed it), or a run folder rewritten by someone else.

    Examples
    --------
    >>> issubclass(Conflict, ValueError)     # bad input, as the web page sees it: 409
    True
    """


class Busy(InputError):
    """A change asked for while a job (re-tracking, saving) is running.

    Examples
    --------
    >>> str(Busy("a save is running"))
    'a save is running'
    """


@dataclass
class Change:
    """One undoable step: the patches it applied and the rows they replaced."""

    label: str
    after: list
    before: list = field(default_factory=list)
    edits: list = field(default_factory=list)
    id: int = field(default_factory=itertools.count(1).__next__)


@dataclass
class Job:
    """Work in a thread: re-tracking, saving, the first tracking of a new input."""

    kind: str
    total: int = 0
    done: int = 0
    state: str = "running"          # running, done, failed, cancelled
    message: str = ""
    cancel: threading.Event = field(default_factory=threading.Event)

    def as_dict(self):
        return {"kind": self.kind, "done": self.done, "total": self.total, "state": self.state,
                "message": self.message}


def flagged(status, conf):
    """Which point-frames deserve a look, (T, J) of str codes: '' none,
    'doubtful' (matched with confidence below DOUBTFUL_BELOW), 'lost' (no
    match: predicted, lost, out of frame, no frame), 'recovered'.

    Examples
    --------
    >>> status = np.array([[Status.MANUAL, Status.TRACKED, Status.TRACKED, Status.LOST]]).T
    >>> flagged(status, np.array([[1.0, 0.9, 0.3, 0.0]]).T)[:, 0].tolist()
    ['', '', 'doubtful', 'lost']
    """
    out = np.full(status.shape, "", dtype=object)
    matched = np.isin(status, (Status.TRACKED, Status.CORRECTED))
    out[matched & (conf < DOUBTFUL_BELOW)] = "doubtful"
    out[np.isin(status, (Status.PREDICTED, Status.LOST, Status.OUT_OF_FRAME,
                         Status.NO_FRAME))] = "lost"
    out[status == Status.RECOVERED] = "recovered"
    return out


class ReviewSession:
    """A run being reviewed, or an input waiting for its start points.

    Use :meth:`of_run` or :meth:`of_input`.

    Attributes
    ----------
    mode : {'review', 'place'}
        'place' while a new input waits for its start points.
    run_dir : str
    store : fantrack.framestore.FrameStore
    version : int
        Bumped by every change; changes name the version they were made on.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> from fantrack.export import write_outputs
    >>> seq, folder = synthetic.runner(length=12, seed=1), tempfile.mkdtemp()
    >>> frames = os.path.join(folder, "frames.npy")
    >>> np.save(frames, seq.frames)
    >>> run = os.path.join(folder, "run")
    >>> _ = write_outputs(run, track(seq.frames, seq.points[:3]), None, source=frames,
    ...                   pictures=False, extra={"input_path": frames})
    >>> session = ReviewSession.of_run(run)
    >>> version = session.move(0, 6, "knee", 250.0, 300.0)
    >>> session.state()["undo"], session.dirty
    ('move knee in frame 6', True)
    >>> session.save(version).kind, session.wait().state, session.dirty
    ('save', 'done', False)
    >>> open(os.path.join(run, "edits.csv")).readline().strip()
    'frame,point,old_x,old_y,new_x,new_y,time'
    """

    def __init__(self, run_dir, store):
        self.run_dir = os.path.abspath(run_dir)
        self.store = store
        self.version = 0
        self.mode = "place"
        self.names = ()
        self.result = None
        self.arrays = None
        self.info = {}
        self.message = ""
        self._undo, self._redo = [], []
        self._saved_id = None           # id of the change on top of undo at the last save
        self._earlier_edits = []        # rows of edits.csv from earlier reviews
        self._fingerprint = None
        self._spans = {}                # version -> what reaching it changed
        self._lock = threading.RLock()
        self.job = None

    # ------------------------------------------------------------- opening
    @classmethod
    def of_run(cls, run_dir, video=None):
        """Open the run in ``run_dir`` (a folder with result.npz and
        result.json); its frames from ``video``, by default the input that
        result.json records."""
        run_dir = os.fspath(run_dir)
        npz = os.path.join(run_dir, "result.npz")
        if not os.path.isfile(npz):
            raise InputError(f"{run_dir!r} holds no result.npz: not a fantrack run folder")
        result, _ = Result.load(npz)
        info = _read_json(os.path.join(run_dir, "result.json"))
        if video is None:
            video = info.get("input_path")
            if not video:
                raise InputError(f"{run_dir}/result.json records no input file (input: "
                                 f"{info.get('input')!r}); give it with --video")
            if not os.path.exists(video):
                raise InputError(f"the run's input {video!r} is not there any more; give it "
                                 f"with --video")
        store = open_store(video)
        session = cls(run_dir, store)
        try:
            session._load(result, info)
        except BaseException:
            store.close()
            raise
        return session

    @classmethod
    def of_input(cls, video, out_dir):
        """Open ``video`` (any input ``fantrack track`` reads) with no result
        yet: points are placed on frame 0, then tracked into ``out_dir``."""
        store = open_store(video)
        session = cls(out_dir, store)
        session.info = {"input_path": os.path.abspath(os.fspath(video)),
                        "input": store.description}
        return session

    def _load(self, result, info):
        if self.store.n_frames < result.n_frames:
            raise InputError(f"{self.store.description} has {self.store.n_frames} frames, the "
                             f"run {result.n_frames}: is it this run's input?")
        self.result, self.info, self.names = result, info, tuple(result.names)
        self.arrays = result_arrays(result)
        self.mode = "review"
        self._fingerprint = _fingerprint(os.path.join(self.run_dir, "result.npz"))
        self._earlier_edits = _read_edits(os.path.join(self.run_dir, "edits.csv"))
        self._restore_autosave()

    @property
    def n_frames(self):
        return self.result.n_frames if self.result is not None else self.store.n_frames

    @property
    def dirty(self):
        """Whether there are changes not saved."""
        top = self._undo[-1].id if self._undo else None
        return top != self._saved_id

    # ------------------------------------------------------------- reading
    def state(self):
        """What the page shows besides frames and tracks, JSON-ready."""
        with self._lock:
            h, w = self.store.shape
            return {
                "mode": self.mode, "version": self.version, "names": list(self.names),
                "n_frames": self.n_frames, "width": w, "height": h,
                "fps": self.info.get("fps") or self.store.fps,
                "input": self.info.get("input", self.store.description),
                "run_dir": self.run_dir, "dirty": self.dirty,
                "undo": self._undo[-1].label if self._undo else None,
                "redo": self._redo[-1].label if self._redo else None,
                "edits": len(self._earlier_edits) + sum(len(c.edits) for c in self._undo),
                "links": [list(link) for link in (self.result.params.links
                                                  if self.result is not None else ())],
                "job": self.job.as_dict() if self.job is not None else None,
                "message": self.message, "joint_names": list(JOINT_NAMES),
                "statuses": [s.label for s in Status],
                "files": self.files(),
            }

    def files(self):
        """The run's files that its result.json lists and that are there."""
        return [f for f in self.info.get("files", [])
                if isinstance(f, str) and os.path.isfile(os.path.join(self.run_dir, f))]

    def tracks(self, point=None, start=0, stop=None):
        """The points' trajectories, JSON-ready: per point x, y (None where no
        position, 0.01 px), status codes, confidence (0.001) and flags; all
        points over all frames, or ``point`` over frames ``start`` to
        ``stop - 1`` (what a change touched, :meth:`changes_since`)."""
        with self._lock:
            if self.mode != "review":
                return {"version": self.version, "start": 0, "points": []}
            which = range(len(self.names)) if point is None else [self._point(point)]
            start, stop = self._span(start, stop)
            a = self.arrays
            status, conf = a["status"][start:stop], a["confidence"][start:stop]
            flags = flagged(status, conf)
            out = []
            for j in which:
                xs, ys = a["points"][start:stop, j, 0], a["points"][start:stop, j, 1]
                out.append({"name": self.names[j], "x": _rounded(xs, 2), "y": _rounded(ys, 2),
                            "status": status[:, j].astype(int).tolist(),
                            "confidence": _rounded(conf[:, j], 3),
                            "flag": flags[:, j].tolist()})
            return {"version": self.version, "start": start, "points": out}

    def changes_since(self, version):
        """What changed after ``version``: ``{"version": now, "spans": [[point
        name, start, stop], ...]}``, or spans None when that is not known any
        more (or the run itself changed): then read everything again."""
        with self._lock:
            if not isinstance(version, int) or isinstance(version, bool):
                raise InputTypeError(f"since must be an integer version, got "
                                     f"{type(version).__name__}")
            spans = []
            for v in range(version + 1, self.version + 1):
                step = self._spans.get(v)
                if step is None:
                    spans = None
                    break
                spans += [[self.names[j], a, b] for j, a, b in step]
            if version > self.version:
                spans = None
            return {"version": self.version, "spans": spans}

    def _span(self, start, stop):
        if stop is None:
            stop = self.n_frames
        for name, value in (("start", start), ("stop", stop)):
            if not isinstance(value, int) or isinstance(value, bool) \
                    or not 0 <= value <= self.n_frames:
                raise InputError(f"{name}={value!r}: frames 0 to {self.n_frames}")
        if stop < start:
            raise InputError(f"stop={stop} is before start={start}")
        return start, stop

    def frame_jpeg(self, index, quality=90):
        """Frame ``index`` as JPEG bytes (colour as stored), or None where the
        input has no picture for it."""
        import cv2
        frame = self.store.frame(index, grey=False)
        if frame is None:
            return None
        if frame.dtype != np.uint8:             # deep frames: shown at 8 bits
            top = float(np.max(frame)) or 1.0
            frame = np.clip(frame.astype(np.float64) * (255.0 / top), 0, 255).astype(np.uint8)
        ok, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise InputError(f"frame {index} cannot be encoded as JPEG")
        return data.tobytes()

    # ------------------------------------------------------------- changes
    def move(self, version, frame, point, x, y):
        """Put ``point`` at (x, y) in ``frame``, as placed by hand."""
        with self._lock:
            j, frame = self._check_change(version, point, frame)
            x, y = _coordinate(x, "x"), _coordinate(y, "y")
            h, w = self.store.shape
            if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
                raise InputError(f"({x}, {y}) is outside the frame: x from -0.5 to {w - 0.5}, "
                                 f"y from -0.5 to {h - 0.5}")
            row = _row(j, frame, (x, y), Status.MANUAL, conf=1.0)
            return self._commit(Change(f"move {self.names[j]} in frame {frame}", [row],
                                       edits=[self._edit(j, frame, (x, y))]))

    def remove(self, version, frame, point):
        """Say that ``point`` is not to be seen in ``frame`` (no position,
        status lost), as a person's edit."""
        with self._lock:
            j, frame = self._check_change(version, point, frame)
            row = _row(j, frame, (math.nan, math.nan), Status.LOST, conf=0.0)
            return self._commit(Change(f"remove {self.names[j]} in frame {frame}", [row],
                                       edits=[self._edit(j, frame, (math.nan, math.nan))]))

    def undo(self, version):
        with self._lock:
            self._check_version(version)
            if not self._undo:
                raise InputError("nothing to undo")
            change = self._undo.pop()
            for patch in reversed(change.before):
                apply_patch(self.arrays, patch)
            self._redo.append(change)
            return self._bump(f"undid {change.label}", _spans(change))

    def redo(self, version):
        with self._lock:
            self._check_version(version)
            if not self._redo:
                raise InputError("nothing to redo")
            change = self._redo.pop()
            change.before = [apply_patch(self.arrays, p) for p in change.after]
            self._undo.append(change)
            return self._bump(f"redid {change.label}", _spans(change))

    def _commit(self, change):
        change.before = [apply_patch(self.arrays, p) for p in change.after]
        self._undo.append(change)
        self._redo.clear()
        return self._bump(change.label, _spans(change))

    def _bump(self, message, spans=()):
        """A new version: ``spans`` (point, start, stop) is what it changed;
        None for the whole run."""
        self._note(message, spans)
        self._autosave()
        return self.version

    def _note(self, message, spans=()):
        """A new version that changes no point (a message, a save), or with
        ``spans`` None the whole run (a new one loaded)."""
        self.version += 1
        self.message = message
        self._spans[self.version] = None if spans is None else list(spans)
        self._spans.pop(self.version - KEEP_SPANS, None)

    def _check_change(self, version, point, frame):
        if self.mode != "review":
            raise InputError("no run to change yet: place the start points and track first")
        self._check_version(version)
        self._check_idle()
        return self._point(point), self._frame(frame)

    def _check_version(self, version):
        if not isinstance(version, int) or isinstance(version, bool):
            raise InputTypeError(f"version must be an integer, got {type(version).__name__}")
        if version != self.version:
            raise Conflict(f"the run changed since version {version} (now {self.version}), "
                           f"in another tab perhaps: reloaded, please redo the change")

    def _check_idle(self):
        if self.job is not None and self.job.state == "running":
            raise Busy(f"a {self.job.kind} is running: wait for it or cancel it")

    def _point(self, point):
        if isinstance(point, str) and point in self.names:
            return self.names.index(point)
        if isinstance(point, int) and not isinstance(point, bool) \
                and 0 <= point < len(self.names):
            return point
        raise InputError(f"point={point!r}: the points are {', '.join(self.names)} "
                         f"(or their indices 0 to {len(self.names) - 1})")

    def _frame(self, frame):
        if not isinstance(frame, int) or isinstance(frame, bool) \
                or not 0 <= frame < self.n_frames:
            raise InputError(f"frame={frame!r}: frames are 0 to {self.n_frames - 1}")
        return frame

    def _edit(self, j, frame, new):
        old = self.arrays["points"][frame, j]
        now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        return (frame, self.names[j], csv_number(old[0]), csv_number(old[1]),
                csv_number(new[0]), csv_number(new[1]), now)

    # ------------------------------------------------------------- jobs
    def retrack(self, version, frame, point, direction="forward", limit=None):
        """Start re-tracking ``point`` from ``frame`` in a thread; returns the Job."""
        with self._lock:
            j, frame = self._check_change(version, point, frame)
            snapshot = result_from(self.arrays, self.result)
            name = self.names[j]

            def work(job):
                patch = retrack(snapshot, self.store, j, frame, direction=direction,
                                limit=limit, progress=lambda d, t: _progress(job, d, t),
                                cancelled=job.cancel.is_set)
                with self._lock:
                    how = {"end": "to the end", "manual": "up to the next point placed by hand",
                           "rejoined": "until it rejoined the old track",
                           "lost": "until it lost the point", "limit": "as far as asked",
                           "cancelled": "until cancelled"}[patch.reason]
                    label = (f"re-track {name} {direction} from frame {frame}: "
                             f"{patch.n_frames} frames, {how}")
                    if patch.n_frames:
                        self._commit(Change(label, [patch]))
                    else:
                        self._note(label)
                    return label
            return self._start_job(f"re-track {direction}", work)

    def save(self, version):
        """Start writing the run's files (a Job): points.csv and the other
        data files, the pictures the run had, edits.csv and result.json."""
        with self._lock:
            if self.mode != "review":
                raise InputError("nothing to save yet: track first")
            self._check_version(version)
            self._check_idle()
            npz = os.path.join(self.run_dir, "result.npz")
            if _fingerprint(npz) != self._fingerprint:
                raise Conflict(f"{npz} was rewritten by someone else since this review opened "
                               f"it (a second fantrack review or track?); not overwritten")
            result = result_from(self.arrays, self.result)
            edits = self._earlier_edits + [e for c in self._undo for e in c.edits]
            top = self._undo[-1].id if self._undo else None

            def work(job):
                self._write(result, edits, job)
                with self._lock:
                    self._saved_id = top
                    self._fingerprint = _fingerprint(npz)
                    self.result = result
                    self._remove_autosave()
                    self._note(f"saved to {self.run_dir}")
                return self.message
            return self._start_job("save", work)

    def start_tracking(self, points, params=None):
        """Track the placed ``points`` ({name: (x, y)} in frame 0, in order)
        through the input into the run folder (a Job); the session then
        reviews that run."""
        with self._lock:
            if self.mode != "place":
                raise InputError("this run is tracked already")
            self._check_idle()
            if not isinstance(points, dict) or not points:
                raise InputError("points must be a non-empty object {name: [x, y]}")
            names, init = [], []
            for name, xy in points.items():
                if not isinstance(name, str) or not name.strip() or "," in name:
                    raise InputError(f"point name {name!r}: a non-empty name without commas")
                if not isinstance(xy, (list, tuple)) or len(xy) != 2:
                    raise InputError(f"point {name!r}: [x, y], got {xy!r}")
                names.append(name.strip())
                init.append((_coordinate(xy[0], f"{name}'s x"), _coordinate(xy[1], f"{name}'s y")))
            if len(set(names)) != len(names):
                raise InputError(f"point names must differ: {', '.join(names)}")
            if self.n_frames < 2:
                raise InputError(f"{self.store.description} has one frame: nothing to track")
            params = params or Params()

            def work(job):
                def progress(done):
                    _progress(job, done, self.n_frames)
                    if job.cancel.is_set():
                        raise _Cancelled()
                job.total = self.n_frames
                frames = self.store.frames(0, self.n_frames)
                try:
                    result = track(frames, np.array(init), params=params, names=names,
                                   progress=progress)
                except _Cancelled:
                    return "tracking cancelled; nothing written"
                finally:
                    frames.close()
                job.kind, job.done = "writing files", 0
                info = dict(self.info)
                write_outputs(self.run_dir, result, self._pictures_frames(job, result.n_frames),
                              source=self.store.description, fps=self.store.fps,
                              extra={"input_path": info["input_path"]},
                              video_fps=self.store.fps)
                with self._lock:
                    self._load(result, _read_json(os.path.join(self.run_dir, "result.json")))
                    self._note(f"tracked {len(names)} points through {result.n_frames} frames "
                               f"into {self.run_dir}", spans=None)
                return self.message
            return self._start_job("tracking", work)

    def cancel(self):
        """Ask the running job to stop (re-tracking keeps what it did)."""
        with self._lock:
            if self.job is None or self.job.state != "running":
                raise InputError("no job is running")
            self.job.cancel.set()
            return self.job

    def _start_job(self, kind, work):
        job = Job(kind)
        self.job = job

        def run():
            try:
                job.message = work(job)
                job.state = "cancelled" if job.cancel.is_set() else "done"
            except Exception as exc:          # shown on the page; the session stays usable
                job.message = f"{kind} failed: {exc}"
                job.state = "failed"
                with self._lock:
                    self._note(job.message)
        threading.Thread(target=run, name=f"fantrack-review-{kind}", daemon=True).start()
        return job

    def wait(self, timeout=None):
        """Block until the running job ends (for scripts and tests); returns it."""
        import time
        end = None if timeout is None else time.monotonic() + timeout
        while self.job is not None and self.job.state == "running":
            if end is not None and time.monotonic() > end:
                raise TimeoutError(f"the {self.job.kind} is still running")
            time.sleep(0.01)
        return self.job

    # ------------------------------------------------------------- files
    def _write(self, result, edits, job):
        info = self.info
        files = info.get("files", [])
        pictures = "kinematics.png" in files or "overlay.mp4" in files
        frames = self._pictures_frames(job, result.n_frames) if "overlay.mp4" in files else None
        with atomic_open(os.path.join(self.run_dir, "edits.csv"), "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(EDITS_COLUMNS)
            writer.writerows(edits)
        cutoff = "auto" if info.get("cutoff_chosen_by_residual_analysis") else info.get("cutoff_hz")
        own = {"input", "fps", "scale_m_per_px", "cutoff_hz", "cutoff_chosen_by_residual_analysis",
               "max_gap", "interpolated_point_frames", "complete", "fantrack_version", "frames",
               "points", "params", "status_counts", "status_counts_per_point", "files",
               "not_written"}
        extra = {k: v for k, v in info.items() if k not in own}
        extra["edits"] = len(edits)
        extra["reviewed_at"] = datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds")
        write_outputs(self.run_dir, result, frames, source=info.get("input", ""),
                      fps=info.get("fps"), scale=info.get("scale_m_per_px"), cutoff=cutoff,
                      video_fps=info.get("video_fps"), elapsed=info.get("elapsed_s"),
                      extra=extra, pictures=pictures, max_gap=info.get("max_gap") or 0,
                      extra_files=("edits.csv",) + tuple(f for f in files if f == "input.mkv"))
        self.info = _read_json(os.path.join(self.run_dir, "result.json"))

    def _pictures_frames(self, job, n):
        """The frames again, colour, for the overlay; counted as the job's progress."""
        job.total, job.done = n, 0
        for t, frame in enumerate(self.store.frames(0, n, grey=False)):
            _progress(job, t + 1, n)
            yield frame

    def _autosave(self):
        """Keep the unsaved changes beside the run; remove them once saved."""
        if not self.dirty:
            self._remove_autosave()
            return
        edits = [e for c in self._undo for e in c.edits]
        with atomic_open(os.path.join(self.run_dir, AUTOSAVE), "wb") as fh:
            np.savez_compressed(fh, fingerprint=np.array(json.dumps(self._fingerprint)),
                                edits=np.array(json.dumps(edits)),
                                **{name: self.arrays[name] for name in FIELDS})

    def _remove_autosave(self):
        try:
            os.unlink(os.path.join(self.run_dir, AUTOSAVE))
        except FileNotFoundError:
            pass

    def _restore_autosave(self):
        path = os.path.join(self.run_dir, AUTOSAVE)
        if not os.path.isfile(path):
            return
        try:
            with np.load(path, allow_pickle=False) as data:
                fingerprint = json.loads(str(data["fingerprint"]))
                edits = [tuple(e) for e in json.loads(str(data["edits"]))]
                saved = {name: np.array(data[name]) for name in FIELDS}
        except (KeyError, ValueError, OSError) as exc:
            warnings.warn(f"{path}: unsaved changes of an earlier review cannot be read "
                          f"({exc}); left there", stacklevel=3)
            return
        if fingerprint != self._fingerprint or any(
                saved[n].shape != self.arrays[n].shape for n in FIELDS):
            warnings.warn(f"{path}: unsaved changes of an earlier review, but result.npz was "
                          f"written since; left there, not applied", stacklevel=3)
            return
        patches = [Patch(j, 0, self.result.n_frames, {n: saved[n][:, j] for n in FIELDS},
                         "restored") for j in range(len(self.names))]
        change = Change(f"restore {len(edits)} unsaved edits of an earlier review", patches,
                        edits=edits)
        self._commit(change)
        warnings.warn(f"restored {len(edits)} unsaved edits of an earlier review of "
                      f"{self.run_dir} (undo drops them; save keeps them)", stacklevel=3)


class _Cancelled(Exception):
    """The first tracking of a new input was cancelled from the page."""


def _spans(change):
    return [(p.point, p.start, p.stop) for p in change.after]


def _progress(job, done, total):
    job.done, job.total = done, total


def _row(j, frame, xy, status, conf):
    """A one-frame Patch: point j at ``xy`` with ``status``, no match evidence."""
    values = {"points": np.array([xy], float), "status": np.array([status], np.int8),
              "phi": np.array([math.nan]), "score": np.array([math.nan]),
              "reference_phi": np.array([math.nan]), "confidence": np.array([conf])}
    return Patch(j, frame, frame + 1, values, "edit")


def _coordinate(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputTypeError(f"{name} must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name}={value}: a finite number of pixels")
    return value


def _rounded(values, digits):
    return [None if not math.isfinite(v) else round(v, digits) for v in values.tolist()]


def _fingerprint(path):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _read_json(path):
    try:
        with open(path) as fh:
            info = json.load(fh)
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} cannot be read: {exc}") from None
    return info if isinstance(info, dict) else {}


def _read_edits(path):
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        return []
    if not rows or tuple(rows[0]) != EDITS_COLUMNS:
        raise InputError(f"{path}: not an edits file (its header should be "
                         f"{','.join(EDITS_COLUMNS)})")
    return [tuple(r) for r in rows[1:] if r]
