"""Tracking back from a point a person placed, to mend the frames before it."""
from __future__ import annotations

from fantrack.method.smoothing import join_backwards
from fantrack.status import Status

__all__ = ["track_back"]

def track_back(tracker_type, params, sigma, name, recent, history, j, index):
    """Point j was placed by hand in frame ``index``: track it back through the
    ``recent`` frames (as given, newest last) with a tracker of its own and
    mend the earlier trajectory in ``history``
    (:func:`~fantrack.method.smoothing.join_backwards`).

    Parameters
    ----------
    tracker_type : type
        :class:`~fantrack.Tracker`, to follow the point back with.
    params : Params
        The run's; the tracker back neither asks, re-acquires, smooths nor
        tracks back itself.
    sigma : float
        The run's presmoothing.
    name : str
        The point's name.

    Examples
    --------
    A person's answer in frame 4 mends the frames before it:

    >>> import fantrack
    >>> frames = np.zeros((6, 30, 40)); frames[:4, 10:15, 10:15] = np.arange(25.0).reshape(5, 5)
    >>> r = fantrack.track(frames, [(12, 12)], params=fantrack.Params(u=2, v=2),
    ...                    on_lost=lambda e: (12, 12))
    >>> fantrack.Status(r.status[4, 0]).label
    'manual'
    """
    back = tracker_type(params.replace(policy="stop", doubt_below=0.0, reacquire_radius=0,
                                       backtrack_window=0, smooth_window=0, groups=(), links=(),
                                       presmooth=sigma), names=[name])
    back.start(recent[-1], history.last().reported[j:j + 1])
    for g in reversed(list(recent)[:-1]):
        _, status = back.update(g)
        if status[0] not in (Status.TRACKED, Status.CORRECTED):
            break
    join_backwards(history, j, index, back.result())
