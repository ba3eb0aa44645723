"""Frame sources for the command line: video files, image folders or globs, .npy arrays.

Every source is read lazily, one frame at a time, so that long sequences
stream through the tracker without being held in memory. Videos are decoded
by FFmpeg through PyAV: each frame's index comes from its timestamp, so a
frame that cannot be decoded is a gap (None) at its true index, never a shift
of every later frame, and a file that ends before its header says is told.
"""
from __future__ import annotations

import glob
import os
import re

import cv2
import numpy as np

from fantrack._validation import InputError
from fantrack.io.camera import is_camera_file, open_camera
from fantrack.io.frame_source import FrameSource
from fantrack.io.video import open_video

__all__ = ["open_frames", "input_kind", "natural_key", "IMAGE_EXTENSIONS"]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")

def natural_key(text):
    """Sort key that orders 'img2' before 'img10'.

    Examples
    --------
    >>> sorted(["img10.png", "IMG2.png", "img1.png"], key=natural_key)
    ['img1.png', 'IMG2.png', 'img10.png']
    """
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", text)]


def open_frames(path, max_frames=None) -> FrameSource:
    """Open a video file, an image folder, a glob of images or a ``.npy`` array.

    Parameters
    ----------
    path : str or path-like
    max_frames : int, optional
        Read at most this many frames.

    Raises
    ------
    ValueError
        When nothing readable is there, with what was tried.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, np.zeros((4, 20, 30), np.uint8))
    >>> sum(1 for _ in open_frames(path, max_frames=3))
    3
    >>> open_frames("no/such/file.mp4")
    Traceback (most recent call last):
    ...
    fantrack.InputError: input 'no/such/file.mp4' does not exist
    """
    if max_frames is not None and max_frames < 1:
        raise InputError(f"max_frames={max_frames!r} must be at least 1")
    kind, path, files, description = input_kind(path)
    if kind == "images":
        return _image_files(files, description, max_frames)
    if kind == "npy":
        return _npy(path, max_frames)
    if kind == "camera":
        return open_camera(path, max_frames)
    return open_video(path, max_frames)


def input_kind(path):
    """What ``path`` names, for :func:`open_frames` and
    ``fantrack.io.framestore.open_store``: ``(kind, path, files, description)``
    with kind 'images' (``files`` the images in natural order), 'npy',
    'camera' (``fantrack.io.camera``: a Photron header or a TIFF stack) or
    'video' (``files`` and ``description`` None).

    Raises
    ------
    InputError
        When nothing is there: no such file, a folder or glob without images.

    Examples
    --------
    >>> input_kind("no/such/clip.mp4")
    Traceback (most recent call last):
    ...
    fantrack.InputError: input 'no/such/clip.mp4' does not exist
    """
    path = os.fspath(path)
    if any(c in path for c in "*?[") and not os.path.exists(path):
        files = sorted((f for f in glob.glob(path) if f.lower().endswith(IMAGE_EXTENSIONS)),
                       key=natural_key)
        if not files:
            raise InputError(f"no images ({', '.join(IMAGE_EXTENSIONS)}) match {path!r}")
        return "images", path, files, f"{len(files)} images matching {path}"
    if os.path.isdir(path):
        files = sorted((os.path.join(path, f) for f in os.listdir(path)
                        if f.lower().endswith(IMAGE_EXTENSIONS)), key=natural_key)
        if not files:
            raise InputError(f"folder {path!r} holds no images ({', '.join(IMAGE_EXTENSIONS)})")
        return "images", path, files, f"{len(files)} images in {path}"
    if not os.path.exists(path):
        raise InputError(f"input {path!r} does not exist")
    if is_camera_file(path):
        return "camera", path, None, None
    return ("npy" if path.lower().endswith(".npy") else "video"), path, None, None


def _image_files(files, description, max_frames):
    def read(grey):
        for f in files:
            img = cv2.imread(f, cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputError(f"cannot read image {f!r}")
            yield img
    return FrameSource(description, len(files), None, read, max_frames)


def _npy(path, max_frames):
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise InputError(f"cannot read {path!r} as a NumPy array: {exc}") from None
    if arr.ndim not in (3, 4):
        raise InputError(f"{path}: array of shape {arr.shape}; need (T, H, W) or (T, H, W, 3)")
    return FrameSource(f"array {path} {arr.shape}", arr.shape[0], None,
                       lambda grey: (np.asarray(f) for f in arr), max_frames)
