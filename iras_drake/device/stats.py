"""Watchdog and link statistics of the device protocol (pure Python + numpy)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Default bound of both watchdogs (the host's on status, the device's on commands), s.
DEFAULT_BOUND_S = 0.020


@dataclass
class Watchdog:
    """Trips when more than ``bound_s`` passed since the last :meth:`feed` (times in ns)."""

    bound_s: float = DEFAULT_BOUND_S
    last_ns: int | None = None

    def feed(self, now_ns: int) -> None:
        self.last_ns = now_ns

    def age_s(self, now_ns: int) -> float:
        """Seconds since the last feed (inf before the first)."""
        return float("inf") if self.last_ns is None else (now_ns - self.last_ns) * 1e-9

    def late(self, now_ns: int) -> bool:
        return self.age_s(now_ns) > self.bound_s


@dataclass
class LinkStats:
    """What the host measures on the link during a run (kept with the trial).

    ``round_trip_ns``: per answered command, the time from sending it to receiving the status
    that echoes it, as the host took it (with ``reply_wait_s`` 0, at the next period: an upper
    bound); ``send_ns``: the host clock at each command (its spread against the nominal period is
    the jitter); ``late``: commands still unanswered when the next one was sent;
    ``overruns``: control periods the host started more than one period behind the wall clock.
    """

    period_s: float = 0.001
    round_trip_ns: list[int] = field(default_factory=list)
    send_ns: list[int] = field(default_factory=list)
    sent: int = 0
    unsent: int = 0  # commands not sent: no device connected (ZeroMQ queues nothing then)
    answered: int = 0
    late: int = 0
    overruns: int = 0
    steps: int = 0
    behind_s: list[float] = field(default_factory=list)

    def dropped(self) -> int:
        """Commands never answered (the last one may still be in flight)."""
        return max(0, self.sent - self.answered - 1)

    def summary(self) -> dict:
        """Round trip (us: p50, p99, max), jitter (us), drops and overruns per 10k."""
        rt = np.asarray(self.round_trip_ns, float) * 1e-3
        pct = (lambda p: float(np.percentile(rt, p))) if rt.size else (lambda p: float("nan"))
        d = np.diff(np.asarray(self.send_ns, float)) * 1e-3 - self.period_s * 1e6
        return {
            "round_trip_us": {"p50": pct(50), "p99": pct(99), "max": pct(100)},
            "period_jitter_us": {"std": float(d.std()) if d.size else float("nan"),
                                 "p99_abs": float(np.percentile(np.abs(d), 99)) if d.size else float("nan")},
            "sent": self.sent, "unsent": self.unsent, "answered": self.answered, "late": self.late,
            "dropped_per_10k": 1e4 * self.dropped() / max(self.sent, 1),
            "overruns_per_10k": 1e4 * self.overruns / max(self.steps, 1),
            "behind_ms": {"p50": float(np.percentile(self.behind_s, 50)) * 1e3 if self.behind_s else 0.0,
                          "max": float(np.max(self.behind_s)) * 1e3 if self.behind_s else 0.0},
        }
