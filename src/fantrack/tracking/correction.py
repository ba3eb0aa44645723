"""Correction (the paper's step D): a point that found no match is retried from
the other candidates of the frame before, nearest first."""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fantrack.status import Status
from fantrack.record import TX, TY

__all__ = ["Retry"]


class Retry(NamedTuple):
    """A correction that found candidates: the history it searched from, the
    template it used and the matcher's one-point outcome.

    Examples
    --------
    >>> Retry(np.zeros((3, 2)), np.zeros((3, 3)), None).history.shape
    (3, 2)
    """

    history: np.ndarray
    template: np.ndarray
    outcome: object


def correct(j, hist, frames, history, points, matcher):
    """Correction: retry point j from the other members of the previous N-set, nearest first.

    A point with an N-set was tracked into the previous frame, so its
    template frame is that frame. Where a retry finds candidates, the
    previous frame takes that member (status CORRECTED) and the point's
    template becomes the window there.

    Returns
    -------
    retry : Retry or None
    best_phi : float
        The highest Phi the retries saw (-inf when none ran).
    """
    previous = history.last()
    nset = previous.nsets[j]
    best_phi = -np.inf
    if nset is None:
        return None, best_phi
    chosen = nset[previous.chosen[j], TX:TY + 1]
    others = [r for r in range(len(nset)) if r != previous.chosen[j]]
    others.sort(key=lambda r: math.hypot(*(nset[r, TX:TY + 1] - chosen)))
    pts = points
    for r in others:
        alt_hist = hist.copy()
        alt_hist[-1] = nset[r, TX:TY + 1]
        template, _ = matcher.cut(frames.previous, alt_hist[-1])
        outcome = matcher.step(template[None], pts.anchors[j:j + 1],
                                     pts.anchor_offsets[j:j + 1], pts.references[j:j + 1],
                                     frames.current, alt_hist[None],
                                     earlier=pts.earlier_of(j))
        best_phi = max(best_phi, float(outcome.phi_max[0]))
        if outcome.n_keep[0] > 0:
            history.take_row(len(history) - 1, j, r, Status.CORRECTED)
            pts.templates[j] = template
            return Retry(alt_hist, template, outcome), best_phi
    return None, best_phi
