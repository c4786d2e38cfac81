"""Real-time scheduling for the device loop (Linux ``SCHED_FIFO``), pure ``os``.

A 1 kHz loop shares the CPU with everything else on the machine; on a loaded machine the
scheduler can wake it milliseconds late, and every late wake-up is an overrun on the host and a
late command at the device. A real-time priority lets the loop preempt ordinary processes when
it wakes; it sleeps the rest of each period, and Linux' real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``) keeps 5 % of each core for everything else. Off by
default; needs ``CAP_SYS_NICE`` (or root); when refused, the loop runs at normal priority and
:func:`realtime_priority` says so.
"""

from __future__ import annotations

import contextlib
import os


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


@contextlib.contextmanager
def realtime_priority(priority: int = 0):
    """Run every thread of this process (the loop and ZeroMQ's I/O threads, which carry its
    messages) at ``SCHED_FIFO`` ``priority`` (1-99) inside the block; 0: unchanged. Threads
    started inside the block inherit it. Yields True when the priority was granted."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        yield False
        return
    param = os.sched_param(min(int(priority), 99))
    old = {}
    try:
        for tid in _threads():
            old[tid] = os.sched_getscheduler(tid), os.sched_getparam(tid)
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
    except (PermissionError, OSError):
        _restore(old)
        yield False
        return
    try:
        yield True
    finally:
        _restore(old)


def _restore(old: dict) -> None:
    for tid, (policy, param) in old.items():
        try:
            os.sched_setscheduler(tid, policy, param)
        except OSError:  # the thread has ended
            pass
