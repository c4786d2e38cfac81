"""Browser check : a person opening the Meshcat page sees the trainer and the patient.

A complete-guidance Diagram with Meshcat and the virtual patient (``scenario.patient``;
``build_diagram(scenario, meshcat=...)``: MeshcatVisualizer draws the trainer, the patient's
``patient_scene`` system the organs) is simulated for a moment. Debian's
headless Chromium opens ``meshcat.web_url()`` with software WebGL (SwiftShader) and writes a
screenshot. The test fixes the camera (position, target, field of view), projects known 3-D points
of the scene -- points on each instrument's shaft between its trocar and its tip (eq 3.1 forward
kinematics), the liver and gallbladder centres -- to pixels with the pinhole model of that camera,
and checks that the pixels there have the colour of what should be drawn there: the left
instrument's blue (RGBA 0.10 0.35 0.95, models/urdf), the right's orange (0.95 0.50 0.05) and the
organs' colours of models/patient/cholecystectomy.yaml. A screenshot of an empty Meshcat with the
same camera is the control: none of those colours appear in it, so the check fails when nothing is
drawn.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from iras_drake.view.pixels import colour_mask  # hue and saturation: shading changes only brightness

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.timeout(240)

WIDTH, HEIGHT = 1280, 900
FOV_DEG = 45.0  # vertical field of view of the perspective camera we set
CAMERA = np.array([0.22, -0.42, 0.02])  # m, world frame (z up)
TARGET = np.array([0.0, 0.03, -0.12])
SIM_S = 0.3  # simulated time before the screenshot, s

LEFT_RGB = (0.10, 0.35, 0.95)  # models/urdf/iras_trainer.urdf, material left_colour
RIGHT_RGB = (0.95, 0.50, 0.05)  # material right_colour


def project(points: np.ndarray) -> np.ndarray:
    """Pixel (column, row) of world points (N, 3) seen by the camera CAMERA -> TARGET (up +z)."""
    f = TARGET - CAMERA
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    d = np.atleast_2d(points) - CAMERA
    xc, yc, zc = d @ right, d @ up, d @ f
    scale = (HEIGHT / 2.0) / np.tan(np.radians(FOV_DEG) / 2.0)
    return np.stack([WIDTH / 2.0 + scale * xc / zc, HEIGHT / 2.0 - scale * yc / zc], axis=-1)


def near(mask: np.ndarray, pixel, radius: int = 6) -> int:
    """How many ``mask`` pixels lie within ``radius`` px of ``pixel`` (column, row)."""
    c, r = int(round(pixel[0])), int(round(pixel[1]))
    return int(mask[max(r - radius, 0): r + radius + 1, max(c - radius, 0): c + radius + 1].sum())


def frame_camera(meshcat) -> None:
    """A known perspective camera looking at the instruments and the patient; grid and axes off."""
    from pydrake.geometry import Meshcat

    meshcat.SetCamera(Meshcat.PerspectiveCamera(fov=FOV_DEG, aspect=WIDTH / HEIGHT, near=0.01, far=100.0))
    meshcat.SetCameraPose(CAMERA, TARGET)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)


def screenshot(url: str, out: Path, budget_ms: int = 8000) -> np.ndarray:
    """Open ``url`` in headless Chromium (software WebGL) and return the screenshot, (H, W, 3) in [0, 1]."""
    import matplotlib.image as mpimg

    assert CHROMIUM is not None, "no chromium on PATH: install Debian's chromium (README test command)"
    profile = out.parent / f"profile_{out.stem}"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
           "--use-angle=swiftshader", "--disable-quic", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--hide-scrollbars", f"--user-data-dir={profile}",
           f"--window-size={WIDTH},{HEIGHT}", f"--virtual-time-budget={budget_ms}",
           f"--screenshot={out}", url]
    # Own process group, so that a hung browser and its helper processes are all ended on timeout.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    assert out.is_file(), f"chromium wrote no screenshot (rc {proc.returncode}): {err[-2000:]}"
    img = mpimg.imread(str(out))[..., :3].astype(float)
    assert img.shape[:2] == (HEIGHT, WIDTH), f"screenshot is {img.shape}, expected {(HEIGHT, WIDTH)}"
    return img


def _build_scene():
    """The Diagram with Meshcat, simulated for SIM_S; returns (meshcat, q at the end, scene, built)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from iras_drake.diagram import build_diagram
    from iras_drake.patient.config import PatientConfig
    from iras_drake.patient.volume import scene_for
    from iras_drake.scenario import Scenario

    meshcat = Meshcat(MeshcatParams(host="localhost", port=None))
    scenario = Scenario()
    scenario.trajectory.duration_s = 2.0
    cfg = PatientConfig()
    if hasattr(scenario, "patient"):
        scenario.patient = cfg  # build_diagram adds the patient and draws it into the Meshcat
    built = build_diagram(scenario, meshcat=meshcat)
    sim = built.simulate(SIM_S)
    ctx = sim.get_context()
    q_plant = built.plant.GetPositions(built.plant.GetMyContextFromRoot(ctx))
    q = built.permutation @ q_plant
    return meshcat, q, scene_for(cfg), built, sim


def _diagram_has(built, name: str) -> bool:
    return any(s.get_name() == name for s in built.core.GetSystems())


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    from pydrake.geometry import Meshcat, MeshcatParams

    tmp = tmp_path_factory.mktemp("browser")
    meshcat, q, scene, built, sim = _build_scene()
    assert _diagram_has(built, "patient_scene")
    frame_camera(meshcat)
    img = screenshot(meshcat.web_url(), tmp / "scene.png")
    if colour_mask(img, LEFT_RGB).sum() == 0:  # the websocket scene may arrive late on a busy machine
        img = screenshot(meshcat.web_url(), tmp / "scene_retry.png", budget_ms=20000)
    empty = Meshcat(MeshcatParams(host="localhost", port=None))
    frame_camera(empty)
    blank = screenshot(empty.web_url(), tmp / "empty.png")
    return {"img": img, "blank": blank, "q": q, "scene": scene, "built": built, "dir": tmp, "sim": sim}


def _shaft_points(q: np.ndarray, arm: int) -> np.ndarray:
    """World points on the instrument shaft of ``arm``, between its trocar and its tip (eq 3.1), m."""
    from iras_drake.conventions import ARMS
    from iras_drake.trainer.kinematics import tip_position_world, trocar_position

    tip = tip_position_world(q)[arm]
    trocar = trocar_position(ARMS[arm])
    return np.array([trocar + s * (tip - trocar) for s in (0.3, 0.45, 0.6, 0.75)])


@pytest.mark.parametrize("arm, rgb", [(0, LEFT_RGB), (1, RIGHT_RGB)], ids=["left", "right"])
def test_instrument_colour_is_drawn_along_its_shaft(shots, arm, rgb):
    mask = colour_mask(shots["img"], rgb)
    pixels = project(_shaft_points(shots["q"], arm))
    assert np.all((pixels >= 0) & (pixels < [WIDTH, HEIGHT])), f"shaft projects outside the frame: {pixels}"
    hits = [near(mask, p) for p in pixels]
    assert sum(h > 0 for h in hits) >= 3, f"arm {arm}: colour {rgb} near {hits} of 4 shaft points {pixels}"
    assert colour_mask(shots["blank"], rgb).sum() == 0, "the empty Meshcat already shows the colour"


def test_left_and_right_instruments_are_on_their_own_sides(shots):
    left = np.nonzero(colour_mask(shots["img"], LEFT_RGB))[1]
    right = np.nonzero(colour_mask(shots["img"], RIGHT_RGB))[1]
    assert left.size > 200 and right.size > 200, (left.size, right.size)
    assert np.median(left) < np.median(right)


@pytest.mark.parametrize("organ", ["liver", "gallbladder"])
def test_patient_organ_colour_is_drawn_at_the_organ(shots, organ):
    o = shots["scene"].organs[organ]
    rgb = o.color[:3]
    mask = colour_mask(shots["img"], rgb, hue_tol_deg=15.0, min_sat=0.3)
    pixel = project(np.asarray(o.shape.centre))[0]
    assert near(mask, pixel, radius=12) > 20, f"{organ} colour {rgb} not found near pixel {pixel}"
    assert mask.sum() > 300
    assert colour_mask(shots["blank"], rgb, hue_tol_deg=15.0, min_sat=0.3).sum() == 0


def test_empty_meshcat_draws_no_scene_colours(shots):
    """The control: the check would fail when nothing is drawn."""
    blank = shots["blank"]
    for rgb in (LEFT_RGB, RIGHT_RGB, (0.50, 0.13, 0.10), (0.35, 0.55, 0.25)):
        assert colour_mask(blank, rgb, min_sat=0.3).sum() == 0, rgb
    # and the page did render something (not an all-black canvas): the background gradient
    assert blank.mean() > 0.2
