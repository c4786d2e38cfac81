"""The basic assessment on a scripted trajectory, against hand-computed figures; ``iras assess``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.data.format import save_trial
from iras_drake.data.trial import Event, Trial, TrialMeta
from iras_drake.evaluation.assessment import assess

GRASPER, HOOK, CLIPPER = 0, 1, 3


def scripted_trial() -> Trial:
    """0.5 s at 10 Hz. Left grasper moves 10 mm per frame along x. Right: the hook moves 20 mm per
    frame along y (frames 0-2), the port changes to the clip applicator 30 mm lower (frame 3),
    which then moves 40 mm per frame down (frames 3-5)."""
    n = 6
    t = np.arange(n) * 0.1
    left = np.array([[-0.05 + 0.01 * k, 0.0, -0.1] for k in range(n)])
    right = np.array([[0.05, 0.02 * k, -0.1] for k in range(3)]
                     + [[0.05, 0.04, -0.13 - 0.04 * k] for k in range(3)])
    cp = np.zeros((n, 2, 7))
    cp[:, 0, :3], cp[:, 1, :3] = left, right
    cp[:, :, 3] = 1.0
    tool = np.array([[GRASPER, HOOK]] * 3 + [[GRASPER, CLIPPER]] * 3)
    ev = [Event(0.05, "cautery", "right"), Event(0.1, "cautery", "right"),
          Event(0.12, "cautery_outside", "right"),
          Event(0.15, "bleeding", "right", (0.0, 0.0, -0.17), {"trigger": "collision"}),
          Event(0.2, "bleeding", "right", (0.0, 0.01, -0.17), {"trigger": "handle_opening"}),
          Event(0.25, "perfusion", "right", (0.0, 0.01, -0.17), {"trigger": "pressure"}),
          Event(0.3, "tool_change", "right", info={"from": "hook_electrode", "to": "clip_applicator"}),
          Event(0.35, "clip", "right"), Event(0.4, "clip", "right"),
          Event(0.45, "cut", "right", info={"between_clips": True})]
    meta = TrialMeta("s01", "expert", "cholecystectomy", 1, 10.0)
    return Trial(t, np.zeros((n, 10)), np.zeros((n, 10)), cp, np.zeros((n, 2, 6)), np.zeros(n, bool),
                 tool, meta, events=ev)


def test_assessment_matches_hand_computed_values():
    a = assess(scripted_trial())
    assert a["time_s"] == pytest.approx(0.5)
    g, h, c = a["tools"]["grasping_forceps"], a["tools"]["hook_electrode"], a["tools"]["clip_applicator"]
    assert g["arms"] == ["left"] and g["path_length_m"] == pytest.approx(0.05)
    assert g["time_s"] == pytest.approx(0.5) and g["mean_tip_speed_m_per_s"] == pytest.approx(0.1)
    assert h["path_length_m"] == pytest.approx(0.04) and h["mean_tip_speed_m_per_s"] == pytest.approx(0.2)
    assert c["path_length_m"] == pytest.approx(0.08) and c["mean_tip_speed_m_per_s"] == pytest.approx(0.4)
    assert set(a["tools"]) == {"grasping_forceps", "hook_electrode", "clip_applicator"}
    # The arm counts the tool-change step (30 mm) that neither instrument does.
    assert a["arms"]["right"]["path_length_m"] == pytest.approx(0.04 + 0.03 + 0.08)
    assert a["arms"]["right"]["mean_tip_speed_m_per_s"] == pytest.approx(0.15 / 0.5)
    assert a["bleeding_sites"] == 2 and a["perfusions"] == 1
    assert a["clips"] == 2 and a["duct_divided"] and a["cut_between_clips"]
    assert a["cautery_in_zone"] == 2 and a["cautery_outside_zone"] == 1


def test_iras_assess_prints_text_and_json(tmp_path, capsys):
    path = save_trial(scripted_trial(), tmp_path / "trial.h5")
    assert main(["assess", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bleeding_sites"] == 2
    assert out["tools"]["hook_electrode"]["path_length_m"] == pytest.approx(0.04)
    assert main(["assess", str(path)]) == 0
    text = capsys.readouterr().out
    assert "time spent" in text and "0.50 s" in text and "mm/s" in text and "between clips" in text
    assert main(["assess", str(tmp_path / "none.h5")]) == 2
