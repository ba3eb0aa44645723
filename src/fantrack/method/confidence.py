"""How sure the tracker is of each position: the chance it lies within 4 px of the truth.

Built from evidence that separates right from wrong. Frame-to-frame similarity
Phi does not: a point that slipped onto other texture matches that texture
frame after frame (on the runner suite the AUROC of 1 - Phi for "more than
4 px off" is below chance). What does is how much the matched window still
looks like the point's references, the windows cut where a person placed it
and their rotated copies (``StepOutcome.reference_phi``). A logistic model
maps the evidence to a probability; its coefficients below are fitted by
``benchmarks/fit_confidence.py`` on the benchmark's tuning seeds only.
"""
from __future__ import annotations

import math

import numpy as np

from fantrack.status import Status

__all__ = ["COEFFICIENTS", "PREDICTED", "UNMEASURED", "RECOVERED", "CHECKED_COEFFICIENTS",
           "ROUND_TRIP_CAP", "point_confidence", "confidence", "confidence_of",
           "round_trip_evidence", "checked_logit_features", "checked_confidence"]

#: Logistic model for matched points: intercept, reference_phi, phi
#: (``python benchmarks/fit_confidence.py``, tuning seeds 0-2, every condition).
#: Phi's weight is negative: with the likeness held, a high Phi means the
#: point matches what it has become, not what it was: other texture.
COEFFICIENTS = (1.668, 7.588, -6.328)
#: Fraction of predicted positions within 4 px on the same runs.
PREDICTED = 0.059
#: Matched points whose likeness to the references was not measured (revised
#: afterwards by correction or smoothing): too few on the tuning runs to
#: count, so even odds.
UNMEASURED = 0.5
#: Fraction of re-acquired positions within 4 px on the same runs.
RECOVERED = 0.698

#: Logistic model for the matched points of a run checked by round trips
#: (``fantrack.tracking.round_trip``): intercept, the logit of their
#: confidence, log(1 + the round trip of the check that covers the frame) and
#: log(1 + the round trip of the check before it) (``python
#: benchmarks/fit_confidence.py``, the same tuning seeds). A point whose round
#: trip did not come back is likely wrong over the frames it covers, and one
#: whose check before did not either is likely still on what it slipped onto.
CHECKED_COEFFICIENTS = (2.325, 0.656, -0.52, -0.909)
#: Round trips further than this (px) count as this far (inf: the backward
#: run lost the point).
ROUND_TRIP_CAP = 64.0

# The statuses as plain ints: comparing an array with an IntEnum member takes
# NumPy ~10 times as long (the tracker asks about a few points per frame).
_TRACKED, _CORRECTED = int(Status.TRACKED), int(Status.CORRECTED)
#: Statuses of a position the round trips check (a match).
_CHECKED = (int(Status.TRACKED), int(Status.CORRECTED), int(Status.RECOVERED))
#: Statuses whose confidence is fixed, whatever the evidence.
_FIXED = {int(Status.PREDICTED): PREDICTED, int(Status.RECOVERED): RECOVERED,
          int(Status.MANUAL): 1.0}
_LARGEST = np.finfo(np.float64).max


def point_confidence(reference_phi, phi):
    """The model's probability for matched points (arrays of one shape).

    Examples
    --------
    >>> bool(point_confidence(0.95, 0.9) > point_confidence(0.3, 0.9))
    True
    """
    b0, b_ref, b_phi = COEFFICIENTS
    z = b0 + b_ref * np.asarray(reference_phi, dtype=np.float64) + b_phi * np.asarray(phi)
    return 1.0 / (1.0 + np.exp(-z))


def confidence(status, phi, reference_phi):
    """Confidence (T, J) in [0, 1] from a run's statuses and evidence.

    1 where a person placed the point, 0 where it has no position, the
    model's probability where it was matched, PREDICTED where it was only
    predicted, RECOVERED where re-acquisition found it.

    Parameters
    ----------
    status : ndarray of int8, shape (T, J)
    phi, reference_phi : ndarray, shape (T, J)

    Examples
    --------
    >>> status = np.array([[Status.MANUAL, Status.TRACKED, Status.LOST]], np.int8)
    >>> c = confidence(status, np.array([[np.nan, 0.9, np.nan]]), np.array([[np.nan, 0.9, np.nan]]))
    >>> float(c[0, 0]), bool(0 < c[0, 1] < 1), float(c[0, 2])
    (1.0, True, 0.0)
    """
    status = np.asarray(status)
    ref = np.asarray(reference_phi, dtype=np.float64)
    matched = (status == _TRACKED) | (status == _CORRECTED)
    with np.errstate(invalid="ignore"):
        model = np.where(np.isfinite(ref), point_confidence(_finite(ref), _finite(phi)),
                         UNMEASURED)
    out = np.zeros(status.shape)
    out[matched] = model[matched]
    for fixed, value in _FIXED.items():
        out[status == fixed] = value
    return out


def confidence_of(status, phi, reference_phi):
    """:func:`confidence` of one point from Python numbers (the same rules,
    without NumPy's per-call cost: for the few points a frame asks about).

    Examples
    --------
    >>> confidence_of(int(Status.MANUAL), float("nan"), float("nan"))
    1.0
    >>> round(confidence_of(int(Status.TRACKED), 0.9, 0.9), 6) == round(float(
    ...     confidence(np.array([Status.TRACKED]), np.array([0.9]), np.array([0.9]))[0]), 6)
    True
    """
    if status in _FIXED:
        return _FIXED[status]
    if status != _TRACKED and status != _CORRECTED:
        return 0.0
    if not math.isfinite(reference_phi):
        return UNMEASURED
    b0, b_ref, b_phi = COEFFICIENTS
    # (An infinite phi gives an infinite z, as nan_to_num's largest float does.)
    z = b0 + b_ref * reference_phi + b_phi * (0.0 if math.isnan(phi) else phi)
    return 1.0 / (1.0 + math.exp(-z)) if z > -700.0 else 0.0


def _finite(values):
    """``np.nan_to_num`` of float64 ``values`` (NaN to 0, infinities to the
    largest finite values) without its Python-side overhead."""
    values = np.asarray(values, dtype=np.float64)
    return np.where(np.isnan(values), 0.0, np.clip(values, -_LARGEST, _LARGEST))


def round_trip_evidence(status, round_trip):
    """What the round trips say of each point-frame, for :func:`checked_confidence`.

    A matched point's frame t is covered by the point's first check at or
    after t (the first frame from which its round trip was measured: a
    finite or infinite ``round_trip``).

    Parameters
    ----------
    status : ndarray of int8, shape (T, J)
    round_trip : ndarray, shape (T, J)
        :attr:`Result.round_trip <fantrack.Result.round_trip>` (NaN where not checked).

    Returns
    -------
    span, before : ndarray of float64, shape (T, J)
        The round trip of the check covering the frame and of the point's
        check before that one (0 where there is none), each at most
        ROUND_TRIP_CAP; NaN where no check covers a match.

    Examples
    --------
    >>> status = np.full((4, 1), Status.TRACKED, np.int8)
    >>> span, before = round_trip_evidence(status, np.array([[np.nan], [1.0], [np.nan], [np.inf]]))
    >>> span[:, 0].tolist(), before[:, 0].tolist()
    ([1.0, 1.0, 64.0, 64.0], [0.0, 0.0, 1.0, 1.0])
    """
    status = np.asarray(status)
    trips = np.minimum(np.asarray(round_trip, dtype=np.float64), ROUND_TRIP_CAP)
    n, width = status.shape
    rows = np.arange(n)[:, None]
    checked = ~np.isnan(trips)
    # Per frame and point: the first check at or after it (n where none) ...
    covering = np.minimum.accumulate(np.where(checked, rows, n)[::-1], axis=0)[::-1]
    # ... and the check before that one (-1 where none).
    latest = np.maximum.accumulate(np.where(checked, rows, -1), axis=0)
    latest_before = np.vstack([np.full((1, width), -1), latest[:-1]])
    span, before = np.full((n, width), np.nan), np.full((n, width), np.nan)
    t, j = np.nonzero((covering < n) & np.isin(status, _CHECKED))
    span[t, j] = trips[covering[t, j], j]
    earlier = latest_before[covering[t, j], j]
    before[t, j] = np.where(earlier >= 0, trips[np.maximum(earlier, 0), j], 0.0)
    return span, before


def checked_logit_features(confidence, span, before):
    """The CHECKED_COEFFICIENTS' inputs, (N, 3): the logit of the
    confidence (clipped to [1e-4, 1 - 1e-4]), log(1 + span), log(1 + before).

    Examples
    --------
    >>> checked_logit_features([0.5, 0.8], [0.0, 3.0], [0.0, np.e - 1]).round(3).tolist()
    [[0.0, 0.0, 0.0], [1.386, 1.386, 1.0]]
    """
    p = np.clip(np.asarray(confidence, dtype=np.float64), 1e-4, 1.0 - 1e-4)
    return np.column_stack([np.log(p / (1.0 - p)), np.log1p(span), np.log1p(before)])


def checked_confidence(status, confidence, round_trip):
    """The confidence of a run with its round trips weighed in, (T, J): where
    a check covers a matched point (:func:`round_trip_evidence`),
    CHECKED_COEFFICIENTS' model of its confidence and the round trips; the
    confidence elsewhere.

    Parameters
    ----------
    status : ndarray of int8, shape (T, J)
    confidence : ndarray, shape (T, J)
        :attr:`Result.confidence <fantrack.Result.confidence>`.
    round_trip : ndarray, shape (T, J)
        :attr:`Result.round_trip <fantrack.Result.round_trip>`.

    Returns
    -------
    ndarray of float64, shape (T, J)

    Examples
    --------
    One point, checked at frames 1 and 3: 0 px there, then 10 px.

    >>> status = np.full((4, 1), Status.TRACKED, np.int8)
    >>> conf = np.full((4, 1), 0.8)
    >>> trips = np.array([[np.nan], [0.0], [np.nan], [10.0]])
    >>> checked_confidence(status, conf, trips)[:, 0].round(3).tolist()
    [0.962, 0.962, 0.879, 0.879]
    """
    out = np.array(confidence, dtype=np.float64)
    span, before = round_trip_evidence(status, round_trip)
    covered = ~np.isnan(span)
    z = CHECKED_COEFFICIENTS[0] + checked_logit_features(
        out[covered], span[covered], before[covered]) @ np.asarray(CHECKED_COEFFICIENTS[1:])
    out[covered] = 1.0 / (1.0 + np.exp(-z))
    return out
