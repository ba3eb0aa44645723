"""Hand-placed starting points from files: the long CSV format or JSON.

CSV: columns ``frame,point,x,y`` (more columns, such as a result's
``status,phi,score``, are ignored), so a run's ``points.csv`` starts another
run. JSON: ``{"point name": [[x, y], ...]}`` with one pair (frame 0) or three
(frames 0-2) per point, or ``{"point name": [x, y]}``; or that object as
``"points"`` beside ``"groups"`` (lists of names) and ``"links"`` (pairs of names).

A CSV may name each point's group in a ``group`` column (points that belong
together, ``Params.groups``) and the points it is joined to in a ``link``
column (names separated by ``;``, ``Params.links``); :func:`read_groups` and
:func:`read_links` read them.
"""
from __future__ import annotations

import csv
import json
import math
import os

import numpy as np

from fantrack._atomic import atomic_open

__all__ = ["read_points", "read_keyframes", "read_groups", "read_links", "write_points_json"]


def read_points(path):
    """Read starting points.

    Returns
    -------
    init : ndarray, shape (J, 2) or (3, J, 2)
        (x, y) per point in frame 0, or in frames 0-2 when every point has a
        position in each of them.
    names : tuple of str
        Point names in file order.

    Raises
    ------
    ValueError
        Naming the file, the line or point, and what is wrong.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "points.csv")
    >>> _ = open(path, "w").write("frame,point,x,y\\n0,head,10,20\\n0,knee,30.5,40\\n")
    >>> init, names = read_points(path)
    >>> init.tolist(), names
    ([[10.0, 20.0], [30.5, 40.0]], ('head', 'knee'))
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"points file {path!r} does not exist")
    if path.lower().endswith(".json"):
        per_point = _read_json(path)
    else:
        per_point = _read_csv(path)
    if not per_point:
        raise ValueError(f"{path}: no points found")
    names = tuple(per_point)
    missing = [n for n, frames in per_point.items() if 0 not in frames]
    if missing:
        raise ValueError(f"{path}: point(s) {', '.join(missing)} have no position in frame 0")
    if _start_frames(per_point) == 3:
        init = np.array([[per_point[n][f] for n in names] for f in (0, 1, 2)], dtype=np.float64)
    else:
        init = np.array([per_point[n][0] for n in names], dtype=np.float64)
    return init, names


def read_keyframes(path):
    """Placements after the start frames in a points CSV: the rows on later
    frames (or on frames 1-2 where the run starts from frame 0 alone) whose
    ``status`` is ``manual`` or not given. A run's own points.csv so gives
    the placements of that run (its start and a person's corrections), not
    every position it tracked.

    Returns
    -------
    dict of int to ndarray of shape (J, 2)
        Frame index -> (x, y) per point in :func:`read_points`' order, NaN
        rows for the points not placed there; empty for a JSON file.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "points.csv")
    >>> _ = open(path, "w").write("frame,point,x,y\\n0,head,10,20\\n0,knee,30,40\\n"
    ...                           "99,knee,35,41\\n")
    >>> read_keyframes(path)[99].tolist()
    [[nan, nan], [35.0, 41.0]]
    """
    path = os.fspath(path)
    if path.lower().endswith(".json"):
        return {}
    placed = set()
    per_point = _read_csv(path, placed)
    names = tuple(per_point)
    first = _start_frames({n: [f for f in frames if f <= 2] for n, frames in per_point.items()})
    out = {}
    for j, name in enumerate(names):
        for frame, xy in per_point[name].items():
            if frame >= first and (name, frame) in placed:
                out.setdefault(frame, np.full((len(names), 2), np.nan))[j] = xy
    return dict(sorted(out.items()))


def _start_frames(per_point):
    """3 when every point has a position in each of frames 0-2, else 1."""
    return 3 if all(all(f in frames for f in (0, 1, 2)) for frames in per_point.values()) else 1


def read_groups(path):
    """Groups of points named in a points file: a CSV's ``group`` column, or
    a JSON file's ``"groups"``.

    Rows with an empty group belong to none; a point given two different
    groups is an error. A file without them has none.

    Returns
    -------
    tuple of tuple of str
        As ``Params.groups`` takes them, in file order.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "points.csv")
    >>> _ = open(path, "w").write("frame,point,x,y,group\\n0,head,10,20,fly1\\n"
    ...                           "0,thorax,12,30,fly1\\n0,wing,40,40,\\n")
    >>> read_groups(path)
    (('head', 'thorax'),)
    """
    path = os.fspath(path)
    if path.lower().endswith(".json"):
        return tuple(tuple(g) for g in _json_structure(path, "groups"))
    group_of = {}
    for line, name, group in _column(path, "group"):
        if group_of.setdefault(name, group) != group:
            raise ValueError(f"{path}, line {line}: point {name!r} is in group "
                             f"{group_of[name]!r} and {group!r}")
    groups = {}
    for name, group in group_of.items():
        groups.setdefault(group, []).append(name)
    return tuple(tuple(members) for members in groups.values())


def read_links(path):
    """Links (points joined by a segment) named in a points file: a CSV's
    ``link`` column, the names a point is joined to separated by ``;``, or a
    JSON file's ``"links"``. A pair named from both ends counts once.

    Returns
    -------
    tuple of tuple of str
        As ``Params.links`` takes them, in file order.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "points.csv")
    >>> _ = open(path, "w").write("frame,point,x,y,link\\n0,hip,10,20,knee\\n"
    ...                           "0,knee,12,30,hip;ankle\\n0,ankle,40,40,\\n")
    >>> read_links(path)
    (('hip', 'knee'), ('knee', 'ankle'))
    """
    path = os.fspath(path)
    if path.lower().endswith(".json"):
        pairs = _json_structure(path, "links")
        for pair in pairs:
            if not (isinstance(pair, list) and len(pair) == 2):
                raise ValueError(f"{path}: links must be [name, name] pairs, got {pair!r}")
        return tuple(tuple(pair) for pair in pairs)
    seen, links = set(), []
    for _, name, joined in _column(path, "link"):
        for other in (n.strip() for n in joined.split(";")):
            if other and frozenset((name, other)) not in seen:
                seen.add(frozenset((name, other)))
                links.append((name, other))
    return tuple(links)


def _column(path, column):
    """(line, point, value) for every row of a points CSV with a non-empty ``column``."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or column not in reader.fieldnames:
            return
        for line, row in enumerate(reader, start=2):
            name, value = (row["point"] or "").strip(), (row[column] or "").strip()
            if value:
                yield line, name, value


def _load_json(path):
    try:
        with open(path) as fh:
            data = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected an object {{"point name": [[x, y], ...]}}')
    return data


def _json_structure(path, key):
    """A JSON points file's ``"groups"`` or ``"links"``: a list of lists of names."""
    data = _load_json(path)
    if not isinstance(data.get("points"), dict):
        return []
    value = data.get(key, [])
    if not isinstance(value, list) or not all(
            isinstance(item, list) and all(isinstance(n, str) for n in item) for item in value):
        raise ValueError(f"{path}: {key!r} must be a list of lists of point names")
    return value


def _read_csv(path, placed=None):
    """point -> {frame: (x, y)} of a points CSV's frames 0-2; with a set
    ``placed`` given, of every frame, and ``placed`` gets the (point, frame)
    of the rows placed by a person (status ``manual`` or none)."""
    per_point, seen = {}, {}
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        needed = {"frame", "point", "x", "y"}
        if reader.fieldnames is None or not needed <= set(reader.fieldnames):
            raise ValueError(f"{path}: a points CSV needs the columns frame,point,x,y; "
                             f"found {reader.fieldnames}")
        for line, row in enumerate(reader, start=2):
            try:
                frame = int(row["frame"])
            except (TypeError, ValueError):
                raise ValueError(f"{path}, line {line}: frame {row['frame']!r} is not an "
                                 f"integer") from None
            name = (row["point"] or "").strip()
            if not name:
                raise ValueError(f"{path}, line {line}: empty point name")
            per_point.setdefault(name, {})
            if (name, frame) in seen:
                raise ValueError(f"{path}, line {line}: point {name!r} in frame {frame} again "
                                 f"(first on line {seen[name, frame]}); give each once")
            seen[name, frame] = line
            if (row["x"] or "").strip() == "" or (row["y"] or "").strip() == "":
                continue  # a frame without a position does not start a run
            if frame < 0:
                raise ValueError(f"{path}, line {line}: frame {frame} is before the first, 0")
            if placed is None and frame > 2:
                continue
            per_point[name][frame] = _pair(row["x"], row["y"], f"{path}, line {line}")
            if placed is not None and (row.get("status") or "").strip().lower() in ("", "manual"):
                placed.add((name, frame))
    return per_point


def _read_json(path):
    data = _load_json(path)
    if isinstance(data.get("points"), dict):
        unknown = sorted(set(data) - {"points", "groups", "links"})
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {', '.join(map(repr, unknown))} beside "
                             f"'points'; allowed: 'groups', 'links'")
        data = data["points"]
    per_point = {}
    for name, value in data.items():
        where = f"{path}, point {name!r}"
        if isinstance(value, (list, tuple)) and len(value) == 2 and \
                all(isinstance(v, (int, float)) for v in value):
            value = [value]
        if not isinstance(value, (list, tuple)) or len(value) not in (1, 3):
            raise ValueError(f"{where}: give [x, y] or a list of 1 or 3 [x, y] pairs")
        per_point[name] = {}
        for f, pair in enumerate(value):
            if not isinstance(pair, (list, tuple)) or len(pair) != 2:
                raise ValueError(f"{where}: entry {f} is not an [x, y] pair")
            per_point[name][f] = _pair(pair[0], pair[1], where)
    return per_point


def _pair(x, y, where):
    if isinstance(x, bool) or isinstance(y, bool):
        raise ValueError(f"{where}: ({x!r}, {y!r}) is not a pair of numbers")
    try:
        xy = (float(x), float(y))
    except (TypeError, ValueError):
        raise ValueError(f"{where}: ({x!r}, {y!r}) is not a pair of numbers") from None
    if not all(math.isfinite(v) for v in xy):
        raise ValueError(f"{where}: ({x!r}, {y!r}) is not finite")
    return xy


def write_points_json(path, init, names):
    """Write starting points as JSON (the inverse of :func:`read_points`).

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "points.json")
    >>> write_points_json(path, [(10.0, 20.0)], ("head",))
    >>> read_points(path)
    (array([[10., 20.]]), ('head',))
    """
    init = np.asarray(init, dtype=np.float64)
    frames = init if init.ndim == 3 else init[None]
    data = {name: [[float(x), float(y)] for x, y in frames[:, j]] for j, name in enumerate(names)}
    with atomic_open(path, "w") as fh:
        json.dump(data, fh, indent=1)
