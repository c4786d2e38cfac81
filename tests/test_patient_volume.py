"""Patient-specific anatomy from a synthetic labelled phantom volume (NIfTI written by the test)."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest

from iras_drake.config import ConfigError
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.interaction import PatientModel
from iras_drake.patient.volume import DEFAULT_LABELS, scene_for, scene_from_labels, scene_from_volume
from iras_drake.trainer.kinematics import joints_from_tip_world

VOX_MM = 2.0
# Phantom truth (m): a liver ellipsoid and a gallbladder ellipsoid (axes along x, y, z) and a
# cystic duct cylinder along -y.
LIVER_C, LIVER_R = np.array([0.0, 0.075, -0.150]), np.array([0.050, 0.040, 0.016])
GB_C, GB_R = np.array([0.0, 0.020, -0.172]), np.array([0.010, 0.024, 0.010])
DUCT_Y, DUCT_XZ, DUCT_R = (-0.044, -0.006), np.array([0.0, -0.172]), 0.003


def phantom() -> tuple[np.ndarray, np.ndarray]:
    """Labels and a mirroring voxel -> world affine in mm (x runs from +60 mm down, as in RAS/LPS)."""
    affine = np.array([[-VOX_MM, 0, 0, 60.0], [0, VOX_MM, 0, -60.0], [0, 0, VOX_MM, -200.0], [0, 0, 0, 1]])
    shape = (61, 111, 41)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).astype(float)
    w = (idx @ affine[:3, :3].T + affine[:3, 3]) * 1e-3  # voxel centres, m
    labels = np.zeros(shape, np.int16)
    labels[np.sum(((w - LIVER_C) / LIVER_R) ** 2, axis=-1) <= 1] = DEFAULT_LABELS["liver"]
    labels[np.sum(((w - GB_C) / GB_R) ** 2, axis=-1) <= 1] = DEFAULT_LABELS["gallbladder"]
    in_duct = (np.hypot(w[..., 0] - DUCT_XZ[0], w[..., 2] - DUCT_XZ[1]) <= DUCT_R) & \
        (w[..., 1] >= DUCT_Y[0]) & (w[..., 1] <= DUCT_Y[1])
    labels[in_duct] = DEFAULT_LABELS["cystic_duct"]
    return labels, affine


@pytest.fixture(scope="module")
def nifti(tmp_path_factory):
    labels, affine = phantom()
    img = nib.Nifti1Image(labels, affine)
    img.header.set_xyzt_units("mm")
    path = tmp_path_factory.mktemp("vol") / "phantom.nii.gz"
    nib.save(img, str(path))
    return path


@pytest.fixture(scope="module")
def scene(nifti):
    return scene_from_volume(nifti)


def test_meshes_at_the_right_place_and_size(scene):
    half_voxel = 0.5 * VOX_MM * 1e-3
    for name, c, r in (("liver", LIVER_C, LIVER_R), ("gallbladder", GB_C, GB_R)):
        v = scene.organs[name].vertices
        assert len(scene.organs[name].faces) > 100
        assert np.allclose(v.min(axis=0), c - r, atol=2 * half_voxel), name
        assert np.allclose(v.max(axis=0), c + r, atol=2 * half_voxel), name
        assert np.allclose(0.5 * (v.min(axis=0) + v.max(axis=0)), c, atol=half_voxel), name


def test_signed_distance_field_matches_the_phantom(scene):
    liver = scene.organs["liver"].shape
    vox = VOX_MM * 1e-3
    assert liver.signed_distance(LIVER_C)[0] == pytest.approx(-LIVER_R[2], abs=vox)
    d, n = liver.signed_distance(LIVER_C + [0, 0, LIVER_R[2] + 0.010])  # 10 mm above the top
    assert d == pytest.approx(0.010, abs=vox) and n[2] > 0.95
    d, n = liver.signed_distance(LIVER_C - [LIVER_R[0] - 0.004, 0, 0])  # 4 mm inside, -x side
    assert d == pytest.approx(-0.004, abs=vox) and n[0] < -0.95
    far = liver.signed_distance([0.5, 0.5, 0.5])[0]
    assert far > 0.4


def test_landmarks_and_duct_follow_the_labels(scene):
    lm = scene.landmarks
    assert np.allclose(lm.point("gallbladder_body"), GB_C, atol=0.001)
    assert np.allclose(lm.point("liver_centre"), LIVER_C, atol=0.001)
    assert lm.point("gallbladder_fundus")[1] > GB_C[1] + 0.02  # fundus towards the liver (+y)
    duct = scene.duct()
    assert np.allclose(duct.a[[0, 2]], DUCT_XZ, atol=0.001)
    assert duct.a[1] == pytest.approx(DUCT_Y[1], abs=0.002)
    assert duct.b[1] == pytest.approx(DUCT_Y[0], abs=0.002)
    for name in ("clip_site_1", "clip_site_2", "cut_site"):
        assert duct.signed_distance(lm.point(name))[0] == pytest.approx(-duct.radius, abs=1e-9)


def test_volume_scene_gives_contact_forces(nifti):
    cfg = PatientConfig(volume=str(nifti))
    model = PatientModel(scene_for(cfg), cfg)
    fz = []
    for depth in (-0.004, 0.002, 0.005):  # tip centre below / into the liver's underside
        p = LIVER_C - [0, 0, LIVER_R[2] - depth]
        x = np.concatenate([joints_from_tip_world([-0.05, 0, -0.08], "left"),
                            joints_from_tip_world(p, "right"), np.zeros(10)])
        fz.append(model.update(model.initial_state(), 0.0, x, False, (0, 1)).tissue_wrench[1, 2])
    assert fz[0] == 0 and 0 < -fz[1] < -fz[2]  # pushed down, harder deeper in


def test_bad_volumes_are_refused(tmp_path):
    labels, affine = phantom()
    m = affine * 1e-3
    m[3, 3] = 1.0
    with pytest.raises(ConfigError, match="labels.gallbladder = 2"):
        scene_from_labels(np.where(labels == 2, 0, labels), m)
    singular = m.copy()
    singular[:, 2] = 0.0
    singular[3, 3] = 1.0
    with pytest.raises(ConfigError, match="not invertible"):
        scene_from_labels(labels, singular)
    with pytest.raises(ConfigError, match="spleen"):
        scene_from_labels(labels, m, {"liver": 1, "gallbladder": 2, "spleen": 9})
    (tmp_path / "junk.nii").write_text("not a volume")
    with pytest.raises(ConfigError, match="junk.nii"):
        scene_from_volume(tmp_path / "junk.nii")
    with pytest.raises(ConfigError, match="missing.nii"):
        scene_from_volume(tmp_path / "missing.nii")


def test_volume_scene_is_drawn_in_meshcat(scene):
    from pydrake.geometry import Meshcat, MeshcatParams

    from iras_drake.systems.patient_scene import PatientScene

    mc = Meshcat(MeshcatParams(host="localhost", port=0))
    drawing = PatientScene(mc, scene)
    ctx = drawing.CreateDefaultContext()
    from iras_drake.patient.interaction import PatientModel

    drawing.GetInputPort("patient_state").FixValue(ctx, PatientModel(scene).initial_state())
    drawing.ForcedPublish(ctx)
    for path in ("/patient/organs/liver", "/patient/gallbladder/gallbladder", "/patient/duct/segment_0"):
        assert mc.HasPath(path), path


def test_volume_pose_moves_the_anatomy(nifti, scene):
    pose = np.eye(4)
    pose[:3, 3] = [0.01, -0.02, 0.03]
    cfg = PatientConfig(volume=str(nifti), volume_pose=[float(v) for v in pose.ravel()])
    moved = scene_for(cfg)
    for name in ("liver", "gallbladder"):
        assert np.allclose(moved.organs[name].vertices, scene.organs[name].vertices + pose[:3, 3])
    assert np.allclose(moved.landmarks.point("gallbladder_body"), scene.landmarks.point("gallbladder_body")
                       + pose[:3, 3])
