"""A tiny progress counter on stderr (no dependency): ``label  12/120  (3.4 s)``."""

from __future__ import annotations

import sys
import time


class Counter:
    """Prints ``label i/n (elapsed s)`` on stderr at most every ``every_s`` seconds and at the end."""

    def __init__(self, label: str, total: int, every_s: float = 0.5, stream=None, enabled: bool = True):
        self.label, self.total, self.every_s = label, int(total), float(every_s)
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = self._last = time.monotonic()
        self.i = 0

    def step(self, n: int = 1, note: str = "") -> None:
        """Advance by ``n`` and print if due."""
        self.i += n
        now = time.monotonic()
        if self.enabled and (now - self._last >= self.every_s or self.i >= self.total):
            self._last = now
            end = "\n" if self.i >= self.total else "\r"
            self.stream.write(f"{self.label}  {self.i}/{self.total}  ({now - self.t0:.1f} s) {note}{end}")
            self.stream.flush()
