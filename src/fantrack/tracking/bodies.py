"""A group's whole body, followed frame by frame as one turning template.

A group's points (one animal, one body) move together, but each point's own
window sees only a little of it: when the body turns, those windows stop
matching their references, and a window inside a uniform region (a fly's
thorax or abdomen) slides within it. The body as a whole is far larger and
keeps its look while it turns, so it is matched as one: the region around the
group's points where they were placed is cut from that frame, turned in steps
of ANGLE_STEP degrees, and searched each frame around where the body's motion
puts it, over the angles within TURN_PER_FRAME of the last. Its pose (centre,
angle) then says

- where each member should lie: its group prediction (``fantrack.tracking.groups``),
  which judges doubt, seeds re-acquisition and carries points;
- how far each member's anchor and references must turn: they are cut again,
  turned, from the point's context where it was placed;
- where, among the places that match a member's references about equally
  well, it should be: a matched point more than HOLD_FROM px from its body's
  prediction moves to the nearest place to it whose likeness is within
  HOLD_MARGIN of the best nearby.

The pose is the body's own: it never takes its members' matches, so a member
that drifts cannot turn the body with it.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from fantrack.tracking.groups import group_members
from fantrack.tracking.reacquire import crop_mirrored, ncc_scores, nearest_alike
from fantrack.method.references import turn_matrix, turned_bank
from fantrack.method.similarity import ncc_map as compiled_ncc_map, phi_patch
from fantrack.status import Status

__all__ = ["Body", "Bodies", "ANGLE_STEP", "TURN_PER_FRAME", "BODY_REACH", "BODY_SURE",
           "REFIND_STEP", "COARSE_SLACK", "TEMPLATES_KEPT", "REFERENCE_TURN", "HOLD_FROM",
           "HOLD_MARGIN", "HOLD_REACH"]

#: Angles (degrees) between the body's turned templates.
ANGLE_STEP = 2.0
#: How far (degrees) the body may turn from one frame to the next.
TURN_PER_FRAME = 6.0
#: How far (px) the body's centre may lie from where its motion puts it.
BODY_REACH = 16
#: How far (px) from the place found at half resolution the whole templates look.
COARSE_SLACK = 2
#: Turned templates kept at once (a wide search needs 36, a frame 7 + 3).
TEMPLATES_KEPT = 64
#: A pose whose NCC is below this says nothing about where the points are
#: (on the fly clips the body's pose scores 0.69 or more throughout; the
#: template turned 90 degrees from the body's angle still scores ~0.55).
BODY_SURE = 0.65
#: A body not found is looked for at every this many degrees, twice as far
#: away, at doubling gaps of frames.
REFIND_STEP = 10.0
#: A member's anchor and references are turned again once its body has turned
#: this many degrees (half the spacing of ``fantrack.method.references.ROTATIONS``)
#: from the angle they were cut at.
REFERENCE_TURN = 10.0
#: A matched member further than this (px) from its body's prediction is
#: moved to the nearest place to it that matches about as well.
HOLD_FROM = 3.0
#: "About as well": an NCC with the member's references within this of the
#: best of the places searched.
HOLD_MARGIN = 0.05
#: The places searched: within the member's distance from the prediction
#: plus this many px of it.
HOLD_REACH = 2


def _angle_key(angle):
    """The turned template's key: ``angle`` (degrees) in ANGLE_STEPs, modulo a turn."""
    return int(round(angle / ANGLE_STEP)) % int(round(360.0 / ANGLE_STEP))


def _best(scores):
    """The best of ``ncc_scores``' map: (NCC, column, row); NCC -2 where no
    window scores above -1 (nothing matched: a flat window scores 0)."""
    iy, ix = np.unravel_index(int(np.argmax(scores)), scores.shape)
    score = float(scores[iy, ix])
    return (score if score > -1.0 else -2.0), int(ix), int(iy)


class Body:
    """One group's body: its look where it was placed and its pose since.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
        The frame the group's points were placed in.
    points : ndarray, shape (K, 2)
        Their (x, y) positions there, K >= 1.
    frame_index : int
        That frame's index.
    size : float
        The template's half-size is ``size`` times the largest distance of a
        point from the points' centre (at least 4 px).
    phi : callable, optional
        The engine's NCC at whole pixels, ``phi(template, frame, pixels)`` as
        ``fantrack.matching.engines.Matcher.phi`` (default: the compiled kernel's), so
        that the NumPy engine follows bodies without the kernel.
    ncc_map : callable, optional
        The engine's NCC map, ``fantrack.matching.engines.Matcher.ncc_map`` (default:
        the compiled kernel's), for the same reason.

    Attributes
    ----------
    half : int
        The template's half-size (px); it is (2 half + 1) square.
    latest : int
        The frame the body was last followed into.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> f = cv2.GaussianBlur(rng.uniform(0, 255, (120, 120)), (0, 0), 2).astype(np.float32)
    >>> b = Body(f, np.array([(50.0, 60.0), (70.0, 60.0)]), 0, 0.75)
    >>> b.follow(np.roll(f, 3, axis=1), 1)                 # moved 3 px right
    >>> b.where(0, (50.0, 60.0)).tolist()
    [53.0, 60.0]
    """

    def __init__(self, frame, points, frame_index, size, phi=phi_patch, ncc_map=compiled_ncc_map):
        self._phi, self._ncc_map = phi, ncc_map
        points = np.asarray(points, dtype=np.float64)
        centre = points.mean(axis=0)
        spread = float(np.max(np.hypot(*(points - centre).T)))
        self.half = max(int(math.ceil(size * spread)), 4)
        # The frame around the body, wide enough for the template at any angle.
        reach = int(math.ceil(self.half * math.sqrt(2.0))) + 2
        cx, cy = int(round(centre[0])), int(round(centre[1]))
        self._source = crop_mirrored(frame, cx - reach, cx + reach, cy - reach, cy + reach)
        self._source_centre = centre - (cx - reach, cy - reach)
        self._turned, self._halved = {}, {}
        self._poses = {frame_index: (float(centre[0]), float(centre[1]), 0.0, 1.0)}
        self.latest = frame_index
        self._centre, self._angle, self._velocity = centre.copy(), 0.0, np.zeros(2)
        # Frames since the body was last found, and the gap to its next wide search.
        self._missing, self._refind_gap = 0, 1

    def template(self, angle):
        """The body turned by ``angle`` degrees (counter-clockwise as seen,
        rounded to ANGLE_STEP): float32, shape (2 half + 1, 2 half + 1), the
        placed points' centre at its centre."""
        k = _angle_key(angle)
        if k not in self._turned:
            if len(self._turned) >= TEMPLATES_KEPT:
                # A body that turned far: the angles it left behind go (memory
                # stays bounded however large the body).
                self._turned.clear()
                self._halved.clear()
            side = 2 * self.half + 1
            m = cv2.getRotationMatrix2D(tuple(map(float, self._source_centre)),
                                        k * ANGLE_STEP, 1.0)
            m[:, 2] += self.half - self._source_centre
            self._turned[k] = cv2.warpAffine(self._source, m, (side, side),
                                             flags=cv2.INTER_LINEAR,
                                             borderMode=cv2.BORDER_REFLECT_101)
        return self._turned[k]

    def follow(self, frame, frame_index):
        """Find the body in ``frame`` (H, W) and record its pose there.

        Searched within BODY_REACH px of where its motion puts it, at the
        angles within TURN_PER_FRAME of the last; a body not found there
        (best NCC below BODY_SURE) is searched at every REFIND_STEP degrees
        within twice that reach, one frame, two, four... after it was last
        found. Until it is found again its poses are unsure."""
        self.latest = frame_index
        guess = self._centre + self._velocity
        steps = int(round(TURN_PER_FRAME / ANGLE_STEP))
        near = self._angle + ANGLE_STEP * np.arange(-steps, steps + 1)
        score, centre, angle = self._search(frame, guess, BODY_REACH, near)
        if score < BODY_SURE:
            self._missing += 1
            if self._missing >= self._refind_gap:
                self._refind_gap *= 2
                score, centre, angle = self._search(
                    frame, guess, 2 * BODY_REACH, np.arange(0.0, 360.0, REFIND_STEP))
        if score < BODY_SURE:
            # Not found: unsure, left where it was last found.
            self._poses[frame_index] = (float(guess[0]), float(guess[1]), self._angle, score)
            self._velocity = np.zeros(2)
            return
        if self._missing:
            self._velocity = np.zeros(2)
        else:
            self._velocity = 0.5 * self._velocity + 0.5 * (centre - self._centre)
        self._missing, self._refind_gap = 0, 1
        self._centre, self._angle = centre, angle
        self._poses[frame_index] = (float(centre[0]), float(centre[1]), angle, score)

    def _search(self, frame, guess, reach, angles):
        """The best (NCC, centre (x, y), angle) of the template at ``angles``
        within ``reach`` px of (x, y) ``guess`` (NCC -2 where the template does
        not fit the frame).

        Coarse to fine: the box and the templates halved (``cv2.pyrDown``)
        find the angle and the place to a pixel or two; the whole templates
        at that angle and its two neighbours then settle both within
        COARSE_SLACK px. A large body costs a few per cent of what matching
        it whole at every angle would."""
        side = 2 * self.half + 1
        height, width = frame.shape
        reach = min(reach, (width - side) // 2, (height - side) // 2)
        if reach < 0:
            return -2.0, guess, self._angle
        x0 = min(max(int(round(guess[0])) - self.half - reach, 0), width - side - 2 * reach)
        y0 = min(max(int(round(guess[1])) - self.half - reach, 0), height - side - 2 * reach)
        box = np.ascontiguousarray(frame[y0:y0 + side + 2 * reach, x0:x0 + side + 2 * reach],
                                   dtype=np.float32)
        coarse_box = cv2.pyrDown(box)
        coarse = (-2.0, 0, 0, self._angle)
        for angle in angles.tolist():
            score, ix, iy = _best(ncc_scores(coarse_box, (self._coarse(angle),), self._ncc_map))
            if score > coarse[0]:
                coarse = (score, 2 * ix, 2 * iy, angle)
        if coarse[0] <= -2.0:
            return -2.0, guess, self._angle
        _, cx, cy, angle = coarse
        # The whole templates, within COARSE_SLACK px of the coarse place: a
        # few positions of a large template, where the compiled NCC at those
        # centres costs a third of matchTemplate's transforms.
        fx0, fy0 = max(cx - COARSE_SLACK, 0), max(cy - COARSE_SLACK, 0)
        fx1, fy1 = min(cx + COARSE_SLACK, 2 * reach), min(cy + COARSE_SLACK, 2 * reach)
        cols, rows = np.meshgrid(np.arange(fx0, fx1 + 1), np.arange(fy0, fy1 + 1))
        centres = np.stack([cols.ravel(), rows.ravel()], axis=1) + self.half
        best = (-2.0, guess, self._angle)
        for turn in (angle - ANGLE_STEP, angle, angle + ANGLE_STEP):
            scores = self._phi(self.template(turn).astype(np.float64), box, centres)
            score, ix, iy = _best(scores.reshape(cols.shape))
            if score > best[0]:
                best = (score, np.array([x0 + fx0 + ix + self.half,
                                                y0 + fy0 + iy + self.half], dtype=np.float64),
                        turn)
        return best

    def _coarse(self, angle):
        """:meth:`template` halved (``cv2.pyrDown``)."""
        k = _angle_key(angle)
        if k not in self._halved:
            self._halved[k] = cv2.pyrDown(self.template(angle))
        return self._halved[k]

    def pose(self, frame_index):
        """(x, y, angle, score) in frame ``frame_index``, or None where it is
        not kept (:meth:`forget`) or the body was not followed there."""
        return self._poses.get(frame_index)

    def forget(self, keep):
        """Drop the poses of frames other than the latest and those in ``keep``."""
        if len(self._poses) > len(keep) + 1:
            self._poses = {k: v for k, v in self._poses.items()
                           if k == self.latest or k in keep}

    def turn(self, since):
        """How far (degrees, counter-clockwise as seen) the body turned from frame
        ``since`` to the latest; None where either pose is unknown or unsure."""
        a, b = self.pose(since), self.pose(self.latest)
        if a is None or b is None or not (a[3] >= BODY_SURE and b[3] >= BODY_SURE):
            return None
        return b[2] - a[2]

    def where(self, since, point):
        """Where the (x, y) ``point`` of frame ``since`` lies in the latest frame
        when it moved with the body; None where either pose is unknown or unsure."""
        turn = self.turn(since)
        if turn is None:
            return None
        a, b = self.pose(since), self.pose(self.latest)
        offset = np.asarray(point, dtype=np.float64) - (a[0], a[1])
        return np.array([b[0], b[1]]) + turn_matrix(turn) @ offset


class Bodies:
    """The bodies of a run's groups and what they do to their members.

    Parameters
    ----------
    groups : tuple of tuple of str
        ``Params.groups``.
    names : tuple of str
    params : Params
        ``body_size`` and the window's half-sizes u, v.
    points : fantrack.tracking.pointstate.PointStates
    history : fantrack.tracking.history.History
        For where each member was placed.
    matcher : fantrack.matching.engines.Matcher
        Cuts a moved member's template; its NCC matches the bodies.

    Examples
    --------
    A tracker given groups holds them (``Params.body_size`` > 0):

    >>> from fantrack import Params, Tracker, synthetic
    >>> seq = synthetic.turning_body(length=30, seed=1, turn=60.0)
    >>> tracker = Tracker(Params(groups=(seq.names,)), names=seq.names)
    >>> _ = tracker.start(seq.frames[:3], seq.points[:3])
    >>> for frame in seq.frames[3:]:
    ...     _ = tracker.update(frame)
    >>> bodies = tracker._bodies
    >>> bodies.of(0).turn(2)                  # degrees since frame 2: 60 * 27 / 29
    56.0
    >>> bool(np.hypot(*(bodies.prediction(0) - seq.points[-1, 0])) < 2)
    True
    """

    def __init__(self, groups, names, params, points, history, matcher):
        self._groups = group_members(groups, names)
        self._of = np.full(len(names), -1, dtype=np.intp)
        for b, members in enumerate(self._groups):
            self._of[members] = b
        self._grouped = np.flatnonzero(self._of >= 0)
        self._bodies = [None] * len(self._groups)
        self._params, self._points, self._history = params, points, history
        self._matcher = matcher
        self._placed = {}

    def start(self, frame, placed, fits, frame_index):
        """Bodies from the (J, 2) ``placed`` points in ``frame`` (as given);
        a group none of whose points ``fit`` has none."""
        for b, members in enumerate(self._groups):
            members = members[fits[members]]
            self._bodies[b] = Body(frame, placed[members], frame_index,
                                   self._params.body_size, self._matcher.phi,
                                   self._matcher.ncc_map) if len(members) else None

    def of(self, j):
        """Point j's body, or None."""
        b = self._of[j]
        return None if b < 0 else self._bodies[b]

    def follow(self, frame, frame_index):
        """Every body found in ``frame`` (H, W, as given); members whose body
        turned REFERENCE_TURN degrees from their references' angle get their
        anchor and references turned anew."""
        pts, p = self._points, self._params
        self._placed = {}
        for members, body in zip(self._groups, self._bodies):
            if body is not None:
                body.follow(frame, frame_index)
                body.forget(set(pts.placed_at[members].tolist()))
        for j in self._grouped.tolist():
            body = self.of(j)
            turn = None if body is None else body.turn(int(pts.placed_at[j]))
            if turn is not None and abs(turn - pts.turn[j]) >= REFERENCE_TURN:
                pts.turned(j, turn, turned_bank(pts.context(j)[0], turn, p.u, p.v))

    def prediction(self, j):
        """Where point j's body puts it in the latest frame: its position where
        it was last placed, moved with the body since; None where it has no
        body, no position there, or an unsure pose then or now."""
        body = self.of(j)
        if body is None:
            return None
        since = int(self._points.placed_at[j])
        then = self._placed_positions(since)[j]
        if not np.isfinite(then).all():
            return None
        return body.where(since, then)

    def _placed_positions(self, since):
        """Frame ``since``'s reported positions (J, 2), read once per frame
        followed: every member's prediction, several times a frame (doubt,
        hold), reads the frame it was placed in, and a settled frame comes
        back as a fresh copy each time."""
        found = self._placed.get(since)
        if found is None:
            found = self._placed[since] = self._history.frame(since).reported
        return found

    def hold(self, frames, record):
        """Matched members in ``record`` further than HOLD_FROM px from their
        body's prediction move to the nearest place to it that matches their
        references within HOLD_MARGIN of the best around
        (``fantrack.tracking.reacquire.nearest_alike``), unless that is where they
        are; those moved stay TRACKED, matched on from the window there, their
        likeness unmeasured (NaN: the confidence
        ``fantrack.method.confidence.UNMEASURED``).

        Parameters
        ----------
        frames : fantrack.tracking.frame_pair.FramePair
            Its ``current`` (the frame as matched, whole: presmoothed where
            the run is) is made only when a member is that far.
        record : fantrack.tracking.history.FrameRecord
            This frame's record, changed in place.
        """
        pts = self._points
        for j in self._grouped.tolist():
            if record.status[j] not in (Status.TRACKED, Status.CORRECTED):
                continue
            predicted = self.prediction(j)
            if predicted is None:
                continue
            distance = float(np.hypot(*(record.tracked[j] - predicted)))
            if not distance > HOLD_FROM:
                continue
            frame = frames.current
            found = nearest_alike(frame, pts.references[j], predicted,
                                  int(math.ceil(distance)) + HOLD_REACH, HOLD_MARGIN,
                                  self._matcher.ncc_map)
            if found is None:
                continue
            point, _ = found
            if np.hypot(*(point - record.tracked[j])) < 0.5:
                continue                    # its own match is the place: it stands
            record.tracked[j] = record.reported[j] = point
            # Moved by the body, not by its own match: the confidence model's
            # evidence was not measured there (even odds; on the fly clip
            # 45% of the positions moved are within 4 px).
            record.reference_phi[j] = np.nan
            pts.templates[j] = self._matcher.cut(frame, point)[0]
