"""``build_diagram(scenario)``: the one place where the trainer's Diagram is wired.

Common to every mode::

    trainer plant --state--> encoders --measured_state--> (controllers, supervisors)
    plant --state--> friction (eq 3.17) --friction_force-------+
    plant --state--> hand --hand_force-------------------------+--> plant generalized force
    plant --state--> patient (optional) --tissue_force --------+
                     hand --hand_wrench--> force sensors --handle_wrench
    recorder (optional), loggers at logging.rate_hz, Meshcat (optional)

Complete guidance (the thesis' active mode, 3.2.5)::

    reference --desired_state, desired_acceleration--> computed torque --> supervisor --> plant

The haptic modes (passive, haptic_cue, friction_id) are wired by
:func:`iras_drake.systems.haptics_wiring.wire_haptics`; the training loop (issue 9) by
:func:`_wire_training`: both controllers behind a phase switch (:func:`set_phase`). Every system
and port is named; :class:`BuiltDiagram` holds the handles.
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
        src = self.systems.get("reference")  # a GMR source (skill model) knows its own start
        return np.asarray(src.initial_state())[:N_JOINTS] if hasattr(src, "initial_state") else np.zeros(10)

    def create_context(self):
        """A fresh root context with the plant at rest at the reference's start."""
        ctx = self.diagram.CreateDefaultContext()
        plant_ctx = self.plant.GetMyMutableContextFromRoot(ctx)
        perm = self.extra["permutation"]
        self.plant.SetPositions(plant_ctx, perm.T @ self.initial_q())
        self.plant.SetVelocities(plant_ctx, np.zeros(N_JOINTS))
        if "switches" in self.extra:  # a training Diagram starts in its scenario's phase
            set_phase(self, ctx, self.scenario.training.phase)
        return ctx

    def simulate(self, duration_s: float | None = None, context=None) -> Simulator:
        """Run from a fresh context (or ``context``) for ``duration_s`` (default: the reference)."""
        ctx = context if context is not None else self.create_context()
        sim = Simulator(self.diagram, ctx)
        sim.Initialize()
        sim.AdvanceTo(self.duration_s if duration_s is None else duration_s)
        return sim


def _reference(scenario: Scenario) -> JointTrajectory:
    """The reference as samples (the skill model's GMR is sampled at ``trajectory.rate_hz``)."""
    tr = scenario.trajectory
    if tr.source == "builtin":
        return builtin_trajectory(tr.duration_s, tr.rate_hz)
    if tr.source == "csv":
        return load_trajectory_csv(tr.path)

    from iras_drake.conventions import resolve_path
    from iras_drake.learning.pipeline import SkillModel
    from iras_drake.learning.trajectory import GmrTrajectory
    from iras_drake.trainer.trajectory import validate_trajectory

    path = resolve_path(tr.path)
    if not path.exists():
        raise FileNotFoundError(f"trajectory.path = {tr.path!r}: no skill model there")
    gmr = GmrTrajectory(SkillModel.load(path), tr.duration_s if tr.duration_s > 0 else None)
    t = np.arange(0.0, gmr.duration_s + 0.5 / tr.rate_hz, 1.0 / tr.rate_hz)
    q = np.array([gmr.evaluate(min(ti, gmr.duration_s))[0] for ti in t])
    return validate_trajectory(t, q, f"skill model {tr.path}")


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
    patient: object | None = None  # PatientHandles (iras_drake.systems.patient_wiring), if any


def _friction_estimate(scenario: Scenario, trainer) -> JointFriction:
    """The computed-torque controller's friction model: eq 3.17 scaled by ``controller.friction_scale``
    (a mis-identified model), with the plant's sign bands."""
    scale = scenario.controller.friction_scale
    est = JointFriction(tuple(p.scaled(scale) for p in scenario.plant.friction.per_arm()))
    if trainer.friction is not None:
        est.bands = trainer.friction.law.bands
    return est


def _wire_complete_guidance(builder: DiagramBuilder, common: CommonParts, scenario: Scenario) -> dict:
    traj = _reference(scenario)
    src, desired_state, desired_acc = add_trajectory_source(builder, traj)
    trainer = common.trainer
    ctrl = builder.AddNamedSystem("controller", ComputedTorqueController(
        trainer.urdf, scenario.controller, _friction_estimate(scenario, trainer)))
    builder.Connect(common.encoders.GetOutputPort("measured_state"), ctrl.GetInputPort("measured_state"))
    builder.Connect(desired_state, ctrl.GetInputPort("desired_state"))
    builder.Connect(desired_acc, ctrl.GetInputPort("desired_acceleration"))
    if common.hand is not None and scenario.hand.mode == "intent":
        builder.Connect(desired_state, common.hand.GetInputPort("intended_state"))
    sup = _supervisor(builder, common, scenario, "active", ctrl.GetOutputPort("actuation"),
                      ctrl.GetOutputPort("gravity_hold"))
    builder.Connect(sup.GetOutputPort("actuation"), common.trainer.actuation)
    return {
        "trajectory": traj,
        "systems": {"reference": src, "controller": ctrl, "supervisor": sup},
        "log": {"desired_state": desired_state, "actuation": sup.GetOutputPort("actuation"),
                "supervisor_flags": sup.GetOutputPort("supervisor_flags")},
    }


def _supervisor(builder: DiagramBuilder, common: CommonParts, scenario: Scenario, mode: str,
                command, gravity_hold, name: str = "supervisor", gate: bool = False):
    """The safety supervisor between a controller's ``command`` and the plant (issue 3).

    Presence comes from the hand's laser sensors; with no hand at all (the unattended test of
    3.4.1) the presence check reads "present". An ``estop`` input (1) is a named constant
    source, ``estop``, whose value a test or a user interface can change.
    """
    from iras_drake.systems.force_controller import PlantModel
    from iras_drake.systems.supervisor import SafetySupervisor

    trainer = common.trainer
    from iras_drake.systems.gating import gated

    cls = gated(SafetySupervisor) if gate else SafetySupervisor
    model = PlantModel(trainer.plant, trainer.permutation)
    sup = builder.AddNamedSystem(name, cls(scenario.supervisor, mode, model))
    estop = common.systems.get("estop")
    if estop is None:
        estop = builder.AddNamedSystem("estop", ConstantVectorSource(np.zeros(1)))
    if common.hand is not None:
        presence = common.hand.GetOutputPort("presence")
    elif "presence_bypassed" in common.systems:
        presence = common.systems["presence_bypassed"].get_output_port()
    else:
        bypass = builder.AddNamedSystem("presence_bypassed", ConstantVectorSource(np.ones(2)))
        common.systems["presence_bypassed"] = bypass
        presence = bypass.get_output_port()
    builder.Connect(command, sup.GetInputPort("actuation_command"))
    builder.Connect(gravity_hold, sup.GetInputPort("gravity_hold"))
    builder.Connect(common.encoders.GetOutputPort("measured_state"), sup.GetInputPort("measured_state"))
    builder.Connect(presence, sup.GetInputPort("presence"))
    builder.Connect(estop.get_output_port(), sup.GetInputPort("estop"))
    common.systems["estop"] = estop
    return sup


def _zoh_source(builder: DiagramBuilder, name: str, values: np.ndarray):
    """A zero-order-hold TrajectorySource holding ``values`` (k,) from t = 0 (update it per trial)."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    v = np.asarray(values, float).reshape(-1, 1)
    return builder.AddNamedSystem(name, TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold([0.0, 1.0], np.hstack([v, v]))))


def _switch(builder: DiagramBuilder, name: str, size: int, inputs: dict):
    """A C++ PortSwitch over named ``inputs`` (name -> output port) and its selector, which
    starts on the first of them (input 0 of a PortSwitch is the selector itself)."""
    from pydrake.systems.primitives import PortSwitch

    from iras_drake.systems.phase_selector import PhaseSelector

    sw = builder.AddNamedSystem(name, PortSwitch(size))
    index = {}
    for k, port in inputs.items():
        inp = sw.DeclareInputPort(k)
        builder.Connect(port, inp)
        index[k] = inp.get_index()
    sel = builder.AddNamedSystem(f"{name}_selector", PhaseSelector(int(next(iter(index.values())))))
    builder.Connect(sel.get_output_port(), sw.get_port_selector_input_port())
    return sw, sel, index


#: Per phase: which controller drives the plant, whether cues are on, what the hand intends.
PHASE_ROUTES = {
    "familiarisation": ("passive", "none", "plan"),
    "guided": ("active", "none", "reference"),
    "practice": ("passive", "cue", "plan"),
    "test": ("passive", "none", "plan"),
}


def _wire_training(builder: DiagramBuilder, common: CommonParts, scenario: Scenario) -> dict:
    """The whole training loop (issue 9) behind one phase switch; see :data:`PHASE_ROUTES`.

    Guided replay: the expert model's GMR source drives the computed-torque controller
    (complete guidance) while the trainee's hand goes along. Familiarisation, practice, test: the
    passive force controller with friction compensation renders the haptic output while the
    trainee's hand follows their own plan (``trainee_plan``, a joint trajectory updated per
    trial); in practice the output is the intention-aware cue, whose subtask model the online
    estimator picks. Each controller has its own safety supervisor (active / passive semantics)
    and the switch picks which one reaches the plant.
    """
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from iras_drake.control.force_control import axis_radii
    from iras_drake.control.intent_cue import IntentAwareCueLaw, subtask_paths
    from iras_drake.learning.pipeline import SkillModel
    from iras_drake.systems.force_controller import PlantModel
    from iras_drake.systems.gmr_source import GmrTrajectorySource
    from iras_drake.systems.haptics_wiring import add_force_chain
    from iras_drake.systems.intent_cue import IntentAwareCue

    cfg = scenario.training
    if cfg is None:
        raise ValueError("mode = 'training' needs a training: section (skill_model, recognizer)")
    if common.hand is None or scenario.hand.mode != "intent":
        raise ValueError(f"hand.mode = {scenario.hand.mode!r}: the training loop needs 'intent' "
                         "(the simulated trainee's hand)")

    from iras_drake.conventions import model_exists, resolve_path

    skill_path = resolve_path(cfg.skill_model)
    if not skill_path.exists():
        raise FileNotFoundError(f"training.skill_model = {cfg.skill_model!r}: no model folder there")
    model = SkillModel.load(skill_path)
    names = tuple(model.meta.get("subtask_names") or model.subtasks.keys())
    if not model.subtasks:
        raise ValueError(f"training.skill_model = {cfg.skill_model!r}: the model has no subtasks "
                         f"(task {model.task!r}); the training loop needs one model per subtask")
    trainer, measured = common.trainer, common.encoders.GetOutputPort("measured_state")
    systems: dict[str, object] = {}

    # guided replay: GMR reference -> computed torque -> active supervisor
    ref = builder.AddNamedSystem("reference", GmrTrajectorySource(model, limit_policy="clip"))
    from iras_drake.systems.gating import gated

    ct = builder.AddNamedSystem("controller", gated(ComputedTorqueController)(
        trainer.urdf, scenario.controller, _friction_estimate(scenario, trainer)))
    builder.Connect(measured, ct.GetInputPort("measured_state"))
    builder.Connect(ref.GetOutputPort("desired_state"), ct.GetInputPort("desired_state"))
    builder.Connect(ref.GetOutputPort("desired_acceleration"), ct.GetInputPort("desired_acceleration"))

    # practice: estimator -> intention-aware cue -> force control -> passive supervisor
    if cfg.force_subtask >= 0:
        post = np.zeros(len(names))
        post[min(cfg.force_subtask, len(names) - 1)] = 1.0
        posterior = builder.AddNamedSystem("forced_subtask", ConstantVectorSource(post)).get_output_port()
    else:
        from iras_drake.recognition.stacked import StackedHMM
        from iras_drake.systems.intention_estimator import IntentionEstimator

        rec_path = resolve_path(cfg.recognizer)
        if not model_exists(rec_path):
            raise FileNotFoundError(f"training.recognizer = {cfg.recognizer!r}: no saved model there")
        est = builder.AddNamedSystem("intention_estimator", IntentionEstimator(
            StackedHMM.load(rec_path), cfg.estimator_rate_hz))
        builder.Connect(trainer.state, est.GetInputPort("state"))
        posterior = est.GetOutputPort("subtask_posterior")
        systems["intention_estimator"] = est
    paths = subtask_paths(model)
    radii = axis_radii(scenario.compensation.axes())
    law = IntentAwareCueLaw(scenario.haptic_cue, {names.index(k): p for k, p in paths.items()},
                            len(names), cfg.min_confidence)
    cue = builder.AddNamedSystem("intent_cue", gated(IntentAwareCue)(law, radii))
    builder.Connect(measured, cue.GetInputPort("measured_state"))
    builder.Connect(posterior, cue.GetInputPort("subtask_posterior"))
    no_cue = builder.AddNamedSystem("no_haptic_cue", ConstantVectorSource(np.zeros(N_JOINTS)))
    fdes_sw, fdes_sel, fdes_idx = _switch(builder, "haptic_output_switch", N_JOINTS, {
        "cue": cue.GetOutputPort("haptic_force_desired"), "none": no_cue.get_output_port()})
    f_des = fdes_sw.get_output_port()
    fc, comp = add_force_chain(builder, PlantModel(trainer.plant, trainer.permutation), scenario, measured,
                               common.force_sensors.GetOutputPort("handle_wrench"), f_des, radii, gated)

    # one supervisor per controller, the phase switch picks which reaches the plant
    sup_a = _supervisor(builder, common, scenario, "active", ct.GetOutputPort("actuation"),
                        ct.GetOutputPort("gravity_hold"), "supervisor_active", gate=True)
    sup_p = _supervisor(builder, common, scenario, "passive", fc.GetOutputPort("actuation_command"),
                        fc.GetOutputPort("gravity_hold"), "supervisor_passive", gate=True)
    act_sw, act_sel, act_idx = _switch(builder, "controller_switch", N_JOINTS, {
        "active": sup_a.GetOutputPort("actuation"), "passive": sup_p.GetOutputPort("actuation")})
    builder.Connect(act_sw.get_output_port(), trainer.actuation)
    builder.Connect(act_sw.get_output_port(), comp.GetInputPort("actuation"))

    # the trainee's hand: their own plan, or going along with the guided reference
    plan = builder.AddNamedSystem("trainee_plan", TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold([0.0, 1.0], np.zeros((N_JOINTS, 2))), output_derivative_order=1))
    intent_sw, intent_sel, intent_idx = _switch(builder, "intent_switch", 2 * N_JOINTS, {
        "plan": plan.get_output_port(), "reference": ref.GetOutputPort("desired_state")})
    builder.Connect(intent_sw.get_output_port(), common.hand.GetInputPort("intended_state"))

    # what the patient and the recorder see: tools and footswitch of the plan (updated per trial)
    tools = _zoh_source(builder, "tool_id", np.array([0.0, 1.0]))
    foot = _zoh_source(builder, "footswitch", np.zeros(1))
    subtask = _zoh_source(builder, "subtask_label", -np.ones(1))
    primitive = _zoh_source(builder, "primitive_label", -np.ones(2))
    record = {"tool_id": tools.get_output_port(), "footswitch": foot.get_output_port(),
              "subtask": subtask.get_output_port(), "primitive": primitive.get_output_port()}
    if common.patient is not None:
        builder.Connect(tools.get_output_port(), common.patient.tool_id)
        builder.Connect(foot.get_output_port(), common.patient.footswitch)

    systems.update(reference=ref, controller=ct, intent_cue=cue, force_controller=fc,
                   friction_compensator=comp, supervisor_active=sup_a, supervisor_passive=sup_p,
                   trainee_plan=plan, tool_id=tools, footswitch=foot, subtask_label=subtask,
                   primitive_label=primitive)
    switches = {"controller_switch": (act_sel, act_idx), "haptic_output_switch": (fdes_sel, fdes_idx),
                "intent_switch": (intent_sel, intent_idx)}
    return {
        "systems": systems,
        "haptic_force_desired": fc.GetOutputPort("haptic_force_rendered"),
        "record": record,
        "log": {"desired_state": ref.GetOutputPort("desired_state"),
                "actuation": act_sw.get_output_port(),
                "cue_force": cue.GetOutputPort("cue_force"),
                "active_subtask": cue.GetOutputPort("active_subtask"),
                "cue_deviation": cue.GetOutputPort("deviation"), "subtask_posterior": posterior},
        "extra": {"switches": switches, "skill_model": model, "subtask_names": names,
                  "gates": {"active": (ct, sup_a), "passive": (fc, comp, sup_p), "cue": (cue,)}},
    }


def set_phase(built: BuiltDiagram, context, phase: str) -> None:
    """Route a training Diagram's context to ``phase`` (``familiarisation``, ``guided``,
    ``practice``, ``test``): which controller drives the plant, cue on or off, the hand's intent."""
    if phase not in PHASE_ROUTES:
        raise ValueError(f"phase = {phase!r}: must be one of {list(PHASE_ROUTES)}")
    route = PHASE_ROUTES[phase]
    for (sel, idx), choice in zip(built.extra["switches"].values(), route, strict=True):
        sel.select(sel.GetMyMutableContextFromRoot(context), int(idx[choice]))
    on = {"active": route[0] == "active", "passive": route[0] == "passive", "cue": route[1] == "cue"}
    for branch, systems in built.extra["gates"].items():
        for system in systems:  # the branch the switch does not select holds instead of computing
            system.set_enabled(system.GetMyMutableContextFromRoot(context), on[branch])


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
    direct_tissue = scenario.patient is not None and scenario.patient.rendering == "direct"
    trainer = add_trainer_plant(builder, scenario.plant, n_force_inputs=int(has_hand) + int(direct_tissue))
    forces = list(trainer.generalized_force_inputs)
    systems["plant"] = trainer.plant
    if trainer.friction is not None:
        systems["friction"] = trainer.friction
    if meshcat is None and scenario.visualizer.enabled:
        meshcat = Meshcat()
    patient = None
    if scenario.patient is not None:
        from iras_drake.systems.patient_wiring import add_patient

        patient = add_patient(builder, trainer, meshcat, scenario.patient)
        systems.update(patient=patient.interaction)
        if patient.drawing is not None:
            systems["patient_scene"] = patient.drawing
        if direct_tissue:
            builder.Connect(patient.tissue_force, forces.pop())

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
        builder.Connect(hand.GetOutputPort("hand_force"), forces.pop())
        builder.Connect(hand.GetOutputPort("hand_wrench"), sensors.GetInputPort("wrench"))
        systems["hand"] = hand
    else:
        none = builder.AddNamedSystem("no_hand_wrench", ConstantVectorSource(np.zeros(12)))
        builder.Connect(none.get_output_port(), sensors.GetInputPort("wrench"))

    common = CommonParts(trainer, enc, sensors, hand, systems, patient)
    if scenario.mode == "complete_guidance":
        wired = _wire_complete_guidance(builder, common, scenario)
    elif scenario.mode == "training":
        wired = _wire_training(builder, common, scenario)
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

    if scenario.recorder is not None:
        from iras_drake.systems.recorder import Recorder

        rec = builder.AddNamedSystem("recorder", Recorder(scenario.recorder.rate_hz))
        builder.Connect(trainer.state, rec.GetInputPort("state"))
        builder.Connect(sensors.GetOutputPort("handle_wrench"), rec.GetInputPort("handle_wrench"))
        if patient is not None:
            builder.Connect(patient.events, rec.GetInputPort("events"))
        for name, port in wired.get("record", {}).items():
            builder.Connect(port, rec.GetInputPort(name))
        systems["recorder"] = rec

    visualizer = None
    if meshcat is not None:
        params = MeshcatVisualizerParams()
        params.publish_period = scenario.visualizer.publish_period_s
        visualizer = MeshcatVisualizer.AddToBuilder(builder, trainer.scene_graph, meshcat, params)

    diagram = builder.Build()
    diagram.set_name(scenario.name)
    extra = {"permutation": trainer.permutation, **wired.get("extra", {})}
    return BuiltDiagram(diagram, scenario, trainer.plant, trainer.scene_graph, systems, loggers,
                        wired.get("trajectory"), meshcat, visualizer, extra)
