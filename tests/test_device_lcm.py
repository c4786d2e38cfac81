"""The LCM bridge in process (``memq://``): a device speaking LCM behind the host's ZeroMQ link."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from iras_drake.device.conformance import run_checks
from iras_drake.device.emulator import DeviceConfig, DeviceCore
from iras_drake.device.host import DeviceLinkConfig, HostLink
from iras_drake.device.lcm_bridge import COMMAND_CHANNEL, STATUS_CHANNEL, LcmBridge
from iras_drake.device.transport import DeviceClient, DeviceServer, new_key

pytestmark = pytest.mark.xdist_group("device_wallclock")  # the watchdog check sleeps on the clock
#: The device's command watchdog here: the device and the host share one Python process (and its
#: GIL), so this tests the relay, not the timing (that is the emulator's tests' and the benchmark's).
BOUND_S = 0.2


@pytest.fixture(scope="module")
def bridged():
    """Bridge and an LCM device (the emulator's core and plant) on one memq LCM, in one thread."""
    from pydrake.lcm import DrakeLcm

    from iras_drake.diagram import reference_trajectory
    from iras_drake.scenario import Scenario
    from iras_drake.systems.device_plant import EmulatedTrainer

    sc = Scenario()
    core = DeviceCore(EmulatedTrainer(sc.plant, sc.sensors, reference_trajectory(sc.trajectory).q[0]),
                      DeviceConfig(bound_s=BOUND_S))
    lcm = DrakeLcm("memq://")

    def on_command(frame: bytes) -> None:  # the device's side: answers on the status channel
        lcm.Publish(STATUS_CHANNEL, core.handle(bytes(frame)))
        core.after_reply()
    lcm.Subscribe(COMMAND_CHANNEL, on_command)
    key = new_key()
    bridge = LcmBridge(DeviceServer("tcp://127.0.0.1:0", key), lcm)
    stop = []

    def loop() -> None:
        nxt = time.monotonic()
        while not stop:
            bridge.step(0.0005)
            bridge.lcm.HandleSubscriptions(0)  # the statuses the device just published
            if time.monotonic() >= nxt:
                core.tick()
                nxt += 0.001
    th = threading.Thread(target=loop, daemon=True)
    th.start()
    yield bridge, core, key
    stop.append(True)
    th.join()
    bridge.server.close()


def test_a_host_drives_an_lcm_device_through_the_bridge(bridged):
    bridge, core, key = bridged
    ep = bridge.server.endpoint
    link = HostLink(DeviceClient(ep, key),
                    DeviceLinkConfig(endpoint=ep, status_bound_s=1.0, reply_wait_s=0.01))
    try:
        assert link.start() is not None
        # 50 effort commands answered through the bridge (this tests the relay, not its timing: a
        # command the ZeroMQ pipe could not take at once on a loaded machine is sent at the next step)
        deadline = time.monotonic() + 20.0
        while link.report()["answered"] < 51 and time.monotonic() < deadline:
            assert link.step(np.zeros(10)) is not None, link.report()
            time.sleep(0.001)
        assert link.ok and link.report()["answered"] >= 51, link.report()
        assert link.modes_sent["EFFORT"] >= core.counts["effort_commands"] >= 50
        assert bridge.counts["statuses"] >= 51
        link.hold()
    finally:
        link.client.close()


def test_the_conformance_check_passes_through_the_bridge(bridged):
    bridge, _, key = bridged
    ep = bridge.server.endpoint
    client, stranger = DeviceClient(ep, key), DeviceClient(ep, new_key())
    time.sleep(0.1)
    try:
        results = run_checks(client, BOUND_S, 1.0, stranger)
    finally:
        client.close()
        stranger.close()
    assert all(r.passed for r in results), [r for r in results if not r.passed]
