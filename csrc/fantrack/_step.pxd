# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The frame step (private): what the lean step (``fantrack._lean``) shares of
``fantrack._step``."""
from fantrack._config cimport Fan, StepConfig, StepSettings
from fantrack._ncc cimport pixel_t


cdef void _lay_fans(const StepSettings* s, const double[:, :, ::1] history,
                    const Py_ssize_t[::1] depth, const unsigned char[::1] searched,
                    Py_ssize_t u, Py_ssize_t v, const pixel_t[:, ::1] frame, Fan* fans,
                    double* previous, Py_ssize_t* bw_max, Py_ssize_t* bh_max) noexcept nogil

cdef int _step_core(StepConfig config, const double[:, :, ::1] templates,
                    const double[:, :, ::1] anchors, const double[:, ::1] anchor_offsets,
                    const double[:, :, :, ::1] references, const pixel_t[:, ::1] frame,
                    const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                    const unsigned char[::1] searched, double[:, :, ::1] rows,
                    Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best, double[:, :, ::1] fresh,
                    Py_ssize_t[::1] n_region, double[::1] phi_max, double[::1] reference_phi,
                    double[:, ::1] tracked, double[:, ::1] reported, double[::1] phi,
                    double[::1] score, double[::1] confidence, unsigned char[::1] near_edge,
                    int threads, const double[:, :, :, ::1] earlier_anchors,
                    const double[:, :, ::1] earlier_offsets,
                    const Py_ssize_t[::1] earlier_counts) except -1

cdef void _step_all(const StepSettings* s, const double[:, :, ::1] templates,
                    const double[:, :, ::1] anchors, const double[:, ::1] anchor_offsets,
                    const double[:, :, :, ::1] references, const pixel_t[:, ::1] frame,
                    const double[:, :, ::1] history, const unsigned char[::1] searched,
                    const Fan* fans, const double* previous, Py_ssize_t lo, Py_ssize_t hi,
                    double[:, :, ::1] rows, Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best,
                    double[:, :, ::1] fresh, Py_ssize_t[::1] n_region, double[::1] phi_max,
                    double[::1] reference_phi, double[:, ::1] tmpl,
                    double[:, ::1] isum, double[:, ::1] isq, double[:, ::1] vals,
                    double[:, ::1] grid, Py_ssize_t[:, ::1] top_xy, double[::1] top_phi,
                    double[:, ::1] neigh, double[::1] cross, double[:, ::1] scanned,
                    Py_ssize_t[:, ::1] runs, double[:, ::1] norm,
                    const double[:, :, :, ::1] earlier, const double[:, :, ::1] earlier_offsets,
                    const Py_ssize_t[::1] n_earlier, bint has_earlier) noexcept nogil

cdef void _chosen_fields(const StepSettings* s, const double[:, :, ::1] rows,
                         const Py_ssize_t[::1] best, const double[::1] reference_phi,
                         Py_ssize_t u, Py_ssize_t v, Py_ssize_t width, Py_ssize_t height,
                         double[:, ::1] tracked, double[:, ::1] reported, double[::1] phi,
                         double[::1] score, double[::1] confidence,
                         unsigned char[::1] near_edge) noexcept nogil

cdef int _fan_space(Py_ssize_t n, Fan** fans, double** previous) except -1
