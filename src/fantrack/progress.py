"""Progress of long work on the terminal: a one-line bar with its rate and time left."""
from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """A one-line progress bar with frames per second on stderr.

    Silent unless enabled and stderr is a terminal; redraws at most 10 times a
    second so that it costs nothing next to tracking.

    Parameters
    ----------
    total : int, optional
        Frames (or items) the work will take; without it the bar shows a count.
    enabled : bool
        False keeps it silent (``--quiet``).
    stream : file, optional
        Where to draw (default stderr).
    label : str
        What the work is, shown before the bar (say, "writing overlay.mp4").

    Examples
    --------
    >>> import io
    >>> bar = Progress(100, stream=io.StringIO())
    >>> bar(25)
    >>> bar.line(now=bar.start + 5.0).split("]")[1].split()[:3]
    ['25/100', 'frames', '5.0']
    """

    def __init__(self, total=None, enabled=True, stream=None, label=""):
        self.label = f"{label} " if label else ""
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.total = total
        self.start = time.perf_counter()
        self.last = 0.0
        self.done = 0

    def __call__(self, frames_done):
        self.done = frames_done
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.1:
            return
        self.last = now
        self.stream.write("\r" + self.line(now))
        self.stream.flush()

    def line(self, now=None):
        """The text of the bar at time ``now`` (for tests)."""
        elapsed = max((now or time.perf_counter()) - self.start, 1e-9)
        rate = self.done / elapsed
        if self.total:
            frac = min(self.done / self.total, 1.0)
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            eta = (self.total - self.done) / rate if rate > 0 else float("inf")
            return (f"{self.label}[{bar}] {self.done}/{self.total} frames  {rate:6.1f} fps  "
                    f"ETA {eta:5.0f} s")
        return f"{self.label}{self.done} frames  {rate:6.1f} fps"

    def close(self):
        """End the bar's line (a bar that never moved leaves none)."""
        if self.enabled and self.done:
            self.stream.write("\r" + self.line() + "\n")
            self.stream.flush()
