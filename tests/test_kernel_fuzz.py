"""Fuzzing the compiled kernel's entry points (the wide search's too) with
hostile arguments: shapes that disagree, empty and one-pixel frames, even or
zero window sizes, NaN, infinite and huge coordinates, every pixel type. Each
call must either work or raise ValueError / TypeError: never crash, never read
outside an array. CI runs these under AddressSanitizer and
UndefinedBehaviorSanitizer with FANTRACK_FUZZ_EXAMPLES=10000 (``.ci/run``); the
plain suite runs fewer."""
import os

import numpy as np
from hypothesis import HealthCheck, event, given, settings, strategies as st

from fantrack import _config, _frames, _lean, _ncc, _step, _wide
from fantrack.method.confidence import COEFFICIENTS

EXAMPLES = int(os.environ.get("FANTRACK_FUZZ_EXAMPLES", "300"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                    suppress_health_check=list(HealthCheck))
REFUSED = (ValueError, TypeError, MemoryError)
DTYPES = (np.uint8, np.uint16, np.float32, np.float64)
# Coordinates as a user, a bug or a corrupted file might hand them over.
HOSTILE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -1.0, -0.5, 1e9, -1e9, 1e300, 2.0 ** 63, 4.5, np.nextafter(0.0, 1.0)]))


@st.composite
def frames(draw):
    h, w = draw(st.integers(0, 24)), draw(st.integers(0, 24))
    dtype = draw(st.sampled_from(DTYPES))
    seed = draw(st.integers(0, 2 ** 16))
    f = np.random.default_rng(seed).uniform(0, 255, (h, w))
    if dtype in (np.float32, np.float64) and draw(st.booleans()):
        f.flat[:draw(st.integers(0, f.size))] = draw(st.sampled_from([np.nan, np.inf, 1e300]))
    with np.errstate(over="ignore", invalid="ignore"):
        return np.ascontiguousarray(f.astype(dtype))


def _draw_config(draw):
    return _config.StepConfig(
        threshold=draw(st.floats(-1, 1)), theta=draw(st.floats(0.01, 1)),
        v_max=draw(st.floats(0.1, 300)), beta_min=draw(st.floats(1, 360)),
        beta_max=360.0, r_min=draw(st.floats(0, 50)), w1=0.15, w2=0.15, w3=0.7,
        v0=draw(st.floats(0.1, 100)), anchor_threshold=draw(st.floats(0, 1)),
        n_max=draw(st.integers(1, 6)), anchor_radius=draw(st.integers(0, 6)),
        subpixel=draw(st.sampled_from(["off", "report", "track"])), confidence=COEFFICIENTS)


def _ran(entry_point, *args, **kwargs):
    """Call a kernel entry point: True when it ran, False when it refused (the
    only other outcome allowed); hypothesis counts both."""
    try:
        entry_point(*args, **kwargs)
    except REFUSED:
        event("refused")
        return False
    event("ran")
    return True


def _spoil(data, choices):
    """Which one argument to make hostile (None: all well-formed, most often)."""
    return data.draw(st.one_of(st.just(None), st.just(None), st.sampled_from(choices)))


@SETTINGS
@given(frame=frames(), data=st.data())
def test_ncc_patch_never_crashes(frame, data):
    spoil = _spoil(data, ["window", "candidates", "axis", "out"])
    h, w = frame.shape
    wv = 2 * data.draw(st.integers(0, 4)) + 1 if spoil != "window" else data.draw(st.integers(0, 9))
    wu = 2 * data.draw(st.integers(0, 4)) + 1 if spoil != "window" else data.draw(st.integers(0, 9))
    k = data.draw(st.integers(0, 6))
    inside = lambda side, half: data.draw(st.integers(half, max(half, side - 1 - half)))
    cands = np.array([[inside(w, wu // 2), inside(h, wv // 2)] if spoil != "candidates" else
                      [data.draw(st.integers(-30, 40)), data.draw(st.integers(-30, 40))]
                      for _ in range(k)], dtype=np.intp).reshape(k, 2)
    if spoil == "axis":
        cands = np.ascontiguousarray(cands[:, :1])
    out = np.empty(k if spoil != "out" else k + data.draw(st.sampled_from([-1, 1])) if k else 1)
    template = np.random.default_rng(k).uniform(0, 255, (wv, wu))
    if not _ran(_ncc.ncc_patch, template, frame, cands, out):
        return
    if np.all(np.isfinite(frame)) and np.max(np.abs(frame.astype(np.float64)), initial=0) < 1e150:
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)   # else NaN in, NaN out


def _map_arguments(data, spoil, shape):
    """An NCC map's references and ``out`` for a box of ``shape``, either
    spoiled (``spoil`` "references" or "out") or well-formed."""
    h, w = shape
    k = data.draw(st.integers(0, 4) if spoil == "references" else st.integers(1, 4))
    wv = data.draw(st.integers(0 if spoil == "references" else 1, max(1, h) + 2))
    wu = data.draw(st.integers(0 if spoil == "references" else 1, max(1, w) + 2))
    refs = np.random.default_rng(k).uniform(0, 255, (k, wv, wu))
    rows, cols = max(h - wv + 1, 0), max(w - wu + 1, 0)
    if spoil == "out":
        rows += data.draw(st.sampled_from([-1, 0, 1]))
        cols += data.draw(st.sampled_from([-1, 1]))
    return refs, np.empty((max(rows, 0), max(cols, 0)))


@SETTINGS
@given(frame=frames(), data=st.data())
def test_ncc_map_never_crashes(frame, data):
    spoil = _spoil(data, ["references", "out"])
    refs, out = _map_arguments(data, spoil, frame.shape)
    if not _ran(_ncc.ncc_map, refs, frame, out):
        return
    if np.all(np.isfinite(frame)) and np.max(np.abs(frame.astype(np.float64)), initial=0) < 1e150:
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)   # else NaN in, NaN out


@SETTINGS
@given(frame=frames(), data=st.data())
def test_wide_map_in_bands_never_crashes(frame, data):
    spoil = _spoil(data, ["references", "out", "threads"])
    with np.errstate(over="ignore", invalid="ignore"):
        box = np.ascontiguousarray(frame, dtype=np.float32)
    refs, out = _map_arguments(data, spoil, box.shape)
    threads = data.draw(st.integers(-1, 0) if spoil == "threads" else st.integers(1, 3))
    if not _ran(_wide.ncc_map_bands, refs, box, out, threads):
        return
    if np.all(np.isfinite(box)) and np.max(np.abs(box.astype(np.float64)), initial=0) < 1e30:
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)


@SETTINGS
@given(frame=frames(), coarse=frames(), data=st.data())
def test_wide_refinement_never_crashes(frame, coarse, data):
    spoil = _spoil(data, ["box", "references", "coarse", "counts"])
    with np.errstate(over="ignore", invalid="ignore"):
        box = np.ascontiguousarray(frame, dtype=np.float32)
        coarse = np.ascontiguousarray(coarse, dtype=np.float32)
    k = data.draw(st.integers(0, 3) if spoil == "references" else st.integers(1, 3))
    wv, wu = data.draw(st.integers(1, 5)), data.draw(st.integers(1, 5))
    refs = np.random.default_rng(k).uniform(0, 255, (k, wv, wu))
    rv, ru = data.draw(st.integers(1, 6)), data.draw(st.integers(1, 6))
    if spoil == "coarse":
        rv, ru = coarse.shape[0] + 1, max(ru, 1)
    coarse_refs = np.random.default_rng(rv).uniform(0, 255, (1, rv, ru))
    x0, y0 = data.draw(st.integers(-40, 40)), data.draw(st.integers(-40, 40))
    # the box holds the windows of [x0, x1] x [y0, y1] (unless spoiled)
    x1, y1 = x0 + box.shape[1] - wu, y0 + box.shape[0] - wv
    if spoil == "box":
        x1 += data.draw(st.sampled_from([-1, 1]))
    counts = [data.draw(st.integers(0, 6)), data.draw(st.integers(1, 3)),
              data.draw(st.integers(0, 6)), data.draw(st.integers(1, 4))]
    if spoil == "counts":
        counts[data.draw(st.integers(0, 3))] = -1
    threads = data.draw(st.integers(1, 3))
    if not _ran(_wide.refine_coarse_peaks, refs, box, coarse_refs, coarse, x0, x1, y0, y1,
                *counts, threads):
        return
    found = _wide.refine_coarse_peaks(refs, box, coarse_refs, coarse, x0, x1, y0, y1, *counts,
                                      threads)
    if found is not None:
        best, bx, by, second = found
        assert x0 <= bx <= x1 and y0 <= by <= y1


@SETTINGS
@given(frame=frames(), data=st.data())
def test_cut_patch_never_crashes(frame, data):
    spoil = _spoil(data, ["window", "x", "y"])
    h, w = frame.shape
    v, u = data.draw(st.integers(0, 4)), data.draw(st.integers(0, 4))
    out = np.empty((2 * v + 1, 2 * u + 1) if spoil != "window" else
                   (data.draw(st.integers(0, 9)), data.draw(st.integers(0, 9))))
    x = data.draw(HOSTILE) if spoil == "x" else data.draw(st.floats(u, max(u, w - 1 - u)))
    y = data.draw(HOSTILE) if spoil == "y" else data.draw(st.floats(v, max(v, h - 1 - v)))
    _ran(_ncc.cut_patch, frame, x, y, out)


@SETTINGS
@given(frame=frames(), data=st.data())
def test_step_points_never_crashes(frame, data):
    config = _draw_config(data.draw)
    spoil = _spoil(data, ["count", "window", "history", "depth", "rows", "references"])
    n = data.draw(st.integers(0, 3))
    half = data.draw(st.integers(0, 3))
    wv = wu = 2 * half + 1
    if spoil == "window":
        wv, wu = data.draw(st.sampled_from([(2, 2), (0, 3), (3, 4), (1, 0)]))
    odd = data.draw(st.sampled_from(list(_ARRAYS)))
    count = lambda name: n + data.draw(st.sampled_from([-1, 1])) if (
        spoil == "count" and name == odd and n) else n
    depth = data.draw(st.integers(1, 3)) if spoil != "depth" else data.draw(st.sampled_from([0, 4]))
    h, w = frame.shape
    history = np.zeros((n, depth, 2))
    for a in range(n):
        for k in range(depth):
            history[a, k] = (data.draw(st.floats(0, max(w - 1, 0))),
                             data.draw(st.floats(0, max(h - 1, 0))))
    if spoil == "history" and n:
        history[data.draw(st.integers(0, n - 1)), -1] = [data.draw(HOSTILE), data.draw(HOSTILE)]
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 16)))
    k_refs = data.draw(st.integers(1, 2)) if spoil != "references" else 0
    rows_width = 6 if spoil != "rows" else data.draw(st.sampled_from([5, 7]))
    args = dict(
        templates=rng.uniform(0, 255, (count("templates"), wv, wu)),
        anchors=rng.uniform(0, 255, (count("anchors"), wv, wu)),
        anchor_offsets=np.zeros((count("anchor_offsets"), 2)),
        references=rng.uniform(0, 255, (count("references"), k_refs, wv, wu)), frame=frame,
        history=np.ascontiguousarray(history),
        depth=np.array([data.draw(st.integers(-1, 4)) if spoil == "depth" and a == 0 else
                        data.draw(st.integers(1, max(depth, 1))) for a in range(count("depth"))],
                       dtype=np.intp).reshape(-1),
        searched=np.array([data.draw(st.booleans()) for _ in range(count("searched"))],
                          dtype=np.uint8).reshape(-1),
        rows=np.zeros((count("rows"), config.n_max, rows_width)),
        n_keep=np.zeros(count("n_keep"), np.intp), best=np.zeros(count("best"), np.intp),
        fresh=np.zeros((count("fresh"), wv, wu)), n_region=np.zeros(count("n_region"), np.intp),
        phi_max=np.zeros(count("phi_max")), reference_phi=np.zeros(count("reference_phi")),
        tracked=np.zeros((count("tracked"), 2)), reported=np.zeros((count("reported"), 2)),
        phi=np.zeros(count("phi")), score=np.zeros(count("score")),
        confidence=np.zeros(count("confidence")), near_edge=np.zeros(count("near_edge"), np.uint8))
    if data.draw(st.booleans()):
        # Earlier placed windows too, their counts sometimes beyond the slots.
        slots = data.draw(st.integers(0, 2))
        args.update(
            earlier_anchors=rng.uniform(0, 255, (count("earlier_anchors"), slots, wv, wu)),
            earlier_offsets=np.zeros((count("earlier_offsets"), slots, 2)),
            earlier_counts=np.array([data.draw(st.integers(-1, slots + 1))
                                     for _ in range(count("earlier_counts"))],
                                    dtype=np.intp).reshape(-1))
    if not _ran(_step.step_points, config, **args):
        return
    keep = args["n_keep"]
    assert np.all((keep >= 0) & (keep <= config.n_max))
    assert np.all((args["best"] >= -1) & (args["best"] < np.maximum(keep, 1)))


_ARRAYS = ("templates", "anchors", "anchor_offsets", "references", "depth", "searched", "rows",
           "n_keep", "best",
           "fresh", "n_region", "phi_max", "reference_phi", "tracked", "reported", "phi", "score",
           "confidence", "near_edge", "earlier_anchors", "earlier_offsets", "earlier_counts")


class _States:
    """What a LeanStep reads of a tracker's point states, built as a bug might."""


_STATE_ARRAYS = ("templates", "anchors", "anchor_offsets", "references", "active",
                 "history_from", "n_predicted", "doubted", "searched_at", "search_gap")
_COUNTERS = st.one_of(st.integers(-3, 60), st.sampled_from([2 ** 62, -(2 ** 62), 2 ** 63 - 1,
                                                            -(2 ** 63)]))


@SETTINGS
@given(frame=frames(), data=st.data())
def test_lean_step_never_crashes(frame, data):
    from fantrack.record import FrameRecord, NSets
    from fantrack.matching.engines import StepOutcome
    config = _draw_config(data.draw)
    spoil = _spoil(data, ["count", "window", "tracked", "depth", "status", "strayed", "dtype",
                          "earlier", "references"])
    n = data.draw(st.integers(1, 3))
    half = data.draw(st.integers(0, 3))
    wv = wu = 2 * half + 1
    if spoil == "window":
        wv, wu = data.draw(st.sampled_from([(2, 2), (0, 3), (3, 4), (1, 0)]))
    odd = data.draw(st.sampled_from(_STATE_ARRAYS))
    count = lambda name: n + data.draw(st.sampled_from([-1, 1])) if (
        spoil == "count" and name == odd) else n
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 16)))
    pts = _States()
    pts.templates = rng.uniform(0, 255, (count("templates"), wv, wu))
    pts.anchors = rng.uniform(0, 255, (count("anchors"), wv, wu))
    pts.anchor_offsets = np.zeros((count("anchor_offsets"), 2))
    k_refs = data.draw(st.integers(1, 2)) if spoil != "references" else 0
    pts.references = rng.uniform(0, 255, (count("references"), k_refs, wv, wu))
    pts.active = rng.random(count("active")) < 0.8
    pts.history_from = np.array([data.draw(_COUNTERS) for _ in range(count("history_from"))],
                                dtype=np.intp)
    pts.n_predicted = np.zeros(count("n_predicted"), np.intp)
    pts.doubted = rng.random(count("doubted")) < 0.5
    pts.searched_at = np.array([data.draw(_COUNTERS) for _ in range(count("searched_at"))],
                               dtype=np.intp)
    pts.search_gap = np.array([data.draw(_COUNTERS) for _ in range(count("search_gap"))],
                              dtype=np.intp)
    if spoil == "dtype":
        name = data.draw(st.sampled_from(_STATE_ARRAYS))
        setattr(pts, name, getattr(pts, name).astype(np.float32))
    pts.earlier = None
    if data.draw(st.booleans()) or spoil == "earlier":
        slots = data.draw(st.integers(0, 2))
        pts.earlier = (rng.uniform(0, 255, (n, slots, wv, wu)), np.zeros((n, slots, 2)),
                       np.array([data.draw(st.integers(-1, slots + 1) if spoil == "earlier"
                                           else st.integers(0, slots)) for _ in range(n)],
                                dtype=np.intp))
    h, w = frame.shape
    m = data.draw(st.integers(1, 3)) if spoil != "depth" else data.draw(st.sampled_from([0, 4]))
    tracked = [np.array([(data.draw(st.floats(0, max(w - 1, 0))),
                          data.draw(st.floats(0, max(h - 1, 0)))) for _ in range(n)])
               for _ in range(m)]
    if spoil == "tracked" and m:
        tracked[-1][data.draw(st.integers(0, n - 1))] = [data.draw(HOSTILE), data.draw(HOSTILE)]
    status = np.zeros(n if spoil != "status" else n + 1, np.int8)
    strayed = None if data.draw(st.booleans()) else np.zeros(
        n if spoil != "strayed" else n + 1, np.uint8)
    doubt_below = data.draw(st.sampled_from([0.0, 0.5, 1.0]))
    try:
        lean = _lean.LeanStep(config, n, wv, wu, doubt_below, 0, FrameRecord, NSets, StepOutcome)
    except REFUSED:
        event("refused")
        return
    index = data.draw(st.one_of(st.integers(-5, 100), st.sampled_from([2 ** 62, -(2 ** 62)])))
    several = strayed is not None and data.draw(st.booleans())
    try:
        if several:
            # Several frames in one call: copies of the frame, or one of
            # another size or pixel type among them.
            frames = [frame] * data.draw(st.integers(0, 8))
            if frames and data.draw(st.booleans()):
                frames.insert(data.draw(st.integers(0, len(frames))), data.draw(
                    st.sampled_from([frame[:-1], frame.astype(np.float64), frame.T])))
            records = _frames.run_frames(lean, pts, tracked, frames, index, status, strayed,
                                      data.draw(st.booleans()))
        else:
            width = n if spoil != "strayed" else n + 1
            test = None if strayed is not None or data.draw(st.booleans()) else (
                lambda record: np.ones(width, np.uint8))
            common, got = lean.run(pts, tracked, frame, index, data.draw(st.integers(1, 3)),
                                   status, strayed, test)
    except REFUSED:
        event("refused")
        return
    event("ran several frames" if several else "ran")
    if several:
        assert len(records) <= len(frames)
        keeps = [record.nsets._keep for record in records]
    else:
        record = got if common else got[0]
        keeps = [record.nsets._keep if common else record.n_keep]
    for keep in keeps:
        assert np.all((keep >= 0) & (keep <= config.n_max))


def test_step_config_refuses_what_it_cannot_use():
    good = dict(threshold=0.5, theta=0.99, v_max=12.0, beta_min=40.0, beta_max=360.0,
                r_min=3.0, w1=0.15, w2=0.15, w3=0.7, v0=12.0, anchor_threshold=0.6, n_max=5,
                anchor_radius=4, subpixel="report", confidence=COEFFICIENTS)
    for key, bad in [("v_max", np.nan), ("v_max", 0.0), ("n_max", 0), ("anchor_radius", -1),
                     ("anchor_radius", 10 ** 6), ("subpixel", "sometimes"), ("theta", np.inf)]:
        try:
            _config.StepConfig(**dict(good, **{key: bad}))
        except REFUSED:
            continue
        raise AssertionError(f"StepConfig took {key}={bad!r}")
