"""One review of a run: its points as they are being corrected, undo and
redo, re-tracking, and saving back to the run folder.

This is the state behind ``fantrack review`` (:mod:`fantrack.review.server`
is its web face), kept apart from HTTP so that it can be used and tested on
its own. Every change (a point dragged, removed, or re-tracked) is a
:class:`~fantrack.review.edits.Change` on the undo stack; each bumps
:attr:`ReviewSession.version`, and a change made from an older version is
refused (:class:`~fantrack.review.edits.Conflict`), so two browser tabs on one
run never overwrite each other unseen. Unsaved changes are kept beside the
run (``.review-autosave.npz``) after each change and offered back when the
run is opened again; saving rewrites the run's files (each atomically) and
``edits.csv``.
"""
from __future__ import annotations

import os
import threading
import warnings

from fantrack._validation import InputError
from fantrack.io.calibration import Calibration
from fantrack.io.framestore import open_store
from fantrack.params import Params
from fantrack.review import files
from fantrack.review.edits import Change, EditModel
from fantrack.review import views
from fantrack.review.jobs import JobRunner
from fantrack.review.placing import (StoreSource, inside, placed_keyframes, placed_points,
                                     track_placed)
from fantrack.run import RunOptions
from fantrack.tracking.refit import retrack_refitted
from fantrack.tracking.retrack import FIELDS, result_from

#: ``save``'s calibration when it keeps the run's own.
KEEP = object()

__all__ = ["ReviewSession", "Busy"]


class Busy(InputError):
    """A change asked for while a job (re-tracking, saving) is running.

    Examples
    --------
    >>> str(Busy("a save is running"))
    'a save is running'
    """


class ReviewSession:
    """A run being reviewed, or an input waiting for its start points.

    Use :meth:`of_run` or :meth:`of_input`.

    Attributes
    ----------
    mode : {'review', 'place'}
        'place' while a new input waits for its start points.
    run_dir : str
    store : fantrack.io.framestore.FrameStore
    edits : fantrack.review.edits.EditModel
        The points as they are being corrected.

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import synthetic, track
    >>> from fantrack.io.export import write_outputs
    >>> seq, run = synthetic.runner(length=12, seed=1), tempfile.mkdtemp()
    >>> frames = os.path.join(run, "frames.npy"); np.save(frames, seq.frames)
    >>> _ = write_outputs(run, track(seq.frames, seq.points[:3]), None, source=frames,
    ...                   pictures=False, extra={"input_path": frames})
    >>> session = ReviewSession.of_run(run)
    >>> version = session.move(0, 6, "knee", 250.0, 300.0)
    >>> session.state()["undo"], session.save(version).kind, session.wait().state
    ('move knee in frame 6', 'save', 'done')
    """

    def __init__(self, run_dir, store):
        self.run_dir = os.path.abspath(run_dir)
        self.store = store
        self.mode = "place"
        self.result = None
        self.info = {}
        self.edits = EditModel(on_change=self._autosave)
        self._earlier_edits = []        # rows of edits.csv from earlier reviews
        self._fingerprint = None
        self._lock = threading.RLock()
        self._jobs = JobRunner(on_failure=self._noted)

    # ------------------------------------------------------------- opening
    @classmethod
    def of_run(cls, run_dir, video=None):
        """Open the run in ``run_dir`` (a folder with result.npz and
        result.json); its frames from ``video``, by default the input that
        result.json records."""
        run_dir = os.fspath(run_dir)
        result, info, video = files.read_run(run_dir, video)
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
        self.result, self.info = result, info
        self.edits.load(result)
        self.mode = "review"
        self._fingerprint = files.fingerprint(os.path.join(self.run_dir, "result.npz"))
        self._earlier_edits = files.read_edits(os.path.join(self.run_dir, "edits.csv"))
        self._restore_autosave()

    # ------------------------------------------------------------- reading
    version = property(lambda self: self.edits.version, doc="Bumped by every change.")
    names = property(lambda self: self.edits.names, doc="The points' names.")
    arrays = property(lambda self: self.edits.arrays, doc="The points' arrays as corrected.")
    message = property(lambda self: self.edits.message, doc="What the last change did.")
    job = property(lambda self: self._jobs.job, doc="The running or last job, or None.")
    dirty = property(lambda self: self.edits.dirty, doc="Whether there are unsaved changes.")
    edit_count = property(lambda self: len(self._earlier_edits) + len(self.edits.unsaved_edits()),
                          doc="Edits of this run's reviews, saved and not.")

    @property
    def n_frames(self):
        return self.result.n_frames if self.result is not None else self.store.n_frames

    def state(self):
        """What the page shows besides frames and tracks, JSON-ready
        (:func:`fantrack.review.views.state`)."""
        with self._lock:
            return views.state(self)

    def files(self):
        """The run's files that its result.json lists and that are there."""
        return files.listed(self.run_dir, self.info)

    def tracks(self, point=None, start=0, stop=None):
        """The points' trajectories, JSON-ready (:func:`fantrack.review.views.tracks`):
        ``point`` (all points when None) over frames ``start`` to ``stop - 1``
        (what a change touched, :meth:`changes_since`; all frames by default)."""
        with self._lock:
            if self.mode != "review":
                return {"version": self.version, "start": 0, "points": []}
            which = range(len(self.names)) if point is None else [self.edits.point_index(point)]
            start, stop = views.frame_span(start, stop, self.n_frames)
            return {"version": self.version, "start": start,
                    "points": views.tracks(self.names, self.arrays, which, start, stop)}

    def changes_since(self, version):
        """What changed after ``version`` (:meth:`EditModel.changes_since`)."""
        with self._lock:
            return self.edits.changes_since(version)

    def frame_jpeg(self, index, quality=90):
        """Frame ``index`` as JPEG bytes (colour as stored); None where it has no picture."""
        frame = self.store.frame(index, grey=False)
        return None if frame is None else views.jpeg(frame, index, quality)

    # ------------------------------------------------------------- changes
    def move(self, version, frame, point, x, y):
        """Put ``point`` at (x, y) in ``frame``, as placed by hand."""
        with self._lock:
            j, frame = self._check_change(version, point, frame)
            return self.edits.move(j, frame, *inside(x, y, self.store.shape))

    def remove(self, version, frame, point):
        """Say that ``point`` is not to be seen in ``frame`` (no position,
        status lost), as a person's edit."""
        with self._lock:
            return self.edits.remove(*self._check_change(version, point, frame))

    def undo(self, version):
        with self._lock:
            self.edits.check_version(version)
            return self.edits.undo()

    def redo(self, version):
        with self._lock:
            self.edits.check_version(version)
            return self.edits.redo()

    def _check_change(self, version, point, frame):
        if self.mode != "review":
            raise InputError("no run to change yet: place the start points and track first")
        self.edits.check_version(version)
        self._check_idle()
        return self.edits.point_index(point), self.edits.frame_index(frame)

    def _check_idle(self):
        if self._jobs.busy:
            raise Busy(f"a {self.job.kind} is running: wait for it or cancel it")

    # ------------------------------------------------------------- jobs
    def retrack(self, version, frame, point, direction="forward", limit=None):
        """Start re-tracking ``point`` from ``frame`` in a thread; returns the Job."""
        with self._lock:
            j, frame = self._check_change(version, point, frame)
            snapshot, name = result_from(self.arrays, self.result), self.names[j]

            def work(job):
                patch, refits = retrack_refitted(snapshot, self.store, j, frame, limit=limit,
                                                 direction=direction, progress=job.progress,
                                                 cancelled=job.cancel.is_set)
                label = views.retrack_label(name, direction, frame, patch, refits)
                patches = [q for q in [patch, *refits] if q.n_frames]
                with self._lock:
                    self.edits.commit(Change(label, patches)) if patches else self.edits.note(label)
                    # The page's message (not the undo list's label) says what is left.
                    self.edits.message = f"{label}; {views.still_flagged(self.arrays, j, name)}"
                    return self.edits.message
            return self._jobs.start(f"re-track {direction}", work)

    def save(self, version, calibration=KEEP):
        """Start writing the run's files (a Job): the data files, the pictures the run had,
        edits.csv and result.json; a ``calibration`` (a dict; None: pixels) is kept from now on."""
        with self._lock:
            if self.mode != "review":
                raise InputError("nothing to save yet: track first")
            self.edits.check_version(version)
            self._check_idle()
            npz = os.path.join(self.run_dir, "result.npz")
            files.check_unchanged(npz, self._fingerprint)
            if calibration is not KEEP:
                self.info["calibration"] = Calibration.checked(calibration)
            result = result_from(self.arrays, self.result)
            edits = self._earlier_edits + self.edits.unsaved_edits()
            top = self.edits.top_id()

            def work(job):
                self._write(result, edits, job)
                with self._lock:
                    self.edits.mark_saved(top)
                    self._fingerprint = files.fingerprint(npz)
                    self.result = result
                    files.remove_autosave(self.run_dir)
                    self.edits.note(f"saved to {self.run_dir}")
                return self.message
            return self._jobs.start("save", work)

    def start_tracking(self, points, params=None, keyframes=None):
        """Track the placed ``points`` ({name: (x, y)} in frame 0, in order) and
        ``keyframes`` ({frame: {name: (x, y)}}) into the run folder (a Job)."""
        with self._lock:
            if self.mode != "place":
                raise InputError("this run is tracked already")
            self._check_idle()
            names, start_points = placed_points(points)
            if self.n_frames < 2:
                raise InputError(f"{self.store.description} has one frame: nothing to track")
            later = placed_keyframes(keyframes, names, self.n_frames, self.store.shape)
            options = RunOptions.of(params or Params(), quiet=True)

            def work(job):
                result = track_placed(self.store, job, self.run_dir, names, start_points,
                                      options, self.info["input_path"], later)
                if result is None:
                    return "tracking cancelled; nothing written"
                with self._lock:
                    self._load(result, files.read_json(os.path.join(self.run_dir, "result.json")))
                    self.edits.note(f"tracked {len(names)} points through {result.n_frames} "
                                    f"frames into {self.run_dir}", spans=None)
                return self.message
            return self._jobs.start("tracking", work)

    def cancel(self):
        """Ask the running job to stop (re-tracking keeps what it did)."""
        with self._lock:
            return self._jobs.cancel()

    def wait(self, timeout=None):
        """Block until the running job ends (for scripts and tests); returns it."""
        return self._jobs.wait(timeout)

    # ------------------------------------------------------------- files
    def _noted(self, message):
        with self._lock:
            self.edits.note(message)

    def _write(self, result, edits, job):
        listed = self.info.get("files", [])
        frames = (StoreSource(self.store, job, result.n_frames) if "overlay.mp4" in listed
                  else None)
        self.info = files.write_reviewed(self.run_dir, self.info, result, edits, frames)

    def _autosave(self):
        """Keep the unsaved changes beside the run; remove them once saved."""
        if not self.dirty:
            files.remove_autosave(self.run_dir)
            return
        files.write_autosave(self.run_dir, self._fingerprint, self.edits.unsaved_edits(),
                             {name: self.arrays[name] for name in FIELDS})

    def _restore_autosave(self):
        change = files.autosaved_change(self.run_dir, self._fingerprint, self.arrays)
        if change is not None:
            self.edits.commit(change)
            warnings.warn(f"restored {len(change.edits)} unsaved edits of an earlier review of "
                          f"{self.run_dir} (undo drops them; save keeps them)", stacklevel=3)

