"""Configuration of the haptic controllers: force control, friction compensation, haptic cue, supervisor.

These dataclasses are the scenario sections ``force_control``, ``compensation``, ``haptic_cue``,
``supervisor`` and ``friction_id``. They load strictly with :func:`iras_drake.config.from_dict`;
every range check raises :class:`~iras_drake.config.ConfigError` naming the field and the value.

Units: per-axis forces are N at each axis' contact radius (pitch/yaw: the arc radius
:data:`~iras_drake.conventions.ARC_RADIUS_M`; the radii of the other axes are those of
:func:`iras_drake.trainer.friction.default_axes`), joint torques N*m (N for translation), rates Hz or
1/s as named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from iras_drake.config import ConfigError, check, check_nonneg, check_positive
from iras_drake.trainer.friction import (
    GRASP_DEFAULT,
    PITCH_THESIS,
    ROLL_DEFAULT,
    TRANSLATION_DEFAULT,
    YAW_THESIS,
    StribeckParams,
)

#: Names of the friction compensation methods (see :mod:`iras_drake.control.friction_compensation`).
COMPENSATION_METHODS = ("none", "motion_based", "dob")


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi
    check(ok, name, value, f"must be a number in [{lo}, {hi}]")


def _check_tuple(name: str, values: tuple, lo: float, hi: float, n: int = 5) -> None:
    check(len(values) == n, name, values, f"must have {n} entries (per-arm joint order)")
    for i, v in enumerate(values):
        _check_range(f"{name}[{i}]", v, lo, hi)


@dataclass
class ForceControlConfig:
    """Passive-mode force controller (eq 3.10-3.12, Fig 3-7/3-8).

    The law is ``tau = g(q) + R (f_des + kpf e_f + kvf de_f/dt) + tau_comp`` per axis, with
    ``e_f = f_des - f_hap`` the error between the desired and the measured haptic force (N at the
    contact), ``R`` the axis radius (m). ``kpf`` (-) and ``kvf`` (s) are the products
    ``alpha k_pf`` and ``alpha k_vf`` of eq 3.11; both zero is open-loop rendering (the feedforward
    ``f_des`` of Fig 3-8 alone). ``derivative_filter_hz`` low-passes ``de_f/dt``.
    ``desired_force_n``: in the ``passive`` mode, a constant haptic output per axis (N, 10 joints).
    """

    kpf: float = 1.0
    kvf: float = 0.0
    derivative_filter_hz: float = 50.0
    gravity_compensation: bool = True
    period_s: float = 0.001
    desired_force_n: tuple[float, ...] = (0.0,) * 10

    def __post_init__(self) -> None:
        check(len(self.desired_force_n) == 10, "force_control.desired_force_n", self.desired_force_n,
              "must have 10 entries (N per axis, project joint order)")
        for i, f in enumerate(self.desired_force_n):
            _check_range(f"force_control.desired_force_n[{i}]", f, -20.0, 20.0)
        _check_range("force_control.kpf", self.kpf, 0.0, 20.0)
        _check_range("force_control.kvf", self.kvf, 0.0, 0.5)
        _check_range("force_control.derivative_filter_hz", self.derivative_filter_hz, 0.1, 5000.0)
        _check_range("force_control.period_s", self.period_s, 1e-5, 0.05)


@dataclass
class CompensationConfig:
    """Friction compensation: ``method`` one of ``none``, ``motion_based`` (thesis Fig 3-8) or ``dob``.

    ``pitch`` and ``yaw`` are the identified eq 3.17 parameters used by ``motion_based`` (defaults:
    the thesis' fits of Fig 3-12); the other axes use the trainer's documented defaults.
    ``params_file`` (JSON written by ``iras friction-id --out``) overrides ``pitch`` and ``yaw``.

    ``motion_based``: the velocity (m/s at the contact; with ``velocity_from_position`` the
    difference of the encoder positions, as a drive measures it) is low-passed at
    ``velocity_filter_hz``;
    ``sgn(v)`` becomes ``clip(v / velocity_deadband_mps, -1, 1)`` so the compensation does not
    chatter at rest.

    ``dob``: disturbance observer with a triple pole at ``observer_bandwidth_hz``; with
    ``observer_model_feedforward`` it is model-aided (eq 3.17 as known input, the observer
    estimates the rest).

    Both: the compensation per axis is bounded by ``max_compensation_n`` (N at the contact) and
    scaled by ``gain`` (0-1.5).
    """

    method: Literal["none", "motion_based", "dob"] = "dob"
    pitch: StribeckParams = PITCH_THESIS
    yaw: StribeckParams = YAW_THESIS
    roll: StribeckParams = ROLL_DEFAULT
    translation: StribeckParams = TRANSLATION_DEFAULT
    grasp: StribeckParams = GRASP_DEFAULT
    params_file: Path | None = None
    velocity_filter_hz: float = 50.0
    velocity_from_position: bool = True
    velocity_deadband_mps: float = 0.002
    observer_bandwidth_hz: float = 20.0
    observer_model_feedforward: bool = True
    max_compensation_n: float = 6.0
    gain: float = 1.0

    def __post_init__(self) -> None:
        _check_range("compensation.velocity_filter_hz", self.velocity_filter_hz, 0.1, 5000.0)
        _check_range("compensation.velocity_deadband_mps", self.velocity_deadband_mps, 1e-6, 0.05)
        _check_range("compensation.observer_bandwidth_hz", self.observer_bandwidth_hz, 0.1, 200.0)
        _check_range("compensation.max_compensation_n", self.max_compensation_n, 0.0, 20.0)
        _check_range("compensation.gain", self.gain, 0.0, 1.5)
        if self.params_file is not None and not Path(self.params_file).is_file():
            raise ConfigError(f"compensation.params_file = {str(self.params_file)!r}: file does not exist")

    def axes(self) -> tuple[StribeckParams, ...]:
        """Per-arm eq 3.17 parameters in joint order, ``params_file`` applied."""
        pitch, yaw = self.pitch, self.yaw
        if self.params_file is not None:
            from iras_drake.trainer.friction_id import load_fit_params

            fitted = load_fit_params(self.params_file)
            pitch = fitted.get("pitch", pitch)
            yaw = fitted.get("yaw", yaw)
        return (pitch, yaw, self.roll, self.translation, self.grasp)


@dataclass
class HapticCueConfig:
    """Haptic cue guidance (eq 3.13): ``f_d = phi (t_m - t_n)`` when ``|t_m - t_n| > threshold_m``.

    ``phi_n_per_m`` (N/m), ``threshold_m`` (m), the force is clipped to ``max_force_n`` (N, norm
    per arm) and its change limited to ``rate_limit_n_per_s`` (N/s). ``reference_point`` picks
    ``t_m``: ``progress`` (nearest point within ``window_s`` ahead of the last match, never
    backwards; default), ``nearest`` (nearest point of the whole path) or ``time`` (the reference
    sample at the current time). ``profile``: ``thesis`` (eq 3.13 as printed: zero inside the
    threshold, ``phi d`` outside) or ``deadband`` (``phi (|d| - threshold) d/|d|``, continuous).
    ``reference_file``: a JSON/CSV of the reference tip path; None uses the built-in demo circle
    (``circle_radius_m`` about the home pose, one turn in ``circle_period_s``).
    """

    phi_n_per_m: float = 150.0
    threshold_m: float = 0.005
    max_force_n: float = 3.0
    rate_limit_n_per_s: float = 30.0
    reference_point: Literal["progress", "nearest", "time"] = "progress"
    window_s: float = 0.5
    profile: Literal["thesis", "deadband"] = "thesis"
    reference_file: Path | None = None
    trainee_deviation_m: float = 0.015
    period_s: float = 0.001

    def __post_init__(self) -> None:
        _check_range("haptic_cue.phi_n_per_m", self.phi_n_per_m, 0.0, 5000.0)
        _check_range("haptic_cue.threshold_m", self.threshold_m, 0.0, 0.1)
        _check_range("haptic_cue.max_force_n", self.max_force_n, 0.0, 10.0)
        check_positive("haptic_cue.rate_limit_n_per_s", self.rate_limit_n_per_s)
        _check_range("haptic_cue.rate_limit_n_per_s", self.rate_limit_n_per_s, 1e-3, 1000.0)
        _check_range("haptic_cue.window_s", self.window_s, 0.0, 60.0)
        _check_range("haptic_cue.trainee_deviation_m", self.trainee_deviation_m, 0.0, 0.1)
        _check_range("haptic_cue.period_s", self.period_s, 1e-5, 0.05)
        if self.reference_file is not None and not Path(self.reference_file).is_file():
            raise ConfigError(
                f"haptic_cue.reference_file = {str(self.reference_file)!r}: file does not exist")


@dataclass
class SupervisorConfig:
    """Safety supervisor between every controller and the plant.

    Per-arm tuples in joint order (pitch, yaw, roll, translation, grasp), joint units:
    ``max_effort`` (N*m, N for translation), ``max_velocity`` (rad/s, m/s), ``wall_width``
    (rad, m: the soft wall starts this far inside each joint limit), ``wall_stiffness``
    (N*m/rad, N/m) and ``wall_damping`` (N*m*s/rad, N*s/m). ``hold_time_constant_s``: the
    deceleration time constant when the hand leaves the handle (active mode) or on e-stop;
    ``rest_speed`` (rad/s, m/s): below it the arm is at rest and its pose is held by a PD of
    natural frequency ``1 / hold_time_constant_s``; the hold engages at the latest ``brake_max_s``
    after the stop (a hand still on the handle can keep it creeping). ``overspeed_time_constant_s``:
    the braking of a joint faster than ``max_velocity``.

    Travel and speed faults (whatever the controller does): ``soft_limit_fraction`` (-, in
    [0.005, 0.2]; default 0.02 = 2 % of each joint's range inside each end) places the soft
    limits; a joint beyond one, or faster than ``fault_speed_factor`` x ``max_velocity`` (-, in
    [1, 10]), latches a fault and its arm holds, so no gain carries a joint to its hard travel.
    """

    max_effort: tuple[float, ...] = (5.0, 5.0, 0.5, 20.0, 1.0)
    max_velocity: tuple[float, ...] = (3.0, 3.0, 6.0, 0.5, 6.0)
    wall_width: tuple[float, ...] = (0.08, 0.08, 0.2, 0.01, 0.08)
    wall_stiffness: tuple[float, ...] = (20.0, 20.0, 0.5, 1000.0, 1.0)
    wall_damping: tuple[float, ...] = (0.4, 0.4, 0.005, 40.0, 0.01)
    rest_speed: tuple[float, ...] = (0.01, 0.01, 0.05, 0.001, 0.05)
    hold_time_constant_s: float = 0.005
    brake_max_s: float = 0.02
    overspeed_time_constant_s: float = 0.02
    period_s: float = 0.001
    soft_limit_fraction: float = 0.02
    fault_speed_factor: float = 2.0
    grasp_closed_is_rest: bool = True

    def __post_init__(self) -> None:
        _check_tuple("supervisor.max_effort", self.max_effort, 0.0, 100.0)
        _check_tuple("supervisor.max_velocity", self.max_velocity, 1e-3, 50.0)
        _check_tuple("supervisor.wall_width", self.wall_width, 0.0, 1.0)
        _check_tuple("supervisor.wall_stiffness", self.wall_stiffness, 0.0, 1e5)
        _check_tuple("supervisor.wall_damping", self.wall_damping, 0.0, 1e4)
        _check_tuple("supervisor.rest_speed", self.rest_speed, 1e-6, 10.0)
        _check_range("supervisor.hold_time_constant_s", self.hold_time_constant_s, 1e-4, 1.0)
        _check_range("supervisor.brake_max_s", self.brake_max_s, 0.0, 10.0)
        _check_range("supervisor.overspeed_time_constant_s", self.overspeed_time_constant_s, 1e-4, 1.0)
        _check_range("supervisor.period_s", self.period_s, 1e-5, 0.05)
        _check_range("supervisor.soft_limit_fraction", self.soft_limit_fraction, 0.005, 0.2)
        _check_range("supervisor.fault_speed_factor", self.fault_speed_factor, 1.0, 10.0)
        check(self.hold_time_constant_s >= self.period_s, "supervisor.hold_time_constant_s",
              self.hold_time_constant_s, f"must be >= period_s = {self.period_s} (stable braking)")


@dataclass
class FrictionIdConfig:
    """The friction identification experiment of 3.4.2.

    The simulated user pushes the handles against a haptic output of each level in ``levels_n``
    (N), ``repetitions`` times per level, on each axis of ``axes`` (pitch on the left arm, yaw on
    the right one, in the same runs: the arms are independent and share the friction law). The
    grip starts still, pre-loaded against the output. Repetition k is one stroke at a target speed
    spread over [``v_min_mps``, ``v_max_mps``] (m/s at the contact, jittered by ``speed_jitter``
    relative): ``ramp_s`` to reach it, then ``settle_s + steady_s`` at that pace. With
    ``record_ramp`` the whole stroke is recorded (the start of motion is where compensation
    methods differ) and the model's ``M a`` is subtracted from "measured - desired" (the arc's
    equivalent mass, about 12 kg at 60 mm, would otherwise add newtons while the handle
    accelerates); without it only the steady phase is kept. ``sample_period_s`` spaces the kept
    samples; they are binned by velocity in ``bin_width_mps``. ``methods`` are the compensation
    methods to run (``none`` is the identification run). The fit of eq 3.17 uses the samples
    faster than ``fit_v_min_mps`` and fits the Stribeck velocity too when ``fit_v_s``. ``seed``
    drives all randomness.
    """

    levels_n: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    repetitions: int = 50
    axes: tuple[str, ...] = ("pitch", "yaw")
    v_min_mps: float = 0.002
    v_max_mps: float = 0.125
    speed_jitter: float = 0.1
    ramp_s: float = 0.2
    settle_s: float = 0.0
    steady_s: float = 0.15
    sample_period_s: float = 0.01
    record_ramp: bool = True
    bin_width_mps: float = 0.005
    methods: tuple[str, ...] = COMPENSATION_METHODS
    fit_v_s: bool = True
    fit_v_min_mps: float = 0.002
    seed: int = 0

    def __post_init__(self) -> None:
        check(len(self.levels_n) > 0, "friction_id.levels_n", self.levels_n, "must not be empty")
        for i, f in enumerate(self.levels_n):
            _check_range(f"friction_id.levels_n[{i}]", f, 0.0, 20.0)
        check(isinstance(self.repetitions, int) and 1 <= self.repetitions <= 10000,
              "friction_id.repetitions", self.repetitions, "must be an integer in [1, 10000]")
        check(len(self.axes) > 0, "friction_id.axes", self.axes, "must not be empty")
        for i, a in enumerate(self.axes):
            check(a in ("pitch", "yaw"), f"friction_id.axes[{i}]", a, "must be 'pitch' or 'yaw'")
        _check_range("friction_id.v_max_mps", self.v_max_mps, 1e-3, 1.0)
        _check_range("friction_id.v_min_mps", self.v_min_mps, 0.0, self.v_max_mps)
        _check_range("friction_id.speed_jitter", self.speed_jitter, 0.0, 0.5)
        check_positive("friction_id.ramp_s", self.ramp_s)
        check_positive("friction_id.steady_s", self.steady_s)
        check_nonneg("friction_id.settle_s", self.settle_s)
        _check_range("friction_id.fit_v_min_mps", self.fit_v_min_mps, 0.0, 0.5 * self.v_max_mps)
        _check_range("friction_id.sample_period_s", self.sample_period_s, 1e-4, 1.0)
        _check_range("friction_id.bin_width_mps", self.bin_width_mps, 1e-4, self.v_max_mps)
        check(len(self.methods) > 0, "friction_id.methods", self.methods, "must not be empty")
        for i, m in enumerate(self.methods):
            check(m in COMPENSATION_METHODS, f"friction_id.methods[{i}]", m,
                  f"must be one of {list(COMPENSATION_METHODS)}")
        check("none" in self.methods, "friction_id.methods", self.methods,
              "must include 'none' (the identification run)")
        check_nonneg("friction_id.seed", self.seed)


__all__ = [
    "COMPENSATION_METHODS", "ForceControlConfig", "CompensationConfig", "HapticCueConfig",
    "SupervisorConfig", "FrictionIdConfig",
]
