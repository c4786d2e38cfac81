"""``PatientConfig``: the virtual patient's settings (scene, thresholds, contact limits), SI units."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from iras_drake.config import check, check_nonneg, check_positive, check_range
from iras_drake.data.trial import TOOLS


@dataclass
class PatientConfig:
    """Settings of the virtual patient; every field has a default.

    Anatomy: ``scene`` is a scene YAML of primitives/meshes ("" = the shipped
    ``models/patient/cholecystectomy.yaml``); ``volume`` a labelled NIfTI volume (overrides
    ``scene``) with ``labels`` mapping organ -> label value ({} = the default mapping of
    :mod:`iras_drake.patient.volume`) and ``volume_pose`` a 4x4 world-from-volume transform
    (m; [] = identity) applied after the volume's affine. ``include_cystic_artery`` adds the
    optional artery.

    Contact (k_hap of eq 3.11 per tissue lives in the scene file): the tissue force on each tool
    tip saturates at ``force_limit_n`` (N), so a tool pushed deep never gets an unbounded force.
    ``rendering`` says how the diagram lets the user feel it: ``direct`` adds ``tissue_force`` to
    the plant's applied forces (an ideal haptic device, any mode); ``force_control`` feeds it, as
    per-axis forces (``haptic_force_desired``), to the passive-mode force controller (eq 3.10-3.12)
    whose motors render it, as on the real trainer.

    Events: a grasp tool closing below ``grasp_close_rad`` with its tip sphere at least
    ``grasp_bite_m`` into graspable tissue grasps it, opening beyond ``release_open_rad``
    releases; a grasp pulled further than ``slip_m`` from where it took hold slips. Clips and cuts
    count on the duct when its surface passes within ``duct_capture_m`` of the jaws (a segment of
    the tool's jaw length from the tip back along the shaft). Bleeding: a tip deeper than
    ``collision_depth_m`` (sharp or energised tools:
    scissors, hook; the hook energised by the footswitch at any depth) or
    ``blunt_collision_depth_m`` (the others; none while they hold tissue) in a vascular structure
    (collision), or a grasp tool's handle opened beyond
    ``handle_open_threshold_rad`` with the jaws in tissue. Perfusion: contact pressure (force over
    the tip's cross-section) beyond ``pressure_threshold_pa``. Each trigger fires once on its
    rising edge and re-arms only after its condition clearly ended (hysteresis: the tip out of
    that organ, the pressure below half the threshold, the handle 5 deg below the threshold).

    Rates: ``update_period_s`` is the interaction's sample period (s; 500 Hz by default, the
    training session samples at 125 Hz: docs/architecture.md, "Speed and rates"; one sample costs
    about 0.1 ms of Python); ``scene_period_s`` the Meshcat drawing period (s).
    """

    scene: str = ""
    rendering: Literal["direct", "force_control"] = "direct"
    volume: str = ""
    labels: dict[str, int] = field(default_factory=dict)
    volume_pose: list[float] = field(default_factory=list)
    include_cystic_artery: bool = False
    left_tool: str = "grasping_forceps"
    update_period_s: float = 0.002
    scene_period_s: float = 1.0 / 30.0
    force_limit_n: float = 8.0
    grasp_bite_m: float = 0.0015
    duct_capture_m: float = 0.003
    slip_m: float = 0.06
    grasp_close_rad: float = math.radians(10.0)
    release_open_rad: float = math.radians(20.0)
    clip_open_rad: float = math.radians(20.0)
    cut_open_rad: float = math.radians(15.0)
    handle_open_threshold_rad: float = math.radians(45.0)
    collision_depth_m: float = 0.003
    blunt_collision_depth_m: float = 0.010
    pressure_threshold_pa: float = 2.5e5

    def __post_init__(self) -> None:
        for name in ("update_period_s", "scene_period_s", "force_limit_n", "grasp_bite_m",
                     "duct_capture_m",
                     "slip_m", "grasp_close_rad", "release_open_rad", "clip_open_rad", "cut_open_rad",
                     "handle_open_threshold_rad", "collision_depth_m", "blunt_collision_depth_m",
                     "pressure_threshold_pa"):
            check_positive(name, getattr(self, name))
        check(self.update_period_s <= 0.01, "update_period_s", self.update_period_s,
              "must be <= 0.01 s (a haptic loop needs at least 100 Hz)")
        # physical ranges (upper bounds): beyond them the value describes no tissue or tool
        for name, lo, hi in (("update_period_s", 1e-5, 0.01), ("scene_period_s", 1e-3, 10.0),
                             ("force_limit_n", 1e-3, 100.0), ("grasp_bite_m", 0.0, 0.05),
                             ("duct_capture_m", 0.0, 0.05), ("slip_m", 0.0, 1.0),
                             ("collision_depth_m", 0.0, 0.1), ("blunt_collision_depth_m", 0.0, 0.1),
                             ("pressure_threshold_pa", 1.0, 1e8)):
            check_range(name, getattr(self, name), lo, hi)
        check(self.grasp_close_rad < self.release_open_rad, "grasp_close_rad", self.grasp_close_rad,
              f"must be below release_open_rad = {self.release_open_rad}")
        check(self.handle_open_threshold_rad <= math.radians(60.0), "handle_open_threshold_rad",
              self.handle_open_threshold_rad, "must be within the 60 deg grasp travel")
        check(self.left_tool in TOOLS, "left_tool", self.left_tool, f"must be one of {list(TOOLS)}")
        check(len(self.volume_pose) in (0, 16), "volume_pose", self.volume_pose,
              "must be [] or 16 numbers (a row-major 4x4 transform)")
        for organ, label in self.labels.items():
            check(isinstance(label, int) and label > 0, f"labels.{organ}", label, "must be an integer > 0")
        check_nonneg("collision_depth_m", self.collision_depth_m)
