"""Rules every server of the project follows.

- **Loopback by default.** :func:`bind_host` returns ``127.0.0.1`` unless the user asked for
  another host, and warns (on stderr) when that host is not a loopback address.
- **A per-run secret.** :class:`RunSecret` is a random token made once per run; it is printed
  once in the terminal as part of the URL and never written into replays, reports or logs. Any
  request that changes state or moves the robot must present it (:meth:`RunSecret.verify`, a
  constant-time comparison).
- **The expected origin.** :func:`origin_allowed` accepts a browser request only from the origins
  the server itself serves.
"""

from __future__ import annotations

import ipaddress
import secrets
import socket
import sys
from collections.abc import Iterable

__all__ = ["LOOPBACK", "RunSecret", "bind_host", "is_loopback", "origin_allowed"]

LOOPBACK = "127.0.0.1"


def is_loopback(host: str) -> bool:
    """True for ``localhost``, 127.0.0.0/8 and ``::1``."""
    if host in ("localhost", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        try:
            return all(ipaddress.ip_address(a[4][0]).is_loopback for a in socket.getaddrinfo(host, None))
        except OSError:
            return False


def bind_host(requested: str | None = None, *, what: str = "server", stream=None) -> str:
    """The host to listen on: loopback unless ``requested``; warns for a non-loopback host."""
    if not requested:
        return LOOPBACK
    if not is_loopback(requested):
        print(f"warning: {what} listens on {requested}, reachable from other machines",
              file=stream or sys.stderr)
    return requested


class RunSecret:
    """A random per-run token (URL-safe, 32 bytes of entropy)."""

    def __init__(self, token: str | None = None) -> None:
        self.token = token if token is not None else secrets.token_urlsafe(32)

    def verify(self, presented: str | None) -> bool:
        """True when ``presented`` equals the token (constant-time)."""
        return isinstance(presented, str) and secrets.compare_digest(presented, self.token)

    def url(self, base: str, name: str = "key") -> str:
        """``base`` with the secret as a query parameter (the URL to print once)."""
        sep = "&" if "?" in base else "?"
        return f"{base}{sep}{name}={self.token}"

    def __repr__(self) -> str:  # never leak the token into logs
        return "RunSecret(<hidden>)"


def origin_allowed(origin: str | None, allowed: Iterable[str]) -> bool:
    """True when the request's ``Origin`` header is one of ``allowed`` (exact match)."""
    return origin is not None and origin in set(allowed)
