"""Real-time scheduling for the device loop (Linux ``SCHED_FIFO``), pure ``os``.

A 1 kHz loop shares the CPU with everything else on the machine; on a loaded machine the
scheduler can wake it milliseconds late, and every late wake-up is an overrun on the host and a
late command at the device. A real-time priority lets the loop preempt ordinary processes when
it wakes; it sleeps the rest of each period, and Linux' real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``) keeps 5 % of each core for everything else. Off by
default; needs ``CAP_SYS_NICE`` (or root); when refused, the loop runs at normal priority and
:func:`realtime_priority` says so.

A priority does not make the wake-up itself fast: an idle core sleeps in its idle state, and
leaving it takes time (on a virtual machine, a halt to the hypervisor and back: on the 2-core
machine of the benchmarks, most of a loopback round trip). So while the priority is held the
process also holds a CPU wake-up latency request of 0 us (Linux PM QoS, ``/dev/cpu_dma_latency``,
as real-time tools such as ``cyclictest`` do): idle cores poll instead of halting, at the cost of
their power, until the block ends. It needs root; without it only the priority is held.

Python's cyclic garbage collector is the other stall: on the emulator's process a young
generation's collection took 0.1-0.6 ms and an older one's up to 2.8 ms, each delaying the answer
to the command that fell on it (a full one of the training Diagram's objects takes tens of ms,
beyond the 20 ms watchdogs). :func:`no_gc_pauses` keeps it out of a loop.
"""

from __future__ import annotations

import contextlib
import gc
import os
import struct

CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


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
        with cpu_wake_latency(0):
            yield True
    finally:
        _restore(old)


@contextlib.contextmanager
def cpu_wake_latency(max_us: int = 0):
    """Hold a PM QoS request that no core takes longer than ``max_us`` (us) to wake, inside the
    block (``/dev/cpu_dma_latency``; the kernel honours the lowest request held). Yields True when
    held, False when the device is absent or not writable (the block runs all the same)."""
    try:
        fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
    except OSError:
        yield False
        return
    try:
        try:
            os.write(fd, struct.pack("i", max(0, int(max_us))))
        except OSError:
            yield False
            return
        yield True
    finally:
        os.close(fd)


def _restore(old: dict) -> None:
    for tid, (policy, param) in old.items():
        try:
            os.sched_setscheduler(tid, policy, param)
        except OSError:  # the thread has ended
            pass


@contextlib.contextmanager
def no_gc_pauses():
    """No cyclic garbage collection inside the block. What exists on entry is frozen (never
    scanned again: a loop's own objects are made before it); the collector runs again after the
    block. The loops allocate no reference cycles, so nothing accumulates meanwhile."""
    was = gc.isenabled()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
        gc.unfreeze()
