"""The virtual patient's scene: organs with shape, tissue properties and looks (pure, no Drake).

A scene file (YAML, strict loading, ``schema_version: 1``) lists organs. Each organ has a
primitive shape used for contact (``sphere``, ``ellipsoid``, ``capsule``, ``box``), tissue
properties (stiffness k_hap of eq 3.11 in N/m, damping in N*s/m, whether it bleeds and whether a
grasper can hold it), a ``group`` (organs of the grasped organ's group move with the grasp), a
colour, and optionally a ``mesh`` (Wavefront OBJ, relative to the scene file) drawn instead of
the primitive. The built-in scene is ``models/patient/cholecystectomy.yaml``; a patient-specific
scene comes from a labelled volume (:mod:`iras_drake.patient.volume`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.config import ConfigError, check, check_nonneg, check_positive, load_yaml
from iras_drake.conventions import models_dir
from iras_drake.data.landmarks import Landmarks, default_landmarks
from iras_drake.patient.geometry import Box, Capsule, Ellipsoid, Shape, Sphere, rotation_from_axis

SCHEMA_VERSION = 1
#: Organs every scene must have (the procedure of 5.3.1 needs them).
REQUIRED_ORGANS = ("liver", "gallbladder", "cystic_duct")
DUCT = "cystic_duct"


@dataclass
class TissueSpec:
    """Tissue properties: contact stiffness k_hap (N/m, eq 3.11) and damping (N*s/m); the
    retraction stiffness of the held tissue when grasped (N/m); whether it bleeds on collision
    (``vascular``) and whether a grasper can hold it."""

    stiffness_n_per_m: float = 300.0
    damping_ns_per_m: float = 2.0
    hold_stiffness_n_per_m: float = 60.0
    vascular: bool = False
    graspable: bool = False

    def __post_init__(self) -> None:
        check_positive("stiffness_n_per_m", self.stiffness_n_per_m)
        check_nonneg("damping_ns_per_m", self.damping_ns_per_m)
        check_positive("hold_stiffness_n_per_m", self.hold_stiffness_n_per_m)


@dataclass
class OrganSpec:
    """One organ of a scene file (positions m, world frame)."""

    name: str
    shape: str
    centre: list[float] = field(default_factory=list)
    radii: list[float] = field(default_factory=list)
    radius: float = 0.0
    half_extents: list[float] = field(default_factory=list)
    axis: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    a: list[float] = field(default_factory=list)
    b: list[float] = field(default_factory=list)
    tissue: TissueSpec = field(default_factory=TissueSpec)
    group: str = ""
    color: list[float] = field(default_factory=lambda: [0.8, 0.4, 0.4, 1.0])
    mesh: str = ""
    optional: bool = False

    def __post_init__(self) -> None:
        shapes = ("sphere", "ellipsoid", "capsule", "box")
        check(self.shape in shapes, f"{self.name}.shape", self.shape, f"must be one of {list(shapes)}")
        need = {"sphere": ("centre",), "ellipsoid": ("centre", "radii"), "capsule": ("a", "b"),
                "box": ("centre", "half_extents")}[self.shape]
        for key in need:
            v = getattr(self, key)
            check(len(v) == 3, f"{self.name}.{key}", v, "must be 3 numbers (m)")
        if self.shape in ("sphere", "capsule"):
            check_positive(f"{self.name}.radius", self.radius)
        for key in ("radii", "half_extents"):
            if self.shape in ("ellipsoid", "box") and getattr(self, key):
                check(all(x > 0 for x in getattr(self, key)), f"{self.name}.{key}", getattr(self, key),
                      "must be > 0")
        check(len(self.color) == 4 and all(0 <= c <= 1 for c in self.color), f"{self.name}.color",
              self.color, "must be 4 numbers in [0, 1] (r, g, b, a)")


@dataclass
class SceneSpec:
    """A scene file."""

    schema_version: int
    name: str
    organs: list[OrganSpec]

    def __post_init__(self) -> None:
        check(self.schema_version == SCHEMA_VERSION, "schema_version", self.schema_version,
              f"this version reads {SCHEMA_VERSION}")


@dataclass
class Organ:
    """An organ of the running scene: contact shape, tissue, group, colour, optional mesh."""

    name: str
    shape: Shape
    tissue: TissueSpec
    group: str = ""
    color: tuple[float, float, float, float] = (0.8, 0.4, 0.4, 1.0)
    vertices: np.ndarray | None = None  # (V, 3) m, world frame
    faces: np.ndarray | None = None  # (F, 3) int


@dataclass
class Scene:
    """Organs by name plus the landmarks of the same patient."""

    name: str
    organs: dict[str, Organ]
    landmarks: Landmarks

    def duct(self) -> Capsule:
        """The cystic duct's capsule (gallbladder end ``a``, common-duct end ``b``)."""
        shape = self.organs[DUCT].shape
        if not isinstance(shape, Capsule):
            raise ConfigError(f"{DUCT}.shape = {type(shape).__name__}: the cystic duct must be a capsule")
        return shape


def shape_from_spec(spec: OrganSpec) -> Shape:
    """The contact shape of an organ spec."""
    rot = rotation_from_axis(np.asarray(spec.axis, float))
    if spec.shape == "sphere":
        return Sphere(np.asarray(spec.centre, float), spec.radius)
    if spec.shape == "ellipsoid":
        return Ellipsoid(np.asarray(spec.centre, float), np.asarray(spec.radii, float), rot)
    if spec.shape == "capsule":
        return Capsule(np.asarray(spec.a, float), np.asarray(spec.b, float), spec.radius)
    return Box(np.asarray(spec.centre, float), np.asarray(spec.half_extents, float), rot)


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a Wavefront OBJ; polygons are fanned into triangles.

    A missing file, a malformed line or a face index out of range is a :class:`ConfigError`
    naming the file (and the line).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"mesh {str(path)!r}: file does not exist")
    verts, faces = [], []
    for lineno, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        try:
            if parts[0] == "v":
                verts.append([float(x) for x in parts[1:4]])
                if len(verts[-1]) != 3:
                    raise ValueError("a vertex needs 3 coordinates")
            elif parts[0] == "f":
                idx = [int(tok.split("/")[0]) for tok in parts[1:]]
                if len(idx) < 3:
                    raise ValueError("a face needs 3 vertices")
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
        except ValueError as exc:
            raise ConfigError(f"mesh {str(path)!r} line {lineno}: {line.strip()!r}: {exc}") from None
    v = np.asarray(verts, float).reshape(-1, 3)
    f = np.asarray(faces, int).reshape(-1, 3)
    if len(f) == 0:
        raise ConfigError(f"mesh {str(path)!r}: no faces")
    if f.min() < 0 or f.max() >= len(v):
        raise ConfigError(f"mesh {str(path)!r}: a face refers to a vertex that does not exist")
    return v, f


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a triangle mesh (vertices m, faces 0-based) as Wavefront OBJ."""
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(vertices, float)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, int)]
    Path(path).write_text("# iras-drake patient mesh, metres\n" + "\n".join(lines) + "\n")


def default_scene_path() -> Path:
    """The shipped cholecystectomy scene file."""
    return models_dir() / "patient" / "cholecystectomy.yaml"


def load_scene(path: str | Path | None = None, include_optional: bool = False,
               landmarks: Landmarks | None = None) -> Scene:
    """Load a scene file (default: the shipped cholecystectomy), skipping optional organs unless asked."""
    path = Path(path) if path else default_scene_path()
    spec = load_yaml(SceneSpec, path)
    organs: dict[str, Organ] = {}
    for o in spec.organs:
        if o.optional and not include_optional:
            continue
        check(o.name not in organs, "organs.name", o.name, "appears twice")
        organ = Organ(o.name, shape_from_spec(o), o.tissue, o.group, tuple(o.color))
        if o.mesh:
            try:
                organ.vertices, organ.faces = read_obj(path.parent / o.mesh)
            except ConfigError as exc:
                raise ConfigError(f"{path}: {o.name}.mesh = {o.mesh!r}: {exc}") from None
        organs[o.name] = organ
    missing = [n for n in REQUIRED_ORGANS if n not in organs]
    if missing:
        raise ConfigError(f"{path}: organs = {sorted(organs)}: missing required organ(s) {missing}")
    scene = Scene(spec.name, organs, landmarks or default_landmarks())
    scene.duct()
    return scene
