# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The wide search's coarse-to-fine refinement in one call (private): the
coarse map of the halved box, its separate peaks, each refined at full
resolution with every reference, and the best and second separate peak of
them, as ``fantrack.tracking.reacquire.refine_coarse_peaks`` does it in
Python, to the same bits: the same maps, tile by tile, and the same peaks.
The coarse map's rows of tiles, and then the guesses, are shared among
OpenMP threads, each with scratch space of its own; each writes only its own
part, so the result is that of one thread."""
from cython.parallel cimport prange, threadid
from libc.stdlib cimport free, malloc

import numpy as np

from fantrack._checks cimport _check_map
from fantrack._ncc cimport MAP_TILE_COLS, MAP_TILE_ROWS, Template, _live_references, _map_tiles
from fantrack._peaks cimport _separate_maxima


cdef class _Space:
    """Scratch space of ``threads`` maps at once: per thread a tile's integral
    images, values and where they change ((rows, cols) each), its normalising
    rows (3, cols) and a row of cross sums (cols)."""
    cdef double[:, :, ::1] isum, isq, vals, ih, iv, norm, exact
    cdef double[:, ::1] scores

    def __cinit__(self, Py_ssize_t threads, Py_ssize_t rows, Py_ssize_t cols):
        self.isum = np.empty((threads, rows, cols))
        self.isq = np.empty((threads, rows, cols))
        self.vals = np.empty((threads, rows, cols))
        self.ih = np.empty((threads, rows, cols))
        self.iv = np.empty((threads, rows, cols))
        self.norm = np.empty((threads, 3, cols))
        self.exact = np.empty((threads, 3, cols))
        self.scores = np.empty((threads, cols))


cdef inline void _band(const float[:, ::1] box, Py_ssize_t bx, Py_ssize_t by, Py_ssize_t rows,
                       Py_ssize_t cols, const double[:, :, ::1] zeroed, const Template* live,
                       const Py_ssize_t* which, Py_ssize_t n_live, double* out,
                       Py_ssize_t stride, _Space space, int t) noexcept nogil:
    """_map_tiles of the (h, w) windows ``zeroed`` over rows x cols windows of
    ``box`` from (bx, by), with thread t's scratch."""
    _map_tiles(box, bx, by, rows, cols, zeroed.shape[1], zeroed.shape[2], zeroed, live, which,
               n_live, zeroed.shape[0], out, stride, space.isum[t], space.isq[t],
               space.vals[t], space.ih[t], space.iv[t], space.norm[t], space.exact[t],
               space.scores[t])


def refine_coarse_peaks(const double[:, :, ::1] references, const float[:, ::1] box,
                        const double[:, :, ::1] coarse_references, const float[:, ::1] coarse,
                        Py_ssize_t x0, Py_ssize_t x1, Py_ssize_t y0, Py_ssize_t y1,
                        Py_ssize_t guesses, Py_ssize_t guess_apart, Py_ssize_t reach,
                        Py_ssize_t same_peak, int threads=1):
    """Refine the ``guesses`` best separate peaks (each ``guess_apart`` cells
    from the ones before) of the ``coarse_references``' map over ``coarse``,
    in up to ``threads`` threads.

    ``box`` holds the frame around every (h, w) window of ``references``
    (K, h, w) centred on (x, y) in [x0, x1] x [y0, y1] (its pixel (0, 0) is
    the frame's (x0 - w // 2, y0 - h // 2)); a coarse window at column ix and
    row iy puts the point at (x0 + 2 ix, y0 + 2 iy). Each guess is scored by
    the references over the windows within ``reach`` px of it (a square, in
    the range) and its map's two best peaks ``same_peak`` apart kept.

    Returns
    -------
    (best, x, y, second) or None
        The highest score kept (ties to the larger x, then y), where, and the
        highest kept at least ``same_peak`` px (a square) from it (-1 when
        none); None when no guess kept any.
    """
    cdef Py_ssize_t K = references.shape[0], wv = references.shape[1], wu = references.shape[2]
    cdef Py_ssize_t Kc = coarse_references.shape[0], rv = coarse_references.shape[1]
    cdef Py_ssize_t ru = coarse_references.shape[2]
    if K < 1 or wv < 1 or wu < 1 or Kc < 1 or rv < 1 or ru < 1:
        raise ValueError("references and coarse_references must be (K, h, w) with K, h, w >= 1")
    if x1 < x0 or y1 < y0 or box.shape[0] != y1 - y0 + wv or box.shape[1] != x1 - x0 + wu:
        raise ValueError(f"box ({box.shape[0]}, {box.shape[1]}) does not hold the windows of "
                         f"[{x0}, {x1}] x [{y0}, {y1}]")
    if coarse.shape[0] < rv or coarse.shape[1] < ru:
        raise ValueError(f"coarse ({coarse.shape[0]}, {coarse.shape[1]}) is smaller than the "
                         f"coarse references' windows ({rv}, {ru})")
    if guesses < 0 or guess_apart < 1 or reach < 0 or same_peak < 1 or threads < 1:
        raise ValueError("guesses and reach must be 0 or more, guess_apart, same_peak and "
                         "threads 1 or more")
    cdef Py_ssize_t rows = coarse.shape[0] - rv + 1, cols = coarse.shape[1] - ru + 1
    cdef Py_ssize_t side = 2 * reach + 1, cells = side * side, g, b, i, n_guess = 0, n_kept = 0
    cdef Py_ssize_t n_coarse, n_fine, n_bands = (rows + MAP_TILE_ROWS - 1) // MAP_TILE_ROWS
    guesses = min(guesses, rows * cols)
    cdef int band_threads = <int>min(<Py_ssize_t>threads, n_bands)
    cdef int guess_threads = <int>max(1, min(<Py_ssize_t>threads, guesses))
    cdef int n_space = max(band_threads, guess_threads)
    cdef double[:, ::1] coarse_map = np.empty((rows, cols))
    cdef double[:, :, ::1] coarse_zeroed = np.empty((Kc, rv, ru))
    cdef double[:, :, ::1] zeroed = np.empty((K, wv, wu))
    # Per guess: its map, a copy the peaks set cells aside in, its kept peaks
    # (score, x, y; two at most) and how many.
    cdef double[:, ::1] fine = np.empty((max(guesses, 1), cells))
    cdef double[:, ::1] left = np.empty((max(guesses, 1), cells))
    cdef double[:, ::1] kept = np.empty((max(guesses, 1), 6))
    cdef Py_ssize_t[::1] n_found = np.zeros(max(guesses, 1), dtype=np.intp)
    tr, tc = min(max(rows, side), MAP_TILE_ROWS), min(max(cols, side), MAP_TILE_COLS)
    cdef _Space space = _Space(n_space, tr + max(rv, wv), tc + max(ru, wu))
    cdef Py_ssize_t height = max(rows, side)
    cdef Template* live = <Template*>malloc((K + Kc) * sizeof(Template))
    cdef Py_ssize_t* which = <Py_ssize_t*>malloc((K + Kc) * sizeof(Py_ssize_t))
    # Peaks' scratch per guess (the coarse map's peaks use the first):
    # positions (2 per peak) and each row's maximum, where, and whether NaN.
    cdef Py_ssize_t* at = <Py_ssize_t*>malloc(2 * (guesses + 2) * max(guesses, 1)
                                               * sizeof(Py_ssize_t))
    cdef double* row_best = <double*>malloc(height * max(guesses, 1) * sizeof(double))
    cdef Py_ssize_t* row_at = <Py_ssize_t*>malloc(height * max(guesses, 1) * sizeof(Py_ssize_t))
    cdef bint* row_nan = <bint*>malloc(height * max(guesses, 1) * sizeof(bint))
    try:
        if (live == NULL or which == NULL or at == NULL or row_best == NULL or row_at == NULL
                or row_nan == NULL):
            raise MemoryError()
        with nogil:
            n_coarse = _live_references(coarse_references, coarse_zeroed, live + K, which + K)
            if band_threads > 1:
                for b in prange(n_bands, num_threads=band_threads, schedule="static",
                                chunksize=1):
                    _band(coarse, 0, b * MAP_TILE_ROWS,
                          min(<Py_ssize_t>MAP_TILE_ROWS, rows - b * MAP_TILE_ROWS), cols,
                          coarse_zeroed, live + K, which + K, n_coarse,
                          &coarse_map[b * MAP_TILE_ROWS, 0], cols, space, threadid())
            else:
                _band(coarse, 0, 0, rows, cols, coarse_zeroed, live + K, which + K, n_coarse,
                      &coarse_map[0, 0], cols, space, 0)
            # (The coarse map is scratch: the peaks set its cells aside in place.)
            if guesses > 0:
                n_guess = _separate_maxima(&coarse_map[0, 0], rows, cols, guesses, guess_apart,
                                           at, row_best, row_at, row_nan)
            n_fine = _live_references(references, zeroed, live, which)
            # (The guesses' positions, before the guesses' peaks reuse ``at``.)
            for g in range(n_guess):
                kept[g, 0] = <double>(x0 + 2 * at[2 * g + 1])
                kept[g, 1] = <double>(y0 + 2 * at[2 * g])
            if guess_threads > 1 and n_guess > 1:
                for g in prange(n_guess, num_threads=guess_threads, schedule="static",
                                chunksize=1):
                    _refine_guess(g, box, x0, x1, y0, y1, reach, same_peak, zeroed, live, which,
                                  n_fine, fine, left, kept, n_found, at, row_best, row_at,
                                  row_nan, height, space, threadid())
            else:
                for g in range(n_guess):
                    _refine_guess(g, box, x0, x1, y0, y1, reach, same_peak, zeroed, live, which,
                                  n_fine, fine, left, kept, n_found, at, row_best, row_at,
                                  row_nan, height, space, 0)
        return _best_and_second(kept, n_found, n_guess, same_peak)
    finally:
        free(live)
        free(which)
        free(at)
        free(row_best)
        free(row_at)
        free(row_nan)


cdef void _refine_guess(Py_ssize_t g, const float[:, ::1] box, Py_ssize_t x0, Py_ssize_t x1,
                        Py_ssize_t y0, Py_ssize_t y1, Py_ssize_t reach, Py_ssize_t same_peak,
                        const double[:, :, ::1] zeroed, const Template* live,
                        const Py_ssize_t* which, Py_ssize_t n_fine, double[:, ::1] fine,
                        double[:, ::1] left, double[:, ::1] kept, Py_ssize_t[::1] n_found,
                        Py_ssize_t* at, double* row_best, Py_ssize_t* row_at, bint* row_nan,
                        Py_ssize_t height, _Space space, int t) noexcept nogil:
    """Guess g (its position in kept[g, 0:2]) refined: the references' map
    over the windows within ``reach`` of it, whose two best peaks
    ``same_peak`` apart go to kept[g] (score, x, y each) and n_found[g]."""
    cdef Py_ssize_t gx = <Py_ssize_t>kept[g, 0], gy = <Py_ssize_t>kept[g, 1], i, j, found
    cdef Py_ssize_t rx0 = max(gx - reach, x0), rx1 = min(gx + reach, x1)
    cdef Py_ssize_t ry0 = max(gy - reach, y0), ry1 = min(gy + reach, y1), mr, mc
    cdef Py_ssize_t* spots = at + 4 * g
    n_found[g] = 0
    if rx0 > rx1 or ry0 > ry1:
        return
    mr, mc = ry1 - ry0 + 1, rx1 - rx0 + 1
    # Full-resolution scores around the guess: its own peak and any nearby.
    _band(box, rx0 - x0, ry0 - y0, mr, mc, zeroed, live, which, n_fine, &fine[g, 0], mc, space,
          t)
    for i in range(mr * mc):
        left[g, i] = fine[g, i]
    found = _separate_maxima(&left[g, 0], mr, mc, min(2, mr * mc), same_peak, spots,
                             row_best + g * height, row_at + g * height, row_nan + g * height)
    # (kept[g, 0:2] held the guess, read above; its peaks take the row now.)
    for i in range(found):
        j = spots[2 * i] * mc + spots[2 * i + 1]
        kept[g, 3 * i] = fine[g, j]
        kept[g, 3 * i + 1] = <double>(rx0 + spots[2 * i + 1])
        kept[g, 3 * i + 2] = <double>(ry0 + spots[2 * i])
    n_found[g] = found


cdef object _best_and_second(double[:, ::1] kept, Py_ssize_t[::1] n_found, Py_ssize_t n_guess,
                             Py_ssize_t same_peak):
    """(best, x, y, second) of the guesses' kept peaks, as ``max`` of
    (score, x, y) tuples picks them; None when there are none."""
    cdef Py_ssize_t g, i, bx = 0, by = 0, x, y, n = 0
    cdef double best = -1.0, second = -1.0, s
    for g in range(n_guess):
        for i in range(n_found[g]):
            s, x, y = kept[g, 3 * i], <Py_ssize_t>kept[g, 3 * i + 1], <Py_ssize_t>kept[g, 3 * i + 2]
            if n == 0 or s > best or (s == best and (x > bx or (x == bx and y > by))):
                best, bx, by = s, x, y
            n += 1
    if n == 0:
        return None
    for g in range(n_guess):
        for i in range(n_found[g]):
            x, y = <Py_ssize_t>kept[g, 3 * i + 1] - bx, <Py_ssize_t>kept[g, 3 * i + 2] - by
            if (x >= same_peak or -x >= same_peak or y >= same_peak or -y >= same_peak) \
                    and kept[g, 3 * i] > second:
                second = kept[g, 3 * i]
    return best, bx, by, second


#: Windows per tile row of a map: maps of more rows than this are shared among threads.
TILE_ROWS = MAP_TILE_ROWS


def ncc_map_bands(const double[:, :, ::1] references, const float[:, ::1] box,
                  double[:, ::1] out, int threads):
    """``fantrack._ncc.ncc_map`` of a float32 ``box``, its rows of tiles shared
    among up to ``threads`` threads: the same bits (a wide search's box of
    one level, as a doubtful point's is)."""
    cdef Py_ssize_t K = references.shape[0], wv = references.shape[1], wu = references.shape[2]
    _check_map(K, wv, wu, box.shape[0], box.shape[1], out.shape[0], out.shape[1])
    cdef Py_ssize_t rows = box.shape[0] - wv + 1, cols = box.shape[1] - wu + 1, b, n_live
    if threads < 1:
        raise ValueError(f"threads must be 1 or more, got {threads}")
    cdef Py_ssize_t n_bands = (rows + MAP_TILE_ROWS - 1) // MAP_TILE_ROWS
    cdef int n = <int>min(<Py_ssize_t>threads, n_bands)
    cdef double[:, :, ::1] zeroed = np.empty((K, wv, wu))
    cdef _Space space = _Space(n, min(rows, MAP_TILE_ROWS) + wv, min(cols, MAP_TILE_COLS) + wu)
    cdef Template* live = <Template*>malloc(K * sizeof(Template))
    cdef Py_ssize_t* which = <Py_ssize_t*>malloc(K * sizeof(Py_ssize_t))
    try:
        if live == NULL or which == NULL:
            raise MemoryError()
        with nogil:
            n_live = _live_references(references, zeroed, live, which)
            if n > 1:
                for b in prange(n_bands, num_threads=n, schedule="static", chunksize=1):
                    _band(box, 0, b * MAP_TILE_ROWS,
                          min(<Py_ssize_t>MAP_TILE_ROWS, rows - b * MAP_TILE_ROWS), cols, zeroed,
                          live, which, n_live, &out[b * MAP_TILE_ROWS, 0], cols, space,
                          threadid())
            else:
                _band(box, 0, 0, rows, cols, zeroed, live, which, n_live, &out[0, 0], cols, space,
                      0)
    finally:
        free(live)
        free(which)
