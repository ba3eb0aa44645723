"""Raw pixel data of camera files: packed 10- and 12-bit values unpacked to
uint16 (high bits first), and positional reads of a frame's bytes."""
from __future__ import annotations

import os

import numpy as np

from fantrack._validation import InputError

__all__ = ["unpack_10bit", "unpack_12bit", "read_at"]


def unpack_10bit(packed, count):
    """``count`` 10-bit values from ``packed`` bytes (five bytes, four values,
    high bits first) as uint16.

    Examples
    --------
    >>> bits = "1111111111" "0000000001" "1000000000" "0101010101"
    >>> data = np.array([int(bits[i:i + 8], 2) for i in range(0, 40, 8)], np.uint8)
    >>> unpack_10bit(data, 4).tolist()
    [1023, 1, 512, 341]
    """
    b = np.asarray(packed, np.uint8)[: (count + 3) // 4 * 5].reshape(-1, 5).astype(np.uint16)
    out = np.empty((len(b), 4), np.uint16)
    out[:, 0] = (b[:, 0] << 2) | (b[:, 1] >> 6)
    out[:, 1] = ((b[:, 1] & 0x3F) << 4) | (b[:, 2] >> 4)
    out[:, 2] = ((b[:, 2] & 0x0F) << 6) | (b[:, 3] >> 2)
    out[:, 3] = ((b[:, 3] & 0x03) << 8) | b[:, 4]
    return out.reshape(-1)[:count]


def unpack_12bit(packed, count):
    """``count`` 12-bit values from ``packed`` bytes (three bytes, two values,
    the first value's high bits first, as Photron stores them) as uint16.

    Examples
    --------
    >>> unpack_12bit(np.array([0xAB, 0xCD, 0xEF], np.uint8), 2).tolist() == [0xABC, 0xDEF]
    True
    """
    triples = np.asarray(packed, np.uint8)[: count // 2 * 3].reshape(-1, 3).astype(np.uint16)
    out = np.empty((len(triples), 2), np.uint16)
    out[:, 0] = (triples[:, 0] << 4) | (triples[:, 1] >> 4)
    out[:, 1] = ((triples[:, 1] & 0x0F) << 8) | triples[:, 2]
    return out.reshape(-1)[:count]


def read_at(file, offset, size):
    """``size`` bytes of an open binary ``file`` from ``offset`` as a new uint8
    array, read straight into it (positional: safe from several threads);
    InputError where the file ends first.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryFile() as fh:
    ...     _ = fh.write(bytes(range(10))); fh.flush()
    ...     read_at(fh, 3, 4).tolist()
    [3, 4, 5, 6]
    """
    out = np.empty(size, np.uint8)
    got = os.preadv(file.fileno(), [out], offset)
    if got < size:
        raise InputError(f"{file.name}: ends at byte {offset + got}, inside a frame "
                         f"({size} bytes from {offset}): cut short?")
    return out
