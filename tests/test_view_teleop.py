"""Browser teleoperation shows the laparoscope: Meshcat's camera is the scope's by default
(headless Chromium on Meshcat's page as it stands, written with StaticHtml: organ tissue colours
fill at least a quarter of the view), and the control
page's view button switches to the outside view (the whole trainer: both instruments up to their
handles) and back."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_view_replay import LEFT_RGB, RIGHT_RGB, _shot, organ_mask  # noqa: E402

from iras_drake.view.pixels import colour_mask  # noqa: E402

pytestmark = pytest.mark.timeout(600)


def test_teleoperation_opens_on_the_laparoscope_and_switches_to_the_outside_view(tmp_path):
    from iras_drake.data.dataset import Dataset
    from iras_drake.diagram.visualizer import local_meshcat
    from iras_drake.experiments.browser import run_browser_session
    from iras_drake.operator.browser_teleop import BUTTON_VIEW, teleop_channel

    meshcat = local_meshcat(port=None)
    channel = teleop_channel()
    shots: dict = {}

    def script(t, c):  # the person looks, presses the view button, looks again, presses it again
        for name, at in (("scope", 0.2), ("outside", 0.5), ("back", 0.8)):
            if t >= at and name not in shots:
                page = tmp_path / f"{name}.html"  # what the live page shows now (a live page's
                page.write_text(meshcat.StaticHtml())  # websocket keeps Chromium's virtual time)
                shots[name] = _shot(page.as_uri(), tmp_path / f"{name}.png",
                                    (lambda img: organ_mask(img).mean() > 0.01) if name != "outside"
                                    else (lambda img: colour_mask(img, LEFT_RGB).sum() > 0))
                if name != "back":
                    c.press(BUTTON_VIEW)

    run_browser_session(channel, Dataset(tmp_path / "d", create=True), "P1", realtime=False,
                        session_s=1.0, script=script, log=lambda *_: None, meshcat=meshcat)
    for name in ("scope", "back"):
        frac = organ_mask(shots[name]).mean()
        assert frac >= 0.25, f"{name}: organ colours fill {frac:.1%} of the view"
    out = shots["outside"]
    h = out.shape[0]
    assert organ_mask(out).mean() < 0.2
    for rgb in (LEFT_RGB, RIGHT_RGB):  # both instruments, a long way up to their handles
        rows = colour_mask(out, rgb).nonzero()[0]
        assert rows.size > 200 and rows.max() - rows.min() > 0.25 * h, rgb


def test_operate_on_patient_scenario_has_the_laparoscope_followed_by_meshcat():
    from iras_drake.scenario import load_scenario, scenarios_dir

    s = load_scenario(scenarios_dir() / "operate_on_patient.yaml")
    assert s.laparoscope is not None and s.laparoscope.meshcat_follows and s.visualizer.enabled
    assert s.laparoscope.scope == "30deg" and not s.laparoscope.video.enabled
    from iras_drake.diagram import build_diagram
    from iras_drake.diagram.visualizer import local_meshcat

    built = build_diagram(s, meshcat=local_meshcat(port=None))
    view = built.parts.laparoscope.view
    assert view is not None and not view.outside  # Meshcat on the laparoscope
