"""Features of eq 6.1, the expert HMMs, their scores (raw, per frame, Megali eq 2.24-2.26) and guards."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from hmmlearn.hmm import GaussianHMM  # reference sampler

from iras_drake.data.synthetic import generate_trial, make_profile
from iras_drake.evaluation.expert_model import (
    ExpertModel,
    ExpertModelConfig,
    megali_distance,
    megali_normalise,
    n_free_parameters,
    sample_gaussian_hmm,
    top_n_shares,
)
from iras_drake.evaluation.features import (
    GROUP_NAMES,
    IDENTITY_BEARING,
    FeatureConfig,
    observation_features,
    shaft_axis,
)
from iras_drake.patient.landmarks import default_landmarks
from iras_drake.trainer.kinematics import tip_pose_world

TASK = "cholecystectomy"
SMALL = FeatureConfig(groups=("P_LO", "P_RO", "alpha_L", "alpha_R"))


@pytest.fixture(scope="module")
def expert_profile():
    return make_profile("expert", 1.0, 200)


@pytest.fixture(scope="module")
def expert_trials(expert_profile):
    return [generate_trial(TASK, expert_profile, i) for i in range(6)]


@pytest.fixture(scope="module")
def small_model(expert_trials):
    cfg = ExpertModelConfig(n_states=3, decimate=4, megali_samples=8, n_iter=20, features=SMALL)
    return ExpertModel.fit(expert_trials, cfg)


# --- features -----------------------------------------------------------------------------------


def test_features_follow_eq_6_1_against_kinematics(expert_trials):
    tr = expert_trials[0]
    lm = default_landmarks()
    cfg = FeatureConfig()
    x = observation_features(tr, 2, cfg)  # clipping: right handle angle, not the footswitch
    frames = np.flatnonzero(tr.subtask == 2)
    names = cfg.column_names()
    assert x.shape == (len(frames), len(names)) and len(names) == 3 + 3 + 4 + 1 + 4 + 1 + 1 + 1 + 3
    col = {n: x[:, i] for i, n in enumerate(names)}
    # shaft axis = third column of the tip rotation of eq 3.1 computed from the joints
    pose = tip_pose_world(tr.measured_js[frames])
    np.testing.assert_allclose(
        np.c_[col["PO_R.axis_x"], col["PO_R.axis_y"], col["PO_R.axis_z"]], pose[:, 1, :3, 2], atol=1e-9
    )
    np.testing.assert_allclose(col["PO_L.roll"], tr.measured_js[frames, 2])
    tip_l, tip_r = tr.measured_cp[frames, 0, :3], tr.measured_cp[frames, 1, :3]
    np.testing.assert_allclose(
        np.c_[col["P_LO.x"], col["P_LO.y"], col["P_LO.z"]], tip_l - lm.point("grasp_point")
    )
    np.testing.assert_allclose(
        np.c_[col["P_RO.x"], col["P_RO.y"], col["P_RO.z"]], tip_r - lm.point("clip_site_2")
    )
    np.testing.assert_allclose(np.c_[col["P_LR.x"], col["P_LR.y"], col["P_LR.z"]], tip_r - tip_l)
    np.testing.assert_allclose(col["alpha_R"], tr.measured_js[frames, 9])
    cosb = np.cos(col["beta_R"])
    np.testing.assert_allclose(cosb, pose[:, 1, :3, 2] @ lm.vectors["duct_axis"], atol=1e-9)


def test_footswitch_replaces_right_handle_in_subtask_1(expert_trials):
    tr = expert_trials[0]
    cfg = FeatureConfig()
    x = observation_features(tr, 0, cfg)
    j = cfg.column_names().index("alpha_R")
    np.testing.assert_array_equal(x[:, j], tr.footswitch[tr.subtask == 0].astype(float))
    assert set(np.unique(x[:, j])) == {0.0, 1.0}


def test_shaft_axis_of_known_quaternions():
    # identity -> +z; 90 deg about x -> z turns to -y; 90 deg about y -> z turns to +x
    h = np.sqrt(0.5)
    q = np.array([[1, 0, 0, 0], [h, h, 0, 0], [h, 0, h, 0]])
    np.testing.assert_allclose(shaft_axis(q), [[0, 0, 1], [0, -1, 0], [1, 0, 0]], atol=1e-12)


def test_feature_config_refuses_unknown_group_and_drops_identity():
    from iras_drake.config import ConfigError

    with pytest.raises(ConfigError, match="'P_XX'"):
        FeatureConfig(groups=("P_LO", "P_XX"))
    kept = FeatureConfig().without(IDENTITY_BEARING)
    assert set(kept.groups) == set(GROUP_NAMES) - set(IDENTITY_BEARING)
    assert not any(c.startswith(("PO_", "beta")) for c in kept.column_names())


# --- Megali normalisation (eq 2.24-2.26) ------------------------------------------------------


def test_megali_normalisation_hand_computed():
    # optimal log-likelihoods -8, -10, -12, -6: L_m = -9, mean |dev| = (1 + 1 + 3 + 3) / 4 = 2
    s, lm = megali_normalise(-10.0, np.array([-8.0, -10.0, -12.0, -6.0]))
    assert lm == pytest.approx(-9.0)
    assert s == pytest.approx(0.5)
    s2, _ = megali_normalise(-15.0, np.array([-8.0, -10.0, -12.0, -6.0]))
    assert s2 == pytest.approx(3.0)
    # eq 2.24: (log P(O2|l1) - log P(O2|l2)) / T = (-30 - -20) / 5
    assert megali_distance(-30.0, -20.0, 5.0) == pytest.approx(-2.0)
    with pytest.raises(ValueError, match="all equal"):
        megali_normalise(-1.0, np.array([-2.0, -2.0]))


def test_sampler_matches_hmmlearn_statistics():
    rng = np.random.default_rng(0)
    start = np.array([0.6, 0.4])
    trans = np.array([[0.95, 0.05], [0.10, 0.90]])
    means = np.array([[0.0, 0.0], [3.0, -1.0]])
    covs = np.array([np.eye(2) * 0.5, [[1.0, 0.3], [0.3, 0.8]]])
    x = sample_gaussian_hmm(start, trans, means, covs, 40000, rng)
    # stationary distribution of the chain: pi = (2/3, 1/3) -> mean = pi @ means
    np.testing.assert_allclose(x.mean(0), np.array([2 / 3, 1 / 3]) @ means, atol=0.1)
    ref = GaussianHMM(2, "full")
    ref.n_features = 2
    ref.startprob_, ref.transmat_, ref.means_, ref.covars_ = start, trans, means, covs
    xr, _ = ref.sample(6000, random_state=1)
    # the per-frame log-likelihood of both samples under the model agrees
    assert ref.score(x) / len(x) == pytest.approx(ref.score(xr) / len(xr), abs=0.06)


# --- expert model ---------------------------------------------------------------------------------


def test_model_uses_full_covariance_and_stochastic_matrices(small_model):
    assert sorted(small_model.models) == [0, 1, 2, 3]
    for m in small_model.models.values():
        p = m.params
        assert p.shape[:2] == (3, 1) and p.covars.shape[-2:] == (p.shape[2], p.shape[2])  # full
        np.testing.assert_allclose(p.transmat.sum(1), 1.0)
        assert np.all(np.linalg.eigvalsh(p.covars) > 0)
        assert m.n_iter_run >= 1


def test_scores_rank_expert_replay_above_increasingly_perturbed(small_model, expert_profile):
    replay = generate_trial(TASK, expert_profile, 50)  # an expert trial not in the model, replayed
    replay.meta.subject = "replay"
    rng = np.random.default_rng(1)
    scores = []
    for sigma in (0.0, 0.001, 0.003, 0.008):
        t = copy.deepcopy(replay)
        t.measured_cp[..., :3] += rng.normal(0.0, sigma, t.measured_cp[..., :3].shape)
        t.measured_js[:, [4, 9]] += rng.normal(0.0, 20 * sigma, (t.n_frames, 2))
        scores.append(small_model.score_trial(t, rng=0))
    pf = [s.loglik_per_frame for s in scores]
    assert all(a > b for a, b in zip(pf, pf[1:], strict=False)), pf
    mg = [s.megali for s in scores]
    assert all(a < b for a, b in zip(mg[1:], mg[2:], strict=False)), mg  # farther from the expert
    raw = [s.loglik for s in scores]
    assert all(a > b for a, b in zip(raw, raw[1:], strict=False))
    s0 = scores[0].subtasks[0]
    assert s0.loglik_per_frame == pytest.approx(s0.loglik / s0.n_frames)


def test_raw_score_is_the_hmmlearn_forward_loglik(small_model, expert_profile):
    t = generate_trial(TASK, make_profile("other", 0.5, 9), 0)
    sc = small_model.score_trial(t)
    m = small_model.models[1]
    x = observation_features(t, 1, SMALL)[::4]
    assert sc.subtasks[1].loglik == pytest.approx(m.params.to_hmmlearn().score((x - m.mean) / m.std))


def test_scored_subject_must_be_left_out_of_the_model(small_model, expert_trials):
    with pytest.raises(ValueError, match="leave-subject-out"):
        small_model.score_trial(expert_trials[0])
    s = small_model.score_trial(expert_trials[0], allow_training_subject=True)
    assert s.in_model


def test_trainee_missing_a_subtask_is_named(small_model, expert_profile):
    t = generate_trial(TASK, make_profile("trainee", 0.5, 4), 0)
    t.subtask = np.where(t.subtask == 2, -1, t.subtask)
    with pytest.raises(ValueError, match="clipping"):
        small_model.score_trial(t)


def test_too_few_expert_trials_for_the_states_is_named(expert_trials):
    cfg = ExpertModelConfig(n_states=4, decimate=4, features=FeatureConfig())
    with pytest.raises(ValueError, match=r"expert trials = 1 .* 4 states x 21 features need at least"):
        ExpertModel.fit(expert_trials[:1], cfg)
    with pytest.raises(ValueError, match="cross-validation needs at least 3 trials"):
        ExpertModel.fit(expert_trials[:2], ExpertModelConfig(n_states=0, cv_folds=3, features=SMALL))


def test_number_of_states_by_cross_validation(expert_trials):
    cfg = ExpertModelConfig(
        n_states=0,
        candidate_states=(1, 3),
        cv_folds=3,
        decimate=6,
        n_iter=10,
        megali_samples=0,
        features=FeatureConfig(groups=("P_RO", "alpha_R")),
    )
    m = ExpertModel.fit(expert_trials, cfg)
    for sm in m.models.values():
        assert set(sm.cv_table) == {1, 3}
        assert sm.n_states == max(sm.cv_table, key=sm.cv_table.get)
    # a one-state model of a multi-phase subtask explains held-out data worse than three states
    assert any(sm.cv_table[3] > sm.cv_table[1] for sm in m.models.values())


def test_model_file_is_arrays_and_json_and_reproduces_scores(small_model, tmp_path):
    from iras_drake.errors import ModelError
    from iras_drake.recognition.hmm import load_hmms, save_hmms

    path = small_model.save(tmp_path / "expert.npz")
    hmms, info, arrays = load_hmms(path)
    assert info["schema"] == "iras-expert-hmm/2" and info["training_subjects"] == ["expert"]
    loaded = ExpertModel.load(path)
    t = generate_trial(TASK, make_profile("x", 0.3, 11), 0)
    a, b = small_model.score_trial(t, rng=3), loaded.score_trial(t, rng=3)
    assert a.loglik == pytest.approx(b.loglik, rel=1e-12)
    assert a.megali == pytest.approx(b.megali, rel=1e-12)
    info["schema"] = "other"
    save_hmms(tmp_path / "bad.npz", hmms, info, arrays)
    with pytest.raises(ModelError, match="schema"):
        ExpertModel.load(tmp_path / "bad.npz")


def test_score_without_identity_bearing_features(expert_trials):
    """An expert-level subject with a different roll habit (orientation identifies the subject) is
    pushed below novices by the orientation features; without them, it ranks above them."""
    base = ExpertModelConfig(n_states=2, decimate=4, megali_samples=0, n_iter=15)
    full = ExpertModel.fit(expert_trials, base)
    noid = ExpertModel.fit(
        expert_trials, dataclasses.replace(base, features=FeatureConfig().without(IDENTITY_BEARING))
    )
    odd = dataclasses.replace(make_profile("odd", 1.0, 777), roll_bias=0.6)
    novice = make_profile("novice", 0.1, 778)
    trials_odd = [generate_trial(TASK, odd, j) for j in range(2)]
    trials_nov = [generate_trial(TASK, novice, j) for j in range(2)]
    f_odd = [full.score_trial(t).loglik_per_frame for t in trials_odd]
    f_nov = [full.score_trial(t).loglik_per_frame for t in trials_nov]
    n_odd = [noid.score_trial(t).loglik_per_frame for t in trials_odd]
    n_nov = [noid.score_trial(t).loglik_per_frame for t in trials_nov]
    assert max(f_nov) > min(f_odd)  # with orientation, a novice outscores the expert-level subject
    assert min(n_odd) > max(n_nov)  # without it, skill decides


def test_top_n_shares_hand_computed():
    scores = np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.0])
    groups = ["A", "B", "A", "A", "B", "B"]
    assert top_n_shares(scores, groups, "A", (1, 2, 4, 6)) == {1: 1.0, 2: 0.5, 4: 0.75, 6: 0.5}
    assert top_n_shares(scores, groups, "B", (2,), higher_is_better=False) == {2: 1.0}


def test_free_parameter_count():
    # 2 states, 3 features: 1 + 2 + 6 + 12
    assert n_free_parameters(2, 3) == 21
