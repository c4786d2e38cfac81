"""Complete guidance as a system test: the controller tracks the built-in trajectory in a real
Drake simulation, with the benchmark's model mismatch, without and with a user's hand."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.scenario import Scenario
from iras_drake.trainer.tracking import below_table_3_2


@pytest.fixture(scope="module")
def runs():
    from iras_drake.experiments.guidance import guidance_experiment

    sc = Scenario()
    sc.controller.inertia_scale = 1.1  # robot inertias +10% in the controller's model
    sc.controller.friction_scale = 0.8  # friction estimate 20% off
    return guidance_experiment(sc)


def test_tracks_without_user_within_half_a_millimetre(runs):
    err = runs["no_user"].errors
    assert max(err.tip_max_mm().values()) <= 0.5
    # and the reference really moved: the tips swept ~0.2 m, so the bound is not trivial
    from iras_drake.trainer.kinematics import tip_position_world

    span = np.ptp(tip_position_world(runs["no_user"].q_ref), axis=0)
    assert np.all(span > 0.15)


def test_tracks_with_user_within_one_millimetre(runs):
    run = runs["with_user"]
    assert max(run.errors.tip_max_mm().values()) <= 1.0
    # the user did push: a few newtons at the handles (thesis 3.4.1: up to 3.6 N)
    peak = np.abs(run.wrench[:, [0, 1, 2, 6, 7, 8]]).max()
    assert 1.0 < peak < 10.0
    # and the user made tracking measurably harder
    assert max(run.errors.tip_max_mm().values()) > max(runs["no_user"].errors.tip_max_mm().values())


def test_every_joint_below_table_3_2(runs):
    for label in ("no_user", "with_user"):
        ok = below_table_3_2(runs[label].errors)
        assert all(all(d.values()) for d in ok.values()), (label, runs[label].errors.joint_max_display())


def test_controller_holds_last_output_on_nan_input():
    from pydrake.systems.analysis import Simulator

    from iras_drake.control.computed_torque import ComputedTorqueConfig
    from iras_drake.conventions import default_urdf
    from iras_drake.systems.computed_torque import ComputedTorqueController

    ctrl = ComputedTorqueController(default_urdf(), ComputedTorqueConfig())
    sim = Simulator(ctrl)
    ctx = sim.get_mutable_context()
    x = np.zeros(20)
    x[[3, 8]] = 0.2
    ctrl.GetInputPort("measured_state").FixValue(ctx, x)
    ctrl.GetInputPort("desired_state").FixValue(ctx, x + 0.01)
    ctrl.GetInputPort("desired_acceleration").FixValue(ctx, np.zeros(10))
    sim.AdvanceTo(0.0025)
    good = ctrl.GetOutputPort("actuation").Eval(ctx).copy()
    assert np.all(np.isfinite(good)) and np.any(good != 0)
    bad = x.copy()
    bad[4] = np.nan
    ctrl.GetInputPort("measured_state").FixValue(ctx, bad)
    sim.AdvanceTo(0.0105)
    np.testing.assert_array_equal(ctrl.GetOutputPort("actuation").Eval(ctx), good)
