"""A run folder's guards: one writer at a time, a record of what a run was
made from, so that a run is taken for done only for the same input, start
points and options, and of the frames it saw, so that no other footage is
taken for its input.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os

from fantrack.io.sources import input_kind

__all__ = ["FolderBusy", "locked", "LOCK_NAME", "input_fingerprint", "file_fingerprint",
           "made_from", "frame_signature", "frames_record", "check_same_frames"]

#: The lock file a run holds in its folder while it tracks and writes.
LOCK_NAME = ".fantrack.lock"
#: Content sampled per file for a fingerprint: this many chunks of CHUNK bytes,
#: evenly spread from the first byte to the last (the whole of a smaller file).
CHUNKS, CHUNK = 16, 1 << 16
#: Files of an image folder whose content is sampled (all are named and sized).
SAMPLED_FILES = 16


class FolderBusy(OSError):
    """Another fantrack process is writing into the run folder.

    Examples
    --------
    >>> issubclass(FolderBusy, OSError)
    True
    """


@contextlib.contextmanager
def locked(out_dir, option="--out"):
    """Hold ``out_dir``'s lock for the block: a second run into the same folder
    is refused at once with :class:`FolderBusy` naming the process that holds
    it. The lock goes with the process that holds it, however that ends;
    its file (LOCK_NAME) is removed when the block ends.

    Examples
    --------
    >>> import tempfile
    >>> d = tempfile.mkdtemp()
    >>> with locked(d):
    ...     with locked(d):
    ...         pass
    Traceback (most recent call last):
    ...
    fantrack.io.run_folder.FolderBusy: --out ...: another fantrack (process ...) is writing into this folder; wait for it to end, or give another --out
    """
    out_dir = os.path.abspath(os.fspath(out_dir))
    path = os.path.join(out_dir, LOCK_NAME)
    fd = _acquire(path, option, out_dir)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield out_dir
    finally:
        # Removed before it is released: a process that opened it meanwhile
        # finds it is no longer the folder's lock file and opens the new one.
        try:
            os.unlink(path)
        except OSError:
            pass
        os.close(fd)


def _acquire(path, option, out_dir):
    """An open descriptor of ``path`` holding its lock; FolderBusy if another has it."""
    import fcntl
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise FolderBusy(f"{option} {out_dir}: another fantrack (process {holder}) is "
                             f"writing into this folder; wait for it to end, or give another "
                             f"{option}") from None
        try:
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)              # the lock file of a holder that has just ended: again


def file_fingerprint(path, hasher=None):
    """'sha256:<hex>' of a file's size and of CHUNKS samples of its content
    (the whole of a file up to CHUNKS * CHUNK bytes): any other content of
    another size, or in any sampled chunk, gives another fingerprint.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "a.bin")
    >>> _ = open(path, "wb").write(b"x" * 1000)
    >>> before = file_fingerprint(path)
    >>> _ = open(path, "wb").write(b"x" * 999 + b"y")
    >>> before == file_fingerprint(path), before.startswith("sha256:")
    (False, True)
    """
    own = hasher is None
    h = hashlib.sha256() if own else hasher
    size = os.path.getsize(path)
    h.update(f"{size}\n".encode())
    with open(path, "rb") as fh:
        if size <= CHUNKS * CHUNK:
            h.update(fh.read())
        else:
            for k in range(CHUNKS):
                fh.seek((size - CHUNK) * k // (CHUNKS - 1))
                h.update(fh.read(CHUNK))
    return f"sha256:{h.hexdigest()}" if own else None


def input_fingerprint(path):
    """A fingerprint of an input as :func:`fantrack.io.sources.open_frames`
    reads it: a file's sampled content (:func:`file_fingerprint`); for an image
    folder or glob, every image's name and size and the content of
    SAMPLED_FILES of them, evenly spread.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "frames.npy")
    >>> np.save(path, np.zeros((2, 4, 4), np.uint8))
    >>> input_fingerprint(path) == file_fingerprint(path)
    True
    """
    kind, path, files, _ = input_kind(path)
    if kind != "images":
        return file_fingerprint(path)
    h = hashlib.sha256()
    for f in files:
        h.update(f"{os.path.basename(f)}\t{os.path.getsize(f)}\n".encode())
    step = max(1, len(files) // SAMPLED_FILES)
    for f in files[::step][:SAMPLED_FILES] + files[-1:]:
        file_fingerprint(f, h)
    return f"sha256:{h.hexdigest()}"


def made_from(input, init, options):
    """What a run of ``input`` with the start points file ``init`` and
    ``options`` (a :class:`~fantrack.run.RunOptions`) is made from, as
    result.json records it: fingerprints of the input and of the start points,
    and every option but ``quiet``. Two runs with equal records are the same
    run.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from fantrack.run import RunOptions
    >>> d = tempfile.mkdtemp()
    >>> np.save(os.path.join(d, "a.npy"), np.zeros((2, 4, 4), np.uint8))
    >>> _ = open(os.path.join(d, "a.json"), "w").write('{"p": [1, 2]}')
    >>> record = made_from(os.path.join(d, "a.npy"), os.path.join(d, "a.json"), RunOptions.of())
    >>> sorted(record), record["options"]["max_frames"]
    (['input', 'options', 'start_points'], None)
    """
    import dataclasses
    values = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)
              if f.name != "quiet"}
    return {"input": input_fingerprint(input), "start_points": file_fingerprint(init),
            # JSON's own form (tuples as lists), as result.json gives it back
            "options": json.loads(json.dumps(values, default=str))}


#: A frame's signature: its grey levels (8-bit scale) averaged over a
#: SIGNATURE_SIZE x SIGNATURE_SIZE grid.
SIGNATURE_SIZE = 16
#: Mean difference (grey levels) up to which two signatures are one picture
#: (the same footage re-encoded stays well within it).
SIGNATURE_TOLERANCE = 8.0


def frame_signature(frame):
    """The signature of a grey frame (H, W), as result.json records it: a
    list of SIGNATURE_SIZE rows of SIGNATURE_SIZE grey levels, 8-bit scale.

    Examples
    --------
    >>> import numpy as np
    >>> sig = frame_signature(np.full((48, 64), 1000, np.uint16))
    >>> len(sig), len(sig[0]), sig[0][0]
    (16, 16, 3.9)
    """
    import cv2
    import numpy as np
    scale = 255.0 / np.iinfo(frame.dtype).max if frame.dtype.kind == "u" else 1.0
    small = cv2.resize(np.asarray(frame, np.float32) * np.float32(scale),
                       (SIGNATURE_SIZE, SIGNATURE_SIZE), interpolation=cv2.INTER_AREA)
    return np.round(small.astype(np.float64), 1).tolist()


def frames_record(frame, n_frames):
    """What result.json records of the frames a run saw: the first frame's
    size (width, height) and signature, and how many frames there were.

    Examples
    --------
    >>> import numpy as np
    >>> record = frames_record(np.zeros((48, 64), np.uint8), 10)
    >>> record["frame_size"], record["frames_seen"]
    ([64, 48], 10)
    """
    return {"frame_size": [int(frame.shape[1]), int(frame.shape[0])],
            "first_frame_signature": frame_signature(frame), "frames_seen": int(n_frames)}


def check_same_frames(info, source, option="--video"):
    """Raise InputError unless ``source`` (a FrameSource) holds the frames of
    the run whose result.json is ``info``: the same size, at least as many
    frames, and a first frame that looks the same. Runs recorded without
    these (older ones) are not checked.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from fantrack.io.sources import open_frames
    >>> path = os.path.join(tempfile.mkdtemp(), "other.npy")
    >>> np.save(path, np.zeros((10, 20, 20), np.uint8))
    >>> check_same_frames(frames_record(np.zeros((48, 64), np.uint8), 10), open_frames(path))
    Traceback (most recent call last):
    ...
    fantrack.InputError: --video array ... (10, 20, 20): frames of 20x20, but the run tracked frames of 64x48: not the run's input
    """
    import numpy as np
    from fantrack._validation import InputError
    size, signature = info.get("frame_size"), info.get("first_frame_signature")
    if size is None or signature is None:
        return
    first = next((f for f in source.grey_frames() if f is not None), None)
    what = f"{option} {source.description}"
    if first is None:
        raise InputError(f"{what}: no frame can be read")
    if [first.shape[1], first.shape[0]] != list(size):
        raise InputError(f"{what}: frames of {first.shape[1]}x{first.shape[0]}, but the run "
                         f"tracked frames of {size[0]}x{size[1]}: not the run's input")
    seen = info.get("frames_seen") or info.get("frames")
    if source.n_frames is not None and seen is not None and source.n_frames < seen:
        raise InputError(f"{what}: {source.n_frames} frames, but the run tracked {seen}: "
                         f"not the run's input")
    differs = float(np.mean(np.abs(np.asarray(frame_signature(first)) - np.asarray(signature))))
    if differs > SIGNATURE_TOLERANCE:
        raise InputError(f"{what}: its first frame differs from the run's (by {differs:.0f} "
                         f"grey levels on average): not the run's input")
