"""Procedural anatomy of the cholecystectomy patient: smooth triangle meshes with vertex normals and
tissue colours, inside an abdominal cavity (pure numpy, no Drake).

The meshes are what the trainee sees (Meshcat and the laparoscope's RgbdSensor); the organs'
contact shapes stay those of the scene (:mod:`iras_drake.patient.scene`), and each mesh is built
from its organ's contact shape so that the two agree:

- ellipsoids (liver, gallbladder) become subdivided ellipsoids shaped like the organ: the liver
  thins towards its inferior edge (-y; a liver's free edge is sharp, its dome thick) with a
  shallow notch between the lobes; the gallbladder is pear-shaped, widest at the fundus (+axis)
  and narrowing to the neck. Shaping only scales the contact ellipsoid inwards (by at most 30 %
  of a semi-axis), so a visible surface is never outside its contact surface;
- the liver bed (a box) becomes a rounded slab (a superellipsoid of exponent 4), Hartmann's
  pouch (a sphere) a sphere, the cystic duct and artery (capsules) tubes with round ends;
- a volume organ (a marching-cubes mesh) keeps its mesh and gets normals.

The abdominal cavity is an ellipsoid around the organs with its faces turned inwards (normals
point into the cavity), coloured like peritoneum; seen from outside, back-face culling leaves
only its far wall, so an outside view looks into it.

:func:`label_volume` rasterises the same anatomy into a labelled voxel grid (the labels of
:data:`iras_drake.patient.volume.DEFAULT_LABELS`) and :func:`write_label_volume` writes it as
NIfTI (mm), which :func:`iras_drake.patient.volume.scene_from_volume` reads back: the CT path
exercised on the project's own patient.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.patient.geometry import Box, Capsule, Ellipsoid, GridSDF, Sphere
from iras_drake.patient.scene import DUCT, Scene

#: Tissue colours (r, g, b, a in [0, 1]) of the visible anatomy; the scene file's colours are used
#: for organs not listed here.
TISSUE_COLORS: dict[str, tuple[float, float, float, float]] = {
    "liver": (0.55, 0.16, 0.12, 1.0),
    "liver_bed": (0.66, 0.26, 0.22, 1.0),
    "gallbladder": (0.36, 0.58, 0.28, 1.0),
    "hartmann_pouch": (0.33, 0.53, 0.26, 1.0),
    "cystic_duct": (0.88, 0.80, 0.52, 1.0),
    "cystic_artery": (0.78, 0.12, 0.14, 1.0),
}
#: The cavity wall: pale, yellowish peritoneum (hue and saturation well apart from the organs').
CAVITY_COLOR = (0.86, 0.74, 0.64, 1.0)
CAVITY = "abdominal_cavity"
#: Rasterisation order of :func:`label_volume`: a voxel inside several organs takes the first.
LABEL_ORDER = ("cystic_duct", "cystic_artery", "hartmann_pouch", "gallbladder", "liver_bed", "liver")


@dataclass
class TriMesh:
    """A triangle mesh in the world frame: vertices (V, 3) m, faces (F, 3) int (counter-clockwise
    seen from outside), unit vertex normals (V, 3), colour, and the group it moves with."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    color: tuple[float, float, float, float]
    group: str = ""

    def to_obj(self) -> str:
        """Wavefront OBJ text with vertex normals (``f a//a b//b c//c``), metres."""
        lines = [f"# iras-drake procedural anatomy: {self.name}, metres"]
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in self.vertices]
        lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in self.normals]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in self.faces + 1]
        return "\n".join(lines) + "\n"

    def centroid(self) -> np.ndarray:
        """Mean of the vertices, m."""
        return self.vertices.mean(axis=0)


@dataclass
class Anatomy:
    """The visible patient: one mesh per organ (by name) and the cavity around them."""

    organs: dict[str, TriMesh]
    cavity: TriMesh | None = None
    extra: dict = field(default_factory=dict)

    def meshes(self) -> list[TriMesh]:
        """Organ meshes then the cavity."""
        return list(self.organs.values()) + ([self.cavity] if self.cavity is not None else [])

    def sample_points(self, per_organ: int = 200) -> np.ndarray:
        """Up to ``per_organ`` vertices of every organ (not the cavity), (N, 3) m."""
        pts = []
        for m in self.organs.values():
            step = max(1, len(m.vertices) // per_organ)
            pts.append(m.vertices[::step])
        return np.concatenate(pts) if pts else np.zeros((0, 3))


# -- mesh primitives -----------------------------------------------------------------------------


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh (faces counter-clockwise from outside)."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, int)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |fn| = 2 x area
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(length, 1e-15)


def unit_sphere(n_lat: int = 24, n_lon: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """A latitude-longitude unit sphere: vertices (V, 3) and outward faces (F, 3); poles on +-z."""
    lat = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    th, ph = np.meshgrid(lat, lon, indexing="ij")
    ring = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    verts = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
    south = len(verts) - 1

    def idx(i: int, j: int) -> int:
        return 1 + i * n_lon + (j % n_lon)

    faces = []
    for j in range(n_lon):
        faces.append([0, idx(0, j), idx(0, j + 1)])
        faces.append([south, idx(n_lat - 2, j + 1), idx(n_lat - 2, j)])
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j), idx(i + 1, j + 1)
            faces += [[a, c, b], [b, c, d]]
    return verts, np.asarray(faces, int)


def _placed(name: str, local: np.ndarray, faces: np.ndarray, rotation: np.ndarray, centre: np.ndarray,
            color, group: str = "") -> TriMesh:
    world = local @ np.asarray(rotation, float).T + np.asarray(centre, float)
    if np.linalg.det(rotation) < 0:
        faces = faces[:, ::-1]
    return TriMesh(name, world, faces, vertex_normals(world, faces), tuple(color), group)


def ellipsoid_mesh(name: str, centre, radii, rotation=None, color=(0.8, 0.4, 0.4, 1.0), group: str = "",
                   shaping=None, n_lat: int = 24, n_lon: int = 48) -> TriMesh:
    """An ellipsoid of semi-axes ``radii`` (m) along the columns of ``rotation`` about ``centre``;
    ``shaping(u) -> (N, 3)`` (optional) scales each unit-sphere point ``u`` per axis (values in
    (0, 1]: the shape stays inside the ellipsoid)."""
    u, faces = unit_sphere(n_lat, n_lon)
    scale = np.ones_like(u) if shaping is None else np.clip(shaping(u), 0.05, 1.0)
    local = u * scale * np.asarray(radii, float)
    return _placed(name, local, faces, np.eye(3) if rotation is None else rotation, centre, color, group)


def superellipsoid_mesh(name: str, centre, half, rotation=None, exponent: float = 4.0,
                        color=(0.8, 0.4, 0.4, 1.0), group: str = "") -> TriMesh:
    """A rounded box: |x/a|^e + |y/b|^e + |z/c|^e = 1 with half extents ``half`` (m)."""
    u, faces = unit_sphere(20, 40)
    norm = (np.abs(u) ** exponent).sum(axis=1, keepdims=True) ** (1.0 / exponent)
    local = u / np.maximum(norm, 1e-12) * np.asarray(half, float)
    return _placed(name, local, faces, np.eye(3) if rotation is None else rotation, centre, color, group)


def tube_mesh(name: str, a, b, radius: float, color=(0.8, 0.8, 0.5, 1.0), group: str = "",
              taper: float = 1.0, n_around: int = 20, n_along: int = 16) -> TriMesh:
    """A tube of ``radius`` (m) from ``a`` to ``b`` with hemispherical ends (a capsule's surface);
    the radius runs linearly from ``radius`` at ``a`` to ``taper * radius`` at ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / max(length, 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    ang = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    circle = np.cos(ang)[:, None] * x + np.sin(ang)[:, None] * y
    rings, n_cap = [], 6
    # cap at a: latitudes from the pole to the equator; then the body; then the cap at b
    for k in range(1, n_cap + 1):
        t = 0.5 * np.pi * k / n_cap
        rings.append(a - radius * np.cos(t) * z + radius * np.sin(t) * circle)
    for k in range(1, n_along):
        s = k / n_along
        rings.append(a + s * axis + radius * (1 + (taper - 1) * s) * circle)
    rb = radius * taper
    for k in range(n_cap - 1, 0, -1):
        t = 0.5 * np.pi * k / n_cap
        rings.append(b + rb * np.cos(t) * z + rb * np.sin(t) * circle)
    ring = np.concatenate(rings)
    verts = np.vstack([a - radius * z, ring, b + rb * z])
    last = len(verts) - 1
    n_rings = len(rings)

    def idx(i: int, j: int) -> int:
        return 1 + i * n_around + (j % n_around)

    faces = []
    for j in range(n_around):
        faces.append([0, idx(0, j + 1), idx(0, j)])
        faces.append([last, idx(n_rings - 1, j), idx(n_rings - 1, j + 1)])
    for i in range(n_rings - 1):
        for j in range(n_around):
            p, q, r, s = idx(i, j), idx(i, j + 1), idx(i + 1, j), idx(i + 1, j + 1)
            faces += [[p, q, r], [q, s, r]]
    faces = np.asarray(faces, int)
    return TriMesh(name, verts, faces, vertex_normals(verts, faces), tuple(color), group)


# -- the organs ------------------------------------------------------------------------------------


def _liver_shaping(u: np.ndarray) -> np.ndarray:
    """Thin towards the inferior edge (local -y), a shallow notch between the lobes (local x = 0)."""
    s = np.ones_like(u)
    edge = 0.5 * (1.0 - u[:, 1])  # 0 at the dome side (+y), 1 at the free edge (-y)
    s[:, 2] = 1.0 - 0.30 * edge ** 1.5
    notch = np.exp(-(u[:, 0] / 0.12) ** 2) * np.clip(-u[:, 1], 0.0, 1.0)
    s[:, 1] = 1.0 - 0.12 * notch
    return s


def _gallbladder_shaping(u: np.ndarray) -> np.ndarray:
    """Pear: full width at the fundus (local +x), 60 % at the neck (local -x)."""
    s = np.ones_like(u)
    w = 0.8 + 0.2 * u[:, 0]
    s[:, 1] = w
    s[:, 2] = w
    return s


def organ_mesh(name: str, organ, color=None) -> TriMesh:
    """The visible mesh of one scene organ (see the module docstring)."""
    rgba = tuple(color or TISSUE_COLORS.get(name, organ.color))
    group = organ.group
    s = organ.shape
    if organ.vertices is not None and organ.faces is not None:
        v, f = np.asarray(organ.vertices, float), np.asarray(organ.faces, int)
        return TriMesh(name, v, f, vertex_normals(v, f), rgba, group)
    if isinstance(s, Ellipsoid):
        shaping = {"liver": _liver_shaping, "gallbladder": _gallbladder_shaping}.get(name)
        return ellipsoid_mesh(name, s.centre, s.radii, s.rotation, rgba, group, shaping)
    if isinstance(s, Sphere):
        return ellipsoid_mesh(name, s.centre, [s.radius] * 3, None, rgba, group, n_lat=16, n_lon=32)
    if isinstance(s, Box):
        return superellipsoid_mesh(name, s.centre, s.half, s.rotation, 4.0, rgba, group)
    if isinstance(s, Capsule):
        taper = 0.8 if name == DUCT else 1.0
        return tube_mesh(name, s.a, s.b, s.radius, rgba, group, taper)
    if isinstance(s, GridSDF):  # a volume organ without a mesh: an ellipsoid on its bound
        c, r = s.bound()
        return ellipsoid_mesh(name, c, [r] * 3, None, rgba, group)
    raise TypeError(f"organ {name!r}: no mesh for shape {type(s).__name__}")


def cavity_mesh(centre, radii, color=CAVITY_COLOR) -> TriMesh:
    """The abdominal cavity: an ellipsoid (m) whose faces and normals point inwards."""
    m = ellipsoid_mesh(CAVITY, centre, radii, None, color, n_lat=32, n_lon=64)
    faces = m.faces[:, ::-1].copy()
    return TriMesh(CAVITY, m.vertices, faces, -m.normals, tuple(color))


def cavity_for(points: np.ndarray, ports: np.ndarray | None = None, margin_m: float = 0.05
               ) -> tuple[np.ndarray, np.ndarray]:
    """Centre and semi-axes (m) of a cavity enclosing ``points`` (the organs) with ``margin_m``
    and reaching 0.03 m above the ``ports`` (the insufflated abdominal wall lifts above the trocars)."""
    pts = np.asarray(points, float)
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    if ports is not None and len(ports):
        p = np.asarray(ports, float).reshape(-1, 3)
        lo = np.minimum(lo, p.min(axis=0) - [margin_m, margin_m, 0.0])
        hi = np.maximum(hi, p.max(axis=0) + [margin_m, margin_m, 0.03])
    centre = 0.5 * (lo + hi)
    # an ellipsoid through the corners of the box would be sqrt(3) x the half sides; the faces
    # of the box are what matter (ports and organs sit near the middle of their faces)
    return centre, 0.5 * (hi - lo) * 1.15


def build_anatomy(scene: Scene, ports: np.ndarray | None = None, cavity: bool = True) -> Anatomy:
    """The visible anatomy of ``scene``: a mesh per organ (tissue colours) and, with ``cavity``,
    the abdominal cavity around the organs and the trocar ``ports`` (world points, m)."""
    organs = {name: organ_mesh(name, o) for name, o in scene.organs.items()}
    anat = Anatomy(organs)
    if cavity:
        pts = np.concatenate([m.vertices for m in organs.values()])
        c, r = cavity_for(pts, ports)
        anat.cavity = cavity_mesh(c, r)
    return anat


# -- the label volume ------------------------------------------------------------------------------


def _inside(shape, p: np.ndarray) -> np.ndarray:
    """Boolean mask of the points ``p`` (N, 3) inside ``shape`` (vectorised)."""
    if isinstance(shape, Sphere):
        return np.linalg.norm(p - shape.centre, axis=1) < shape.radius
    if isinstance(shape, Ellipsoid):
        x = (p - shape.centre) @ shape.rotation
        return ((x / shape.radii) ** 2).sum(axis=1) < 1.0
    if isinstance(shape, Box):
        x = (p - shape.centre) @ shape.rotation
        return np.all(np.abs(x) < shape.half, axis=1)
    if isinstance(shape, Capsule):
        ab = shape.b - shape.a
        s = np.clip((p - shape.a) @ ab / max(float(ab @ ab), 1e-15), 0.0, 1.0)
        return np.linalg.norm(p - (shape.a + s[:, None] * ab), axis=1) < shape.radius
    if isinstance(shape, GridSDF):
        return np.array([shape.signed_distance(x)[0] < 0 for x in p], bool)
    raise TypeError(f"no inside test for {type(shape).__name__}")


def _aabb(shape) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lower, upper corner; m) of a contact shape."""
    if isinstance(shape, Ellipsoid):
        half = np.sqrt(((shape.rotation * shape.radii) ** 2).sum(axis=1))
        return shape.centre - half, shape.centre + half
    if isinstance(shape, Box):
        half = np.abs(shape.rotation) @ shape.half
        return shape.centre - half, shape.centre + half
    if isinstance(shape, Capsule):
        return np.minimum(shape.a, shape.b) - shape.radius, np.maximum(shape.a, shape.b) + shape.radius
    c, r = shape.bound()
    return c - r, c + r


def label_volume(scene: Scene, spacing_m: float = 0.001, margin_m: float = 0.004,
                 labels: dict[str, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise ``scene``'s organ shapes into labels (int16 array (I, J, K), 0 background) and
    the voxel -> world affine (4x4, m; axis-aligned, voxel centres on the grid).

    ``labels`` maps organ -> label (default :data:`iras_drake.patient.volume.DEFAULT_LABELS`);
    a voxel inside several organs takes the first of :data:`LABEL_ORDER`.
    """
    from iras_drake.patient.volume import DEFAULT_LABELS

    labels = dict(DEFAULT_LABELS if labels is None else labels)
    names = [n for n in LABEL_ORDER if n in scene.organs and n in labels]
    boxes = [_aabb(scene.organs[n].shape) for n in names]
    lo = np.min([b[0] for b in boxes], axis=0) - margin_m
    hi = np.max([b[1] for b in boxes], axis=0) + margin_m
    shape = np.ceil((hi - lo) / spacing_m).astype(int) + 1
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    pts = lo + grid * spacing_m
    out = np.zeros(len(pts), np.int16)
    for name in names:
        free = out == 0
        hit = np.zeros(len(pts), bool)
        hit[free] = _inside(scene.organs[name].shape, pts[free])
        out[hit] = labels[name]
    affine = np.eye(4)
    affine[:3, :3] *= spacing_m
    affine[:3, 3] = lo
    return out.reshape(shape), affine


def write_label_volume(path: str | Path, scene: Scene, spacing_m: float = 0.001,
                       labels: dict[str, int] | None = None) -> Path:
    """Write :func:`label_volume` of ``scene`` as a NIfTI-1 file in mm (``.nii`` or ``.nii.gz``)."""
    import nibabel as nib

    vol, affine = label_volume(scene, spacing_m, labels=labels)
    mm = affine.copy()
    mm[:3, :] *= 1e3
    img = nib.Nifti1Image(vol, mm)
    img.header.set_xyzt_units("mm")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nib.save(img, str(path))
    return path
