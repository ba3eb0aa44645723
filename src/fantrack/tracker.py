"""The tracker: prediction, matching, correction, intervention, smoothing.

Layered like the rest of the package: :class:`Tracker` is the streaming form
(one frame at a time), :func:`track` the batch call over a whole sequence.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Optional

import numpy as np

from . import _ncc, motion, prefilter
from .candidates import adaptive_count, select_candidates
from .evaluation import evaluate
from .params import Params
from .result import Result
from .similarity import cut_template, kernel_frame, phi_patch, window_inside
from .smoothing import smooth_trajectory
from .status import Status
from .subpixel import parabola_offset
from ._validation import as_gray_frame, as_points

__all__ = ["Tracker", "track", "LostEvent", "TrackingLost", "JOINT_NAMES"]

#: The paper's seven joints of the visible side, the default point names.
JOINT_NAMES = ("head", "shoulder", "elbow", "wrist", "hip", "knee", "ankle")

@functools.lru_cache(maxsize=16)
def _offsets(r):
    """(2r+1)^2 integer (dx, dy) offsets, row-major over dy then dx (read-only)."""
    d = np.arange(-r, r + 1, dtype=np.intp)
    gx, gy = np.meshgrid(d, d)
    out = np.ascontiguousarray(np.stack([gx.ravel(), gy.ravel()], axis=1))
    out.flags.writeable = False
    return out


# Left, right, up, down: the neighbours a parabola is fitted through.
_NEIGHBOURS = np.array([[(-1, 0), (1, 0), (0, -1), (0, 1)]], dtype=np.intp)

# Columns of a stored N-set row: tracking x, y; reported x, y; Phi; F.
_TX, _TY, _RX, _RY, _PHI, _SCORE = range(6)
# How the kernel's step_points is told the sub-pixel mode.
_SUBPIXEL_CODES = {"off": 0, "report": 1, "track": 2}


@dataclass(frozen=True)
class LostEvent:
    """What ``on_lost`` is told when neither matching nor correction found a point.

    Attributes
    ----------
    frame_index : int
        Index of the frame the point is missing in.
    point_name : str
    point_index : int
    p_velocity, p_acceleration : ndarray, shape (2,)
        P' and P'', the constant-velocity and constant-acceleration
        predictions (x, y), offered as reference points; computed from the
        positions the tracker runs on (whole pixels unless
        ``subpixel='track'``).
    prediction : ndarray, shape (2,)
        M, the midpoint of the two, where the 'predict' policy would put it.
    region : ndarray of intp, shape (K, 2)
        (x, y) pixels of the search region.
    best_phi : float
        Highest NCC seen in the region and in the correction attempts (NaN if
        the region was empty).
    previous_frame, frame : ndarray, shape (H, W)
        Greyscale frames ``frame_index - 1`` and ``frame_index`` as given
        (before any ``presmooth``).
    """

    frame_index: int
    point_name: str
    point_index: int
    p_velocity: np.ndarray
    p_acceleration: np.ndarray
    prediction: np.ndarray
    region: np.ndarray
    best_phi: float
    previous_frame: np.ndarray
    frame: np.ndarray


class TrackingLost(RuntimeError):
    """Raised by the 'raise' policy; ``.event`` holds the :class:`LostEvent`."""

    def __init__(self, event: LostEvent):
        self.event = event
        super().__init__(
            f"point {event.point_name!r} lost in frame {event.frame_index}: no pixel of the "
            f"search region has Phi above the threshold (best {event.best_phi:.3f}) and "
            f"correction failed")


class _Found(NamedTuple):
    """One search's outcome: predictions, fan geometry (vertex, aim, angle,
    radius), region size, best Phi, and the N-set with Phi at each member's
    four neighbours (left, right, up, down; NaN off the frame)."""

    p_vel: np.ndarray
    p_acc: np.ndarray
    m: np.ndarray
    geometry: tuple
    n_region: int
    phi_max: float
    cands: np.ndarray
    cphi: np.ndarray
    neigh: np.ndarray


def _shared(field):
    """A property that reads and writes row ``index`` of the tracker's ``field`` array."""
    def read(state):
        return getattr(state._windows, field)[state.index]

    def write(state, value):
        getattr(state._windows, field)[state.index] = value
    return property(read, write)


class _PointState:
    """Per-point memory between frames.

    ``template`` is the (2v+1, 2u+1) window the point is matched with in the
    next frame; ``anchor`` the window cut where a person last placed it, which
    pulls the point back when frame-to-frame matching drifts off it.
    ``anchor_offset`` is that placed point less the anchor's centre (x, y):
    non-zero when the anchor was cut on the nearest whole pixel. The three
    live in the tracker's (J, ...) arrays, so that a frame's kernel call reads
    them without gathering; assigning copies into them.
    """

    __slots__ = ("index", "_windows", "active", "nset", "chosen_row", "n_predicted")

    def __init__(self, index, windows):
        self.index = index
        self._windows = windows           # the tracker's _Windows
        self.active = True
        self.nset = None                  # (n, 6) N-set of the latest frame, or None
        self.chosen_row = None            # which N-set row was chosen
        self.n_predicted = 0              # predicted frames in a row

    template = _shared("templates")
    anchor = _shared("anchors")
    anchor_offset = _shared("anchor_offsets")


class _Windows(NamedTuple):
    """Every point's template (J, 2v+1, 2u+1), anchor (same) and anchor offset (J, 2)."""

    templates: np.ndarray
    anchors: np.ndarray
    anchor_offsets: np.ndarray


class Tracker:
    """Streaming tracker: call :meth:`start` once, then :meth:`update` per frame.

    Parameters
    ----------
    params : Params, optional
        Defaults to ``Params()``.
    names : sequence of str, optional
        One unique name per point; defaults to the seven joint names when there
        are seven points, else ``p0, p1, ...``.
    on_lost : callable, optional
        ``on_lost(event: LostEvent) -> (x, y) or None``, asked when a point is
        lost; a returned point is taken as placed by hand (status MANUAL) and
        the trajectory around it is smoothed. None falls back to
        ``params.policy``.

    Notes
    -----
    Correction and smoothing revise earlier frames: the arrays returned by
    :meth:`update` are that frame's positions at the time; :meth:`result`
    gives the final ones.
    """

    def __init__(self, params: Optional[Params] = None, names=None,
                 on_lost: Optional[Callable[[LostEvent], object]] = None):
        if params is None:
            params = Params()
        if not isinstance(params, Params):
            raise TypeError(f"params must be a fantrack.Params, got {type(params).__name__}")
        if on_lost is not None and not callable(on_lost):
            raise TypeError(f"on_lost must be callable or None, got {type(on_lost).__name__}")
        self.params = params
        self.on_lost = on_lost
        self._names_arg = names
        self._started = False

    # ------------------------------------------------------------------ setup
    def start(self, frames, init):
        """Begin with the hand-placed points.

        Parameters
        ----------
        frames : ndarray or sequence of ndarray
            The frame (H, W) or (H, W, 3) where ``init`` has shape (J, 2), or
            the three frames 0-2 where it has shape (3, J, 2).
        init : array_like, shape (J, 2) or (3, J, 2)
            Hand-placed (x, y) positions.

        Returns
        -------
        points : ndarray, shape (J, 2)
            Positions in the last start frame.
        status : ndarray of int8, shape (J,)
        """
        init_arr = as_points(init, "init")
        if init_arr.ndim == 2:
            init_arr = init_arr[None]
            frame_list = _one_or_list(frames, 1)
        elif init_arr.ndim == 3 and init_arr.shape[0] == 3:
            frame_list = _one_or_list(frames, 3)
        else:
            raise ValueError(f"init must have shape (J, 2) or (3, J, 2), got {init_arr.shape}")
        n_points = init_arr.shape[1]
        if n_points == 0:
            raise ValueError("init holds no points; give at least one (x, y)")
        self.names = _check_names(self._names_arg, n_points)
        grey = [as_gray_frame(f, f"frame {i}") for i, f in enumerate(frame_list)]
        self._shape = grey[0].shape
        self._dtype = _common_dtype(grey[0])
        p = self.params
        if 2 * p.u + 1 > self._shape[1] or 2 * p.v + 1 > self._shape[0]:
            raise ValueError(
                f"the {2 * p.u + 1}x{2 * p.v + 1} window (u={p.u}, v={p.v}) is larger than "
                f"the {self._shape[1]}x{self._shape[0]} frames")
        for i, g in enumerate(grey):
            self._check_frame(g, i)
        height, width = self._shape
        for t, pts in enumerate(init_arr):
            for j, (x, y) in enumerate(pts):
                if not (p.u <= x <= width - 1 - p.u and p.v <= y <= height - 1 - p.v):
                    raise ValueError(
                        f"init point {self.names[j]!r} in frame {t} at ({x:g}, {y:g}) is too close "
                        f"to the border or outside the {width}x{height} frame: its window needs "
                        f"x in [{p.u}, {width - 1 - p.u}] and y in [{p.v}, {height - 1 - p.v}]")
        grey = [g.astype(self._dtype, copy=False) for g in grey]
        self._sigma = (float(p.presmooth) if p.presmooth is not None
                       else prefilter.auto_sigma(grey[-1], init_arr[-1], p.u, p.v))
        self._frame = self._matched(grey[-1])
        self._grey = grey[-1]
        n_start = len(init_arr)
        self._points, self._track, self._status, self._phi, self._score = [], [], [], [], []
        self._nsets = []
        for t in range(n_start):
            self._append_frame(init_arr[t], init_arr[t], np.full(n_points, Status.MANUAL),
                               np.full(n_points, np.nan), np.full(n_points, np.nan),
                               [None] * n_points)
        last = init_arr[-1]
        templates = np.stack([self._cut(self._frame, point) for point in last])
        self._windows = _Windows(templates, templates.copy(),
                                 np.array([self._cut_offset(point) for point in last]))
        self._states = [_PointState(j, self._windows) for j in range(n_points)]
        self._pending_smooth = []  # (point index, frame index of a manual point)
        self._kernel_settings = step_settings(p)
        self._started = True
        return self._points[-1].copy(), self._status[-1].copy()

    # ----------------------------------------------------------------- update
    def update(self, frame):
        """Track every active point into the next frame.

        Parameters
        ----------
        frame : ndarray, shape (H, W) or (H, W, 3)

        Returns
        -------
        points : ndarray, shape (J, 2)
            (x, y) per point in this frame; NaN where it has none.
        status : ndarray of int8, shape (J,)
        """
        if not self._started:
            raise RuntimeError("call start(frames, init) before update(frame)")
        index = len(self._points)
        grey = as_gray_frame(frame, f"frame {index}")
        self._check_frame(grey, index)
        grey = grey.astype(self._dtype, copy=False)
        cur = self._matched(grey)
        n_points = len(self._states)
        reported = np.full((n_points, 2), np.nan)
        tracked = np.full((n_points, 2), np.nan)
        status = np.empty(n_points, dtype=np.int8)
        phi = np.full(n_points, np.nan)
        score = np.full(n_points, np.nan)
        nsets = [None] * n_points
        active = [j for j, state in enumerate(self._states) if state.active]
        # The common case, a match for every point, runs for all points at
        # once; points without one go through the step-by-step path below.
        done = set()
        if self.params.backend == "compiled" and active:
            done = self._step_batch(active, cur, (status, tracked, reported, phi, score, nsets))
        for j, state in enumerate(self._states):
            if j in done:
                continue
            if not state.active:
                status[j] = self._status[-1][j]  # LOST or OUT_OF_FRAME persist
                continue
            out = self._step_point(j, state, cur, grey, index)
            status[j], tracked[j], reported[j], phi[j], score[j], nsets[j] = out
        self._append_frame(tracked, reported, status, phi, score, nsets)
        self._frame, self._grey = cur, grey
        self._run_due_smoothing(final=False)
        return self._points[-1].copy(), self._status[-1].copy()

    def result(self) -> Result:
        """All frames so far as a :class:`Result` (pending smoothing is applied)."""
        if not self._started:
            raise RuntimeError("call start(frames, init) before result()")
        self._run_due_smoothing(final=True)
        return Result(points=np.array(self._points), status=np.array(self._status, dtype=np.int8),
                      phi=np.array(self._phi), score=np.array(self._score),
                      names=self.names, params=self.params.replace(presmooth=self._sigma))

    # -------------------------------------------------------------- internals
    def _matched(self, grey):
        """The frame as matching sees it: presmoothed, in the kernel's layout."""
        return kernel_frame(prefilter.smooth_frame(grey, self._sigma))

    def _check_frame(self, grey, index):
        if grey.shape != self._shape:
            raise ValueError(f"frame {index} has shape {grey.shape}, but the sequence started "
                             f"with {self._shape}; all frames must have one size")
        if _common_dtype(grey) != self._dtype:
            # Converting would truncate (uint16 -> uint8) or silently rescale.
            raise ValueError(f"frame {index} has dtype {grey.dtype}, but the sequence started "
                             f"with {self._dtype}; all frames must have one pixel type")

    def _append_frame(self, tracked, reported, status, phi, score, nsets):
        self._track.append(np.asarray(tracked, dtype=np.float64))
        self._points.append(np.asarray(reported, dtype=np.float64))
        self._status.append(np.asarray(status, dtype=np.int8))
        self._phi.append(np.asarray(phi, dtype=np.float64))
        self._score.append(np.asarray(score, dtype=np.float64))
        self._nsets.append(nsets)
        # Smoothing reaches back at most 2 * smooth_window frames (a manual
        # point's window is smoothed once its later half exists): older N-sets
        # are dropped so that memory grows only by the result arrays.
        old = len(self._nsets) - 2 * self.params.smooth_window - 2
        if old >= 0:
            self._nsets[old] = None

    def _history(self, j):
        """The point's last (up to) three tracking positions, oldest first."""
        rows = self._track[-3:]
        hist = np.array([r[j] for r in rows])
        # Positions before a point's own start are not motion history.
        return hist[~np.isnan(hist[:, 0])]

    def _cut(self, frame, point):
        """The window the point is matched with: centred exactly on it when
        tracking sub-pixel positions, else on its nearest pixel."""
        p = self.params
        where = point if p.subpixel == "track" else _round_xy(point)
        return cut_template(frame, where, p.u, p.v, p.backend)

    def _cut_offset(self, point):
        """``point`` less the centre of the window :meth:`_cut` cuts for it (x, y)."""
        if self.params.subpixel == "track":
            return np.zeros(2)
        return np.asarray(point, dtype=np.float64) - _round_xy(point)

    def _search(self, hist, template, cur):
        """Predict, lay out the fan, score it, keep the N-set: a :class:`_Found`."""
        p = self.params
        p_vel, p_acc, m = motion.predict(hist)
        p_k = hist[-1]
        speed = math.hypot(*(hist[-1] - hist[-2])) if len(hist) >= 2 else 0.0
        beta = motion.vertex_angle(speed, p.v_max, p.beta_min, p.beta_max)
        if len(hist) >= 2:
            radius = motion.search_radius(p_k, p_vel, p_acc, m, p.v_max, p.r_min)
        else:
            # One position: the speed is unknown, not zero, so search as far
            # as any point may move.
            radius = p.v_max
        geometry = (p_k, m, beta, radius)
        if p.backend == "compiled":
            n_region, phi_max, cands, cphi, neigh = self._search_compiled(template, cur, geometry)
        else:
            n_region, phi_max, cands, cphi, neigh = self._search_reference(template, cur, geometry)
        n = adaptive_count(phi_max, p.theta, p.n_max) if len(cands) else 0
        return _Found(p_vel, p_acc, m, geometry, n_region, phi_max, cands[:n], cphi[:n], neigh[:n])

    def _search_compiled(self, template, cur, geometry):
        """The whole search of one point in one kernel call (fantrack._ncc.search_fan)."""
        p = self.params
        bounds = motion.fan_bounds(*geometry, self._shape, p.u, p.v)
        top_xy = np.empty((p.n_max, 2), dtype=np.intp)
        top_phi = np.empty(p.n_max)
        neigh = np.empty((p.n_max, 4))
        n_region, n_above, phi_max = _ncc.search_fan(template, cur, *bounds, p.threshold,
                                                     top_xy, top_phi, neigh)
        kept = min(n_above, p.n_max)
        return n_region, phi_max, top_xy[:kept], top_phi[:kept], neigh[:kept]

    def _search_reference(self, template, cur, geometry):
        """The same search in plain NumPy, step by step (``backend='numpy'``)."""
        p = self.params
        region = motion.fan_region(*geometry, self._shape, p.u, p.v)
        phi = phi_patch(template, cur, region, p.backend) if len(region) else np.empty(0)
        cands, cphi = select_candidates(region, phi, p.threshold, p.theta, p.n_max)
        neighbours = (cands[:, None, :] + _NEIGHBOURS).reshape(-1, 2)
        values = np.full(len(neighbours), np.nan)
        ok = window_inside(neighbours, self._shape, p.u, p.v)
        if np.any(ok):
            values[ok] = phi_patch(template, cur, np.ascontiguousarray(neighbours[ok]), p.backend)
        phi_max = float(phi.max()) if len(phi) else -np.inf
        return len(region), phi_max, cands, cphi, values.reshape(-1, 4)

    def _nset_rows(self, hist, found):
        """Refine and score the candidates: an (n, 6) N-set, see the _TX.. columns."""
        p = self.params
        cands = found.cands.astype(np.float64)
        if p.subpixel == "off":
            refined = cands
        else:
            values = found.neigh.reshape(-1, 2, 2)          # (candidate, axis, side)
            refined = cands + parabola_offset(values[:, :, 0], found.cphi[:, None],
                                              values[:, :, 1])
        use = refined if p.subpixel == "track" else cands
        p_k = hist[-1]
        p_km1 = hist[-2] if len(hist) >= 2 else p_k
        f = evaluate(p_km1, p_k, use, found.cphi, p.w1, p.w2, p.w3, p.speed_scale)
        shown = use if p.subpixel == "off" else refined
        return np.column_stack([use, shown, found.cphi, f])

    def _step_batch(self, active, cur, frame_out):
        """Search, choose, anchor and re-cut the window of the points in
        ``active`` together, in one kernel call (fantrack._ncc.step_points).

        Writes the outcome of each point that found candidates and kept its
        match into ``frame_out`` (the frame's status, tracked, reported, phi,
        score and N-set arrays, indexed by point), as :meth:`_step_point`
        would, and returns their indices; the others are left to it
        (correction, asking).
        """
        p = self.params
        every = len(active) == len(self._states)
        idx = slice(None) if every else np.array(active)
        hist = np.stack([row[idx] for row in self._track[-3:]], axis=1)   # (A, m, 2)
        if np.isnan(hist).any():
            return set()
        win = self._windows
        templates = win.templates if every else win.templates[idx]
        anchors = win.anchors if every else win.anchors[idx]
        offsets = win.anchor_offsets if every else win.anchor_offsets[idx]
        n = len(active)
        rows = np.empty((n, p.n_max, 6))
        n_keep = np.empty(n, dtype=np.intp)
        best = np.empty(n, dtype=np.intp)
        fresh = np.empty_like(templates)
        _ncc.step_points(templates, anchors, offsets, cur, hist, self._kernel_settings,
                         p.anchor_radius, _SUBPIXEL_CODES[p.subpixel], rows, n_keep, best,
                         fresh)
        ok = n_keep > 0
        if p.fb_tolerance > 0:
            for a in np.flatnonzero(ok):
                ok[a] = self._consistent(fresh[a], hist[a, -1])
        kept = np.flatnonzero(ok)
        points = np.asarray(active)[kept]
        win.templates[points] = self._updated_template(win.templates[points], fresh[kept])
        chosen = rows[kept, best[kept]]
        status, tracked, reported, phi, score, nsets = frame_out
        status[points] = Status.TRACKED
        tracked[points] = chosen[:, 0:2]
        reported[points] = chosen[:, 2:4]
        phi[points] = chosen[:, _PHI]
        score[points] = chosen[:, _SCORE]
        for a, j in zip(kept.tolist(), points.tolist()):
            st = self._states[j]
            st.nset, st.chosen_row, st.n_predicted = rows[a, :n_keep[a]], int(best[a]), 0
            nsets[j] = st.nset
        return set(points.tolist())

    def _step_point(self, j, state, cur, grey, index):
        """One point's step, one stage at a time: search, correction, choice,
        anchor, or asking (``cur``: the frame as matched; ``grey``: as given)."""
        hist = self._history(j)
        found = self._search(hist, state.template, cur)
        best_phi = found.phi_max

        if len(found.cands) == 0 and state.nset is not None:
            corrected, alt_phi = self._correct(j, state, hist, cur)
            best_phi = max(best_phi, alt_phi)
            if corrected is not None:
                hist, found = corrected

        if len(found.cands):
            rows = self._nset_rows(hist, found)
            best = int(np.argmax(rows[:, _SCORE]))
            self._anchor(state, rows, best, cur)
            row = rows[best]
            fresh = self._cut(cur, row[[_TX, _TY]])
            if self._consistent(fresh, hist[-1]):
                state.template = self._updated_template(state.template, fresh)
                state.nset, state.chosen_row = rows, best
                state.n_predicted = 0
                return (Status.TRACKED, row[[_TX, _TY]], row[[_RX, _RY]],
                        row[_PHI], row[_SCORE], rows)
            # Matched forward but not back: treat as no match at all.
            best_phi = min(best_phi, float(row[_PHI]))
        return self._lost(j, state, cur, grey, index, found, best_phi)

    def _consistent(self, fresh, previous):
        """Forward-backward check: the new window, searched for in the previous
        frame within ``fb_tolerance`` + 1 px of the previous position, must be
        found within ``fb_tolerance`` px of it. 0 turns the check off."""
        p = self.params
        if p.fb_tolerance <= 0:
            return True
        r = int(math.ceil(p.fb_tolerance)) + 1
        region = motion.fan_region(previous, previous, 360.0, r, self._shape, p.u, p.v)
        if len(region) == 0:
            return True
        phi = phi_patch(fresh, self._frame, region, p.backend)
        back = region[int(np.argmax(phi))]
        return math.hypot(back[0] - previous[0], back[1] - previous[1]) <= p.fb_tolerance

    def _anchor(self, state, rows, best, cur):
        """Drift correction: pull the chosen point onto where the anchor window
        (cut where a person last placed the point) matches, if it matches well
        and nearby. Frame-to-frame matching alone lets small errors add up."""
        p = self.params
        if p.anchor_threshold >= 1.0:
            return
        point = rows[best, [_TX, _TY]]
        r = p.anchor_radius
        if p.backend == "compiled":
            spot, fine = np.empty((1, 2)), np.empty((1, 2))
            taken = np.empty(1, dtype=np.int8)
            _ncc.anchor_pull(state.anchor[None], cur, point[None], r, p.anchor_threshold,
                             p.subpixel != "off", spot, fine, taken)
            if taken[0]:
                self._take_anchor(state, rows, best, spot[0], fine[0])
            return
        # The NumPy backend: the same steps spelled out (the kernel's reference).
        cx, cy = _round_xy(point)
        height, width = self._shape
        if not (p.u + r <= cx <= width - 1 - p.u - r and p.v + r <= cy <= height - 1 - p.v - r):
            return
        grid = _offsets(r) + np.array([cx, cy], dtype=np.intp)
        phi = phi_patch(state.anchor, cur, grid, "numpy").reshape(2 * r + 1, 2 * r + 1)
        k = int(np.argmax(phi))
        iy, ix = divmod(k, 2 * r + 1)
        peak = float(phi[iy, ix])
        if peak < p.anchor_threshold:
            return
        found = (float(cx + ix - r), float(cy + iy - r))
        fine = found
        if p.subpixel != "off" and 0 < ix < 2 * r and 0 < iy < 2 * r:
            fine = (found[0] + float(parabola_offset(phi[iy, ix - 1], peak, phi[iy, ix + 1])),
                    found[1] + float(parabola_offset(phi[iy - 1, ix], peak, phi[iy + 1, ix])))
        if math.hypot(fine[0] - point[0], fine[1] - point[1]) > r:
            return
        self._take_anchor(state, rows, best, found, fine)

    def _take_anchor(self, state, rows, best, spot, fine):
        """Move N-set row ``best`` to the anchor's match: pixel ``spot``, refined ``fine``."""
        p = self.params
        tracked = fine if p.subpixel == "track" else spot
        rows[best, [_TX, _TY]] = tracked
        if p.subpixel == "report":
            # The anchor's match locates its centre pixel; the placed point
            # lay a fraction of a pixel off it.
            fine = np.add(fine, state.anchor_offset)
        rows[best, [_RX, _RY]] = fine if p.subpixel != "off" else tracked

    def _updated_template(self, template, fresh):
        """The window matched next: ``fresh``, the new frame's window at the
        point, blended with the old one by ``template_blend`` (1 replaces it)."""
        a = self.params.template_blend
        return fresh if a >= 1.0 else (1.0 - a) * template + a * fresh

    def _correct(self, j, state, hist, cur):
        """SPEC D: retry from the other members of the previous N-set, nearest first.

        A point with an N-set was tracked into the previous frame, so its
        template frame is that frame, the one the N-set belongs to. Returns
        ((history, search results) or None, best Phi seen).
        """
        nset = state.nset
        chosen = nset[state.chosen_row, [_TX, _TY]]
        others = [r for r in range(len(nset)) if r != state.chosen_row]
        others.sort(key=lambda r: math.hypot(*(nset[r, [_TX, _TY]] - chosen)))
        best_phi = -np.inf
        for r in others:
            alt = nset[r, [_TX, _TY]]
            alt_hist = hist.copy()
            alt_hist[-1] = alt
            alt_template = self._cut(self._frame, alt)
            found = self._search(alt_hist, alt_template, cur)
            best_phi = max(best_phi, found.phi_max)
            if len(found.cands):
                k = len(self._points) - 1
                self._track[k][j] = alt
                self._points[k][j] = nset[r, [_RX, _RY]]
                self._status[k][j] = Status.CORRECTED
                self._phi[k][j] = nset[r, _PHI]
                self._score[k][j] = nset[r, _SCORE]
                state.template = alt_template
                return (alt_hist, found), best_phi
        return None, best_phi

    def _lost(self, j, state, cur, grey, index, found, best_phi):
        p = self.params
        nan2 = np.array([np.nan, np.nan])
        height, width = self._shape
        m = found.m
        leaving = found.n_region == 0 or not (p.u <= m[0] <= width - 1 - p.u
                                              and p.v <= m[1] <= height - 1 - p.v)
        if leaving:
            state.active = False
            return Status.OUT_OF_FRAME, nan2, nan2, np.nan, np.nan, None
        event = LostEvent(frame_index=index, point_name=self.names[j], point_index=j,
                          p_velocity=found.p_vel, p_acceleration=found.p_acc, prediction=m,
                          region=motion.fan_region(*found.geometry, self._shape, p.u, p.v),
                          best_phi=float(best_phi) if np.isfinite(best_phi) else np.nan,
                          previous_frame=self._grey, frame=grey)
        answer = self.on_lost(event) if self.on_lost is not None else None
        if answer is not None:
            point = self._check_answer(answer, event)
            state.template = state.anchor = self._cut(cur, point)
            state.anchor_offset = self._cut_offset(point)
            state.nset, state.chosen_row, state.n_predicted = None, None, 0
            self._pending_smooth.append((j, index))
            return Status.MANUAL, point, point, np.nan, np.nan, None
        if p.policy == "raise":
            raise TrackingLost(event)
        if p.policy == "predict" and state.n_predicted < p.lost_after:
            state.n_predicted += 1
            state.nset, state.chosen_row = None, None
            return Status.PREDICTED, m, m, np.nan, np.nan, None
        state.active = False
        return Status.LOST, nan2, nan2, np.nan, np.nan, None

    def _check_answer(self, answer, event):
        p = self.params
        try:
            point = np.asarray(answer, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise TypeError(f"on_lost must return an (x, y) pair or None, got {answer!r}") from None
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"on_lost must return a finite (x, y) pair or None, got {answer!r}")
        height, width = self._shape
        x, y = point
        if not (p.u <= x <= width - 1 - p.u and p.v <= y <= height - 1 - p.v):
            raise ValueError(
                f"on_lost returned ({x:g}, {y:g}) for point {event.point_name!r} in frame "
                f"{event.frame_index}: its window leaves the frame; x must be in "
                f"[{p.u}, {width - 1 - p.u}] and y in [{p.v}, {height - 1 - p.v}]")
        return point

    def _run_due_smoothing(self, final):
        """Smooth around manual points whose window of later frames is complete."""
        w = self.params.smooth_window
        last = len(self._points) - 1
        due = [(j, m) for j, m in self._pending_smooth if final or m + w <= last]
        if not due:
            return
        self._pending_smooth = [e for e in self._pending_smooth if e not in due]
        if w == 0:
            return
        for j, m in due:
            self._smooth_point(j, max(0, m - w), min(last, m + w) + 1)

    def _smooth_point(self, j, start, stop):
        p = self.params
        traj = np.array([self._track[t][j] for t in range(start, stop)])
        fixed = np.array([self._status[t][j] == Status.MANUAL for t in range(start, stop)])
        alternatives = []
        for t in range(start, stop):
            ns = self._nsets[t][j] if self._nsets[t] is not None else None
            alternatives.append(np.empty((0, 2)) if ns is None else ns[:, [_TX, _TY]])
        smoothed, swapped = smooth_trajectory(traj, alternatives, fixed, 0, len(traj),
                                              p.smooth_w1, p.smooth_w2, p.speed_scale)
        last = len(self._points) - 1
        for i in swapped:
            t = start + i
            ns = self._nsets[t][j]
            row = int(np.argmin(np.hypot(*(ns[:, [_TX, _TY]] - smoothed[i]).T)))
            self._track[t][j] = ns[row, [_TX, _TY]]
            self._points[t][j] = ns[row, [_RX, _RY]]
            self._phi[t][j] = ns[row, _PHI]
            self._score[t][j] = ns[row, _SCORE]
            if t == last:
                # The template follows the point it now stands for.
                state = self._states[j]
                state.chosen_row = row
                if self._status[t][j] in (Status.TRACKED, Status.CORRECTED):
                    state.template = self._cut(self._frame, ns[row, [_TX, _TY]])


def track(frames, init, *, params=None, names=None, on_lost=None, progress=None) -> Result:
    """Track hand-placed points through a whole sequence.

    Parameters
    ----------
    frames : ndarray or iterable
        A (T, H, W) greyscale or (T, H, W, 3) colour (BGR) array, or any
        iterable of 2-D or colour frames, consumed one at a time.
    init : array_like, shape (J, 2) or (3, J, 2)
        (x, y) of each point in frame 0, or in frames 0, 1 and 2.
    params : Params, optional
    names : sequence of str, optional
    on_lost : callable, optional
        See :class:`Tracker`.
    progress : callable, optional
        Called as ``progress(frames_done)`` after each frame.

    Returns
    -------
    Result
    """
    tracker = Tracker(params=params, names=names, on_lost=on_lost)
    init_arr = as_points(init, "init")
    n_start = 3 if init_arr.ndim == 3 else 1
    if isinstance(frames, np.ndarray):
        if frames.ndim not in (3, 4):
            raise ValueError(f"frames must be a (T, H, W) or (T, H, W, 3) array, got shape "
                             f"{frames.shape}")
        if not np.issubdtype(frames.dtype, np.number) or frames.dtype == bool:
            raise TypeError(f"frames must be a real-valued image array, got dtype {frames.dtype}")
        if len(frames) <= n_start:
            raise ValueError(f"frames holds {len(frames)} frame(s); tracking from {n_start} "
                             f"initial frame(s) needs at least {n_start + 1}")
    try:
        iterator = iter(frames)
    except TypeError:
        raise TypeError(f"frames must be an array or an iterable of frames, got "
                        f"{type(frames).__name__}") from None
    first = []
    for frame in iterator:
        first.append(frame)
        if len(first) == n_start:
            break
    if len(first) < n_start:
        raise ValueError(f"frames holds {len(first)} frame(s); tracking from {n_start} "
                         f"initial frame(s) needs at least {n_start + 1}")
    tracker.start(first, init_arr)
    del first
    done = n_start
    for frame in iterator:
        tracker.update(frame)
        done += 1
        if progress is not None:
            progress(done)
    if done == n_start:
        raise ValueError(f"frames holds {n_start} frame(s); tracking from {n_start} initial "
                         f"frame(s) needs at least {n_start + 1}")
    return tracker.result()


def step_settings(params):
    """The ``settings`` array ``fantrack._ncc.step_points`` takes, from a :class:`Params`."""
    p = params
    return np.array([p.threshold, p.theta, p.v_max, p.beta_min, p.beta_max, p.r_min, p.w1, p.w2,
                     p.w3, p.speed_scale, p.anchor_threshold], dtype=np.float64)


def _round_xy(p):
    return (int(round(float(p[0]))), int(round(float(p[1]))))


def _common_dtype(grey):
    return grey.dtype if grey.dtype in (np.uint8, np.uint16) else np.float64


def _one_or_list(frames, count):
    """The start frames as a list, whether given as one frame or a sequence."""
    if isinstance(frames, np.ndarray):
        if count == 1 and (frames.ndim == 2 or (frames.ndim == 3 and frames.shape[-1] in (3, 4)
                                                  and frames.shape[0] != 1)):
            return [frames]
        out = list(frames)
    elif isinstance(frames, (list, tuple)):
        out = list(frames)
    else:
        raise TypeError(f"frames must be an array or a list of frames, got {type(frames).__name__}")
    if len(out) != count:
        raise ValueError(f"init asks for {count} start frame(s) but {len(out)} were given")
    return out


def _check_names(names, n_points):
    if names is None:
        return JOINT_NAMES if n_points == len(JOINT_NAMES) else tuple(f"p{j}" for j in range(n_points))
    if isinstance(names, str):
        raise TypeError("names must be a sequence of strings, not one string")
    names = tuple(names)
    if len(names) != n_points:
        raise ValueError(f"names has {len(names)} entries but init has {n_points} points")
    for n in names:
        if not isinstance(n, str) or not n.strip():
            raise TypeError(f"every name must be a non-empty string, got {n!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"names must be unique, got {names!r}")
    return names
