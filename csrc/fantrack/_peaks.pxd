# cython: language_level=3
"""Separate maxima of a score map (private): what the wide search of
``fantrack._wide`` shares of ``fantrack._peaks``."""


cdef Py_ssize_t _separate_maxima(double* left, Py_ssize_t h, Py_ssize_t w, Py_ssize_t count,
                                 Py_ssize_t apart, Py_ssize_t* at, double* row_best,
                                 Py_ssize_t* row_at, bint* row_nan) noexcept nogil
