"""The simulated technical-evaluation study end to end, its report, and ``iras evaluate``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from iras_drake.cli import main
from iras_drake.config import ConfigError, from_dict
from iras_drake.evaluation.expert_model import ExpertModelConfig
from iras_drake.evaluation.features import FeatureConfig
from iras_drake.evaluation.pipeline import FULL, NO_IDENTITY, evaluate
from iras_drake.evaluation.report import write_report
from iras_drake.evaluation.study import StudyConfig, TrainingEffectModel, describe_model, run_study

SMALL_MODEL = {
    "n_states": 2,
    "decimate": 4,
    "megali_samples": 3,
    "n_iter": 10,
    "features": {"groups": ["P_LO", "P_RO", "PO_R", "alpha_L", "alpha_R"]},
}
SMALL_STUDY = {
    "n_trainees": 4,
    "n_cycles": 2,
    "n_tests": 3,
    "expert_trials": 6,
    "seed": 1,
    "expert_model": SMALL_MODEL,
}


def small_config() -> StudyConfig:
    return from_dict(StudyConfig, SMALL_STUDY)


@pytest.fixture(scope="module")
def study():
    return run_study(small_config(), progress=lambda m: None)


def test_training_effect_model_hand_computed():
    m = TrainingEffectModel(gain={"A": 0.2, "B": 0.1}, practice_gain=0.03)
    # s <- s + 0.2 (1 - s) then s <- s + 0.03 (1 - s), twice, from 0.2
    s1 = 0.2 + 0.2 * 0.8
    s1 += 0.03 * (1 - s1)
    s2 = s1 + 0.2 * (1 - s1)
    s2 += 0.03 * (1 - s2)
    assert m.after_training(0.2, "A", 2) == pytest.approx([s1, s2])
    with pytest.raises(ValueError, match="group = 'C'"):
        m.after_training(0.2, "C", 1)


def test_study_config_is_strict():
    with pytest.raises(ConfigError, match="n_trainees = 5"):
        from_dict(StudyConfig, {"n_trainees": 5})
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(StudyConfig, {"n_trainee": 4})
    with pytest.raises(ConfigError, match="gain.A"):
        from_dict(StudyConfig, {"effect": {"gain": {"A": 1.5, "B": 0.1}}})


def test_study_end_to_end_small(study):
    data, ev = study
    cfg = small_config()
    assert sorted(data.groups.values()) == ["A", "A", "B", "B"]  # random split into two equal groups
    assert len(data.expert) == 6 and len(data.practice) == 4 * 2 and len(data.tests) == 4 * 3
    for subj, s0 in data.initial_skill.items():  # the documented model, not an outcome
        assert data.trained_skill[subj] == pytest.approx(
            cfg.effect.after_training(s0, data.groups[subj], 2)[-1]
        )
    assert {t.meta.extra["session_kind"] for t in data.practice} == {"practice"}
    # the pipeline: expert model on the expert only, every test trial scored with both feature sets
    assert set(ev.scores) == {FULL, NO_IDENTITY}
    assert all(len(v) == 12 for v in ev.scores.values())
    assert ev.subtask_names == ["dissection", "clearance_check", "clipping", "division"]
    assert {t["subject"] for t in ev.trainee_trials}.isdisjoint(ev.models[FULL].training_subjects)
    top = ev.top_n(FULL)
    assert set(top) == set(ev.subtask_names) and set(top["dissection"]) == {2, 4, 6}
    # the duration baseline of Table 6-1: share of A among the 4 shortest dissections
    d0 = np.array([ev.scores[FULL][i].subtasks[0].duration_s for i in range(12)])
    shortest = np.argsort(d0, kind="stable")[:4]
    assert ev.top_n_duration()["dissection"][4] == pytest.approx(
        np.mean([ev.trainee_trials[i]["group"] == "A" for i in shortest]))
    curves = ev.session_curves(FULL)
    assert [k for k, _, _ in curves["clipping"]["A"]] == [1, 2, 3]
    # Fig 6-4 means are the group's mean raw log-likelihood per test session
    raw = ev.score_matrix(FULL, "loglik")[:, 2]
    sel = [i for i, t in enumerate(ev.trainee_trials) if t["group"] == "A" and t["session"] == 2]
    assert curves["clipping"]["A"][1][1] == pytest.approx(raw[sel].mean())
    mt = ev.metric_table()
    assert 0.0 <= mt["path_length_right"]["test"]["p"] <= 1.0
    assert "test_subject_means" in mt["task_time"] and "expert" in mt["task_time"]
    st = ev.score_table()
    assert "baseline:duration_s" in st and f"{NO_IDENTITY}:loglik_per_frame" in st
    sv = ev.skill_validity()
    assert "baseline:-duration_s" in sv and -1.0 <= sv[f"{FULL}:loglik_per_frame"]["spearman"] <= 1.0
    json.dumps(ev.to_json(), default=float)


def test_evaluate_refuses_expert_among_trainees_and_missing_group(study):
    data, _ = study
    cfg = ExpertModelConfig(n_states=1, features=FeatureConfig(groups=("P_RO",)), megali_samples=0)
    with pytest.raises(ValueError, match="leave the scored subject out"):
        evaluate(data.expert[:3], data.expert[3:], {"expert": "A"}, cfg, (FULL,), progress=None)
    with pytest.raises(ValueError, match="subject 'P01' has no group"):
        evaluate(data.expert, data.tests, {}, cfg, (FULL,), progress=None)


def test_report_files_exist_and_hold_the_tables(study, tmp_path):
    data, ev = study
    path = write_report(ev, tmp_path / "rep", notes=[describe_model(small_config())])
    html = path.read_text()
    for text in (
        "Table 6-1",
        "Tables 6-2 / 6-3",
        "Fig 6-4",
        "duration baseline",
        "score cards",
        "MODEL, not a finding",
        "path_length_right (mm)",
        "p (subject means)",
        "ranked by subtask duration alone",
    ):
        assert text in html, text
    for png in (
        "fig_6_4_session_loglik.png",
        "metrics_by_group.png",
        "score_vs_duration.png",
        *(f"card_{s}.png" for s in data.groups),
    ):
        f = tmp_path / "rep" / png
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert png in html
    summary = json.loads((tmp_path / "rep" / "evaluation.json").read_text())
    assert summary["n_trainee_trials"] == 12
    # the metric table in the HTML shows group A's mean task time as computed from the trials
    a = [t["duration_s"] for t in ev.trainee_trials if t["group"] == "A"]
    assert f"{np.mean(a):.1f} &plusmn; {np.std(a, ddof=1):.1f}" in html


def test_iras_evaluate_study_then_recorded_dataset(tmp_path, capsys):
    cfg = tmp_path / "study.yaml"
    cfg.write_text(yaml.safe_dump(SMALL_STUDY))
    rec, out1, out2 = tmp_path / "ds", tmp_path / "r1", tmp_path / "r2"
    code = main(
        [
            "evaluate",
            "--study",
            "--study-config",
            str(cfg),
            "--record",
            str(rec),
            "--out",
            str(out1),
            "--features",
            "eq6.1",
            "--json",
        ]
    )
    assert code == 0
    j = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert j["n_scored_trials"] == 12 and j["expert_subjects"] == ["expert"] and j["labels"] == "subtask"
    ab = next(c for c in j["comparisons"] if c["name"] == "A vs B")
    assert ab["possible"] and ab["n_trials_a"] == ab["n_trials_b"] == 6
    en = next(c for c in j["comparisons"] if c["name"] == "expert vs novice")
    assert not en["possible"]  # the one expert trains the model; the trainees declare no level (thesis)
    assert "skill" in j["correlations"] and j["correlations"]["skill"]["duration"]["rho"] is not None
    assert (out1 / "index.html").exists() and (out1 / "expert_model_eq6.1.npz").exists()
    # the recorded dataset evaluates from disk; groups come from the recorded metadata
    code = main(
        [
            "evaluate",
            str(rec),
            "--expert",
            "expert",
            "--out",
            str(out2),
            "--states",
            "2",
            "--features",
            "no_identity",
            "--megali-samples",
            "0",
            "--json",
        ]
    )
    assert code == 0
    j2 = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert j2["scored_groups"][-2:] == ["A", "B"] and j2["n_scored_trials"] == 4 * 3  # tests, not practice
    assert all(t["scores"]["megali"] is None for t in j2["trials"])  # Megali off
    assert {t["order_source"] for t in j2["trials"]} == {"recorded test session"}
    assert main(["evaluate", str(rec), "--expert", "nobody", "--out", str(out2)]) == 2
    assert "--expert = 'nobody'" in capsys.readouterr().err


def test_patient_events_give_the_bleeding_count():
    """Replayed through the patient model, a trial's events (and its bleeding count) are the patient's."""
    from iras_drake.data.synthetic import generate_trial, make_profile
    from iras_drake.evaluation.metrics import bleeding_events, event_counts
    from iras_drake.evaluation.study import add_patient_events

    tr = generate_trial("cholecystectomy", make_profile("n", 0.2, 5), 0)
    tr.events = []
    add_patient_events(tr, decimate=8)
    kinds = [e.kind for e in tr.events]
    assert "tool_change" in kinds and "cautery" in kinds  # events from the patient, not the generator
    assert bleeding_events(tr) == kinds.count("bleeding") == event_counts(tr).get("bleeding", 0)


@pytest.mark.slow
def test_full_study_reproduces_the_modelled_group_difference(request):
    """The thesis-size study (12 trainees, 5 cycles, 10 tests): with the default MODEL (guidance closes
    the gap twice as fast), group A is closer to the expert in score, path length and task time."""
    if "slow" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("slow study: run with -m slow")
    data, ev = run_study(StudyConfig(), progress=lambda m: None)
    assert len(ev.trainee_trials) == 120
    assert all(v[20] > 0.5 for v in ev.top_n(NO_IDENTITY).values())  # Table 6-1: A holds most of the top 20
    mt = ev.metric_table()
    assert mt["path_length_right"]["A"][0] < mt["path_length_right"]["B"][0]
    assert mt["task_time"]["A"][0] < mt["task_time"]["B"][0]
    st = ev.score_table()
    assert st[f"{NO_IDENTITY}:loglik_per_frame"]["A"][0] > st[f"{NO_IDENTITY}:loglik_per_frame"]["B"][0]
