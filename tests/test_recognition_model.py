"""The stacked HMM on a small synthetic set: above chance, online == offline (pure and in a Drake
Simulator), NaN handling, save/load round trip, bad inputs, JIGSAWS-style gesture labels."""

import json
from dataclasses import replace

import numpy as np
import pytest

from iras_drake.data.synthetic import generate_trial, make_profile
from iras_drake.recognition import features as F
from iras_drake.recognition.online import OnlineEstimator
from iras_drake.recognition.stacked import RecognitionConfig, StackedHMM, TrialFeatures

CFG = RecognitionConfig(n_primitives=3, cluster_on="position", max_frames_per_primitive=800, n_iter=6,
                        subtask_states=3, subtask_mix=2, subtask_window=120, subtask_stride=6, seed=3)


@pytest.fixture(scope="module")
def data():
    trials = [generate_trial("cholecystectomy", make_profile(f"S{i}", 0.6, 10 + i), j)
              for i in range(3) for j in range(3)]
    train = [t for k, t in enumerate(trials) if k % 3 != 2]
    test = [t for k, t in enumerate(trials) if k % 3 == 2]
    model = StackedHMM(CFG).fit(train)
    return model, train, test


def test_recognition_well_above_chance(data):
    model, _, test = data
    s = model.score(test)
    # chance: 1/3 per arm (3 primitives), 1/4 for the subtasks
    assert s["primitive_rate"]["left"]["mean"] > 0.5
    assert s["primitive_rate"]["right"]["mean"] > 0.6
    assert s["subtask_rate"]["mean"] > 0.4
    assert s["subtask_rate"]["n"] == len(test)


def test_online_estimator_equals_offline_frame_by_frame(data):
    model, _, test = data
    trial = test[0]
    rec = model.predict_one(trial)
    tf = model.prepare([trial])[0]
    est = OnlineEstimator(model, trial.meta.rate_hz)
    prim, sub, post = [], [], []
    for t in range(tf.n_frames):
        est.step_pose(tf.p[t])
        prim.append(est.primitive.copy())
        sub.append(est.subtask)
        post.append(est.subtask_posterior.copy())
    np.testing.assert_array_equal(np.array(prim), rec.primitive)
    np.testing.assert_array_equal(np.array(sub), rec.subtask)
    np.testing.assert_allclose(np.array(post), rec.subtask_posterior, atol=1e-9)
    assert (rec.subtask >= 0).mean() > 0.9


def test_drake_estimator_system_equals_offline_and_flags_nan(data):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

    from iras_drake.systems.intention_estimator import IntentionEstimator

    model, _, test = data
    trial = test[1]
    n = 700
    rate = trial.meta.rate_hz
    q = trial.measured_js[:n].copy()
    frames = np.concatenate([q, np.zeros_like(q)], axis=1)
    frames_nan = frames.copy()
    frames_nan[n - 5] = np.nan

    class Replay(LeafSystem):
        def __init__(self):
            super().__init__()
            self.data = frames
            self.DeclareVectorOutputPort("state", BasicVector(20), self._out)

        def _out(self, context, out):
            k = min(int(np.floor(context.get_time() * rate + 1e-6)), len(self.data) - 1)
            out.SetFromVector(self.data[k])

    b = DiagramBuilder()
    rp = b.AddSystem(Replay())
    est = b.AddSystem(IntentionEstimator(model, rate))
    b.Connect(rp.get_output_port(0), est.GetInputPort("state"))
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = est.GetMyContextFromRoot(sim.get_mutable_context())
    sim.Initialize()
    prim, sub, post, fault = [], [], [], []
    for k in range(n):
        sim.AdvanceTo((k + 0.5) / rate)
        prim.append(est.GetOutputPort("primitive").Eval(ctx).copy())
        sub.append(est.GetOutputPort("subtask").Eval(ctx)[0])
        post.append(est.GetOutputPort("subtask_posterior").Eval(ctx).copy())
        fault.append(est.GetOutputPort("estimator_fault").Eval(ctx)[0])
    # offline on the same samples (features from the joint positions, as the system computes them)
    p = F.position_features_from_joints(q, model._organ_point())
    rec = model.predict_one(TrialFeatures(p, rate, None, None, "replay"))
    np.testing.assert_array_equal(np.array(prim), rec.primitive)
    np.testing.assert_array_equal(np.array(sub), rec.subtask)
    np.testing.assert_allclose(np.array(post), rec.subtask_posterior, atol=1e-9)
    assert not any(fault)
    # NaN sample: hold the last estimate, raise the flag, recover on the next sample
    rp.data = frames_nan
    sim.get_mutable_context().SetTime(0.0)
    sim.Initialize()
    out = []
    for k in range(n):
        sim.AdvanceTo((k + 0.5) / rate)
        out.append((est.GetOutputPort("primitive").Eval(ctx).copy(),
                    est.GetOutputPort("estimator_fault").Eval(ctx)[0]))
    assert out[n - 5][1] == 1.0 and out[n - 6][1] == 0.0 and out[n - 4][1] == 0.0
    np.testing.assert_array_equal(out[n - 5][0], out[n - 6][0])


def test_features_from_pose_equal_features_from_joints(data):
    model, _, test = data
    tr = test[0]
    a = model.prepare([tr])[0].p
    b = F.position_features_from_joints(tr.measured_js, model._organ_point())
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_save_load_round_trip_without_pickle(data, tmp_path):
    model, _, test = data
    path = model.save(tmp_path / "model")
    meta = json.loads(path.read_text())
    assert meta["schema_version"] == 1 and meta["config"]["n_primitives"] == 3
    with np.load(tmp_path / "model.npz", allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)
    m2 = StackedHMM.load(tmp_path / "model.json")
    r1, r2 = model.predict_one(test[0]), m2.predict_one(test[0])
    np.testing.assert_array_equal(r1.primitive, r2.primitive)
    np.testing.assert_array_equal(r1.subtask, r2.subtask)
    np.testing.assert_allclose(r1.primitive_loglik, r2.primitive_loglik, equal_nan=True)
    meta["schema_version"] = 99
    path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="schema_version = 99"):
        StackedHMM.load(path)


def test_bad_inputs_are_refused_before_work(data):
    model, train, test = data
    with pytest.raises(ValueError, match="primitive_window"):
        RecognitionConfig(primitive_window=1)
    with pytest.raises(ValueError, match="subtask_window"):
        RecognitionConfig(subtask_window=10, subtask_stride=6)
    tf = model.prepare([test[0]])[0]
    short = TrialFeatures(tf.p[:10], tf.rate_hz, tf.subtask[:10], None, "short")
    with pytest.raises(ValueError, match="shorter than the primitive window"):
        model.predict_one(short)
    unseen = TrialFeatures(tf.p, tf.rate_hz, np.where(tf.subtask == 3, 7, tf.subtask), None, "unseen")
    s = model.score([unseen])  # not a crash: counted and reported
    assert any("subtask label(s) [7] never trained" in u for u in s["untrained_labels"])
    assert 0 <= s["frame_accuracy"]["left"]["mean"] <= 1
    wrong = TrialFeatures(tf.p[:, :, :8], tf.rate_hz, None, None, "wrong")
    with pytest.raises(ValueError, match="expected"):
        model.predict_one(wrong)
    flat = [TrialFeatures(np.broadcast_to(t.p[:1], t.p.shape).copy(), t.rate_hz, t.subtask, None, "flat")
            for t in model.prepare(train[:2])]
    with pytest.raises(ValueError, match="zero variance"):
        StackedHMM(CFG).fit(flat)


def test_trial_gesture_labels_as_primitives(data):
    """JIGSAWS-style: the trials' own per-frame gesture labels are the primitives."""
    _, train, test = data
    cfg = replace(CFG, primitive_labels="trial", max_frames_per_primitive=400, n_iter=4)
    trs = []
    for t in train[:4] + test[:1]:
        t2 = replace(t, subtask=None)  # gestures only, no subtask labels
        trs.append(t2)
    model = StackedHMM(cfg).fit(trs[:4])
    assert model.subtask_bank is None
    s = model.score(trs[4:])
    k = [len(x) for x in model.primitive_layer.labels]
    assert s["primitive_rate"]["left"]["mean"] > 2.0 / k[0]
    assert s["primitive_rate"]["right"]["mean"] > 2.0 / k[1]


def test_frequency_domain_online_equals_offline(data):
    """PSD features (eq 5.5): the estimator's own 16-sample history gives the offline numbers."""
    _, train, test = data
    cfg = replace(CFG, domain="frequency", n_primitives=2, max_frames_per_primitive=400, n_iter=3)
    trs = [replace(t, subtask=None) for t in train[:2]]
    model = StackedHMM(cfg).fit(trs)
    tf = model.prepare([replace(test[0], subtask=None)])[0]
    n = 300
    tf = TrialFeatures(tf.p[:n], tf.rate_hz, None, None, "psd")
    rec = model.predict_one(tf)
    est = OnlineEstimator(model, tf.rate_hz)
    prim, ll = [], []
    for t in range(n):
        est.step_pose(tf.p[t])
        prim.append(est.primitive.copy())
        ll.append(np.full(4, np.nan) if est.primitive_loglik is None else est.primitive_loglik)
    np.testing.assert_array_equal(np.array(prim), rec.primitive)
    np.testing.assert_allclose(np.array(ll), rec.primitive_loglik, rtol=1e-9, equal_nan=True)
