"""End to end against known answers, on both backends.

The default synthetic runner (120 frames, seed 0, seven joints tracked from the
true positions in frames 0-2): per joint, the fraction of frames 3-119 within 2
and 4 px may not fall below what it measures now (README, "Accuracy"). One frame
is 1/117 = 0.0085 of a joint, so each floor sits 0.005 under the measured figure:
one more frame off fails. The golden results (test_golden.py) pin every position;
these floors say what the figures mean.
"""
import numpy as np
import pytest

import fantrack
from fantrack import Params, Status, track
from fantrack.metrics import point_errors, within

# Measured fraction of frames 3-119 within 2 px and 4 px, per joint:
#              head  shoulder elbow  wrist  hip    knee   ankle
DEFAULT_2PX = [1.000, 1.000, 0.957, 0.573, 0.667, 0.462, 0.915]
DEFAULT_4PX = [1.000, 1.000, 1.000, 0.658, 1.000, 0.821, 1.000]
# The paper's literal method (Params.literal()): all joints, within 4 px.
LITERAL_4PX = 0.261


def _errors(seq, params):
    result = fantrack.track(seq.frames, seq.points[:3], params=params, names=seq.names)
    assert result.points.shape == (120, 7, 2)
    return point_errors(result.points[3:], seq.points[3:])


def test_runner_accuracy_holds_its_measured_figures(runner_seq, backend):
    err = _errors(runner_seq, Params(backend=backend))
    got2, got4 = within(err, 2), within(err, 4)
    assert np.all(got2 >= np.array(DEFAULT_2PX) - 0.005), np.round(got2, 3)
    assert np.all(got4 >= np.array(DEFAULT_4PX) - 0.005), np.round(got4, 3)
    # and the tracker is not a stub: trunk joints are followed closely
    assert np.median(err[:, list(runner_seq.names).index("head")]) < 1.0


def test_the_papers_literal_method_drifts_where_the_defaults_do_not(runner_seq):
    """Params.literal(): 15x15 windows, T = 0.7, the paper's weights, whole pixels,
    no anchor; the paper's method the defaults were measured against."""
    within4_literal = float(np.mean(_errors(runner_seq, Params.literal()) <= 4))
    within4_default = float(np.mean(_errors(runner_seq, Params()) <= 4))
    assert within4_literal == pytest.approx(LITERAL_4PX, abs=0.005)
    assert within4_default > within4_literal + 0.5


def _look_alike(seed, noise=30.0):
    """A 9x9 texture moving 4 px/frame to the right, noisy; from frame 5 on a clean
    copy of it (a higher Phi than the noisy original) moves alongside, 2 px ahead
    and 10 px below: inside the fan, but off the direction of motion."""
    rng = np.random.default_rng(seed)
    tex = rng.uniform(0, 255, (9, 9))
    truth = np.array([(30 + 4 * t, 40) for t in range(10)], dtype=float)
    frames = []
    for t, (x, y) in enumerate(truth.astype(int)):
        img = rng.uniform(0, 255, (80, 140))
        img[y - 4:y + 5, x - 4:x + 5] = np.clip(tex + rng.normal(0, noise, tex.shape), 0, 255)
        if t >= 5:
            img[y + 6:y + 15, x - 2:x + 7] = tex
        frames.append(img)
    return np.stack(frames), truth


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_motion_terms_keep_a_point_off_a_look_alike(seed, backend):
    """With W1 = W2 = 0 the evaluation is Phi alone and the point jumps to the
    cleaner copy; the direction and speed terms keep it on its own path. Fails
    when the motion terms stop mattering. (No anchor, no presmoothing: the
    evaluation alone decides; a wide r_min puts the copy inside the fan.)"""
    frames, truth = _look_alike(seed)
    base = Params(r_min=10.0, anchor_threshold=1.0, presmooth=0.0, backend=backend)
    with_motion = track(frames, truth[:3, None], params=base)
    phi_only = track(frames, truth[:3, None], params=base.replace(w1=0.0, w2=0.0, w3=1.0))
    err = np.hypot(*(with_motion.points[:, 0] - truth).T)
    assert np.all(err < 0.5) and np.all(with_motion.status[3:, 0] == Status.TRACKED)
    # Phi alone takes the copy in frame 5 (correction takes it back once the
    # copy's motion leaves the fan) and follows it in the end.
    assert phi_only.status[5, 0] == Status.CORRECTED
    assert np.hypot(*(phi_only.points[-1, 0] - truth[-1])) > 9.0
