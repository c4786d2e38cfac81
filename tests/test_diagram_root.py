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


@pytest.fixture(scope="module")
def forced():
    """The training Diagram with the subtask forced (clipping): the cue acts from the start."""
    sc = load_scenario(scenarios_dir() / "training_session.yaml")
    return build_diagram(dataclasses.replace(sc, mode=dataclasses.replace(sc.mode, force_subtask=2)))


def _plan(built, sign=1.0, seconds=1.0):
    """A short plan of the synthetic trainee: the expert model's start, nudged sideways."""
    q0 = built.initial_q()
    t = np.linspace(0.0, seconds, 21)
    q = np.tile(q0, (t.size, 1))
    q[:, 0] += sign * 0.05 * np.sin(2 * np.pi * t / seconds)
    q[:, 6] -= sign * 0.04 * np.sin(2 * np.pi * t / seconds)
    tools = np.tile([0, 3 if sign > 0 else 1], (t.size, 1))
    return TrialPlan.of(t, q, tools=tools, subtask=np.full(t.size, 2))


def _signals(built, ctx):
    d = built.diagram
    names = [n for n in ("state", "actuation", "subtask_posterior", "primitive", "cue_force",
                         "active_subtask", "tissue_force") if d.HasOutputPort(n)]
    return np.concatenate([d.GetOutputPort(n).Eval(ctx) for n in names])


STEPS = np.arange(0.05, 1.0 + 1e-9, 0.05)


def _run(built, plans):
    """Run one context per plan side by side (interleaved in STEPS); their final signals."""
    ctxs = [built.create_context(p, "practice") for p in plans]
    sims = [Simulator(built.diagram, c) for c in ctxs]
    for s in sims:
        s.Initialize()
    for t in STEPS:
        for s in sims:
            s.AdvanceTo(t)
    return [_signals(built, c) for c in ctxs]


@pytest.mark.parametrize("name", ["training", "forced"])
def test_two_fresh_contexts_of_one_diagram_give_identical_runs_without_a_reset(name, request):
    """Each plan alone, again, then two plans interleaved: state kept on a system (not in the
    Context) would make the repeated or the interleaved runs differ from the first."""
    built = request.getfixturevalue(name)
    a, b = _plan(built, 1.0), _plan(built, -1.0)
    (solo_a,), (solo_b,) = _run(built, [a]), _run(built, [b])
    assert not np.array_equal(solo_a, solo_b)  # two different runs
    (again_a,) = _run(built, [a])
    np.testing.assert_array_equal(again_a, solo_a)
    both = _run(built, [a, b])
    np.testing.assert_array_equal(both[0], solo_a)
    np.testing.assert_array_equal(both[1], solo_b)


def test_a_plan_is_played_from_the_context_not_the_system(training):
    plan = _plan(training)
    other = TrialPlan.still(training.initial_q())
    c1, c2 = training.create_context(plan), training.create_context(other)
    for c in (c1, c2):
        c.SetTime(0.25)
    core = training.core  # what reaches the Diagram of the parts: its exported input
    q1 = core.GetInputPort("intended_state").Eval(core.GetMyContextFromRoot(c1))[:10]
    q2 = core.GetInputPort("intended_state").Eval(core.GetMyContextFromRoot(c2))[:10]
    assert abs(q1[0] - q2[0]) > 0.04  # each context plays its own plan
    np.testing.assert_allclose(q2, training.initial_q())


def _inputs(diagram) -> dict[str, int]:
    return {diagram.get_input_port(i).get_name(): diagram.get_input_port(i).size()
            for i in range(diagram.num_input_ports())}


def _outputs(diagram) -> set[str]:
    return {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}


def test_the_per_trial_inputs_and_the_outputs_are_exported_by_name(training):
    assert _inputs(training.core) == {"estop": 1, "intended_state": 20, "tool_id": 2, "footswitch": 1,
                                      "labels": 3, "phase": 1}
    assert {"state", "measured_state", "handle_wrench", "presence", "actuation", "desired_state",
            "haptic_force_rendered", "subtask_posterior", "primitive", "cue_force", "active_subtask",
            "estimator_fault", "tissue_force", "patient_events", "supervisor_active_flags",
            "supervisor_passive_flags"} <= _outputs(training.core)
    # the convenience player drives the per-trial inputs from outside the core; the rest stay inputs
    assert _inputs(training.diagram) == {"estop": 1, "phase": 1}
    assert _outputs(training.diagram) == _outputs(training.core)


@pytest.fixture(scope="module")
def unplayed():
    """The training Diagram without the convenience player: its per-trial inputs are fixed."""
    return build_diagram(load_scenario(scenarios_dir() / "training_session.yaml"), player=False)


def _run_fixed(built, ctx, seconds=0.5):
    sim = Simulator(built.diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(seconds)
    return _signals(built, ctx)


def test_fixed_per_trial_inputs_drive_the_diagram_as_the_player_does(training, unplayed):
    """The player holding the trainee still and the same values fixed on the exported inputs give
    the same run bit for bit; another fixed intent moves the trainer elsewhere."""
    assert unplayed.diagram is unplayed.core and unplayed.player is None
    assert set(_inputs(unplayed.diagram)) == {"estop", "intended_state", "tool_id", "footswitch", "labels",
                                              "phase"}
    q0 = training.initial_q()
    tools = np.tile([0.0, 3.0], (2, 1))
    played = training.create_context(TrialPlan.of(np.array([0.0, 1.0]), np.vstack([q0, q0]), tools=tools),
                                     "practice")
    fixed = unplayed.create_context(phase="practice")
    d = unplayed.diagram
    d.GetInputPort("intended_state").FixValue(fixed, np.concatenate([q0, np.zeros(10)]))
    d.GetInputPort("tool_id").FixValue(fixed, np.array([0.0, 3.0]))
    np.testing.assert_array_equal(_run_fixed(unplayed, fixed), _run_fixed(training, played))
    moved = unplayed.create_context(phase="practice")
    q1 = q0.copy()
    q1[0] += 0.1
    d.GetInputPort("intended_state").FixValue(moved, np.concatenate([q1, np.zeros(10)]))
    x = _run_fixed(unplayed, moved)[:20]
    x0 = d.GetOutputPort("state").Eval(fixed)
    assert x[0] - x0[0] > 0.01  # the hand pulled the pitch towards the new intent


def test_the_phase_input_routes_the_training_diagram(unplayed):
    """Guided (phase 1): the active controller drives the plant along the reference; practice
    (phase 2): the passive chain; the port alone decides."""
    from iras_drake.diagram import PHASES

    d = unplayed.diagram
    acts = {}
    for phase in ("guided", "practice"):
        ctx = unplayed.create_context()
        d.GetInputPort("phase").FixValue(ctx, np.array([float(PHASES.index(phase))]))
        _run_fixed(unplayed, ctx, 0.2)
        acts[phase] = (d.GetOutputPort("actuation").Eval(ctx).copy(),
                       d.GetOutputPort("supervisor_active_flags").Eval(ctx).copy())
    assert not np.array_equal(acts["guided"][0], acts["practice"][0])
    with pytest.raises(ValueError, match="phase"):
        unplayed.set_phase(unplayed.create_context(), "warm-up")


OLD_FORM = """name: old
mode: complete_guidance
trajectory:
  source: builtin
  duration_s: 3.0
"""


def test_an_old_form_scenario_is_refused_in_one_line_naming_the_new_form(tmp_path):
    from iras_drake.errors import ConfigError

    path = tmp_path / "old.yaml"
    path.write_text(OLD_FORM)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert "\n" not in msg and "old scenario form" in msg
    assert "mode: {kind: complete_guidance" in msg and "iras scenario-upgrade" in msg


def test_scenario_upgrade_rewrites_the_old_form_into_an_equal_new_one(tmp_path):
    from iras_drake.cli import main

    path = tmp_path / "old.yaml"
    path.write_text("# kept comment\n" + OLD_FORM)
    assert main(["scenario-upgrade", "--check", str(path)]) == 1
    assert main(["scenario-upgrade", str(path)]) == 0
    text = path.read_text()
    assert text.startswith("# kept comment") and "kind: complete_guidance" in text
    sc = load_scenario(path)
    assert sc.kind == "complete_guidance" and sc.trajectory.duration_s == 3.0
    assert main(["scenario-upgrade", "--check", str(path)]) == 0  # nothing left to upgrade


def test_the_mode_is_a_tagged_union_dispatched_on_its_type():
    from iras_drake.config import from_dict
    from iras_drake.errors import ConfigError
    from iras_drake.scenario import Acquisition, Scenario

    sc = from_dict(Scenario, {"mode": {"kind": "acquisition", "hold": "passive_mode"}})
    assert isinstance(sc.mode, Acquisition) and sc.mode.hold == "passive_mode"
    with pytest.raises(ConfigError, match="hold"):  # the kind picks the type, whose fields are checked
        from_dict(Scenario, {"mode": {"kind": "acquisition", "hold": "levitate"}})
    with pytest.raises(ConfigError, match="kind"):
        from_dict(Scenario, {"mode": {"kind": "teleportation"}})


def test_the_intention_estimator_keeps_its_recursion_in_the_context():
    """Two different recorded motions through one estimator, alone and interleaved: the same
    primitives and posteriors (a recursion kept on the system would mix the two)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource

    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.session import default_recognizer_path
    from iras_drake.recognition.stacked import StackedHMM
    from iras_drake.systems.intention_estimator import IntentionEstimator
    from iras_drake.systems.trial_player import joint_spline

    experts = cohort("cholecystectomy_expert")[:2]
    builder = DiagramBuilder()
    sources = []
    est = builder.AddSystem(IntentionEstimator(StackedHMM.load(default_recognizer_path()), 42.0))
    for tr in experts:
        k = tr.time < 4.0
        src = builder.AddSystem(TrajectorySource(joint_spline(tr.time[k], tr.measured_js[k]), 1))
        sources.append(src)
    from pydrake.systems.primitives import PortSwitch

    from iras_drake.systems.phase_selector import PhaseSelector

    sw = builder.AddSystem(PortSwitch(20))
    for i, src in enumerate(sources):
        builder.Connect(src.get_output_port(), sw.DeclareInputPort(f"trial_{i}"))
    sel = builder.AddSystem(PhaseSelector([1, 2]))  # which trial: the selector's input
    builder.Connect(sel.get_output_port(), sw.get_port_selector_input_port())
    builder.Connect(sw.get_output_port(), est.GetInputPort("state"))
    diagram = builder.Build()

    def run(which):
        ctxs = []
        for w in which:
            c = diagram.CreateDefaultContext()
            sel.get_input_port().FixValue(sel.GetMyMutableContextFromRoot(c), np.array([float(w)]))
            ctxs.append(c)
        sims = [Simulator(diagram, c) for c in ctxs]
        for s in sims:
            s.Initialize()
        out = [[] for _ in ctxs]
        for t in np.arange(0.25, 3.5 + 1e-9, 0.25):
            for s, o, c in zip(sims, out, ctxs, strict=True):
                s.AdvanceTo(t)
                ec = est.GetMyContextFromRoot(c)
                o.append(np.concatenate([est.GetOutputPort(n).Eval(ec)
                                         for n in ("primitive", "subtask_posterior")]))
        return [np.array(o) for o in out]

    (a,), (b,) = run([0]), run([1])
    assert not np.array_equal(a, b)
    both = run([0, 1])
    np.testing.assert_array_equal(both[0], a)
    np.testing.assert_array_equal(both[1], b)
