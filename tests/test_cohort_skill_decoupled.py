"""The skill_decoupled cohort: style independent of skill, declared levels, JIGSAWS round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.data.cohorts import skill_decoupled as S
from iras_drake.data.jigsaws import read_meta_file


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("sd")
    assert main(["synth", "--cohort", "skill_decoupled", "--out", str(out), "--json"]) == 0
    return out / S.TASK_NAME


def test_ground_truth_levels_follow_the_thresholds():
    for p in S.profiles():
        code = S.SUBJECTS[p.subject][1]
        assert p.skill_level == S.LEVELS[code]
        if code == "E":
            assert p.skill >= 0.7
        elif code == "N":
            assert p.skill <= 0.3
        else:
            assert 0.3 < p.skill < 0.7


def test_style_is_independent_of_skill():
    profs = {p.subject: p for p in S.profiles()}
    # every level holds the same four speeds (up to the 3 % jitter): a fast and a slow subject each
    for code in ("E", "I", "N"):
        sp = sorted(profs[s].speed for s, (_, c) in S.SUBJECTS.items() if c == code)
        np.testing.assert_allclose(sp, S.SPEEDS, rtol=0.031)
    # the skill terms still follow the built-in surgeon (tremor grows with 1 - skill)
    tremor = [profs[s].tremor_m for s in S.SUBJECTS]
    skill = [S.SUBJECTS[s][0] for s in S.SUBJECTS]
    assert np.corrcoef(tremor, skill)[0, 1] < -0.9
    # the same seed gives the same cohort, another seed another style
    assert S.profiles() == S.profiles()
    assert [p.speed for p in S.profiles(7)] != [p.speed for p in S.profiles()]


def test_duration_alone_ranks_subjects_wrongly():
    trials = S.generate()
    dur: dict[str, list[float]] = {}
    for t in trials:
        dur.setdefault(t.meta.subject, []).append(t.duration_s)
    mean = {s: np.mean(v) for s, v in dur.items()}
    experts = [s for s, (_, c) in S.SUBJECTS.items() if c == "E"]
    novices = [s for s, (_, c) in S.SUBJECTS.items() if c == "N"]
    # a slow but precise expert takes longer than a fast but sloppy novice
    assert max(mean[s] for s in experts) > min(mean[s] for s in novices)
    assert len(trials) == 12 * S.TRIALS_PER_SUBJECT


def test_written_in_jigsaws_layout_and_imported_back(written):
    kin = sorted((written / "kinematics" / "AllGestures").glob("*.txt"))
    assert len(kin) == 60 and kin[0].name == "TissueDivision_B001.txt"
    meta = read_meta_file(written / "meta_file_TissueDivision.txt")
    assert {v["skill_code"] for v in meta.values()} == {"E", "I", "N"}
    assert meta["TissueDivision_M003"]["skill_code"] == "N"
    assert json.loads((written / S.TRUTH_FILE).read_text())["cohort"] == S.VERSION
    trials = S.load(written)
    assert len(trials) == 60
    t = next(t for t in trials if t.meta.subject == "C")
    assert t.meta.skill_level == "expert" and t.meta.extra["skill"] == 0.85
    assert t.primitive_frame is not None and t.subtask is None  # gestures only, as in JIGSAWS
    assert 6 <= t.meta.extra["grs_total"] <= 30
