"""Safety supervisor between every controller and the plant (pure numpy).

Per control period it takes the controller's actuation command, the measured state, the two
user-presence sensors (3.2.4: a laser sensor on each handle), an emergency-stop input, the
gravity-holding generalized force and the mass-matrix diagonal, and returns the actuation that
may reach the motors plus flags. In order:

1. Non-finite inputs never pass: a NaN/inf command entry stops its arm (as below); a non-finite
   state sample is replaced by the last finite one and the arm's output is the last finite
   gravity hold; a non-finite presence or e-stop reads as "hand gone" / "stop". A ``health``
   input (any monitored model or estimator output, e.g. the intention estimator's fault) that
   is non-finite or > 0.5 stops both arms. The ``fault`` flag is raised for every period with a
   non-finite input, and the first occurrence of each kind is reported in :attr:`SupervisorLaw.faults`.
1b. Travel and speed (whatever the controller's gains): a joint past its soft limit
   (``soft_limit_fraction`` of its range inside each end, default 2 %) or faster than
   ``fault_speed_factor`` x ``max_velocity`` latches a limit fault on its arm: the arm stops
   and holds as in 2. (in both modes), the ``fault`` and ``limit_fault`` flags stay raised, and
   only :meth:`SupervisorLaw.clear_fault` (or :meth:`reset`) releases it. The hold pose is
   clamped inside the soft limits, so the hold pulls the joint back from its hard travel.
   Exception (``grasp_closed_is_rest``, default on): the grasp's closed end (jaws shut, 0 rad)
   is where a grasper rests during normal use (recorded experts hold it there for much of a
   trial), so its soft limit lies the same margin *beyond* that end: closing the jaws is normal,
   being driven past the closed stop faults.
2. Stop (hand off the handle, or e-stop for both arms): in the ``active`` mode the arm brakes with
   ``-M v / hold_time_constant_s`` on top of the gravity hold until every joint is slower than
   ``rest_speed`` (or for at most ``brake_max_s``, when a hand still pushes); then it holds the
   pose with a PD of natural frequency ``1 / hold_time_constant_s`` (critically damped). In the
   ``passive`` mode the haptic output goes to zero: only the gravity hold remains.
3. Over-speed: a joint faster than ``max_velocity`` is braked on the excess speed.
4. Soft walls: within ``wall_width`` of a joint limit a spring-damper pushes back (damping only
   while moving into the wall).
5. Every output is clipped to ``max_effort``.

Flags (:data:`FLAG_NAMES`): fault, estop, stop_left, stop_right, holding_left, holding_right,
saturated, overspeed, in_wall, limit_fault (1.0 or 0.0).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from iras_drake.control.config import SupervisorConfig
from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER, N_ARM_JOINTS, N_JOINTS
from iras_drake.fastcheck import all_finite, every
from iras_drake.jit import kernel, npmax, npmin

FLAG_NAMES = ("fault", "estop", "stop_left", "stop_right", "holding_left", "holding_right",
              "saturated", "overspeed", "in_wall", "limit_fault")
_MAX_FAULT_REPORTS = 32


def _healthy(health) -> bool:
    """Monitored values all finite and <= 0.5 (no NaN warning: comparisons only). One value in a
    numpy array (the estimator's fault flag, every period) is tested as a scalar."""
    if isinstance(health, np.ndarray) and health.shape == (1,):
        h = float(health[0])
        return math.isfinite(h) and h <= 0.5
    h = np.asarray(health, dtype=float)
    return h.size == 0 or (all_finite(h) and every(h <= 0.5))


def _ten(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return np.concatenate([t, t]) if t.size == N_ARM_JOINTS else t


def soft_wall(q, v, lower, upper, width, stiffness, damping) -> np.ndarray:
    """Generalized force of the soft walls: ``k p - c v_in`` inside ``width`` of each limit.

    ``p`` is the penetration past ``limit -/+ width``; damping acts only on motion into the wall.
    (The fast path computes it joint by joint, :func:`_wall_at`, bit for bit.)
    """
    q, v = np.asarray(q, float), np.asarray(v, float)
    lo = np.maximum((lower + width) - q, 0.0)  # penetration past lower + width
    hi = np.maximum(q - (upper - width), 0.0)  # penetration past upper - width
    out = np.multiply(stiffness, lo - hi)
    for pen, clamp in ((lo, np.minimum), (hi, np.maximum)):  # damping on motion into each wall only
        t = clamp(v, 0.0)
        np.copyto(t, 0.0, where=np.logical_not(np.greater(pen, 0.0)))
        out = out - np.multiply(damping, t)
    return out


@kernel
def _wall_at(i, q, v, lim) -> float:
    """Joint ``i`` of :func:`soft_wall` (its operations in its order), ``lim`` as in
    :func:`_clear_kernel`."""
    lo = npmax(lim[3, i] - q[i], 0.0)  # penetration past lower + width
    hi = npmax(q[i] - lim[4, i], 0.0)  # penetration past upper - width
    w = lim[5, i] * (lo - hi)
    t = npmin(v[i], 0.0) if lo > 0.0 else 0.0  # damping on motion into each wall only
    w = w - lim[6, i] * t
    t = npmax(v[i], 0.0) if hi > 0.0 else 0.0
    return w - lim[6, i] * t


@kernel
def _clear_kernel(c, q, v, b, p, estop, lim, out, flags) -> bool:
    """:meth:`SupervisorLaw._clear_into` compiled (:mod:`iras_drake.jit`): the all-clear tests,
    then the command plus :func:`soft_wall` (its operations in its order, when a joint is inside
    a wall) clamped to the effort limits into ``out``, and ``flags`` (clamped: 6, wall: 8).
    ``lim`` rows: speed limit of the fast path, soft lower / upper limit, walls' inner edges
    (lower + width, upper - width), wall stiffness, wall damping, -max effort, max effort."""
    n = q.shape[0]
    if not (p[0] > 0.5 and p[1] > 0.5 and estop <= 0.5):
        return False
    for i in range(n):
        if not (abs(v[i]) <= lim[0, i] and q[i] >= lim[1, i] and q[i] <= lim[2, i]):
            return False
    for i in range(n):
        if not (math.isfinite(c[i]) and math.isfinite(b[i])):
            return False
    flags[:] = 0.0
    inside = True  # no wall near: the command alone
    for i in range(n):
        if not (q[i] >= lim[3, i] and q[i] <= lim[4, i]):
            inside = False
    walled = clamped = False
    for i in range(n):
        total = c[i]
        if not inside:  # inside a soft wall (e.g. the grasp resting closed): add its force
            w = _wall_at(i, q, v, lim)
            walled = walled or w != 0.0
            total = c[i] + w
        o = npmin(npmax(total, lim[7, i]), lim[8, i])
        out[i] = o
        clamped = clamped or o != total
    if not inside:
        flags[8] = 1.0 if walled else 0.0
    flags[6] = 1.0 if clamped else 0.0
    return True


def hold_spectral_radius(time_constant_s: float, period_s: float, delay_periods: int) -> float:
    """Spectral radius of the stop's hold (item 2: the PD ``w^2 (q_hold - q) - 2 w v``, ``w = 1 /
    time_constant_s``, per unit of the inertia it is scaled by) closing the loop on one joint
    sampled every ``period_s`` (s) when the state it reads is ``delay_periods`` periods old at
    the moment its effort starts to act (the station integrating ``v += T u``, ``q += T v``):
    below 1 the hold settles, at or above 1 it rings or diverges. The braking before it
    (``-v / time_constant_s``: half the damping, no spring) settles wherever the hold does
    (checked on a grid of periods and delays).

    In process the supervisor's effort acts one plant period after the sample it reads (1); over
    a device link the status's age and the device's own tick add to that
    (``DeviceLinkConfig.loop_delay_periods``)."""
    w, t, d = 1.0 / float(time_constant_s), float(period_s), int(delay_periods)
    n = 2 * (d + 1)  # [q_k, v_k, q_k-1, v_k-1, ..., q_k-d, v_k-d]
    a = np.zeros((n, n))
    a[1, 1] = 1.0
    a[1, 2 * d] -= t * w * w  # v_k+1 = v_k + T u(q_k-d, v_k-d)
    a[1, 2 * d + 1] -= t * 2.0 * w
    a[0, 0] = 1.0
    a[0] += t * a[1]  # q_k+1 = q_k + T v_k+1
    for j in range(1, d + 1):
        a[2 * j, 2 * j - 2] = a[2 * j + 1, 2 * j - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def stable_hold_time_constant(period_s: float, delay_periods: int) -> float:
    """The smallest ``hold_time_constant_s`` (s, a multiple of a tenth of ``period_s``, at least
    ``period_s``) whose hold settles (:func:`hold_spectral_radius` < 1) with one period of delay
    more than ``delay_periods``: the margin :func:`check_hold` asks for. The holds that settle are
    the ones slower than a threshold, which a doubling then a bisection find."""
    step = 0.1 * float(period_s)

    def settles(k: int) -> bool:
        return hold_spectral_radius(k * step, period_s, delay_periods + 1) < 1.0 - 1e-9

    lo, hi = 9, 10  # hi settles, lo does not (or lies below period_s)
    while not settles(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if settles(mid) else (mid, hi)
    return round(hi * step, 12)


def check_hold(config: SupervisorConfig, delay_periods: int, where: str) -> None:
    """ConfigError (``supervisor.hold_time_constant_s``) unless the stop's hold settles with
    ``delay_periods`` + 1 supervisor periods of delay (``where``: what sets the delay)."""
    from iras_drake.errors import ConfigError

    tc, t = config.hold_time_constant_s, config.period_s
    r = hold_spectral_radius(tc, t, delay_periods + 1)
    if r >= 1.0 - 1e-9:
        raise ConfigError(
            f"the arms' hold (a PD of natural frequency 1/{tc:g} s, every {t * 1e3:g} ms) does not settle "
            f"{delay_periods + 1} periods late ({where}, and one for margin; spectral radius {r:.3f}): "
            f"at least {stable_hold_time_constant(t, delay_periods):.4g} s",
            field="supervisor.hold_time_constant_s", value=tc)


class SupervisorLaw:
    """The supervisor of the module docstring; ``mode`` ``active`` or ``passive``."""

    def __init__(self, config: SupervisorConfig | None = None, mode: Literal["active", "passive"] = "passive",
                 lower=None, upper=None, dt: float | None = None, default_inertia=None):
        self.config = cfg = config or SupervisorConfig()
        if mode not in ("active", "passive"):
            raise ValueError(f"supervisor mode = {mode!r}: must be 'active' or 'passive'")
        self.mode = mode
        self.lower = np.asarray(JOINT_LOWER if lower is None else lower, dtype=float)
        self.upper = np.asarray(JOINT_UPPER if upper is None else upper, dtype=float)
        self.dt = float(dt if dt is not None else cfg.period_s)
        self.max_effort = _ten(cfg.max_effort)
        self.max_velocity = _ten(cfg.max_velocity)
        self.wall_width = _ten(cfg.wall_width)
        self.wall_k = _ten(cfg.wall_stiffness)
        self.wall_c = _ten(cfg.wall_damping)
        self.rest_speed = _ten(cfg.rest_speed)
        self.default_inertia = (np.full(N_JOINTS, 0.05) if default_inertia is None
                                else np.asarray(default_inertia, dtype=float))
        self._wall_lo = self.lower + self.wall_width
        self._wall_hi = self.upper - self.wall_width
        margin = cfg.soft_limit_fraction * (self.upper - self.lower)
        self.soft_lower = self.lower + margin
        self.soft_upper = self.upper - margin
        if cfg.grasp_closed_is_rest:  # jaws closed is where a grasper rests, not a runaway
            g = np.arange(N_ARM_JOINTS - 1, N_JOINTS, N_ARM_JOINTS)
            self.soft_lower[g] = self.lower[g] - margin[g]
        self.fault_speed = cfg.fault_speed_factor * self.max_velocity
        self._fast_v = np.minimum(self.max_velocity, self.fault_speed)
        self._neg_max_effort = -self.max_effort
        # the fast path's limits, one row each (:func:`_clear_kernel`)
        self._limits = np.vstack([self._fast_v, self.soft_lower, self.soft_upper, self._wall_lo,
                                  self._wall_hi, self.wall_k, self.wall_c, self._neg_max_effort,
                                  self.max_effort])
        self.faults: list[str] = []
        self.reset()

    def reset(self) -> None:
        """No history: arms running, nothing latched."""
        self._q = None
        self._v = np.zeros(N_JOINTS)
        self._bias = np.zeros(N_JOINTS)
        self._holding = np.zeros(2, dtype=bool)
        self._q_hold = np.zeros(N_JOINTS)
        self._brake_t = np.zeros(2)
        self._latched = np.zeros(2, dtype=bool)
        self.flags = np.zeros(len(FLAG_NAMES))
        self.faults = []

    def clear_fault(self) -> None:
        """Release a latched limit fault (an operator's acknowledgement); the arms run again."""
        self._latched[:] = False

    @property
    def limit_fault(self) -> np.ndarray:
        """Per arm: a latched travel/speed fault holds it (2,) bool."""
        return self._latched.copy()

    def _report(self, text: str) -> None:
        if text not in self.faults and len(self.faults) < _MAX_FAULT_REPORTS:
            self.faults.append(text)

    STATE_SIZE = 1 + 10 + 10 + 10 + 2 + 10 + 2 + 2

    def get_state(self) -> np.ndarray:
        """``[init, q_last, v_last, bias_last, holding (2), q_hold, braking time (2), latched (2)]`` (47,)."""
        q = np.zeros(N_JOINTS) if self._q is None else self._q
        return np.concatenate([[0.0 if self._q is None else 1.0], q, self._v, self._bias,
                               self._holding.astype(float), self._q_hold, self._brake_t,
                               self._latched.astype(float)])

    def set_state(self, x) -> None:
        """Restore :meth:`get_state`'s vector."""
        x = np.array(x, dtype=float)  # one copy; the fields are views of it
        self._q = x[1:11] if x[0] > 0.5 else None
        self._v = x[11:21]
        self._bias = x[21:31]
        self._holding = x[31:33] > 0.5
        self._q_hold = x[33:43]
        self._brake_t = x[43:45]
        self._latched = x[45:47] > 0.5

    def step(self, command, q, v, presence=(1.0, 1.0), estop=0.0, bias=None, inertia=None,
             health=None) -> np.ndarray:
        """Safe actuation (10,), N*m / N; also sets :attr:`flags`. ``inertia``: the mass-matrix
        diagonal (10,) for braking, or a function returning it (called only when needed).
        ``health``: monitored values (any length; non-finite or > 0.5 is a fault), or None."""
        if health is None or _healthy(health):  # the common case, outside errstate (it costs)
            fast = self._fast(command, q, v, presence, estop, bias)
            if fast is not None:
                return fast
        with np.errstate(all="ignore"):  # overflow of absurd inputs is caught below, not warned
            if health is not None:
                h = np.asarray(health, dtype=float)
                if h.size and not (np.isfinite(h).all() and (h <= 0.5).all()):
                    self._report("a monitored model/estimator output is non-finite or faulted "
                                 f"({h.ravel()[:4].tolist()})")
                    estop, health = 1.0, True
                else:
                    health = None
            out = self._step(command, q, v, presence, estop, bias, inertia)
            if health is not None:
                self.flags[0] = 1.0
                self.flags[1] = 0.0  # not an operator's e-stop
            return out

    def _fast(self, command, q, v, presence, estop, bias):
        """The common case in a few array operations: all finite, hands on, no e-stop, nothing
        held, latched or braking, inside the soft limits and below the speed limits (a soft
        wall's force is added as the full law adds it). The tests and the output are
        :meth:`_clear_into`'s, shared with :meth:`fast_into`.
        """
        if self._q is None or bias is None:
            return None
        hold, latched, brake = self._holding, self._latched, self._brake_t
        if hold[0] or hold[1] or latched[0] or latched[1] or brake[0] or brake[1]:
            return None
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        b = np.asarray(bias, dtype=float)
        out, flags = np.empty(N_JOINTS), np.empty(len(FLAG_NAMES))
        if not self._clear_into(np.asarray(command, dtype=float), q, v, b,
                                np.asarray(presence, dtype=float), estop, out, flags):
            return None
        self._q, self._v, self._bias = q.copy(), v.copy(), b.copy()
        self.flags = flags
        return out

    def fast_into(self, x, command, q, v, presence, estop, bias, health, out, flags) -> bool:
        """:meth:`step` for the all-clear case, on the state vector ``x`` of :meth:`get_state`
        (47,) in place, with no allocation (a per-step adapter's form): when ``x`` holds nothing
        (initialised, no hold, latch or braking), ``health`` is None or healthy and
        :meth:`_clear_into` passes, it writes the safe actuation into ``out`` (10,), the flags
        into ``flags`` (10,), the last samples into ``x`` and returns True: exactly what
        ``set_state(x); out = step(...); flags = self.flags; x = get_state()`` gives. Otherwise
        it writes nothing and returns False (then take that full route). The law object's own
        memory is not touched."""
        if not (x[0] > 0.5) or x[31] > 0.5 or x[32] > 0.5 or x[45] > 0.5 or x[46] > 0.5 \
                or x[43] != 0.0 or x[44] != 0.0 or bias is None:
            return False
        if health is not None and not _healthy(health):
            return False
        if not self._clear_into(command, q, v, bias, presence, estop, out, flags):
            return False
        n = N_JOINTS
        x[1 : 1 + n] = q
        x[1 + n : 1 + 2 * n] = v
        x[1 + 2 * n : 1 + 3 * n] = bias
        return True

    def _clear_into(self, c, q, v, b, p, estop, out, flags) -> bool:
        """The all-clear test of the fast path and its output, into ``out`` and ``flags``: False
        (nothing written) unless every entry is finite, both hands on,
        no e-stop, every joint inside its soft limits and below its speed limits.

        Written for a per-step callback: one compiled kernel (:func:`_clear_kernel`), with
        every test phrased so that a NaN fails it ("inside the range", not "outside"), so a
        non-finite q or v leaves the fast path through the range tests, a non-finite command or
        bias through the finiteness tests; nothing it computes can overflow, so :meth:`step`
        runs it outside ``errstate``.
        """
        n = (N_JOINTS,)
        if c.shape != n or q.shape != n or v.shape != n or b.shape != n or p.shape != (2,):
            return False
        return _clear_kernel(c, q, v, b, p, float(estop), self._limits, out, flags)

    def _step(self, command, q, v, presence, estop, bias, inertia) -> np.ndarray:
        fast = self._fast(command, q, v, presence, estop, bias)
        if fast is not None:
            return fast
        if callable(inertia):  # computed only off the fast path (it costs a mass matrix)
            inertia = inertia()
        cfg = self.config
        flags = np.zeros(len(FLAG_NAMES))
        command = np.broadcast_to(np.asarray(command, dtype=float), (N_JOINTS,))
        q = np.broadcast_to(np.asarray(q, dtype=float), (N_JOINTS,))
        v = np.broadcast_to(np.asarray(v, dtype=float), (N_JOINTS,))
        presence = np.broadcast_to(np.asarray(presence, dtype=float), (2,))
        bias_in = np.zeros(N_JOINTS) if bias is None else np.broadcast_to(
            np.asarray(bias, float), (N_JOINTS,))
        m = self.default_inertia if inertia is None else np.broadcast_to(
            np.asarray(inertia, float), (N_JOINTS,))
        estop = float(estop)

        cmd_bad = ~np.isfinite(command)
        state_bad = ~(np.isfinite(q) & np.isfinite(v))
        pres_bad = ~np.isfinite(presence)
        bias_bad = ~np.isfinite(bias_in)
        fault = bool(cmd_bad.any() or state_bad.any() or pres_bad.any() or not np.isfinite(estop)
                     or bias_bad.any() or not np.all(np.isfinite(m)))
        if fault:
            kinds = (("actuation command", cmd_bad.any()), ("measured state", state_bad.any()),
                     ("presence", pres_bad.any()), ("estop", not np.isfinite(estop)),
                     ("gravity hold", bias_bad.any()), ("inertia", not np.all(np.isfinite(m))))
            parts = [n for n, bad in kinds if bad]
            self._report(f"non-finite {', '.join(parts)}")
        if self._q is None:
            self._q = np.where(state_bad, 0.5 * (self.lower + self.upper), q)
        q_use = np.where(state_bad, self._q, q)
        v_use = np.where(state_bad, self._v, v)
        self._q, self._v = q_use.copy(), v_use.copy()
        bias_use = np.where(bias_bad, self._bias, bias_in)
        self._bias = bias_use.copy()
        m = np.where(np.isfinite(m) & (m > 0), m, self.default_inertia)

        e_stop = (not np.isfinite(estop)) or estop > 0.5
        present = np.where(pres_bad, False, presence > 0.5)
        out = np.where(cmd_bad, 0.0, command).astype(float)
        tc = cfg.hold_time_constant_s
        w = 1.0 / tc
        beyond = (q_use < self.soft_lower) | (q_use > self.soft_upper)
        too_fast = np.abs(v_use) > self.fault_speed
        for a in range(2):
            sl = slice(a * N_ARM_JOINTS, (a + 1) * N_ARM_JOINTS)
            if not self._latched[a] and (beyond[sl].any() or too_fast[sl].any()):
                self._latched[a] = True
                self._holding[a] = False
                self._brake_t[a] = 0.0
                j = int(np.flatnonzero(beyond[sl] | too_fast[sl])[0]) + a * N_ARM_JOINTS
                what = (f"position {q_use[j]:.4g} outside its soft limits [{self.soft_lower[j]:.4g}, "
                        f"{self.soft_upper[j]:.4g}]" if beyond[j]
                        else f"speed {v_use[j]:.4g} above {self.fault_speed[j]:.4g}")
                self._report(f"joint {j}: {what}: the arm holds")
            latched = bool(self._latched[a])
            stop = e_stop or not present[a] or bool(cmd_bad[sl].any()) or latched
            flags[2 + a] = float(stop)
            if bool(state_bad[sl].any()):
                out[sl] = bias_use[sl]
                continue
            if not stop:
                self._holding[a] = False
                self._brake_t[a] = 0.0
                continue
            if self.mode == "passive" and not latched:
                out[sl] = bias_use[sl]
                self._holding[a] = False
                continue
            at_rest = np.all(np.abs(v_use[sl]) < self.rest_speed[sl])
            if not self._holding[a] and (at_rest or self._brake_t[a] >= cfg.brake_max_s):
                self._holding[a] = True
                self._q_hold[sl] = q_use[sl]
                if latched:  # hold inside the soft limits: pull back from the hard travel
                    self._q_hold[sl] = np.clip(q_use[sl], self.soft_lower[sl], self.soft_upper[sl])
            self._brake_t[a] += self.dt
            if self._holding[a]:
                pd = w * w * (self._q_hold[sl] - q_use[sl]) - 2.0 * w * v_use[sl]
                out[sl] = bias_use[sl] + m[sl] * pd
            else:
                out[sl] = bias_use[sl] - m[sl] * v_use[sl] / tc
            flags[4 + a] = float(self._holding[a])

        excess = np.abs(v_use) - self.max_velocity
        over = excess > 0
        if over.any():
            out = out - np.where(over, m * np.sign(v_use) * excess / cfg.overspeed_time_constant_s, 0.0)
        wall = soft_wall(q_use, v_use, self.lower, self.upper, self.wall_width, self.wall_k, self.wall_c)
        out = out + wall
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
        clipped = np.clip(out, -self.max_effort, self.max_effort)
        flags[0] = float(fault)
        flags[1] = float(e_stop)
        flags[6] = float(np.any(clipped != out))
        flags[7] = float(over.any())
        flags[8] = float(np.any(wall != 0.0))
        flags[9] = float(self._latched.any())
        if self._latched.any():
            flags[0] = 1.0
        self.flags = flags
        return clipped


__all__ = ["FLAG_NAMES", "soft_wall", "hold_spectral_radius", "stable_hold_time_constant", "check_hold",
           "SupervisorLaw"]
