"""Scenarios: what ``build_diagram`` builds, as dataclasses loaded from YAML files in ``diagrams/``.

Every section has defaults, so an empty file is the complete-guidance replay of the built-in
trajectory. Unknown keys and wrong types are refused with the field and value named (see
:mod:`iras_drake.config`).
"""

from __future__ import annotations

import math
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
from iras_drake.errors import ConfigError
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
class SimulatorSettings:
    """Integrator settings, handed to Drake's ``SimulatorConfig`` / ``ApplySimulatorConfig``
    (:meth:`iras_drake.diagram.BuiltDiagram.simulator`); the defaults are Drake's. The trainer's
    plant is discrete, so they matter only for continuous parts a scenario adds.
    ``target_realtime_rate`` 0 runs as fast as possible (tests and experiments)."""

    integration_scheme: str = "runge_kutta3"
    max_step_size: float = 0.1
    accuracy: float = 1e-4
    use_error_control: bool = True
    target_realtime_rate: float = 0.0
    publish_every_time_step: bool = False

    def __post_init__(self) -> None:
        check_range("simulator.max_step_size", self.max_step_size, 1e-7, 10.0, "s")
        check_range("simulator.accuracy", self.accuracy, 1e-12, 1.0, "")
        check_range("simulator.target_realtime_rate", self.target_realtime_rate, 0.0, 1e3,
                    "(0: as fast as possible)")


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


#: The phases of a training session (6.1.2) the training Diagram switches between.
PHASES = ("familiarisation", "guided", "practice", "test")


@dataclass
class CompleteGuidance:
    """Complete guidance, the active mode of 3.2.5: the robot replays ``trajectory`` with the
    computed-torque ``controller`` (eq 3.9) behind the active supervisor."""

    kind: Literal["complete_guidance"] = "complete_guidance"
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


@dataclass
class Passive:
    """The passive mode of 3.2.5: force control (eq 3.10-3.12) renders ``force_control.desired_force_n``
    with friction compensation while the user's hand follows ``trajectory``."""

    kind: Literal["passive"] = "passive"
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


@dataclass
class HapticCue:
    """Haptic cue practice (eq 3.13): the trainee strays from ``trajectory`` (the expert's path)
    by ``haptic_cue.trainee_deviation_m`` and the cue pulls them back, rendered in the passive mode."""

    kind: Literal["haptic_cue"] = "haptic_cue"
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


@dataclass
class FrictionId:
    """The friction experiment of 3.4.2 (``experiment``: levels, strokes, speeds, methods)."""

    kind: Literal["friction_id"] = "friction_id"
    experiment: FrictionIdConfig = field(default_factory=FrictionIdConfig)


@dataclass
class Acquisition:
    """Acquisition (1.2, 3.2.5): the operator's hand drives the trainer while the recorder records.
    ``hold``: how the unpowered trainer holds its instruments against gravity -- ``gravity_off``
    (perfect gravity compensation: the plant without gravity and no actuation; fast) or
    ``passive_mode`` (force control of eq 3.10-3.12 with zero desired haptic force, friction
    compensation and the safety supervisor)."""

    kind: Literal["acquisition"] = "acquisition"
    hold: Literal["gravity_off", "passive_mode"] = "gravity_off"


@dataclass
class EstimatorChoice:
    """The training loop's online intention estimator: ``kind`` ``stacked_hmm`` (the thesis'
    stacked HMM, 5.1-5.2; ``mode.recognizer`` a folder of ``StackedHMM.save``) or ``segmental``
    (the causal segmental recogniser; ``mode.recognizer`` the ``.npz`` of a model fitted with
    ``causal=True`` on the ``subtask`` labels, e.g. ``iras recognize --dataset DIR --labels subtask
    --online --out FILE``; see docs/architecture.md, "Real recordings and recognition")."""

    kind: Literal["stacked_hmm", "segmental"] = "stacked_hmm"


@dataclass
class Training:
    """The training loop (6.1.2): both controllers behind a phase switch, the online intention
    estimator and the intention-aware cue.

    ``skill_model``: folder of the expert's learned model (``iras learn``), with per-subtask
    models; it is the guided replay's reference (GMR source) and gives each subtask's cue path.
    ``recognizer``: folder of the stacked HMM (the online intention estimator); with
    ``force_subtask`` >= 0 the estimator is replaced by a constant posterior on that subtask
    (to test wrong recognition). ``min_confidence``: the subtask posterior below which no cue is
    given. ``estimator_rate_hz``: the data rate the estimator runs at (thesis: 42 Hz).
    ``phase``: the phase a fresh context starts in (see :data:`PHASES`). ``estimator``: which
    online estimator reads ``recognizer`` (:class:`EstimatorChoice`; default the stacked HMM).
    """

    kind: Literal["training"] = "training"
    skill_model: str = ""
    recognizer: str = ""
    force_subtask: int = -1
    min_confidence: float = 0.6
    estimator_rate_hz: float = 42.0
    phase: Literal["familiarisation", "guided", "practice", "test"] = "practice"
    estimator: EstimatorChoice = field(default_factory=EstimatorChoice)

    def __post_init__(self) -> None:
        check(bool(self.skill_model), "mode.skill_model", self.skill_model, "a model folder is required")
        check(bool(self.recognizer) or self.force_subtask >= 0, "mode.recognizer", self.recognizer,
              "required unless mode.force_subtask is set")
        check(0.0 <= self.min_confidence <= 1.0, "mode.min_confidence", self.min_confidence,
              "must be in [0, 1]")
        check_cost("mode.estimator_rate_hz", self.estimator_rate_hz, 0.1, 1000.0, "Hz")
        check(isinstance(self.force_subtask, int) and -1 <= self.force_subtask <= 1000,
              "mode.force_subtask", self.force_subtask, "must be an integer in [-1, 1000]")


@dataclass
class StationChoice:
    """Which station the Diagram drives: ``kind`` ``simulated`` (the plant, friction and sensors in
    process) or ``device`` (a trainer or ``iras device-emulator`` behind the device protocol, at
    ``device.endpoint`` with the key of ``device.key_file``; see docs/architecture.md, "Device
    interface"). With a device, runs are paced to the wall clock and ``hand.mode`` is ``none`` (the
    person at the handles), except against the emulator with ``device.emulated_hand`` (its stand-in
    hand plays the trainee's intent on the emulator's side of the link)."""

    kind: Literal["simulated", "device"] = "simulated"
    device: DeviceLinkConfig = field(default_factory=DeviceLinkConfig)



#: The scenario's mode: a tagged union (the ``kind`` key picks the type; ``build_diagram``
#: dispatches on the type).
Mode = CompleteGuidance | Passive | HapticCue | FrictionId | Acquisition | Training
MODES: dict[str, type] = {m.__dataclass_fields__["kind"].default: m
                          for m in (CompleteGuidance, Passive, HapticCue, FrictionId, Acquisition, Training)}
#: Sections that the old form kept at the top level and the new form keeps inside ``mode``.
OLD_MODE_SECTIONS = ("trajectory", "training", "friction_id", "acquisition")


@dataclass
class Scenario:
    """One simulated experiment; see the section classes for units and defaults.

    ``mode``: one of :data:`Mode`, written ``mode: {kind: <name>, ...its own fields}`` (e.g.
    ``mode: {kind: complete_guidance, trajectory: {source: builtin}}``); the controllers' tuning
    sections (``controller``, ``force_control``, ``compensation``, ``haptic_cue``,
    ``supervisor``) and the station, hand, patient and recorder sections are shared by the modes.
    ``patient`` (optional) adds the virtual patient; ``recorder`` (optional) the trial recorder;
    ``laparoscope`` (optional) the camera the trainee watches and its video
    (:class:`~iras_drake.view.scope.LaparoscopeConfig`); ``station`` which station the Diagram drives.
    """

    name: str = "complete_guidance"
    description: str = ""
    mode: Mode = field(default_factory=CompleteGuidance)
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    controller: ComputedTorqueConfig = field(default_factory=ComputedTorqueConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    visualizer: VisualizerConfig = field(default_factory=VisualizerConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    force_control: ForceControlConfig = field(default_factory=ForceControlConfig)
    compensation: CompensationConfig = field(default_factory=CompensationConfig)
    haptic_cue: HapticCueConfig = field(default_factory=HapticCueConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    patient: PatientConfig | None = None
    recorder: RecorderConfig | None = None
    laparoscope: LaparoscopeConfig | None = None
    station: StationChoice = field(default_factory=StationChoice)
    simulator: SimulatorSettings = field(default_factory=SimulatorSettings)

    def __post_init__(self) -> None:
        if isinstance(self.mode, str):
            raise ConfigError(old_form_message(self.mode))

    @property
    def kind(self) -> str:
        """The mode's name (``complete_guidance``, ``passive``, ...)."""
        return self.mode.kind

    @property
    def person_at_handles(self) -> bool:
        """A device with no emulated stand-in hand: a person's hands move it, and its pedal is
        theirs (the one place this is decided; the built Diagram's parts carry it)."""
        return self.station.kind == "device" and not self.station.device.emulated_hand

    def hold_delay(self) -> tuple[int, str]:
        """Supervisor periods from the state the supervisor reads to its effort acting, and what
        sets them: in process one (the plant steps once on the previous effort first); at a
        device the link's ``loop_delay_periods``, in the supervisor's periods (rounded up)."""
        if self.station.kind != "device":
            return 1, "in process: the plant steps once before an effort acts"
        link = self.station.device
        delay = math.ceil(link.loop_delay_periods * link.period_s / self.supervisor.period_s - 1e-9)
        return delay, (f"station.device.loop_delay_periods = {link.loop_delay_periods} of "
                       f"{link.period_s * 1e3:g} ms")

    @property
    def trajectory(self) -> TrajectoryConfig:
        """The mode's reference trajectory (modes that have one)."""
        if not hasattr(self.mode, "trajectory"):
            raise AttributeError(f"mode {self.kind!r} has no trajectory")
        return self.mode.trajectory

    @trajectory.setter
    def trajectory(self, value: TrajectoryConfig) -> None:
        if not hasattr(self.mode, "trajectory"):
            raise AttributeError(f"mode {self.kind!r} has no trajectory")
        self.mode.trajectory = value


def old_form_message(mode) -> str:
    """The one-line refusal of a scenario in the old form, naming the new one."""
    return (f"mode = {mode!r} is the old scenario form; write mode: {{kind: {mode}, ...}} with the "
            f"mode's own sections ({', '.join(OLD_MODE_SECTIONS)}) inside it (see diagrams/*.yaml), or run "
            "`iras scenario-upgrade FILE`")


def upgrade_scenario_dict(data: dict) -> dict:
    """An old-form scenario mapping in the new form (``mode: {kind: ..., ...}``); new-form data is
    returned unchanged."""
    mode = data.get("mode", "complete_guidance")
    if isinstance(mode, dict):
        return data
    out = {k: v for k, v in data.items() if k not in ("mode", *OLD_MODE_SECTIONS)}
    new: dict = {"kind": mode}
    if mode in ("complete_guidance", "passive", "haptic_cue") and "trajectory" in data:
        new["trajectory"] = data["trajectory"]
    if mode == "friction_id" and data.get("friction_id") is not None:
        new["experiment"] = data["friction_id"]
    if mode == "training" and data.get("training") is not None:
        new.update(data["training"])
    if mode == "acquisition" and data.get("acquisition") is not None:
        new.update(data["acquisition"])
    keys = list(data)
    first = {k: out[k] for k in keys if k in ("name", "description") and k in out}
    return {**first, "mode": new, **{k: v for k, v in out.items() if k not in first}}


def load_scenario(path: str | Path) -> Scenario:
    """A scenario from YAML; refuses the old form (naming the new one), unknown keys, wrong types
    and out-of-range values."""
    from iras_drake.config import read_yaml

    path = Path(path)
    data = read_yaml(path)  # refuses a missing, binary or malformed file, naming it
    if isinstance(data, dict) and (not isinstance(data.get("mode", {}), dict)
                                   or any(k in data for k in OLD_MODE_SECTIONS)):
        raise ConfigError(f"{path}: {old_form_message(data.get('mode', 'complete_guidance'))}")
    return load_yaml(Scenario, path)


def scenarios_dir() -> Path:
    """``diagrams/`` of the checkout."""
    from iras_drake.conventions import repo_root

    return repo_root() / "diagrams"
