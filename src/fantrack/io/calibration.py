"""A frame of reference on the image: a scale from a bar of known length, an
origin and an x axis, so that kinematics come in millimetres, seconds and
degrees in the lab's own axes.

The lab frame is right-handed as seen on the screen: x along the chosen axis,
y a quarter turn anticlockwise from it (up the image when the axis points
right), lengths in mm where a scale is given, else in pixels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Calibration", "parse_numbers"]


@dataclass(frozen=True)
class Calibration:
    """A scale, an origin and an x axis on the image.

    Parameters
    ----------
    mm_per_px : float, optional
        Millimetres per pixel; None keeps lengths in pixels.
    origin : tuple of float
        (x, y) pixel position of the lab frame's origin.
    x_axis : float
        Direction of the lab's x axis in the image, radians from the image's
        x axis towards its y axis (down): 0 is the image's own x.

    Examples
    --------
    >>> cal = Calibration.of(scale_bar=((10, 10), (110, 10), 50.0), origin=(10, 100))
    >>> cal.mm_per_px
    0.5
    >>> cal.to_lab(np.array([[60.0, 80.0]])).tolist()    # 50 px right, 20 px up
    [[25.0, 10.0]]
    """

    mm_per_px: float | None = None
    origin: tuple = (0.0, 0.0)
    x_axis: float = 0.0

    @classmethod
    def of(cls, scale_bar=None, origin=None, x_axis=None):
        """A calibration from what a person marks on the image.

        Parameters
        ----------
        scale_bar : ((x1, y1), (x2, y2), length_mm), optional
            Two pixel positions a known length apart.
        origin : (x, y), optional
            The origin's pixel position (default (0, 0)).
        x_axis : ((x1, y1), (x2, y2)), optional
            Two pixel positions along the lab's x axis, the second further
            along (default: the image's x axis).

        Raises
        ------
        ValueError
            Naming the part that cannot be used: non-finite numbers, a bar or
            axis of two equal points, a length that is not positive.
        """
        mm = None
        if scale_bar is not None:
            (a, b, length) = scale_bar
            a, b = _point(a, "scale_bar"), _point(b, "scale_bar")
            if not (isinstance(length, (int, float)) and math.isfinite(length) and length > 0):
                raise ValueError(f"scale_bar length {length!r} must be a positive number of mm")
            px = math.dist(a, b)
            if px < 1.0:
                raise ValueError(f"scale_bar {a}-{b}: its ends must be at least 1 px apart")
            mm = float(length) / px
        angle = 0.0
        if x_axis is not None:
            a, b = _point(x_axis[0], "x_axis"), _point(x_axis[1], "x_axis")
            if math.dist(a, b) < 1.0:
                raise ValueError(f"x_axis {a}-{b}: its ends must be at least 1 px apart")
            angle = math.atan2(b[1] - a[1], b[0] - a[0])
        return cls(mm, _point(origin, "origin") if origin is not None else (0.0, 0.0), angle)

    @property
    def unit(self):
        """'mm', or 'px' without a scale."""
        return "px" if self.mm_per_px is None else "mm"

    def to_lab(self, points):
        """Pixel positions (..., 2) (x, y) in the lab frame (``unit``); NaN stays NaN."""
        p = np.asarray(points, dtype=np.float64) - np.asarray(self.origin, dtype=np.float64)
        c, s = math.cos(self.x_axis), math.sin(self.x_axis)
        along = p[..., 0] * c + p[..., 1] * s
        # a quarter turn anticlockwise on the screen, whose y points down
        across = p[..., 0] * s - p[..., 1] * c
        out = np.stack([along, across], axis=-1)
        return out * self.mm_per_px if self.mm_per_px is not None else out

    def as_dict(self):
        """For result.json: the scale, the origin and the x axis in degrees.

        Examples
        --------
        >>> Calibration(0.25, (3.0, 4.0), math.pi / 2).as_dict()
        {'mm_per_px': 0.25, 'origin_px': [3.0, 4.0], 'x_axis_deg': 90.0}
        """
        return {"mm_per_px": self.mm_per_px, "origin_px": [float(v) for v in self.origin],
                "x_axis_deg": round(math.degrees(self.x_axis), 9)}

    @classmethod
    def from_dict(cls, data):
        """The inverse of :meth:`as_dict`; None for None.

        Examples
        --------
        >>> Calibration.from_dict({"mm_per_px": 0.5, "origin_px": [1, 2], "x_axis_deg": 0})
        Calibration(mm_per_px=0.5, origin=(1.0, 2.0), x_axis=0.0)
        """
        if data is None:
            return None
        return cls(data.get("mm_per_px"), tuple(float(v) for v in data.get("origin_px", (0, 0))),
                   math.radians(float(data.get("x_axis_deg", 0.0))))


    @classmethod
    def checked(cls, data):
        """``data`` (a dict as :meth:`as_dict` makes, from outside: the review
        page) checked and in :meth:`as_dict`'s form; None for None.

        Raises
        ------
        InputError
            Naming the field that cannot be used.

        Examples
        --------
        >>> Calibration.checked({"mm_per_px": 0.5, "origin_px": [1, 2], "x_axis_deg": 90})
        {'mm_per_px': 0.5, 'origin_px': [1.0, 2.0], 'x_axis_deg': 90.0}
        >>> Calibration.checked({"mm_per_px": -1})
        Traceback (most recent call last):
        ...
        fantrack.InputError: calibration mm_per_px -1: a positive number, or null
        """
        from fantrack._validation import InputError
        if data is None:
            return None
        if not isinstance(data, dict):
            raise InputError(f"calibration must be an object, got {type(data).__name__}")
        unknown = sorted(set(data) - {"mm_per_px", "origin_px", "x_axis_deg"})
        if unknown:
            raise InputError(f"calibration: unknown field(s) {', '.join(unknown)}")
        mm, origin = data.get("mm_per_px"), data.get("origin_px", [0.0, 0.0])
        angle = data.get("x_axis_deg", 0.0)
        if mm is not None and not (_number(mm) and mm > 0):
            raise InputError(f"calibration mm_per_px {mm!r}: a positive number, or null")
        if not (isinstance(origin, list) and len(origin) == 2 and all(map(_number, origin))):
            raise InputError(f"calibration origin_px {origin!r}: [x, y] in pixels")
        if not _number(angle):
            raise InputError(f"calibration x_axis_deg {angle!r}: a number of degrees")
        return cls(None if mm is None else float(mm), tuple(map(float, origin)),
                   math.radians(float(angle))).as_dict()


def _number(value):
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def _point(value, name):
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r} is not an (x, y) pixel position") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name}: {value!r} is not finite")
    return (x, y)


def parse_numbers(text, count, name):
    """``count`` comma-separated numbers of a command-line option, as floats.

    Examples
    --------
    >>> parse_numbers("10,20.5", 2, "--origin")
    [10.0, 20.5]
    """
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} {text!r}: give {count} numbers separated by commas")
    return values
