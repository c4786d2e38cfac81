"""Tracking errors of a guided run (the figures of Table 3-2), pure numpy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iras_drake.conventions import ARMS, JOINTS, N_ARM_JOINTS
from iras_drake.trainer.kinematics import tip_position_world

#: Table 3-2: maximum joint errors of the thesis' trainer with a user (deg; translation mm).
TABLE_3_2 = {
    "left": {"pitch": 0.230, "yaw": 0.241, "roll": 1.66, "translation": 0.524},
    "right": {"pitch": 0.425, "yaw": 0.313, "roll": 1.67, "translation": 1.35},
}
#: 3.4.1: maximum tip errors of the thesis' trainer, mm.
THESIS_TIP_ERROR_MM = {"no_user": {"left": 2.12, "right": 1.55}, "with_user": {"left": 1.87, "right": 2.0}}


@dataclass
class TrackingErrors:
    """Maximum absolute errors over a run: per arm and joint (rad or m) and tip (m)."""

    joint_max: dict[str, dict[str, float]]
    tip_max_m: dict[str, float]
    tip_rms_m: dict[str, float]

    def joint_max_display(self) -> dict[str, dict[str, float]]:
        """Joint errors in deg (translation: mm), like Table 3-2."""
        return {arm: {j: (v * 1e3 if j == "translation" else float(np.rad2deg(v)))
                      for j, v in d.items()} for arm, d in self.joint_max.items()}

    def tip_max_mm(self) -> dict[str, float]:
        """Maximum tip error per arm, mm."""
        return {arm: v * 1e3 for arm, v in self.tip_max_m.items()}


def tracking_errors(q, q_ref) -> TrackingErrors:
    """Errors of executed joints ``q`` against the reference ``q_ref`` (both (N, 10), same times)."""
    q = np.asarray(q, float)
    q_ref = np.asarray(q_ref, float)
    e = np.abs(q - q_ref).max(axis=0)
    tip = np.linalg.norm(tip_position_world(q) - tip_position_world(q_ref), axis=-1)
    joint = {arm: {j: float(e[a * N_ARM_JOINTS + k]) for k, j in enumerate(JOINTS)}
             for a, arm in enumerate(ARMS)}
    return TrackingErrors(joint, {arm: float(tip[:, a].max()) for a, arm in enumerate(ARMS)},
                          {arm: float(np.sqrt(np.mean(tip[:, a] ** 2))) for a, arm in enumerate(ARMS)})


def below_table_3_2(err: TrackingErrors) -> dict[str, dict[str, bool]]:
    """Per arm and joint of Table 3-2: whether our maximum error is below the thesis' figure."""
    shown = err.joint_max_display()
    return {arm: {j: shown[arm][j] < lim for j, lim in d.items()} for arm, d in TABLE_3_2.items()}
