"""The points of a run as a person corrects them: every change on an undo
stack, versions that refuse a change made on an older one, and what each
version changed (so a page fetches only that)."""
from __future__ import annotations

import datetime
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from fantrack._validation import InputError, InputTypeError
from fantrack.result import csv_number
from fantrack.status import Status
from fantrack.tracking.retrack import Patch, apply_patch, result_arrays

__all__ = ["Change", "Conflict", "EditModel", "KEEP_SPANS"]

#: Versions whose changes are remembered for the page to fetch only those.
KEEP_SPANS = 200


class Conflict(InputError):
    """A change asked for from a version of the run that is no longer current
    (another tab changed it), or a run folder rewritten by someone else.

    Examples
    --------
    >>> issubclass(Conflict, ValueError)     # bad input, as the web page sees it: 409
    True
    """


@dataclass
class Change:
    """One undoable step: the patches it applied and the rows they replaced.

    Examples
    --------
    >>> from fantrack.tracking.retrack import Patch
    >>> Change("move knee in frame 5", [Patch(2, 5, 6, {}, "edit")]).spans
    [(2, 5, 6)]
    """

    label: str
    after: list
    before: list = field(default_factory=list)
    edits: list = field(default_factory=list)
    id: int = field(default_factory=itertools.count(1).__next__)

    @property
    def spans(self):
        """(point, start, stop) of every patch it applied."""
        return [(p.point, p.start, p.stop) for p in self.after]


class EditModel:
    """A run's arrays as they are being corrected, with undo, redo and versions.

    ``on_change()`` is called after every change of the points (an autosave).
    Without a run loaded yet the model still counts versions (messages).

    Examples
    --------
    >>> from fantrack import synthetic, track
    >>> seq = synthetic.runner(length=8, seed=1)
    >>> model = EditModel()
    >>> model.load(track(seq.frames, seq.points[:3], names=seq.names))
    >>> model.move(model.point_index("knee"), 5, 250.0, 300.0)
    1
    >>> model.undo_label, model.dirty, model.changes_since(0)["spans"], model.last_moved()
    ('move knee in frame 5', True, [['knee', 5, 6]], [['knee', 5, 6]])
    >>> model.undo()
    2
    >>> model.dirty
    False
    """

    def __init__(self, on_change=None):
        self.version = 0
        self.message = ""
        self.names = ()
        self.arrays = None
        self.n_frames = 0
        self._undo, self._redo = [], []
        self._saved_id = None           # id of the change on top of undo at the last save
        self._spans = {}                # version -> what reaching it changed
        self._on_change = on_change or (lambda: None)

    def load(self, result):
        """Take the arrays of ``result`` (a :class:`~fantrack.Result`) as they are now."""
        self.arrays = result_arrays(result)
        self.names = tuple(result.names)
        self.n_frames = result.n_frames

    # ------------------------------------------------------------- reading
    @property
    def dirty(self):
        """Whether there are changes not saved."""
        return self._top() != self._saved_id

    @property
    def undo_label(self):
        return self._undo[-1].label if self._undo else None

    @property
    def redo_label(self):
        return self._redo[-1].label if self._redo else None

    def unsaved_edits(self):
        """The edits.csv rows of every change on the undo stack, oldest first."""
        return [e for c in self._undo for e in c.edits]

    def changes_since(self, version):
        """What changed after ``version``: ``{"version": now, "spans": [[point
        name, start, stop], ...]}``, or spans None when that is not known any
        more (or the run itself changed): then read everything again."""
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

    def last_moved(self):
        """``[[point name, start, stop], ...]`` of the latest version that
        moved points (what the page marks as re-solved); [] when none is
        remembered."""
        for v in range(self.version, max(self.version - KEEP_SPANS, 0), -1):
            spans = self._spans.get(v)
            if spans is None:
                return []           # a whole new run, or forgotten: nothing to mark
            moved = [[self.names[j], a, b] for j, a, b in spans if b > a]
            if moved:
                return moved
        return []

    # ------------------------------------------------------------- checks
    def check_version(self, version):
        """Conflict unless ``version`` is the current one."""
        if not isinstance(version, int) or isinstance(version, bool):
            raise InputTypeError(f"version must be an integer, got {type(version).__name__}")
        if version != self.version:
            raise Conflict(f"the run changed since version {version} (now {self.version}), "
                           f"in another tab perhaps: reloaded, please redo the change")

    def point_index(self, point):
        """The index of ``point``, given by name or index."""
        if isinstance(point, str) and point in self.names:
            return self.names.index(point)
        if isinstance(point, int) and not isinstance(point, bool) \
                and 0 <= point < len(self.names):
            return point
        raise InputError(f"point={point!r}: the points are {', '.join(self.names)} "
                         f"(or their indices 0 to {len(self.names) - 1})")

    def frame_index(self, frame):
        """``frame``, checked to be a frame of the run."""
        if not isinstance(frame, int) or isinstance(frame, bool) \
                or not 0 <= frame < self.n_frames:
            raise InputError(f"frame={frame!r}: frames are 0 to {self.n_frames - 1}")
        return frame

    # ------------------------------------------------------------- changes
    def move(self, j, frame, x, y):
        """Put point ``j`` at (x, y) in ``frame``, as placed by hand; the new version."""
        row = _row(j, frame, (x, y), Status.MANUAL, conf=1.0)
        return self.commit(Change(f"move {self.names[j]} in frame {frame}", [row],
                                  edits=[self._edit(j, frame, (x, y))]))

    def remove(self, j, frame):
        """Point ``j`` not to be seen in ``frame`` (no position, status lost)."""
        row = _row(j, frame, (math.nan, math.nan), Status.LOST, conf=0.0)
        return self.commit(Change(f"remove {self.names[j]} in frame {frame}", [row],
                                  edits=[self._edit(j, frame, (math.nan, math.nan))]))

    def undo(self):
        if not self._undo:
            raise InputError("nothing to undo")
        change = self._undo.pop()
        for patch in reversed(change.before):
            apply_patch(self.arrays, patch)
        self._redo.append(change)
        return self._bump(f"undid {change.label}", change.spans)

    def redo(self):
        if not self._redo:
            raise InputError("nothing to redo")
        change = self._redo.pop()
        change.before = [apply_patch(self.arrays, p) for p in change.after]
        self._undo.append(change)
        return self._bump(f"redid {change.label}", change.spans)

    def commit(self, change):
        """Apply ``change`` on top of the undo stack; the new version."""
        change.before = [apply_patch(self.arrays, p) for p in change.after]
        self._undo.append(change)
        self._redo.clear()
        return self._bump(change.label, change.spans)

    def mark_saved(self, top):
        """The run's files hold the changes up to the one whose id is ``top``
        (:meth:`top_id` when the save started)."""
        self._saved_id = top

    def top_id(self):
        """Id of the change on top of the undo stack (None when it is empty)."""
        return self._top()

    def note(self, message, spans=()):
        """A new version that changes no point (a message, a save), or with
        ``spans`` None the whole run (a new one loaded); the new version."""
        self.version += 1
        self.message = message
        self._spans[self.version] = None if spans is None else list(spans)
        self._spans.pop(self.version - KEEP_SPANS, None)
        return self.version

    def _top(self):
        return self._undo[-1].id if self._undo else None

    def _bump(self, message, spans):
        self.note(message, spans)
        self._on_change()
        return self.version

    def _edit(self, j, frame, new):
        old = self.arrays["points"][frame, j]
        now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        return (frame, self.names[j], csv_number(old[0]), csv_number(old[1]),
                csv_number(new[0]), csv_number(new[1]), now)


def _row(j, frame, xy, status, conf):
    """A one-frame Patch: point j at ``xy`` with ``status``, no match evidence."""
    values = {"points": np.array([xy], float), "status": np.array([status], np.int8),
              "phi": np.array([math.nan]), "score": np.array([math.nan]),
              "reference_phi": np.array([math.nan]), "confidence": np.array([conf]),
              "disagreement": np.array([math.nan]), "round_trip": np.array([math.nan])}
    return Patch(j, frame, frame + 1, values, "edit")
