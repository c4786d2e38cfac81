"""The reference and per-trial sources: what the controllers track and what the operator intends."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import Demultiplexer, TrajectorySource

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


@dataclass
class PlanHandles:
    """The trial player: ``intended_state`` (20) and the split ``signals`` (``subtask`` 1,
    ``primitive`` 2, ``tool_id`` 2, ``footswitch`` 1)."""

    system: TrialPlayer
    intended_state: OutputPort
    subtask: OutputPort
    primitive: OutputPort
    tool_id: OutputPort
    footswitch: OutputPort


def add_trial_plan(builder: DiagramBuilder, default: TrialPlan) -> PlanHandles:
    """The per-trial plan (in the context; ``default`` in a fresh one)."""
    player = builder.AddNamedSystem("trial_plan", TrialPlayer(default))
    assert len(SIGNALS) == 6
    split = builder.AddNamedSystem("trial_signals", Demultiplexer([1, 2, 2, 1]))
    builder.Connect(player.GetOutputPort("signals"), split.get_input_port())
    return PlanHandles(player, player.GetOutputPort("intended_state"), *(split.get_output_port(i)
                                                                         for i in range(4)))
