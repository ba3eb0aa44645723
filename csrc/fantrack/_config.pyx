# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The settings of the kernel's frame step, checked once (:class:`StepConfig`),
and its scratch space, kept between calls (private)."""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc

import numpy as np

_SUBPIXEL_MODES = {"off": SUBPIXEL_OFF, "report": SUBPIXEL_REPORT, "track": SUBPIXEL_TRACK}


cdef class StepConfig:
    """The settings of :func:`step_points`, checked once.

    Keyword arguments are the :class:`fantrack.Params` fields of the same
    names (``v0`` resolved: ``Params.speed_scale``); ``subpixel`` is 'off',
    'report' or 'track'; ``confidence`` is the logistic model's three
    coefficients (``fantrack.method.confidence.COEFFICIENTS``: intercept, weight of
    the reference likeness, weight of Phi).
    """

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
