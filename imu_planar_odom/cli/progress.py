"""Terminal progress for the command-line tools: one self-overwriting stderr line, or nothing."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """
    A ``progress(done, total)`` callback that draws ``label: 42% (420/1000)`` on a terminal.

    It draws only when the stream is a terminal and not ``quiet``, and only once ``delay_s`` has
    passed since creation, so short jobs print nothing; redraws are throttled to ``interval_s``.
    Call :meth:`close` (or use it as a context manager) to erase the line.

    :param label: what is progressing, e.g. ``'reading'``.
    :param stream: where to draw; stderr by default.
    :param quiet: never draw.
    :param delay_s: seconds before the first draw.
    :param interval_s: minimum seconds between draws.
    :param unit: ``'B'`` to show byte counts as MB, else counts are shown as they are.
    """

    def __init__(self, label: str, stream: TextIO | None = None, quiet: bool = False,
                 delay_s: float = 0.5, interval_s: float = 0.1, unit: str = '') -> None:
        """Remember the settings; nothing is drawn yet."""
        self.label = label
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, 'isatty', None)
        self.enabled = not quiet and bool(isatty and isatty())
        self.delay_s = delay_s
        self.interval_s = interval_s
        self._start = time.monotonic()
        self._last = -float('inf')
        self._drawn = False

    def __call__(self, done: int, total: int) -> None:
        """Redraw the line for ``done`` of ``total`` units, if due."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._start < self.delay_s or now - self._last < self.interval_s:
            return
        self._last = now
        pct = 100.0 * done / total if total > 0 else 100.0
        if self.unit == 'B':
            amount = f'{done / 1e6:.1f}/{total / 1e6:.1f} MB'
        else:
            amount = f'{done}/{total}'
        self.stream.write(f'\r{self.label}: {pct:3.0f}% ({amount})\x1b[K')
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Erase the line if anything was drawn."""
        if self._drawn:
            self.stream.write('\r\x1b[K')
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> Progress:
        """Return self."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Erase the line."""
        self.close()
