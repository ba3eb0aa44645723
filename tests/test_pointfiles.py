import json

import numpy as np
import pytest

from fantrack.io.pointfiles import read_keyframes, read_points, write_points_json


def _write(path, text):
    path.write_text(text)
    return path


def test_csv_frame_zero(tmp_path):
    p = _write(tmp_path / "p.csv", "frame,point,x,y\n0,knee,10.5,20\n0,ankle,30,40.25\n")
    init, names = read_points(p)
    assert names == ("knee", "ankle") and init.shape == (2, 2)
    assert init.tolist() == [[10.5, 20.0], [30.0, 40.25]]


def test_csv_three_frames_and_extra_columns(tmp_path):
    rows = ["frame,point,x,y,status,phi,score"]
    for f in range(5):
        for n, x in (("a", 10), ("b", 50)):
            rows.append(f"{f},{n},{x + f},{20 + f},tracked,0.9,0.8")
    init, names = read_points(_write(tmp_path / "p.csv", "\n".join(rows) + "\n"))
    assert names == ("a", "b") and init.shape == (3, 2, 2)
    assert init[2].tolist() == [[12.0, 22.0], [52.0, 22.0]]


def test_csv_with_a_point_missing_in_frame_one_starts_from_frame_zero(tmp_path):
    text = "frame,point,x,y\n0,a,1,2\n1,a,2,3\n2,a,3,4\n0,b,5,6\n1,b,,\n2,b,7,8\n"
    path = _write(tmp_path / "p.csv", text)
    init, names = read_points(path)
    assert init.shape == (2, 2) and init.tolist() == [[1, 2], [5, 6]]
    # Its positions in frames 1 and 2 are placements there.
    keyframes = read_keyframes(path)
    assert sorted(keyframes) == [1, 2]
    assert keyframes[1].tolist()[0] == [2, 3] and np.isnan(keyframes[1][1]).all()
    assert keyframes[2].tolist() == [[3, 4], [7, 8]]


def test_a_runs_points_csv_gives_its_placements_only(tmp_path):
    rows = ["frame,point,x,y,status"]
    for f in range(6):
        rows.append(f"{f},a,{10 + f},20,{'manual' if f in (0, 4) else 'tracked'}")
    rows.append("5,b,1,1,")                                     # no status: placed
    rows += ["0,b,50,60,manual"]
    keyframes = read_keyframes(_write(tmp_path / "p.csv", "\n".join(rows) + "\n"))
    assert sorted(keyframes) == [4, 5]          # (frames 1-2, tracked, start the run)
    assert keyframes[4][0].tolist() == [14, 20] and np.isnan(keyframes[4][1]).all()
    assert keyframes[5][1].tolist() == [1, 1] and np.isnan(keyframes[5][0]).all()


def test_json_both_forms_and_round_trip(tmp_path):
    p = _write(tmp_path / "p.json", json.dumps({"head": [100, 50], "hip": [[90, 120]]}))
    init, names = read_points(p)
    assert names == ("head", "hip") and init.tolist() == [[100, 50], [90, 120]]
    three = np.arange(12, dtype=float).reshape(3, 2, 2) + 10
    write_points_json(tmp_path / "q.json", three, ("a", "b"))
    back, names = read_points(tmp_path / "q.json")
    assert names == ("a", "b") and np.array_equal(back, three)


@pytest.mark.parametrize("name, text, match", [
    ("p.csv", "frame,name,x,y\n0,a,1,2\n", "columns frame,point,x,y"),
    ("p.csv", "frame,point,x,y\nzero,a,1,2\n", "line 2: frame 'zero'"),
    ("p.csv", "frame,point,x,y\n0,a,one,2\n", "line 2"),
    ("p.csv", "frame,point,x,y\n0,a,inf,2\n", "not finite"),
    ("p.csv", "frame,point,x,y\n0,a,1,2\n1,b,3,4\n", "b have no position in frame 0"),
    ("p.csv", "frame,point,x,y\n", "no points"),
    ("p.json", "{not json", "not valid JSON"),
    ("p.json", "[1, 2]", "expected an object"),
    ("p.json", '{"a": [[1, 2], [3, 4]]}', "1 or 3"),
    ("p.json", '{"a": [[1, 2, 3]]}', "not an \\[x, y\\] pair"),
])
def test_bad_points_files(tmp_path, name, text, match):
    with pytest.raises(ValueError, match=match):
        read_points(_write(tmp_path / name, text))


def test_missing_points_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_points(tmp_path / "nope.csv")


def test_groups_come_from_a_group_column(tmp_path):
    from fantrack.io.pointfiles import read_groups
    path = tmp_path / "points.csv"
    path.write_text("frame,point,x,y,group\n0,head,10,20,fly1\n0,thorax,12,30,fly1\n"
                    "0,leg,15,35,fly2\n0,leg2,18,38,fly2\n0,wing,40,40,\n"
                    "1,head,11,20,fly1\n")
    assert read_groups(path) == (("head", "thorax"), ("leg", "leg2"))
    plain = tmp_path / "plain.csv"
    plain.write_text("frame,point,x,y\n0,head,10,20\n")
    assert read_groups(plain) == ()
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,point,x,y,group\n0,head,10,20,fly1\n1,head,11,20,fly2\n")
    with pytest.raises(ValueError, match=r"line 3: point 'head' is in group 'fly1' and 'fly2'"):
        read_groups(bad)


def test_links_come_from_a_link_column(tmp_path):
    from fantrack.io.pointfiles import read_links
    path = tmp_path / "p.csv"
    path.write_text("frame,point,x,y,link\n0,hip,10,20,knee\n0,knee,12,30,hip; ankle\n"
                    "0,ankle,40,40,\n1,knee,13,30,ankle\n")
    assert read_links(path) == (("hip", "knee"), ("knee", "ankle"))
    plain = tmp_path / "q.csv"
    plain.write_text("frame,point,x,y\n0,head,10,20\n")
    assert read_links(plain) == ()


def test_a_json_points_file_may_carry_groups_and_links(tmp_path):
    import json
    from fantrack.io.pointfiles import read_groups, read_links
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"points": {"hip": [10, 20], "knee": [[12, 30]], "ankle": [40, 40]},
                                "groups": [["hip", "knee", "ankle"]],
                                "links": [["hip", "knee"], ["knee", "ankle"]]}))
    init, names = read_points(path)
    assert names == ("hip", "knee", "ankle") and init.tolist() == [[10, 20], [12, 30], [40, 40]]
    assert read_groups(path) == (("hip", "knee", "ankle"),)
    assert read_links(path) == (("hip", "knee"), ("knee", "ankle"))
    # the plain form has neither
    plain = tmp_path / "q.json"
    plain.write_text(json.dumps({"hip": [10, 20]}))
    assert read_groups(plain) == () and read_links(plain) == ()
    bad = tmp_path / "r.json"
    bad.write_text(json.dumps({"points": {"hip": [10, 20]}, "skeleton": []}))
    with pytest.raises(ValueError, match="unknown key.*'skeleton'"):
        read_points(bad)
    bad.write_text(json.dumps({"points": {"hip": [10, 20]}, "links": [["hip"]]}))
    with pytest.raises(ValueError, match="links must be"):
        read_links(bad)


def test_a_point_given_twice_in_one_frame_is_refused_with_both_lines(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("frame,point,x,y\n0,head,10,20\n0,knee,30,40\n0,head,11,20\n")
    with pytest.raises(ValueError, match=r"line 4: point 'head' in frame 0 again \(first on line 2\)"):
        read_points(path)


@pytest.mark.parametrize("value", ["[true, 20]", "[[10, false]]", "[[1, 2], [true, 3], [4, 5]]"])
def test_json_booleans_are_not_coordinates(tmp_path, value):
    path = tmp_path / "p.json"
    path.write_text('{"head": %s}' % value)
    with pytest.raises(ValueError, match="not a pair of numbers"):
        read_points(path)
