"""A doubt rule: a point whose likeness to its references fell from the level
it had just after it was placed."""
from __future__ import annotations

import numpy as np

__all__ = ["fell_from_likeness", "LIKENESS_FRAMES", "LIKENESS_SURE", "LIKENESS_DROP"]

#: A point's likeness to its references over the LIKENESS_FRAMES frames after
#: it was placed is its level when surely right. Where that level is above
#: LIKENESS_SURE (the window looks just like its references: a still start, a
#: rigid marker, an insect filmed from above) a fall of more than
#: LIKENESS_DROP below it makes the point doubtful whatever its confidence,
#: which was fitted on footage whose right points vary far more (on the fly
#: clip wrong points kept a median confidence of 0.82); only when a person can
#: be asked (``on_lost``): without one, searching for such points found none
#: and cost a third more time per frame on the speed benchmark. Chosen on the
#: benchmark's tuning seeds with a simulated person (0.95 against 0.9 and
#: 0.97: the most accuracy within 10 questions per 1,000 point-frames).
LIKENESS_FRAMES = 10
LIKENESS_SURE = 0.95
LIKENESS_DROP = 0.05


def fell_from_likeness(states, matched, reference_phi, frame_index):
    """Which matched points fell from the likeness they had when surely right.

    A point's likenesses to its references (``reference_phi``) in the
    LIKENESS_FRAMES frames after it was placed add up to its level
    (``states.likeness_sum`` and ``likeness_count``, reset when it is placed
    again). Afterwards a point whose level is above LIKENESS_SURE and whose
    likeness is more than LIKENESS_DROP below it has fallen.

    Parameters
    ----------
    states : PointStates
    matched : ndarray of intp, shape (A,)
        The points matched in frame ``frame_index``.
    reference_phi : ndarray, shape (A,)
        Their likeness there (NaN where it was not measured).
    frame_index : int

    Returns
    -------
    ndarray of bool, shape (A,)

    Examples
    --------
    A point placed in frame 0 whose windows then look just like its references:

    >>> from fantrack.tracking.pointstate import PointStates
    >>> s = PointStates(np.zeros((1, 3, 3)), np.zeros((1, 2)), np.zeros((1, 1, 3, 3)),
    ...                 np.zeros((1, 1, 5, 5)))
    >>> def fell(t, r): return bool(fell_from_likeness(s, np.array([0]), np.array([r]), t)[0])
    >>> [fell(t, 0.99) for t in range(1, 11)] == [False] * 10
    True
    >>> fell(11, 0.95), fell(12, 0.9)
    (False, True)
    """
    since = frame_index - states.placed_at[matched]
    settling = since <= LIKENESS_FRAMES
    if np.count_nonzero(settling):
        adding = settling & np.isfinite(reference_phi)
        states.likeness_sum[matched[adding]] += reference_phi[adding]
        states.likeness_count[matched[adding]] += 1
    count = states.likeness_count[matched]
    known = ~settling & (count >= (LIKENESS_FRAMES + 1) // 2)
    if not np.count_nonzero(known):
        return known
    level = states.likeness_sum[matched] / np.maximum(count, 1)
    with np.errstate(invalid="ignore"):             # (NaN likeness: not fallen)
        return known & (level > LIKENESS_SURE) & (reference_phi < level - LIKENESS_DROP)
