"""Which point-frames of a run deserve a person's look, as the review page flags them."""
from __future__ import annotations

import numpy as np

from fantrack.status import Status
from fantrack.tracking.likeness import LIKENESS_FRAMES

__all__ = ["DOUBTFUL_BELOW", "STRAYED_BEYOND", "NEIGHBOURS", "DISPUTED_BEYOND", "FADED_BY",
           "LEVEL_FRAMES", "ROUND_TRIP_BEYOND", "flagged", "flagged_in", "strayed", "faded",
           "held", "flag_summary"]

#: Below this confidence a matched point is flagged as doubtful. With
#: STRAYED_BEYOND, the pair of the grid tried (0.5-0.65; 1.25-1.7) whose review
#: of the flags only ends most accurate while flagging at most 15% of the
#: point-frames of the benchmark's tuning runs (``python
#: benchmarks/review_effort.py --seeds 0,1,2 --no-mp4 --no-flies``: 14.2%
#: flagged, PCK@4 0.809 before review and 0.928 after).
DOUBTFUL_BELOW = 0.5

#: A point is compared with this many neighbours: the nearest where all were placed.
NEIGHBOURS = 2
#: A matched point whose distance to each of its neighbours has grown or
#: shrunk by more than this factor since both were last placed has strayed.
STRAYED_BEYOND = 1.5


#: Tracked both ways between two placements (keyframes), a point whose forward
#: and backward runs are further apart than this (px) is disputed: at least
#: one of them is more than 4 px off. On the benchmark's tuning runs with the
#: last frame placed too, these flags beside the others: PCK@4 0.874 before
#: review and 0.963 after, 20.6% flagged (4 px: 0.968, 30.7%; none: 0.941, 8.0%).
DISPUTED_BEYOND = 8.0

#: Tracked back from a frame over the frames before it
#: (``fantrack.tracking.round_trip``), a point that comes further than this (px)
#: from the run somewhere on the way is unconfirmed there. Of the distances
#: tried (3, 4, 8), the one whose review of the flags ends most accurate while
#: flagging at most 15% of the point-frames of the benchmark's tuning runs
#: (``python benchmarks/review_effort.py --seeds 0,1,2 --no-mp4 --no-flies``,
#: round trips of 20 frames: 15.0% flagged, PCK@4 0.947 after review against
#: 0.932 without round trips; 3 px: 15.2% and 0.948; 8 px: 14.7% and 0.930).
ROUND_TRIP_BEYOND = 4.0


#: A point's likeness to its references over the LEVEL_FRAMES frames after it
#: was placed is its level (as the tracker's own doubt rule takes it:
#: ``fantrack.tracking.likeness``); a matched point whose likeness is more than
#: FADED_BY below the level of its latest placement has faded: its window no
#: longer looks as it did where a person put it, however confident the match.
#: Of the drops tried (0.1-0.4), the one whose review of the flags ends most
#: accurate while flagging at most 15% of the point-frames of the benchmark's
#: tuning runs (``python benchmarks/review_effort.py --seeds 0,1,2 --no-mp4
#: --no-flies``: 14.5% flagged, PCK@4 0.932 after review against 0.929 without
#: faded flags; 0.15: 22.1% and 0.942; 0.1: 29.2% and 0.948).
LEVEL_FRAMES = LIKENESS_FRAMES
FADED_BY = 0.35


def faded(status, likeness):
    """Matched points whose likeness fell from its level after their latest placement, (T, J) bool.

    A point's level is the mean of its measured likenesses (``reference_phi``)
    in the LEVEL_FRAMES frames after each run of frames where a person placed
    it; with fewer than half of them measured it has none, and nothing is
    faded until its next placement.

    Parameters
    ----------
    status : ndarray, shape (T, J)
        Status codes (:class:`~fantrack.Status`).
    likeness : ndarray, shape (T, J)
        :attr:`Result.reference_phi <fantrack.Result.reference_phi>` (NaN where
        not measured).

    Examples
    --------
    >>> status = np.array([[Status.MANUAL]] + [[Status.TRACKED]] * 13)
    >>> likeness = np.array([[np.nan]] + [[0.9]] * 10 + [[0.6], [0.5], [np.nan]])
    >>> faded(status, likeness)[10:, 0].tolist()
    [False, False, True, False]
    """
    status = np.asarray(status)
    likeness = np.asarray(likeness, dtype=np.float64)
    n_frames, n_points = status.shape
    out = np.zeros((n_frames, n_points), dtype=bool)
    placed = status == Status.MANUAL
    matched = np.isin(status, (Status.TRACKED, Status.CORRECTED))
    for j in range(n_points):
        # The first frame after each run of placements starts a stretch.
        starts = np.flatnonzero(placed[:-1, j] & ~placed[1:, j]) + 1
        ends = np.append(starts[1:], n_frames)
        for start, end in zip(starts, ends):
            early = likeness[start:min(start + LEVEL_FRAMES, end), j]
            measured = early[np.isfinite(early)]
            if len(measured) < (LEVEL_FRAMES + 1) // 2:
                continue
            with np.errstate(invalid="ignore"):    # (NaN likeness: not faded)
                fell = likeness[start:end, j] < measured.mean() - FADED_BY
            out[start:end, j] = fell & matched[start:end, j]
    return out


def held(status, likeness):
    """The first frame of each stretch in which a point stands where its body
    put it, not its own match, (T, J) bool.

    A point of a group that matched too far from where its body puts it is
    moved to the nearest place there that looks like it
    (:meth:`Bodies.hold <fantrack.tracking.bodies.Bodies.hold>`): it stays
    matched, but its likeness is not measured (NaN), and its confidence says
    even odds. Such a stretch is worth one look where it starts: a correction
    there, re-tracked with the group, mends the frames after it.

    Parameters
    ----------
    status : ndarray, shape (T, J)
        Status codes (:class:`~fantrack.Status`).
    likeness : ndarray, shape (T, J)
        :attr:`Result.reference_phi <fantrack.Result.reference_phi>`.

    Examples
    --------
    >>> status = np.array([[Status.MANUAL]] + [[Status.TRACKED]] * 5)
    >>> likeness = np.array([[np.nan], [0.9], [np.nan], [np.nan], [0.8], [np.nan]])
    >>> held(status, likeness)[:, 0].tolist()
    [False, False, True, False, False, True]
    """
    status = np.asarray(status)
    unmeasured = np.isin(status, (Status.TRACKED, Status.CORRECTED)) & np.isnan(
        np.asarray(likeness, dtype=np.float64))
    out = unmeasured.copy()
    out[1:] &= ~unmeasured[:-1]
    return out


def strayed(points, status):
    """Matched points that have strayed from their neighbours, (T, J) bool.

    Points on one body keep their distances; a point that slid off its
    feature or jumped to a look-alike does not, however well its window
    matches. Each point's NEIGHBOURS nearest points are taken in the last
    frame where every point with a position was placed by hand (the start;
    a point without one there is nobody's neighbour); in each frame
    its distance to each of them is compared with their distance in the
    latest frame up to then where both were placed by hand. A point is strayed
    where every one of those distances changed by more than a factor
    STRAYED_BEYOND (one neighbour keeping its distance vouches for it).

    Parameters
    ----------
    points : ndarray, shape (T, J, 2)
        (x, y) per frame and point; NaN where a point has no position.
    status : ndarray, shape (T, J)
        Status codes (:class:`~fantrack.Status`).

    Examples
    --------
    >>> pts = np.array([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]],
    ...                 [[0.0, 0.0], [10.0, 0.0], [0.0, 30.0]]])
    >>> status = np.array([[Status.MANUAL] * 3, [Status.TRACKED] * 3])
    >>> strayed(pts, status)[1].tolist()
    [False, False, True]
    """
    points = np.asarray(points, dtype=np.float64)
    status = np.asarray(status)
    n_frames, n_points = status.shape
    out = np.zeros((n_frames, n_points), dtype=bool)
    placed = status == Status.MANUAL
    # The start: frames where every point with a position was placed by hand.
    every = np.flatnonzero((placed | np.isnan(points[..., 0])).all(axis=1) & placed.any(axis=1))
    if n_points < 2 or len(every) == 0:
        return out
    start = points[every[-1]]
    gap = np.linalg.norm(start[:, None] - start[None], axis=-1)
    np.fill_diagonal(gap, np.inf)
    nearest = np.argsort(gap, axis=1)[:, :min(NEIGHBOURS, n_points - 1)]
    frames = np.arange(n_frames)
    matched = np.isin(status, (Status.TRACKED, Status.CORRECTED, Status.RECOVERED))
    limit = np.log(STRAYED_BEYOND)
    for j in range(n_points):
        far = np.ones(n_frames, dtype=bool)
        measured = np.zeros(n_frames, dtype=bool)
        for k in nearest[j]:
            # The latest frame up to each frame where both were placed (a
            # correction of one alone is no measure: its neighbour may be off).
            both = placed[:, j] & placed[:, k]
            last = np.maximum.accumulate(np.where(both, frames, -1))
            known = last >= 0
            then = np.linalg.norm(points[last, j] - points[last, k], axis=-1)
            now = np.linalg.norm(points[:, j] - points[:, k], axis=-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                change = np.abs(np.log(now / then))
            # A neighbour without a position vouches for nothing and accuses nobody.
            here = known & np.isfinite(change)
            far &= ~(here & (change <= limit))
            measured |= here
        out[:, j] = far & measured & matched[:, j]
    return out


def flagged(status, conf, points=None, disagreement=None, likeness=None, round_trip=None):
    """Which point-frames deserve a look, (T, J) of str codes: '' none,
    'doubtful' (matched with confidence below DOUBTFUL_BELOW), 'faded'
    (matched, but less like its references than after it was placed:
    :func:`faded`; only when ``likeness`` is given), 'held' (where its body
    starts to hold it: :func:`held`; only when ``likeness`` is given), 'strayed' (matched, but
    away from its neighbours: :func:`strayed`; only when ``points`` are
    given), 'disputed' (the forward and backward runs between two placements
    disagree by more than DISPUTED_BEYOND; only when ``disagreement`` is
    given), 'unconfirmed' (matched, but tracked back from there it does not
    return to the run: further than ROUND_TRIP_BEYOND from it; only when
    ``round_trip`` is given), 'lost' (no match: predicted, lost, out of
    frame, no frame), 'recovered'.

    Parameters
    ----------
    status : ndarray, (T, J) int8
        Status codes (:class:`~fantrack.Status`).
    conf : ndarray, (T, J) float
        Confidence of each position.
    points : ndarray, (T, J, 2) float, optional
        Positions (x, y), for the neighbours' check.
    disagreement : ndarray, (T, J) float, optional
        :attr:`Result.disagreement <fantrack.Result.disagreement>`.
    likeness : ndarray, (T, J) float, optional
        :attr:`Result.reference_phi <fantrack.Result.reference_phi>`.
    round_trip : ndarray, (T, J) float, optional
        :attr:`Result.round_trip <fantrack.Result.round_trip>`.

    Examples
    --------
    >>> status = np.array([[Status.MANUAL, Status.TRACKED, Status.TRACKED, Status.LOST]]).T
    >>> flagged(status, np.array([[1.0, 0.9, 0.3, 0.0]]).T)[:, 0].tolist()
    ['', '', 'doubtful', 'lost']
    """
    out = np.full(status.shape, "", dtype=object)
    if disagreement is not None:
        with np.errstate(invalid="ignore"):
            out[np.asarray(disagreement) > DISPUTED_BEYOND] = "disputed"
    if points is not None:
        out[strayed(points, status)] = "strayed"
    if likeness is not None:
        out[faded(status, likeness)] = "faded"
        out[held(status, likeness)] = "held"
    matched = np.isin(status, (Status.TRACKED, Status.CORRECTED))
    if round_trip is not None:
        with np.errstate(invalid="ignore"):
            out[matched & (np.asarray(round_trip) > ROUND_TRIP_BEYOND)] = "unconfirmed"
    out[matched & (conf < DOUBTFUL_BELOW)] = "doubtful"
    out[np.isin(status, (Status.PREDICTED, Status.LOST, Status.OUT_OF_FRAME,
                         Status.NO_FRAME))] = "lost"
    out[status == Status.RECOVERED] = "recovered"
    return out


def flagged_in(arrays):
    """:func:`flagged` of a run's arrays by field name (``status``,
    ``confidence``, ``points``, and ``disagreement``, ``reference_phi`` and
    ``round_trip`` where it has them): what the review page shows.

    Examples
    --------
    >>> arrays = {"status": np.array([[Status.MANUAL], [Status.LOST]], np.int8),
    ...           "confidence": np.array([[1.0], [0.0]]), "points": np.zeros((2, 1, 2))}
    >>> flagged_in(arrays)[:, 0].tolist()
    ['', 'lost']
    """
    return flagged(arrays["status"], arrays["confidence"], arrays["points"],
                   arrays.get("disagreement"), arrays.get("reference_phi"),
                   arrays.get("round_trip"))


def flag_summary(status, conf, points, out, disagreement=None, likeness=None,
                 round_trip=None):
    """One line for the end of a run: how many point-frames are flagged, of
    which kind (:func:`flagged`), and where to look at them (the run folder ``out``).

    Examples
    --------
    >>> status = np.array([[Status.MANUAL, Status.TRACKED], [Status.TRACKED, Status.LOST]])
    >>> pts = np.array([[[0.0, 0.0], [10.0, 0.0]], [[0.0, 0.0], [np.nan, np.nan]]])
    >>> flag_summary(status, np.array([[1.0, 0.9], [0.3, 0.0]]), pts, "run")
    'flagged for review: 2 of 4 point-frames (50.0%; doubtful 1, lost 1): fantrack review run'
    >>> flag_summary(status[:1], np.array([[1.0, 0.9]]), pts[:1], "run")
    'flagged for review: none of 2 point-frames'
    """
    flags = flagged(status, conf, points, disagreement, likeness, round_trip)
    n, total = int(np.count_nonzero(flags != "")), flags.size
    if n == 0:
        return f"flagged for review: none of {total} point-frames"
    kinds = ", ".join(f"{kind} {int(np.count_nonzero(flags == kind))}"
                      for kind in ("doubtful", "faded", "held", "strayed", "disputed",
                                   "unconfirmed", "lost", "recovered")
                      if np.any(flags == kind))
    return (f"flagged for review: {n} of {total} point-frames ({100.0 * n / total:.1f}%; "
            f"{kinds}): fantrack review {out}")
