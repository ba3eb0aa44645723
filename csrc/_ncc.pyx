# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled NCC kernel of fantrack (private).

Six entry points, each checking what it indexes before it releases the GIL
and raising ``ValueError`` otherwise: :func:`ncc_patch` (NCC of a template at
given pixels), :func:`ncc_map` (the best NCC of some references at every
window of a box), :func:`cut_patch` (a bilinear window cut), :func:`step_points`
(a whole frame's step for many points, with its settings in a
:class:`StepConfig`), :meth:`LeanStep.run` (a tracker's frame step, and its
common frame settled) and :meth:`LeanStep.run_frames` (a run of common frames
settled in one call). Everything below them is ``cdef`` and trusts them.
The plain NumPy reading of the same steps is ``fantrack.matching._numpy_kernel``.
"""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc
from cython.parallel cimport prange, threadid

import numpy as np

cdef extern from "simd/cross.h" nogil:
    # The template-window cross sums and the NCC's last step over a row of
    # windows, one C file per instruction set, chosen at import for this CPU
    # (csrc/simd).
    double ft_cross_one(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                        Py_ssize_t stride)
    void ft_cross_rows(const double* tmpl, Py_ssize_t wu, Py_ssize_t wv, const double* vals,
                       Py_ssize_t stride, Py_ssize_t count, double* out)
    struct ft_norm:
        double n, shift, residue, ssq
    void ft_normalise_rows(const double* cross, const double* sum_top, const double* sum_bottom,
                           const double* sq_top, const double* sq_bottom, Py_ssize_t wu,
                           Py_ssize_t count, const ft_norm* k, double* t, double* var,
                           double* mean)
    void ft_full_range_rows(const unsigned char* src, unsigned char* dst, Py_ssize_t n)
    void ft_cross_init()
    const char* ft_cross_isa()
    int ft_cross_select(const char* name)
    const char* ft_cross_available(int k)

ft_cross_init()


cdef extern from *:
    # GCC's and Clang's: a hint to load a cache line, never a fault.
    void __builtin_prefetch(const void* address) nogil

cdef extern from "Python.h":
    const Py_ssize_t PY_SSIZE_T_MAX
    const Py_ssize_t PY_SSIZE_T_MIN

ctypedef fused pixel_t:
    unsigned char
    unsigned short
    float
    double

# A window whose values spread less than this fraction of their mean level
# (centred standard deviation against |mean|) is flat: Phi is then 0, never
# NaN or a value blown up by rounding. Relative to the level only as far as
# float64 itself is: a texture of 0.5 grey levels at 60,000 is far from flat.
cdef double FLAT_DEVIATION = 1e-12
# Window variances from the integral images are used only where their
# rounding error (bounded per box) is below 1 / TRUST of them; others are
# summed again around the window's own mean.
cdef double TRUST = 1e8
# Positions further out than this are refused: fan boxes are cast to integers.
cdef double MAX_COORDINATE = 1e9
# Displacements shorter than this count as "no motion" (fantrack.method.evaluation).
cdef double ZERO_MOTION = 1e-9

# Columns of step_points' N-set rows (as fantrack.record's): tracking x, y;
# reported x, y; Phi; F.
cdef enum:
    _TX, _TY, _RX, _RY, _PHI, _SCORE, _ROW_WIDTH

# Sub-pixel modes, as StepConfig takes them by name.
cdef enum:
    SUBPIXEL_OFF, SUBPIXEL_REPORT, SUBPIXEL_TRACK
_SUBPIXEL_MODES = {"off": SUBPIXEL_OFF, "report": SUBPIXEL_REPORT, "track": SUBPIXEL_TRACK}


cdef struct StepSettings:
    # Everything step_points needs besides the arrays (fantrack.Params' names).
    double threshold, theta, v_max, beta_min, beta_max, r_min, w1, w2, w3, v0
    double anchor_threshold
    Py_ssize_t n_max, anchor_radius
    int subpixel
    # The confidence model (fantrack.method.confidence.COEFFICIENTS): intercept,
    # weight of reference_phi, weight of Phi.
    double c0, c_ref, c_phi


cdef struct Fan:
    # One point's fan, laid out: vertex (px, py), unit axis (ax, ay) unless a
    # full disc, cos(beta/2), radius; the scan box clipped to where windows
    # fit; the vertex pixel and whether its window fits.
    double px, py, ax, ay, cos_half, radius
    Py_ssize_t x_lo, x_hi, y_lo, y_hi, vx, vy
    bint full, vertex_ok


cdef struct Search:
    # What a fan search found besides its top list.
    Py_ssize_t n_region, n_above, n_kept
    double phi_max


cdef class StepConfig:
    """The settings of :func:`step_points`, checked once.

    Keyword arguments are the :class:`fantrack.Params` fields of the same
    names (``v0`` resolved: ``Params.speed_scale``); ``subpixel`` is 'off',
    'report' or 'track'; ``confidence`` is the logistic model's three
    coefficients (``fantrack.method.confidence.COEFFICIENTS``: intercept, weight of
    the reference likeness, weight of Phi).
    """

    cdef StepSettings s
    # step_points' scratch space, kept between calls (a tracker's matcher
    # steps with one config frame after frame): its shape, and whether a call
    # is using it now (another call at the same time gets space of its own).
    cdef _Scratch _scratch
    cdef Py_ssize_t _chunks, _wv, _wu, _side, _rows, _cols
    cdef bint _busy

    def __init__(self, *, double threshold, double theta, double v_max, double beta_min,
                 double beta_max, double r_min, double w1, double w2, double w3, double v0,
                 double anchor_threshold, Py_ssize_t n_max, Py_ssize_t anchor_radius,
                 str subpixel, tuple confidence):
        if len(confidence) != 3:
            raise ValueError(f"StepConfig: confidence={confidence!r} must be 3 coefficients")
        c0, c_ref, c_phi = (float(c) for c in confidence)
        values = dict(threshold=threshold, theta=theta, v_max=v_max, beta_min=beta_min,
                      beta_max=beta_max, r_min=r_min, w1=w1, w2=w2, w3=w3, v0=v0,
                      anchor_threshold=anchor_threshold, c0=c0, c_ref=c_ref, c_phi=c_phi)
        for name, value in values.items():
            if not isfinite(value):
                raise ValueError(f"StepConfig: {name}={value!r} must be finite")
        for name in ("v_max", "v0", "beta_min"):
            if not values[name] > 0.0:
                raise ValueError(f"StepConfig: {name}={values[name]!r} must be > 0")
        if n_max < 1:
            raise ValueError(f"StepConfig: n_max={n_max} must be >= 1")
        if anchor_radius < 0 or anchor_radius > 1024:
            raise ValueError(f"StepConfig: anchor_radius={anchor_radius} must be in [0, 1024]")
        if subpixel not in _SUBPIXEL_MODES:
            raise ValueError(f"StepConfig: subpixel={subpixel!r} must be one of "
                             f"{', '.join(_SUBPIXEL_MODES)}")
        self.s = StepSettings(threshold=threshold, theta=theta, v_max=v_max,
                              beta_min=beta_min, beta_max=beta_max, r_min=r_min, w1=w1, w2=w2,
                              w3=w3, v0=v0, anchor_threshold=anchor_threshold, n_max=n_max,
                              anchor_radius=anchor_radius, subpixel=_SUBPIXEL_MODES[subpixel],
                              c0=c0, c_ref=c_ref, c_phi=c_phi)

    @property
    def n_max(self):
        """How many N-set rows a point can get: ``rows.shape[1]``."""
        return self.s.n_max

    cdef _Scratch _take_scratch(self, Py_ssize_t chunks, Py_ssize_t wv, Py_ssize_t wu,
                                Py_ssize_t side, Py_ssize_t rows, Py_ssize_t cols):
        """Scratch space for ``chunks`` chunks of a step: the kept space when
        it fits and no other call holds it (then held until
        :meth:`_give_back`), else new space, kept for the next calls when no
        other call holds the old. Boxes are (rows, cols) at least; the other
        buffers exactly their size."""
        same_layout = (self._scratch is not None and chunks == self._chunks
                       and wv == self._wv and wu == self._wu and side == self._side)
        if same_layout and rows <= self._rows and cols <= self._cols and not self._busy:
            self._busy = True
            return self._scratch
        if same_layout:
            rows = max(rows, self._rows)       # grow, never shrink: no churn
            cols = max(cols, self._cols)
        scratch = _Scratch(chunks, wv, wu, side, rows, cols, self.s.n_max)
        if not self._busy:
            self._scratch = scratch
            self._chunks, self._wv, self._wu, self._side = chunks, wv, wu, side
            self._rows, self._cols = rows, cols
            self._busy = True
        return scratch

    cdef void _give_back(self, _Scratch scratch):
        if scratch is self._scratch:
            self._busy = False


cdef class _Scratch:
    """A step's scratch space for ``chunks`` chunks of points, viewed once
    when made (a view taken per frame costs more than a small point's step):
    per chunk the zero-mean template (wv, wu), the integral images, values
    and scanned NCC of a box (rows, cols), the anchor's grid (side, side),
    the top list (n_max, 2) and (n_max,), the neighbours (n_max, 4), a row of
    cross sums (cols), the fan's runs (rows, 2) and the normalising rows
    (3, cols)."""

    cdef double[:, :, ::1] tmpl, isum, isq, vals, grid, neigh, scanned, norm
    cdef double[:, ::1] cross, top_phi
    cdef Py_ssize_t[:, :, ::1] top_xy, runs

    def __cinit__(self, Py_ssize_t chunks, Py_ssize_t wv, Py_ssize_t wu, Py_ssize_t side,
                  Py_ssize_t rows, Py_ssize_t cols, Py_ssize_t n):
        self.tmpl = np.empty((chunks, wv, wu))
        self.isum = np.empty((chunks, rows, cols))
        self.isq = np.empty((chunks, rows, cols))
        self.vals = np.empty((chunks, rows, cols))
        self.grid = np.empty((chunks, side, side))
        self.top_xy = np.empty((chunks, n, 2), dtype=np.intp)
        self.top_phi = np.empty((chunks, n))
        self.neigh = np.empty((chunks, n, 4))
        self.cross = np.empty((chunks, cols))
        self.scanned = np.empty((chunks, rows, cols))
        self.runs = np.empty((chunks, rows, 2), dtype=np.intp)
        self.norm = np.empty((chunks, 3, cols))


# ------------------------------------------------------------------- checks
# Each check builds its message only when it fails: they run on every call.
cdef _check_window_shape(str name, Py_ssize_t rows, Py_ssize_t cols):
    if rows % 2 != 1 or cols % 2 != 1:
        raise ValueError(f"{name} must have odd sides (2v+1, 2u+1), got ({rows}, {cols})")


cdef _check_length(str name, Py_ssize_t got, Py_ssize_t expected):
    if got != expected:
        raise ValueError(f"{name} must have length {expected}, got {got}")


cdef _check_stack(str name, const double[:, :, ::1] arr, Py_ssize_t n, Py_ssize_t wv,
                  Py_ssize_t wu):
    if arr.shape[0] != n or arr.shape[1] != wv or arr.shape[2] != wu:
        raise ValueError(f"{name} must have shape ({n}, {wv}, {wu}), got "
                         f"({arr.shape[0]}, {arr.shape[1]}, {arr.shape[2]})")


cdef _check_references(const double[:, :, :, ::1] bank, Py_ssize_t n, Py_ssize_t wv,
                       Py_ssize_t wu):
    if bank.shape[0] != n or bank.shape[1] < 1 or bank.shape[2] != wv or bank.shape[3] != wu:
        raise ValueError(f"references must have shape ({n}, K >= 1, {wv}, {wu}), got "
                         f"({bank.shape[0]}, {bank.shape[1]}, {bank.shape[2]}, "
                         f"{bank.shape[3]})")


cdef _check_earlier(const double[:, :, :, ::1] anchors, const double[:, :, ::1] offsets,
                    const Py_ssize_t[::1] counts, Py_ssize_t n, Py_ssize_t wv, Py_ssize_t wu):
    cdef Py_ssize_t a, slots = anchors.shape[1]
    if anchors.shape[0] != n or anchors.shape[2] != wv or anchors.shape[3] != wu:
        raise ValueError(f"earlier_anchors must have shape ({n}, E, {wv}, {wu}), got "
                         f"({anchors.shape[0]}, {anchors.shape[1]}, {anchors.shape[2]}, "
                         f"{anchors.shape[3]})")
    if offsets.shape[0] != n or offsets.shape[1] != slots or offsets.shape[2] != 2:
        raise ValueError(f"earlier_offsets must have shape ({n}, {slots}, 2), got "
                         f"({offsets.shape[0]}, {offsets.shape[1]}, {offsets.shape[2]})")
    _check_length("earlier_counts", counts.shape[0], n)
    for a in range(n):
        if not 0 <= counts[a] <= slots:
            raise ValueError(f"earlier_counts[{a}] = {counts[a]} must be within 0..{slots}, "
                             f"the slots earlier_anchors has")


cdef bint _window_fits(double x, double y, Py_ssize_t u, Py_ssize_t v, Py_ssize_t width,
                       Py_ssize_t height) noexcept nogil:
    return u <= x <= width - 1 - u and v <= y <= height - 1 - v


# --------------------------------------------------------------------- NCC
cdef struct Template:
    # A template after _zero_mean: the centred sum of squares, the mean, and
    # the sum of the centred copy (0 but for rounding; cross sums are
    # corrected by it).
    double ssq, mean, residue


cdef Template _zero_mean(const double[:, ::1] template, double[:, ::1] tmpl) noexcept nogil:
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


cdef double _integrals(const pixel_t[:, ::1] frame, double shift, Py_ssize_t x0, Py_ssize_t y0,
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


cdef void _window_moments(const double[:, ::1] vals, Py_ssize_t x, Py_ssize_t y,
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


cdef inline double _ncc_given(double cross_sum, const Template* a, const double[:, ::1] vals,
                              const double[:, ::1] isum, const double[:, ::1] isq, double trust,
                              Py_ssize_t x, Py_ssize_t y, Py_ssize_t wu,
                              Py_ssize_t wv) noexcept nogil:
    """NCC of the zero-mean template against the window with corner (x, y)
    of the box that :func:`_integrals` filled (with shift ``a.mean``,
    returning ``trust``), given their cross sum (``ft_cross_one``'s)."""
    cdef double n = <double>(wu * wv), s, s2, var_b, t
    s = isum[y + wv, x + wu] - isum[y, x + wu] - isum[y + wv, x] + isum[y, x]
    s2 = isq[y + wv, x + wu] - isq[y, x + wu] - isq[y + wv, x] + isq[y, x]
    var_b = s2 - s * s / n
    if not var_b > trust:
        # Too near the rounding of the box's sums (a faint window, or a bright
        # one elsewhere in the box): summed again around its own mean.
        _window_moments(vals, x, y, wu, wv, &s, &var_b)
    if _flat(var_b, s / n + a.mean, n):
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
    ft_normalise_rows(cross, &isum[y, x], &isum[y + wv, x], &isq[y, x], &isq[y + wv, x], wu,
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
    return _ncc_given(ft_cross_one(&tmpl[0, 0], wu, wv, &vals[y, x], vals.shape[1]), a, vals,
                      isum, isq, trust, x, y, wu, wv)


cdef inline double _clamped_ncc(double cross, double ssq_r, double mean_r, double ssq_w,
                                double mean_w, double n) noexcept nogil:
    """A reference's zero-mean NCC against a window from their centred sums."""
    cdef double t
    if _flat(ssq_w, mean_w, n) or _flat(ssq_r, mean_r, n):
        return 0.0
    t = cross / sqrt(ssq_r * ssq_w)
    return 1.0 if t > 1.0 else (-1.0 if t < -1.0 else t)


cdef inline double _higher(double best, double t) noexcept nogil:
    return t if t > best else best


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


#: ncc_map works in tiles of this many windows (rows, columns): the integral
#: images' rounding grows with the box they cover, and over a wide box it
#: would send most windows to the slow re-summing of _ncc_given.
cdef Py_ssize_t MAP_TILE_ROWS = 32, MAP_TILE_COLS = 64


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
    mean (once, whichever references follow); each reference's cross sums and
    NCC are then formed a row of windows at once (the vector normalisation,
    the same bits as one window at a time). The wide searches of
    ``fantrack.tracking.reacquire`` run on it.
    """
    cdef Py_ssize_t K = references.shape[0], wv = references.shape[1]
    cdef Py_ssize_t wu = references.shape[2], H = box.shape[0], W = box.shape[1]
    cdef Py_ssize_t rows, cols, k, y, c, r0, c0, tr, tc, n_live = 0
    cdef double trust, t, n, shift = 0.0
    cdef Template a
    cdef ft_norm kn
    if K < 1 or wv < 1 or wu < 1:
        raise ValueError(f"references must be (K, h, w) with K, h, w >= 1, got "
                         f"({K}, {wv}, {wu})")
    if H < wv or W < wu:
        raise ValueError(f"box ({H}, {W}) is smaller than the references' windows "
                         f"({wv}, {wu})")
    rows, cols = H - wv + 1, W - wu + 1
    if out.shape[0] != rows or out.shape[1] != cols:
        raise ValueError(f"out must have shape ({rows}, {cols}), got "
                         f"({out.shape[0]}, {out.shape[1]})")
    n = <double>(wu * wv)
    cdef Py_ssize_t tile_rows = min(rows, MAP_TILE_ROWS), tile_cols = min(cols, MAP_TILE_COLS)
    # The tile's integral images and values (as _buffers' but for the template,
    # which is each reference's own, zero-mean, in ``zeroed``).
    cdef double[:, ::1] isum = _alloc2(tile_rows + wv, tile_cols + wu)
    cdef double[:, ::1] isq = _alloc2(tile_rows + wv, tile_cols + wu)
    cdef double[:, ::1] vals = _alloc2(tile_rows + wv, tile_cols + wu)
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
            for k in range(K):
                a = _zero_mean(references[k], zeroed[k])
                if not _flat(a.ssq, a.mean, n):
                    live[n_live] = a
                    which[n_live] = k
                    n_live += 1
            # A flat reference correlates with nothing: 0 everywhere.
            for y in range(rows):
                for c in range(cols):
                    out[y, c] = 0.0 if n_live < K else -INFINITY
            if n_live > 0:
                # (The shift drops out of every NCC; any value near the
                # pixels' level keeps the sums' rounding small.)
                shift = live[0].mean
                kn.n = n
                kn.shift = shift
                r0 = 0
                while r0 < rows:
                    tr = min(tile_rows, rows - r0)
                    c0 = 0
                    while c0 < cols:
                        tc = min(tile_cols, cols - c0)
                        trust = _integrals(box, shift, c0, r0, tc + wu - 1, tr + wv - 1, n,
                                           isum, isq, vals)
                        for y in range(tr):
                            for c in range(tc):
                                exact[2, c] = 0.0
                            for k in range(n_live):
                                ft_cross_rows(&zeroed[which[k], 0, 0], wu, wv, &vals[y, 0],
                                              vals.shape[1], tc, &scores[0])
                                kn.residue = live[k].residue
                                kn.ssq = live[k].ssq
                                ft_normalise_rows(&scores[0], &isum[y, 0], &isum[y + wv, 0],
                                                  &isq[y, 0], &isq[y + wv, 0], wu, tc, &kn,
                                                  &norm[0, 0], &norm[1, 0], &norm[2, 0])
                                for c in range(tc):
                                    if not norm[1, c] > trust:
                                        # Too near the rounding: the window's own sums
                                        # (made once for all the references).
                                        if exact[2, c] == 0.0:
                                            _window_moments(vals, c, y, wu, wv, &exact[0, c],
                                                            &exact[1, c])
                                            exact[2, c] = 1.0
                                        if _flat(exact[1, c], exact[0, c] / n + shift, n):
                                            t = 0.0
                                        else:
                                            t = (scores[c] - (exact[0, c] / n) * live[k].residue) \
                                                / sqrt(live[k].ssq * exact[1, c])
                                    elif _flat(norm[1, c], norm[2, c], n):
                                        t = 0.0
                                    else:
                                        t = norm[0, c]
                                    t = 1.0 if t > 1.0 else (-1.0 if t < -1.0 else t)
                                    out[r0 + y, c0 + c] = _higher(out[r0 + y, c0 + c], t)
                        c0 += tc
                    r0 += tr
    finally:
        free(live)
        free(which)


# --------------------------------------------------------------- fan search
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
            ft_cross_rows(&tmpl[0, 0], wu, wv, &vals[y - v - y0, xa - u - x0], vals.shape[1],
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


# ----------------------------------------------------------- window, anchor
cdef void _cut_one(const pixel_t[:, ::1] frame, double x, double y,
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
        ft_cross_rows(&tmpl[0, 0], 2 * u + 1, 2 * v + 1, &vals[j, 0], vals.shape[1], side,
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


cdef inline bint _anchor_taken(double best, const double* fine, double px, double py,
                               Py_ssize_t radius, double threshold) noexcept nogil:
    """Whether an anchor's best match (NCC ``best`` at ``fine``) pulls the point
    at (px, py): it reaches ``threshold`` and lies within ``radius`` px."""
    if not best >= threshold:
        return False
    return sqrt((fine[0] - px) ** 2 + (fine[1] - py) ** 2) <= radius


cdef inline double _parabola(double fm, double f0, double fp) noexcept nogil:
    """Vertex offset of the parabola through (-1, fm), (0, f0), (1, fp), in
    [-0.5, 0.5]; 0 where the three values do not form a peak."""
    cdef double curvature = fm - 2.0 * f0 + fp, t
    if not curvature < 0.0:
        return 0.0
    t = 0.5 * (fm - fp) / curvature
    return -0.5 if t < -0.5 else (0.5 if t > 0.5 else t)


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


cdef tuple _buffers(Py_ssize_t wv, Py_ssize_t wu, Py_ssize_t rows, Py_ssize_t cols):
    """Scratch space of one call: the zero-mean template (wv, wu), the two
    integral images and the box's float64 values (rows, cols)."""
    return _alloc2(wv, wu), _alloc2(rows, cols), _alloc2(rows, cols), _alloc2(rows, cols)


cdef double[:, ::1] _alloc2(Py_ssize_t rows, Py_ssize_t cols):
    """A fresh float64 C-contiguous 2-D buffer, freed with its last reference."""
    return np.empty((rows, cols), dtype=np.float64)


# ------------------------------------------------------------- frame step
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


cdef Py_ssize_t _unfit_history(const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                               const unsigned char[::1] searched, Py_ssize_t* row) noexcept nogil:
    """The first searched point whose depth is not 1..m (``row`` set to -1)
    or one of whose last ``depth`` positions is not finite, within
    MAX_COORDINATE (``row`` set to its row of ``history``); -1 when every
    searched point's history fits (the fans are laid out from it)."""
    cdef Py_ssize_t a, k, c, m = history.shape[1]
    for a in range(history.shape[0]):
        if not searched[a]:
            continue
        if not 1 <= depth[a] <= m:
            row[0] = -1
            return a
        for k in range(m - depth[a], m):
            for c in range(2):
                if not (isfinite(history[a, k, c]) and fabs(history[a, k, c]) <= MAX_COORDINATE):
                    row[0] = k
                    return a
    return -1


cdef _check_history(const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                    const unsigned char[::1] searched):
    """Raise ``ValueError`` for the first searched point whose history does
    not fit (:func:`_unfit_history`)."""
    cdef Py_ssize_t k, m = history.shape[1]
    cdef Py_ssize_t a = _unfit_history(history, depth, searched, &k)
    if a < 0:
        return
    if k < 0:
        raise ValueError(f"depth[{a}] = {depth[a]} must be within 1..{m}, the history held")
    raise ValueError(f"history[{a}, {k}] = ({history[a, k, 0]!r}, {history[a, k, 1]!r}) "
                     f"must be finite, within {MAX_COORDINATE:g} px")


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
    cdef Fan* fans = <Fan*>malloc(n_points * sizeof(Fan))
    cdef double* previous = <double*>malloc(2 * n_points * sizeof(double))
    if fans == NULL or previous == NULL:
        free(fans)
        free(previous)
        raise MemoryError()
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


# --------------------------------------------------------------- lean frame
cdef inline Py_ssize_t _since(Py_ssize_t now, Py_ssize_t then) noexcept nogil:
    """Frames from ``then`` to ``now``, saturated at Py_ssize_t's range (a
    counter a caller spoilt must not overflow)."""
    if then < 0 and now > PY_SSIZE_T_MAX + then:
        return PY_SSIZE_T_MAX
    if then > 0 and now < PY_SSIZE_T_MIN + then:
        return PY_SSIZE_T_MIN
    return now - then


cdef class LeanStep:
    """A tracker's frame step for the common frame, in one call.

    :meth:`run` steps every point a tracker searches (as :func:`step_points`)
    and, when the frame needs nothing of recovery (every searched point
    matched, none by the frame's border, none newly doubtful or due a
    search), also does what the tracker's Python would do next: the frame's
    status, the points' new templates and counters, and the frame's record.
    Otherwise it changes nothing and hands back the step's outcome for the
    tracker's own judging. Made once per tracker: the point states' arrays are
    read in place (their views re-taken only when the tracker replaces an
    array), and a frame costs one call instead of ~100 small NumPy ones.

    Parameters
    ----------
    config : StepConfig
    n_points, wv, wu : int
        J points, windows of wv rows by wu columns.
    doubt_below : float
        ``Params.doubt_below`` (0: matches are never doubted).
    tracked_status : int
        The status code of a matched point (``Status.TRACKED``).
    record_type, nsets_type, outcome_type : type
        ``fantrack.record.FrameRecord``, ``fantrack.record.NSets`` and
        ``fantrack.matching.StepOutcome``, which it makes.
    """

    cdef StepConfig config
    cdef Py_ssize_t n, wv, wu
    cdef double doubt_below
    cdef signed char tracked_status
    cdef object record_type, nsets_type, outcome_type
    # The point states' arrays as last seen (re-viewed when replaced).
    cdef object _pts, _anchors_obj, _offsets_obj, _references_obj, _earlier_obj
    cdef object _active_obj, _from_obj, _predicted_obj, _doubted_obj, _at_obj, _gap_obj
    cdef const double[:, :, ::1] anchors
    cdef const double[:, ::1] offsets
    cdef const double[:, :, :, ::1] references
    cdef const double[:, :, :, ::1] earlier_anchors
    cdef const double[:, :, ::1] earlier_offsets
    cdef const Py_ssize_t[::1] earlier_counts
    cdef const unsigned char[::1] active
    cdef const Py_ssize_t[::1] history_from
    cdef Py_ssize_t[::1] n_predicted
    cdef unsigned char[::1] doubted
    cdef const Py_ssize_t[::1] searched_at, search_gap
    # The motion history and depths of a frame (the last m <= 3 positions).
    cdef double[:, :, ::1] hist
    cdef Py_ssize_t[::1] depth

    def __init__(self, StepConfig config, Py_ssize_t n_points, Py_ssize_t wv, Py_ssize_t wu,
                 double doubt_below, int tracked_status, record_type, nsets_type,
                 outcome_type):
        if n_points < 1:
            raise ValueError(f"LeanStep: n_points={n_points} must be >= 1")
        _check_window_shape("LeanStep's window", wv, wu)
        if not (isfinite(doubt_below) and doubt_below >= 0.0):
            raise ValueError(f"LeanStep: doubt_below={doubt_below!r} must be finite and >= 0")
        self.config = config
        self.n, self.wv, self.wu = n_points, wv, wu
        self.doubt_below = doubt_below
        self.tracked_status = <signed char>tracked_status
        self.record_type, self.nsets_type = record_type, nsets_type
        self.outcome_type = outcome_type
        # (No earlier windows until the states have some: pts.earlier None.)
        self.earlier_anchors = None
        self.earlier_offsets = None
        self.earlier_counts = None
        self.hist = np.zeros((n_points, 3, 2))       # (the views own their arrays)
        self.depth = np.ones(n_points, dtype=np.intp)

    cdef _take_tracked(self, list tracked):
        """Copy the last m = 1..3 frames' positions (``tracked``, each (J, 2),
        oldest first) into the last m rows of the history scratch, checking
        their shapes."""
        cdef Py_ssize_t n = self.n, m = len(tracked), a, k
        cdef const double[:, ::1] t
        if not 1 <= m <= 3:
            raise ValueError(f"tracked must hold 1 to 3 frames' positions, got {m}")
        for k in range(m):
            t = tracked[k]
            _check_length("tracked", t.shape[0], n)
            _check_length("tracked's second axis", t.shape[1], 2)
            for a in range(n):
                self.hist[a, 3 - m + k, 0] = t[a, 0]
                self.hist[a, 3 - m + k, 1] = t[a, 1]

    cdef _view_states(self, pts):
        """(Re-)view the arrays of ``pts`` (a ``PointStates``) that it replaced
        since the last frame, checking their shapes before taking them; the
        earlier windows' counts, which index, are checked every frame."""
        cdef Py_ssize_t n = self.n, wv = self.wv, wu = self.wu
        cdef const double[:, :, ::1] stack
        cdef const double[:, ::1] pairs
        cdef const double[:, :, :, ::1] bank
        cdef const double[:, :, ::1] e_offsets
        cdef const Py_ssize_t[::1] counts
        cdef const unsigned char[::1] flags
        cdef const Py_ssize_t[::1] ints
        cdef Py_ssize_t[::1] writable_ints
        cdef unsigned char[::1] writable_flags
        obj = pts.anchors
        if obj is not self._anchors_obj:
            stack = obj
            _check_stack("anchors", stack, n, wv, wu)
            self.anchors, self._anchors_obj = stack, obj
        obj = pts.anchor_offsets
        if obj is not self._offsets_obj:
            pairs = obj
            _check_length("anchor_offsets", pairs.shape[0], n)
            _check_length("anchor_offsets' second axis", pairs.shape[1], 2)
            self.offsets, self._offsets_obj = pairs, obj
        obj = pts.references
        if obj is not self._references_obj:
            bank = obj
            _check_references(bank, n, wv, wu)
            self.references, self._references_obj = bank, obj
        obj = pts.earlier
        if obj is not self._earlier_obj:
            if obj is None:
                self.earlier_anchors = None
                self.earlier_offsets = None
                self.earlier_counts = None
            else:
                bank, e_offsets, counts = obj
                _check_earlier(bank, e_offsets, counts, n, wv, wu)
                self.earlier_anchors, self.earlier_offsets = bank, e_offsets
                self.earlier_counts = counts
            self._earlier_obj = obj
        elif obj is not None:
            # (Counts index the slots: a change in place is checked too.)
            _check_earlier(self.earlier_anchors, self.earlier_offsets, self.earlier_counts,
                           n, wv, wu)
        obj = pts.active
        if obj is not self._active_obj:
            flags = obj.view(np.uint8)
            _check_length("active", flags.shape[0], n)
            self.active, self._active_obj = flags, obj
        obj = pts.history_from
        if obj is not self._from_obj:
            ints = obj
            _check_length("history_from", ints.shape[0], n)
            self.history_from, self._from_obj = ints, obj
        obj = pts.n_predicted
        if obj is not self._predicted_obj:
            writable_ints = obj
            _check_length("n_predicted", writable_ints.shape[0], n)
            self.n_predicted, self._predicted_obj = writable_ints, obj
        obj = pts.doubted
        if obj is not self._doubted_obj:
            writable_flags = obj.view(np.uint8)
            _check_length("doubted", writable_flags.shape[0], n)
            self.doubted, self._doubted_obj = writable_flags, obj
        obj = pts.searched_at
        if obj is not self._at_obj:
            ints = obj
            _check_length("searched_at", ints.shape[0], n)
            self.searched_at, self._at_obj = ints, obj
        obj = pts.search_gap
        if obj is not self._gap_obj:
            ints = obj
            _check_length("search_gap", ints.shape[0], n)
            self.search_gap, self._gap_obj = ints, obj

    def run(self, pts, list tracked, frame, Py_ssize_t index, int threads, last_status,
            strayed, test=None):
        """Step frame ``index`` and, when it is a common frame, settle it.

        Parameters
        ----------
        pts : fantrack.tracking.pointstate.PointStates
            Read; changed only for a common frame.
        tracked : list of ndarray, each shape (J, 2)
            The tracking positions (x, y) of the last m = 1..3 frames, oldest
            first (``History.last_tracked``).
        frame : ndarray, shape (H, W)
            In the kernel's layout (``MatchedFrame.around``).
        index : int
            The frame's index.
        threads : int
            As :func:`step_points`'.
        last_status : ndarray of int8, shape (J,)
            The statuses of the frame before (a point not searched keeps its).
        strayed : ndarray of uint8, shape (J,), or None
            ``Neighbours.known(index)``: the points found strayed from their
            neighbours in this frame without a test (doubtful as a match of
            low confidence is), or None when this frame tests them.
        test : callable, optional
            For a frame that tests them: ``test(record) -> strayed`` (as
            above) from the frame's record, called once the frame is common
            but for that finding (and only when ``doubt_below`` > 0); without
            it such a frame is left to the tracker.

        Returns
        -------
        (True, record) : a common frame, settled
            ``record`` is its ``FrameRecord``; ``pts`` took the matches (new
            templates, no predicted frames, doubt cleared where the match is
            sure again).
        (False, (outcome, hist, depth)) : a frame for the tracker to judge
            The ``StepOutcome``, and the (J, m, 2) history and (J,) depths the
            step ran from; nothing was changed.
        """
        cdef Py_ssize_t n = self.n, wv = self.wv, wu = self.wu, m = len(tracked), a
        cdef Py_ssize_t n_max = self.config.s.n_max
        cdef const signed char[::1] before = last_status
        cdef double db = self.doubt_below
        cdef signed char[::1] status
        self._view_states(pts)
        _check_length("last_status", before.shape[0], n)
        cdef const unsigned char[::1] off
        if strayed is not None:
            off = strayed
            _check_length("strayed", off.shape[0], n)
        templates_obj = pts.templates
        cdef const double[:, :, ::1] templates = templates_obj
        _check_stack("templates", templates, n, wv, wu)
        self._take_tracked(tracked)
        cdef double[:, :, ::1] hist = self.hist[:, 3 - m:, :]
        for a in range(n):
            # (PointStates.depths: 1..3 positions since the history restarted.)
            self.depth[a] = min(max(_since(index, self.history_from[a]), 1), 3)
        _check_history(hist, self.depth, self.active)
        if not isinstance(frame, np.ndarray) or frame.ndim != 2:
            raise ValueError(f"frame must be a 2-dimensional array, got "
                             f"{getattr(frame, 'shape', type(frame).__name__)}")
        if frame.shape[0] < wv or frame.shape[1] < wu:
            raise ValueError(f"the {frame.shape[1]}x{frame.shape[0]} frame is smaller than "
                             f"the {wu}x{wv} window")
        if threads < 1:
            raise ValueError(f"threads must be 1 or more, got {threads}")
        empty, intp = np.empty, np.intp
        rows_obj, n_keep_obj, best_obj = empty((n, n_max, 6)), empty(n, intp), empty(n, intp)
        fresh_obj, n_region_obj, phi_max_obj = empty((n, wv, wu)), empty(n, intp), empty(n)
        reference_phi_obj, tracked_obj, reported_obj = empty(n), empty((n, 2)), empty((n, 2))
        phi_obj, score_obj, confidence_obj = empty(n), empty(n), empty(n)
        near_obj = empty(n, np.bool_)
        cdef double[:, :, ::1] fresh = fresh_obj
        cdef Py_ssize_t[::1] n_keep = n_keep_obj
        cdef double[::1] confidence = confidence_obj
        cdef unsigned char[::1] near_edge = near_obj.view(np.uint8)
        self._kernel(frame, templates, hist, rows_obj, n_keep, best_obj, fresh, n_region_obj,
                     phi_max_obj, reference_phi_obj, tracked_obj, reported_obj, phi_obj,
                     score_obj, confidence, near_edge, threads)
        # A common frame: every searched point matched, none by the border,
        # none doubtful (of low confidence, or strayed) but those whose doubt
        # goes on without a search due (Recovery.doubt then does nothing).
        # First without the neighbours' finding, which may need this record.
        cdef bint common = strayed is not None or (test is not None or db <= 0.0)
        a = 0
        while common and a < n:
            if self.active[a] and not self._keeps_common(a, n_keep[a], near_edge[a],
                                                         confidence[a], False, index):
                common = False
            a += 1
        if common:
            status_obj = empty(n, np.int8)
            record = self.record_type(tracked_obj, reported_obj, status_obj, phi_obj, score_obj,
                                      self.nsets_type(rows_obj, n_keep_obj), best_obj,
                                      reference_phi_obj)
            status = status_obj
            for a in range(n):
                # (A point not searched keeps its status.)
                status[a] = self.tracked_status if n_keep[a] > 0 else before[a]
            if db > 0.0:
                # (Without doubt, the tracker never asks the neighbours.)
                if strayed is None:
                    off = test(record)
                    _check_length("strayed", off.shape[0], n)
                for a in range(n):
                    if self.active[a] and not self._keeps_common(a, n_keep[a], near_edge[a],
                                                                 confidence[a], off[a], index):
                        common = False
                        break
        if not common:
            outcome = self.outcome_type(rows_obj, n_keep_obj, best_obj, fresh_obj, n_region_obj,
                                        phi_max_obj, reference_phi_obj, tracked_obj,
                                        reported_obj, phi_obj, score_obj, confidence_obj,
                                        near_obj)
            return False, (outcome, np.array(hist), np.array(self.depth))
        for a in range(n):
            # (off is bound only with doubt: without it no neighbours are asked.)
            self._settle_point(a, n_keep[a], confidence[a], db > 0.0 and off[a], templates,
                               fresh)
        pts.templates = fresh_obj
        return True, record

    @property
    def max_frames(self):
        """The most frames :meth:`run_frames` takes in one call."""
        return MAX_FRAMES

    def run_frames(self, pts, list tracked, list frames, Py_ssize_t index, last_status,
                   strayed, bint searches_due):
        """Step and settle frames ``index``, ``index + 1``, ... (``frames``)
        in one call that releases the GIL once, for as long as each is a
        common frame that :meth:`run` would settle, none tests the
        neighbours and no lost point's search falls due in it.

        One step a frame (one thread), each from the positions and templates
        the frames before it left, as :meth:`run` with ``threads`` 1 would
        take them frame by frame: the same records and state, to the bit.

        Parameters
        ----------
        pts, tracked, last_status : as :meth:`run`'s, for frame ``index``.
        frames : list of ndarray, each shape (H, W)
            1 to MAX_FRAMES frames in the kernel's layout, of one shape and
            pixel type, whose smoothing does not depend on the points
            (``MatchedFrame.around`` of them is the whole frame).
        strayed : ndarray of uint8, shape (J,)
            ``Neighbours.known`` of every one of these frames (none tests).
        searches_due : bool
            Whether the tracker searches for lost points (a frame in which a
            lost point's search falls due is not settled here).

        Returns
        -------
        list of FrameRecord
            The records of the frames settled, in order: the first k of
            ``frames`` (k may be 0). ``pts`` took their matches as
            :meth:`run` takes a common frame's; frame ``index + k`` and those
            after it were not changed by the call.
        """
        cdef Py_ssize_t n = self.n, wv = self.wv, wu = self.wu, m = len(tracked)
        cdef Py_ssize_t count = len(frames), f
        cdef Py_ssize_t n_max = self.config.s.n_max
        if strayed is None:
            raise TypeError("strayed must be a uint8 array: run_frames takes no frame that "
                            "tests the neighbours")
        cdef const signed char[::1] before = last_status
        cdef const unsigned char[::1] off = strayed
        self._view_states(pts)
        _check_length("last_status", before.shape[0], n)
        _check_length("strayed", off.shape[0], n)
        templates_obj = pts.templates
        cdef const double[:, :, ::1] templates = templates_obj
        _check_stack("templates", templates, n, wv, wu)
        self._take_tracked(tracked)
        if not 1 <= count <= MAX_FRAMES:
            raise ValueError(f"frames must hold 1 to {MAX_FRAMES} frames, got {count}")
        first = frames[0]
        for frame in frames:
            if not isinstance(frame, np.ndarray) or frame.ndim != 2:
                raise ValueError(f"frames must be 2-dimensional arrays, got "
                                 f"{getattr(frame, 'shape', type(frame).__name__)}")
            if frame.shape != first.shape or frame.dtype != first.dtype:
                raise ValueError(f"frames must have one shape and pixel type, got "
                                 f"{first.shape} {first.dtype} and {frame.shape} {frame.dtype}")
        if first.shape[0] < wv or first.shape[1] < wu:
            raise ValueError(f"the {first.shape[1]}x{first.shape[0]} frames are smaller "
                             f"than the {wu}x{wv} window")
        cdef _FrameBatch batch = _FrameBatch(count, n, n_max, wv, wu)
        cdef const unsigned char[:, ::1] f8
        cdef const unsigned short[:, ::1] f16
        cdef const float[:, ::1] f32
        cdef const double[:, ::1] f64
        kind = first.dtype.char
        if kind == "B":
            f8 = first
            settled = _settle_frames(self, f8, frames, templates, before, off, index, m,
                                     searches_due, batch)
        elif kind == "H":
            f16 = first
            settled = _settle_frames(self, f16, frames, templates, before, off, index, m,
                                     searches_due, batch)
        elif kind == "f":
            f32 = first
            settled = _settle_frames(self, f32, frames, templates, before, off, index, m,
                                     searches_due, batch)
        else:
            f64 = first
            settled = _settle_frames(self, f64, frames, templates, before, off, index, m,
                                     searches_due, batch)
        records = []
        for f in range(settled):
            records.append(self.record_type(
                batch.tracked_obj[f], batch.reported_obj[f], batch.status_obj[f],
                batch.phi_obj[f], batch.score_obj[f],
                self.nsets_type(batch.rows_obj[f], batch.n_keep_obj[f]), batch.best_obj[f],
                batch.reference_phi_obj[f]))
        if settled:
            pts.templates = batch.fresh_obj[settled - 1]
        return records

    cdef inline bint _goes_on(self, Py_ssize_t a, Py_ssize_t index) noexcept nogil:
        """Point a is doubted already and no search for it is due in frame
        ``index``: Recovery.doubt does nothing for it (no groups, no person)."""
        return self.doubted[a] and _since(index, self.searched_at[a]) < self.search_gap[a]

    cdef inline bint _keeps_common(self, Py_ssize_t a, Py_ssize_t kept, bint near_edge,
                                   double confidence, bint strayed,
                                   Py_ssize_t index) noexcept nogil:
        """Searched point a leaves frame ``index`` common: it matched
        (``kept`` candidates), not by the border, and is not newly doubtful
        (of low confidence, or ``strayed`` from its neighbours) unless its
        doubt goes on with no search due."""
        cdef double db = self.doubt_below
        if kept == 0 or near_edge:
            return False
        return not (db > 0.0 and (confidence < db or strayed) and not self._goes_on(a, index))

    cdef inline void _settle_point(self, Py_ssize_t a, Py_ssize_t kept, double confidence,
                                   bint strayed, const double[:, :, ::1] templates,
                                   double[:, :, ::1] fresh) noexcept nogil:
        """Point a's state for a common frame: a match ends its predicted
        frames and, where it is sure again, its doubt; a point not searched
        keeps its template (``templates[a]`` into ``fresh[a]``)."""
        cdef double db = self.doubt_below
        cdef Py_ssize_t k, c
        if kept > 0:
            self.n_predicted[a] = 0
            if db > 0.0 and not (confidence < db or strayed):
                self.doubted[a] = 0
        else:
            for k in range(templates.shape[1]):
                for c in range(templates.shape[2]):
                    fresh[a, k, c] = templates[a, k, c]

    cdef _kernel(self, frame, const double[:, :, ::1] templates, const double[:, :, ::1] hist,
                 double[:, :, ::1] rows, Py_ssize_t[::1] n_keep, Py_ssize_t[::1] best,
                 double[:, :, ::1] fresh, Py_ssize_t[::1] n_region, double[::1] phi_max,
                 double[::1] reference_phi, double[:, ::1] tracked, double[:, ::1] reported,
                 double[::1] phi, double[::1] score, double[::1] confidence,
                 unsigned char[::1] near_edge, int threads):
        """_step_core on ``frame`` by its pixel type."""
        cdef const unsigned char[:, ::1] f8
        cdef const unsigned short[:, ::1] f16
        cdef const float[:, ::1] f32
        cdef const double[:, ::1] f64
        kind = frame.dtype.char
        if kind == "B":
            f8 = frame
            _step_core(self.config, templates, self.anchors, self.offsets, self.references, f8,
                       hist, self.depth, self.active, rows, n_keep, best, fresh, n_region,
                       phi_max, reference_phi, tracked, reported, phi, score, confidence,
                       near_edge, threads, self.earlier_anchors, self.earlier_offsets,
                       self.earlier_counts)
        elif kind == "H":
            f16 = frame
            _step_core(self.config, templates, self.anchors, self.offsets, self.references,
                       f16, hist, self.depth, self.active, rows, n_keep, best, fresh,
                       n_region, phi_max, reference_phi, tracked, reported, phi, score,
                       confidence, near_edge, threads, self.earlier_anchors,
                       self.earlier_offsets, self.earlier_counts)
        elif kind == "f":
            f32 = frame
            _step_core(self.config, templates, self.anchors, self.offsets, self.references,
                       f32, hist, self.depth, self.active, rows, n_keep, best, fresh,
                       n_region, phi_max, reference_phi, tracked, reported, phi, score,
                       confidence, near_edge, threads, self.earlier_anchors,
                       self.earlier_offsets, self.earlier_counts)
        else:
            f64 = frame
            _step_core(self.config, templates, self.anchors, self.offsets, self.references,
                       f64, hist, self.depth, self.active, rows, n_keep, best, fresh,
                       n_region, phi_max, reference_phi, tracked, reported, phi, score,
                       confidence, near_edge, threads, self.earlier_anchors,
                       self.earlier_offsets, self.earlier_counts)


#: The most frames :meth:`LeanStep.run_frames` settles in one call (the
#: neighbours' test frames, every eighth, are run one by one anyway).
MAX_FRAMES = 7


cdef class _FrameBatch:
    """The outputs of :meth:`LeanStep.run_frames`: per frame as a record
    holds them (count, J, ...), and one frame's step outputs no record keeps
    (J,), the arrays and their views both."""

    cdef object rows_obj, n_keep_obj, best_obj, fresh_obj, tracked_obj, reported_obj
    cdef object phi_obj, score_obj, reference_phi_obj, status_obj
    cdef double[:, :, :, ::1] rows, fresh
    cdef Py_ssize_t[:, ::1] n_keep, best
    cdef double[:, :, ::1] tracked, reported
    cdef double[:, ::1] phi, score, reference_phi
    cdef signed char[:, ::1] status
    cdef Py_ssize_t[::1] n_region
    cdef double[::1] phi_max, confidence
    cdef unsigned char[::1] near_edge

    def __cinit__(self, Py_ssize_t count, Py_ssize_t n, Py_ssize_t n_max, Py_ssize_t wv,
                  Py_ssize_t wu):
        empty, intp = np.empty, np.intp
        self.rows_obj = empty((count, n, n_max, 6))
        self.n_keep_obj = empty((count, n), intp)
        self.best_obj = empty((count, n), intp)
        self.fresh_obj = empty((count, n, wv, wu))
        self.tracked_obj = empty((count, n, 2))
        self.reported_obj = empty((count, n, 2))
        self.phi_obj = empty((count, n))
        self.score_obj = empty((count, n))
        self.reference_phi_obj = empty((count, n))
        self.status_obj = empty((count, n), np.int8)
        self.rows, self.fresh = self.rows_obj, self.fresh_obj
        self.n_keep, self.best = self.n_keep_obj, self.best_obj
        self.tracked, self.reported = self.tracked_obj, self.reported_obj
        self.phi, self.score = self.phi_obj, self.score_obj
        self.reference_phi, self.status = self.reference_phi_obj, self.status_obj
        self.n_region = empty(n, intp)
        self.phi_max = empty(n)
        self.confidence = empty(n)
        self.near_edge = empty(n, np.uint8)


cdef Py_ssize_t _settle_frames(LeanStep ls, const pixel_t[:, ::1] frame0, list frames,
                               const double[:, :, ::1] templates,
                               const signed char[::1] last_status,
                               const unsigned char[::1] off, Py_ssize_t index, Py_ssize_t m,
                               bint searches_due, _FrameBatch b) except -1:
    """:meth:`LeanStep.run_frames`' frames (``frame0`` the first, of the
    pixel type it is specialised for) on checked arguments: how many it
    settled."""
    cdef StepSettings* s = &ls.config.s
    cdef Py_ssize_t n = ls.n, wv = ls.wv, wu = ls.wu, u = wu // 2, v = wv // 2
    cdef Py_ssize_t count = len(frames), f = 0, a, mf, now, unfit_row
    cdef Py_ssize_t side = 2 * s.anchor_radius + 1, bw_max, bh_max
    cdef bint common, has_earlier = ls.earlier_anchors is not None
    # A fan's search box is at most 2 R + 2 pixels wide before the window's
    # margins (the scan's span and the vertex): scratch for the largest, so
    # that no frame needs more.
    cdef Py_ssize_t reach = <Py_ssize_t>ceil(2.0 * s.v_max) + 4
    cdef Py_ssize_t cols_cap = max(side + 2 * u, reach + 2 * u) + 1
    cdef Py_ssize_t rows_cap = max(side + 2 * v, reach + 2 * v) + 1
    # Each frame's view, taken with the GIL (a list of views is no C type).
    cdef const pixel_t[:, ::1] f1 = frame0, f2 = frame0, f3 = frame0, f4 = frame0
    cdef const pixel_t[:, ::1] f5 = frame0, f6 = frame0, frame
    if count > 1:
        f1 = frames[1]
    if count > 2:
        f2 = frames[2]
    if count > 3:
        f3 = frames[3]
    if count > 4:
        f4 = frames[4]
    if count > 5:
        f5 = frames[5]
    if count > 6:
        f6 = frames[6]
    cdef const double[:, :, ::1] tmpl_now = templates
    cdef const signed char[::1] before = last_status
    cdef double[:, :, ::1] hist, fresh_now
    cdef Fan* fans = <Fan*>malloc(n * sizeof(Fan))
    cdef double* previous = <double*>malloc(2 * n * sizeof(double))
    if fans == NULL or previous == NULL:
        free(fans)
        free(previous)
        raise MemoryError()
    cdef _Scratch scratch = None
    try:
        scratch = ls.config._take_scratch(1, wv, wu, side, rows_cap, cols_cap)
        with nogil:
            while f < count:
                if f == 0:
                    frame = frame0
                elif f == 1:
                    frame = f1
                elif f == 2:
                    frame = f2
                elif f == 3:
                    frame = f3
                elif f == 4:
                    frame = f4
                elif f == 5:
                    frame = f5
                else:
                    frame = f6
                now = index + f
                mf = min(m + f, 3)
                hist = ls.hist[:, 3 - mf:, :]
                for a in range(n):
                    ls.depth[a] = min(max(_since(now, ls.history_from[a]), 1), 3)
                if _unfit_history(hist, ls.depth, ls.active, &unfit_row) >= 0:
                    break               # (run raises for it)
                # The step, as _step_core's with one chunk.
                bw_max = side + 2 * u
                bh_max = side + 2 * v
                _lay_fans(s, hist, ls.depth, ls.active, u, v, frame, fans, previous, &bw_max,
                          &bh_max)
                if bw_max + 1 > cols_cap or bh_max + 1 > rows_cap:
                    break               # (never, by the bound above)
                _step_all(s, tmpl_now, ls.anchors, ls.offsets, ls.references, frame, hist,
                          ls.active, fans, previous, 0, n, b.rows[f], b.n_keep[f], b.best[f],
                          b.fresh[f], b.n_region, b.phi_max, b.reference_phi[f],
                          scratch.tmpl[0], scratch.isum[0], scratch.isq[0], scratch.vals[0],
                          scratch.grid[0], scratch.top_xy[0], scratch.top_phi[0],
                          scratch.neigh[0], scratch.cross[0], scratch.scanned[0],
                          scratch.runs[0], scratch.norm[0], ls.earlier_anchors,
                          ls.earlier_offsets, ls.earlier_counts, has_earlier)
                _chosen_fields(s, b.rows[f], b.best[f], b.reference_phi[f], u, v,
                               frame.shape[1], frame.shape[0], b.tracked[f], b.reported[f],
                               b.phi[f], b.score[f], b.confidence, b.near_edge)
                # A common frame, as run decides it, and no lost point's
                # search due in it.
                common = True
                for a in range(n):
                    if not ls.active[a]:
                        if searches_due and _since(now, ls.searched_at[a]) >= ls.search_gap[a]:
                            common = False
                            break
                    elif not ls._keeps_common(a, b.n_keep[f, a], b.near_edge[a],
                                              b.confidence[a], off[a], now):
                        common = False
                        break
                if not common:
                    break
                # Settled, as run settles it.
                fresh_now = b.fresh[f]
                for a in range(n):
                    b.status[f, a] = ls.tracked_status if b.n_keep[f, a] > 0 else before[a]
                    ls._settle_point(a, b.n_keep[f, a], b.confidence[a], off[a], tmpl_now,
                                     fresh_now)
                tmpl_now = fresh_now
                before = b.status[f]
                # The next frame's history: this one's tracking positions last.
                for a in range(n):
                    ls.hist[a, 0, 0] = ls.hist[a, 1, 0]
                    ls.hist[a, 0, 1] = ls.hist[a, 1, 1]
                    ls.hist[a, 1, 0] = ls.hist[a, 2, 0]
                    ls.hist[a, 1, 1] = ls.hist[a, 2, 1]
                    ls.hist[a, 2, 0] = b.tracked[f, a, 0]
                    ls.hist[a, 2, 1] = b.tracked[f, a, 1]
                f += 1
    finally:
        if scratch is not None:
            ls.config._give_back(scratch)
        free(fans)
        free(previous)
    return f
