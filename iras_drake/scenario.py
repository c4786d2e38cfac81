"""Scenarios: what ``build_diagram`` builds, as dataclasses loaded from YAML files in ``diagrams/``.

Every section has defaults, so an empty file is the complete-guidance replay of the built-in
trajectory. Unknown keys and wrong types are refused with the field and value named (see
:mod:`iras_drake.config`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from iras_drake.config import check, check_positive, load_yaml
from iras_drake.control.computed_torque import ComputedTorqueConfig
from iras_drake.control.config import (
    CompensationConfig,
    ForceControlConfig,
    FrictionIdConfig,
    HapticCueConfig,
    SupervisorConfig,
)
from iras_drake.operator.hand import HandConfig
from iras_drake.trainer.config import PlantConfig, SensorConfig


@dataclass
class TrajectoryConfig:
    """The reference for complete guidance.

    ``source``: ``builtin`` (the demo path of :func:`iras_drake.trainer.trajectory.builtin_trajectory`,
    ``duration_s`` long, sampled at ``rate_hz``), ``csv`` (a recorded trajectory at ``path``:
    columns time, 10 joints; s, rad, m) or ``skill_model`` (a learned model at ``path``, replayed
    by GMR over ``duration_s``).
    """

    source: Literal["builtin", "csv", "skill_model"] = "builtin"
    path: str = ""
    duration_s: float = 20.0
    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        check_positive("trajectory.duration_s", self.duration_s)
        check_positive("trajectory.rate_hz", self.rate_hz)
        if self.source != "builtin":
            check(bool(self.path), "trajectory.path", self.path, f"required for source {self.source!r}")


@dataclass
class VisualizerConfig:
    """Meshcat: ``enabled`` adds the visualizer; ``publish_period_s`` its frame period (s)."""

    enabled: bool = False
    publish_period_s: float = 1.0 / 30.0

    def __post_init__(self) -> None:
        check_positive("visualizer.publish_period_s", self.publish_period_s)


@dataclass
class LoggingConfig:
    """Signals logged during a run, sampled at ``rate_hz`` (the thesis sampled its tests at 100 Hz)."""

    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        check_positive("logging.rate_hz", self.rate_hz)


@dataclass
class Scenario:
    """One simulated experiment; see the section classes for units and defaults.

    ``mode``: ``complete_guidance`` (the active mode: the robot replays ``trajectory`` with the
    computed-torque ``controller``), ``passive`` (force control renders haptic output while the
    user operates), ``haptic_cue`` (practice with eq 3.13 cues) or ``friction_id`` (the 3.4.2
    experiment). The last three are wired by :mod:`iras_drake.systems.haptics_wiring`.
    """

    name: str = "complete_guidance"
    description: str = ""
    mode: Literal["complete_guidance", "passive", "haptic_cue", "friction_id"] = "complete_guidance"
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    controller: ComputedTorqueConfig = field(default_factory=ComputedTorqueConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    visualizer: VisualizerConfig = field(default_factory=VisualizerConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    force_control: ForceControlConfig = field(default_factory=ForceControlConfig)
    compensation: CompensationConfig = field(default_factory=CompensationConfig)
    haptic_cue: HapticCueConfig = field(default_factory=HapticCueConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    friction_id: FrictionIdConfig | None = None


def load_scenario(path: str | Path) -> Scenario:
    """A scenario from YAML; refuses unknown keys, wrong types and out-of-range values."""
    return load_yaml(Scenario, path)


def scenarios_dir() -> Path:
    """``diagrams/`` of the checkout."""
    from iras_drake.conventions import repo_root

    return repo_root() / "diagrams"
