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
DEFAULT_2PX = [1.00, 1.00, 0.96, 0.56, 0.67, 0.46, 0.76]
DEFAULT_4PX = [1.00, 1.00, 1.00, 0.65, 1.00, 0.82, 1.00]
PURE_NCC_2PX = [1.00, 1.00, 0.96, 0.56, 0.67, 0.46, 0.77]
PURE_NCC_4PX = [1.00, 1.00, 1.00, 0.64, 1.00, 0.82, 1.00]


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
    assert np.median(err[:, list(runner_seq.names).index("head")]) < 1.0


def test_the_papers_literal_method_drifts_where_the_defaults_do_not(runner_seq):
    """No anchor, 15x15 windows, T = 0.7, the paper's weights: the literal reading
    of SPEC, which the defaults were measured against (README, "Accuracy")."""
    literal = fantrack.Params(u=7, v=7, threshold=0.7, w1=0.25, w2=0.25, w3=0.5,
                              anchor_threshold=1.0, subpixel="track")
    within4_literal = float(np.mean(_errors(runner_seq, literal) <= 4))
    within4_default = float(np.mean(_errors(runner_seq, fantrack.Params()) <= 4))
    assert within4_literal == pytest.approx(0.61, abs=0.05)
    assert within4_default > within4_literal + 0.2
