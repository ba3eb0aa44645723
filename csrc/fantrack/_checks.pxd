# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The checks every entry point of the kernel runs on what it indexes, before
it releases the GIL (private)."""


cdef _check_window_shape(str name, Py_ssize_t rows, Py_ssize_t cols)

cdef _check_length(str name, Py_ssize_t got, Py_ssize_t expected)

cdef _check_map(Py_ssize_t K, Py_ssize_t wv, Py_ssize_t wu, Py_ssize_t H, Py_ssize_t W,
                Py_ssize_t out_rows, Py_ssize_t out_cols)

cdef _check_stack(str name, const double[:, :, ::1] arr, Py_ssize_t n, Py_ssize_t wv,
                  Py_ssize_t wu)

cdef _check_references(const double[:, :, :, ::1] bank, Py_ssize_t n, Py_ssize_t wv,
                       Py_ssize_t wu)

cdef _check_earlier(const double[:, :, :, ::1] anchors, const double[:, :, ::1] offsets,
                    const Py_ssize_t[::1] counts, Py_ssize_t n, Py_ssize_t wv, Py_ssize_t wu)

cdef Py_ssize_t _unfit_history(const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                               const unsigned char[::1] searched, Py_ssize_t* row) noexcept nogil

cdef _check_history(const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                    const unsigned char[::1] searched)
