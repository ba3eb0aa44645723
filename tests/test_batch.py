"""`fantrack batch` and fantrack.batch: many inputs, each as `track` would do it,
failures alone, re-runs skipping what is complete, the review queue."""
import csv
import json
import os

import numpy as np
import pytest

import fantrack
from fantrack import synthetic
from fantrack.cli import main
from fantrack.io.pointfiles import write_points_json

from optional import needed


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """Three short runner clips as .npy with their points beside them as JSON, a
    damaged one with points, and one without points."""
    d = tmp_path_factory.mktemp("clips")
    for k in range(3):
        seq = synthetic.runner(length=18, seed=30 + k, size=(160, 160), figure_height=80.0)
        np.save(d / f"run{k}.npy", seq.frames)
        write_points_json(d / f"run{k}.json", seq.points[:3], seq.names)
    (d / "broken.npy").write_text("not an array")
    write_points_json(d / "broken.json", seq.points[:3], seq.names)
    np.save(d / "nopoints.npy", seq.frames)
    return d


def _rows(path):
    return list(csv.DictReader(open(path)))


def _batch(capsys, *argv):
    code = main(["batch", *map(str, argv)])
    return code, capsys.readouterr()


def test_each_input_is_tracked_as_track_would_and_failures_stay_alone(clips, tmp_path, capsys):
    inputs = [clips / "run0.npy", clips / "broken.npy", clips / "run1.npy",
              clips / "nopoints.npy", clips / "run2.npy"]
    out = tmp_path / "out"
    code, io = _batch(capsys, *inputs, "--out", out, "--jobs", "2", "--no-pictures")
    assert code == 1, io.err                        # some failed
    rows = _rows(out / "batch.csv")
    assert [r["input"] for r in rows] == [str(p) for p in inputs]
    assert [r["status"] for r in rows] == ["ok", "failed", "ok", "failed", "ok"]
    assert "cannot read" in rows[1]["error"] and "no start points" in rows[3]["error"]
    assert all(r["frames"] == "18" and r["points"] == "7" for r in rows if r["status"] == "ok")
    # each run's folder holds what `fantrack track` writes for that input alone
    for k in range(3):
        single = tmp_path / f"single{k}"
        assert main(["track", str(clips / f"run{k}.npy"), "--init", str(clips / f"run{k}.json"),
                     "--out", str(single), "--quiet", "--no-pictures"]) == 0
        assert (out / f"run{k}" / "points.csv").read_text() == (single / "points.csv").read_text()
    # nobody was asked: what would have been asked is queued, per input
    review = _rows(out / "review.csv")
    assert set(review[0]) == {"input", "frame", "point", "reason"}
    assert {r["reason"] for r in review} <= {"lost", "doubtful"}
    assert {r["input"] for r in review} <= {str(p) for p in inputs}


def test_a_re_run_skips_what_is_complete_and_force_redoes_it(clips, tmp_path, capsys):
    inputs = [clips / "run0.npy", clips / "run1.npy"]
    out = tmp_path / "out"
    assert _batch(capsys, *inputs, "--out", out, "--jobs", "1", "--no-pictures")[0] == 0
    first = (out / "run1" / "points.csv").stat().st_mtime_ns
    (out / "run0" / "result.npz").unlink()          # this one is no longer complete
    assert _batch(capsys, *inputs, "--out", out, "--jobs", "1", "--no-pictures")[0] == 0
    assert [r["status"] for r in _rows(out / "batch.csv")] == ["ok", "skipped"]
    assert (out / "run1" / "points.csv").stat().st_mtime_ns == first
    assert _batch(capsys, *inputs, "--out", out, "--force", "--no-pictures")[0] == 0
    assert [r["status"] for r in _rows(out / "batch.csv")] == ["ok", "ok"]


def test_one_points_file_for_all_inputs_and_the_python_call(clips, tmp_path):
    rows = fantrack.batch([clips / "run0.npy", clips / "nopoints.npy"], tmp_path / "out",
                          init=clips / "run2.json", jobs=1, pictures=False)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    info = json.loads((tmp_path / "out" / "nopoints" / "result.json").read_text())
    assert info["init_file"] == str(clips / "run2.json") and info["complete"] is True


@pytest.mark.parametrize("extra, message", [
    (["--u", "0"], "u=0"),
    (["--jobs", "0"], "--jobs 0"),
    (["--fps", "100", "--cutoff", "60"], "Nyquist"),
])
def test_a_bad_option_stops_the_batch_before_it_starts(clips, tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    code, io = _batch(capsys, clips / "run0.npy", "--out", out, *extra)
    assert code == 2 and message in io.err and len(io.err.strip().splitlines()) == 1, io.err
    assert not out.exists()


def test_inputs_that_would_share_a_folder_are_refused(clips, tmp_path, capsys):
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "run0.npy").write_bytes((clips / "run0.npy").read_bytes())
    code, io = _batch(capsys, clips / "run0.npy", other / "run0.npy", "--out", tmp_path / "o")
    assert code == 2 and "share the folder 'run0'" in io.err


def test_a_dask_cluster_gives_the_same_results_as_local_processes(clips, tmp_path):
    distributed = needed("distributed")
    inputs = [clips / "run0.npy", clips / "run1.npy"]
    local = fantrack.batch(inputs, tmp_path / "local", jobs=1, pictures=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = fantrack.batch(inputs, tmp_path / "dask", scheduler=cluster.scheduler_address,
                                pictures=False)
    assert [r["status"] for r in remote] == ["ok", "ok"]
    for k in (0, 1):
        assert ((tmp_path / "dask" / f"run{k}" / "points.csv").read_text()
                == (tmp_path / "local" / f"run{k}" / "points.csv").read_text())
    assert [r["frames"] for r in remote] == [r["frames"] for r in local]


def test_a_scheduler_that_cannot_be_reached_stops_the_batch_in_one_line(clips, tmp_path, capsys):
    needed("distributed")
    out = tmp_path / "out"
    code, io = _batch(capsys, clips / "run0.npy", "--out", out, "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "cannot reach it" in io.err and len(io.err.strip().splitlines()) == 1
    assert not out.exists()


# ------------------------------------------------------- nothing lost on re-runs
@pytest.fixture()
def queued(tmp_path):
    """Two clips whose points are lost midway (the scene changes at frame 8):
    each queues rows in review.csv."""
    d = tmp_path / "queued"
    d.mkdir()
    for k in range(2):
        seq = synthetic.runner(length=16, seed=40 + k, size=(160, 160), figure_height=80.0)
        frames = seq.frames.copy()
        frames[8:] = np.random.default_rng(k).integers(0, 255, frames[8:].shape, np.uint8)
        np.save(d / f"clip{k}.npy", frames)
        write_points_json(d / f"clip{k}.json", seq.points[:3], seq.names)
    return d


def test_a_re_run_keeps_the_review_queue_and_every_inputs_row(queued, tmp_path, capsys):
    out = tmp_path / "out"
    both = [queued / "clip0.npy", queued / "clip1.npy"]
    assert _batch(capsys, *both, "--out", out, "--no-pictures", "--jobs", "1")[0] == 0
    first = _rows(out / "review.csv")
    assert {r["input"] for r in first} == {str(p) for p in both}
    # the same again: both skipped, their queues kept
    code, io = _batch(capsys, *both, "--out", out, "--no-pictures", "--jobs", "1")
    assert code == 0 and "2 skipped" in io.out
    assert _rows(out / "review.csv") == first
    assert [r["status"] for r in _rows(out / "batch.csv")] == ["skipped", "skipped"]
    # one input again by force, the other not named: both listed, both queues there
    assert _batch(capsys, both[1], "--out", out, "--no-pictures", "--force")[0] == 0
    rows = _rows(out / "batch.csv")
    assert [(r["input"], r["status"]) for r in rows] == [(str(both[0]), "skipped"),
                                                          (str(both[1]), "ok")]
    assert sorted(map(tuple, (r.values() for r in _rows(out / "review.csv")))) == \
        sorted(map(tuple, (r.values() for r in first)))


def test_a_changed_input_or_start_points_file_is_tracked_again(queued, tmp_path, capsys):
    d = tmp_path / "clips"
    d.mkdir()
    clip, points = d / "clip.npy", d / "clip.json"
    clip.write_bytes((queued / "clip0.npy").read_bytes())
    points.write_text((queued / "clip0.json").read_text())
    out = tmp_path / "out"
    run = lambda *more: _batch(capsys, clip, "--out", out, "--no-pictures", *more)
    assert run()[0] == 0
    assert "1 skipped" in run()[1].out
    clip.write_bytes((queued / "clip1.npy").read_bytes())          # other content
    assert "1 tracked" in run()[1].out
    data = json.loads(points.read_text())
    points.write_text(json.dumps({"head": data["head"]}))         # 7 points -> 1
    assert "1 tracked" in run()[1].out
    assert json.loads((out / "clip" / "result.json").read_text())["points"] == ["head"]
    assert "1 tracked" in run("--threshold", "0.6")[1].out        # other options
    assert "1 skipped" in run("--threshold", "0.6")[1].out


@pytest.fixture(scope="module")
def slow_clips(tmp_path_factory):
    """Four inputs that each take seconds (400 points through 4,500 frames; one
    array, four names)."""
    import cv2
    d = tmp_path_factory.mktemp("slow")
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (160, 160)), (0, 0), 2).astype(np.uint8)
    offsets = (8 * np.sin(np.arange(4500) / 7)).astype(int)
    np.save(d / "clip.npy", np.stack([tex[16 + o:144 + o, 16:144] for o in offsets]))
    xs, ys = np.meshgrid(np.linspace(12, 116, 20), np.linspace(12, 116, 20))
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)[None]
    inputs = []
    for k in range(4):
        (d / f"in{k}.npy").symlink_to(d / "clip.npy")
        write_points_json(d / f"in{k}.json", points, [f"p{i}" for i in range(400)])
        inputs.append(d / f"in{k}.npy")
    return inputs


def _start_batch(inputs, out):
    import subprocess
    import sys
    # SIGINT handled as from a terminal, even where these tests run with it
    # ignored (in the background), which the batch would inherit.
    as_from_a_terminal = ("import runpy, signal, sys; "
                          "signal.signal(signal.SIGINT, signal.default_int_handler); "
                          "sys.argv = ['fantrack'] + sys.argv[1:]; "
                          "runpy.run_module('fantrack', run_name='__main__', alter_sys=True)")
    return subprocess.Popen([sys.executable, "-c", as_from_a_terminal, "batch",
                             *map(str, inputs), "--out", str(out), "--jobs", "2",
                             "--no-pictures", "--quiet"],
                            start_new_session=True, stderr=subprocess.PIPE, text=True)


def _children(pid):
    """Process ids whose parent is ``pid`` (from /proc)."""
    import pathlib
    kids = []
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid):
    """Whether process ``pid`` runs (a zombie does not)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_for(condition, timeout=60.0):
    import time
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.1)
    return False


def _tracking_started(out, names):
    """Whether each input has frames tracked: its streamed frames' files (made
    empty when the run starts) hold some."""
    def streamed(name):
        return any(any(f.is_file() and f.stat().st_size > 0 for f in folder.iterdir())
                   for folder in (out / name).glob(".frames-*") if folder.is_dir())
    try:
        return all((out / n).is_dir() and streamed(n) for n in names)
    except OSError:             # a folder that went meanwhile: not yet
        return False


@pytest.mark.skipif(not hasattr(os, "killpg"), reason="process groups")
def test_ctrl_c_stops_the_batch_without_starting_another_input(slow_clips, tmp_path):
    import signal
    out = tmp_path / "out"
    proc = _start_batch(slow_clips, out)
    assert _wait_for(lambda: _tracking_started(out, ["in0", "in1"])), proc.stderr
    os.killpg(proc.pid, signal.SIGINT)                    # Ctrl-C reaches the whole group
    proc.wait(timeout=60)
    err = proc.stderr.read()
    assert not (out / "in2").exists() and not (out / "in3").exists()
    for name in ("in0", "in1"):                            # the inputs in hand kept their frames
        assert (out / name / "result.json").exists(), err
        info = json.loads((out / name / "result.json").read_text())
        assert info["complete"] is False and 0 < info["frames_done"] < 4500


def test_a_killed_batch_leaves_no_worker_running(slow_clips, tmp_path):
    import signal
    out = tmp_path / "out"
    proc = _start_batch(slow_clips, out)
    assert _wait_for(lambda: _tracking_started(out, ["in0", "in1"])), proc.stderr
    workers = _children(proc.pid)             # the pool's workers (and its helpers)
    assert workers
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert _wait_for(lambda: not any(_alive(p) for p in workers), timeout=30), workers
    for name in ("in0", "in1"):                            # the inputs in hand kept their frames
        info = json.loads((out / name / "result.json").read_text())
        assert info["complete"] is False and 0 < info["frames_done"] < 4500
