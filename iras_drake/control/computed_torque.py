"""Computed-torque position control for the active mode (thesis 3.2.5, eq 3.9), pure parts.

Eq 3.9: ``tau = alpha u + beta`` with ``alpha = D(q)`` (mass matrix), ``beta = u(q, qdot) qdot +
g(q) + f_dis(q, qdot)`` (Coriolis/centrifugal, gravity, friction) and ``u`` the commanded
acceleration, here the reference acceleration plus PID on the tracking error::

    u = qdd_d + Kd (qdot_d - qdot) + Kp (q_d - q) + Ki integral(q_d - q) dt

The dynamics terms come from the controller's own model of the robot (a MultibodyPlant in the
LeafSystem), which may differ from the simulated plant: ``inertia_scale`` and
``friction_scale`` make model mismatch a parameter of every experiment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from iras_drake.budget import check_cost
from iras_drake.config import check, check_positive, check_range
from iras_drake.jit import kernel, npmax, npmin


@dataclass
class ComputedTorqueConfig:
    """Gains as natural frequency (rad/s) and damping ratio per joint type; rates in Hz.

    ``omega``/``zeta`` give Kp = omega^2, Kd = 2 zeta omega (per unit of acceleration, since
    eq 3.9 multiplies by D(q)); ``ki`` (1/s^3) is the integral gain; ``integral_limit`` bounds
    the integral state (rad*s or m*s). ``inertia_scale`` scales every mass and inertia of the
    controller's model; ``friction_scale`` scales its friction estimate (1 = exact, 0 = none);
    ``friction_velocity`` picks the velocity the friction estimate uses.

    ``inner_pd``: the multi-rate loop of the thesis' FPGA (20 kHz): the PD part of u runs as a
    joint-level inner loop at the plant's rate (Drake C++ primitives, gains
    :func:`inner_pd_gain`), and the controller at ``rate_hz`` computes only the model terms
    ``D(q) (qdd_d + Ki integral) + C v + g + damping + f_dis``.

    ``implementation``: ``"eq39"`` (the project's controller); ``"drake_idc"`` swaps in Drake's
    C++ InverseDynamicsController with the same gains and the same (mismatched) model, and a C++
    gravity-compensation InverseDynamics for the supervisor's hold: the speed benchmark's
    reference only (no friction estimate, no integral limit, a continuous integral state).
    """

    rate_hz: float = 1000.0
    omega: dict[str, float] = field(default_factory=lambda: {
        "pitch": 120.0, "yaw": 120.0, "roll": 120.0, "translation": 120.0, "grasp": 120.0})
    zeta: float = 1.0
    ki: float = 20000.0
    integral_limit: float = 0.01
    inertia_scale: float = 1.0
    friction_scale: float = 1.0
    friction_velocity: str = "desired"
    inner_pd: bool = False
    implementation: str = "eq39"

    def __post_init__(self) -> None:
        # 10 Hz .. 100 kHz (the thesis' controller ran at 20 kHz)
        check_cost("controller.rate_hz", self.rate_hz, 10.0, 1e5, "Hz")
        known = ("pitch", "yaw", "roll", "translation", "grasp")
        for k, v in self.omega.items():
            check(k in known, "controller.omega", k, f"unknown joint; known: {list(known)}")
            check_positive(f"controller.omega.{k}", v)
            check(v / self.rate_hz < 0.5, f"controller.omega.{k}", v,
                  f"too high for a {self.rate_hz} Hz loop (need omega / rate < 0.5)")
        self.omega = {k: float(self.omega.get(k, 120.0)) for k in known}
        check_range("controller.zeta", self.zeta, 0.05, 10.0)
        # ki (1/s^3): stable below about omega^3 / zeta; 1e300 let the grasp run to 1.8 rad
        check_range("controller.ki", self.ki, 0.0, 1e7, "1/s^3")
        check_range("controller.integral_limit", self.integral_limit, 0.0, 1.0, "rad*s")
        check_range("controller.inertia_scale", self.inertia_scale, 0.1, 10.0)
        check_range("controller.friction_scale", self.friction_scale, 0.0, 5.0)
        check(self.friction_velocity in ("desired", "measured"), "controller.friction_velocity",
              self.friction_velocity, "must be 'desired' or 'measured'")
        check(self.implementation in ("eq39", "drake_idc"), "controller.implementation",
              self.implementation, "must be 'eq39' or 'drake_idc' (the speed benchmark's reference)")
        check(not (self.inner_pd and self.implementation != "eq39"), "controller.implementation",
              self.implementation, "the inner PD loop is composed with 'eq39' only")

    def gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Kp (1/s^2), Kd (1/s), Ki (1/s^3) for the 10 joints in project order."""
        w = np.tile([self.omega[k] for k in ("pitch", "yaw", "roll", "translation", "grasp")], 2)
        return w**2, 2 * self.zeta * w, np.full(10, self.ki)


def pid_acceleration(q, v, q_d, v_d, a_d, integral, kp, kd, ki) -> np.ndarray:
    """The commanded acceleration u of eq 3.9 (rad/s^2, m/s^2): reference + PID on the error."""
    return a_d + kd * (v_d - v) + kp * (q_d - q) + ki * integral


@kernel
def pid_step_kernel(xd, xm, ad, integral_prev, kpd, ki, dt, limit, to_plant_x, err, integral, u,
                    xp, up) -> bool:
    """The computed-torque controller's sample up to the model terms, compiled: the error
    ``err = xd - xm`` (2n), the integral ``clip(err[:n] dt + integral_prev, +-limit)`` (n, rad*s
    / m*s), u = :func:`pid_acceleration` (n; ``(e_q Kp + e_v Kd) + a_d + integral Ki``), and the
    measured state and u permuted to the
    plant's order (``xp = xm[to_plant_x]``, ``up = u[to_plant_x[:n]]``); each operation as the
    numpy form does it, bit for bit. False (``u`` not finite: hold) when the sum of u, taken in
    numpy's pairwise order, is not finite, as ``math.isfinite(np.add.reduce(u))``."""
    n = u.shape[0]
    for i in range(2 * n):
        err[i] = xd[i] - xm[i]
    for i in range(n):
        integral[i] = npmax(npmin(err[i] * dt + integral_prev[i], limit), -limit)
    for i in range(n):
        u[i] = (err[i] * kpd[i] + err[n + i] * kpd[n + i]) + ad[i] + integral[i] * ki[i]
    if n < 8:  # numpy's pairwise sum of a short vector
        total = 0.0
        for i in range(n):
            total += u[i]
    else:
        total = ((u[0] + u[1]) + (u[2] + u[3])) + ((u[4] + u[5]) + (u[6] + u[7]))
        for i in range(8, n):
            total += u[i]
    if not math.isfinite(total):
        return False
    for i in range(2 * n):
        xp[i] = xm[to_plant_x[i]]
    for i in range(n):
        up[i] = u[to_plant_x[i]]
    return True


@kernel
def model_terms_kernel(inverse_dynamics, gravity_force, damping, xp, to_project, friction, limits,
                       neg_limits, tau, act, gravity_hold) -> None:
    """The rest of the sample, compiled (plant order in, project order out): ``tau =
    inverse_dynamics - gravity_force + damping v`` (D u + C v + g + b v), ``act = clip(tau[to_project]
    - friction, -limits, limits)`` (N*m, N) and ``gravity_hold = -gravity_force[to_project]``;
    bit for bit the numpy form."""
    n = act.shape[0]
    for i in range(n):
        tau[i] = (inverse_dynamics[i] - gravity_force[i]) + damping[i] * xp[n + i]
    for i in range(n):
        a = tau[to_project[i]] - friction[i]
        act[i] = npmax(npmin(a, limits[i]), neg_limits[i])
        gravity_hold[i] = -gravity_force[to_project[i]]


def inner_pd_gain(kp: np.ndarray, kd: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """Gain (n x 4n) of the joint-level inner PD loop on ``[x_d; x_measured]`` (each ``[q; v]``):
    ``tau = m (Kp (q_d - q) + Kd (v_d - v))`` per joint, ``m`` the model's mass-matrix diagonal
    (kg m^2, kg) at a nominal pose, so the loop has eq 3.9's per-unit-acceleration gains."""
    kp, kd, m = (np.asarray(a, dtype=float) for a in (kp, kd, inertia))
    gp, gd = np.diag(m * kp), np.diag(m * kd)
    return np.hstack([gp, gd, -gp, -gd])


def computed_torque(mass_matrix, bias, u, friction=0.0) -> np.ndarray:
    """Eq 3.9: ``tau = alpha u + beta`` with alpha = D(q) (n x n) and beta = ``bias`` (n: Coriolis
    and centrifugal, gravity and joint damping as the generalized force they need,
    ``C(q, v) v + g(q) + b v``) + ``friction`` (n: the friction to overcome, f_dis). N*m, N."""
    return np.asarray(mass_matrix) @ np.asarray(u) + np.asarray(bias) + friction
