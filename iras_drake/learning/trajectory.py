"""A learned skill as a smooth, time-scaled joint reference for complete guidance (pure numpy).

The GMR mean (eq 4.13) is computed once on a dense, uniform grid over the model's time span and
fitted with a clamped cubic spline (zero velocity at both ends), so evaluating position, velocity
and acceleration at one instant is an index computation and a few multiply-adds. The reference
is time-scaled to ``duration_s``: ``q(t) = m(s)``, ``s = t * T_model / duration_s``; before 0 and
after ``duration_s`` it holds the end points at rest. Joints the model does not cover hold
``hold_q``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from iras_drake.conventions import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, N_JOINTS, arm_slice


class GmrTrajectory:
    """Joint reference ``q, v, a`` (10 each, project order, SI) from a :class:`SkillModel`.

    ``duration_s``: playback duration (default: the model's own). ``arms``: which of the model's
    arms drive their joints (default: all it has). ``hold_q`` (10,): value of every joint not
    driven (default: zeros clipped into the joint limits). ``n_grid``: GMR samples over the model
    span. Joint limits (:data:`iras_drake.conventions.JOINT_LOWER` / ``JOINT_UPPER``), by
    ``limit_policy``: ``"refuse"`` (default) raises ``ValueError`` naming the joint, time and value
    for a reference outside the limits -- except on a joint whose demonstrations themselves came
    within ``touch_margin`` (fraction of the joint's travel) of that limit: there the GMR mean's
    undershoot is a smoothing artefact (e.g. a grasp held shut at 0 rad) and is saturated;
    ``"strict"`` refuses every violation; ``"clip"`` saturates every one. ``clipped`` (10,) holds
    the largest correction per joint.
    """

    def __init__(self, model, duration_s: float | None = None, arms: Sequence[str] | None = None,
                 hold_q: np.ndarray | None = None, n_grid: int = 2000,
                 limit_policy: str = "refuse", touch_margin: float = 0.01) -> None:
        t_model = float(model.duration_s)
        if not t_model > 0:
            raise ValueError(f"model duration_s = {t_model!r}: must be > 0")
        self.duration_s = t_model if duration_s is None else float(duration_s)
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s = {duration_s!r}: must be a finite number > 0")
        if int(n_grid) < 4:
            raise ValueError(f"n_grid = {n_grid!r}: must be >= 4")
        arms = tuple(model.arms) if arms is None else tuple(arms)
        for a in arms:
            if a not in model.arms:
                raise ValueError(f"arms: {a!r} is not in the model (it has {sorted(model.arms)})")
        hold = np.clip(np.zeros(N_JOINTS), JOINT_LOWER, JOINT_UPPER) if hold_q is None else \
            np.asarray(hold_q, dtype=float).reshape(-1)
        if hold.shape != (N_JOINTS,) or not np.all(np.isfinite(hold)):
            raise ValueError(f"hold_q = {hold_q!r}: must be 10 finite joint values")
        self.arms = arms
        self.time_scale = t_model / self.duration_s  # ds/dt
        grid = np.linspace(0.0, t_model, int(n_grid))
        q = np.tile(hold, (len(grid), 1))
        for a in arms:
            mean, _ = model.arms[a].predict(grid, model.mixture_covariance, return_covariance=False)
            q[:, arm_slice(a)] = mean
        if limit_policy not in ("refuse", "strict", "clip"):
            raise ValueError(f"limit_policy = {limit_policy!r}: must be 'refuse', 'strict' or 'clip'")
        if np.any(hold < JOINT_LOWER) or np.any(hold > JOINT_UPPER):
            raise ValueError(f"hold_q = {hold.tolist()}: outside the joint limits")
        lo_ok = np.zeros(N_JOINTS, dtype=bool)  # joints whose lower limit may be saturated
        hi_ok = np.zeros(N_JOINTS, dtype=bool)
        if limit_policy == "clip":
            lo_ok[:] = hi_ok[:] = True
        elif limit_policy == "refuse":
            travel = JOINT_UPPER - JOINT_LOWER
            for a in arms:
                info = model.arms[a].info
                if "q_min" in info and "q_max" in info:
                    sl = arm_slice(a)
                    lo_ok[sl] = np.asarray(info["q_min"]) <= JOINT_LOWER[sl] + touch_margin * travel[sl]
                    hi_ok[sl] = np.asarray(info["q_max"]) >= JOINT_UPPER[sl] - touch_margin * travel[sl]
        lo_c = np.where(lo_ok, JOINT_LOWER, -np.inf)
        hi_c = np.where(hi_ok, JOINT_UPPER, np.inf)
        qc = np.clip(q, lo_c, hi_c)
        self.clipped = np.abs(qc - q).max(axis=0)
        q = qc
        _check_limits(grid, q)
        spline = CubicSpline(grid, q, bc_type="clamped")
        self._h = grid[1] - grid[0]
        self._n = len(grid) - 1
        self._c = np.ascontiguousarray(np.transpose(spline.c, (1, 0, 2)))  # (n_int, 4, 10)
        self._t_model = t_model
        self.grid = grid
        self.q_grid = q

    def _eval(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i = min(max(int(s / self._h), 0), self._n - 1)
        u = s - i * self._h
        c3, c2, c1, c0 = self._c[i]
        q = ((c3 * u + c2) * u + c1) * u + c0
        # The spline may pass a saturated sample's limit by ~1e-4 between samples: keep q inside.
        np.clip(q, JOINT_LOWER, JOINT_UPPER, out=q)
        ds = (3.0 * c3 * u + 2.0 * c2) * u + c1
        dds = 6.0 * c3 * u + 2.0 * c2
        return q, ds, dds

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` at playback time ``t`` (s); at rest at the end points outside [0, duration]."""
        if t <= 0.0:
            q, _, _ = self._eval(0.0)
            return q, np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        if t >= self.duration_s:
            q, _, _ = self._eval(self._t_model)
            return q, np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        k = self.time_scale
        q, ds, dds = self._eval(t * k)
        return q, ds * k, dds * (k * k)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` at many playback times, each ``(T, 10)``."""
        out = [self.evaluate(float(ti)) for ti in np.asarray(t, dtype=float)]
        return tuple(np.array([o[j] for o in out]) for j in range(3))


def _check_limits(t: np.ndarray, q: np.ndarray) -> None:
    lo = q < JOINT_LOWER - 1e-12
    hi = q > JOINT_UPPER + 1e-12
    bad = np.argwhere(lo | hi)
    if len(bad):
        i, j = bad[0]
        lim = JOINT_LOWER[j] if lo[i, j] else JOINT_UPPER[j]
        raise ValueError(f"GMR reference leaves the joint limits: {JOINT_NAMES[j]} = {q[i, j]:.6g} at model "
                         f"time {t[i]:.3f} s (limit {lim:.6g}); refusing to drive the robot there")


__all__ = ["GmrTrajectory"]
