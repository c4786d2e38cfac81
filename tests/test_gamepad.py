"""The hand-held operator: the gamepad page in headless Chromium with a scripted pad.

Chromium is driven over its DevTools protocol (a local pipe-free websocket on a free port), which
replaces ``navigator.getGamepads`` before the page's own script runs: the pad holds the left
stick right, the right stick up, the right trigger fully pressed and the D-pad up. The page talks to
a real :class:`~iras_drake.web.control.ControlServer` on the teleoperation channel; with the run's
key its commands move the instruments' joint targets (and so their tips), without it they are
refused and nothing moves.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest

from iras_drake.operator.browser_teleop import joint_slider_name, sliders_to_q, teleop_channel
from iras_drake.operator.gamepad import gamepad_page
from iras_drake.trainer.kinematics import tip_position_world
from iras_drake.web.control import ControlServer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.timeout(240)

SCRIPTED_PAD = """
(() => {
  const btn = (v) => ({pressed: v > 0.5, touched: v > 0, value: v});
  const held = {7: 1.0, 12: 1.0};  // right trigger, D-pad up
  navigator.getGamepads = () => [{id: "scripted pad", index: 0, connected: true, mapping: "standard",
    timestamp: performance.now(), axes: [0.8, 0.0, 0.0, -0.5],
    buttons: Array.from({length: 17}, (_, i) => btn(held[i] || 0))}];
})();
"""


class Chromium:
    """Headless Chromium with its DevTools websocket (CDP, flattened sessions)."""

    def __init__(self, profile) -> None:
        from websockets.sync.client import connect

        assert CHROMIUM is not None, "no chromium on PATH: install Debian's chromium (README test command)"
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-quic",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--remote-debugging-port=0", f"--user-data-dir={profile}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        port_file = profile / "DevToolsActivePort"
        for _ in range(600):
            if port_file.is_file() and len(port_file.read_text().split()) == 2:
                break
            time.sleep(0.1)
        port, path = port_file.read_text().split()
        # entered as its context (closed in close()): websockets 17 warns on a connection used without
        self.ws = connect(f"ws://127.0.0.1:{port}{path}", max_size=None, open_timeout=60).__enter__()
        self._id = 0

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv(timeout=60))
            if reply.get("id") == self._id:
                assert "error" not in reply, reply
                return reply.get("result", {})

    def open_with_pad(self, url: str) -> str:
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        self.call("Page.enable", session=session)
        self.call("Page.addScriptToEvaluateOnNewDocument", {"source": SCRIPTED_PAD}, session=session)
        self.call("Page.navigate", {"url": url}, session=session)
        return session

    def eval(self, session: str, expr: str):
        r = self.call("Runtime.evaluate", {"expression": expr, "returnByValue": True}, session=session)
        return r["result"].get("value")

    def close(self) -> None:
        try:
            self.ws.close()
        finally:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def _drive(tmp_path, with_key: bool):
    channel = teleop_channel()
    start = channel.values()
    with ControlServer(channel, title="gamepad test", **gamepad_page()) as server:
        browser = Chromium(tmp_path / ("profile_key" if with_key else "profile_nokey"))
        try:
            session = browser.open_with_pad(server.url() if with_key else server.base_url())
            role = None
            for _ in range(300):  # until the page is connected and the pad has acted for a while
                role = browser.eval(session, "window.irasGamepad && window.irasGamepad.role")
                if role in ("driver", "viewer") and browser.eval(session, "window.irasGamepad.sets") > 20:
                    break
                time.sleep(0.05)
            time.sleep(1.0)
            sets = browser.eval(session, "window.irasGamepad.sets")
        finally:
            browser.close()
    return start, channel, role, sets


def test_a_scripted_gamepad_moves_the_instruments(tmp_path):
    start, channel, role, sets = _drive(tmp_path, with_key=True)
    end = channel.values()
    assert role == "driver" and sets > 20
    assert end[joint_slider_name(1)] > start[joint_slider_name(1)] + 10.0  # left yaw (deg), stick right
    assert end[joint_slider_name(5)] > start[joint_slider_name(5)] + 5.0  # right pitch, stick up
    assert end[joint_slider_name(9)] == channel.controls[joint_slider_name(9)].upper  # right grasp: trigger
    assert end[joint_slider_name(3)] > start[joint_slider_name(3)] + 5.0  # left translation (mm), D-pad up
    assert end[joint_slider_name(0)] == start[joint_slider_name(0)]  # left pitch: stick y at rest
    tips0, tips1 = tip_position_world(sliders_to_q(start)), tip_position_world(sliders_to_q(end))
    assert np.linalg.norm(tips1[0] - tips0[0]) > 0.01 and np.linalg.norm(tips1[1] - tips0[1]) > 0.005
    assert channel.refused == 0


def test_a_gamepad_page_without_the_key_does_not_move_them(tmp_path):
    start, channel, role, sets = _drive(tmp_path, with_key=False)
    assert role == "viewer" and sets > 20  # the page tried
    assert channel.values() == start and channel.refused >= sets - 1
