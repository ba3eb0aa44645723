"""Accuracy of a tracked result against ground truth, in the style of point-tracking benchmarks."""
from __future__ import annotations

import numpy as np

__all__ = ["point_errors", "within", "accuracy_table", "THRESHOLDS"]

#: Pixel thresholds of the TAP-Vid style "fraction within" metrics.
THRESHOLDS = (1, 2, 4, 8, 16)


def point_errors(points, truth):
    """Euclidean error per frame and point; +inf where the tracker has no position.

    Parameters
    ----------
    points, truth : ndarray, shape (T, J, 2)
        Tracked and true (x, y). Frames where the truth is NaN (unlabelled)
        give NaN, to be left out of every metric.

    Returns
    -------
    ndarray, shape (T, J)
    """
    points = np.asarray(points, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    err = np.hypot(points[..., 0] - truth[..., 0], points[..., 1] - truth[..., 1])
    missing = np.isnan(points).any(axis=-1)
    err[missing] = np.inf
    err[np.isnan(truth).any(axis=-1)] = np.nan
    return err


def within(errors, threshold):
    """Fraction of labelled point-frames with error <= threshold, per point, shape (J,)."""
    labelled = ~np.isnan(errors)
    hits = np.where(labelled, errors <= threshold, False)
    with np.errstate(invalid="ignore", divide="ignore"):
        return hits.sum(axis=0) / labelled.sum(axis=0)


def accuracy_table(errors, names):
    """Rows (name, within 2 px, within 4 px, median error) per point and 'all'."""
    rows = []
    for j, name in enumerate(names):
        e = errors[:, j][~np.isnan(errors[:, j])]
        rows.append((name, float(np.mean(e <= 2)), float(np.mean(e <= 4)), float(np.median(e))))
    e = errors[~np.isnan(errors)]
    rows.append(("all", float(np.mean(e <= 2)), float(np.mean(e <= 4)), float(np.median(e))))
    return rows
