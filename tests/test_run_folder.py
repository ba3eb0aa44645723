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
    assert main(["demo", "--frames", "5", "--out", str(tmp_path / "demo"), "--no-pictures"]) == 0
    assert 'not written: points.nwb: needs pynwb' in capsys.readouterr().out


def _track(d, out, init="run.json", *more):
    return main(["track", str(d / "run.npy"), "--init", str(d / init), "--out", str(out),
                 "--quiet", "--no-pictures", *map(str, more)])


def _ctrl_c_during(monkeypatch, module, name):
    """Press Ctrl-C (a real SIGINT to this process) while ``module.name`` runs."""
    import os
    import signal
    real = getattr(module, name)

    def pressed(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)
    monkeypatch.setattr(module, name, pressed)


@pytest.mark.parametrize("where", ["write_dlc_csv", "write_kinematics_csv"])
def test_ctrl_c_while_a_finished_run_is_written_keeps_it_whole(clip, tmp_path, monkeypatch,
                                                                capsys, where):
    d, seq = clip
    out = tmp_path / "out"
    assert _track(d, out) == 0                                     # an earlier run: 7 points
    one = tmp_path / "one.json"
    one.write_text(json.dumps({"head": seq.points[0, 0].tolist()}))
    from fantrack.io import export
    _ctrl_c_during(monkeypatch, export, where)
    assert _track(d, out, one) == 130
    info = json.loads((out / "result.json").read_text())
    # this run's record, marked incomplete, beside this run's files, each whole
    assert info["complete"] is False and info["points"] == ["head"]
    assert info["frames_done"] == 8 and "interrupted" in info["stopped_by"]
    from fantrack.result import Result
    assert Result.load(out / "result.npz")[0].names == ("head",)
    assert {r.split(",")[1] for r in (out / "points.csv").read_text().splitlines()[1:]} == {"head"}
    assert all((out / f).is_file() for f in info["files"])
    assert "every file written is complete" in capsys.readouterr().err


def test_a_folder_killed_while_rewritten_is_marked_incomplete(clip, tmp_path, monkeypatch):
    d, seq = clip
    out = tmp_path / "out"
    assert _track(d, out) == 0
    from fantrack.io import export

    def killed(*args, **kwargs):          # the process dies here: nothing runs after
        info = json.loads((out / "result.json").read_text())
        assert info["complete"] is False and "points.csv" in info["files"]
        raise SystemExit(137)
    monkeypatch.setattr(export, "write_kinematics_csv", killed)
    with pytest.raises(SystemExit):
        _track(d, out, "run.json", "--threshold", 0.6)
    assert json.loads((out / "result.json").read_text())["complete"] is False


def test_a_second_run_into_a_busy_folder_is_refused(clip, tmp_path, capsys):
    d, seq = clip
    out = tmp_path / "out"
    out.mkdir()
    from fantrack.io.run_folder import locked
    work = out / ".points-abc.part.csv"       # the first run's file in progress
    work.write_text("x")
    with locked(out):
        assert _track(d, out) == 2
        err = capsys.readouterr().err
        assert "another fantrack (process" in err and "is writing into this folder" in err
        assert work.exists() and not (out / "result.json").exists()
        assert main(["demo", "--frames", "5", "--out", str(out), "--quiet"]) == 2
    assert _track(d, out) == 0                                     # free again
    assert json.loads((out / "result.json").read_text())["complete"] is True


# ------------------------------------------------------------- small ones
def test_plot_of_a_truncated_result_says_so_in_one_line(clip, tmp_path, capsys):
    d, seq = clip
    out = tmp_path / "out"
    assert _track(d, out) == 0
    whole = (out / "result.npz").read_bytes()
    (out / "result.npz").write_bytes(whole[: len(whole) // 2])
    assert main(["plot", str(out), "--no-pictures"]) == 2
    err = capsys.readouterr().err
    assert "is not a fantrack result file, or is damaged" in err and "Traceback" not in err


def test_plot_with_a_too_short_video_leaves_no_overlay(clip, tmp_path, capsys):
    d, seq = clip
    out = tmp_path / "out"
    assert _track(d, out) == 0
    info = json.loads((out / "result.json").read_text())
    for key in ("frame_size", "first_frame_signature", "frames_seen"):   # a run that has none
        del info[key]
    (out / "result.json").write_text(json.dumps(info))
    np.save(tmp_path / "one.npy", seq.frames[:1])
    assert main(["plot", str(out), "--video", str(tmp_path / "one.npy")]) == 2
    assert "the frames end before frame" in capsys.readouterr().err
    assert not (out / "overlay.mp4").exists()
    assert not list(out.glob(".overlay*"))


def _statuses(path, point):
    import csv
    return {int(r["frame"]): (r["status"], r["x"], r["y"]) for r in csv.DictReader(open(path))
            if r["point"] == point}


def test_start_points_on_frames_0_and_2_only_place_the_point_in_frame_2(clip, tmp_path, capsys):
    d, seq = clip
    init = tmp_path / "init.csv"
    init.write_text("frame,point,x,y\n0,head,40,50\n2,head,41,52\n0,knee,60,70\n")
    code = main(["track", str(d / "run.npy"), "--init", str(init), "--out",
                 str(tmp_path / "out"), "--quiet", "--no-pictures"])
    assert code == 0
    assert "not used" not in capsys.readouterr().err
    head = _statuses(tmp_path / "out" / "points.csv", "head")
    assert head[2] == ("manual", "41.0", "52.0") and head[1][0] != "manual"


def test_start_points_after_frame_2_are_keyframes(clip, tmp_path, capsys):
    d, seq = clip
    init = tmp_path / "init.csv"
    x, y = seq.points[5, 0]
    init.write_text(f"frame,point,x,y\n0,head,{seq.points[0, 0, 0]},{seq.points[0, 0, 1]}\n"
                    f"5,head,{x},{y}\n")
    assert main(["track", str(d / "run.npy"), "--init", str(init), "--out",
                 str(tmp_path / "out"), "--quiet", "--no-pictures"]) == 0
    head = _statuses(tmp_path / "out" / "points.csv", "head")
    assert head[5][0] == "manual" and (float(head[5][1]), float(head[5][2])) == (x, y)
    # A run's own points.csv places again only what was placed in it.
    again = tmp_path / "again"
    assert main(["track", str(d / "run.npy"), "--init", str(tmp_path / "out" / "points.csv"),
                 "--out", str(again), "--quiet", "--no-pictures"]) == 0
    statuses = {t: s for t, (s, _, _) in _statuses(again / "points.csv", "head").items()}
    assert [t for t, s in statuses.items() if s == "manual"] == [0, 1, 2, 5]   # (it starts from 0-2)


@pytest.mark.parametrize("command", ["track", "demo", "batch", "plot"])
def test_an_empty_out_is_refused(clip, tmp_path, capsys, monkeypatch, command):
    d, seq = clip
    monkeypatch.chdir(tmp_path)
    argv = {"track": ["track", str(d / "run.npy"), "--init", str(d / "run.json")],
            "demo": ["demo"], "batch": ["batch", str(d / "run.npy")],
            "plot": ["plot", str(d)]}[command]
    with pytest.raises(SystemExit) as stop:
        main(argv + ["--out", ""])
    assert stop.value.code == 2
    assert "--out: an empty path" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_frame_rate_too_low_is_refused_before_tracking(clip, tmp_path, capsys):
    d, seq = clip
    out = tmp_path / "out"
    assert _track(d, out, "run.json", "--fps", "1e-300", "--cutoff", "auto") == 2
    assert "fps=1e-300 is less than 1e-06 frames per second" in capsys.readouterr().err
    assert not out.exists()


def test_another_video_for_a_run_is_refused(clip, tmp_path, capsys):
    d, seq = clip
    out = tmp_path / "out"
    assert _track(d, out) == 0
    from fantrack._validation import InputError
    from fantrack.review.files import read_run
    np.save(tmp_path / "big.npy", np.zeros((8, 320, 320), np.uint8))
    np.save(tmp_path / "short.npy", seq.frames[:4])
    np.save(tmp_path / "other.npy", 255 - seq.frames)          # same size, other pictures
    np.save(tmp_path / "copy.npy", seq.frames)
    for name, why in (("big", "frames of 320x320, but the run tracked frames of 160x160"),
                      ("short", "4 frames, but the run tracked 8"),
                      ("other", "its first frame differs from the run's")):
        with pytest.raises(InputError, match=why):
            read_run(str(out), str(tmp_path / f"{name}.npy"))
        assert main(["plot", str(out), "--video", str(tmp_path / f"{name}.npy")]) == 2
        assert why in capsys.readouterr().err
        assert not (out / "overlay.mp4").exists()
    assert read_run(str(out), str(tmp_path / "copy.npy"))[2] == str(tmp_path / "copy.npy")
    assert main(["plot", str(out), "--video", str(tmp_path / "copy.npy")]) == 0
    assert (out / "overlay.mp4").is_file()


def test_a_second_ctrl_c_during_the_partial_save_still_saves_it(clip, tmp_path, monkeypatch,
                                                               capsys):
    d, seq = clip
    import fantrack.progress
    from fantrack.io import export
    original = fantrack.progress.Progress.__call__

    def interrupted(self, frames_done):
        if frames_done == 5:
            raise KeyboardInterrupt                    # the first Ctrl-C, while tracking
        original(self, frames_done)
    monkeypatch.setattr(fantrack.progress.Progress, "__call__", interrupted)
    _ctrl_c_during(monkeypatch, export, "write_dlc_csv")    # the second, while saving
    out = tmp_path / "out"
    assert _track(d, out) == 130
    info = json.loads((out / "result.json").read_text())
    assert info["complete"] is False and info["frames_done"] == 5
    assert all((out / f).is_file() for f in info["files"])
    assert {"points.csv", "result.npz", "points_dlc.csv", "kinematics.csv"} <= set(info["files"])
    from fantrack.result import Result
    assert Result.load(out / "result.npz")[0].n_frames == 5
    assert "every file written is complete" in capsys.readouterr().err
