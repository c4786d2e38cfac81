"""IntentionEstimator: the online stacked-HMM estimator (thesis 5.1-5.2) as a Drake LeafSystem.

Input port ``state`` (20: q(10), v(10), project order); a periodic unrestricted update at the
data rate feeds the joint positions of the current sample to
:class:`iras_drake.recognition.online.OnlineEstimator` (velocities and accelerations of eq 5.4
are the estimator's own causal differences, as offline). Output ports (discrete state, so they
change only at the update times):

* ``primitive`` (2): recognised primitive per arm (-1 until the first full window),
* ``subtask_posterior`` (n_subtasks): posterior over the subtasks (uniform until the first),
* ``subtask`` (1): recognised subtask (-1 until the first full window),
* ``estimator_fault`` (1): 1 when the last sample was NaN/inf (the estimate is held), else 0.

The recursion state lives in the estimator object owned by this system (a Python object; it is
reset by the system's initialization event), so use one Context per system.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class IntentionEstimator(LeafSystem):
    """Thin adapter around :class:`~iras_drake.recognition.online.OnlineEstimator`."""

    def __init__(self, model, rate_hz: float):
        super().__init__()
        from iras_drake.recognition.online import OnlineEstimator

        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be a finite number > 0")
        self.set_name("intention_estimator")
        self._est = OnlineEstimator(model, rate_hz)
        n_sub = max(self._est.n_sub, 1)
        self._n_sub = n_sub
        self._state_port = self.DeclareVectorInputPort("state", BasicVector(20))
        self._g_prim = self.DeclareDiscreteState(np.array([-1.0, -1.0]))
        self._g_post = self.DeclareDiscreteState(np.full(n_sub, 1.0 / n_sub))
        self._g_sub = self.DeclareDiscreteState(np.array([-1.0]))
        self._g_fault = self.DeclareDiscreteState(np.array([0.0]))
        self.DeclareStateOutputPort("primitive", self._g_prim)
        self.DeclareStateOutputPort("subtask_posterior", self._g_post)
        self.DeclareStateOutputPort("subtask", self._g_sub)
        self.DeclareStateOutputPort("estimator_fault", self._g_fault)
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._reset)

    @property
    def estimator(self):
        """The pure online estimator this system drives."""
        return self._est

    def _reset(self, context, state):
        self._est.reset()

    def _update(self, context, state):
        x = self._state_port.Eval(context)
        est = self._est
        est.step_joints(x[:10])
        ds = state.get_mutable_discrete_state()
        ds.get_mutable_vector(self._g_prim).SetFromVector(est.primitive.astype(float))
        if est.n_sub:
            ds.get_mutable_vector(self._g_post).SetFromVector(est.subtask_posterior)
        ds.get_mutable_vector(self._g_sub).SetAtIndex(0, float(est.subtask))
        ds.get_mutable_vector(self._g_fault).SetAtIndex(0, 1.0 if est.fault else 0.0)
