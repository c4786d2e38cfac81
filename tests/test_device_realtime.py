"""The Diagram against the device emulator in its own process, at the wall clock.

These tests run serially: all in one xdist group (``--dist loadgroup`` is in the project's pytest
options), and they are short. Their bounds are loose enough for a loaded 2-core machine; the
tight figures are the benchmark's (``benchmarks/device.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.device.host import DeviceLinkConfig, HostFault, HostLink
from iras_drake.device.messages import Mode
from iras_drake.device.transport import DeviceClient, load_key, write_key
from iras_drake.diagram import build_diagram
from iras_drake.experiments.device import device_scenario, run_realtime
from iras_drake.experiments.guidance import run_guidance
from iras_drake.scenario import load_scenario, scenarios_dir

pytestmark = pytest.mark.xdist_group("device_wallclock")

BOUND_MS = 20.0
SLACK_MS = 50.0
#: Both ends run at this SCHED_FIFO priority when the machine permits it (iras_drake.device.realtime):
#: a 1 kHz loop cannot keep its period on a 2-core machine loaded by other work otherwise.
RT = 10


class Emulator:
    """``iras device-emulator`` in a subprocess; ``events``: its JSON lines as they come."""

    def __init__(self, key_file, *extra: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "iras_drake.cli", "device-emulator", "--endpoint", "tcp://127.0.0.1:0",
             "--key-file", str(key_file), "--rt-priority", str(RT), *extra],
            stdout=subprocess.PIPE, text=True)
        self.events: list[dict] = []
        self._ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        assert self._ready.wait(120), "the emulator did not start"
        self.endpoint = self.events[0]["endpoint"]

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.events.append(json.loads(line))
            self._ready.set()

    def of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["event"] == kind]

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(20)
        time.sleep(0.1)
        summary = self.of("summary")
        return summary[-1] if summary else {}


@pytest.fixture(scope="module")
def key_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("device") / "device.key"
    write_key(p)
    return p


@pytest.fixture(scope="module")
def emulator(key_file):
    emu = Emulator(key_file)
    yield emu
    emu.stop()


@pytest.fixture(scope="module")
def scenario():
    sc = load_scenario(scenarios_dir() / "complete_guidance.yaml")
    sc.hand.mode = "none"  # the unattended tracking test of 3.4.1
    return sc


@pytest.fixture(scope="module")
def device_diagram(scenario, emulator, key_file):
    return build_diagram(device_scenario(scenario, emulator.endpoint, str(key_file)))


def test_conformance_passes_against_the_emulator_and_fails_against_a_broken_one(emulator, key_file, capsys):
    assert main(["device-check", "--endpoint", emulator.endpoint, "--key-file", str(key_file)]) == 0
    assert "13/13 checks passed" in capsys.readouterr().out
    broken = Emulator(key_file, "--broken", "no_watchdog")
    try:
        assert main(["device-check", "--endpoint", broken.endpoint, "--key-file", str(key_file)]) == 1
        out = capsys.readouterr().out
        assert "FAIL  command_watchdog" in out and "PASS  handshake" in out
    finally:
        broken.stop()


def test_tracking_against_the_emulator_matches_the_in_process_run(scenario, device_diagram):
    duration = 3.0
    dev = run_realtime(device_diagram, duration, rt_priority=RT)
    if dev.link["faults"]:  # one stall beyond the 20 ms bound on a loaded machine faults a run
        first = dev.link  # (correctly: see the fault tests); run once more, keep the first's report
        dev = run_realtime(device_diagram, duration, rt_priority=RT)
        assert dev.link["faults"] == [], (first, dev.link)
    assert dev.ok.all() and dev.link["dropped_per_10k"] <= 10
    assert "overruns_per_10k" in dev.link and dev.link["round_trip_us"]["p50"] > 0
    ref = run_guidance(build_diagram(scenario), duration)
    for arm in ("left", "right"):
        # the RMS tip error is at most 25 % above the in-process run's (the driver samples half a
        # period after the controllers, so the device loop can track better than the in-process
        # one); the maximum, which one late period on a loaded machine sets, within a looser bound
        assert dev.errors.tip_rms_m[arm] <= 1.25 * ref.errors.tip_rms_m[arm], \
            (arm, dev.errors.tip_rms_m, ref.errors.tip_rms_m, dev.link)
        assert dev.errors.tip_max_m[arm] <= 4.0 * ref.errors.tip_max_m[arm] + 0.2e-3


def test_stopping_the_host_brakes_the_emulator_within_its_bound(device_diagram, emulator):
    from pydrake.systems.analysis import Simulator

    n_before = len(emulator.of("brake"))
    ctx = device_diagram.create_context()
    sim = Simulator(device_diagram.diagram, ctx)
    sim.set_target_realtime_rate(1.0)
    from iras_drake.device.realtime import realtime_priority

    with realtime_priority(RT):
        sim.Initialize()
        sim.AdvanceTo(0.4)  # then the host stops: no more commands, no hold
    link = device_diagram.parts.station.device.link
    last_ns = link.stats.send_ns[-1]
    time.sleep(0.3)
    brakes = [e for e in emulator.of("brake")[n_before:] if e["t_ns"] > last_ns]
    assert brakes, emulator.events[-5:]
    brake_ms = (brakes[0]["t_ns"] - last_ns) * 1e-6
    assert BOUND_MS <= brake_ms <= BOUND_MS + SLACK_MS, brake_ms
    assert "no command" in brakes[0]["why"]


def test_killing_the_emulator_faults_the_host_and_holds(scenario, key_file):
    emu = Emulator(key_file)
    built = build_diagram(device_scenario(scenario, emu.endpoint, str(key_file)))
    killed = []

    def kill():
        emu.proc.kill()
        killed.append(time.monotonic_ns())

    run = run_realtime(built, 1.2, on_time={0.6: kill}, rt_priority=RT)
    link = built.parts.station.device.link
    emu.stop()
    assert link.fault & HostFault.STATUS_LATE, run.link
    fault_ms = (link.fault_ns - killed[0]) * 1e-6
    assert 0 < fault_ms <= BOUND_MS + SLACK_MS, fault_ms
    assert run.ok[: int(0.5 * 100)].all() and not run.ok[-10:].any()  # logged at 100 Hz
    assert np.isnan(run.q[-1]).all()  # nothing recorded as if it were good
    from iras_drake.control.supervisor import FLAG_NAMES

    flags = built.loggers["supervisor_flags"].FindLog(run.context).data()
    assert flags[FLAG_NAMES.index("estop"), -1] == 1.0  # the supervisor holds the arms
    assert link.modes_sent["HOLD"] > 0 and link.report()["faults"][0] == "status_late"


def test_an_unhomed_device_is_not_driven(key_file):
    emu = Emulator(key_file, "--unhomed")
    link = HostLink(DeviceClient(emu.endpoint, load_key(key_file)), DeviceLinkConfig(endpoint=emu.endpoint))
    try:
        link.start()
        for _ in range(20):
            assert link.step(np.full(10, 0.5)) is None
            time.sleep(0.001)
    finally:
        link.client.close()
        summary = emu.stop()
    assert link.fault == HostFault.NOT_HOMED and link.modes_sent["EFFORT"] == 0
    assert link.modes_sent[Mode.HOLD.name] == 20
    assert summary["effort_commands"] == 0
