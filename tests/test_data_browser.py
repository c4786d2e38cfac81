"""Browser teleoperation: the pure slider/session logic and a headless Meshcat session."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.data.dataset import Dataset
from iras_drake.data.format import load_trial
from iras_drake.data.trial import TOOLS
from iras_drake.experiments.browser import run_browser_session
from iras_drake.operator.browser_teleop import (
    Session,
    TargetFilter,
    joint_slider_name,
    slider_specs,
    sliders_to_q,
    sliders_to_tools,
    teleop_channel,
    tool_slider_name,
)


def test_sliders_span_the_travel_limits_in_display_units():
    specs = {s.name: s for s in slider_specs()}
    assert len(specs) == 12
    pitch = specs["left pitch (deg)"]
    assert (pitch.lower, pitch.upper) == pytest.approx((-60.0, 60.0))  # 120 deg of travel (Fig 3-3)
    trans = specs["right translation (mm)"]
    assert (trans.lower, trans.upper) == pytest.approx((0.0, 350.0))
    assert specs["right roll (deg)"].upper == pytest.approx(180.0)
    assert specs["left grasp (deg)"].upper == pytest.approx(60.0)
    assert (pitch.decrement_key, pitch.increment_key) == ("KeyS", "KeyW")
    keys = [k for s in specs.values() for k in (s.decrement_key, s.increment_key) if k]
    assert len(keys) == len(set(keys)) == 20


def test_sliders_to_joints_converts_units_and_clips():
    vals = {s.name: s.value for s in slider_specs()}
    vals["left yaw (deg)"] = 30.0
    vals["right translation (mm)"] = 150.0
    vals["left pitch (deg)"] = 90.0  # beyond the limit
    q = sliders_to_q(vals)
    assert q[1] == pytest.approx(np.pi / 6)
    assert q[8] == pytest.approx(0.150)
    assert q[0] == pytest.approx(np.pi / 3)
    vals[tool_slider_name("right")] = 3.0
    assert sliders_to_tools(vals)[1] == 3
    with pytest.raises(KeyError, match="right grasp"):
        sliders_to_q({k: v for k, v in vals.items() if "right grasp" not in k})


def test_target_filter_converges_with_its_time_constant():
    f = TargetFilter(np.zeros(10), tau_s=0.1)
    for _ in range(10):  # 0.1 s = one time constant
        x = f.step(np.ones(10), 0.01)
    assert x[0] == pytest.approx(1 - np.exp(-1.0))
    assert x[10] > 0


def test_session_start_stop_quit():
    s = Session()
    assert s.update(0, 0, 0) == []
    assert s.update(1, 0, 0) == ["start"]
    assert s.update(2, 0, 0) == []  # start while recording: ignored
    assert s.update(2, 1, 0) == ["stop"]
    assert s.update(2, 2, 0) == []  # stop while idle: ignored
    assert s.update(3, 2, 0) == ["start"]
    assert s.update(3, 2, 1) == ["stop", "quit"]
    assert s.trials_started == 2
    assert s.update(3, 2, 1, foot=1) == [] and s.footswitch
    s.update(3, 2, 1, foot=2)  # a second click releases the pedal
    assert s.footswitch is False
    s.update(3, 2, 1, foot=5)  # three more: on again
    assert s.footswitch is True


def test_headless_session_records_the_plant_moved_by_the_sliders(tmp_path):
    ds = Dataset(tmp_path / "d", create=True)
    channel = teleop_channel()

    def script(t, c):  # the "person": set slider values on the control channel
        c.set(joint_slider_name(1), min(20.0, 20.0 * t))  # left yaw to 20 deg in 1 s
        c.set(joint_slider_name(8), 120.0 + 30.0 * min(t, 1.0))  # right insertion +30 mm
        if t > 1.0:
            c.set(tool_slider_name("right"), 3.0)

    paths = run_browser_session(channel, ds, "P7", realtime=False, auto_start=True, max_trials=1,
                                max_trial_s=2.5, script=script, log=lambda *_: None)
    assert len(paths) == 1 and len(ds) == 1 and ds.entries[0]["subject"] == "P7"
    t = load_trial(paths[0])
    assert t.meta.extra["complete"] and t.meta.extra["operator"] == "browser"
    assert abs(t.n_frames - 250) <= 1 and t.meta.rate_hz == 100.0 and t.time[0] == 0.0
    assert np.rad2deg(t.measured_js[-1, 1]) == pytest.approx(20.0, abs=0.5)
    assert t.measured_js[-1, 8] == pytest.approx(0.150, abs=0.002)
    assert t.tool_id[0, 1] == TOOLS.index("scissors") and t.tool_id[-1, 1] == 3
    # the recorder saw the plant, which lags the slider (hand spring, friction, inertia)
    i = int(np.searchsorted(t.time, 0.5))
    assert 0.0 < np.rad2deg(t.measured_js[i, 1]) < 10.0
    assert channel.snapshot()["status"]["done"] is True


def test_record_command_browser_headless(tmp_path, capsys):
    rc = main(["record", "--operator", "browser", "--out", str(tmp_path / "b"), "--port", "0", "--auto-start",
               "--trial-seconds", "0.5", "--trials", "1", "--no-realtime", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["operator"] == "browser" and abs(out["trials"][0]["n_frames"] - 50) <= 1


def test_record_command_synthetic(tmp_path, capsys):
    rc = main(["record", "--out", str(tmp_path / "s"), "--task", "clip_deployment", "--skill", "0.3",
               "--duration", "1.0", "--rate", "8.3", "--via", "fast", "--json"])
    assert rc == 0
    e = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["trials"][0]
    assert e["rate_hz"] == 8.3 and e["n_frames"] == 9 and e["skill_level"] == "novice"
