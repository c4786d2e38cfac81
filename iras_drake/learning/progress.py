"""A tiny progress display on stderr (no dependency): ``[#####-----]  50% stage``."""

from __future__ import annotations

import sys
import time


class Progress:
    """Callable ``progress(stage, fraction)`` that redraws one status line on ``stream``."""

    def __init__(self, label: str = "", stream=None, width: int = 24, enabled: bool = True) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def __call__(self, stage: str, fraction: float) -> None:
        if not self.enabled:
            return
        f = min(max(float(fraction), 0.0), 1.0)
        n = int(round(f * self.width))
        bar = "#" * n + "-" * (self.width - n)
        el = time.perf_counter() - self.t0
        end = "\n" if f >= 1.0 else ""
        self.stream.write(f"\r{self.label}[{bar}] {100 * f:3.0f}% {el:6.1f} s  {stage:<28}{end}")
        self.stream.flush()
