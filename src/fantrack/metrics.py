"""Accuracy of tracked points against ground truth, in the style of point-tracking benchmarks."""
from __future__ import annotations

import numpy as np

__all__ = ["point_errors", "within", "accuracy_table", "summary", "auroc", "reliability",
           "THRESHOLDS", "SURVIVAL_PX"]

#: Pixel thresholds of the TAP-Vid style "fraction within" metrics (in image pixels).
THRESHOLDS = (1, 2, 4, 8, 16)
#: A point has not survived once its error first exceeds this many pixels.
SURVIVAL_PX = 10.0


def point_errors(points, truth):
    """Euclidean error per frame and point; +inf where the tracker has no position.

    Parameters
    ----------
    points, truth : ndarray, shape (T, J, 2)
        Tracked and true (x, y). Frames where the truth is NaN (unlabelled)
        give NaN, which every metric leaves out.

    Returns
    -------
    ndarray, shape (T, J)

    Examples
    --------
    >>> truth = np.zeros((2, 1, 2))
    >>> point_errors(np.array([[[3.0, 4.0]], [[np.nan, np.nan]]]), truth).tolist()
    [[5.0], [inf]]
    """
    points = np.asarray(points, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    err = np.hypot(points[..., 0] - truth[..., 0], points[..., 1] - truth[..., 1])
    missing = np.isnan(points).any(axis=-1)
    err[missing] = np.inf
    err[np.isnan(truth).any(axis=-1)] = np.nan
    return err


def within(errors, threshold):
    """Fraction of labelled point-frames with error <= threshold, per point, shape (J,).

    Examples
    --------
    >>> within(np.array([[0.5, 3.0], [1.5, np.nan]]), 2).tolist()
    [1.0, 0.0]
    """
    labelled = ~np.isnan(errors)
    hits = np.where(labelled, errors <= threshold, False)
    with np.errstate(invalid="ignore", divide="ignore"):
        return hits.sum(axis=0) / labelled.sum(axis=0)


def survival(errors, limit=SURVIVAL_PX):
    """Per point, the fraction of its labelled frames before its error first exceeds ``limit``."""
    out = np.full(errors.shape[1], np.nan)
    for j in range(errors.shape[1]):
        e = errors[:, j][~np.isnan(errors[:, j])]
        if len(e):
            bad = np.flatnonzero(e > limit)
            out[j] = (bad[0] if len(bad) else len(e)) / len(e)
    return out


def summary(errors):
    """Benchmark figures over all labelled point-frames of ``errors`` (T, J).

    Returns
    -------
    dict
        ``within_1`` .. ``within_16`` (fractions), ``delta_avg`` (their mean),
        ``median_px`` (median error; inf when most points have no position),
        ``survival`` (mean over points of the fraction of frames before the
        first error above 10 px), ``n`` (labelled point-frames).

    Examples
    --------
    >>> s = summary(np.array([[0.5], [3.0], [20.0]]))
    >>> s["within_1"], s["within_4"], s["n"]
    (0.3333333333333333, 0.6666666666666666, 3)
    """
    e = errors[~np.isnan(errors)]
    out = {f"within_{t}": float(np.mean(e <= t)) if len(e) else np.nan for t in THRESHOLDS}
    out["delta_avg"] = float(np.mean([out[f"within_{t}"] for t in THRESHOLDS]))
    out["median_px"] = float(np.median(e)) if len(e) else np.nan
    out["survival"] = float(np.nanmean(survival(errors)))
    out["n"] = int(len(e))
    return out


def accuracy_table(errors, names):
    """Rows (name, within 2 px, within 4 px, median error) per point and 'all'.

    Examples
    --------
    >>> accuracy_table(np.array([[1.0, 3.0], [5.0, 1.0]]), ("a", "b"))[0]
    ('a', 0.5, 0.5, 3.0)
    """
    rows = []
    for j, name in enumerate(names):
        e = errors[:, j][~np.isnan(errors[:, j])]
        rows.append((name, float(np.mean(e <= 2)), float(np.mean(e <= 4)), float(np.median(e))))
    e = errors[~np.isnan(errors)]
    rows.append(("all", float(np.mean(e <= 2)), float(np.mean(e <= 4)), float(np.median(e))))
    return rows


def auroc(score, positive):
    """Area under the ROC curve: the chance that a random positive scores above
    a random negative (ties count half).

    Parameters
    ----------
    score : array_like
        Any real values; NaN entries are left out.
    positive : array_like of bool, same shape

    Returns
    -------
    float
        NaN when either class is empty.

    Examples
    --------
    >>> auroc([0.1, 0.4, 0.35, 0.8], [False, False, True, True])
    0.75
    """
    s = np.asarray(score, dtype=np.float64).ravel()
    y = np.asarray(positive, dtype=bool).ravel()
    keep = np.isfinite(s)
    s, y = s[keep], y[keep]
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    _, inverse, counts = np.unique(s, return_inverse=True, return_counts=True)
    # Mid-ranks of tied values: each distinct value's mean rank.
    mid = np.cumsum(counts) - (counts - 1) / 2.0
    ranks = mid[inverse]
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def reliability(confidence, correct, bins=10):
    """Reliability curve: per confidence bin, the mean confidence, the fraction
    actually correct, and the count.

    Parameters
    ----------
    confidence : array_like, values in [0, 1]
    correct : array_like of bool, same shape
    bins : int

    Returns
    -------
    list of (float, float, int)
        One row per non-empty bin, lowest first.

    Examples
    --------
    >>> reliability([0.0, 0.25, 0.75, 1.0], [False, False, True, False], bins=2)
    [(0.125, 0.0, 2), (0.875, 0.5, 2)]
    """
    c = np.asarray(confidence, dtype=np.float64).ravel()
    y = np.asarray(correct, dtype=bool).ravel()
    keep = np.isfinite(c)
    c, y = c[keep], y[keep]
    which = np.minimum((c * bins).astype(int), bins - 1)
    return [(float(c[which == b].mean()), float(y[which == b].mean()), int((which == b).sum()))
            for b in range(bins) if np.any(which == b)]
