"""The laparoscope's RgbdSensor (VTK, headless on the CPU) agrees with the camera model: the
gallbladder is rendered where the pinhole model of iras_drake.view.scope projects it, and the
default view of the whole patient is filled with organs and shows both instruments' tips."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.conventions import TROCAR_POSITIONS
from iras_drake.patient.anatomy import Anatomy, build_anatomy
from iras_drake.patient.scene import load_scene
from iras_drake.view.pixels import any_colour_mask, colour_mask
from iras_drake.view.scope import LaparoscopeConfig, aim

LEFT_RGB = (0.10, 0.35, 0.95)  # models/urdf/iras_trainer.urdf, material left_colour
RIGHT_RGB = (0.95, 0.50, 0.05)  # material right_colour

pytestmark = pytest.mark.timeout(300)

GB_TARGET = np.array([0.0, 0.03, -0.172])
POSES = {
    "30deg": LaparoscopeConfig(scope="30deg", pose=aim([0.0, -0.1, 0.0], GB_TARGET, 0.12, "30deg", 0.7)),
    "0deg": LaparoscopeConfig(scope="0deg", port=[0.04, -0.08, 0.0],
                              pose=aim([0.04, -0.08, 0.0], GB_TARGET + [0.01, 0.0, 0.0], 0.09, "0deg")),
}


def _diagram(config: LaparoscopeConfig, anatomy: Anatomy):
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.systems.laparoscope import add_laparoscope
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import PlantConfig

    b = DiagramBuilder()
    trainer = add_trainer_plant(b, PlantConfig(), n_force_inputs=0)
    lap = add_laparoscope(b, trainer.scene_graph, config, anatomy)
    return b.Build(), trainer, lap


def unactuated_trainer(builder):
    """The trainer plant in ``builder`` with zero actuation (and zero haptic force, if any)."""
    from pydrake.systems.primitives import ConstantVectorSource

    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import PlantConfig

    trainer = add_trainer_plant(builder, PlantConfig(), n_force_inputs=0)
    zero = lambda: builder.AddSystem(ConstantVectorSource(np.zeros(10))).get_output_port()  # noqa: E731
    builder.Connect(zero(), trainer.actuation)
    if trainer.friction is not None:
        builder.Connect(zero(), trainer.friction.GetInputPort("haptic_force_desired"))
    return trainer


@pytest.fixture(scope="module")
def scene():
    return load_scene(include_optional=True)


@pytest.mark.parametrize("name", list(POSES))
def test_gallbladder_is_rendered_where_the_camera_model_projects_it(scene, name):
    from iras_drake.systems.laparoscope import image_array

    cfg = POSES[name]
    full = build_anatomy(scene, cavity=False)
    gb = full.organs["gallbladder"]
    diagram, trainer, lap = _diagram(cfg, Anatomy({"gallbladder": gb}))
    ctx = diagram.CreateDefaultContext()  # instruments withdrawn to their trocars: out of view
    sctx = lap.sensor.GetMyContextFromRoot(ctx)
    label = np.array(lap.label_image.Eval(sctx).data)[..., 0]
    rgb = image_array(lap.color_image.Eval(sctx))
    rows, cols = np.nonzero(label == lap.geometry.labels["gallbladder"])
    assert rows.size > 500, f"the gallbladder covers only {rows.size} px"
    cam, x = cfg.camera(), cfg.camera_pose()
    uv, z = cam.project(x, gb.vertices)
    assert (z > 0).all()
    # silhouette: the rendered extent is the projected extent of the mesh
    got = np.array([cols.min(), rows.min(), cols.max(), rows.max()], float)
    want = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    assert np.abs(got - want).max() <= 2.0, (got, want)
    # the organ's centre: rendered region's centroid against the projection of its centre
    centre_px, _ = cam.project(x, scene.organs["gallbladder"].shape.centre)
    centroid = np.array([cols.mean(), rows.mean()])
    assert np.linalg.norm(centroid - centre_px[0]) <= 6.0, (centroid, centre_px)
    # the colour image shows the gallbladder's green there
    r, g, b = (rgb[rows, cols].astype(float) / 255).T
    assert np.mean((g > r) & (g > b)) > 0.9


def test_default_view_shows_organs_and_both_instruments(scene):
    from iras_drake.systems.laparoscope import image_array

    cfg = LaparoscopeConfig()
    ports = np.array(list(TROCAR_POSITIONS.values()) + [cfg.port])
    diagram, trainer, lap = _diagram(cfg, build_anatomy(scene, ports))
    ctx = diagram.CreateDefaultContext()
    q = np.zeros(10)
    q[[1, 6]] = [0.25, -0.25]  # yaw the tips together over the Hartmann's pouch
    q[[3, 8]] = 0.17
    trainer.plant.SetPositions(trainer.plant.GetMyMutableContextFromRoot(ctx), trainer.permutation.T @ q)
    sctx = lap.sensor.GetMyContextFromRoot(ctx)
    label = np.array(lap.label_image.Eval(sctx).data)[..., 0]
    organ = np.isin(label, [v for k, v in lap.geometry.labels.items() if k != "abdominal_cavity"])
    assert organ.mean() >= 0.25, organ.mean()
    rgb = image_array(lap.color_image.Eval(sctx))
    for colour in (LEFT_RGB, RIGHT_RGB):
        assert (colour_mask(rgb, colour) & ~organ).sum() > 500, colour
    # and the organs are drawn in their tissue colours
    tissue = any_colour_mask(rgb, [m.color for m in lap.anatomy.organs.values()], 10.0, 0.3)
    assert (tissue & organ).sum() >= 0.8 * organ.sum()
    assert (tissue & (label == 300)).sum() <= 0.02 * (label == 300).sum()  # the cavity wall is not


@pytest.mark.parametrize("process", [False, True], ids=["in_loop", "render_process"])
def test_video_recorder_writes_duration_times_rate_frames(scene, tmp_path, process):
    import dataclasses

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.patient.config import PatientConfig
    from iras_drake.systems.laparoscope import RenderWorkerSpec, add_laparoscope
    from iras_drake.trainer.config import PlantConfig
    from iras_drake.view.scope import VideoConfig
    from iras_drake.view.video import VideoReader

    cfg = dataclasses.replace(LaparoscopeConfig(), video=VideoConfig(True, 10.0, 160, 120, process=process))
    b = DiagramBuilder()
    trainer = unactuated_trainer(b)
    lap = add_laparoscope(b, trainer.scene_graph, cfg, build_anatomy(scene), state=trainer.state,
                          worker=RenderWorkerSpec(PlantConfig(), cfg, PatientConfig()))
    sim = Simulator(b.Build())
    lap.video.start(tmp_path / "v.mp4", 0.0)
    sim.AdvanceTo(1.0)
    path = lap.video.stop(1.0)
    r = VideoReader(path)
    assert r.n_frames == 10 and (r.height, r.width) == (120, 160)
    assert r.frame(0).mean() > 20  # something was rendered


def test_a_video_rate_the_renderer_cannot_keep_warns_before_a_paced_session(scene):
    import dataclasses
    import warnings

    from iras_drake.systems.laparoscope import measure_frame_cost, warn_video_pacing
    from iras_drake.view.scope import VideoConfig

    # 1280 x 960 on the CPU renderer takes well over 1/60 s a frame: 60 Hz cannot be kept
    big = dataclasses.replace(LaparoscopeConfig(), width=1280, height=960)
    diagram, trainer, lap = _diagram(big, build_anatomy(scene))
    ctx = diagram.CreateDefaultContext()
    cost = measure_frame_cost(lap, ctx)
    assert cost > 1.0 / 60.0, cost
    lap.config = dataclasses.replace(big, video=VideoConfig(True, 60.0, 1280, 960, process=False))
    with pytest.warns(UserWarning, match="rate_hz = 60"):
        assert not warn_video_pacing(lap, ctx)
    lap.config = dataclasses.replace(big, video=VideoConfig(True, 0.5, 1280, 960, process=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_video_pacing(lap, ctx)
