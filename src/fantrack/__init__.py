"""fantrack: follow hand-picked feature points through long high-speed image sequences.

The method of Mo Weiguo, "Combining motion smoothness and greyscale
consistency in analysing real world human body motion": predict each point
from constant velocity and acceleration, search a fan-shaped region that
narrows with speed, score it by normalised cross-correlation, choose among an
adaptive number of candidates by motion smoothness, correct through earlier
candidates, ask a person (or a policy) when that fails.

Coordinates are (x, y) pixels, x right, y down, origin at the centre of the
top-left pixel.
"""
from . import confidence  # noqa: F401  (the model, fantrack.confidence, for its fit script)
from ._validation import InputError, InputTypeError
from .batching import batch
from .candidates import adaptive_count, select_candidates
from .evaluation import evaluate
from .motion import fan_region, predict, search_radius, vertex_angle
from .params import Params
from .result import Result
from .similarity import ncc
from .smoothing import path_deviation, smooth_trajectory
from .status import Status
from . import simd  # noqa: F401  (fantrack.simd: the kernel's instruction set, FANTRACK_SIMD)
from .threads import get_num_threads, set_num_threads
from .tracker import JOINT_NAMES, SKELETON, LostEvent, Tracker, TrackingLost, track

__version__ = "0.1.0"

__all__ = [
    "track", "Tracker", "Result", "Params", "Status", "LostEvent", "TrackingLost", "ncc",
    "predict", "vertex_angle", "search_radius", "fan_region", "adaptive_count",
    "select_candidates", "evaluate", "path_deviation", "smooth_trajectory", "JOINT_NAMES",
    "SKELETON", "InputError", "InputTypeError", "batch", "set_num_threads", "get_num_threads",
]
