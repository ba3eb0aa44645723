# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""NCC and windows (private): what the other kernel units share of
``fantrack._ncc``: the pixel types, the flatness and trust constants, a
template's sums, the integral images, window moments and cuts (inline, so
that each unit's loops compile them in), and the NCC of a row of windows."""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc
from fantrack._runtime cimport cross_one, cross_rows, ft_norm, normalise_rows


ctypedef fused pixel_t:
    unsigned char
    unsigned short
    float
    double


# A window whose values spread less than FLAT_DEVIATION of their mean level
# (centred standard deviation against |mean|) is flat: Phi is then 0, never
# NaN or a value blown up by rounding. Relative to the level only as far as
# float64 itself is: a texture of 0.5 grey levels at 60,000 is far from flat.
# Window variances from the integral images are used only where their
# rounding error (bounded per box) is below 1 / TRUST of them; others are
# summed again around the window's own mean.
cdef extern from *:
    """
    #define FT_FLAT_DEVIATION 1e-12
    #define FT_TRUST 1e8
    """
    const double FLAT_DEVIATION "FT_FLAT_DEVIATION"
    const double TRUST "FT_TRUST"


cdef struct Template:
    # A template after _zero_mean: the centred sum of squares, the mean, and
    # the sum of the centred copy (0 but for rounding; cross sums are
    # corrected by it).
    double ssq, mean, residue


cdef inline bint _window_fits(double x, double y, Py_ssize_t u, Py_ssize_t v, Py_ssize_t width,
                       Py_ssize_t height) noexcept nogil:
    return u <= x <= width - 1 - u and v <= y <= height - 1 - v


cdef inline Template _zero_mean(const double[:, ::1] template, double[:, ::1] tmpl) noexcept nogil:
    """Copy the template minus its mean into ``tmpl``; its sums."""
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1], i, j
    cdef double t
    cdef Template out
    out.mean = 0.0
    out.ssq = 0.0
    out.residue = 0.0
    for j in range(wv):
        for i in range(wu):
            out.mean += template[j, i]
    out.mean /= <double>(wu * wv)
    for j in range(wv):
        for i in range(wu):
            t = template[j, i] - out.mean
            tmpl[j, i] = t
            out.ssq += t * t
            out.residue += t
    return out


cdef inline bint _flat(double ssq, double mean, double n) noexcept nogil:
    """Whether a window of n values with centred sum of squares ``ssq`` about
    ``mean`` is flat (FLAT_DEVIATION)."""
    cdef double floor_sd = FLAT_DEVIATION * fabs(mean)
    return ssq <= n * floor_sd * floor_sd


cdef inline bint _flat_shifted(double ssq, double mean, double shift, double n) noexcept nogil:
    """:func:`_flat` for a window summed from values less ``shift``: their
    rounding is relative to ``shift``, so a black window (mean 0) of a bright
    box is flat however its re-summed spread rounds."""
    cdef double level = fabs(mean) if fabs(mean) > fabs(shift) else fabs(shift)
    cdef double floor_sd = FLAT_DEVIATION * level
    return ssq <= n * floor_sd * floor_sd


cdef inline double _integrals(const pixel_t[:, ::1] frame, double shift, Py_ssize_t x0, Py_ssize_t y0,
                       Py_ssize_t bw, Py_ssize_t bh, double n, double[:, ::1] isum,
                       double[:, ::1] isq, double[:, ::1] vals) noexcept nogil:
    """Over the box of bw x bh pixels from (x0, y0): ``vals`` = frame - shift
    as float64, and the integral images (zero first row and column) of it and
    of its square. Returns the least window variance (windows of n pixels)
    that the integral images give to TRUST relative accuracy: their rounding
    is bounded by the box's size and total square sum."""
    cdef Py_ssize_t i, j
    cdef double s, s2, t
    for i in range(bw + 1):
        isum[0, i] = 0.0
        isq[0, i] = 0.0
    for j in range(bh):
        isum[j + 1, 0] = 0.0
        isq[j + 1, 0] = 0.0
        s = 0.0
        s2 = 0.0
        for i in range(bw):
            t = <double>frame[y0 + j, x0 + i] - shift
            vals[j, i] = t
            s += t
            s2 += t * t
            isum[j + 1, i + 1] = isum[j, i + 1] + s
            isq[j + 1, i + 1] = isq[j, i + 1] + s2
    # Each integral entry adds at most bw + bh rounded terms; the window sum's
    # square term by Cauchy-Schwarz is bounded by the same total.
    return TRUST * (4.0 + 2.0 * sqrt(<double>(bw * bh) / n)) * <double>(bw + bh + 2) \
        * DBL_EPSILON * isq[bh, bw]


cdef inline void _window_moments(const double[:, ::1] vals, Py_ssize_t x, Py_ssize_t y,
                          Py_ssize_t wu, Py_ssize_t wv, double* total,
                          double* ssq) noexcept nogil:
    """The sum of the window of ``vals`` at corner (x, y) and its sum of
    squares about its own mean, in two passes (no cancellation)."""
    cdef Py_ssize_t i, j
    cdef double s = 0.0, q = 0.0, mean, d
    for j in range(wv):
        for i in range(wu):
            s += vals[y + j, x + i]
    mean = s / <double>(wu * wv)
    for j in range(wv):
        for i in range(wu):
            d = vals[y + j, x + i] - mean
            q += d * d
    total[0] = s
    ssq[0] = q


cdef inline void _cut_one(const pixel_t[:, ::1] frame, double x, double y,
                   double[:, ::1] out) noexcept nogil:
    """Bilinear sample of the window of ``out``'s shape centred at (x, y),
    which must fit the frame. Neighbours with zero weight are not read, so a
    window flush with the border reads no pixel outside it."""
    cdef Py_ssize_t wv = out.shape[0], wu = out.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2, i, j, r, c
    cdef Py_ssize_t ix = <Py_ssize_t>(x), iy = <Py_ssize_t>(y)
    cdef double fx = x - ix, fy = y - iy, top, bottom
    for j in range(wv):
        r = iy - v + j
        for i in range(wu):
            c = ix - u + i
            top = <double>frame[r, c]
            if fx > 0.0:
                top = top * (1.0 - fx) + <double>frame[r, c + 1] * fx
            if fy > 0.0:
                bottom = <double>frame[r + 1, c]
                if fx > 0.0:
                    bottom = bottom * (1.0 - fx) + <double>frame[r + 1, c + 1] * fx
                top = top * (1.0 - fy) + bottom * fy
            out[j, i] = top


# Each check builds its message only when it fails: they run on every call.


cdef void _ncc_row(const double* cross, const Template* a, const double[:, ::1] vals,
                   const double[:, ::1] isum, const double[:, ::1] isq, double trust,
                   Py_ssize_t x, Py_ssize_t y, Py_ssize_t wu, Py_ssize_t wv, Py_ssize_t count,
                   double[:, ::1] norm, double* out) noexcept nogil
cdef double _ncc_one(const double[:, ::1] tmpl, const Template* a, const double[:, ::1] vals,
                     const double[:, ::1] isum, const double[:, ::1] isq, double trust,
                     Py_ssize_t x0, Py_ssize_t y0, Py_ssize_t cx, Py_ssize_t cy) noexcept nogil
cdef double _best_window_ncc(const double[:, :, ::1] references,
                             const double[:, ::1] window) noexcept nogil
