# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""NCC and windows of fantrack's kernel (private).

Three entry points, each checking what it indexes before it releases the GIL
and raising ``ValueError`` otherwise: :func:`ncc_patch` (NCC of a template at
given pixels), :func:`ncc_map` (the best NCC of some references at every
window of a box) and :func:`cut_patch` (a bilinear window cut). The frame
step (``fantrack._step``) and the lean step (``fantrack._lean``) build on the
same windows and NCC through ``_ncc.pxd``; the plain NumPy reading of the
same steps is ``fantrack.matching._numpy_kernel``.
"""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc

import numpy as np

from fantrack._checks cimport _check_length, _check_map, _check_window_shape


# --------------------------------------------------------------------- NCC


cdef inline double _ncc_given(double cross_sum, const Template* a, const double[:, ::1] vals,
                              const double[:, ::1] isum, const double[:, ::1] isq, double trust,
                              Py_ssize_t x, Py_ssize_t y, Py_ssize_t wu,
                              Py_ssize_t wv) noexcept nogil:
    """NCC of the zero-mean template against the window with corner (x, y)
    of the box that :func:`_integrals` filled (with shift ``a.mean``,
    returning ``trust``), given their cross sum (``cross_one``'s)."""
    cdef double n = <double>(wu * wv), s, s2, var_b, t
    s = isum[y + wv, x + wu] - isum[y, x + wu] - isum[y + wv, x] + isum[y, x]
    s2 = isq[y + wv, x + wu] - isq[y, x + wu] - isq[y + wv, x] + isq[y, x]
    var_b = s2 - s * s / n
    if not var_b > trust:
        # Too near the rounding of the box's sums (a faint window, or a bright
        # one elsewhere in the box): summed again around its own mean.
        _window_moments(vals, x, y, wu, wv, &s, &var_b)
    if _flat_shifted(var_b, s / n + a.mean, a.mean, n):
        return 0.0
    # The template is zero-mean, so sum(a0 * b) needs no mean term but for
    # the rounding residue of a0's sum, corrected for (the box's shift drops
    # out).
    t = (cross_sum - (s / n) * a.residue) / sqrt(a.ssq * var_b)
    if t > 1.0:
        return 1.0
    if t < -1.0:
        return -1.0
    return t


cdef void _ncc_row(const double* cross, const Template* a, const double[:, ::1] vals,
                   const double[:, ::1] isum, const double[:, ::1] isq, double trust,
                   Py_ssize_t x, Py_ssize_t y, Py_ssize_t wu, Py_ssize_t wv, Py_ssize_t count,
                   double[:, ::1] norm, double* out) noexcept nogil:
    """:func:`_ncc_given` for the ``count`` windows with corners (x, y) to
    (x + count - 1, y), their cross sums ``cross``, into ``out`` (which may be
    ``cross``): the vector normalisation of the whole run (cross.h), then
    each window as _ncc_given decides it, the rare one near the rounding
    summed again. The same bits as _ncc_given window by window. ``norm``:
    (3, >= count) scratch."""
    cdef ft_norm k
    cdef Py_ssize_t c
    cdef double n = <double>(wu * wv), t
    k.n = n
    k.shift = a.mean
    k.residue = a.residue
    k.ssq = a.ssq
    normalise_rows(cross, &isum[y, x], &isum[y + wv, x], &isq[y, x], &isq[y + wv, x], wu,
                      count, &k, &norm[0, 0], &norm[1, 0], &norm[2, 0])
    for c in range(count):
        if not norm[1, c] > trust:
            out[c] = _ncc_given(cross[c], a, vals, isum, isq, trust, x + c, y, wu, wv)
        elif _flat(norm[1, c], norm[2, c], n):
            out[c] = 0.0
        else:
            t = norm[0, c]
            out[c] = 1.0 if t > 1.0 else (-1.0 if t < -1.0 else t)


cdef double _ncc_one(const double[:, ::1] tmpl, const Template* a, const double[:, ::1] vals,
                     const double[:, ::1] isum, const double[:, ::1] isq, double trust,
                     Py_ssize_t x0, Py_ssize_t y0, Py_ssize_t cx, Py_ssize_t cy) noexcept nogil:
    """NCC of the zero-mean template against the window centred at (cx, cy)
    of the box from (x0, y0) (:func:`_ncc_given`)."""
    cdef Py_ssize_t wv = tmpl.shape[0], wu = tmpl.shape[1]
    cdef Py_ssize_t x = cx - wu // 2 - x0, y = cy - wv // 2 - y0   # window's corner in the box
    return _ncc_given(cross_one(&tmpl[0, 0], wu, wv, &vals[y, x], vals.shape[1]), a, vals,
                      isum, isq, trust, x, y, wu, wv)


cdef inline double _clamped_ncc(double cross, double ssq_r, double mean_r, double ssq_w,
                                double mean_w, double n) noexcept nogil:
    """A reference's zero-mean NCC against a window from their centred sums."""
    cdef double t
    if _flat(ssq_w, mean_w, n) or _flat(ssq_r, mean_r, n):
        return 0.0
    t = cross / sqrt(ssq_r * ssq_w)
    return 1.0 if t > 1.0 else (-1.0 if t < -1.0 else t)


cdef double _best_window_ncc(const double[:, :, ::1] references,
                             const double[:, ::1] window) noexcept nogil:
    """The highest zero-mean NCC of any reference against ``window`` (same
    size); a flat reference or window correlates 0. Each is centred on its
    own mean before its sums (two passes: no cancellation however bright).

    Every sum runs over the pixels in row order, one reference at a time as
    written; four references are summed side by side (four independent
    chains of additions, each in that order: the same bits, four at a
    time)."""
    cdef Py_ssize_t npx = window.shape[0] * window.shape[1], p, k = 0, K = references.shape[0]
    cdef const double* w = &window[0, 0]
    cdef const double* r0
    cdef const double* r1
    cdef const double* r2
    cdef const double* r3
    cdef double n = <double>npx, mean_w = 0.0, ssq_w = 0.0, d, dw, best = -INFINITY
    cdef double m0, m1, m2, m3, q0, q1, q2, q3, c0, c1, c2, c3, d0, d1, d2, d3
    for p in range(npx):
        mean_w += w[p]
    mean_w /= n
    for p in range(npx):
        d = w[p] - mean_w
        ssq_w += d * d
    while k + 4 <= K:
        r0 = &references[k, 0, 0]
        r1 = &references[k + 1, 0, 0]
        r2 = &references[k + 2, 0, 0]
        r3 = &references[k + 3, 0, 0]
        m0 = 0.0; m1 = 0.0; m2 = 0.0; m3 = 0.0
        for p in range(npx):
            m0 += r0[p]; m1 += r1[p]; m2 += r2[p]; m3 += r3[p]
        m0 /= n; m1 /= n; m2 /= n; m3 /= n
        q0 = 0.0; q1 = 0.0; q2 = 0.0; q3 = 0.0
        c0 = 0.0; c1 = 0.0; c2 = 0.0; c3 = 0.0
        for p in range(npx):
            dw = w[p] - mean_w
            d0 = r0[p] - m0; d1 = r1[p] - m1; d2 = r2[p] - m2; d3 = r3[p] - m3
            q0 += d0 * d0; q1 += d1 * d1; q2 += d2 * d2; q3 += d3 * d3
            c0 += d0 * dw; c1 += d1 * dw; c2 += d2 * dw; c3 += d3 * dw
        best = _higher(best, _clamped_ncc(c0, q0, m0, ssq_w, mean_w, n))
        best = _higher(best, _clamped_ncc(c1, q1, m1, ssq_w, mean_w, n))
        best = _higher(best, _clamped_ncc(c2, q2, m2, ssq_w, mean_w, n))
        best = _higher(best, _clamped_ncc(c3, q3, m3, ssq_w, mean_w, n))
        k += 4
    while k < K:
        r0 = &references[k, 0, 0]
        m0 = 0.0
        for p in range(npx):
            m0 += r0[p]
        m0 /= n
        q0 = 0.0
        c0 = 0.0
        for p in range(npx):
            d0 = r0[p] - m0
            q0 += d0 * d0
            c0 += d0 * (w[p] - mean_w)
        best = _higher(best, _clamped_ncc(c0, q0, m0, ssq_w, mean_w, n))
        k += 1
    return best


def ncc_patch(const double[:, ::1] template, const pixel_t[:, ::1] frame,
              const Py_ssize_t[:, ::1] candidates, double[::1] out):
    """Zero-mean NCC of a (2v+1) x (2u+1) template against the same-sized
    window of ``frame`` centred at each (x, y) row of ``candidates``; results
    written to ``out`` (K,). Every candidate's window must lie inside the
    frame.

    Window means and variances of the frame come from integral images of the
    pixel values and their squares over the candidates' bounding box grown by
    the window, values shifted by the template's mean; a window whose
    variance is too near their rounding is summed again around its own mean.
    """
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1], k, x, y
    cdef Py_ssize_t u = wu // 2, v = wv // 2, n = candidates.shape[0]
    cdef Py_ssize_t xa, xb, ya, yb, x0, y0, bw, bh
    cdef double trust
    cdef Template a
    _check_window_shape("template", wv, wu)
    _check_length("candidates' second axis", candidates.shape[1], 2)
    _check_length("out", out.shape[0], n)
    if n == 0:
        return
    xa = xb = candidates[0, 0]
    ya = yb = candidates[0, 1]
    for k in range(n):
        x = candidates[k, 0]
        y = candidates[k, 1]
        if not _window_fits(x, y, u, v, frame.shape[1], frame.shape[0]):
            raise ValueError(f"candidate {k} at ({x}, {y}): its {wu}x{wv} window leaves the "
                             f"{frame.shape[1]}x{frame.shape[0]} frame")
        xa = min(xa, x); xb = max(xb, x); ya = min(ya, y); yb = max(yb, y)
    x0 = xa - u; y0 = ya - v; bw = xb - xa + wu; bh = yb - ya + wv
    cdef double[:, ::1] tmpl, isum, isq, vals
    tmpl, isum, isq, vals = _buffers(wv, wu, bh + 1, bw + 1)
    with nogil:
        a = _zero_mean(template, tmpl)
        if _flat(a.ssq, a.mean, <double>(wu * wv)):
            # A flat template correlates with nothing.
            for k in range(n):
                out[k] = 0.0
        else:
            trust = _integrals(frame, a.mean, x0, y0, bw, bh, <double>(wu * wv), isum, isq, vals)
            for k in range(n):
                out[k] = _ncc_one(tmpl, &a, vals, isum, isq, trust, x0, y0,
                                  candidates[k, 0], candidates[k, 1])


def ncc_map(const double[:, :, ::1] references, const pixel_t[:, ::1] box,
            double[:, ::1] out):
    """The highest zero-mean NCC of any of the K (h, w) ``references`` against
    every h x w window of ``box`` (H, W): ``out`` (H - h + 1, W - w + 1), its
    entry (row, col) for the window whose top-left pixel is box[row, col].

    A flat window or a flat reference correlates 0 (as in the fan search).
    The box is taken tile by tile (MAP_TILE_ROWS x MAP_TILE_COLS windows):
    integral images of the tile's values, shifted by the first reference's
    mean, give every window's sum and centred square sum for all the
    references, a window too near their rounding summed again around its own
    mean (once, whichever references follow), or found flat at once where it
    holds one value only (a flat background, a saturated or black patch,
    the mirrored border: the same score, without the re-summing); each
    reference's cross sums and
    NCC are then formed a row of windows at once (the vector normalisation,
    the same bits as one window at a time), from the row's first window of
    more than one value to its last: those of one value before and after
    score 0 without their cross sums (a box over a flat background, as a
    lost point's often is, costs little). The wide searches of
    ``fantrack.tracking.reacquire`` run on it.
    """
    cdef Py_ssize_t K = references.shape[0], wv = references.shape[1]
    cdef Py_ssize_t wu = references.shape[2], H = box.shape[0], W = box.shape[1]
    cdef Py_ssize_t rows, cols, n_live
    _check_map(K, wv, wu, H, W, out.shape[0], out.shape[1])
    rows, cols = H - wv + 1, W - wu + 1
    cdef Py_ssize_t tile_rows = min(rows, MAP_TILE_ROWS), tile_cols = min(cols, MAP_TILE_COLS)
    # The tile's integral images and values (as _buffers' but for the template,
    # which is each reference's own, zero-mean, in ``zeroed``).
    cdef double[:, ::1] isum = _alloc2(tile_rows + wv, tile_cols + wu)
    cdef double[:, ::1] isq = _alloc2(tile_rows + wv, tile_cols + wu)
    cdef double[:, ::1] vals = _alloc2(tile_rows + wv, tile_cols + wu)
    # Where the tile's values change: a window of one value is flat without
    # the re-summing (the common case of a window too near the rounding).
    cdef double[:, ::1] ih = _alloc2(tile_rows + wv, tile_cols + wu)
    cdef double[:, ::1] iv = _alloc2(tile_rows + wv, tile_cols + wu)
    cdef double[:, :, ::1] zeroed = np.empty((K, wv, wu))
    cdef Template* live = <Template*>malloc(K * sizeof(Template))
    cdef Py_ssize_t* which = <Py_ssize_t*>malloc(K * sizeof(Py_ssize_t))
    # norm: a row's t, var, mean; exact: the re-summed sum and variance, and
    # whether a window has been (it is per window, not per reference).
    cdef double[:, ::1] norm = _alloc2(3, tile_cols)
    cdef double[:, ::1] exact = _alloc2(3, tile_cols)
    cdef double[::1] scores = np.empty(tile_cols, dtype=np.float64)
    if live == NULL or which == NULL:
        free(live)
        free(which)
        raise MemoryError()
    try:
        with nogil:
            n_live = _live_references(references, zeroed, live, which)
            _map_tiles(box, 0, 0, rows, cols, wv, wu, zeroed, live, which, n_live, K, &out[0, 0],
                       out.shape[1], isum, isq, vals, ih, iv, norm, exact, scores)
    finally:
        free(live)
        free(which)


# ------------------------------------------------------------------ windows


def cut_patch(const pixel_t[:, ::1] frame, double x, double y, double[:, ::1] out):
    """Bilinear sample of the (2v+1) x (2u+1) window centred at (x, y), the
    shape of ``out``, into ``out``. The window must lie inside the frame:
    u <= x <= W-1-u and v <= y <= H-1-v.
    """
    cdef Py_ssize_t wv = out.shape[0], wu = out.shape[1]
    _check_window_shape("out", wv, wu)
    if not _window_fits(x, y, wu // 2, wv // 2, frame.shape[1], frame.shape[0]):
        raise ValueError(f"({x!r}, {y!r}): the {wu}x{wv} window leaves the "
                         f"{frame.shape[1]}x{frame.shape[0]} frame")
    with nogil:
        _cut_one(frame, x, y, out)


cdef tuple _buffers(Py_ssize_t wv, Py_ssize_t wu, Py_ssize_t rows, Py_ssize_t cols):
    """Scratch space of one call: the zero-mean template (wv, wu), the two
    integral images and the box's float64 values (rows, cols)."""
    return _alloc2(wv, wu), _alloc2(rows, cols), _alloc2(rows, cols), _alloc2(rows, cols)


cdef double[:, ::1] _alloc2(Py_ssize_t rows, Py_ssize_t cols):
    """A fresh float64 C-contiguous 2-D buffer, freed with its last reference."""
    return np.empty((rows, cols), dtype=np.float64)
