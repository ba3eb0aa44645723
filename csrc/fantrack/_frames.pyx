# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""A run of common frames settled in one call (private): :func:`run_frames`,
checking what it indexes before it releases the GIL once for them all; each
frame stepped and settled as :meth:`fantrack._lean.LeanStep.run` would, by
the same rules (``_lean.pxd``)."""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc

import numpy as np

from fantrack._checks cimport _check_length, _check_stack, _unfit_history
from fantrack._config cimport Fan, StepSettings, _Scratch
from fantrack._lean cimport LeanStep, PointViews, _since, keeps_common, settle_point
from fantrack._lean import MAX_FRAMES
from fantrack._ncc cimport pixel_t
from fantrack._step cimport _chosen_fields, _fan_space, _lay_fans, _step_all


def run_frames(LeanStep lean, pts, list tracked, list frames, Py_ssize_t index, last_status,
               strayed, bint searches_due):
    """Step and settle frames ``index``, ``index + 1``, ... (``frames``) with
    the lean step ``lean``
    in one call that releases the GIL once, for as long as each is a
    common frame that :meth:`LeanStep.run` would settle, none tests the
    neighbours and no lost point's search falls due in it.

    One step a frame (one thread), each from the positions and templates
    the frames before it left, as :meth:`LeanStep.run` with ``threads`` 1 would
    take them frame by frame: the same records and state, to the bit.

    Parameters
    ----------
    pts, tracked, last_status : as :meth:`LeanStep.run`'s, for frame ``index``.
    frames : list of ndarray, each shape (H, W)
        1 to MAX_FRAMES frames in the kernel's layout, of one shape and
        pixel type, whose smoothing does not depend on the points
        (``MatchedFrame.around`` of them is the whole frame).
    strayed : ndarray of uint8, shape (J,)
        ``Neighbours.known`` of every one of these frames (none tests).
    searches_due : bool
        Whether the tracker searches for lost points (a frame in which a
        lost point's search falls due is not settled here).

    Returns
    -------
    list of FrameRecord
        The records of the frames settled, in order: the first k of
        ``frames`` (k may be 0). ``pts`` took their matches as
        :meth:`LeanStep.run` takes a common frame's; frame ``index + k`` and those
        after it were not changed by the call.
    """
    cdef Py_ssize_t n = lean.n, wv = lean.wv, wu = lean.wu, m = len(tracked)
    cdef Py_ssize_t count = len(frames), f
    cdef Py_ssize_t n_max = lean.config.s.n_max
    if strayed is None:
        raise TypeError("strayed must be a uint8 array: run_frames takes no frame that "
                        "tests the neighbours")
    cdef const signed char[::1] before = last_status
    cdef const unsigned char[::1] off = strayed
    lean.pv.view(pts, n, wv, wu)
    _check_length("last_status", before.shape[0], n)
    _check_length("strayed", off.shape[0], n)
    templates_obj = pts.templates
    cdef const double[:, :, ::1] templates = templates_obj
    _check_stack("templates", templates, n, wv, wu)
    lean._take_tracked(tracked)
    if not 1 <= count <= MAX_FRAMES:
        raise ValueError(f"frames must hold 1 to {MAX_FRAMES} frames, got {count}")
    first = frames[0]
    for frame in frames:
        if not isinstance(frame, np.ndarray) or frame.ndim != 2:
            raise ValueError(f"frames must be 2-dimensional arrays, got "
                             f"{getattr(frame, 'shape', type(frame).__name__)}")
        if frame.shape != first.shape or frame.dtype != first.dtype:
            raise ValueError(f"frames must have one shape and pixel type, got "
                             f"{first.shape} {first.dtype} and {frame.shape} {frame.dtype}")
    if first.shape[0] < wv or first.shape[1] < wu:
        raise ValueError(f"the {first.shape[1]}x{first.shape[0]} frames are smaller "
                         f"than the {wu}x{wv} window")
    cdef _FrameBatch batch = _FrameBatch(count, n, n_max, wv, wu)
    cdef const unsigned char[:, ::1] f8
    cdef const unsigned short[:, ::1] f16
    cdef const float[:, ::1] f32
    cdef const double[:, ::1] f64
    kind = first.dtype.char
    if kind == "B":
        f8 = first
        settled = _settle_frames(lean, f8, frames, templates, before, off, index, m,
                                 searches_due, batch)
    elif kind == "H":
        f16 = first
        settled = _settle_frames(lean, f16, frames, templates, before, off, index, m,
                                 searches_due, batch)
    elif kind == "f":
        f32 = first
        settled = _settle_frames(lean, f32, frames, templates, before, off, index, m,
                                 searches_due, batch)
    else:
        f64 = first
        settled = _settle_frames(lean, f64, frames, templates, before, off, index, m,
                                 searches_due, batch)
    records = []
    for f in range(settled):
        records.append(lean.record_type(
            batch.tracked_obj[f], batch.reported_obj[f], batch.status_obj[f],
            batch.phi_obj[f], batch.score_obj[f],
            lean.nsets_type(batch.rows_obj[f], batch.n_keep_obj[f]), batch.best_obj[f],
            batch.reference_phi_obj[f]))
    if settled:
        pts.templates = batch.fresh_obj[settled - 1]
    return records


cdef class _FrameBatch:
    """The outputs of :func:`run_frames`: per frame as a record
    holds them (count, J, ...), and one frame's step outputs no record keeps
    (J,), the arrays and their views both."""

    cdef object rows_obj, n_keep_obj, best_obj, fresh_obj, tracked_obj, reported_obj
    cdef object phi_obj, score_obj, reference_phi_obj, status_obj
    cdef double[:, :, :, ::1] rows, fresh
    cdef Py_ssize_t[:, ::1] n_keep, best
    cdef double[:, :, ::1] tracked, reported
    cdef double[:, ::1] phi, score, reference_phi
    cdef signed char[:, ::1] status
    cdef Py_ssize_t[::1] n_region
    cdef double[::1] phi_max, confidence
    cdef unsigned char[::1] near_edge

    def __cinit__(self, Py_ssize_t count, Py_ssize_t n, Py_ssize_t n_max, Py_ssize_t wv,
                  Py_ssize_t wu):
        empty, intp = np.empty, np.intp
        self.rows_obj = empty((count, n, n_max, 6))
        self.n_keep_obj = empty((count, n), intp)
        self.best_obj = empty((count, n), intp)
        self.fresh_obj = empty((count, n, wv, wu))
        self.tracked_obj = empty((count, n, 2))
        self.reported_obj = empty((count, n, 2))
        self.phi_obj = empty((count, n))
        self.score_obj = empty((count, n))
        self.reference_phi_obj = empty((count, n))
        self.status_obj = empty((count, n), np.int8)
        self.rows, self.fresh = self.rows_obj, self.fresh_obj
        self.n_keep, self.best = self.n_keep_obj, self.best_obj
        self.tracked, self.reported = self.tracked_obj, self.reported_obj
        self.phi, self.score = self.phi_obj, self.score_obj
        self.reference_phi, self.status = self.reference_phi_obj, self.status_obj
        self.n_region = empty(n, intp)
        self.phi_max = empty(n)
        self.confidence = empty(n)
        self.near_edge = empty(n, np.uint8)


cdef Py_ssize_t _settle_frames(LeanStep ls, const pixel_t[:, ::1] frame0, list frames,
                               const double[:, :, ::1] templates,
                               const signed char[::1] last_status,
                               const unsigned char[::1] off, Py_ssize_t index, Py_ssize_t m,
                               bint searches_due, _FrameBatch b) except -1:
    """:func:`run_frames`' frames (``frame0`` the first, of the
    pixel type it is specialised for) on checked arguments: how many it
    settled."""
    cdef StepSettings* s = &ls.config.s
    cdef PointViews pv = ls.pv
    cdef Py_ssize_t n = ls.n, wv = ls.wv, wu = ls.wu, u = wu // 2, v = wv // 2
    cdef Py_ssize_t count = len(frames), f = 0, a, mf, now, unfit_row
    cdef Py_ssize_t side = 2 * s.anchor_radius + 1, bw_max, bh_max
    cdef bint common, has_earlier = pv.earlier_anchors is not None
    # A fan's search box is at most 2 R + 2 pixels wide before the window's
    # margins (the scan's span and the vertex): scratch for the largest, so
    # that no frame needs more.
    cdef Py_ssize_t reach = <Py_ssize_t>ceil(2.0 * s.v_max) + 4
    cdef Py_ssize_t cols_cap = max(side + 2 * u, reach + 2 * u) + 1
    cdef Py_ssize_t rows_cap = max(side + 2 * v, reach + 2 * v) + 1
    # Each frame's view, taken with the GIL (a list of views is no C type).
    cdef const pixel_t[:, ::1] f1 = frame0, f2 = frame0, f3 = frame0, f4 = frame0
    cdef const pixel_t[:, ::1] f5 = frame0, f6 = frame0, frame
    if count > 1:
        f1 = frames[1]
    if count > 2:
        f2 = frames[2]
    if count > 3:
        f3 = frames[3]
    if count > 4:
        f4 = frames[4]
    if count > 5:
        f5 = frames[5]
    if count > 6:
        f6 = frames[6]
    cdef const double[:, :, ::1] tmpl_now = templates
    cdef const signed char[::1] before = last_status
    cdef double[:, :, ::1] hist, fresh_now
    cdef Fan* fans = NULL
    cdef double* previous = NULL
    _fan_space(n, &fans, &previous)
    cdef _Scratch scratch = None
    try:
        scratch = ls.config._take_scratch(1, wv, wu, side, rows_cap, cols_cap)
        with nogil:
            while f < count:
                if f == 0:
                    frame = frame0
                elif f == 1:
                    frame = f1
                elif f == 2:
                    frame = f2
                elif f == 3:
                    frame = f3
                elif f == 4:
                    frame = f4
                elif f == 5:
                    frame = f5
                else:
                    frame = f6
                now = index + f
                mf = min(m + f, 3)
                hist = ls.hist[:, 3 - mf:, :]
                for a in range(n):
                    ls.depth[a] = min(max(_since(now, pv.history_from[a]), 1), 3)
                if _unfit_history(hist, ls.depth, pv.active, &unfit_row) >= 0:
                    break               # (run raises for it)
                # The step, as _step_core's with one chunk.
                bw_max = side + 2 * u
                bh_max = side + 2 * v
                _lay_fans(s, hist, ls.depth, pv.active, u, v, frame, fans, previous, &bw_max,
                          &bh_max)
                if bw_max + 1 > cols_cap or bh_max + 1 > rows_cap:
                    break               # (never, by the bound above)
                _step_all(s, tmpl_now, pv.anchors, pv.offsets, pv.references, frame, hist,
                          pv.active, fans, previous, 0, n, b.rows[f], b.n_keep[f], b.best[f],
                          b.fresh[f], b.n_region, b.phi_max, b.reference_phi[f],
                          scratch.tmpl[0], scratch.isum[0], scratch.isq[0], scratch.vals[0],
                          scratch.grid[0], scratch.top_xy[0], scratch.top_phi[0],
                          scratch.neigh[0], scratch.cross[0], scratch.scanned[0],
                          scratch.runs[0], scratch.norm[0], pv.earlier_anchors,
                          pv.earlier_offsets, pv.earlier_counts, has_earlier)
                _chosen_fields(s, b.rows[f], b.best[f], b.reference_phi[f], u, v,
                               frame.shape[1], frame.shape[0], b.tracked[f], b.reported[f],
                               b.phi[f], b.score[f], b.confidence, b.near_edge)
                # A common frame, as run decides it, and no lost point's
                # search due in it.
                common = True
                for a in range(n):
                    if not pv.active[a]:
                        if searches_due and _since(now, pv.searched_at[a]) >= pv.search_gap[a]:
                            common = False
                            break
                    elif not keeps_common(ls, a, b.n_keep[f, a], b.near_edge[a],
                                          b.confidence[a], off[a], now):
                        common = False
                        break
                if not common:
                    break
                # Settled, as run settles it.
                fresh_now = b.fresh[f]
                for a in range(n):
                    b.status[f, a] = ls.tracked_status if b.n_keep[f, a] > 0 else before[a]
                    settle_point(ls, a, b.n_keep[f, a], b.confidence[a], off[a], tmpl_now,
                                 fresh_now)
                tmpl_now = fresh_now
                before = b.status[f]
                # The next frame's history: this one's tracking positions last.
                for a in range(n):
                    ls.hist[a, 0, 0] = ls.hist[a, 1, 0]
                    ls.hist[a, 0, 1] = ls.hist[a, 1, 1]
                    ls.hist[a, 1, 0] = ls.hist[a, 2, 0]
                    ls.hist[a, 1, 1] = ls.hist[a, 2, 1]
                    ls.hist[a, 2, 0] = b.tracked[f, a, 0]
                    ls.hist[a, 2, 1] = b.tracked[f, a, 1]
                f += 1
    finally:
        if scratch is not None:
            ls.config._give_back(scratch)
        free(fans)
        free(previous)
    return f
