"""DeepLabCut's CSV layout, and the likelihood every pose-tool file gives a point."""
from __future__ import annotations

import csv

import numpy as np

from fantrack._atomic import atomic_open
from fantrack.result import csv_number

__all__ = ["dlc_likelihood", "write_dlc_csv"]


def dlc_likelihood(result):
    """(T, J) likelihood for DeepLabCut-style files: the result's confidence
    (its checked confidence, :attr:`Result.checked_confidence
    <fantrack.Result.checked_confidence>`), so 1 where placed by hand and 0
    where there is no position.

    Examples
    --------
    >>> from fantrack import Params, Result, Status
    >>> status = np.array([[Status.MANUAL, Status.TRACKED, Status.LOST]], np.int8)
    >>> r = Result(np.zeros((1, 3, 2)), status, np.array([[np.nan, 0.8, np.nan]]),
    ...            np.zeros((1, 3)), ("a", "b", "c"), Params(), np.array([[np.nan, 0.95, np.nan]]))
    >>> like = dlc_likelihood(r)
    >>> float(like[0, 0]), bool(0 < like[0, 1] < 1), float(like[0, 2])
    (1.0, True, 0.0)
    """
    no_position = np.isnan(result.points).any(axis=-1)
    return np.where(no_position, 0.0, result.checked_confidence)


def write_dlc_csv(path, result, scorer="fantrack"):
    """DeepLabCut's CSV layout: header rows scorer / bodyparts / coords, then one
    row per frame with x, y, likelihood per point (empty x, y without position).

    Examples
    --------
    >>> import os, tempfile
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((2, 1, 2)), np.zeros((2, 1), np.int8), np.ones((2, 1)),
    ...            np.ones((2, 1)), ("head",), Params())
    >>> path = os.path.join(tempfile.mkdtemp(), "points_dlc.csv")
    >>> write_dlc_csv(path, r)
    >>> [line.split(",")[:2] for line in open(path).read().split()[:3]]
    [['scorer', 'fantrack'], ['bodyparts', 'head'], ['coords', 'x']]
    """
    like = dlc_likelihood(result)
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["scorer"] + [scorer] * (3 * len(result.names)))
        writer.writerow(["bodyparts"] + [n for n in result.names for _ in range(3)])
        writer.writerow(["coords"] + ["x", "y", "likelihood"] * len(result.names))
        for t in range(result.n_frames):
            row = [t]
            for j in range(len(result.names)):
                x, y = result.points[t, j]
                row += [csv_number(x), csv_number(y), csv_number(like[t, j])]
            writer.writerow(row)
