"""``build_diagram(scenario)``: the one place where the trainer's Diagram is wired.

Complete guidance (the thesis' active mode, 3.2.5)::

    reference (trajectory source) --desired_state, desired_acceleration--> controller
    trainer plant --state--> encoders --measured_state--> controller --actuation--> plant
    plant --state--> friction (eq 3.17) --friction_force--+
    plant --state--> hand --hand_force--------------------+--> plant generalized force
                     hand --hand_wrench--> force sensors --handle_wrench
    loggers (state, desired_state, actuation, handle_wrench) at logging.rate_hz; Meshcat optional

Every system and port is named; :class:`BuiltDiagram` holds the handles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, LogVectorOutput

from iras_drake.conventions import N_JOINTS
from iras_drake.scenario import Scenario
from iras_drake.systems.computed_torque import ComputedTorqueController
from iras_drake.systems.encoder import Encoders
from iras_drake.systems.force_sensor import ForceSensors, noise_vector
from iras_drake.systems.hand import SimulatedHand
from iras_drake.systems.trainer_plant import add_trainer_plant
from iras_drake.trainer.friction import JointFriction
from iras_drake.trainer.trajectory import JointTrajectory, builtin_trajectory, load_trajectory_csv


@dataclass
class BuiltDiagram:
    """The built Diagram and handles to its parts (systems by name, loggers by signal name)."""

    diagram: Diagram
    scenario: Scenario
    plant: object
    scene_graph: object
    systems: dict[str, object]
    loggers: dict[str, object]
    trajectory: JointTrajectory | None = None
    meshcat: Meshcat | None = None
    visualizer: object | None = None
    extra: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """How long a run lasts by default (the reference's duration), s."""
        if self.trajectory is not None:
            return self.trajectory.duration_s
        return self.scenario.trajectory.duration_s

    def initial_q(self) -> np.ndarray:
        """Start configuration (project order): the reference's first sample."""
        if self.trajectory is not None:
            return self.trajectory.q[0].copy()
        src = self.systems.get("reference")
        return np.asarray(src.initial_positions()) if hasattr(src, "initial_positions") else np.zeros(10)

    def create_context(self):
        """A fresh root context with the plant at rest at the reference's start."""
        ctx = self.diagram.CreateDefaultContext()
        plant_ctx = self.plant.GetMyMutableContextFromRoot(ctx)
        perm = self.extra["permutation"]
        self.plant.SetPositions(plant_ctx, perm.T @ self.initial_q())
        self.plant.SetVelocities(plant_ctx, np.zeros(N_JOINTS))
        return ctx

    def simulate(self, duration_s: float | None = None, context=None) -> Simulator:
        """Run from a fresh context (or ``context``) for ``duration_s`` (default: the reference)."""
        ctx = context if context is not None else self.create_context()
        sim = Simulator(self.diagram, ctx)
        sim.Initialize()
        sim.AdvanceTo(self.duration_s if duration_s is None else duration_s)
        return sim


def _reference(scenario: Scenario) -> JointTrajectory:
    tr = scenario.trajectory
    if tr.source == "builtin":
        return builtin_trajectory(tr.duration_s, tr.rate_hz)
    if tr.source == "csv":
        return load_trajectory_csv(tr.path)
    raise NotImplementedError(f"trajectory.source = {tr.source!r} is not available yet")


def add_trajectory_source(builder: DiagramBuilder, traj: JointTrajectory):
    """A C++ TrajectorySource of a C2 cubic spline through the samples (zero end velocities),
    with a Demultiplexer into ``desired_state`` (20) and ``desired_acceleration`` (10) outputs."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        traj.t, traj.q.T, np.zeros(N_JOINTS), np.zeros(N_JOINTS))
    src = builder.AddNamedSystem("reference", TrajectorySource(spline, output_derivative_order=2))
    demux = builder.AddNamedSystem("reference_split", Demultiplexer([2 * N_JOINTS, N_JOINTS]))
    builder.Connect(src.get_output_port(), demux.get_input_port())
    return src, demux.get_output_port(0), demux.get_output_port(1)


@dataclass
class CommonParts:
    """What every mode shares, handed to the mode's wiring function.

    ``trainer``: plant handles (``trainer.state`` 20, ``trainer.actuation`` 10 -- the wiring must
    connect it -- and ``trainer.friction`` with its ``haptic_force_desired`` input);
    ``encoders`` (output ``measured_state``), ``force_sensors`` (output ``handle_wrench`` 12),
    ``hand`` (None when ``hand.mode`` is ``none``; in the ``intent`` mode its ``intended_state``
    input is left for the wiring to connect), and ``systems`` (by name) to add to.
    """

    trainer: object
    encoders: Encoders
    force_sensors: ForceSensors
    hand: SimulatedHand | None
    systems: dict[str, object]


def _wire_complete_guidance(builder: DiagramBuilder, common: CommonParts, scenario: Scenario) -> dict:
    traj = _reference(scenario)
    src, desired_state, desired_acc = add_trajectory_source(builder, traj)
    ctrl_cfg = scenario.controller
    trainer = common.trainer
    est = JointFriction(tuple(p.scaled(ctrl_cfg.friction_scale) for p in scenario.plant.friction.per_arm()))
    if trainer.friction is not None:
        est.bands = trainer.friction.law.bands
    ctrl = builder.AddNamedSystem("controller", ComputedTorqueController(trainer.urdf, ctrl_cfg, est))
    builder.Connect(common.encoders.GetOutputPort("measured_state"), ctrl.GetInputPort("measured_state"))
    builder.Connect(desired_state, ctrl.GetInputPort("desired_state"))
    builder.Connect(desired_acc, ctrl.GetInputPort("desired_acceleration"))
    builder.Connect(ctrl.GetOutputPort("actuation"), trainer.actuation)
    if common.hand is not None and scenario.hand.mode == "intent":
        builder.Connect(desired_state, common.hand.GetInputPort("intended_state"))
    return {
        "trajectory": traj,
        "systems": {"reference": src, "controller": ctrl},
        "log": {"desired_state": desired_state, "actuation": ctrl.GetOutputPort("actuation")},
    }


def build_diagram(scenario: Scenario, meshcat: Meshcat | None = None) -> BuiltDiagram:
    """Wire the scenario's Diagram. ``meshcat``: draw into this Meshcat (implies the visualizer).

    The plant, friction, encoders, force sensors, hand, loggers and visualizer are common; the
    controllers depend on ``scenario.mode`` (complete guidance here; the haptic modes in
    :func:`iras_drake.systems.haptics_wiring.wire_haptics`, which returns a dict with optional
    ``systems``, ``log`` (name -> output port), ``haptic_force_desired`` (output port for the
    friction law's f_des) and ``trajectory``). Bad input (a trajectory outside the joint limits, a
    missing URDF, ...) raises before anything is simulated.
    """
    builder = DiagramBuilder()
    systems: dict[str, object] = {}
    has_hand = scenario.hand.mode != "none"
    trainer = add_trainer_plant(builder, scenario.plant, n_force_inputs=1 if has_hand else 0)
    systems["plant"] = trainer.plant
    if trainer.friction is not None:
        systems["friction"] = trainer.friction

    enc = builder.AddNamedSystem("encoders", Encoders(scenario.sensors.encoder_quantisation))
    builder.Connect(trainer.state, enc.get_input_port())
    sensor_cfg = scenario.sensors
    sensors = builder.AddNamedSystem("force_sensors", ForceSensors(
        scenario.controller.rate_hz,
        noise_vector(sensor_cfg.force_noise_std_n, sensor_cfg.torque_noise_std_nm), sensor_cfg.seed))
    systems.update(encoders=enc, force_sensors=sensors)
    hand = None
    if has_hand:
        hand = builder.AddNamedSystem("hand", SimulatedHand(scenario.hand))
        builder.Connect(trainer.state, hand.GetInputPort("state"))
        builder.Connect(hand.GetOutputPort("hand_force"), trainer.generalized_force_inputs[0])
        builder.Connect(hand.GetOutputPort("hand_wrench"), sensors.GetInputPort("wrench"))
        systems["hand"] = hand
    else:
        none = builder.AddNamedSystem("no_hand_wrench", ConstantVectorSource(np.zeros(12)))
        builder.Connect(none.get_output_port(), sensors.GetInputPort("wrench"))

    common = CommonParts(trainer, enc, sensors, hand, systems)
    if scenario.mode == "complete_guidance":
        wired = _wire_complete_guidance(builder, common, scenario)
    else:
        from iras_drake.systems.haptics_wiring import wire_haptics

        wired = wire_haptics(builder, common, scenario)
    systems.update(wired.get("systems", {}))
    if trainer.friction is not None:
        f_des = wired.get("haptic_force_desired")
        if f_des is None:
            zero = builder.AddNamedSystem("no_haptic_output", ConstantVectorSource(np.zeros(N_JOINTS)))
            f_des = zero.get_output_port()
        builder.Connect(f_des, trainer.friction.GetInputPort("haptic_force_desired"))

    period = 1.0 / scenario.logging.rate_hz
    log_ports = {"state": trainer.state, "handle_wrench": sensors.GetOutputPort("handle_wrench")}
    log_ports.update(wired.get("log", {}))
    loggers = {}
    for name, port in log_ports.items():
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"log_{name}")

    visualizer = None
    if meshcat is not None or scenario.visualizer.enabled:
        if meshcat is None:
            meshcat = Meshcat()
        params = MeshcatVisualizerParams()
        params.publish_period = scenario.visualizer.publish_period_s
        visualizer = MeshcatVisualizer.AddToBuilder(builder, trainer.scene_graph, meshcat, params)

    diagram = builder.Build()
    diagram.set_name(scenario.name)
    return BuiltDiagram(diagram, scenario, trainer.plant, trainer.scene_graph, systems, loggers,
                        wired.get("trajectory"), meshcat, visualizer, {"permutation": trainer.permutation})
