"""LeafSystem of the user's hand on the two handles (see :mod:`iras_drake.operator.hand`)."""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import LeafSystem

from iras_drake.conventions import N_JOINTS
from iras_drake.operator.hand import HandConfig, hand_forces, present

#: The hand's discrete state, one name per element: the held joint force (10), the held handle
#: wrench (12), presence per handle (2), the pose the hand pulls towards (10: the lagging intent
#: or the target), and whether the first sample has been taken.
HandState = namedview("HandState", [f"force_{i}" for i in range(N_JOINTS)]
                      + [f"wrench_{i}" for i in range(12)] + ["presence_left", "presence_right"]
                      + [f"intent_q_{i}" for i in range(N_JOINTS)] + ["started"])


def _span(prefix: str) -> slice:
    """The slice of :data:`HandState` fields named ``prefix_<i>`` (or ``prefix_left/right``)."""
    idx = [i for i, f in enumerate(HandState.get_fields()) if f.startswith(prefix + "_")]
    return slice(idx[0], idx[-1] + 1)


FORCE, WRENCH, PRESENCE, INTENT_Q = _span("force"), _span("wrench"), _span("presence"), _span("intent_q")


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
        x0 = HandState(np.zeros(len(HandState.get_fields())))
        on = 1.0 if present(cfg, 0.0) else 0.0  # the presence sensors read "on" from the start
        x0.presence_left = x0.presence_right = on
        self._x = self.DeclareDiscreteState(x0[:])
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        for name, part in (("hand_force", FORCE), ("hand_wrench", WRENCH), ("presence", PRESENCE)):
            self.DeclareVectorOutputPort(name, part.stop - part.start, lambda c, o, part=part:
                                         o.SetFromVector(c.get_discrete_state(self._x).get_value()[part]))

    @property
    def config(self) -> HandConfig:
        """The hand's configuration."""
        return self._cfg

    def _update(self, context, discrete_state) -> None:
        cfg = self._cfg
        x = self._state.Eval(context)
        q, v = x[:N_JOINTS], x[N_JOINTS:]
        old = HandState(context.get_discrete_state(self._x).get_value().copy())
        lag_q = old[INTENT_Q] if old.started > 0 else q
        new = HandState(np.zeros(len(HandState.get_fields())))
        new.started = 1.0
        if not present(cfg, context.get_time()):
            new[INTENT_Q] = q
            discrete_state.get_mutable_vector(self._x).SetFromVector(new[:])
            return
        new.presence_left = new.presence_right = 1.0
        if cfg.mode == "passive":
            tau, wrench = hand_forces(cfg, q, v)
            new[INTENT_Q] = q
        elif cfg.mode == "lagging":
            lag_q = lag_q + (self._dt / cfg.lag_s) * (q - lag_q)
            tau, wrench = hand_forces(cfg, q, v, target_q=lag_q)
            new[INTENT_Q] = lag_q
        else:
            target = self._intent.Eval(context)[:N_JOINTS]
            tau, wrench = hand_forces(cfg, q, v, target_q=target)
            new[INTENT_Q] = target
        new[FORCE], new[WRENCH] = tau, wrench
        discrete_state.get_mutable_vector(self._x).SetFromVector(new[:])
