"""LeafSystem of the friction compensation (thesis 3.3, Fig 3-8): any method of
:mod:`iras_drake.control.friction_compensation` behind the same ports.

Inputs ``measured_state`` (20), ``haptic_force_desired`` (10, N per axis), ``handle_wrench`` (12,
force sensors), ``actuation`` (10: the generalized actuation that reaches the plant, i.e. the
supervisor's output); output ``friction_compensation`` (10, N per axis), held in discrete state and
updated every ``period_s`` (no direct feedthrough, so the loop through the controller and the
supervisor back to ``actuation`` is not algebraic).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from iras_drake.control.friction_compensation import CompensatorInputs, FrictionCompensator
from iras_drake.conventions import N_JOINTS
from iras_drake.operator.hand import HANDLE_OFFSET_M
from iras_drake.systems.force_controller import PlantModel


class FrictionCompensatorSystem(LeafSystem):
    """Wraps one :class:`FrictionCompensator` (``compensator.name`` is the method)."""

    def __init__(self, compensator: FrictionCompensator, model: PlantModel, period_s: float,
                 handle_offset_m: float = HANDLE_OFFSET_M) -> None:
        super().__init__()
        self._comp = compensator
        self._model = model
        self._offset = handle_offset_m
        self._state_in = self.DeclareVectorInputPort("measured_state", 2 * N_JOINTS)
        self._fdes_in = self.DeclareVectorInputPort("haptic_force_desired", N_JOINTS)
        self._wrench_in = self.DeclareVectorInputPort("handle_wrench", 12)
        self._act_in = self.DeclareVectorInputPort("actuation", N_JOINTS)
        compensator.reset()
        self._n_hist = compensator.get_state().size
        self._x = self.DeclareDiscreteState(N_JOINTS + self._n_hist)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort("friction_compensation", N_JOINTS, self._calc,
                                     prerequisites_of_calc={self.xd_ticket()})
        self._inertia_cache = (None, None)

    @property
    def compensator(self) -> FrictionCompensator:
        """The compensation method."""
        return self._comp

    def _calc(self, context, output) -> None:
        output.SetFromVector(context.get_discrete_state(self._x).get_value()[:N_JOINTS])

    def _update(self, context, discrete_state) -> None:
        old = context.get_discrete_state(self._x).get_value()
        self._comp.set_state(old[N_JOINTS:])
        x = self._state_in.Eval(context)
        q, v = x[:N_JOINTS], x[N_JOINTS:]
        tau_hand = self._model.hand_torque(q, self._wrench_in.Eval(context), self._offset)
        hold = self._model.gravity_hold(q)
        out = self._comp.step(CompensatorInputs(
            q=q, v=v, f_des=np.abs(self._fdes_in.Eval(context)), tau_applied=self._act_in.Eval(context),
            tau_hand=tau_hand, tau_gravity=-hold, inertia=self._model.inertia(q)))
        new = np.concatenate([out, self._comp.get_state()])
        discrete_state.get_mutable_vector(self._x).SetFromVector(new)


__all__ = ["FrictionCompensatorSystem"]
