"""A run's folder as a unit: every format written or skipped with a reason,
the old run or the new one (or a folder marked incomplete) after an
interruption, one writer at a time."""
import json

import numpy as np
import pytest

from fantrack import synthetic
from fantrack.cli import main
from fantrack.io.pointfiles import write_points_json


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A short runner as .npy, its seven joints as a start-points file."""
    d = tmp_path_factory.mktemp("clip")
    seq = synthetic.runner(length=8, seed=5, size=(160, 160), figure_height=80.0)
    np.save(d / "run.npy", seq.frames)
    write_points_json(d / "run.json", seq.points[:1], seq.names)
    return d, seq


def test_a_thousand_points_write_every_format(tmp_path, capsys):
    pytest.importorskip("tables")
    rng = np.random.default_rng(3)
    frames = np.stack([np.roll(synthetic_texture(rng), k, axis=1) for k in range(4)])
    np.save(tmp_path / "tex.npy", frames)
    xs, ys = np.meshgrid(np.linspace(20, 235, 40), np.linspace(20, 235, 30))
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)[None]       # 1,200 points
    write_points_json(tmp_path / "tex.json", points, [f"p{i}" for i in range(points.shape[1])])
    out = tmp_path / "out"
    code = main(["track", str(tmp_path / "tex.npy"), "--init", str(tmp_path / "tex.json"),
                 "--out", str(out), "--quiet", "--no-pictures"])
    assert code == 0, capsys.readouterr().err
    info = json.loads((out / "result.json").read_text())
    assert info["complete"] is True and len(info["points"]) == 1200
    assert "points_dlc.h5" in info["files"], info["not_written"]
    import pandas as pd
    df = pd.read_hdf(out / "points_dlc.h5", "df_with_missing")
    assert df.shape == (4, 3600)
    assert np.allclose(df.iloc[0].to_numpy().reshape(-1, 3)[:, :2], points[0])


def synthetic_texture(rng, size=256):
    import cv2
    return cv2.GaussianBlur(rng.uniform(0, 255, (size, size)), (0, 0), 2.0).astype(np.uint8)


def test_a_format_that_fails_is_named_and_loses_no_other_file(clip, tmp_path, monkeypatch):
    d, seq = clip
    pytest.importorskip("h5py")
    from fantrack.io import ecosystem

    def broken(*args, **kwargs):
        raise RuntimeError("disk quota exceeded\nsecond line")
    monkeypatch.setattr(ecosystem, "write_sleap_analysis_h5", broken)
    out = tmp_path / "out"
    assert main(["track", str(d / "run.npy"), "--init", str(d / "run.json"), "--out", str(out),
                 "--quiet", "--no-pictures"]) == 0
    info = json.loads((out / "result.json").read_text())
    assert info["not_written"]["points.analysis.h5"] == \
        "could not be written: RuntimeError: disk quota exceeded"
    assert "points.analysis.h5" not in info["files"]
    assert all((out / name).is_file() for name in info["files"])
    assert {"points.csv", "result.npz", "kinematics.csv"} <= set(info["files"])


def test_the_closing_lines_name_what_was_not_written(clip, tmp_path, monkeypatch, capsys):
    d, seq = clip
    from fantrack.io import ecosystem
    monkeypatch.setattr(ecosystem, "missing_libraries",
                        lambda name: ["pynwb"] if name == "points.nwb" else [])
    assert main(["track", str(d / "run.npy"), "--init", str(d / "run.json"),
                 "--out", str(tmp_path / "out"), "--no-pictures"]) == 0
    text = capsys.readouterr().out
    assert 'not written: points.nwb: needs pynwb: pip install "fantrack[nwb]"' in text
