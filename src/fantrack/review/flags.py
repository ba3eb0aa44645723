"""Which point-frames of a run deserve a person's look, as the review page flags them."""
from __future__ import annotations

import numpy as np

from fantrack.status import Status

__all__ = ["DOUBTFUL_BELOW", "flagged"]

#: Below this confidence a matched point is flagged as doubtful.
DOUBTFUL_BELOW = 0.5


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
