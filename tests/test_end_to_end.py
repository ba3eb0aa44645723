"""Seven joints of the default synthetic runner (120 frames, seed 0), tracked from
the true positions in frames 0-2; accuracy against the ground truth.

The floors are the figures measured with the defaults (README, "Accuracy"),
less 0.05 for platform differences in floating point; the pure-NCC baseline
(W1 = W2 = 0, W3 = 1) is measured the same way.
"""
import numpy as np
import pytest

import fantrack
from fantrack.metrics import point_errors, within

# Measured fraction of frames 3-119 within 2 px and 4 px, per joint:
#              head  shoulder elbow wrist  hip  knee  ankle
DEFAULT_2PX = [0.72, 0.45, 0.09, 0.03, 0.29, 0.50, 0.34]
DEFAULT_4PX = [1.00, 1.00, 0.20, 0.08, 0.77, 0.97, 0.63]
PURE_NCC_2PX = [0.84, 0.22, 0.22, 0.01, 0.28, 0.70, 0.39]
PURE_NCC_4PX = [1.00, 0.82, 0.33, 0.05, 0.77, 0.97, 0.79]


def _errors(seq, params):
    result = fantrack.track(seq.frames, seq.points[:3], params=params, names=seq.names)
    assert result.points.shape == (120, 7, 2)
    return point_errors(result.points[3:], seq.points[3:])


@pytest.mark.parametrize("label, params, floor2, floor4", [
    ("default", fantrack.Params(), DEFAULT_2PX, DEFAULT_4PX),
    ("pure NCC", fantrack.Params(w1=0.0, w2=0.0, w3=1.0), PURE_NCC_2PX, PURE_NCC_4PX),
])
def test_runner_accuracy(runner_seq, label, params, floor2, floor4):
    err = _errors(runner_seq, params)
    got2, got4 = within(err, 2), within(err, 4)
    assert np.all(got2 >= np.array(floor2) - 0.05), (label, np.round(got2, 2))
    assert np.all(got4 >= np.array(floor4) - 0.05), (label, np.round(got4, 2))
    # and the tracker is not a stub: trunk joints are followed closely
    assert np.median(err[:, list(runner_seq.names).index("head")]) < 2.5
