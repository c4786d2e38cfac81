"""Synthetic surgeons: determinism, labels against the plan, landmarks reached, skill effects."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.data import synthetic as S
from iras_drake.data.trial import TOOLS
from iras_drake.patient.landmarks import default_landmarks
from iras_drake.trainer.kinematics import tip_position_world


@pytest.fixture(scope="module")
def expert_trial():
    return S.generate_trial("cholecystectomy", S.make_profile("expert", 1.0, 200), 0)


@pytest.fixture(scope="module")
def novice_trial():
    return S.generate_trial("cholecystectomy", S.make_profile("nov", 0.05, 200), 0)


def test_same_seed_identical_trials_and_other_trial_differs():
    p = S.make_profile("S1", 0.85, 101)
    a = S.generate_trial("tissue_division", p, 3)
    b = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 3)
    c = S.generate_trial("tissue_division", p, 4)
    for f in ("time", "measured_js", "measured_jv", "measured_cp", "measured_cf", "footswitch", "primitive"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert [e.time for e in a.events] == [e.time for e in b.events]
    assert a.n_frames != c.n_frames or not np.allclose(a.measured_js, c.measured_js)


def test_primitive_labels_match_the_plan(expert_trial):
    t = expert_trial
    names = t.meta.primitive_names
    for seg in t.meta.extra["segments"]:
        arm = 0 if seg["arm"] == "left" else 1
        lab = t.primitive[seg["start"]: seg["end"] + 1, arm]
        assert np.all(lab == names.index(seg["primitive"])), seg
    # every label of an arm names that arm's primitive
    for arm, name in enumerate(("left", "right")):
        used = {names[i] for i in np.unique(t.primitive[:, arm])}
        assert all(n.startswith(name + "_") for n in used)
        assert len(used) == t.meta.extra["n_primitives_true"][name]


def test_subtask_landmarks_contiguous_and_long_enough(expert_trial):
    t = expert_trial
    lm = t.meta.landmarks
    prev_end = -1
    for k, name in enumerate(("dissection", "clearance_check", "clipping", "division")):
        s, e = lm[f"{name}_start"], lm[f"{name}_end"]
        assert s == prev_end + 1
        assert np.all(t.subtask[s: e + 1] == k)
        assert e - s + 1 >= 600  # recognition windows of 600 frames at 42 Hz
        prev_end = e
    assert prev_end == t.n_frames - 1
    assert t.meta.rate_hz == 42.0


def test_tools_per_subtask_follow_the_thesis(expert_trial):
    t = expert_trial
    want = ["hook_electrode", "curved_forceps", "clip_applicator", "scissors"]
    for k, tool in enumerate(want):
        m = t.subtask == k
        assert np.all(t.tool_id[m, 1] == TOOLS.index(tool))
    assert np.all(t.tool_id[:, 0] == TOOLS.index("grasping_forceps"))


def test_tips_reach_landmarks_through_the_trocars(expert_trial):
    t = expert_trial
    lm = default_landmarks()
    # measured_cp is the forward kinematics of measured_js
    assert np.allclose(t.measured_cp[..., :3], tip_position_world(t.measured_js), atol=1e-12)
    assert np.allclose(np.linalg.norm(t.measured_cp[..., 3:], axis=-1), 1.0)
    clips = [e for e in t.events if e.kind == "clip"]
    assert len(clips) == 3
    for ev, site in zip(clips, ("clip_site_1", "clip_site_2", "clip_site_3"), strict=True):
        tip = t.measured_cp[ev.info["frame"], 1, :3]
        assert np.linalg.norm(tip - lm.point(site)) < 0.006
    cut = [e for e in t.events if e.kind == "cut"]
    assert len(cut) == 1
    assert np.linalg.norm(t.measured_cp[cut[0].info["frame"], 1, :3] - lm.point("cut_site")) < 0.006
    grasp = [e for e in t.events if e.kind == "grasp"][0]
    assert np.linalg.norm(t.measured_cp[grasp.info["frame"], 0, :3] - lm.point("grasp_point")) < 0.006
    assert t.measured_js[grasp.info["frame"], 4] < 0.15  # jaws closed on the pouch


def test_footswitch_only_while_the_hook_is_in_the_dissection_zone(expert_trial):
    t = expert_trial
    lm = default_landmarks()
    fs = t.footswitch
    assert fs.any()
    assert np.all(t.subtask[fs] == 0)
    assert np.all(t.tool_id[fs, 1] == TOOLS.index("hook_electrode"))
    d = np.linalg.norm(t.measured_cp[fs, 1, :3] - lm.point("dissection_zone"), axis=-1)
    assert d.max() < lm.radii["dissection_zone"] + 0.006
    assert sum(e.kind == "cautery" for e in t.events) >= 1


def test_velocity_is_the_derivative_of_position(expert_trial):
    t = expert_trial
    assert np.allclose(t.measured_jv, np.gradient(t.measured_js, t.time, axis=0))


def _path_length(t):
    return np.linalg.norm(np.diff(t.tip_positions(), axis=0), axis=-1).sum()


def test_skill_matters(expert_trial, novice_trial):
    e, n = expert_trial, novice_trial
    assert n.duration_s > 1.3 * e.duration_s
    assert _path_length(n) > 1.3 * _path_length(e)
    # physiological tremor: more power at 8-12 Hz in the novice's tip motion (FFT, 42 Hz sampling)
    def band_power(t):
        x = t.tip_positions()[:, 1, 0]
        x = x - np.convolve(x, np.ones(9) / 9, mode="same")  # remove the slow motion
        f = np.fft.rfftfreq(len(x), 1.0 / t.meta.rate_hz)
        p = np.abs(np.fft.rfft(x)) ** 2 / len(x)
        return p[(f >= 8) & (f <= 12)].mean()

    assert band_power(n) > 3 * band_power(e)
    pe, pn = S.make_profile("a", 1.0, 1), S.make_profile("a", 0.0, 1)
    assert pn.tremor_m > pe.tremor_m and pn.hesitation > pe.hesitation and pn.detour_m > pe.detour_m
    assert e.meta.skill_level == "expert" and n.meta.skill_level == "novice"


def test_cohort_sizes_and_rates():
    td = S.cohort("tissue_division")
    assert len(td) == 22 and {t.meta.subject for t in td} == {"S1"}
    assert 7500 < sum(t.n_frames for t in td) < 9500
    assert td[0].meta.rate_hz == 8.3
    assert td[0].meta.extra["n_primitives_true"] == {"left": 5, "right": 5}
    cd = S.cohort("clip_deployment")
    assert [t.meta.subject for t in cd].count("S2") == 22 and [t.meta.subject for t in cd].count("S3") == 24
    profs = S.cohort_profiles("cholecystectomy_trainees")
    assert [p.subject for p, _, _ in profs] == [f"T{i:02d}" for i in range(1, 13)]
    assert all(n == 10 for _, n, _ in profs)
    skills = [p.skill for p, _, _ in profs]
    assert max(skills) - min(skills) > 0.4


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="skill"):
        S.make_profile("x", 1.5, 1)
    with pytest.raises(KeyError, match="task"):
        S.generate_trial("appendectomy", S.make_profile("x", 0.5, 1), 0)
    with pytest.raises(ValueError, match="rate_hz"):
        S.generate_trial("tissue_division", S.make_profile("x", 0.5, 1), 0, rate_hz=-1.0)


def test_learning_task_primitives_are_kinematically_distinct():
    """Every primitive of the learning tasks ends at its own via-point: the planned end points of
    different moving primitives of an arm, and the arm's start, are farther apart than the
    via-point scatter (so a spatial clustering can separate them; a "hold" stays where it is)."""
    for task in ("tissue_division", "clip_deployment"):
        t = S.generate_trial(task, S.make_profile("S2", 0.85, 102), 0)
        for arm in ("left", "right"):
            segs = [sg for sg in t.meta.extra["segments"] if sg["arm"] == arm]
            assert len({sg["primitive"] for sg in segs}) == t.meta.extra["n_primitives_true"][arm] == 5
            start = t.measured_cp[0, 0 if arm == "left" else 1, :3]
            ends = [np.asarray(sg["via_point"]) for sg in segs if sg["target"] is not None]
            pts = np.vstack([start, *ends])
            d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
            assert d[np.triu_indices(len(pts), 1)].min() > 0.004, (task, arm)
