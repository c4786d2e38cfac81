"""Wiring of the haptic modes (``passive``, ``haptic_cue``, ``friction_id``) and the friction experiment.

:func:`wire_haptics` is called by :func:`iras_drake.diagram.build_diagram` for those modes with
the common parts (plant, encoders, force sensors, hand). Per mode it adds::

    haptic source --haptic_force_desired--> force_controller --actuation_command--> supervisor
       (constant / haptic_cue / friction-id)       ^  ^                                 |
    encoders --measured_state----------------------+  | friction_compensation           | actuation
    force_sensors --handle_wrench--> compensator -----+  <--actuation (applied)---------+--> plant
    hand --presence--> supervisor <-- estop (constant 0, settable in the context)

and returns ``{"systems", "log", "haptic_force_desired", "trajectory"}`` (see build_diagram); its
``haptic_force_desired`` is the controller's ``haptic_force_rendered`` (the f_des of eq 3.17 the
plant's friction sees; a NaN request never reaches the plant through it).
The hand, in the ``intent`` mode, gets its intended pose from: the scenario's trajectory
(``passive``), the trainee's path -- the reference with a sideways deviation -- (``haptic_cue``),
or the stroke source of the experiment (``friction_id``).

:func:`run_friction_method` runs the 3.4.2 experiment on the built diagram for one compensation
method; :func:`run_friction_experiment` runs all methods, fits eq 3.17 and computes the figures of
merit.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from iras_drake.control.force_control import axis_radii
from iras_drake.control.friction_compensation import make_compensator
from iras_drake.control.haptic_cue import ReferencePath, load_reference
from iras_drake.conventions import ARMS, JOINT_LOWER, JOINT_UPPER, N_ARM_JOINTS, N_JOINTS
from iras_drake.systems.force_controller import ForceController, PlantModel, wrench_to_joint
from iras_drake.systems.friction_compensator import FrictionCompensatorSystem
from iras_drake.systems.haptic_cue import HapticCue
from iras_drake.systems.supervisor import SafetySupervisor
from iras_drake.trainer.friction_id import FrictionSamples, intended_motion, stroke_speeds
from iras_drake.trainer.kinematics import joints_from_tip_world, tip_position_world
from iras_drake.trainer.trajectory import JointTrajectory

#: Joint index of each experiment axis (pitch on the left arm, yaw on the right arm).
EXPERIMENT_JOINT = {"pitch": 0, "yaw": N_ARM_JOINTS + 1}
#: Start pose of the friction experiment (project order): each pushed axis starts near its lower end.
EXPERIMENT_START = np.array([-0.75, 0.0, 0.0, 0.10, 0.3, 0.0, -0.75, 0.0, 0.10, 0.3])


def _get(parts, name):
    return parts[name] if isinstance(parts, dict) else getattr(parts, name)


def _reference_trajectory(scenario) -> JointTrajectory:
    from iras_drake.diagram import _reference

    return _reference(scenario)


def _joint_source(builder: DiagramBuilder, name: str, traj: JointTrajectory) -> TrajectorySource:
    """A TrajectorySource (positions and velocities, 20) of a joint trajectory."""
    if traj.t.size >= 4:
        pp = PiecewisePolynomial.CubicShapePreserving(traj.t, traj.q.T, zero_end_point_derivatives=True)
    else:
        pp = PiecewisePolynomial.FirstOrderHold(traj.t, traj.q.T)
    return builder.AddNamedSystem(name, TrajectorySource(pp, output_derivative_order=1))


def trainee_trajectory(reference: JointTrajectory, deviation_m: float) -> JointTrajectory:
    """The simulated trainee of the cue practice: the reference tips shifted sideways (world x,
    outwards for each arm) by ``deviation_m`` times a smooth bump over the middle third."""
    t = reference.t
    u = (t - t[0]) / max(reference.duration_s, 1e-9)
    bump = np.where((u > 1 / 3) & (u < 2 / 3), np.sin(3 * np.pi * (u - 1 / 3)) ** 2, 0.0)
    tips = tip_position_world(reference.q)
    q = reference.q.copy()
    for a, arm in enumerate(ARMS):
        p = tips[:, a].copy()
        p[:, 0] += (-1.0 if a == 0 else 1.0) * deviation_m * bump
        sl = slice(a * N_ARM_JOINTS, (a + 1) * N_ARM_JOINTS)
        ref = reference.q[:, sl]
        q[:, sl] = joints_from_tip_world(p, arm, roll=ref[:, 2], grasp=ref[:, 4])
    q = np.clip(q, JOINT_LOWER, JOINT_UPPER)
    return JointTrajectory(t.copy(), q)


def add_force_chain(builder: DiagramBuilder, model, scenario, measured, wrench, f_des, radii,
                    gate=None):
    """The passive-mode force controller (eq 3.10-3.12) with friction compensation, wired to the
    measured state, the handle wrench and the desired haptic force ``f_des`` (per axis, N).

    Returns ``(controller, compensator)``; the caller connects the controller's
    ``actuation_command`` / ``gravity_hold`` to a supervisor and the actuation that reaches the
    plant back into the compensator's ``actuation`` input. ``gate``: a class decorator (e.g.
    :func:`iras_drake.systems.gating.gated`) applied to both systems.
    """
    fc = scenario.force_control
    wrap = gate or (lambda cls: cls)
    offset = scenario.hand.handle_offset_m
    ctrl = builder.AddNamedSystem("force_controller", wrap(ForceController)(model, fc, radii, offset))
    comp = builder.AddNamedSystem("friction_compensator", wrap(FrictionCompensatorSystem)(
        make_compensator(scenario.compensation, fc.period_s), model, fc.period_s, offset))
    builder.Connect(measured, ctrl.GetInputPort("measured_state"))
    builder.Connect(wrench, ctrl.GetInputPort("handle_wrench"))
    builder.Connect(f_des, ctrl.GetInputPort("haptic_force_desired"))
    builder.Connect(comp.GetOutputPort("friction_compensation"), ctrl.GetInputPort("friction_compensation"))
    builder.Connect(measured, comp.GetInputPort("measured_state"))
    builder.Connect(f_des, comp.GetInputPort("haptic_force_desired"))
    builder.Connect(wrench, comp.GetInputPort("handle_wrench"))
    return ctrl, comp


def wire_haptics(builder: DiagramBuilder, parts, scenario) -> dict:
    """Controllers of the haptic modes; see the module docstring. ``parts``: build_diagram's CommonParts."""
    trainer = _get(parts, "trainer")
    enc = _get(parts, "encoders")
    sensors = _get(parts, "force_sensors")
    hand = _get(parts, "hand")
    mode = scenario.mode
    if mode not in ("passive", "haptic_cue", "friction_id"):
        raise ValueError(f"scenario.mode = {mode!r}: not a haptic mode")
    fc = scenario.force_control
    comp_cfg = scenario.compensation
    if mode == "friction_id" and scenario.friction_id is None:
        from iras_drake.control.config import FrictionIdConfig

        scenario.friction_id = FrictionIdConfig()
    model = PlantModel(trainer.plant, trainer.permutation)
    radii = axis_radii(comp_cfg.axes())
    measured = enc.GetOutputPort("measured_state")
    wrench = sensors.GetOutputPort("handle_wrench")
    systems: dict[str, object] = {}
    log: dict[str, object] = {}
    intent_port = None
    if hand is not None and scenario.hand.mode == "intent":
        intent_port = hand.GetInputPort("intended_state")

    trajectory = None
    if mode == "passive":
        src = builder.AddNamedSystem("haptic_force_desired",
                                     ConstantVectorSource(np.array(fc.desired_force_n)))
        f_des = src.get_output_port()
        trajectory = _reference_trajectory(scenario)
        if intent_port is not None:
            intent = _joint_source(builder, "user_intent", trajectory)
            builder.Connect(intent.get_output_port(), intent_port)
            systems["user_intent"] = intent
        systems["haptic_force_desired"] = src
    elif mode == "haptic_cue":
        reference = _reference_trajectory(scenario)
        cue_cfg = scenario.haptic_cue
        if cue_cfg.reference_file is not None:
            path = load_reference(cue_cfg.reference_file)
        else:
            path = ReferencePath(reference.t, tip_position_world(reference.q))
        cue = builder.AddNamedSystem("haptic_cue", HapticCue(cue_cfg, path, radii))
        builder.Connect(measured, cue.GetInputPort("measured_state"))
        f_des = cue.GetOutputPort("haptic_force_desired")
        trainee = trainee_trajectory(reference, cue_cfg.trainee_deviation_m)
        trajectory = reference
        if intent_port is not None:
            intent = _joint_source(builder, "user_intent", trainee)
            builder.Connect(intent.get_output_port(), intent_port)
            systems["user_intent"] = intent
        systems["haptic_cue"] = cue
        log.update(cue_force=cue.GetOutputPort("cue_force"), deviation=cue.GetOutputPort("deviation"))
    else:
        src = builder.AddNamedSystem("haptic_force_desired", ConstantVectorSource(np.zeros(N_JOINTS)))
        f_des = src.get_output_port()
        start = JointTrajectory(np.array([0.0, 1.0]), np.vstack([EXPERIMENT_START, EXPERIMENT_START]))
        trajectory = start
        if intent_port is None:
            raise ValueError(f"hand.mode = {scenario.hand.mode!r}: the friction_id mode needs 'intent' "
                             "(the simulated user pushes the handle)")
        pp = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.vstack([EXPERIMENT_START] * 2).T)
        intent = builder.AddNamedSystem("user_intent", TrajectorySource(pp, output_derivative_order=1))
        builder.Connect(intent.get_output_port(), intent_port)
        systems.update(user_intent=intent, haptic_force_desired=src)

    ctrl, comp = add_force_chain(builder, model, scenario, measured, wrench, f_des, radii)
    sup = builder.AddNamedSystem("supervisor", SafetySupervisor(scenario.supervisor, "passive", model))
    estop = builder.AddNamedSystem("estop", ConstantVectorSource(np.zeros(1)))
    if hand is not None:
        presence = hand.GetOutputPort("presence")
    else:
        ones = builder.AddNamedSystem("presence_always", ConstantVectorSource(np.ones(2)))
        presence = ones.get_output_port()

    builder.Connect(sup.GetOutputPort("actuation"), comp.GetInputPort("actuation"))
    builder.Connect(ctrl.GetOutputPort("actuation_command"), sup.GetInputPort("actuation_command"))
    builder.Connect(ctrl.GetOutputPort("gravity_hold"), sup.GetInputPort("gravity_hold"))
    builder.Connect(measured, sup.GetInputPort("measured_state"))
    builder.Connect(presence, sup.GetInputPort("presence"))
    builder.Connect(estop.get_output_port(), sup.GetInputPort("estop"))
    builder.Connect(sup.GetOutputPort("actuation"), trainer.actuation)

    systems.update(force_controller=ctrl, friction_compensator=comp, supervisor=sup, estop=estop)
    rendered = ctrl.GetOutputPort("haptic_force_rendered")  # what loads the plant's friction
    if mode == "friction_id":  # the experiment reads state and sensors at 1 kHz; keep the rest out
        return {"systems": systems, "log": log, "haptic_force_desired": rendered, "trajectory": trajectory,
                "plant_model": model}
    log.update(actuation=sup.GetOutputPort("actuation"), haptic_force_desired=f_des,
               supervisor_flags=sup.GetOutputPort("supervisor_flags"),
               friction_compensation=comp.GetOutputPort("friction_compensation"),
               haptic_force_measured=ctrl.GetOutputPort("haptic_force_measured"))
    return {"systems": systems, "log": log, "haptic_force_desired": rendered, "trajectory": trajectory,
            "plant_model": model}


def add_supervisor(builder: DiagramBuilder, trainer, command, gravity_hold, measured_state, presence,
                   config, mode: str = "active", name: str = "supervisor"):
    """Put a :class:`SafetySupervisor` between a controller's ``command`` port and the plant.

    ``gravity_hold``, ``measured_state`` and ``presence`` (None: always present) are output ports;
    adds an ``estop`` constant source (0; change it in the context to stop). Returns
    ``(supervisor, estop_source)``.
    """
    model = PlantModel(trainer.plant, trainer.permutation)
    sup = builder.AddNamedSystem(name, SafetySupervisor(config, mode, model))
    estop = builder.AddNamedSystem(f"{name}_estop", ConstantVectorSource(np.zeros(1)))
    if presence is None:
        presence = builder.AddNamedSystem(f"{name}_presence_always",
                                          ConstantVectorSource(np.ones(2))).get_output_port()
    builder.Connect(command, sup.GetInputPort("actuation_command"))
    builder.Connect(gravity_hold, sup.GetInputPort("gravity_hold"))
    builder.Connect(measured_state, sup.GetInputPort("measured_state"))
    builder.Connect(presence, sup.GetInputPort("presence"))
    builder.Connect(estop.get_output_port(), sup.GetInputPort("estop"))
    builder.Connect(sup.GetOutputPort("actuation"), trainer.actuation)
    return sup, estop


def build_supervised_guidance(scenario):
    """Complete guidance (active mode) with the supervisor between the computed-torque controller and
    the plant: plant, encoders, hand, reference, controller, supervisor. Returns a dict of handles
    (``diagram``, ``plant``, ``permutation``, ``trajectory``, ``supervisor``, ``estop``, ``hand``,
    loggers ``log_state``, ``log_flags``, ``log_presence`` at 1 kHz)."""
    from pydrake.systems.primitives import LogVectorOutput

    from iras_drake.diagram import _reference, add_trajectory_source
    from iras_drake.systems.computed_torque import ComputedTorqueController
    from iras_drake.systems.encoder import Encoders
    from iras_drake.systems.hand import SimulatedHand
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.friction import JointFriction

    builder = DiagramBuilder()
    has_hand = scenario.hand.mode != "none"
    trainer = add_trainer_plant(builder, scenario.plant, n_force_inputs=1 if has_hand else 0)
    if trainer.friction is not None:
        zero = builder.AddNamedSystem("no_haptic_output", ConstantVectorSource(np.zeros(N_JOINTS)))
        builder.Connect(zero.get_output_port(), trainer.friction.GetInputPort("haptic_force_desired"))
    enc = builder.AddNamedSystem("encoders", Encoders(scenario.sensors.encoder_quantisation))
    builder.Connect(trainer.state, enc.get_input_port())
    traj = _reference(scenario)
    src, desired_state, desired_acc = add_trajectory_source(builder, traj)
    est = JointFriction(scenario.plant.friction.per_arm())
    if trainer.friction is not None:
        est.bands = trainer.friction.law.bands
    ctrl = builder.AddNamedSystem("controller",
                                  ComputedTorqueController(trainer.urdf, scenario.controller, est))
    measured = enc.GetOutputPort("measured_state")
    builder.Connect(measured, ctrl.GetInputPort("measured_state"))
    builder.Connect(desired_state, ctrl.GetInputPort("desired_state"))
    builder.Connect(desired_acc, ctrl.GetInputPort("desired_acceleration"))
    hand, presence = None, None
    if has_hand:
        hand = builder.AddNamedSystem("hand", SimulatedHand(scenario.hand))
        builder.Connect(trainer.state, hand.GetInputPort("state"))
        builder.Connect(hand.GetOutputPort("hand_force"), trainer.generalized_force_inputs[0])
        if scenario.hand.mode == "intent":
            builder.Connect(desired_state, hand.GetInputPort("intended_state"))
        presence = hand.GetOutputPort("presence")
    sup, estop = add_supervisor(builder, trainer, ctrl.GetOutputPort("actuation"),
                                ctrl.GetOutputPort("gravity_hold"), measured, presence, scenario.supervisor,
                                "active")
    logs = {"log_state": LogVectorOutput(trainer.state, builder, 1e-3),
            "log_flags": LogVectorOutput(sup.GetOutputPort("supervisor_flags"), builder, 1e-3)}
    if presence is not None:
        logs["log_presence"] = LogVectorOutput(presence, builder, 1e-3)
    diagram = builder.Build()
    return {"diagram": diagram, "plant": trainer.plant, "permutation": trainer.permutation,
            "trajectory": traj, "supervisor": sup, "estop": estop, "hand": hand, "controller": ctrl, **logs}


def presence_stop_time(built: dict, leave_at_s: float, duration_s: float, rest_speed=None,
                       context=None) -> float:
    """Simulate ``build_supervised_guidance`` output (or read ``context`` if given, already
    simulated) and return the time (s) from the hand leaving (``leave_at_s``) until both arms are at
    rest for good (every joint below ``rest_speed``, default the supervisor's), or ``inf``."""
    from pydrake.systems.analysis import Simulator

    diagram, plant, perm = built["diagram"], built["plant"], built["permutation"]
    ctx = context
    if ctx is None:
        ctx = diagram.CreateDefaultContext()
        plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
        plant.SetPositions(plant_ctx, perm.T @ built["trajectory"].q[0])
        sim = Simulator(diagram, ctx)
        sim.Initialize()
        sim.AdvanceTo(duration_s)
    log = built["log_state"].FindLog(ctx)
    t, v = log.sample_times(), log.data()[N_JOINTS:].T
    sup_cfg = built["supervisor"].law.config
    rest = np.tile(sup_cfg.rest_speed, 2) if rest_speed is None else np.asarray(rest_speed)
    at_rest = np.all(np.abs(v) < rest, axis=1)
    after = np.flatnonzero((t >= leave_at_s) & at_rest)
    # at rest from then on (not a zero crossing)
    for k in after:
        if np.all(at_rest[k:]):
            return float(t[k] - leave_at_s)
    return float("inf")


# --- the friction experiment (3.4.2) on the diagram ---------------------------------------------


def _progress(i: int, n: int, label: str) -> None:
    step = max(1, n // 20)
    if i % step == 0 or i == n:
        print(f"\r{label}: {i}/{n} strokes", end="" if i < n else "\n", file=sys.stderr, flush=True)


def experiment_speeds(cfg, axis: str) -> np.ndarray:
    """Target speeds (levels, reps) of one axis; the same for every method (paired comparison)."""
    rng = np.random.default_rng([cfg.seed, list(EXPERIMENT_JOINT).index(axis)])
    return stroke_speeds(len(cfg.levels_n), cfg.repetitions, cfg.v_min_mps, cfg.v_max_mps,
                         cfg.speed_jitter, rng)


def run_friction_method(built, progress: bool = True) -> dict[str, FrictionSamples]:
    """The 3.4.2 experiment on a diagram built for ``friction_id`` (its compensation method).

    Per level and repetition one simulation: the left handle pushed along pitch and the right one
    along yaw, both against the level's output, each at its own target speed. Returns the
    samples per axis (speeds m/s at the contact, forces N at the contact).
    """
    from pydrake.systems.analysis import Simulator

    scenario = built.scenario
    cfg = scenario.friction_id
    hand_cfg = scenario.hand
    diagram, plant = built.diagram, built.plant
    perm = built.extra["permutation"]
    model = PlantModel(plant, perm)
    radii = axis_radii(scenario.compensation.axes())
    systems = built.systems
    intent_src, fdes_src = systems["user_intent"], systems["haptic_force_desired"]
    logs = built.loggers
    dt_log = 1.0 / scenario.logging.rate_hz
    speeds = {ax: experiment_speeds(cfg, ax) for ax in cfg.axes}
    t_total = cfg.ramp_s + cfg.settle_s + cfg.steady_s
    t_grid = np.arange(0.0, t_total + 1e-9, 0.002)
    every = max(1, int(round(cfg.sample_period_s / dt_log)))
    t_first = 0.0 if cfg.record_ramp else cfg.ramp_s + cfg.settle_s
    out = {ax: [] for ax in cfg.axes}
    n_runs = len(cfg.levels_n) * cfg.repetitions
    q0 = EXPERIMENT_START.copy()
    # the hand spring about each pushed joint at the start pose (for the pre-load)
    k_joint = {}
    for ax, j in EXPERIMENT_JOINT.items():
        s = q0[(j // N_ARM_JOINTS) * N_ARM_JOINTS + 3] - hand_cfg.handle_offset_m
        k_joint[ax] = hand_cfg.stiffness * s * s
    run = 0
    for li, level in enumerate(cfg.levels_n):
        for rep in range(cfg.repetitions):
            f_des = np.zeros(N_JOINTS)
            q_int = np.tile(q0, (t_grid.size, 1))
            for ax in cfg.axes:
                j = EXPERIMENT_JOINT[ax]
                r = radii[j]
                pos, _ = intended_motion(t_grid, speeds[ax][li, rep], cfg.ramp_s)
                q_int[:, j] += level * r / k_joint[ax] + pos / r
                f_des[j] = -level
            intent_src.UpdateTrajectory(PiecewisePolynomial.FirstOrderHold(t_grid, q_int.T))
            ctx = built.create_context()
            fdes_src.get_mutable_source_value(fdes_src.GetMyMutableContextFromRoot(ctx)).set_value(f_des)
            plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
            plant.SetPositions(plant_ctx, perm.T @ q0)
            sim = Simulator(diagram, ctx)
            sim.Initialize()
            sim.AdvanceTo(t_total)
            st = logs["state"].FindLog(ctx)
            wr = logs["handle_wrench"].FindLog(ctx)
            t = st.sample_times()
            x = st.data().T
            w = wr.data().T
            n = min(len(t), len(w))
            acc = np.gradient(x[:n, N_JOINTS:], t[:n], axis=0)
            keep = np.flatnonzero(t[:n] >= t_first + dt_log)[::every]
            keep = keep[(keep > 0) & (keep < n - 1)]
            for ax in cfg.axes:
                j = EXPERIMENT_JOINT[ax]
                r = radii[j]
                v_c = x[keep, N_JOINTS + j] * r
                fr = np.empty(keep.size)
                for i, k in enumerate(keep):
                    q = x[k, :N_JOINTS]
                    tau_hand = wrench_to_joint(q, w[k], hand_cfg.handle_offset_m)
                    meas = tau_hand[j] / r
                    inertial = (model.mass_matrix(q)[j] @ acc[k]) / r if cfg.record_ramp else 0.0
                    fr[i] = meas - level - inertial
                out[ax].append(FrictionSamples(v_c, np.full(keep.size, level), fr,
                                               np.full(keep.size, li), np.full(keep.size, rep)))
            run += 1
            if progress:
                _progress(run, n_runs, f"friction-id [{scenario.compensation.method}]")
    return {ax: FrictionSamples.concat(parts) for ax, parts in out.items()}


def friction_scenario(scenario, method: str, fits: dict | None = None):
    """A copy of ``scenario`` with ``compensation.method = method`` and, if given, the identified
    eq 3.17 parameters (``fits``: axis -> StribeckParams) for the compensation."""
    kw = {"method": method}
    if fits:
        kw.update({ax: dataclasses.replace(p, radius_m=getattr(scenario.compensation, ax).radius_m)
                   for ax, p in fits.items()})
        kw["params_file"] = None
    comp = dataclasses.replace(scenario.compensation, **kw)
    return dataclasses.replace(scenario, compensation=comp)


@dataclasses.dataclass
class FrictionExperimentResult:
    """Everything the 3.4.2 experiment produced: samples, surfaces, fits and figures of merit."""

    samples: dict  # method -> axis -> FrictionSamples
    surfaces: dict  # method -> axis -> BinnedSurface
    fits: dict  # axis -> FitResult
    truth: dict  # axis -> StribeckParams of the plant
    metrics: dict  # axis -> {...} (JSON-ready)


def run_friction_experiment(scenario, progress: bool = True, compensation_params: dict | None = None
                            ) -> FrictionExperimentResult:
    """All methods of ``scenario.friction_id``: identify with ``none``, fit eq 3.17, then run the
    compensated methods with the identified parameters; volume reduction and maximum residual
    per method and axis (3.4.2), fit statistics (Table 3-3), fit error against the plant's truth.

    ``compensation_params`` (axis -> StribeckParams) makes the compensated runs use those instead
    of this run's fit (e.g. a model identified before the friction changed with wear)."""
    from iras_drake.diagram import build_diagram
    from iras_drake.trainer.friction_id import (
        bin_samples,
        fit_eq317,
        max_residual,
        rms_vs_truth,
        surface_volume,
        volume_reduction_pct,
    )

    cfg = scenario.friction_id
    if cfg is None:
        from iras_drake.control.config import FrictionIdConfig

        cfg = FrictionIdConfig()
        scenario = dataclasses.replace(scenario, friction_id=cfg)
    truth_axes = scenario.plant.friction.per_arm()
    truth = {"pitch": truth_axes[0], "yaw": truth_axes[1]}
    samples, surfaces, fits = {}, {}, {}
    order = ["none"] + [m for m in cfg.methods if m != "none"]
    for method in order:
        params = compensation_params or {ax: f.params for ax, f in fits.items()}
        sc = friction_scenario(scenario, method, params)
        built = build_diagram(sc)
        samples[method] = run_friction_method(built, progress=progress)
        surfaces[method] = {ax: bin_samples(s, cfg.levels_n, cfg.bin_width_mps, cfg.v_max_mps)
                            for ax, s in samples[method].items()}
        if method == "none":
            for ax, s in samples[method].items():
                fits[ax] = fit_eq317(s, fit_v_s=cfg.fit_v_s, v_min=cfg.fit_v_min_mps,
                                     radius_m=truth[ax].radius_m)
    metrics = {}
    for ax in cfg.axes:
        base = surfaces["none"][ax]
        rms = rms_vs_truth(fits[ax].params, truth[ax], cfg.levels_n, base.v_centers)
        m = {"fit": fits[ax].to_json(), "fit_rms_error_vs_truth_N": rms,
             "truth": {k: float(getattr(truth[ax], k)) for k in ("mu_e", "a2", "a1", "a0", "v_s")},
             "none": {"volume_n2_m_per_s": surface_volume(base), "max_residual_N": max_residual(base)}}
        for method in order[1:]:
            s = surfaces[method][ax]
            m[method] = {"volume_reduction_pct": volume_reduction_pct(base, s),
                         "max_residual_N": max_residual(s)}
        metrics[ax] = m
    return FrictionExperimentResult(samples, surfaces, fits, truth, metrics)


__all__ = ["wire_haptics", "trainee_trajectory", "run_friction_method", "friction_scenario",
           "run_friction_experiment", "FrictionExperimentResult", "add_supervisor",
           "build_supervised_guidance", "presence_stop_time",
           "experiment_speeds", "EXPERIMENT_JOINT", "EXPERIMENT_START"]
