"""``iras session --trainee``'s hook (iras_drake.records.training) on real, short sessions of the
training Diagram: a new trainee is added, the curriculum's first session runs, a session stopped
after one trial keeps that trial in the record and resumes in the same folder, every trial is
recorded with its file's checksum and metrics, and the next session moves to cued practice;
``iras records import`` records a session folder made without the records."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from iras_drake.records.rules import ProficiencyRules, plan_next
from iras_drake.records.store import Store, file_checksum

pytestmark = pytest.mark.timeout(600)
ROOT = Path(__file__).resolve().parents[1]


def test_a_trainee_session_is_recorded_stopped_resumed_and_imported(tmp_path):
    from iras_drake.experiments.session import (
        SessionConfig,
        default_recognizer_path,
        expert_trials,
        run_session,
    )
    from iras_drake.records.importer import import_sessions
    from iras_drake.records.training import run_for_trainee

    said = []
    store = Store(f"sqlite:///{tmp_path / 'root' / 'records.sqlite'}", log=said.append)
    rules = ProficiencyRules()
    base = SessionConfig(
        skill_model=str(ROOT / "models" / "skills" / "cholecystectomy"),
        recognizer=str(default_recognizer_path()),
        max_trial_s=1.5,
        report=False,
    )

    def run(cfg, n):
        return run_session(cfg, stop_after=n, progress=lambda m: None)

    ts, cfg, result, st = run_for_trainee(
        base, "erin", store, rules, run, expert_trials, tmp_path / "root", stop_after=1, log=said.append
    )
    assert ts.added and any("erin is new" in s for s in said)
    assert (ts.plan.exercise, ts.plan.level) == ("dissection", "complete_guidance")
    assert st is None and len(result.trials) == 1  # stopped after the guided replay
    tid = ts.trainee["id"]
    assert [t["phase"] for t in store.trials(tid)] == ["guided"]
    assert store.sessions(tid)[0]["status"] == "running"
    ts2, cfg2, result2, st = run_for_trainee(
        base, "erin", store, rules, run, expert_trials, tmp_path / "root", log=said.append
    )
    assert ts2.resumed and ts2.session_id == ts.session_id and cfg2.out == cfg.out
    assert not ts2.added
    trials = store.trials(tid)
    assert [t["phase"] for t in trials] == ["guided", "practice"]
    for t in trials:  # the record points at the files, with their checksums
        assert Path(t["file"]).is_file() and file_checksum(t["file"]) == t["checksum"]
        assert Path(t["file"]).parent == Path(cfg.out).resolve() / "trials"
    names = {(ex, n) for _, ex, n, _, _ in store.values(tid)}
    assert ("", "task_time") in names and ("dissection", "path_length_left") in names
    assert ("dissection", "composite") in names  # the default proficiency metric, a score
    assert store.sessions(tid)[0]["status"] == "complete"
    assert {s.exercise: s.level for s in st}["dissection"] == "cued_practice"
    assert store.proficiency(tid)["dissection"]["level"] == "cued_practice"
    refs = store.references(rules.metric, ts.expert_model, ts.expert_version)
    assert set(rules.exercises) <= set(refs) and all(r.n == 10 and r.sd > 0 for r in refs.values())
    plan = plan_next(store.history(tid, rules.metric), refs, rules)
    assert (plan.exercise, plan.level) == ("dissection", "cued_practice")
    assert plan.session.tests >= 1
    store.close()

    # a session folder made without the records, imported into another database
    old = tmp_path / "old" / "s1"
    shutil.copytree(cfg.out, old)
    other = Store(f"sqlite:///{tmp_path / 'other.sqlite'}", log=lambda m: None)
    res = import_sessions(other, tmp_path / "old", log=lambda m: None)
    assert res == {"sessions": 1, "trials": 2, "new_trainees": 1, "skipped": 0}
    t = other.trainee("erin")
    assert [x["phase"] for x in other.trials(t["id"])] == ["guided", "practice"]
    assert all(Path(x["file"]).is_relative_to(old) for x in other.trials(t["id"]))
    assert import_sessions(other, tmp_path / "old", log=lambda m: None)["skipped"] == 1
    other.close()


def test_the_composite_ranks_a_skilled_trainee_above_a_novice_per_exercise():
    """The default proficiency metric on the built-in cohorts: the expert's reference (each expert
    trial on the scale of the others), a skilled and a novice synthetic trainee's composite."""
    import numpy as np

    from iras_drake.data.synthetic import cohort, generate_trial, make_profile
    from iras_drake.records.training import COMPOSITE, composite_scores, expert_references

    experts = cohort("cholecystectomy_expert")
    table = expert_references(experts)
    exercises = ProficiencyRules().exercises
    for ex in exercises:
        ref = table[(ex, COMPOSITE)]
        assert ref.n == len(experts) and ref.sd > 0 and abs(ref.mean) < 1.0
    by_skill = {}
    for skill in (0.1, 0.9):
        vals = {}
        for k in range(4):
            trial = generate_trial("cholecystectomy", make_profile(f"s{skill}", skill, 11 + k), k)
            for ex, name, v in composite_scores(trial, table):
                assert name == COMPOSITE
                vals.setdefault(ex, []).append(v)
        by_skill[skill] = {ex: float(np.mean(v)) for ex, v in vals.items()}
    for ex in ("", *exercises):
        assert by_skill[0.9][ex] > by_skill[0.1][ex], (ex, by_skill)
