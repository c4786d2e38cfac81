"""Bad scenarios, trajectories and URDF paths stop with an error naming the field and the value,
before any simulation starts."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.config import ConfigError
from iras_drake.scenario import load_scenario
from iras_drake.trainer.trajectory import builtin_trajectory, save_trajectory_csv, validate_trajectory


def write(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


def test_unknown_key_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"controller\.kp_gain = 5.*unknown key"):
        load_scenario(write(tmp_path, "controller:\n  kp_gain: 5\n"))


def test_wrong_type_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"plant\.time_step_s = 'fast'.*number"):
        load_scenario(write(tmp_path, "plant:\n  time_step_s: fast\n"))


def test_out_of_range_gain_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"controller\.omega\.pitch = 900"):
        load_scenario(write(tmp_path, "controller:\n  omega: {pitch: 900.0}\n"))


def test_unknown_mode_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"mode.kind = 'teleport'"):
        load_scenario(write(tmp_path, "mode: {kind: teleport}\n"))


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml"):
        load_scenario(tmp_path / "nope.yaml")


def test_missing_urdf_refused_before_simulation(tmp_path):
    from iras_drake.diagram import build_diagram

    sc = load_scenario(write(tmp_path, f"plant:\n  urdf: {tmp_path / 'missing.urdf'}\n"))
    with pytest.raises(ConfigError, match=r"plant\.urdf = .*missing\.urdf"):
        build_diagram(sc)


def test_trajectory_with_nan():
    tr = builtin_trajectory(10.0, 20.0)
    q = tr.q.copy()
    q[7, 3] = np.nan
    with pytest.raises(ConfigError, match=r"positions\[7\] left_translation = nan"):
        validate_trajectory(tr.t, q)


def test_trajectory_with_non_increasing_time():
    tr = builtin_trajectory(10.0, 20.0)
    t = tr.t.copy()
    t[5] = t[4]
    with pytest.raises(ConfigError, match=r"time\[5\] = .*must increase"):
        validate_trajectory(t, tr.q)


def test_trajectory_outside_joint_limits_refused_by_build(tmp_path):
    from iras_drake.diagram import build_diagram

    tr = builtin_trajectory(10.0, 20.0)
    tr.q[12, 6] = 1.5  # right yaw beyond +60 deg
    path = tmp_path / "traj.csv"
    save_trajectory_csv(tr, path)
    text = f"mode:\n  kind: complete_guidance\n  trajectory:\n    source: csv\n    path: {path}\n"
    sc = load_scenario(write(tmp_path, text))
    with pytest.raises(ConfigError, match=r"positions\[12\] right_yaw = 1.5: outside the joint limits"):
        build_diagram(sc)


def test_csv_trajectory_round_trip_is_used(tmp_path):
    tr = builtin_trajectory(10.0, 20.0)
    path = tmp_path / "traj.csv"
    save_trajectory_csv(tr, path)
    from iras_drake.trainer.trajectory import load_trajectory_csv

    back = load_trajectory_csv(path)
    np.testing.assert_allclose(back.q, tr.q, atol=1e-12)
