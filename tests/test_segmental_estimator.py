"""The causal segmental recogniser as the training Diagram's online intention estimator
(``mode.estimator: {kind: segmental}``): it drives the intention-aware cue in a real Drake run,
its decisions equal ``CausalRecognizer`` stepped by hand and the batch ``predict`` the benchmark
scores, a fresh context is a fresh trial, and unusable models are refused before anything runs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from iras_drake.data.synthetic import cohort
from iras_drake.diagram import TrialPlan, build_diagram
from iras_drake.diagram.intention import make_estimator
from iras_drake.errors import ConfigError, ModelError
from iras_drake.recognition.online import CausalRecognizer
from iras_drake.recognition.protocol import default_segmental_path, label_streams
from iras_drake.recognition.segmental import SegmentalRecognizer
from iras_drake.scenario import load_scenario, scenarios_dir

SCENARIO = scenarios_dir() / "training_session_segmental.yaml"
SUBTASKS = ("dissection", "clearance_check", "clipping", "division")


@pytest.fixture(scope="module")
def built():
    return build_diagram(load_scenario(SCENARIO))


@pytest.fixture(scope="module")
def model():
    return SegmentalRecognizer.load(default_segmental_path())


@pytest.fixture(scope="module")
def trainee():
    """A trainee trial the shipped model was not fitted on (it saw 24 others), and its first
    subtask change (frame index of the last dissection frame)."""
    tr = cohort("cholecystectomy_trainees")[100]
    lab = tr.frame_labels("subtask")[0]
    return tr, int(np.flatnonzero(np.diff(lab) != 0)[0])


def _plan(tr, seconds: float, t0: float = 0.0) -> TrialPlan:
    k = (tr.time >= tr.time[0] + t0) & (tr.time < tr.time[0] + t0 + seconds)
    return TrialPlan.of(tr.time[k] - tr.time[k][0], tr.measured_js[k])


def _signals(built, ctx) -> np.ndarray:
    d = built.diagram
    return np.concatenate([d.GetOutputPort(n).Eval(ctx) for n in
                           ("state", "subtask_posterior", "primitive", "estimator_fault", "cue_force",
                            "active_subtask")])


def test_the_segmental_estimator_drives_the_cue_in_a_simulated_practice_trial(built, trainee):
    from iras_drake.systems.segmental_estimator import SegmentalEstimator

    tr, _ = trainee
    assert isinstance(built.parts.intention.estimator, SegmentalEstimator)
    assert built.scenario.mode.estimator.kind == "segmental"
    d = built.diagram
    ctx = built.create_context(_plan(tr, 2.0), "practice")
    sim = Simulator(d, ctx)
    sim.Initialize()
    sim.AdvanceTo(2.0)
    post = d.GetOutputPort("subtask_posterior").Eval(ctx)
    assert post.shape == (4,) and np.all(post >= 0) and post.sum() == pytest.approx(1.0, abs=1e-9)
    # the trainee is dissecting: the estimator says so, confidently, and the cue follows that subtask
    assert int(np.argmax(post)) == 0 and post[0] > built.scenario.mode.min_confidence
    assert d.GetOutputPort("active_subtask").Eval(ctx)[0] == 0
    assert d.GetOutputPort("estimator_fault").Eval(ctx)[0] == 0.0
    np.testing.assert_array_equal(d.GetOutputPort("primitive").Eval(ctx), [-1.0, -1.0])
    assert np.all(np.isfinite(d.GetOutputPort("state").Eval(ctx)))


def test_two_fresh_contexts_give_identical_runs_alone_and_interleaved(built, trainee):
    from test_diagram_root import _run  # one context per plan, stepped side by side

    tr, _ = trainee
    a, b = _plan(tr, 1.0), _plan(tr, 1.0, t0=40.0)
    (solo_a,), (solo_b,) = _run(built, [a]), _run(built, [b])
    assert not np.array_equal(solo_a, solo_b)
    both = _run(built, [a, b])
    np.testing.assert_array_equal(both[0], solo_a)
    np.testing.assert_array_equal(both[1], solo_b)


class _Replay(LeafSystem):
    """A recorded joint stream as the station's ``state`` (frame k from time k / rate)."""

    def __init__(self, q: np.ndarray, rate: float):
        super().__init__()
        self.data = np.concatenate([q, np.zeros_like(q)], axis=1)
        self.rate = rate
        self.DeclareVectorOutputPort("state", BasicVector(20), self._out)

    def _out(self, context, out):
        k = min(int(np.floor(context.get_time() * self.rate + 1e-6)), len(self.data) - 1)
        out.SetFromVector(self.data[k])


def test_the_system_decides_what_the_causal_recogniser_and_the_batch_predict_decide(model, trainee):
    """A recorded stream across a subtask change through the LeafSystem, through
    ``CausalRecognizer.step_joints`` by hand, and through ``SegmentalRecognizer.predict`` (the
    benchmark's online figure) on the same trial: the same decisions."""
    from iras_drake.systems.segmental_estimator import SegmentalEstimator

    tr, change = trainee
    rate = float(tr.meta.rate_hz)
    n = change + 120
    q = tr.measured_js[:n].copy()
    q[n - 40] = np.nan  # one corrupt sample: skipped, estimate held, fault raised
    b = DiagramBuilder()
    rp = b.AddSystem(_Replay(q, rate))
    est = b.AddSystem(SegmentalEstimator(model, SUBTASKS, rate))
    b.Connect(rp.get_output_port(0), est.GetInputPort("state"))
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = est.GetMyContextFromRoot(sim.get_mutable_context())
    sim.Initialize()
    sub, post, fault = [], [], []
    for k in range(n):
        sim.AdvanceTo((k + 0.5) / rate)
        sub.append(est.GetOutputPort("subtask").Eval(ctx)[0])
        post.append(est.GetOutputPort("subtask_posterior").Eval(ctx).copy())
        fault.append(est.GetOutputPort("estimator_fault").Eval(ctx)[0])
    hand = CausalRecognizer(model, rate)
    cols = [list(model.label_names).index(s) for s in SUBTASKS]  # decoder classes are 0..3 here
    h_lab, h_post, h_fault = [], [], []
    for x in q:
        h_lab.append(hand.step_joints(x))
        h_post.append(hand.posterior[cols].copy())
        h_fault.append(float(hand.fault))
    np.testing.assert_array_equal(np.array(sub), np.array(h_lab, float))
    np.testing.assert_array_equal(np.array(post), np.array(h_post))
    np.testing.assert_array_equal(fault, h_fault)
    assert fault[n - 40] == 1.0 and fault[n - 41] == 0.0 and fault[n - 39] == 0.0
    assert sub[n - 40] == sub[n - 41]
    assert {0.0, 1.0} <= set(sub)  # it follows the subtask change
    # the batch predict (what benchmarks/real_recognition.py scores) on the clean trial
    rt = label_streams([tr], "subtask")[0]["frame"][0]
    batch = model.predict(rt)[:n]
    clean = np.array(sub)
    keep = np.arange(n) < n - 40  # before the corrupt sample the streams are the same
    np.testing.assert_array_equal(clean[keep], batch[keep])
    truth = tr.frame_labels("subtask")[0][:n]
    assert np.mean(clean == truth) > 0.9


def _refit(model, tmp_path, **changes):
    """The shipped model saved again with some header fields changed (the saved form)."""
    m = SegmentalRecognizer.load(default_segmental_path())
    for k, v in changes.items():
        if k == "causal":
            m.config = dataclasses.replace(m.config, causal=v)
        else:
            setattr(m, k, v)
    return m.save(tmp_path / "changed")


def _config(**kw):
    sc = load_scenario(SCENARIO)
    return dataclasses.replace(sc.mode, **kw)


def test_unusable_models_are_refused_by_name_before_the_run(model, tmp_path):
    with pytest.raises(ModelError, match="mode.recognizer.*no saved segmental"):
        make_estimator(_config(recognizer=str(tmp_path / "nowhere.npz")), SUBTASKS)
    with pytest.raises(ModelError, match="causal = false"):
        make_estimator(_config(recognizer=str(_refit(model, tmp_path, causal=False))), SUBTASKS)
    with pytest.raises(ModelError, match=r"missing \['division'\]"):
        path = _refit(model, tmp_path, label_names=("dissection", "clearance_check", "clipping", "cutting"))
        make_estimator(_config(recognizer=str(path)), SUBTASKS)
    with pytest.raises(ModelError, match="'primitive' labels"):
        make_estimator(_config(recognizer=str(_refit(model, tmp_path, info={"labels": "primitive"}))),
                       SUBTASKS)
    with pytest.raises(ModelError, match="mode.estimator_rate_hz = 30.0.*42 Hz"):
        make_estimator(_config(estimator_rate_hz=30.0), SUBTASKS)
    # the scenario's subtasks must all be decodable
    with pytest.raises(ModelError, match=r"missing \['suturing'\]"):
        make_estimator(_config(), (*SUBTASKS, "suturing"))
    # and the choice itself is typed
    from iras_drake.config import from_dict
    from iras_drake.scenario import Scenario

    with pytest.raises(ConfigError, match="kind"):
        from_dict(Scenario, {"mode": {"kind": "training", "skill_model": "x", "recognizer": "y",
                                      "estimator": {"kind": "oracle"}}})


def test_the_causal_model_round_trips_through_its_saved_form(model, trainee, tmp_path):
    tr, _ = trainee
    path = model.save(tmp_path / "again")
    with np.load(path, allow_pickle=False) as z:  # arrays + a JSON header, no pickle
        assert "header" in z.files
    back = SegmentalRecognizer.load(path)
    assert back.config == model.config and back.rate_hz == 42.0 and back.info["labels"] == "subtask"
    assert back.label_names == SUBTASKS
    a, b = CausalRecognizer(model, 42.0), CausalRecognizer(back, 42.0)
    for x in tr.measured_js[:300]:
        assert a.step_joints(x) == b.step_joints(x)
        np.testing.assert_array_equal(a.posterior, b.posterior)


def test_the_default_scenario_keeps_the_stacked_hmm():
    sc = load_scenario(scenarios_dir() / "training_session.yaml")
    assert sc.mode.estimator.kind == "stacked_hmm"
