# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""A step's settings and scratch space (private): what the search and the
step (``fantrack._search``, ``fantrack._step``) and the lean step share."""


from fantrack._ncc cimport pixel_t


# Positions further out than MAX_COORDINATE are refused: fan boxes are cast
# to integers. Displacements shorter than ZERO_MOTION count as "no motion"
# (fantrack.method.evaluation).
cdef extern from *:
    """
    #define FT_MAX_COORDINATE 1e9
    #define FT_ZERO_MOTION 1e-9
    """
    const double MAX_COORDINATE "FT_MAX_COORDINATE"
    const double ZERO_MOTION "FT_ZERO_MOTION"


# Columns of step_points' N-set rows (as fantrack.record's): tracking x, y;
# reported x, y; Phi; F.
cdef enum:
    _TX, _TY, _RX, _RY, _PHI, _SCORE, _ROW_WIDTH

# Sub-pixel modes, as StepConfig takes them by name.
cdef enum:
    SUBPIXEL_OFF, SUBPIXEL_REPORT, SUBPIXEL_TRACK


cdef struct StepSettings:
    # Everything step_points needs besides the arrays (fantrack.Params' names).
    double threshold, theta, v_max, beta_min, beta_max, r_min, w1, w2, w3, v0
    double anchor_threshold
    Py_ssize_t n_max, anchor_radius
    int subpixel
    # The confidence model (fantrack.method.confidence.COEFFICIENTS): intercept,
    # weight of reference_phi, weight of Phi.
    double c0, c_ref, c_phi


cdef struct Fan:
    # One point's fan, laid out: vertex (px, py), unit axis (ax, ay) unless a
    # full disc, cos(beta/2), radius; the scan box clipped to where windows
    # fit; the vertex pixel and whether its window fits.
    double px, py, ax, ay, cos_half, radius
    Py_ssize_t x_lo, x_hi, y_lo, y_hi, vx, vy
    bint full, vertex_ok


cdef struct Search:
    # What a fan search found besides its top list.
    Py_ssize_t n_region, n_above, n_kept
    double phi_max


cdef class _Scratch:
    cdef double[:, :, ::1] tmpl, isum, isq, vals, grid, neigh, scanned, norm
    cdef double[:, ::1] cross, top_phi
    cdef Py_ssize_t[:, :, ::1] top_xy, runs


cdef class StepConfig:
    cdef StepSettings s
    # step_points' scratch space, kept between calls (a tracker's matcher
    # steps with one config frame after frame): its shape, and whether a call
    # is using it now (another call at the same time gets space of its own).
    cdef _Scratch _scratch
    cdef Py_ssize_t _chunks, _wv, _wu, _side, _rows, _cols
    cdef bint _busy

    cdef _Scratch _take_scratch(self, Py_ssize_t chunks, Py_ssize_t wv, Py_ssize_t wu,
                                Py_ssize_t side, Py_ssize_t rows, Py_ssize_t cols)
    cdef void _give_back(self, _Scratch scratch)
