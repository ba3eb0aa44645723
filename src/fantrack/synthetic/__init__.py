"""Synthetic high-speed sequences with known point positions, for tests and benchmarks.

A side-view runner (:func:`runner`, :func:`iter_runner`) and a turning textured
body (:func:`turning_body`); every sequence is seeded and deterministic.
"""
from fantrack.synthetic.scenes import (FPS, JOINTS, MAX_BACKGROUND_WIDTH, RunnerConfig,
                                       SyntheticSequence, iter_runner, runner)
from fantrack.synthetic.turning import BODY_POINTS, turning_body

__all__ = ["RunnerConfig", "SyntheticSequence", "runner", "iter_runner", "turning_body", "JOINTS",
           "BODY_POINTS", "FPS", "MAX_BACKGROUND_WIDTH"]
