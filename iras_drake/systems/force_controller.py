"""LeafSystem of the passive-mode force controller (eq 3.10-3.12, Fig 3-8), plus the plant-model helper.

:class:`ForceController` -- inputs ``measured_state`` (20), ``handle_wrench`` (12, the force
sensors), ``haptic_force_desired`` (10, N per axis) and ``friction_compensation`` (10, N per axis);
outputs ``actuation_command`` (10, N*m / N), ``gravity_hold`` (10: the generalized force that holds
the arms against gravity, for the supervisor), ``haptic_force_measured`` (10: ``f_hap`` per
axis, N) and ``haptic_force_rendered`` (10: the desired force it renders, non-finite samples
replaced by 0 -- this, not the raw request, loads the plant's friction of eq 3.17).
Sampled every ``period_s`` and held (the outputs are discrete state).

:class:`PlantModel` computes gravity, the mass-matrix diagonal and the sensor-wrench-to-joint
mapping of the trainer (compiled where the plant allows, else on its own plant context); it is
shared by the haptic systems.
"""

from __future__ import annotations

import math

import numpy as np

from iras_drake.control.config import ForceControlConfig
from iras_drake.control.force_control import _SIGN, ForceControlLaw, axis_radii, jt_tip_wrench
from iras_drake.conventions import N_JOINTS
from iras_drake.fastcheck import all_finite
from iras_drake.jit import kernel
from iras_drake.operator.hand import HANDLE_OFFSET_M
from iras_drake.systems.base import LeafSystem
from iras_drake.systems.trainer_plant import chain_model
from iras_drake.trainer.dynamics import chain_terms_into


def wrench_to_joint(q10, wrench12, handle_offset_m: float = HANDLE_OFFSET_M) -> np.ndarray:
    """Hand's generalized force on the robot (10) from the two handle wrenches (12, world frame).

    Force through the handle point's Jacobian (eq 3.2 with q4 replaced by ``q4 - offset``: pitch,
    yaw, translation), the torque about the shaft ``z^`` for roll; the grasp has no sensor and
    reads 0 (:func:`~iras_drake.control.force_control.jt_tip_wrench`, in scalars: this runs
    every control period).
    """
    w = np.asarray(wrench12, dtype=float).reshape(-1)
    if w.size != 12:
        raise ValueError(f"wrench_to_joint: wrench {w.size} values, need 12")
    q = np.asarray(q10, dtype=float).reshape(-1)
    if q.size != N_JOINTS:
        raise ValueError(f"wrench_to_joint: q {q.size} values, need {N_JOINTS}")
    tau = np.empty(N_JOINTS)
    if not _hand_joint_torque_kernel(q, w, float(handle_offset_m), _SIGN_Y, _SIGN_Z, tau):
        wl = w.tolist()  # an infinite angle: the plain form, which raises as math does
        tau = np.array(jt_tip_wrench(q, wl[0:3] + wl[6:9], wl[3:6] + wl[9:12], float(handle_offset_m)))
    return tau


@kernel
def _hand_joint_torque_kernel(q, w, offset, sy, sz, tau) -> bool:
    """:func:`~iras_drake.control.force_control.jt_tip_wrench` of the two handle wrenches ``w``
    (12: force and torque per arm) at ``q4 - offset`` into ``tau``, unrolled over the arms and
    compiled: the same operations in the same order, libm's sin and cos as Python's ``math``
    (``tests/test_speed_haptics.py``); False for an infinite angle, where ``math`` raises."""
    for a in range(0, 10, 5):
        k = 6 * (a // 5)
        q0, q1 = q[a], q[a + 1]
        if math.isinf(q0) or math.isinf(q1):
            return False
        f0, f1, f2 = w[k], w[k + 1] * sy, w[k + 2] * sz
        t0, t1, t2 = w[k + 3], w[k + 4] * sy, w[k + 5] * sz
        s1, c1 = math.sin(q0), math.cos(q0)
        s2, c2 = math.sin(q1), math.cos(q1)
        s = q[a + 3] - offset
        c1s2, c1c2 = c1 * s2, c1 * c2
        tau[a] = s * (-s1 * s2 * f0 - c1 * f1 - s1 * c2 * f2)
        tau[a + 1] = s * (c1c2 * f0 - c1s2 * f2)
        tau[a + 3] = c1s2 * f0 - s1 * f1 + c1c2 * f2
        tau[a + 2] = c1s2 * t0 - s1 * t1 + c1c2 * t2
        tau[a + 4] = 0.0
    return True


_SIGN_Y, _SIGN_Z = _SIGN[1], _SIGN[2]


class PlantModel:
    """Gravity, inertia and the handle-wrench mapping of the trainer in project order, from
    ``plant``'s default parameters. One instance is shared by the systems of a Diagram that read
    the same measured state (force controller, friction compensator, supervisors), so each
    quantity is computed once per sample: the results are cached per ``q`` (and wrench), a pure
    cache.

    The gravity hold and the mass-matrix diagonal, read at every sample of the force chain, come
    from one compiled pass over the plant's chains of bodies
    (:func:`iras_drake.trainer.dynamics.chain_terms_into`: Drake's numbers within rounding, about
    a tenth of the cost of a plant context's ``SetPositions`` and two calls); a plant whose bodies
    are not such chains, and the full mass matrix, use Drake's own calls on a context of
    ``plant``."""

    def __init__(self, plant, permutation) -> None:
        self.plant = plant
        self.perm = np.asarray(permutation, dtype=float)
        self._idx = np.argmax(self.perm, axis=1)  # project joint i = plant velocity idx[i]
        self._to_plant = np.argmax(self.perm, axis=0)
        self.ctx = plant.CreateDefaultContext()
        chain = chain_model(plant, self.perm)
        #: the compiled route's arguments (None: Drake's calls serve)
        self._chain = None if chain is None else (*chain.packed(), chain.gravity)
        self._key = None
        self._q = None  # ``_key``'s q as np.nan_to_num reads it (what both routes use)
        self._ctx_at_q = False  # whether ``ctx`` holds ``_q``
        self._grav = None
        self._mass = None
        self._diag = None
        self._hand_key = None
        self._hand = None

    def _set(self, q) -> None:
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        if key == self._key:
            return
        self._key = key
        self._q = q.copy() if all_finite(q) else np.nan_to_num(q)
        self._ctx_at_q = False
        self._mass = None
        if self._chain is None:
            self._grav = self._diag = None
            return
        self._grav, self._diag = np.empty(N_JOINTS), np.empty(N_JOINTS)
        chain_terms_into(self._q, *self._chain, self._grav, self._diag)

    def _context(self):
        """``ctx`` at the current ``q`` (positions set once per ``q``, only when read)."""
        if not self._ctx_at_q:
            self.plant.SetPositions(self.ctx, self._q[self._to_plant])
            self._ctx_at_q = True
        return self.ctx

    def gravity_hold_view(self, q) -> np.ndarray:
        """Generalized force that cancels gravity at ``q`` (10, N*m / N): the cached array itself
        (read only; valid until the next ``q``)."""
        self._set(q)
        if self._grav is None:
            self._grav = -(self.plant.CalcGravityGeneralizedForces(self._context())[self._idx])
        return self._grav

    def gravity_hold(self, q) -> np.ndarray:
        """Generalized force that cancels gravity at ``q`` (10, N*m / N); cached per ``q``."""
        return self.gravity_hold_view(q).copy()

    def mass_matrix(self, q) -> np.ndarray:
        """Mass matrix in project order (10 x 10, Drake's); cached per ``q``."""
        self._set(q)
        if self._mass is None:
            m = self.plant.CalcMassMatrix(self._context())
            self._mass = m[np.ix_(self._idx, self._idx)]
        return self._mass.copy()

    def inertia_view(self, q) -> np.ndarray:
        """Mass-matrix diagonal (10,), kg*m^2 / kg: the cached array itself (read only)."""
        self._set(q)
        if self._diag is None:
            self._diag = self.plant.CalcMassMatrix(self._context()).diagonal()[self._idx]
        return self._diag

    def inertia(self, q) -> np.ndarray:
        """Mass-matrix diagonal (10,), kg*m^2 / kg; cached per ``q``."""
        return self.inertia_view(q).copy()

    def hand_torque_view(self, q, wrench12, handle_offset_m: float = HANDLE_OFFSET_M) -> np.ndarray:
        """:func:`wrench_to_joint` of ``(q, wrench12)``: the cached array itself (read only)."""
        q = np.asarray(q, dtype=float)
        w = np.asarray(wrench12, dtype=float)
        key = (q.tobytes(), w.tobytes(), float(handle_offset_m))
        if key != self._hand_key:
            self._hand = wrench_to_joint(q, w, handle_offset_m)
            self._hand_key = key
        return self._hand

    def hand_torque(self, q, wrench12, handle_offset_m: float = HANDLE_OFFSET_M) -> np.ndarray:
        """:func:`wrench_to_joint` of ``(q, wrench12)``, cached per input (10,)."""
        return self.hand_torque_view(q, wrench12, handle_offset_m).copy()


class ForceController(LeafSystem):
    """Passive-mode force controller; see the module docstring for ports and units.

    A sampled controller: every ``period_s`` it reads its inputs, computes the command and holds
    it (zero-order hold) until the next period, as a digital controller does. The outputs are
    discrete state (no Python on output evaluation, no direct feedthrough). The law's history
    lives in the Context only (``ForceControlLaw.step_into``); the law object's own is left alone.
    """

    def __init__(self, model: PlantModel, config: ForceControlConfig | None = None, radii=None,
                 handle_offset_m: float = HANDLE_OFFSET_M) -> None:
        super().__init__()
        self._cfg = config or ForceControlConfig()
        self._model = model
        self._radii = axis_radii() if radii is None else np.asarray(radii, float)
        self._law = ForceControlLaw(self._cfg, self._radii)
        self._neg_radii = -self._radii
        self._zeros = np.zeros(N_JOINTS)  # read only
        self._offset = handle_offset_m
        self._state_in = self.DeclareVectorInputPort("measured_state", 2 * N_JOINTS)
        self._wrench_in = self.DeclareVectorInputPort("handle_wrench", 12)
        self._fdes_in = self.DeclareVectorInputPort("haptic_force_desired", N_JOINTS)
        self._comp_in = self.DeclareVectorInputPort("friction_compensation", N_JOINTS)
        self._hist = self.DeclareDiscreteState(self._law.get_state().size)
        self._cmd = self.DeclareDiscreteState(N_JOINTS)
        self._grav = self.DeclareDiscreteState(N_JOINTS)
        self._fhap = self.DeclareDiscreteState(N_JOINTS)
        self._fcmd = self.DeclareDiscreteState(N_JOINTS)
        self._i_hist, self._i_cmd, self._i_grav, self._i_fhap, self._i_fcmd = (
            int(i) for i in (self._hist, self._cmd, self._grav, self._fhap, self._fcmd))
        self._open_loop = np.zeros(N_JOINTS, bool)
        self._open_loop[4::5] = True  # the grasps
        self.DeclarePeriodicDiscreteUpdateEvent(self._cfg.period_s, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclareStateOutputPort("actuation_command", self._cmd)
        self.DeclareStateOutputPort("gravity_hold", self._grav)
        self.DeclareStateOutputPort("haptic_force_measured", self._fhap)
        self.DeclareStateOutputPort("haptic_force_rendered", self._fcmd)

    @property
    def law(self) -> ForceControlLaw:
        """The pure control law."""
        return self._law

    def _update(self, context, discrete_state) -> None:
        # one Eval per port, the law's history read from the context and written into the
        # update's vectors in place (ForceControlLaw.step_into), scratch preallocated
        q = self._state_in.Eval(context)[:N_JOINTS]
        f_des = self._fdes_in.Eval(context)
        model = self._model
        f_hap = discrete_state.get_mutable_value(self._i_fhap)
        _measured_and_rendered(model.hand_torque_view(q, self._wrench_in.Eval(context), self._offset),
                               self._neg_radii, f_des, self._open_loop, f_hap,
                               discrete_state.get_mutable_value(self._i_fcmd))
        grav = model.gravity_hold_view(q) if self._cfg.gravity_compensation else self._zeros
        self._law.step_into(context.get_discrete_state().get_value(self._i_hist),
                            discrete_state.get_mutable_value(self._i_hist), f_des, f_hap, grav,
                            self._comp_in.Eval(context), discrete_state.get_mutable_value(self._i_cmd))
        discrete_state.set_value(self._i_grav, grav)


@kernel
def _measured_and_rendered(tau_hand, neg_radii, f_des, open_loop, f_hap, f_rendered) -> None:
    """``f_hap = tau_hand / -R`` with the open-loop joints (the grasps: no sensor) at ``f_des``,
    and the rendered ``f_des`` with non-finite samples at 0, into ``f_hap`` and ``f_rendered``."""
    for i in range(f_hap.shape[0]):
        f_hap[i] = f_des[i] if open_loop[i] else tau_hand[i] / neg_radii[i]
        f_rendered[i] = f_des[i] if math.isfinite(f_des[i]) else 0.0


__all__ = ["wrench_to_joint", "PlantModel", "ForceController"]
