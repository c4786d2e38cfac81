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
from iras_drake.trainer.tracking import tracking_errors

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


def _device_run(emulator, key_file, out, capsys, duration: float) -> dict:
    code = main(["device-run", "--endpoint", emulator.endpoint, "--key-file", str(key_file), "--duration",
                 str(duration), "--rt-priority", str(RT), "--record", str(out), "--json"])
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    if not lines:  # refused before it ran (one named line on stderr, exit 2): counts as a faulted run
        assert code == 2 and captured.err.strip(), captured
        return {"link": {"faults": [captured.err.strip()]}}
    result = json.loads(lines[-1])
    assert (code == 0) == (result["link"]["faults"] == [])
    return result


def test_tracking_against_the_lockstep_emulator_matches_the_in_process_run(scenario, key_file):
    """The same closed loop through the protocol: ``--lockstep`` steps the emulated plant one period
    per command, so a loaded machine slows the run instead of changing it."""
    import copy

    duration = 3.0
    sc = copy.deepcopy(scenario)
    sc.logging.rate_hz = 1000.0  # one log sample per period: the alignment below is one sample
    ref = run_guidance(build_diagram(sc), duration)
    # watchdogs of 100 ms both ways: this test is about the loop through the protocol, and a stall
    # of a loaded machine beyond 20 ms would fault it (the watchdog tests below keep 20 ms)
    emu = Emulator(key_file, "--lockstep", "--bound-ms", "100")
    try:
        built = build_diagram(device_scenario(sc, emu.endpoint, str(key_file), status_bound_s=0.1))
        run = run_realtime(built, duration, rt_priority=RT)
    finally:
        emu.stop()
    assert run.link["faults"] == [] and run.link["lockstep"] and run.link["late"] == 0, run.link
    assert run.ok.all() and abs(run.t[-1] - duration) < 1e-9
    # the bound on what the host logs: at most 25 % above the in-process run's RMS tip error
    rms_ref = np.mean(list(ref.errors.tip_rms_m.values()))
    assert np.mean(list(run.errors.tip_rms_m.values())) <= 1.25 * rms_ref, (run.errors, ref.errors)
    # and it is the same loop: the driver's state at t is the device's state at t - period (the
    # status of the previous exchange), so compared at the time each state was measured, the
    # device run's RMS tip errors are the in-process run's within 25 % both ways, per arm; the
    # maximum (one instant, at the reference's largest acceleration, t = 2 s) within twice the in-process one
    aligned = tracking_errors(run.q[1:], run.q_ref[:-1])
    for arm, e in ref.errors.tip_rms_m.items():
        assert abs(aligned.tip_rms_m[arm] - e) <= 0.25 * e, (arm, aligned.tip_rms_m, ref.errors.tip_rms_m)
        assert aligned.tip_max_mm()[arm] <= 2.0 * ref.errors.tip_max_mm()[arm], (arm, aligned, ref.errors)


def test_tracking_against_the_free_running_emulator_at_the_wall_clock(emulator, key_file, tmp_path, capsys):
    """The hardware-like emulator (its plant follows the wall clock whatever the host does): the run
    is a trial with the link's figures, and tracks within loose bounds that hold on a loaded 2-core
    machine, where late periods leave an effort acting longer (the benchmark gives the tight
    figures). Up to two runs: one stall beyond the 20 ms bound faults a run (correctly)."""
    from iras_drake.data.format import load_trial

    duration = 2.0
    runs, spare = [], None
    try:
        for attempt in range(2):
            emu = emulator
            if attempt:  # a replay starts only at the reference's start: a fresh emulator
                emu = spare = Emulator(key_file)
            runs.append(_device_run(emu, key_file, tmp_path / f"run{attempt}.h5", capsys, duration))
            if not runs[-1]["link"]["faults"]:
                break
    finally:
        if spare is not None:
            spare.stop()
    clean = [r for r in runs if not r["link"]["faults"]]
    assert clean, [r["link"] for r in runs]
    dev = clean[0]
    link = dev["link"]
    assert not link["lockstep"] and link["dropped_per_10k"] <= 10 and link["round_trip_us"]["p50"] > 0
    assert "overruns_per_10k" in link
    # sub-millimetre RMS, and no run-away: a few stalls of 5-10 ms (no real-time priority, other
    # work on both cores) leave efforts acting that long and cost ~3 mm at one instant
    for arm in ("left", "right"):
        assert dev["tip_rms_mm"][arm] <= 1.0 and dev["tip_max_mm"][arm] <= 10.0, dev
    trial = load_trial(dev["record"])  # the run is a trial, with the link's figures kept in it
    assert trial.meta.extra["device_link"]["sent"] == link["sent"]
    assert abs(trial.time[-1] - duration) < 0.05 and np.isfinite(trial.measured_js).all()


def test_stopping_the_host_brakes_the_emulator_within_its_bound(emulator, key_file):
    from iras_drake.device.realtime import realtime_priority
    from iras_drake.systems.device_station import model_plant
    from iras_drake.systems.force_controller import PlantModel

    model = PlantModel(*model_plant())
    n_before = len(emulator.of("brake"))
    link = HostLink(DeviceClient(emulator.endpoint, load_key(key_file)),
                    DeviceLinkConfig(endpoint=emulator.endpoint, status_bound_s=1.0))
    try:
        with realtime_priority(RT):  # the host holds the arms against gravity for 0.3 s, then stops
            s = link.start()
            t0 = time.perf_counter()
            for i in range(1, 301):
                s = link.step(model.gravity_hold(s.position)) or s
                time.sleep(max(0.0, t0 + i * 1e-3 - time.perf_counter()))
        assert link.ok and link.modes_sent["EFFORT"] == 300, link.report()
        last_ns = link.stats.send_ns[-1]
        time.sleep(0.3)
    finally:
        link.client.close()
    brakes = [e for e in emulator.of("brake")[n_before:] if e["t_ns"] > last_ns]
    assert brakes, emulator.events[-5:]
    brake_ms = (brakes[0]["t_ns"] - last_ns) * 1e-6
    assert BOUND_MS <= brake_ms <= BOUND_MS + SLACK_MS, brake_ms
    assert "no command" in brakes[0]["why"]


def test_killing_the_emulator_faults_the_host_and_holds(scenario, key_file, tmp_path):
    from iras_drake.data.format import load_trial
    from iras_drake.data.trial import TrialMeta
    from iras_drake.scenario import RecorderConfig

    # the host's status watchdog at 100 ms here, a bound that holds on a loaded 2-core machine (the
    # benchmark measures the default 20 ms), and the emulator in lockstep (a late period there does
    # not leave an effort acting longer); a stall beyond the bound before the kill faults a run of
    # its own (correctly): that run does not count, and the test runs again
    bound_ms = 100.0
    for _attempt in range(3):
        emu = Emulator(key_file, "--lockstep")
        sc = device_scenario(scenario, emu.endpoint, str(key_file), status_bound_s=bound_ms / 1e3)
        sc.recorder = RecorderConfig()
        built = build_diagram(sc)
        killed = []

        def kill(emu=emu, killed=killed):
            emu.proc.kill()
            killed.append(time.monotonic_ns())

        record = tmp_path / f"killed{_attempt}.h5"
        run = run_realtime(built, 1.2, on_time={0.6: kill}, rt_priority=RT, record_to=record,
                           meta=TrialMeta("device", "unknown", "guidance", 1, sc.recorder.rate_hz))
        link = built.parts.station.device.link
        emu.stop()
        if killed and link.fault_ns is not None and link.fault_ns > killed[0]:
            break
    assert link.fault & HostFault.STATUS_LATE, run.link
    fault_ms = (link.fault_ns - killed[0]) * 1e-6
    assert 0.9 * bound_ms < fault_ms <= bound_ms + SLACK_MS, fault_ms
    assert run.ok[: int(0.5 * 100)].all() and not run.ok[-10:].any()  # logged at 100 Hz
    assert np.isnan(run.q[-1]).all()  # nothing recorded as if it were good
    from iras_drake.control.supervisor import FLAG_NAMES

    flags = built.loggers["supervisor_flags"].FindLog(run.context).data()
    assert flags[FLAG_NAMES.index("estop"), -1] == 1.0  # the supervisor holds the arms
    assert link.last_mode == Mode.HOLD and link.report()["faults"][0] == "status_late"
    # the recording stopped at the fault: what came before is kept, marked, and nothing after it
    trial = load_trial(record)
    fault_s = trial.meta.extra["device_faulted"]["time_s"]
    assert trial.meta.extra["device_faulted"]["faults"] == ["status_late"] and 0.6 < fault_s < 1.2
    assert np.isfinite(trial.measured_js).all() and 0.55 < trial.time[-1] <= fault_s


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


def test_the_warm_up_compiles_every_kernel_the_loops_call_before_the_wall_clock_counts(tmp_path):
    """After :func:`warm_kernels`, a practice trial and a 3.4.1 run compile or load no kernel
    (no new signature of any): the first call of each, which stalls a 1 kHz loop for 0.3 s, has
    happened before a device run starts."""
    from iras_drake.config import load_yaml
    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.device import warm_kernels
    from iras_drake.experiments.guidance import run_guidance
    from iras_drake.experiments.session import SUBTASKS, TASK, SessionConfig, run_trial, trainee_plan
    from iras_drake.jit import KERNELS
    from iras_drake.scenario import Scenario, scenarios_dir

    warm_kernels()
    before = {id(k): len(k.signatures) for k in KERNELS}
    assert sum(n > 0 for n in before.values()) >= 15  # the loops' kernels, compiled
    training = build_diagram(load_yaml(Scenario, scenarios_dir() / "training_session.yaml"))
    plan = trainee_plan(SessionConfig(out=str(tmp_path), report=False), 2)
    meta = TrialMeta(subject="t", skill_level="trainee", task=TASK, trial_number=2, rate_hz=42.0,
                     subtask_names=SUBTASKS, extra={"phase": "practice"})
    run_trial(training, "practice", plan, tmp_path / "p.h5", meta, None, lambda m: None, 0.3)
    sc = Scenario()
    sc.hand.mode = "none"
    run_guidance(build_diagram(sc), 0.3)
    after = {id(k): len(k.signatures) for k in KERNELS}
    new = [k.py_func.__qualname__ for k in KERNELS if after[id(k)] != before[id(k)]]
    assert not new, f"compiled after the warm-up: {new}"
