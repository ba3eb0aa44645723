# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled NCC kernel of fantrack (private).

The Python layer (``fantrack.similarity``, ``fantrack.tracker``) validates every
argument once; the functions here trust their inputs: odd-sized templates, pixel
coordinates whose windows lie inside the frames (fan vertices and anchor points
may lie anywhere: the searches clip to where windows fit), finite histories,
C-contiguous arrays, outputs of the right size.
"""
from libc.math cimport INFINITY, M_PI, NAN, ceil, cos, floor, hypot, nearbyint, pow, sqrt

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
                     Py_ssize_t bw, Py_ssize_t bh, double[:, ::1] isum, double[:, ::1] isq,
                     double[:, ::1] vals) noexcept nogil:
    """Over the box of bw x bh pixels from (x0, y0): ``vals`` = frame - shift
    as float64, and the integral images (zero first row and column) of it and
    of its square."""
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


cdef double _ncc_one(const double[:, ::1] tmpl, double ssq_a, const double[:, ::1] vals,
                     const double[:, ::1] isum, const double[:, ::1] isq,
                     Py_ssize_t x0, Py_ssize_t y0, Py_ssize_t cx, Py_ssize_t cy) noexcept nogil:
    """NCC of the zero-mean template against the window centred at (cx, cy)
    of the box from (x0, y0) that :func:`_integrals` filled."""
    cdef Py_ssize_t wv = tmpl.shape[0], wu = tmpl.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2, i, j
    cdef Py_ssize_t x = cx - u - x0, y = cy - v - y0   # window's corner in the box
    cdef double n = <double>(wu * wv), s, s2, var_b, cross, acc0, acc1, acc2, acc3, t
    cdef const double* trow
    cdef const double* brow
    s = isum[y + wv, x + wu] - isum[y, x + wu] - isum[y + wv, x] + isum[y, x]
    s2 = isq[y + wv, x + wu] - isq[y, x + wu] - isq[y + wv, x] + isq[y, x]
    var_b = s2 - s * s / n
    if var_b <= FLAT_RELATIVE * s2 or var_b <= 0.0:
        return 0.0
    # The template is zero-mean, so sum(a0 * b) needs no mean term (and the
    # box's shift drops out). Four running sums over consecutive columns:
    # their additions need not wait on one another, and pair into vector ones.
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    acc3 = 0.0
    for j in range(wv):
        trow = &tmpl[j, 0]
        brow = &vals[y + j, x]
        i = 0
        while i + 3 < wu:
            acc0 = acc0 + trow[i] * brow[i]
            acc1 = acc1 + trow[i + 1] * brow[i + 1]
            acc2 = acc2 + trow[i + 2] * brow[i + 2]
            acc3 = acc3 + trow[i + 3] * brow[i + 3]
            i += 4
        while i < wu:
            acc0 = acc0 + trow[i] * brow[i]
            i += 1
    cross = (acc0 + acc1) + (acc2 + acc3)
    t = cross / sqrt(ssq_a * var_b)
    if t > 1.0:
        return 1.0
    if t < -1.0:
        return -1.0
    return t


cdef void _box(const Py_ssize_t[:, ::1] candidates, Py_ssize_t u, Py_ssize_t v,
               Py_ssize_t* x0, Py_ssize_t* y0, Py_ssize_t* bw, Py_ssize_t* bh) noexcept nogil:
    """Bounding box of the candidates grown by the window: corner and size."""
    cdef Py_ssize_t k, x, y, xa = candidates[0, 0], xb = candidates[0, 0]
    cdef Py_ssize_t ya = candidates[0, 1], yb = candidates[0, 1]
    for k in range(1, candidates.shape[0]):
        x = candidates[k, 0]; y = candidates[k, 1]
        if x < xa: xa = x
        if x > xb: xb = x
        if y < ya: ya = y
        if y > yb: yb = y
    x0[0] = xa - u; y0[0] = ya - v
    bw[0] = xb - xa + 2 * u + 1; bh[0] = yb - ya + 2 * v + 1


cdef void _ncc_many(const double[:, ::1] template, const pixel_t[:, ::1] frame,
                    const Py_ssize_t[:, ::1] candidates, double[::1] out, double[:, ::1] tmpl,
                    double[:, ::1] isum, double[:, ::1] isq, double[:, ::1] vals) noexcept nogil:
    """ncc_patch's work with caller-provided buffers (isum/isq at least the
    candidates' grown box + 1 in each direction)."""
    cdef Py_ssize_t k, x0, y0, bw, bh
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1]
    cdef double mean_a, ssq_a
    if candidates.shape[0] == 0:
        return
    ssq_a = _zero_mean(template, tmpl, &mean_a)
    if _flat_template(ssq_a, mean_a, <double>(wu * wv)):
        # A flat template correlates with nothing.
        for k in range(candidates.shape[0]):
            out[k] = 0.0
        return
    _box(candidates, wu // 2, wv // 2, &x0, &y0, &bw, &bh)
    _integrals(frame, mean_a, x0, y0, bw, bh, isum, isq, vals)
    for k in range(candidates.shape[0]):
        out[k] = _ncc_one(tmpl, ssq_a, vals, isum, isq, x0, y0,
                          candidates[k, 0], candidates[k, 1])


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
    cdef Py_ssize_t x0, y0, bw, bh
    if candidates.shape[0] == 0:
        return
    _box(candidates, template.shape[1] // 2, template.shape[0] // 2, &x0, &y0, &bw, &bh)
    cdef double[:, ::1] tmpl, isum, isq, vals
    tmpl, isum, isq, vals = _buffers(template.shape[0], template.shape[1], bh + 1, bw + 1)
    with nogil:
        _ncc_many(template, frame, candidates, out, tmpl, isum, isq, vals)


cdef void _search_one(const double[:, ::1] template, const pixel_t[:, ::1] frame,
                      double px, double py, double ax, double ay, double cos_half, bint full,
                      double radius, Py_ssize_t x_lo, Py_ssize_t x_hi, Py_ssize_t y_lo,
                      Py_ssize_t y_hi, Py_ssize_t vx, Py_ssize_t vy, bint vertex_ok,
                      double threshold, Py_ssize_t[:, ::1] top_xy, double[::1] top_phi,
                      double[:, ::1] top_neighbours, double[:, ::1] tmpl, double[:, ::1] isum,
                      double[:, ::1] isq, double[:, ::1] vals, double[::1] result) noexcept nogil:
    """search_fan's work with caller-provided buffers (isum/isq at least
    :func:`_search_box` + 1 in each direction); writes (region size, number
    above threshold, highest Phi) to ``result``."""
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2
    cdef Py_ssize_t height = frame.shape[0], width = frame.shape[1]
    cdef Py_ssize_t x, y, k, x0, y0, bw, bh, n_region = 0, n_above = 0, n_kept = 0
    cdef Py_ssize_t nx, ny, side
    cdef double mean_a, ssq_a, phi, phi_max = -INFINITY, dx, dy
    cdef double r2 = radius * radius + 1e-9
    cdef bint flat, vertex_in_fan
    cdef Py_ssize_t[4] ox
    cdef Py_ssize_t[4] oy
    ox[0] = -1; oy[0] = 0; ox[1] = 1; oy[1] = 0; ox[2] = 0; oy[2] = -1; ox[3] = 0; oy[3] = 1
    result[0] = 0.0
    result[1] = 0.0
    result[2] = -INFINITY
    if not _search_box(x_lo, x_hi, y_lo, y_hi, vx, vy, vertex_ok, u, v, width, height,
                       &x0, &y0, &bw, &bh):
        return
    ssq_a = _zero_mean(template, tmpl, &mean_a)
    flat = _flat_template(ssq_a, mean_a, <double>(wu * wv))
    if not flat:
        _integrals(frame, mean_a, x0, y0, bw, bh, isum, isq, vals)
    vertex_in_fan = False
    if vertex_ok and x_lo <= vx <= x_hi and y_lo <= vy <= y_hi:
        vertex_in_fan = _in_fan(vx - px, vy - py, ax, ay, cos_half, full, r2)
    # The vertex first when the fan itself does not hold it.
    if vertex_ok and not vertex_in_fan:
        n_region += 1
        phi = 0.0 if flat else _ncc_one(tmpl, ssq_a, vals, isum, isq, x0, y0, vx, vy)
        _keep(phi, vx, vy, threshold, top_xy, top_phi, &n_kept, &n_above, &phi_max)
    for y in range(y_lo, y_hi + 1):
        dy = y - py
        for x in range(x_lo, x_hi + 1):
            dx = x - px
            if not _in_fan(dx, dy, ax, ay, cos_half, full, r2):
                continue
            n_region += 1
            phi = 0.0 if flat else _ncc_one(tmpl, ssq_a, vals, isum, isq, x0, y0, x, y)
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
                top_neighbours[k, side] = _ncc_one(tmpl, ssq_a, vals, isum, isq, x0, y0, nx, ny)
    result[0] = n_region
    result[1] = n_above
    result[2] = phi_max


cdef bint _search_box(Py_ssize_t x_lo, Py_ssize_t x_hi, Py_ssize_t y_lo, Py_ssize_t y_hi,
                      Py_ssize_t vx, Py_ssize_t vy, bint vertex_ok, Py_ssize_t u, Py_ssize_t v,
                      Py_ssize_t width, Py_ssize_t height, Py_ssize_t* x0, Py_ssize_t* y0,
                      Py_ssize_t* bw, Py_ssize_t* bh) noexcept nogil:
    """Box of every pixel a fan search reads: the scan box and the vertex,
    grown by the window and one more pixel for the neighbours, clipped to the
    frame. False when the search has no pixel at all."""
    cdef Py_ssize_t xa = x_lo, xb = x_hi, ya = y_lo, yb = y_hi
    if x_lo > x_hi or y_lo > y_hi:
        if not vertex_ok:
            return False
        xa = vx; xb = vx; ya = vy; yb = vy
    if vertex_ok:
        if vx < xa: xa = vx
        if vx > xb: xb = vx
        if vy < ya: ya = vy
        if vy > yb: yb = vy
    xa = max(xa - u - 1, 0); xb = min(xb + u + 1, width - 1)
    ya = max(ya - v - 1, 0); yb = min(yb + v + 1, height - 1)
    x0[0] = xa; y0[0] = ya; bw[0] = xb - xa + 1; bh[0] = yb - ya + 1
    return True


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
    cdef Py_ssize_t x0, y0, bw = 0, bh = 0
    _search_box(x_lo, x_hi, y_lo, y_hi, vx, vy, vertex_ok, template.shape[1] // 2,
                template.shape[0] // 2, frame.shape[1], frame.shape[0], &x0, &y0, &bw, &bh)
    cdef double[:, ::1] tmpl, isum, isq, vals
    tmpl, isum, isq, vals = _buffers(template.shape[0], template.shape[1], bh + 1, bw + 1)
    result = np.empty(3)
    cdef double[::1] res = result
    with nogil:
        _search_one(template, frame, px, py, ax, ay, cos_half, full, radius, x_lo, x_hi,
                    y_lo, y_hi, vx, vy, vertex_ok, threshold, top_xy, top_phi,
                    top_neighbours, tmpl, isum, isq, vals, res)
    return int(result[0]), int(result[1]), float(result[2])


cdef void _fan_layout(double px, double py, double mx, double my, double beta, double radius,
                      Py_ssize_t u, Py_ssize_t v, Py_ssize_t width, Py_ssize_t height,
                      double[::1] geo, Py_ssize_t[::1] box, Py_ssize_t* bw_max,
                      Py_ssize_t* bh_max) noexcept nogil:
    """A fan as ``fantrack.motion.fan_bounds`` lays it out, vertex (px, py),
    aim (mx, my): ``geo`` gets px, py, the unit axis, cos(beta/2) and the
    radius; ``box`` the scan box x_lo, x_hi, y_lo, y_hi, the vertex pixel,
    whether its window fits and whether the fan is a full disc. Grows
    bw_max/bh_max to the box the search will read."""
    cdef double r = radius if radius > 0.0 else 0.0
    cdef double ax = mx - px, ay = my - py, length = sqrt(ax * ax + ay * ay)
    cdef Py_ssize_t x0, y0, bw, bh
    box[7] = beta >= 360.0 or length <= 1e-12          # full disc
    if not box[7]:
        ax = ax / length; ay = ay / length
    geo[0] = px; geo[1] = py; geo[2] = ax; geo[3] = ay
    geo[4] = cos(beta * (M_PI / 180.0) / 2.0)
    geo[5] = r
    box[0] = max(<Py_ssize_t>ceil(px - r), u)
    box[1] = min(<Py_ssize_t>floor(px + r), width - 1 - u)
    box[2] = max(<Py_ssize_t>ceil(py - r), v)
    box[3] = min(<Py_ssize_t>floor(py + r), height - 1 - v)
    box[4] = <Py_ssize_t>nearbyint(px)
    box[5] = <Py_ssize_t>nearbyint(py)
    box[6] = (u <= box[4] <= width - 1 - u and v <= box[5] <= height - 1 - v)
    if _search_box(box[0], box[1], box[2], box[3], box[4], box[5], box[6] != 0, u, v, width,
                   height, &x0, &y0, &bw, &bh):
        bw_max[0] = max(bw_max[0], bw)
        bh_max[0] = max(bh_max[0], bh)


cdef inline void _search_laid_out(const double[:, ::1] template, const pixel_t[:, ::1] frame,
                                  const double[::1] geo, const Py_ssize_t[::1] box,
                                  double threshold, Py_ssize_t[:, ::1] top_xy,
                                  double[::1] top_phi, double[:, ::1] top_neighbours,
                                  double[:, ::1] tmpl, double[:, ::1] isum, double[:, ::1] isq,
                                  double[:, ::1] vals, double[::1] result) noexcept nogil:
    _search_one(template, frame, geo[0], geo[1], geo[2], geo[3], geo[4], box[7] != 0, geo[5],
                box[0], box[1], box[2], box[3], box[4], box[5], box[6] != 0, threshold,
                top_xy, top_phi, top_neighbours, tmpl, isum, isq, vals, result)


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


cdef void _cut_one(const pixel_t[:, ::1] frame, double x, double y,
                   double[:, ::1] out) noexcept nogil:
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


def cut_patch(const pixel_t[:, ::1] frame, double x, double y, double[:, ::1] out):
    """Bilinear sample of the (2v+1) x (2u+1) window centred at (x, y), the
    shape of ``out``, into ``out``. The window must lie inside the frame:
    u <= x <= W-1-u and v <= y <= H-1-v. Neighbours with zero weight are not
    read, so a window flush with the border reads no pixel outside it.
    """
    with nogil:
        _cut_one(frame, x, y, out)


def anchor_pull(const double[:, :, ::1] anchors, const pixel_t[:, ::1] frame,
                const double[:, ::1] points, Py_ssize_t radius, double threshold,
                bint refine, double[:, ::1] found, double[:, ::1] fine, char[::1] taken):
    """Drift correction for A points: each anchor's best match on the
    (2r+1)^2 pixels around its point's nearest pixel.

    Where that window fits the frame, the best NCC reaches ``threshold`` and
    the match (refined by a parabola per axis when ``refine`` and the peak is
    not on the grid's edge) lies within ``radius`` px of the point,
    ``taken[a]`` is 1 and ``found[a]`` / ``fine[a]`` hold the pixel and the
    refined position; else ``taken[a]`` is 0.
    """
    cdef Py_ssize_t a, side = 2 * radius + 1
    cdef Py_ssize_t u = anchors.shape[2] // 2, v = anchors.shape[1] // 2
    cdef double[:, ::1] tmpl, isum, isq, vals
    tmpl, isum, isq, vals = _buffers(anchors.shape[1], anchors.shape[2], side + 2 * v + 1,
                               side + 2 * u + 1)
    cdef double[:, ::1] grid = _alloc2(side, side)
    with nogil:
        for a in range(anchors.shape[0]):
            taken[a] = _anchor_one(anchors[a], frame, points[a, 0], points[a, 1], radius,
                                   threshold, refine, found[a], fine[a], tmpl, isum, isq, vals, grid)


cdef bint _anchor_one(const double[:, ::1] anchor, const pixel_t[:, ::1] frame, double px,
                      double py, Py_ssize_t radius, double threshold, bint refine,
                      double[::1] found, double[::1] fine, double[:, ::1] tmpl,
                      double[:, ::1] isum, double[:, ::1] isq, double[:, ::1] vals,
                      double[:, ::1] g) noexcept nogil:
    """anchor_pull for one point (buffers: isum/isq (2r+2v+2, 2r+2u+2), g (2r+1, 2r+1));
    True when taken, found/fine then written."""
    cdef Py_ssize_t side = 2 * radius + 1
    cdef Py_ssize_t u = anchor.shape[1] // 2, v = anchor.shape[0] // 2
    cdef Py_ssize_t i, j, bi = 0, bj = 0
    cdef Py_ssize_t cx = <Py_ssize_t>_round_half_even(px), cy = <Py_ssize_t>_round_half_even(py)
    cdef double mean_a, ssq_a, best = -INFINITY, fx = 0.0, fy = 0.0
    if not (u + radius <= cx <= frame.shape[1] - 1 - u - radius
            and v + radius <= cy <= frame.shape[0] - 1 - v - radius):
        return False
    ssq_a = _zero_mean(anchor, tmpl, &mean_a)
    if _flat_template(ssq_a, mean_a, <double>((2 * u + 1) * (2 * v + 1))):
        return False
    _integrals(frame, mean_a, cx - radius - u, cy - radius - v, side + 2 * u, side + 2 * v,
               isum, isq, vals)
    for j in range(side):
        for i in range(side):
            g[j, i] = _ncc_one(tmpl, ssq_a, vals, isum, isq, cx - radius - u,
                               cy - radius - v, cx - radius + i, cy - radius + j)
            if g[j, i] > best:
                best = g[j, i]
                bi = i
                bj = j
    if best < threshold:
        return False
    found[0] = cx - radius + bi
    found[1] = cy - radius + bj
    if refine and 0 < bi < side - 1 and 0 < bj < side - 1:
        fx = _parabola(g[bj, bi - 1], best, g[bj, bi + 1])
        fy = _parabola(g[bj - 1, bi], best, g[bj + 1, bi])
    fine[0] = found[0] + fx
    fine[1] = found[1] + fy
    return sqrt((fine[0] - px) ** 2 + (fine[1] - py) ** 2) <= radius


cdef inline double _parabola(double fm, double f0, double fp) noexcept nogil:
    """Vertex offset of the parabola through (-1, fm), (0, f0), (1, fp), in
    [-0.5, 0.5]; 0 where the three values do not form a peak."""
    cdef double curvature = fm - 2.0 * f0 + fp, t
    if not curvature < 0.0:
        return 0.0
    t = 0.5 * (fm - fp) / curvature
    return -0.5 if t < -0.5 else (0.5 if t > 0.5 else t)


cdef inline double _round_half_even(double x) noexcept nogil:
    """Round to the nearest integer, ties to even, as Python's round and np.rint."""
    return nearbyint(x)


cdef tuple _buffers(Py_ssize_t wv, Py_ssize_t wu, Py_ssize_t rows, Py_ssize_t cols):
    """Scratch space of one call: the zero-mean template (wv, wu), the two
    integral images and the box's float64 values (rows, cols)."""
    return _alloc2(wv, wu), _alloc2(rows, cols), _alloc2(rows, cols), _alloc2(rows, cols)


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


# Columns of step_points' N-set rows (as fantrack.tracker's): tracking x, y;
# reported x, y; Phi; F.
cdef enum:
    _TX, _TY, _RX, _RY, _PHI, _SCORE
# Displacements shorter than this count as "no motion" (fantrack.evaluation).
cdef double ZERO_MOTION = 1e-9


def step_points(const double[:, :, ::1] templates, const double[:, :, ::1] anchors,
                const double[:, ::1] anchor_offsets, const pixel_t[:, ::1] frame,
                const double[:, :, ::1] history, const double[::1] settings,
                Py_ssize_t anchor_radius, int subpixel, double[:, :, ::1] rows,
                Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best, double[:, :, ::1] fresh):
    """One frame's step for A points in one call, as the tracker's Python
    layer spells it out: prediction, fan, search, adaptive N, sub-pixel
    refinement, evaluation F, choice, anchor pull, the next window.

    templates, anchors, fresh : (A, 2v+1, 2u+1); anchor_offsets (A, 2);
    history (A, m, 2), m = 1..3 positions per point, oldest first, all finite;
    settings: threshold, theta, v_max, beta_min, beta_max, r_min, w1, w2, w3,
    v0, anchor_threshold; subpixel 0 'off', 1 'report', 2 'track'.
    rows (A, n_max, 6) gets the kept candidates (N-set rows); n_keep (A,) how
    many; best (A,) the chosen row (-1 when none); fresh[a] the window at the
    chosen point's tracking position (when n_keep[a] > 0).
    """
    cdef Py_ssize_t n_points = templates.shape[0], n_max = rows.shape[1]
    cdef Py_ssize_t u = templates.shape[2] // 2, v = templates.shape[1] // 2
    cdef Py_ssize_t depth = history.shape[1], side = 2 * anchor_radius + 1
    cdef Py_ssize_t a, bw_max = side + 2 * u, bh_max = side + 2 * v
    cdef double threshold = settings[0], theta = settings[1], v_max = settings[2]
    cdef double beta_min = settings[3], beta_max = settings[4], r_min = settings[5]
    cdef double w1 = settings[6], w2 = settings[7], w3 = settings[8], v0 = settings[9]
    cdef double anchor_threshold = settings[10]
    cdef double[:, ::1] geo = _alloc2(n_points, 6)
    cdef double[:, ::1] motion = _alloc2(n_points, 4)    # P_{k-1}, P_k
    cdef Py_ssize_t[:, ::1] box = np.empty((n_points, 8), dtype=np.intp)
    cdef double pkx, pky, p1x, p1y, p2x, p2y, vx, vy, qx, qy, mx, my, speed, beta, radius
    with nogil:
        for a in range(n_points):
            pkx = history[a, depth - 1, 0]; pky = history[a, depth - 1, 1]
            p1x = history[a, depth - 2, 0] if depth >= 2 else pkx
            p1y = history[a, depth - 2, 1] if depth >= 2 else pky
            # Fewer than three positions: the missing terms are zero.
            p2x = history[a, depth - 3, 0] if depth >= 3 else 2.0 * p1x - pkx
            p2y = history[a, depth - 3, 1] if depth >= 3 else 2.0 * p1y - pky
            vx = 2.0 * pkx - p1x; vy = 2.0 * pky - p1y                   # P'
            qx = 3.0 * pkx - 3.0 * p1x + p2x; qy = 3.0 * pky - 3.0 * p1y + p2y   # P''
            mx = 0.5 * (vx + qx); my = 0.5 * (vy + qy)                   # M
            if depth >= 2:
                speed = hypot(pkx - p1x, pky - p1y)
                radius = min(v_max, hypot(mx - pkx, my - pky) + max(r_min, hypot(vx - qx, vy - qy)))
            else:
                # One position: the speed is unknown, not zero.
                speed = 0.0
                radius = v_max
            beta = min(max(beta_min * v_max / speed, beta_min), beta_max) if speed > 0.0 else beta_max
            motion[a, 0] = p1x; motion[a, 1] = p1y; motion[a, 2] = pkx; motion[a, 3] = pky
            _fan_layout(pkx, pky, mx, my, beta, radius, u, v, frame.shape[1], frame.shape[0],
                        geo[a], box[a], &bw_max, &bh_max)
    cdef double[:, ::1] tmpl, isum, isq, vals
    tmpl, isum, isq, vals = _buffers(templates.shape[1], templates.shape[2], bh_max + 1, bw_max + 1)
    cdef double[:, ::1] grid = _alloc2(side, side)
    cdef Py_ssize_t[:, ::1] top_xy = np.empty((n_max, 2), dtype=np.intp)
    cdef double[::1] top_phi = np.empty(n_max)
    cdef double[:, ::1] neigh = _alloc2(n_max, 4)
    cdef double[::1] result = np.empty(3)
    cdef double[::1] spot = np.empty(2)
    cdef double[::1] fine = np.empty(2)
    cdef Py_ssize_t k, n_above, chosen
    cdef double phi_max, q4, n_adaptive, top_f, ox, oy
    with nogil:
        for a in range(n_points):
            _search_laid_out(templates[a], frame, geo[a], box[a], threshold, top_xy, top_phi,
                             neigh, tmpl, isum, isq, vals, result)
            n_above = <Py_ssize_t>result[1]
            phi_max = result[2]
            # N = 1 + floor(theta / Phi_max^4), at most n_max (SPEC B).
            q4 = pow(phi_max if phi_max > 0.0 else 0.0, 4.0)
            n_adaptive = min(<double>n_max, 1.0 + floor(theta / q4)) if q4 > 0.0 else <double>n_max
            n_keep[a] = min(<Py_ssize_t>n_adaptive, n_above) if n_above > 0 else 0
            best[a] = -1
            top_f = -INFINITY
            for k in range(n_keep[a]):
                ox = 0.0
                oy = 0.0
                if subpixel != 0:
                    ox = _parabola(neigh[k, 0], top_phi[k], neigh[k, 1])
                    oy = _parabola(neigh[k, 2], top_phi[k], neigh[k, 3])
                qx = top_xy[k, 0] + ox if subpixel == 2 else <double>top_xy[k, 0]
                qy = top_xy[k, 1] + oy if subpixel == 2 else <double>top_xy[k, 1]
                rows[a, k, _TX] = qx
                rows[a, k, _TY] = qy
                rows[a, k, _RX] = top_xy[k, 0] + ox
                rows[a, k, _RY] = top_xy[k, 1] + oy
                rows[a, k, _PHI] = top_phi[k]
                rows[a, k, _SCORE] = _score(motion[a, 0], motion[a, 1], motion[a, 2],
                                            motion[a, 3], qx, qy, top_phi[k], w1, w2, w3, v0)
                if rows[a, k, _SCORE] > top_f:       # first of equal scores wins
                    top_f = rows[a, k, _SCORE]
                    best[a] = k
            chosen = best[a]
            if chosen < 0:
                continue
            if anchor_threshold < 1.0 and _anchor_one(
                    anchors[a], frame, rows[a, chosen, _TX], rows[a, chosen, _TY],
                    anchor_radius, anchor_threshold, subpixel != 0, spot, fine, tmpl, isum,
                    isq, vals, grid):
                rows[a, chosen, _TX] = fine[0] if subpixel == 2 else spot[0]
                rows[a, chosen, _TY] = fine[1] if subpixel == 2 else spot[1]
                # The anchor locates its centre pixel; the placed point lay
                # anchor_offsets[a] off it.
                rows[a, chosen, _RX] = fine[0] + (anchor_offsets[a, 0] if subpixel == 1 else 0.0)
                rows[a, chosen, _RY] = fine[1] + (anchor_offsets[a, 1] if subpixel == 1 else 0.0)
            qx = rows[a, chosen, _TX]
            qy = rows[a, chosen, _TY]
            _cut_one(frame, qx if subpixel == 2 else nearbyint(qx),
                     qy if subpixel == 2 else nearbyint(qy), fresh[a])


cdef inline double _score(double p1x, double p1y, double pkx, double pky, double qx, double qy,
                          double phi, double w1, double w2, double w3, double v0) noexcept nogil:
    """F of candidate q (SPEC C, all four cases; fantrack.evaluation.evaluate)."""
    cdef double sx = pkx - p1x, sy = pky - p1y, tx = qx - pkx, ty = qy - pky
    cdef double d1 = hypot(sx, sy), d2 = hypot(tx, ty)
    if d1 > ZERO_MOTION:
        if d2 > ZERO_MOTION:
            return (w1 * ((tx * sx + ty * sy) / (d1 * d2)) + w2 * (2.0 * sqrt(d1 * d2) / (d1 + d2))
                    + w3 * phi)
        return w2 * (1.0 - d1 / v0) + (w3 + w1) * phi
    if d2 > ZERO_MOTION:
        return (w1 + w2) * (1.0 - d2 / v0) + w3 * phi
    return (w3 + (w1 + w2)) * phi
