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


# -------------------------------------------------------------- NCC maps
# A map is taken in tiles of this many windows (rows, columns): the integral
# images' rounding grows with the box they cover, and over a wide box it would
# send most windows to the slow re-summing of _ncc_given.
cdef enum:
    MAP_TILE_ROWS = 32
    MAP_TILE_COLS = 64


cdef inline double _higher(double best, double t) noexcept nogil:
    return t if t > best else best



cdef inline void _changes(const double[:, ::1] vals, Py_ssize_t bw, Py_ssize_t bh,
                          double[:, ::1] ih, double[:, ::1] iv) noexcept nogil:
    """Integral images (zero first row and column) of where the bw x bh
    ``vals`` change: ``ih`` counts pixels unlike their right neighbour, ``iv``
    pixels unlike the one below (small whole numbers: exact in float64)."""
    cdef Py_ssize_t i, j
    cdef double h, w
    for i in range(bw + 1):
        ih[0, i] = 0.0
        iv[0, i] = 0.0
    for j in range(bh):
        ih[j + 1, 0] = 0.0
        iv[j + 1, 0] = 0.0
        h = 0.0
        w = 0.0
        for i in range(bw):
            if i + 1 < bw and vals[j, i] != vals[j, i + 1]:
                h += 1.0
            if j + 1 < bh and vals[j, i] != vals[j + 1, i]:
                w += 1.0
            ih[j + 1, i + 1] = ih[j, i + 1] + h
            iv[j + 1, i + 1] = iv[j, i + 1] + w


cdef inline bint _constant(const double[:, ::1] ih, const double[:, ::1] iv, Py_ssize_t x,
                           Py_ssize_t y, Py_ssize_t wu, Py_ssize_t wv) noexcept nogil:
    """Whether the wu x wv window at corner (x, y) holds one value only (see
    :func:`_changes`): no pixel unlike its right neighbour within the window's
    rows and first wu - 1 columns, none unlike the one below within its first
    wv - 1 rows."""
    cdef double across = ih[y + wv, x + wu - 1] - ih[y, x + wu - 1] - ih[y + wv, x] + ih[y, x]
    cdef double down = iv[y + wv - 1, x + wu] - iv[y, x + wu] - iv[y + wv - 1, x] + iv[y, x]
    return across == 0.0 and down == 0.0


cdef inline Py_ssize_t _live_references(const double[:, :, ::1] references,
                                        double[:, :, ::1] zeroed, Template* live,
                                        Py_ssize_t* which) noexcept nogil:
    """The K references less their means into ``zeroed``; the sums of those
    that are not flat into ``live`` and their indices into ``which``: how many."""
    cdef Py_ssize_t k, n_live = 0
    cdef double n = <double>(references.shape[1] * references.shape[2])
    cdef Template a
    for k in range(references.shape[0]):
        a = _zero_mean(references[k], zeroed[k])
        if not _flat(a.ssq, a.mean, n):
            live[n_live] = a
            which[n_live] = k
            n_live += 1
    return n_live


cdef inline void _map_tiles(const pixel_t[:, ::1] box, Py_ssize_t bx, Py_ssize_t by,
                            Py_ssize_t rows, Py_ssize_t cols, Py_ssize_t wv, Py_ssize_t wu,
                            const double[:, :, ::1] zeroed, const Template* live,
                            const Py_ssize_t* which, Py_ssize_t n_live, Py_ssize_t K,
                            double* out, Py_ssize_t stride, double[:, ::1] isum, double[:, ::1] isq,
                            double[:, ::1] vals, double[:, ::1] ih, double[:, ::1] iv,
                            double[:, ::1] norm, double[:, ::1] exact,
                            double[::1] scores) noexcept nogil:
    """The best NCC of the ``n_live`` live references (:func:`_live_references`
    of K) at the rows x cols windows of ``box`` whose top-left pixels are
    box[by + row, bx + col], into ``out`` (rows, cols; row r at out + r *
    stride), as ``ncc_map`` defines it. Scratch space for one tile: ``isum``
    to ``iv`` (MAP_TILE_ROWS + wv, MAP_TILE_COLS + wu), or the map's size
    where smaller; ``norm`` and ``exact`` (3, that many columns); ``scores``
    (that many). The same tiles, so the same bits, wherever the box lies."""
    cdef Py_ssize_t tile_rows = min(rows, MAP_TILE_ROWS), tile_cols = min(cols, MAP_TILE_COLS)
    cdef Py_ssize_t k, y, c, r0, c0, tr, tc, lo, hi
    cdef double trust, t, n = <double>(wu * wv), shift
    cdef ft_norm kn
    # A flat reference correlates with nothing: 0 everywhere.
    for y in range(rows):
        for c in range(cols):
            out[y * stride + c] = 0.0 if n_live < K else -INFINITY
    if n_live == 0:
        return
    # (The shift drops out of every NCC; any value near the pixels' level
    # keeps the sums' rounding small.)
    shift = live[0].mean
    kn.n = n
    kn.shift = shift
    r0 = 0
    while r0 < rows:
        tr = min(tile_rows, rows - r0)
        c0 = 0
        while c0 < cols:
            tc = min(tile_cols, cols - c0)
            trust = _integrals(box, shift, bx + c0, by + r0, tc + wu - 1, tr + wv - 1, n,
                               isum, isq, vals)
            # Where the tile's values change: a window of one value
            # is flat (scores 0) without its cross sums or re-summing.
            _changes(vals, tc + wu - 1, tr + wv - 1, ih, iv)
            for y in range(tr):
                lo = 0
                while lo < tc and _constant(ih, iv, lo, y, wu, wv):
                    lo += 1
                hi = tc
                while hi > lo and _constant(ih, iv, hi - 1, y, wu, wv):
                    hi -= 1
                for c in range(lo):
                    out[(r0 + y) * stride + c0 + c] = _higher(out[(r0 + y) * stride + c0 + c], 0.0)
                for c in range(hi, tc):
                    out[(r0 + y) * stride + c0 + c] = _higher(out[(r0 + y) * stride + c0 + c], 0.0)
                if hi == lo:
                    continue
                for c in range(lo, hi):
                    exact[2, c] = 0.0
                for k in range(n_live):
                    cross_rows(&zeroed[which[k], 0, 0], wu, wv, &vals[y, lo],
                               vals.shape[1], hi - lo, &scores[lo])
                    kn.residue = live[k].residue
                    kn.ssq = live[k].ssq
                    normalise_rows(&scores[lo], &isum[y, lo], &isum[y + wv, lo],
                                   &isq[y, lo], &isq[y + wv, lo], wu, hi - lo, &kn,
                                   &norm[0, lo], &norm[1, lo], &norm[2, lo])
                    for c in range(lo, hi):
                        if not norm[1, c] > trust:
                            # Too near the rounding: the window's own sums
                            # (made once for all the references).
                            if exact[2, c] == 0.0:
                                if _constant(ih, iv, c, y, wu, wv):
                                    # (Its re-summed spread is 0 or rounding: flat.)
                                    exact[0, c] = vals[y, c] * n
                                    exact[1, c] = 0.0
                                else:
                                    _window_moments(vals, c, y, wu, wv, &exact[0, c],
                                                    &exact[1, c])
                                exact[2, c] = 1.0
                            if _flat_shifted(exact[1, c], exact[0, c] / n + shift, shift, n):
                                t = 0.0
                            else:
                                t = (scores[c] - (exact[0, c] / n) * live[k].residue) \
                                    / sqrt(live[k].ssq * exact[1, c])
                        elif _flat(norm[1, c], norm[2, c], n):
                            t = 0.0
                        else:
                            t = norm[0, c]
                        t = 1.0 if t > 1.0 else (-1.0 if t < -1.0 else t)
                        out[(r0 + y) * stride + c0 + c] = _higher(
                            out[(r0 + y) * stride + c0 + c], t)
            c0 += tc
        r0 += tr
