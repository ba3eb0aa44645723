# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The lean step of fantrack's kernel (private): a tracker's common frame in
one call.

One entry point, :meth:`LeanStep.run` (a tracker's frame step, and its
common frame settled), checking what it indexes before it releases the GIL;
a run of common frames settles in one call through ``fantrack._frames``. The
step itself is ``fantrack._step``'s.
"""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc

import numpy as np

from fantrack._checks cimport (_check_earlier, _check_history, _check_length, _check_references,
                               _check_stack, _check_window_shape, _unfit_history)
from fantrack._config cimport Fan, MAX_COORDINATE, StepConfig, StepSettings, _Scratch
from fantrack._ncc cimport pixel_t
from fantrack._step cimport _chosen_fields, _lay_fans, _step_all, _step_core


cdef class PointViews:
    """A tracker's point states (``PointStates``) as the lean step reads and
    writes them: its arrays viewed in place, each re-viewed (and checked)
    only when the tracker replaced it."""

    def __init__(self):
        # (No earlier windows until the states have some: pts.earlier None.)
        self.earlier_anchors = None
        self.earlier_offsets = None
        self.earlier_counts = None

    cdef view(self, pts, Py_ssize_t n, Py_ssize_t wv, Py_ssize_t wu):
        """(Re-)view the arrays of ``pts`` (a ``PointStates`` of ``n`` points,
        windows ``wv`` by ``wu``) that it replaced since the last frame,
        checking their shapes before taking them; the earlier windows'
        counts, which index, are checked every frame."""
        cdef const double[:, :, ::1] stack
        cdef const double[:, ::1] pairs
        cdef const double[:, :, :, ::1] bank
        cdef const double[:, :, ::1] e_offsets
        cdef const Py_ssize_t[::1] counts
        cdef const unsigned char[::1] flags
        cdef const Py_ssize_t[::1] ints
        cdef Py_ssize_t[::1] writable_ints
        cdef unsigned char[::1] writable_flags
        obj = pts.anchors
        if obj is not self._anchors_obj:
            stack = obj
            _check_stack("anchors", stack, n, wv, wu)
            self.anchors, self._anchors_obj = stack, obj
        obj = pts.anchor_offsets
        if obj is not self._offsets_obj:
            pairs = obj
            _check_length("anchor_offsets", pairs.shape[0], n)
            _check_length("anchor_offsets' second axis", pairs.shape[1], 2)
            self.offsets, self._offsets_obj = pairs, obj
        obj = pts.references
        if obj is not self._references_obj:
            bank = obj
            _check_references(bank, n, wv, wu)
            self.references, self._references_obj = bank, obj
        obj = pts.earlier
        if obj is not self._earlier_obj:
            if obj is None:
                self.earlier_anchors = None
                self.earlier_offsets = None
                self.earlier_counts = None
            else:
                bank, e_offsets, counts = obj
                _check_earlier(bank, e_offsets, counts, n, wv, wu)
                self.earlier_anchors, self.earlier_offsets = bank, e_offsets
                self.earlier_counts = counts
            self._earlier_obj = obj
        elif obj is not None:
            # (Counts index the slots: a change in place is checked too.)
            _check_earlier(self.earlier_anchors, self.earlier_offsets, self.earlier_counts,
                           n, wv, wu)
        obj = pts.active
        if obj is not self._active_obj:
            flags = obj.view(np.uint8)
            _check_length("active", flags.shape[0], n)
            self.active, self._active_obj = flags, obj
        obj = pts.history_from
        if obj is not self._from_obj:
            ints = obj
            _check_length("history_from", ints.shape[0], n)
            self.history_from, self._from_obj = ints, obj
        obj = pts.n_predicted
        if obj is not self._predicted_obj:
            writable_ints = obj
            _check_length("n_predicted", writable_ints.shape[0], n)
            self.n_predicted, self._predicted_obj = writable_ints, obj
        obj = pts.doubted
        if obj is not self._doubted_obj:
            writable_flags = obj.view(np.uint8)
            _check_length("doubted", writable_flags.shape[0], n)
            self.doubted, self._doubted_obj = writable_flags, obj
        obj = pts.searched_at
        if obj is not self._at_obj:
            ints = obj
            _check_length("searched_at", ints.shape[0], n)
            self.searched_at, self._at_obj = ints, obj
        obj = pts.search_gap
        if obj is not self._gap_obj:
            ints = obj
            _check_length("search_gap", ints.shape[0], n)
            self.search_gap, self._gap_obj = ints, obj


cdef class LeanStep:
    """A tracker's frame step for the common frame, in one call.

    :meth:`run` steps every point a tracker searches (as :func:`step_points`)
    and, when the frame needs nothing of recovery (every searched point
    matched, none by the frame's border, none newly doubtful or due a
    search), also does what the tracker's Python would do next: the frame's
    status, the points' new templates and counters, and the frame's record.
    Otherwise it changes nothing and hands back the step's outcome for the
    tracker's own judging. Made once per tracker: the point states' arrays are
    read in place (their views re-taken only when the tracker replaces an
    array), and a frame costs one call instead of ~100 small NumPy ones.

    Parameters
    ----------
    config : StepConfig
    n_points, wv, wu : int
        J points, windows of wv rows by wu columns.
    doubt_below : float
        ``Params.doubt_below`` (0: matches are never doubted).
    tracked_status : int
        The status code of a matched point (``Status.TRACKED``).
    record_type, nsets_type, outcome_type : type
        ``fantrack.record.FrameRecord``, ``fantrack.record.NSets`` and
        ``fantrack.matching.StepOutcome``, which it makes.
    """

    def __init__(self, StepConfig config, Py_ssize_t n_points, Py_ssize_t wv, Py_ssize_t wu,
                 double doubt_below, int tracked_status, record_type, nsets_type,
                 outcome_type):
        if n_points < 1:
            raise ValueError(f"LeanStep: n_points={n_points} must be >= 1")
        _check_window_shape("LeanStep's window", wv, wu)
        if not (isfinite(doubt_below) and doubt_below >= 0.0):
            raise ValueError(f"LeanStep: doubt_below={doubt_below!r} must be finite and >= 0")
        self.config = config
        self.n, self.wv, self.wu = n_points, wv, wu
        self.doubt_below = doubt_below
        self.tracked_status = <signed char>tracked_status
        self.record_type, self.nsets_type = record_type, nsets_type
        self.outcome_type = outcome_type
        self.pv = PointViews()
        self.hist = np.zeros((n_points, 3, 2))       # (the views own their arrays)
        self.depth = np.ones(n_points, dtype=np.intp)

    cdef _take_tracked(self, list tracked):
        """Copy the last m = 1..3 frames' positions (``tracked``, each (J, 2),
        oldest first) into the last m rows of the history scratch, checking
        their shapes."""
        cdef Py_ssize_t n = self.n, m = len(tracked), a, k
        cdef const double[:, ::1] t
        if not 1 <= m <= 3:
            raise ValueError(f"tracked must hold 1 to 3 frames' positions, got {m}")
        for k in range(m):
            t = tracked[k]
            _check_length("tracked", t.shape[0], n)
            _check_length("tracked's second axis", t.shape[1], 2)
            for a in range(n):
                self.hist[a, 3 - m + k, 0] = t[a, 0]
                self.hist[a, 3 - m + k, 1] = t[a, 1]

    def run(self, pts, list tracked, frame, Py_ssize_t index, int threads, last_status,
            strayed, test=None):
        """Step frame ``index`` and, when it is a common frame, settle it.

        Parameters
        ----------
        pts : fantrack.tracking.pointstate.PointStates
            Read; changed only for a common frame.
        tracked : list of ndarray, each shape (J, 2)
            The tracking positions (x, y) of the last m = 1..3 frames, oldest
            first (``History.last_tracked``).
        frame : ndarray, shape (H, W)
            In the kernel's layout (``MatchedFrame.around``).
        index : int
            The frame's index.
        threads : int
            As :func:`step_points`'.
        last_status : ndarray of int8, shape (J,)
            The statuses of the frame before (a point not searched keeps its).
        strayed : ndarray of uint8, shape (J,), or None
            ``Neighbours.known(index)``: the points found strayed from their
            neighbours in this frame without a test (doubtful as a match of
            low confidence is), or None when this frame tests them.
        test : callable, optional
            For a frame that tests them: ``test(record) -> strayed`` (as
            above) from the frame's record, called once the frame is common
            but for that finding (and only when ``doubt_below`` > 0); without
            it such a frame is left to the tracker.

        Returns
        -------
        (True, record) : a common frame, settled
            ``record`` is its ``FrameRecord``; ``pts`` took the matches (new
            templates, no predicted frames, doubt cleared where the match is
            sure again).
        (False, (outcome, hist, depth)) : a frame for the tracker to judge
            The ``StepOutcome``, and the (J, m, 2) history and (J,) depths the
            step ran from; nothing was changed.
        """
        cdef Py_ssize_t n = self.n, wv = self.wv, wu = self.wu, m = len(tracked), a
        cdef Py_ssize_t n_max = self.config.s.n_max
        cdef const signed char[::1] before = last_status
        cdef double db = self.doubt_below
        cdef signed char[::1] status
        self.pv.view(pts, n, wv, wu)
        _check_length("last_status", before.shape[0], n)
        cdef const unsigned char[::1] off
        if strayed is not None:
            off = strayed
            _check_length("strayed", off.shape[0], n)
        templates_obj = pts.templates
        cdef const double[:, :, ::1] templates = templates_obj
        _check_stack("templates", templates, n, wv, wu)
        self._take_tracked(tracked)
        cdef double[:, :, ::1] hist = self.hist[:, 3 - m:, :]
        for a in range(n):
            # (PointStates.depths: 1..3 positions since the history restarted.)
            self.depth[a] = min(max(_since(index, self.pv.history_from[a]), 1), 3)
        _check_history(hist, self.depth, self.pv.active)
        if not isinstance(frame, np.ndarray) or frame.ndim != 2:
            raise ValueError(f"frame must be a 2-dimensional array, got "
                             f"{getattr(frame, 'shape', type(frame).__name__)}")
        if frame.shape[0] < wv or frame.shape[1] < wu:
            raise ValueError(f"the {frame.shape[1]}x{frame.shape[0]} frame is smaller than "
                             f"the {wu}x{wv} window")
        if threads < 1:
            raise ValueError(f"threads must be 1 or more, got {threads}")
        empty, intp = np.empty, np.intp
        rows_obj, n_keep_obj, best_obj = empty((n, n_max, 6)), empty(n, intp), empty(n, intp)
        fresh_obj, n_region_obj, phi_max_obj = empty((n, wv, wu)), empty(n, intp), empty(n)
        reference_phi_obj, tracked_obj, reported_obj = empty(n), empty((n, 2)), empty((n, 2))
        phi_obj, score_obj, confidence_obj = empty(n), empty(n), empty(n)
        near_obj = empty(n, np.bool_)
        cdef double[:, :, ::1] fresh = fresh_obj
        cdef Py_ssize_t[::1] n_keep = n_keep_obj
        cdef double[::1] confidence = confidence_obj
        cdef unsigned char[::1] near_edge = near_obj.view(np.uint8)
        self._kernel(frame, templates, hist, rows_obj, n_keep, best_obj, fresh, n_region_obj,
                     phi_max_obj, reference_phi_obj, tracked_obj, reported_obj, phi_obj,
                     score_obj, confidence, near_edge, threads)
        # A common frame: every searched point matched, none by the border,
        # none doubtful (of low confidence, or strayed) but those whose doubt
        # goes on without a search due (Recovery.doubt then does nothing).
        # First without the neighbours' finding, which may need this record.
        cdef bint common = strayed is not None or (test is not None or db <= 0.0)
        a = 0
        while common and a < n:
            if self.pv.active[a] and not keeps_common(self, a, n_keep[a], near_edge[a],
                                                      confidence[a], False, index):
                common = False
            a += 1
        if common:
            status_obj = empty(n, np.int8)
            record = self.record_type(tracked_obj, reported_obj, status_obj, phi_obj, score_obj,
                                      self.nsets_type(rows_obj, n_keep_obj), best_obj,
                                      reference_phi_obj)
            status = status_obj
            for a in range(n):
                # (A point not searched keeps its status.)
                status[a] = self.tracked_status if n_keep[a] > 0 else before[a]
            if db > 0.0:
                # (Without doubt, the tracker never asks the neighbours.)
                if strayed is None:
                    off = test(record)
                    _check_length("strayed", off.shape[0], n)
                for a in range(n):
                    if self.pv.active[a] and not keeps_common(self, a, n_keep[a], near_edge[a],
                                                              confidence[a], off[a], index):
                        common = False
                        break
        if not common:
            outcome = self.outcome_type(rows_obj, n_keep_obj, best_obj, fresh_obj, n_region_obj,
                                        phi_max_obj, reference_phi_obj, tracked_obj,
                                        reported_obj, phi_obj, score_obj, confidence_obj,
                                        near_obj)
            return False, (outcome, np.array(hist), np.array(self.depth))
        for a in range(n):
            # (off is bound only with doubt: without it no neighbours are asked.)
            settle_point(self, a, n_keep[a], confidence[a], db > 0.0 and off[a], templates,
                         fresh)
        pts.templates = fresh_obj
        return True, record

    @property
    def max_frames(self):
        """The most frames :meth:`run_frames` takes in one call."""
        return MAX_FRAMES

    cdef _kernel(self, frame, const double[:, :, ::1] templates, const double[:, :, ::1] hist,
                 double[:, :, ::1] rows, Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best,
                 double[:, :, ::1] fresh, Py_ssize_t[::1] n_region, double[::1] phi_max,
                 double[::1] reference_phi, double[:, ::1] tracked, double[:, ::1] reported,
                 double[::1] phi, double[::1] score, double[::1] confidence,
                 unsigned char[::1] near_edge, int threads):
        """_step_core on ``frame`` by its pixel type."""
        cdef const unsigned char[:, ::1] f8
        cdef const unsigned short[:, ::1] f16
        cdef const float[:, ::1] f32
        cdef const double[:, ::1] f64
        kind = frame.dtype.char
        if kind == "B":
            f8 = frame
            _core(self, f8, templates, hist, rows, n_keep, best, fresh, n_region, phi_max,
                  reference_phi, tracked, reported, phi, score, confidence, near_edge, threads)
        elif kind == "H":
            f16 = frame
            _core(self, f16, templates, hist, rows, n_keep, best, fresh, n_region, phi_max,
                  reference_phi, tracked, reported, phi, score, confidence, near_edge, threads)
        elif kind == "f":
            f32 = frame
            _core(self, f32, templates, hist, rows, n_keep, best, fresh, n_region, phi_max,
                  reference_phi, tracked, reported, phi, score, confidence, near_edge, threads)
        else:
            f64 = frame
            _core(self, f64, templates, hist, rows, n_keep, best, fresh, n_region, phi_max,
                  reference_phi, tracked, reported, phi, score, confidence, near_edge, threads)


cdef int _core(LeanStep ls, const pixel_t[:, ::1] frame, const double[:, :, ::1] templates,
               const double[:, :, ::1] hist, double[:, :, ::1] rows, Py_ssize_t[::1] n_keep,
               Py_ssize_t[::1] best, double[:, :, ::1] fresh, Py_ssize_t[::1] n_region,
               double[::1] phi_max, double[::1] reference_phi, double[:, ::1] tracked,
               double[:, ::1] reported, double[::1] phi, double[::1] score,
               double[::1] confidence, unsigned char[::1] near_edge, int threads) except -1:
    """The step of ``ls``'s points, their states' views as the last one
    taken, on ``frame`` (of the pixel type it is specialised for)."""
    cdef PointViews pv = ls.pv
    return _step_core(ls.config, templates, pv.anchors, pv.offsets, pv.references, frame, hist,
                      ls.depth, pv.active, rows, n_keep, best, fresh, n_region, phi_max,
                      reference_phi, tracked, reported, phi, score, confidence, near_edge,
                      threads, pv.earlier_anchors, pv.earlier_offsets, pv.earlier_counts)


#: The most frames :meth:`LeanStep.run_frames` settles in one call (the
#: neighbours' test frames, every eighth, are run one by one anyway).
MAX_FRAMES = 7
