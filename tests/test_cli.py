"""The command line: each input kind, each output file's content, round trips, bad input."""
import csv
import json
import pathlib
import subprocess
import sys

import cv2
import numpy as np
import pytest

import fantrack
from fantrack.review.flags import flagged
from fantrack import synthetic
from fantrack.cli import main
from fantrack.progress import Progress
from fantrack.result import Result
from scenes import write_mp4

from suite import DATA

# Real footage, where the benchmarks' data folder is (suite.DATA); skipped without it.
FLIES = DATA / "sleap_flies"


@pytest.fixture(scope="module")
def small_run():
    """A short synthetic runner and the API's result for it."""
    seq = synthetic.runner(length=14, seed=4, size=(256, 256), figure_height=110.0)
    result = fantrack.track(seq.frames, seq.points[:3], names=seq.names)
    return seq, result


def _init_json(tmp_path, seq):
    path = tmp_path / "init.json"
    path.write_text(json.dumps({n: seq.points[:3, j].tolist() for j, n in enumerate(seq.names)}))
    return path


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _read_points_csv(path):
    return list(csv.DictReader(open(path)))


# ----------------------------------------------------------------------- demo
def test_demo_writes_every_output_with_real_content(tmp_path, capsys):
    out = tmp_path / "demo"
    code, text, err = _run(capsys, "demo", "--frames", 20, "--out", out, "--quiet")
    assert code == 0, err
    lines = text.strip().splitlines()
    assert lines[0].split() == ["point", "<=2px", "<=4px", "median", "px"]
    assert [l.split()[0] for l in lines[1:]] == list(synthetic.JOINTS) + ["all"]
    seq = synthetic.runner(length=20, seed=0)

    rows = _read_points_csv(out / "points.csv")
    assert len(rows) == 20 * 7 and rows[0]["point"] == "head" and rows[0]["status"] == "manual"
    result, meta = Result.load(out / "result.npz")
    assert result.points.shape == (20, 7, 2) and meta["fps"] == 100.0
    assert float(rows[7 * 5 + 2]["x"]) == pytest.approx(result.points[5, 2, 0])
    assert np.allclose(result.points[:3], seq.points[:3])

    info = json.loads((out / "result.json").read_text())
    assert info["frames"] == 20 and info["points"] == list(synthetic.JOINTS)
    assert sum(info["status_counts"].values()) == 140 and info["status_counts"]["manual"] == 21
    # presmooth=None (auto) is recorded as what it chose: 0 on this clean sequence
    assert info["params"] == fantrack.Params(presmooth=0.0).to_dict() and info["fantrack_version"]
    assert set(info["files"]) == {p.name for p in out.iterdir()}

    dlc = list(csv.reader(open(out / "points_dlc.csv")))
    assert dlc[0][0] == "scorer" and dlc[1][1:4] == ["head"] * 3
    assert dlc[2][1:4] == ["x", "y", "likelihood"] and len(dlc) == 3 + 20
    assert float(dlc[3][3]) == 1.0                                    # manual frame
    assert float(dlc[3 + 5][1]) == pytest.approx(result.points[5, 0, 0])
    # the confidence, with the demo's round trips weighed in
    assert float(dlc[3 + 5][3]) == pytest.approx(result.checked_confidence[5, 0])
    assert np.isfinite(result.round_trip).any()

    kin = list(csv.DictReader(open(out / "kinematics.csv")))
    assert len(kin) == 20
    assert {"elbow_angle[deg]", "knee_angle[deg]", "hip_angle[deg]"} <= set(kin[0])
    p = result.points[:, 0]
    expected_speed = np.hypot(*(p[6] - p[4])) / 2 * 100.0                    # px/s at 100 fps
    assert float(kin[5]["head_speed[px/s]"]) == pytest.approx(expected_speed)
    assert kin[0]["head_speed[px/s]"] == ""                                  # no neighbour: a gap

    png = cv2.imread(str(out / "trajectories.png"))
    assert png is not None and png.shape[1] == 1200
    assert cv2.imread(str(out / "kinematics.png")) is not None
    cap = cv2.VideoCapture(str(out / "overlay.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 20
    assert not [p for p in out.iterdir() if p.name.startswith(".")]          # no temporaries


# ------------------------------------------------------------------ input kinds
def _same_result(a, b):
    assert a.names == b.names
    assert np.array_equal(a.points, b.points, equal_nan=True)
    assert np.array_equal(a.status, b.status)


def test_npy_folder_and_glob_inputs_give_the_api_result(tmp_path, capsys, small_run):
    seq, expected = small_run
    init = _init_json(tmp_path, seq)
    np.save(tmp_path / "frames.npy", seq.frames)
    folder = tmp_path / "frames"
    folder.mkdir()
    for t, f in enumerate(seq.frames):      # img1 .. img14: natural order, not img1, img10, ...
        cv2.imwrite(str(folder / f"img{t + 1}.png"), f)
    for name, source in (("npy", tmp_path / "frames.npy"), ("folder", folder),
                         ("glob", str(folder / "img*.png"))):
        out = tmp_path / name
        code, _, err = _run(capsys, "track", source, "--init", init, "--out", out, "--quiet",
                            "--no-pictures")
        assert code == 0, err
        got, _ = Result.load(out / "result.npz")
        _same_result(got, expected)


def test_video_input_with_fps_and_pictures(tmp_path, capsys, small_run):
    seq, _ = small_run
    video = tmp_path / "run.mp4"
    write_mp4(video, seq.frames, 100.0)
    out = tmp_path / "out"
    code, text, err = _run(capsys, "track", video, "--init", _init_json(tmp_path, seq),
                           "--out", out, "--scale", 0.01, "--cutoff", 20)
    assert code == 0, err
    assert "tracked 7 points through 14 frames" in text
    result, _ = Result.load(out / "result.npz")
    n_flagged = int(np.count_nonzero(flagged(result.status, result.confidence, result.points,
                                             result.disagreement, result.reference_phi,
                                             result.round_trip) != ""))
    assert (f"flagged for review: {n_flagged} of 98 point-frames" in text if n_flagged
            else "flagged for review: none of 98 point-frames" in text)
    info = json.loads((out / "result.json").read_text())
    assert info["fps"] == pytest.approx(100.0) and info["scale_m_per_px"] == 0.01
    assert info["cutoff_hz"] == 20
    kin = list(csv.DictReader(open(out / "kinematics.csv")))
    assert "head_speed[m/s]" in kin[0] and "head_acceleration[m/s^2]" in kin[0]
    result, _ = Result.load(out / "result.npz")
    # lossy compression, but the trunk is still followed
    err_head = np.hypot(*(result.points[3:, 0] - seq.points[3:, 0]).T)
    assert np.median(err_head) < 2.0


def test_output_csv_is_a_points_file_for_another_run(tmp_path, capsys, small_run):
    seq, expected = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    first, second = tmp_path / "a", tmp_path / "b"
    init = _init_json(tmp_path, seq)
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", init, "--out", first,
                "--quiet", "--no-pictures")[0] == 0
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", first / "points.csv",
                "--out", second, "--quiet", "--no-pictures")[0] == 0
    a, _ = Result.load(first / "result.npz")
    b, _ = Result.load(second / "result.npz")
    _same_result(a, b)


def _track_with_flags(tmp_path, capsys, seq, *flags):
    """``fantrack track`` of ``seq`` with ``flags``: the output folder."""
    np.save(tmp_path / "frames.npy", seq.frames)
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet", "--no-pictures",
                        *flags)
    assert code == 0, err
    return out


def test_parameters_are_flags(tmp_path, capsys, small_run):
    seq, _ = small_run
    out = _track_with_flags(tmp_path, capsys, seq,
                            "--u", 5, "--v", 6, "--lost-after", 3, "--policy", "stop",
                            "--subpixel", "off", "--w1", 0.2, "--w2", 0.2, "--w3", 0.6,
                            "--groups", "head, shoulder,hip ; knee,ankle",
                            "--links", "knee-ankle, hip-knee")
    params = json.loads((out / "result.json").read_text())["params"]
    assert (params["u"], params["v"], params["lost_after"], params["policy"]) == (5, 6, 3, "stop")
    assert (params["subpixel"], params["w3"]) == ("off", 0.6)
    assert params["groups"] == [["head", "shoulder", "hip"], ["knee", "ankle"]]
    result, _ = Result.load(out / "result.npz")
    assert result.params.groups == (("head", "shoulder", "hip"), ("knee", "ankle"))
    assert params["links"] == [["knee", "ankle"], ["hip", "knee"]]
    assert result.params.links == (("knee", "ankle"), ("hip", "knee"))
    # Without --groups, a points CSV's group column gives them.
    init = tmp_path / "init.csv"
    arm = ("shoulder", "elbow", "wrist")
    init.write_text("frame,point,x,y,group,link\n" + "".join(
        f"{t},{n},{float(x)!r},{float(y)!r},{'arm' if n in arm else ''},"
        f"{'shoulder' if n == 'elbow' else ''}\n"
        for t in range(3) for n, (x, y) in zip(seq.names, seq.points[t])))
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", init, "--out", out,
                "--quiet", "--no-pictures")[0] == 0
    params = json.loads((out / "result.json").read_text())["params"]
    assert params["groups"] == [["shoulder", "elbow", "wrist"]]
    assert params["links"] == [["elbow", "shoulder"]]


def test_links_skeleton_names_the_seven_joints_segments(tmp_path, capsys, small_run):
    seq, _ = small_run
    out = _track_with_flags(tmp_path, capsys, seq, "--links", "skeleton")
    result, _ = Result.load(out / "result.npz")
    assert result.params.links == fantrack.SKELETON
    assert {frozenset(pair) for pair in fantrack.SKELETON} == {
        frozenset(p) for p in [("head", "shoulder"), ("shoulder", "elbow"), ("elbow", "wrist"),
                               ("shoulder", "hip"), ("hip", "knee"), ("knee", "ankle")]}



def test_help_lists_every_parameter_with_its_default(capsys):
    with pytest.raises(SystemExit):
        main(["track", "--help"])
    text = capsys.readouterr().out
    for f in fantrack.Params.__dataclass_fields__:
        flag = "--" + f.replace("_", "-")
        assert flag in text, flag
    assert "(default: 0.7)" in text and "(default: predict)" in text


# ------------------------------------------------------------------------ plot
def test_plot_redraws_from_a_saved_result(tmp_path, capsys, small_run):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    out = tmp_path / "o"
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", _init_json(tmp_path, seq),
                "--out", out, "--quiet", "--no-pictures", "--fps", 100)[0] == 0
    before = (out / "kinematics.csv").read_text()
    (out / "kinematics.csv").unlink()
    code, text, err = _run(capsys, "plot", out, "--video", tmp_path / "frames.npy")
    assert code == 0, err
    assert (out / "kinematics.csv").read_text() == before
    for name in ("kinematics.png", "trajectories.png", "overlay.mp4"):
        assert (out / name).stat().st_size > 1000


# -------------------------------------------------------------------- bad input
@pytest.mark.parametrize("argv, message", [
    (["track", "{tmp}/missing.mp4", "--init", "{init}"], "does not exist"),
    (["track", "{tmp}/empty", "--init", "{init}"], "holds no images"),
    (["track", "{tmp}/*.nothing", "--init", "{init}"], "no images"),
    (["track", "{tmp}/junk.mp4", "--init", "{init}"], "cannot open"),
    (["track", "{npy}", "--init", "{tmp}/missing.csv"], "does not exist"),
    (["track", "{npy}", "--init", "{tmp}/junk.mp4"], "columns frame,point,x,y"),
    (["track", "{npy}", "--init", "{init}", "--u", "0"], "u=0"),
    (["track", "{npy}", "--init", "{init}", "--w1", "0.9"], "w1 + w2 + w3"),
    (["track", "{npy}", "--init", "{init}", "--cutoff", "5"], "frame rate"),
    (["track", "{npy}", "--init", "{init}", "--fps", "100", "--cutoff", "80"], "Nyquist"),
    (["track", "{npy}", "--init", "{init}", "--max-frames", "1"], "1 frame"),
    (["track", "{npy}", "--init", "{init}", "--policy", "raise", "--threshold", "0.999"], "lost in frame"),
    (["track", "{npy}", "--init", "{init}", "--groups", "head,knee;elbw,wrist"], "'elbw'"),
    (["track", "{npy}", "--init", "{init}", "--groups", "head"], "two or more"),
    (["track", "{npy}", "--init", "{init}", "--links", "head-nose"], "'nose'"),
    (["track", "{npy}", "--init", "{init}", "--links", "head-head"], "itself"),
    (["track", "{npy}", "--init", "{init}", "--links", "head"], "pair of non-empty point names"),
    (["track", "{npy}", "--init", "{init}", "--round-trip", "-1"], "--round-trip -1"),
    (["plot", "{tmp}"], "no result.npz"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, small_run, argv, message):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.mp4").write_text("not a video")
    subs = dict(tmp=tmp_path, init=_init_json(tmp_path, seq), npy=tmp_path / "frames.npy")
    argv = [a.format(**subs) for a in argv] + ["--out", str(tmp_path / "o")] * (argv[0] == "track")
    code, out, err = _run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fantrack: error:"), err
    assert message in lines[0]


def test_console_script_and_module_run_without_traceback(tmp_path):
    exe = pathlib.Path(sys.executable).parent / "fantrack"
    assert exe.exists(), "console script not installed next to the interpreter"
    bad = subprocess.run([str(exe), "track", str(tmp_path / "nothing.mp4"), "--init", "x.csv"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    version = subprocess.run([sys.executable, "-m", "fantrack", "--version"],
                             capture_output=True, text=True)
    # (A fresh process's count: the cores, or OMP_NUM_THREADS, which Dask's
    # tests leave set in this one's environment.)
    n = fantrack.matching.threads._default_count()
    assert version.returncode == 0
    assert version.stdout.strip() == (f"fantrack {fantrack.__version__}; frame step in up to "
                                      f"{n} thread{'s' if n > 1 else ''} "
                                      f"(OpenMP; 16 points or more each); "
                                      f"{fantrack.matching.simd.describe()}")


def test_progress_bar_text_and_quiet_off_a_terminal():
    import io
    stream = io.StringIO()
    bar = Progress(total=200, stream=stream)
    assert not bar.enabled                     # not a terminal: silent
    bar(50)
    bar.close()
    assert stream.getvalue() == ""
    bar.start -= 2.0                           # 50 frames in 2 s
    line = bar.line()
    assert "50/200 frames" in line and "25.0 fps" in line and "ETA     6 s" in line


def test_interrupted_write_leaves_no_partial_file(tmp_path, small_run, monkeypatch):
    _, result = small_run
    import fantrack.result as result_module

    class Boom(Exception):
        pass

    real_writer = csv.writer

    def failing_writer(fh):
        w = real_writer(fh)

        class W:
            n = 0

            def writerow(self, row):
                W.n += 1
                if W.n > 20:
                    raise Boom()
                w.writerow(row)
        return W()

    monkeypatch.setattr(result_module.csv, "writer", failing_writer)
    with pytest.raises(Boom):
        result.to_csv(tmp_path / "points.csv")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------- real footage
@pytest.mark.skipif(not (FLIES / "clip.mp4").exists(), reason="the fly clip is not there (FANTRACK_DATA)")
def test_track_the_fly_clip_from_its_ground_truth(tmp_path, capsys):
    rows = [r for r in csv.DictReader(open(FLIES / "gt_13node.csv")) if int(r["frame"]) <= 30]
    labelled = {}
    for r in rows:
        if r["x"]:
            labelled.setdefault(f"{r['track_name']}_{r['node']}", {})[int(r["frame"])] = (
                float(r["x"]), float(r["y"]))
    names = [n for n, f in labelled.items() if all(k in f for k in range(31))]
    init = tmp_path / "init.csv"
    with open(init, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "point", "x", "y"])
        for n in names:
            for f in range(3):
                w.writerow([f, n, *labelled[n][f]])
    out = tmp_path / "flies"
    code, text, err = _run(capsys, "track", FLIES / "clip.mp4", "--init", init, "--out", out,
                           "--max-frames", 31, "--quiet")
    assert code == 0, err
    result, meta = Result.load(out / "result.npz")
    assert result.n_frames == 31 and meta["fps"] == pytest.approx(25.0)
    truth = np.array([[labelled[n][f] for n in names] for f in range(31)])
    err_px = np.hypot(*(result.points[3:] - truth[3:]).transpose(2, 0, 1))
    # the flies barely move in the first second: nearly every point stays within 4 px
    assert np.mean(err_px <= 4) > 0.9
    assert (out / "overlay.mp4").stat().st_size > 10000



# -------------------------------------------------- options checked before tracking
@pytest.mark.parametrize("extra, message", [
    (["--fps", "inf"], "--fps inf: fps=inf must be a finite positive number"),
    (["--fps", "0"], "--fps 0.0"),
    (["--fps", "-5"], "finite positive"),
    (["--fps", "1e9"], "more than"),
    (["--fps", "100", "--cutoff", "50"], "Nyquist"),
    (["--cutoff", "5"], "needs the frame rate"),
    (["--scale", "0.01"], "give fps too"),
    (["--fps", "100", "--scale", "0"], "--scale 0.0"),
    (["--fps", "100", "--scale", "-1"], "finite positive"),
    (["--fps", "100", "--cutoff", "nan"], "finite positive"),
])
def test_a_bad_option_exits_2_before_any_frame_is_tracked_and_writes_nothing(
        tmp_path, capsys, small_run, monkeypatch, extra, message):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)       # a .npy has no frame rate of its own
    init = _init_json(tmp_path, seq)
    monkeypatch.setattr("fantrack.run.track", lambda *a, **k: pytest.fail("tracking started"))
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init", init, "--out", out,
                        "--quiet", *extra)
    assert code == 2 and message in err, err
    assert not out.exists()


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_an_out_folder_that_cannot_be_written_exits_2_before_tracking(
        tmp_path, capsys, small_run, monkeypatch, where):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    out = blocker if where == "a file" else blocker / "run"
    monkeypatch.setattr("fantrack.run.track", lambda *a, **k: pytest.fail("tracking started"))
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet")
    assert code == 2 and "--out" in err, err
    assert blocker.read_text() == "not a folder"


def test_high_speed_footage_plays_slowed_and_keeps_its_rate_for_kinematics(tmp_path, capsys,
                                                                            small_run):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet", "--fps", "1e6")
    assert code == 0, err
    info = json.loads((out / "result.json").read_text())
    assert info["fps"] == 1e6 and info["complete"] is True
    cap = cv2.VideoCapture(str(out / "overlay.mp4"))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(fantrack.io.export.OVERLAY_MAX_FPS)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(seq.frames)


def test_a_run_into_an_earlier_runs_folder_leaves_none_of_its_files_behind(tmp_path, capsys,
                                                                          small_run):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    init = _init_json(tmp_path, seq)
    out = tmp_path / "o"
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", init, "--out", out,
                "--quiet")[0] == 0
    assert (out / "overlay.mp4").exists()
    # what a killed run leaves: a hidden part file of an output
    (out / ".overlay-abc123.part.mp4").write_bytes(b"half a video")
    (out / "notes.txt").write_text("the user's own file")
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", init, "--out", out,
                "--quiet", "--no-pictures")[0] == 0
    from fantrack.io.ecosystem import missing_libraries
    nwb = [] if missing_libraries("points.nwb") else ["points.nwb"]     # (the nwb extra)
    left = sorted(p.name for p in out.iterdir())
    assert left == sorted(["kinematics.csv", "notes.txt", "points.analysis.h5", "points.csv",
                           "points_dlc.csv", "points_dlc.h5", "result.json",
                           "result.npz"] + nwb), left
    assert json.loads((out / "result.json").read_text())["files"] == [
        "points.csv", "result.npz", "points_dlc.csv", "points_dlc.h5", "points.analysis.h5",
        *nwb, "kinematics.csv", "result.json"]


def _interrupt(monkeypatch, when):
    """Ctrl-C (what SIGINT raises in the main thread) from the progress bar
    ``bar`` called with ``frames_done`` where ``when(bar, frames_done)``."""
    original = fantrack.progress.Progress.__call__

    def interrupted(self, frames_done):
        if when(self, frames_done):
            raise KeyboardInterrupt
        original(self, frames_done)
    monkeypatch.setattr(fantrack.progress.Progress, "__call__", interrupted)


def test_ctrl_c_during_tracking_keeps_the_frames_done_and_exits_130(tmp_path, capsys, small_run,
                                                                    monkeypatch):
    seq, expected = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    _interrupt(monkeypatch, lambda bar, frames_done: frames_done == 8)
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet")
    assert code == 130 and "kept the 8 frames" in err, err
    info = json.loads((out / "result.json").read_text())
    assert info["complete"] is False and info["frames_done"] == 8
    assert info["stopped_by"] == "interrupted"
    rows = _read_points_csv(out / "points.csv")
    assert sorted({int(r["frame"]) for r in rows}) == list(range(8))
    saved, _ = Result.load(out / "result.npz")
    # the frames done are those of an uninterrupted run, but for the smoothing
    # a later frame could still have brought
    assert np.allclose(saved.points[:3], expected.points[:3])
    assert not (out / "overlay.mp4").exists()


def test_a_run_is_checked_by_round_trips_unless_told_not_to(tmp_path, capsys, small_run):
    seq, expected = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    init = _init_json(tmp_path, seq)
    for span, checked in ((5, [3, 8, 13]), (0, [])):
        out = tmp_path / f"o{span}"
        code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init", init, "--out",
                            out, "--quiet", "--no-pictures", "--round-trip", span)
        assert code == 0, err
        saved, _ = Result.load(out / "result.npz")
        np.testing.assert_array_equal(saved.points, expected.points)
        assert np.flatnonzero(np.isfinite(saved.round_trip).any(axis=1)).tolist() == checked
    want = fantrack.check_round_trip(expected, seq.frames, span=5).round_trip
    np.testing.assert_array_equal(Result.load(tmp_path / "o5" / "result.npz")[0].round_trip, want)


def test_ctrl_c_during_the_round_trips_keeps_the_whole_run_unchecked(tmp_path, capsys, small_run,
                                                                     monkeypatch):
    seq, expected = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    _interrupt(monkeypatch, lambda bar, frames_done: bar.label.startswith("checking"))
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet", "--no-pictures",
                        "--round-trip", 5)
    assert code == 0, err
    assert "fantrack: warning: round trips not checked (interrupted)" in err
    saved, _ = Result.load(out / "result.npz")
    np.testing.assert_array_equal(saved.points, expected.points)
    assert np.isnan(saved.round_trip).all()
    assert json.loads((out / "result.json").read_text()).get("complete", True) is True


def test_a_tracking_lost_run_keeps_its_frames_in_one_error_line(tmp_path, capsys, small_run):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet", "--policy", "raise",
                        "--threshold", "0.999")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "kept the" in err, err
    info = json.loads((out / "result.json").read_text())
    assert info["complete"] is False and info["stopped_by"].startswith("TrackingLost")


def test_a_bug_while_tracking_is_reported_as_internal_with_its_traceback_and_the_work_kept(
        tmp_path, capsys, small_run, monkeypatch):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    from fantrack.tracking.preparation import FramePreparation
    original = FramePreparation.prepare     # what every frame goes through, one or several at a time

    def buggy(self, frame, index):
        if index == 6:
            raise ValueError("operands could not be broadcast")   # not the input's fault
        return original(self, frame, index)
    monkeypatch.setattr(FramePreparation, "prepare", buggy)
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", tmp_path / "frames.npy", "--init",
                        _init_json(tmp_path, seq), "--out", out, "--quiet")
    assert code == 1, err
    assert "Traceback" in err and "internal error: ValueError: operands" in err
    assert "Kept the 6 frames" in err
    assert json.loads((out / "result.json").read_text())["frames_done"] == 6


def test_a_frame_of_another_size_midway_is_bad_input_in_one_line(tmp_path, capsys, small_run):
    seq, _ = small_run
    folder = tmp_path / "imgs"
    folder.mkdir()
    for t, f in enumerate(seq.frames):
        cv2.imwrite(str(folder / f"f{t:03d}.png"), f if t != 9 else f[:-2])
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", folder, "--init", _init_json(tmp_path, seq), "--out",
                        out, "--quiet")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "frame 9 has shape" in err and "kept the 9 frames" in err


def test_a_damaged_video_is_tracked_with_gaps_where_frames_are_missing(tmp_path, capsys):
    import sys as _sys
    _sys.path.insert(0, str(pathlib.Path(__file__).parent))
    from scenes import moving_patch
    from test_sources import damaged_video
    truth = [(30 + 3 * t, 40) for t in range(24)]
    frames = moving_patch(truth, noise=5.0)
    path = damaged_video(tmp_path, list(frames), spoil=(10, 11, 12))
    init = tmp_path / "init.csv"
    init.write_text(f"frame,point,x,y\n0,patch,{truth[0][0]},{truth[0][1]}\n")
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", path, "--init", init, "--out", out, "--quiet")
    assert code == 0, err
    assert "fantrack: warning:" in err and "(10, 11, 12)" in err
    info = json.loads((out / "result.json").read_text())
    assert info["frames_missing"] == [10, 11, 12] and info["frames_expected"] == 24
    rows = _read_points_csv(out / "points.csv")
    assert [r["status"] for r in rows[10:13]] == ["no_frame"] * 3
    assert all(r["x"] == "" for r in rows[10:13])
    # after the gap, each row is the frame at its own index: the truth there
    for r in rows[13:]:
        t = int(r["frame"])
        assert abs(float(r["x"]) - truth[t][0]) < 1.5 and r["status"] != "no_frame", r


def test_a_run_streams_its_frames_to_out_and_leaves_no_trace_of_it(tmp_path, capsys, small_run,
                                                                   monkeypatch):
    seq, expected = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    out = tmp_path / "o"
    out.mkdir()
    (out / ".frames-999999999").mkdir()            # what a killed run left
    (out / ".frames-999999999" / "status.bin").write_bytes(b"\0" * 14)
    seen = {}
    original = fantrack.run.track

    def watching(*a, **k):
        seen["store"] = k["store"]
        return original(*a, **k)
    monkeypatch.setattr("fantrack.run.track", watching)
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", _init_json(tmp_path, seq),
                "--out", out, "--quiet", "--no-pictures")[0] == 0
    assert pathlib.Path(seen["store"]).parent == out
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    saved, _ = Result.load(out / "result.npz")
    assert np.array_equal(saved.points, expected.points, equal_nan=True)


def test_capture_rate_auto_cutoff_and_gap_filling_from_the_command_line(tmp_path, capsys,
                                                                        small_run):
    seq, _ = small_run
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0,
                             seq.frames.shape[2:0:-1])
    for f in seq.frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    writer.release()
    out = tmp_path / "o"
    code, _, err = _run(capsys, "track", path, "--init", _init_json(tmp_path, seq), "--out", out,
                        "--quiet", "--capture-fps", "1000", "--cutoff", "auto", "--max-gap", "4")
    assert code == 0, err
    info = json.loads((out / "result.json").read_text())
    assert (info["fps"], info["video_fps"], info["capture_fps"]) == (1000.0, 25.0, 1000.0)
    assert info["cutoff_chosen_by_residual_analysis"] is True and 0 < info["cutoff_hz"] < 500
    assert info["max_gap"] == 4
    rows = list(csv.DictReader(open(out / "kinematics.csv")))
    assert float(rows[1]["time[s]"]) == pytest.approx(0.001)     # the capture rate's time base
    assert "head_interpolated" in rows[0]
    assert cv2.VideoCapture(str(out / "overlay.mp4")).get(cv2.CAP_PROP_FPS) == pytest.approx(25.0)


@pytest.mark.parametrize("extra, message", [
    (["--cutoff", "often"], "neither a frequency"),
    (["--capture-fps", "0"], "--capture-fps 0.0"),
    (["--fps", "100", "--max-gap", "-1"], "--max-gap -1"),
    (["--cutoff", "auto"], "needs the frame rate"),
])
def test_bad_kinematics_options_exit_2_before_tracking(tmp_path, capsys, small_run, monkeypatch,
                                                       extra, message):
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    monkeypatch.setattr("fantrack.run.track", lambda *a, **k: pytest.fail("tracking started"))
    argv = ["track", str(tmp_path / "frames.npy"), "--init", str(_init_json(tmp_path, seq)),
            "--out", str(tmp_path / "o"), *extra]
    try:
        code = main(argv)
    except SystemExit as refused:        # argparse refuses a value it cannot convert
        code = refused.code
    err = capsys.readouterr().err
    assert code == 2 and message in err, err




def test_the_ecosystem_files_name_the_input_video(tmp_path, capsys, small_run):
    import h5py
    seq, _ = small_run
    np.save(tmp_path / "frames.npy", seq.frames)
    out = tmp_path / "o"
    assert _run(capsys, "track", tmp_path / "frames.npy", "--init", _init_json(tmp_path, seq),
                "--out", out, "--quiet", "--no-pictures")[0] == 0
    with h5py.File(out / "points.analysis.h5") as f:
        assert f["video_path"][()].decode() == str(tmp_path / "frames.npy")
