"""Intention-aware haptic cue guidance (thesis 1.2 and 5: the recognised subtask picks the model).

One eq 3.13 cue law (:class:`~iras_drake.control.haptic_cue.HapticCueLaw`, ``progress``
matching) per subtask, each with the reference tip path of that subtask's learned model. At every
step the online estimator's subtask posterior selects the law: the most probable subtask, if its
posterior reaches ``min_confidence``; otherwise no cue. Each law keeps its own progress along its
path, so the reference follows the trainee's progress in that subtask, and picks up where it was
when the trainee comes back to it.

Safety: whatever the recognition says -- right, wrong or uncertain -- the output is bounded by the
cue's ``max_force_n`` and its change by ``rate_limit_n_per_s`` at this level too, so switching
between subtask models never jerks and a wrong model never pushes harder than the bound.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from iras_drake.config import check
from iras_drake.control.config import HapticCueConfig
from iras_drake.control.haptic_cue import HapticCueLaw, ReferencePath, bound_norm
from iras_drake.fastcheck import all_finite


class IntentAwareCueLaw:
    """Cue forces (2, 3) per step from tips (2, 3) and a subtask posterior (n_subtasks,)."""

    def __init__(self, config: HapticCueConfig, paths: Mapping[int, ReferencePath],
                 n_subtasks: int, min_confidence: float = 0.6) -> None:
        check(0.0 <= min_confidence <= 1.0, "mode.min_confidence", min_confidence, "must be in [0, 1]")
        for k in paths:
            check(0 <= k < n_subtasks, "subtask path index", k, f"must be in [0, {n_subtasks})")
        self.config = config
        self.n_subtasks = int(n_subtasks)
        self.min_confidence = float(min_confidence)
        self.laws = {int(k): HapticCueLaw(config, p) for k, p in paths.items()}
        n = HapticCueLaw.STATE_SIZE
        #: where each subtask law's state lies in :meth:`get_state`'s vector
        self._slots = {k: slice(i * n, (i + 1) * n) for i, k in enumerate(sorted(self.laws))}
        self.reset()

    def reset(self) -> None:
        """Every law back to its path's start; zero force."""
        for law in self.laws.values():
            law.reset()
        self.force = np.zeros((2, 3))
        self.active = -1
        self.deviation = np.zeros(2)

    @property
    def state_size(self) -> int:
        """Length of :meth:`get_state`'s vector."""
        return HapticCueLaw.STATE_SIZE * len(self.laws) + 6 + 1 + 2

    def get_state(self) -> np.ndarray:
        """``[each subtask law's state (by subtask index) | force (6) | active (1) | deviation (2)]``,
        for a Drake discrete state."""
        laws = [self.laws[k].get_state() for k in sorted(self.laws)]
        return np.concatenate([*laws, self.force.ravel(), [float(self.active)], self.deviation])

    def set_state(self, x) -> None:
        """Restore :meth:`get_state`'s vector."""
        x = np.asarray(x, dtype=float)
        n = HapticCueLaw.STATE_SIZE
        for i, k in enumerate(sorted(self.laws)):
            self.laws[k].set_state(x[i * n:(i + 1) * n])
        o = n * len(self.laws)
        self.force = x[o:o + 6].reshape(2, 3).copy()
        self.active = int(x[o + 6])
        self.deviation = x[o + 7:o + 9].copy()

    def _pick(self, post: np.ndarray) -> int:
        """The subtask whose law acts on ``post`` (its posterior, flat): the most probable one if
        it reaches ``min_confidence`` and has a path, else -1."""
        if post.size == self.n_subtasks and all_finite(post) and post.size:
            k = int(np.argmax(post))
            if post[k] >= self.min_confidence and k in self.laws:
                return k
        return -1

    def step(self, t: float, tips, posterior) -> np.ndarray:
        """Forces (2, 3) at the tips, N, world frame; ``active`` is the subtask used (-1: none)."""
        return self._step_law(self._pick(np.asarray(posterior, dtype=float).ravel()), t, tips)

    def _step_law(self, k: int, t: float, tips) -> np.ndarray:
        """:meth:`step` with subtask ``k`` (-1: none) picked."""
        cfg = self.config
        target = np.zeros((2, 3))
        self.active = -1
        if k >= 0:
            law = self.laws[k]
            target = law.step(t, tips)
            self.deviation = law.last_deviation.copy()
            self.active = k
        if not all_finite(target):
            target = np.zeros((2, 3))
        max_step = cfg.rate_limit_n_per_s * cfg.period_s
        for a in range(2):
            self.force[a] = bound_norm(self.force[a] + bound_norm(target[a] - self.force[a], max_step),
                                       cfg.max_force_n)
        return self.force.copy()

    def step_into(self, x, out, t: float, tips, posterior) -> np.ndarray:
        """:meth:`set_state` of ``x``, :meth:`step` and :meth:`get_state` into ``out`` in one, for
        a per-sample callback: only the law the posterior picks is restored and written back
        (the others do not change in a step), the rest of ``out`` is ``x``. The same forces and
        state vector as the three calls (``tests/test_speed_haptics.py``)."""
        n = HapticCueLaw.STATE_SIZE
        o = n * len(self.laws)
        out[:] = x
        self.force = x[o:o + 6].reshape(2, 3).copy()
        self.active = int(x[o + 6])
        self.deviation = x[o + 7:o + 9].copy()
        k = self._pick(np.asarray(posterior, dtype=float).ravel())
        slot = self._slots[k] if k >= 0 else None
        if slot is not None:
            self.laws[k].set_state(x[slot])
        f = self._step_law(k, t, tips)
        if slot is not None:
            out[slot] = self.laws[k].get_state()
        out[o:o + 6] = self.force.ravel()
        out[o + 6] = float(self.active)
        out[o + 7:o + 9] = self.deviation
        return f


def subtask_paths(model, rate_hz: float = 50.0) -> dict[str, ReferencePath]:
    """Reference tip paths (world frame, m) of each subtask of a learned skill model (GMR means)."""
    from iras_drake.conventions import ARMS, arm_slice
    from iras_drake.trainer.kinematics import tip_position_world

    out = {}
    for name, arms in model.subtasks.items():
        t0 = min(m.t_start for m in arms.values())
        t1 = max(m.t_end for m in arms.values())
        t = np.arange(t0, t1 + 0.5 / rate_hz, 1.0 / rate_hz)
        q = np.zeros((t.size, 10))
        whole = model.predict_joints(t)
        for arm in ARMS:
            q[:, arm_slice(arm)] = (arms[arm].predict(t, model.mixture_covariance, False)[0]
                                    if arm in arms else whole[:, arm_slice(arm)])
        out[name] = ReferencePath(t, tip_position_world(np.nan_to_num(q)))
    return out
