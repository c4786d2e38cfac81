"""Robot limits hold whatever the gains: soft limits fault and hold, speed faults, NaN is reported."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.control.config import SupervisorConfig
from iras_drake.control.supervisor import FLAG_NAMES, SupervisorLaw
from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER

MID = 0.5 * (JOINT_LOWER + JOINT_UPPER)
FAULT, LIMIT = FLAG_NAMES.index("fault"), FLAG_NAMES.index("limit_fault")


def _drive(law, command, steps=3000, m=0.02, dt=1e-3, q0=None):
    """A unit-mass double integrator per joint driven through the supervisor; returns the q path."""
    q = MID.copy() if q0 is None else q0.copy()
    v = np.zeros(10)
    path = []
    for _ in range(steps):
        tau = law.step(command(q, v), q, v, bias=np.zeros(10), inertia=np.full(10, m))
        v = v + dt * tau / m
        q = q + dt * v
        path.append(q.copy())
    return np.array(path)


@pytest.mark.parametrize("mode", ["active", "passive"])
def test_a_runaway_command_faults_at_the_soft_limit_and_never_reaches_travel(mode):
    cfg = SupervisorConfig()
    law = SupervisorLaw(cfg, mode=mode)
    path = _drive(law, lambda q, v: np.full(10, 1e300))  # "a gain of 1e300": saturating push
    assert law.flags[FAULT] == 1.0 and law.flags[LIMIT] == 1.0
    assert np.all(path <= JOINT_UPPER) and np.all(path >= JOINT_LOWER)
    # held at the soft limit (2 % of the range from the end), not drifting on
    margin = 0.02 * (JOINT_UPPER - JOINT_LOWER)
    assert np.all(path[-1] <= JOINT_UPPER - 0.5 * margin)
    assert np.ptp(path[-200:], axis=0).max() < 1e-3
    assert any("soft limits" in f or "speed" in f for f in law.faults)


def test_the_fault_latches_until_cleared():
    law = SupervisorLaw(SupervisorConfig(), mode="active")
    q = MID.copy()
    q[3] = JOINT_UPPER[3] - 0.001  # inside the 2 % band of the translation
    law.step(np.zeros(10), q, np.zeros(10), bias=np.zeros(10))
    assert law.limit_fault.tolist() == [True, False]
    law.step(np.zeros(10), MID, np.zeros(10), bias=np.zeros(10))
    assert law.flags[FAULT] == 1.0 and law.flags[LIMIT] == 1.0  # still latched back in range
    law.clear_fault()
    law.step(np.zeros(10), MID, np.zeros(10), bias=np.zeros(10))
    assert law.flags[FAULT] == 0.0


def test_overspeed_beyond_the_fault_factor_faults():
    cfg = SupervisorConfig()
    law = SupervisorLaw(cfg, mode="passive")
    v = np.zeros(10)
    v[6] = 2.5 * cfg.max_velocity[1]
    law.step(np.zeros(10), MID, v, bias=np.zeros(10))
    assert law.limit_fault.tolist() == [False, True] and law.flags[FAULT] == 1.0
    assert "joint 6: speed" in law.faults[0]


def test_nan_anywhere_faults_and_is_reported():
    law = SupervisorLaw(SupervisorConfig(), mode="active")
    law.step(np.zeros(10), MID, np.zeros(10), bias=np.zeros(10))
    out = law.step(np.zeros(10), MID, np.zeros(10), bias=np.zeros(10), health=[np.nan])
    assert law.flags[FAULT] == 1.0 and np.all(np.isfinite(out))
    assert law.flags[FLAG_NAMES.index("stop_left")] == 1.0
    cmd = np.zeros(10)
    cmd[2] = np.nan
    law.step(cmd, MID, np.zeros(10), bias=np.zeros(10))
    assert law.flags[FAULT] == 1.0
    assert any("estimator" in f for f in law.faults) and any("actuation command" in f for f in law.faults)


def test_soft_limit_fraction_range_is_checked():
    from iras_drake.errors import ConfigError

    with pytest.raises(ConfigError, match="soft_limit_fraction"):
        SupervisorConfig(soft_limit_fraction=0.5)


@pytest.fixture(scope="module")
def runaway_run():
    """The project's complete-guidance Diagram with an integral gain of 1e300 (bypassing the
    config's own range check, as a broken controller would)."""
    from iras_drake.diagram import build_diagram
    from iras_drake.scenario import Scenario

    sc = Scenario()
    sc.trajectory.duration_s = 1.5
    sc.controller.ki = 1e300
    built = build_diagram(sc)
    sim = built.simulate(1.5)
    ctx = sim.get_context()
    q = built.loggers["state"].FindLog(ctx).data()[:10].T
    flags = built.loggers["supervisor_flags"].FindLog(ctx).data()
    return q, flags


def test_a_gain_of_1e300_in_the_diagram_faults_and_stays_inside_travel(runaway_run):
    q, flags = runaway_run
    assert flags[FAULT].max() == 1.0 and flags[LIMIT, -1] == 1.0
    assert np.all(q <= JOINT_UPPER + 1e-9) and np.all(q >= JOINT_LOWER - 1e-9)


def test_an_estimator_whose_model_yields_nan_faults_and_holds_its_estimate():
    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.session import default_recognizer_path
    from iras_drake.recognition.online import OnlineEstimator
    from iras_drake.recognition.stacked import StackedHMM

    model = StackedHMM.load(default_recognizer_path())
    trial = cohort("cholecystectomy_expert")[0]
    est = OnlineEstimator(model, 42.0)
    for q in trial.measured_js[:80]:
        est.step_joints(q)
    assert not est.fault
    before = est.subtask_posterior.copy()
    for bank in model.primitive_layer.banks:  # a model gone bad after loading (the loader refuses NaN)
        bank.logconst[...] = np.nan
    est2 = OnlineEstimator(model, 42.0)
    for q in trial.measured_js[:80]:
        est2.step_joints(q)
    assert est2.fault
    assert np.all(np.isfinite(est2.subtask_posterior)) and np.all(np.isfinite(before))
