"""LeafSystem of the computed-torque position controller (eq 3.9), with its own robot model."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JointIndex, MultibodyForces, SpatialInertia

from iras_drake.control.computed_torque import ComputedTorqueConfig, model_terms_kernel, pid_step_kernel
from iras_drake.conventions import N_JOINTS
from iras_drake.systems.base import LeafSystem
from iras_drake.trainer.friction import JointFriction


def make_model_plant(urdf, inertia_scale: float = 1.0):
    """The controller's own (continuous) model of the trainer and a context with every mass and
    inertia scaled by ``inertia_scale``. Returns ``(plant, context, permutation, effort_limits)``."""
    from iras_drake.systems.trainer_plant import joint_permutation, load_trainer_model

    plant = MultibodyPlant(0.0)
    load_trainer_model(plant, urdf)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    if inertia_scale != 1.0:
        for i in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(i))
            m = body.default_mass()
            if m == 0 or not np.isfinite(m):
                continue
            s = body.default_spatial_inertia()
            body.SetSpatialInertiaInBodyFrame(
                ctx, SpatialInertia(m * inertia_scale, s.get_com(), s.get_unit_inertia()))
    perm = joint_permutation(plant)
    limits = perm @ plant.GetEffortUpperLimits()
    return plant, ctx, perm, limits


class ComputedTorqueController(LeafSystem):
    """Eq 3.9: ``tau = D(q) u + C(q, v) v + g(q) + damping + f_dis``, u = reference + PID
    (:func:`iras_drake.control.computed_torque.pid_step_kernel`); ``D u + C v`` is
    Drake's C++ inverse dynamics on the controller's own model (``CalcInverseDynamics`` without
    applied forces), ``g`` its gravity forces (also the hold's output) and the damping the
    joints' ``b v``; a model with force elements besides gravity passes them to the inverse
    dynamics instead.

    Inputs ``measured_state`` (20), ``desired_state`` (20), ``desired_acceleration`` (10); outputs
    ``actuation`` (10, N*m / N) and ``gravity_hold`` (10: the model's gravity torques, for the
    safety supervisor's hold), updated at ``cfg.rate_hz`` and held in between (one sample of
    computation delay, as on the real controller). The dynamics come from the controller's own
    model (``inertia_scale``) and friction estimate (``friction``, eq 3.17, possibly
    mis-identified), so model mismatch is a parameter. A non-finite input holds the last output.

    With ``cfg.inner_pd`` the PD part of u is left to the joint-level inner loop at the plant's
    rate (:func:`iras_drake.control.computed_torque.inner_pd_gain`) and ``actuation`` carries the
    model terms (and the integral action) only.

    Per step: three port evaluations, three C++ model calls and two compiled kernels
    (:func:`~iras_drake.control.computed_torque.pid_step_kernel`, ``model_terms_kernel``) on
    preallocated vectors (permutations precomputed); the outputs are Drake's state output ports
    of three discrete-state groups (actuation, error integral, gravity hold), so reading them
    runs no Python. The scratch vectors hold no run state.
    """

    def __init__(self, urdf, cfg: ComputedTorqueConfig, friction: JointFriction | None = None) -> None:
        super().__init__()
        n = N_JOINTS
        self._cfg = cfg
        self._dt = 1.0 / cfg.rate_hz
        self._plant, self._ctx, self._perm, self._limits = make_model_plant(urdf, cfg.inertia_scale)
        self._neg_limits = -self._limits
        self._forces = MultibodyForces(self._plant)
        self._to_plant = np.argmax(self._perm, axis=0)  # x_plant = x_project[_to_plant]
        self._to_project = np.argmax(self._perm, axis=1)
        self._to_plant_x = np.concatenate([self._to_plant, self._to_plant + n])
        kp, kd, self._ki = cfg.gains()
        # with the inner PD loop the PD part of u runs at the plant's rate elsewhere (model terms here)
        self._kpd = np.zeros(2 * n) if cfg.inner_pd else np.concatenate([kp, kd])
        self._friction = friction if cfg.friction_scale > 0 else None
        self._use_desired_v = cfg.friction_velocity == "desired"
        self._err = np.empty(2 * n)
        self._u, self._integral, self._fric = np.empty(n), np.empty(n), np.empty(n)
        self._meas = self.DeclareVectorInputPort("measured_state", 2 * n)
        self._des = self.DeclareVectorInputPort("desired_state", 2 * n)
        self._acc = self.DeclareVectorInputPort("desired_acceleration", n)
        # three groups, so the outputs are Drake's own state output ports (no Python per step)
        self._act = self.DeclareDiscreteState(n)  # actuation, N*m / N
        self._int = self.DeclareDiscreteState(n)  # error integral, rad*s / m*s
        self._grav = self.DeclareDiscreteState(n)  # gravity hold, N*m / N
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("actuation", self._act)
        self.DeclareStateOutputPort("gravity_hold", self._grav)
        # D u + C v + g + damping: with gravity the model's only force element, one inverse
        # dynamics without applied forces, the gravity forces (needed for the hold anyway) and
        # the joints' linear damping b v; otherwise the force elements' contribution.
        plant = self._plant
        self._damping = _velocity_damping(plant)  # plant velocity order
        self._gravity_only = plant.num_force_elements() == 1
        self._tau = np.empty(n)
        self._xp, self._up = np.empty(2 * n), np.empty(n)  # measured state and u, plant order
        self._no_friction = np.zeros(n)  # read only

    def model_inertia(self, q_project: np.ndarray) -> np.ndarray:
        """The controller model's mass-matrix diagonal at ``q_project`` (10,), kg m^2 / kg."""
        ctx = self._ctx.Clone()  # the model's (possibly scaled) inertias
        self._plant.SetPositions(ctx, np.asarray(q_project, float)[self._to_plant])
        return np.diag(self._plant.CalcMassMatrix(ctx))[self._to_project].copy()

    @property
    def limits(self) -> np.ndarray:
        """Effort limits (10,), N*m / N, project order."""
        return self._limits.copy()

    @property
    def config(self) -> ComputedTorqueConfig:
        """The controller's gains and model mismatch."""
        return self._cfg

    def _update(self, context, discrete_state) -> None:
        n = N_JOINTS
        xm = self._meas.Eval(context)
        xd = self._des.Eval(context)
        integral_buf = discrete_state.get_mutable_value(self._int)  # the current integral, updated here
        # error, integral, u (eq 3.9's PID) and the plant-order copies: one compiled call
        if not pid_step_kernel(xd, xm, self._acc.Eval(context), integral_buf, self._kpd, self._ki, self._dt,
                               self._cfg.integral_limit, self._to_plant_x, self._err, self._integral,
                               self._u, self._xp, self._up):
            return  # a bad sample (NaN or inf anywhere reaches u): hold
        plant, ctx, xp = self._plant, self._ctx, self._xp
        plant.SetPositionsAndVelocities(ctx, xp)
        gf = plant.CalcGravityGeneralizedForces(ctx)  # plant order, the forces gravity applies
        fric = self._no_friction
        if self._friction is not None:
            fric = self._friction.torque_into(xd[n:] if self._use_desired_v else xm[n:], None, self._fric)
        act = discrete_state.get_mutable_value(self._act)
        grav = discrete_state.get_mutable_value(self._grav)
        if self._gravity_only:  # D u + C v (no applied force) - gravity force + damping b v
            model_terms_kernel(plant.CalcInverseDynamics(ctx, self._up, self._forces), gf, self._damping, xp,
                               self._to_project, fric, self._limits, self._neg_limits, self._tau, act, grav)
        else:  # the force elements' contribution in the inverse dynamics (no model of the trainer)
            plant.CalcForceElementsContribution(ctx, self._forces)
            act[:] = plant.CalcInverseDynamics(ctx, self._up, self._forces)[self._to_project]
            np.subtract(act, fric, out=act)
            np.minimum(act, self._limits, out=act)
            np.maximum(act, self._neg_limits, out=act)
            np.negative(gf[self._to_project], out=grav)
        integral_buf[:] = self._integral


def _velocity_damping(plant) -> np.ndarray:
    """Each velocity's linear joint damping (N*m*s/rad, N*s/m), plant velocity order: the
    generalized force ``-b v`` that ``CalcForceElementsContribution`` adds for the joints."""
    b = np.zeros(plant.num_velocities())
    for i in range(plant.num_joints()):
        j = plant.get_joint(JointIndex(i))
        if j.num_velocities() == 1:
            b[j.velocity_start()] = j.default_damping()
        elif j.num_velocities() > 1:
            b[j.velocity_start():j.velocity_start() + j.num_velocities()] = j.default_damping_vector()
    return b
