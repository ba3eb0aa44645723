# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The checks every entry point of the kernel runs on what it indexes, before
it releases the GIL, each raising ``ValueError`` with what is wrong (private).
Each builds its message only when it fails: they run on every call."""
from libc.float cimport DBL_EPSILON
from libc.math cimport (INFINITY, M_PI, NAN, ceil, cos, exp, fabs, floor, hypot, isfinite,
                        isnan, nearbyint, pow, sqrt)
from libc.stdlib cimport calloc, free, malloc

from fantrack._config cimport MAX_COORDINATE


cdef _check_window_shape(str name, Py_ssize_t rows, Py_ssize_t cols):
    if rows % 2 != 1 or cols % 2 != 1:
        raise ValueError(f"{name} must have odd sides (2v+1, 2u+1), got ({rows}, {cols})")


cdef _check_length(str name, Py_ssize_t got, Py_ssize_t expected):
    if got != expected:
        raise ValueError(f"{name} must have length {expected}, got {got}")


cdef _check_map(Py_ssize_t K, Py_ssize_t wv, Py_ssize_t wu, Py_ssize_t H, Py_ssize_t W,
                Py_ssize_t out_rows, Py_ssize_t out_cols):
    """An NCC map's: K >= 1 references of (wv, wu) >= 1 over an (H, W) box
    that holds one of their windows, into ``out`` of (H - wv + 1, W - wu + 1)."""
    if K < 1 or wv < 1 or wu < 1:
        raise ValueError(f"references must be (K, h, w) with K, h, w >= 1, got "
                         f"({K}, {wv}, {wu})")
    if H < wv or W < wu:
        raise ValueError(f"box ({H}, {W}) is smaller than the references' windows "
                         f"({wv}, {wu})")
    if out_rows != H - wv + 1 or out_cols != W - wu + 1:
        raise ValueError(f"out must have shape ({H - wv + 1}, {W - wu + 1}), got "
                         f"({out_rows}, {out_cols})")


cdef _check_stack(str name, const double[:, :, ::1] arr, Py_ssize_t n, Py_ssize_t wv,
                  Py_ssize_t wu):
    if arr.shape[0] != n or arr.shape[1] != wv or arr.shape[2] != wu:
        raise ValueError(f"{name} must have shape ({n}, {wv}, {wu}), got "
                         f"({arr.shape[0]}, {arr.shape[1]}, {arr.shape[2]})")


cdef _check_references(const double[:, :, :, ::1] bank, Py_ssize_t n, Py_ssize_t wv,
                       Py_ssize_t wu):
    if bank.shape[0] != n or bank.shape[1] < 1 or bank.shape[2] != wv or bank.shape[3] != wu:
        raise ValueError(f"references must have shape ({n}, K >= 1, {wv}, {wu}), got "
                         f"({bank.shape[0]}, {bank.shape[1]}, {bank.shape[2]}, "
                         f"{bank.shape[3]})")


cdef _check_earlier(const double[:, :, :, ::1] anchors, const double[:, :, ::1] offsets,
                    const Py_ssize_t[::1] counts, Py_ssize_t n, Py_ssize_t wv, Py_ssize_t wu):
    cdef Py_ssize_t a, slots = anchors.shape[1]
    if anchors.shape[0] != n or anchors.shape[2] != wv or anchors.shape[3] != wu:
        raise ValueError(f"earlier_anchors must have shape ({n}, E, {wv}, {wu}), got "
                         f"({anchors.shape[0]}, {anchors.shape[1]}, {anchors.shape[2]}, "
                         f"{anchors.shape[3]})")
    if offsets.shape[0] != n or offsets.shape[1] != slots or offsets.shape[2] != 2:
        raise ValueError(f"earlier_offsets must have shape ({n}, {slots}, 2), got "
                         f"({offsets.shape[0]}, {offsets.shape[1]}, {offsets.shape[2]})")
    _check_length("earlier_counts", counts.shape[0], n)
    for a in range(n):
        if not 0 <= counts[a] <= slots:
            raise ValueError(f"earlier_counts[{a}] = {counts[a]} must be within 0..{slots}, "
                             f"the slots earlier_anchors has")


cdef Py_ssize_t _unfit_history(const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                               const unsigned char[::1] searched, Py_ssize_t* row) noexcept nogil:
    """The first searched point whose depth is not 1..m (``row`` set to -1)
    or one of whose last ``depth`` positions is not finite, within
    MAX_COORDINATE (``row`` set to its row of ``history``); -1 when every
    searched point's history fits (the fans are laid out from it)."""
    cdef Py_ssize_t a, k, c, m = history.shape[1]
    for a in range(history.shape[0]):
        if not searched[a]:
            continue
        if not 1 <= depth[a] <= m:
            row[0] = -1
            return a
        for k in range(m - depth[a], m):
            for c in range(2):
                if not (isfinite(history[a, k, c]) and fabs(history[a, k, c]) <= MAX_COORDINATE):
                    row[0] = k
                    return a
    return -1


cdef _check_history(const double[:, :, ::1] history, const Py_ssize_t[::1] depth,
                    const unsigned char[::1] searched):
    """Raise ``ValueError`` for the first searched point whose history does
    not fit (:func:`_unfit_history`)."""
    cdef Py_ssize_t k, m = history.shape[1]
    cdef Py_ssize_t a = _unfit_history(history, depth, searched, &k)
    if a < 0:
        return
    if k < 0:
        raise ValueError(f"depth[{a}] = {depth[a]} must be within 1..{m}, the history held")
    raise ValueError(f"history[{a}, {k}] = ({history[a, k, 0]!r}, {history[a, k, 1]!r}) "
                     f"must be finite, within {MAX_COORDINATE:g} px")
