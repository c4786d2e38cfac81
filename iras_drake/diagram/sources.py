"""The reference and the per-trial inputs: what the controllers track and what the operator intends.

The per-trial inputs (:data:`TRIAL_INPUTS`) are exported input ports of the Diagram that holds the
parts; what drives them (the convenience :func:`add_trial_player`, an operator system, fixed values)
sits outside it (docs/architecture.md, "Composition root")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import Demultiplexer, PassThrough, TrajectorySource

from iras_drake.conventions import N_JOINTS
from iras_drake.errors import ModelError
from iras_drake.systems.trial_player import SIGNALS, TrialPlan, TrialPlayer, joint_spline
from iras_drake.trainer.trajectory import JointTrajectory, builtin_trajectory, load_trajectory_csv


def reference_trajectory(config) -> JointTrajectory:
    """The reference of a scenario's ``trajectory`` section as samples (a skill model's GMR is
    sampled at ``config.rate_hz``). Bad input (a missing file, joints outside the limits) raises."""
    if config.source == "builtin":
        return builtin_trajectory(config.duration_s, config.rate_hz)
    if config.source == "csv":
        return load_trajectory_csv(config.path)

    from iras_drake.conventions import resolve_path
    from iras_drake.learning.pipeline import SkillModel
    from iras_drake.learning.trajectory import GmrTrajectory
    from iras_drake.trainer.trajectory import validate_trajectory

    path = resolve_path(config.path)
    if not path.exists():
        raise ModelError(f"trajectory.path = {config.path!r}: no skill model there")
    gmr = GmrTrajectory(SkillModel.load(path), config.duration_s if config.duration_s > 0 else None)
    t = np.arange(0.0, gmr.duration_s + 0.5 / config.rate_hz, 1.0 / config.rate_hz)
    q = np.array([gmr.evaluate(min(ti, gmr.duration_s))[0] for ti in t])
    return validate_trajectory(t, q, f"skill model {config.path}")


@dataclass
class ReferenceHandles:
    """The reference source: ``desired_state`` (20) and ``desired_acceleration`` (10) outputs,
    the ``trajectory`` samples (None for a GMR source) and the ``system``."""

    system: object
    desired_state: OutputPort
    desired_acceleration: OutputPort
    trajectory: JointTrajectory | None


def add_reference(builder: DiagramBuilder, trajectory: JointTrajectory) -> ReferenceHandles:
    """A C++ TrajectorySource of :func:`~iras_drake.systems.trial_player.joint_spline` through the
    samples, split into ``desired_state`` and ``desired_acceleration``."""
    src = builder.AddNamedSystem("reference", TrajectorySource(joint_spline(trajectory.t, trajectory.q),
                                                               output_derivative_order=2))
    demux = builder.AddNamedSystem("reference_split", Demultiplexer([2 * N_JOINTS, N_JOINTS]))
    builder.Connect(src.get_output_port(), demux.get_input_port())
    return ReferenceHandles(src, demux.get_output_port(0), demux.get_output_port(1), trajectory)


def add_gmr_reference(builder: DiagramBuilder, model) -> ReferenceHandles:
    """A skill model's GMR (eq 4.13) as the reference (joints clipped to the limits)."""
    from iras_drake.systems.gmr_source import GmrTrajectorySource

    ref = builder.AddNamedSystem("reference", GmrTrajectorySource(model, limit_policy="clip"))
    return ReferenceHandles(ref, ref.GetOutputPort("desired_state"),
                            ref.GetOutputPort("desired_acceleration"), None)


#: The per-trial inputs of a Diagram whose operator follows a plan: name -> size. ``intended_state``
#: (20: the trainee's intended q then v, project order), ``tool_id`` (2: tool per arm),
#: ``footswitch`` (1: > 0.5 pressed), ``labels`` (3: subtask, primitive left / right; -1 unknown).
TRIAL_INPUTS = {"intended_state": 2 * N_JOINTS, "tool_id": 2, "footswitch": 1, "labels": 3}


@dataclass
class TrialInputs:
    """The per-trial inputs inside the Diagram: the ``inputs`` to export (name -> the input port,
    see :data:`TRIAL_INPUTS`) and the outputs that carry them to the parts (``intended_state``,
    ``tool_id``, ``footswitch``, and the labels split into ``subtask`` 1 and ``primitive`` 2).
    ``default`` is the plan the convenience player plays in a fresh context."""

    inputs: dict[str, InputPort]
    intended_state: OutputPort
    tool_id: OutputPort
    footswitch: OutputPort
    subtask: OutputPort
    primitive: OutputPort
    default: TrialPlan


def add_trial_inputs(builder: DiagramBuilder, default: TrialPlan) -> TrialInputs:
    """The per-trial inputs (C++ pass-throughs, the labels split), to be exported by their names."""
    ins, outs = {}, {}
    for name in ("intended_state", "tool_id", "footswitch"):
        through = builder.AddNamedSystem(name, PassThrough(TRIAL_INPUTS[name]))
        ins[name], outs[name] = through.get_input_port(), through.get_output_port()
    labels = builder.AddNamedSystem("labels", Demultiplexer([1, 2]))
    ins["labels"] = labels.get_input_port()
    return TrialInputs(ins, outs["intended_state"], outs["tool_id"], outs["footswitch"],
                       labels.get_output_port(0), labels.get_output_port(1), default)


def add_trial_player(builder: DiagramBuilder, default: TrialPlan,
                     inputs: dict[str, InputPort]) -> TrialPlayer:
    """The convenience source of the per-trial inputs: a :class:`TrialPlayer` (its plan in the
    context; ``default`` in a fresh one) connected to those of ``inputs`` (name -> an input port
    of the Diagram that holds the parts, see :data:`TRIAL_INPUTS`) that it has."""
    player = builder.AddNamedSystem("trial_plan", TrialPlayer(default))
    assert SIGNALS[:3] == ("subtask", "primitive_left", "primitive_right") and len(SIGNALS) == 6
    split = builder.AddNamedSystem("trial_signals", Demultiplexer([3, 2, 1]))
    builder.Connect(player.GetOutputPort("signals"), split.get_input_port())
    sources = {"intended_state": player.GetOutputPort("intended_state"), "labels": split.get_output_port(0),
               "tool_id": split.get_output_port(1), "footswitch": split.get_output_port(2)}
    for name, port in inputs.items():
        builder.Connect(sources[name], port)
    return player
