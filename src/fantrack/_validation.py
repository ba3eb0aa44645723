"""Checks at the public boundary; the core below trusts what passes them."""
from __future__ import annotations

import numbers
import warnings

import cv2
import numpy as np

__all__ = ["InputError", "InputTypeError", "as_gray_frame", "check_window", "as_points", "start_frames", "check_names",
           "check_window_fits", "check_start_points"]


class InputError(ValueError):
    """A ValueError about what the caller gave (a frame, a point, a file, an
    answer of ``on_lost``), as opposed to one from inside the library: the
    command line reports these in one line and anything else as an internal
    error.

    Examples
    --------
    >>> issubclass(InputError, ValueError)
    True
    """

    __module__ = "fantrack"      # raised to users as fantrack.InputError


class InputTypeError(TypeError):
    """A TypeError about what the caller gave (see :class:`InputError`).

    Examples
    --------
    >>> issubclass(InputTypeError, TypeError)
    True
    """

    __module__ = "fantrack"


def check_window(u, v):
    """Validate window half-sizes; returns them as ints."""
    out = []
    for name, value in (("u", u), ("v", v)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise InputTypeError(f"{name}={value!r} must be an integer window half-size >= 1")
        if value < 1:
            raise InputError(f"{name}={value!r} must be an integer window half-size >= 1")
        out.append(int(value))
    return tuple(out)


#: Pixel types frames keep as they are.
_KEPT = (np.dtype(np.uint8), np.dtype(np.uint16))


def as_gray_frame(frame, name="frame", allow_colour=True):
    """A greyscale 2-D view of ``frame``, validated.

    Parameters
    ----------
    frame : array_like, shape (H, W) or (H, W, 3) or (H, W, 4)
        Grey or colour (BGR/BGRA, as OpenCV reads it) image.
    name : str
        Used in error messages.
    allow_colour : bool
        Accept and convert colour frames.

    Returns
    -------
    ndarray, shape (H, W)
        uint8 and uint16 frames keep their dtype; other real dtypes are
        returned as they are (float) or converted to float64 (other ints).
    """
    arr = np.asarray(frame)
    if arr.ndim == 2 and arr.dtype in _KEPT and arr.shape[0] >= 3 and arr.shape[1] >= 3:
        return arr          # the common case, a grey 8- or 16-bit frame: nothing to do
    if arr.dtype == bool or arr.dtype == object or not np.issubdtype(arr.dtype, np.number) \
            or np.issubdtype(arr.dtype, np.complexfloating):
        raise InputTypeError(f"{name} must be a real-valued image, got dtype {arr.dtype}")
    if arr.ndim == 3 and allow_colour and arr.shape[2] in (3, 4):
        arr = _to_gray(arr)
    elif arr.ndim == 3 and allow_colour and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        allowed = "(H, W) or (H, W, 3)" if allow_colour else "(H, W)"
        raise InputError(f"{name} must have shape {allowed}, got shape {arr.shape}")
    if arr.shape[0] < 3 or arr.shape[1] < 3:
        raise InputError(f"{name} is too small: shape {arr.shape}, need at least 3x3 pixels")
    if np.issubdtype(arr.dtype, np.floating):
        if arr.dtype not in (np.float32, np.float64):
            arr = arr.astype(np.float64)
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{name} contains NaN or infinite values")
    elif arr.dtype not in (np.uint8, np.uint16):
        arr = arr.astype(np.float64)
    return arr


def _to_gray(arr):
    if arr.shape[2] == 4:
        arr = arr[:, :, :3]
    if arr.dtype in (np.uint8, np.uint16, np.float32):
        return cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_BGR2GRAY)
    # ITU-R BT.601 luma, the weights OpenCV uses, for dtypes cvtColor refuses.
    a = arr.astype(np.float64)
    return 0.114 * a[:, :, 0] + 0.587 * a[:, :, 1] + 0.299 * a[:, :, 2]


def as_points(value, name, shape=None):
    """Validate an array of (x, y) points: real, finite, last axis 2."""
    raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if raw.dtype == bool or np.issubdtype(raw.dtype, np.complexfloating):
        raise InputTypeError(f"{name} must hold real (x, y) coordinates, got dtype {raw.dtype}")
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputTypeError(f"{name} must be an array of numeric (x, y) pairs") from None
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise InputError(f"{name} must have (x, y) pairs along its last axis, got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr).all(axis=-1))
        raise InputError(f"{name} contains NaN or infinite coordinates at index {tuple(bad[0])}")
    return arr


def start_frames(frames, init):
    """The placed points as (S, J, 2) and the S start frames as a list (S = 1 or 3).

    ``init`` of shape (J, 2) goes with one frame, (3, J, 2) with three;
    ``frames`` is that frame, or a list or array of them.
    """
    placed = as_points(init, "init")
    if placed.ndim == 2:
        placed = placed[None]
    elif not (placed.ndim == 3 and placed.shape[0] == 3):
        raise InputError(f"init must have shape (J, 2) or (3, J, 2), got {placed.shape}")
    if placed.shape[1] == 0:
        raise InputError("init holds no points; give at least one (x, y)")
    count = len(placed)
    if isinstance(frames, np.ndarray):
        if count == 1 and (frames.ndim == 2 or (frames.ndim == 3 and frames.shape[-1] in (3, 4)
                                                  and frames.shape[0] != 1)):
            return placed, [frames]
        out = list(frames)
    elif isinstance(frames, (list, tuple)):
        out = list(frames)
    else:
        raise InputTypeError(f"frames must be an array or a list of frames, got {type(frames).__name__}")
    if len(out) != count:
        raise InputError(f"init asks for {count} start frame(s) but {len(out)} were given")
    for k, frame in enumerate(out):
        if frame is None:
            raise InputError(f"start frame {k} is missing (it could not be decoded); the "
                             f"points are placed in it, so tracking cannot start")
    return placed, out


def check_names(names, n_points, default_seven):
    """Point names as a tuple: ``names`` checked, or ``default_seven`` for seven
    points and ``p0, p1, ...`` otherwise when it is None."""
    if names is None:
        return default_seven if n_points == len(default_seven) else tuple(
            f"p{j}" for j in range(n_points))
    if isinstance(names, str):
        raise InputTypeError("names must be a sequence of strings, not one string")
    names = tuple(names)
    if len(names) != n_points:
        raise InputError(f"names has {len(names)} entries but init has {n_points} points")
    for n in names:
        if not isinstance(n, str) or not n.strip():
            raise InputTypeError(f"every name must be a non-empty string, got {n!r}")
    if len(set(names)) != len(names):
        raise InputError(f"names must be unique, got {names!r}")
    return names


def check_window_fits(shape, u, v):
    """Raise ValueError when the (2u+1) x (2v+1) window is larger than (H, W) frames."""
    if 2 * u + 1 > shape[1] or 2 * v + 1 > shape[0]:
        raise InputError(
            f"the {2 * u + 1}x{2 * v + 1} window (u={u}, v={v}) is larger than "
            f"the {shape[1]}x{shape[0]} frames")


def check_placements(placed, n_points, shape, u, v, names, frame_index):
    """Validate points a person placed in one frame while tracking: a (J, 2)
    array of (x, y), NaN rows for the points not placed there. Returns it as
    float64; raises when its shape is wrong, a row is half NaN or a placed
    point's (2u+1) x (2v+1) window leaves the (H, W) frame."""
    try:
        arr = np.asarray(placed, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputTypeError(f"placed in frame {frame_index} must be numeric (x, y) pairs, got "
                             f"{type(placed).__name__}") from None
    if arr.shape != (n_points, 2):
        raise InputError(f"placed in frame {frame_index} must have shape ({n_points}, 2), one "
                         f"(x, y) per point (NaN for those not placed), got {arr.shape}")
    given = np.isfinite(arr)
    half = given.any(axis=1) & ~given.all(axis=1)
    if half.any():
        j = int(np.flatnonzero(half)[0])
        raise InputError(f"placed point {names[j]!r} in frame {frame_index} has one coordinate "
                         f"only: give (x, y), or NaN for both")
    height, width = shape
    x, y = arr[:, 0], arr[:, 1]
    with np.errstate(invalid="ignore"):
        off = given.all(axis=1) & ~((u <= x) & (x <= width - 1 - u) & (v <= y) & (y <= height - 1 - v))
    if off.any():
        j = int(np.flatnonzero(off)[0])
        raise InputError(f"placed point {names[j]!r} in frame {frame_index} at ({x[j]:g}, {y[j]:g}): "
                         f"its {2 * u + 1}x{2 * v + 1} window leaves the {width}x{height} frame; x "
                         f"must be in [{u}, {width - 1 - u}] and y in [{v}, {height - 1 - v}]")
    return arr


def check_start_points(placed, shape, u, v, names):
    """Which placed points (S, J, 2) can be tracked in the (H, W) frames.

    A point outside the image is a mistake: ValueError. A point inside whose
    (2u+1) x (2v+1) window does not fit (too close to the border) in some
    start frame starts out of frame, with a warning naming it; when that is
    every point, ValueError.

    Returns
    -------
    ndarray of bool, shape (J,)
        Points whose window fits in every start frame.
    """
    height, width = shape
    x, y = placed[..., 0], placed[..., 1]
    inside = (-0.5 <= x) & (x <= width - 0.5) & (-0.5 <= y) & (y <= height - 0.5)
    if not inside.all():
        t, j = np.argwhere(~inside)[0]          # the first, frame by frame
        px, py = placed[t, j]
        raise InputError(f"init point {names[j]!r} in frame {t} at ({px:g}, {py:g}) is "
                         f"outside the {width}x{height} frame")
    fits = ((u <= x) & (x <= width - 1 - u) & (v <= y) & (y <= height - 1 - v)).all(axis=0)
    need = (f"its {2 * u + 1}x{2 * v + 1} window needs x in [{u}, {width - 1 - u}] and y in "
            f"[{v}, {height - 1 - v}]")
    if not fits.any():
        raise InputError(f"no init point can be tracked: every one is too close to the border "
                         f"of the {width}x{height} frame ({need})")
    if not fits.all():
        late = ", ".join(repr(names[j]) for j in np.flatnonzero(~fits))
        warnings.warn(f"init point(s) {late} too close to the border to be tracked ({need}): "
                      f"they start out of frame; the others are tracked", stacklevel=3)
    return fits
