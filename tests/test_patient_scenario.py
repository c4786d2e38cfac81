"""The scenario file diagrams/operate_on_patient.yaml: its patient section loads strictly."""

from __future__ import annotations

import yaml

from iras_drake.config import from_dict
from iras_drake.conventions import repo_root
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.volume import scene_for


def test_operate_on_patient_scenario_patient_section_loads():
    data = yaml.safe_load((repo_root() / "diagrams" / "operate_on_patient.yaml").read_text())
    cfg = from_dict(PatientConfig, data["patient"])
    assert cfg.left_tool == "grasping_forceps" and cfg.force_limit_n == 8.0
    assert abs(cfg.handle_open_threshold_rad - 0.7854) < 1e-9
    scene = scene_for(cfg)
    assert {"liver", "gallbladder", "hartmann_pouch", "cystic_duct", "liver_bed"} <= set(scene.organs)


def test_operate_on_patient_scenario_loads_as_a_scenario():
    from iras_drake.scenario import load_scenario

    s = load_scenario(repo_root() / "diagrams" / "operate_on_patient.yaml")
    assert s.patient is not None and s.patient.rendering == "direct" and s.kind == "passive"
