"""The laparoscope's camera model: range checks, the 0 and 30 deg scopes about their trocar with a
level horizon, the camera assistant's schedule, the refusal of a pose that sees no anatomy, and
the warning for a video rate the machine cannot keep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iras_drake.config import from_dict
from iras_drake.errors import ConfigError
from iras_drake.patient.anatomy import build_anatomy
from iras_drake.patient.scene import load_scene
from iras_drake.view.scope import (
    LaparoscopeConfig,
    ScopePose,
    aim,
    check_view,
    shaft_direction,
    warn_if_video_too_fast,
)


@pytest.fixture(scope="module")
def points():
    return build_anatomy(load_scene(), cavity=False).sample_points()


@pytest.mark.parametrize("key, value", [
    ("fov_y_rad", 0.05), ("fov_y_rad", 2.5), ("near_m", 0.0), ("near_m", 0.2), ("far_m", 0.004),
    ("far_m", 5.0), ("width", 641), ("height", 8), ("scope", "45deg"), ("port", [0.0, 0.0]),
])
def test_out_of_range_settings_are_named_errors(key, value):
    with pytest.raises(ConfigError, match=key):
        from_dict(LaparoscopeConfig, {key: value})


def test_pose_and_schedule_ranges():
    with pytest.raises(ConfigError, match="pose.pitch_rad"):
        from_dict(LaparoscopeConfig, {"pose": {"pitch_rad": 1.5}})
    with pytest.raises(ConfigError, match="insertion_m"):
        from_dict(LaparoscopeConfig, {"pose": {"insertion_m": 0.0}})
    with pytest.raises(ConfigError, match=r"schedule\[1\].time_s"):
        from_dict(LaparoscopeConfig, {"schedule": [{"time_s": 1.0}, {"time_s": 1.0}]})
    with pytest.raises(ConfigError, match="video.rate_hz"):
        from_dict(LaparoscopeConfig, {"video": {"rate_hz": 0}})


def test_zero_degree_scope_looks_along_its_shaft_from_its_trocar():
    cfg = LaparoscopeConfig(scope="0deg", port=[0.0, -0.1, 0.0], pose=ScopePose(0.0, 0.4, -0.2, 0.12, 1.0))
    x = cfg.camera_pose()
    d = shaft_direction(0.4, -0.2)
    np.testing.assert_allclose(x[:3, 3], np.array([0.0, -0.1, 0.0]) + 0.12 * d, atol=1e-12)
    np.testing.assert_allclose(x[:3, 2], d, atol=1e-12)
    # eq 3.1 convention: at pitch = yaw = 0 the shaft points into the patient (world -z)
    np.testing.assert_allclose(shaft_direction(0.0, 0.0), [0.0, 0.0, -1.0], atol=1e-12)
    assert shaft_direction(0.3, 0.0)[1] > 0  # positive pitch tilts towards the head (+y)


@pytest.mark.parametrize("roll", [0.0, 0.7, -2.0, math.pi])
def test_thirty_degree_scope_is_off_axis_by_thirty_degrees_with_a_level_horizon(roll):
    pose = ScopePose(0.0, 0.5, 0.3, 0.1, roll)
    x = LaparoscopeConfig(scope="30deg", pose=pose).camera_pose()
    d = shaft_direction(0.5, 0.3)
    assert math.degrees(math.acos(np.clip(x[:3, 2] @ d, -1, 1))) == pytest.approx(30.0, abs=1e-9)
    assert abs(x[2, 0]) < 1e-12  # image x axis horizontal: a level horizon
    assert x[2, 1] < 0  # image y (down) points down in the world
    np.testing.assert_allclose(x[:3, :3].T @ x[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(x[:3, :3]) == pytest.approx(1.0)


def test_roll_turns_the_view_about_the_shaft():
    views = [LaparoscopeConfig(pose=ScopePose(0.0, 0.5, 0.0, 0.1, r)).camera_pose()[:3, 2]
             for r in (0.0, math.pi)]
    assert views[0][2] < views[1][2]  # roll 0 looks down, roll pi looks up


def test_pinhole_projection_matches_the_pose():
    cfg = LaparoscopeConfig()
    cam, x = cfg.camera(), cfg.camera_pose()
    uv, z = cam.project(x, x[:3, 3] + 0.1 * x[:3, 2])
    np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=1e-9)
    uv, _ = cam.project(x, x[:3, 3] + 0.1 * x[:3, 2] + 0.01 * x[:3, 0])  # 1 cm to the right at 10 cm
    assert uv[0, 0] - 319.5 == pytest.approx(cam.focal_px * 0.1)


def test_schedule_interpolates_and_holds():
    a, b = ScopePose(1.0, 0.2, 0.0, 0.1, 0.0), ScopePose(3.0, 0.6, 0.2, 0.14, 1.0)
    cfg = LaparoscopeConfig(schedule=[a, b])
    assert cfg.pose_at(0.0) == a and cfg.pose_at(9.0) == b
    mid = cfg.pose_at(2.0)
    assert (mid.pitch_rad, mid.yaw_rad, mid.insertion_m, mid.roll_rad) == pytest.approx((0.4, 0.1, 0.12, 0.5))
    assert not np.allclose(cfg.camera_pose(1.0), cfg.camera_pose(3.0))


def test_default_view_sees_the_anatomy(points):
    frac = check_view(LaparoscopeConfig(), points)
    assert frac[0] > 0.5


def test_aim_puts_the_target_on_the_optical_axis():
    target = np.array([0.0, 0.02, -0.17])
    for scope, roll in (("0deg", 0.0), ("30deg", 0.0), ("30deg", 2.5)):
        cfg = LaparoscopeConfig(scope=scope, pose=aim([0.0, -0.1, 0.0], target, 0.1, scope, roll))
        uv, z = cfg.camera().project(cfg.camera_pose(), target)
        np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=0.05)
        assert z[0] > 0


def test_a_pose_looking_away_is_refused_before_the_start(points):
    away = LaparoscopeConfig(port=[0.0, -0.1, 0.0], pose=ScopePose(0.0, -0.9, 0.0, 0.05, 0.0), scope="0deg")
    with pytest.raises(ConfigError, match="laparoscope.pose.*sees none of the anatomy"):
        check_view(away, points)
    clipped = LaparoscopeConfig(far_m=0.02)  # the clipping range ends before the organs
    with pytest.raises(ConfigError, match="none of the anatomy"):
        check_view(clipped, points)
    sched = LaparoscopeConfig(schedule=[ScopePose(0.0), ScopePose(2.0, -0.9, 0.0, 0.05, 0.0)])
    with pytest.raises(ConfigError, match=r"laparoscope.schedule\[1\]"):
        check_view(sched, points)


def test_video_rate_the_machine_cannot_keep_warns():
    with pytest.warns(UserWarning, match="rate_hz = 30"):
        assert not warn_if_video_too_fast(0.05, 0.4, 30.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_if_video_too_fast(0.03, 0.4, 10.0)
