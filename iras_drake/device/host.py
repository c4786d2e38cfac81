"""The host's side of the device protocol (pure Python + numpy): :class:`HostLink`.

Per control period :meth:`HostLink.step` sends one command, waits up to ``reply_wait_s`` for the
status that answers it (default 0: no wait, the answer is taken at the next period) and checks
every status that came: a frame that does not decode (another protocol
version, NaN/inf, a value out of its documented range), a sequence that does not advance by one
(out of sequence, or a gap: a lost status), a device-reported fault, or no good status within the
watchdog bound (default 20 ms) latch a named :class:`HostFault`. From then on the host sends only
``HOLD`` and returns no status, so nothing downstream takes the device's values as good. A device
that reports itself not homed is never sent ``EFFORT`` (fault ``not_homed``).

A device whose status carries ``DeviceFlags.LOCKSTEP`` (``iras device-emulator --lockstep``)
answers each command with the state it acts from, then steps its plant one period with it:
:meth:`HostLink.step` then waits for every answer (up to the watchdog bound), so no answer is
taken a period late and the loop is the same whatever the host's pace.

Against ``iras device-emulator --emulator-inputs`` only, :meth:`HostLink.step` also carries the
stand-in hand's force (``emulated_hand``), and :meth:`HostLink.place` / :meth:`HostLink.panel`
set the emulated world (a trial's start pose; presence, pedal, e-stop); a device refuses them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import IntFlag

import numpy as np

from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER, N_JOINTS
from iras_drake.device.messages import (
    MAX_EFFORT,
    MAX_SPEED,
    Command,
    DeviceFlags,
    EmulatorInput,
    EmulatorOp,
    Fault,
    Homing,
    Mode,
    OperatingState,
    Status,
    decode_status,
    encode_command,
    encode_emulator_input,
)
from iras_drake.device.stats import DEFAULT_BOUND_S, LinkStats, Watchdog
from iras_drake.errors import DeviceError

_INTENT_LO = np.r_[JOINT_LOWER, np.full(N_JOINTS, -MAX_SPEED)]
_INTENT_HI = np.r_[JOINT_UPPER, np.full(N_JOINTS, MAX_SPEED)]


class HostFault(IntFlag):
    """Faults the host latches (the names are reported; the bits are the ``device_fault`` port)."""

    NONE = 0
    STATUS_LATE = 1
    OUT_OF_SEQUENCE = 2
    SEQUENCE_GAP = 4
    PROTOCOL_VERSION = 8
    INVALID_STATUS = 16
    NOT_HOMED = 32
    DEVICE_FAULT = 64
    NO_ANSWER = 128


def fault_names(bits: int) -> list[str]:
    """Lower-case names of the set bits of a :class:`HostFault` value."""
    return [f.name.lower() for f in HostFault if f and bits & f]


@dataclass
class DeviceLinkConfig:
    """Host side of the link. ``status_bound_s``: the watchdog on status (s); ``reply_wait_s``:
    how long a step waits for its answer (s; 0: not at all, the answer is taken at the next period,
    so the controllers read a state one period older but the host's period is its own work only:
    at 1 kHz here a wait for a ~0.6 ms round trip left the host behind the wall clock);
    ``connect_timeout_s``: how long :meth:`HostLink.start` waits for a first status;
    ``effort_limit``: per joint, sent with every command (N*m, N);
    ``emulated_hand``: the simulated trainee's intent drives the emulator's stand-in hand through
    emulator inputs (``iras device-emulator --emulator-inputs`` only: a device refuses them);
    ``rt_priority``: the host runs a session's trials at this ``SCHED_FIFO`` priority (1-99) when
    permitted, 0: normal priority (:mod:`iras_drake.device.realtime`); ``loop_delay_periods``:
    the periods from a status's sample to the effort computed from it acting on the device, that
    the host's loops must stay stable with (the supervisor's hold is checked against it,
    :func:`~iras_drake.control.supervisor.check_hold`): against the emulator here the status is
    about a period old when taken, the effort acts at the device's next tick and the status it
    answers with was sampled up to a tick before, 2-3 in all, plus one for an answer that misses
    its period."""

    endpoint: str = "tcp://127.0.0.1:5600"
    key_file: str = ""
    status_bound_s: float = DEFAULT_BOUND_S
    reply_wait_s: float = 0.0
    connect_timeout_s: float = 2.0
    period_s: float = 0.001
    effort_limit: float = 20.0
    emulated_hand: bool = False
    rt_priority: int = 0
    loop_delay_periods: int = 4

    def __post_init__(self) -> None:
        from iras_drake.config import check_positive
        from iras_drake.device.transport import check_endpoint

        check_endpoint(self.endpoint)
        for name in ("status_bound_s", "connect_timeout_s", "period_s", "effort_limit"):
            check_positive(f"device.{name}", getattr(self, name))
        if not (isinstance(self.reply_wait_s, int | float) and self.reply_wait_s >= 0):
            from iras_drake.errors import ConfigError

            raise ConfigError("must be >= 0 (s)", field="device.reply_wait_s", value=self.reply_wait_s)
        if not (isinstance(self.rt_priority, int) and 0 <= self.rt_priority <= 99):
            from iras_drake.errors import ConfigError

            raise ConfigError("must be an integer 0-99", field="device.rt_priority", value=self.rt_priority)
        if not (isinstance(self.loop_delay_periods, int) and 1 <= self.loop_delay_periods <= 50):
            from iras_drake.errors import ConfigError

            raise ConfigError("must be an integer 1-50 (control periods)", field="device.loop_delay_periods",
                              value=self.loop_delay_periods)


class HostLink:
    """The protocol state of one host-device connection over ``client`` (a DeviceClient)."""

    def __init__(self, client, cfg: DeviceLinkConfig, clock=time.monotonic_ns) -> None:
        self.client = client
        self.cfg = cfg
        self.clock = clock
        self.seq = 0
        self.last: Status | None = None
        self.watchdog = Watchdog(cfg.status_bound_s)
        self.fault = HostFault.NONE
        self.fault_reason = ""
        self.fault_ns: int | None = None
        self.stats = LinkStats(cfg.period_s)
        self.modes_sent = {m.name: 0 for m in Mode}  # commands sent, per mode
        self.last_mode: Mode | None = None  # the mode of the last command (sent or not)
        self._limit = np.full(N_JOINTS, cfg.effort_limit)
        self._sent_ns: dict[int, int] = {}
        self.started = False
        self.emulator_seq = 0

    def _emulator(self, m: EmulatorInput) -> bool:
        self.emulator_seq += 1
        m.sequence = self.emulator_seq
        return self.client.send(encode_emulator_input(m))

    def place(self, q) -> bool:
        """Put the braked emulator at ``q`` (10; rad, m), a trial's start (emulator input ``POSE``)."""
        return self._emulator(EmulatorInput(0, EmulatorOp.POSE, pose=np.asarray(q, float)))

    def panel(self, presence=(True, True), footswitch: bool = False, estop: bool = False) -> bool:
        """Set the emulator's presence sensors, pedal and e-stop (emulator input ``PANEL``)."""
        return self._emulator(EmulatorInput(0, EmulatorOp.PANEL, presence=tuple(presence),
                                            footswitch=footswitch, estop=estop))

    @property
    def lockstep(self) -> bool:
        """The device steps once per command (its last status says so)."""
        return self.last is not None and bool(self.last.flags & DeviceFlags.LOCKSTEP)

    @property
    def ok(self) -> bool:
        return self.fault == HostFault.NONE

    def _latch(self, fault: HostFault, reason: str) -> None:
        if self.fault == HostFault.NONE:
            self.fault_ns = self.clock()
            self.fault_reason = reason
        self.fault |= fault

    def _send(self, mode: Mode, effort=None) -> None:
        self.seq += 1
        now = self.clock()
        tau = np.zeros(N_JOINTS) if effort is None else np.clip(effort, -self._limit, self._limit)
        self.last_mode = mode
        if not self.client.send(encode_command(Command(self.seq, now, mode, tau, self._limit))):
            self.stats.unsent += 1  # no device connected: nothing was queued
            return
        self.stats.sent += 1
        self.stats.send_ns.append(now)
        self.modes_sent[mode.name] += 1
        self._sent_ns[self.seq] = now

    def _take(self, frame: bytes, now: int) -> None:
        if not self.ok:
            return
        try:
            s = decode_status(frame)
        except DeviceError as exc:
            version = (exc.field or "").endswith(".version")
            kind = HostFault.PROTOCOL_VERSION if version else HostFault.INVALID_STATUS
            self._latch(kind, str(exc))
            return
        if self.last is not None and s.sequence != self.last.sequence + 1:
            if s.sequence <= self.last.sequence:
                self._latch(HostFault.OUT_OF_SEQUENCE,
                            f"status.sequence = {s.sequence} after {self.last.sequence}")
            else:
                self._latch(HostFault.SEQUENCE_GAP, f"status.sequence = {s.sequence} after "
                            f"{self.last.sequence}: {s.sequence - self.last.sequence - 1} lost")
            return
        if s.echo_sequence in self._sent_ns:
            self.stats.answered += 1
            self.stats.round_trip_ns.append(now - self._sent_ns.pop(s.echo_sequence))
            for k in [k for k in self._sent_ns if k < s.echo_sequence]:
                del self._sent_ns[k]
        self.last = s
        self.watchdog.feed(now)
        if self.started and (s.operating_state == OperatingState.FAULT or s.fault & ~Fault.ESTOP):
            self._latch(HostFault.DEVICE_FAULT, f"status.fault = {Fault(s.fault)!r}")
        if s.homing != Homing.HOMED:
            self._latch(HostFault.NOT_HOMED, f"status.homing = {s.homing.name}: the device is not homed")

    def _drain(self, wait_s: float) -> None:
        """Take every status that came; wait up to ``wait_s`` while the last command is unanswered."""
        deadline = time.monotonic() + wait_s
        frame = self.client.recv(0.0)
        while True:
            while frame is not None:
                self._take(frame, self.clock())
                frame = self.client.recv(0.0)
            left = deadline - time.monotonic()
            if self.seq not in self._sent_ns or not self.ok or left <= 0:
                return
            frame = self.client.recv(left)
            if frame is None:
                return

    def start(self) -> Status | None:
        """Begin a run: forget the previous run's faults and figures, clear the device's latched
        faults and wait for the first status (fault ``no_answer`` after ``connect_timeout_s``); a
        device that is not homed faults ``not_homed``."""
        while self.client.recv(0.0) is not None:  # answers of a previous run
            pass
        self.last, self._sent_ns = None, {}
        self.fault, self.fault_reason, self.fault_ns = HostFault.NONE, "", None
        self.stats = LinkStats(self.cfg.period_s)
        self.modes_sent = {m.name: 0 for m in Mode}
        self.started = False
        deadline = self.clock() + int(self.cfg.connect_timeout_s * 1e9)
        while self.last is None and self.clock() < deadline and self.fault == HostFault.NONE:
            self._send(Mode.CLEAR)
            self._drain(0.05)
        if self.last is None and self.fault == HostFault.NONE:
            self._latch(HostFault.NO_ANSWER, f"no status from {self.cfg.endpoint} within "
                        f"{self.cfg.connect_timeout_s} s")
        self.started = True
        self.watchdog.feed(self.clock())
        return self.last if self.ok else None

    def step(self, effort, hand=None) -> Status | None:
        """One control period: command ``effort`` (10; N*m, N) -- ``HOLD`` once faulted --, wait
        up to ``reply_wait_s`` (a lockstep device: up to ``status_bound_s``) for its answer, take
        every status that came and check the watchdog. Returns the newest good status, or None
        once faulted. An answer after the wait is taken at the next period; ``late`` counts the
        commands still unanswered when the next one is sent. ``hand``: the stand-in hand's
        ``(intent (20), tissue_jf (10))``, sent first as an emulator input (only with
        ``emulated_hand``)."""
        if not self.started:
            self.start()
        if hand is not None and self.cfg.emulated_hand:
            intent, tissue = hand
            if np.all(np.isfinite(intent)) and np.all(np.isfinite(tissue)):  # else: keep the last
                self._emulator(EmulatorInput(0, EmulatorOp.HAND, np.clip(intent, _INTENT_LO, _INTENT_HI),
                                             np.clip(tissue, -MAX_EFFORT, MAX_EFFORT)))  # in range
        self._drain(0.0)  # what came since the last period
        if self.seq in self._sent_ns:
            self.stats.late += 1
        if self.ok and not np.all(np.isfinite(effort)):
            self._send(Mode.HOLD)
        else:
            self._send(Mode.EFFORT if self.ok else Mode.HOLD, effort)
        wait = self.cfg.status_bound_s if self.lockstep else self.cfg.reply_wait_s
        if wait > 0:  # (no wait: the answer cannot be back yet; the next step takes it)
            self._drain(wait)
        self.stats.steps += 1
        if self.ok and self.watchdog.late(self.clock()):
            self._latch(HostFault.STATUS_LATE, f"no good status for more than "
                        f"{self.cfg.status_bound_s * 1e3:.0f} ms")
        return self.last if self.ok else None

    def hold(self) -> None:
        """Command the safe hold once (for shutting down), and wait up to the watchdog bound for
        its answer (the answers still in flight are taken, not counted as dropped)."""
        self._send(Mode.HOLD)
        self._drain(self.cfg.status_bound_s)

    def report(self) -> dict:
        """Link figures and faults, JSON-ready (kept with the trial)."""
        out = self.stats.summary()
        out.update(endpoint=self.cfg.endpoint, status_bound_ms=self.cfg.status_bound_s * 1e3,
                   faults=fault_names(int(self.fault)), fault_reason=self.fault_reason,
                   lockstep=self.lockstep, modes_sent=dict(self.modes_sent))
        return out
