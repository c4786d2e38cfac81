"""Named anatomical landmarks of the built-in cholecystectomy patient, world frame, m.

The world frame has z up with the two trocars at z = 0, x = -0.05 (left) and x = +0.05 (right);
y points towards the patient's head. The gallbladder lies under the liver between the trocars,
its cystic duct running towards -y. These positions are what the synthetic surgeons aim at, what
the scene draws and what the features of eq 5.4 and 6.1 are measured against; a patient-specific
scene supplies its own mapping with the same names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Landmarks:
    """Points (m, world frame) and unit vectors of one patient."""

    points: dict[str, np.ndarray] = field(default_factory=dict)
    vectors: dict[str, np.ndarray] = field(default_factory=dict)
    radii: dict[str, float] = field(default_factory=dict)

    def point(self, name: str) -> np.ndarray:
        """A landmark point by name, m; a clear error for an unknown name."""
        try:
            return self.points[name]
        except KeyError:
            raise KeyError(f"landmark {name!r} is not defined; known: {sorted(self.points)}") from None


def default_landmarks() -> Landmarks:
    """The built-in patient's landmarks."""
    p = {
        "liver_centre": (0.0, 0.075, -0.150),
        "gallbladder_fundus": (0.0, 0.055, -0.168),
        "gallbladder_body": (0.0, 0.025, -0.172),
        "hartmann_pouch": (0.0, -0.004, -0.175),
        "grasp_point": (0.0, -0.002, -0.170),
        "dissection_zone": (0.004, -0.016, -0.176),
        "clip_site_1": (0.0, -0.020, -0.178),  # distal clip, gallbladder side
        "clip_site_2": (0.0, -0.034, -0.178),  # proximal clips, common-duct side
        "clip_site_3": (0.0, -0.040, -0.178),
        "cut_site": (0.0, -0.027, -0.178),
        "duct_start": (0.0, -0.012, -0.178),
        "duct_end": (0.0, -0.050, -0.178),
        "reference_point": (0.0, 0.020, -0.160),  # organ point for the features of eq 5.4 / 6.1
    }
    v = {
        "duct_axis": (0.0, -1.0, 0.0),
        "liver_normal": (0.0, 0.0, 1.0),
        "gallbladder_axis": (0.0, 1.0, 0.15),
    }
    radii = {"dissection_zone": 0.012, "duct": 0.003}
    vec = {k: np.asarray(x, float) / np.linalg.norm(x) for k, x in v.items()}
    return Landmarks({k: np.asarray(x, float) for k, x in p.items()}, vec, radii)
