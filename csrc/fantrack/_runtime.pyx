# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The kernel's runtime (private): which instruction-set path the NCC cross
sums take (:func:`simd_path`, :func:`simd_paths`, :func:`use_simd_path`),
how many threads a parallel region gets (:func:`parallel_threads`), and the
luma stretch of the video reader (:func:`full_range_luma`)."""
from libc.stdlib cimport calloc, free
from cython.parallel cimport prange, threadid

ft_cross_init()


cdef double cross_one(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                      Py_ssize_t stride) noexcept nogil:
    return ft_cross_one(tmpl, wu, wv, vals, stride)


cdef void cross_rows(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                     Py_ssize_t stride, Py_ssize_t count, double* out) noexcept nogil:
    ft_cross_rows(tmpl, wu, wv, vals, stride, count, out)


cdef void normalise_rows(const double* cross, const double* sum_top, const double* sum_bottom,
                         const double* sq_top, const double* sq_bottom, Py_ssize_t wu,
                         Py_ssize_t count, const ft_norm* k, double* t, double* var,
                         double* mean) noexcept nogil:
    ft_normalise_rows(cross, sum_top, sum_bottom, sq_top, sq_bottom, wu, count, k, t, var, mean)


def parallel_threads(int requested):
    """How many distinct threads run a parallel region of ``requested``
    chunks, as :func:`step_points` runs its points (1 when the kernel was built
    without OpenMP). For ``fantrack --version`` and the tests."""
    if requested < 1:
        raise ValueError(f"requested must be 1 or more, got {requested}")
    cdef int c, k, seen = 0
    cdef int* ran = <int*>calloc(requested, sizeof(int))
    if ran == NULL:
        raise MemoryError()
    try:
        with nogil:
            for c in prange(requested, num_threads=requested, schedule="static", chunksize=1):
                ran[threadid()] = 1
        for k in range(requested):
            seen += ran[k]
    finally:
        free(ran)
    return seen


def simd_path():
    """The instruction-set path the NCC cross sums take here: 'avx2',
    'avx512' or 'sse2' on x86-64 ('baseline' elsewhere), the first of
    :func:`simd_paths` unless :func:`use_simd_path` chose another. Every path
    gives the same bits (``fantrack.matching.simd``)."""
    return ft_cross_isa().decode()


def simd_paths():
    """The paths this CPU can run, in order of preference (the last is the
    baseline)."""
    names = []
    cdef const char* name = ft_cross_available(0)
    while name != NULL:
        names.append(name.decode())
        name = ft_cross_available(len(names))
    return tuple(names)


def use_simd_path(str name):
    """Take the named path (one of :func:`simd_paths`) from now on, in every
    thread: for tests and comparisons, not to be called while a step runs.
    Returns the path taken before."""
    before = simd_path()
    if name not in simd_paths() or not ft_cross_select(name.encode()):
        raise ValueError(f"use_simd_path: name={name!r} must be one of "
                         f"{', '.join(simd_paths())} (the paths this CPU runs)")
    return before


def full_range_luma(const unsigned char[:, ::1] rows, unsigned char[:, ::1] out):
    """Limited-range ("TV", 16-235) 8-bit luma stretched to full range
    (0-255) over ``out``'s shape, as ``fantrack.io.video`` defines the stretch
    (``csrc/luma.h``). ``rows`` may be wider and taller than ``out`` (a
    decoded plane, rows a line size apart)."""
    cdef Py_ssize_t h = out.shape[0], w = out.shape[1], j
    if rows.shape[0] < h or rows.shape[1] < w:
        raise ValueError(f"rows ({rows.shape[0]}, {rows.shape[1]}) must hold out's ({h}, {w})")
    if h == 0 or w == 0:
        return
    for j in range(h):
        ft_full_range_rows(&rows[j, 0], &out[j, 0], w)
