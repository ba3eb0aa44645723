# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled NCC kernel of fantrack (private).

The Python layer (``fantrack.similarity``) validates every argument once; the
functions here trust their inputs: odd-sized templates, pixel coordinates whose
windows lie inside the frames, C-contiguous arrays, outputs of the right size.
"""
from libc.math cimport sqrt

import numpy as np

ctypedef fused pixel_t:
    unsigned char
    unsigned short
    float
    double

# Relative size below which a window's variance counts as zero (flat window):
# Phi is then 0, never NaN or a value blown up by rounding.
cdef double FLAT_RELATIVE = 1e-10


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
    cdef double n = <double>(wu * wv)
    cdef Py_ssize_t i, j, k, x, y, cx, cy
    cdef Py_ssize_t x0, x1, y0, y1, bw, bh
    cdef double mean_a = 0.0, ssq_a = 0.0, acc, s, s2, var_b, cross, t
    cdef double[:, ::1] tmpl
    cdef double[:, ::1] isum
    cdef double[:, ::1] isq
    if k_count == 0:
        return
    tmpl = _alloc2(wv, wu)

    with nogil:
        for j in range(wv):
            for i in range(wu):
                mean_a += template[j, i]
        mean_a /= n
        for j in range(wv):
            for i in range(wu):
                t = template[j, i] - mean_a
                tmpl[j, i] = t
                ssq_a += t * t

    if ssq_a <= FLAT_RELATIVE * n * (mean_a * mean_a + 1e-300):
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
    bw = x1 - x0 + 1
    bh = y1 - y0 + 1
    isum = _alloc2(bh + 1, bw + 1)
    isq = _alloc2(bh + 1, bw + 1)

    with nogil:
        # Integral images with a zero first row and column.
        for i in range(bw + 1):
            isum[0, i] = 0.0
            isq[0, i] = 0.0
        for j in range(bh):
            isum[j + 1, 0] = 0.0
            isq[j + 1, 0] = 0.0
            s = 0.0
            s2 = 0.0
            for i in range(bw):
                t = <double>frame[y0 + j, x0 + i] - mean_a
                s += t
                s2 += t * t
                isum[j + 1, i + 1] = isum[j, i + 1] + s
                isq[j + 1, i + 1] = isq[j, i + 1] + s2

        for k in range(k_count):
            x = candidates[k, 0] - u - x0   # window's left column in the box
            y = candidates[k, 1] - v - y0   # and its top row
            s = (isum[y + wv, x + wu] - isum[y, x + wu]
                 - isum[y + wv, x] + isum[y, x])
            s2 = (isq[y + wv, x + wu] - isq[y, x + wu]
                  - isq[y + wv, x] + isq[y, x])
            var_b = s2 - s * s / n
            if var_b <= FLAT_RELATIVE * s2 or var_b <= 0.0:
                out[k] = 0.0
                continue
            # The template is zero-mean, so sum(a0 * b) needs no mean term.
            cx = candidates[k, 0] - u
            cy = candidates[k, 1] - v
            cross = 0.0
            for j in range(wv):
                acc = 0.0
                for i in range(wu):
                    acc = acc + tmpl[j, i] * <double>frame[cy + j, cx + i]
                cross += acc
            t = cross / sqrt(ssq_a * var_b)
            if t > 1.0:
                t = 1.0
            elif t < -1.0:
                t = -1.0
            out[k] = t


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
    cdef double dx, dy, dist2, r2 = radius * radius + 1e-9, dot
    with nogil:
        for y in range(y_lo, y_hi + 1):
            dy = y - py
            for x in range(x_lo, x_hi + 1):
                dx = x - px
                dist2 = dx * dx + dy * dy
                if dist2 > r2:
                    continue
                if not full:
                    dot = dx * ax + dy * ay
                    # angle <= beta/2  <=>  cos(angle) >= cos(beta/2)
                    if dot < cos_half * sqrt(dist2) - 1e-9:
                        continue
                out[count, 0] = x
                out[count, 1] = y
                count += 1
    return count
