"""Which point-frames of a run deserve a person's look, as the review page flags them."""
from __future__ import annotations

import numpy as np

from fantrack.status import Status

__all__ = ["DOUBTFUL_BELOW", "flagged", "flag_summary"]

#: Below this confidence a matched point is flagged as doubtful: the highest
#: threshold, in steps of 0.05, that flags at most 15% of the point-frames of
#: the benchmark's tuning runs (``python benchmarks/review_effort.py --seeds
#: 0,1,2 --no-mp4 --no-flies``: 14.0% there).
DOUBTFUL_BELOW = 0.65


def flagged(status, conf):
    """Which point-frames deserve a look, (T, J) of str codes: '' none,
    'doubtful' (matched with confidence below DOUBTFUL_BELOW), 'lost' (no
    match: predicted, lost, out of frame, no frame), 'recovered'.

    Parameters
    ----------
    status : ndarray, (T, J) int8
        Status codes (:class:`~fantrack.Status`).
    conf : ndarray, (T, J) float
        Confidence of each position.

    Examples
    --------
    >>> status = np.array([[Status.MANUAL, Status.TRACKED, Status.TRACKED, Status.LOST]]).T
    >>> flagged(status, np.array([[1.0, 0.9, 0.3, 0.0]]).T)[:, 0].tolist()
    ['', '', 'doubtful', 'lost']
    """
    out = np.full(status.shape, "", dtype=object)
    matched = np.isin(status, (Status.TRACKED, Status.CORRECTED))
    out[matched & (conf < DOUBTFUL_BELOW)] = "doubtful"
    out[np.isin(status, (Status.PREDICTED, Status.LOST, Status.OUT_OF_FRAME,
                         Status.NO_FRAME))] = "lost"
    out[status == Status.RECOVERED] = "recovered"
    return out


def flag_summary(status, conf, out):
    """One line for the end of a run: how many point-frames are flagged, of
    which kind, and where to look at them (the run folder ``out``).

    Examples
    --------
    >>> status = np.array([[Status.MANUAL, Status.TRACKED], [Status.TRACKED, Status.LOST]])
    >>> flag_summary(status, np.array([[1.0, 0.9], [0.3, 0.0]]), "run")
    'flagged for review: 2 of 4 point-frames (50.0%; doubtful 1, lost 1): fantrack review run'
    >>> flag_summary(status[:1], np.array([[1.0, 0.9]]), "run")
    'flagged for review: none of 2 point-frames'
    """
    flags = flagged(status, conf)
    n, total = int(np.count_nonzero(flags != "")), flags.size
    if n == 0:
        return f"flagged for review: none of {total} point-frames"
    kinds = ", ".join(f"{kind} {int(np.count_nonzero(flags == kind))}"
                      for kind in ("doubtful", "lost", "recovered") if np.any(flags == kind))
    return (f"flagged for review: {n} of {total} point-frames ({100.0 * n / total:.1f}%; "
            f"{kinds}): fantrack review {out}")
