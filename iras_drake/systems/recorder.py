"""LeafSystem that records the plant into a trial file (acquisition mode, thesis 1.2 / 3.2.5).

:class:`Recorder` -- input ``state`` (20: q (10, project order, rad / m), v (10)) and the optional
inputs ``handle_wrench`` (12: per arm fx fy fz N, tx ty tz N*m), ``tool_id`` (2), ``footswitch``
(1, pressed > 0.5), ``subtask`` (1) and ``primitive`` (2) (ground-truth labels, -1 unknown) and
``events`` (abstract: the cumulative tuple of patient events, objects with ``time``, ``kind``,
``arm``, ``position``). Unconnected optional inputs record their defaults (zeros, tool 0, not
pressed, no labels). A periodic publish at ``rate_hz`` (100, 14 or 8.3 Hz in the thesis) samples
what the plant did -- not what the operator intended -- and appends one frame to the current
:class:`~iras_drake.data.format.TrialWriter`; between :meth:`Recorder.start` and
:meth:`Recorder.stop` nothing else is needed. Frame times are simulation times (s).

:func:`build_acquisition` wires acquisition in simulation: a synthetic surgeon's hand (the
``intent`` mode of :class:`~iras_drake.systems.hand.SimulatedHand`, pulled towards the planned
joint trajectory of a synthetic trial) drives the passive trainer plant (friction, gravity held by
the passive-mode :class:`~iras_drake.systems.force_controller.ForceController` with zero desired
haptic force), the force sensors measure the hand's wrench, and the recorder records the plant
with the plan's labels, tools and footswitch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from iras_drake.conventions import N_JOINTS
from iras_drake.data.format import TrialWriter, cp_from_js
from iras_drake.data.trial import Event, Trial, TrialMeta


class Recorder(LeafSystem):
    """Samples the plant at ``rate_hz`` and writes frames; see the module docstring for ports."""

    def __init__(self, rate_hz: float = 100.0) -> None:
        super().__init__()
        if not (isinstance(rate_hz, int | float) and np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be a finite number > 0")
        self.rate_hz = float(rate_hz)
        self._state = self.DeclareVectorInputPort("state", 2 * N_JOINTS)
        self._wrench = self.DeclareVectorInputPort("handle_wrench", 12)
        self._tool = self.DeclareVectorInputPort("tool_id", 2)
        self._foot = self.DeclareVectorInputPort("footswitch", 1)
        self._subtask = self.DeclareVectorInputPort("subtask", 1)
        self._prim = self.DeclareVectorInputPort("primitive", 2)
        self._events = self.DeclareAbstractInputPort("events", AbstractValue.Make(()))
        self.DeclarePeriodicPublishEvent(1.0 / self.rate_hz, 0.0, self._sample)
        self._writer: TrialWriter | None = None
        self._n_events = 0
        self._t0 = 0.0
        self.frames_recorded = 0

    @property
    def writer(self) -> TrialWriter | None:
        """The writer of the trial being recorded (None between trials)."""
        return self._writer

    def start(self, path: str | Path, meta: TrialMeta, labels: bool = False, t0: float | None = 0.0,
              **writer_kw) -> TrialWriter:
        """Begin a trial at ``path``; ``labels`` records the ``subtask``/``primitive`` inputs; frame
        times are simulation time minus ``t0`` (s); ``t0=None``: the first recorded frame is time 0."""
        if self._writer is not None:
            raise RuntimeError(f"a trial is being recorded to {self._writer.path}; stop it first")
        meta = dataclasses.replace(meta, rate_hz=self.rate_hz, extra=dict(meta.extra))
        optional = ("subtask", "primitive") if labels else ()
        self._writer = TrialWriter(path, meta, optional=optional, **writer_kw)
        self._n_events = 0
        self._t0 = None if t0 is None else float(t0)
        self.frames_recorded = 0
        return self._writer

    def stop(self, meta: TrialMeta | None = None, events: list[Event] | None = None) -> Path:
        """Finish the trial (extra ``events`` are added first); returns its path."""
        if self._writer is None:
            raise RuntimeError("no trial is being recorded")
        w, self._writer = self._writer, None
        if meta is not None:
            meta = dataclasses.replace(meta, rate_hz=self.rate_hz)
        for e in events or ():
            w.add_event(e)
        return w.close(meta)

    def abort(self) -> None:
        """Stop without marking the trial complete."""
        if self._writer is not None:
            self._writer.abort()
            self._writer = None

    def _sample(self, context) -> None:
        w = self._writer
        if w is None:
            return
        x = self._state.Eval(context)
        q, v = x[:N_JOINTS], x[N_JOINTS:]
        wrench = self._wrench.Eval(context).reshape(2, 6) if self._wrench.HasValue(context) else None
        tool = np.rint(self._tool.Eval(context)) if self._tool.HasValue(context) else (0, 0)
        foot = bool(self._foot.Eval(context)[0] > 0.5) if self._foot.HasValue(context) else False
        extra = {}
        if "subtask" in w.fields:
            has_s, has_p = self._subtask.HasValue(context), self._prim.HasValue(context)
            extra["subtask"] = np.rint(self._subtask.Eval(context)[0]) if has_s else -1
            extra["primitive"] = np.rint(self._prim.Eval(context)) if has_p else (-1, -1)
        if self._t0 is None:
            self._t0 = context.get_time()
        if self._events.HasValue(context):
            evs = self._events.Eval(context)
            for e in list(evs)[self._n_events:]:
                w.add_event(Event(float(e.time) - self._t0, str(e.kind), str(getattr(e, "arm", "")),
                                  tuple(float(p) for p in getattr(e, "position", (0.0, 0.0, 0.0))),
                                  dict(getattr(e, "info", {}) or {})))
            self._n_events = len(evs)
        if self._t0 is None:
            self._t0 = context.get_time()
        t = context.get_time() - self._t0
        if t < -1e-12:
            return
        w.append(t, q, v, cp_from_js(q[None])[0], wrench, foot, tool, **extra)
        self.frames_recorded += 1


# --- acquisition in simulation ---------------------------------------------------------------


@dataclass
class Acquisition:
    """The acquisition diagram and handles: ``recorder``, ``plan`` (the synthetic trial driven),
    ``plant``, ``permutation`` (project order -> plant order), ``systems`` by name."""

    diagram: object
    recorder: Recorder
    plan: Trial | None
    plant: object
    permutation: np.ndarray
    systems: dict = field(default_factory=dict)
    start_q: np.ndarray | None = None

    def set_plan(self, plan: Trial) -> None:
        """Drive the next acquisition with another synthetic trial (same diagram, no rebuild).

        Only for diagrams from :func:`build_acquisition` with a plan."""
        intent, labels = self.systems.get("surgeon_intent"), self.systems.get("plan_labels")
        if intent is None or labels is None:
            raise ValueError("set_plan: this acquisition is not driven by a plan (build_acquisition(plan))")
        from pydrake.trajectories import PiecewisePolynomial

        intent.UpdateTrajectory(_intent_spline(plan))
        labels.UpdateTrajectory(PiecewisePolynomial.ZeroOrderHold(*_label_knots(plan)))
        self.plan = plan

    def create_context(self):
        """A root context with the plant at rest at the plan's first frame (or the operator's start)."""
        ctx = self.diagram.CreateDefaultContext()
        pc = self.plant.GetMyMutableContextFromRoot(ctx)
        q0 = self.plan.measured_js[0] if self.plan is not None else self.start_q
        self.plant.SetPositions(pc, self.permutation.T @ q0)
        self.plant.SetVelocities(pc, np.zeros(N_JOINTS))
        return ctx


def _intent_spline(plan: Trial):
    """C2 cubic spline through the plan's joints with zero end velocities."""
    from pydrake.trajectories import PiecewisePolynomial

    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        plan.time, plan.measured_js.T, np.zeros(N_JOINTS), np.zeros(N_JOINTS))


def _label_knots(plan: Trial) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold knots of [subtask, primitive (2), tool_id (2), footswitch] (6 rows)."""
    n = plan.n_frames
    sub = plan.subtask if plan.subtask is not None else np.full(n, -1)
    prim = plan.primitive if plan.primitive is not None else np.full((n, 2), -1)
    values = np.column_stack([sub, prim, plan.tool_id, plan.footswitch.astype(float)])
    tt = np.append(plan.time, plan.time[-1] + 1.0)
    return tt, np.vstack([values, values[-1:]]).T.astype(float)


def build_acquisition(plan: Trial | None, rate_hz: float = 100.0, plant_cfg=None, hand_cfg=None,
                      force_cfg=None, sensor_noise: bool = True, meshcat=None,
                      passive: str = "gravity_off", operator=None) -> Acquisition:
    """Wire a synthetic surgeon's hand driving the passive trainer, recorded at ``rate_hz``.

    ``plan``: a synthetic trial (its joints are the intent; its labels, tools and footswitch are
    fed to the recorder). ``plant_cfg``: :class:`iras_drake.trainer.config.PlantConfig` (default:
    friction and gravity on); ``hand_cfg``: :class:`iras_drake.operator.hand.HandConfig` (default: a
    firm ``intent`` grip of 400 N/m, 8 N*s/m at the handle). ``passive``: how the unpowered
    trainer holds its instruments against gravity -- ``gravity_off`` (perfect gravity
    compensation: the plant without gravity and zero actuation; fast) or ``force_control`` (the
    passive-mode force controller of eq 3.10-3.12 with zero desired haptic force; about 3x slower).
    ``operator``: instead of a plan, a system with outputs ``intended_state`` (20), ``tool_id`` (2)
    and ``footswitch`` (1) and an attribute ``start_q`` -- the browser teleoperation -- drives the hand.
    """
    if (plan is None) == (operator is None):
        raise ValueError("build_acquisition: give exactly one of plan (a synthetic trial) and operator")
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from iras_drake.operator.hand import HandConfig
    from iras_drake.systems.force_controller import ForceController, PlantModel
    from iras_drake.systems.force_sensor import ForceSensors, noise_vector
    from iras_drake.systems.hand import SimulatedHand
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import PlantConfig

    if passive not in ("gravity_off", "force_control"):
        raise ValueError(f"passive = {passive!r}: must be 'gravity_off' or 'force_control'")
    plant_cfg = plant_cfg or PlantConfig()
    if passive == "gravity_off":
        plant_cfg = dataclasses.replace(plant_cfg, gravity=False)
    hand_cfg = hand_cfg or HandConfig(mode="intent", stiffness=400.0, damping=8.0, roll_stiffness=0.2,
                                      roll_damping=0.004, grasp_stiffness=0.2, grasp_damping=0.002)
    if hand_cfg.mode != "intent":
        raise ValueError(f"hand.mode = {hand_cfg.mode!r}: acquisition needs the 'intent' mode")
    b = DiagramBuilder()
    trainer = add_trainer_plant(b, plant_cfg, n_force_inputs=1)
    systems: dict = {"plant": trainer.plant}
    if plan is not None:
        intent = b.AddNamedSystem("surgeon_intent", TrajectorySource(_intent_spline(plan),
                                                                     output_derivative_order=1))
        intent_port = intent.get_output_port()
    else:
        intent = b.AddNamedSystem("operator", operator)
        intent_port = operator.GetOutputPort("intended_state")
    hand = b.AddNamedSystem("hand", SimulatedHand(hand_cfg))
    b.Connect(trainer.state, hand.GetInputPort("state"))
    b.Connect(intent_port, hand.GetInputPort("intended_state"))
    b.Connect(hand.GetOutputPort("hand_force"), trainer.generalized_force_inputs[0])
    noise = noise_vector(0.0125, 0.0625e-3) if sensor_noise else np.zeros(12)
    sensors = b.AddNamedSystem("force_sensors", ForceSensors(1000.0, noise, 0))
    b.Connect(hand.GetOutputPort("hand_wrench"), sensors.GetInputPort("wrench"))
    zero = b.AddNamedSystem("no_haptic_force", ConstantVectorSource(np.zeros(N_JOINTS)))
    ctrl = None
    if passive == "force_control":
        model = PlantModel(trainer.plant, trainer.permutation)
        ctrl = b.AddNamedSystem("force_controller", ForceController(model, force_cfg))
        b.Connect(trainer.state, ctrl.GetInputPort("measured_state"))
        b.Connect(sensors.GetOutputPort("handle_wrench"), ctrl.GetInputPort("handle_wrench"))
        b.Connect(zero.get_output_port(), ctrl.GetInputPort("haptic_force_desired"))
        b.Connect(zero.get_output_port(), ctrl.GetInputPort("friction_compensation"))
        b.Connect(ctrl.GetOutputPort("actuation_command"), trainer.actuation)
    else:
        b.Connect(zero.get_output_port(), trainer.actuation)
    if trainer.friction is not None:
        b.Connect(zero.get_output_port(), trainer.friction.GetInputPort("haptic_force_desired"))
    rec = b.AddNamedSystem("recorder", Recorder(rate_hz))
    b.Connect(trainer.state, rec.GetInputPort("state"))
    b.Connect(sensors.GetOutputPort("handle_wrench"), rec.GetInputPort("handle_wrench"))
    if plan is not None:
        lab = b.AddNamedSystem("plan_labels", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            *_label_knots(plan))))
        systems["plan_labels"] = lab
        split = b.AddNamedSystem("plan_labels_split", Demultiplexer([1, 2, 2, 1]))
        b.Connect(lab.get_output_port(), split.get_input_port())
        for i, port in enumerate(("subtask", "primitive", "tool_id", "footswitch")):
            b.Connect(split.get_output_port(i), rec.GetInputPort(port))
    else:
        b.Connect(operator.GetOutputPort("tool_id"), rec.GetInputPort("tool_id"))
        b.Connect(operator.GetOutputPort("footswitch"), rec.GetInputPort("footswitch"))
    systems.update(hand=hand, force_sensors=sensors, recorder=rec)
    systems["surgeon_intent" if plan is not None else "operator"] = intent
    if ctrl is not None:
        systems["force_controller"] = ctrl
    if trainer.friction is not None:
        systems["friction"] = trainer.friction
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        systems["visualizer"] = MeshcatVisualizer.AddToBuilder(b, trainer.scene_graph, meshcat)
    diagram = b.Build()
    diagram.set_name("acquisition")
    start_q = None if operator is None else np.asarray(operator.start_q, float)
    return Acquisition(diagram, rec, plan, trainer.plant, trainer.permutation, systems, start_q)


def build_acquisition_diagram(plan: Trial, rate_hz: float = 100.0, scenario=None, work_dir=None,
                              meshcat=None) -> Acquisition:
    """Acquisition through the project's one Diagram (:func:`iras_drake.diagram.build_diagram`): the
    ``passive`` mode (force controller with zero desired haptic force, friction compensation and
    safety supervisor, as in the thesis' passive mode), the hand in its ``intent`` mode following
    the plan (handed to the scenario as a CSV trajectory written to ``work_dir``), and the
    scenario's recorder at ``rate_hz``. The plan's labels, tools and footswitch are attached to the
    recorded frames by time after the run (:func:`acquire` does it), since the passive mode has no
    label inputs. ``scenario``: a :class:`iras_drake.scenario.Scenario` to start from (its mode,
    hand intent, trajectory and recorder are overridden)."""
    import tempfile

    from iras_drake.conventions import JOINT_NAMES
    from iras_drake.diagram import build_diagram
    from iras_drake.operator.hand import HandConfig
    from iras_drake.scenario import RecorderConfig, Scenario, TrajectoryConfig

    work = Path(work_dir or tempfile.mkdtemp(prefix="iras-acq-"))
    csv = work / f"plan_{plan.meta.subject}_{plan.meta.trial_number}.csv"
    np.savetxt(csv, np.column_stack([plan.time, plan.measured_js]), delimiter=",",
               header=",".join(["time", *JOINT_NAMES]), comments="")
    sc = scenario or Scenario(name="acquisition")
    hand = sc.hand if sc.hand.mode == "intent" else HandConfig(
        mode="intent", stiffness=400.0, damping=8.0, roll_stiffness=0.2, roll_damping=0.004,
        grasp_stiffness=0.2, grasp_damping=0.002)
    sc = dataclasses.replace(sc, mode="passive", hand=hand,
                             trajectory=TrajectoryConfig(source="csv", path=str(csv),
                                                         duration_s=float(plan.time[-1]) or 1.0),
                             recorder=RecorderConfig(rate_hz=rate_hz))
    try:
        built = build_diagram(sc, meshcat=meshcat)
    finally:
        if work_dir is None:  # the trajectory is read while building
            csv.unlink(missing_ok=True)
            work.rmdir()
    acq = Acquisition(built.diagram, built.systems["recorder"], plan, built.plant, built.extra["permutation"],
                      dict(built.systems))
    acq.systems["built"] = built
    return acq


def _attach_plan_labels(path: Path, plan: Trial) -> None:
    """Give a recorded trial the plan's labels, tools and footswitch at its frame times."""
    from iras_drake.data.format import load_trial, save_trial

    t = load_trial(path)
    idx = np.clip(np.searchsorted(plan.time, t.time + 1e-9, side="right") - 1, 0, plan.n_frames - 1)
    if plan.subtask is not None:
        t.subtask = plan.subtask[idx]
    if plan.primitive is not None:
        t.primitive = plan.primitive[idx]
    t.tool_id = plan.tool_id[idx]
    t.footswitch = plan.footswitch[idx]
    t.meta.extra.pop("complete", None)
    save_trial(t, path, overwrite=True)


def acquire(acq: Acquisition, path: str | Path, meta: TrialMeta | None = None,
            duration_s: float | None = None, progress=None) -> Path:
    """Run one acquisition and record it to ``path``; returns the path.

    ``meta`` defaults to the plan's (its ``extra`` gains ``"acquired": True``); the plan's events
    are written with the trial (``info["source"] = "plan"``, ``info["frame"]`` at the recorder's
    rate). ``progress(t, total)`` is called about once per simulated second.
    """
    from pydrake.systems.analysis import Simulator

    plan = acq.plan
    total = float(plan.time[-1] if duration_s is None else min(duration_s, plan.time[-1]))
    m = meta or TrialMeta(**{**vars(plan.meta), "extra": dict(plan.meta.extra)})
    m.extra["acquired"] = True
    m.extra["plan_rate_hz"] = plan.meta.rate_hz
    m.extra.pop("segments", None)  # frame numbers of the plan do not apply at the recorder's rate
    ctx = acq.create_context()
    sim = Simulator(acq.diagram, ctx)
    via_diagram = "built" in acq.systems
    acq.recorder.start(path, m, labels=not via_diagram)
    try:
        sim.Initialize()
        t = 0.0
        while t < total - 1e-12:
            t = min(total, t + 1.0)
            sim.AdvanceTo(t)
            if progress:
                progress(t, total)
    except BaseException:
        acq.recorder.abort()
        raise
    r = acq.recorder.rate_hz
    # the surgeon's planned events (a patient model in the diagram adds its own, simulated ones)
    events = [Event(e.time, e.kind, e.arm, e.position,
                    {**e.info, "source": "plan", "frame": int(np.ceil(e.time * r - 1e-9))})
              for e in plan.events if e.time <= total]
    m.landmarks = _rescaled_landmarks(plan, acq.recorder.rate_hz, acq.recorder.frames_recorded)
    out = acq.recorder.stop(m, events)
    if via_diagram:
        _attach_plan_labels(out, plan)
    return out


def _rescaled_landmarks(plan: Trial, rate_hz: float, n_frames: int) -> dict[str, int]:
    """The plan's ``<subtask>_start``/``_end`` frames at the recorder's rate: a subtask starting at
    plan frame k starts at the first recorded frame at or after time k / plan rate (the labels are
    held from the plan's frames)."""
    p = plan.meta.rate_hz
    starts = {}
    for name in plan.meta.subtask_names:
        k = plan.meta.landmarks.get(f"{name}_start")
        if k is not None:
            j = int(np.ceil(plan.time[k] * rate_hz - 1e-9))
            if j < n_frames:
                starts[name] = j
    out: dict[str, int] = {}
    order = sorted(starts, key=starts.get)
    for i, name in enumerate(order):
        out[f"{name}_start"] = starts[name]
        out[f"{name}_end"] = (starts[order[i + 1]] - 1) if i + 1 < len(order) else n_frames - 1
    del p
    return out
