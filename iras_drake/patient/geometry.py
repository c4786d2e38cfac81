"""Signed distances to the organ shapes of the virtual patient (pure numpy, no Drake).

Every shape answers ``signed_distance(p) -> (d, n)`` for a world point ``p`` (m): ``d`` is the
distance to the surface, negative inside (m), and ``n`` the outward unit normal at the nearest
surface point (world frame). Shapes: :class:`Sphere`, :class:`Ellipsoid`, :class:`Capsule`,
:class:`Box` (exact, except the ellipsoid, see there) and :class:`GridSDF`, a sampled signed
distance field built from a labelled volume (patient-specific anatomy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

_EPS = 1e-12


def _norm(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


def _unit(v: np.ndarray, fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    n = _norm(v)
    return v / n if n > _EPS else np.asarray(fallback, float)


@dataclass(frozen=True)
class Sphere:
    """Sphere of ``radius`` (m) about ``centre`` (m)."""

    centre: np.ndarray
    radius: float

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Exact signed distance (m) and outward normal."""
        r = np.asarray(p, float) - self.centre
        return _norm(r) - self.radius, _unit(r)

    def bound(self) -> tuple[np.ndarray, float]:
        """A sphere (centre, radius; m) enclosing the shape."""
        return self.centre, self.radius

    def moved(self, u: np.ndarray) -> Sphere:
        """The shape translated by ``u`` (m)."""
        return Sphere(self.centre + u, self.radius)


@dataclass(frozen=True)
class Ellipsoid:
    """Ellipsoid with semi-axes ``radii`` (m) along the columns of ``rotation`` about ``centre``.

    The signed distance is the first-order estimate ``k0 (k0 - 1) / k1`` with ``k0 = |x / r|`` and
    ``k1 = |x / r^2|`` (``x`` in the ellipsoid frame): exact on a sphere, exact on the surface,
    and within a few per cent of the true distance near the surface of the moderately elongated
    organs used here (the contact law only needs it near the surface).
    """

    centre: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Approximate signed distance (m) and the outward normal (gradient of the implicit form)."""
        x = (np.asarray(p, float) - self.centre) @ self.rotation  # = R^T (p - c)
        xr = x / self.radii
        xr2 = xr / self.radii
        k0 = _norm(xr)
        k1 = _norm(xr2)
        if k1 < _EPS:  # at the centre
            i = int(np.argmin(self.radii))
            return -float(self.radii[i]), self.rotation[:, i].copy()
        d = k0 * (k0 - 1.0) / k1
        return d, _unit(self.rotation @ xr2)

    def bound(self) -> tuple[np.ndarray, float]:
        """A sphere (centre, radius; m) enclosing the shape."""
        return self.centre, float(np.max(self.radii))

    def moved(self, u: np.ndarray) -> Ellipsoid:
        """The shape translated by ``u`` (m)."""
        return Ellipsoid(self.centre + u, self.radii, self.rotation)


@dataclass(frozen=True)
class Capsule:
    """Capsule (a swept sphere) of ``radius`` (m) around the segment ``a``-``b`` (m)."""

    a: np.ndarray
    b: np.ndarray
    radius: float

    def closest(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Segment parameter ``s`` in [0, 1] (0 at ``a``) of the closest axis point, and that point."""
        ab = self.b - self.a
        s = float((np.asarray(p, float) - self.a) @ ab) / max(float(ab @ ab), _EPS)
        s = min(max(s, 0.0), 1.0)
        return s, self.a + s * ab

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Exact signed distance (m) and outward normal."""
        _, c = self.closest(p)
        r = np.asarray(p, float) - c
        return _norm(r) - self.radius, _unit(r)

    def bound(self) -> tuple[np.ndarray, float]:
        """A sphere (centre, radius; m) enclosing the shape."""
        return 0.5 * (self.a + self.b), 0.5 * _norm(self.b - self.a) + self.radius

    def moved(self, u: np.ndarray) -> Capsule:
        """The shape translated by ``u`` (m)."""
        return Capsule(self.a + u, self.b + u, self.radius)


@dataclass(frozen=True)
class Box:
    """Box of half extents ``half`` (m) along the columns of ``rotation`` about ``centre``."""

    centre: np.ndarray
    half: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Exact signed distance (m) and outward normal."""
        x = (np.asarray(p, float) - self.centre) @ self.rotation  # = R^T (p - c)
        q = np.abs(x) - self.half
        if q.max() > 0:
            qo = np.maximum(q, 0.0)
            d = _norm(qo)
            n = np.sign(x) * qo
        else:
            i = int(np.argmax(q))
            d = float(q[i])
            n = np.zeros(3)
            n[i] = 1.0 if x[i] >= 0 else -1.0
        return d, _unit(self.rotation @ n)

    def bound(self) -> tuple[np.ndarray, float]:
        """A sphere (centre, radius; m) enclosing the shape."""
        return self.centre, _norm(self.half)

    def moved(self, u: np.ndarray) -> Box:
        """The shape translated by ``u`` (m)."""
        return Box(self.centre + u, self.half, self.rotation)


@dataclass(frozen=True)
class GridSDF:
    """Signed distance sampled on a voxel grid (m), trilinearly interpolated.

    ``index_from_world`` (4x4) maps world points (m) to voxel indices. Outside the grid the
    distance grows with the distance to the grid's edge so that a far tip is never "inside".
    """

    values: np.ndarray
    index_from_world: np.ndarray
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @staticmethod
    def from_mask(mask: np.ndarray, world_from_index: np.ndarray, pad: int = 3) -> GridSDF:
        """Build from a boolean mask and its voxel -> world (m) affine; ``pad`` voxels of margin."""
        mask = np.pad(np.asarray(mask, bool), pad)
        shift = np.eye(4)
        shift[:3, 3] = -pad
        w_from_i = np.asarray(world_from_index, float) @ shift
        spacing = np.linalg.norm(w_from_i[:3, :3], axis=0)
        outside = ndimage.distance_transform_edt(~mask, sampling=spacing)
        inside = ndimage.distance_transform_edt(mask, sampling=spacing)
        # Half a voxel puts the zero level between the last voxel in and the first one out.
        h = 0.5 * float(spacing.min())
        sdf = np.where(mask, -(inside - h), outside - h)
        return GridSDF(sdf, np.linalg.inv(w_from_i))

    def _sample(self, idx: np.ndarray) -> np.ndarray:
        return ndimage.map_coordinates(self.values, idx, order=1, mode="nearest")

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Interpolated signed distance (m) and the normal from its central-difference gradient."""
        pw = np.asarray(p, float) - self.offset
        i = self.index_from_world[:3, :3] @ pw + self.index_from_world[:3, 3]
        shape = np.asarray(self.values.shape)
        ic = np.clip(i, 0, shape - 1)
        h = 0.5
        pts = np.stack([ic] + [ic + s * h * e for e in np.eye(3) for s in (1, -1)], axis=1)
        v = self._sample(pts)
        g_idx = np.array([(v[1 + 2 * k] - v[2 + 2 * k]) / (2 * h) for k in range(3)])
        n = _unit(self.index_from_world[:3, :3].T @ g_idx)  # chain rule: d/dw = A^T d/di
        d = float(v[0])
        if np.any(i != ic):  # beyond the grid: add the distance to it
            w_from_i = np.linalg.inv(self.index_from_world)
            d += float(np.linalg.norm(w_from_i[:3, :3] @ (i - ic)))
        return d, n

    def bound(self) -> tuple[np.ndarray, float]:
        """A sphere (centre, radius; m) enclosing the inside (negative) voxels."""
        w_from_i = np.linalg.inv(self.index_from_world)
        idx = np.argwhere(self.values < 0)
        if len(idx) == 0:
            return self.offset + w_from_i[:3, 3], 0.0
        pts = idx @ w_from_i[:3, :3].T + w_from_i[:3, 3] + self.offset
        c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        voxel = float(np.linalg.norm(w_from_i[:3, :3], axis=0).max())
        return c, float(np.max(np.linalg.norm(pts - c, axis=1))) + voxel

    def moved(self, u: np.ndarray) -> GridSDF:
        """The field translated by ``u`` (m)."""
        return GridSDF(self.values, self.index_from_world, self.offset + u)


Shape = Sphere | Ellipsoid | Capsule | Box | GridSDF


def segment_segment(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                    ) -> tuple[float, float, float]:
    """Closest approach of segments p0-p1 and q0-q1: distance (m) and the parameters s, t in [0, 1].

    The standard clamped solution (minimise |p0 + s d1 - q0 - t d2| over the unit square).
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a <= _EPS and e <= _EPS:
        return _norm(r), 0.0, 0.0
    if a <= _EPS:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= _EPS:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = float(d1 @ d2)
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > _EPS else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    return _norm(p0 + s * d1 - q0 - t * d2), s, t


def rotation_from_axis(axis: np.ndarray) -> np.ndarray:
    """A rotation whose first column is the unit ``axis`` (the other two complete a right-handed frame)."""
    x = _unit(np.asarray(axis, float))
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = _unit(np.cross(helper, x))
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)
