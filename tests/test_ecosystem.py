"""Files other pose tools read, read back with those tools' own readers."""
import json

import numpy as np
import pytest

from optional import needed

import fantrack
from fantrack import Params, Status, synthetic
from fantrack.io.ecosystem import write_dlc_h5, write_sleap_analysis_h5
from fantrack.io.export import write_outputs


@pytest.fixture(scope="module")
def result():
    """A run in which a point is lost for a while: NaN positions to carry."""
    seq = synthetic.runner(length=30, seed=7)
    frames = seq.frames.copy()
    r = fantrack.track(frames, seq.points[:3], names=seq.names,
                       params=Params(policy="stop", threshold=0.97))
    assert np.isnan(r.points).any() and (r.status == Status.MANUAL).any()
    return r


def test_deeplabcut_h5_reads_back_with_pandas_in_dlc_layout(result, tmp_path):
    import pandas as pd
    path = tmp_path / "points_dlc.h5"
    write_dlc_h5(path, result)
    df = pd.read_hdf(path, "df_with_missing")
    assert list(df.columns.names) == ["scorer", "bodyparts", "coords"]
    assert df.index.name is None and list(df.index) == list(range(result.n_frames))
    assert list(df.columns.get_level_values("bodyparts").unique()) == list(result.names)
    for j, name in enumerate(result.names):
        xy = df[("fantrack", name)][["x", "y"]].to_numpy()
        like = df[("fantrack", name, "likelihood")].to_numpy()
        assert np.array_equal(xy, result.points[:, j], equal_nan=True)
        no_position = np.isnan(xy).any(axis=1)
        assert np.all(like[no_position] == 0.0)            # never 1 with NaN
        assert np.allclose(like[~no_position], result.confidence[~no_position, j])


def test_sleap_analysis_h5_reads_back_with_sleap_io(result, tmp_path):
    sio = needed("sleap_io")
    path = tmp_path / "points.analysis.h5"
    write_sleap_analysis_h5(path, result, "clip.mp4")
    labels = sio.load_analysis_h5(str(path))
    assert labels.skeletons[0].node_names == list(result.names)
    by_frame = {lf.frame_idx: lf for lf in labels.labeled_frames}
    # a frame where no point has a position holds no instance; every other one is there
    assert set(by_frame) == {t for t in range(result.n_frames)
                             if not np.isnan(result.points[t]).all()}
    for t, lf in by_frame.items():
        assert np.array_equal(lf.instances[0].numpy(), result.points[t], equal_nan=True)
    assert labels.videos[0].filename == "clip.mp4"


def test_without_the_formats_extra_the_files_are_not_written_and_result_json_says_why(
        result, tmp_path, monkeypatch):
    monkeypatch.setattr("fantrack.io.ecosystem.missing_libraries",
                        lambda name: ["h5py"] if name.endswith("analysis.h5") else ["tables"])
    paths = write_outputs(tmp_path, result, None, source="test", pictures=False)
    names = {p.split("/")[-1] for p in paths}
    assert "points_dlc.h5" not in names and "points.analysis.h5" not in names
    info = json.loads((tmp_path / "result.json").read_text())
    assert "fantrack[formats]" in info["not_written"]["points_dlc.h5"]


def test_nwb_with_ndx_pose_reads_back_with_pynwb(result, tmp_path):
    NWBHDF5IO = needed("pynwb").NWBHDF5IO
    needed("ndx_pose")
    from fantrack.io.ecosystem import write_nwb
    path = tmp_path / "points.nwb"
    write_nwb(path, result, "clip.mp4", fps=250.0, links=(("hip", "knee"), ("knee", "ankle")))
    with NWBHDF5IO(str(path), "r") as io:
        nwb = io.read()
        behavior = nwb.processing["behavior"]
        estimation = behavior["PoseEstimation"]
        skeleton = behavior["Skeletons"].skeletons["fantrack"]
        assert list(skeleton.nodes[:]) == list(result.names)
        knee = list(result.names).index("knee")
        assert {tuple(e) for e in skeleton.edges[:]} == {(knee - 1, knee), (knee, knee + 1)}
        for j, name in enumerate(result.names):
            series = estimation.pose_estimation_series[name]
            assert series.unit == "pixels" and float(series.rate) == 250.0
            assert np.array_equal(series.data[:], result.points[:, j], equal_nan=True)
            like = series.confidence[:]
            assert np.all(like[np.isnan(result.points[:, j]).any(axis=1)] == 0.0)


def test_movement_reads_the_deeplabcut_and_sleap_files(result, tmp_path):
    # (movement needs Python 3.11 or newer: on 3.10 the extra leaves it out)
    import sys
    if sys.version_info < (3, 11):
        pytest.skip("movement needs Python 3.11 or newer")
    load_poses = needed("movement.io.load_poses")
    write_dlc_h5(tmp_path / "points_dlc.h5", result)
    write_sleap_analysis_h5(tmp_path / "points.analysis.h5", result, "clip.mp4")
    for ds in (load_poses.from_dlc_file(tmp_path / "points_dlc.h5", fps=100),
               load_poses.from_sleap_file(tmp_path / "points.analysis.h5", fps=100)):
        assert list(ds.keypoints.values) == list(result.names)
        position = ds.position.values[:, :, :, 0]                      # (T, xy, J)
        assert np.allclose(np.transpose(position, (0, 2, 1)), result.points, equal_nan=True)
