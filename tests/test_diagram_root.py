"""The composition root: every scenario in diagrams/ builds and runs, the Diagram is driven through
its exported ports, and a fresh context is a fresh run (no reset calls)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from iras_drake.diagram import TrialPlan, build_diagram
from iras_drake.scenario import load_scenario, scenarios_dir

SCENARIOS = sorted(scenarios_dir().glob("*.yaml"))


def test_the_scenario_folder_is_found_by_globbing():
    assert len(SCENARIOS) >= 8
    assert {"acquisition.yaml", "training_session.yaml"} <= {p.name for p in SCENARIOS}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_file_builds_and_simulates_a_tenth_of_a_second(path):
    sc = load_scenario(path)
    sc = dataclasses.replace(sc, visualizer=dataclasses.replace(sc.visualizer, enabled=False))
    built = build_diagram(sc)
    ctx = built.create_context()
    sim = Simulator(built.diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(0.1)
    assert ctx.get_time() == pytest.approx(0.1)
    names = {built.diagram.get_output_port(i).get_name() for i in range(built.diagram.num_output_ports())}
    assert {"state", "measured_state", "handle_wrench", "presence"} <= names
    x = built.diagram.GetOutputPort("state").Eval(ctx)
    assert x.shape == (20,) and np.all(np.isfinite(x))
    assert built.diagram.GetInputPort("estop").size() == 1


@pytest.fixture(scope="module")
def training():
    return build_diagram(load_scenario(scenarios_dir() / "training_session.yaml"))


def _plan(built, seconds=1.0):
    """A short plan of the synthetic trainee: the expert model's start, nudged sideways."""
    q0 = built.initial_q()
    t = np.linspace(0.0, seconds, 21)
    q = np.tile(q0, (t.size, 1))
    q[:, 0] += 0.05 * np.sin(2 * np.pi * t / seconds)
    q[:, 6] -= 0.04 * np.sin(2 * np.pi * t / seconds)
    return TrialPlan.of(t, q, tools=np.tile([0, 3], (t.size, 1)), subtask=np.full(t.size, 2))


def _signals(built, ctx):
    d = built.diagram
    return np.concatenate([d.GetOutputPort(n).Eval(ctx) for n in
                           ("state", "actuation", "subtask_posterior", "cue_force", "tissue_force")])


def test_two_fresh_contexts_of_one_diagram_give_identical_runs_without_a_reset(training):
    """Run A, then B: state kept on a system (not in the Context) would make the second run differ."""
    plan = _plan(training)
    runs = []
    for _ in range(2):
        ctx = training.create_context(plan, "practice")
        sim = Simulator(training.diagram, ctx)
        sim.Initialize()
        sim.AdvanceTo(0.6)
        runs.append(_signals(training, ctx))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_plan_is_played_from_the_context_not_the_system(training):
    plan = _plan(training)
    other = TrialPlan.still(training.initial_q())
    c1, c2 = training.create_context(plan), training.create_context(other)
    for c in (c1, c2):
        c.SetTime(0.25)
    player = training.parts.plan.system
    q1 = player.GetOutputPort("intended_state").Eval(player.GetMyContextFromRoot(c1))[:10]
    q2 = player.GetOutputPort("intended_state").Eval(player.GetMyContextFromRoot(c2))[:10]
    assert abs(q1[0] - q2[0]) > 0.04  # each context plays its own plan
    np.testing.assert_allclose(q2, training.initial_q())
