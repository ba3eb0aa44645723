"""Result files in the layouts other pose tools read: DeepLabCut's HDF5,
SLEAP's analysis HDF5 and NWB with the ndx-pose extension.

Their libraries are optional extras (``pip install "fantrack[formats]"``:
pandas with PyTables, h5py; ``"fantrack[nwb]"``: pynwb, ndx-pose); without
them these files are not written and ``result.json`` says why. Where a point has no position, x and y are NaN and
its score is 0, never a score with NaN coordinates.
"""
from __future__ import annotations

import importlib.util
import json

import numpy as np

from fantrack._atomic import atomic_path
from fantrack.io.dlc import dlc_likelihood

__all__ = ["FORMATS", "EXTRAS", "missing_libraries", "write_dlc_h5", "write_sleap_analysis_h5",
           "write_nwb"]

#: File name -> the libraries it needs.
FORMATS = {"points_dlc.h5": ("pandas", "tables"), "points.analysis.h5": ("h5py",),
           "points.nwb": ("pynwb", "ndx_pose")}
#: File name -> the optional extra that installs them.
EXTRAS = {"points_dlc.h5": "formats", "points.analysis.h5": "formats", "points.nwb": "nwb"}


def missing_libraries(name):
    """The libraries file ``name`` needs that are not installed (empty: it can be written).

    Examples
    --------
    >>> missing_libraries("points_dlc.h5") in ([], ["pandas"], ["tables"], ["pandas", "tables"])
    True
    """
    return [lib for lib in FORMATS[name] if importlib.util.find_spec(lib) is None]


def _scores(result):
    """(T, J) scores: the confidence, 0 where there is no position (the DLC
    likelihood, :func:`fantrack.io.dlc.dlc_likelihood`: one rule for every file)."""
    return dlc_likelihood(result)


def write_dlc_h5(path, result, scorer="fantrack"):
    """DeepLabCut's own HDF5 layout: a pandas DataFrame under key
    ``df_with_missing``, columns (scorer, bodyparts, coords) with coords x, y,
    likelihood, one row per frame (unnamed index), likelihood the confidence.
    Stored in pandas' table format as DeepLabCut writes it, or, for point sets
    too large for that format's column attribute, pandas' fixed format.

    Examples
    --------
    >>> import os, tempfile
    >>> import pandas as pd
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((2, 1, 2)), np.zeros((2, 1), np.int8), np.ones((2, 1)),
    ...            np.ones((2, 1)), ("head",), Params())
    >>> path = os.path.join(tempfile.mkdtemp(), "points_dlc.h5")
    >>> write_dlc_h5(path, r)
    >>> df = pd.read_hdf(path, "df_with_missing")
    >>> df.shape, list(df.columns.names), df.columns[2]
    ((2, 3), ['scorer', 'bodyparts', 'coords'], ('fantrack', 'head', 'likelihood'))
    """
    import pandas as pd
    like = _scores(result)
    columns = pd.MultiIndex.from_product([[scorer], list(result.names), ["x", "y", "likelihood"]],
                                         names=["scorer", "bodyparts", "coords"])
    values = np.concatenate([result.points, like[..., None]], axis=-1)    # (T, J, 3)
    frame = pd.DataFrame(values.reshape(result.n_frames, -1), columns=columns)
    from tables.exceptions import HDF5ExtError
    with atomic_path(path) as tmp:
        try:
            frame.to_hdf(tmp, key="df_with_missing", format="table", mode="w")
        except HDF5ExtError:
            # The table format keeps its column names in one HDF5 attribute,
            # at most 64 KiB (about 900 points); pandas' fixed format reads
            # back the same with pandas.read_hdf.
            frame.to_hdf(tmp, key="df_with_missing", format="fixed", mode="w")


def write_sleap_analysis_h5(path, result, video_path=""):
    """SLEAP's analysis HDF5 (its MATLAB-ordered preset): ``tracks`` (1, 2, J,
    T), ``track_occupancy`` (T, 1), ``point_scores`` (1, J, T),
    ``instance_scores`` and ``tracking_scores`` (1, T), ``node_names``,
    ``track_names``, ``video_path``; one track holding every point.

    Examples
    --------
    >>> import os, tempfile
    >>> import h5py
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((2, 1, 2)), np.zeros((2, 1), np.int8), np.ones((2, 1)),
    ...            np.ones((2, 1)), ("head",), Params())
    >>> path = os.path.join(tempfile.mkdtemp(), "points.analysis.h5")
    >>> write_sleap_analysis_h5(path, r, "clip.mp4")
    >>> with h5py.File(path) as f:
    ...     f["tracks"].shape, f["track_occupancy"].shape, bytes(f["node_names"][0])
    ((1, 2, 1, 2), (2, 1), b'head')
    """
    import h5py
    scores = _scores(result)
    placed = ~np.isnan(result.points).all(axis=(1, 2))               # (T,)
    tracks = np.transpose(result.points, (2, 1, 0))[None]          # (1, 2, J, T)
    instance = np.where(placed, scores.mean(axis=1), np.nan)        # (T,): the points' mean
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = "analysis"
            f.attrs["preset"] = "matlab"
            f.attrs["skeleton_name"] = "fantrack"
            f.attrs["skeleton_symmetries"] = "[]"
            f.attrs["video_backend_metadata"] = "{}"
            dims = lambda *names: json.dumps(list(names))
            d = f.create_dataset("tracks", data=tracks, compression="gzip")
            d.attrs["dims"] = dims("track", "xy", "node", "frame")
            d = f.create_dataset("track_occupancy", data=placed[:, None].astype(np.uint8))
            d.attrs["dims"] = dims("frame", "track")
            d = f.create_dataset("point_scores", data=scores.T[None], compression="gzip")
            d.attrs["dims"] = dims("track", "node", "frame")
            for name in ("instance_scores", "tracking_scores"):
                d = f.create_dataset(name, data=instance[None])
                d.attrs["dims"] = dims("track", "frame")
            f.create_dataset("node_names", data=np.array([n.encode() for n in result.names]))
            f.create_dataset("track_names", data=np.array([b"fantrack"]))
            f.create_dataset("edge_names", data=np.empty((0, 2), dtype="S1"))
            f.create_dataset("edge_inds", data=np.empty((0, 2), dtype=np.int64))
            f.create_dataset("video_path", data=str(video_path))
            f.create_dataset("video_ind", data=0)
            f.create_dataset("provenance", data=json.dumps({"software": "fantrack"}))


def write_nwb(path, result, source="", fps=None, links=(), times=None):
    """NWB with ndx-pose: a ``behavior`` processing module holding a Skeleton
    (the points, and ``links`` as its edges) and a PoseEstimation of one
    PoseEstimationSeries per point: (T, 2) positions in pixels, the confidence
    as its confidence, sampled at ``fps`` (1 when the rate is unknown, so
    that time is the frame index; the series' comments say so), or at the
    frames' own ``times`` (seconds, a camera file's) where given.

    Examples
    --------
    >>> import os, tempfile
    >>> from pynwb import NWBHDF5IO
    >>> from fantrack import Params, Result
    >>> r = Result(np.zeros((3, 1, 2)), np.zeros((3, 1), np.int8), np.ones((3, 1)),
    ...            np.ones((3, 1)), ("head",), Params())
    >>> path = os.path.join(tempfile.mkdtemp(), "points.nwb")
    >>> write_nwb(path, r, "clip.mp4", fps=100.0)
    >>> with NWBHDF5IO(path, "r") as io:
    ...     series = io.read().processing["behavior"]["PoseEstimation"].pose_estimation_series
    ...     series["head"].data.shape, float(series["head"].rate)
    ((3, 2), 100.0)
    """
    import datetime
    import uuid
    from ndx_pose import PoseEstimation, PoseEstimationSeries, Skeleton, Skeletons
    from pynwb import NWBHDF5IO, NWBFile
    from fantrack._version import __version__
    names = list(result.names)
    index = {n: j for j, n in enumerate(names)}
    edges = np.array([(index[a], index[b]) for a, b in links if a in index and b in index],
                     dtype=np.uint8).reshape(-1, 2)
    nwb = NWBFile(session_description=f"points tracked by fantrack in {source}",
                  identifier=str(uuid.uuid4()),
                  session_start_time=datetime.datetime.now(datetime.timezone.utc))
    behavior = nwb.create_processing_module("behavior", "pose estimated by fantrack")
    skeleton = Skeleton(name="fantrack", nodes=names, edges=edges)
    behavior.add(Skeletons(skeletons=[skeleton]))
    scores = _scores(result)
    if times is not None:           # the camera's own time of each frame
        timing = {"timestamps": np.asarray(times, dtype=np.float64)[:result.n_frames]}
    else:
        timing = {"rate": float(fps) if fps else 1.0, "starting_time": 0.0}
    series = [PoseEstimationSeries(
        name=name, description=f"{name}, tracked by fantrack", data=result.points[:, j],
        unit="pixels", reference_frame="(0, 0) is the centre of the top-left pixel, y down",
        confidence=scores[:, j],
        confidence_definition="fantrack's estimate that the point lies within 4 px of the truth",
        comments="" if fps or times is not None else
        "the frame rate was not known: time is the frame index", **timing)
        for j, name in enumerate(names)]
    estimation = PoseEstimation(
        name="PoseEstimation", pose_estimation_series=series,
        description="points tracked by fantrack (motion smoothness and NCC over a fan)",
        scorer="fantrack", source_software="fantrack",
        source_software_version=__version__, skeleton=skeleton)
    behavior.add(estimation)
    with atomic_path(path) as tmp:
        with NWBHDF5IO(tmp, "w") as io:
            io.write(nwb)
