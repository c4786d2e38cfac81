"""The device loop's real-time scheduling (iras_drake.device.realtime): the priority of every
thread and the CPU wake-up latency request, both held only inside the block."""

from __future__ import annotations

import os
import struct
import threading

import pytest

from iras_drake.device import realtime
from iras_drake.device.realtime import cpu_wake_latency, realtime_priority

# the wake-up latency target is the machine's: beside the other tests that hold it (the device
# runs at a real-time priority), never at the same time as them
pytestmark = pytest.mark.xdist_group("device_wallclock")


def _latency_target_us() -> int | None:
    """The kernel's current CPU wake-up latency target (us), None when it cannot be read."""
    try:
        fd = os.open(realtime.CPU_LATENCY_DEVICE, os.O_RDONLY)
    except OSError:
        return None
    try:
        return struct.unpack("i", os.read(fd, 4))[0]
    finally:
        os.close(fd)


def test_priority_zero_changes_nothing():
    before = os.sched_getscheduler(0)
    with realtime_priority(0) as granted:
        assert granted is False
        assert os.sched_getscheduler(0) == before


def test_a_granted_priority_holds_every_thread_and_the_wake_up_latency_inside_the_block_only():
    before_target = _latency_target_us()
    started = threading.Event()
    done = threading.Event()
    worker = threading.Thread(target=lambda: (started.set(), done.wait(10)), daemon=True)
    worker.start()
    started.wait(5)
    try:
        with realtime_priority(10) as granted:
            if not granted:
                pytest.skip("this machine refuses SCHED_FIFO (no CAP_SYS_NICE)")
            # every thread of the process, not only the caller (ZeroMQ's I/O threads carry the link)
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getscheduler(worker.native_id) == os.SCHED_FIFO
            if before_target is not None:
                assert _latency_target_us() == 0
        assert os.sched_getscheduler(0) == os.SCHED_OTHER
        assert os.sched_getscheduler(worker.native_id) == os.SCHED_OTHER
        if before_target is not None:
            assert _latency_target_us() == before_target
    finally:
        done.set()
        worker.join(5)


def test_the_wake_up_latency_request_without_its_device_runs_the_block_unheld(monkeypatch, tmp_path):
    monkeypatch.setattr(realtime, "CPU_LATENCY_DEVICE", str(tmp_path / "no_such_device"))
    ran = []
    with cpu_wake_latency(0) as held:
        ran.append(held)
    assert ran == [False]
