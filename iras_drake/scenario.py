"""Scenarios: what ``build_diagram`` builds, as dataclasses loaded from YAML files in ``diagrams/``.

Every section has defaults, so an empty file is the complete-guidance replay of the built-in
trajectory. Unknown keys and wrong types are refused with the field and value named (see
:mod:`iras_drake.config`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from iras_drake.budget import check_cost
from iras_drake.config import check, check_range, load_yaml
from iras_drake.control.computed_torque import ComputedTorqueConfig
from iras_drake.control.config import (
    CompensationConfig,
    ForceControlConfig,
    FrictionIdConfig,
    HapticCueConfig,
    SupervisorConfig,
)
from iras_drake.device.host import DeviceLinkConfig
from iras_drake.operator.hand import HandConfig
from iras_drake.patient.config import PatientConfig
from iras_drake.trainer.config import PlantConfig, SensorConfig
from iras_drake.view.scope import LaparoscopeConfig


@dataclass
class TrajectoryConfig:
    """The reference for complete guidance.

    ``source``: ``builtin`` (the demo path of :func:`iras_drake.trainer.trajectory.builtin_trajectory`,
    ``duration_s`` long, sampled at ``rate_hz``), ``csv`` (a recorded trajectory at ``path``:
    columns time, 10 joints; s, rad, m) or ``skill_model`` (a model folder written by
    ``iras learn`` at ``path``, replayed by GMR over ``duration_s``; ``duration_s`` <= 0 keeps the
    model's own duration).
    """

    source: Literal["builtin", "csv", "skill_model"] = "builtin"
    path: str = ""
    duration_s: float = 20.0
    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        if self.source != "skill_model":
            check_range("trajectory.duration_s", self.duration_s, 1e-3, 86400.0, "s")
        else:
            check_range("trajectory.duration_s", self.duration_s, -1.0, 86400.0, "s")
        check_cost("trajectory.rate_hz", self.rate_hz, 0.1, 1e5, "Hz")
        if self.source != "builtin":
            check(bool(self.path), "trajectory.path", self.path, f"required for source {self.source!r}")


@dataclass
class VisualizerConfig:
    """Meshcat: ``enabled`` adds the visualizer; ``publish_period_s`` its frame period (s)."""

    enabled: bool = False
    publish_period_s: float = 1.0 / 30.0

    def __post_init__(self) -> None:
        check_range("visualizer.publish_period_s", self.publish_period_s, 1e-3, 10.0, "s")


@dataclass
class LoggingConfig:
    """Signals logged during a run, sampled at ``rate_hz`` (the thesis sampled its tests at 100 Hz)."""

    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        check_cost("logging.rate_hz", self.rate_hz, 0.1, 1e5, "Hz")


@dataclass
class RecorderConfig:
    """Acquisition: record the plant at ``rate_hz`` (the thesis used 100, 14 and 8.3 Hz).

    The recorder records between ``Recorder.start(path, meta)`` and ``Recorder.stop()``; the
    session and ``iras record`` call those.
    """

    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        check_cost("recorder.rate_hz", self.rate_hz, 0.1, 1e4, "Hz")


Mode = Literal["complete_guidance", "passive", "haptic_cue", "friction_id", "training", "acquisition"]


@dataclass
class AcquisitionConfig:
    """Acquisition (mode ``acquisition``): the operator's hand drives the trainer while the recorder
    records. ``hold``: how the unpowered trainer holds its instruments against gravity --
    ``gravity_off`` (perfect gravity compensation: the plant without gravity and no actuation;
    fast) or ``passive_mode`` (the passive mode of 3.2.5: force control of eq 3.10-3.12 with zero
    desired haptic force, friction compensation and the safety supervisor)."""

    hold: Literal["gravity_off", "passive_mode"] = "gravity_off"

#: The phases of a training session (6.1.2) the training Diagram switches between.
PHASES = ("familiarisation", "guided", "practice", "test")


@dataclass
class TrainingConfig:
    """The training loop (mode ``training``): the trainer, both controllers and a phase switch.

    ``skill_model``: folder of the expert's learned model (``iras learn``), with per-subtask
    models; it is the guided replay's reference (GMR source) and gives each subtask's cue path.
    ``recognizer``: folder of the stacked HMM (the online intention estimator); with
    ``force_subtask`` >= 0 the estimator is replaced by a constant posterior on that subtask
    (to test wrong recognition). ``min_confidence``: the subtask posterior below which no cue is
    given. ``estimator_rate_hz``: the data rate the estimator runs at (thesis: 42 Hz).
    ``phase``: the phase a fresh context starts in (see :data:`PHASES`).
    """

    skill_model: str = ""
    recognizer: str = ""
    force_subtask: int = -1
    min_confidence: float = 0.6
    estimator_rate_hz: float = 42.0
    phase: Literal["familiarisation", "guided", "practice", "test"] = "practice"

    def __post_init__(self) -> None:
        check(bool(self.skill_model), "training.skill_model", self.skill_model, "a model folder is required")
        check(bool(self.recognizer) or self.force_subtask >= 0, "training.recognizer", self.recognizer,
              "required unless training.force_subtask is set")
        check(0.0 <= self.min_confidence <= 1.0, "training.min_confidence", self.min_confidence,
              "must be in [0, 1]")
        check_cost("training.estimator_rate_hz", self.estimator_rate_hz, 0.1, 1000.0, "Hz")
        check(isinstance(self.force_subtask, int) and -1 <= self.force_subtask <= 1000,
              "training.force_subtask", self.force_subtask, "must be an integer in [-1, 1000]")


@dataclass
class StationChoice:
    """Which station the Diagram drives: ``kind`` ``simulated`` (the plant, friction and sensors in
    process) or ``device`` (a trainer or ``iras device-emulator`` behind the device protocol, at
    ``device.endpoint`` with the key of ``device.key_file``; see docs/architecture.md, "Device
    interface"). With a device, ``hand.mode`` must be ``none`` and runs are paced to the wall clock."""

    kind: Literal["simulated", "device"] = "simulated"
    device: DeviceLinkConfig = field(default_factory=DeviceLinkConfig)


@dataclass
class Scenario:
    """One simulated experiment; see the section classes for units and defaults.

    ``mode``: ``complete_guidance`` (the active mode: the robot replays ``trajectory`` with the
    computed-torque ``controller``), ``passive`` (force control renders haptic output while the
    user operates), ``haptic_cue`` (practice with eq 3.13 cues) or ``friction_id`` (the 3.4.2
    experiment) -- these three are wired by :mod:`iras_drake.systems.haptics_wiring` -- or
    ``training`` (the whole loop of issue 9: both controllers behind a phase switch, the
    intention estimator, the intention-aware cue; needs the ``training`` section).
    ``patient`` (optional) adds the virtual patient; ``recorder`` (optional) the trial recorder;
    ``laparoscope`` (optional) the camera the trainee watches and its video
    (:class:`~iras_drake.view.scope.LaparoscopeConfig`).
    """

    name: str = "complete_guidance"
    description: str = ""
    mode: Mode = "complete_guidance"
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
    patient: PatientConfig | None = None
    recorder: RecorderConfig | None = None
    training: TrainingConfig | None = None
    laparoscope: LaparoscopeConfig | None = None
    acquisition: AcquisitionConfig = field(default_factory=AcquisitionConfig)
    station: StationChoice = field(default_factory=StationChoice)


def load_scenario(path: str | Path) -> Scenario:
    """A scenario from YAML; refuses unknown keys, wrong types and out-of-range values."""
    return load_yaml(Scenario, path)


def scenarios_dir() -> Path:
    """``diagrams/`` of the checkout."""
    from iras_drake.conventions import repo_root

    return repo_root() / "diagrams"
