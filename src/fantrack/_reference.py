"""Plain NumPy NCC, the reference the compiled kernel is tested against.

Same definition as ``fantrack._ncc.ncc_at``, written for clarity, not speed:
each window is cut out and correlated directly, without integral images.
"""
from __future__ import annotations

import numpy as np

# Same flatness rule as the kernel: a window whose variance is below this
# fraction of its sum of squares (values shifted by the template's mean) is flat.
FLAT_RELATIVE = 1e-10

__all__ = ["ncc_reference", "ncc_patch_reference", "cut_patch_reference"]


def ncc_reference(frame_a, frame_b, p, candidates, u, v):
    """NCC of frame_a's window at integer p against frame_b's at each candidate.

    Parameters
    ----------
    frame_a, frame_b : ndarray, shape (H, W)
    p : (int, int)
        (x, y) of the template's centre; its window must lie inside frame_a.
    candidates : ndarray of int, shape (K, 2)
        (x, y) of window centres in frame_b, each window inside frame_b.
    u, v : int
        Window half-width in x and half-height in y.

    Returns
    -------
    ndarray of float64, shape (K,)
    """
    x, y = int(p[0]), int(p[1])
    tmpl = np.asarray(frame_a, dtype=np.float64)[y - v:y + v + 1, x - u:x + u + 1]
    return ncc_patch_reference(tmpl, frame_b, candidates)


def ncc_patch_reference(template, frame, candidates):
    """NCC of a (2v+1, 2u+1) template against frame's window at each candidate."""
    tmpl = np.asarray(template, dtype=np.float64)
    b = np.asarray(frame, dtype=np.float64)
    v, u = tmpl.shape[0] // 2, tmpl.shape[1] // 2
    mean_a = tmpl.mean()
    t0 = tmpl - mean_a
    ssq_a = float(np.sum(t0 * t0))
    n = tmpl.size
    out = np.zeros(len(candidates), dtype=np.float64)
    if ssq_a <= FLAT_RELATIVE * n * (mean_a * mean_a + 1e-300):
        return out
    for k, (cx, cy) in enumerate(np.asarray(candidates)):
        win = b[cy - v:cy + v + 1, cx - u:cx + u + 1] - mean_a
        w0 = win - win.mean()
        var_b = float(np.sum(w0 * w0))
        if var_b <= FLAT_RELATIVE * float(np.sum(win * win)) or var_b <= 0.0:
            continue
        out[k] = np.clip(np.sum(t0 * w0) / np.sqrt(ssq_a * var_b), -1.0, 1.0)
    return out


def cut_patch_reference(frame, x, y, u, v):
    """Bilinear sample of the (2v+1, 2u+1) window centred at (x, y)."""
    f = np.asarray(frame, dtype=np.float64)
    ix, iy = int(np.floor(x)), int(np.floor(y))
    fx, fy = x - ix, y - iy
    pad = np.pad(f, ((0, 1), (0, 1)), mode="edge")   # zero-weight neighbours only
    win = lambda dy, dx: pad[iy - v + dy:iy + v + 1 + dy, ix - u + dx:ix + u + 1 + dx]
    return ((1 - fx) * (1 - fy) * win(0, 0) + fx * (1 - fy) * win(0, 1)
            + (1 - fx) * fy * win(1, 0) + fx * fy * win(1, 1))
