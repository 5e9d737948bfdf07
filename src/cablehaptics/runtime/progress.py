"""A text progress bar for :func:`~cablehaptics.runtime.run_loop`'s ``progress`` callback."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """Draws ``[#####.....]  42%  4.2 / 10.0 s`` on one line, redrawn in place.

    Args:
        stream: Where to draw (default: stderr).
        width: Number of characters of the bar.

    Call it as ``bar(t, duration)`` (device time [s] and run length [s]); it ends the line when
    t reaches the duration, or on :meth:`close`.
    """

    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.width = int(width)
        self.closed = False
        self.last = ""

    def __call__(self, t: float, duration: float) -> None:
        if self.closed:
            return
        frac = 0.0 if duration <= 0 else min(max(t / duration, 0.0), 1.0)
        filled = int(frac * self.width)  # never ahead of the run
        self.last = (
            f"[{'#' * filled}{'.' * (self.width - filled)}] {100 * frac:3.0f}%  "
            f"{t:.1f} / {duration:.1f} s"
        )
        self.stream.write("\r" + self.last)
        self.stream.flush()
        if frac >= 1.0:
            self.close()

    def close(self) -> None:
        """End the bar's line (idempotent)."""
        if not self.closed:
            self.closed = True
            self.stream.write("\n")
            self.stream.flush()
