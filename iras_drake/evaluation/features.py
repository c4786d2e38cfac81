"""Observation features O_st of the skill evaluation (thesis 6.1.1, eq 6.1), per frame.

Every feature is a named group of columns so that a score can be recomputed with some groups left
out: a skill score must not ride on features that identify the subject or the set-up
(docs/architecture.md, Evaluation); :data:`IDENTITY_BEARING` lists the orientation groups that did
so on real data.

======  =====  ================================================================================
group   cols   meaning (world frame; m, rad, or 0/1)
======  =====  ================================================================================
P_LO    3      left tip position minus the subtask's organ point for the left tool, m
P_RO    3      right tip position minus the subtask's organ point for the right tool, m
PO_L    4      left tip orientation: the shaft axis (unit z of the tip frame, world frame) and the
               roll about it (joint q3, which is the tip frame's roll by eq 3.1), rad
alpha_L 1      left handle opening angle (grasp joint, column 4 of ``measured_js``), rad
PO_R    3      right tip orientation, as PO_L
alpha_R 1      right handle angle (column 9), rad; in the subtask given by
               ``FeatureConfig.footswitch_subtask`` (subtask 1, hook electrode) the footswitch
               state F_R (0/1) instead, as the thesis prescribes
beta_L  1      angle between the left shaft axis and the subtask's organ vector, rad
beta_R  1      same for the right tool, rad
P_LR    3      vector from the left tip to the right tip, m
======  =====  ================================================================================

Choice (documented): the thesis' tip *pose* PO also repeats the tip position, which is already in
P_LO/P_RO up to a constant; a repeated column makes a full Gaussian covariance singular, so PO here
holds the orientation only. P_LR is still a linear combination of P_LO and P_RO (plus a constant);
it is kept because eq 6.1 has it, and the model's covariance floor (``min_covar`` on standardised
features) keeps that direction finite.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iras_drake.data.landmarks import Landmarks, default_landmarks
from iras_drake.data.trial import Trial
from iras_drake.trainer.kinematics import quaternion_axes

#: Feature groups of eq 6.1 in order, with their column counts.
GROUPS: tuple[tuple[str, int], ...] = (
    ("P_LO", 3),
    ("P_RO", 3),
    ("PO_L", 4),
    ("alpha_L", 1),
    ("PO_R", 4),
    ("alpha_R", 1),
    ("beta_L", 1),
    ("beta_R", 1),
    ("P_LR", 3),
)
GROUP_NAMES: tuple[str, ...] = tuple(g for g, _ in GROUPS)

#: Groups that carry tool orientation, which can identify a subject or a setup.
IDENTITY_BEARING: tuple[str, ...] = ("PO_L", "PO_R", "beta_L", "beta_R")

#: Default organ point per subtask and tool (left, right) and organ vector per subtask, by landmark
#: name, for the built-in cholecystectomy (subtasks: dissection, clearance check, clipping, division).
DEFAULT_ORGAN_POINTS: dict[str, tuple[str, str]] = {
    "dissection": ("grasp_point", "dissection_zone"),
    "clearance_check": ("grasp_point", "duct_start"),
    "clipping": ("grasp_point", "clip_site_2"),
    "division": ("grasp_point", "cut_site"),
}
DEFAULT_ORGAN_VECTORS: dict[str, str] = {
    "dissection": "liver_normal",
    "clearance_check": "duct_axis",
    "clipping": "duct_axis",
    "division": "duct_axis",
}


@dataclass
class FeatureConfig:
    """Which features to build and against which landmarks.

    ``groups``: feature groups to keep (subset of :data:`GROUP_NAMES`, in any order; the output is
    in :data:`GROUPS` order). ``organ_points``: subtask name -> (left, right) landmark names;
    ``organ_vectors``: subtask name -> landmark vector name; a subtask not listed uses
    ``reference_point`` / ``liver_normal``. ``footswitch_subtask``: index of the subtask whose
    right handle angle is replaced by the footswitch (0 = the thesis' subtask 1), -1 for none.
    """

    groups: tuple[str, ...] = GROUP_NAMES
    organ_points: dict[str, tuple[str, str]] = field(default_factory=lambda: dict(DEFAULT_ORGAN_POINTS))
    organ_vectors: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_ORGAN_VECTORS))
    footswitch_subtask: int = 0

    def __post_init__(self) -> None:
        from iras_drake.config import check

        self.groups = tuple(self.groups)
        check(len(self.groups) > 0, "groups", self.groups, "must name at least one feature group")
        for g in self.groups:
            check(g in GROUP_NAMES, "groups", g, f"unknown feature group; known: {list(GROUP_NAMES)}")
        check(len(set(self.groups)) == len(self.groups), "groups", self.groups, "repeats a group")
        check(self.footswitch_subtask >= -1, "footswitch_subtask", self.footswitch_subtask, "must be >= -1")

    def without(self, drop: tuple[str, ...] | list[str]) -> FeatureConfig:
        """A copy with the groups in ``drop`` removed (e.g. :data:`IDENTITY_BEARING`)."""
        keep = tuple(g for g in self.groups if g not in set(drop))
        return FeatureConfig(keep, dict(self.organ_points), dict(self.organ_vectors), self.footswitch_subtask)

    def to_json(self) -> dict:
        """Plain data for the model file."""
        return {
            "groups": list(self.groups),
            "organ_points": {k: list(v) for k, v in self.organ_points.items()},
            "organ_vectors": dict(self.organ_vectors),
            "footswitch_subtask": self.footswitch_subtask,
        }

    @classmethod
    def from_json(cls, d: dict) -> FeatureConfig:
        """Inverse of :meth:`to_json`."""
        return cls(
            tuple(d["groups"]),
            {k: (v[0], v[1]) for k, v in d["organ_points"].items()},
            dict(d["organ_vectors"]),
            int(d["footswitch_subtask"]),
        )

    def column_names(self) -> list[str]:
        """Names of the output columns, e.g. ``P_LO.x``."""
        axes = {3: ("x", "y", "z"), 4: ("axis_x", "axis_y", "axis_z", "roll"), 1: ("",)}
        out = []
        for g, n in GROUPS:
            if g in self.groups:
                out += [f"{g}.{a}" if a else g for a in axes[n]]
        return out


def shaft_axis(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit z axis of the tip frame (the instrument shaft) from unit quaternions ``[..., 4]`` (w x y z):
    the third column of the quaternion's rotation matrix."""
    return quaternion_axes(quat_wxyz)[1]


def subtask_name(trial: Trial, index: int) -> str:
    """Name of subtask ``index`` of ``trial`` (``str(index)`` when the trial has no names)."""
    names = trial.meta.subtask_names
    return names[index] if 0 <= index < len(names) else str(index)


def observation_features(
    trial: Trial,
    subtask: int,
    config: FeatureConfig | None = None,
    landmarks: Landmarks | None = None,
    frames: np.ndarray | None = None,
) -> np.ndarray:
    """O_st of eq 6.1 for the frames of ``subtask`` (or the given frame indices), ``(n, d)``.

    Columns follow :meth:`FeatureConfig.column_names`. Frames default to those labelled
    ``subtask`` in ``trial.subtask``; a trial without labels or without such frames is an error.
    """
    config = config or FeatureConfig()
    lm = landmarks or default_landmarks()
    if frames is None:
        if trial.subtask is None:
            raise ValueError(
                f"trial {trial.meta.subject!r} #{trial.meta.trial_number}: subtask = None "
                "(no per-frame subtask labels)"
            )
        frames = np.flatnonzero(np.asarray(trial.subtask) == subtask)
        if frames.size == 0:
            raise ValueError(
                f"trial {trial.meta.subject!r} #{trial.meta.trial_number}: subtask = "
                f"{subtask} ({subtask_name(trial, subtask)}) has no frames"
            )
    name = subtask_name(trial, subtask)
    pl_name, pr_name = config.organ_points.get(name, ("reference_point", "reference_point"))
    ov = lm.vectors.get(config.organ_vectors.get(name, "liver_normal"))
    if ov is None:
        raise KeyError(
            f"organ_vectors[{name!r}] = {config.organ_vectors.get(name)!r}: landmark vector "
            f"not defined; known: {sorted(lm.vectors)}"
        )
    cp = np.asarray(trial.measured_cp, dtype=float)[frames]
    tip_l, tip_r = cp[:, 0, :3], cp[:, 1, :3]
    ax_l, ax_r = shaft_axis(cp[:, 0, 3:]), shaft_axis(cp[:, 1, 3:])
    js = np.asarray(trial.measured_js, dtype=float)[frames]
    if subtask == config.footswitch_subtask:
        right_handle = np.asarray(trial.footswitch, dtype=float)[frames]
    else:
        right_handle = js[:, 9]
    cols = {
        "P_LO": tip_l - lm.point(pl_name),
        "P_RO": tip_r - lm.point(pr_name),
        "PO_L": np.column_stack([ax_l, js[:, 2]]),
        "alpha_L": js[:, 4:5],
        "PO_R": np.column_stack([ax_r, js[:, 7]]),
        "alpha_R": right_handle[:, None],
        "beta_L": np.arccos(np.clip(ax_l @ ov, -1.0, 1.0))[:, None],
        "beta_R": np.arccos(np.clip(ax_r @ ov, -1.0, 1.0))[:, None],
        "P_LR": tip_r - tip_l,
    }
    return np.concatenate([cols[g] for g in GROUP_NAMES if g in config.groups], axis=1)


def subtasks_present(trial: Trial) -> list[int]:
    """Subtask indices (>= 0) that have at least one frame in ``trial``."""
    if trial.subtask is None:
        return []
    return sorted(int(s) for s in np.unique(trial.subtask) if s >= 0)
