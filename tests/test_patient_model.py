"""Pure tests of the virtual patient: shapes, contact law, tool library and the scripted events."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iras_drake.config import ConfigError, from_dict
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.contact import contact_force, saturate
from iras_drake.patient.geometry import Box, Capsule, Ellipsoid, Sphere
from iras_drake.patient.interaction import PatientModel
from iras_drake.patient.landmarks import default_landmarks
from iras_drake.patient.scene import load_scene, read_obj, write_obj
from iras_drake.patient.tools import LIBRARY, tool_by_id, tool_by_name
from iras_drake.trainer.kinematics import joints_from_tip_world, tip_position_world

GRASPER, HOOK, CURVED, CLIPPER, SCISSORS = range(5)
LM = default_landmarks()
PARK_L = np.array([-0.05, 0.0, -0.08])  # tips parked in free space above the organs
PARK_R = np.array([0.05, 0.0, -0.08])


def state(left, right, grasp_l=0.0, grasp_r=0.0):
    """Joint state (20) placing the tips at ``left`` / ``right`` (world, m) with handle angles (rad)."""
    q = np.concatenate([joints_from_tip_world(left, "left", grasp=grasp_l),
                        joints_from_tip_world(right, "right", grasp=grasp_r)])
    return np.concatenate([q, np.zeros(10)])


def run(model, frames, tools=(GRASPER, HOOK), dt=0.01):
    """Feed ``frames`` (list of (x20, footswitch[, tools])) at ``dt``; return the states after each."""
    s = model.initial_state(tools)
    out = []
    for k, fr in enumerate(frames):
        x, fs = fr[0], fr[1]
        s = model.update(s, k * dt, x, fs, fr[2] if len(fr) > 2 else tools)
        out.append(s)
    return out


@pytest.fixture(scope="module")
def model():
    return PatientModel(load_scene(), PatientConfig())


# --- shapes ---------------------------------------------------------------------------------


def test_shapes_signed_distance_match_hand_values():
    s = Sphere(np.zeros(3), 0.01)
    assert s.signed_distance([0.02, 0, 0])[0] == pytest.approx(0.01)
    assert s.signed_distance([0.0, 0.004, 0])[0] == pytest.approx(-0.006)
    c = Capsule(np.zeros(3), np.array([0.0, 0.1, 0.0]), 0.003)
    d, n = c.signed_distance([0.0, 0.05, 0.01])
    assert d == pytest.approx(0.007) and np.allclose(n, [0, 0, 1])
    assert c.signed_distance([0.0, 0.105, 0.0])[0] == pytest.approx(0.002)  # beyond the end cap
    b = Box(np.zeros(3), np.array([0.01, 0.02, 0.03]))
    assert b.signed_distance([0.0, 0.0, 0.05])[0] == pytest.approx(0.02)
    assert b.signed_distance([0.0, 0.0, 0.0])[0] == pytest.approx(-0.01)
    assert b.signed_distance([0.013, 0.024, 0.0])[0] == pytest.approx(0.005)  # corner: 3-4-5
    e = Ellipsoid(np.zeros(3), np.array([0.03, 0.01, 0.01]))
    assert e.signed_distance([0.04, 0, 0])[0] == pytest.approx(0.01)  # on a principal axis: exact
    assert e.signed_distance([0.0, 0.0, 0.012])[0] == pytest.approx(0.002)
    assert e.signed_distance([0.0, 0.0, 0.0])[0] == pytest.approx(-0.01)
    # Surface points have distance 0 anywhere on the ellipsoid.
    th = np.linspace(0, np.pi, 7)
    for t in th:
        assert e.signed_distance([0.03 * np.cos(t), 0.01 * np.sin(t), 0.0])[0] == pytest.approx(0, abs=1e-12)


# --- contact law -------------------------------------------------------------------------------


def test_contact_force_zero_out_of_contact_and_linear_in_penetration():
    n = np.array([0.0, 0.0, 1.0])
    assert np.all(contact_force(0.002, n, np.zeros(3), 0.002, 300.0, 2.0) == 0)
    assert np.all(contact_force(0.01, n, np.zeros(3), 0.002, 300.0, 2.0) == 0)
    for depth in (0.001, 0.002, 0.005):
        f = contact_force(0.002 - depth, n, np.zeros(3), 0.002, 300.0, 2.0)
        assert np.allclose(f, [0, 0, 300.0 * depth])
    # Damping resists motion into the tissue, never pulls it back.
    f_in = contact_force(0.0, n, np.array([0, 0, -0.1]), 0.002, 300.0, 2.0)
    assert f_in[2] == pytest.approx(300 * 0.002 + 0.2)
    f_out = contact_force(0.0, n, np.array([0, 0, 10.0]), 0.002, 300.0, 2.0)
    assert np.all(f_out == 0)


def test_tissue_force_grows_with_depth_and_saturates(model):
    """Pushing the hook up into the cystic duct: force k*delta, zero out of contact, capped deep in."""
    top = np.array([0.0, -0.035, -0.181])  # bottom of the duct (capsule r 3 mm)
    k = model.scene.organs["cystic_duct"].tissue.stiffness_n_per_m
    r = LIBRARY["hook_electrode"].tip_radius_m
    forces = []
    for depth in (-0.005, 0.0, 0.001, 0.002):
        p = top + np.array([0, 0, depth])  # up = into the pouch
        s = run(model, [(state(PARK_L, p), False)])[-1]
        forces.append(s.tissue_wrench[1])
    assert np.all(forces[0] == 0)
    for depth, f in zip((0.0, 0.001, 0.002), forces[1:], strict=True):
        assert np.allclose(f, [0, 0, -k * (r + depth)])  # pushes the tip back down
    # Deep into the liver along its 100 mm semi-axis: k (r + 40 mm) = 10.25 N is capped at the limit.
    deep = run(model, [(state(PARK_L, np.array([0.06, 0.075, -0.15])), False)])[-1]
    assert 250.0 * 0.041 > model.config.force_limit_n
    assert np.linalg.norm(deep.tissue_wrench[1]) == pytest.approx(model.config.force_limit_n)
    assert np.allclose(deep.tissue_wrench[1] / model.config.force_limit_n, [1, 0, 0], atol=1e-9)
    # The generalised force is J^T f (checked by virtual work against a finite-difference tip motion).
    x = state(PARK_L, top + [0, 0, 0.002])
    s = run(model, [(x, False)])[-1]
    dq = np.zeros(10)
    dq[5:9] = 1e-7 * np.array([1.0, -2.0, 0.5, 3.0])
    dp = tip_position_world(x[:10] + dq)[1] - tip_position_world(x[:10])[1]
    assert s.tissue_force @ dq == pytest.approx(s.tissue_wrench[1] @ dp, rel=1e-4)
    assert saturate(np.array([30.0, 40.0, 0.0]), 5.0) == pytest.approx([3.0, 4.0, 0.0])


# --- tool library ------------------------------------------------------------------------------


def test_tool_library_names_actions_and_bad_names():
    assert [tool_by_id(i).name for i in range(5)] == list(LIBRARY)
    assert tool_by_name("clip_applicator").action == "clip"
    assert tool_by_name("scissors").action == "cut"
    assert tool_by_name("hook_electrode").jaw_angle(0.5) == 0.0
    with pytest.raises(KeyError, match="laser"):
        tool_by_name("laser")
    with pytest.raises(ValueError, match="tool_id = 7"):
        tool_by_id(7)
    m = PatientModel(load_scene())
    x = state(PARK_L, PARK_R)
    with pytest.raises(ValueError, match="tool_id = 9"):
        m.update(m.initial_state(), 0.0, x, False, (0, 9))
    x[3] = np.nan
    with pytest.raises(ValueError, match="state = "):
        m.update(m.initial_state(), 0.0, x, False, (0, 1))
    with pytest.raises(ConfigError, match="left_tool"):
        from_dict(PatientConfig, {"left_tool": "laser"})
    with pytest.raises(ConfigError, match="force_limit_n"):
        from_dict(PatientConfig, {"force_limit_n": -1.0})
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(PatientConfig, {"stiffnes": 1.0})


def test_obj_round_trip_and_broken_mesh(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 1, 3]])
    write_obj(tmp_path / "m.obj", v, f)
    v2, f2 = read_obj(tmp_path / "m.obj")
    assert np.allclose(v2, v) and np.array_equal(f2, f)
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    with pytest.raises(ConfigError, match="bad.obj"):
        read_obj(tmp_path / "bad.obj")
    (tmp_path / "junk.obj").write_text("v 0 zero 0\n")
    with pytest.raises(ConfigError, match="junk.obj' line 1"):
        read_obj(tmp_path / "junk.obj")
    with pytest.raises(ConfigError, match="nope.obj"):
        read_obj(tmp_path / "nope.obj")


def test_scene_agrees_with_landmarks(model):
    sc = model.scene
    duct = sc.organs["cystic_duct"].shape
    for n in ("clip_site_1", "clip_site_2", "clip_site_3", "cut_site"):
        assert duct.signed_distance(LM.point(n))[0] == pytest.approx(-duct.radius)
    assert abs(sc.organs["hartmann_pouch"].shape.signed_distance(LM.point("grasp_point"))[0]) < 0.002
    assert sc.organs["liver"].shape.signed_distance(LM.point("liver_centre"))[0] < 0
    assert "cystic_artery" not in sc.organs
    assert "cystic_artery" in load_scene(include_optional=True).organs


# --- scripted events -----------------------------------------------------------------------------


def kinds(s):
    return [e.kind for e in s.events]


def test_grasp_pull_stretches_duct_and_release(model):
    g = LM.point("grasp_point")
    open_, shut = math.radians(30), math.radians(2)
    pull = np.array([-0.015, 0.008, 0.0])  # lateral and towards the head, clear of other organs
    frames = [(state(g, PARK_R, open_), False)] * 3          # 0-2 open at the pouch
    frames += [(state(g, PARK_R, math.radians(12)), False)]  # 3 still above the threshold
    frames += [(state(g, PARK_R, shut), False)] * 2          # 4-5 closed: grasp at frame 4
    frames += [(state(g + pull, PARK_R, shut), False)]       # 6 pulled
    frames += [(state(g + pull, PARK_R, math.radians(25)), False)]  # 7 opened: release
    out = run(model, frames)
    assert kinds(out[3]) == []
    assert kinds(out[4]) == ["grasp"] and out[4].events[0].time == pytest.approx(0.04)
    assert out[4].events[0].info["tissue"] == "hartmann_pouch"
    s = out[6]
    tip = tip_position_world(frames[6][0][:10])[0]
    u = tip - tip_position_world(frames[4][0][:10])[0]
    assert np.allclose(s.displacement, u)
    a, b = LM.point("duct_start"), LM.point("duct_end")
    # The duct stretches along its axis by the pull's component along it (8 mm of 38 mm here).
    axis = (a - b) / np.linalg.norm(a - b)
    assert s.duct_strain == pytest.approx(float(u @ axis) / np.linalg.norm(a - b))
    assert s.duct_strain == pytest.approx(0.008 / 0.038)
    k_hold = model.scene.organs["hartmann_pouch"].tissue.hold_stiffness_n_per_m
    assert np.allclose(s.tissue_wrench[0], -k_hold * u)
    assert kinds(out[7]) == ["grasp", "release"] and out[7].events[1].info["reason"] == "open"
    assert np.all(out[7].displacement == 0)


def test_grasp_needs_tissue_within_reach(model):
    frames = [(state(PARK_L, PARK_R, math.radians(30)), False), (state(PARK_L, PARK_R, 0.0), False)]
    assert kinds(run(model, frames)[-1]) == []


def test_cautery_counts_only_in_dissection_zone(model):
    zone = LM.point("dissection_zone")
    outside = zone + np.array([0.03, 0.0, 0.0])
    frames = [(state(PARK_L, zone), False), (state(PARK_L, zone), True), (state(PARK_L, zone), True),
              (state(PARK_L, zone), False), (state(PARK_L, outside), True), (state(PARK_L, outside), False)]
    out = run(model, frames)
    assert kinds(out[1]) == ["cautery"] and out[1].smoke and np.allclose(out[1].smoke_at, zone, atol=1e-9)
    assert kinds(out[2]) == ["cautery"]  # held: no second event
    assert out[2].zone_time_s == pytest.approx(0.01)
    assert kinds(out[4]) == ["cautery", "cautery_outside"]
    assert [e.time for e in out[-1].events] == pytest.approx([0.01, 0.04])
    # The grasper's footswitch does nothing.
    assert kinds(run(model, frames, tools=(GRASPER, GRASPER))[-1]) == []


OPEN_30 = math.radians(30)


def clip_frames(points, open_=OPEN_30):
    frames = []
    for p in points:
        frames += [(state(PARK_L, p, 0.0, open_), False), (state(PARK_L, p, 0.0, 0.0), False)]
    return frames


def test_clips_then_cut_between_clips(model):
    sites = [LM.point(f"clip_site_{i}") for i in (1, 2, 3)]
    frames = [(fr[0], fr[1], (GRASPER, CLIPPER)) for fr in clip_frames(sites)]
    frames += [(fr[0], fr[1], (GRASPER, SCISSORS)) for fr in clip_frames([LM.point("cut_site")])]
    out = run(model, frames)
    ev = out[-1].events
    assert [e.kind for e in ev] == ["clip", "clip", "clip", "tool_change", "cut"]
    a, b = LM.point("duct_start"), LM.point("duct_end")
    for e, p in zip(ev[:3], sites, strict=True):
        assert e.info["s"] == pytest.approx(np.linalg.norm(p - a) / np.linalg.norm(b - a), abs=1e-6)
        assert e.info["site_distance_m"] == pytest.approx(0.0, abs=1e-6)
        assert np.allclose(e.position, p, atol=1e-6)
    assert [e.info["site"] for e in ev[:3]] == ["clip_site_1", "clip_site_2", "clip_site_3"]
    assert ev[1].time == pytest.approx(0.03)  # second site's closing frame
    cut = ev[4]
    assert cut.info["between_clips"] and cut.info["clips_gallbladder_side"] == 1
    assert cut.info["clips_common_side"] == 2 and cut.info["divides"]
    assert out[-1].divided_at == pytest.approx(15 / 38, abs=1e-6)


def test_cut_outside_the_clips_is_flagged(model):
    sites = [LM.point("clip_site_1"), LM.point("clip_site_2")]
    beyond = np.array([0.0, -0.046, -0.178])  # common-duct side of every clip
    frames = [(fr[0], fr[1], (GRASPER, CLIPPER)) for fr in clip_frames(sites)]
    frames += [(fr[0], fr[1], (GRASPER, SCISSORS)) for fr in clip_frames([beyond])]
    cut = [e for e in run(model, frames)[-1].events if e.kind == "cut"]
    assert len(cut) == 1 and not cut[0].info["between_clips"]
    assert cut[0].info["clips_gallbladder_side"] == 2 and cut[0].info["clips_common_side"] == 0
    # Scissors closing in free space cut nothing; a clip squeezed off the duct is missed.
    frames = [(fr[0], fr[1], (GRASPER, SCISSORS)) for fr in clip_frames([PARK_R])]
    assert kinds(run(model, frames)[-1]) == []
    frames = [(fr[0], fr[1], (GRASPER, CLIPPER)) for fr in clip_frames([PARK_R])]
    assert kinds(run(model, frames)[-1]) == ["clip_missed"]


def test_handle_opened_past_threshold_in_tissue_bleeds(model):
    body = np.array([0.0, -0.004, -0.180])  # 1.5 mm into the pouch from below
    thr = model.config.handle_open_threshold_rad
    angles = [thr - 0.2, thr - 0.01, thr + 0.01, thr + 0.1, thr - 0.1, thr + 0.05]
    frames = [(state(body, PARK_R, a), False) for a in angles]
    out = run(model, frames)
    ev = [e for e in out[-1].events if e.kind == "bleeding"]
    assert [e.time for e in ev] == pytest.approx([0.02, 0.05])
    assert all(e.info["trigger"] == "handle_opening" for e in ev)
    # The same opening in free space does nothing.
    assert kinds(run(model, [(state(PARK_L, PARK_R, a), False) for a in angles])[-1]) == []


def test_collision_with_vascular_structure_bleeds(model):
    liver_bottom = np.array([0.0, 0.075, -0.170])
    r = LIBRARY["scissors"].tip_radius_m
    depth = model.config.collision_depth_m
    # Tip centre heights giving penetration r - d below, then above, the collision depth.
    # Tip centre below the surface by (delta - r): penetration delta = depth -/+ 0.5 mm.
    zs = [liver_bottom[2] - 0.01, liver_bottom[2] - (r - depth) - 0.0005,
          liver_bottom[2] - (r - depth) + 0.0005]
    frames = [(state(PARK_L, liver_bottom * [1, 1, 0] + [0, 0, z]), False) for z in zs]
    out = run(model, frames, tools=(GRASPER, SCISSORS))
    assert kinds(out[1]) == []
    assert kinds(out[2]) == ["bleeding"] and out[2].events[0].info["tissue"] == "liver"
    assert np.allclose(out[2].events[0].position, liver_bottom, atol=1e-4)


def test_contact_pressure_beyond_threshold_perfuses(model):
    model = PatientModel(model.scene, PatientConfig(collision_depth_m=0.02))  # pressure alone
    bottom = np.array([0.0, 0.075, -0.170])  # liver's underside on its principal axis (exact)
    k = model.scene.organs["liver"].tissue.stiffness_n_per_m
    hook = LIBRARY["hook_electrode"]
    delta_star = model.config.pressure_threshold_pa * math.pi * hook.tip_radius_m**2 / k
    zs = [delta_star - 0.0002, delta_star + 0.0002]  # penetration just below / above
    frames = [(state(PARK_L, bottom + [0, 0, d - hook.tip_radius_m]), False) for d in zs]
    out = run(model, frames)
    assert kinds(out[0]) == []
    assert kinds(out[1]) == ["perfusion"] and out[1].events[0].info["trigger"] == "pressure"


def test_tool_change_is_an_event(model):
    x = state(PARK_L, PARK_R)
    out = run(model, [(x, False, (GRASPER, HOOK)), (x, False, (GRASPER, CURVED))])
    e = out[-1].events
    assert [ev.kind for ev in e] == ["tool_change"] and e[0].arm == "right"
    assert e[0].info == {"from": "hook_electrode", "to": "curved_forceps"}


def test_synthetic_expert_cholecystectomy_gives_the_planned_events(model):
    """The data helper's synthetic expert (tips aimed at the landmarks) run through the patient:
    the physics-detected events are those the surgeon planned, with no bleeding or perfusion."""
    from iras_drake.data.synthetic import generate_trial, make_profile

    tr = generate_trial("cholecystectomy", make_profile("expert", 1.0, 3), 0, rate_hz=42.0)
    s = model.initial_state(tuple(tr.tool_id[0]))
    for k in range(tr.n_frames):
        x = np.concatenate([tr.measured_js[k], tr.measured_jv[k]])
        s = model.update(s, tr.time[k], x, bool(tr.footswitch[k]), tuple(tr.tool_id[k]))
    detected = [e.kind for e in s.events if e.kind in ("grasp", "release", "clip", "cut")]
    planned = [e.kind for e in tr.events if e.kind in ("grasp", "release", "clip", "cut")]
    assert detected == planned == ["grasp", "clip", "clip", "clip", "cut", "release"]
    assert not [e for e in s.events if e.kind in ("bleeding", "perfusion", "clip_missed")]
    clips = [e.info["site"] for e in s.events if e.kind == "clip"]
    assert clips == ["clip_site_1", "clip_site_2", "clip_site_3"]
    cut = next(e for e in s.events if e.kind == "cut")
    assert cut.info["between_clips"] and cut.info["clips_gallbladder_side"] == 1
    n_cautery = sum(e.kind == "cautery" for e in tr.events)
    assert sum(e.kind == "cautery" for e in s.events) == n_cautery > 0


def test_scene_file_with_meshes_and_bad_scene_files(tmp_path):
    import yaml

    from iras_drake.patient.scene import default_scene_path

    data = yaml.safe_load(default_scene_path().read_text())
    v = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]) + [0.0, 0.075, -0.15]
    write_obj(tmp_path / "liver.obj", v, np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    data["organs"][0]["mesh"] = "liver.obj"
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(data))
    sc = load_scene(tmp_path / "scene.yaml")
    assert sc.organs["liver"].vertices.shape == (4, 3) and sc.organs["liver"].faces.shape == (4, 3)
    data["organs"][0]["mesh"] = "missing.obj"
    (tmp_path / "bad_mesh.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="liver.mesh = 'missing.obj'"):
        load_scene(tmp_path / "bad_mesh.yaml")
    data["organs"][0]["mesh"] = ""
    data["organs"] = [o for o in data["organs"] if o["name"] != "gallbladder"]
    (tmp_path / "no_gb.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="gallbladder"):
        load_scene(tmp_path / "no_gb.yaml")
    data = yaml.safe_load(default_scene_path().read_text())
    data["organs"][0]["shape"] = "torus"
    (tmp_path / "torus.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="liver.shape = 'torus'"):
        load_scene(tmp_path / "torus.yaml")


def test_energised_hook_touching_the_liver_bleeds(model):
    bottom = np.array([0.0, 0.075, -0.170])  # the liver's underside on its principal axis
    p = bottom - [0, 0, LIBRARY["hook_electrode"].tip_radius_m - 0.0005]  # 0.5 mm into it
    cold = run(model, [(state(PARK_L, p), False)] * 3)
    assert kinds(cold[-1]) == []  # 0.5 mm is far less than the collision depth
    hot = run(model, [(state(PARK_L, p), False), (state(PARK_L, p), True), (state(PARK_L, p), True)])
    ev = [e for e in hot[-1].events if e.kind == "bleeding"]
    assert len(ev) == 1 and ev[0].time == pytest.approx(0.01) and ev[0].info["tissue"] == "liver"


def test_the_compiled_bounding_test_picks_the_organs_the_numpy_form_picks():
    """The patient's compiled test against every organ's bounding sphere (grown by the held
    organ's pull) picks exactly the organs, in order, that numpy's vectorised form picks, at
    random tips near and far and right at the reach."""
    from iras_drake.patient.interaction import _near_into

    rng = np.random.default_rng(13)
    centres = rng.normal(0.0, 0.05, (7, 3))
    radii = rng.uniform(0.005, 0.05, 7)
    out = np.empty(7, np.int64)
    for i in range(20000):
        p = rng.normal(0.0, 0.08, 3)
        slack = 0.0 if i % 3 else float(rng.uniform(0.0, 0.02))
        reach = 0.006
        gap = np.sqrt(((centres - p) ** 2).sum(axis=1)) - radii - slack
        if i % 100 == 0:  # a tip exactly at the reach of organ 0
            reach = float(gap[0])
        want = (gap <= reach).nonzero()[0]
        n = _near_into(p, centres, radii, slack, reach, out)
        assert out[:n].tolist() == want.tolist(), i
