# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The frame step of fantrack's kernel (private).

One entry point, :func:`step_points` (a whole frame's step for many points,
with its settings in a :class:`StepConfig`): it checks what it indexes before
it releases the GIL and raises ``ValueError`` otherwise; everything below it
is ``cdef`` and trusts it. Per point: the fan laid from the point's history,
NCC over every pixel of it (``fantrack._ncc``), the N-set, the evaluation F,
the anchor's pull and the likeness to the references.
"""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc
from cython.parallel cimport prange, threadid

import numpy as np

from fantrack._config cimport (MAX_COORDINATE, SUBPIXEL_OFF, SUBPIXEL_REPORT, SUBPIXEL_TRACK,
                               ZERO_MOTION, _ROW_WIDTH, _TX, _TY, _RX, _RY, _PHI, _SCORE, Fan,
                               Search, StepConfig, StepSettings, _Scratch)
from fantrack._ncc cimport _best_window_ncc, _cut_one, _window_fits, pixel_t
from fantrack._checks cimport (_check_earlier, _check_history, _check_length, _check_references,
                               _check_stack, _check_window_shape, _unfit_history)
from fantrack._search cimport (_anchor_best, _anchor_taken, _parabola, _predicted_fan,
                               _prefetch_box, _search_box, _search_fan)


cdef inline double _score(double p1x, double p1y, double pkx, double pky, double qx, double qy,
                          double phi, const StepSettings* s) noexcept nogil:
    """F of candidate q (all four cases; fantrack.method.evaluation.evaluate)."""
    cdef double sx = pkx - p1x, sy = pky - p1y, tx = qx - pkx, ty = qy - pky
    cdef double d1 = hypot(sx, sy), d2 = hypot(tx, ty)
    if d1 > ZERO_MOTION:
        if d2 > ZERO_MOTION:
            return (s.w1 * ((tx * sx + ty * sy) / (d1 * d2))
                    + s.w2 * (2.0 * sqrt(d1 * d2) / (d1 + d2)) + s.w3 * phi)
        return s.w2 * (1.0 - d1 / s.v0) + (s.w3 + s.w1) * phi
    if d2 > ZERO_MOTION:
        return (s.w1 + s.w2) * (1.0 - d2 / s.v0) + s.w3 * phi
    return (s.w3 + (s.w1 + s.w2)) * phi


# ------------------------------------------------------------- frame step


def step_points(StepConfig config, const double[:, :, ::1] templates,
                const double[:, :, ::1] anchors, const double[:, ::1] anchor_offsets,
                const double[:, :, :, ::1] references, const pixel_t[:, ::1] frame,
                const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                const unsigned char[::1] searched, double[:, :, ::1] rows, Py_ssize_t[::1] n_keep,
                Py_ssize_t[::1] best, double[:, :, ::1] fresh, Py_ssize_t[::1] n_region,
                double[::1] phi_max, double[::1] reference_phi, double[:, ::1] tracked,
                double[:, ::1] reported, double[::1] phi, double[::1] score,
                double[::1] confidence, unsigned char[::1] near_edge, int threads=1,
                const double[:, :, :, ::1] earlier_anchors=None,
                const double[:, :, ::1] earlier_offsets=None,
                const Py_ssize_t[::1] earlier_counts=None):
    """One frame's step for A points in one call, as ``fantrack.matching._numpy_kernel``
    spells it out: prediction, fan, search, adaptive N, sub-pixel refinement,
    evaluation F, choice, anchor pull, the next window; and the chosen
    candidate's fields as a frame's record holds them, with its confidence.

    Parameters
    ----------
    config : StepConfig
    templates, anchors : (A, 2v+1, 2u+1) float64
        Each point's window from the previous frame, and the window cut where
        a person last placed it.
    anchor_offsets : (A, 2)
        The placed point less its anchor's centre (x, y).
    references : (A, K, 2v+1, 2u+1) float64, K >= 1
        Each point's reference windows (the placed window, rotated copies).
    frame : (H, W)
        The frame searched, at least one window in size.
    history : (A, m, 2), m = 1..3
        Each point's last tracking positions (x, y), oldest first.
    depth : (A,) intp
        How many of them (the last) are the point's motion history: 1..m,
        and those finite, for each point searched.
    searched : (A,) uint8
        Which points are searched (non-zero); the others get nothing (n_keep
        0, n_region 0, phi_max -inf) and their history is not read.
    rows : (A, n_max, 6), written
        The kept candidates (N-set rows: tracking x, y; reported x, y; Phi; F).
    n_keep, best : (A,), written
        How many rows each point kept; the chosen row (-1 when none).
    fresh : (A, 2v+1, 2u+1), written
        The window at the chosen point's tracking position (where n_keep > 0).
    n_region, phi_max : (A,), written
        Pixels in each fan; highest Phi in it (-inf when empty).
    reference_phi : (A,), written
        The highest NCC of a reference window (or of an earlier anchor)
        against ``fresh`` (NaN where n_keep is 0): how much the point still
        looks as where it was placed.
    tracked, reported : (A, 2), written
        The chosen row's tracking and reported (x, y) (NaN where n_keep is 0).
    phi, score : (A,), written
        The chosen row's Phi and F (NaN where n_keep is 0).
    confidence : (A,), written
        The confidence model's probability that the chosen point lies within
        4 px of the truth, from ``reference_phi`` and ``phi`` (NaN where
        n_keep is 0; ``fantrack.method.confidence.point_confidence``).
    near_edge : (A,) uint8, written
        1 where the chosen tracking position lies within 1 px of the border of
        where windows fit (where a point leaving the frame is pinned), else 0.
    threads : int, >= 1
        The points are split into this many chunks of consecutive points
        (at most A), searched at once in OpenMP threads, each with scratch
        space of its own. A point's search reads only its own inputs and
        writes only its own outputs: the results do not depend on it.
    earlier_anchors : (A, E, 2v+1, 2u+1) float64, optional
        Windows where a person placed each point before its anchor, in
        ``earlier_counts`` (A,) intp (each 0..E) of the E slots, the placed
        points less their centres in ``earlier_offsets`` (A, E, 2): the pull
        takes the best match of the anchor and these. All three or none.

    Raises
    ------
    ValueError
        When a shape disagrees with these, a history position is not finite
        or ``threads`` is below 1.
    """
    cdef StepSettings* s = &config.s
    cdef Py_ssize_t n_points = templates.shape[0], wv = templates.shape[1]
    cdef Py_ssize_t wu = templates.shape[2], m = history.shape[1]
    _check_window_shape("templates", wv, wu)
    _check_stack("anchors", anchors, n_points, wv, wu)
    _check_stack("fresh", fresh, n_points, wv, wu)
    _check_length("anchor_offsets", anchor_offsets.shape[0], n_points)
    _check_length("anchor_offsets' second axis", anchor_offsets.shape[1], 2)
    _check_length("history", history.shape[0], n_points)
    _check_length("history's last axis", history.shape[2], 2)
    if not 1 <= m <= 3:
        raise ValueError(f"history must hold 1 to 3 positions per point, got {m}")
    _check_length("depth", depth.shape[0], n_points)
    _check_length("searched", searched.shape[0], n_points)
    _check_length("rows", rows.shape[0], n_points)
    _check_length("rows' second axis (n_max)", rows.shape[1], s.n_max)
    _check_length("rows' last axis", rows.shape[2], _ROW_WIDTH)
    _check_length("n_keep", n_keep.shape[0], n_points)
    _check_length("best", best.shape[0], n_points)
    _check_length("n_region", n_region.shape[0], n_points)
    _check_length("phi_max", phi_max.shape[0], n_points)
    _check_length("reference_phi", reference_phi.shape[0], n_points)
    _check_length("tracked", tracked.shape[0], n_points)
    _check_length("tracked's second axis", tracked.shape[1], 2)
    _check_length("reported", reported.shape[0], n_points)
    _check_length("reported's second axis", reported.shape[1], 2)
    _check_length("phi", phi.shape[0], n_points)
    _check_length("score", score.shape[0], n_points)
    _check_length("confidence", confidence.shape[0], n_points)
    _check_length("near_edge", near_edge.shape[0], n_points)
    _check_references(references, n_points, wv, wu)
    if frame.shape[0] < wv or frame.shape[1] < wu:
        raise ValueError(f"the {frame.shape[1]}x{frame.shape[0]} frame is smaller than the "
                         f"{wu}x{wv} window")
    if threads < 1:
        raise ValueError(f"threads must be 1 or more, got {threads}")
    cdef bint has_earlier = earlier_anchors is not None
    if has_earlier != (earlier_offsets is not None) or has_earlier != (earlier_counts is not None):
        raise ValueError("earlier_anchors, earlier_offsets and earlier_counts go together: "
                         "give all three or none")
    if has_earlier:
        _check_earlier(earlier_anchors, earlier_offsets, earlier_counts, n_points, wv, wu)
    _check_history(history, depth, searched)
    _step_core(config, templates, anchors, anchor_offsets, references, frame, history, depth,
               searched, rows, n_keep, best, fresh, n_region, phi_max, reference_phi, tracked,
               reported, phi, score, confidence, near_edge, threads, earlier_anchors,
               earlier_offsets, earlier_counts)


cdef void _lay_fans(const StepSettings* s, const double[:, :, ::1] history,
                    const Py_ssize_t[::1] depth, const unsigned char[::1] searched,
                    Py_ssize_t u, Py_ssize_t v, const pixel_t[:, ::1] frame, Fan* fans,
                    double* previous, Py_ssize_t* bw_max, Py_ssize_t* bh_max) noexcept nogil:
    """Every searched point's fan (from its last ``depth`` positions of
    ``history``) into ``fans`` and its P_{k-1} into ``previous``; the largest
    search box grows ``bw_max`` and ``bh_max``; each box's cache lines are
    asked for."""
    cdef Py_ssize_t a, x0, y0, bw, bh, m = history.shape[1]
    for a in range(history.shape[0]):
        if not searched[a]:
            continue
        fans[a] = _predicted_fan(history[a, m - depth[a]:], s, u, v, frame.shape[1],
                                 frame.shape[0], &previous[2 * a])
        if _search_box(&fans[a], u, v, frame.shape[1], frame.shape[0], &x0, &y0, &bw, &bh):
            bw_max[0] = max(bw_max[0], bw)
            bh_max[0] = max(bh_max[0], bh)
            _prefetch_box(frame, x0, y0, bw, bh)


cdef int _step_core(StepConfig config, const double[:, :, ::1] templates,
                    const double[:, :, ::1] anchors, const double[:, ::1] anchor_offsets,
                    const double[:, :, :, ::1] references, const pixel_t[:, ::1] frame,
                    const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                    const unsigned char[::1] searched, double[:, :, ::1] rows,
                    Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best, double[:, :, ::1] fresh,
                    Py_ssize_t[::1] n_region, double[::1] phi_max, double[::1] reference_phi,
                    double[:, ::1] tracked, double[:, ::1] reported, double[::1] phi,
                    double[::1] score, double[::1] confidence, unsigned char[::1] near_edge,
                    int threads, const double[:, :, :, ::1] earlier_anchors,
                    const double[:, :, ::1] earlier_offsets,
                    const Py_ssize_t[::1] earlier_counts) except -1:
    """:func:`step_points`' work on arrays it (or :class:`LeanStep`) has
    checked: the fans, then every point's search with the GIL released."""
    cdef StepSettings* s = &config.s
    cdef Py_ssize_t n_points = templates.shape[0], wv = templates.shape[1]
    cdef Py_ssize_t wu = templates.shape[2], m = history.shape[1]
    cdef Py_ssize_t u = wu // 2, v = wv // 2, a
    cdef Py_ssize_t side = 2 * s.anchor_radius + 1
    cdef bint has_earlier = earlier_anchors is not None
    if n_points == 0:
        return 0
    cdef Fan* fans = NULL
    cdef double* previous = NULL
    _fan_space(n_points, &fans, &previous)
    cdef Py_ssize_t bw_max = side + 2 * u, bh_max = side + 2 * v
    cdef double[:, :, ::1] tmpl, isum, isq, vals, grid, neigh
    cdef double[:, ::1] cross
    cdef double[:, :, ::1] scanned, norm
    cdef Py_ssize_t[:, :, ::1] runs
    cdef Py_ssize_t[:, :, ::1] top_xy
    cdef double[:, ::1] top_phi
    cdef Py_ssize_t n_chunks = max(1, min(<Py_ssize_t>threads, n_points)), chunk
    cdef _Scratch scratch = None
    try:
        # The fans are quick: laid out holding the GIL, so that a step lets
        # other threads run once (for its search), not twice.
        _lay_fans(s, history, depth, searched, u, v, frame, fans, previous, &bw_max, &bh_max)
        # Scratch space per chunk of points (chunks run at once).
        scratch = config._take_scratch(n_chunks, wv, wu, side, bh_max + 1, bw_max + 1)
        # (Views of views: no buffer taken again.)
        tmpl, isum, isq, vals, grid = (scratch.tmpl, scratch.isum, scratch.isq, scratch.vals,
                                       scratch.grid)
        top_xy, top_phi, neigh, cross = scratch.top_xy, scratch.top_phi, scratch.neigh, scratch.cross
        scanned, runs, norm = scratch.scanned, scratch.runs, scratch.norm
        with nogil:
            if n_chunks == 1:
                _step_all(s, templates, anchors, anchor_offsets, references, frame, history,
                          searched, fans, previous, 0, n_points, rows, n_keep, best, fresh,
                          n_region, phi_max, reference_phi, tmpl[0], isum[0], isq[0], vals[0],
                          grid[0], top_xy[0], top_phi[0], neigh[0], cross[0], scanned[0],
                          runs[0], norm[0], earlier_anchors, earlier_offsets, earlier_counts,
                          has_earlier)
            else:
                for chunk in prange(n_chunks, num_threads=n_chunks, schedule="static",
                                    chunksize=1):
                    _step_all(s, templates, anchors, anchor_offsets, references, frame,
                              history, searched, fans, previous, n_points * chunk // n_chunks,
                              n_points * (chunk + 1) // n_chunks, rows, n_keep, best, fresh,
                              n_region, phi_max, reference_phi, tmpl[chunk], isum[chunk],
                              isq[chunk], vals[chunk], grid[chunk], top_xy[chunk],
                              top_phi[chunk], neigh[chunk], cross[chunk], scanned[chunk],
                              runs[chunk], norm[chunk], earlier_anchors, earlier_offsets,
                              earlier_counts, has_earlier)
            _chosen_fields(s, rows, best, reference_phi, u, v, frame.shape[1], frame.shape[0],
                           tracked, reported, phi, score, confidence, near_edge)
    finally:
        if scratch is not None:
            config._give_back(scratch)
        free(fans)
        free(previous)
    return 0


cdef void _step_all(const StepSettings* s, const double[:, :, ::1] templates,
                    const double[:, :, ::1] anchors, const double[:, ::1] anchor_offsets,
                    const double[:, :, :, ::1] references, const pixel_t[:, ::1] frame,
                    const double[:, :, ::1] history, const unsigned char[::1] searched,
                    const Fan* fans, const double* previous, Py_ssize_t lo, Py_ssize_t hi,
                    double[:, :, ::1] rows, Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best,
                    double[:, :, ::1] fresh, Py_ssize_t[::1] n_region, double[::1] phi_max,
                    double[::1] reference_phi, double[:, ::1] tmpl,
                    double[:, ::1] isum, double[:, ::1] isq, double[:, ::1] vals,
                    double[:, ::1] grid, Py_ssize_t[:, ::1] top_xy, double[::1] top_phi,
                    double[:, ::1] neigh, double[::1] cross, double[:, ::1] scanned,
                    Py_ssize_t[:, ::1] runs, double[:, ::1] norm,
                    const double[:, :, :, ::1] earlier, const double[:, :, ::1] earlier_offsets,
                    const Py_ssize_t[::1] n_earlier, bint has_earlier) noexcept nogil:
    """step_points' work for points lo..hi-1 on arrays it has checked (buffers as
    :func:`_search_fan`'s and :func:`_anchor_best`'s; grid (2r+1, 2r+1), top_xy
    (n_max, 2), neigh (n_max, 4), cross, scanned, runs, norm as _search_fan's;
    ``earlier`` etc. as step_points' ``earlier_anchors`` etc., read only when
    ``has_earlier``); it writes only those points' outputs."""
    cdef Py_ssize_t a, k, chosen, depth = history.shape[1]
    cdef Py_ssize_t u = templates.shape[2] // 2, v = templates.shape[1] // 2
    cdef Py_ssize_t width = frame.shape[1], height = frame.shape[0]
    cdef double q4, n_adaptive, top_f, ox, oy, qx, qy, pkx, pky
    cdef double px, py, pull, other, offset_x, offset_y
    cdef Py_ssize_t e
    cdef double[2] spot
    cdef double[2] fine
    cdef double[2] spot_e
    cdef double[2] fine_e
    cdef Search found
    for a in range(lo, hi):
        if not searched[a]:
            n_region[a] = 0
            phi_max[a] = -INFINITY
            n_keep[a] = 0
            best[a] = -1
            reference_phi[a] = NAN
            continue
        found = _search_fan(templates[a], frame, &fans[a], s.threshold, top_xy, top_phi,
                            neigh, tmpl, isum, isq, vals, cross, scanned, runs, norm)
        n_region[a] = found.n_region
        phi_max[a] = found.phi_max
        # N = 1 + floor(theta / Phi_max^4), at most n_max.
        q4 = pow(found.phi_max if found.phi_max > 0.0 else 0.0, 4.0)
        n_adaptive = min(<double>s.n_max, 1.0 + floor(s.theta / q4)) if q4 > 0.0 \
            else <double>s.n_max
        n_keep[a] = min(<Py_ssize_t>n_adaptive, found.n_above) if found.n_above > 0 else 0
        best[a] = -1
        reference_phi[a] = NAN
        top_f = -INFINITY
        pkx = history[a, depth - 1, 0]
        pky = history[a, depth - 1, 1]
        for k in range(n_keep[a]):
            ox = 0.0
            oy = 0.0
            if s.subpixel != SUBPIXEL_OFF:
                ox = _parabola(neigh[k, 0], top_phi[k], neigh[k, 1])
                oy = _parabola(neigh[k, 2], top_phi[k], neigh[k, 3])
            qx = top_xy[k, 0] + ox if s.subpixel == SUBPIXEL_TRACK else <double>top_xy[k, 0]
            qy = top_xy[k, 1] + oy if s.subpixel == SUBPIXEL_TRACK else <double>top_xy[k, 1]
            rows[a, k, _TX] = qx
            rows[a, k, _TY] = qy
            rows[a, k, _RX] = top_xy[k, 0] + ox
            rows[a, k, _RY] = top_xy[k, 1] + oy
            rows[a, k, _PHI] = top_phi[k]
            rows[a, k, _SCORE] = _score(previous[2 * a], previous[2 * a + 1], pkx, pky,
                                        qx, qy, top_phi[k], s)
            if rows[a, k, _SCORE] > top_f:       # first of equal scores wins
                top_f = rows[a, k, _SCORE]
                best[a] = k
        chosen = best[a]
        if chosen < 0:
            continue
        if s.anchor_threshold < 1.0:
            px = rows[a, chosen, _TX]
            py = rows[a, chosen, _TY]
            pull = _anchor_best(anchors[a], frame, px, py, s.anchor_radius,
                                s.subpixel != SUBPIXEL_OFF, spot, fine, tmpl, isum, isq, vals,
                                grid, norm)
            offset_x = anchor_offsets[a, 0]
            offset_y = anchor_offsets[a, 1]
            if has_earlier:
                # Windows where a person placed the point before, each with its
                # own offset: the best match of all of them pulls (on a tie the
                # anchor, the latest placement, then the oldest).
                for e in range(n_earlier[a]):
                    other = _anchor_best(earlier[a, e], frame, px, py, s.anchor_radius,
                                         s.subpixel != SUBPIXEL_OFF, spot_e, fine_e, tmpl,
                                         isum, isq, vals, grid, norm)
                    if other > pull:
                        pull = other
                        spot[0] = spot_e[0]
                        spot[1] = spot_e[1]
                        fine[0] = fine_e[0]
                        fine[1] = fine_e[1]
                        offset_x = earlier_offsets[a, e, 0]
                        offset_y = earlier_offsets[a, e, 1]
            if _anchor_taken(pull, fine, px, py, s.anchor_radius, s.anchor_threshold):
                rows[a, chosen, _TX] = fine[0] if s.subpixel == SUBPIXEL_TRACK else spot[0]
                rows[a, chosen, _TY] = fine[1] if s.subpixel == SUBPIXEL_TRACK else spot[1]
                # The anchor locates its centre pixel; the placed point lay
                # its offset off it.
                rows[a, chosen, _RX] = fine[0] + (offset_x if s.subpixel == SUBPIXEL_REPORT
                                                  else 0.0)
                rows[a, chosen, _RY] = fine[1] + (offset_y if s.subpixel == SUBPIXEL_REPORT
                                                  else 0.0)
        qx = rows[a, chosen, _TX]
        qy = rows[a, chosen, _TY]
        if s.subpixel != SUBPIXEL_TRACK:
            qx = nearbyint(qx)
            qy = nearbyint(qy)
        # Candidates and anchor matches lie where windows fit, and refine
        # only away from the border; the clip makes that a guarantee.
        qx = min(max(qx, <double>u), <double>(width - 1 - u))
        qy = min(max(qy, <double>v), <double>(height - 1 - v))
        _cut_one(frame, qx, qy, fresh[a])
        reference_phi[a] = _best_window_ncc(references[a], fresh[a])
        if has_earlier and n_earlier[a] > 0:
            # (Where a person placed it before counts as where it was placed.)
            other = _best_window_ncc(earlier[a, :n_earlier[a]], fresh[a])
            if other > reference_phi[a]:
                reference_phi[a] = other


cdef void _chosen_fields(const StepSettings* s, const double[:, :, ::1] rows,
                         const Py_ssize_t[::1] best, const double[::1] reference_phi,
                         Py_ssize_t u, Py_ssize_t v, Py_ssize_t width, Py_ssize_t height,
                         double[:, ::1] tracked, double[:, ::1] reported, double[::1] phi,
                         double[::1] score, double[::1] confidence,
                         unsigned char[::1] near_edge) noexcept nogil:
    """step_points' per-point outputs from each chosen row (see its docstring)."""
    cdef Py_ssize_t a, k
    cdef double x, y, z
    for a in range(best.shape[0]):
        k = best[a]
        if k < 0:
            tracked[a, 0] = NAN; tracked[a, 1] = NAN
            reported[a, 0] = NAN; reported[a, 1] = NAN
            phi[a] = NAN; score[a] = NAN; confidence[a] = NAN
            near_edge[a] = 0
            continue
        x = rows[a, k, _TX]
        y = rows[a, k, _TY]
        tracked[a, 0] = x; tracked[a, 1] = y
        reported[a, 0] = rows[a, k, _RX]; reported[a, 1] = rows[a, k, _RY]
        phi[a] = rows[a, k, _PHI]
        score[a] = rows[a, k, _SCORE]
        z = s.c0 + s.c_ref * reference_phi[a] + s.c_phi * phi[a]
        confidence[a] = 1.0 / (1.0 + exp(-z))
        near_edge[a] = (x <= u + 1 or x >= width - 2 - u or y <= v + 1 or y >= height - 2 - v)


cdef int _fan_space(Py_ssize_t n, Fan** fans, double** previous) except -1:
    """Room for ``n`` points' fans and previous positions (x, y), both or
    neither (MemoryError); the caller frees both."""
    fans[0] = <Fan*>malloc(n * sizeof(Fan))
    previous[0] = <double*>malloc(2 * n * sizeof(double))
    if fans[0] == NULL or previous[0] == NULL:
        free(fans[0])
        free(previous[0])
        fans[0], previous[0] = NULL, NULL
        raise MemoryError()
    return 0
