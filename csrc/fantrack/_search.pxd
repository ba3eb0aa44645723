# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The two searches of a point's step (private): its fan, NCC at every pixel
of it, and the anchor's pull, for the step (``fantrack._step``)."""
from fantrack._config cimport Fan, Search, StepSettings
from fantrack._ncc cimport pixel_t

from libc.math cimport sqrt


cdef Fan _fan_layout(double px, double py, double mx, double my, double beta, double radius,
                     Py_ssize_t u, Py_ssize_t v, Py_ssize_t width,
                     Py_ssize_t height) noexcept nogil

cdef bint _search_box(const Fan* fan, Py_ssize_t u, Py_ssize_t v, Py_ssize_t width,
                      Py_ssize_t height, Py_ssize_t* x0, Py_ssize_t* y0, Py_ssize_t* bw,
                      Py_ssize_t* bh) noexcept nogil

cdef Search _search_fan(const double[:, ::1] template, const pixel_t[:, ::1] frame,
                        const Fan* fan, double threshold, Py_ssize_t[:, ::1] top_xy,
                        double[::1] top_phi, double[:, ::1] top_neighbours,
                        double[:, ::1] tmpl, double[:, ::1] isum, double[:, ::1] isq,
                        double[:, ::1] vals, double[::1] cross, double[:, ::1] scanned,
                        Py_ssize_t[:, ::1] runs, double[:, ::1] norm) noexcept nogil

cdef double _anchor_best(const double[:, ::1] anchor, const pixel_t[:, ::1] frame, double px,
                         double py, Py_ssize_t radius, bint refine, double* found, double* fine,
                         double[:, ::1] tmpl, double[:, ::1] isum, double[:, ::1] isq,
                         double[:, ::1] vals, double[:, ::1] g,
                         double[:, ::1] norm) noexcept nogil

cdef Fan _predicted_fan(const double[:, ::1] history, const StepSettings* s, Py_ssize_t u,
                        Py_ssize_t v, Py_ssize_t width, Py_ssize_t height,
                        double* previous) noexcept nogil

cdef void _prefetch_box(const pixel_t[:, ::1] frame, Py_ssize_t x0, Py_ssize_t y0,
                        Py_ssize_t bw, Py_ssize_t bh) noexcept nogil


cdef inline bint _anchor_taken(double best, const double* fine, double px, double py,
                               Py_ssize_t radius, double threshold) noexcept nogil:
    """Whether an anchor's best match (NCC ``best`` at ``fine``) pulls the point
    at (px, py): it reaches ``threshold`` and lies within ``radius`` px."""
    if not best >= threshold:
        return False
    return sqrt((fine[0] - px) ** 2 + (fine[1] - py) ** 2) <= radius


cdef inline double _parabola(double fm, double f0, double fp) noexcept nogil:
    """Vertex offset of the parabola through (-1, fm), (0, f0), (1, fp), in
    [-0.5, 0.5]; 0 where the three values do not form a peak."""
    cdef double curvature = fm - 2.0 * f0 + fp, t
    if not curvature < 0.0:
        return 0.0
    t = 0.5 * (fm - fp) / curvature
    return -0.5 if t < -0.5 else (0.5 if t > 0.5 else t)
