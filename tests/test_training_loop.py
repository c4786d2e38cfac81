"""The whole training loop (thesis 6.1.2) as system tests on the one training Diagram."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iras_drake.experiments.session import SUBTASKS

CLIPPING = SUBTASKS.index("clipping")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.session import default_recognizer_path
    from iras_drake.learning.pipeline import fit_skill

    root = tmp_path_factory.mktemp("models")
    experts = cohort("cholecystectomy_expert")
    skill = fit_skill(experts).save(root / "skill_model")
    # the recogniser shipped with the project (trained on the expert and 36 trainee trials)
    return experts, str(skill), str(default_recognizer_path())


def training(models, force_subtask=-1, **kw):
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.session import SessionConfig, training_scenario

    _, skill, rec = models
    cfg = SessionConfig(**kw)
    return build_diagram(training_scenario(cfg, skill, rec, force_subtask=force_subtask))


def simulate(built, phase, plan, t0, t1):
    """Run ``phase`` with the trainee's hand on ``plan`` from plan time t0 to t1 (s)."""
    from pydrake.systems.analysis import Simulator

    from iras_drake.diagram import TrialPlan

    k = plan.time >= t0 - 1e-9
    t = plan.time[k] - t0
    q = plan.measured_js[k]
    ctx = built.create_context(TrialPlan.of(t, q), phase)
    sim = Simulator(built.diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(t1 - t0)
    return ctx


def straying_plan(experts, offset_m, t_from):
    """The expert's first trial, with the right tip pushed ``offset_m`` (world x) from ``t_from`` on."""
    from iras_drake.trainer.kinematics import joints_from_tip_world, tip_position_world

    plan = dataclasses.replace(experts[0], measured_js=experts[0].measured_js.copy())
    tips = tip_position_world(plan.measured_js)
    ramp = np.clip((plan.time - t_from) / 1.0, 0.0, 1.0)
    p = tips[:, 1] + ramp[:, None] * np.asarray(offset_m)
    q = plan.measured_js
    q[:, 5:] = joints_from_tip_world(p, "right", roll=q[:, 7], grasp=q[:, 9])
    return plan


def test_trainee_straying_in_subtask_3_is_pulled_towards_the_clip_deployment_model(models):
    from iras_drake.control.haptic_cue import nearest_on_segments
    from iras_drake.control.intent_cue import subtask_paths
    from iras_drake.learning.pipeline import SkillModel

    experts, skill, _ = models
    trial = experts[0]
    start = trial.time[trial.meta.landmarks["clipping_start"]]
    end = trial.time[trial.meta.landmarks["clipping_end"]]
    t_stray = start + 0.5 * (end - start)
    plan = straying_plan(experts, (0.0, 0.0, 0.012), t_stray)  # 12 mm up, off the clipping path
    built = training(models)
    ctx = simulate(built, "practice", plan, start - 16.0, min(end, t_stray + 6.0))
    logs = built.loggers
    t = logs["cue_force"].FindLog(ctx).sample_times() + (start - 16.0)
    force = logs["cue_force"].FindLog(ctx).data().T.reshape(-1, 2, 3)
    active = logs["active_subtask"].FindLog(ctx).data()[0]
    x = logs["state"].FindLog(ctx).data().T
    late = t > t_stray + 2.0
    assert late.sum() > 20
    # the estimator recognised clipping (most of the time), so the cue came from the clip-deployment model
    assert np.mean(active[late] == CLIPPING) > 0.6, np.unique(active[late], return_counts=True)
    late &= active == CLIPPING
    assert np.linalg.norm(force[late, 1], axis=-1).max() > 0.5
    # and it pulls towards the clipping model's path: eq 3.13 says f = phi (t_m - t_n), so the
    # point the cue pulls to, t_n + f / phi, lies on the clipping path -- not on another subtask's
    from iras_drake.trainer.kinematics import tip_position_world

    cue = built.scenario.haptic_cue
    paths = subtask_paths(SkillModel.load(skill))
    tips = tip_position_world(x[late, :10])[:, 1]
    f = force[late, 1]
    norm = np.linalg.norm(f, axis=-1)
    strong = (norm > 0.5) & (norm < 0.95 * cue.max_force_n)  # below the bound: f = phi d exactly
    assert strong.sum() > 10
    target = tips[strong] + f[strong] / cue.phi_n_per_m

    def distance(points, p):
        return float(np.linalg.norm(nearest_on_segments(points, p, 0, len(points) - 1)[0] - p))

    dist = {name: float(np.median([distance(path.points[:, 1], p) for p in target]))
            for name, path in paths.items()}
    assert dist["clipping"] < 0.003, dist
    assert dist["clipping"] == min(dist.values()), dist


def test_wrong_subtask_forced_keeps_the_cue_within_the_bound(models):
    experts, _, _ = models
    trial = experts[0]
    start = trial.time[trial.meta.landmarks["division_start"]]
    built = training(models, force_subtask=SUBTASKS.index("dissection"))  # wrong: it is division
    ctx = simulate(built, "practice", trial, start, start + 4.0)
    force = built.loggers["cue_force"].FindLog(ctx).data().T.reshape(-1, 2, 3)
    dev = built.loggers["cue_deviation"].FindLog(ctx).data()
    bound = built.scenario.haptic_cue.max_force_n
    # far from the (wrong) dissection path, so the cue is at its bound, never beyond it
    assert dev.max() > 0.01
    assert np.linalg.norm(force, axis=-1).max() == pytest.approx(bound, rel=1e-6)
    assert np.linalg.norm(force, axis=-1).max() <= bound + 1e-9
    # and what reached the motors stayed within the supervisor's effort bounds
    act = built.loggers["actuation"].FindLog(ctx).data().T
    limit = np.tile(built.scenario.supervisor.max_effort, 2)
    assert np.all(np.abs(act) <= limit + 1e-9)


def test_session_stop_and_resume_keeps_every_trial(models, tmp_path):
    from iras_drake.data.format import load_trial
    from iras_drake.experiments.session import SessionConfig, run_session

    _, skill, rec = models
    cfg = SessionConfig(out=str(tmp_path / "s"), familiarisation=1, cycles=1, tests=1,
                        skill_model=skill, recognizer=rec, max_trial_s=1.5, report=False)
    first = run_session(cfg, stop_after=2, progress=lambda m: None)
    assert [c["phase"] for c in first.trials] == ["familiarisation", "guided"]
    kept = {c["file"]: load_trial(c["file"]).n_frames for c in first.trials}
    stamps = {f: (tmp_path / f).stat().st_mtime_ns for f in kept}
    second = run_session(cfg, progress=lambda m: None)
    assert [c["phase"] for c in second.trials] == ["familiarisation", "guided", "practice", "test"]
    for f, n in kept.items():  # the recorded trials were kept, not recorded again
        assert (tmp_path / f).stat().st_mtime_ns == stamps[f]
        assert load_trial(f).n_frames == n
    for c in second.trials:
        tr = load_trial(c["file"])
        assert tr.n_frames >= 1.5 * tr.meta.rate_hz - 2
        assert tr.meta.extra["phase"] == c["phase"]


def test_session_refuses_models_of_another_task(models, tmp_path):
    from iras_drake.config import ConfigError
    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.session import SessionConfig, run_session
    from iras_drake.learning.pipeline import fit_skill

    other = fit_skill(cohort("tissue_division")).save(tmp_path / "tissue")
    _, _, rec = models
    cfg = SessionConfig(out=str(tmp_path / "s"), skill_model=str(other), recognizer=rec)
    with pytest.raises(ConfigError, match="tissue_division"):
        run_session(cfg, progress=lambda m: None)
    assert not list((tmp_path / "s" / "trials").glob("*.h5"))


def test_fresh_context_starts_in_the_scenario_phase_and_runs(models):
    from iras_drake.diagram import PHASE_ROUTES, PHASES

    built = training(models, force_subtask=0)
    assert built.scenario.mode.phase == "practice"
    ctx = built.create_context()
    assert built.diagram.GetInputPort("phase").Eval(ctx)[0] == PHASES.index("practice")
    for sw, choice in zip(built.parts.phases.switches, PHASE_ROUTES["practice"], strict=True):
        c = sw.selector.get_system().GetMyContextFromRoot(ctx)
        assert sw.selector.Eval(c) == sw.index[choice]  # each switch routes the practice choice
    ct, fc = built.parts.position.system, built.parts.force.controller
    assert not ct.is_enabled(ct.GetMyContextFromRoot(ctx))  # the idle branch holds
    assert fc.is_enabled(fc.GetMyContextFromRoot(ctx))
    built.simulate(0.1, context=ctx)  # and the default context simulates


def test_each_part_samples_at_its_scenario_rate(models, tmp_path):
    """Patient, cue, hand, force chain and recorder at the rates the session's scenario names,
    each period a whole number of plant steps (docs/architecture.md, "Speed and rates")."""
    from iras_drake.data.trial import TrialMeta
    from iras_drake.experiments.session import TASK

    built = training(models)
    sc, d = built.scenario, built.core  # the parts' Diagram (the trial player sits outside it)
    dt = sc.plant.time_step_s

    def period(name: str) -> float:
        return d.GetSubsystemByName(name).GetUniquePeriodicDiscreteUpdateAttribute().period_sec()

    assert period("intent_cue") == pytest.approx(sc.haptic_cue.period_s)
    assert period("force_controller") == pytest.approx(sc.force_control.period_s)
    assert period("friction_compensator") == pytest.approx(sc.force_control.period_s)
    assert period("hand") == pytest.approx(1.0 / sc.hand.rate_hz)
    for p in (sc.patient.update_period_s, sc.haptic_cue.period_s, sc.force_control.period_s):
        assert p / dt == pytest.approx(round(p / dt))
    # the shipped session samples the patient and the cue slower than the plant, not slower than the data
    assert sc.patient.update_period_s > dt and sc.haptic_cue.period_s > dt
    assert 1.0 / sc.haptic_cue.period_s >= sc.mode.estimator_rate_hz
    ctx = built.create_context()
    rec = built.recorder
    rec.start(tmp_path / "t.h5", TrialMeta(subject="s", skill_level="trainee", task=TASK, trial_number=0,
                                           rate_hz=sc.recorder.rate_hz, subtask_names=SUBTASKS))
    t_end = 0.25
    built.simulate(t_end, context=ctx)
    rec.stop()
    pi = d.GetSubsystemByName("patient_interaction")
    last = pi.GetOutputPort("patient_state").Eval(pi.GetMyContextFromRoot(ctx)).time
    per = sc.patient.update_period_s
    assert last == pytest.approx(np.floor(t_end / per + 1e-9) * per)
    assert rec.frames_recorded == int(np.floor(t_end * sc.recorder.rate_hz + 1e-9)) + 1
