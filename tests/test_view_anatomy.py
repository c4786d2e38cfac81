"""The procedural anatomy: smooth closed meshes with outward normals inside their contact shapes,
the cavity around the organs and the ports, and the NIfTI label volume read back through the CT path
(iras_drake.patient.volume)."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.conventions import TROCAR_POSITIONS
from iras_drake.patient.anatomy import CAVITY, build_anatomy, label_volume, write_label_volume
from iras_drake.patient.scene import load_scene
from iras_drake.patient.volume import DEFAULT_LABELS, scene_from_volume

PORTS = np.array(list(TROCAR_POSITIONS.values()) + [[0.0, -0.10, 0.0]])


@pytest.fixture(scope="module")
def scene():
    return load_scene(include_optional=True)


@pytest.fixture(scope="module")
def anatomy(scene):
    return build_anatomy(scene, PORTS)


def _signed_volume(m) -> float:
    v, f = m.vertices, m.faces
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def test_every_organ_of_the_procedure_has_a_mesh(anatomy):
    for name in ("liver", "gallbladder", "cystic_duct", "cystic_artery", "liver_bed", "hartmann_pouch"):
        assert name in anatomy.organs
    assert anatomy.cavity is not None and anatomy.cavity.name == CAVITY


def test_meshes_are_closed_with_outward_unit_normals(anatomy):
    for m in anatomy.organs.values():
        edges = np.sort(np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2), f"{m.name}: not a closed surface"
        assert _signed_volume(m) > 0, f"{m.name}: faces wound inwards"
        np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-9)
        outward = ((m.vertices - m.vertices.mean(axis=0)) * m.normals).sum(axis=1)
        assert (outward > 0).mean() > 0.95, m.name
    # the cavity is seen from inside: its normals point in
    c = anatomy.cavity
    assert _signed_volume(c) < 0
    assert (((c.vertices - c.vertices.mean(axis=0)) * c.normals).sum(axis=1) < 0).all()


def test_visible_surface_lies_inside_its_contact_shape(scene, anatomy):
    for name in ("liver", "gallbladder", "hartmann_pouch", "cystic_duct", "liver_bed"):
        shape = scene.organs[name].shape
        d = np.array([shape.signed_distance(p)[0] for p in anatomy.organs[name].vertices[::7]])
        assert d.max() < 1e-3, f"{name}: a vertex {d.max() * 1e3:.2f} mm outside the contact surface"
        assert np.median(d) > -4e-3, f"{name}: the mesh is far inside its contact shape"


def test_the_cavity_encloses_organs_and_ports(anatomy):
    c = anatomy.cavity
    centre = 0.5 * (c.vertices.min(axis=0) + c.vertices.max(axis=0))
    radii = 0.5 * (c.vertices.max(axis=0) - c.vertices.min(axis=0))
    inside = lambda p: (((p - centre) / radii) ** 2).sum(axis=-1) < 1.0  # noqa: E731
    assert inside(anatomy.sample_points()).all()
    assert inside(PORTS).all()


def test_label_volume_is_read_back_by_the_ct_path(scene, tmp_path):
    vol, affine = label_volume(scene, spacing_m=0.0015)
    for organ in ("liver", "gallbladder", "cystic_duct", "liver_bed"):
        assert (vol == DEFAULT_LABELS[organ]).sum() > 0, organ
    path = write_label_volume(tmp_path / "patient.nii.gz", scene, spacing_m=0.0015)
    back = scene_from_volume(path)
    for organ in ("liver", "gallbladder", "hartmann_pouch"):
        want = scene.organs[organ].shape.centre
        got = back.organs[organ].vertices.mean(axis=0)
        assert np.linalg.norm(got - want) < 0.003, (organ, got, want)
    # the duct from the volume runs where the scene's does
    d0, d1 = scene.duct(), back.duct()
    assert np.linalg.norm(d1.a - d0.a) < 0.004 and np.linalg.norm(d1.b - d0.b) < 0.004
    # a tip inside the gallbladder of the volume scene is inside; one 2 cm above the liver is out
    gb = back.organs["gallbladder"].shape
    assert gb.signed_distance(scene.organs["gallbladder"].shape.centre)[0] < 0
    assert back.organs["liver"].shape.signed_distance(np.array([0.0, 0.075, -0.11]))[0] > 0.01
