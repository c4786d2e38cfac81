"""Kinematics of one instrument about its trocar (thesis 3.2.2, eq 3.1-3.3), vectorised.

Frames: the trocar frame T sits at the remote centre of motion with +z pointing into the patient.
The tip frame E has the pose of eq 3.1::

    R(q) = Ry(q2) Rx(q1) Rz(q3),    E(q) = q4 * (c1 s2, -s1, c1 c2)

so yaw (q2) is the base rotation, pitch (q1) the second, roll (q3) the spin about the shaft and q4
the insertion depth (m). The grasp joint q5 does not move the tip frame. All functions take arrays
whose last axis holds the joints (``[..., 4]`` or ``[..., 5]``) and broadcast over the rest.

The world frame W has z up; each trocar frame is the world frame turned half a turn about x
(``R_WT = diag(1, -1, -1)``) and placed at :data:`iras_drake.conventions.TROCAR_POSITIONS`.
"""

from __future__ import annotations

import numpy as np

from iras_drake.conventions import ARMS, N_ARM_JOINTS, TROCAR_POSITIONS

#: Rotation of every trocar frame in the world frame (z into the patient, i.e. down).
R_WORLD_TROCAR = np.diag([1.0, -1.0, -1.0])


def _trig(q):
    q = np.asarray(q, dtype=float)
    return np.sin(q[..., 0]), np.cos(q[..., 0]), np.sin(q[..., 1]), np.cos(q[..., 1]), q


def rotation(q) -> np.ndarray:
    """Tip orientation R_TE of eq 3.1 (columns x^, y^, z^), shape ``[..., 3, 3]``."""
    s1, c1, s2, c2, q = _trig(q)
    s3, c3 = np.sin(q[..., 2]), np.cos(q[..., 2])
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = s1 * s2 * s3 + c2 * c3
    r[..., 1, 0] = c1 * s3
    r[..., 2, 0] = s1 * c2 * s3 - s2 * c3
    r[..., 0, 1] = s1 * s2 * c3 - c2 * s3
    r[..., 1, 1] = c1 * c3
    r[..., 2, 1] = s1 * c2 * c3 + s2 * s3
    r[..., 0, 2] = c1 * s2
    r[..., 1, 2] = -s1
    r[..., 2, 2] = c1 * c2
    return r


def tip_position(q) -> np.ndarray:
    """Tip position E of eq 3.1 in the trocar frame, m, shape ``[..., 3]``."""
    s1, c1, s2, c2, q = _trig(q)
    q4 = q[..., 3]
    return np.stack([q4 * c1 * s2, -q4 * s1, q4 * c1 * c2], axis=-1)


def forward_kinematics(q) -> np.ndarray:
    """Homogeneous transform T_TE of eq 3.1, shape ``[..., 4, 4]``."""
    q = np.asarray(q, dtype=float)
    t = np.zeros(q.shape[:-1] + (4, 4))
    t[..., :3, :3] = rotation(q)
    t[..., :3, 3] = tip_position(q)
    t[..., 3, 3] = 1.0
    return t


def jacobian_eq32(q) -> np.ndarray:
    """The thesis' Jacobian (eq 3.2), ``[..., 6, 4]``: rows dE/dq (m) and the Euler-rate rows."""
    s1, c1, s2, c2, q = _trig(q)
    q4 = q[..., 3]
    j = np.zeros(q.shape[:-1] + (6, 4))
    j[..., 0, 0] = -q4 * s1 * s2
    j[..., 0, 1] = q4 * c1 * c2
    j[..., 0, 3] = c1 * s2
    j[..., 1, 0] = -q4 * c1
    j[..., 1, 3] = -s1
    j[..., 2, 0] = -q4 * s1 * c2
    j[..., 2, 1] = -q4 * c1 * s2
    j[..., 2, 3] = c1 * c2
    j[..., 3, 0] = j[..., 4, 1] = j[..., 5, 2] = 1.0
    return j


def geometric_jacobian(q) -> np.ndarray:
    """Spatial Jacobian of the tip frame in the trocar frame, ``[..., 6, 4]``: rows [w; v].

    The linear rows are those of eq 3.2; the angular rows are the axes of yaw (y), pitch
    (Ry(q2) x) and roll (the shaft axis z^), which eq 3.2 writes as Euler-angle rates instead.
    """
    s1, c1, s2, c2, q = _trig(q)
    j = np.zeros(q.shape[:-1] + (6, 4))
    j[..., 0, 0], j[..., 2, 0] = c2, -s2
    j[..., 1, 1] = 1.0
    j[..., 0, 2], j[..., 1, 2], j[..., 2, 2] = c1 * s2, -s1, c1 * c2
    j[..., 3:, :] = jacobian_eq32(q)[..., :3, :]
    return j


def inverse_kinematics(t_te) -> np.ndarray:
    """Joints (q1, q2, q3, q4) from a tip pose T_TE (eq 3.3 in a well-conditioned form).

    Eq 3.3 divides by cos q2 and by cos q1 sin q2, which fails near q2 = 0. Here the angles come
    from the shaft axis z^ = (c1 s2, -s1, c1 c2), which is defined at any insertion depth:
    q2 = atan2(z^x, z^z), q1 = atan2(-z^y, hypot(z^x, z^z)) (c1 > 0 within the travel limits),
    q3 = atan2(x^y, y^y) as in eq 3.3, and q4 = z^ . E.
    """
    t_te = np.asarray(t_te, dtype=float)
    z = t_te[..., :3, 2]
    q = np.empty(t_te.shape[:-2] + (4,))
    q[..., 1] = np.arctan2(z[..., 0], z[..., 2])
    q[..., 0] = np.arctan2(-z[..., 1], np.hypot(z[..., 0], z[..., 2]))
    q[..., 2] = np.arctan2(t_te[..., 1, 0], t_te[..., 1, 1])
    q[..., 3] = np.einsum("...i,...i->...", z, t_te[..., :3, 3])
    return q


def joints_from_tip(e, roll=0.0) -> np.ndarray:
    """Joints (q1, q2, q3, q4) that put the tip at E (trocar frame, m) with the given roll."""
    e = np.asarray(e, dtype=float)
    q = np.empty(e.shape[:-1] + (4,))
    q[..., 1] = np.arctan2(e[..., 0], e[..., 2])
    q[..., 0] = np.arctan2(-e[..., 1], np.hypot(e[..., 0], e[..., 2]))
    q[..., 2] = roll
    q[..., 3] = np.linalg.norm(e, axis=-1)
    return q


# --- world frame, both arms -------------------------------------------------------------------


def trocar_position(arm: str) -> np.ndarray:
    """Trocar position of ``arm`` in the world frame, m."""
    return np.asarray(TROCAR_POSITIONS[arm], dtype=float)


#: Trocar positions of the arms in the world frame (2, 3; m), in ``ARMS`` order (read only).
TROCARS_WORLD = np.array([TROCAR_POSITIONS[arm] for arm in ARMS], float)
TROCARS_WORLD.setflags(write=False)


def tip_position_world(q10) -> np.ndarray:
    """Tip positions of both arms in the world frame, m: ``q10[..., 10] -> [..., 2, 3]``."""
    q10 = np.asarray(q10, dtype=float)
    out = []
    for i, arm in enumerate(ARMS):
        e = tip_position(q10[..., i * N_ARM_JOINTS : (i + 1) * N_ARM_JOINTS])
        out.append(e @ R_WORLD_TROCAR.T + trocar_position(arm))
    return np.stack(out, axis=-2)


def tip_pose_world(q10) -> np.ndarray:
    """Tip poses of both arms in the world frame: ``q10[..., 10] -> [..., 2, 4, 4]``."""
    q10 = np.asarray(q10, dtype=float)
    out = []
    for i, arm in enumerate(ARMS):
        t = forward_kinematics(q10[..., i * N_ARM_JOINTS : (i + 1) * N_ARM_JOINTS])
        w = np.zeros_like(t)
        w[..., :3, :3] = R_WORLD_TROCAR @ t[..., :3, :3]
        w[..., :3, 3] = t[..., :3, 3] @ R_WORLD_TROCAR.T + trocar_position(arm)
        w[..., 3, 3] = 1.0
        out.append(w)
    return np.stack(out, axis=-3)


def joints_from_tip_world(p_world, arm: str, roll=0.0, grasp=0.0) -> np.ndarray:
    """Five joints of ``arm`` that put its tip at ``p_world`` (world frame, m)."""
    p_world = np.asarray(p_world, dtype=float)
    e = (p_world - trocar_position(arm)) @ R_WORLD_TROCAR  # R^T p, R symmetric here
    q4 = joints_from_tip(e, roll)
    grasp = np.broadcast_to(np.asarray(grasp, dtype=float), q4.shape[:-1])
    return np.concatenate([q4, grasp[..., None]], axis=-1)


def arm_jacobian_world(q5) -> np.ndarray:
    """Linear velocity Jacobian of one arm's tip in the world frame, ``[..., 3, 5]`` (m per joint unit)."""
    q5 = np.asarray(q5, dtype=float)
    j = np.zeros(q5.shape[:-1] + (3, 5))
    j[..., :, :4] = R_WORLD_TROCAR @ jacobian_eq32(q5)[..., :3, :]
    return j


def quaternion_axes(quat_wxyz) -> tuple[np.ndarray, np.ndarray]:
    """Unit quaternions (w, x, y, z) ``[..., 4]`` -> the rotation's columns ``x^`` and ``z^``
    ``[..., 3]`` (``z^`` is the instrument shaft of a tip frame)."""
    q = np.asarray(quat_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xc = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)
    zc = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return xc, zc
