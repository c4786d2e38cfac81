"""Recorder LeafSystem on a real plant: rates, agreement with Drake's logger, acquisition in simulation."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from iras_drake.data import synthetic as S
from iras_drake.data.format import load_trial
from iras_drake.data.trial import Event
from iras_drake.diagram import build_diagram
from iras_drake.experiments.acquisition import acquire, acquisition_scenario
from iras_drake.systems.recorder import Recorder
from iras_drake.systems.trainer_plant import add_trainer_plant
from iras_drake.trainer.config import PlantConfig
from iras_drake.trainer.kinematics import tip_position_world

RATES = (100.0, 14.0, 8.3)
EVENTS = (Event(0.5, "clip", "right", (0.0, -0.02, -0.178)), Event(1.25, "cut", "right"),
          Event(3.0, "release", "left"))


class EventSource(LeafSystem):
    """The cumulative tuple of events whose time has come (like the patient's ``events`` output)."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort("events", lambda: AbstractValue.Make(()), self._calc)

    def _calc(self, context, out):
        out.set_value(tuple(e for e in EVENTS if e.time <= context.get_time()))


@pytest.fixture(scope="module")
def free_plant():
    """A trainer plant coasting from an initial velocity, three recorders and Drake loggers."""
    b = DiagramBuilder()
    trainer = add_trainer_plant(b, PlantConfig(gravity=False), n_force_inputs=0)
    zero = b.AddNamedSystem("zero", ConstantVectorSource(np.zeros(10)))
    b.Connect(zero.get_output_port(), trainer.actuation)
    if trainer.friction is not None:
        b.Connect(zero.get_output_port(), trainer.friction.GetInputPort("haptic_force_desired"))
    recs, logs = [], []
    events = b.AddNamedSystem("events", EventSource())
    for r in RATES:
        rec = b.AddNamedSystem(f"recorder_{r}", Recorder(r))
        b.Connect(trainer.state, rec.GetInputPort("state"))
        b.Connect(events.get_output_port(), rec.GetInputPort("events"))
        recs.append(rec)
        logs.append(LogVectorOutput(trainer.state, b, 1.0 / r))
    return b.Build(), trainer, recs, logs


def test_recorder_rates_match_drakes_logger(free_plant, tmp_path):
    diagram, trainer, recs, logs = free_plant
    ctx = diagram.CreateDefaultContext()
    pc = trainer.plant.GetMyMutableContextFromRoot(ctx)
    q0 = np.array([0.1, 0.2, 0.0, 0.15, 0.2, -0.1, -0.2, 0.3, 0.16, 0.1])
    trainer.plant.SetPositions(pc, trainer.permutation.T @ q0)
    v0 = np.array([0.3, -0.2, 1.0, 0.02, 0.0, -0.3, 0.2, -1.0, -0.02, 0.0])
    trainer.plant.SetVelocities(pc, trainer.permutation.T @ v0)
    meta = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 0).meta
    for i, rec in enumerate(recs):
        rec.start(tmp_path / f"r{i}.h5", meta)
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(2.0)
    for i, (rec, log, r) in enumerate(zip(recs, logs, RATES, strict=True)):
        rec.stop()
        t = load_trial(tmp_path / f"r{i}.h5")
        ref = log.FindLog(ctx)
        n = t.n_frames
        assert t.meta.rate_hz == r
        assert n >= int(np.floor(2.0 * r))
        assert np.allclose(t.time, np.arange(n) / r)
        assert np.allclose(ref.sample_times()[:n], t.time)
        x = ref.data()[:, :n].T
        assert np.allclose(t.measured_js, x[:, :10]) and np.allclose(t.measured_jv, x[:, 10:])
        assert np.allclose(t.measured_cp[..., :3], tip_position_world(x[:, :10]))
        assert np.all(t.measured_cf == 0) and np.all(t.tool_id == 0)  # unconnected optional inputs
        assert t.events == list(EVENTS[:2])  # the events input, up to the end of the run
    assert np.ptp(t.measured_js[:, 2]) > 0.5  # the plant moved: roll turned


@pytest.fixture(scope="module")
def acquisition():
    plan = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 0, rate_hz=100.0)
    return build_diagram(acquisition_scenario(100.0)), plan


def test_acquisition_records_the_plant_driven_by_the_synthetic_hand(acquisition, tmp_path):
    acq, plan = acquisition
    p = acquire(acq, plan, tmp_path / "acq.h5", duration_s=4.0)
    t = load_trial(p)
    assert t.meta.extra["complete"] and t.meta.extra["acquired"]
    n = t.n_frames
    assert n == 401
    # the plant follows the surgeon's plan closely but not exactly (dynamics, friction)
    tip_err = np.linalg.norm(t.measured_cp[..., :3] - plan.measured_cp[:n, :, :3], axis=-1)
    assert tip_err.max() < 0.005
    assert tip_err.max() > 1e-5
    # labels, tools and footswitch come from the plan at the same times
    assert np.array_equal(t.primitive, plan.primitive[:n])
    assert np.array_equal(t.tool_id, plan.tool_id[:n])
    # the hand's wrench is measured at the handles
    assert np.abs(t.measured_cf[:, :, :3]).max() > 0.05
    assert t.meta.landmarks == {"tissue_division_start": 0, "tissue_division_end": n - 1}


def test_one_acquisition_diagram_records_several_plans(acquisition, tmp_path):
    acq, _ = acquisition
    other = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 5, rate_hz=100.0)
    t = load_trial(acquire(acq, other, tmp_path / "other.h5", duration_s=1.0))
    n = t.n_frames
    assert t.meta.trial_number == 5 and n == 101
    assert np.array_equal(t.primitive, other.primitive[:n])
    tip_err = np.linalg.norm(t.measured_cp[..., :3] - other.measured_cp[:n, :, :3], axis=-1)
    assert tip_err.max() < 0.005


def test_acquisition_through_the_project_diagram(tmp_path):
    """The same acquisition with the trainer held in its passive mode (force control,
    compensation, supervisor); the plan's labels are recorded with the frames."""
    plan = S.generate_trial("clip_deployment", S.make_profile("S3", 0.8, 103), 0, rate_hz=100.0)
    acq = build_diagram(acquisition_scenario(14.0, "passive_mode"))
    t = load_trial(acquire(acq, plan, tmp_path / "d.h5", duration_s=1.0))
    assert t.meta.extra["complete"] and t.meta.rate_hz == 14.0 and t.n_frames == 15
    idx = np.searchsorted(plan.time, t.time + 1e-9, side="right") - 1
    assert np.array_equal(t.primitive, plan.primitive[idx]) and np.array_equal(t.tool_id, plan.tool_id[idx])
    tip_err = np.linalg.norm(t.measured_cp[..., :3] - plan.measured_cp[idx, :, :3], axis=-1)
    assert 1e-6 < tip_err.max() < 0.005
