"""A minimal progress bar on stderr for long analysis runs (no dependency).

It draws only when stderr is a terminal or when forced, so tests and pipes stay quiet.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Counts work units and redraws one line on stderr at most every 0.2 s.

    Parameters
    ----------
    label
        Text in front of the bar.
    total
        Number of work units (any unit: samples, chunks, designs).
    enabled
        Draw the bar; default: only when the stream is a terminal.
    stream
        Where to draw (stderr).

    Examples
    --------
    >>> with Progress("workspace", 10, enabled=False) as bar:
    ...     for _ in range(10):
    ...         bar.advance()
    """

    def __init__(self, label: str, total: int, enabled: bool | None = None,
                 stream: TextIO | None = None) -> None:
        self.label = label
        self.total = max(int(total), 1)
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._start = time.perf_counter()
        self._last = 0.0

    def __enter__(self) -> Progress:
        self._draw(force=True)
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        # finished work is all of it, even where early rejection made the estimate too high
        self.done = self.total if exc_type is None else min(self.done, self.total)
        self._draw(force=True)
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def advance(self, units: int = 1) -> None:
        """Add ``units`` of finished work and redraw if due."""
        self.done += units
        self._draw()

    def grow(self, units: int) -> None:
        """Add ``units`` to the total (work discovered on the way)."""
        self.total += max(int(units), 0)
        self._draw()

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = min(self.done / self.total, 1.0)
        width = 30
        fill = int(round(frac * width))
        elapsed = now - self._start
        self.stream.write(f"\r{self.label:<14} [{'#' * fill}{'.' * (width - fill)}] "
                          f"{100 * frac:5.1f}%  {elapsed:6.1f} s")
        self.stream.flush()
