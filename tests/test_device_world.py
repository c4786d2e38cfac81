"""The emulated world of ``iras device-emulator``: the emulator-only inputs (stand-in hand, start
pose, presence, pedal, e-stop), refused by a device; the conformance check of both profiles; and
the host Diagram's reaction to each switch at the wall clock."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from iras_drake.conventions import N_JOINTS
from iras_drake.device.conformance import run_checks
from iras_drake.device.emulator import DeviceConfig, DeviceCore, serve
from iras_drake.device.messages import (
    EMULATOR_SIZE,
    Command,
    EmulatorInput,
    EmulatorOp,
    Fault,
    Mode,
    decode_emulator_input,
    decode_status,
    encode_command,
    encode_emulator_input,
)
from iras_drake.device.transport import DeviceClient, DeviceServer, new_key, write_key
from iras_drake.diagram import reference_trajectory
from iras_drake.errors import DeviceError
from iras_drake.scenario import Scenario
from iras_drake.systems.device_plant import EmulatedTrainer

Q0 = reference_trajectory(Scenario().trajectory).q[0]


class Clock:
    """A clock the test advances (ns)."""

    def __init__(self) -> None:
        self.ns = 1_000_000_000

    def __call__(self) -> int:
        return self.ns


@pytest.fixture(scope="module")
def trainer():
    sc = Scenario()
    return EmulatedTrainer(sc.plant, sc.sensors, Q0, 1000.0, hand=sc.hand)


def _core(trainer, **cfg) -> tuple[DeviceCore, Clock]:
    clock = Clock()
    trainer.set_pose(Q0)
    return DeviceCore(trainer, DeviceConfig(**cfg), clock=clock), clock


class Host:
    """Commands with increasing sequence numbers to a core; statuses decoded."""

    def __init__(self, core: DeviceCore, clock: Clock) -> None:
        self.core, self.clock, self.seq = core, clock, 0

    def cmd(self, mode: Mode, effort=None, dt_s: float = 0.001):
        self.clock.ns += int(dt_s * 1e9)
        self.seq += 1
        frame = encode_command(Command(self.seq, self.clock.ns, mode,
                                       np.zeros(N_JOINTS) if effort is None else effort))
        out = decode_status(self.core.handle(frame))
        self.core.after_reply()
        return out

    def world(self, op: EmulatorOp, **kw):
        return self.core.handle(encode_emulator_input(EmulatorInput(1, op, **kw)))


_NO_CYCLES = """
import gc, sys
sys.path.insert(0, sys.argv[1])
from test_device_world import Host, Mode, Q0, Scenario, EmulatedTrainer, _core
sc = Scenario()
core, clock = _core(EmulatedTrainer(sc.plant, sc.sensors, Q0, 1000.0, hand=sc.hand))
host = Host(core, clock)
host.cmd(Mode.CLEAR)
host.cmd(Mode.EFFORT)
gc.collect()
gc.disable()
for _ in range(300):
    host.cmd(Mode.EFFORT)
    core.tick()
assert core.mode == Mode.EFFORT and not core.fault
print(gc.collect())
"""


def test_the_emulator_s_loop_makes_no_cyclic_garbage():
    """The emulator turns the garbage collector off while it applies efforts (``serve``): that
    holds only if answering, stepping and ticking leave no reference cycles behind. In a fresh
    interpreter, as the emulator's own process is: in a test process another test's threads (a
    Dask scheduler's event loop) may leave cycles of their own meanwhile."""
    import subprocess
    import sys
    from pathlib import Path

    out = subprocess.run([sys.executable, "-c", _NO_CYCLES, str(Path(__file__).parent)], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "0", out.stdout


def test_emulator_inputs_round_trip_and_refuse_bad_values():
    m = EmulatorInput(3, EmulatorOp.HAND, np.r_[Q0, np.full(N_JOINTS, 0.1)], np.arange(10.0),
                      presence=(True, False), footswitch=True)
    frame = encode_emulator_input(m)
    assert len(frame) == EMULATOR_SIZE
    d = decode_emulator_input(frame)
    np.testing.assert_array_equal(d.intent, m.intent)
    np.testing.assert_array_equal(d.tissue_jf, m.tissue_jf)
    assert d.presence == (True, False) and d.footswitch and not d.estop
    bad = EmulatorInput(1, EmulatorOp.HAND, np.r_[np.nan, Q0[1:], np.zeros(N_JOINTS)])
    with pytest.raises(DeviceError) as e:
        decode_emulator_input(encode_emulator_input(bad))
    assert e.value.field == "emulator.intent.position[0]"
    with pytest.raises(DeviceError) as e:  # a pose beyond the travel of Fig 3-3
        far = EmulatorInput(1, EmulatorOp.POSE, pose=np.full(N_JOINTS, 3.0))
        decode_emulator_input(encode_emulator_input(far))
    assert e.value.field.startswith("emulator.pose")


def test_a_device_refuses_emulator_inputs_and_brakes(trainer):
    core, clock = _core(trainer)  # the reference device: no emulator inputs
    host = Host(core, clock)
    host.cmd(Mode.CLEAR)
    host.cmd(Mode.EFFORT)
    answer = host.world(EmulatorOp.PANEL, estop=True)
    assert answer is not None  # answered (a command that is not one), not applied
    s = decode_status(answer)
    assert s.fault & Fault.COMMAND_INVALID and not s.estop and s.mode_applied == Mode.HOLD


def test_the_emulator_switches_and_their_schedule(trainer):
    core, clock = _core(trainer, emulator_inputs=True, footswitch_after_s=0.05)
    host = Host(core, clock)
    host.cmd(Mode.CLEAR)
    assert host.world(EmulatorOp.PANEL, presence=(True, False)) is None  # not answered
    s = host.cmd(Mode.EFFORT)
    assert s.presence == (True, False) and not s.footswitch
    s = host.cmd(Mode.EFFORT, dt_s=0.06)
    assert s.footswitch  # pressed 0.05 s after the first effort command
    host.world(EmulatorOp.PANEL, estop=True)
    s = host.cmd(Mode.EFFORT, effort=np.full(N_JOINTS, 0.5))
    assert s.estop and s.fault & Fault.ESTOP and s.mode_applied == Mode.HOLD and not s.setpoint_jf.any()
    assert host.cmd(Mode.CLEAR).fault & Fault.ESTOP  # stays latched while pressed
    host.world(EmulatorOp.PANEL)
    assert host.cmd(Mode.CLEAR).fault == Fault.NONE
    assert host.cmd(Mode.EFFORT).mode_applied == Mode.EFFORT


def test_the_stand_in_hand_pulls_the_device_towards_the_intent_and_pose_places_it(trainer):
    core, clock = _core(trainer, emulator_inputs=True)
    host = Host(core, clock)
    start = Q0.copy()
    start[4] = start[9] = 0.1
    host.world(EmulatorOp.POSE, pose=start)
    s = host.cmd(Mode.CLEAR)
    assert np.abs(s.position - start).max() < 1e-3
    target = start.copy()
    target[4] = target[9] = 0.4  # both grasps opened by the stand-in's hand
    for _ in range(400):
        host.world(EmulatorOp.HAND, intent=np.r_[target, np.zeros(N_JOINTS)])
        s = host.cmd(Mode.EFFORT)
    assert (s.position[[4, 9]] - start[[4, 9]] > 0.5 * (target[[4, 9]] - start[[4, 9]])).all(), s.position


@pytest.fixture
def served():
    """An emulator core served in a thread over the real, keyed link; yields (endpoint, key, core)."""
    started = []

    def run(**cfg):
        sc = Scenario()
        key = new_key()
        hand = sc.hand if cfg.get("emulator_inputs") else None
        core = DeviceCore(EmulatedTrainer(sc.plant, sc.sensors, Q0, 1000.0, hand=hand), DeviceConfig(**cfg))
        server = DeviceServer("tcp://127.0.0.1:0", key)
        stop = threading.Event()
        th = threading.Thread(target=serve, args=(server, core, stop.is_set), daemon=True)
        th.start()
        started.append((stop, th, server))
        return server.endpoint, key, core
    yield run
    for stop, th, server in started:
        stop.set()
        th.join(5)
        server.close()


#: The served emulators' command watchdog here (s): the device and the checks share this process
#: (and its GIL) on a loaded machine, where 20 ms between two commands is not assured.
BOUND_S = 0.2


def _check(endpoint, key, profile):
    client, stranger = DeviceClient(endpoint, key), DeviceClient(endpoint, new_key())
    time.sleep(0.1)
    try:
        return {r.name: r for r in run_checks(client, BOUND_S, 1.0, stranger, profile)}
    finally:
        client.close()
        stranger.close()


@pytest.mark.xdist_group("device_wallclock")
def test_the_conformance_profiles_tell_a_device_from_an_emulator(served):
    ep, key, _ = served(bound_s=BOUND_S)
    dev = _check(ep, key, "device")
    assert all(r.passed for r in dev.values()), [r for r in dev.values() if not r.passed]
    assert "refuses_emulator_inputs" in dev and len(dev) == 14
    ep, key, _ = served(emulator_inputs=True, bound_s=BOUND_S)
    emu = _check(ep, key, "emulator")
    assert all(r.passed for r in emu.values()), [r for r in emu.values() if not r.passed]
    assert {"emulator_presence", "emulator_footswitch", "emulator_estop", "emulator_pose"} <= set(emu)
    as_device = _check(ep, key, "device")  # an emulator that takes emulator inputs is no device
    assert not as_device["refuses_emulator_inputs"].passed
    assert all(r.passed for n, r in as_device.items() if n != "refuses_emulator_inputs")


@pytest.mark.xdist_group("device_wallclock")
def test_the_conformance_check_fails_a_broken_device(served):
    ep, key, _ = served(broken="no_watchdog", bound_s=BOUND_S)
    res = _check(ep, key, "device")
    assert not res["command_watchdog"].passed and res["handshake"].passed


@pytest.mark.xdist_group("device_wallclock")
def test_the_host_diagram_holds_when_the_hands_leave_and_stops_at_the_e_stop(tmp_path):
    from test_device_realtime import RT, Emulator

    from iras_drake.control.supervisor import FLAG_NAMES
    from iras_drake.device.transport import write_key
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.device import device_scenario, run_realtime
    from iras_drake.scenario import load_scenario, scenarios_dir

    key = tmp_path / "device.key"
    write_key(key)
    emu = Emulator(key, "--presence-off-after", "0.4", "--estop-after", "0.8")
    try:
        sc = load_scenario(scenarios_dir() / "complete_guidance.yaml")
        built = build_diagram(device_scenario(sc, emu.endpoint, str(key)))
        run = run_realtime(built, 1.2, rt_priority=RT)
    finally:
        emu.stop()
    assert not run.link["faults"] and run.ok.all(), run.link  # a switch is no link fault
    flags = built.loggers["supervisor_flags"].FindLog(run.context).data()
    t = built.loggers["supervisor_flags"].FindLog(run.context).sample_times()
    stop = flags[FLAG_NAMES.index("stop_left")] + flags[FLAG_NAMES.index("stop_right")]
    estop = flags[FLAG_NAMES.index("estop")]
    on = t > 0.05  # (the flags' initial value at t = 0 is the safe "stopped")
    t_stop = t[on][stop[on] == 2][0]  # both hands gone: both arms stop ...
    t_estop = t[on][estop[on] == 1][0]  # ... and the e-stop stops them too
    assert (stop[on][t[on] >= t_stop] == 2).all() and (estop[on][t[on] >= t_estop] == 1).all()
    assert not stop[on][t[on] < t_stop - 0.02].any() and t_stop > 0.2
    # 0.4 s apart on the device's clock (the host's sim time may lag the wall clock, not drift much)
    assert 0.25 < t_estop - t_stop < 0.55, (t_stop, t_estop, run.link["behind_ms"])
    assert {e["event"] for e in emu.events} >= {"presence_off", "brake"}
    # ... and the arms held still: the hold settles with the link's delay (a hold tuned for the
    # in-process loop rang up to 3-7 rad/s here, and past the protocol's 20 rad/s in some runs)
    ts = built.loggers["state"].FindLog(run.context).sample_times()
    v = built.loggers["state"].FindLog(run.context).data()[N_JOINTS:]
    held = (ts > t_stop + 0.1) & (ts < t_estop)
    assert held.sum() >= 10 and np.abs(v[:, held]).max() < 0.01, np.abs(v[:, held]).max(axis=1)


def test_a_hold_too_fast_for_the_link_s_delay_is_refused_before_connecting(tmp_path):
    """The in-process 5 ms hold against a device (the link's 4 periods of delay): refused, naming
    the field and the value, before the Diagram is built; ``device_scenario`` slows it to one
    that settles; the 500 Hz training file's own hold settles in process."""
    import copy

    from iras_drake.config import ConfigError, load_yaml
    from iras_drake.control.supervisor import hold_spectral_radius
    from iras_drake.device.host import DeviceLinkConfig
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.device import device_scenario
    from iras_drake.scenario import load_scenario, scenarios_dir

    key = tmp_path / "device.key"
    write_key(key)
    sc = load_scenario(scenarios_dir() / "complete_guidance.yaml")
    raw = copy.deepcopy(sc)
    raw.station.kind = "device"
    raw.station.device = DeviceLinkConfig(endpoint="tcp://127.0.0.1:9", key_file=str(key))
    raw.hand.mode = "none"
    with pytest.raises(ConfigError, match=r"supervisor\.hold_time_constant_s = 0\.005.*at least") as err:
        build_diagram(raw)
    assert "loop_delay_periods = 4" in str(err.value)
    fixed = device_scenario(sc, "tcp://127.0.0.1:9", str(key))
    tc = fixed.supervisor.hold_time_constant_s
    assert tc > 0.005 and hold_spectral_radius(tc, 0.001, 4 + 1) < 1.0
    assert hold_spectral_radius(0.005, 0.001, 4) >= 1.0
    assert fixed.hold_delay()[0] == 4 and sc.supervisor.hold_time_constant_s == 0.005  # (a copy)
    training = load_yaml(Scenario, scenarios_dir() / "training_session.yaml")
    sup = training.supervisor
    assert hold_spectral_radius(sup.hold_time_constant_s, sup.period_s, 2) < 1.0


@pytest.mark.xdist_group("device_wallclock")
def test_meshcat_draws_the_device_s_measured_pose(tmp_path):
    import msgpack
    from test_device_realtime import RT, Emulator

    from iras_drake.diagram import build_diagram
    from iras_drake.diagram.visualizer import local_meshcat
    from iras_drake.experiments.device import device_scenario, run_realtime
    from iras_drake.scenario import load_scenario, scenarios_dir
    from iras_drake.systems.device_station import model_plant

    key_file = tmp_path / "device.key"
    write_key(key_file)
    emu = Emulator(key_file)
    try:
        sc = load_scenario(scenarios_dir() / "complete_guidance.yaml")
        meshcat = local_meshcat(port=0)
        assert meshcat.web_url().startswith("http://127.0.0.1:")  # view only, on localhost
        built = build_diagram(device_scenario(sc, emu.endpoint, str(key_file)), meshcat=meshcat)
        run = run_realtime(built, 0.6, rt_priority=RT)
    finally:
        emu.stop()
    if run.link["faults"]:
        assert not run.ok[-1]  # a stall faulted the run (the fault tests cover it): the last pose still drawn
    path = "/drake/visualizer/iras_trainer/left_instrument"
    assert meshcat.HasPath(path)
    packed = meshcat._GetPackedTransform(path)  # what a browser would be sent for that body
    msg = msgpack.unpackb(packed, ext_hook=lambda _, data: np.frombuffer(data, "<f4"))
    drawn = np.asarray(msg["matrix"], float).reshape(4, 4).T  # column-major
    plant, perm = model_plant()
    ctx = plant.CreateDefaultContext()
    body = plant.GetBodyByName("left_instrument")

    def tip(q):
        plant.SetPositions(ctx, perm.T @ q)
        return plant.EvalBodyPoseInWorld(ctx, body).translation()

    # the drawn pose is one of the last measured poses (the drawing samples at its own period)
    err = min(np.abs(drawn[:3, 3] - tip(qk)).max() for qk in run.q[run.ok][-10:])
    assert err < 5e-4, err
    assert np.abs(drawn[:3, 3] - tip(np.zeros(N_JOINTS))).max() > 5e-3  # ... not a default pose


def test_a_lockstep_emulator_steps_one_period_per_command_whatever_the_wall_clock():
    """``--lockstep``: the plant's motion depends on the commands only, not on when they come; the
    status says so, answers each command with the state it acts from, and the command watchdog
    still runs on the wall clock."""
    from iras_drake.device.messages import DeviceFlags

    sc = Scenario()
    effort = np.zeros(N_JOINTS)  # no effort: the arms fall under gravity
    finals = {}
    for lockstep in (True, False):
        for spacing_s in (0.0002, 0.004):
            trainer = EmulatedTrainer(sc.plant, sc.sensors, Q0, 1000.0)
            core, clock = _core(trainer, lockstep=lockstep)
            host = Host(core, clock)
            first = host.cmd(Mode.EFFORT, effort, dt_s=spacing_s)
            assert bool(first.flags & DeviceFlags.LOCKSTEP) == lockstep
            if lockstep:  # the first answer: the state the first command acts from (at rest, braked)
                assert np.allclose(first.position, core.plant.hold_pose()) and not first.velocity.any()
            for _ in range(49):
                s = host.cmd(Mode.EFFORT, effort, dt_s=spacing_s)
            if lockstep:
                assert trainer.ctx.get_time() == pytest.approx(50 * 1e-3)  # 50 periods, not 50 x spacing
                clock.ns += int(5e-3 * 1e9)
                core.tick()  # a tick moves nothing in lockstep
                assert np.array_equal(core.plant.read()[0], host.cmd(Mode.EFFORT, effort, 0.0).position)
            finals[lockstep, spacing_s] = s.position
            assert core.state().name == "ENABLED"
            clock.ns += int(30e-3 * 1e9)  # beyond the 20 ms bound: the watchdog brakes, lockstep or not
            core.tick()
            assert core.fault & Fault.COMMAND_LATE and core.mode == Mode.HOLD
    assert np.array_equal(finals[True, 0.0002], finals[True, 0.004])
    assert np.abs(finals[False, 0.0002] - finals[False, 0.004]).max() > 1e-4  # free-running: it does


@pytest.mark.xdist_group("device_wallclock")
@pytest.mark.parametrize("busy_wait", [False, True])
def test_the_emulator_s_physics_follows_the_host_s_commands_and_ticks_only_when_they_stop(busy_wait):
    """While efforts come at the device's rate the physics runs right after each answer (one
    period to the next tick), so a tick's physics never falls on the next command: far fewer ticks
    than commands, the plant's time still at the wall clock. Silent host: the ticks run at the
    device's rate again and the watchdog brakes. Both with the emulator sleeping between ticks and
    busy-waiting (``--busy-wait``). Python's garbage collector is off while the device applies
    efforts (its pauses would delay answers) and on again once it holds."""
    import gc

    assert gc.isenabled()
    sc = Scenario()
    key = new_key()
    core = DeviceCore(EmulatedTrainer(sc.plant, sc.sensors, Q0, 1000.0), DeviceConfig(bound_s=0.05))
    server = DeviceServer("tcp://127.0.0.1:0", key)
    stop = threading.Event()
    th = threading.Thread(target=serve, args=(server, core, stop.is_set), kwargs={"busy_wait": busy_wait},
                          daemon=True)
    th.start()
    client = DeviceClient(server.endpoint, key)
    try:
        time.sleep(0.1)
        answered, n = 0, 400
        t0 = time.perf_counter()
        for i in range(1, n + 1):
            mode = Mode.CLEAR if i == 1 else Mode.EFFORT
            client.send(encode_command(Command(i, time.monotonic_ns(), mode, np.zeros(N_JOINTS))))
            answered += client.recv(0.05) is not None
            d = t0 + i * 1e-3 - time.perf_counter()
            if d > 0:
                time.sleep(d)
        wall = time.perf_counter() - t0
        ticks = core.counts["ticks"]
        plant_t = core.plant.ctx.get_time()
        collector_while_driven = gc.isenabled()
        assert answered >= n - 2
        # a tick per period without a command: about wall - n; without the lock, one every period
        assert ticks < wall * 1e3 - 0.5 * n, (ticks, wall, n)
        assert abs(plant_t - core.now_s()) < 0.01 and wall > 0.35  # the plant at the wall clock
        time.sleep(0.3)  # the host falls silent
        assert core.counts["ticks"] - ticks > 100
        assert core.fault & Fault.COMMAND_LATE and core.mode == Mode.HOLD
        assert not collector_while_driven and gc.isenabled()
    finally:
        stop.set()
        th.join(5)
        client.close()
        server.close()
    assert gc.isenabled()
