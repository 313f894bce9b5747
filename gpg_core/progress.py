"""A dependency-free progress line for long jobs (training, evaluation suites).

On a terminal it redraws one line; in a log file or CI it prints a line at
most every `interval` seconds, so logs stay short.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """Progress towards `total` (any unit: seconds of budget, scenarios, steps)."""

    def __init__(self, total: float, label: str, stream=None, interval: float = 10.0, enabled: bool = True):
        self.total = max(float(total), 1e-9)
        self.label = label
        self.stream = stream or sys.stderr
        self.interval = interval
        self.enabled = enabled
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -float("inf")
        self._started = time.monotonic()

    def update(self, done: float, message: str = "") -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not self._tty and now - self._last < self.interval:
            return
        self._last = now
        share = min(done / self.total, 1.0)
        bar = "#" * int(share * 24)
        line = f"{self.label} [{bar:<24}] {100 * share:5.1f}% {message}"
        if self._tty:
            self.stream.write("\r" + line[:160].ljust(160))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()
