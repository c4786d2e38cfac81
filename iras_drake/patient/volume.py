"""Patient-specific anatomy from a labelled volume (NIfTI), pure: one mesh and one signed
distance field per organ label, placed by the volume's affine.

A label volume holds an integer per voxel (0 background). :data:`DEFAULT_LABELS` names the
project's mapping from organ to label; pass another mapping for other segmentations (for example
a TotalSegmentator CT segmentation labels the liver 5 and the gallbladder 4:
``{"liver": 5, "gallbladder": 4}``). Each present label becomes an organ: its surface by marching
cubes (scikit-image) at the half-voxel level, vertices mapped by the affine (voxel -> patient
frame, NIfTI's mm converted to m by its header units) and then by ``pose`` (patient frame ->
the trainer's world frame, a 4x4 in m: a CT in RAS mm must be brought under the trocars);
contact uses a signed distance field from the label's Euclidean distance transform.

Landmarks are derived from the anatomy: organ centroids, the gallbladder's principal axis
(fundus at the end nearer the liver), the Hartmann's pouch at the other end, and the cystic duct
along its label's principal axis (or, when the volume has none -- a CT rarely resolves it -- a
38 mm duct continuing the gallbladder axis from the pouch), with the clip and cut sites at the
same fractions of the duct as in the built-in patient.

To use a real CT segmentation: export the label map as NIfTI (``.nii``/``.nii.gz``), pass its
label values in ``labels``, and a ``pose`` that puts the gallbladder about 0.17 m under the
trocars (``PatientConfig.volume_pose``). DICOM series: convert to NIfTI first (for example with
dcm2niix); pydicom is not a dependency of this project.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iras_drake.config import ConfigError
from iras_drake.data.landmarks import Landmarks, default_landmarks
from iras_drake.patient.geometry import Capsule, GridSDF
from iras_drake.patient.scene import DUCT, Organ, Scene, TissueSpec, load_scene

#: The project's default label -> organ mapping (organ name: label value).
DEFAULT_LABELS: dict[str, int] = {
    "liver": 1,
    "gallbladder": 2,
    "hartmann_pouch": 3,
    "cystic_duct": 4,
    "cystic_artery": 5,
    "liver_bed": 6,
}
#: Organs a volume must contain.
REQUIRED_VOLUME_ORGANS = ("liver", "gallbladder")

_TISSUE = {
    "liver": TissueSpec(250.0, 2.0, 150.0, vascular=True, graspable=False),
    "liver_bed": TissueSpec(400.0, 2.0, 150.0, vascular=True, graspable=False),
    "gallbladder": TissueSpec(150.0, 1.5, 60.0, vascular=False, graspable=True),
    "hartmann_pouch": TissueSpec(150.0, 1.5, 60.0, vascular=False, graspable=True),
    "cystic_duct": TissueSpec(200.0, 1.0, 80.0, vascular=False, graspable=True),
    "cystic_artery": TissueSpec(400.0, 1.0, 60.0, vascular=True, graspable=False),
}
_COLOR = {
    "liver": (0.50, 0.13, 0.10, 1.0), "liver_bed": (0.62, 0.20, 0.18, 1.0),
    "gallbladder": (0.35, 0.55, 0.25, 1.0), "hartmann_pouch": (0.30, 0.50, 0.22, 1.0),
    "cystic_duct": (0.85, 0.80, 0.55, 1.0), "cystic_artery": (0.80, 0.10, 0.10, 1.0),
}
_UNIT_TO_M = {"mm": 1e-3, "meter": 1.0, "micron": 1e-6, "unknown": 1e-3}
DEFAULT_DUCT_LENGTH_M = 0.038
DEFAULT_DUCT_RADIUS_M = 0.003


def load_label_volume(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Labels (int array, 3-D) and the voxel -> patient affine in m (4x4) of a NIfTI file."""
    import nibabel as nib

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"volume {str(path)!r}: file does not exist")
    try:
        img = nib.load(str(path))
        data = np.asanyarray(img.dataobj)
    except Exception as exc:  # nibabel raises several types for a bad file
        raise ConfigError(f"volume {str(path)!r}: cannot be read as NIfTI: {exc}") from None
    if data.ndim != 3:
        raise ConfigError(f"volume {str(path)!r}: shape {data.shape}: a label volume must be 3-D")
    unit = img.header.get_xyzt_units()[0] or "unknown"
    affine = np.asarray(img.affine, float).copy()
    affine[:3, :] *= _UNIT_TO_M.get(unit, 1e-3)
    return np.rint(data).astype(np.int32), affine


def _check_affine(affine: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(affine, float)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{what} = {a.tolist()}: must be a finite 4x4 matrix")
    if abs(np.linalg.det(a[:3, :3])) < 1e-15 or np.linalg.cond(a[:3, :3]) > 1e8:
        raise ConfigError(f"{what} = {a.tolist()}: is not invertible")
    return a


def organ_mesh(mask: np.ndarray, world_from_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Marching-cubes surface (vertices (V, 3) world m, faces (F, 3)) of a boolean voxel mask."""
    from skimage.measure import marching_cubes

    padded = np.pad(mask.astype(np.float32), 1)
    verts, faces, _, _ = marching_cubes(padded, level=0.5)
    verts = verts - 1.0  # undo the pad: vertex coordinates are voxel indices
    world = verts @ world_from_index[:3, :3].T + world_from_index[:3, 3]
    if np.linalg.det(world_from_index[:3, :3]) < 0:
        faces = faces[:, ::-1]  # keep outward winding under a mirroring affine
    return world, faces.astype(np.int64)


def _principal_axis(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    axis = vt[0]
    t = (points - c) @ axis
    return c, axis, t


def _landmarks(organ_points: dict[str, np.ndarray]) -> tuple[Landmarks, Capsule]:
    base = default_landmarks()
    liver_c = organ_points["liver"].mean(axis=0)
    gb = organ_points["gallbladder"]
    c, axis, t = _principal_axis(gb)
    if np.dot(liver_c - c, axis) < 0:
        axis, t = -axis, -t  # the axis points from the pouch to the fundus (towards the liver)
    fundus = c + t.max() * axis
    if "hartmann_pouch" in organ_points:
        pouch = organ_points["hartmann_pouch"].mean(axis=0)
    else:
        pouch = c + 0.85 * t.min() * axis
    neck = c + t.min() * axis
    if DUCT in organ_points:
        dc, daxis, dt = _principal_axis(organ_points[DUCT])
        ends = [dc + dt.min() * daxis, dc + dt.max() * daxis]
        ends.sort(key=lambda p: np.linalg.norm(p - neck))
        a, b = ends
        radius = DEFAULT_DUCT_RADIUS_M
    else:
        a = neck - 0.002 * axis
        b = a - DEFAULT_DUCT_LENGTH_M * axis
        radius = DEFAULT_DUCT_RADIUS_M
    duct = Capsule(a, b, radius)
    # Fractions along the duct of the built-in patient's sites.
    d0a, d0b = base.point("duct_start"), base.point("duct_end")

    def frac(name: str) -> float:
        return float(np.dot(base.point(name) - d0a, d0b - d0a) / np.dot(d0b - d0a, d0b - d0a))

    ab = b - a
    pts = {
        "liver_centre": liver_c, "gallbladder_fundus": fundus, "gallbladder_body": c,
        "hartmann_pouch": pouch, "grasp_point": pouch, "duct_start": a, "duct_end": b,
        "reference_point": 0.5 * (c + liver_c),
    }
    for name in ("clip_site_1", "clip_site_2", "clip_site_3", "cut_site"):
        pts[name] = a + frac(name) * ab
    pts["dissection_zone"] = a + frac("dissection_zone") * ab
    vec = {
        "duct_axis": ab / np.linalg.norm(ab),
        "gallbladder_axis": axis,
        "liver_normal": base.vectors["liver_normal"],
    }
    radii = {"dissection_zone": base.radii["dissection_zone"], "duct": radius}
    return Landmarks({k: np.asarray(v, float) for k, v in pts.items()}, vec, radii), duct


def scene_from_labels(labels: np.ndarray, affine: np.ndarray, mapping: dict[str, int] | None = None,
                      pose: np.ndarray | None = None, name: str = "volume") -> Scene:
    """A :class:`Scene` from a label array and its voxel -> patient affine (m).

    Errors (:class:`ConfigError`): an affine or pose that is not invertible, a required organ
    (liver, gallbladder) with no voxels, an unknown organ name in ``mapping``.
    """
    mapping = dict(DEFAULT_LABELS if not mapping else mapping)
    unknown = [k for k in mapping if k not in _TISSUE]
    if unknown:
        raise ConfigError(f"labels: organ(s) {unknown} unknown; known: {sorted(_TISSUE)}")
    affine = _check_affine(affine, "affine")
    pose = _check_affine(np.eye(4) if pose is None else pose, "volume_pose")
    w_from_i = pose @ affine
    labels = np.asarray(labels)
    organs: dict[str, Organ] = {}
    points: dict[str, np.ndarray] = {}
    for organ, value in mapping.items():
        mask = labels == value
        n = int(mask.sum())
        if n == 0:
            if organ in REQUIRED_VOLUME_ORGANS:
                raise ConfigError(f"labels.{organ} = {value}: the volume has no voxels with this label "
                                  f"(required organ {organ!r})")
            continue
        idx = np.argwhere(mask).astype(float)
        points[organ] = idx @ w_from_i[:3, :3].T + w_from_i[:3, 3]
        if organ == DUCT:
            continue  # the duct is a capsule (for clip and cut positions), made below
        verts, faces = organ_mesh(mask, w_from_i)
        group = "gallbladder" if organ in ("gallbladder", "hartmann_pouch") else ""
        organs[organ] = Organ(organ, GridSDF.from_mask(mask, w_from_i), _TISSUE[organ], group,
                              _COLOR[organ], verts, faces)
    landmarks, duct = _landmarks(points)
    organs[DUCT] = Organ(DUCT, duct, _TISSUE[DUCT], "", _COLOR[DUCT])
    return Scene(name, organs, landmarks)


def scene_from_volume(path: str | Path, mapping: dict[str, int] | None = None,
                      pose: np.ndarray | None = None) -> Scene:
    """A :class:`Scene` from a NIfTI label volume (see the module docstring)."""
    labels, affine = load_label_volume(path)
    return scene_from_labels(labels, affine, mapping, pose, name=Path(path).name)


def scene_for(config) -> Scene:
    """The scene a :class:`~iras_drake.patient.config.PatientConfig` asks for: a labelled volume
    if ``config.volume`` is set, else the scene file (the shipped one by default)."""
    if config.volume:
        pose = np.asarray(config.volume_pose, float).reshape(4, 4) if config.volume_pose else None
        return scene_from_volume(config.volume, config.labels or None, pose)
    return load_scene(config.scene or None, include_optional=config.include_cystic_artery)
