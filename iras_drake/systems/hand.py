"""LeafSystem of the user's hand on the two handles (see :mod:`iras_drake.operator.hand`)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from iras_drake.conventions import N_JOINTS
from iras_drake.operator.hand import HandConfig, hand_forces, present


class SimulatedHand(LeafSystem):
    """Inputs ``state`` (20) and, in the ``intent`` mode, ``intended_state`` (20: the pose the user
    wants). Outputs ``hand_force`` (10, joint space, N*m / N), ``hand_wrench`` (12, world-frame
    handle wrenches, N / N*m) and ``presence`` (2: 1 when the hand is on that handle).

    A periodic update at ``cfg.rate_hz`` samples the handles and holds the force until the next
    sample (a human hand is slow next to the 1-20 kHz control loop).
    """

    def __init__(self, cfg: HandConfig) -> None:
        super().__init__()
        self._cfg = cfg
        self._dt = 1.0 / cfg.rate_hz
        self._state = self.DeclareVectorInputPort("state", 2 * N_JOINTS)
        self._intent = (self.DeclareVectorInputPort("intended_state", 2 * N_JOINTS)
                        if cfg.mode == "intent" else None)
        # discrete state: [hand_force 10 | wrench 12 | presence 2 | lagging intent q 10 | started 1]
        x0 = np.zeros(35)
        x0[22:24] = 1.0 if present(cfg, 0.0) else 0.0  # the presence sensors read "on" from the start
        self._x = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareVectorOutputPort("hand_force", N_JOINTS, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._x).get_value()[:10]))
        self.DeclareVectorOutputPort("hand_wrench", 12, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._x).get_value()[10:22]))
        self.DeclareVectorOutputPort("presence", 2, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._x).get_value()[22:24]))

    @property
    def config(self) -> HandConfig:
        """The hand's configuration."""
        return self._cfg

    def _update(self, context, discrete_state) -> None:
        cfg = self._cfg
        x = self._state.Eval(context)
        q, v = x[:N_JOINTS], x[N_JOINTS:]
        old = context.get_discrete_state(self._x).get_value()
        lag_q = old[24:34] if old[34] > 0 else q
        new = np.zeros(35)
        new[34] = 1.0
        if not present(cfg, context.get_time()):
            new[24:34] = q
            discrete_state.get_mutable_vector(self._x).SetFromVector(new)
            return
        new[22:24] = 1.0
        if cfg.mode == "passive":
            tau, wrench = hand_forces(cfg, q, v)
            new[24:34] = q
        elif cfg.mode == "lagging":
            lag_q = lag_q + (self._dt / cfg.lag_s) * (q - lag_q)
            tau, wrench = hand_forces(cfg, q, v, target_q=lag_q)
            new[24:34] = lag_q
        else:
            target = self._intent.Eval(context)[:N_JOINTS]
            tau, wrench = hand_forces(cfg, q, v, target_q=target)
            new[24:34] = target
        new[:10], new[10:22] = tau, wrench
        discrete_state.get_mutable_vector(self._x).SetFromVector(new)
