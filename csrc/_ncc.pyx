# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled NCC kernel of fantrack (private).

The Python layer (``fantrack.similarity``) validates every argument once; the
functions here trust their inputs: integer pixel coordinates whose windows lie
inside the frames, C-contiguous arrays, an output array of the right length.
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


def ncc_at(const pixel_t[:, ::1] frame_a, const pixel_t[:, ::1] frame_b,
           Py_ssize_t px, Py_ssize_t py, Py_ssize_t u, Py_ssize_t v,
           const Py_ssize_t[:, ::1] candidates, double[::1] out):
    """Zero-mean NCC of frame_a's window at (px, py) against frame_b's window
    at each (x, y) row of ``candidates``; results written to ``out``.

    Window means and variances of frame_b come from integral images of the
    pixel values and their squares over the candidates' bounding box grown by
    the window. Values are shifted by the template's mean before they are
    summed, which keeps the float64 sums far from cancellation.
    """
    cdef Py_ssize_t k_count = candidates.shape[0]
    cdef Py_ssize_t wu = 2 * u + 1, wv = 2 * v + 1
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
                mean_a += <double>frame_a[py - v + j, px - u + i]
        mean_a /= n
        for j in range(wv):
            for i in range(wu):
                t = <double>frame_a[py - v + j, px - u + i] - mean_a
                tmpl[j, i] = t
                ssq_a += t * t

    if ssq_a <= FLAT_RELATIVE * n * (mean_a * mean_a + 1e-300):
        # A flat template correlates with nothing.
        with nogil:
            for k in range(k_count):
                out[k] = 0.0
        return

    # Bounding box of the candidates, grown by the window, in frame_b.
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
                t = <double>frame_b[y0 + j, x0 + i] - mean_a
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
                    acc = acc + tmpl[j, i] * <double>frame_b[cy + j, cx + i]
                cross += acc
            t = cross / sqrt(ssq_a * var_b)
            if t > 1.0:
                t = 1.0
            elif t < -1.0:
                t = -1.0
            out[k] = t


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
