"""The vectorised one-axis model of the 3.4.2 friction experiment (pure numpy).

:func:`simulate_axis` runs every stroke of every level at once on a contact-equivalent mass with
eq 3.17 friction, a hand impedance, sensor and encoder quantisation, and (optionally) a friction
compensator of :mod:`iras_drake.control.friction_compensation`; its samples feed the statistics of
:mod:`iras_drake.trainer.friction_id`. Used by the tests and as a quick check of the Drake runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iras_drake.control.friction_compensation import CompensatorInputs
from iras_drake.conventions import FORCE_RESOLUTION_N
from iras_drake.trainer.friction import StribeckParams, stribeck_force
from iras_drake.trainer.friction_id import FrictionSamples, intended_motion


@dataclass
class AxisModel:
    """One axis of the experiment at the contact: mass (kg), friction law, hand, sensors, rate.

    ``mass_kg`` the contact-equivalent inertia (joint inertia / R^2); ``hand_stiffness`` (N/m) and
    ``hand_damping`` (N*s/m) the user's grip; ``tremor_n`` rms hand force noise (N, low-passed at
    ``tremor_hz``); ``encoder_resolution_m`` and ``force_resolution_n`` the quantisation steps;
    ``band_mps`` the plant's sign regularisation; ``dt`` the control and simulation step (s).
    """

    friction: StribeckParams
    mass_kg: float = 12.0
    hand_stiffness: float = 8000.0
    hand_damping: float = 700.0
    tremor_n: float = 0.05
    tremor_hz: float = 10.0
    encoder_resolution_m: float = 8.4e-6
    force_resolution_n: float = FORCE_RESOLUTION_N
    band_mps: float = 1e-3
    dt: float = 0.001


def _quantise(x, step):
    return np.round(np.asarray(x) / step) * step if step > 0 else np.asarray(x)


def simulate_axis(model: AxisModel, levels, speeds: np.ndarray, compensator=None, ramp_s: float = 0.25,
                  settle_s: float = 0.15, steady_s: float = 0.3, sample_every: int = 10, kpf: float = 0.0,
                  record_ramp: bool = True, inertia_correction: bool = True,
                  rng: np.random.Generator | None = None) -> FrictionSamples:
    """The 3.4.2 experiment on one axis, all repetitions of all levels at once (vectorised).

    ``speeds`` (n_levels, reps) target speeds (m/s); ``compensator`` a
    :class:`~iras_drake.control.friction_compensation.FrictionCompensator` built for
    ``n_levels * reps`` axes of radius 1 (None: no compensation); ``kpf`` the force loop's
    proportional gain (0: open-loop rendering, as for identification). The robot renders
    ``-f_des`` (against the push); the hand starts holding the handle still against it (its
    spring pre-loaded by ``f_des``) and then drives it along ``+x``. Returns the samples of
    the whole stroke (``record_ramp``) or of the steady phase (after ``ramp_s + settle_s``), every
    ``sample_every`` steps; with ``inertia_correction`` the friction sample is
    ``measured - desired - m a`` (the acceleration from the simulated state, an ideal accelerometer).
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    levels = np.asarray(levels, dtype=float)
    n_l, n_r = speeds.shape
    F = np.repeat(levels, n_r)
    spd = speeds.ravel()
    n = F.size
    p = model.friction
    dt, m = model.dt, model.mass_kg
    x = np.zeros(n)
    v = np.zeros(n)
    a_tr = np.exp(-2 * np.pi * model.tremor_hz * dt)
    tremor = np.zeros(n)
    tremor_gain = model.tremor_n * np.sqrt(1 - a_tr**2)
    x_enc_prev = np.zeros(n)
    f_act = -F.copy()
    steps = int(round((ramp_s + settle_s + steady_s) / dt))
    first = 1 if record_ramp else int(round((ramp_s + settle_s) / dt))
    out_v, out_f, out_l, out_r, out_fd = [], [], [], [], []
    lvl_idx = np.repeat(np.arange(n_l), n_r)
    rep_idx = np.tile(np.arange(n_r), n_l)
    if compensator is not None:
        compensator.reset()
    for k in range(steps):
        t = k * dt
        xi, vi = intended_motion(t, spd, ramp_s)
        xi = xi + F / model.hand_stiffness  # the grip starts pre-loaded against the output
        tremor = a_tr * tremor + tremor_gain * rng.standard_normal(n)
        f_hand = model.hand_stiffness * (xi - x) + model.hand_damping * (vi - v) + tremor
        f_meas = _quantise(f_hand, model.force_resolution_n)
        x_enc = _quantise(x, model.encoder_resolution_m)
        v_enc = (x_enc - x_enc_prev) / dt
        x_enc_prev = x_enc
        # force loop on the sensor: f_hap = -f_meas, desired haptic force -F
        e = -F - (-f_meas)
        f_cmd = -F + kpf * e
        comp = np.zeros(n)
        if compensator is not None:
            comp = compensator.step(CompensatorInputs(
                q=x_enc, v=v_enc, f_des=F, tau_applied=f_act, tau_hand=f_meas,
                tau_gravity=None, inertia=np.full(n, m)))
        f_act = f_cmd + comp
        sign = np.clip(v / model.band_mps, -1.0, 1.0)
        fr = -stribeck_force(v, F, p.mu_e, p.a2, p.a1, p.a0, p.v_s, sign=sign)
        acc = (f_hand + f_act + fr) / m
        v = v + dt * acc
        x = x + dt * v
        if k >= first and (k - first) % sample_every == 0:
            out_v.append(v.copy())
            out_f.append(f_meas - F - (m * acc if inertia_correction else 0.0))
            out_fd.append(F.copy())
            out_l.append(lvl_idx)
            out_r.append(rep_idx)
    return FrictionSamples(np.concatenate(out_v), np.concatenate(out_fd), np.concatenate(out_f),
                           np.concatenate(out_l), np.concatenate(out_r))


# --- statistics -------------------------------------------------------------------------------
