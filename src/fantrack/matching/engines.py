"""Matching points into a frame: one interface, a compiled and a reference engine.

A :class:`Matcher` does everything the tracker asks of pixels: a whole frame's
step for many points (:meth:`Matcher.step`), the windows points are matched
with (:meth:`Matcher.cut`) and the forward-backward check
(:meth:`Matcher.consistent`). :class:`CompiledMatcher` runs the compiled kernel
(``fantrack._step``, ``fantrack._lean``, ...); :class:`ReferenceMatcher` the plain NumPy reading in
``fantrack.matching._numpy_kernel`` and nothing compiled. :func:`make_matcher` picks one
from ``Params.backend``, once per tracking run.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fantrack import _config, _frames, _lean, _step, _wide
from fantrack.method import motion
from fantrack.matching import threads
from fantrack.method.confidence import COEFFICIENTS, point_confidence
from fantrack.record import PHI, RX, RY, SCORE, TX, TY, FrameRecord, NSets
from fantrack.matching._numpy_kernel import (cut_patch_reference, ncc_map_reference, ncc_patch_reference,
                         step_point_reference)
from fantrack.params import Params
from fantrack.method.references import context_bank, reference_bank
from fantrack.method.similarity import cut_template, ncc_map, phi_patch
from fantrack.status import Status

__all__ = ["StepOutcome", "Matcher", "CompiledMatcher", "ReferenceMatcher", "make_matcher"]


class StepOutcome(NamedTuple):
    """What one frame step found for A points.

    Attributes
    ----------
    rows : ndarray, shape (A, n_max, 6)
        N-set rows (columns: see ``fantrack.tracking.history``); only the first
        ``n_keep[a]`` of point a are set.
    n_keep : ndarray of intp, shape (A,)
        Candidates kept (0: no pixel had Phi above the threshold).
    best : ndarray of intp, shape (A,)
        The chosen row, -1 where n_keep is 0.
    fresh : ndarray, shape (A, 2v+1, 2u+1)
        The window at the chosen tracking position (where n_keep > 0).
    n_region : ndarray of intp, shape (A,)
        Pixels in each point's fan.
    phi_max : ndarray, shape (A,)
        Highest Phi in each fan, -inf when it is empty.
    reference_phi : ndarray, shape (A,)
        Best NCC of a point's reference windows against ``fresh`` (NaN where
        n_keep is 0).
    tracked, reported : ndarray, shape (A, 2)
        The chosen row's tracking and reported (x, y); NaN where n_keep is 0.
    phi, score : ndarray, shape (A,)
        The chosen row's Phi and F; NaN where n_keep is 0.
    confidence : ndarray, shape (A,)
        ``confidence.point_confidence`` of the chosen match; NaN where n_keep is 0.
    near_edge : ndarray of bool, shape (A,)
        The chosen tracking position lies within 1 px of the border of where
        windows fit (``motion.leaving_frame`` looks at those only).

    Examples
    --------
    >>> from fantrack import Params
    >>> f = np.zeros((20, 20)); f[8:11, 8:11] = [[1, 2, 1], [2, 5, 2], [1, 2, 1]]
    >>> w = f[None, 8:11, 8:11]
    >>> out = make_matcher(Params(u=1, v=1)).step(w, w, np.zeros((1, 2)), w[None], f,
    ...                                           np.array([[(9.0, 9.0)]]))
    >>> out.n_keep.tolist(), out.nset(0).shape
    ([1], (1, 6))
    """

    rows: np.ndarray
    n_keep: np.ndarray
    best: np.ndarray
    fresh: np.ndarray
    n_region: np.ndarray
    phi_max: np.ndarray
    reference_phi: np.ndarray
    tracked: np.ndarray
    reported: np.ndarray
    phi: np.ndarray
    score: np.ndarray
    confidence: np.ndarray
    near_edge: np.ndarray

    @classmethod
    def blank(cls, n, n_max, window_shape, _empty=np.empty, _intp=np.intp, _bool=np.bool_):
        """Arrays for A = ``n`` points, to be written by a step."""
        # (Every frame makes one: names bound once, no lookups.)
        e = _empty
        return cls(e((n, n_max, 6)), e(n, _intp), e(n, _intp), e((n, *window_shape)),
                   e(n, _intp), e(n), e(n), e((n, 2)), e((n, 2)), e(n), e(n), e(n), e(n, _bool))

    def kernel_arrays(self):
        """The fields as ``_step.step_points`` writes them, by its argument names
        (``near_edge`` as uint8)."""
        arrays = self._asdict()
        arrays["near_edge"] = self.near_edge.view(np.uint8)
        return arrays

    def nsets(self, rows=None):
        """The N-sets of points ``rows`` as a list, None for a point that kept
        no candidate; of every point when ``rows`` is None, as an
        :class:`~fantrack.tracking.history.NSets` (made when read)."""
        if rows is None:
            return NSets(self.rows, self.n_keep)
        keep = self.n_keep.tolist()
        return [self.rows[a, :keep[a]] if keep[a] else None for a in rows.tolist()]

    def nset(self, a):
        """Point a's N-set, shape (n_keep[a], 6)."""
        return self.rows[a, :self.n_keep[a]]


class Matcher:
    """The pixel work of tracking with fixed :class:`~fantrack.Params`.

    Subclasses implement :meth:`step`, :meth:`phi`, :meth:`ncc_map` and :meth:`_cut_at`.

    Parameters
    ----------
    params : Params

    Examples
    --------
    >>> from fantrack import Params
    >>> matcher = make_matcher(Params(u=1, v=1, subpixel="report"))
    >>> window, offset = matcher.cut(np.arange(100.0).reshape(10, 10), (4.3, 5.0))
    >>> window[1].tolist(), offset.round(6).tolist()
    ([53.0, 54.0, 55.0], [0.3, 0.0])
    """

    def __init__(self, params: Params):
        self.params = params

    def step(self, templates, anchors, anchor_offsets, references, frame, history, depth=None,
             searched=None, earlier=None) -> StepOutcome:
        """Predict, search, choose, anchor and re-cut the window of A points.

        Parameters
        ----------
        templates, anchors : ndarray, shape (A, 2v+1, 2u+1)
        anchor_offsets : ndarray, shape (A, 2)
        references : ndarray, shape (A, K, 2v+1, 2u+1)
            Each point's reference windows (``fantrack.method.references``).
        frame : ndarray, shape (H, W)
            A frame in the kernel's layout (``similarity.kernel_frame``).
        history : ndarray, shape (A, m, 2), m = 1..3
            Each point's last tracking positions (x, y), oldest first.
        depth : ndarray of int, shape (A,), optional
            How many of them (the last, 1..m) are each point's motion history;
            all m when None.
        searched : ndarray of bool, shape (A,), optional
            The points to search (all when None); the others get nothing
            (n_keep 0) and their history is not read.
        earlier : tuple, optional
            The windows where a person placed each point before its anchor:
            ``(anchors, offsets, counts)`` of shapes (A, E, 2v+1, 2u+1),
            (A, E, 2) and (A,), point a's in its first ``counts[a]`` slots
            (``PointStates.earlier``). The anchor pull takes the best match of
            the anchor and these, with that window's offset.
        """
        raise NotImplementedError

    def lean_step(self, n_points):
        """A ``_lean.LeanStep`` for a tracker of ``n_points`` points: its common
        frames in one compiled call; None where this engine has none (the
        tracker then takes every frame through :meth:`step`)."""
        return None

    def phi(self, template, frame, pixels):
        """NCC of ``template`` at integer (x, y) ``pixels`` (K, 2) whose windows fit."""
        raise NotImplementedError

    def ncc_map(self, references, box):
        """The best NCC of any of ``references`` (K, h, w) at every h x w window
        of ``box`` (H, W): (H - h + 1, W - w + 1), 0 where a window or a
        reference is flat (``similarity.ncc_map``); the wide searches'."""
        raise NotImplementedError

    #: The wide search's refinement of its coarse peaks in one call
    #: (``_wide.refine_coarse_peaks``'s arguments and result), or None where
    #: this engine has none: ``fantrack.tracking.reacquire`` then refines
    #: them with :meth:`ncc_map`.
    refine_coarse_peaks = None

    def _cut_at(self, frame, x, y):
        raise NotImplementedError

    def cut(self, frame, point):
        """The window a point at (x, y) is matched with, and the point's offset from its centre.

        Centred exactly on the point when tracking sub-pixel positions, else on
        its nearest pixel; the offset (x, y) is then what the anchor's match
        adds back.

        Returns
        -------
        window : ndarray, shape (2v+1, 2u+1)
        offset : ndarray, shape (2,)
        """
        point = np.asarray(point, dtype=np.float64)
        where = point if self.params.subpixel == "track" else np.rint(point)
        return self._cut_at(frame, float(where[0]), float(where[1])), point - where

    def placed_windows(self, frame, point, contexts=True):
        """What a point placed by hand at (x, y) is matched and judged with.

        ``contexts=False`` leaves out the contexts (None), to be made later
        from the window's centre (``point - offset``) with :func:`context_of`.

        Returns
        -------
        window : ndarray, shape (2v+1, 2u+1)
            Its first template and anchor (:meth:`cut`).
        offset : ndarray, shape (2,)
            The point less the window's centre.
        references : ndarray, shape (K, 2v+1, 2u+1)
            ``window`` and its rotated copies (``fantrack.method.references``).
        contexts : ndarray, shape (K, 4v+1, 4u+1)
            The wider neighbourhood alike, for coarse searches.
        """
        window, offset = self.cut(frame, point)
        centre = np.asarray(point) - offset
        return (window, offset, reference_bank(frame, window, centre),
                self.context_of(frame, centre) if contexts else None)

    def context_of(self, frame, centre):
        """The context (1, 4v+1, 4u+1) of a window centred at (x, y) ``centre``:
        unrotated (the coarse level of a wide search matches only it; the
        rotated references refine its peaks)."""
        return context_bank(frame, centre, self.params.u, self.params.v, rotations=())

    @property
    def reach(self):
        """How far (px, a square) from a point's last tracking position a
        frame step reads the frame: the fan (radius at most V_max) and its
        windows, the anchor's grid and windows around the (rounded) match, and
        the window cut at the refined point, with a pixel to spare."""
        p = self.params
        return math.ceil(p.v_max) + p.anchor_radius + max(p.u, p.v) + 4

    def consistent(self, fresh, previous_frame, previous_point):
        """Forward-backward check: ``fresh`` (the new frame's window at the chosen
        point), searched for in the previous frame within ``fb_tolerance`` + 1 px
        of the previous position, must be found within ``fb_tolerance`` px of it.
        Always true when ``fb_tolerance`` is 0."""
        p = self.params
        if p.fb_tolerance <= 0:
            return True
        r = int(math.ceil(p.fb_tolerance)) + 1
        region = motion.fan_region(previous_point, previous_point, 360.0, r,
                                   previous_frame.shape, p.u, p.v)
        if len(region) == 0:
            return True
        back = region[int(np.argmax(self.phi(fresh, previous_frame, region)))]
        return math.hypot(back[0] - previous_point[0], back[1] - previous_point[1]) \
            <= p.fb_tolerance


class CompiledMatcher(Matcher):
    """The kernel's engine: one ``_step.step_points`` call per frame step.

    Examples
    --------
    >>> from fantrack import Params
    >>> f = np.zeros((30, 30)); f[13:18, 16:21] = np.arange(25.0).reshape(5, 5) % 7
    >>> m = CompiledMatcher(Params(u=2, v=2))
    >>> window, _ = m.cut(f, (18, 15))
    >>> out = m.step(window[None], window[None], np.zeros((1, 2)), window[None, None], f,
    ...              np.array([[(16.0, 15.0), (18.0, 15.0)]]))
    >>> out.nset(0)[out.best[0], :2].tolist()
    [18.0, 15.0]
    """

    def __init__(self, params: Params):
        super().__init__(params)
        p = params
        self._config = _config.StepConfig(
            threshold=p.threshold, theta=p.theta, v_max=p.v_max, beta_min=p.beta_min,
            beta_max=p.beta_max, r_min=p.r_min, w1=p.w1, w2=p.w2, w3=p.w3, v0=p.speed_scale,
            anchor_threshold=p.anchor_threshold, n_max=p.n_max, anchor_radius=p.anchor_radius,
            subpixel=p.subpixel, confidence=COEFFICIENTS)
        self._n_max = p.n_max

    def step(self, templates, anchors, anchor_offsets, references, frame, history, depth=None,
             searched=None, earlier=None) -> StepOutcome:
        n = len(templates)
        # (Written out, not a loop: this runs every frame.)
        f64, contiguous = np.float64, np.ascontiguousarray
        templates = contiguous(templates, dtype=f64)
        history = contiguous(history, dtype=f64)
        depth, searched = _depth_and_searched(n, history, depth, searched)
        out = StepOutcome.blank(n, self._n_max, templates.shape[1:])
        # The outputs by position (StepOutcome's fields are step_points' output
        # parameters in order): quicker than kernel_arrays' keywords.
        _step.step_points(self._config, templates, contiguous(anchors, dtype=f64),
                         contiguous(anchor_offsets, dtype=f64),
                         contiguous(references, dtype=f64), contiguous(frame), history, depth,
                         searched.view(np.uint8), *out[:-1], out.near_edge.view(np.uint8),
                         threads.step_threads(n),
                         *(() if earlier is None else (contiguous(earlier[0], dtype=f64),
                                                       contiguous(earlier[1], dtype=f64),
                                                       contiguous(earlier[2], dtype=np.intp))))
        return out

    def lean_step(self, n_points):
        p = self.params
        return _lean.LeanStep(self._config, n_points, 2 * p.v + 1, 2 * p.u + 1, p.doubt_below,
                             int(Status.TRACKED), FrameRecord, NSets, StepOutcome)

    def phi(self, template, frame, pixels):
        return phi_patch(template, frame, pixels)

    def ncc_map(self, references, box):
        if threads.get_num_threads() > 1 and isinstance(box, np.ndarray) \
                and box.dtype == np.float32 and box.ndim == 2 and np.ndim(references) == 3 \
                and box.shape[0] - np.shape(references)[1] + 1 > _wide.TILE_ROWS:
            # (A box of several rows of tiles: shared among the threads, the same bits.)
            refs = np.ascontiguousarray(references, dtype=np.float64)
            out = np.empty((box.shape[0] - refs.shape[1] + 1,
                            max(box.shape[1] - refs.shape[2] + 1, 0)))
            if out.shape[1] > 0:
                _wide.ncc_map_bands(refs, np.ascontiguousarray(box), out, threads.search_threads())
                return out
        return ncc_map(references, box)

    def refine_coarse_peaks(self, *args):
        return _wide.refine_coarse_peaks(*args, threads.search_threads())

    def _cut_at(self, frame, x, y):
        return cut_template(frame, (x, y), self.params.u, self.params.v)


class ReferenceMatcher(Matcher):
    """The NumPy engine (``backend='numpy'``): ``fantrack.matching._numpy_kernel``, point by point.

    Examples
    --------
    It gives what the kernel gives, by other code:

    >>> from fantrack import Params, synthetic
    >>> seq, p = synthetic.runner(length=2, seed=0), Params()
    >>> window, offset = ReferenceMatcher(p).cut(seq.frames[0], seq.points[0, 0])
    >>> args = (window[None], window[None], offset[None], window[None, None], seq.frames[1],
    ...         seq.points[None, :1, 0])
    >>> ours, kernel = ReferenceMatcher(p).step(*args), CompiledMatcher(p).step(*args)
    >>> bool(np.allclose(ours.nset(0), kernel.nset(0))), bool(ours.best[0] == kernel.best[0])
    (True, True)
    """

    def step(self, templates, anchors, anchor_offsets, references, frame, history, depth=None,
             searched=None, earlier=None) -> StepOutcome:
        n = len(templates)
        history = np.asarray(history, dtype=np.float64)
        depth, searched = _depth_and_searched(n, history, depth, searched)
        out = StepOutcome.blank(n, self.params.n_max, np.shape(templates)[1:])
        out.rows[:] = np.nan
        out.fresh[:] = 0.0
        for a in range(n):
            if not searched[a]:
                out.n_keep[a], out.best[a], out.n_region[a] = 0, -1, 0
                out.phi_max[a], out.reference_phi[a] = -np.inf, np.nan
                continue
            before = () if earlier is None else tuple(
                zip(earlier[0][a, :earlier[2][a]], earlier[1][a, :earlier[2][a]]))
            found = step_point_reference(self.params, templates[a], anchors[a],
                                         anchor_offsets[a], references[a], frame,
                                         history[a, history.shape[1] - depth[a]:], before)
            k = len(found.rows)
            out.rows[a, :k] = found.rows
            out.n_keep[a], out.best[a] = k, found.best
            out.n_region[a], out.phi_max[a] = found.n_region, found.phi_max
            out.reference_phi[a] = found.reference_phi
            if found.fresh is not None:
                out.fresh[a] = found.fresh
        _chosen_fields(out, self.params.u, self.params.v, frame.shape)
        return out

    def phi(self, template, frame, pixels):
        return ncc_patch_reference(template, frame, pixels)

    def ncc_map(self, references, box):
        return ncc_map_reference(references, box)

    def _cut_at(self, frame, x, y):
        return cut_patch_reference(frame, x, y, self.params.u, self.params.v)


def _depth_and_searched(n, history, depth, searched, _defaults={}):
    """``Matcher.step``'s depth and searched as arrays: intp (n,), bool (n,);
    the defaults (all of the history, every point) kept read-only per size."""
    if depth is None or searched is None:
        key = (n, np.shape(history)[1])
        every = _defaults.get(key)
        if every is None:
            every = _defaults[key] = (np.full(n, key[1], np.intp), np.ones(n, bool))
            for a in every:
                a.flags.writeable = False
        depth = every[0] if depth is None else depth
        searched = every[1] if searched is None else searched
    return np.ascontiguousarray(depth, dtype=np.intp), np.ascontiguousarray(searched, dtype=bool)


def _chosen_fields(out, u, v, shape):
    """Fill ``out``'s per-point fields from its chosen rows, as the kernel does."""
    found = out.best >= 0
    chosen = out.rows[np.arange(len(out.best)), np.maximum(out.best, 0)]
    chosen[~found] = np.nan
    out.tracked[:] = chosen[:, TX:TY + 1]
    out.reported[:] = chosen[:, RX:RY + 1]
    out.phi[:] = chosen[:, PHI]
    out.score[:] = chosen[:, SCORE]
    with np.errstate(invalid="ignore"):
        out.confidence[:] = np.where(found, point_confidence(out.reference_phi, out.phi), np.nan)
        out.near_edge[:] = found & motion.near_border(out.tracked, shape, u, v)


def make_matcher(params: Params) -> Matcher:
    """The engine ``params.backend`` names: 'compiled' or 'numpy'.

    Examples
    --------
    >>> from fantrack import Params
    >>> type(make_matcher(Params(backend="numpy"))).__name__
    'ReferenceMatcher'
    """
    return ReferenceMatcher(params) if params.backend == "numpy" else CompiledMatcher(params)


def run_common_frames(lean, pts, tracked, frames, index, last_status, strayed, searches_due):
    """Settle a run of common frames in one compiled call with ``lean`` (a
    matcher's :meth:`Matcher.lean_step`): the records of the frames settled,
    the first k of ``frames``, as ``lean.run`` would settle them one by one
    (``fantrack._frames.run_frames``)."""
    return _frames.run_frames(lean, pts, tracked, frames, index, last_status, strayed,
                              searches_due)
