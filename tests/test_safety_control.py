"""No robot driven by a stranger's web page: the control server's secret and origin checks, tried
from real headless Chromium pages and from scripts."""

from __future__ import annotations

import http.server
import json
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from iras_drake.operator.browser_teleop import BUTTON_START, joint_slider_name, teleop_channel
from iras_drake.web.control import ControlServer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.timeout(300)
PITCH = joint_slider_name(0)  # "left pitch (deg)"


@pytest.fixture()
def server():
    channel = teleop_channel()
    with ControlServer(channel, port=0) as srv:
        yield srv


class Chromium:
    """A real headless Chromium on ``url``; ``evaluate(js)`` runs JavaScript in the page (DevTools)."""

    def __init__(self, url: str, profile: Path):
        assert CHROMIUM is not None, "no chromium on PATH: install Debian's chromium"
        self.profile = profile
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={profile}", "--remote-debugging-address=127.0.0.1",
               "--remote-debugging-port=0", url]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True)

    def _devtools_port(self, timeout_s: float = 60.0) -> int:
        f = self.profile / "DevToolsActivePort"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if f.is_file() and f.read_text().strip():
                return int(f.read_text().split()[0])
            time.sleep(0.1)
        raise AssertionError("chromium did not open its DevTools port")

    def evaluate(self, js: str, timeout_s: float = 60.0):
        import httpx
        from websockets.sync.client import connect

        port = self._devtools_port()
        deadline = time.monotonic() + timeout_s
        while True:
            pages = [t for t in httpx.get(f"http://127.0.0.1:{port}/json/list").json() if t["type"] == "page"]
            if pages or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        with connect(pages[0]["webSocketDebuggerUrl"], max_size=None) as ws:
            ws.send(json.dumps({"id": 1, "method": "Runtime.evaluate",
                                "params": {"expression": js, "returnByValue": True, "awaitPromise": True}}))
            while True:
                msg = json.loads(ws.recv(timeout=timeout_s))
                if msg.get("id") == 1:
                    return msg["result"]["result"].get("value")

    def close(self):
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=30)


def _try_to_drive(ret: str) -> str:
    """JavaScript for the control page: wait for its first state, move the left pitch to 25 deg,
    press Start, wait half a second, return ``ret`` (a JS expression)."""
    return (f"(async () => {{ for (let i = 0; i < 50 && !window.irasControl.state; i++) "
            f"await new Promise(r => setTimeout(r, 100)); irasControl.set({PITCH!r}, 25); "
            f"irasControl.press({BUTTON_START!r}); await new Promise(r => setTimeout(r, 500)); "
            f"return {ret}; }})()")


def _wait(cond, timeout_s: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return False


# the page a stranger serves from another local port: it even knows the key
EVIL = """<!doctype html><html><body><script>
const ws = new WebSocket("ws://127.0.0.1:%(port)d/ws");
ws.onopen = () => { ws.send(JSON.stringify({type: "hello", key: "%(key)s"}));
  ws.send(JSON.stringify({type: "set", name: "%(name)s", value: 25}));
  ws.send(JSON.stringify({type: "press", name: "%(button)s"})); document.title = "sent"; };
ws.onerror = () => { document.title = "refused"; };
</script></body></html>"""


def test_a_page_from_another_origin_cannot_move_the_robot(server, tmp_path):
    page = EVIL % {"port": server.port, "key": server.secret.token, "name": PITCH, "button": BUTTON_START}
    (tmp_path / "www").mkdir()
    (tmp_path / "www" / "index.html").write_text(page)
    handler = lambda *a, **k: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path / "www"), **k)  # noqa: E731
    evil = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    browser = Chromium(f"http://127.0.0.1:{evil.server_address[1]}/index.html", tmp_path / "p")
    try:
        assert _wait(lambda: server.connections["foreign_origin"] >= 1), "the page never tried"
        assert browser.evaluate("document.title") == "refused"
        time.sleep(0.5)
    finally:
        browser.close()
        evil.shutdown()
        evil.server_close()
    assert server.channel.value(PITCH) == 0.0 and server.channel.clicks(BUTTON_START) == 0
    assert server.connections["driver"] == 0


def test_the_control_page_without_the_key_can_watch_not_drive(server, tmp_path):
    browser = Chromium(server.base_url(), tmp_path / "p")
    try:
        assert _wait(lambda: server.connections["viewer"] >= 1)
        role, refused, watching = browser.evaluate(
            _try_to_drive("[irasControl.role, irasControl.refused, !!irasControl.state]"))
    finally:
        browser.close()
    assert role == "viewer" and refused == 2 and watching  # it saw the state, its commands refused
    assert server.channel.value(PITCH) == 0.0 and server.channel.clicks(BUTTON_START) == 0
    assert server.channel.refused >= 2


def test_the_control_page_with_the_key_drives(server, tmp_path):
    browser = Chromium(server.url(), tmp_path / "p")
    try:
        assert _wait(lambda: server.connections["driver"] >= 1)
        role, search = browser.evaluate(_try_to_drive("[irasControl.role, location.search]"))
    finally:
        browser.close()
    assert role == "driver" and "key" not in search  # the key left the address bar
    assert server.channel.value(PITCH) == 25.0 and server.channel.clicks(BUTTON_START) == 1


def test_scripts_need_the_key_and_their_origin_is_checked(server):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    url = f"ws://127.0.0.1:{server.port}/ws"
    with pytest.raises(InvalidStatus):  # the attack of the report: a script claiming a foreign origin
        connect(url, origin="http://evil.example")
    with connect(url) as ws:  # no origin, no key: a viewer
        ws.send(json.dumps({"type": "hello", "key": "guess"}))
        assert json.loads(ws.recv(timeout=10))["role"] == "viewer"
        ws.send(json.dumps({"type": "set", "name": PITCH, "value": 25}))
        while json.loads(ws.recv(timeout=10))["type"] != "refused":
            pass
    assert server.channel.value(PITCH) == 0.0
    with connect(url, origin=f"http://localhost:{server.port}") as ws:  # the page's own origin + key
        ws.send(json.dumps({"type": "hello", "key": server.secret.token}))
        assert json.loads(ws.recv(timeout=10))["role"] == "driver"
        ws.send(json.dumps({"type": "set", "name": PITCH, "value": 1e308}))  # clipped to the travel
        ws.send(json.dumps({"type": "set", "name": PITCH, "value": "nan"}))  # refused
        top = server.channel.controls[PITCH].upper  # 60 deg
        assert _wait(lambda: server.channel.value(PITCH) == top, 10)
    assert "key" not in repr(server) and server.secret.token not in repr(server.secret)


def test_browser_session_drives_the_plant_only_with_the_key(tmp_path):
    """The whole path: a script with the key starts a trial and moves the left pitch through the
    control server; the recorded plant follows. Without the key nothing is recorded."""
    from websockets.sync.client import connect

    from iras_drake.data.dataset import Dataset
    from iras_drake.data.format import load_trial
    from iras_drake.experiments.browser import run_browser_session

    ds = Dataset(tmp_path / "d", create=True)
    channel = teleop_channel()
    with ControlServer(channel, port=0) as srv, connect(f"ws://127.0.0.1:{srv.port}/ws") as stranger, \
            connect(f"ws://127.0.0.1:{srv.port}/ws") as owner:
        stranger.send(json.dumps({"type": "hello", "key": ""}))
        owner.send(json.dumps({"type": "hello", "key": srv.secret.token}))
        for ws in (stranger, owner):
            ws.recv(timeout=10)

        def script(t, c):
            if t == 0.0:
                stranger.send(json.dumps({"type": "press", "name": BUTTON_START}))
                stranger.send(json.dumps({"type": "set", "name": PITCH, "value": -30}))
                time.sleep(0.3)
                assert c.clicks(BUTTON_START) == 0
                owner.send(json.dumps({"type": "press", "name": BUTTON_START}))
                owner.send(json.dumps({"type": "set", "name": PITCH, "value": 25}))
                assert _wait(lambda: c.clicks(BUTTON_START) == 1 and c.value(PITCH) == 25.0, 10)

        paths = run_browser_session(channel, ds, "P1", realtime=False, max_trials=1, max_trial_s=2.0,
                                    session_s=3.0, script=script, log=lambda *_: None)
    assert len(paths) == 1
    import numpy as np

    q = load_trial(paths[0]).measured_js
    assert np.rad2deg(q[-1, 0]) == pytest.approx(25.0, abs=1.0)
