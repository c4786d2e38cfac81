"""The device protocol without a simulator: messages, keys, the host's faults over a real link."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER
from iras_drake.device.host import DeviceLinkConfig, HostFault, HostLink
from iras_drake.device.messages import (
    COMMAND_SIZE,
    STATUS_SIZE,
    Command,
    DeviceFlags,
    Fault,
    Homing,
    Mode,
    OperatingState,
    Status,
    decode_command,
    decode_status,
    encode_command,
    encode_status,
)
from iras_drake.device.transport import DeviceClient, DeviceServer, _pair, load_key, new_key, write_key
from iras_drake.errors import DeviceError


def _status(seq=1, echo=0, q=None, homing=Homing.HOMED, version=1, **kw) -> Status:
    q = 0.5 * (JOINT_LOWER + JOINT_UPPER) if q is None else q
    return Status(seq, echo, 123, 456, np.asarray(q, float), np.full(10, 0.1), np.zeros(10), np.ones(10),
                  np.full(12, 0.5), homing=homing, version=version, **kw)


def test_messages_round_trip_with_every_field():
    s = _status(7, 5, presence=(True, False), footswitch=True, estop=True,
                operating_state=OperatingState.ENABLED, mode_applied=Mode.EFFORT, fault=Fault.SENSOR,
                flags=DeviceFlags.LOCKSTEP)
    frame = encode_status(s)
    assert len(frame) == STATUS_SIZE
    d = decode_status(frame)
    assert (d.sequence, d.echo_sequence, d.echo_host_time_ns, d.device_time_ns) == (7, 5, 123, 456)
    np.testing.assert_array_equal(d.position, s.position)
    np.testing.assert_array_equal(d.measured_cf, s.measured_cf)
    assert d.presence == (True, False) and d.footswitch and d.estop
    assert d.operating_state == OperatingState.ENABLED and d.mode_applied == Mode.EFFORT
    assert d.fault == Fault.SENSOR and d.flags == DeviceFlags.LOCKSTEP
    assert decode_status(encode_status(_status())).flags == DeviceFlags.NONE
    c = Command(9, 99, Mode.EFFORT, np.arange(10.0) - 5, np.full(10, 6.0))
    assert len(encode_command(c)) == COMMAND_SIZE
    dc = decode_command(encode_command(c))
    assert dc.sequence == 9 and dc.mode == Mode.EFFORT
    np.testing.assert_array_equal(dc.servo_jf, c.servo_jf)


def test_the_decoders_common_case_takes_and_refuses_exactly_what_the_checked_form_does():
    """The one-unpack decoding of a good frame gives the field-by-field form's message, field
    for field and type for type; a frame with bytes changed at random is refused by both with
    the same error, or taken by both alike (nothing is taken that the checked form refuses)."""
    import dataclasses

    from iras_drake.device import messages as m

    def same(a, b):
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if isinstance(x, np.ndarray):
                assert np.array_equal(x.view(np.int64), y.view(np.int64)), f.name
            else:
                assert x == y and type(x) is type(y), f.name

    def outcome(decode, frame):
        try:
            return decode(frame)
        except DeviceError as exc:
            return str(exc)

    rng = np.random.default_rng(11)
    mid = 0.5 * (JOINT_LOWER + JOINT_UPPER)
    for i in range(600):
        s = _status(int(rng.integers(1, 2**40)), int(rng.integers(0, 2**40)), mid + rng.normal(0, 0.05, 10),
                    presence=(bool(i & 1), bool(i & 2)), footswitch=bool(i & 4), estop=bool(i & 8),
                    operating_state=OperatingState(i % 4), mode_applied=Mode(i % 3), fault=Fault(i % 64),
                    flags=DeviceFlags(i % 2), homing=Homing(i % 3))
        c = Command(int(rng.integers(1, 2**40)), int(rng.integers(-2**40, 2**40)), Mode(i % 3),
                    rng.uniform(-100, 100, 10), rng.uniform(0, 100, 10))
        for frame, fast, checked in ((encode_status(s), decode_status, m._decode_status_checked),
                                     (encode_command(c), decode_command, m._decode_command_checked)):
            same(fast(frame), checked(frame))
            bad = bytearray(frame)
            for k in rng.integers(0, len(bad), int(rng.integers(1, 4))):
                bad[k] = int(rng.integers(0, 256))
            a, b = outcome(fast, bytes(bad)), outcome(checked, bytes(bad))
            if isinstance(b, str):
                assert a == b
            else:
                same(a, b)


@pytest.mark.parametrize("frame, field", [
    (encode_status(_status(version=2)), "status.version"),
    (encode_status(_status(q=np.r_[np.nan, np.full(9, 0.1)])), "status.measured_js.position[0]"),
    (encode_status(_status(q=np.r_[np.zeros(3), 0.9, np.full(6, 0.1)])), "status.measured_js.position[3]"),
    (encode_status(_status())[:-1], "status.size"),
    (b"XXXX" + encode_status(_status())[4:], "status.magic"),
    (encode_command(Command(1, 0)), "status.kind"),
    (encode_status(_status(flags=2)), "status.flags"),
])
def test_a_status_not_to_be_trusted_is_refused_with_its_field(frame, field):
    with pytest.raises(DeviceError) as err:
        decode_status(frame)
    assert err.value.field == field


def test_a_command_with_nan_or_beyond_its_range_is_refused():
    with pytest.raises(DeviceError, match=r"servo_jf\[2\]"):
        decode_command(encode_command(Command(1, 0, Mode.EFFORT, np.r_[0, 0, np.nan, np.zeros(7)])))
    with pytest.raises(DeviceError, match=r"effort_limit\[0\]"):
        decode_command(encode_command(Command(1, 0, Mode.EFFORT, np.zeros(10), np.r_[-1.0, np.ones(9)])))


def test_key_files_must_be_private_and_well_formed(tmp_path):
    p = tmp_path / "k"
    key = write_key(p)
    assert load_key(p) == key and (p.stat().st_mode & 0o777) == 0o600
    p.chmod(0o644)
    with pytest.raises(DeviceError, match="owner only"):
        load_key(p)
    bad = tmp_path / "bad"
    bad.write_text("not-a-key")
    bad.chmod(0o600)
    with pytest.raises(DeviceError):
        load_key(bad)


class ScriptedDevice:
    """A real CURVE server answering each command with the next frame of a script (a device
    that misbehaves on purpose); after the script it answers with good statuses, unless silent."""

    def __init__(self, key: str, script, silent_after: bool = False) -> None:
        self.server = DeviceServer("tcp://127.0.0.1:0", key)
        self.script = list(script)
        self.silent_after = silent_after
        self.modes: list[int] = []
        self.seq = 0
        self._stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while not self._stop:
            msg = self.server.recv(0.05)
            if msg is None:
                continue
            cmd = decode_command(msg[1])
            self.modes.append(int(cmd.mode))
            if self.script:
                item = self.script.pop(0)
                frame = item(self, cmd) if callable(item) else item
            elif self.silent_after:
                continue
            else:
                self.seq += 1
                frame = encode_status(_status(self.seq, cmd.sequence))
            if frame is not None:
                self.server.reply(msg[0], frame)

    def close(self) -> None:
        self._stop = True
        self.thread.join()
        self.server.close()


def good(dev, cmd):
    dev.seq += 1
    return encode_status(_status(dev.seq, cmd.sequence))


def _run(script, steps=5, silent_after=False, bound_s=0.02, period_s=0.001):
    key = new_key()
    dev = ScriptedDevice(key, script, silent_after)
    link = HostLink(DeviceClient(dev.server.endpoint, key),
                    DeviceLinkConfig(endpoint=dev.server.endpoint, status_bound_s=bound_s, reply_wait_s=0.02))
    try:
        link.start()
        outs = []
        for _ in range(steps):
            outs.append(link.step(np.zeros(10)))
            time.sleep(period_s)
        return link, dev, outs
    finally:
        link.client.close()
        dev.close()


def test_good_statuses_drive_the_device_and_measure_round_trips():
    link, dev, outs = _run([], steps=20, bound_s=1.0)  # not a watchdog test: a loose bound
    assert link.ok and all(o is not None for o in outs)
    assert link.modes_sent["EFFORT"] == 20 and dev.modes.count(int(Mode.EFFORT)) == 20
    rep = link.report()
    assert rep["answered"] >= rep["sent"] - 1 and rep["dropped_per_10k"] == 0.0  # the last may be in flight
    assert 0 < rep["round_trip_us"]["p50"] < 20_000


def _skip(dev, cmd):
    dev.seq += 2  # one status lost
    return encode_status(_status(dev.seq, cmd.sequence))


def _repeat(dev, cmd):
    return encode_status(_status(dev.seq, cmd.sequence))  # the same sequence again


@pytest.mark.parametrize("bad, fault", [
    (_skip, HostFault.SEQUENCE_GAP),
    (_repeat, HostFault.OUT_OF_SEQUENCE),
    (lambda d, c: encode_status(_status(d.seq + 1, c.sequence, version=2)), HostFault.PROTOCOL_VERSION),
    (lambda d, c: encode_status(_status(d.seq + 1, c.sequence, q=np.full(10, np.nan))),
     HostFault.INVALID_STATUS),
    (lambda d, c: encode_status(_status(d.seq + 1, c.sequence, q=np.full(10, 3.0))),
     HostFault.INVALID_STATUS),
    (lambda d, c: encode_status(_status(d.seq + 1, c.sequence, fault=Fault.SENSOR)), HostFault.DEVICE_FAULT),
])
def test_a_bad_status_faults_the_host_and_it_commands_hold(bad, fault):
    link, dev, outs = _run([good, good, bad], steps=6)
    assert link.fault & fault, link.report()
    assert outs[0] is not None and all(o is None for o in outs[2:])  # nothing passed on as good
    assert dev.modes[-1] == int(Mode.HOLD) and link.modes_sent["HOLD"] >= 3


def test_a_device_not_homed_is_never_driven():
    not_homed = lambda d, c: encode_status(_status(1, c.sequence, homing=Homing.NOT_HOMED))  # noqa: E731
    link, dev, outs = _run([not_homed], steps=5)
    assert link.fault & HostFault.NOT_HOMED and "not homed" in link.fault_reason
    assert int(Mode.EFFORT) not in dev.modes and all(o is None for o in outs)


def test_a_device_that_stops_answering_trips_the_status_watchdog():
    link, dev, outs = _run([good, good], steps=40, silent_after=True, bound_s=0.02, period_s=0.002)
    assert link.fault & HostFault.STATUS_LATE
    assert outs[-1] is None and dev.modes[-1] == int(Mode.HOLD)


def test_an_endpoint_that_does_not_answer_is_a_named_fault():
    key = new_key()
    link = HostLink(DeviceClient("tcp://127.0.0.1:9", key),
                    DeviceLinkConfig(endpoint="tcp://127.0.0.1:9", connect_timeout_s=0.2))
    assert link.start() is None and link.fault == HostFault.NO_ANSWER
    assert "no status" in link.report()["fault_reason"]
    link.client.close()


def test_messages_without_the_key_never_reach_the_device():
    key = new_key()
    dev = ScriptedDevice(key, [])
    try:
        stranger = DeviceClient(dev.server.endpoint, new_key())  # another key: the handshake fails
        # knows the device's public key but not the host's key pair: the device's ZAP refuses it
        import zmq

        imposter = zmq.Context.instance().socket(zmq.DEALER)
        imposter.curve_serverkey = _pair(key, b"device")[0]
        imposter.curve_publickey, imposter.curve_secretkey = zmq.curve_keypair()
        imposter.linger = 0
        imposter.connect(dev.server.endpoint)
        time.sleep(0.2)
        frame = encode_command(Command(1, 0, Mode.EFFORT))
        stranger.send(frame)
        try:  # never block: once its handshake is refused the imposter may have no peer at all
            imposter.send(frame, zmq.NOBLOCK)
        except zmq.Again:  # not even queued, so it cannot reach the device
            pass
        time.sleep(0.2)
        assert stranger.recv(0.1) is None and not imposter.poll(100)
        assert dev.modes == [] and dev.server.keys.refused >= 1
        stranger.close()
        imposter.close()
    finally:
        dev.close()
