"""Every tunable number of the method, with its default and allowed range."""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, fields

__all__ = ["Params", "POLICIES", "SUBPIXEL_MODES", "BACKENDS", "RANGES", "CHOICES"]

POLICIES = ("predict", "stop", "raise")
SUBPIXEL_MODES = ("off", "report", "track")
BACKENDS = ("compiled", "numpy")


def _range(lo, hi, *, lo_open=False, hi_open=False, integer=False):
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "integer": integer}


#: Each numeric field's allowed range.
RANGES = {
    "u": _range(1, 64, integer=True),
    "v": _range(1, 64, integer=True),
    "threshold": _range(-1.0, 1.0, hi_open=True),
    "theta": _range(0.0, 1.0, lo_open=True),
    "n_max": _range(1, 100, integer=True),
    "v_max": _range(0.0, 256.0, lo_open=True),
    "beta_min": _range(0.0, 360.0, lo_open=True),
    "beta_max": _range(0.0, 360.0, lo_open=True),
    "r_min": _range(0.0, 256.0),
    "w1": _range(0.0, 1.0),
    "w2": _range(0.0, 1.0),
    "w3": _range(0.0, 1.0),
    "v0": _range(0.0, 1e6, lo_open=True),
    "lost_after": _range(1, 10**9, integer=True),
    "anchor_threshold": _range(0.0, 1.0),
    "anchor_radius": _range(1, 16, integer=True),
    "template_blend": _range(0.0, 1.0, lo_open=True),
    "fb_tolerance": _range(0.0, 64.0),
    "doubt_below": _range(0.0, 1.0),
    "reacquire_radius": _range(0, 512, integer=True),
    "reacquire_threshold": _range(-1.0, 1.0),
    "reacquire_margin": _range(0.0, 2.0),
    "stray_ratio": _range(0.0, 100.0),
    "backtrack_window": _range(0, 10**4, integer=True),
    "smooth_window": _range(0, 10**6, integer=True),
    "smooth_w1": _range(0.0, 1.0),
    "smooth_w2": _range(0.0, 1.0),
    "presmooth": _range(0.0, 10.0),
    "body_size": _range(0.0, 4.0),
}
#: Each text field's allowed values.
CHOICES = {"policy": POLICIES, "subpixel": SUBPIXEL_MODES, "backend": BACKENDS}


@dataclass(frozen=True)
class Params:
    """Parameters of the tracker: the method's and those of its extensions.

    All lengths are in pixels, angles in degrees. Construction validates every
    field and raises ``ValueError`` (bad value) or ``TypeError`` (bad type)
    naming the field, the value and the allowed range.

    Attributes
    ----------
    u, v : int
        Half-width in x and half-height in y of the NCC window, which is
        (2u+1) x (2v+1) pixels.
    threshold : float
        T: only pixels with Phi > T are candidates.
    theta : float
        Constant of the adaptive count N = 1 + floor(theta / Phi_max**4).
    n_max : int
        Cap on N, the size of a frame's candidate set (N-set).
    v_max : float
        V_max: speed (px/frame) at which the fan is narrowest; also the
        largest search radius.
    beta_min, beta_max : float
        Narrowest and widest vertex angle of the fan, degrees.
    r_min : float
        Least radial slack added to ``|M - P_k|`` (px).
    w1, w2, w3 : float
        Weights of the direction, speed and grey-level terms of the
        evaluation function; they must sum to 1.
    v0 : float or None
        V0 of the evaluation's zero-motion cases; None means ``v_max``.
    policy : {'predict', 'stop', 'raise'}
        What happens when correction fails and no person (``on_lost``)
        supplies a point.
    lost_after : int
        With ``policy='predict'``, a point is marked lost after this many
        predicted frames in a row.
    subpixel : {'off', 'report', 'track'}
        'off': integer pixels, as in the paper. 'report': a quadratic fit to
        Phi refines the reported position, tracking runs on integers.
        'track': the refined positions feed the motion model too.
    anchor_threshold : float
        Drift correction: after each match, the window cut where a person last
        placed the point (the anchor) is matched within ``anchor_radius`` px of
        the chosen position; where its NCC reaches this value the point moves
        there. 1 turns it off (the paper's behaviour).
    anchor_radius : int
        How far (px) the anchor may pull a point.
    template_blend : float
        Weight of the new frame's window in the template matched next:
        1 replaces the template every frame (the paper); smaller values
        average over recent frames.
    fb_tolerance : float
        Forward-backward check (px): the window at the chosen point, searched
        for back in the previous frame, must land within this distance of the
        previous position, or the match counts as failed (correction, then
        ``on_lost`` or the policy). 0 turns it off.
    doubt_below : float
        A match whose confidence (``fantrack.method.confidence``) is below this is
        doubtful: the point is searched for again (re-acquisition) and, with
        ``on_lost`` given, a person is asked when that fails. 0 turns both off.
    reacquire_radius : int
        Half-size (px) of the square box re-acquisition searches, around the
        point's position (doubtful matches) or its prediction (no match).
        0 turns re-acquisition off.
    reacquire_threshold : float
        NCC a re-acquired match must reach against one of the point's
        reference windows.
    reacquire_margin : float
        By how much that match must beat the best separate peak in the box:
        a look-alike within the margin is not taken.
    stray_ratio : float
        A matched point more than this many times as far from each of its
        two nearest confident neighbours as it was where tracking started
        has strayed (``fantrack.tracking.neighbours``): it is doubtful (searched for
        again and, with ``on_lost`` given, asked about; not with
        ``doubt_below=0``). Points with a group or links are checked by
        those instead. 0 turns it off; else above 1.
    groups : tuple of tuple of str
        Points that belong together (one body, one animal), by name: a
        doubtful or lost point is searched for where its group puts it (its
        body, see ``body_size``, else its confident points;
        ``fantrack.tracking.groups``). Each group holds two or more names; a point
        belongs to one group at most. Empty: no groups.
    links : tuple of tuple of str
        Pairs of points joined by a segment (a limb: knee and ankle), by
        name: the segment keeps the length it had where the two were last
        placed, so a doubtful or lost point is searched for at that distance
        from a confident partner, and a match much nearer or further is
        doubtful (``fantrack.tracking.groups``). Empty: no links.
    body_size : float
        With groups, each group is also matched as one body that moves and
        turns as a whole (``fantrack.tracking.bodies``): its template, cut where the
        group was placed, reaches ``body_size`` times the largest distance of
        a member from the group's centre. The body's pose puts each member
        where its group predicts it, turns the member's references as the
        body turns, and holds a member that slid inside a uniform region to
        the body. 0 turns it off (groups then predict from their confident
        members only).
    backtrack_window : int
        After a person places a point, it is tracked backwards through up to
        this many earlier frames, and the earlier trajectory takes the
        backward one until the two agree (within 2 px): the frames where it
        had already slipped are mended too. 0 turns it off.
    smooth_window : int
        Frames on each side of a manually placed point that the greedy
        exchange smoothing may revise.
    smooth_w1, smooth_w2 : float
        Weights of the direction and speed deviation in the smoothing's path
        deviation.
    presmooth : float or None
        Gaussian sigma (px) every frame is blurred with before matching; 0
        turns it off. None decides from the start frame and the points placed
        in it (:func:`fantrack.tracking.prefilter.auto_sigma`): 0.7 where their median
        window contrast is under 5 times the noise around them or under 11
        grey levels of an 8-bit scale, or the noise around them at half
        resolution is 3.7 grey levels or more; else 0. A :class:`Result`
        records the value used.
    backend : {'compiled', 'numpy'}
        NCC implementation: the compiled kernel, or the plain NumPy reference
        (slow; for checking).

    Examples
    --------
    >>> p = Params(u=7, v=7)
    >>> p.u, p.threshold, p.speed_scale
    (7, 0.5, 12.0)
    >>> Params(w1=0.5)
    Traceback (most recent call last):
    ...
    ValueError: w1 + w2 + w3 must be 1, got 0.5 + 0.15 + 0.7 = 1.35
    """

    u: int = 4
    v: int = 4
    threshold: float = 0.5
    theta: float = 0.99
    n_max: int = 5
    v_max: float = 12.0
    beta_min: float = 40.0
    beta_max: float = 360.0
    r_min: float = 3.0
    w1: float = 0.15
    w2: float = 0.15
    w3: float = 0.7
    v0: float | None = None
    policy: str = "predict"
    lost_after: int = 10
    subpixel: str = "report"
    anchor_threshold: float = 0.6
    anchor_radius: int = 4
    template_blend: float = 1.0
    fb_tolerance: float = 0.0
    doubt_below: float = 0.5
    reacquire_radius: int = 24
    reacquire_threshold: float = 0.8
    reacquire_margin: float = 0.1
    stray_ratio: float = 2.0
    groups: tuple = ()
    links: tuple = ()
    body_size: float = 0.75
    backtrack_window: int = 30
    smooth_window: int = 10
    smooth_w1: float = 0.5
    smooth_w2: float = 0.5
    presmooth: float | None = None
    backend: str = "compiled"

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in CHOICES:
                _check_choice(f.name, value, CHOICES[f.name])
            elif f.name in ("v0", "presmooth") and value is None:
                continue
            elif f.name == "groups":
                object.__setattr__(self, "groups", _check_groups(value))
            elif f.name == "links":
                object.__setattr__(self, "links", _check_links(value))
            else:
                _check_number(f.name, value, RANGES[f.name])
        if self.beta_min > self.beta_max:
            raise ValueError(
                f"beta_min={self.beta_min!r} must not exceed beta_max={self.beta_max!r}"
            )
        total = self.w1 + self.w2 + self.w3
        if not math.isclose(total, 1.0, abs_tol=1e-9):
            raise ValueError(
                f"w1 + w2 + w3 must be 1, got {self.w1!r} + {self.w2!r} + {self.w3!r} = {total!r}"
            )
        if 0.0 < self.stray_ratio <= 1.0:
            raise ValueError(f"stray_ratio={self.stray_ratio!r} must be 0 (off) or above 1: a "
                             f"point is doubted when further than that many times its start "
                             f"distance from its neighbours")
        if self.smooth_w1 + self.smooth_w2 <= 0:
            raise ValueError("smooth_w1 + smooth_w2 must be positive, got "
                             f"{self.smooth_w1!r} + {self.smooth_w2!r}")

    @classmethod
    def literal(cls, **changes) -> "Params":
        """The paper's method as published, with nothing added.

        15x15 windows, T = 0.7, weights 0.25/0.25/0.5, integer pixels
        (``subpixel='off'``), no anchor against drift (``anchor_threshold=1``),
        no doubt, re-acquisition or backward tracking (``doubt_below=0``,
        ``reacquire_radius=0``, ``backtrack_window=0``); every other field at the
        paper's value, which is also its default here.
        Keyword ``changes`` override fields of the preset.

        Examples
        --------
        >>> p = Params.literal()
        >>> (p.u, p.v, p.threshold, p.w1, p.w2, p.w3, p.subpixel, p.anchor_threshold)
        (7, 7, 0.7, 0.25, 0.25, 0.5, 'off', 1.0)
        >>> Params.literal(subpixel="track").subpixel
        'track'
        """
        preset = dict(u=7, v=7, threshold=0.7, w1=0.25, w2=0.25, w3=0.5, subpixel="off",
                      anchor_threshold=1.0, doubt_below=0.0, reacquire_radius=0,
                      backtrack_window=0)
        preset.update(changes)
        return cls(**preset)

    @property
    def speed_scale(self) -> float:
        """V0 of the evaluation function: ``v0``, or ``v_max`` when unset."""
        return self.v_max if self.v0 is None else float(self.v0)

    def replace(self, **changes) -> "Params":
        """A copy with some fields changed (validated like a new instance)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The fields as a plain dict (for JSON and CSV metadata; groups and links as lists)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["groups"] = [list(g) for g in self.groups]
        out["links"] = [list(pair) for pair in self.links]
        return out

    @classmethod
    def describe(cls) -> dict:
        """Field name -> human-readable allowed range, for help texts."""
        out = {}
        for f in fields(cls):
            if f.name in CHOICES:
                out[f.name] = "one of " + ", ".join(CHOICES[f.name])
            elif f.name == "groups":
                out[f.name] = "groups of two or more point names, each point in one group at most"
            elif f.name == "links":
                out[f.name] = "pairs of two different point names, each pair once"
            elif f.name == "stray_ratio":
                out[f.name] = "0 (off) or a number in (1.0, 100.0]"
            else:
                out[f.name] = _range_text(RANGES[f.name])
        return out


def _range_text(r) -> str:
    kind = "an integer" if r["integer"] else "a number"
    lo = "(" if r["lo_open"] else "["
    hi = ")" if r["hi_open"] else "]"
    return f"{kind} in {lo}{r['lo']}, {r['hi']}{hi}"


def _check_choice(name, value, allowed):
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name}={value!r} is not allowed; use one of {', '.join(allowed)}")


def _check_number(name, value, r):
    if isinstance(value, bool):
        raise TypeError(f"{name}={value!r} must be {_range_text(r)}, not a bool")
    if r["integer"]:
        if not isinstance(value, numbers.Integral):
            raise TypeError(f"{name}={value!r} must be {_range_text(r)}")
        value = int(value)
    else:
        if not isinstance(value, numbers.Real):
            raise TypeError(f"{name}={value!r} must be {_range_text(r)}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{name}={value!r} must be finite: {_range_text(r)}")
    lo_bad = value <= r["lo"] if r["lo_open"] else value < r["lo"]
    hi_bad = value >= r["hi"] if r["hi_open"] else value > r["hi"]
    if lo_bad or hi_bad:
        raise ValueError(f"{name}={value!r} is out of range: must be {_range_text(r)}")


def _check_groups(value):
    """``groups`` as a tuple of tuples of names, checked."""
    if isinstance(value, str) or not isinstance(value, (tuple, list)):
        raise TypeError(f"groups={value!r} must be a sequence of groups of point names")
    out, seen = [], set()
    for group in value:
        if isinstance(group, str) or not isinstance(group, (tuple, list)):
            raise TypeError(f"groups: {group!r} must be a sequence of point names")
        if not all(isinstance(n, str) and n for n in group):
            raise TypeError(f"groups: {group!r} must hold non-empty point names")
        if len(set(group)) < 2 or len(set(group)) != len(group):
            raise ValueError(f"groups: {tuple(group)!r} must name two or more different points")
        again = seen.intersection(group)
        if again:
            raise ValueError(f"groups: {', '.join(map(repr, sorted(again)))} in more than one group")
        seen.update(group)
        out.append(tuple(group))
    return tuple(out)


def _check_links(value):
    """``links`` as a tuple of (name, name) pairs, checked."""
    if isinstance(value, str) or not isinstance(value, (tuple, list)):
        raise TypeError(f"links={value!r} must be a sequence of (name, name) pairs")
    out, seen = [], set()
    for pair in value:
        if isinstance(pair, str) or not isinstance(pair, (tuple, list)) or len(pair) != 2 \
                or not all(isinstance(n, str) and n for n in pair):
            raise TypeError(f"links: {pair!r} must be a pair of non-empty point names")
        if pair[0] == pair[1]:
            raise ValueError(f"links: {tuple(pair)!r} joins a point to itself")
        key = frozenset(pair)
        if key in seen:
            raise ValueError(f"links: {tuple(pair)!r} given twice")
        seen.add(key)
        out.append(tuple(pair))
    return tuple(out)
