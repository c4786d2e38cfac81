"""Passive-mode force control (thesis 3.2.5, eq 3.10-3.12, Fig 3-7/3-8), pure numpy.

Sign convention (all 10 joints, project order): a *per-axis force* is a generalized force divided by
that axis' contact radius ``R`` (m): N at the contact for pitch/yaw (``R`` = the arc radius), N for
translation (``R`` = 1). The *haptic force* ``f_hap`` is what the robot applies to the user's hand;
the hand's generalized force on the robot ``tau_hand`` therefore reads ``f_hap = -tau_hand / R``.
The actuators render ``f_hap = f_des`` with ``tau = R f_des`` plus gravity compensation.
"""

from __future__ import annotations

import numpy as np

from iras_drake.control.config import ForceControlConfig
from iras_drake.conventions import N_ARM_JOINTS, N_JOINTS
from iras_drake.trainer.friction import default_axes
from iras_drake.trainer.kinematics import arm_jacobian_world


def axis_radii(axes=None) -> np.ndarray:
    """Contact radius per joint (10,), m (1 for translation), from the eq 3.17 axis parameters."""
    axes = tuple(axes) if axes is not None else default_axes()
    if len(axes) == N_ARM_JOINTS:
        axes = axes + axes
    return np.array([a.radius_m for a in axes], dtype=float)


def cartesian_to_joint(q10, force_world) -> np.ndarray:
    """Joint generalized forces (10,) that apply ``force_world`` (2, 3; N, world frame) at both tips.

    ``tau = J^T F`` per arm with the tip Jacobian of eq 3.2 (:func:`arm_jacobian_world`).
    """
    q10 = np.asarray(q10, dtype=float)
    f = np.asarray(force_world, dtype=float).reshape(2, 3)
    tau = np.zeros(N_JOINTS)
    for a in range(2):
        sl = slice(a * N_ARM_JOINTS, (a + 1) * N_ARM_JOINTS)
        tau[sl] = arm_jacobian_world(q10[sl]).T @ f[a]
    return tau


class ForceControlLaw:
    """Force controller of eq 3.11 with ``f_des' = f_des'' = 0`` (the implemented form, Fig 3-8).

    Per axis (N at the contact): ``f = f_des + kpf e_f + kvf de_f/dt + f_comp`` with
    ``e_f = f_des - f_hap``; the generalized force is ``tau = R f + g(q)``. Eq 3.12 is the closed
    loop this gives. ``de_f/dt`` is a first-order filtered difference (``derivative_filter_hz``).
    """

    def __init__(self, config: ForceControlConfig | None = None, radii=None, dt: float | None = None):
        self.config = config or ForceControlConfig()
        self.radii = axis_radii() if radii is None else np.asarray(radii, dtype=float)
        self.dt = float(dt if dt is not None else self.config.period_s)
        wc = 2 * np.pi * self.config.derivative_filter_hz
        self._alpha = float(np.exp(-wc * self.dt))
        self.reset()

    def reset(self) -> None:
        """Forget the error history."""
        self._e_prev: np.ndarray | None = None
        self._de = np.zeros(self.radii.size)

    def get_state(self) -> np.ndarray:
        """History as a flat vector (for a Drake discrete state): ``[init, e_prev (n), de (n)]``."""
        n = self.radii.size
        e = np.zeros(n) if self._e_prev is None else self._e_prev
        return np.concatenate([[0.0 if self._e_prev is None else 1.0], e, self._de])

    def set_state(self, x) -> None:
        """Restore :meth:`get_state`'s vector."""
        x = np.asarray(x, dtype=float)
        n = self.radii.size
        self._e_prev = x[1:1 + n].copy() if x[0] > 0.5 else None
        self._de = x[1 + n:1 + 2 * n].copy()

    def step(self, f_des, f_hap, gravity=None, f_comp=None) -> np.ndarray:
        """Generalized actuation (10,) for desired and measured haptic forces (10,, N per axis).

        ``gravity``: the generalized force that holds the arms against gravity (10,; added when
        gravity compensation is on); ``f_comp``: friction compensation, N per axis.
        """
        cfg = self.config
        f_des = np.asarray(f_des, dtype=float)
        e = f_des - np.asarray(f_hap, dtype=float)
        if self._e_prev is None:
            self._e_prev = e.copy()
        raw = (e - self._e_prev) / self.dt
        de = self._alpha * self._de + (1.0 - self._alpha) * raw
        ok = np.isfinite(de)  # a bad sample must not poison the filter (the supervisor stops it)
        self._de = np.where(ok, de, self._de)
        self._e_prev = np.where(np.isfinite(e), e, self._e_prev)
        f = f_des + cfg.kpf * e + cfg.kvf * self._de
        if f_comp is not None:
            f = f + np.asarray(f_comp, dtype=float)
        tau = self.radii * f
        if cfg.gravity_compensation and gravity is not None:
            tau = tau + np.asarray(gravity, dtype=float)
        return tau


__all__ = ["axis_radii", "cartesian_to_joint", "ForceControlLaw"]
