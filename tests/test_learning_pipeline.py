"""The skill-learning pipeline (Fig 4-1) on the synthetic demonstrations, persistence, bad input, CLI."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER, arm_slice
from iras_drake.data.synthetic import cohort
from iras_drake.learning.pipeline import (
    DISPLAY,
    LearningConfig,
    LearningError,
    SkillLearner,
    SkillModel,
    rms_error,
)


@pytest.fixture(scope="module")
def tissue():
    return cohort("tissue_division")


@pytest.fixture(scope="module")
def learner(tissue):
    return SkillLearner(LearningConfig()).fit(tissue)


def test_primitive_count_within_25_percent_of_generator_truth(tissue, learner):
    truth = tissue[0].meta.extra["n_primitives_true"]
    found = learner.model_.n_primitives()
    for arm in ("left", "right"):
        assert abs(found[arm] - truth[arm]) <= 0.25 * truth[arm], (arm, found, truth)


def test_alignment_uses_the_longest_trial_and_its_time_axis(tissue, learner):
    ref = int(np.argmax([t.n_frames for t in tissue]))
    assert learner.reference_ == ref
    n = tissue[ref].n_frames
    assert learner.aligned_["left"].shape == (len(tissue), n, 5)
    np.testing.assert_allclose(learner.aligned_["left"][ref], tissue[ref].measured_js[:, arm_slice("left")])
    np.testing.assert_allclose(learner.time_, tissue[ref].time - tissue[ref].time[0])
    # DTW brings the demos closer to the reference than plain resampling to the same length.
    for arm in ("left", "right"):
        al = learner.aligned_[arm]
        res = np.stack([np.array([np.interp(np.linspace(0, 1, n), np.linspace(0, 1, t.n_frames),
                                            t.measured_js[:, arm_slice(arm)][:, j]) for j in range(5)]).T
                        for t in tissue])
        assert np.abs(al - al[ref]).mean() < np.abs(res - res[ref]).mean()


def test_rms_is_eq_4_14_by_hand(learner):
    arm = learner.model_.arms["right"]
    al = learner.aligned_["right"]
    mean, _ = arm.predict(learner.time_)
    rot = np.rad2deg(al[..., [0, 1, 2, 4]] - mean[None][..., [0, 1, 2, 4]])
    tra = 1e3 * (al[..., 3] - mean[None][..., 3])
    assert arm.info["rms_deg"] == pytest.approx(np.sqrt((rot**2).sum() / rot.size), rel=1e-12)
    assert arm.info["rms_mm"] == pytest.approx(np.sqrt((tra**2).sum() / tra.size), rel=1e-12)
    assert rms_error(mean, al)["per_axis"]["translation"] == pytest.approx(np.sqrt(np.mean(tra**2)))


def test_reconstruction_beats_the_constant_mean_and_has_valid_covariances(learner):
    # Eq 4.14 of the GMR mean must be well below that of the constant mean of all frames.
    for arm, m in learner.model_.arms.items():
        al = learner.aligned_[arm]
        mean, cov = m.predict(learner.time_)
        const = np.broadcast_to(al.reshape(-1, 5).mean(0), mean.shape)
        ours, base = rms_error(mean, al), rms_error(const, al)
        assert ours["rms_deg"] < 0.8 * base["rms_deg"] and ours["rms_mm"] < 0.8 * base["rms_mm"], arm
        assert np.all(np.linalg.eigvalsh(cov) > -1e-12)


def test_save_load_round_trip_without_pickle(tmp_path, learner):
    model = learner.model_
    path = model.save(tmp_path / "model")
    doc = json.loads((path / "model.json").read_text())
    assert doc["schema"] == "iras-skill-model" and doc["schema_version"] == 1
    with np.load(path / "arrays.npz", allow_pickle=False) as z:
        assert all(z[k].dtype == np.float64 for k in z.files)
    back = SkillModel.load(path)
    t = np.linspace(-1, model.duration_s + 1, 301)
    for arm in model.arms:
        m0, c0 = model.arms[arm].predict(t)
        m1, c1 = back.arms[arm].predict(t)
        np.testing.assert_array_equal(m0, m1)
        np.testing.assert_array_equal(c0, c1)
        assert back.arms[arm].info == json.loads(json.dumps(model.arms[arm].info))
    assert back.task == model.task and back.duration_s == model.duration_s
    doc["schema_version"] = 99
    (path / "model.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="schema_version"):
        SkillModel.load(path)


def test_per_subtask_models_for_a_multi_subtask_task(tmp_path):
    from iras_drake.data.synthetic import generate_trial, make_profile

    prof = make_profile("E1", 0.9, 7)
    trials = [generate_trial("cholecystectomy", prof, i, rate_hz=4.0) for i in range(3)]
    names = trials[0].meta.subtask_names
    assert len(names) > 1
    cfg = LearningConfig(arms=("right",), min_cluster_fraction=0.02)
    model = SkillLearner(cfg).fit(trials).model_
    assert set(model.subtasks) == set(names)
    assert all(model.subtasks[n]["right"].n_primitives >= 2 for n in names)
    ends = [model.subtask_bounds[n] for n in names]
    assert ends[0][0] == 0.0 and all(a[1] < b[0] for a, b in zip(ends, ends[1:], strict=False))
    back = SkillModel.load(model.save(tmp_path / "m"))
    assert set(back.subtasks) == set(names)


def test_predict_has_fit_predict_shape(learner):
    q = learner.predict(np.linspace(0, 10, 11))
    assert q.shape == (11, 10) and np.all(np.isfinite(q))


# ---------------------------------------------------------------------------------------------
# Bad input


def _mutated(trials, fn):
    out = [copy.deepcopy(t) for t in trials[:4]]
    fn(out)
    return out


@pytest.mark.parametrize("case,match", [
    ("one", "at least 2"),
    ("tasks", "different tasks"),
    ("landmarks", "landmarks"),
    ("constant", "constant"),
    ("nan", "NaN"),
    ("shape", "expected"),
])
def test_bad_demonstrations_are_refused_before_work(tissue, case, match):
    def one(ts):
        del ts[1:]

    def tasks(ts):
        ts[1].meta.task = "clip_deployment"

    def landmarks(ts):
        ts[2].meta.landmarks = {}

    def constant(ts):
        for t in ts:
            t.measured_js[:, 2] = 0.1

    def nan(ts):
        ts[3].measured_js[10, 7] = np.nan

    def shape(ts):
        ts[0].measured_js = ts[0].measured_js[:, :5]

    trials = _mutated(tissue, locals()[case])
    with pytest.raises(LearningError, match=match):
        SkillLearner().fit(trials)


def test_collapsed_and_oversized_clusterings_are_reported(tissue):
    with pytest.raises(LearningError, match="collapsed to 1"):
        SkillLearner(LearningConfig(bandwidth=1e4)).fit(tissue[:4])
    with pytest.raises(LearningError, match="more than the data support"):
        cfg = LearningConfig(bandwidth=0.05, min_cluster_fraction=0.0, max_components=10)
        SkillLearner(cfg).fit(tissue[:4])


def test_config_refuses_bad_values():
    from iras_drake.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match="variance_fraction"):
        LearningConfig(variance_fraction=1.5)
    with pytest.raises(ConfigError, match="bandwidth"):
        from_dict(LearningConfig, {"bandwidth": "silverman"})
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(LearningConfig, {"bandwith": 2.0})
    assert from_dict(LearningConfig, {"clustering": "kmeans", "n_clusters": 5}).n_clusters == 5


def test_baselines_run_with_the_adaptive_count(tissue):
    sub = tissue[:8]
    ad = SkillLearner(LearningConfig(arms=("left",))).fit(sub).model_.arms["left"]
    km = SkillLearner(LearningConfig(clustering="kmeans", arms=("left",))).fit(sub).model_.arms["left"]
    assert km.n_primitives == ad.n_primitives
    fx = SkillLearner(LearningConfig(clustering="fixed", arms=("left",))).fit(sub).model_.arms["left"]
    assert fx.info["h0"] == ad.info["h0"] and fx.n_primitives >= 2


# ---------------------------------------------------------------------------------------------
# CLI


def test_cli_learn_builtin_json(tmp_path, capsys):
    from iras_drake.cli import main

    out = tmp_path / "model"
    assert main(["learn", "--builtin", "tissue_division", "--out", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out.strip().splitlines()[-1])
    assert set(s["primitives"]) == {"left", "right"}
    assert {"rotational_deg", "translation_mm"} <= set(s["rms"]["left"])
    assert {"dtw", "pca", "bandwidth", "clustering", "gmm", "gmr"} <= set(s["timings_s"])
    assert "100%" not in cap.err  # the progress bar is quiet when stderr is not a terminal
    assert SkillModel.load(out).n_primitives() == s["primitives"]


def test_cli_learn_reads_a_dataset_folder(tmp_path, tissue, capsys):
    from iras_drake.cli import main
    from iras_drake.data.dataset import Dataset

    ds = Dataset(tmp_path / "ds", create=True)
    for t in tissue[:6]:
        ds.add(t)
    rc = main(["learn", str(tmp_path / "ds"), "--task", "tissue_division", "--out", str(tmp_path / "m"),
               "--json", "--quiet"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["n_demos"] == 6
    bad = ["learn", "--builtin", "tissue_division", "--task", "nope", "--out", str(tmp_path / "x")]
    assert main(bad) == 2


def test_reference_within_joint_limits_for_the_cohort_model(learner):
    q = learner.model_.predict_joints(np.linspace(0, learner.model_.duration_s, 500))
    # The GMR mean may undershoot a joint held at its limit (grasp shut at 0 rad) by a few degrees.
    assert np.all(q >= JOINT_LOWER - np.deg2rad(8)) and np.all(q <= JOINT_UPPER + np.deg2rad(8))
    assert DISPLAY[3] == 1e3


def test_split_in_time_separates_a_cluster_visited_at_start_and_end():
    from iras_drake.learning.pipeline import split_clusters_in_time

    n, m = 100, 4
    frame = np.tile(np.arange(n), m)
    labels = np.where((frame < 20) | (frame >= 80), 0, 1)  # cluster 0: start and end, 1: middle
    new = split_clusters_in_time(labels, frame, n, m)
    assert len(np.unique(new)) == 3
    assert len({*new[frame < 20]}) == 1 and len({*new[frame >= 80]}) == 1
    assert new[frame < 20][0] != new[frame >= 80][0]
    # A short gap (< 5 % of the frames) does not split.
    labels2 = np.where((frame < 48) | (frame >= 51), 0, 1)
    assert len(np.unique(split_clusters_in_time(labels2, frame, n, m))) == 2
