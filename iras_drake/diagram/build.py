"""``build_diagram(scenario)``: compose the parts of :mod:`iras_drake.diagram` into one Diagram.

Common to every mode::

    station (plant, friction eq 3.17, encoders, force sensors) --state, measured_state, handle_wrench-->
    hand --hand_force, hand_wrench--> station;  patient (optional) --tissue_force--> station
    estop (exported input) --> every supervisor;  recorder, loggers, visualizer (optional)
    per-trial inputs (exported: intended_state, tool_id, footswitch, labels) --> hand, patient, recorder

Per mode (see :data:`COMPOSERS`): complete guidance (reference -> computed torque -> active
supervisor), the haptic modes passive / haptic_cue / friction_id (haptic source -> force chain ->
passive supervisor), acquisition (a plan drives the hand; the unpowered trainer or the passive
mode holds the instruments) and training (both controllers behind the phase switch, the intention
estimator and the intention-aware cue; the ``phase`` input routes them). The per-trial inputs
are driven from outside this Diagram (:func:`_drive_trial_inputs`): by the convenience
:class:`~iras_drake.systems.trial_player.TrialPlayer`, its plan held in the Context
(:meth:`BuiltDiagram.set_plan`), or by an operator system. See docs/architecture.md
("Composition root") for the ports, the folder map and data flow.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, PassThrough

from iras_drake.budget import check_budget
from iras_drake.control.force_control import axis_radii
from iras_drake.control.supervisor import check_hold
from iras_drake.conventions import N_JOINTS
from iras_drake.diagram.control import (
    ControllerHandles,
    ForceChainHandles,
    SupervisorHandles,
    add_force_chain,
    add_inner_pd,
    add_position_controller,
    add_supervisor,
    friction_estimate,
)
from iras_drake.diagram.hand import HandHandles, add_hand
from iras_drake.diagram.intention import IntentionHandles, add_estimator_and_cue
from iras_drake.diagram.patient import PatientHandles, add_patient
from iras_drake.diagram.phase import PhaseHandles, add_phase, add_switch, phase_index
from iras_drake.diagram.recorder import RecorderHandles, add_recorder
from iras_drake.diagram.sources import (
    TRIAL_INPUTS,
    ReferenceHandles,
    TrialInputs,
    add_gmr_reference,
    add_reference,
    add_trial_inputs,
    add_trial_player,
    reference_trajectory,
)
from iras_drake.diagram.station import DeviceStation, SimulatedStation, StationHandles, add_station
from iras_drake.diagram.visualizer import VisualizerHandles, add_visualizer, local_meshcat
from iras_drake.errors import ConfigError, ModelError
from iras_drake.scenario import (
    Acquisition,
    CompleteGuidance,
    FrictionId,
    HapticCue,
    Passive,
    Scenario,
    Training,
)
from iras_drake.systems.trial_player import TrialPlan, TrialPlayer
from iras_drake.trainer.trajectory import JointTrajectory

#: Start pose of the friction experiment (project order): each pushed axis starts near its lower end.
EXPERIMENT_START = np.array([-0.75, 0.0, 0.0, 0.10, 0.3, 0.0, -0.75, 0.0, 0.10, 0.3])


@dataclass
class Parts:
    """The typed handles of every part in a built Diagram (None: not in this mode)."""

    station: StationHandles
    hand: HandHandles
    patient: PatientHandles | None = None
    trial: TrialInputs | None = None  # the per-trial inputs (where the operator follows a plan)
    reference: ReferenceHandles | None = None
    position: ControllerHandles | None = None
    inner_loop: object | None = None  # InnerLoopHandles of the multi-rate loop (controller.inner_pd)
    force: ForceChainHandles | None = None
    supervisors: dict[str, SupervisorHandles] = field(default_factory=dict)
    phases: PhaseHandles | None = None
    intention: IntentionHandles | None = None
    recorder: RecorderHandles | None = None
    visualizer: VisualizerHandles | None = None
    laparoscope: object | None = None  # LaparoscopePart (iras_drake.diagram.laparoscope), if any
    haptic_input: object | None = None  # the passive modes' f_des input port (N per axis)
    #: a person's hands move the device and its pedal is theirs (:attr:`Scenario.person_at_handles`)
    person_at_handles: bool = False


@dataclass
class _Wired:
    """What a mode's composition hands back to :func:`build_diagram`."""

    actuation: OutputPort | None  # what reaches the plant (None: unpowered)
    haptic_force_desired: OutputPort | None  # f_des that loads the plant's friction
    log: dict[str, OutputPort] = field(default_factory=dict)
    trajectory: JointTrajectory | None = None
    skill_model: object | None = None
    subtask_names: tuple[str, ...] = ()


@dataclass
class BuiltDiagram:
    """The built Diagram, its scenario and the typed handles of its parts.

    ``core`` is the Diagram of the parts; its exported ports are its interface (see
    :func:`build_diagram`). ``diagram`` is what runs: ``core`` itself, or ``core`` with the
    source of its per-trial inputs (``player``, the convenience :class:`TrialPlayer`, or an
    operator system) connected to them, every other port of ``core`` exported again by its name.
    ``defaults``: the value :meth:`create_context` fixes on each of ``diagram``'s inputs.
    """

    diagram: Diagram
    scenario: Scenario
    parts: Parts
    loggers: dict[str, object]
    trajectory: JointTrajectory | None = None
    skill_model: object | None = None
    subtask_names: tuple[str, ...] = ()
    core: Diagram | None = None
    player: TrialPlayer | None = None
    defaults: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def plant(self):
        """The station's MultibodyPlant."""
        return self.parts.station.plant

    @property
    def scene_graph(self):
        """The station's SceneGraph."""
        return self.parts.station.scene_graph

    @property
    def permutation(self) -> np.ndarray:
        """P with ``q_project = P @ q_plant``."""
        return self.parts.station.permutation

    @property
    def meshcat(self):
        """The Meshcat drawn into, or None."""
        return self.parts.visualizer.meshcat if self.parts.visualizer else None

    @property
    def visualizer(self):
        """The MeshcatVisualizer, or None."""
        return self.parts.visualizer.visualizer if self.parts.visualizer else None

    @property
    def recorder(self):
        """The Recorder system, or None."""
        return self.parts.recorder.system if self.parts.recorder else None

    @property
    def device(self):
        """The device station's driver system (a real trainer over its link), or None."""
        return self.parts.station.device

    @property
    def laparoscope(self):
        """The laparoscope part (camera, anatomy, video writer), or None."""
        return self.parts.laparoscope

    @property
    def video(self):
        """The laparoscope's video writer (files beside each trial), or None."""
        return getattr(self.parts.laparoscope, "video", None)

    @property
    def duration_s(self) -> float:
        """How long a run lasts by default (the reference's duration), s."""
        if self.trajectory is not None:
            return self.trajectory.duration_s
        if self.skill_model is not None:
            return float(self.skill_model.duration_s)
        return self.scenario.trajectory.duration_s

    def initial_q(self, context=None) -> np.ndarray:
        """Start configuration (project order): the plan's start (in ``context``, else the default
        plan), the reference's first sample, or the skill model's start."""
        p = self.parts
        if p.trial is not None:
            player = self.player
            played = player is not None and context is not None
            plan = player.plan(player.GetMyContextFromRoot(context)) if played else p.trial.default
            return np.asarray(plan.intent.value(0.0))[:, 0].copy()
        if self.trajectory is not None:
            return self.trajectory.q[0].copy()
        if p.reference is not None and hasattr(p.reference.system, "initial_state"):
            return np.asarray(p.reference.system.initial_state())[:N_JOINTS]
        return np.zeros(N_JOINTS)

    def set_q0(self, context, q0) -> None:
        """Put the plant at rest at ``q0`` (10, project order) in ``context`` (the root context)."""
        if self.parts.station.device is not None:
            return  # a device starts where it is
        plant_ctx = self.plant.GetMyMutableContextFromRoot(context)
        self.plant.SetPositions(plant_ctx, self.permutation.T @ np.asarray(q0, float))
        self.plant.SetVelocities(plant_ctx, np.zeros(N_JOINTS))

    def set_plan(self, context, plan: TrialPlan) -> None:
        """Play ``plan`` (the operator's intent, tools, footswitch, labels) in ``context`` through
        the convenience player (which drives the per-trial inputs)."""
        if self.player is None:
            raise ValueError(f"mode.kind = {self.scenario.kind!r}: this Diagram has no plan player "
                             "(fix or connect its per-trial inputs instead)")
        self.player.set_plan(self.player.GetMyMutableContextFromRoot(context), plan)

    def set_phase(self, context, phase: str) -> None:
        """Fix the ``phase`` input of a training Diagram's root ``context`` to ``phase`` (one of
        ``phase.PHASES``)."""
        if not self.diagram.HasInputPort("phase"):
            raise ValueError(f"mode.kind = {self.scenario.kind!r}: only a training Diagram has phases")
        self.diagram.GetInputPort("phase").FixValue(context, np.array([float(phase_index(phase))]))

    def create_context(self, plan: TrialPlan | None = None, phase: str | None = None, q0=None):
        """A fresh root context: every input of ``diagram`` fixed to its default (``estop``
        released, the scenario's training ``phase``, ...), then ``plan`` played (if given), the
        ``phase`` (if given) and the plant at rest at ``q0`` (default :meth:`initial_q` of that
        context)."""
        ctx = self.diagram.CreateDefaultContext()
        for name, value in self.defaults.items():
            self.diagram.GetInputPort(name).FixValue(ctx, value)
        if plan is not None:
            self.set_plan(ctx, plan)
        if phase is not None:
            self.set_phase(ctx, phase)
        self.set_q0(ctx, self.initial_q(ctx) if q0 is None else q0)
        return ctx

    def simulator(self, context=None) -> Simulator:
        """A Simulator of ``context`` (default: a fresh one) with the scenario's integrator settings
        (``simulator`` section, through Drake's ``ApplySimulatorConfig``)."""
        sim = Simulator(self.diagram, context if context is not None else self.create_context())
        s = self.scenario.simulator
        ApplySimulatorConfig(SimulatorConfig(
            integration_scheme=s.integration_scheme, max_step_size=s.max_step_size, accuracy=s.accuracy,
            use_error_control=s.use_error_control, target_realtime_rate=s.target_realtime_rate,
            publish_every_time_step=s.publish_every_time_step), sim)
        return sim

    def simulate(self, duration_s: float | None = None, context=None) -> Simulator:
        """Run from a fresh context (or ``context``) for ``duration_s`` (default: the reference)."""
        sim = self.simulator(context)
        sim.Initialize()
        sim.AdvanceTo(self.duration_s if duration_s is None else duration_s)
        return sim


# --- the modes ----------------------------------------------------------------------------------


def _complete_guidance(builder, sc: Scenario, p: Parts, estop) -> _Wired:
    traj = reference_trajectory(sc.trajectory)
    p.reference = add_reference(builder, traj)
    p.position = add_position_controller(builder, sc.controller, p.station, p.reference,
                                         friction_estimate(sc.plant, sc.controller.friction_scale, p.station))
    if p.hand.intended_state is not None:
        builder.Connect(p.reference.desired_state, p.hand.intended_state)
    sup = add_supervisor(builder, sc.supervisor, "active", p.station, p.position, p.hand.presence, estop)
    p.supervisors["supervisor"] = sup
    actuation = sup.actuation
    if sc.controller.inner_pd:  # the multi-rate loop: inner PD at the plant's rate, model terms slower
        p.inner_loop = add_inner_pd(builder, sc.controller, p.station, p.reference, p.position, sup,
                                    traj.q[0])
        actuation = p.inner_loop.actuation
    return _Wired(actuation, None, {"desired_state": p.reference.desired_state,
                                    "actuation": actuation, "supervisor_flags": sup.flags}, traj)


def trainee_trajectory(reference: JointTrajectory, deviation_m: float) -> JointTrajectory:
    """The simulated trainee of the cue practice: the reference tips shifted sideways (world x,
    outwards for each arm) by ``deviation_m`` times a smooth bump over the middle third."""
    from iras_drake.conventions import ARMS, JOINT_LOWER, JOINT_UPPER, N_ARM_JOINTS
    from iras_drake.trainer.kinematics import joints_from_tip_world, tip_position_world

    t = reference.t
    u = (t - t[0]) / max(reference.duration_s, 1e-9)
    bump = np.where((u > 1 / 3) & (u < 2 / 3), np.sin(3 * np.pi * (u - 1 / 3)) ** 2, 0.0)
    tips = tip_position_world(reference.q)
    q = reference.q.copy()
    for a, arm in enumerate(ARMS):
        pos = tips[:, a].copy()
        pos[:, 0] += (-1.0 if a == 0 else 1.0) * deviation_m * bump
        sl = slice(a * N_ARM_JOINTS, (a + 1) * N_ARM_JOINTS)
        ref = reference.q[:, sl]
        q[:, sl] = joints_from_tip_world(pos, arm, roll=ref[:, 2], grasp=ref[:, 4])
    q = np.clip(q, JOINT_LOWER, JOINT_UPPER)
    return JointTrajectory(t.copy(), q)


def _trial_inputs(builder, p: Parts, default: TrialPlan, to_hand: bool = True) -> None:
    """The per-trial inputs (exported by :func:`build_diagram`): the intent to the hand (unless
    ``to_hand`` is false: the training mode routes it through its switch), tools and footswitch to
    the patient (the recorder takes them and the labels too). ``default``: the plan a fresh
    context of the convenience player plays."""
    p.trial = add_trial_inputs(builder, default)
    if to_hand and p.hand.intended_state is not None:
        builder.Connect(p.trial.intended_state, p.hand.intended_state)
    if p.patient is not None:
        builder.Connect(p.trial.tool_id, p.patient.tool_id)
        builder.Connect(p.station.footswitch if p.person_at_handles else p.trial.footswitch,
                        p.patient.footswitch)


def _passive_chain(builder, sc: Scenario, p: Parts, estop, f_des: OutputPort) -> _Wired:
    radii = axis_radii(sc.compensation.axes())
    p.force = add_force_chain(builder, sc.force_control, sc.compensation, sc.hand.handle_offset_m,
                              p.station, f_des, radii)
    sup = add_supervisor(builder, sc.supervisor, "passive", p.station, p.force, p.hand.presence, estop)
    builder.Connect(sup.actuation, p.force.applied_actuation)
    p.supervisors["supervisor"] = sup
    log = {"actuation": sup.actuation, "haptic_force_desired": f_des, "supervisor_flags": sup.flags,
           "friction_compensation": p.force.compensation, "haptic_force_measured": p.force.measured}
    return _Wired(sup.actuation, p.force.rendered, log)


def _haptic_input(builder, p: Parts) -> OutputPort:
    """The passive modes' desired handle force f_des (10, N per axis): an exported input."""
    through = builder.AddNamedSystem("haptic_force_desired", PassThrough(N_JOINTS))
    p.haptic_input = through.get_input_port()
    return through.get_output_port()


def _haptic(builder, sc: Scenario, p: Parts, estop) -> _Wired:
    mode = sc.kind
    if p.hand.intended_state is None and mode == "friction_id":
        raise ConfigError(f"hand.mode = {sc.hand.mode!r}: the friction_id mode needs 'intent' "
                         "(the simulated user pushes the handle)")
    log: dict[str, OutputPort] = {}
    if mode == "passive":
        traj = reference_trajectory(sc.trajectory)
        f_des, default = _haptic_input(builder, p), TrialPlan.of(traj.t, traj.q)
    elif mode == "haptic_cue":
        from iras_drake.control.haptic_cue import ReferencePath, load_reference
        from iras_drake.systems.haptic_cue import HapticCue
        from iras_drake.trainer.kinematics import tip_position_world

        traj = reference_trajectory(sc.trajectory)
        cfg = sc.haptic_cue
        path = (load_reference(cfg.reference_file) if cfg.reference_file is not None
                else ReferencePath(traj.t, tip_position_world(traj.q)))
        cue = builder.AddNamedSystem("haptic_cue", HapticCue(cfg, path, axis_radii(sc.compensation.axes())))
        builder.Connect(p.station.measured_state, cue.GetInputPort("measured_state"))
        f_des = cue.GetOutputPort("haptic_force_desired")
        trainee = trainee_trajectory(traj, cfg.trainee_deviation_m)
        default = TrialPlan.of(trainee.t, trainee.q)
        log.update(cue_force=cue.GetOutputPort("cue_force"), deviation=cue.GetOutputPort("deviation"))
    else:  # friction_id: the experiment runner plays one stroke per run
        f_des, default = _haptic_input(builder, p), TrialPlan.still(EXPERIMENT_START)
        traj = JointTrajectory(np.array([0.0, 1.0]), np.vstack([EXPERIMENT_START, EXPERIMENT_START]))
    _trial_inputs(builder, p, default)
    wired = _passive_chain(builder, sc, p, estop, f_des)
    wired.trajectory = traj
    if mode == "friction_id":  # the experiment reads state and sensors at 1 kHz; keep the rest out
        wired.log = {}
    wired.log.update(log)
    return wired


def _acquisition(builder, sc: Scenario, p: Parts, estop) -> _Wired:
    if p.hand.intended_state is None:
        raise ConfigError(f"hand.mode = {sc.hand.mode!r}: acquisition needs the 'intent' mode")
    _trial_inputs(builder, p, TrialPlan.still(np.zeros(N_JOINTS)))
    if sc.mode.hold == "gravity_off":  # the unpowered trainer, gravity perfectly compensated
        return _Wired(None, None)
    zero = builder.AddNamedSystem("no_haptic_force", ConstantVectorSource(np.zeros(N_JOINTS)))
    wired = _passive_chain(builder, sc, p, estop, zero.get_output_port())
    return wired


def _training(builder, sc: Scenario, p: Parts, estop) -> _Wired:
    from iras_drake.conventions import resolve_path
    from iras_drake.learning.pipeline import SkillModel

    cfg = sc.mode
    if p.hand.intended_state is None and not p.person_at_handles:
        raise ConfigError(f"hand.mode = {sc.hand.mode!r}: the training loop needs 'intent' "
                         "(the simulated trainee's hand) or a device (a person at its handles)")
    skill_path = resolve_path(cfg.skill_model)
    if not skill_path.exists():
        raise ModelError(f"mode.skill_model = {cfg.skill_model!r}: no model folder there")
    model = SkillModel.load(skill_path)
    names = tuple(model.meta.get("subtask_names") or model.subtasks.keys())
    if not model.subtasks:
        raise ModelError(f"mode.skill_model = {cfg.skill_model!r}: the model has no subtasks "
                         f"(task {model.task!r}); the training loop needs one model per subtask")
    st = p.station
    # guided replay: GMR reference -> computed torque -> active supervisor
    p.reference = add_gmr_reference(builder, model)
    p.position = add_position_controller(builder, sc.controller, st, p.reference,
                                         friction_estimate(sc.plant, sc.controller.friction_scale, st),
                                         gate=True)
    # practice: estimator -> intention-aware cue -> force control -> passive supervisor
    radii = axis_radii(sc.compensation.axes())
    p.intention = add_estimator_and_cue(builder, cfg, sc.haptic_cue, model, names, st, radii)
    no_cue = builder.AddNamedSystem("no_haptic_cue", ConstantVectorSource(np.zeros(N_JOINTS)))
    haptic = add_switch(builder, "haptic_output_switch", N_JOINTS, {
        "cue": p.intention.haptic_force_desired, "none": no_cue.get_output_port()})
    p.force = add_force_chain(builder, sc.force_control, sc.compensation, sc.hand.handle_offset_m, st,
                              haptic.output, radii, gate=True)
    # one supervisor per controller, the phase switch picks which reaches the plant
    # (a NaN or a fault of the intention estimator stops both and is reported)
    fault = p.intention.estimator_fault
    sup_a = add_supervisor(builder, sc.supervisor, "active", st, p.position, p.hand.presence, estop,
                           "supervisor_active", gate=True, health=fault)
    sup_p = add_supervisor(builder, sc.supervisor, "passive", st, p.force, p.hand.presence, estop,
                           "supervisor_passive", gate=True, health=fault)
    p.supervisors.update(active=sup_a, passive=sup_p)
    control = add_switch(builder, "controller_switch", N_JOINTS, {"active": sup_a.actuation,
                                                                  "passive": sup_p.actuation})
    builder.Connect(control.output, p.force.applied_actuation)
    # the trainee's hand: their own intent (an input), or going along with the guided reference
    _trial_inputs(builder, p, TrialPlan.still(p.reference.system.initial_state()[:N_JOINTS]), to_hand=False)
    intent = add_switch(builder, "intent_switch", 2 * N_JOINTS, {
        "plan": p.trial.intended_state, "reference": p.reference.desired_state})
    if not p.person_at_handles:  # a person's hands need no intent (nor go along: the device moves them)
        builder.Connect(intent.output, p.hand.intended_state)
    gates = {"active": (p.position.system, sup_a.system),
             "passive": (p.force.controller, p.force.compensator, sup_p.system), "cue": (p.intention.cue,)}
    p.phases = add_phase(builder, (control, haptic, intent), gates)
    log = {"desired_state": p.reference.desired_state, "actuation": control.output,
           "cue_force": p.intention.cue_force, "active_subtask": p.intention.active_subtask,
           "cue_deviation": p.intention.deviation, "subtask_posterior": p.intention.subtask_posterior}
    return _Wired(control.output, p.force.rendered, log, None, model, names)


#: The mode's type -> its composition.
COMPOSERS = {CompleteGuidance: _complete_guidance, Passive: _haptic, HapticCue: _haptic,
             FrictionId: _haptic, Acquisition: _acquisition, Training: _training}


def build_diagram(scenario: Scenario, meshcat=None, operator=None, player: bool = True) -> BuiltDiagram:
    """Wire the scenario's Diagram. ``meshcat``: draw into this Meshcat (implies the visualizer).

    The Diagram of the parts (:attr:`BuiltDiagram.core`) exports its ports by name. Inputs:
    ``estop`` (1, > 0.5 stops both arms); where the operator follows a plan (every mode but
    complete guidance) the per-trial inputs ``intended_state`` (20: the trainee's intended q, v),
    ``tool_id`` (2), ``footswitch`` (1), ``labels`` (3: subtask, primitive left / right); in the
    training mode ``phase`` (1: index in ``phase.PHASES``); in the passive modes
    ``haptic_force_desired`` (10, N per axis). Outputs: ``state``, ``measured_state``,
    ``handle_wrench``, ``presence``, and where the mode has them ``actuation``,
    ``supervisor_flags``, ``haptic_force_rendered``, ``desired_state``, ``subtask_posterior``,
    ``primitive``, ``cue_force``, ``active_subtask``, ``estimator_fault``, ``tissue_force``,
    ``patient_events``.

    The per-trial inputs are driven from outside the core: by ``operator`` (a system with
    outputs ``intended_state``, ``tool_id``, ``footswitch``, e.g. browser teleoperation), else
    (``player``) by the convenience :class:`TrialPlayer`, its plan in the Context; with
    ``player=False`` they stay inputs of :attr:`BuiltDiagram.diagram`, for the caller to fix or
    connect. Bad input (a trajectory outside the joint limits, a missing URDF or model folder,
    ...) raises before anything is simulated.
    """
    sc = scenario
    compose = COMPOSERS.get(type(sc.mode))
    if compose is None:
        raise ConfigError(f"mode = {sc.mode!r}: not a mode (one of {[m.__name__ for m in COMPOSERS]})")
    if sc.controller.inner_pd and not isinstance(sc.mode, CompleteGuidance):
        raise ConfigError("the multi-rate inner PD loop is composed for complete guidance only",
                          field="controller.inner_pd", value=f"true (mode {sc.kind!r})")
    check_budget(sc)  # steps and memory of the run, before anything is built
    check_hold(sc.supervisor, *sc.hold_delay())  # the arms' hold settles at the loop's delay
    builder = DiagramBuilder()
    plant_cfg = sc.plant
    if isinstance(sc.mode, Acquisition) and sc.mode.hold == "gravity_off":
        plant_cfg = dataclasses.replace(plant_cfg, gravity=False)
    if sc.station.kind == "device":
        station = add_station(builder, DeviceStation(sc.station.device, plant_cfg))
    else:
        # live plant outputs in the multi-rate loop only (its 1 kHz parts then read a state one
        # 50 us plant step older; at the controller's own rate that step of delay costs tracking)
        station = add_station(builder, SimulatedStation(plant_cfg, sc.sensors, sc.controller.rate_hz,
                                                        live_plant_outputs=sc.controller.inner_pd))
    if station.device is not None:  # the hands on a device are real: presence is the device's
        emulated = sc.station.device.emulated_hand  # the emulator's stand-in hand follows the intent
        if sc.hand.mode != ("intent" if emulated else "none"):
            raise ConfigError("must be 'none' with station.kind = 'device' (the hands at a device are "
                              "real), 'intent' with station.device.emulated_hand (the emulator's stand-in)",
                              field="hand.mode", value=sc.hand.mode)
        hand = HandHandles(None, station.presence,
                           station.device.GetInputPort("intended_state") if emulated else None)
    else:
        hand = add_hand(builder, sc.hand, station)
    p = Parts(station, hand, person_at_handles=sc.person_at_handles)
    if meshcat is None and sc.visualizer.enabled:
        meshcat = local_meshcat()
    if sc.patient is not None:
        p.patient = add_patient(builder, sc.patient, station.state, meshcat)
        if sc.patient.rendering == "direct":
            if station.tissue_force is None:
                raise ConfigError("a device renders the patient only through its motors: "
                                  "'force_control'", field="patient.rendering", value="direct")
            builder.Connect(p.patient.tissue_force, station.tissue_force)
    estop = builder.AddNamedSystem("estop", PassThrough(1))
    builder.ExportInput(estop.get_input_port(), "estop")
    estop_out = estop.get_output_port()
    if station.estop is not None:  # the device's e-stop (or its fault) stops the arms as well
        from pydrake.systems.primitives import Adder

        both = builder.AddNamedSystem("estop_or_device", Adder(2, 1))
        builder.Connect(estop_out, both.get_input_port(0))
        builder.Connect(station.estop, both.get_input_port(1))
        estop_out = both.get_output_port()
    wired = compose(builder, sc, p, estop_out)
    zeros = {}

    def zero(size: int):
        if size not in zeros:
            zeros[size] = builder.AddNamedSystem(f"zero_{size}", ConstantVectorSource(np.zeros(size)))
        return zeros[size].get_output_port()

    builder.Connect(wired.actuation if wired.actuation is not None else zero(N_JOINTS), station.actuation)
    if station.haptic_force_desired is not None:
        if wired.haptic_force_desired is not None:
            builder.Connect(wired.haptic_force_desired, station.haptic_force_desired)
        else:
            builder.Connect(zero(N_JOINTS), station.haptic_force_desired)
            if hasattr(station.friction, "haptic_force_is_zero"):  # eq 3.17's short form, no read
                station.friction.haptic_force_is_zero()
    for port in (station.hand_force, station.tissue_force, station.hand_wrench):
        if port is not None and not builder.IsConnectedOrExported(port):
            builder.Connect(zero(port.size()), port)

    period = 1.0 / sc.logging.rate_hz
    log_ports = {"state": station.state, "handle_wrench": station.handle_wrench, **wired.log}
    if station.device is not None:
        log_ports["device_ok"] = station.device.GetOutputPort("device_ok")
    loggers = {}
    for name, port in log_ports.items():
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"log_{name}")
    if sc.recorder is not None:
        p.recorder = add_recorder(builder, sc.recorder, station, p.trial,
                                  p.patient.events if p.patient is not None else None,
                                  pedal=station.footswitch if p.person_at_handles else None)
    if meshcat is not None:
        p.visualizer = add_visualizer(builder, sc.visualizer, station, meshcat)
    if sc.laparoscope is not None:
        from iras_drake.diagram.laparoscope import add_laparoscope_part

        p.laparoscope = add_laparoscope_part(builder, sc.laparoscope, station, p.patient, meshcat,
                                             sc.visualizer.publish_period_s, plant_cfg, sc.patient)

    exports = {"state": station.state, "measured_state": station.measured_state,
               "handle_wrench": station.handle_wrench, "presence": hand.presence}
    if wired.actuation is not None:
        exports["actuation"] = wired.actuation
    if "supervisor" in p.supervisors:
        exports["supervisor_flags"] = p.supervisors["supervisor"].flags
    for k, s in p.supervisors.items():
        if k != "supervisor":
            exports[f"supervisor_{k}_flags"] = s.flags
    if p.force is not None:
        exports["haptic_force_rendered"] = p.force.rendered
    if p.reference is not None:
        exports["desired_state"] = p.reference.desired_state
    if p.intention is not None:
        exports["subtask_posterior"] = p.intention.subtask_posterior
        exports["cue_force"] = p.intention.cue_force
        exports["active_subtask"] = p.intention.active_subtask
        if p.intention.estimator_fault is not None:
            exports["estimator_fault"] = p.intention.estimator_fault
            exports["primitive"] = p.intention.primitive
    if p.patient is not None:
        exports["tissue_force"] = p.patient.tissue_force
        exports["patient_events"] = p.patient.events
    for name, port in exports.items():
        builder.ExportOutput(port, name)
    defaults = {"estop": np.zeros(1)}
    if p.trial is not None:
        for name, port in p.trial.inputs.items():
            builder.ExportInput(port, name)
        defaults.update(_plan_at_start(p.trial.default))
    if p.phases is not None:
        builder.ExportInput(p.phases.phase, "phase")
        defaults["phase"] = np.array([float(phase_index(sc.mode.phase))])
    if p.haptic_input is not None:
        builder.ExportInput(p.haptic_input, "haptic_force_desired")
        defaults["haptic_force_desired"] = (np.array(sc.force_control.desired_force_n, float)
                                            if sc.kind == "passive" else np.zeros(N_JOINTS))
    core = builder.Build()
    core.set_name(sc.name)
    built = BuiltDiagram(core, sc, p, loggers, wired.trajectory, wired.skill_model, wired.subtask_names,
                         core=core, defaults=defaults)
    if p.trial is not None and (operator is not None or player):
        _drive_trial_inputs(built, operator)
    return built


def _plan_at_start(plan: TrialPlan) -> dict[str, np.ndarray]:
    """The per-trial inputs' values at t = 0 of ``plan`` (what a fixed input holds by default)."""
    q = np.asarray(plan.intent.value(0.0))[:, 0]
    v = np.asarray(plan.intent.derivative(1).value(0.0))[:, 0]
    sig = np.asarray(plan.signals.value(0.0))[:, 0]
    return {"intended_state": np.concatenate([q, v]), "labels": sig[:3], "tool_id": sig[3:5],
            "footswitch": sig[5:6]}


def _drive_trial_inputs(built: BuiltDiagram, operator=None) -> None:
    """Put ``built.core`` in a root Diagram with the source of its per-trial inputs (``operator``,
    else the convenience player) and export every other port of the core again by its name."""
    core = built.core
    builder = DiagramBuilder()
    builder.AddSystem(core)
    inputs = {n: core.GetInputPort(n) for n in TRIAL_INPUTS if core.HasInputPort(n)}
    if operator is not None:
        builder.AddNamedSystem("operator", operator)
        driven = {n: port for n, port in inputs.items() if operator.HasOutputPort(n)}
        for n, port in driven.items():
            builder.Connect(operator.GetOutputPort(n), port)
        name = "operator"
    else:
        built.player = add_trial_player(builder, built.parts.trial.default, inputs)
        driven, name = inputs, "trial_plan"
    for i in range(core.num_input_ports()):
        port = core.get_input_port(i)
        if port.get_name() not in driven:
            builder.ExportInput(port, port.get_name())
    for i in range(core.num_output_ports()):
        port = core.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    built.diagram = builder.Build()
    built.diagram.set_name(f"{core.get_name()}_with_{name}")
    built.defaults = {k: v for k, v in built.defaults.items() if k not in driven}
