"""The one composition root: one ``add_<part>(builder, config, ports) -> <Part>Handles`` per part,
composed by :func:`build_diagram` from a scenario.

Parts: :func:`~iras_drake.diagram.station.add_station` (plant and sensors),
:func:`~iras_drake.diagram.hand.add_hand`, :func:`~iras_drake.diagram.control.add_position_controller`
(eq 3.9), :func:`~iras_drake.diagram.control.add_force_chain` (eq 3.10-3.12 and friction
compensation), :func:`~iras_drake.diagram.control.add_supervisor`,
:func:`~iras_drake.diagram.phase.add_switch` (the phase switch),
:func:`~iras_drake.diagram.patient.add_patient`,
:func:`~iras_drake.diagram.intention.add_estimator_and_cue`,
:func:`~iras_drake.diagram.recorder.add_recorder`,
:func:`~iras_drake.diagram.visualizer.add_visualizer`, and the sources
(:func:`~iras_drake.diagram.sources.add_reference`, :func:`~iras_drake.diagram.sources.add_trial_inputs`;
the convenience player :func:`~iras_drake.diagram.sources.add_trial_player` drives those inputs from
outside).
See docs/architecture.md.
"""

from iras_drake.diagram.build import EXPERIMENT_START, BuiltDiagram, Parts, build_diagram, trainee_trajectory
from iras_drake.diagram.phase import PHASE_ROUTES, PHASES
from iras_drake.diagram.sources import TRIAL_INPUTS, add_reference, reference_trajectory
from iras_drake.diagram.station import SimulatedStation, StationConfig, StationHandles, add_station
from iras_drake.systems.trial_player import TrialPlan


def set_phase(built: BuiltDiagram, context, phase: str) -> None:
    """Route a training Diagram's ``context`` to ``phase`` (:meth:`BuiltDiagram.set_phase`)."""
    built.set_phase(context, phase)


__all__ = ["BuiltDiagram", "EXPERIMENT_START", "PHASES", "PHASE_ROUTES", "Parts", "SimulatedStation",
           "StationConfig", "StationHandles", "TRIAL_INPUTS", "TrialPlan", "add_reference", "add_station",
           "build_diagram", "reference_trajectory", "set_phase", "trainee_trajectory"]
