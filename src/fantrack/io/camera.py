"""High-speed camera files as frame sources: Photron ``.cih``/``.cihx`` +
``.mraw``, Phantom ``.cine`` and multi-page TIFF stacks, each read a frame at a time at its own
depth (uint8 or uint16), with the camera's numbers where the file has them.
"""
from __future__ import annotations

import os

from fantrack.io.frame_source import FrameSource

__all__ = ["CAMERA_EXTENSIONS", "is_camera_file", "camera_frames", "open_camera"]

#: File endings read as camera files (a TIFF file is a stack of its pages).
CAMERA_EXTENSIONS = (".cih", ".cihx", ".cine", ".tif", ".tiff")


def is_camera_file(path):
    """Whether ``path`` names a file this module reads (by its ending).

    Examples
    --------
    >>> is_camera_file("run.cihx"), is_camera_file("run.mp4")
    (True, False)
    """
    return os.fspath(path).lower().endswith(CAMERA_EXTENSIONS)


def camera_frames(path):
    """The frames of a camera file by index (``len``, ``[k]``, ``shape``,
    ``description``), and its numbers as result.json records them under
    ``camera``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> import tifffile
    >>> path = os.path.join(tempfile.mkdtemp(), "stack.tif")
    >>> tifffile.imwrite(path, np.zeros((5, 8, 8), np.uint16), photometric="minisblack")
    >>> frames, numbers = camera_frames(path)
    >>> len(frames), numbers
    (5, {'format': 'TIFF', 'width': 8, 'height': 8, 'frames': 5, 'bits': 16})
    """
    path = os.fspath(path)
    if path.lower().endswith((".cih", ".cihx")):
        from fantrack.io.photron import PhotronFrames
        frames = PhotronFrames(path)
        numbers = {"format": "Photron MRAW", **{k: frames.header[k] for k in (
            "record_rate_hz", "width", "height", "frames", "bits", "effective_bits",
            "trigger_frame")}}
        return frames, numbers
    if path.lower().endswith(".cine"):
        from fantrack.io.phantom import CineFrames
        frames = CineFrames(path)
        numbers = {"format": "Phantom CINE", **{k: frames.header[k] for k in (
            "record_rate_hz", "width", "height", "frames", "bits", "trigger_frame",
            "trigger_time")}}
        return frames, numbers
    from fantrack.io.tiff_stack import TiffStack
    frames = TiffStack(path)
    return frames, {"format": "TIFF", "width": frames.shape[1], "height": frames.shape[0],
                    "frames": len(frames), "bits": frames.bits}


def open_camera(path, max_frames=None):
    """A :class:`~fantrack.io.frame_source.FrameSource` of a camera file; its
    ``fps`` the record rate of the header (None where there is none) and its
    ``camera`` the file's numbers.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> d = tempfile.mkdtemp()
    >>> _ = open(os.path.join(d, "a.cih"), "w").write("Record Rate(fps) : 2000\\n"
    ...     "Total Frame : 3\\nImage Width : 4\\nImage Height : 4\\nColor Bit : 16\\n")
    >>> np.arange(48, dtype="<u2").tofile(os.path.join(d, "a.mraw"))
    >>> source = open_camera(os.path.join(d, "a.cih"))
    >>> source.fps, [f.dtype.name for f in source.grey_frames()], source.camera["bits"]
    (2000.0, ['uint16', 'uint16', 'uint16'], 16)
    """
    frames, numbers = camera_frames(path)

    def read(grey):
        for k in range(len(frames)):
            yield frames[k]
    source = FrameSource(frames.description, len(frames), numbers.get("record_rate_hz"), read,
                         max_frames)
    source.camera = numbers
    source.frame_times = getattr(frames, "header", {}).get("frame_times")
    return source
