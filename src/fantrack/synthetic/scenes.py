"""Synthetic high-speed sequences of a side-view runner, with known joint positions.

A seeded, deterministic stand-in for the paper's experiment: 512x512 grey
frames at 100 fps of a runner seen from the side, 3-4 px of body motion per
frame and faster limbs, over a cluttered textured background. The seven
joints of the visible side are the ground truth; the far-side limbs are drawn
behind the body. Options add what real footage brings: sensor noise,
changing light, motion blur, camera pan, a small figure, low contrast, long
runs.

Example
-------
>>> from fantrack import synthetic
>>> seq = synthetic.runner(length=120, seed=0)
>>> seq.frames.shape, seq.points.shape
((120, 512, 512), (120, 7, 2))
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from fantrack.synthetic.drawing import background, disc, segment

__all__ = ["RunnerConfig", "SyntheticSequence", "runner", "iter_runner", "JOINTS"]

#: Nominal frame rate of the synthetic sequences (the paper's high-speed camera).
FPS = 100.0
#: Widest background (px) a panning camera gets; longer pans wrap around it.
MAX_BACKGROUND_WIDTH = 8192

JOINTS = ("head", "shoulder", "elbow", "wrist", "hip", "knee", "ankle")

# Segment lengths as fractions of the figure's height (a standing adult).
_TORSO, _NECK, _UPPER_ARM, _FOREARM, _THIGH, _SHANK, _FOOT = 0.30, 0.10, 0.17, 0.15, 0.245, 0.245, 0.10
# Grey levels (0-255) of the runner's parts before contrast scaling.
_SHIRT, _SHORTS, _SKIN, _SHOE, _HAIR = 205.0, 45.0, 150.0, 235.0, 30.0


@dataclass(frozen=True)
class RunnerConfig:
    """Options of :func:`runner`; every field has a sensible default.

    Attributes
    ----------
    length : int
        Number of frames T.
    seed : int
        Seeds the background, the runner's phase, height on screen and the noise.
    size : (int, int)
        (W, H) of the frames.
    figure_height : float
        Runner's standing height in px (a small figure: ~60).
    speed : float
        Body speed in px/frame before any camera pan.
    cycle : float
        Gait cycle (two steps) in frames.
    noise : float
        Standard deviation of additive Gaussian noise, grey levels.
    illumination : float
        Amplitude of a slow gain change over the run and of a moving light
        gradient (0 = constant light; 0.3 = +-30%).
    blur : float
        Motion blur: exposure as a fraction of the frame interval (0 = sharp).
    pan : float or None
        Fraction of the body motion the camera follows (0 = fixed camera, 1 =
        runner held in place, background streams). None picks the least pan
        that keeps the runner in view for the whole ``length``.
    contrast : float
        Scales the runner's grey levels about the background mean (1 = full).
    clutter : bool
        Cluttered textured background; False gives a smooth plain one.
    markers : bool
        Light discs on the visible joints, as taped markers in a lab.

    Examples
    --------
    >>> RunnerConfig(noise=12.0).noise, RunnerConfig().size
    (12.0, (512, 512))
    """

    length: int = 120
    seed: int = 0
    size: tuple = (512, 512)
    figure_height: float = 180.0
    speed: float = 3.5
    cycle: float = 48.0
    noise: float = 2.0
    illumination: float = 0.0
    blur: float = 0.0
    pan: float | None = None
    contrast: float = 1.0
    clutter: bool = True
    markers: bool = False

    def __post_init__(self):
        checks = {
            "length": (self.length, 1, 10**7), "figure_height": (self.figure_height, 20, 2000),
            "speed": (self.speed, 0, 50), "cycle": (self.cycle, 4, 10**4),
            "noise": (self.noise, 0, 255), "illumination": (self.illumination, 0, 0.9),
            "blur": (self.blur, 0, 1), "contrast": (self.contrast, 0.01, 2),
        }
        for name, (value, lo, hi) in checks.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or not lo <= value <= hi:
                raise ValueError(f"{name}={value!r} must be a number in [{lo}, {hi}]")
        if self.pan is not None and not (isinstance(self.pan, (int, float)) and 0 <= self.pan <= 1):
            raise ValueError(f"pan={self.pan!r} must be None or a number in [0, 1]")
        w, h = self.size
        if not (64 <= w <= 8192 and 64 <= h <= 8192):
            raise ValueError(f"size={self.size!r} must be (W, H) with each in [64, 8192]")
        if self.figure_height > 0.9 * h:
            raise ValueError(f"figure_height={self.figure_height!r} must fit in the frame "
                             f"height {h} (at most {0.9 * h:g})")


@dataclass(frozen=True)
class SyntheticSequence:
    """Frames and ground truth of a synthetic run.

    Attributes
    ----------
    frames : ndarray of uint8, shape (T, H, W)
    points : ndarray of float64, shape (T, J, 2)
        True (x, y) of each visible-side joint per frame.
    names : tuple of str
    fps : float
        Nominal frame rate (the paper's high-speed camera: 100).
    config : RunnerConfig

    Examples
    --------
    >>> seq = runner(length=5, seed=1)
    >>> seq.frames.shape, seq.points.shape, seq.names[3], seq.fps
    ((5, 512, 512), (5, 7, 2), 'wrist', 100.0)
    """

    frames: np.ndarray
    points: np.ndarray
    names: tuple
    fps: float
    config: RunnerConfig = field(repr=False)


def runner(**options) -> SyntheticSequence:
    """Generate a whole sequence in memory; keyword options as :class:`RunnerConfig`.

    Examples
    --------
    >>> seq = runner(length=3, seed=4, noise=0.0, clutter=False)
    >>> seq.frames.dtype, seq.points.shape
    (dtype('uint8'), (3, 7, 2))
    """
    cfg = RunnerConfig(**options)
    frames, points = [], []
    for frame, pts in iter_runner(cfg):
        frames.append(frame)
        points.append(pts)
    return SyntheticSequence(np.stack(frames), np.stack(points), JOINTS, FPS, cfg)


def iter_runner(config: RunnerConfig | None = None, **options):
    """Yield ``(frame, points)`` one frame at a time (memory stays flat).

    Parameters
    ----------
    config : RunnerConfig, optional
        Or pass its fields as keyword options.

    Yields
    ------
    frame : ndarray of uint8, shape (H, W)
    points : ndarray of float64, shape (7, 2)
        True (x, y) of the visible-side joints in that frame.

    Examples
    --------
    >>> frame, points = next(iter_runner(length=3, seed=1))
    >>> frame.shape, points.shape
    ((512, 512), (7, 2))
    """
    cfg = config if config is not None else RunnerConfig(**options)
    scene = _Scene(cfg)
    for t in range(cfg.length):
        yield scene.render(t), scene.joints(t)[0]


class _Scene:
    """Background, camera and runner of one configuration."""

    def __init__(self, cfg: RunnerConfig):
        self.cfg = cfg
        rng = np.random.default_rng(cfg.seed)
        self.width, self.height = cfg.size
        margin = 0.5 * cfg.figure_height  # the legs reach about this far from the hip
        room = self.width - 2 * margin
        travel = cfg.speed * max(cfg.length - 1, 1)
        if cfg.pan is None:
            self.pan = 0.0 if travel <= room else 1.0 - room / travel
        else:
            self.pan = float(cfg.pan)
        self.camera_speed = self.pan * cfg.speed
        self.phase0 = rng.uniform(0, 2 * math.pi)
        self.x0 = margin + rng.uniform(0, max(room - travel * (1 - self.pan), 0) * 0.5 + 1e-9)
        self.hip_y = 0.5 * self.height + rng.uniform(-0.05, 0.05) * self.height
        pan_extent = int(math.ceil(self.camera_speed * cfg.length)) + 4
        # A camera panning further than the widest background wraps around it,
        # so a long sequence's memory stays bounded.
        self.background = background(rng, self.height,
                                      min(self.width + pan_extent, MAX_BACKGROUND_WIDTH),
                                      cfg.clutter)
        self.noise_seed = int(rng.integers(0, 2**31))
        # Cloth folds and skin shading: spots fixed in each segment's own frame,
        # so they move and turn with the limb, as texture on a body does.
        self.spots = {name: _spots(rng) for name in _SEGMENTS}

    # Joint angles in radians from the downward vertical, positive towards +x.
    def joints(self, t):
        """(near, far) joint positions (7, 2) each at (possibly fractional) time t."""
        cfg = self.cfg
        h = cfg.figure_height
        phase = self.phase0 + 2 * math.pi * t / cfg.cycle
        x_hip = self.x0 + (cfg.speed - self.camera_speed) * t
        y_hip = self.hip_y + 0.012 * h * math.cos(2 * phase)
        hip = np.array([x_hip, y_hip])
        lean = 0.18
        up = np.array([math.sin(lean), -math.cos(lean)])
        shoulder = hip + _TORSO * h * up
        head = shoulder + _NECK * h * np.array([math.sin(lean + 0.15), -math.cos(lean + 0.15)])
        out = []
        for side_phase in (phase, phase + math.pi):
            thigh = 0.15 + 0.55 * math.sin(side_phase)
            knee_flex = 0.25 + 0.75 * (1 + math.sin(side_phase - 1.1))
            shank = thigh - knee_flex
            upper_arm = -0.65 * math.sin(side_phase)
            forearm = upper_arm + 1.35 + 0.25 * math.sin(side_phase)
            knee = hip + _THIGH * h * _down(thigh)
            ankle = knee + _SHANK * h * _down(shank)
            elbow = shoulder + _UPPER_ARM * h * _down(upper_arm)
            wrist = elbow + _FOREARM * h * _down(forearm)
            toe = ankle + _FOOT * h * _down(shank + 1.45)
            out.append({"head": head, "shoulder": shoulder, "elbow": elbow, "wrist": wrist,
                        "hip": hip, "knee": knee, "ankle": ankle, "toe": toe})
        near = np.array([out[0][n] for n in JOINTS])
        return near, out[1], out[0]

    def render(self, t):
        cfg = self.cfg
        if cfg.blur > 0:
            offsets = np.linspace(-cfg.blur / 2, cfg.blur / 2, 5)
            img = np.mean([self._draw(t + dt) for dt in offsets], axis=0)
        else:
            img = self._draw(float(t))
        img = cv2.GaussianBlur(img, (0, 0), 0.7)  # optics: nothing is perfectly sharp
        if cfg.illumination > 0:
            gain = 1.0 + cfg.illumination * math.sin(2 * math.pi * t / max(cfg.length, 2))
            xs = np.linspace(-1.0, 1.0, self.width)[None, :]
            drift = math.cos(2 * math.pi * t / max(cfg.length, 2) * 0.5)
            img = img * (gain + 0.5 * cfg.illumination * drift * xs)
        if cfg.noise > 0:
            rng = np.random.default_rng([self.noise_seed, t])
            img = img + rng.normal(0.0, cfg.noise, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def _draw(self, t):
        cfg = self.cfg
        shift = self.camera_speed * t
        tile = self.background.shape[1]
        if shift + self.width + 2 <= tile:
            border = cv2.BORDER_REFLECT
        else:                       # past the end of the widest background: around it
            shift, border = shift % tile, cv2.BORDER_WRAP
        m = np.float32([[1, 0, shift], [0, 1, 0]])
        img = cv2.warpAffine(self.background, m, (self.width, self.height),
                             flags=cv2.INTER_LINEAR, borderMode=border)
        near_pts, far, near = self.joints(t)
        h = cfg.figure_height
        shade = lambda g, dim=1.0: float(128.0 + cfg.contrast * (g * dim - 128.0))
        # Far side first (behind the body), dimmer.
        self._limbs(img, far, h, shade, dim=0.75)
        self._part(img, "torso", near["hip"], near["shoulder"], 0.15 * h, _SHIRT, shade)
        self._part(img, "pelvis", near["hip"] - np.array([0.04 * h, 0.0]),
                   near["hip"] + np.array([0.04 * h, 0.0]), 0.13 * h, _SHORTS, shade)
        disc(img, near["head"], 0.065 * h, shade(_SKIN))
        disc(img, near["head"] + np.array([-0.012, -0.03]) * h, 0.05 * h, shade(_HAIR))
        self._limbs(img, near, h, shade, dim=1.0)
        if cfg.markers:
            for p in near_pts:
                disc(img, p, 0.018 * h, shade(250.0))
        return img

    def _limbs(self, img, j, h, shade, dim):
        mid_thigh = 0.5 * (j["hip"] + j["knee"])
        self._part(img, "shank", j["knee"], j["ankle"], 0.065 * h, _SKIN, shade, dim)
        self._part(img, "foot", j["ankle"], j["toe"], 0.05 * h, _SHOE, shade, dim)
        self._part(img, "lower_thigh", mid_thigh, j["knee"], 0.08 * h, _SKIN, shade, dim)
        self._part(img, "upper_thigh", j["hip"], mid_thigh, 0.095 * h, _SHORTS, shade, dim)
        self._part(img, "upper_arm", j["shoulder"], j["elbow"], 0.055 * h, _SHIRT, shade, dim)
        self._part(img, "forearm", j["elbow"], j["wrist"], 0.045 * h, _SKIN, shade, dim)

    def _part(self, img, name, a, b, thickness, grey, shade, dim=1.0):
        """One body segment from a to b, with its spots in the segment's frame."""
        segment(img, a, b, thickness, shade(grey, dim))
        axis = b - a
        length = float(np.hypot(*axis))
        normal = np.array([-axis[1], axis[0]]) / length if length > 1e-9 else np.array([0.0, 1.0])
        for along, across, size, delta in self.spots[name]:
            centre = a + along * axis + across * (thickness - 2 * size * thickness) * normal
            disc(img, centre, max(size * thickness, 0.8), shade(grey + delta, dim))


_SEGMENTS = ("torso", "pelvis", "shank", "foot", "lower_thigh", "upper_thigh", "upper_arm",
             "forearm")


def _spots(rng, count=7):
    """(along, across, size, grey delta) of a segment's spots; size relative to thickness."""
    return [(float(rng.uniform(0, 1)), float(rng.uniform(-0.5, 0.5)),
             float(rng.uniform(0.12, 0.25)), float(rng.choice([-1, 1]) * rng.uniform(25, 60)))
            for _ in range(count)]


def _down(angle):
    return np.array([math.sin(angle), math.cos(angle)])
