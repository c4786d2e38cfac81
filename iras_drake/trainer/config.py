"""Configuration of the trainer plant, its friction and its sensors (dataclasses, YAML sections)."""

from __future__ import annotations

from dataclasses import dataclass, field

from iras_drake.budget import check_cost
from iras_drake.config import check, check_range
from iras_drake.trainer.friction import StribeckParams, default_axes


@dataclass
class FrictionAxis:
    """Eq 3.17 parameters of one axis (see :class:`iras_drake.trainer.friction.StribeckParams`)."""

    mu_e: float
    a2: float
    a1: float
    a0: float
    v_s: float = 0.02
    radius_m: float = 0.06

    def params(self) -> StribeckParams:
        """As :class:`StribeckParams` (validates the values)."""
        return StribeckParams(self.mu_e, self.a2, self.a1, self.a0, self.v_s, self.radius_m)


def _default_axes() -> dict[str, FrictionAxis]:
    names = ("pitch", "yaw", "roll", "translation", "grasp")
    return {n: FrictionAxis(p.mu_e, p.a2, p.a1, p.a0, p.v_s, p.radius_m)
            for n, p in zip(names, default_axes(), strict=True)}


@dataclass
class FrictionConfig:
    """Plant friction (eq 3.17). ``axes`` per joint name; ``enabled`` false removes it.

    ``f_des_max_n`` is the largest haptic output the sign band is made stable for (N).
    """

    enabled: bool = True
    axes: dict[str, FrictionAxis] = field(default_factory=_default_axes)
    f_des_max_n: float = 7.0

    def __post_init__(self) -> None:
        known = {"pitch", "yaw", "roll", "translation", "grasp"}
        for k in self.axes:
            check(k in known, "friction.axes", k, f"unknown axis; known: {sorted(known)}")
        full = _default_axes()
        full.update(self.axes)
        self.axes = full
        for n, a in self.axes.items():
            try:
                a.params()
            except ValueError as exc:
                raise type(exc)(f"friction.axes.{n}.{exc}") from None
        check_range("friction.f_des_max_n", self.f_des_max_n, 1e-3, 50.0, "N")

    def per_arm(self) -> tuple[StribeckParams, ...]:
        """The five axes in joint order."""
        return tuple(self.axes[n].params() for n in ("pitch", "yaw", "roll", "translation", "grasp"))


@dataclass
class PlantConfig:
    """The trainer plant: URDF, time step (s) of the discrete MultibodyPlant, gravity, friction."""

    urdf: str = ""  # empty: the shipped models/urdf/iras_trainer.urdf
    time_step_s: float = 0.001
    gravity: bool = True
    friction: FrictionConfig = field(default_factory=FrictionConfig)

    def __post_init__(self) -> None:
        # 10 us .. 10 ms: finer steps cost minutes per simulated second, coarser ones are unstable
        check_cost("plant.time_step_s", self.time_step_s, 1e-5, 0.01, "s")


@dataclass
class SensorConfig:
    """Encoders (Table 3-1) and handle force sensors (3.2.4).

    ``encoder_quantisation``: round positions to the actuator resolution. ``force_noise_std_n``
    and ``torque_noise_std_nm``: Gaussian noise of the Nano17 (N, N*m). ``seed`` makes the noise
    repeatable.
    """

    encoder_quantisation: bool = True
    force_noise_std_n: float = 0.0125
    torque_noise_std_nm: float = 0.0625e-3
    seed: int = 0

    def __post_init__(self) -> None:
        check_range("sensors.force_noise_std_n", self.force_noise_std_n, 0.0, 10.0, "N")
        check_range("sensors.torque_noise_std_nm", self.torque_noise_std_nm, 0.0, 1.0, "N*m")
        check(isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**63,
              "sensors.seed", self.seed, "must be an integer in [0, 2**63)")
