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
from fantrack._validation import InputError, InputTypeError
from fantrack._version import __version__
from fantrack.batching import batch
from fantrack.io.sources import open_frames
from fantrack.matching import simd  # noqa: F401  (the kernel's instruction set, FANTRACK_SIMD)
from fantrack.matching.threads import get_num_threads, set_num_threads
from fantrack.method import confidence  # noqa: F401  (the confidence model, for its fit script)
from fantrack.method.candidates import adaptive_count, select_candidates
from fantrack.method.evaluation import evaluate
from fantrack.method.motion import fan_region, predict, search_radius, vertex_angle
from fantrack.method.similarity import ncc
from fantrack.method.smoothing import path_deviation, smooth_trajectory
from fantrack.params import Params
from fantrack.result import Result
from fantrack.status import Status
from fantrack.tracking.retrack import Patch, retrack
from fantrack.tracking.round_trip import check_round_trip
from fantrack.tracking.sequence import track
from fantrack.tracking.tracker import JOINT_NAMES, SKELETON, LostEvent, Tracker, TrackingLost

__all__ = [
    "track", "Tracker", "Result", "Params", "Status", "LostEvent", "TrackingLost", "ncc",
    "predict", "vertex_angle", "search_radius", "fan_region", "adaptive_count",
    "select_candidates", "evaluate", "path_deviation", "smooth_trajectory", "JOINT_NAMES",
    "SKELETON", "InputError", "InputTypeError", "batch", "set_num_threads", "get_num_threads",
    "retrack", "Patch", "check_round_trip", "open_frames", "__version__",
]
