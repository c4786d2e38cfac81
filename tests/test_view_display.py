"""What the patient model computes shows in the laparoscope's image: a clip, the duct's cut and a
bleeding site change the RgbdSensor's pixels (VTK, headless) where the pinhole model of
iras_drake.view.scope projects them; the duct's pieces follow its stretch and cut; the render
process gets the same parts (a clip placed during a recorded trial shows in its video)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iras_drake.data.trial import Event
from iras_drake.patient.interaction import Clip, InteractionState
from iras_drake.patient.scene import load_scene
from iras_drake.view.display import (
    CUT_GAP_M,
    DISPLAY_SIZE,
    DUCT_PIECES,
    PARKED,
    SceneDisplay,
    display_vector,
    empty_display,
)
from iras_drake.view.scope import LaparoscopeConfig

pytestmark = pytest.mark.timeout(300)
W, H = 320, 240


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def display(scene):
    return SceneDisplay.for_scene(scene)


@pytest.fixture(scope="module")
def camera(scene, display):
    """One small diagram for the module: trainer, anatomy with the display pool, RgbdSensor."""
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.conventions import TROCAR_POSITIONS
    from iras_drake.patient.anatomy import build_anatomy
    from iras_drake.systems.laparoscope import add_laparoscope
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import PlantConfig

    cfg = LaparoscopeConfig(width=W, height=H)
    b = DiagramBuilder()
    trainer = add_trainer_plant(b, PlantConfig(), n_force_inputs=0)
    anatomy = build_anatomy(scene, np.array(list(TROCAR_POSITIONS.values()) + [cfg.port]))
    lap = add_laparoscope(b, trainer.scene_graph, cfg, anatomy, display=display)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()  # instruments withdrawn to their trocars: out of view
    return cfg, lap, ctx


def _render(camera, state: InteractionState):
    from iras_drake.systems.laparoscope import image_array

    cfg, lap, ctx = camera
    lap.poses.GetInputPort("patient_state").FixValue(lap.poses.GetMyMutableContextFromRoot(ctx), state)
    sctx = lap.sensor.GetMyContextFromRoot(ctx)
    rgb = image_array(lap.color_image.Eval(sctx)).astype(float)
    label = np.array(lap.label_image.Eval(sctx).data)[..., 0].copy()
    return rgb, label


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b).sum(axis=-1) > 60.0


def _project(cfg: LaparoscopeConfig, p) -> np.ndarray:
    uv, z = cfg.camera(W, H).project(cfg.camera_pose(), np.asarray(p, float))
    assert z[0] > 0
    return uv[0]


def _duct(display: SceneDisplay):
    d = display.duct_now(np.zeros(3))
    return np.asarray(d.a, float), np.asarray(d.b, float)


def test_display_vector_packs_the_state_and_parks_what_is_absent(display):
    v = display_vector(InteractionState())
    assert v.shape == (DISPLAY_SIZE,)
    np.testing.assert_array_equal(v, empty_display())
    xs = display.poses(v)
    assert len(xs) == len(display.names())
    # nothing placed: clips and marks parked, the duct's pieces on the duct
    placed = [n for (_, n), x in zip(display.names(), xs, strict=True)
              if not np.allclose(x[:3, 3], PARKED)]
    assert {n.split("_")[0] for n in placed} == {"gallbladder", "duct"}
    s = InteractionState(clips=(Clip(0.3, "right", 1.0),), events=(
        Event(1.0, "cautery_outside", "right", (0.01, 0.02, -0.17)),
        Event(2.0, "grasp", "left", (0.0, 0.0, 0.0))))
    xs = display.poses(display_vector(s))
    by = dict(zip([n for _, n in display.names()], xs, strict=True))
    a, b = _duct(display)
    np.testing.assert_allclose(by["clip_0"][:3, 3], a + 0.3 * (b - a))
    np.testing.assert_allclose(by["cautery_0"][:3, 3], [0.01, 0.02, -0.17])
    assert np.allclose(by["clip_1"][:3, 3], PARKED) and np.allclose(by["bleeding_0"][:3, 3], PARKED)


def test_duct_pieces_follow_the_stretch_and_split_at_the_cut(display):
    a0, b0 = _duct(display)
    u = (a0 - b0) / np.linalg.norm(a0 - b0)  # from the common duct to the gallbladder
    pull = 0.02 * u
    v = empty_display()
    v[:3] = pull
    xs = display.poses(v)
    d = display.duct_now(pull)
    a, b = np.asarray(d.a), np.asarray(d.b)
    assert np.linalg.norm(b - a) > np.linalg.norm(b0 - a0) + 0.019  # stretched by the pull
    np.testing.assert_allclose(xs[0][:3, 3], pull)  # the gallbladder group retracted
    centres = xs[1:1 + DUCT_PIECES, :3, 3]
    half = 0.5 * display.piece_length_m
    ab = (b - a) / np.linalg.norm(b - a)
    along = (centres - a) @ ab
    assert along.min() == pytest.approx(half) and along.max() == pytest.approx(np.linalg.norm(b - a) - half)
    assert np.diff(along).max() < 2 * half  # the pieces still overlap: no hole in the duct
    v[3] = 0.5  # divided half way
    along = (display.poses(v)[1:1 + DUCT_PIECES, :3, 3] - a) @ ab
    mid = 0.5 * np.linalg.norm(b - a)
    first, second = along[along < mid], along[along > mid]
    assert first.size and second.size and first.size + second.size == DUCT_PIECES
    # the gap: no piece reaches into it
    assert first.max() + half <= mid - 0.5 * CUT_GAP_M + 1e-9
    assert second.min() - half >= mid + 0.5 * CUT_GAP_M - 1e-9


def _assert_change_at(changed: np.ndarray, where_px: np.ndarray, min_px: int, tol_px: float) -> None:
    rows, cols = np.nonzero(changed)
    assert rows.size >= min_px, f"only {rows.size} px changed"
    centroid = np.array([cols.mean(), rows.mean()])
    assert np.linalg.norm(centroid - where_px) <= tol_px, (centroid, where_px)


def test_clip_cut_and_bleeding_change_the_image_where_they_project(camera, display):
    from iras_drake.systems.laparoscope import DISPLAY_LABELS

    cfg, lap, _ = camera
    base, base_label = _render(camera, InteractionState())
    duct_label = lap.geometry.labels["cystic_duct"]
    a, b = _duct(display)
    # the duct is in view: its pieces are rendered around the projection of its middle
    assert (base_label == duct_label).sum() > 100
    # a clip across the duct's middle
    clip_at = a + 0.5 * (b - a)
    rgb, label = _render(camera, InteractionState(clips=(Clip(0.5, "right", 1.0),)))
    _assert_change_at(_changed(rgb, base), _project(cfg, clip_at), 40, 4.0)
    assert (label == DISPLAY_LABELS["clip"]).sum() >= 40
    # the duct divided at 40 %: the gap opens where the cut point projects
    cut_at = a + 0.4 * (b - a)
    rgb, label = _render(camera, InteractionState(divided_at=0.4))
    changed = _changed(rgb, base)
    _assert_change_at(changed, _project(cfg, cut_at), 8, 4.0)
    assert (base_label[changed] == duct_label).mean() > 0.8  # the duct is what disappeared
    # a bleeding site on the gallbladder's end of the duct
    bleed_at = a + 0.2 * (b - a)
    rgb, label = _render(camera, InteractionState(events=(Event(1.0, "bleeding", "right", tuple(bleed_at)),)))
    changed = _changed(rgb, base)
    _assert_change_at(changed, _project(cfg, bleed_at), 60, 4.0)
    blood = label == DISPLAY_LABELS["bleeding"]
    assert blood.sum() >= 60 and (changed & blood).sum() >= 0.9 * blood.sum()
    assert np.mean(rgb[blood][:, 0] > 4 * rgb[blood][:, 1]) > 0.9  # blood red
    # and the untouched state renders as before (the parts are parked again)
    rgb, _ = _render(camera, InteractionState())
    assert not _changed(rgb, base).any()


def test_the_render_process_shows_a_clip_placed_during_the_trial(scene, tmp_path):
    """The recorder sends the patient's display vector with each frame: frames after the clip's
    time differ from those before at the clip's projection."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    from iras_drake.patient.anatomy import build_anatomy
    from iras_drake.patient.config import PatientConfig
    from iras_drake.systems.laparoscope import RenderWorkerSpec, add_laparoscope
    from iras_drake.trainer.config import PlantConfig
    from iras_drake.view.scope import VideoConfig
    from iras_drake.view.video import VideoReader

    class ClipAt(LeafSystem):  # the patient state: a clip at the duct's middle from t = 0.5 s
        def __init__(self):
            super().__init__()
            self.DeclareAbstractOutputPort("patient_state", lambda: AbstractValue.Make(InteractionState()),
                                           self._calc)

        def _calc(self, context, out):
            clips = (Clip(0.5, "right", 0.5),) if context.get_time() >= 0.5 - 1e-9 else ()
            out.set_value(InteractionState(clips=clips))

    cfg = dataclasses.replace(LaparoscopeConfig(), video=VideoConfig(True, 10.0, W, H, codec="ffv1"))
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_view_laparoscope import unactuated_trainer

    b = DiagramBuilder()
    trainer = unactuated_trainer(b)
    src = b.AddSystem(ClipAt())
    lap = add_laparoscope(b, trainer.scene_graph, cfg, build_anatomy(scene), src.get_output_port(),
                          state=trainer.state, worker=RenderWorkerSpec(PlantConfig(), cfg, PatientConfig()))
    sim = Simulator(b.Build())
    lap.video.start(tmp_path / "v.mkv", 0.0)
    sim.AdvanceTo(1.0)
    r = VideoReader(lap.video.stop(1.0))
    assert r.n_frames == 10
    assert lap.video.render_cost_s > 0
    proc = lap.video._proc
    lap.video.close()  # the render process ends
    assert not proc.is_alive() and proc.exitcode == 0
    # the instruments sag under gravity (no actuation): look at a window around the clip
    a, bb = _duct(SceneDisplay.for_scene(scene))
    u, v = np.round(_project(cfg, a + 0.5 * (bb - a))).astype(int)
    win = [r.frame_at(t)[v - 8:v + 9, u - 8:u + 9].astype(float) for t in (0.2, 0.4, 0.5, 0.9)]
    assert _changed(win[1], win[0]).sum() == 0  # before the clip: the duct
    assert _changed(win[2], win[1]).sum() >= 25  # the clip appears at its time
    assert _changed(win[3], win[2]).sum() == 0  # and stays
