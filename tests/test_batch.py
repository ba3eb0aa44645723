"""`fantrack batch` and fantrack.batch: many inputs, each as `track` would do it,
failures alone, re-runs skipping what is complete, the review queue."""
import csv
import json

import numpy as np
import pytest

import fantrack
from fantrack import synthetic
from fantrack.cli import main
from fantrack.io.pointfiles import write_points_json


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
    import distributed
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
    out = tmp_path / "out"
    code, io = _batch(capsys, clips / "run0.npy", "--out", out, "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "cannot reach it" in io.err and len(io.err.strip().splitlines()) == 1
    assert not out.exists()
