"""Friction compensation for haptic rendering (thesis 3.3, Fig 3-8), two methods behind one interface.

Every compensator maps one control period's measurements to a compensation force per axis (N at the
contact, 10 joints, project order) that the force controller adds to the rendered force, so that
the user feels ``f_des`` instead of ``f_des + friction``:

* :class:`MotionBasedCompensator` -- the thesis' motion-based cancellation (ref [121] of the
  thesis; Fig 3-8): eq 3.17 with the identified parameters, evaluated at the measured (filtered)
  velocity. It needs a velocity before it can compensate, so it always lags the friction (3.4.2).
* :class:`DisturbanceObserverCompensator` (``"dob"``) -- a friction/disturbance observer that does
  not wait for velocity: per joint a third-order Luenberger observer with states (q, v, d) on the
  encoder position, with the applied actuation, the measured hand force (force sensor) and the
  model gravity as known inputs and the lumped disturbance d (friction, damping, model error) as a
  random-walk state; the compensation is ``-d_hat``. The force imbalance shows up in ``d_hat``
  while the handle still sticks, before any velocity. References: K. Ohnishi, M. Shibata,
  T. Murakami, "Motion control for advanced mechatronics", IEEE/ASME Trans. Mechatronics 1(1),
  56-67, 1996 (disturbance observer); L. Le Tien, A. Albu-Schaeffer, A. De Luca, G. Hirzinger,
  "Friction observer and compensation for control of robots with joint torque measurement",
  IEEE/RSJ IROS 2008 (friction observer with force/torque sensing). Observing on the position
  instead of differentiating the encoder keeps the 0.008 deg quantisation out of the estimate.
* :class:`NoCompensation` -- zeros.

All take :class:`CompensatorInputs` and return N per axis; :func:`make_compensator` builds one from a
:class:`~iras_drake.control.config.CompensationConfig`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from iras_drake.control.config import CompensationConfig
from iras_drake.conventions import N_ARM_JOINTS
from iras_drake.fastcheck import all_finite, every
from iras_drake.jit import kernel, npmax, npmin
from iras_drake.trainer.friction import StribeckParams, stribeck_force


@dataclass
class CompensatorInputs:
    """One control period's measurements (10 joints, project order).

    ``q`` (rad, m) and ``v`` (rad/s, m/s) measured joint state; ``f_des`` desired haptic force per
    axis (N); ``tau_applied`` the generalized actuation applied from now over the coming period;
    ``tau_hand`` the hand's generalized force on the robot measured by the force sensor;
    ``tau_gravity`` the model gravity generalized force acting on the joints (N*m, N; the negative
    of the gravity compensation); ``inertia`` the diagonal of the mass matrix (kg*m^2, kg).
    """

    q: np.ndarray
    v: np.ndarray
    f_des: np.ndarray
    tau_applied: np.ndarray | None = None
    tau_hand: np.ndarray | None = None
    tau_gravity: np.ndarray | None = None
    inertia: np.ndarray | None = None


class FrictionCompensator:
    """Interface: ``reset()`` and ``step(inputs) -> compensation`` (10,, N per axis at the contact)."""

    name = "base"

    def __init__(self, radii, max_compensation_n: float = np.inf, gain: float = 1.0):
        self.radii = np.asarray(radii, dtype=float)
        self.max_compensation_n = float(max_compensation_n)
        self.gain = float(gain)

    def reset(self) -> None:
        """Forget all history."""

    def get_state(self) -> np.ndarray:
        """History as a flat vector (for a Drake discrete state)."""
        return np.zeros(0)

    def set_state(self, x) -> None:
        """Restore :meth:`get_state`'s vector."""

    def step(self, inputs: CompensatorInputs) -> np.ndarray:  # pragma: no cover - interface
        """Compensation force per axis, N."""
        raise NotImplementedError

    def step_into(self, x, out, q, v, f_des, tau_applied, tau_hand, tau_gravity, inertia, f) -> None:
        """:meth:`step` from the history vector ``x`` (:meth:`get_state`'s layout): the new history
        into ``out``, the compensation into ``f`` -- bit for bit ``set_state(x); f = step(inputs);
        out = get_state()`` without touching this compensator's own history (the per-step form
        of a Drake system: ``x`` the context's state, ``out`` the update's). The arguments are
        :class:`CompensatorInputs`' fields; ``out`` and ``f`` must not overlap ``x`` or them.

        Here through :meth:`step` itself on a private copy; the methods override it with a fast
        path (``out=`` ufuncs in :meth:`step`'s order of operations) that takes this route for a
        first sample or a non-finite value."""
        shadow = self._shadow_copy()
        shadow.set_state(x)
        f[:] = shadow.step(CompensatorInputs(q=q, v=v, f_des=f_des, tau_applied=tau_applied,
                                             tau_hand=tau_hand, tau_gravity=tau_gravity, inertia=inertia))
        if len(out):
            out[:] = shadow.get_state()

    def _shadow_copy(self) -> FrictionCompensator:
        """A private copy of this compensator (made once) for :meth:`step_into`'s plain route."""
        shadow = self.__dict__.get("_shadow")
        if shadow is None:
            self._shadow = None  # not copied along
            shadow = self._shadow = copy.deepcopy(self)
        return shadow

    def __deepcopy__(self, memo):
        new = object.__new__(type(self))
        memo[id(self)] = new
        for k, val in self.__dict__.items():
            new.__dict__[k] = None if k == "_shadow" else copy.deepcopy(val, memo)
        return new

    def _bound(self, f: np.ndarray) -> np.ndarray:
        f = self.gain * f
        if not all_finite(f):  # the rare path: a non-finite sample compensates nothing
            f = np.where(np.isfinite(f), f, 0.0)
        if self.max_compensation_n < np.inf:
            np.minimum(f, self.max_compensation_n, out=f)
            np.maximum(f, -self.max_compensation_n, out=f)
        return f

    def _bound_into(self, f) -> bool:
        """:meth:`_bound` in place (compiled); False (``f`` then undefined) where it would replace
        a non-finite value."""
        return _bound_kernel(f, self.gain, self.max_compensation_n, self.max_compensation_n < np.inf)


def _finite(x: np.ndarray) -> np.ndarray:
    """``x`` with its non-finite values at 0 (a lost sample is left out, as if it had read 0: the
    largest float that ``np.nan_to_num`` puts for inf would drive a filter or the observer to
    overflow and stay NaN), without a copy when all are finite."""
    return x if all_finite(x) else np.where(np.isfinite(x), x, 0.0)


# --- the fast paths' compiled kernels (iras_drake/jit.py): each is the numpy form's operations
# in its order on one joint at a time; numpy's exp stays a numpy call between them ---------------


@kernel
def _bound_kernel(f, gain, limit, clip) -> bool:
    """:meth:`FrictionCompensator._bound` in place; False where it would replace a non-finite value."""
    for i in range(f.shape[0]):
        y = gain * f[i]
        if not math.isfinite(y):
            return False
        if clip:
            y = npmax(npmin(y, limit), -limit)
        f[i] = y
    return True


@kernel
def _position_velocity_kernel(q, q_prev, dt, vel) -> bool:
    """The backward difference ``(q - q_prev) / dt`` into ``vel``; False where either is not finite."""
    for i in range(q.shape[0]):
        if not (math.isfinite(q[i]) and math.isfinite(q_prev[i])):
            return False
        vel[i] = (q[i] - q_prev[i]) / dt
    return True


@kernel
def _velocity_filter_kernel(v_old, vel, radii, alpha, beta, deadband, v_s, v_new, sign, arg) -> None:
    """The filtered contact velocity into ``v_new``, its regularised sign into ``sign`` and eq 3.17's
    exponent ``-(v / v_s)^2`` into ``arg``."""
    for i in range(v_new.shape[0]):
        vf = alpha * v_old[i] + beta * (vel[i] * radii[i])
        v_new[i] = vf
        sign[i] = npmax(npmin(vf / deadband, 1.0), -1.0)
        t = vf / v_s[i]
        arg[i] = -(t * t)


@kernel
def _stribeck_kernel(f_des, mu_e, a2, a1, a0, decay, sign, f) -> None:
    """Eq 3.17 along ``sign`` from the Stribeck ``decay`` (the exp of the exponent) into ``f``."""
    for i in range(f.shape[0]):
        fa = abs(f_des[i])
        fs = a2[i] * fa * fa + a1[i] * fa + a0[i]
        mf = mu_e[i] * fa
        f[i] = (mf + (fs - mf) * decay[i]) * sign[i]


@kernel
def _observer_kernel(x, q, m, tau_applied, tau_hand, tau_gravity, dt, half_dt2, l0, l1, l2, out, u) -> bool:
    """The observer's predict-correct from the history ``x`` into ``out`` (its q, v, a_d) and the
    known generalized force into ``u``; False where the inertia is not finite and positive or
    the corrected state is not finite."""
    n = q.shape[0]
    for i in range(n):
        if not (m[i] > 0.0 and math.isfinite(m[i])):
            return False
        v_hat = x[1 + n + i]
        a_hat = x[1 + 2 * n + i]
        acc = x[1 + 3 * n + i] + a_hat
        pred_q = x[1 + i] + dt * v_hat + half_dt2 * acc
        pred_v = v_hat + dt * acc
        innov = q[i] - pred_q
        nq = pred_q + l0 * innov
        nv = pred_v + l1 * innov
        na = a_hat + l2 * innov
        if not (math.isfinite(nq) and math.isfinite(nv) and math.isfinite(na)):
            return False
        out[1 + i] = nq
        out[1 + n + i] = nv
        out[1 + 2 * n + i] = na
        u[i] = 0.0 + tau_applied[i] + tau_hand[i] + tau_gravity[i]
    return True


@kernel
def _observer_output_kernel(u, f_model, has_model, radii, m, a_new, observed, u_prev, f) -> bool:
    """``u_prev = (u - R f_model) / m`` and ``f_model - m a_d observed / R`` into ``u_prev`` and
    ``f``; False where ``u_prev`` is not finite."""
    for i in range(f.shape[0]):
        ui = u[i]
        fm = 0.0
        if has_model:
            fm = f_model[i]
            ui = ui - radii[i] * fm
        up = ui / m[i]
        if not math.isfinite(up):
            return False
        u_prev[i] = up
        d = m[i] * a_new[i]
        d = d * observed[i]
        f[i] = fm - d / radii[i]
    return True


class NoCompensation(FrictionCompensator):
    """No compensation (the identification run)."""

    name = "none"

    def step(self, inputs: CompensatorInputs) -> np.ndarray:
        """Zeros."""
        return np.zeros_like(self.radii)

    def step_into(self, x, out, q, v, f_des, tau_applied, tau_hand, tau_gravity, inertia, f) -> None:
        """Zeros into ``f`` (no history)."""
        f.fill(0.0)


def _ten(axes) -> tuple[StribeckParams, ...]:
    """Five per-arm axes -> ten joints; any other count is used as given (e.g. one axis in tests)."""
    axes = tuple(axes)
    return axes + axes if len(axes) == N_ARM_JOINTS else axes


class MotionBasedCompensator(FrictionCompensator):
    """Motion-based friction cancellation (thesis Fig 3-8 with eq 3.17 and the identified parameters).

    The velocity is, with ``from_position`` (default), the backward difference of the measured
    (encoder) positions -- what a drive measures; otherwise ``inputs.v``. The contact velocity
    ``R v`` (m/s) is low-passed (first order, ``velocity_filter_hz``), and the compensation is
    ``f_ss(v_f, |f_des|)`` of eq 3.17 in the direction of motion with ``sgn(v)`` regularised to
    ``clip(v_f / deadband, -1, 1)``.
    """

    name = "motion_based"

    def __init__(self, axes, dt: float, velocity_filter_hz: float = 50.0,
                 velocity_deadband_mps: float = 0.002, from_position: bool = True, **kw):
        axes = _ten(axes)
        super().__init__([a.radius_m for a in axes], **kw)
        p = np.array([a.as_array() for a in axes])
        self.mu_e, self.a2, self.a1, self.a0, self.v_s = p.T
        self.deadband = float(velocity_deadband_mps)
        self.dt = float(dt)
        self.from_position = bool(from_position)
        self._alpha = float(np.exp(-2 * np.pi * velocity_filter_hz * dt))
        self._beta = 1.0 - self._alpha
        self._s = np.empty((3, self.radii.size))  # the fast path's scratch, not state
        self.reset()

    def reset(self) -> None:
        """Filter state to zero."""
        self._v = np.zeros_like(self.radii)
        self._q_prev = np.full_like(self.radii, np.nan)

    def get_state(self) -> np.ndarray:
        """The filtered velocity and the previous position (2n,)."""
        return np.concatenate([self._v, self._q_prev])

    def set_state(self, x) -> None:
        """Restore :meth:`get_state`'s vector."""
        x = np.asarray(x, dtype=float)
        n = self.radii.size
        self._v = x[:n].copy()
        self._q_prev = x[n:2 * n].copy()

    def step(self, inputs: CompensatorInputs) -> np.ndarray:
        """Eq 3.17 at the filtered measured velocity, N per axis, along the motion."""
        return self.step_arrays(inputs.q, inputs.v, inputs.f_des)

    def step_arrays(self, q, v, f_des) -> np.ndarray:
        """:meth:`step` on the arrays it reads (measured ``q``, ``v`` and ``f_des``, 10 each)."""
        if self.from_position:
            q = np.asarray(q, dtype=float)
            v = np.where(np.isfinite(self._q_prev) & np.isfinite(q), (q - self._q_prev) / self.dt, 0.0)
            self._q_prev = np.where(np.isfinite(q), q, self._q_prev)
        else:
            v = _finite(np.asarray(v, dtype=float))
        v_c = v * self.radii
        self._v = self._alpha * self._v + (1.0 - self._alpha) * v_c
        sign = self._v / self.deadband
        np.minimum(sign, 1.0, out=sign)
        np.maximum(sign, -1.0, out=sign)
        f = stribeck_force(self._v, f_des, self.mu_e, self.a2, self.a1, self.a0, self.v_s, sign=sign)
        return self._bound(f)

    def step_into(self, x, out, q, v, f_des, tau_applied, tau_hand, tau_gravity, inertia, f) -> None:
        """:meth:`FrictionCompensator.step_into`: the fast path when every value is finite."""
        n = self.radii.size
        vel = self._s[0]
        if self.from_position:
            ok = _position_velocity_kernel(q, x[n:2 * n], self.dt, vel)
        else:
            ok = all_finite(v)
            vel = v
        if not (ok and self._filtered_into(x[:n], out[:n], vel, f_des, f)):
            return FrictionCompensator.step_into(self, x, out, q, v, f_des, tau_applied, tau_hand,
                                                 tau_gravity, inertia, f)
        out[n:2 * n] = q if self.from_position else x[n:2 * n]
        return None

    def _filtered_into(self, v_old, v_new, vel, f_des, f) -> bool:
        """:meth:`step_arrays` after the velocity: the filtered contact velocity into ``v_new``
        (from ``v_old`` and the finite velocity ``vel``), the bounded eq 3.17 along it into ``f``;
        False where the bound would replace a non-finite value."""
        s = self._s
        _velocity_filter_kernel(v_old, vel, self.radii, self._alpha, self._beta, self.deadband, self.v_s,
                                v_new, s[1], s[2])
        np.exp(s[2], out=s[2])  # numpy's exp, as stribeck_magnitude's (iras_drake/jit.py)
        _stribeck_kernel(f_des, self.mu_e, self.a2, self.a1, self.a0, s[2], s[1], f)
        return self._bound_into(f)


def observer_gains(bandwidth_rad_s: float, dt: float) -> np.ndarray:
    """Gains ``L`` (3,) of the current-form observer on ``(q, v, a_d)`` with a triple pole ``exp(-w dt)``.

    Model (per joint, inertia-normalised): ``q+ = q + dt v + dt^2/2 (u + a_d)``, ``v+ = v + dt (u +
    a_d)``, ``a_d+ = a_d``; measurement ``q``. The error evolves as ``e+ = (A - L C A) e``; Ackermann's
    formula for the pair ``(A, C A)`` places its three eigenvalues at ``exp(-w dt)``.
    """
    a = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    c = np.array([[1.0, 0.0, 0.0]])
    ca = c @ a
    obs = np.vstack([ca, ca @ a, ca @ a @ a])
    p = np.exp(-bandwidth_rad_s * dt)
    eye = np.eye(3)
    phi = (a - p * eye) @ (a - p * eye) @ (a - p * eye)
    return (phi @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0]))).ravel()


class DisturbanceObserverCompensator(FrictionCompensator):
    """Friction/disturbance observer (``"dob"``): estimates friction from force balance, not velocity.

    Per joint, with the inertia ``m`` (diagonal of the mass matrix) and the known generalized force
    ``u = tau_applied + tau_hand + tau_gravity (- R f_model)``, the observer predicts
    ``(q, v, a_d)`` one period ahead and corrects with the measured position; ``d_hat = m a_d`` is
    the disturbance it has not been told about. ``bandwidth_hz`` sets the triple observer pole.

    With ``model`` (a :class:`MotionBasedCompensator` with the identified eq 3.17) the observer
    runs *model-aided*: the model's friction ``f_model(v)`` is a known input, the observer only
    estimates what the model misses (the friction before motion, model error, damping), and the
    compensation is ``f_model - d_hat / R`` (``d_hat`` only on the ``observed`` joints, those
    with a force measurement). The model supplies the fast part of the friction once
    the handle moves; the observer supplies the part no velocity reveals (stiction, breakaway).
    This pairing of a friction model with a disturbance observer is one of the schemes surveyed by
    B. Bona, M. Indri, "Friction compensation in robotics: an overview", IEEE CDC-ECC 2005.
    """

    name = "dob"

    def __init__(self, radii, dt: float, bandwidth_hz: float = 20.0, default_inertia=None,
                 model: MotionBasedCompensator | None = None, observed=None, **kw):
        super().__init__(radii, **kw)
        self.dt = float(dt)
        #: joints whose external force is measured; elsewhere (the grasp has no sensor) the
        #: observer would take the user's own force for a disturbance and cancel it, so it is off
        self.observed = (np.ones(len(self.radii), bool) if observed is None
                         else np.asarray(observed, dtype=bool))
        self.L = observer_gains(2 * np.pi * bandwidth_hz, self.dt)
        self._gains = tuple(float(g) for g in self.L)
        self._observed_f = self.observed.astype(float)
        self._zeros = np.zeros(len(self.radii))  # read only
        n = len(self.radii)
        self._half_dt2 = 0.5 * self.dt * self.dt
        self._s = np.empty((2, n))  # the fast path's scratch, not state
        self.model = model
        self.default_inertia = (np.full(n, 1.0) if default_inertia is None
                                else np.broadcast_to(np.asarray(default_inertia, dtype=float), (n,)).copy())
        self.reset()

    def reset(self) -> None:
        """Restart the observer at the next measurement."""
        self._x: np.ndarray | None = None  # (3, n): q, v, a_d
        self._u_prev = np.zeros_like(self.radii)
        if self.model is not None:
            self.model.reset()

    def get_state(self) -> np.ndarray:
        """``[init, q, v, a_d, u_prev (n each), model state]``."""
        n = self.radii.size
        x = np.zeros((3, n)) if self._x is None else self._x
        model = self.model.get_state() if self.model is not None else np.zeros(0)
        return np.concatenate([[0.0 if self._x is None else 1.0], x.ravel(), self._u_prev, model])

    def set_state(self, vec) -> None:
        """Restore :meth:`get_state`'s vector."""
        vec = np.asarray(vec, dtype=float)
        n = self.radii.size
        self._x = vec[1:1 + 3 * n].reshape(3, n).copy() if vec[0] > 0.5 else None
        self._u_prev = vec[1 + 3 * n:1 + 4 * n].copy()
        if self.model is not None:
            self.model.set_state(vec[1 + 4 * n:])

    def step(self, inputs: CompensatorInputs) -> np.ndarray:
        """Update on this period's position; return ``f_model - d_hat / R`` (N per axis)."""
        dt = self.dt
        q = np.asarray(inputs.q, dtype=float)
        m = self.default_inertia if inputs.inertia is None else np.asarray(inputs.inertia, dtype=float)
        if not (all_finite(m) and every(m > 0)):
            m = np.where(np.isfinite(m) & (m > 0), m, self.default_inertia)
        if self._x is None:
            self._x = np.zeros((3, len(self.radii)))
            self._x[0] = np.nan_to_num(q)
            self._x[1] = np.nan_to_num(np.asarray(inputs.v, dtype=float))
        x = self._x
        acc = self._u_prev + x[2]
        pred_q = x[0] + dt * x[1] + 0.5 * dt * dt * acc
        pred_v = x[1] + dt * acc
        pred_a = x[2]
        innov = q - pred_q
        if not all_finite(innov):
            innov = np.where(np.isfinite(q), innov, 0.0)
        l0, l1, l2 = self._gains
        x[0] = pred_q + l0 * innov
        x[1] = pred_v + l1 * innov
        x[2] = pred_a + l2 * innov
        u = self._zeros
        for term in (inputs.tau_applied, inputs.tau_hand, inputs.tau_gravity):
            if term is not None:
                u = u + _finite(np.asarray(term, dtype=float))
        if self.model is not None:  # the model sees the observer's velocity estimate
            f_model = self.model.step_arrays(inputs.q, x[1].copy(), inputs.f_des)
            u = u - self.radii * f_model
        else:
            f_model = self._zeros
        self._u_prev = u / m
        d_hat = m * x[2]
        d_hat *= self._observed_f  # 0 on the joints without a force measurement
        return self._bound(f_model - d_hat / self.radii)

    def step_into(self, x, out, q, v, f_des, tau_applied, tau_hand, tau_gravity, inertia, f) -> None:
        """:meth:`FrictionCompensator.step_into`: the fast path once started, with every input
        given and every value finite (three compiled kernels and, with the model, its own)."""
        n = self.radii.size
        model = self.model
        u, f_model = self._s
        if not (x[0] > 0.5 and inertia is not None and tau_applied is not None and tau_hand is not None
                and tau_gravity is not None and (model is None or not model.from_position)
                and _observer_kernel(x, q, inertia, tau_applied, tau_hand, tau_gravity, self.dt,
                                     self._half_dt2, *self._gains, out, u)
                and (model is None  # the model sees the observer's velocity estimate
                     or model._filtered_into(x[1 + 4 * n:1 + 5 * n], out[1 + 4 * n:1 + 5 * n],
                                             out[1 + n:1 + 2 * n], f_des, f_model))
                and _observer_output_kernel(u, f_model, model is not None, self.radii, inertia,
                                            out[1 + 2 * n:1 + 3 * n], self._observed_f,
                                            out[1 + 3 * n:1 + 4 * n], f)
                and self._bound_into(f)):
            return FrictionCompensator.step_into(self, x, out, q, v, f_des, tau_applied, tau_hand,
                                                 tau_gravity, inertia, f)
        if model is not None:
            out[1 + 5 * n:] = x[1 + 5 * n:]
        out[0] = 1.0
        return None


def make_compensator(config: CompensationConfig, dt: float, default_inertia=None) -> FrictionCompensator:
    """The compensator named by ``config.method`` with its parameters."""
    axes = _ten(config.axes())
    radii = np.array([a.radius_m for a in axes])
    kw = dict(max_compensation_n=config.max_compensation_n, gain=config.gain)
    if config.method == "none":
        return NoCompensation(radii, **kw)
    if config.method == "motion_based":
        return MotionBasedCompensator(axes, dt, config.velocity_filter_hz, config.velocity_deadband_mps,
                                      from_position=config.velocity_from_position, **kw)
    if config.method == "dob":
        model = None
        if config.observer_model_feedforward:
            model = MotionBasedCompensator(axes, dt, config.velocity_filter_hz, config.velocity_deadband_mps,
                                           from_position=False)
        observed = np.ones(len(radii), bool)
        if len(radii) == 2 * N_ARM_JOINTS:
            observed[N_ARM_JOINTS - 1::N_ARM_JOINTS] = False  # no grasp force sensor
        return DisturbanceObserverCompensator(radii, dt, config.observer_bandwidth_hz,
                                              default_inertia=default_inertia, model=model,
                                              observed=observed, **kw)
    raise ValueError(f"compensation.method = {config.method!r}: unknown")


__all__ = [
    "CompensatorInputs", "FrictionCompensator", "NoCompensation", "MotionBasedCompensator",
    "DisturbanceObserverCompensator", "observer_gains", "make_compensator",
]
