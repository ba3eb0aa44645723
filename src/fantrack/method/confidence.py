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

__all__ = ["COEFFICIENTS", "PREDICTED", "UNMEASURED", "RECOVERED", "point_confidence",
           "confidence", "confidence_of"]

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

# The statuses as plain ints: comparing an array with an IntEnum member takes
# NumPy ~10 times as long (the tracker asks about a few points per frame).
_TRACKED, _CORRECTED = int(Status.TRACKED), int(Status.CORRECTED)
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
