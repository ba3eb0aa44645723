# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Separate maxima of a score map (private): what a wide search keeps of its
NCC maps (``fantrack.tracking.reacquire``), as
``fantrack.matching._numpy_kernel.peaks_reference`` spells it out."""
from libc.math cimport INFINITY, NAN, isnan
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
    cdef Py_ssize_t k, i, j, found = 0
    cdef double* left = NULL
    cdef double* row_best = NULL
    cdef Py_ssize_t* row_at = NULL
    cdef Py_ssize_t* at = NULL
    cdef bint* row_nan = NULL
    if n == 0 or count == 0:
        return []
    # Each peak found sets its own cell aside: never more than n of them.
    count = min(count, n)
    left = <double*>malloc(n * sizeof(double))
    row_best = <double*>malloc(h * sizeof(double))
    row_at = <Py_ssize_t*>malloc(h * sizeof(Py_ssize_t))
    row_nan = <bint*>malloc(h * sizeof(bint))
    at = <Py_ssize_t*>malloc(2 * count * sizeof(Py_ssize_t))
    if left == NULL or row_best == NULL or row_at == NULL or row_nan == NULL or at == NULL:
        free(left)
        free(row_best)
        free(row_at)
        free(row_nan)
        free(at)
        raise MemoryError()
    try:
        with nogil:
            for i in range(h):
                for j in range(w):
                    left[i * w + j] = scores[i, j]
            found = _separate_maxima(left, h, w, count, apart, at, row_best, row_at, row_nan)
        return [(at[2 * k], at[2 * k + 1]) for k in range(found)]
    finally:
        free(left)
        free(row_best)
        free(row_at)
        free(row_nan)
        free(at)


cdef Py_ssize_t _separate_maxima(double* left, Py_ssize_t h, Py_ssize_t w, Py_ssize_t count,
                                 Py_ssize_t apart, Py_ssize_t* at, double* row_best,
                                 Py_ssize_t* row_at, bint* row_nan) noexcept nogil:
    """:func:`peaks` of the h x w map ``left`` (row-major; its cells set aside
    are overwritten), into ``at`` (2 * count: row, col of each, best first);
    scratch space ``row_best``, ``row_at``, ``row_nan`` (h each). Returns how
    many it found."""
    cdef Py_ssize_t k, i, j, bi, found = 0, s = apart - 1, bj
    cdef double best
    for i in range(h):
        _row_maximum(left + i * w, w, &row_best[i], &row_at[i], &row_nan[i])
    for k in range(count):
        # The first maximum in row-major order, from each row's own (only the
        # rows a peak set cells aside in are scanned again); a NaN left
        # anywhere ends the list.
        bi = 0
        best = row_best[0]
        for i in range(h):
            if row_nan[i]:
                best = NAN
                break
            if row_best[i] > best:
                best = row_best[i]
                bi = i
        if not best > -1.0:
            break
        bj = row_at[bi]
        at[2 * found] = bi
        at[2 * found + 1] = bj
        found += 1
        for i in range(max(bi - s, 0), min(bi + s + 1, h)):
            for j in range(max(bj - s, 0), min(bj + s + 1, w)):
                left[i * w + j] = -INFINITY
            _row_maximum(left + i * w, w, &row_best[i], &row_at[i], &row_nan[i])
    return found


cdef inline void _row_maximum(const double* row, Py_ssize_t w, double* best, Py_ssize_t* at,
                              bint* has_nan) noexcept nogil:
    """A row's first largest value, where it is, and whether it holds a NaN."""
    cdef Py_ssize_t j
    best[0] = row[0]
    at[0] = 0
    has_nan[0] = False
    for j in range(w):
        if isnan(row[j]):
            has_nan[0] = True
        elif row[j] > best[0] or isnan(best[0]):
            best[0] = row[j]
            at[0] = j
