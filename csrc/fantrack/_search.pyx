# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The two searches of a point's step in fantrack's kernel (private): the fan
laid out and searched by NCC at every pixel of it, keeping the best few (the
N-set's candidates), and the anchor window's best match nearby."""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc

from fantrack._ncc cimport (FLAT_DEVIATION, Template, _flat, _integrals, _ncc_one, _ncc_row,
                            _window_fits, _zero_mean, pixel_t)
from fantrack._runtime cimport cross_rows
from fantrack._config cimport StepSettings

cdef extern from *:
    # GCC's and Clang's: a hint to load a cache line, never a fault.
    void __builtin_prefetch(const void* address) nogil


cdef Fan _fan_layout(double px, double py, double mx, double my, double beta, double radius,
                     Py_ssize_t u, Py_ssize_t v, Py_ssize_t width,
                     Py_ssize_t height) noexcept nogil:
    """The fan with vertex (px, py) aimed at (mx, my), as
    ``fantrack.method.motion.fan_region`` defines it."""
    cdef Fan fan
    cdef double r = radius if radius > 0.0 else 0.0
    cdef double ax = mx - px, ay = my - py, length = sqrt(ax * ax + ay * ay)
    fan.full = beta >= 360.0 or length <= 1e-12
    if not fan.full:
        ax = ax / length
        ay = ay / length
    fan.px = px; fan.py = py; fan.ax = ax; fan.ay = ay
    fan.cos_half = cos(beta * (M_PI / 180.0) / 2.0)
    fan.radius = r
    fan.x_lo = max(<Py_ssize_t>ceil(px - r), u)
    fan.x_hi = min(<Py_ssize_t>floor(px + r), width - 1 - u)
    fan.y_lo = max(<Py_ssize_t>ceil(py - r), v)
    fan.y_hi = min(<Py_ssize_t>floor(py + r), height - 1 - v)
    fan.vx = <Py_ssize_t>nearbyint(px)
    fan.vy = <Py_ssize_t>nearbyint(py)
    fan.vertex_ok = _window_fits(fan.vx, fan.vy, u, v, width, height)
    return fan


cdef bint _search_box(const Fan* fan, Py_ssize_t u, Py_ssize_t v, Py_ssize_t width,
                      Py_ssize_t height, Py_ssize_t* x0, Py_ssize_t* y0, Py_ssize_t* bw,
                      Py_ssize_t* bh) noexcept nogil:
    """Box of every pixel a fan search reads: the scan box and the vertex,
    grown by the window and one more pixel for the neighbours, clipped to the
    frame. False when the search has no pixel at all."""
    cdef Py_ssize_t xa = fan.x_lo, xb = fan.x_hi, ya = fan.y_lo, yb = fan.y_hi
    if fan.x_lo > fan.x_hi or fan.y_lo > fan.y_hi:
        if not fan.vertex_ok:
            return False
        xa = fan.vx; xb = fan.vx; ya = fan.vy; yb = fan.vy
    if fan.vertex_ok:
        xa = min(xa, fan.vx); xb = max(xb, fan.vx)
        ya = min(ya, fan.vy); yb = max(yb, fan.vy)
    xa = max(xa - u - 1, 0); xb = min(xb + u + 1, width - 1)
    ya = max(ya - v - 1, 0); yb = min(yb + v + 1, height - 1)
    x0[0] = xa; y0[0] = ya; bw[0] = xb - xa + 1; bh[0] = yb - ya + 1
    return True


cdef inline bint _in_fan(const Fan* fan, double dx, double dy) noexcept nogil:
    cdef double dist2 = dx * dx + dy * dy
    if dist2 > fan.radius * fan.radius + 1e-9:
        return False
    if fan.full:
        return True
    # angle <= beta/2  <=>  cos(angle) >= cos(beta/2)
    return dx * fan.ax + dy * fan.ay >= fan.cos_half * sqrt(dist2) - 1e-9


cdef inline void _keep(double phi, Py_ssize_t x, Py_ssize_t y, double threshold,
                       Py_ssize_t[:, ::1] top_xy, double[::1] top_phi,
                       Search* found) noexcept nogil:
    """Insert (x, y, phi) into the descending top list when phi > threshold;
    an equal phi goes after the ones already kept (scan order breaks ties)."""
    cdef Py_ssize_t n_top = top_phi.shape[0], k
    if phi > found.phi_max:
        found.phi_max = phi
    if not phi > threshold:
        return
    found.n_above += 1
    k = found.n_kept
    if k == n_top:
        if not phi > top_phi[n_top - 1]:
            return
        k = n_top - 1
    else:
        found.n_kept += 1
    while k > 0 and phi > top_phi[k - 1]:
        top_phi[k] = top_phi[k - 1]
        top_xy[k, 0] = top_xy[k - 1, 0]
        top_xy[k, 1] = top_xy[k - 1, 1]
        k -= 1
    top_phi[k] = phi
    top_xy[k, 0] = x
    top_xy[k, 1] = y


cdef Search _search_fan(const double[:, ::1] template, const pixel_t[:, ::1] frame,
                        const Fan* fan, double threshold, Py_ssize_t[:, ::1] top_xy,
                        double[::1] top_phi, double[:, ::1] top_neighbours,
                        double[:, ::1] tmpl, double[:, ::1] isum, double[:, ::1] isq,
                        double[:, ::1] vals, double[::1] cross, double[:, ::1] scanned,
                        Py_ssize_t[:, ::1] runs, double[:, ::1] norm) noexcept nogil:
    """One point's search: NCC at every pixel of the fan (and the vertex, when
    the fan does not hold it, first), the best above ``threshold`` into the
    top list, highest first, and Phi at their left, right, upper and lower
    neighbours (NaN where that window leaves the frame). Buffers: isum/isq at
    least :func:`_search_box` + 1 in each direction, ``cross`` its width,
    ``scanned`` as isum (Phi of the fan's pixels by box position), ``runs``
    (its height, 2: each fan row's first and last pixel, x) and ``norm`` (3,
    its width)."""
    cdef Py_ssize_t wv = template.shape[0], wu = template.shape[1]
    cdef Py_ssize_t v = wv // 2, u = wu // 2
    cdef Py_ssize_t height = frame.shape[0], width = frame.shape[1]
    cdef Py_ssize_t x, y, k, x0, y0, bw, bh, nx, ny, side, xa, xb
    cdef double phi, trust = 0.0
    cdef Template a
    cdef bint flat
    cdef Search found
    cdef Py_ssize_t[4] ox
    cdef Py_ssize_t[4] oy
    ox[0] = -1; oy[0] = 0; ox[1] = 1; oy[1] = 0; ox[2] = 0; oy[2] = -1; ox[3] = 0; oy[3] = 1
    found.n_region = 0
    found.n_above = 0
    found.n_kept = 0
    found.phi_max = -INFINITY
    if not _search_box(fan, u, v, width, height, &x0, &y0, &bw, &bh):
        return found
    a = _zero_mean(template, tmpl)
    flat = _flat(a.ssq, a.mean, <double>(wu * wv))
    if not flat:
        trust = _integrals(frame, a.mean, x0, y0, bw, bh, <double>(wu * wv), isum, isq, vals)
    if fan.vertex_ok and not (fan.x_lo <= fan.vx <= fan.x_hi and fan.y_lo <= fan.vy <= fan.y_hi
                              and _in_fan(fan, fan.vx - fan.px, fan.vy - fan.py)):
        found.n_region += 1
        phi = 0.0 if flat else _ncc_one(tmpl, &a, vals, isum, isq, trust, x0, y0, fan.vx,
                                        fan.vy)
        _keep(phi, fan.vx, fan.vy, threshold, top_xy, top_phi, &found)
    for y in range(fan.y_lo, fan.y_hi + 1):
        # The row's run from its first to its last pixel in the fan (all of
        # it in the fan but where beta > 180): cross sums for all at once.
        xa = fan.x_lo
        while xa <= fan.x_hi and not _in_fan(fan, xa - fan.px, y - fan.py):
            xa += 1
        runs[y - y0, 0] = xa
        runs[y - y0, 1] = xa - 1
        if xa > fan.x_hi:
            continue
        xb = fan.x_hi
        while not _in_fan(fan, xb - fan.px, y - fan.py):
            xb -= 1
        runs[y - y0, 1] = xb
        if not flat:
            cross_rows(&tmpl[0, 0], wu, wv, &vals[y - v - y0, xa - u - x0], vals.shape[1],
                          xb - xa + 1, &cross[0])
            _ncc_row(&cross[0], &a, vals, isum, isq, trust, xa - u - x0, y - v - y0, wu, wv,
                     xb - xa + 1, norm, &cross[0])
        for x in range(xa, xb + 1):
            if x != xa and x != xb and not _in_fan(fan, x - fan.px, y - fan.py):
                scanned[y - y0, x - x0] = NAN
                continue
            found.n_region += 1
            phi = 0.0 if flat else cross[x - xa]
            scanned[y - y0, x - x0] = phi
            _keep(phi, x, y, threshold, top_xy, top_phi, &found)
    for k in range(found.n_kept):
        for side in range(4):
            nx = top_xy[k, 0] + ox[side]
            ny = top_xy[k, 1] + oy[side]
            if not _window_fits(nx, ny, u, v, width, height):
                top_neighbours[k, side] = NAN
            elif flat:
                top_neighbours[k, side] = 0.0
            elif (fan.y_lo <= ny <= fan.y_hi and runs[ny - y0, 0] <= nx <= runs[ny - y0, 1]
                  and not isnan(scanned[ny - y0, nx - x0])):
                # A fan pixel: its Phi is known (the same bits as computing it).
                top_neighbours[k, side] = scanned[ny - y0, nx - x0]
            else:
                top_neighbours[k, side] = _ncc_one(tmpl, &a, vals, isum, isq, trust, x0, y0,
                                                   nx, ny)
    return found


# ------------------------------------------------------------------- anchor


cdef double _anchor_best(const double[:, ::1] anchor, const pixel_t[:, ::1] frame, double px,
                         double py, Py_ssize_t radius, bint refine, double* found, double* fine,
                         double[:, ::1] tmpl, double[:, ::1] isum, double[:, ::1] isq,
                         double[:, ::1] vals, double[:, ::1] g,
                         double[:, ::1] norm) noexcept nogil:
    """Drift correction for one point: the anchor's best match on the
    (2r+1)^2 pixels around the point's nearest pixel (buffers: isum/isq
    (2r+2v+2, 2r+2u+2), g (2r+1, 2r+1), norm (3, 2r+1)).

    Returns its NCC, -inf where that grid does not fit the frame or the
    anchor is flat; ``found`` (pixel) and ``fine`` (refined by a parabola per
    axis when ``refine`` and the peak is not on the grid's edge) then hold
    (x, y). Whether the point moves there is the caller's test
    (:func:`_anchor_taken`).
    """
    cdef Py_ssize_t side = 2 * radius + 1
    cdef Py_ssize_t u = anchor.shape[1] // 2, v = anchor.shape[0] // 2
    cdef Py_ssize_t i, j, bi = 0, bj = 0
    cdef Py_ssize_t cx = <Py_ssize_t>nearbyint(px), cy = <Py_ssize_t>nearbyint(py)
    cdef double trust, best = -INFINITY, fx = 0.0, fy = 0.0
    cdef Template a
    if not (u + radius <= cx <= frame.shape[1] - 1 - u - radius
            and v + radius <= cy <= frame.shape[0] - 1 - v - radius):
        return -INFINITY
    a = _zero_mean(anchor, tmpl)
    if _flat(a.ssq, a.mean, <double>((2 * u + 1) * (2 * v + 1))):
        return -INFINITY
    trust = _integrals(frame, a.mean, cx - radius - u, cy - radius - v, side + 2 * u,
                       side + 2 * v, <double>((2 * u + 1) * (2 * v + 1)), isum, isq, vals)
    for j in range(side):
        # A grid row's cross sums at once, then each one's NCC in place.
        cross_rows(&tmpl[0, 0], 2 * u + 1, 2 * v + 1, &vals[j, 0], vals.shape[1], side,
                      &g[j, 0])
        _ncc_row(&g[j, 0], &a, vals, isum, isq, trust, 0, j, 2 * u + 1, 2 * v + 1, side, norm,
                 &g[j, 0])
        for i in range(side):
            if g[j, i] > best:
                best = g[j, i]
                bi = i
                bj = j
    found[0] = cx - radius + bi
    found[1] = cy - radius + bj
    if refine and 0 < bi < side - 1 and 0 < bj < side - 1:
        fx = _parabola(g[bj, bi - 1], best, g[bj, bi + 1])
        fy = _parabola(g[bj - 1, bi], best, g[bj + 1, bi])
    fine[0] = found[0] + fx
    fine[1] = found[1] + fy
    return best


# ------------------------------------------------------------ laying fans
cdef Fan _predicted_fan(const double[:, ::1] history, const StepSettings* s, Py_ssize_t u,
                        Py_ssize_t v, Py_ssize_t width, Py_ssize_t height,
                        double* previous) noexcept nogil:
    """Prediction and fan of one point from its last 1-3 positions (oldest
    first): P', P'', M, the speed, beta and R (the fan). ``previous`` gets
    P_{k-1} (P_k itself when there is one position)."""
    cdef Py_ssize_t depth = history.shape[0]
    cdef double pkx = history[depth - 1, 0], pky = history[depth - 1, 1]
    cdef double p1x = history[depth - 2, 0] if depth >= 2 else pkx
    cdef double p1y = history[depth - 2, 1] if depth >= 2 else pky
    # Fewer than three positions: the missing terms are zero.
    cdef double p2x = history[depth - 3, 0] if depth >= 3 else 2.0 * p1x - pkx
    cdef double p2y = history[depth - 3, 1] if depth >= 3 else 2.0 * p1y - pky
    cdef double vx = 2.0 * pkx - p1x, vy = 2.0 * pky - p1y                       # P'
    cdef double qx = 3.0 * pkx - 3.0 * p1x + p2x, qy = 3.0 * pky - 3.0 * p1y + p2y  # P''
    cdef double mx = 0.5 * (vx + qx), my = 0.5 * (vy + qy)                       # M
    cdef double speed = 0.0, radius = s.v_max, beta
    if depth >= 2:
        speed = hypot(pkx - p1x, pky - p1y)
        radius = min(s.v_max, hypot(mx - pkx, my - pky) + max(s.r_min, hypot(vx - qx, vy - qy)))
    # else one position: the speed is unknown, not zero, so search as far as
    # any point may move.
    if speed > 0.0:
        beta = min(max(s.beta_min * s.v_max / speed, s.beta_min), s.beta_max)
    else:
        beta = s.beta_max
    previous[0] = p1x
    previous[1] = p1y
    return _fan_layout(pkx, pky, mx, my, beta, radius, u, v, width, height)


cdef void _prefetch_box(const pixel_t[:, ::1] frame, Py_ssize_t x0, Py_ssize_t y0,
                        Py_ssize_t bw, Py_ssize_t bh) noexcept nogil:
    """Ask for the cache lines of a box of the frame ahead of reading it: a
    frame just handed over is mostly not in cache, and the box's rows lie a
    frame's width apart, so each would otherwise be a miss of its own, one
    after the other. Asked for every point of a step at once, the misses
    overlap."""
    cdef Py_ssize_t j, i, last = (bw - 1) * sizeof(pixel_t)
    cdef const char* row
    for j in range(bh):
        row = <const char*>&frame[y0 + j, x0]
        for i in range(0, last, 64):
            __builtin_prefetch(row + i)
        __builtin_prefetch(row + last)
