# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Separate maxima of a score map (private): what a wide search keeps of its
NCC maps (``fantrack.tracking.reacquire``), as
``fantrack.matching._numpy_kernel.peaks_reference`` spells it out."""
from libc.math cimport INFINITY, isnan
from libc.stdlib cimport free, malloc


def peaks(const double[:, ::1] scores, Py_ssize_t count, Py_ssize_t apart):
    """Up to ``count`` (row, col) maxima of ``scores`` (H, W) float64, best
    first, each found after the cells within ``apart - 1`` of the ones before
    it are set aside; the first in row-major order wins a tie (a NaN before
    any number: it ends the list, as it scores no more than -1). A maximum
    of -1 or less ends the list too; an empty map has none.

    Raises
    ------
    ValueError
        When ``count`` is negative or ``apart`` below 1.
    """
    if count < 0:
        raise ValueError(f"count must be 0 or more, got {count}")
    if apart < 1:
        raise ValueError(f"apart must be 1 or more, got {apart}")
    cdef Py_ssize_t h = scores.shape[0], w = scores.shape[1], n = h * w
    cdef Py_ssize_t k, i, j, bi, bj, found = 0, s = apart - 1
    cdef double best, value
    cdef double* left = NULL
    cdef Py_ssize_t* at = NULL
    if n == 0 or count == 0:
        return []
    # Each peak found sets its own cell aside: never more than n of them.
    count = min(count, n)
    left = <double*>malloc(n * sizeof(double))
    at = <Py_ssize_t*>malloc(2 * count * sizeof(Py_ssize_t))
    if left == NULL or at == NULL:
        free(left)
        free(at)
        raise MemoryError()
    try:
        with nogil:
            for i in range(h):
                for j in range(w):
                    left[i * w + j] = scores[i, j]
            for k in range(count):
                best = left[0]
                bi = bj = 0
                if not isnan(best):
                    for i in range(n):
                        value = left[i]
                        if isnan(value):
                            best = value
                            bi, bj = i // w, i % w
                            break
                        if value > best:
                            best = value
                            bi, bj = i // w, i % w
                if not best > -1.0:
                    break
                at[2 * found] = bi
                at[2 * found + 1] = bj
                found += 1
                for i in range(max(bi - s, 0), min(bi + s + 1, h)):
                    for j in range(max(bj - s, 0), min(bj + s + 1, w)):
                        left[i * w + j] = -INFINITY
        return [(at[2 * k], at[2 * k + 1]) for k in range(found)]
    finally:
        free(left)
        free(at)
