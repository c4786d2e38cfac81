"""The estimator-and-cue part: the online intention estimator choosing the subtask model of the
intention-aware haptic cue (eq 3.13 per subtask). The estimator is the scenario's choice
(``mode.estimator.kind``): the thesis' stacked HMM (5.1-5.2, the default) or the causal segmental
recogniser; both have the same ports, so the cue is the same."""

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
    """``config``: the training mode's section (``recognizer``, ``estimator``, ``force_subtask``,
    ``estimator_rate_hz``, ``min_confidence``); ``skill_model`` gives each subtask's cue path."""
    estimator = primitive = fault = None
    if config.force_subtask >= 0:
        post = np.zeros(len(subtask_names))
        post[min(config.force_subtask, len(subtask_names) - 1)] = 1.0
        posterior = builder.AddNamedSystem("forced_subtask", ConstantVectorSource(post)).get_output_port()
    else:
        estimator = builder.AddNamedSystem("intention_estimator", make_estimator(config, subtask_names))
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


def make_estimator(config, subtask_names: tuple[str, ...]):
    """The online estimator of ``config.estimator.kind`` on the model at ``config.recognizer``;
    a missing or unusable model is a :class:`ModelError` before anything runs."""
    from iras_drake.conventions import model_exists, resolve_path

    kind = getattr(getattr(config, "estimator", None), "kind", "stacked_hmm")
    if kind == "segmental":
        return _segmental_estimator(config, subtask_names)
    from iras_drake.recognition.stacked import StackedHMM
    from iras_drake.systems.intention_estimator import IntentionEstimator

    rec_path = resolve_path(config.recognizer)
    if not model_exists(rec_path):
        raise ModelError(f"training.recognizer = {config.recognizer!r}: no saved model there")
    return IntentionEstimator(StackedHMM.load(rec_path), config.estimator_rate_hz)


def _segmental_estimator(config, subtask_names: tuple[str, ...]):
    from iras_drake.conventions import resolve_path
    from iras_drake.recognition.segmental import SegmentalRecognizer
    from iras_drake.systems.segmental_estimator import SegmentalEstimator

    path = resolve_path(config.recognizer)
    if not path.is_file() and path.suffix != ".npz":
        path = resolve_path(str(config.recognizer) + ".npz")
    if not path.is_file():
        raise ModelError("no saved segmental recogniser there (an .npz of SegmentalRecognizer.save)",
                         field="mode.recognizer", value=config.recognizer)
    model = SegmentalRecognizer.load(path)
    if not model.config.causal:
        raise ModelError("an offline segmental model (causal = false): the online estimator needs one "
                         "fitted with causal = true (iras recognize --online)", file=path,
                         field="mode.recognizer", value=config.recognizer)
    rate = float(config.estimator_rate_hz)
    if model.rate_hz is not None and abs(model.rate_hz - rate) > 1e-6 * model.rate_hz:
        raise ModelError(f"the segmental model was fitted on {model.rate_hz:g} Hz data (its durations "
                         "are counted in those frames)", file=path, field="mode.estimator_rate_hz",
                         value=rate)
    from iras_drake.recognition.online import subtask_columns

    subtask_columns(model, subtask_names, "mode.recognizer", path)
    return SegmentalEstimator(model, subtask_names, rate)
