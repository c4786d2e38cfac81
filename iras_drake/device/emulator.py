"""The device side of the protocol (pure Python + numpy): :class:`DeviceCore` and :func:`serve`.

The core answers every command with a status and steps a *plant* (anything with
``advance(t_s, effort)``, ``read() -> (q, v, wrench)``, ``brake(t_s)`` and ``release(t_s)``; the
trainer's Drake plant is :class:`iras_drake.systems.device_plant.EmulatedTrainer`) paced to the
wall clock. Its command watchdog brakes to the hold (the plant is frozen where it is, as a
mechanical brake would) when no command came within ``bound_s`` while applying efforts, and
latches ``Fault.COMMAND_LATE`` until a ``CLEAR``. Refused commands (another version, NaN or out
of range, sequence not increasing) brake too and latch their fault bit. A device that is not
homed stays ``DISABLED`` and applies no effort.

Emulator inputs (``EmulatorInput``, accepted only with ``DeviceConfig.emulator_inputs``; a device
refuses them): ``HAND`` -- the stand-in hand's intent and the patient's tissue force, acting
with the efforts from the next command on (the hand's impedance runs in the plant, at its rate;
its presence is reported); ``POSE`` -- put the braked device
at a trial's start pose; ``PANEL`` -- the presence sensors, the pedal and the e-stop. The same
switches can be scheduled (``presence_off_after_s``, ``footswitch_after_s``, ``estop_after_s``:
seconds after the first ``EFFORT`` command). Pressing the e-stop brakes to the hold and latches
``Fault.ESTOP``; no effort is applied until it is released and the host sends ``CLEAR``.

With ``DeviceConfig.lockstep`` (``iras device-emulator --lockstep``) the plant does not follow the
wall clock: it steps exactly one period per accepted ``EFFORT`` command, right after answering it
with the state that command acts from (so the host's controllers, one period later, read the state
their previous effort acted from: the one-period delay of the in-process sampled loop), and the
status carries ``DeviceFlags.LOCKSTEP``. The host then waits for each answer; a host that falls
behind the wall clock (a loaded machine) slows the emulated world with it instead of leaving its
efforts acting for longer, as in the lockstep mode of simulators used for hardware-in-the-loop
tests. The command watchdog still runs on the wall clock.
The default (free-running) is what a trainer does: its plant moves on whatever the host does.

``broken`` makes a deliberately non-conforming device (for the conformance command's own test):
``no_watchdog`` never brakes on late commands, ``wrong_version`` answers with protocol version 9,
``ignore_limits`` applies efforts beyond the command's ``effort_limit``.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from iras_drake.conventions import N_JOINTS
from iras_drake.device.messages import (
    KIND_EMULATOR,
    PROTOCOL_VERSION,
    DeviceFlags,
    EmulatorOp,
    Fault,
    Homing,
    Mode,
    OperatingState,
    Status,
    decode_command,
    decode_emulator_input,
    encode_status,
    peek_kind,
    peek_version,
)
from iras_drake.device.stats import DEFAULT_BOUND_S, Watchdog
from iras_drake.errors import DeviceError

#: The fault bits that put the device in FAULT (every latched fault but the e-stop's own).
_LATCHING = int(~Fault.ESTOP)

BROKEN = ("no_watchdog", "wrong_version", "ignore_limits")


@dataclass
class DeviceConfig:
    """``rate_hz``: physics and watchdog ticks per second; ``bound_s``: the command watchdog (s);
    ``effort_limit``: the device's own limit per joint (N*m, N); ``lockstep``: one plant period per
    effort command (the module docstring); ``homed``; ``presence`` of the
    hands on the two handles; ``broken``: one of :data:`BROKEN` or empty; ``emulator_inputs``:
    accept :class:`~iras_drake.device.messages.EmulatorInput`; the ``*_after_s`` schedules (s
    after the first effort command, None: never): both hands off, the pedal pressed, the e-stop
    pressed."""

    rate_hz: float = 1000.0
    bound_s: float = DEFAULT_BOUND_S
    effort_limit: float = 30.0
    homed: bool = True
    lockstep: bool = False
    presence: tuple[bool, bool] = (True, True)
    broken: str = ""
    emulator_inputs: bool = False
    presence_off_after_s: float | None = None
    footswitch_after_s: float | None = None
    estop_after_s: float | None = None


class DeviceCore:
    """Protocol state and plant of one emulated device; ``events`` receives JSON-ready dicts."""

    def __init__(self, plant, cfg: DeviceConfig, clock=time.monotonic_ns, events=None) -> None:
        if cfg.broken and cfg.broken not in BROKEN:
            raise DeviceError(f"must be one of {BROKEN}", field="broken", value=cfg.broken)
        self.plant = plant
        self.cfg = cfg
        self.clock = clock
        self.events = events or (lambda e: None)
        self.t0 = clock()
        self.seq = 0
        self.expect = 0  # the last accepted command sequence
        self.echo = (0, 0)
        self.mode = Mode.HOLD
        self.effort = np.zeros(N_JOINTS)
        self.fault = Fault.NONE
        self.watchdog = Watchdog(cfg.bound_s)
        self.pending = False  # physics to catch up on once the reply is sent
        self.period_s = 1.0 / cfg.rate_hz
        self.sim_s = 0.0  # the plant's time in lockstep (s): one period per effort command
        self.flags = DeviceFlags.LOCKSTEP if cfg.lockstep else DeviceFlags.NONE
        self._prev_effort = np.zeros(N_JOINTS)
        #: the emulated switches (presence per handle, pedal, e-stop) and the stand-in hand:
        #: (intent, tissue_jf, footswitch) received, and the one acting now / before
        self.panel = {"presence": tuple(cfg.presence), "footswitch": False, "estop": False}
        self._hand_in = self._hand = self._prev_hand = None
        self.first_effort_ns: int | None = None
        self.counts = {"commands": 0, "effort_commands": 0, "refused": 0, "brakes": 0, "statuses": 0,
                       "ticks": 0, "tick_us_total": 0.0, "late_ticks": 0, "emulator_inputs": 0}
        self.plant.brake(0.0)

    def now_s(self) -> float:
        return (self.clock() - self.t0) * 1e-9

    def _brake(self, fault: Fault, why: str) -> None:
        was = self.mode
        self.mode = Mode.HOLD
        self.fault |= fault
        self.plant.brake(self.now_s())
        if was == Mode.EFFORT:
            self.counts["brakes"] += 1
        self.events({"event": "brake", "why": why, "t_ns": self.clock(),
                     "command_age_ms": self.watchdog.age_s(self.clock()) * 1e3})

    def state(self) -> OperatingState:
        if not self.cfg.homed:
            return OperatingState.DISABLED
        if int(self.fault) & _LATCHING:
            return OperatingState.FAULT
        return OperatingState.ENABLED if self.mode == Mode.EFFORT else OperatingState.HOLD

    def _schedule(self, now: int) -> None:
        """Apply the scheduled switches that are due."""
        if self.first_effort_ns is None:
            return
        age = (now - self.first_effort_ns) * 1e-9
        c = self.cfg
        off = c.presence_off_after_s
        if off is not None and age >= off and any(self.panel["presence"]):
            self.panel["presence"] = (False, False)
            self.events({"event": "presence_off", "t_ns": now})
        if c.footswitch_after_s is not None and age >= c.footswitch_after_s and not self.panel["footswitch"]:
            self.panel["footswitch"] = True
            self.events({"event": "footswitch", "t_ns": now})
        if c.estop_after_s is not None and age >= c.estop_after_s and not self.panel["estop"]:
            self._set_estop(True)

    def _set_estop(self, pressed: bool) -> None:
        if pressed and not self.panel["estop"]:
            self.panel["estop"] = True
            self._brake(Fault.ESTOP, "the e-stop was pressed")
        elif not pressed:
            self.panel["estop"] = False

    def _emulator_input(self, frame: bytes) -> bytes | None:
        """An emulator input: applied (no answer) with ``emulator_inputs``, else refused."""
        try:
            m = decode_emulator_input(frame)
        except DeviceError as exc:
            self.counts["refused"] += 1
            self._brake(Fault.COMMAND_INVALID, str(exc))
            return self.status()
        self.counts["emulator_inputs"] += 1
        if m.op == EmulatorOp.HAND:
            self._hand_in = (m.intent, m.tissue_jf, m.footswitch)
        elif m.op == EmulatorOp.POSE:
            if self.mode == Mode.EFFORT:
                self.events({"event": "refused", "why": "POSE while applying efforts", "t_ns": self.clock()})
            else:
                self.plant.set_pose(m.pose)
        else:
            self.panel["presence"] = m.presence
            self.panel["footswitch"] = m.footswitch
            self._set_estop(m.estop)
        return None

    def handle(self, frame: bytes) -> bytes | None:
        """Apply one command frame (or refuse it) and return the status frame that answers it
        (None for an emulator input, which is not answered)."""
        now = self.clock()
        if peek_kind(frame) == KIND_EMULATOR and self.cfg.emulator_inputs:
            return self._emulator_input(frame)
        self.counts["commands"] += 1
        self._schedule(now)
        try:
            cmd = decode_command(frame)
        except DeviceError as exc:
            version = peek_version(frame)
            bit = Fault.COMMAND_VERSION if version not in (None, PROTOCOL_VERSION) else Fault.COMMAND_INVALID
            self.counts["refused"] += 1
            self._brake(bit, str(exc))
            return self.status()
        if cmd.mode == Mode.CLEAR:
            self.fault = Fault.ESTOP if self.panel["estop"] else Fault.NONE  # a pressed e-stop stays
            self.expect = cmd.sequence
            self.mode = Mode.HOLD
            self.plant.brake(self.now_s())
        elif cmd.sequence <= self.expect:
            self.counts["refused"] += 1
            self._brake(Fault.COMMAND_SEQUENCE, f"command.sequence = {cmd.sequence} after {self.expect}")
            return self.status()
        if self.mode == Mode.EFFORT and self.cfg.broken != "no_watchdog" and self.watchdog.late(now):
            # a command that comes after the bound is late whether or not a tick saw the gap first
            self._brake(Fault.COMMAND_LATE, f"a command after more than {self.cfg.bound_s * 1e3:.0f} ms")
        self.expect = cmd.sequence
        self.echo = (cmd.sequence, cmd.host_time_ns)
        self.watchdog.feed(now)
        if cmd.mode == Mode.EFFORT and self.first_effort_ns is None:
            self.first_effort_ns = now
        if cmd.mode == Mode.EFFORT and self.cfg.homed and not self.fault:
            if self.mode == Mode.EFFORT:  # the previous effort acted until now (after the reply)
                self.pending = True
            self._prev_effort, self._prev_hand = self.effort, self._hand
            self._hand = self._hand_in
            lim = np.minimum(cmd.effort_limit, self.cfg.effort_limit)
            clip = self.cfg.broken != "ignore_limits"
            self.effort = np.clip(cmd.servo_jf, -lim, lim) if clip else cmd.servo_jf
            if self.mode != Mode.EFFORT:
                self.plant.release(self.sim_s if self.cfg.lockstep else self.now_s())
            self.mode = Mode.EFFORT
            self.counts["effort_commands"] += 1
            if self.cfg.lockstep:  # this command acts for the next period, once answered
                self.pending = True
        elif cmd.mode == Mode.HOLD and self.mode == Mode.EFFORT:
            self.mode = Mode.HOLD
            self.plant.brake(self.now_s())
        return self.status()

    def after_reply(self) -> None:
        """Step the plant up to now with the effort that acted before the last command (lockstep:
        one period with the last command's effort), then read its sensors for the next answer
        (while nobody waits: the plant does not move until then)."""
        if self.pending:
            self.pending = False
            if self.cfg.lockstep:
                self.sim_s += self.period_s
                self.plant.advance(self.sim_s, self.effort, self._hand)
            else:
                self.plant.advance(self.now_s(), self._prev_effort, self._prev_hand)
            self.plant.read()

    def tick(self) -> None:
        """The periodic part: scheduled switches, command watchdog, then physics up to the wall clock."""
        now = self.clock()
        self._schedule(now)
        if self.mode == Mode.EFFORT and self.cfg.broken != "no_watchdog" and self.watchdog.late(now):
            self._brake(Fault.COMMAND_LATE, f"no command for more than {self.cfg.bound_s * 1e3:.0f} ms")
        if self.mode == Mode.EFFORT and not self.cfg.lockstep:
            self.plant.advance(self.now_s(), self.effort, self._hand)
            self.plant.read()  # for the next answer, now that nobody waits

    def status(self) -> bytes:
        self.seq += 1
        self.counts["statuses"] += 1
        q, v, wrench = self.plant.read()
        hold = self.mode != Mode.EFFORT
        s = Status(self.seq, self.echo[0], self.echo[1], self.clock(), q, v,
                   self.plant.hold_pose() if hold else q, np.zeros(N_JOINTS) if hold else self.effort,
                   wrench, *self._switches(),
                   Homing.HOMED if self.cfg.homed else Homing.NOT_HOMED, self.state(), self.mode,
                   self.fault, 9 if self.cfg.broken == "wrong_version" else PROTOCOL_VERSION, self.flags)
        return encode_status(s)

    def _switches(self) -> tuple[tuple[bool, bool], bool, bool]:
        """(presence, footswitch, estop) as reported: the panel's, and the stand-in hand's."""
        pres, foot = self.panel["presence"], self.panel["footswitch"]
        if self._hand_in is not None:
            hand = self.plant.hand_presence()
            pres = (pres[0] and hand[0], pres[1] and hand[1])
            foot = foot or self._hand_in[2]
        return pres, foot, self.panel["estop"]


def serve(server, core: DeviceCore, stop=lambda: False, duration_s: float | None = None,
          busy_wait: bool = False) -> None:
    """Answer commands on ``server`` and tick ``core`` at its rate until ``stop()`` or ``duration_s``.

    The physics runs after each answer (:meth:`DeviceCore.after_reply`) and at a tick when no
    command came for a period; a tick is due one period after the last answer, so while the host
    commands at the device's rate or slower the physics never delays an answer.

    ``busy_wait``: between ticks, poll the socket and yield the processor (``os.sched_yield``)
    instead of sleeping in ``select``, as a device's firmware loop polls: the process never sleeps,
    so a command is not kept waiting for the scheduler to wake it (on this 2-core virtual machine
    that wake-up is most of a loopback round trip: an echo's p99 fell from 670-930 us to 350-370 us).
    It keeps one core busy, giving way to any other runnable thread.

    Python's cyclic garbage collector does not run while the device applies efforts (its pauses,
    0.1-3 ms here, would each delay an answer): what exists when serving starts is frozen, and
    the collector runs only while the device holds (braked, nobody waits on its physics)."""
    period_ns = int(1e9 / core.cfg.rate_hz)
    gc_was = gc.isenabled()
    gc.freeze()
    try:
        _serve(server, core, stop, duration_s, busy_wait, period_ns, gc_was)
    finally:
        if gc_was:
            gc.enable()
        gc.unfreeze()


def _serve(server, core: DeviceCore, stop, duration_s: float | None, busy_wait: bool, period_ns: int,
           collect: bool) -> None:
    """:func:`serve`'s loop; ``collect``: the collector may run while the device holds."""
    driven = False
    nxt = core.clock() + period_ns
    end = None if duration_s is None else core.clock() + int(duration_s * 1e9)
    while not stop() and (end is None or core.clock() < end):
        if busy_wait:
            msg = server.recv(0.0)
            while msg is None and core.clock() < nxt:
                os.sched_yield()
                msg = server.recv(0.0)
        else:
            msg = server.recv(max(0.0, (nxt - core.clock()) * 1e-9))
        if msg is not None:
            answer = core.handle(msg[1])
            if collect and (core.mode == Mode.EFFORT) != driven:
                driven = _collector_off(not driven)
            if answer is not None:
                server.reply(msg[0], answer)
                core.after_reply()
                # the physics just ran: the next tick one period from now, so it does not fall
                # on the host's next command (locked to the host's phase while commands come)
                nxt = max(nxt, core.clock() + period_ns)
            continue
        now = core.clock()
        if now >= nxt:
            core.counts["late_ticks"] += int(now > nxt + period_ns)
            core.tick()
            if collect and (core.mode == Mode.EFFORT) != driven:  # the watchdog braked
                driven = _collector_off(not driven)
            core.counts["ticks"] += 1
            core.counts["tick_us_total"] += (core.clock() - now) * 1e-3
            nxt += period_ns
            if core.clock() > nxt + 10 * period_ns:  # far behind (a stall): do not replay the past
                nxt = core.clock() + period_ns


def _collector_off(off: bool) -> bool:
    """Switch Python's cyclic garbage collector off (True) or on; returns ``off``."""
    if off:
        gc.disable()
    else:
        gc.enable()
    return off


def json_events(stream=None):
    """An ``events`` callback printing one JSON object a line (flushed)."""
    out = stream or sys.stdout

    def emit(event: dict) -> None:
        out.write(json.dumps(event) + "\n")
        out.flush()
    return emit
