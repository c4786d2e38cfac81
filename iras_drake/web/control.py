"""The control channel: the one way a browser page (or any other control source) moves the robot.

Meshcat is view-only in this project: its websocket has no authentication and no origin check,
so any page in the user's browser could send slider values. Control inputs go through this small
server of the project's own instead (Starlette + uvicorn, WebSocket), which follows the rules of
:mod:`iras_drake.web.security`:

- it listens on ``127.0.0.1`` unless asked (:func:`~iras_drake.web.security.bind_host`);
- a WebSocket whose ``Origin`` header is not one of the server's own origins
  (``http://127.0.0.1:PORT``, ``http://localhost:PORT``, or the requested host's) is refused
  before it is accepted (HTTP 403), so a page from another site or another local port cannot
  even watch;
- a connection becomes a **driver** only by proving the per-run secret
  (:class:`~iras_drake.web.security.RunSecret`) in its first message; any other connection is a
  **viewer**: it receives the state, and every command it sends is refused (and counted). The
  secret is printed once, as part of the URL (:meth:`ControlServer.url`); it is never logged
  (uvicorn's access log is off) and the page removes it from its address bar.

Protocol (JSON text frames on ``/ws``), for the shipped page and any other source (a gamepad
page, a device bridge) alike:

client -> server
    ``{"type": "hello", "key": "<secret or empty>", "source": "browser"}`` -- first message,
    required within 5 s;
    ``{"type": "set", "name": "<control>", "value": <number>}`` -- a slider (display units,
    clipped to its range; see :class:`Control`);
    ``{"type": "press", "name": "<button>"}`` -- a button (counted; the session logic reads the
    counts).
server -> client
    ``{"type": "welcome", "role": "driver" | "viewer", "controls": [...], "buttons": [...]}``;
    ``{"type": "state", "values": {...}, "clicks": {...}, "status": {...}}`` about 10 times a
    second;
    ``{"type": "refused", "why": "..."}`` for a command it did not accept.

:class:`ControlChannel` (thread-safe, no network) holds the latest values and click counts; the
simulation reads it (:mod:`iras_drake.systems.browser_teleop`), tests and scripts may set it
directly in-process.
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from iras_drake.errors import ConfigError
from iras_drake.web.security import LOOPBACK, RunSecret, bind_host, origin_allowed

__all__ = ["Control", "ControlChannel", "ControlServer", "GAMEPAD_PAGE", "PAGE"]

#: The control page shipped with the project.
PAGE = Path(__file__).with_name("control_page.html")
#: The gamepad page (the hand-held operator, :mod:`iras_drake.operator.gamepad`).
GAMEPAD_PAGE = Path(__file__).with_name("gamepad_page.html")
#: The pages' handling of the run's key (``{{key_script}}`` in a page): read once from the address,
#: kept in the tab's sessionStorage only, removed from the address bar.
KEY_SCRIPT = """// the run's key (see KEY_SCRIPT in iras_drake/web/control.py)
(function () {
  const params = new URLSearchParams(location.search);
  if (params.has("key")) {
    sessionStorage.setItem("iras-key", params.get("key"));
    params.delete("key");
    const rest = params.toString();
    history.replaceState(null, "", location.pathname + (rest ? "?" + rest : ""));
  }
})();"""
#: Seconds a connection has to send its hello.
HELLO_TIMEOUT_S = 5.0
#: Largest accepted message (bytes) and command rate per connection (messages per second).
MAX_MESSAGE_BYTES = 4096
MAX_RATE_PER_S = 200.0


@dataclass(frozen=True)
class Control:
    """One continuous control: ``name``, range ``[lower, upper]`` and ``step`` in display units,
    initial ``value``, and the keys (``KeyboardEvent.code``) that move it down and up."""

    name: str
    lower: float
    upper: float
    step: float
    value: float
    decrement_key: str = ""
    increment_key: str = ""


class ControlChannel:
    """Latest control values and button click counts, shared between the server thread and the
    simulation (a lock guards both). ``status`` is what the simulation publishes back (e.g.
    ``recording``); ``refused`` counts commands refused from viewers and foreign origins."""

    def __init__(self, controls: list[Control], buttons: list[str]) -> None:
        self.controls = {c.name: c for c in controls}
        self.buttons = list(buttons)
        self._lock = threading.Lock()
        self._values = {c.name: float(c.value) for c in controls}
        self._clicks = dict.fromkeys(buttons, 0)
        self._status: dict = {}
        self.refused = 0
        self.accepted = 0

    def set(self, name: str, value: float) -> float:
        """Set a control (clipped to its range); returns the value kept. Unknown names and
        non-finite values are :class:`ConfigError`."""
        c = self.controls.get(name)
        if c is None:
            raise ConfigError("unknown control", field="name", value=name)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError("must be a finite number", field=name, value=value)
        v = min(max(float(value), c.lower), c.upper)
        with self._lock:
            self._values[name] = v
            self.accepted += 1
        return v

    def press(self, name: str) -> int:
        """Count one click of a button; returns its count."""
        if name not in self._clicks:
            raise ConfigError("unknown button", field="name", value=name)
        with self._lock:
            self._clicks[name] += 1
            self.accepted += 1
            return self._clicks[name]

    def value(self, name: str) -> float:
        """A control's current value."""
        with self._lock:
            return self._values[name]

    def values(self) -> dict[str, float]:
        """All control values (a copy)."""
        with self._lock:
            return dict(self._values)

    def clicks(self, name: str) -> int:
        """A button's click count."""
        with self._lock:
            return self._clicks[name]

    def publish(self, **status) -> None:
        """The simulation's status for the pages (JSON-able values)."""
        with self._lock:
            self._status.update(status)

    def snapshot(self) -> dict:
        """Values, clicks and status (what the server sends to every page)."""
        with self._lock:
            return {"values": dict(self._values), "clicks": dict(self._clicks), "status": dict(self._status)}

    def refuse(self) -> None:
        """Count one refused command or connection."""
        with self._lock:
            self.refused += 1


class ControlServer:
    """The control server of one run: serves the page at ``/`` (``page``: the shipped slider page
    unless given) and the channel at ``/ws``.

    ``host`` None: loopback. ``port`` 0: any free port. ``secret``: the run's secret (a new one
    by default). Start with :meth:`start` (a background thread), stop with :meth:`stop`; also a
    context manager.
    """

    def __init__(self, channel: ControlChannel, host: str | None = None, port: int = 0,
                 secret: RunSecret | None = None, title: str = "iras-drake control",
                 page: Path | None = None, page_values: dict[str, str] | None = None) -> None:
        self.channel = channel
        self.page = page or PAGE  # e.g. the gamepad page (iras_drake.operator.gamepad)
        self.page_values = dict(page_values or {})  # "{{name}}" placeholders of the page
        self.host = bind_host(host, what="the control server")
        self.requested_port = int(port)
        self.secret = secret or RunSecret()
        self.title = title
        self.port: int | None = None
        self._server = None
        self._thread: threading.Thread | None = None
        self.connections = {"driver": 0, "viewer": 0, "foreign_origin": 0}

    # -- addresses --

    def origins(self) -> set[str]:
        """The origins the server's own page is loaded from."""
        hosts = {self.host, "localhost", LOOPBACK} if self.host in ("localhost", LOOPBACK) else {self.host}
        return {f"http://{h}:{self.port}" for h in hosts}

    def base_url(self) -> str:
        """The page's address without the secret (for viewers)."""
        host = "localhost" if self.host == LOOPBACK else self.host
        return f"http://{host}:{self.port}/"

    def url(self) -> str:
        """The page's address with the secret: print it once, never write it to a file."""
        return self.secret.url(self.base_url())

    # -- the app --

    def _app(self):
        from starlette.applications import Starlette
        from starlette.responses import HTMLResponse, Response
        from starlette.routing import Route, WebSocketRoute
        from starlette.websockets import WebSocket, WebSocketDisconnect

        page = self.page.read_text().replace("{{title}}", self.title)
        page = page.replace("{{key_script}}", KEY_SCRIPT)
        for name, text in self.page_values.items():
            page = page.replace("{{" + name + "}}", text)
        headers = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer",
                   "X-Frame-Options": "DENY", "Content-Security-Policy":
                   "default-src 'self'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
                   "connect-src 'self' ws: wss:; frame-ancestors 'none'"}

        async def index(request):
            return HTMLResponse(page, headers=headers)

        async def ws_endpoint(ws: WebSocket):
            if not origin_allowed(ws.headers.get("origin"), self.origins()) \
                    and ws.headers.get("origin") is not None:
                self.connections["foreign_origin"] += 1
                self.channel.refuse()
                await ws.close(code=4403)  # before accept: the handshake is refused (HTTP 403)
                return
            await ws.accept()
            try:
                hello = await asyncio.wait_for(ws.receive_text(), HELLO_TIMEOUT_S)
                msg = json.loads(hello) if len(hello) <= MAX_MESSAGE_BYTES else {}
            except (TimeoutError, json.JSONDecodeError, WebSocketDisconnect, RuntimeError):
                await _close(ws)
                return
            key = msg.get("key") if isinstance(msg, dict) and msg.get("type") == "hello" else None
            role = "driver" if self.secret.verify(key) else "viewer"
            self.connections[role] += 1
            await ws.send_text(json.dumps({
                "type": "welcome", "role": role,
                "controls": [asdict(c) for c in self.channel.controls.values()],
                "buttons": self.channel.buttons}))
            sender = asyncio.create_task(_push_state(ws, self.channel))
            window_start, count = time.monotonic(), 0
            try:
                while True:
                    text = await ws.receive_text()
                    now = time.monotonic()
                    if now - window_start >= 1.0:
                        window_start, count = now, 0
                    count += 1
                    reply = self._command(role, text, count)
                    if reply is not None:
                        await ws.send_text(json.dumps(reply))
            except (WebSocketDisconnect, RuntimeError):
                pass
            finally:
                sender.cancel()

        async def favicon(request):
            return Response(status_code=204)

        return Starlette(routes=[Route("/", index), Route("/favicon.ico", favicon),
                                 WebSocketRoute("/ws", ws_endpoint)])

    def _command(self, role: str, text: str, count: int) -> dict | None:
        """Apply one client message; returns a reply for a refused one."""
        if role != "driver":
            self.channel.refuse()
            return {"type": "refused", "why": "view only: this page did not prove the run's key"}
        if count > MAX_RATE_PER_S or len(text) > MAX_MESSAGE_BYTES:
            self.channel.refuse()
            return {"type": "refused", "why": "too many or too large messages"}
        try:
            msg = json.loads(text)
            kind = msg.get("type") if isinstance(msg, dict) else None
            if kind == "set":
                self.channel.set(msg.get("name"), msg.get("value"))
            elif kind == "press":
                self.channel.press(msg.get("name"))
            else:
                raise ConfigError("unknown message type", field="type", value=kind)
        except (json.JSONDecodeError, ConfigError) as exc:
            self.channel.refuse()
            return {"type": "refused", "why": str(exc)}
        return None

    # -- running --

    def start(self, timeout_s: float = 10.0) -> ControlServer:
        """Serve in a background thread; returns when listening (``port`` set)."""
        import uvicorn

        config = uvicorn.Config(self._app(), host=self.host, port=self.requested_port, log_level="warning",
                                access_log=False, lifespan="off", ws="websockets-sansio")
        self._server = uvicorn.Server(config)
        self._server.install_signal_handlers = lambda: None  # the main thread keeps its handlers
        self._thread = threading.Thread(target=self._server.run, name="iras-control", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise ConfigError("the control server did not start", field="port", value=self.requested_port)
            time.sleep(0.01)
        self.port = self._server.servers[0].sockets[0].getsockname()[1]
        return self

    def stop(self) -> None:
        """Stop serving and wait for the thread."""
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        self._server = self._thread = None

    def __enter__(self) -> ControlServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __repr__(self) -> str:  # never print the secret
        return f"ControlServer(host={self.host!r}, port={self.port!r})"


async def _close(ws) -> None:
    try:
        await ws.close()
    except RuntimeError:
        pass


async def _push_state(ws, channel: ControlChannel, period_s: float = 0.1) -> None:
    try:
        while True:
            await ws.send_text(json.dumps({"type": "state", **channel.snapshot()}))
            await asyncio.sleep(period_s)
    except Exception:  # noqa: BLE001 -- the connection closed; the receive loop ends it
        return
