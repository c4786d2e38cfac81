"""The GMR trajectory source: smooth, time-scaled, limit-checked, and tracked by complete guidance."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER, arm_slice
from iras_drake.data.synthetic import cohort
from iras_drake.learning.pipeline import SkillLearner, SkillModel
from iras_drake.learning.trajectory import GmrTrajectory


@pytest.fixture(scope="module")
def model():
    return SkillLearner().fit(cohort("tissue_division")).model_


@pytest.fixture(scope="module")
def source(model):
    from iras_drake.systems.gmr_source import GmrTrajectorySource

    return GmrTrajectorySource(model, duration_s=20.0, limit_policy="refuse")


def test_source_ports_follow_the_gmr_time_scaled(model, source):
    ctx = source.CreateDefaultContext()
    k = model.duration_s / 20.0
    for t in (0.5, 7.3, 13.0, 19.5):
        ctx.SetTime(t)
        x = source.GetOutputPort("desired_state").Eval(ctx)
        assert x.shape == (20,)
        mean, _ = model.arms["right"].predict([t * k])
        # Right arm's GMR mean (inside the limits there) at the scaled time: spline error only.
        np.testing.assert_allclose(x[arm_slice("right")][:4], mean[0][:4], atol=1e-6)
    assert source.GetOutputPort("desired_acceleration").Eval(ctx).shape == (10,)


def test_velocity_and_acceleration_are_the_derivatives_of_position(source):
    tr = source.trajectory
    eps = 1e-6
    for t in np.random.default_rng(0).uniform(0.5, 19.5, 40):
        q, v, a = tr.evaluate(t)
        qp, vp, _ = tr.evaluate(t + eps)
        qm, vm, _ = tr.evaluate(t - eps)
        np.testing.assert_allclose((qp - qm) / (2 * eps), v, atol=1e-6 + 1e-5 * np.abs(v).max())
        np.testing.assert_allclose((vp - vm) / (2 * eps), a, atol=1e-4 + 1e-4 * np.abs(a).max())
    assert np.all(np.isfinite(a))
    # At rest before the start and after the end.
    q0, v0, a0 = tr.evaluate(-1.0)
    q1, v1, a1 = tr.evaluate(25.0)
    assert not v0.any() and not a0.any() and not v1.any() and not a1.any()
    np.testing.assert_allclose(q0, tr.evaluate(0.0)[0])


def test_time_scaling_scales_velocity(model):
    slow = GmrTrajectory(model, duration_s=2 * model.duration_s, limit_policy="refuse")
    fast = GmrTrajectory(model, duration_s=model.duration_s, limit_policy="refuse")
    qs, vs, as_ = slow.evaluate(2 * 10.0)
    qf, vf, af = fast.evaluate(10.0)
    np.testing.assert_allclose(qs, qf, atol=1e-12)
    np.testing.assert_allclose(vs, vf / 2, atol=1e-12)
    np.testing.assert_allclose(as_, af / 4, atol=1e-12)


def test_uncovered_joints_hold_and_limits_are_refused(model):
    hold = np.clip(np.full(10, 0.05), JOINT_LOWER, JOINT_UPPER)
    hold[3] = hold[8] = 0.12
    only_right = GmrTrajectory(model, arms=("right",), hold_q=hold, limit_policy="refuse")
    q, v, _ = only_right.evaluate(5.0)
    np.testing.assert_array_equal(q[arm_slice("left")], hold[arm_slice("left")])
    assert not v[arm_slice("left")].any()
    # The learned grasp undershoots its 0 rad limit, which the demos touch (held shut at 0 rad):
    # the default saturates exactly that, "strict" refuses it.
    with pytest.raises(ValueError, match="left_grasp"):
        GmrTrajectory(model, limit_policy="strict")
    default = GmrTrajectory(model)
    assert 0 < default.clipped.max() < np.deg2rad(10)
    assert set(np.flatnonzero(default.clipped)) <= {4, 9}  # the grasps only
    qg = default.q_grid
    assert np.all(qg >= JOINT_LOWER) and np.all(qg <= JOINT_UPPER)
    # A model driving a joint past a limit its demos never came near is refused.
    shifted = copy.deepcopy(model)
    shifted.arms["left"].means[:, 1 + 1] += 1.2  # left yaw + 1.2 rad: past the 60 deg limit
    with pytest.raises(ValueError, match="left_yaw"):
        GmrTrajectory(shifted)
    forced = GmrTrajectory(shifted, limit_policy="clip")
    assert forced.clipped[1] > 0.1 and np.all(forced.q_grid <= JOINT_UPPER)
    with pytest.raises(ValueError, match="duration_s"):
        GmrTrajectory(model, duration_s=-1.0)
    with pytest.raises(ValueError, match="arms"):
        GmrTrajectory(model, arms=("middle",))


def test_source_loads_a_saved_model(tmp_path, model):
    from iras_drake.systems.gmr_source import GmrTrajectorySource

    path = model.save(tmp_path / "m")
    src = GmrTrajectorySource(str(path), duration_s=20.0, limit_policy="refuse")
    np.testing.assert_allclose(src.initial_state(), GmrTrajectory(SkillModel.load(path), 20.0,
                                                                   limit_policy="refuse").evaluate(0.0)[0].tolist()
                               + [0.0] * 10)


def test_guidance_from_the_gmr_source_tracks_within_one_millimetre(tmp_path, model):
    """Max tip error <= 1 mm (the foundation's bound with a user's hand; here without a hand),
    through :func:`iras_drake.diagram.build_diagram` with ``trajectory.source = skill_model``."""
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.guidance import run_guidance
    from iras_drake.scenario import CompleteGuidance, Scenario, TrajectoryConfig
    from iras_drake.trainer.tracking import tracking_errors

    path = str(model.save(tmp_path / "skill"))
    duration = 8.0
    sc = Scenario(mode=CompleteGuidance(trajectory=TrajectoryConfig(source="skill_model", path=path,
                                                                    duration_s=duration)))
    sc.hand.mode = "none"
    run = run_guidance(build_diagram(sc), duration)
    q, q_ref = run.q, run.q_ref
    # The logged reference is the learned skill's GMR mean, time-scaled.
    gmr = GmrTrajectory(model, duration)
    np.testing.assert_allclose(q_ref[10], gmr.evaluate(run.t[10])[0], atol=1e-4)
    err = tracking_errors(q, q_ref)
    assert max(err.tip_max_mm().values()) <= 1.0, err.tip_max_mm()
    # The reference really moved the tips (tens of mm), so the bound is not trivial.
    from iras_drake.trainer.kinematics import tip_position_world

    assert np.all(np.ptp(tip_position_world(q_ref), axis=0).max(axis=-1) > 0.02)


def test_scenario_file_for_skill_guidance_loads_strictly():
    from iras_drake.conventions import repo_root
    from iras_drake.scenario import load_scenario

    sc = load_scenario(repo_root() / "diagrams" / "guidance_skill_model.yaml")
    assert sc.kind == "complete_guidance" and sc.trajectory.source == "skill_model"
    assert sc.trajectory.path == "models/skills/tissue_division" and sc.trajectory.duration_s > 0
