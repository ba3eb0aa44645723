"""The frame step in plain NumPy: the reference the compiled kernel is tested against.

Same definitions as ``fantrack._ncc``, written for clarity, not speed: each
window is cut out and correlated directly, without integral images, and each
stage of a point's step (prediction and fan, NCC, the N-set, sub-pixel
refinement, F, choice, anchor, the next window) is a call of its own. Nothing
here calls the compiled module, so the two implementations check each other.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fantrack.method import motion
from fantrack.method.candidates import select_candidates
from fantrack.method.evaluation import evaluate
from fantrack.method.subpixel import parabola_offset

# Same flatness rule as the kernel: a window whose values spread (centred
# standard deviation) less than this fraction of their mean level is flat.
FLAT_DEVIATION = 1e-12

# Left, right, up, down: the neighbours a parabola is fitted through.
NEIGHBOURS = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)], dtype=np.intp)

__all__ = ["is_flat", "ncc_reference", "ncc_patch_reference", "cut_patch_reference", "neighbour_phi",
           "anchor_pull_reference", "anchor_match_reference", "anchor_taken_reference",
           "window_ncc_reference", "best_reference_ncc", "ncc_map_reference", "PointStep",
           "step_point_reference", "peaks_reference"]


def is_flat(window):
    """Whether a window is flat: its centred spread is below FLAT_DEVIATION of
    its mean level (all values equal, or equal but for float64 rounding).

    Examples
    --------
    >>> is_flat(np.full((3, 3), 7.0)), is_flat(60000.0 + np.eye(3) * 0.5)
    (True, False)
    """
    w = np.asarray(window, dtype=np.float64)
    mean = float(w.mean())
    d = w - mean
    return float(np.sum(d * d)) <= w.size * (FLAT_DEVIATION * abs(mean)) ** 2


def ncc_reference(frame_a, frame_b, p, candidates, u, v):
    """NCC of frame_a's window at integer p against frame_b's at each candidate.

    Parameters
    ----------
    frame_a, frame_b : ndarray, shape (H, W)
    p : (int, int)
        (x, y) of the template's centre; its window must lie inside frame_a.
    candidates : ndarray of int, shape (K, 2)
        (x, y) of window centres in frame_b, each window inside frame_b.
    u, v : int
        Window half-width in x and half-height in y.

    Returns
    -------
    ndarray of float64, shape (K,)

    Examples
    --------
    >>> a = np.arange(25.0).reshape(5, 5) ** 2
    >>> ncc_reference(a, a, (2, 2), np.array([[2, 2]]), 1, 1).round(6).tolist()
    [1.0]
    """
    x, y = int(p[0]), int(p[1])
    tmpl = np.asarray(frame_a, dtype=np.float64)[y - v:y + v + 1, x - u:x + u + 1]
    return ncc_patch_reference(tmpl, frame_b, candidates)


def ncc_patch_reference(template, frame, candidates):
    """NCC of a (2v+1, 2u+1) template against frame's window at each (x, y) candidate.

    Examples
    --------
    >>> t = np.array([[0.0, 1.0, 0.0], [1.0, 2.0, 1.0], [0.0, 1.0, 0.0]])
    >>> ncc_patch_reference(t, np.pad(-t, 1), np.array([[2, 2]])).tolist()
    [-1.0]
    """
    tmpl = np.asarray(template, dtype=np.float64)
    b = np.asarray(frame, dtype=np.float64)
    v, u = tmpl.shape[0] // 2, tmpl.shape[1] // 2
    out = np.zeros(len(candidates), dtype=np.float64)
    if is_flat(tmpl):
        return out
    for k, (cx, cy) in enumerate(np.asarray(candidates)):
        out[k] = window_ncc_reference(tmpl, b[cy - v:cy + v + 1, cx - u:cx + u + 1])
    return out


def cut_patch_reference(frame, x, y, u, v):
    """Bilinear sample of the (2v+1, 2u+1) window centred at (x, y).

    Examples
    --------
    >>> f = np.arange(16.0).reshape(4, 4)
    >>> cut_patch_reference(f, 1.5, 1.0, 1, 1).tolist()
    [[0.5, 1.5, 2.5], [4.5, 5.5, 6.5], [8.5, 9.5, 10.5]]
    """
    f = np.asarray(frame, dtype=np.float64)
    ix, iy = int(np.floor(x)), int(np.floor(y))
    fx, fy = x - ix, y - iy
    pad = np.pad(f, ((0, 1), (0, 1)), mode="edge")   # zero-weight neighbours only
    win = lambda dy, dx: pad[iy - v + dy:iy + v + 1 + dy, ix - u + dx:ix + u + 1 + dx]
    return ((1 - fx) * (1 - fy) * win(0, 0) + fx * (1 - fy) * win(0, 1)
            + (1 - fx) * fy * win(1, 0) + fx * fy * win(1, 1))


def window_ncc_reference(a, b):
    """Zero-mean NCC of two windows of one size; 0 where either is flat.

    Examples
    --------
    >>> w = np.arange(9.0).reshape(3, 3) ** 2
    >>> window_ncc_reference(w, 2 * w + 5), window_ncc_reference(w, np.ones((3, 3)))
    (1.0, 0.0)
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if is_flat(a) or is_flat(b):
        return 0.0
    da, db = a - a.mean(), b - b.mean()
    saa, sbb = float(np.sum(da * da)), float(np.sum(db * db))
    return float(np.clip(np.sum(da * db) / np.sqrt(saa * sbb), -1.0, 1.0))


def best_reference_ncc(references, window):
    """The highest :func:`window_ncc_reference` of any of ``references``
    (K, h, w) against ``window`` (h, w): how much a match looks like its
    point's references (``StepOutcome.reference_phi``).

    Examples
    --------
    >>> w = np.arange(9.0).reshape(3, 3) ** 2
    >>> best_reference_ncc(np.stack([np.ones((3, 3)), 2 * w]), w)
    1.0
    """
    return max(window_ncc_reference(r, window) for r in references)


def ncc_map_reference(references, box):
    """:func:`best_reference_ncc` of ``references`` (K, h, w) against every
    h x w window of ``box`` (H, W): (H - h + 1, W - w + 1), entry (row, col)
    for the window whose top-left pixel is box[row, col] (the kernel's
    ``ncc_map``). A row of windows at a time, each centred on its own mean.

    Examples
    --------
    >>> box = np.zeros((5, 5)); box[2, 2] = 1.0
    >>> s = ncc_map_reference(box[None, 1:4, 1:4], box)
    >>> s.shape, float(s[1, 1]), float(s[0, 0]) < 0.0
    ((3, 3), 1.0, True)
    """
    refs = np.asarray(references, dtype=np.float64)
    b = np.asarray(box, dtype=np.float64)
    k, h, w = refs.shape
    if k < 1 or b.shape[0] < h or b.shape[1] < w:
        raise ValueError(f"need K >= 1 references no larger than the box, got {refs.shape} "
                         f"for a box {b.shape}")
    centred, squares = [], []
    for r in refs:
        d = r - r.mean()
        centred.append(None if is_flat(r) else d)
        squares.append(float(np.sum(d * d)))
    windows = np.lib.stride_tricks.sliding_window_view(b, (h, w))
    out = np.empty(windows.shape[:2])
    for row in range(windows.shape[0]):
        wins = windows[row]                                   # (cols, h, w)
        means = wins.mean(axis=(1, 2))
        dw = wins - means[:, None, None]
        ssq = np.sum(dw * dw, axis=(1, 2))
        flat = ssq <= h * w * (FLAT_DEVIATION * np.abs(means)) ** 2
        best = np.full(len(means), -np.inf)
        for d, saa in zip(centred, squares):
            if d is None:                                    # a flat reference: 0
                scores = np.zeros(len(means))
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    scores = np.sum(dw * d, axis=(1, 2)) / np.sqrt(saa * ssq)
                scores = np.where(flat, 0.0, np.clip(scores, -1.0, 1.0))
            best = np.maximum(best, scores)
        out[row] = best
    return out


def _fits(x, y, u, v, shape):
    height, width = shape
    return u <= x <= width - 1 - u and v <= y <= height - 1 - v


def neighbour_phi(template, frame, candidates):
    """Phi at the left, right, upper and lower neighbour of each candidate.

    Returns
    -------
    ndarray, shape (K, 4)
        NaN where that neighbour's window leaves the frame.

    Examples
    --------
    >>> t = np.arange(9.0).reshape(3, 3) ** 2
    >>> np.isnan(neighbour_phi(t, np.pad(t, 1), np.array([[1, 1]]))).tolist()   # left, up leave
    [[True, False, True, False]]
    """
    v, u = template.shape[0] // 2, template.shape[1] // 2
    out = np.full((len(candidates), 4), np.nan)
    for k, c in enumerate(np.asarray(candidates)):
        for side, (nx, ny) in enumerate(c + NEIGHBOURS):
            if _fits(nx, ny, u, v, frame.shape):
                out[k, side] = ncc_patch_reference(template, frame, np.array([[nx, ny]]))[0]
    return out


def anchor_pull_reference(anchor, frame, point, radius, threshold, refine):
    """Drift correction: the anchor's best match around the point's nearest pixel.

    NCC on the (2r+1)^2 pixels around it; taken where that grid fits the
    frame, the best NCC reaches ``threshold`` and the match (refined by a
    parabola per axis when ``refine`` and the peak is not on the grid's
    edge) lies within ``radius`` px of ``point``.

    Returns
    -------
    taken : bool
    spot, fine : ndarray, shape (2,), or None
        The matched pixel and its refined position (x, y); None when the grid
        does not fit or the anchor is flat.

    Examples
    --------
    >>> f = np.zeros((20, 20)); f[9:12, 11:14] = [[1, 2, 1], [2, 5, 2], [1, 2, 1]]
    >>> taken, spot, fine = anchor_pull_reference(f[9:12, 11:14], f, (10.2, 10.4), 3, 0.9, False)
    >>> taken, spot.tolist()
    (True, [12.0, 10.0])
    """
    best, spot, fine = anchor_match_reference(anchor, frame, point, radius, refine)
    if spot is None:
        return False, None, None
    return anchor_taken_reference(best, fine, point, radius, threshold), spot, fine


def anchor_taken_reference(best, fine, point, radius, threshold):
    """Whether an anchor's best match (NCC ``best`` at ``fine``) pulls ``point``:
    it reaches ``threshold`` and lies within ``radius`` px."""
    return bool(best >= threshold and np.hypot(*(fine - np.asarray(point))) <= radius)


def anchor_match_reference(anchor, frame, point, radius, refine):
    """The anchor's best match around the point's nearest pixel, as
    :func:`anchor_pull_reference` finds it: (NCC, spot, fine); (-inf, None,
    None) when the grid does not fit the frame or the anchor is flat (a flat
    window never pulls, whatever the threshold: the kernel's rule)."""
    if is_flat(anchor):
        return -np.inf, None, None
    v, u = anchor.shape[0] // 2, anchor.shape[1] // 2
    height, width = frame.shape
    cx, cy = int(np.rint(point[0])), int(np.rint(point[1]))
    if not (u + radius <= cx <= width - 1 - u - radius
            and v + radius <= cy <= height - 1 - v - radius):
        return -np.inf, None, None
    d = np.arange(-radius, radius + 1)
    grid = np.array([(cx + i, cy + j) for j in d for i in d], dtype=np.intp)
    phi = ncc_patch_reference(anchor, frame, grid).reshape(2 * radius + 1, 2 * radius + 1)
    iy, ix = np.unravel_index(int(np.argmax(phi)), phi.shape)
    spot = np.array([cx + ix - radius, cy + iy - radius], dtype=np.float64)
    fine = spot.copy()
    if refine and 0 < ix < 2 * radius and 0 < iy < 2 * radius:
        fine += [parabola_offset(phi[iy, ix - 1], phi[iy, ix], phi[iy, ix + 1]),
                 parabola_offset(phi[iy - 1, ix], phi[iy, ix], phi[iy + 1, ix])]
    return float(phi[iy, ix]), spot, fine


class PointStep(NamedTuple):
    """One point's step: its N-set ``rows`` (n, 6: tracking x, y; reported x, y;
    Phi; F), the chosen row ``best`` (-1 when n = 0), the window ``fresh`` cut
    at the chosen tracking position (None when n = 0), the fan's size, its
    highest Phi (-inf when empty) and the best NCC of a reference window
    against ``fresh`` (NaN when n = 0).

    Examples
    --------
    >>> from fantrack import Params
    >>> f = np.zeros((20, 20)); f[8:11, 8:11] = [[1, 2, 1], [2, 5, 2], [1, 2, 1]]
    >>> w = f[8:11, 8:11]
    >>> step = step_point_reference(Params(u=1, v=1), w, w, np.zeros(2), w[None], f,
    ...                             np.array([(9.0, 9.0)]))
    >>> step.best, step.n_region > 0, step.fresh.shape
    (0, True, (3, 3))
    """

    rows: np.ndarray
    best: int
    fresh: object
    n_region: int
    phi_max: float
    reference_phi: float


def step_point_reference(params, template, anchor, anchor_offset, references, frame, history,
                         earlier=()):
    """One point's frame step, stage by stage (what ``_step.step_points`` does for many).

    Parameters
    ----------
    params : fantrack.Params
    template, anchor : ndarray, shape (2v+1, 2u+1)
    anchor_offset : ndarray, shape (2,)
        The placed point less the anchor's centre (x, y).
    references : ndarray, shape (K, 2v+1, 2u+1)
        Reference windows (the placed window, rotated copies).
    frame : ndarray, shape (H, W)
    history : ndarray, shape (m, 2), m = 1..3
        Last tracking positions (x, y), oldest first.
    earlier : sequence of (window, offset)
        Windows (2v+1, 2u+1) where a person placed the point before ``anchor``,
        each with its offset (2,): the pull takes the best match of all of
        them (``anchor`` first, so it wins ties; flat ones never pull).

    Returns
    -------
    PointStep

    Examples
    --------
    >>> from fantrack import Params
    >>> f = np.zeros((30, 30)); f[13:18, 16:21] = np.arange(25.0).reshape(5, 5) % 7
    >>> w = f[13:18, 16:21]
    >>> step = step_point_reference(Params(u=2, v=2), w, w, np.zeros(2), w[None], f,
    ...                             np.array([(16.0, 15.0), (18.0, 15.0)]))
    >>> step.rows[step.best, :2].tolist(), round(step.phi_max, 6), round(step.reference_phi, 6)
    ([18.0, 15.0], 1.0, 1.0)
    """
    p = params
    v, u = template.shape[0] // 2, template.shape[1] // 2
    geometry = motion.fan_geometry(history, p.v_max, p.beta_min, p.beta_max, p.r_min)
    region = motion.fan_region(*geometry, frame.shape, u, v)
    phi = ncc_patch_reference(template, frame, region)
    phi_max = float(phi.max()) if len(phi) else -np.inf
    cands, cphi = select_candidates(region, phi, p.threshold, p.theta, p.n_max)
    if len(cands) == 0:
        return PointStep(np.empty((0, 6)), -1, None, len(region), phi_max, np.nan)
    refined = cands.astype(np.float64)
    if p.subpixel != "off":
        neigh = neighbour_phi(template, frame, cands)
        refined = refined + np.stack([parabola_offset(neigh[:, 0], cphi, neigh[:, 1]),
                                      parabola_offset(neigh[:, 2], cphi, neigh[:, 3])], axis=1)
    use = refined if p.subpixel == "track" else cands.astype(np.float64)
    p_k = history[-1]
    p_km1 = history[-2] if len(history) >= 2 else p_k
    score = evaluate(p_km1, p_k, use, cphi, p.w1, p.w2, p.w3, p.speed_scale)
    rows = np.column_stack([use, refined, cphi, score])
    best = int(np.argmax(score))
    if p.anchor_threshold < 1.0:
        refine = p.subpixel != "off"
        pull, spot, fine = anchor_match_reference(anchor, frame, use[best], p.anchor_radius,
                                                  refine)
        offset = anchor_offset
        for window, window_offset in earlier:
            other = anchor_match_reference(window, frame, use[best], p.anchor_radius, refine)
            if other[0] > pull:
                (pull, spot, fine), offset = other, window_offset
        if spot is not None and anchor_taken_reference(pull, fine, use[best], p.anchor_radius,
                                                       p.anchor_threshold):
            rows[best, 0:2] = fine if p.subpixel == "track" else spot
            # The anchor locates its centre pixel; the placed point lay
            # its offset off it.
            rows[best, 2:4] = fine + (offset if p.subpixel == "report" else 0.0)
    where = rows[best, 0:2] if p.subpixel == "track" else np.rint(rows[best, 0:2])
    fresh = cut_patch_reference(frame, float(where[0]), float(where[1]), u, v)
    likeness = best_reference_ncc(references, fresh)
    if len(earlier):
        # (Where a person placed it before counts as where it was placed.)
        likeness = max(likeness, best_reference_ncc(np.array([w for w, _ in earlier]), fresh))
    return PointStep(rows, best, fresh, len(region), phi_max, likeness)


def peaks_reference(scores, count, apart):
    """Up to ``count`` (row, col) maxima of ``scores``, best first, each at least
    ``apart`` cells (a square) from the ones before it; ties go to the first in
    row-major order, and a maximum of -1 or less (or NaN) ends the list: what
    the compiled ``_peaks.peaks`` computes.

    Examples
    --------
    >>> s = np.array([[0.1, 0.9, 0.8], [0.2, 0.3, 0.7]])
    >>> peaks_reference(s, 3, 2)
    [(0, 1)]
    >>> peaks_reference(s, 3, 1)
    [(0, 1), (0, 2), (1, 2)]
    """
    scores = np.array(scores, dtype=np.float64)
    found = []
    s = apart - 1
    for _ in range(count):
        iy, ix = np.unravel_index(int(np.argmax(scores)), scores.shape)
        if not scores[iy, ix] > -1.0:
            break
        found.append((int(iy), int(ix)))
        scores[max(iy - s, 0):iy + s + 1, max(ix - s, 0):ix + s + 1] = -np.inf
    return found
