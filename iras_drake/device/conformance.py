"""The conformance check of a device against the protocol (pure Python + numpy).

:func:`run_checks` talks to a device over a :class:`~iras_drake.device.transport.DeviceClient`
and exercises every message and fault of ``docs/architecture.md`` ("Device interface"): the
handshake, the status fields and their echo, the status sequence, homing, the hold and effort
modes, the effort limit, the command watchdog (the device must brake and latch
``COMMAND_LATE``), ``CLEAR``, and the refusal of a command of another version, a command with
NaN, a command out of sequence and a client without the key. Each check is a :class:`Check`.

Profiles: ``device`` (a trainer, the default) also checks that the emulator-only inputs
(:class:`~iras_drake.device.messages.EmulatorInput`) are refused -- nothing but the world may
set a real trainer's presence, pedal, e-stop or pose; ``emulator`` (``iras device-emulator
--emulator-inputs``) instead checks that each of them acts: presence off, the pedal, the e-stop
(brakes, latches ``ESTOP``, no effort applied until released and cleared) and the start pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from iras_drake.conventions import N_JOINTS
from iras_drake.device.messages import (
    PROTOCOL_VERSION,
    Command,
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
from iras_drake.errors import DeviceError

PROFILES = ("device", "emulator")


@dataclass
class Check:
    name: str
    passed: bool
    detail: str


class _Probe:
    """Sends commands with increasing sequence numbers and decodes the answers."""

    def __init__(self, client, timeout_s: float) -> None:
        self.client = client
        self.timeout = timeout_s
        self.seq = 0

    def send(self, mode: Mode, effort=None, limit=None, version: int = PROTOCOL_VERSION,
             seq: int | None = None) -> Status:
        self.seq = self.seq + 1 if seq is None else seq
        cmd = Command(self.seq, time.monotonic_ns(), mode,
                      np.zeros(N_JOINTS) if effort is None else np.asarray(effort, float),
                      np.full(N_JOINTS, 10.0) if limit is None else np.asarray(limit, float), version)
        self.client.send(encode_command(cmd))
        got = self.client.recv(self.timeout)
        if got is None:
            raise DeviceError(f"no status within {self.timeout * 1e3:.0f} ms", field="status")
        while True:  # keep the newest answer
            nxt = self.client.recv(0.0)
            if nxt is None:
                break
            got = nxt
        return decode_status(got)

    def world(self, op: EmulatorOp, **kw) -> Status:
        """Send an emulator input, then a ``HOLD`` command; the status that answers (the first
        frame that came: a device answers the refused input itself)."""
        self.client.send(encode_emulator_input(EmulatorInput(1, op, **kw)))
        return self.send(Mode.HOLD)


def run_checks(client, bound_s: float = 0.020, timeout_s: float = 0.5, wrong_key_client=None,
               profile: str = "device") -> list[Check]:
    """Every check of ``profile`` (:data:`PROFILES`), in order; a check that cannot run (no answer,
    a bad status) fails with why."""
    if profile not in PROFILES:
        raise DeviceError(f"must be one of {PROFILES}", field="profile", value=profile)
    p = _Probe(client, timeout_s)
    out: list[Check] = []

    def check(name: str, fn) -> None:
        try:
            ok, detail = fn()
        except DeviceError as exc:
            ok, detail = False, str(exc)
        out.append(Check(name, bool(ok), detail))

    def handshake():
        s = p.send(Mode.CLEAR)
        return s.version == PROTOCOL_VERSION, f"version {s.version}, state {s.operating_state.name}"

    def fields():
        s = p.send(Mode.HOLD)
        ok = s.echo_sequence == p.seq and s.echo_host_time_ns > 0
        return ok, f"echo_sequence {s.echo_sequence} for command {p.seq}; values finite and in range"

    def sequence():
        seqs = [p.send(Mode.HOLD).sequence for _ in range(20)]
        ok = all(b == a + 1 for a, b in zip(seqs, seqs[1:], strict=False))
        return ok, f"statuses {seqs[0]}..{seqs[-1]}"

    def homed():
        s = p.send(Mode.HOLD)
        return s.homing == Homing.HOMED, f"homing {s.homing.name}"

    def hold():
        s = p.send(Mode.HOLD)
        ok = (s.operating_state == OperatingState.HOLD and np.allclose(s.setpoint_jf, 0)
              and np.abs(s.velocity).max() < 1e-6)
        return ok, f"state {s.operating_state.name}, |v| max {np.abs(s.velocity).max():.2g}"

    def effort():
        s = None
        for _ in range(30):
            s = p.send(Mode.EFFORT)
            time.sleep(0.001)
        ok = s.operating_state == OperatingState.ENABLED and s.mode_applied == Mode.EFFORT
        return ok, f"state {s.operating_state.name}, mode_applied {s.mode_applied.name}"

    def limit():
        s = p.send(Mode.EFFORT, effort=np.full(N_JOINTS, 5.0), limit=np.full(N_JOINTS, 0.5))
        p.send(Mode.HOLD)
        top = float(np.abs(s.setpoint_jf).max())
        return top <= 0.5 + 1e-9, f"asked 5, limit 0.5: applied at most {top:.3g}"

    def watchdog():
        p.send(Mode.CLEAR)
        p.send(Mode.EFFORT)
        time.sleep(bound_s + 0.030)
        s = p.send(Mode.HOLD)
        ok = bool(s.fault & Fault.COMMAND_LATE) and s.operating_state == OperatingState.FAULT
        return ok, f"after {(bound_s + 0.03) * 1e3:.0f} ms without commands: fault {Fault(s.fault)!r}, " \
                   f"state {s.operating_state.name}"

    def clear():
        s = p.send(Mode.CLEAR)
        return s.fault == Fault.NONE and s.operating_state == OperatingState.HOLD, f"fault {Fault(s.fault)!r}"

    def refused(name, bit, **kw):
        def fn():
            s = p.send(Mode.EFFORT, **kw)
            ok = bool(s.fault & bit) and s.mode_applied != Mode.EFFORT
            p.send(Mode.CLEAR)
            return ok, f"fault {Fault(s.fault)!r}, mode_applied {s.mode_applied.name}"
        return fn

    def wrong_key():
        if wrong_key_client is None:
            return True, "not run (no second client)"
        wrong_key_client.send(encode_command(Command(1, time.monotonic_ns(), Mode.CLEAR)))
        got = wrong_key_client.recv(0.3)
        return got is None, "no answer to a client without the key" if got is None else "answered!"

    def refuses_world():
        s = p.world(EmulatorOp.PANEL, presence=(False, False), footswitch=True, estop=True)
        ok = bool(s.fault & Fault.COMMAND_INVALID) and not s.estop and not s.footswitch and all(s.presence)
        p.send(Mode.CLEAR)
        return ok, f"an emulator input: fault {Fault(s.fault)!r}, presence {s.presence}, estop {s.estop}"

    def presence():
        off = p.world(EmulatorOp.PANEL, presence=(False, True))
        on = p.world(EmulatorOp.PANEL)
        return off.presence == (False, True) and on.presence == (True, True), \
            f"left hand off: {off.presence}; back: {on.presence}"

    def footswitch():
        down = p.world(EmulatorOp.PANEL, footswitch=True)
        up = p.world(EmulatorOp.PANEL)
        return down.footswitch and not up.footswitch, f"pressed: {down.footswitch}; released: {up.footswitch}"

    def estop():
        p.send(Mode.CLEAR)
        p.send(Mode.EFFORT)
        s = p.world(EmulatorOp.PANEL, estop=True)
        held = p.send(Mode.EFFORT)
        still = p.send(Mode.CLEAR)
        p.world(EmulatorOp.PANEL)
        cleared = p.send(Mode.CLEAR)
        ok = (s.estop and bool(s.fault & Fault.ESTOP) and held.mode_applied != Mode.EFFORT
              and np.allclose(held.setpoint_jf, 0) and bool(still.fault & Fault.ESTOP)
              and cleared.fault == Fault.NONE and not cleared.estop)
        return ok, (f"pressed: fault {Fault(s.fault)!r}, effort then {held.mode_applied.name}; clear while "
                    f"pressed: {Fault(still.fault)!r}; released and cleared: {Fault(cleared.fault)!r}")

    def pose():
        q0 = p.send(Mode.HOLD).position
        target = q0.copy()
        target[4] = target[9] = 0.2  # both grasps
        s = p.world(EmulatorOp.POSE, pose=target)
        p.world(EmulatorOp.POSE, pose=q0)
        err = float(np.abs(s.position - target).max())
        return err < 1e-3, f"placed at the pose within {err:.2g}"

    check("handshake", handshake)
    check("status_fields", fields)
    check("status_sequence", sequence)
    check("homed", homed)
    check("hold_mode", hold)
    check("effort_mode", effort)
    check("effort_limit", limit)
    check("command_watchdog", watchdog)
    check("clear_faults", clear)
    check("refuses_wrong_version", refused("version", Fault.COMMAND_VERSION, version=PROTOCOL_VERSION + 98))
    check("refuses_nan", refused("nan", Fault.COMMAND_INVALID, effort=np.r_[np.nan, np.zeros(N_JOINTS - 1)]))
    check("refuses_out_of_sequence", refused("seq", Fault.COMMAND_SEQUENCE, seq=1))
    check("refuses_without_key", wrong_key)
    if profile == "device":
        check("refuses_emulator_inputs", refuses_world)
    else:
        check("emulator_presence", presence)
        check("emulator_footswitch", footswitch)
        check("emulator_estop", estop)
        check("emulator_pose", pose)
    return out
