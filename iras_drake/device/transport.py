"""The device link: ZeroMQ (pyzmq) over loopback TCP or ipc, authenticated with CURVE.

Both ends hold one **device key** (32 random bytes, z85 text in a key file readable only by its
owner, or the ``IRAS_DEVICE_KEY`` environment variable). Each end derives two CURVE key pairs from
it (BLAKE2b with a per-role personalisation): the device's, whose public half the host needs to
connect, and the host's, the only client public key the device's ZAP handler accepts. A process
without the key cannot complete the handshake, so its messages never reach the device.

Sockets: the device binds a ROUTER and replies to each command's sender; the host connects a
DEALER with ``IMMEDIATE`` (nothing is queued while no device is connected, so stale commands are
never delivered later) and ``LINGER 0``. Waits use the socket's file descriptor with ``select``
(microsecond timeouts; ZeroMQ's own poll counts whole milliseconds).
"""

from __future__ import annotations

import hashlib
import os
import secrets
import select
import stat
import time
from pathlib import Path

import zmq
from zmq.utils import z85

from iras_drake.errors import DeviceError

KEY_ENV = "IRAS_DEVICE_KEY"
ZAP_DOMAIN = b"iras-device"


def new_key() -> str:
    """A fresh device key (z85 text, 40 characters)."""
    return z85.encode(secrets.token_bytes(32)).decode()


def write_key(path: str | Path, key: str | None = None) -> str:
    """Write ``key`` (default: a new one) to ``path`` readable by the owner only; returns it."""
    key = key or new_key()
    p = Path(path)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key + "\n")
    os.chmod(p, 0o600)
    return key


def load_key(path: str | Path | None = None) -> str:
    """The device key from ``path``, else from ``$IRAS_DEVICE_KEY``; checks form and permissions."""
    if path is None:
        key = os.environ.get(KEY_ENV)
        if not key:
            raise DeviceError(f"no device key: pass --key-file or set {KEY_ENV}", field="key_file")
        where = {"field": KEY_ENV}
    else:
        p = Path(path)
        if not p.is_file():
            raise DeviceError("no such key file", file=p, field="key_file")
        if p.stat().st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise DeviceError("the key file must be readable by its owner only (chmod 600)",
                              file=p, field="mode", value=oct(p.stat().st_mode & 0o777))
        key = p.read_text().strip()
        where = {"file": p, "field": "key"}
    try:
        raw = z85.decode(key.encode())
    except (ValueError, TypeError) as exc:
        raise DeviceError(f"not z85 text ({exc})", **where) from None
    if len(raw) != 32:
        raise DeviceError(f"{len(raw)} bytes, a device key has 32", **where)
    return key


def _pair(key: str, role: bytes) -> tuple[bytes, bytes]:
    raw = z85.decode(key.encode())
    secret = z85.encode(hashlib.blake2b(raw, digest_size=32, person=b"iras-dev-" + role).digest())
    return zmq.curve_public(secret), secret


def check_endpoint(endpoint: str) -> str:
    """``tcp://127.0.0.1:PORT`` (loopback, or any host with a warning elsewhere) or ``ipc://PATH``."""
    if endpoint.startswith("ipc://") and len(endpoint) > 6:
        return endpoint
    if endpoint.startswith("tcp://") and ":" in endpoint[6:]:
        host, _, port = endpoint[6:].rpartition(":")
        if port.isdigit() or port == "*":
            return endpoint
    raise DeviceError("expected tcp://HOST:PORT or ipc://PATH", field="endpoint", value=endpoint)


def _wait_readable(sock: zmq.Socket, timeout_s: float) -> bool:
    """True when ``sock`` has a message, waiting at most ``timeout_s`` (s, microsecond-exact)."""
    deadline = time.monotonic() + timeout_s
    fd = sock.getsockopt(zmq.FD)
    while True:
        if sock.getsockopt(zmq.EVENTS) & zmq.POLLIN:
            return True
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        select.select([fd], [], [], left)


class _KeyCheck:
    """ZAP credentials provider: accepts exactly the host's public key, counts refusals."""

    def __init__(self, allowed: bytes) -> None:
        self.allowed = allowed
        self.refused = 0

    def callback(self, domain: str, key: bytes) -> bool:
        ok = secrets.compare_digest(key, self.allowed)
        self.refused += 0 if ok else 1
        return ok


class DeviceServer:
    """The device's end: a CURVE ROUTER bound at ``endpoint``; :meth:`recv` / :meth:`reply`."""

    def __init__(self, endpoint: str, key: str, context: zmq.Context | None = None) -> None:
        from zmq.auth.thread import ThreadAuthenticator

        self.ctx = context or zmq.Context()
        server_public, server_secret = _pair(key, b"device")
        host_public, _ = _pair(key, b"host")
        self.auth = ThreadAuthenticator(self.ctx)
        self.auth.start()
        self.keys = _KeyCheck(host_public)
        self.auth.configure_curve_callback(ZAP_DOMAIN.decode(), credentials_provider=self.keys)
        s = self.ctx.socket(zmq.ROUTER)
        s.curve_server = True
        s.curve_secretkey = server_secret
        s.curve_publickey = server_public
        s.zap_domain = ZAP_DOMAIN
        s.linger = 0
        try:
            s.bind(check_endpoint(endpoint))
        except zmq.ZMQError as exc:
            s.close()
            self.auth.stop()
            raise DeviceError(f"cannot bind ({exc})", field="endpoint", value=endpoint) from None
        self.sock = s
        self.endpoint = s.getsockopt_string(zmq.LAST_ENDPOINT)

    def recv(self, timeout_s: float) -> tuple[bytes, bytes] | None:
        """(peer identity, frame) or None after ``timeout_s``; multi-frame junk is dropped."""
        if not _wait_readable(self.sock, timeout_s):
            return None
        parts = self.sock.recv_multipart(zmq.NOBLOCK)
        if len(parts) != 2:
            return None
        return parts[0], parts[1]

    def reply(self, peer: bytes, frame: bytes) -> None:
        """Send ``frame`` to ``peer`` (dropped silently when the peer is gone)."""
        try:
            self.sock.send_multipart([peer, frame], zmq.NOBLOCK)
        except zmq.Again:
            pass

    def close(self) -> None:
        self.sock.close(0)
        self.auth.stop()


class DeviceClient:
    """The host's end: a CURVE DEALER connected to ``endpoint``; :meth:`send` / :meth:`recv`."""

    def __init__(self, endpoint: str, key: str, context: zmq.Context | None = None) -> None:
        self.ctx = context or zmq.Context.instance()
        server_public, _ = _pair(key, b"device")
        host_public, host_secret = _pair(key, b"host")
        s = self.ctx.socket(zmq.DEALER)
        s.curve_serverkey = server_public
        s.curve_publickey = host_public
        s.curve_secretkey = host_secret
        s.immediate = True
        s.linger = 0
        s.sndhwm = 16
        s.rcvhwm = 1000
        s.connect(check_endpoint(endpoint))
        self.sock = s
        self.endpoint = endpoint

    def send(self, frame: bytes) -> bool:
        """Send one frame; False when no device is connected (nothing is queued)."""
        try:
            self.sock.send(frame, zmq.NOBLOCK)
            return True
        except zmq.Again:
            return False

    def recv(self, timeout_s: float = 0.0) -> bytes | None:
        """The next frame, waiting at most ``timeout_s`` (s); None when nothing came."""
        if not _wait_readable(self.sock, timeout_s):
            return None
        return self.sock.recv(zmq.NOBLOCK)

    def close(self) -> None:
        self.sock.close(0)


__all__ = ["DeviceServer", "DeviceClient", "new_key", "write_key", "load_key", "check_endpoint", "KEY_ENV"]
