"""Golden results: fixed runner sequences tracked with fixed parameters, stored
under ``tests/golden/`` and compared exactly by ``tests/test_golden.py``.

They pin the tracker's behaviour: a change that moves any position by more
than 1e-9 px, or any status, fails the tests. When a change is meant to move
them, regenerate on purpose and say in the commit why the numbers moved::

    python tests/golden.py          # from the repository root, package installed
    python tests/golden.py body     # only the scenarios named
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np

import fantrack
from fantrack import Params, synthetic

HERE = pathlib.Path(__file__).resolve().parent / "golden"

# The simulated person answers with the truth and turns doubtful matches into
# questions with the forward-backward check, as the benchmark's does.
PERSON = dict(fb_tolerance=3.0)

#: name -> (runner options, Params, whether a simulated person answers on_lost,
#: the sequence's maker). Between them: presmoothing on and off, correction,
#: prediction, loss, re-acquisition, asking (when lost, when doubtful and when
#: strayed from the neighbours),
#: tracking back from answers and the smoothing around them, and a group
#: followed as one turning body.
SCENARIOS = {
    "default": (dict(seed=21), Params(), False, synthetic.runner),
    "default-person": (dict(seed=23, clutter=False), Params(), True, synthetic.runner),
    "literal": (dict(seed=24, illumination=0.3), Params.literal(), False, synthetic.runner),
    "person": (dict(seed=24, illumination=0.3), Params(**PERSON), True, synthetic.runner),
    # The same without the neighbours' check (stray_ratio=0): there the
    # wrist's stray is not asked about, and re-acquisition finds a point.
    "person-no-neighbours": (dict(seed=24, illumination=0.3),
                             Params(**PERSON, stray_ratio=0.0), True, synthetic.runner),
    "noise-person": (dict(seed=22, noise=12.0), Params(**PERSON), True, synthetic.runner),
    "body": (dict(seed=7, turn=120.0), Params(groups=(tuple(synthetic.BODY_POINTS),)), False,
             synthetic.turning_body),
}
LENGTH = 60


def answer_with(truth, names):
    """An ``on_lost`` that places the point where the truth has it."""
    index = {n: j for j, n in enumerate(names)}

    def on_lost(event):
        return truth[event.frame_index, index[event.point_name]]
    return on_lost


def run(name, backend="compiled"):
    """Track scenario ``name`` with ``backend``: the :class:`fantrack.Result`."""
    options, params, asks, make = SCENARIOS[name]
    seq = make(length=LENGTH, **options)
    on_lost = answer_with(seq.points, seq.names) if asks else None
    return fantrack.track(seq.frames, seq.points[:3], params=params.replace(backend=backend),
                          names=seq.names, on_lost=on_lost)


def path(name):
    return HERE / f"{name}.npz"


def write(names=()):
    HERE.mkdir(exist_ok=True)
    for name in names or SCENARIOS:
        r = run(name)
        np.savez_compressed(path(name), points=r.points, status=r.status, phi=r.phi,
                            score=r.score, reference_phi=r.reference_phi,
                            confidence=r.confidence)
        print(f"{path(name)}: {r.counts()}")


if __name__ == "__main__":
    sys.exit(write(sys.argv[1:]))
