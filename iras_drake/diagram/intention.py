"""The estimator-and-cue part: the online stacked-HMM intention estimator (5.1-5.2) choosing the
subtask model of the intention-aware haptic cue (eq 3.13 per subtask)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import ConstantVectorSource

from iras_drake.control.config import HapticCueConfig
from iras_drake.control.intent_cue import IntentAwareCueLaw, subtask_paths
from iras_drake.diagram.station import StationHandles
from iras_drake.errors import ModelError
from iras_drake.systems.gating import gated
from iras_drake.systems.intent_cue import IntentAwareCue


@dataclass
class IntentionHandles:
    """``estimator`` (None when the subtask is forced) and ``cue`` systems; outputs
    ``subtask_posterior`` (n_subtasks), ``primitive`` (2, None when forced), ``estimator_fault``
    (1, None when forced), ``haptic_force_desired`` (10, per axis N), ``cue_force`` (6, per arm
    world-frame tip force N), ``active_subtask`` (1) and ``deviation`` (2, m)."""

    estimator: object | None
    cue: IntentAwareCue
    subtask_posterior: OutputPort
    primitive: OutputPort | None
    estimator_fault: OutputPort | None
    haptic_force_desired: OutputPort
    cue_force: OutputPort
    active_subtask: OutputPort
    deviation: OutputPort


def add_estimator_and_cue(builder: DiagramBuilder, config, cue_config: HapticCueConfig, skill_model,
                          subtask_names: tuple[str, ...], station: StationHandles, radii,
                          gate: bool = True) -> IntentionHandles:
    """``config``: the training mode's section (``recognizer``, ``force_subtask``,
    ``estimator_rate_hz``, ``min_confidence``); ``skill_model`` gives each subtask's cue path."""
    estimator = primitive = fault = None
    if config.force_subtask >= 0:
        post = np.zeros(len(subtask_names))
        post[min(config.force_subtask, len(subtask_names) - 1)] = 1.0
        posterior = builder.AddNamedSystem("forced_subtask", ConstantVectorSource(post)).get_output_port()
    else:
        from iras_drake.conventions import model_exists, resolve_path
        from iras_drake.recognition.stacked import StackedHMM
        from iras_drake.systems.intention_estimator import IntentionEstimator

        rec_path = resolve_path(config.recognizer)
        if not model_exists(rec_path):
            raise ModelError(f"training.recognizer = {config.recognizer!r}: no saved model there")
        estimator = builder.AddNamedSystem("intention_estimator", IntentionEstimator(
            StackedHMM.load(rec_path), config.estimator_rate_hz))
        builder.Connect(station.state, estimator.GetInputPort("state"))
        posterior = estimator.GetOutputPort("subtask_posterior")
        primitive = estimator.GetOutputPort("primitive")
        fault = estimator.GetOutputPort("estimator_fault")
    paths = subtask_paths(skill_model)
    law = IntentAwareCueLaw(cue_config, {subtask_names.index(k): p for k, p in paths.items()},
                            len(subtask_names), config.min_confidence)
    cls = gated(IntentAwareCue) if gate else IntentAwareCue
    cue = builder.AddNamedSystem("intent_cue", cls(law, radii))
    builder.Connect(station.measured_state, cue.GetInputPort("measured_state"))
    builder.Connect(posterior, cue.GetInputPort("subtask_posterior"))
    return IntentionHandles(estimator, cue, posterior, primitive, fault,
                            cue.GetOutputPort("haptic_force_desired"), cue.GetOutputPort("cue_force"),
                            cue.GetOutputPort("active_subtask"), cue.GetOutputPort("deviation"))
