"""Project-wide conventions: arms, joint order, travel limits, resolutions and unit helpers.

Everything inside the package is SI (m, rad, s, N, N*m). Millimetres and degrees appear only at
the edges (reports, plots, importers) and are converted by the helpers here.

Per arm the joint order is ``[pitch q1, yaw q2, roll q3, translation q4, grasp q5]`` (thesis
Fig 3-3); two arms, ``left`` then ``right``, give 10 positions and 10 velocities.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ARMS: tuple[str, str] = ("left", "right")
JOINTS: tuple[str, ...] = ("pitch", "yaw", "roll", "translation", "grasp")
N_ARM_JOINTS = len(JOINTS)
N_JOINTS = 2 * N_ARM_JOINTS
#: Indices of the rotational joints (rad) and the prismatic one (m) within one arm.
ROTATIONAL = (0, 1, 2, 4)
PRISMATIC = (3,)

#: Full names of the 10 joints in project order, e.g. ``left_pitch``.
JOINT_NAMES: tuple[str, ...] = tuple(f"{a}_{j}" for a in ARMS for j in JOINTS)

#: Trocar (remote centre of motion) positions in the world frame, m. World: z up, x from the
#: left trocar to the right one, y towards the patient's head. The trocars are 0.1 m apart.
TROCAR_POSITIONS: dict[str, tuple[float, float, float]] = {
    "left": (-0.05, 0.0, 0.0),
    "right": (0.05, 0.0, 0.0),
}

# Travel limits of Fig 3-3: pitch 120 deg, yaw 120 deg, roll 360 deg, translation 350 mm, grasp
# 60 deg. Pitch, yaw and roll are centred on zero; translation is the insertion depth of the tip
# below the trocar; grasp is the handle opening angle from closed.
_LOWER_ARM = np.array([-np.pi / 3, -np.pi / 3, -np.pi, 0.0, 0.0])
_UPPER_ARM = np.array([np.pi / 3, np.pi / 3, np.pi, 0.35, np.pi / 3])
JOINT_LOWER: np.ndarray = np.concatenate([_LOWER_ARM, _LOWER_ARM])
JOINT_UPPER: np.ndarray = np.concatenate([_UPPER_ARM, _UPPER_ARM])
JOINT_LOWER.setflags(write=False)
JOINT_UPPER.setflags(write=False)

#: Pinion radius of the translation drive (rack and pinion), m. Chosen: 10 mm, a common pinion
#: for a 350 mm rack; it turns the 0.015 deg actuator resolution into 2.6 um of travel.
PINION_RADIUS_M = 0.010

#: Actuator/encoder resolution per joint (Table 3-1), in joint units (rad, or m for translation).
_RES_DEG = np.array([0.008, 0.008, 0.008, 0.015, 0.008])
_RES_ARM = np.deg2rad(_RES_DEG)
_RES_ARM[3] = np.deg2rad(0.015) * PINION_RADIUS_M
ENCODER_RESOLUTION: np.ndarray = np.concatenate([_RES_ARM, _RES_ARM])
ENCODER_RESOLUTION.setflags(write=False)

#: ATI Nano17 resolution as calibrated in 3.2.4: force N, torque N*m (0.0625 N*mm).
FORCE_RESOLUTION_N = 0.0125
TORQUE_RESOLUTION_NM = 0.0625e-3

#: Radius of the pitch and yaw arcs at the contact area of the friction experiment (3.4.2, Fig
#: 3-10), m. Joint torque = contact force x radius; joint rate = contact velocity / radius.
#: Chosen: 60 mm, the size of the trainer's semi-spherical mechanism (Fig 3-4).
ARC_RADIUS_M = 0.060


def arm_slice(arm: str | int) -> slice:
    """Slice of one arm's joints in a 10-vector (``"left"``/0 or ``"right"``/1)."""
    i = ARMS.index(arm) if isinstance(arm, str) else int(arm)
    return slice(i * N_ARM_JOINTS, (i + 1) * N_ARM_JOINTS)


def to_mm(x_m):
    """Metres -> millimetres."""
    return np.asarray(x_m) * 1e3


def to_deg(x_rad):
    """Radians -> degrees."""
    return np.rad2deg(x_rad)


def joint_to_display(q, joint_index: int):
    """A joint value in display units: degrees for rotational joints, mm for translation."""
    return to_mm(q) if joint_index % N_ARM_JOINTS in PRISMATIC else to_deg(q)


def joint_display_unit(joint_index: int) -> str:
    """``"mm"`` for the translation joint, ``"deg"`` otherwise."""
    return "mm" if joint_index % N_ARM_JOINTS in PRISMATIC else "deg"


#: Where every ``iras`` command writes by default (each command's ``--out`` changes it).
OUTPUT_ROOT = Path("iras_out")


def output_dir(command: str) -> Path:
    """The default output folder of ``iras <command>``: ``iras_out/<command>``."""
    return OUTPUT_ROOT / command


def repo_root() -> Path:
    """The checkout's top folder (holds ``models/`` and ``diagrams/``)."""
    return Path(__file__).resolve().parents[1]


def resolve_path(path: str | Path) -> Path:
    """A path as given if it exists, else relative to the checkout's top folder (so scenario files
    can name shipped models as ``models/...`` from any working directory)."""
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    q = repo_root() / p
    return q if model_exists(q) else p


def model_exists(path: str | Path) -> bool:
    """A saved model: a folder, or the ``PATH.json`` + ``PATH.npz`` pair of a stacked HMM."""
    p = Path(path)
    return p.exists() or p.with_name(p.name + ".json").is_file()


def models_dir() -> Path:
    """``models/`` of the checkout."""
    return repo_root() / "models"


def default_urdf() -> Path:
    """The trainer's URDF shipped in ``models/urdf``."""
    return models_dir() / "urdf" / "iras_trainer.urdf"
