"""LeafSystem of intention-aware haptic cue guidance (:mod:`iras_drake.control.intent_cue`)."""

from __future__ import annotations

import numpy as np

from iras_drake.control.force_control import axis_radii, cartesian_to_joint
from iras_drake.control.intent_cue import IntentAwareCueLaw
from iras_drake.conventions import N_JOINTS
from iras_drake.fastcheck import all_finite
from iras_drake.systems.base import LeafSystem
from iras_drake.trainer.kinematics import tip_position_world


class IntentAwareCue(LeafSystem):
    """Inputs ``measured_state`` (20) and ``subtask_posterior`` (n_subtasks, from the intention
    estimator); outputs ``haptic_force_desired`` (10: per-axis N for the force controller),
    ``cue_force`` (6: per arm world-frame tip force, N), ``active_subtask`` (1: the subtask whose
    model gave the reference, -1 none) and ``deviation`` (2: |t_m - t_n| per arm, m). Sampled every
    ``config.period_s``; the laws' progress along each subtask path is discrete state (a fresh
    context starts every path at its beginning), the law object only computes.
    """

    def __init__(self, law: IntentAwareCueLaw, radii=None) -> None:
        super().__init__()
        self._law = law
        self._radii = axis_radii() if radii is None else np.asarray(radii, float)
        self._state = self.DeclareVectorInputPort("measured_state", 2 * N_JOINTS)
        self._post = self.DeclareVectorInputPort("subtask_posterior", law.n_subtasks)
        # one discrete group per output, read by Drake without a Python call (the force chain
        # reads haptic_force_desired every plant step)
        self._f_axis = self.DeclareDiscreteState(N_JOINTS)
        self._cue = self.DeclareDiscreteState(6)
        self._active = self.DeclareDiscreteState(1)
        self._dev = self.DeclareDiscreteState(2)
        law.reset()
        self._law_state = self.DeclareDiscreteState(law.get_state())
        self.DeclarePeriodicDiscreteUpdateEvent(law.config.period_s, 0.0, self._update)
        self.DeclareStateOutputPort("haptic_force_desired", self._f_axis)
        self.DeclareStateOutputPort("cue_force", self._cue)
        self.DeclareStateOutputPort("active_subtask", self._active)
        self.DeclareStateOutputPort("deviation", self._dev)

    @property
    def law(self) -> IntentAwareCueLaw:
        """The pure law (its state is loaded from the context at every update)."""
        return self._law

    def _update(self, context, discrete_state) -> None:
        q = self._state.Eval(context)[:N_JOINTS]
        if not all_finite(q):
            return
        law = self._law
        f = law.step_into(context.get_discrete_state(self._law_state).get_value(),
                          discrete_state.get_mutable_value(int(self._law_state)), context.get_time(),
                          tip_position_world(q), self._post.Eval(context))
        discrete_state.get_mutable_vector(self._f_axis).SetFromVector(cartesian_to_joint(q, f) / self._radii)
        discrete_state.get_mutable_vector(self._cue).SetFromVector(f.ravel())
        discrete_state.get_mutable_vector(self._active).SetAtIndex(0, law.active)
        discrete_state.get_mutable_vector(self._dev).SetFromVector(law.deviation)
