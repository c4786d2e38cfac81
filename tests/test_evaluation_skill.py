"""Skill evaluation on any dataset: leave-one-user-out on model membership, groups and comparisons,
the composite's folds, bootstrap, study planning, the report, bad input and ``iras evaluate``."""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest
from scipy import stats as st

from iras_drake.cli import main
from iras_drake.data.jigsaws import export_jigsaws
from iras_drake.data.synthetic import generate_trial, make_profile
from iras_drake.errors import DatasetError
from iras_drake.evaluation.composite import FEATURES, composite_louo, motion_features
from iras_drake.evaluation.expert_model import ExpertModelConfig
from iras_drake.evaluation.features import FeatureConfig
from iras_drake.evaluation.groups import assign_groups
from iras_drake.evaluation.louo import check_leave_user_out
from iras_drake.evaluation.power import effect_size, trainees_per_group
from iras_drake.evaluation.skill import SkillConfig, evaluate_skill
from iras_drake.evaluation.skill_report import write_skill_report
from iras_drake.evaluation.stats import bootstrap_by_subject

TASK = "tissue_division"
RATE = 6.0
SMALL = ExpertModelConfig(n_states=2, decimate=1, megali_samples=3, n_iter=8,
                          features=FeatureConfig(groups=("P_LO", "P_RO", "alpha_L", "alpha_R")))


def _trials(spec: list[tuple[str, float, str | list[str], int]]):
    """Trials of (subject, skill, declared level(s), n trials); gestures only, like JIGSAWS."""
    out = []
    for k, (subj, skill, levels, n) in enumerate(spec):
        prof = make_profile(subj, skill, 900 + k)
        for i in range(n):
            t = generate_trial(TASK, prof, i, RATE)
            t.subtask = None
            t.meta.skill_level = levels[i] if isinstance(levels, list) else levels
            out.append(t)
    return out


@pytest.fixture(scope="module")
def cohort():
    return _trials([("E1", 0.95, "expert", 3), ("E2", 0.9, "expert", 3), ("E3", 0.85, "expert", 3),
                    ("I1", 0.5, "intermediate", 2), ("N1", 0.1, "novice", 3), ("N2", 0.15, "novice", 3),
                    ("N3", 0.05, "N", 2)])


@pytest.fixture(scope="module")
def evaluated(cohort):
    cfg = SkillConfig(("E1", "E2", "E3"), "primitive", model=SMALL, n_boot=200, plan_power=0.8)
    return evaluate_skill(cohort, cfg)


@pytest.fixture(scope="module")
def symmetric(cohort):
    cfg = SkillConfig(("E1", "E2", "E3"), "primitive", symmetric=True, model=SMALL, n_boot=200,
                      orientation_scores=False)
    return evaluate_skill(cohort, cfg)


# --- leave-one-user-out on model membership -------------------------------------------------------


def test_no_score_comes_from_a_model_of_the_scored_user(evaluated):
    ev = evaluated
    assert ev.leave_user_out_checked
    assert len(ev.trials) == 19  # every trial is scored: each expert by the models of the others
    for t in ev.trials:
        assert t["model_subjects"] and t["subject"] not in t["model_subjects"]
        if t["level"] == "expert":
            assert t["model_subjects"] == sorted({"E1", "E2", "E3"} - {t["subject"]})
        else:
            assert t["model_subjects"] == ["E1", "E2", "E3"]  # asymmetric: all experts
    for t in ev.trials:  # every score that uses a model or a fit: the subjects behind it
        by = t["model_subjects_by_score"]
        assert set(by) == {"eq6_1", "megali", "eq6_1_orientation", "composite"}
        for name, members in by.items():
            assert members and t["subject"] not in members, (name, t["subject"])
        assert by["eq6_1_orientation"] == by["eq6_1"]
    for f in ev.composite["folds"]:  # the composite: standardisation, weights and HMM features
        assert f["held_out"] not in f["train_subjects"] and f["held_out"] not in f["hmm_model_subjects"]
    assert any("Asymmetric" in n for n in ev.notes)
    assert not check_leave_user_out([[("E1", ("E1", "E2"), "score")]])  # the check can fail
    assert not check_leave_user_out([])  # and is False when nothing ran


def test_symmetric_form_meets_models_of_equal_size(symmetric):
    ev = symmetric
    assert ev.leave_user_out_checked
    for t in ev.trials:
        assert t["subject"] not in t["model_subjects"]
        # non-experts: the union over the leave-one-expert-out models is every expert
        assert len(t["model_subjects"]) == (2 if t["level"] == "expert" else 3)
    assert any("Symmetric form" in n for n in ev.notes)


# --- groups and comparisons -----------------------------------------------------------------------


def test_groups_and_comparisons_with_mixed_and_unknown_levels():
    trials = _trials([("E1", 0.9, "expert", 2), ("E2", 0.85, "expert", 2), ("N1", 0.1, "novice", 2),
                      ("N2", 0.2, "novice", 2), ("M1", 0.5, ["expert", "novice"], 2),
                      ("U1", 0.4, ["unknown", "unknown"], 2), ("P1", 0.3, ["novice", "??"], 2)])
    g = assign_groups(trials)
    assert g.level_of("M1") == "mixed" and g.mixed["M1"] == ["expert", "novice"]
    assert g.level_of("U1") == "unknown" and g.unknown_trials == 3
    assert g.level_of("P1") == "novice"  # a subject's level is the level its trials declare
    cfg = SkillConfig(("E1", "E2"), "none", model=ExpertModelConfig(**{**vars(SMALL), "n_states": 1}),
                      n_boot=100, orientation_scores=False)
    ev = evaluate_skill(trials, cfg)
    en = ev.comparison("expert", "novice")
    assert en["subjects_a"] == ["E1", "E2"] and en["subjects_b"] == ["N1", "N2", "P1"]
    dur = {t["subject"]: [] for t in ev.trials}
    for t in ev.trials:
        dur[t["subject"]].append(-t["duration_s"])
    a = dur["E1"] + dur["E2"]
    b = dur["N1"] + dur["N2"] + dur["P1"]
    ref = st.ttest_ind(a, b, equal_var=False)  # Welch, exactly the expert and novice trials
    assert en["scores"]["duration"]["welch_trials"]["p"] == pytest.approx(ref.pvalue, rel=1e-9)
    assert en["n_trials_a"] == 4 and en["n_trials_b"] == 6
    ei = ev.comparison("expert", "intermediate")
    assert not ei["possible"] and "no scored intermediate" in ei["why"]
    assert [c["name"] for c in ev.comparisons] == ["expert vs novice", "expert vs intermediate",
                                                   "intermediate vs novice"]
    assert any("mixed" in n and "M1" in n for n in ev.notes) and any("3 trial(s)" in n for n in ev.notes)
    # session order from the data (rank of the trial number), not the trial number + 1
    assert sorted(t["order"] for t in ev.trials if t["subject"] == "N1") == [1, 2]


def test_explicit_groups_add_their_comparison_and_empty_levels_are_not_possible(cohort, tmp_path):
    trials = [t for t in cohort if t.meta.subject in ("E1", "N1", "N2", "N3")]  # one expert, as the thesis
    cfg = SkillConfig(("E1",), "primitive", model=SMALL, n_boot=100, orientation_scores=False)
    ev = evaluate_skill(trials, cfg, {"N1": "A", "N2": "B", "N3": "A"})
    ab = ev.comparison("A", "B")
    assert ab["possible"] and ab["subjects_a"] == ["N1", "N3"] and ab["subjects_b"] == ["N2"]
    en = ev.comparison("expert", "novice")
    assert not en["possible"] and "no scored expert" in en["why"]  # the one expert trains the model
    html = write_skill_report(ev, tmp_path / "rep").read_text()
    assert "not possible: no scored expert trials" in html and "A vs B" in html


# --- the composite --------------------------------------------------------------------------------


def test_composite_folds_never_fit_on_the_held_out_user(cohort):
    subjects = [t.meta.subject for t in cohort]
    levels = [assign_groups(cohort).level_of(s) for s in subjects]
    motion = [motion_features(t) for t in cohort]
    calls = []

    def hmm(x, i):
        calls.append((x, i))
        return float(i % 5)

    base = composite_louo(subjects, levels, motion, hmm, lambda x, i: [s for s in ("E1", "E2") if s != x])
    # change everything about the held-out user N1: its fold's standardisation and weights stay the same
    moved = copy.deepcopy(motion)
    for i, s in enumerate(subjects):
        if s == "N1":
            moved[i] = {k: v * 50 + 3 for k, v in moved[i].items()}
    alt = composite_louo(subjects, levels, moved, hmm, lambda x, i: [s for s in ("E1", "E2") if s != x])
    f0 = next(f for f in base[3] if f.held_out == "N1")
    f1 = next(f for f in alt[3] if f.held_out == "N1")
    assert f0.mean == f1.mean and f0.std == f1.std and f0.weights == f1.weights
    assert "N1" not in f0.train_subjects
    others = [f for f in base[3] if f.held_out != "N1"]
    others_alt = [f for f in alt[3] if f.held_out != "N1"]
    assert any(f.mean != g.mean for f, g in zip(others, others_alt, strict=True))  # where N1 trains
    # weights: direction-clipped, shrunk towards equal, sum 1; contributions sum to the score
    for f in base[3]:
        assert sum(f.weights.values()) == pytest.approx(1.0)
        assert all(w >= 0 for w in f.weights.values())
        assert 0 < f.shrinkage < 1
    scores, contrib = base[0], base[1]
    np.testing.assert_allclose(np.nansum(contrib, axis=1), scores)
    assert set(base[2]) == set(FEATURES)


# --- bootstrap, power ---------------------------------------------------------------------------


def test_bootstrap_resamples_subjects_within_groups():
    subjects = ["a", "a", "b", "c", "c", "c"]
    strata = ["x", "x", "x", "y", "y", "y"]
    seen = []

    def stat(idx):
        seen.append(idx)
        return float(len(idx))

    lo, hi, _ = bootstrap_by_subject(stat, subjects, strata, n_boot=200, seed=1)
    for idx in seen:
        s = np.asarray(strata)[idx]
        assert (s == "y").sum() == 3  # the one subject of y, always whole
        sub = np.asarray(subjects)[idx]
        for name in set(sub):  # a resampled subject brings all its trials
            assert (sub == name).sum() % subjects.count(name) == 0
    assert 4 <= lo <= hi <= 7


def test_trainees_per_group_matches_the_textbook_figure():
    # Cohen (1988): d = 0.5, power 0.8, two-sided alpha 0.05 -> 64 per group; d = 0.8 -> 26
    assert trainees_per_group(0.5, 0.8, 0.05)["n_per_group"] == 64
    assert trainees_per_group(-0.8, 0.8, 0.05)["n_per_group"] == 26
    assert trainees_per_group(0.0)["n_per_group"] is None
    assert effect_size([1.0, 3.0], [0.0, 2.0]) == pytest.approx(1.0 / np.sqrt(2.0))


def test_power_plan_in_the_evaluation(evaluated):
    plan = next(p for p in evaluated.power if p["comparison"] == "expert vs novice")
    assert plan["possible"] and plan["power"] == 0.8
    row = next(r for r in plan["rows"] if r["name"] == "duration")
    en = evaluated.comparison("expert", "novice")
    m = en["scores"]["duration"]["_subject_means"]
    assert row["d"] == pytest.approx(effect_size(m["a"], m["b"]))


# --- report ---------------------------------------------------------------------------------------


def test_metric_table_expert_column_is_the_scored_experts(cohort, tmp_path):
    # E1 trains the model; E2 declares expert but is not a model subject: the scored expert
    trials = [t for t in cohort if t.meta.subject in ("E1", "E2", "N1", "N2")]
    cfg = SkillConfig(("E1",), "primitive", model=SMALL, n_boot=100, orientation_scores=False)
    ev = evaluate_skill(trials, cfg)
    table = ev.metric_table()
    e2 = [t.duration_s for t in trials if t.meta.subject == "E2"]
    e1 = [t.duration_s for t in trials if t.meta.subject == "E1"]
    assert table["task_time"]["expert"][0] == pytest.approx(np.mean(e2))
    assert table["task_time"]["model subjects"][0] == pytest.approx(np.mean(e1))
    html = write_skill_report(ev, tmp_path / "r").read_text()
    row = re.search(r"<td class=\"l\">expert \(scored\)</td><td>(\d+)</td>\s*<td>([\d.]+) ", html)
    assert row and int(row.group(1)) == 3 and float(row.group(2)) == pytest.approx(np.mean(e2), abs=0.01)
    assert "expert-model subjects (E1;" in html


def test_report_with_one_trial_says_why_statistics_are_absent(cohort, tmp_path):
    trials = [t for t in cohort if t.meta.subject == "E1"] + [t for t in cohort if t.meta.subject == "N1"][:1]
    cfg = SkillConfig(("E1",), "primitive", model=SMALL, n_boot=100, orientation_scores=False)
    ev = evaluate_skill(trials, cfg)
    assert len(ev.trials) == 1
    html = write_skill_report(ev, tmp_path / "one").read_text()
    assert "No comparison is possible" in html
    assert "1 scored trial(s); a correlation needs at least 3" in html
    assert "not possible: no scored expert trials" in html
    assert "No fold could be fitted" in html
    json.loads((tmp_path / "one" / "evaluation.json").read_text())  # strict JSON (no NaN)


def test_report_lists_comparisons_statement_and_composite(evaluated, tmp_path):
    html = write_skill_report(evaluated, tmp_path / "rep").read_text()
    for text in ("Which score beats duration", "expert vs novice", "expert vs intermediate",
                 "intermediate vs novice", "Composite score", "lower is better", "Study planning",
                 "trainees per group", "expert-model subjects"):
        assert text in html, text
    assert (tmp_path / "rep" / "scores_vs_duration.png").read_bytes()[:4] == b"\x89PNG"


# --- bad input and the command ---------------------------------------------------------------


def test_bad_input_is_named_before_fitting(cohort):
    with pytest.raises(DatasetError, match="expert_subjects = 'Z9'"):
        evaluate_skill(cohort, SkillConfig(("E1", "Z9"), model=SMALL))
    with pytest.raises(DatasetError, match="labels = 'subtask': no trial of the data has subtask labels"):
        evaluate_skill(cohort, SkillConfig(("E1",), "subtask", model=SMALL))


def test_trials_without_the_layer_are_left_out_and_reported(cohort):
    trials = copy.deepcopy([t for t in cohort if t.meta.subject in ("E1", "E2", "N1")])
    trials[-1].primitive = None  # N1 #2: a trial whose transcription is missing
    cfg = SkillConfig(("E1", "E2"), "auto", model=SMALL, n_boot=100, orientation_scores=False)
    ev = evaluate_skill(trials, cfg)
    assert ev.layer == "primitive" and len(ev.trials) == 8
    assert any("1 trial(s) without primitive labels are left out: N1 #2" in n for n in ev.notes)


def test_iras_evaluate_on_a_jigsaws_folder(cohort, tmp_path, capsys):
    root = export_jigsaws(cohort, tmp_path / "jig", "Tiny")
    out = tmp_path / "out"
    args = ["evaluate", str(root), "--expert-subjects", "E1,E2", "--labels", "primitive", "--states", "1",
            "--decimate", "3", "--megali-samples", "0", "--bootstrap", "100", "--features", "no_identity",
            "--plan-power", "0.8", "--out", str(out), "--json"]
    assert main(args) == 0
    j = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert j["expert_subjects"] == ["E1", "E2"] and j["labels"] == "primitive"
    assert j["leave_user_out_checked"] is True and j["power"]
    assert (out / "index.html").exists() and (out / "expert_model_no_identity.npz").exists()
    assert main(["evaluate", str(root), "--expert-subjects", "E1,Q", "--out", str(out)]) == 2
    assert "--expert-subjects = 'Q'" in capsys.readouterr().err
    assert main(["evaluate", str(root), "--labels", "subtask", "--out", str(out)]) == 2
    assert "labels = 'subtask'" in capsys.readouterr().err
