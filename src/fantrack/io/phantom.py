"""Phantom high-speed camera files (``.cine``): greyscale frames of 8 or 16
bits, or packed 10 and 12 bits, read one at a time (never the whole file), with
the record rate and the first frame's number relative to the trigger.

The layout read (all little-endian): the file header (``CI``, the image
count, the first image's number, the offsets of the bitmap header, of the
camera setup and of the table of image offsets, the trigger time), the
bitmap header (width, height, bits a pixel, plain or packed), the setup
(vertical flip at byte 760, the frame rate at 768, the pixels' real depth at
896) and, at each image's offset, an annotation block whose first 32-bit word
is its size, then the image's size and data.
"""
from __future__ import annotations

import datetime
import os
import struct

import numpy as np

from fantrack._validation import InputError
from fantrack.io.packed import read_at, unpack_10bit, unpack_12bit

__all__ = ["CineFrames", "read_cine_header"]

#: Offsets within the camera setup of the fields read.
SETUP_MARK, SETUP_FLIP, SETUP_RATE, SETUP_REAL_BITS = 140, 760, 768, 896
#: The setup's length from which it holds those fields.
SETUP_LENGTH = 0x163C
#: Tagged blocks: each image's time; range data (after which no block is read).
TIME_BLOCK, RANGE_BLOCK = 1002, 1004
#: Bitmap compression: plain pixels, or packed (10 or 12 bits, high bits first).
PLAIN, PACKED = 0, 0x100


def read_cine_header(path):
    """The numbers of a ``.cine`` file that reading it needs.

    Returns
    -------
    dict
        ``record_rate_hz``, ``width``, ``height``, ``frames``, ``bits`` (of
        each pixel's value: 8, 10, 12 or 16), ``packed``, ``bottom_up``,
        ``trigger_frame`` (the first frame's number relative to the trigger),
        ``trigger_time`` (ISO 8601, UTC), ``offsets`` (ndarray of int64: each
        image's position), ``frame_times`` (ndarray: each image's time in
        seconds since the first's, from the file's time block; None without one).

    Raises
    ------
    InputError
        Naming the file and what is not as a greyscale CINE file has it.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "a.cine")
    >>> _ = open(path, "wb").write(b"RIFF" + bytes(60))
    >>> read_cine_header(path)
    Traceback (most recent call last):
    ...
    fantrack.InputError: ...a.cine: not a Phantom CINE file (no 'CI' header)
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(44)
            if len(head) < 44 or head[:2] != b"CI":
                raise InputError(f"{path}: not a Phantom CINE file (no 'CI' header)")
            (_, _, compression, version, _, _, first_no, count, off_bitmap, off_setup,
             off_offsets, fraction, seconds) = struct.unpack("<2sHHHiIiIIIIII", head)
            fh.seek(off_bitmap)
            bitmap = fh.read(40)
            fh.seek(off_setup)
            setup = fh.read(SETUP_REAL_BITS + 4)
            fh.seek(off_offsets)
            offsets = np.frombuffer(fh.read(8 * count), "<i8")
    except (OSError, struct.error) as exc:
        raise InputError(f"cannot read {path!r} as a CINE file: {exc}") from None
    if compression != 0:
        raise InputError(f"{path}: a colour or JPEG-compressed CINE file (compression "
                         f"{compression}); fantrack reads greyscale CINE files")
    if len(bitmap) < 40 or len(setup) < SETUP_REAL_BITS + 4 or len(offsets) < count or count < 1:
        raise InputError(f"{path}: the file ends inside its headers: cut short?")
    _, width, height, _, bit_count, packing = struct.unpack("<IiiHHI", bitmap[:20])
    mark, length = struct.unpack_from("<HH", setup, SETUP_MARK)
    if mark != 0x5453 or length < SETUP_LENGTH:
        raise InputError(f"{path}: a camera setup fantrack does not know (mark {mark:#x}, "
                         f"length {length})")
    flip, = struct.unpack_from("<I", setup, SETUP_FLIP)
    rate, = struct.unpack_from("<I", setup, SETUP_RATE)
    real_bits, = struct.unpack_from("<I", setup, SETUP_REAL_BITS)
    if packing not in (PLAIN, PACKED) or bit_count not in (8, 16) or \
            (packing == PACKED and real_bits not in (10, 12)):
        raise InputError(f"{path}: pixels of {bit_count} bits, compression {packing:#x}, "
                         f"{real_bits} real bits; fantrack reads 8 and 16 bits, and 10 and "
                         f"12 bits packed")
    if width < 1 or height == 0 or rate < 1:
        raise InputError(f"{path}: frames of {width}x{height} at {rate} frames/s")
    trigger = datetime.datetime.fromtimestamp(seconds + fraction / 2 ** 32, datetime.timezone.utc)
    times = _frame_times(path, off_setup + length, off_offsets, count)
    return {"record_rate_hz": float(rate), "width": int(width), "height": abs(int(height)),
            "frames": int(count), "bits": int(real_bits if packing == PACKED else bit_count),
            "packed": packing == PACKED,
            # plain frames are stored bottom row first unless flipped; packed ones the reverse
            "bottom_up": (flip == 0) != (packing == PACKED),
            "trigger_frame": int(first_no), "trigger_time": trigger.isoformat(),
            "offsets": offsets[:count].copy(), "frame_times": times}


def _frame_times(path, start, end, count):
    """Each image's time (seconds since the first image's) from the file's
    time block (tagged block 1002: a TIME64 per image, whole seconds in the
    high 32 bits, their fraction in the low), or None where it has none. The
    tagged blocks follow the setup: a 32-bit size (header included), a 16-bit
    type and a 16-bit flag saying whether another block follows."""
    try:
        with open(path, "rb") as fh:
            while start + 8 <= end:
                fh.seek(start)
                size, kind, more = struct.unpack("<IHH", fh.read(8))
                if size < 8 or start + size > end:
                    return None
                if kind == TIME_BLOCK and size - 8 == 8 * count:
                    stamps = np.frombuffer(fh.read(8 * count), "<u8").astype(np.int64)
                    # (as 32.32 fixed point, from the first: no float64 rounding of the epoch)
                    return (stamps - stamps[0]).astype(np.float64) / 2.0 ** 32
                if kind == RANGE_BLOCK or not more:
                    return None
                start += size
    except (OSError, struct.error):
        return None
    return None


class CineFrames:
    """The frames of a ``.cine`` file by index (uint8, or uint16 for 10 to 16
    bits), each read from the file when asked for; ``header`` holds its numbers
    (:func:`read_cine_header`).

    Examples
    --------
    >>> CineFrames("no-such-file.cine")
    Traceback (most recent call last):
    ...
    fantrack.InputError: cannot read 'no-such-file.cine' as a CINE file: [Errno 2] No such file or directory: 'no-such-file.cine'
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        self.header = h = read_cine_header(self.path)
        self._file = open(self.path, "rb")
        self._size = os.fstat(self._file.fileno()).st_size
        self.shape = (h["height"], h["width"])
        self.dtype = np.dtype(np.uint8 if h["bits"] == 8 else np.uint16)
        self.description = (f"Phantom {os.path.basename(self.path)} ({h['width']}x"
                            f"{h['height']}, {h['bits']} bit)")

    def __len__(self):
        return self.header["frames"]

    def __getitem__(self, index):
        h = self.header
        at = int(h["offsets"][index])
        if at < 0 or at + 8 > self._size:
            raise InputError(f"{self.path}: frame {index} lies outside the file")
        annotation = int(read_at(self._file, at, 4).view("<u4")[0])
        size_at = at + annotation - 4
        if annotation < 8 or size_at + 4 > self._size:
            raise InputError(f"{self.path}: frame {index}'s header is damaged")
        size = int(read_at(self._file, size_at, 4).view("<u4")[0])
        start = at + annotation
        pixels = h["width"] * h["height"]
        if not h["packed"]:
            need = pixels * (h["bits"] // 8)
        else:                     # whole groups: 4 values in 5 bytes, or 2 in 3
            need = -(-pixels // 4) * 5 if h["bits"] == 10 else -(-pixels // 2) * 3
        if size < need or start + need > self._size:
            raise InputError(f"{self.path}: frame {index} holds {size} bytes of the {need} "
                             f"its size needs: cut short or damaged")
        raw = read_at(self._file, start, need)
        if not h["packed"]:
            frame = raw.view(np.uint8 if h["bits"] == 8 else "<u2").astype(self.dtype, copy=False)
        elif h["bits"] == 12:
            frame = unpack_12bit(raw, pixels)
        else:
            frame = unpack_10bit(raw, pixels)
        frame = frame.reshape(self.shape)
        return np.ascontiguousarray(frame[::-1]) if h["bottom_up"] else frame

    def close(self):
        self._file.close()
