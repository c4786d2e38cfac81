"""The device protocol's messages (version :data:`PROTOCOL_VERSION`), pure Python + numpy.

Two messages, each one ZeroMQ frame of fixed size, little-endian (``struct``), after an 8-byte
header ``magic "IRDV" | version u16 | kind u8 | reserved u8``. Joint vectors are in the project's
order (per arm pitch, yaw, roll, translation, grasp; left arm first) and in SI units. Field
names follow CRTK where one fits (``measured_js``, ``setpoint_js``, ``setpoint_jf``,
``measured_cf``, ``servo_jf``, ``operating_state``). The tables are in ``docs/architecture.md``
(section "Device interface").

- :class:`Command`, host -> device, one per host control period (default 1 kHz).
- :class:`Status`, device -> host, one in reply to every command (so at the command rate).
- :class:`EmulatorInput`, host -> ``iras device-emulator`` only (kind 3): what a real trainer gets
  from the world, not from the host -- the stand-in hand's intent (the emulator runs the hand's
  impedance on its side, at its plant's rate) and the patient's tissue force, the start pose
  of a trial, the presence sensors, the pedal and the e-stop. It is never answered; a device
  refuses it as an invalid command (brakes, latches ``COMMAND_INVALID``, answers with a status),
  and so does the emulator unless it was started with ``--emulator-inputs``.

:func:`decode_status` / :func:`decode_command` refuse (raise :class:`~iras_drake.errors.DeviceError`
naming the field and value) a wrong magic, size, kind or version, non-finite numbers and values
outside their documented ranges; nothing is returned that would be taken as good.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

import numpy as np

from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER, N_JOINTS
from iras_drake.errors import DeviceError

PROTOCOL_VERSION = 1
MAGIC = b"IRDV"
KIND_STATUS = 1
KIND_COMMAND = 2
KIND_EMULATOR = 3

_HEADER = struct.Struct("<4sHBB")
#: Status body: sequence, echo_sequence, echo_host_time_ns, device_time_ns, q 10, v 10,
#: setpoint_js 10, setpoint_jf 10, measured_cf 12, presence, footswitch, estop, homing,
#: operating_state, mode_applied, flags u16 (:class:`DeviceFlags`), fault u32.
_S_HEAD = struct.Struct("<QQqq")
_N_FLOAT = 4 * N_JOINTS + 12
_S_TAIL = struct.Struct("<BBBBBBHI")
_STATUS_SIZE_BODY = _S_HEAD.size + 8 * _N_FLOAT + _S_TAIL.size
#: Command body: sequence, host_time_ns, mode, reserved 7, servo_jf 10, effort_limit 10.
_C_HEAD = struct.Struct("<QqB7x")
STATUS_SIZE = _HEADER.size + _STATUS_SIZE_BODY
COMMAND_SIZE = _HEADER.size + _C_HEAD.size + 8 * 2 * N_JOINTS
#: Emulator input body: sequence, op, switches (bit 0/1 presence left/right, 2 footswitch,
#: 3 e-stop), reserved 6, values 30 (HAND: intent q 10, v 10, tissue_jf 10; POSE: q 10, zeros).
_E_HEAD = struct.Struct("<QBB6x")
_E_VALUES = 3 * N_JOINTS
EMULATOR_SIZE = _HEADER.size + _E_HEAD.size + 8 * _E_VALUES

#: Documented ranges a status value must lie in (else the host faults): positions within the
#: travel of Fig 3-3 widened by this margin (rad or m), speeds (rad/s, m/s), wrench (N, N*m).
POSITION_MARGIN = 0.05
MAX_SPEED = 20.0
MAX_FORCE_N = 200.0
MAX_TORQUE_NM = 20.0
#: Largest effort a command may ask for (N*m or N); the device clips further to its own limits.
MAX_EFFORT = 100.0


class Mode(IntEnum):
    """``Command.mode``: what the host asks the device to do."""

    HOLD = 0  #: brake to and hold the current pose (the safe state)
    EFFORT = 1  #: apply ``servo_jf`` (clipped to ``effort_limit`` and the device's own limits)
    CLEAR = 2  #: clear latched faults, then hold


class OperatingState(IntEnum):
    """``Status.operating_state`` (CRTK ``operating_state``)."""

    DISABLED = 0  #: not homed / powered down: no effort is applied
    ENABLED = 1  #: applying the host's efforts
    HOLD = 2  #: braked, holding ``setpoint_js``
    FAULT = 3  #: a latched fault; holding until the host sends ``CLEAR``


class Homing(IntEnum):
    """``Status.homing``: whether the encoders know their zero."""

    NOT_HOMED = 0
    HOMING = 1
    HOMED = 2


class Fault(IntFlag):
    """``Status.fault`` bits (latched on the device until a ``CLEAR`` command)."""

    NONE = 0
    COMMAND_LATE = 1  #: no command within the device's bound: braked to hold
    COMMAND_VERSION = 2  #: a command of another protocol version was refused
    COMMAND_INVALID = 4  #: a command with NaN/inf or out-of-range values was refused
    COMMAND_SEQUENCE = 8  #: a command whose sequence did not increase was refused
    ESTOP = 16  #: the e-stop was pressed
    SENSOR = 32  #: an encoder or force-sensor fault


class DeviceFlags(IntFlag):
    """``Status.flags``: how the device runs (constant for a connection; a hardware device sends 0)."""

    NONE = 0
    #: the device steps its plant exactly one period per accepted ``EFFORT`` command, after
    #: answering it (``iras device-emulator --lockstep``): the host then waits for every answer,
    #: and a loaded machine slows the run instead of staling its commands
    LOCKSTEP = 1


class EmulatorOp(IntEnum):
    """``EmulatorInput.op``: what the stand-in for the world does."""

    HAND = 1  #: the stand-in hand's intent, the patient's tissue force, the hand's pedal
    POSE = 2  #: put the braked device at ``values[:10]`` (a trial's start pose; only while holding)
    PANEL = 3  #: the emulated presence sensors, pedal and e-stop (``switches``)


@dataclass
class EmulatorInput:
    """Host -> emulator (see the module docstring). ``intent`` (20; rad, m, rad/s, m/s): the pose
    the stand-in hand pulls the handles towards (its impedance runs on the emulator);
    ``tissue_jf`` (10; N*m, N): the virtual patient's generalized force, rendered directly;
    ``pose`` (10; rad, m) for ``POSE``; ``presence``, ``footswitch``, ``estop``: the switches."""

    sequence: int
    op: EmulatorOp
    intent: np.ndarray = field(default_factory=lambda: np.zeros(2 * N_JOINTS))
    tissue_jf: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    pose: np.ndarray | None = None
    presence: tuple[bool, bool] = (True, True)
    footswitch: bool = False
    estop: bool = False
    version: int = PROTOCOL_VERSION


@dataclass
class Status:
    """Device -> host. Units: s, rad, m, N, N*m; see the module docstring."""

    sequence: int  #: increments by one per status sent (u64)
    echo_sequence: int  #: sequence of the last command the device received (0: none yet)
    echo_host_time_ns: int  #: that command's host_time_ns (the host measures round trip)
    device_time_ns: int  #: the device's monotonic clock, ns
    position: np.ndarray  #: measured_js.position (10; rad, m)
    velocity: np.ndarray  #: measured_js.velocity (10; rad/s, m/s)
    setpoint_js: np.ndarray  #: the hold pose while holding, else the measured pose (10)
    setpoint_jf: np.ndarray  #: the efforts applied after limits (10; N*m, N)
    measured_cf: np.ndarray  #: handle wrenches (12: per arm fx fy fz N, tx ty tz N*m)
    presence: tuple[bool, bool] = (True, True)  #: hand on the left / right handle
    footswitch: bool = False
    estop: bool = False
    homing: Homing = Homing.HOMED
    operating_state: OperatingState = OperatingState.HOLD
    mode_applied: Mode = Mode.HOLD  #: the mode of the last accepted command
    fault: Fault = Fault.NONE
    version: int = PROTOCOL_VERSION
    flags: DeviceFlags = DeviceFlags.NONE


@dataclass
class Command:
    """Host -> device. ``servo_jf`` (N*m, N) applies only in ``Mode.EFFORT``."""

    sequence: int  #: increments by one per command sent (u64, starts at 1)
    host_time_ns: int  #: the host's monotonic clock when sent, ns
    mode: Mode = Mode.HOLD
    servo_jf: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    effort_limit: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, MAX_EFFORT))
    version: int = PROTOCOL_VERSION


def encode_status(s: Status) -> bytes:
    """The status as one frame (:data:`STATUS_SIZE` bytes)."""
    pres = (1 if s.presence[0] else 0) | ((1 if s.presence[1] else 0) << 1)
    floats = np.concatenate([s.position, s.velocity, s.setpoint_js, s.setpoint_jf, s.measured_cf])
    return b"".join((_HEADER.pack(MAGIC, s.version, KIND_STATUS, 0),
                     _S_HEAD.pack(s.sequence, s.echo_sequence, s.echo_host_time_ns, s.device_time_ns),
                     floats.astype("<f8").tobytes(),
                     _S_TAIL.pack(pres, int(s.footswitch), int(s.estop), int(s.homing),
                                  int(s.operating_state), int(s.mode_applied), int(s.flags), int(s.fault))))


def encode_command(c: Command) -> bytes:
    """The command as one frame (:data:`COMMAND_SIZE` bytes)."""
    floats = np.concatenate([c.servo_jf, c.effort_limit]).astype("<f8")
    return b"".join((_HEADER.pack(MAGIC, c.version, KIND_COMMAND, 0),
                     _C_HEAD.pack(c.sequence, c.host_time_ns, int(c.mode)), floats.tobytes()))


def encode_emulator_input(m: EmulatorInput) -> bytes:
    """The emulator input as one frame (:data:`EMULATOR_SIZE` bytes)."""
    sw = ((1 if m.presence[0] else 0) | ((1 if m.presence[1] else 0) << 1) | (int(m.footswitch) << 2)
          | (int(m.estop) << 3))
    if m.op == EmulatorOp.POSE:
        vals = np.r_[np.asarray(m.pose, float), np.zeros(2 * N_JOINTS)]
    else:
        vals = np.r_[np.asarray(m.intent, float), np.asarray(m.tissue_jf, float)]
    return b"".join((_HEADER.pack(MAGIC, m.version, KIND_EMULATOR, 0),
                     _E_HEAD.pack(m.sequence, int(m.op), sw), vals.astype("<f8").tobytes()))


def peek_kind(frame: bytes) -> int | None:
    """The kind field of a frame with the protocol's magic, else None."""
    if len(frame) < _HEADER.size:
        return None
    magic, _, kind, _ = _HEADER.unpack_from(frame)
    return kind if magic == MAGIC else None


def _header(frame: bytes, kind: int, size: int, what: str) -> int:
    if len(frame) < _HEADER.size:
        raise DeviceError(f"{what} of {len(frame)} bytes is shorter than the header",
                          field=f"{what}.size", value=len(frame))
    magic, version, k, _ = _HEADER.unpack_from(frame)
    if magic != MAGIC:
        raise DeviceError("not a device-protocol message", field=f"{what}.magic", value=magic)
    if version != PROTOCOL_VERSION:
        raise DeviceError(f"protocol version {version}; this host speaks {PROTOCOL_VERSION}",
                          field=f"{what}.version", value=version)
    if k != kind:
        raise DeviceError(f"message kind {k}, expected {kind}", field=f"{what}.kind", value=k)
    if len(frame) != size:
        raise DeviceError(f"{len(frame)} bytes, expected {size}", field=f"{what}.size", value=len(frame))
    return version


def peek_version(frame: bytes) -> int | None:
    """The version field of a frame with the protocol's magic, else None."""
    if len(frame) < _HEADER.size:
        return None
    magic, version, _, _ = _HEADER.unpack_from(frame)
    return version if magic == MAGIC else None


_LO = np.asarray(JOINT_LOWER, float) - POSITION_MARGIN
_HI = np.asarray(JOINT_UPPER, float) + POSITION_MARGIN
_CF_MAX = np.tile(np.r_[np.full(3, MAX_FORCE_N), np.full(3, MAX_TORQUE_NM)], 2)
#: The status' float block, its field names and its documented ranges.
_S_FIELDS = (("status.measured_js.position", N_JOINTS), ("status.measured_js.velocity", N_JOINTS),
             ("status.setpoint_js.position", N_JOINTS), ("status.setpoint_jf.effort", N_JOINTS),
             ("status.measured_cf", 12))
_S_LO = np.concatenate([_LO, np.full(N_JOINTS, -MAX_SPEED), _LO, np.full(N_JOINTS, -MAX_EFFORT), -_CF_MAX])
_S_HI = np.concatenate([_HI, np.full(N_JOINTS, MAX_SPEED), _HI, np.full(N_JOINTS, MAX_EFFORT), _CF_MAX])
_C_FIELDS = (("command.servo_jf", N_JOINTS), ("command.effort_limit", N_JOINTS))
_C_LO = np.r_[np.full(N_JOINTS, -MAX_EFFORT), np.zeros(N_JOINTS)]
_C_HI = np.full(2 * N_JOINTS, MAX_EFFORT)


def _check_block(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, fields) -> None:
    """Raise naming the first element of ``x`` that is not finite or outside [lo, hi]."""
    ok = (x >= lo) & (x <= hi)  # False for NaN as well
    if ok.all():
        return
    i = int(np.argmin(ok))
    start = 0
    for name, n in fields:
        if i < start + n:
            why = "not a finite number" if not np.isfinite(x[i]) else "outside the documented range"
            raise DeviceError(why, field=f"{name}[{i - start}]", value=float(x[i]))
        start += n


#: The frames' fixed parts in one struct each (the decoders' common case: one unpack).
_S_FIRST = struct.Struct("<4sHBB" + _S_HEAD.format[1:])
_C_FIRST = struct.Struct("<4sHBB" + _C_HEAD.format[1:])
_S_OFF, _C_OFF = _S_FIRST.size, _C_FIRST.size
_S_TAIL_OFF = _S_OFF + 8 * _N_FLOAT
#: Enum members by value (constructing an enum from its value costs a microsecond or more).
_HOMING, _STATES, _MODES = tuple(Homing), tuple(OperatingState), tuple(Mode)
_FAULTS = tuple(Fault(i) for i in range(64))
_FLAGS = tuple(DeviceFlags(i) for i in range(2))


def _within(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Every ``lo[i] <= x[i] <= hi[i]`` (False for NaN), as :func:`_check_block` tests it."""
    return bool(((x >= lo) & (x <= hi)).all())


def decode_status(frame: bytes) -> Status:
    """A status from one frame; raises :class:`DeviceError` for anything not to be trusted.

    The common case, a good frame, in one unpack, one range check and cached enum members (the
    host decodes one status per control period); anything else takes the checked form, which
    names what is wrong."""
    if len(frame) == STATUS_SIZE:
        magic, version, kind, _, seq, echo, echo_ns, dev_ns = _S_FIRST.unpack_from(frame)
        if magic == MAGIC and version == PROTOCOL_VERSION and kind == KIND_STATUS:
            arr = np.frombuffer(frame, "<f8", _N_FLOAT, _S_OFF).astype(float)
            pres, foot, estop, homing, state, mode, flags, fault = _S_TAIL.unpack_from(frame, _S_TAIL_OFF)
            if (_within(arr, _S_LO, _S_HI) and pres <= 3 and foot <= 1 and estop <= 1 and homing <= 2
                    and state <= 3 and mode <= 2 and flags <= 1 and fault <= 63):  # as the checked form
                n = N_JOINTS
                return Status(seq, echo, echo_ns, dev_ns, arr[:n], arr[n:2 * n], arr[2 * n:3 * n],
                              arr[3 * n:4 * n], arr[4 * n:], (bool(pres & 1), bool(pres & 2)), bool(foot),
                              bool(estop), _HOMING[homing], _STATES[state], _MODES[mode], _FAULTS[fault],
                              version, _FLAGS[flags])
    return _decode_status_checked(frame)


def _decode_status_checked(frame: bytes) -> Status:
    """:func:`decode_status` field by field, raising for the first field not to be trusted."""
    version = _header(frame, KIND_STATUS, STATUS_SIZE, "status")
    head = _S_HEAD.unpack_from(frame, _HEADER.size)
    off = _HEADER.size + _S_HEAD.size
    arr = np.frombuffer(frame, "<f8", _N_FLOAT, off).astype(float)
    _check_block(arr, _S_LO, _S_HI, _S_FIELDS)
    n = N_JOINTS
    pres, foot, estop, homing, state, mode, flags, fault = _S_TAIL.unpack_from(frame, off + 8 * _N_FLOAT)
    for name, val, top in (("presence", pres, 3), ("footswitch", foot, 1), ("estop", estop, 1),
                           ("homing", homing, 2), ("operating_state", state, 3), ("mode_applied", mode, 2),
                           ("flags", flags, 1), ("fault", fault, 63)):
        if val > top:
            raise DeviceError("outside the documented range", field=f"status.{name}", value=val)
    return Status(head[0], head[1], head[2], head[3], arr[:n], arr[n:2 * n], arr[2 * n:3 * n],
                  arr[3 * n:4 * n], arr[4 * n:], (bool(pres & 1), bool(pres & 2)), bool(foot), bool(estop),
                  Homing(homing), OperatingState(state), Mode(mode), Fault(fault), version,
                  DeviceFlags(flags))


def decode_command(frame: bytes) -> Command:
    """A command from one frame; raises :class:`DeviceError` for anything not to be applied.

    The common case as :func:`decode_status`'s; anything else takes the checked form."""
    if len(frame) == COMMAND_SIZE:
        magic, version, kind, _, seq, host_ns, mode = _C_FIRST.unpack_from(frame)
        if magic == MAGIC and version == PROTOCOL_VERSION and kind == KIND_COMMAND and mode <= 2:
            arr = np.frombuffer(frame, "<f8", 2 * N_JOINTS, _C_OFF).astype(float)
            if _within(arr, _C_LO, _C_HI):
                return Command(seq, host_ns, _MODES[mode], arr[:N_JOINTS], arr[N_JOINTS:], version)
    return _decode_command_checked(frame)


def _decode_command_checked(frame: bytes) -> Command:
    """:func:`decode_command` field by field, raising for the first field not to be applied."""
    version = _header(frame, KIND_COMMAND, COMMAND_SIZE, "command")
    seq, host_ns, mode = _C_HEAD.unpack_from(frame, _HEADER.size)
    if mode > 2:
        raise DeviceError("unknown mode", field="command.mode", value=mode)
    arr = np.frombuffer(frame, "<f8", 2 * N_JOINTS, _HEADER.size + _C_HEAD.size).astype(float)
    _check_block(arr, _C_LO, _C_HI, _C_FIELDS)
    return Command(seq, host_ns, Mode(mode), arr[:N_JOINTS], arr[N_JOINTS:], version)


_E_FIELDS = (("emulator.intent.position", N_JOINTS), ("emulator.intent.velocity", N_JOINTS),
             ("emulator.tissue_jf", N_JOINTS))
_E_POSE = (("emulator.pose", N_JOINTS), ("emulator.unused", 2 * N_JOINTS))
_E_LO = np.r_[_LO, np.full(N_JOINTS, -MAX_SPEED), np.full(N_JOINTS, -MAX_EFFORT)]
_E_HI = np.r_[_HI, np.full(N_JOINTS, MAX_SPEED), np.full(N_JOINTS, MAX_EFFORT)]


def decode_emulator_input(frame: bytes) -> EmulatorInput:
    """An emulator input from one frame; raises :class:`DeviceError` for anything not to be applied."""
    version = _header(frame, KIND_EMULATOR, EMULATOR_SIZE, "emulator")
    seq, op, sw = _E_HEAD.unpack_from(frame, _HEADER.size)
    if op not in (1, 2, 3) or sw > 15:
        raise DeviceError("outside the documented range", field="emulator.op" if op not in (1, 2, 3)
                          else "emulator.switches", value=op if op not in (1, 2, 3) else sw)
    arr = np.frombuffer(frame, "<f8", _E_VALUES, _HEADER.size + _E_HEAD.size).astype(float)
    if op == EmulatorOp.POSE:
        _check_block(arr, np.r_[_LO + POSITION_MARGIN, np.zeros(2 * N_JOINTS)],
                     np.r_[_HI - POSITION_MARGIN, np.zeros(2 * N_JOINTS)], _E_POSE)
    else:
        _check_block(arr, _E_LO, _E_HI, _E_FIELDS)
    return EmulatorInput(seq, EmulatorOp(op), arr[:2 * N_JOINTS], arr[2 * N_JOINTS:],
                         arr[:N_JOINTS] if op == EmulatorOp.POSE else None, (bool(sw & 1), bool(sw & 2)),
                         bool(sw & 4), bool(sw & 8), version)


__all__ = ["EmulatorInput", "EmulatorOp", "encode_emulator_input", "decode_emulator_input", "peek_kind",
           "EMULATOR_SIZE", "PROTOCOL_VERSION", "STATUS_SIZE", "COMMAND_SIZE", "Mode", "OperatingState",
           "Homing",
           "Fault", "Status", "Command", "encode_status", "encode_command", "decode_status",
           "decode_command", "peek_version", "MAX_EFFORT"]
