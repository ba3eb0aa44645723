# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled NCC kernel of fantrack (private).

The Python layer (``fantrack.similarity``) validates every argument once; the
functions here trust their inputs: odd-sized templates, pixel coordinates whose
windows lie inside the frames, C-contiguous arrays, outputs of the right size.
"""
from libc.math cimport INFINITY, NAN, sqrt

import numpy as np

ctypedef fused pixel_t:
    unsigned char
    unsigned short
    float
    double

# Relative size below which a window's variance counts as zero (flat window):
# Phi is then 0, never NaN or a value blown up by rounding.
cdef double FLAT_RELATIVE = 1e-10


cdef double _zero_mean(const double[:, ::1] template, double[:, ::1] tmpl,
                       double* mean_out) noexcept nogil:
    """Copy the template minus its mean into ``tmpl``; returns its sum of squares."""
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1], i, j
    cdef double mean_a = 0.0, ssq_a = 0.0, t
    for j in range(wv):
        for i in range(wu):
            mean_a += template[j, i]
    mean_a /= <double>(wu * wv)
    for j in range(wv):
        for i in range(wu):
            t = template[j, i] - mean_a
            tmpl[j, i] = t
            ssq_a += t * t
    mean_out[0] = mean_a
    return ssq_a


cdef bint _flat_template(double ssq_a, double mean_a, double n) noexcept nogil:
    return ssq_a <= FLAT_RELATIVE * n * (mean_a * mean_a + 1e-300)


cdef void _integrals(const pixel_t[:, ::1] frame, double shift, Py_ssize_t x0, Py_ssize_t y0,
                     Py_ssize_t bw, Py_ssize_t bh, double[:, ::1] isum,
                     double[:, ::1] isq) noexcept nogil:
    """Integral images (zero first row and column) of frame - shift and its
    square over the box of bw x bh pixels from (x0, y0)."""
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
            s += t
            s2 += t * t
            isum[j + 1, i + 1] = isum[j, i + 1] + s
            isq[j + 1, i + 1] = isq[j, i + 1] + s2


cdef double _ncc_one(const double[:, ::1] tmpl, double ssq_a, const pixel_t[:, ::1] frame,
                     const double[:, ::1] isum, const double[:, ::1] isq,
                     Py_ssize_t x0, Py_ssize_t y0, Py_ssize_t cx, Py_ssize_t cy) noexcept nogil:
    """NCC of the zero-mean template against the window centred at (cx, cy),
    whose means come from integral images anchored at (x0, y0)."""
    cdef Py_ssize_t wv = tmpl.shape[0], wu = tmpl.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2, i, j
    cdef Py_ssize_t x = cx - u - x0, y = cy - v - y0   # window's corner in the box
    cdef double n = <double>(wu * wv), s, s2, var_b, cross, acc, t
    s = isum[y + wv, x + wu] - isum[y, x + wu] - isum[y + wv, x] + isum[y, x]
    s2 = isq[y + wv, x + wu] - isq[y, x + wu] - isq[y + wv, x] + isq[y, x]
    var_b = s2 - s * s / n
    if var_b <= FLAT_RELATIVE * s2 or var_b <= 0.0:
        return 0.0
    # The template is zero-mean, so sum(a0 * b) needs no mean term.
    cross = 0.0
    for j in range(wv):
        acc = 0.0
        for i in range(wu):
            acc = acc + tmpl[j, i] * <double>frame[cy - v + j, cx - u + i]
        cross += acc
    t = cross / sqrt(ssq_a * var_b)
    if t > 1.0:
        return 1.0
    if t < -1.0:
        return -1.0
    return t


def ncc_patch(const double[:, ::1] template, const pixel_t[:, ::1] frame,
              const Py_ssize_t[:, ::1] candidates, double[::1] out):
    """Zero-mean NCC of a (2v+1) x (2u+1) template against the same-sized
    window of ``frame`` centred at each (x, y) row of ``candidates``; results
    written to ``out``.

    Window means and variances of the frame come from integral images of the
    pixel values and their squares over the candidates' bounding box grown by
    the window. Values are shifted by the template's mean before they are
    summed, which keeps the float64 sums far from cancellation.
    """
    cdef Py_ssize_t k_count = candidates.shape[0]
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2
    cdef Py_ssize_t k, x, y, x0, x1, y0, y1
    cdef double mean_a, ssq_a
    cdef double[:, ::1] tmpl
    cdef double[:, ::1] isum
    cdef double[:, ::1] isq
    if k_count == 0:
        return
    tmpl = _alloc2(wv, wu)
    with nogil:
        ssq_a = _zero_mean(template, tmpl, &mean_a)
    if _flat_template(ssq_a, mean_a, <double>(wu * wv)):
        # A flat template correlates with nothing.
        with nogil:
            for k in range(k_count):
                out[k] = 0.0
        return
    # Bounding box of the candidates, grown by the window.
    x0 = candidates[0, 0]; x1 = x0; y0 = candidates[0, 1]; y1 = y0
    for k in range(1, k_count):
        x = candidates[k, 0]; y = candidates[k, 1]
        if x < x0: x0 = x
        if x > x1: x1 = x
        if y < y0: y0 = y
        if y > y1: y1 = y
    x0 -= u; x1 += u; y0 -= v; y1 += v
    isum = _alloc2(y1 - y0 + 2, x1 - x0 + 2)
    isq = _alloc2(y1 - y0 + 2, x1 - x0 + 2)
    with nogil:
        _integrals(frame, mean_a, x0, y0, x1 - x0 + 1, y1 - y0 + 1, isum, isq)
        for k in range(k_count):
            out[k] = _ncc_one(tmpl, ssq_a, frame, isum, isq, x0, y0,
                              candidates[k, 0], candidates[k, 1])


def search_fan(const double[:, ::1] template, const pixel_t[:, ::1] frame,
               double px, double py, double ax, double ay, double cos_half, bint full,
               double radius, Py_ssize_t x_lo, Py_ssize_t x_hi, Py_ssize_t y_lo,
               Py_ssize_t y_hi, Py_ssize_t vx, Py_ssize_t vy, bint vertex_ok,
               double threshold, Py_ssize_t[:, ::1] top_xy, double[::1] top_phi,
               double[:, ::1] top_neighbours):
    """One point's whole search in one call: the fan's pixels, NCC at each,
    the best ones above ``threshold`` and NCC at their four neighbours.

    The fan is as in :func:`fan_pixels` (box [x_lo, x_hi] x [y_lo, y_hi]
    already clipped to where windows fit), plus the vertex pixel (vx, vy) when
    ``vertex_ok``. Up to len(top_phi) pixels with Phi > threshold are written
    to ``top_xy``/``top_phi``, highest first (ties: scan order, the vertex
    first); ``top_neighbours`` gets Phi at (x-1, y), (x+1, y), (x, y-1),
    (x, y+1) of each, NaN where that window leaves the frame.

    Returns (region size, number above threshold, highest Phi or -inf).
    """
    cdef Py_ssize_t n_top = top_phi.shape[0]
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2
    cdef Py_ssize_t height = frame.shape[0], width = frame.shape[1]
    cdef Py_ssize_t x, y, k, m, x0, y0, x1, y1, n_region = 0, n_above = 0, n_kept = 0
    cdef Py_ssize_t nx, ny, side
    cdef double mean_a, ssq_a, phi, phi_max = -INFINITY, dx, dy, dist2
    cdef double r2 = radius * radius + 1e-9
    cdef bint flat, vertex_in_fan
    cdef double[:, ::1] tmpl
    cdef double[:, ::1] isum
    cdef double[:, ::1] isq
    cdef Py_ssize_t[4] ox
    cdef Py_ssize_t[4] oy
    ox[0] = -1; oy[0] = 0; ox[1] = 1; oy[1] = 0; ox[2] = 0; oy[2] = -1; ox[3] = 0; oy[3] = 1

    # Box of every pixel read: the fan's box and the vertex, grown by the
    # window and one more pixel for the neighbours, clipped to the frame.
    x0 = x_lo; x1 = x_hi; y0 = y_lo; y1 = y_hi
    if x_lo > x_hi or y_lo > y_hi:
        if not vertex_ok:
            return 0, 0, -INFINITY
        x0 = vx; x1 = vx; y0 = vy; y1 = vy
    if vertex_ok:
        if vx < x0: x0 = vx
        if vx > x1: x1 = vx
        if vy < y0: y0 = vy
        if vy > y1: y1 = vy
    x0 = max(x0 - u - 1, 0); x1 = min(x1 + u + 1, width - 1)
    y0 = max(y0 - v - 1, 0); y1 = min(y1 + v + 1, height - 1)

    tmpl = _alloc2(wv, wu)
    isum = _alloc2(y1 - y0 + 2, x1 - x0 + 2)
    isq = _alloc2(y1 - y0 + 2, x1 - x0 + 2)
    with nogil:
        ssq_a = _zero_mean(template, tmpl, &mean_a)
        flat = _flat_template(ssq_a, mean_a, <double>(wu * wv))
        if not flat:
            _integrals(frame, mean_a, x0, y0, x1 - x0 + 1, y1 - y0 + 1, isum, isq)
        vertex_in_fan = False
        if vertex_ok and x_lo <= vx <= x_hi and y_lo <= vy <= y_hi:
            vertex_in_fan = _in_fan(vx - px, vy - py, ax, ay, cos_half, full, r2)
        # The vertex first when the fan itself does not hold it.
        if vertex_ok and not vertex_in_fan:
            n_region += 1
            phi = 0.0 if flat else _ncc_one(tmpl, ssq_a, frame, isum, isq, x0, y0, vx, vy)
            _keep(phi, vx, vy, threshold, top_xy, top_phi, &n_kept, &n_above, &phi_max)
        for y in range(y_lo, y_hi + 1):
            dy = y - py
            for x in range(x_lo, x_hi + 1):
                dx = x - px
                if not _in_fan(dx, dy, ax, ay, cos_half, full, r2):
                    continue
                n_region += 1
                phi = 0.0 if flat else _ncc_one(tmpl, ssq_a, frame, isum, isq, x0, y0, x, y)
                _keep(phi, x, y, threshold, top_xy, top_phi, &n_kept, &n_above, &phi_max)
        for k in range(n_kept):
            for side in range(4):
                nx = top_xy[k, 0] + ox[side]
                ny = top_xy[k, 1] + oy[side]
                if nx < u or nx > width - 1 - u or ny < v or ny > height - 1 - v:
                    top_neighbours[k, side] = NAN
                elif flat:
                    top_neighbours[k, side] = 0.0
                else:
                    top_neighbours[k, side] = _ncc_one(tmpl, ssq_a, frame, isum, isq, x0, y0,
                                                       nx, ny)
    return n_region, n_above, phi_max


cdef inline bint _in_fan(double dx, double dy, double ax, double ay, double cos_half,
                         bint full, double r2) noexcept nogil:
    cdef double dist2 = dx * dx + dy * dy
    if dist2 > r2:
        return False
    if full:
        return True
    # angle <= beta/2  <=>  cos(angle) >= cos(beta/2)
    return dx * ax + dy * ay >= cos_half * sqrt(dist2) - 1e-9


cdef inline void _keep(double phi, Py_ssize_t x, Py_ssize_t y, double threshold,
                       Py_ssize_t[:, ::1] top_xy, double[::1] top_phi, Py_ssize_t* n_kept,
                       Py_ssize_t* n_above, double* phi_max) noexcept nogil:
    """Insert (x, y, phi) into the descending top list when phi > threshold;
    an equal phi goes after the ones already kept (scan order breaks ties)."""
    cdef Py_ssize_t n_top = top_phi.shape[0], k
    if phi > phi_max[0]:
        phi_max[0] = phi
    if not phi > threshold:
        return
    n_above[0] += 1
    k = n_kept[0]
    if k == n_top:
        if not phi > top_phi[n_top - 1]:
            return
        k = n_top - 1
    else:
        n_kept[0] += 1
    while k > 0 and phi > top_phi[k - 1]:
        top_phi[k] = top_phi[k - 1]
        top_xy[k, 0] = top_xy[k - 1, 0]
        top_xy[k, 1] = top_xy[k - 1, 1]
        k -= 1
    top_phi[k] = phi
    top_xy[k, 0] = x
    top_xy[k, 1] = y


def cut_patch(const pixel_t[:, ::1] frame, double x, double y, double[:, ::1] out):
    """Bilinear sample of the (2v+1) x (2u+1) window centred at (x, y), the
    shape of ``out``, into ``out``. The window must lie inside the frame:
    u <= x <= W-1-u and v <= y <= H-1-v. Neighbours with zero weight are not
    read, so a window flush with the border reads no pixel outside it.
    """
    cdef Py_ssize_t wv = out.shape[0], wu = out.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2, i, j, r, c
    cdef Py_ssize_t ix = <Py_ssize_t>(x), iy = <Py_ssize_t>(y)
    cdef double fx = x - ix, fy = y - iy, top, bottom
    with nogil:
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


cdef double[:, ::1] _alloc2(Py_ssize_t rows, Py_ssize_t cols):
    """A fresh float64 C-contiguous 2-D buffer, freed with its last reference."""
    return np.empty((rows, cols), dtype=np.float64)


def fan_pixels(double px, double py, double ax, double ay, double cos_half, bint full,
               double radius, Py_ssize_t x_lo, Py_ssize_t x_hi, Py_ssize_t y_lo,
               Py_ssize_t y_hi, Py_ssize_t[:, ::1] out):
    """Write the (x, y) pixels of a fan into ``out``; returns how many.

    The fan has its vertex at (px, py), its axis along (ax, ay) (unit length
    unless ``full``), half-angle cosine ``cos_half`` and ``radius``; only the
    box [x_lo, x_hi] x [y_lo, y_hi] is scanned (the caller clips it to where
    windows fit). ``out`` must hold (x_hi-x_lo+1)*(y_hi-y_lo+1) rows.
    """
    cdef Py_ssize_t x, y, count = 0
    cdef double r2 = radius * radius + 1e-9
    with nogil:
        for y in range(y_lo, y_hi + 1):
            for x in range(x_lo, x_hi + 1):
                if _in_fan(x - px, y - py, ax, ay, cos_half, full, r2):
                    out[count, 0] = x
                    out[count, 1] = y
                    count += 1
    return count
