# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The lean step (private): what ``fantrack._frames`` shares of
``fantrack._lean``: the views of a tracker's point states, the lean step
itself, and the rules of a common frame, written once for both."""
from fantrack._config cimport StepConfig

cdef extern from "Python.h":
    const Py_ssize_t PY_SSIZE_T_MAX
    const Py_ssize_t PY_SSIZE_T_MIN


cdef inline Py_ssize_t _since(Py_ssize_t now, Py_ssize_t then) noexcept nogil:
    """Frames from ``then`` to ``now``, saturated at Py_ssize_t's range (a
    counter a caller spoilt must not overflow)."""
    if then < 0 and now > PY_SSIZE_T_MAX + then:
        return PY_SSIZE_T_MAX
    if then > 0 and now < PY_SSIZE_T_MIN + then:
        return PY_SSIZE_T_MIN
    return now - then


cdef class PointViews:
    # The point states' arrays as last seen (re-viewed when replaced).
    cdef object _pts, _anchors_obj, _offsets_obj, _references_obj, _earlier_obj
    cdef object _active_obj, _from_obj, _predicted_obj, _doubted_obj, _at_obj, _gap_obj
    cdef const double[:, :, ::1] anchors
    cdef const double[:, ::1] offsets
    cdef const double[:, :, :, ::1] references
    cdef const double[:, :, :, ::1] earlier_anchors
    cdef const double[:, :, ::1] earlier_offsets
    cdef const Py_ssize_t[::1] earlier_counts
    cdef const unsigned char[::1] active
    cdef const Py_ssize_t[::1] history_from
    cdef Py_ssize_t[::1] n_predicted
    cdef unsigned char[::1] doubted
    cdef const Py_ssize_t[::1] searched_at, search_gap

    cdef view(self, pts, Py_ssize_t n, Py_ssize_t wv, Py_ssize_t wu)


cdef class LeanStep:
    cdef StepConfig config
    cdef Py_ssize_t n, wv, wu
    cdef double doubt_below
    cdef signed char tracked_status
    cdef object record_type, nsets_type, outcome_type
    cdef PointViews pv
    # The motion history and depths of a frame (the last m <= 3 positions).
    cdef double[:, :, ::1] hist
    cdef Py_ssize_t[::1] depth


    cdef _take_tracked(self, list tracked)
    cdef _kernel(self, frame, const double[:, :, ::1] templates, const double[:, :, ::1] hist,
                 double[:, :, ::1] rows, Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best,
                 double[:, :, ::1] fresh, Py_ssize_t[::1] n_region, double[::1] phi_max,
                 double[::1] reference_phi, double[:, ::1] tracked, double[:, ::1] reported,
                 double[::1] phi, double[::1] score, double[::1] confidence,
                 unsigned char[::1] near_edge, int threads)


# The rules of a common frame, for LeanStep.run and run_frames alike.
cdef inline bint goes_on(PointViews pv, Py_ssize_t a, Py_ssize_t index) noexcept nogil:
    """Point a is doubted already and no search for it is due in frame
    ``index``: Recovery.doubt does nothing for it (no groups, no person)."""
    return pv.doubted[a] and _since(index, pv.searched_at[a]) < pv.search_gap[a]


cdef inline bint keeps_common(LeanStep ls, Py_ssize_t a, Py_ssize_t kept, bint near_edge,
                               double confidence, bint strayed,
                               Py_ssize_t index) noexcept nogil:
    """Searched point a leaves frame ``index`` common: it matched
    (``kept`` candidates), not by the border, and is not newly doubtful
    (of low confidence, or ``strayed`` from its neighbours) unless its
    doubt goes on with no search due."""
    cdef double db = ls.doubt_below
    if kept == 0 or near_edge:
        return False
    return not (db > 0.0 and (confidence < db or strayed) and not goes_on(ls.pv, a, index))


cdef inline void settle_point(LeanStep ls, Py_ssize_t a, Py_ssize_t kept, double confidence,
                               bint strayed, const double[:, :, ::1] templates,
                               double[:, :, ::1] fresh) noexcept nogil:
    """Point a's state for a common frame: a match ends its predicted
    frames and, where it is sure again, its doubt; a point not searched
    keeps its template (``templates[a]`` into ``fresh[a]``)."""
    cdef double db = ls.doubt_below
    cdef Py_ssize_t k, c
    if kept > 0:
        ls.pv.n_predicted[a] = 0
        if db > 0.0 and not (confidence < db or strayed):
            ls.pv.doubted[a] = 0
    else:
        for k in range(templates.shape[1]):
            for c in range(templates.shape[2]):
                fresh[a, k, c] = templates[a, k, c]
