"""A frame of reference on the image: a scale bar, an origin and an x axis
give kinematics in mm in the lab's axes, from the command line and kept with
the run."""
import csv
import json
import math

import numpy as np
import pytest

from fantrack import synthetic
from fantrack.cli import main
from fantrack.io.calibration import Calibration
from fantrack.io.pointfiles import write_points_json
from fantrack.result import Result


def test_the_lab_frame_by_hand():
    # 200 px = 50 mm; origin (100, 300); x axis straight down the image (90 degrees)
    cal = Calibration.of(scale_bar=((0, 0), (120, 160), 50.0), origin=(100, 300),
                         x_axis=((100, 300), (100, 400)))
    assert cal.mm_per_px == 0.25 and cal.x_axis == pytest.approx(math.pi / 2)
    # 40 px below the origin and 80 px to its right: lab x = 40 px along the axis, and
    # a quarter turn anticlockwise of down is right, so lab y = 80 px
    assert cal.to_lab(np.array([[180.0, 340.0]])) == pytest.approx(np.array([[10.0, 20.0]]))
    assert np.isnan(cal.to_lab(np.array([[np.nan, 1.0]]))).all()
    assert Calibration.from_dict(cal.as_dict()).to_lab([[180.0, 340.0]]) == \
        pytest.approx(np.array([[10.0, 20.0]]))


@pytest.mark.parametrize("kwargs, message", [
    ({"scale_bar": ((0, 0), (0.5, 0), 10.0)}, "at least 1 px apart"),
    ({"scale_bar": ((0, 0), (10, 0), -1.0)}, "must be a positive number of mm"),
    ({"origin": (np.nan, 1)}, "is not finite"),
    ({"x_axis": ((5, 5), (5, 5))}, "at least 1 px apart"),
])
def test_a_calibration_that_cannot_be_used_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Calibration.of(**kwargs)


@pytest.fixture()
def clip(tmp_path):
    seq = synthetic.runner(length=12, seed=7, size=(200, 200), figure_height=90.0)
    np.save(tmp_path / "run.npy", seq.frames)
    write_points_json(tmp_path / "run.json", seq.points[:1], seq.names)
    return tmp_path, seq


def _columns(path):
    rows = list(csv.DictReader(open(path)))
    return rows[0].keys(), rows


def test_track_with_a_scale_bar_origin_and_axis_gives_mm_in_the_lab_frame(clip):
    d, seq = clip
    out = d / "out"
    assert main(["track", str(d / "run.npy"), "--init", str(d / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures", "--fps", "500", "--scale-bar", "0,0,100,0,20",
                 "--origin", "100,150", "--x-axis", "0,150,10,150"]) == 0
    info = json.loads((out / "result.json").read_text())
    assert info["calibration"] == {"mm_per_px": 0.2, "origin_px": [100.0, 150.0],
                                   "x_axis_deg": 0.0}
    header, rows = _columns(out / "kinematics.csv")
    assert "head_x[mm]" in header and "head_speed[mm/s]" in header
    result, _ = Result.load(out / "result.npz")
    x, y = result.points[5, 0]
    assert float(rows[5]["head_x[mm]"]) == pytest.approx((x - 100) * 0.2)
    assert float(rows[5]["head_y[mm]"]) == pytest.approx((150 - y) * 0.2)     # y up
    # the run keeps it: plot redraws the kinematics the same without the options
    before = (out / "kinematics.csv").read_text()
    (out / "kinematics.csv").unlink()
    assert main(["plot", str(out), "--no-pictures"]) == 0
    assert (out / "kinematics.csv").read_text() == before


@pytest.mark.parametrize("argv, message", [
    (["--scale", "0.001", "--scale-bar", "0,0,100,0,20"], "give one scale, not both"),
    (["--origin", "1,2,3"], "give 2 numbers separated by commas"),
    (["--scale-bar", "0,0,0,0,20"], "at least 1 px apart"),
])
def test_bad_calibration_options_are_one_line(clip, capsys, argv, message):
    d, seq = clip
    with pytest.raises(SystemExit) if "1,2,3" in argv else _nothing():
        code = main(["track", str(d / "run.npy"), "--init", str(d / "run.json"),
                     "--out", str(d / "out"), "--quiet", "--fps", "500", *argv])
        assert code == 2
    assert message in capsys.readouterr().err
    assert not (d / "out").exists()


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
