"""Photron high-speed camera files: a ``.cih`` (text) or ``.cihx`` (XML)
header beside its ``.mraw`` frames, 8, 12 or 16 bits a pixel, read frame by
frame (12-bit frames unpacked one at a time), never the whole file.

The header's numbers (record rate, trigger frame, bit depth) are the
camera's own and are what kinematics use.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree

import numpy as np

from fantrack._validation import InputError
from fantrack.io.packed import read_at, unpack_12bit

__all__ = ["PhotronFrames", "read_cih"]

#: The pixel layouts of an MRAW file this reader takes (Color Bit).
BITS = (8, 12, 16)


def read_cih(path):
    """The numbers of a ``.cih`` or ``.cihx`` header that reading needs.

    Returns
    -------
    dict
        ``record_rate_hz``, ``width``, ``height``, ``frames``, ``bits`` (bits
        a pixel is stored in), ``effective_bits`` (of which carry data),
        ``trigger_frame`` (the frame number of the first frame: negative when
        recorded before the trigger), ``colour`` ('Mono' or 'Color'),
        ``file_format``.

    Raises
    ------
    InputError
        Naming the file and the entry missing or not a number.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "a.cih")
    >>> _ = open(path, "w").write("#Camera Information Header\\nRecord Rate(fps) : 5000\\n"
    ...     "Total Frame : 10\\nImage Width : 64\\nImage Height : 32\\nColor Bit : 12\\n"
    ...     "Start Frame : -4\\nFile Format : MRaw\\n")
    >>> h = read_cih(path)
    >>> h["record_rate_hz"], h["frames"], (h["width"], h["height"]), h["bits"], h["trigger_frame"]
    (5000.0, 10, (64, 32), 12, -4)
    """
    path = os.fspath(path)
    entries = _cihx_entries(path) if path.lower().endswith(".cihx") else _cih_entries(path)

    def number(key, kind=int, default=None):
        value = entries.get(key)
        if value is None:
            if default is not None:
                return default
            raise InputError(f"{path}: the header has no {key!r}")
        try:
            return kind(float(value)) if kind is int else kind(value)
        except ValueError:
            raise InputError(f"{path}: {key} {value!r} is not a number") from None
    bits = number("Color Bit")
    header = {"record_rate_hz": number("Record Rate(fps)", float),
              "width": number("Image Width"), "height": number("Image Height"),
              "frames": number("Total Frame"), "bits": bits,
              "effective_bits": number("EffectiveBit Depth", default=bits),
              "trigger_frame": number("Start Frame", default=0),
              "colour": entries.get("Color Type", "Mono"),
              "file_format": entries.get("File Format", "MRaw")}
    if header["file_format"].lower() != "mraw":
        raise InputError(f"{path}: File Format {header['file_format']!r}; fantrack reads MRaw")
    if bits not in BITS or header["colour"].lower() not in ("mono", "monochrome"):
        raise InputError(f"{path}: {header['colour']} frames of {bits} bits; fantrack reads "
                         f"monochrome MRAW of {', '.join(map(str, BITS))} bits")
    for key in ("width", "height", "frames"):
        if header[key] < 1:
            raise InputError(f"{path}: {key} {header[key]} must be 1 or more")
    if not (np.isfinite(header["record_rate_hz"]) and header["record_rate_hz"] > 0):
        raise InputError(f"{path}: record rate {header['record_rate_hz']!r} must be positive")
    return header


def _cih_entries(path):
    """'Key : value' lines of a text header, to its first empty line."""
    entries = {}
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if not line.strip():
                    break
                key, sep, value = line.rstrip("\r\n").partition(" : ")
                if sep:
                    entries[key.strip()] = value.strip()
    except OSError as exc:
        raise InputError(f"cannot read {path!r}: {exc.strerror or exc}") from None
    return entries


#: Where each entry of a text header sits in an XML one (cih/...).
_CIHX_PATHS = {"Record Rate(fps)": "recordInfo/recordRate", "Total Frame": "frameInfo/totalFrame",
               "Start Frame": "frameInfo/startFrame",
               "Image Width": "imageDataInfo/resolution/width",
               "Image Height": "imageDataInfo/resolution/height",
               "Color Bit": "imageDataInfo/colorInfo/bit",
               "Color Type": "imageDataInfo/colorInfo/type",
               "EffectiveBit Depth": "imageDataInfo/effectiveBit/depth",
               "File Format": "imageFileInfo/fileFormat"}


def _cihx_entries(path):
    """The entries of an XML header (the ``<cih>`` element, after any binary lead-in)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise InputError(f"cannot read {path!r}: {exc.strerror or exc}") from None
    start, end = data.find(b"<cih>"), data.rfind(b"</cih>")
    if start < 0 or end < 0:
        raise InputError(f"{path}: no <cih> element: not a Photron .cihx header")
    try:
        root = ElementTree.fromstring(data[start:end + len(b"</cih>")])
    except ElementTree.ParseError as exc:
        raise InputError(f"{path}: the header's XML cannot be read ({exc})") from None
    entries = {}
    for key, where in _CIHX_PATHS.items():
        node = root.find(where)
        if node is not None and node.text is not None:
            entries[key] = node.text.strip()
    return entries


class PhotronFrames:
    """The frames of a ``.cih``/``.cihx`` header's ``.mraw`` by index (uint8,
    or uint16 for 12 and 16 bits), each read from the file when asked for;
    ``header`` holds the camera's numbers (:func:`read_cih`).

    Raises
    ------
    InputError
        For a header that cannot be read, no .mraw beside it, or an .mraw
        shorter than the frames the header announces.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> _ = open(os.path.join(d, "a.cih"), "w").write("Record Rate(fps) : 2000\\n"
    ...     "Total Frame : 3\\nImage Width : 4\\nImage Height : 2\\nColor Bit : 16\\n")
    >>> np.arange(24, dtype="<u2").tofile(os.path.join(d, "a.mraw"))
    >>> frames = PhotronFrames(os.path.join(d, "a.cih"))
    >>> len(frames), frames[2].tolist(), frames.header["record_rate_hz"]
    (3, [[16, 17, 18, 19], [20, 21, 22, 23]], 2000.0)
    """

    def __init__(self, path):
        path = os.fspath(path)
        self.header = header = read_cih(path)
        mraw = os.path.splitext(path)[0] + ".mraw"
        if not os.path.isfile(mraw):
            raise InputError(f"{path}: no {os.path.basename(mraw)} beside it (the frames)")
        w, h, n, bits = header["width"], header["height"], header["frames"], header["bits"]
        if bits == 12 and (w * h) % 2:
            raise InputError(f"{path}: 12-bit frames of an odd number of pixels ({w}x{h})")
        frame_bytes = w * h * bits // 8
        size = os.path.getsize(mraw)
        if size < n * frame_bytes:
            raise InputError(f"{mraw}: {size} bytes, but the header announces {n} frames of "
                             f"{w}x{h} at {bits} bits ({n * frame_bytes} bytes)")
        self._file = open(mraw, "rb")
        self._frame_bytes, self.n_frames = frame_bytes, n
        self.shape, self.dtype = (h, w), np.dtype(np.uint8 if bits == 8 else np.uint16)
        self.description = f"Photron {os.path.basename(path)} ({w}x{h}, {bits} bit)"

    def __len__(self):
        return self.n_frames

    def __getitem__(self, index):
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame {index} of {self.n_frames}")
        h, w = self.shape
        # Read, not memory-mapped: a long file's pages never pile up in memory.
        raw = read_at(self._file, index * self._frame_bytes, self._frame_bytes)
        if self.header["bits"] == 12:
            return unpack_12bit(raw, w * h).reshape(h, w)
        return raw.view(np.uint8 if self.header["bits"] == 8 else "<u2").astype(
            self.dtype, copy=False).reshape(h, w)

    def close(self):
        self._file.close()
