"""The patient's Drake systems in real diagrams: scripted state -> events, forces, Meshcat drawing;
and the tissue force fed back into the trainer plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from iras_drake.diagram.patient import add_patient
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.landmarks import default_landmarks
from iras_drake.patient.scene import load_scene
from iras_drake.trainer.kinematics import arm_jacobian_world, joints_from_tip_world, tip_position_world

LM = default_landmarks()
PARK_L = np.array([-0.05, 0.0, -0.08])
OPEN, SHUT = math.radians(30), math.radians(2)


def x20(left, right, gl=0.0, gr=0.0):
    q = np.concatenate([joints_from_tip_world(left, "left", grasp=gl),
                        joints_from_tip_world(right, "right", grasp=gr)])
    return np.concatenate([q, np.zeros(10)])


# Script (s): 0-0.2 left open at the pouch, closes at 0.3 (grasp); right hook goes to the
# dissection zone, footswitch on 0.4-0.5; 0.6 the right tool becomes the clip applicator, moves
# to clip site 1, is opened by 0.7 and squeezed by 0.8; 0.9 the hook is back and presses deep into
# the liver bed (collision bleeding).
G, Z, C1 = LM.point("grasp_point"), LM.point("dissection_zone"), LM.point("clip_site_1")
BED = np.array([0.0, 0.028, -0.1610])  # inside the liver bed
KNOTS = [
    (0.0, x20(G, Z, OPEN, 0.0)),
    (0.2, x20(G, Z, OPEN, 0.0)),
    (0.3, x20(G, Z, SHUT, 0.0)),
    (0.6, x20(G, Z, SHUT, 0.0)),
    (0.65, x20(G, C1, SHUT, 0.0)),
    (0.7, x20(G, C1, SHUT, OPEN)),
    (0.8, x20(G, C1, SHUT, 0.0)),
    (0.9, x20(G, C1, SHUT, 0.0)),
    (1.0, x20(G, BED, SHUT, 0.0)),
    (1.2, x20(G, BED, SHUT, 0.0)),
]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from iras_drake.data.trial import TrialMeta
    from iras_drake.systems.recorder import Recorder

    builder = DiagramBuilder()
    times = [k[0] for k in KNOTS]
    xs = np.stack([k[1] for k in KNOTS], axis=1)
    src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, xs)))
    foot = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, 0.4, 0.5, 2.0], np.array([[0.0, 1.0, 0.0, 0.0]]))))
    tools = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, 0.6, 0.9, 2.0], np.array([[0, 0, 0, 0], [1, 3, 1, 1.0]]))))
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    cfg = PatientConfig(update_period_s=0.002)
    h = add_patient(builder, cfg, src.get_output_port(), meshcat)
    builder.Connect(foot.get_output_port(), h.footswitch)
    builder.Connect(tools.get_output_port(), h.tool_id)
    rec = builder.AddSystem(Recorder(100.0))
    builder.Connect(src.get_output_port(), rec.GetInputPort("state"))
    builder.Connect(foot.get_output_port(), rec.GetInputPort("footswitch"))
    builder.Connect(tools.get_output_port(), rec.GetInputPort("tool_id"))
    builder.Connect(h.events, rec.GetInputPort("events"))
    diagram = builder.Build()
    trial_path = tmp_path_factory.mktemp("trial") / "scripted.h5"
    rec.start(trial_path, TrialMeta("scripted", "expert", "cholecystectomy", 0, 100.0))
    sim = Simulator(diagram)
    meshcat.StartRecording(frames_per_second=30.0)
    sim.Initialize()
    ctx = sim.get_mutable_context()
    sim.AdvanceTo(1.2)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    events = h.events.Eval(h.interaction.GetMyContextFromRoot(ctx))
    rec.stop()
    return dict(h=h, sim=sim, ctx=ctx, events=events, meshcat=meshcat, src=src, trial=trial_path)


def test_events_fire_at_scripted_times(run):
    ev = run["events"]
    kinds = [e.kind for e in ev]
    assert kinds[:4] == ["grasp", "cautery", "tool_change", "clip"], kinds
    t = {e.kind: e.time for e in reversed(ev)}
    # Left handle passes 10 deg on the way 30 -> 2 deg (0.2..0.3 s): at 0.2 + 0.1 * 20/28 s.
    t_grasp = 0.2 + 0.1 * (OPEN - math.radians(10)) / (OPEN - SHUT)
    assert t["grasp"] == pytest.approx(t_grasp, abs=0.0021)
    assert t["cautery"] == pytest.approx(0.4, abs=0.0021)
    assert t["tool_change"] == pytest.approx(0.6, abs=0.0021)
    assert t["clip"] == pytest.approx(0.7 + 0.1 * (OPEN - math.radians(10)) / OPEN, abs=0.0021)
    clip = next(e for e in ev if e.kind == "clip")
    assert clip.info["site"] == "clip_site_1" and clip.info["site_distance_m"] < 1e-6
    from iras_drake.patient.interaction import EVENT_KINDS

    counts = run["h"].event_counts.Eval(run["h"].interaction.GetMyContextFromRoot(run["ctx"]))
    assert list(counts) == [sum(e.kind == k for e in ev) for k in EVENT_KINDS]
    bleed = [e for e in ev if e.kind == "bleeding"]
    assert len(bleed) >= 1 and bleed[0].info["trigger"] == "collision"
    assert bleed[0].info["tissue"] in ("liver_bed", "liver") and 0.9 < bleed[0].time <= 1.0


def test_tissue_force_output_is_jacobian_transpose_of_tip_force(run):
    h, ctx = run["h"], run["ctx"]
    sub = h.interaction.GetMyContextFromRoot(ctx)
    tau = h.tissue_force.Eval(sub)
    f = h.tissue_wrench.Eval(sub).reshape(2, 3)
    assert np.linalg.norm(f[1]) > 0.1  # the hook is in the liver bed
    q = KNOTS[-1][1][:10]
    for i in range(2):
        assert np.allclose(tau[5 * i:5 * i + 5], arm_jacobian_world(q[5 * i:5 * i + 5]).T @ f[i])
    # The held pouch stays where the left jaws took hold: no retraction force at rest.
    assert np.linalg.norm(f[0]) < 1e-9
    # Per-axis haptic output for the force controller: torque over each axis' contact radius.
    from iras_drake.control.force_control import axis_radii

    f_axis = h.haptic_force_desired.Eval(h.haptic_force_desired.get_system().GetMyContextFromRoot(ctx))
    assert np.allclose(f_axis * axis_radii(), tau)


def test_meshcat_draws_organs_marks_and_clips(run):
    mc = run["meshcat"]
    for path in ("/patient/organs/liver", "/patient/gallbladder/gallbladder", "/patient/duct/segment_0",
                 "/patient/clips/0", "/patient/marks/bleeding_0", "/patient/smoke", "/patient/tips/right",
                 "/patient/tips/left/jaw_0/blade", "/patient/tips/right/hook"):
        assert mc.HasPath(path), path
    # The recorded replay page carries the scene and its animation (far more than an empty one).
    empty = Meshcat(MeshcatParams(host="localhost", port=0)).StaticHtml()
    assert len(mc.StaticHtml()) > len(empty) + 10_000


def test_meshcat_gets_a_held_drawing_once_pinned_before_it_changes(run):
    """The scene sends a path's drawing only when it changes; a value held over skipped frames is
    sent again at the last frame before the change, so a recording (which interpolates between
    keyframes) holds it until then instead of gliding."""
    scene = run["h"].drawing
    sent = []
    frames = [(0.0, "a"), (1 / 30, "a"), (2 / 30, "a"), (3 / 30, "b"), (4 / 30, "b")]
    scene._sent.clear()
    for t, key in frames:
        scene._keyed("/test/path", key, lambda tt, key=key: sent.append((round(tt * 30), key)), t)
        scene._last_t = t  # what a publish does after drawing its frame
    assert sent == [(0, "a"), (2, "a"), (3, "b")]


def test_tissue_force_pushes_the_trainer_out_of_the_liver():
    """Closed loop with the real trainer plant: a tip started 10 mm into the liver is pushed out."""
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import FrictionConfig, PlantConfig

    builder = DiagramBuilder()
    parts = add_trainer_plant(builder, PlantConfig(gravity=False, friction=FrictionConfig(enabled=False)),
                              n_force_inputs=1)
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(10))).get_output_port(), parts.actuation)
    h = add_patient(builder, PatientConfig(update_period_s=0.001), parts.state, scene=load_scene())
    builder.Connect(h.tissue_force, parts.generalized_force_inputs[0])
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    start = np.array([0.0, 0.075, -0.160])  # 10 mm into the liver's underside
    q0 = np.concatenate([joints_from_tip_world(PARK_L, "left"), joints_from_tip_world(start, "right")])
    plant_ctx = parts.plant.GetMyMutableContextFromRoot(ctx)
    parts.plant.SetPositions(plant_ctx, parts.permutation.T @ q0)
    sim.AdvanceTo(0.3)
    x = parts.state.Eval(parts.state.get_system().GetMyContextFromRoot(ctx))
    d_end = load_scene().organs["liver"].shape.signed_distance(tip_position_world(x[:10])[1])[0]
    assert d_end > -0.005  # pushed most of the way out (started at -10 mm)


def test_events_are_in_the_recorded_trial_and_assessed(run, capsys):
    import json

    from iras_drake.cli import main
    from iras_drake.data.format import load_trial

    trial = load_trial(run["trial"])
    recorded = [(e.kind, e.time) for e in trial.events]
    live = [(e.kind, e.time) for e in run["events"] if e.time <= trial.time[-1]]
    assert [k for k, _ in recorded] == [k for k, _ in live]
    assert np.allclose([t for _, t in recorded], [t for _, t in live])
    assert main(["assess", str(run["trial"]), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert a["bleeding_sites"] == sum(e.kind == "bleeding" for e in trial.events) >= 1
    assert a["clips"] == 1 and a["cautery_in_zone"] == 1
    assert set(a["tools"]) == {"grasping_forceps", "hook_electrode", "clip_applicator"}
