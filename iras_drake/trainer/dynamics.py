"""Gravity and the mass-matrix diagonal of the trainer's arms as serial chains, compiled.

The passive mode's force chain needs two model terms at every sample (500 Hz in the training
loop): the generalized force that holds the arms against gravity (eq 3.9's ``g(q)``, also the
force controller's gravity compensation of eq 3.12) and the diagonal of the mass matrix ``D(q)``
(the disturbance observer's inertia and the supervisor's brake). Drake computes both
(``CalcGravityGeneralizedForces``, ``CalcMassMatrix``) after ``SetPositions`` on a plant context;
in the loop that route costs about 30 us a sample, most of it the context's cache bookkeeping.

:class:`ChainModel` holds the plant's tree of bodies (each with one inboard joint: a weld, a
revolute or a prismatic joint; parameters read once out of the Drake plant by
:func:`iras_drake.systems.trainer_plant.chain_model`, which gives none for a plant this does not
model: other joints, motors' reflected inertia, gravity off for a model) and
:func:`chain_terms_into` computes both terms in one compiled pass:

* forward kinematics, body by body from the world: ``X_WB = X_WP X_PF X_FM(q) X_MB`` with
  ``X_FM`` a rotation about the joint's unit axis by ``q`` (rad; Rodrigues' formula) or a
  translation along it by ``q`` (m);
* per joint ``j`` and every body ``k`` it moves (its subtree), with ``a`` the joint's axis in
  the world and ``o`` its origin: ``Jv = a x (c_k - o)``, ``Jw = a`` (revolute) or ``Jv = a``,
  ``Jw = 0`` (prismatic), ``c_k`` the body's centre of mass;
* ``g_j = -sum_k m_k gravity . Jv`` (the hold, N*m / N: minus Drake's gravity forces) and
  ``D_jj = sum_k m_k |Jv|^2 + Jw . (R_WK I_k R_WK^T) Jw`` (kg*m^2 / kg), ``I_k`` the body's
  rotational inertia about its centre of mass.

Equal to Drake's numbers within rounding (``tests/test_speed_laws.py``: 1e-12 relative over
random poses), not bit for bit: the arithmetic is another's. Units SI; joints in project order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iras_drake.jit import kernel

#: Inboard joint kinds of :class:`ChainModel`.
WELD, REVOLUTE, PRISMATIC = 0, 1, 2

#: Columns of :meth:`ChainModel.packed`'s ``frames`` (3 x 3 matrices row-major).
_R_PF, _P_PF, _R_MB, _P_MB, _AXIS, _MASS, _COM, _INERTIA = 0, 9, 12, 21, 24, 27, 28, 31


@dataclass(frozen=True)
class ChainModel:
    """A tree of ``n`` rigid bodies, parents before children, each on one inboard joint.

    ``parent`` (n,): the parent body's row (-1: the world). ``r_pf`` (n, 3, 3), ``p_pf`` (n, 3):
    the joint's frame F in the parent body (m). ``r_mb`` (n, 3, 3), ``p_mb`` (n, 3): the body in
    the joint's moving frame M (m). ``kind`` (n,): :data:`WELD`, :data:`REVOLUTE` or
    :data:`PRISMATIC`; ``axis`` (n, 3): the joint's unit axis in F; ``joint`` (n,): its
    coordinate's index in project order (-1 for a weld). ``mass`` (n,) kg, ``com`` (n, 3) m in
    the body, ``inertia`` (n, 3, 3) kg*m^2 about the centre of mass in the body. ``moves`` (n, n):
    ``moves[j, k]`` when body ``j``'s joint moves body ``k`` (``k`` in ``j``'s subtree, itself
    included). ``gravity`` (3,) m/s^2 in the world; ``n_joints`` coordinates in all."""

    parent: np.ndarray
    r_pf: np.ndarray
    p_pf: np.ndarray
    r_mb: np.ndarray
    p_mb: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    joint: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    moves: np.ndarray
    gravity: np.ndarray
    n_joints: int

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """``(frames, links)`` for :func:`chain_terms_into` (one compiled call with few arguments):
        per body, ``frames`` (n, 40) holds ``r_pf``, ``p_pf``, ``r_mb``, ``p_mb``, ``axis``,
        ``mass``, ``com``, ``inertia`` (row-major) and ``links`` (n, 3 + n) ``parent``, ``kind``,
        ``joint`` and the row of ``moves``."""
        n = self.parent.size
        frames = np.concatenate([self.r_pf.reshape(n, 9), self.p_pf, self.r_mb.reshape(n, 9), self.p_mb,
                                 self.axis, self.mass.reshape(n, 1), self.com, self.inertia.reshape(n, 9)],
                                axis=1)
        links = np.concatenate([np.stack([self.parent, self.kind, self.joint], axis=1),
                                self.moves.astype(np.int64)], axis=1)
        return np.ascontiguousarray(frames, dtype=float), np.ascontiguousarray(links, dtype=np.int64)

    def terms(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(gravity hold, mass-matrix diagonal)`` at ``q`` (project order), two new arrays."""
        hold, diag = np.empty(self.n_joints), np.empty(self.n_joints)
        chain_terms_into(np.asarray(q, dtype=float), *self.packed(), self.gravity, hold, diag)
        return hold, diag


def subtree(parent: np.ndarray) -> np.ndarray:
    """``moves[j, k]``: body ``k`` is body ``j`` or below it, for ``parent`` in topological order."""
    n = parent.size
    moves = np.eye(n, dtype=bool)
    for k in range(n):
        p = int(parent[k])
        while p >= 0:
            moves[p, k] = True
            p = int(parent[p])
    return moves


@kernel
def chain_terms_into(q, frames, links, gravity, hold, diag) -> None:
    """The gravity hold (N*m / N) and the mass-matrix diagonal (kg*m^2 / kg) at ``q`` (project
    order) of the chain ``frames``, ``links`` (:meth:`ChainModel.packed`) into ``hold`` and
    ``diag``; see the module docstring."""
    n = links.shape[0]
    f = frames
    r_wb = np.empty((n, 3, 3))
    p_wb = np.empty((n, 3))
    a_w = np.zeros((n, 3))
    o_w = np.zeros((n, 3))
    c_w = np.empty((n, 3))
    r_wf = np.empty((3, 3))
    r_fm = np.empty((3, 3))
    r_wm = np.empty((3, 3))
    p_wf = np.empty(3)
    p_wm = np.empty(3)
    for b in range(n):
        # the joint frame F in the world: X_WP X_PF
        pb = links[b, 0]
        for r in range(3):
            for c in range(3):
                if pb < 0:
                    r_wf[r, c] = f[b, _R_PF + 3 * r + c]
                else:
                    r_wf[r, c] = (r_wb[pb, r, 0] * f[b, _R_PF + c] + r_wb[pb, r, 1] * f[b, _R_PF + 3 + c]
                                  + r_wb[pb, r, 2] * f[b, _R_PF + 6 + c])
            if pb < 0:
                p_wf[r] = f[b, _P_PF + r]
            else:
                p_wf[r] = p_wb[pb, r] + (r_wb[pb, r, 0] * f[b, _P_PF] + r_wb[pb, r, 1] * f[b, _P_PF + 1]
                                         + r_wb[pb, r, 2] * f[b, _P_PF + 2])
        # X_FM(q): Rodrigues' rotation about the axis, or a translation along it
        ux, uy, uz = f[b, _AXIS], f[b, _AXIS + 1], f[b, _AXIS + 2]
        for r in range(3):
            for c in range(3):
                r_fm[r, c] = 1.0 if r == c else 0.0
        t0 = t1 = t2 = 0.0
        if links[b, 1] == REVOLUTE:
            s, co = math.sin(q[links[b, 2]]), math.cos(q[links[b, 2]])
            v = 1.0 - co
            r_fm[0, 0] = co + ux * ux * v
            r_fm[0, 1] = ux * uy * v - uz * s
            r_fm[0, 2] = ux * uz * v + uy * s
            r_fm[1, 0] = uy * ux * v + uz * s
            r_fm[1, 1] = co + uy * uy * v
            r_fm[1, 2] = uy * uz * v - ux * s
            r_fm[2, 0] = uz * ux * v - uy * s
            r_fm[2, 1] = uz * uy * v + ux * s
            r_fm[2, 2] = co + uz * uz * v
        elif links[b, 1] == PRISMATIC:
            d = q[links[b, 2]]
            t0, t1, t2 = ux * d, uy * d, uz * d
        for r in range(3):
            p_wm[r] = p_wf[r] + r_wf[r, 0] * t0 + r_wf[r, 1] * t1 + r_wf[r, 2] * t2
            a_w[b, r] = r_wf[r, 0] * ux + r_wf[r, 1] * uy + r_wf[r, 2] * uz
            o_w[b, r] = p_wm[r]
            for c in range(3):
                r_wm[r, c] = r_wf[r, 0] * r_fm[0, c] + r_wf[r, 1] * r_fm[1, c] + r_wf[r, 2] * r_fm[2, c]
        # the body: X_WM X_MB, and its centre of mass
        for r in range(3):
            for c in range(3):
                r_wb[b, r, c] = (r_wm[r, 0] * f[b, _R_MB + c] + r_wm[r, 1] * f[b, _R_MB + 3 + c]
                                 + r_wm[r, 2] * f[b, _R_MB + 6 + c])
            p_wb[b, r] = p_wm[r] + (r_wm[r, 0] * f[b, _P_MB] + r_wm[r, 1] * f[b, _P_MB + 1]
                                    + r_wm[r, 2] * f[b, _P_MB + 2])
        for r in range(3):
            c_w[b, r] = p_wb[b, r] + (r_wb[b, r, 0] * f[b, _COM] + r_wb[b, r, 1] * f[b, _COM + 1]
                                      + r_wb[b, r, 2] * f[b, _COM + 2])
    for j in range(n):
        if links[j, 1] == WELD:
            continue
        ax, ay, az = a_w[j, 0], a_w[j, 1], a_w[j, 2]
        g = 0.0
        m = 0.0
        for k in range(n):
            if links[j, 3 + k] == 0 or f[k, _MASS] == 0.0:
                continue
            if links[j, 1] == REVOLUTE:
                dx, dy, dz = c_w[k, 0] - o_w[j, 0], c_w[k, 1] - o_w[j, 1], c_w[k, 2] - o_w[j, 2]
                jx, jy, jz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
                # the axis in the body, then its rotational inertia about the axis
                bx = r_wb[k, 0, 0] * ax + r_wb[k, 1, 0] * ay + r_wb[k, 2, 0] * az
                by = r_wb[k, 0, 1] * ax + r_wb[k, 1, 1] * ay + r_wb[k, 2, 1] * az
                bz = r_wb[k, 0, 2] * ax + r_wb[k, 1, 2] * ay + r_wb[k, 2, 2] * az
                rot = (bx * (f[k, _INERTIA] * bx + f[k, _INERTIA + 1] * by + f[k, _INERTIA + 2] * bz)
                       + by * (f[k, _INERTIA + 3] * bx + f[k, _INERTIA + 4] * by + f[k, _INERTIA + 5] * bz)
                       + bz * (f[k, _INERTIA + 6] * bx + f[k, _INERTIA + 7] * by + f[k, _INERTIA + 8] * bz))
            else:
                jx, jy, jz = ax, ay, az
                rot = 0.0
            g -= f[k, _MASS] * (gravity[0] * jx + gravity[1] * jy + gravity[2] * jz)
            m += f[k, _MASS] * (jx * jx + jy * jy + jz * jz) + rot
        hold[links[j, 2]] = g
        diag[links[j, 2]] = m


__all__ = ["ChainModel", "PRISMATIC", "REVOLUTE", "WELD", "chain_terms_into", "subtree"]
