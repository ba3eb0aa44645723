"""Multi-page TIFF stacks (8 to 16 bits a pixel), a page read when asked for,
through tifffile (``pip install "fantrack[camera]"``)."""
from __future__ import annotations

import os

import numpy as np

from fantrack._validation import InputError

__all__ = ["TiffStack"]


class TiffStack:
    """The pages of a TIFF file by index, as stored (uint8 or uint16; a
    12-bit camera's frames come as uint16).

    Raises
    ------
    InputError
        When tifffile is not installed (naming the extra), or the file is not
        a TIFF it can read, or holds no page.

    Examples
    --------
    >>> import os, tempfile
    >>> import tifffile
    >>> path = os.path.join(tempfile.mkdtemp(), "stack.tif")
    >>> tifffile.imwrite(path, np.arange(24, dtype=np.uint16).reshape(3, 2, 4),
    ...                  photometric="minisblack")         # three grey pages
    >>> stack = TiffStack(path)
    >>> len(stack), stack[1].tolist(), stack.dtype
    (3, [[8, 9, 10, 11], [12, 13, 14, 15]], dtype('uint16'))
    >>> stack.close()
    """

    def __init__(self, path):
        try:
            import tifffile
        except ImportError:
            raise InputError(f"{path}: a TIFF stack needs tifffile: pip install "
                             f"\"fantrack[camera]\"") from None
        self.path = os.fspath(path)
        try:
            self._file = tifffile.TiffFile(self.path)
            self._pages = self._file.pages
            n = len(self._pages)
            first = self._pages[0] if n else None
        except (OSError, ValueError, tifffile.TiffFileError) as exc:
            raise InputError(f"cannot read {self.path!r} as a TIFF: {exc}") from None
        if first is None:
            self._file.close()
            raise InputError(f"{self.path}: a TIFF with no page")
        self.n_frames = n
        self.shape, self.dtype = tuple(first.shape[:2]), np.dtype(first.dtype)
        self.bits = int(first.bitspersample)
        self.description = (f"TIFF stack {os.path.basename(self.path)} ({n} pages of "
                            f"{self.shape[1]}x{self.shape[0]}, {self.bits} bit)")

    def __len__(self):
        return self.n_frames

    def __getitem__(self, index):
        try:
            return self._pages[index].asarray()
        except (OSError, ValueError) as exc:
            raise InputError(f"{self.path}: page {index} cannot be read: {exc}") from None

    def close(self):
        self._file.close()
