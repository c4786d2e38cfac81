"""An LCM bridge, for labs whose devices speak LCM: the host keeps the ZeroMQ link (key, watchdogs).

The bridge is the device to the host -- a :class:`~iras_drake.device.transport.DeviceServer`
with the device key, so only a host with the key reaches it -- and relays every command frame to
LCM channel :data:`COMMAND_CHANNEL` and every frame on :data:`STATUS_CHANNEL` back to the host
that sent the last command. The LCM payloads are the protocol's frames unchanged
(``docs/architecture.md``, "Device interface"): the device implements the same messages and
refusals, the host still checks versions, sequence and ranges of what comes back, and both
watchdogs work across the bridge (the conformance check passes through it).

The LCM object is passed in (pure code here; ``pydrake.lcm.DrakeLcm`` in practice). Drake's LCM
reaches other processes only by UDP multicast, which a lab network may need; the tests use
``memq://`` (in process).
"""

from __future__ import annotations

COMMAND_CHANNEL = "IRAS_DEVICE_COMMAND"
STATUS_CHANNEL = "IRAS_DEVICE_STATUS"


class LcmBridge:
    """Relays between ``server`` (ZeroMQ, the host's side) and ``lcm`` (the device's side)."""

    def __init__(self, server, lcm, command_channel: str = COMMAND_CHANNEL,
                 status_channel: str = STATUS_CHANNEL) -> None:
        self.server = server
        self.lcm = lcm
        self.command_channel = command_channel
        self.peer: bytes | None = None
        self.counts = {"commands": 0, "statuses": 0, "dropped": 0}
        lcm.Subscribe(status_channel, self._status)

    def _status(self, frame: bytes) -> None:
        if self.peer is None:
            self.counts["dropped"] += 1
            return
        self.server.reply(self.peer, bytes(frame))
        self.counts["statuses"] += 1

    def step(self, wait_s: float = 0.0005) -> None:
        """Relay what came: at most one command from the host (waiting up to ``wait_s``), then
        every LCM status."""
        msg = self.server.recv(wait_s)
        if msg is not None:
            self.peer = msg[0]
            self.lcm.Publish(self.command_channel, msg[1])
            self.counts["commands"] += 1
        self.lcm.HandleSubscriptions(0)
