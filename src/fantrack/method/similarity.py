"""Grey-level similarity: zero-mean NCC, public wrapper.

The heavy lifting is done by the compiled kernel ``fantrack._ncc``; this
module checks arguments once and hands the kernel only inputs it can trust.
"""
from __future__ import annotations

import numpy as np

from fantrack import _ncc
from fantrack._validation import as_gray_frame, check_window

__all__ = ["ncc", "window_inside", "cut_template", "phi_patch", "ncc_map", "kernel_frame"]

_KERNEL_DTYPES = (np.uint8, np.uint16, np.float32, np.float64)


def window_inside(points, shape, u, v):
    """Boolean mask: whose (2u+1) x (2v+1) window lies wholly inside the frame.

    Parameters
    ----------
    points : ndarray, shape (K, 2)
        (x, y) window centres, whole pixels or not.
    shape : tuple of int
        (H, W) of the frame.

    Examples
    --------
    >>> window_inside(np.array([(2, 2), (1, 5), (7, 7)]), (10, 10), 2, 2).tolist()
    [True, False, True]
    """
    height, width = shape
    pts = np.asarray(points)
    return ((pts[:, 0] >= u) & (pts[:, 0] <= width - 1 - u)
            & (pts[:, 1] >= v) & (pts[:, 1] <= height - 1 - v))


def kernel_frame(frame):
    """The frame as a C-contiguous array of a dtype the kernel is compiled for.

    Examples
    --------
    >>> kernel_frame(np.zeros((3, 3), np.int32)).dtype, kernel_frame(np.zeros((3, 3), np.uint8)).dtype
    (dtype('float64'), dtype('uint8'))
    """
    if frame.dtype not in _KERNEL_DTYPES:
        frame = frame.astype(np.float64)
    return np.ascontiguousarray(frame)


def phi_patch(template, frame, candidates):
    """NCC of a template patch at candidates whose windows fit (compiled).

    ``template`` a C-contiguous float64 (2v+1, 2u+1) array, ``frame`` a kernel
    frame, ``candidates`` an intp (K, 2) array; the kernel checks each.

    Examples
    --------
    >>> f = np.arange(49.0).reshape(7, 7) ** 2
    >>> phi_patch(cut_template(f, (3, 3), 1, 1), f, np.array([(3, 3)])).round(6).tolist()
    [1.0]
    """
    out = np.empty(len(candidates), dtype=np.float64)
    _ncc.ncc_patch(template, frame, np.ascontiguousarray(candidates, dtype=np.intp), out)
    return out


def ncc_map(references, box):
    """The best zero-mean NCC of any of ``references`` at every window of
    ``box`` (compiled): what a wide search scores.

    Parameters
    ----------
    references : array_like, shape (K, h, w)
        Windows of any size, K >= 1.
    box : ndarray, shape (H, W)
        H >= h, W >= w.

    Returns
    -------
    ndarray of float64, shape (H - h + 1, W - w + 1)
        Entry (row, col) for the window whose top-left pixel is
        ``box[row, col]``; 0 where the window or a reference is flat.

    Examples
    --------
    >>> box = np.zeros((5, 5)); box[2, 2] = 1.0
    >>> s = ncc_map(box[None, 1:4, 1:4], box)
    >>> s.shape, float(s[1, 1]), float(s[0, 0]) < 0.0
    ((3, 3), 1.0, True)
    """
    refs = np.ascontiguousarray(references, dtype=np.float64)
    if refs.ndim != 3:
        raise ValueError(f"references must have shape (K, h, w), got {refs.shape}")
    b = np.asarray(box)
    if b.ndim != 2:
        raise ValueError(f"box must have shape (H, W), got {b.shape}")
    b = kernel_frame(b)
    out = np.empty((max(b.shape[0] - refs.shape[1] + 1, 0), max(b.shape[1] - refs.shape[2] + 1, 0)))
    _ncc.ncc_map(refs, b, out)
    return out


def cut_template(frame, point, u, v):
    """The (2v+1, 2u+1) float64 window centred at the (x, y) ``point``, bilinearly
    sampled (compiled); the window must lie inside the frame.

    Examples
    --------
    >>> f = np.arange(16.0).reshape(4, 4)
    >>> cut_template(f, (1.5, 1.0), 1, 1).tolist()
    [[0.5, 1.5, 2.5], [4.5, 5.5, 6.5], [8.5, 9.5, 10.5]]
    """
    out = np.empty((2 * v + 1, 2 * u + 1), dtype=np.float64)
    _ncc.cut_patch(frame, float(point[0]), float(point[1]), out)
    return out


def ncc(frame_a, frame_b, p, candidates, u=7, v=7):
    """Zero-mean normalised cross-correlation of one window against many.

    Phi(q) = (sum(a*b) - n*mu_a*mu_b) / (n*sigma_a*sigma_b) between the
    (2u+1) x (2v+1) window of ``frame_a`` centred on ``p`` and the window of
    ``frame_b`` centred on each candidate q; computed by the compiled kernel.

    Parameters
    ----------
    frame_a, frame_b : ndarray, shape (H, W)
        Greyscale frames of one size: uint8, uint16 or float (other integer
        types are accepted and converted to float64).
    p : array_like of int, shape (2,)
        (x, y) of the template window's centre in ``frame_a``.
    candidates : array_like of int, shape (K, 2)
        (x, y) of each window centre in ``frame_b``.
    u, v : int
        Half-width in x and half-height in y of the window.

    Returns
    -------
    ndarray of float64, shape (K,)
        Phi in [-1, 1] per candidate; 0 where either window is flat; NaN
        where the candidate's window leaves ``frame_b``.

    Raises
    ------
    ValueError
        When p's window leaves ``frame_a``, the frames differ in size,
        contain non-finite values, or an argument has the wrong shape.
    TypeError
        When a frame or coordinate has a non-numeric dtype.

    Examples
    --------
    >>> a = np.arange(100.0).reshape(10, 10) ** 1.5
    >>> ncc(a, a, (5, 5), [(5, 5), (0, 0)], u=2, v=2).round(6).tolist()
    [1.0, nan]
    """
    u, v = check_window(u, v)
    a = as_gray_frame(frame_a, "frame_a", allow_colour=False)
    b = as_gray_frame(frame_b, "frame_b", allow_colour=False)
    if a.shape != b.shape:
        raise ValueError(f"frame_a has shape {a.shape} but frame_b has {b.shape}; they must match")
    p_arr = _integer_points(p, "p", single=True)
    cands = _integer_points(candidates, "candidates", single=False)
    if not window_inside(p_arr[None, :], a.shape, u, v)[0]:
        raise ValueError(
            f"p={tuple(int(c) for c in p_arr)}: its {2 * u + 1}x{2 * v + 1} window leaves "
            f"frame_a of shape {a.shape}; x must be in [{u}, {a.shape[1] - 1 - u}] and "
            f"y in [{v}, {a.shape[0] - 1 - v}]")
    x, y = int(p_arr[0]), int(p_arr[1])
    template = np.ascontiguousarray(a[y - v:y + v + 1, x - u:x + u + 1], dtype=np.float64)
    b = kernel_frame(b)
    out = np.full(len(cands), np.nan)
    ok = window_inside(cands, b.shape, u, v)
    if np.any(ok):
        out[ok] = phi_patch(template, b, np.ascontiguousarray(cands[ok]))
    return out


def _integer_points(value, name, single):
    arr = np.asarray(value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise TypeError(f"{name} must hold integer (x, y) coordinates, got dtype {arr.dtype}")
    if single:
        if arr.shape != (2,):
            raise ValueError(f"{name} must be one (x, y) pair of shape (2,), got shape {arr.shape}")
    elif arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (K, 2) of (x, y) pairs, got shape {arr.shape}")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {arr!r}")
        if np.any(arr != np.round(arr)):
            raise ValueError(f"{name} must be integer pixel coordinates, got {arr!r}")
    # Far-off coordinates only need to stay far off: clip before the cast so
    # that no value overflows intp.
    return np.clip(arr, -2**40, 2**40).astype(np.intp).reshape(arr.shape)
