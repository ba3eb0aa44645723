"""Finding a point again: its reference windows searched over a wide box.

Used when a match looks doubtful (low confidence) or a point is lost. A wide
box is searched coarse to fine: over a Gaussian pyramid of the box, with the
reference windows reduced alike, the few best separate peaks of the coarsest
level are kept, and each is refined at full resolution. A match is taken
only when it is strong and unique, so that a look-alike elsewhere in the box
never wins. The engine's NCC map (``Matcher.ncc_map``; by default the compiled
``similarity.ncc_map``, float64 and the same bits on every instruction set)
scores the windows; OpenCV halves the box and the windows; the compiled
``_peaks.peaks`` picks each map's separate maxima (up to ``count``, each at
least ``apart`` cells from the ones before it, best first). The compiled
engine refines the coarse peaks in one call (``Matcher.refine_coarse_peaks``,
``fantrack._wide``), its maps shared among threads, to the same bits as
:func:`refine_coarse_peaks` here.
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple, Optional

import cv2
import numpy as np

from fantrack._peaks import peaks as _peaks
from fantrack.method.similarity import ncc_map as compiled_ncc_map

__all__ = ["Match", "search", "refine_coarse_peaks", "nearest_alike", "crop_mirrored",
           "ncc_scores", "SAME_PEAK", "COARSE_PEAKS", "COARSE_RADIUS"]

#: A second peak closer than this (px) to the best is the same peak.
SAME_PEAK = 3
#: Separate peaks of the coarse level refined at full resolution.
COARSE_PEAKS = 5
#: Boxes of a larger half-size (px) than this are searched coarse to fine.
COARSE_RADIUS = 24


class Match(NamedTuple):
    """The best match of a search: pixel (x, y), its NCC and the best NCC of
    any separate peak (-1 when there is none).

    Examples
    --------
    >>> m = Match(np.array([10, 12]), 0.93, 0.41)
    >>> m.phi - m.second > 0.5          # strong and unique
    True
    """

    point: np.ndarray
    phi: float
    second: float


def _box(frame, wv, wu, cx, cy, radius):
    """The frame around every (wv, wu) window centred within ``radius`` px (a
    square) of whole pixel (cx, cy) that fits the frame, float32 (as the
    coarse level, halved by OpenCV, has it), and the range of those centres:
    (box, x0, x1, y0, y1); None where none fits."""
    v, u = wv // 2, wu // 2
    height, width = frame.shape
    x0, x1 = max(cx - radius, u), min(cx + radius, width - 1 - u)
    y0, y1 = max(cy - radius, v), min(cy + radius, height - 1 - v)
    if x0 > x1 or y0 > y1:
        return None
    box = np.ascontiguousarray(frame[y0 - v:y1 + v + 1, x0 - u:x1 + u + 1], dtype=np.float32)
    return box, x0, x1, y0, y1


def ncc_scores(box, references, ncc_map=compiled_ncc_map):
    """Best NCC over the references at every window position of ``box``; a
    flat window, or a flat reference, scores 0.

    Parameters
    ----------
    box : ndarray, shape (H, W)
    references : ndarray of shape (K, h, w), or a sequence of K (h, w) arrays
    ncc_map : callable, optional
        The engine's map, ``ncc_map(references, box)`` as
        ``fantrack.matching.engines.Matcher.ncc_map`` (default: the compiled kernel's).

    Returns
    -------
    ndarray of float64, shape (H - h + 1, W - w + 1)

    Examples
    --------
    >>> box = np.zeros((5, 5), np.float32); box[2, 2] = 1.0
    >>> s = ncc_scores(box, [box[1:4, 1:4].copy()])
    >>> s.shape, float(s[1, 1])
    ((3, 3), 1.0)
    """
    return ncc_map(np.asarray(references, dtype=np.float64), box)


def crop_mirrored(frame, x0, x1, y0, y1):
    """frame[y0:y1+1, x0:x1+1] as float32, mirrored where it leaves the frame.

    Examples
    --------
    >>> f = np.arange(16.0).reshape(4, 4)
    >>> crop_mirrored(f, -1, 1, 2, 3).tolist()          # one column left of the frame
    [[9.0, 8.0, 9.0], [13.0, 12.0, 13.0]]
    """
    height, width = frame.shape
    inner = frame[max(y0, 0):min(y1, height - 1) + 1, max(x0, 0):min(x1, width - 1) + 1]
    inner = np.ascontiguousarray(inner, dtype=np.float32)
    return cv2.copyMakeBorder(inner, max(-y0, 0), max(y1 - height + 1, 0), max(-x0, 0),
                              max(x1 - width + 1, 0), cv2.BORDER_REFLECT_101)


def _coarse_level(frame, contexts, x0, x1, y0, y1):
    """The halved frame around the (K, 4v+1, 4u+1) ``contexts``' windows for a
    point in [x0, x1] x [y0, y1], float32, and the first (unrotated) context
    halved alike, (1, h, w) float64; None where the box is smaller than it.
    (The rotated ones too found no more points on the benchmark, at five
    times the work: the rotated references refine the guesses.)"""
    rows, cols = contexts.shape[1:]
    cv_, cu = rows // 2, cols // 2
    coarse = cv2.pyrDown(crop_mirrored(frame, x0 - cu, x1 + cu, y0 - cv_, y1 + cv_))
    reference = cv2.pyrDown(np.ascontiguousarray(contexts[0], dtype=np.float32))
    if coarse.shape[0] < reference.shape[0] or coarse.shape[1] < reference.shape[1]:
        return None
    return coarse, reference[None].astype(np.float64)


def refine_coarse_peaks(references, box, coarse_references, coarse, x0, x1, y0, y1,
                        guesses, guess_apart, reach, same_peak, ncc_map=compiled_ncc_map):
    """The ``guesses`` best separate peaks of the coarse map refined with the
    references at full resolution: what the compiled
    ``fantrack._wide.refine_coarse_peaks`` computes in one call, with
    ``ncc_map`` (:func:`ncc_scores`) and the compiled peaks.

    A coarse window at (ix, iy) puts the point at (x0 + 2 ix, y0 + 2 iy);
    each guess is scored over the windows within ``reach`` px of it in
    [x0, x1] x [y0, y1] and the two best peaks ``same_peak`` apart of its map
    are kept.

    Parameters
    ----------
    references : ndarray of float64, shape (K, 2v+1, 2u+1)
    box : ndarray of float32, shape (y1 - y0 + 2v+1, x1 - x0 + 2u+1)
        The frame around every window centred in [x0, x1] x [y0, y1]
        (:func:`_box`).
    coarse_references : ndarray of float64, shape (Kc, h, w)
    coarse : ndarray of float32, shape (H, W)
        The halved box and references (:func:`_coarse_level`).
    x0, x1, y0, y1 : int
    guesses, guess_apart : int
        Coarse peaks refined (COARSE_PEAKS), and how far apart (cells).
    reach, same_peak : int
        Px around each guess scored, and the least distance (px) of a
        separate peak (SAME_PEAK).
    ncc_map : callable, optional
        The engine's NCC map (:func:`ncc_scores`).

    Returns
    -------
    (best, x, y, second) or None
        The highest score kept (ties to the larger x, then y), where, and the
        highest kept at least ``same_peak`` px from it (-1 when none); None
        when none was kept.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> f = cv2.GaussianBlur(rng.uniform(0, 255, (120, 120)), (0, 0), 2).astype(np.float32)
    >>> refs = f[None, 66:75, 46:55].astype(np.float64)            # a window at (50, 70)
    >>> coarse, coarse_refs = _coarse_level(f, f[None, 62:79, 42:59], 30, 90, 30, 90)
    >>> best, x, y, second = refine_coarse_peaks(refs, f[26:95, 26:95], coarse_refs, coarse,
    ...                                          30, 90, 30, 90, 5, 2, 5, 3)
    >>> (x, y), round(best, 3), bool(second < best)
    ((50, 70), 1.0, True)
    """
    wv, wu = references.shape[1:]
    refined = []
    coarse_scores = ncc_scores(coarse, coarse_references, ncc_map)
    for iy, ix in _peaks(coarse_scores, guesses, guess_apart):
        gx, gy = x0 + 2 * ix, y0 + 2 * iy
        # Full-resolution scores around the guess: its own peak and any nearby.
        rx0, rx1 = max(gx - reach, x0), min(gx + reach, x1)
        ry0, ry1 = max(gy - reach, y0), min(gy + reach, y1)
        if rx0 > rx1 or ry0 > ry1:
            continue
        scores = ncc_scores(box[ry0 - y0:ry1 - y0 + wv, rx0 - x0:rx1 - x0 + wu], references,
                            ncc_map)
        refined += [(float(scores[iy, ix]), rx0 + ix, ry0 + iy)
                    for iy, ix in _peaks(scores, 2, same_peak)]
    if not refined:
        return None
    best, bx, by = max(refined)
    second = max((s for s, x, y in refined if max(abs(x - bx), abs(y - by)) >= same_peak),
                 default=-1.0)
    return best, bx, by, second


def search(frame, references, centre, radius, contexts=None,
           ncc_map=compiled_ncc_map, refine=None) -> Optional[Match]:
    """The references' best match within ``radius`` px (a square) of ``centre``.

    With ``contexts`` given, a box wider than COARSE_RADIUS is searched coarse
    to fine: the unrotated context, halved to the windows' size, is matched
    over the halved box; its COARSE_PEAKS best separate peaks are refined with
    the references (rotated too) at full resolution, and the best separate
    peak among them is the ``second`` of the result.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    references : ndarray, shape (K, 2v+1, 2u+1)
    centre : array_like, shape (2,)
        (x, y) the box is centred on.
    radius : int
    contexts : ndarray, shape (K, 4v+1, 4u+1), or callable, optional
        ``fantrack.method.references.context_bank`` (its first, unrotated, is
        used); a callable returning them is called only when the box is
        searched coarse to fine.
    ncc_map : callable, optional
        The engine's NCC map (:func:`ncc_scores`).
    refine : callable, optional
        The engine's :func:`refine_coarse_peaks` in one call
        (``Matcher.refine_coarse_peaks``); default :func:`refine_coarse_peaks`
        with ``ncc_map``.

    Returns
    -------
    Match or None
        None when the box holds no window that fits the frame.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> f = rng.uniform(0, 255, (60, 60)).astype(np.float32)
    >>> m = search(f, f[None, 36:45, 16:25].astype(np.float64), (30, 30), 12)
    >>> m.point.tolist(), round(m.phi, 3), bool(m.second < 0.7)
    ([20, 40], 1.0, True)
    """
    k, wv, wu = references.shape
    cx, cy = int(round(float(centre[0]))), int(round(float(centre[1])))
    found = _box(frame, wv, wu, cx, cy, radius)
    if found is None:
        return None
    box, x0, x1, y0, y1 = found
    refs = np.ascontiguousarray(references, dtype=np.float64)
    if contexts is None or radius <= COARSE_RADIUS:
        scores = ncc_scores(box, refs, ncc_map)
        peaks = _peaks(scores, 2, SAME_PEAK)
        iy, ix = peaks[0] if peaks else (cy - y0, cx - x0)
        return Match(np.array([x0 + ix, y0 + iy]), float(scores[iy, ix]) if peaks else -1.0,
                     float(scores[peaks[1]]) if len(peaks) > 1 else -1.0)
    if callable(contexts):
        contexts = contexts()
    level = _coarse_level(frame, contexts, x0, x1, y0, y1)
    found = None
    if level is not None:
        if refine is None:
            refine = functools.partial(refine_coarse_peaks, ncc_map=ncc_map)
        found = refine(refs, box, level[1], level[0], x0, x1, y0, y1, COARSE_PEAKS, 2,
                       2 + SAME_PEAK, SAME_PEAK)
    if found is None:
        return Match(np.array([cx, cy]), -1.0, -1.0)
    best, bx, by, second = found
    return Match(np.array([bx, by]), best, second)


def nearest_alike(frame, references, centre, radius, margin, ncc_map=compiled_ncc_map):
    """Of the places within ``radius`` px (a square) of ``centre`` whose NCC
    with the references is within ``margin`` of the best there, the nearest
    to ``centre``: where a point belongs when its window cannot tell places
    apart (a uniform region, an edge) and ``centre`` is where something
    else (its body) puts it.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    references : ndarray, shape (K, 2v+1, 2u+1)
    centre : array_like, shape (2,)
        (x, y).
    radius : int
    margin : float
    ncc_map : callable, optional
        The engine's NCC map (:func:`ncc_scores`).

    Returns
    -------
    (point, score) or None
        ``point`` (x, y) float64 whole pixels and its NCC; None when ``centre``
        is not finite, no window of the box fits the frame or none correlates
        positively (a flat box).

    Examples
    --------
    >>> f = np.zeros((40, 60), np.float32); f[20, :] = 1.0     # a horizontal line
    >>> ref = f[None, 16:25, 26:35].astype(np.float64)        # matches all along it
    >>> point, score = nearest_alike(f, ref, (20.4, 23.0), 6, 0.05)
    >>> point.tolist(), round(score, 3)                        # onto the line, at x 20
    ([20.0, 20.0], 1.0)
    """
    k, wv, wu = references.shape
    cx, cy = float(centre[0]), float(centre[1])
    if not (math.isfinite(cx) and math.isfinite(cy)):
        return None
    found = _box(frame, wv, wu, int(round(cx)), int(round(cy)), radius)
    if found is None:
        return None
    box, x0, _, y0, _ = found
    scores = ncc_scores(box, references, ncc_map)
    best = float(scores.max())
    if not best > 0.0:
        return None
    rows, cols = np.nonzero(scores >= best - margin)
    nearest = int(np.argmin(np.hypot(x0 + cols - cx, y0 + rows - cy)))
    row, col = int(rows[nearest]), int(cols[nearest])
    return np.array([x0 + col, y0 + row], dtype=np.float64), float(scores[row, col])
