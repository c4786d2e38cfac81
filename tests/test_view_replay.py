"""A short training session with the laparoscope (video at 10 Hz) and Meshcat: what a new user
opens afterwards.

- ``replay.html`` in real headless Chromium (software WebGL, the flags of tests/test_browser.py):
  from the default camera organ tissue colours fill at least a quarter of the frame and both
  instruments' colours appear; ``replay_outside.html`` shows the whole scene (both instruments
  with their handles, the organs) inside the frame, the control being an empty Meshcat page.
- the trials' videos beside their HDF5 files: duration x rate frames, read back, in time with the
  kinematics (each frame matches a fresh RgbdSensor render of the recorded joint positions at
  its own time better than at other times);
- ``iras export --format jigsaws`` writes the video beside the kinematics.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from iras_drake.patient.anatomy import TISSUE_COLORS
from iras_drake.view.pixels import any_colour_mask, colour_mask

pytestmark = pytest.mark.timeout(600)

LEFT_RGB = (0.10, 0.35, 0.95)  # models/urdf/iras_trainer.urdf, material left_colour
RIGHT_RGB = (0.95, 0.50, 0.05)  # material right_colour
ORGAN_RGB = [c[:3] for n, c in TISSUE_COLORS.items()]
TRIAL_S = 2.0
RATE_HZ = 10.0
SHOT_SIZE = (800, 500)  # px: the 1280 x 800 window's aspect, a quarter of its pixels for software WebGL


def organ_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of a screenshot with an organ's tissue colour (hue within 10 deg, saturation >= 0.3)."""
    return any_colour_mask(img, ORGAN_RGB, hue_tol_deg=10.0, min_sat=0.3)


def organ_fraction_of_screenshot(html: Path, png: Path, size=(1280, 800)) -> float:
    """Share of a Chromium screenshot (``size`` px) of ``html`` showing organ tissue colours."""
    drawn = lambda img: organ_mask(img).mean() > 0.01  # noqa: E731
    return float(organ_mask(_shot(html.as_uri(), png, drawn, size)).mean())


def _shot(url: str, png: Path, drawn=None, size=SHOT_SIZE) -> np.ndarray:
    """A screenshot with tests/test_browser.py's Chromium (flags, profile, timeout) at ``size``
    (the 1280 x 800 window's aspect; the view's vertical field of view is the scope's whatever
    the size). A short virtual-time budget first (software WebGL renders every animation frame of
    it), a longer one when ``drawn(img)`` says the scene had not arrived or the browser was cut
    off (a busy machine)."""
    import test_browser

    test_browser.WIDTH, test_browser.HEIGHT = size
    try:
        img = None
        for k, budget in enumerate((800, 3000)):
            try:
                img = test_browser.screenshot(url, png.with_name(f"{png.stem}_{k}.png"), budget_ms=budget)
            except AssertionError:  # chromium killed at its timeout: try once more
                if k == 1:
                    raise
                continue
            if drawn is None or drawn(img):
                break
        return img
    finally:
        test_browser.WIDTH, test_browser.HEIGHT = 1280, 900


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from ruamel.yaml import YAML

    from iras_drake.conventions import models_dir
    from iras_drake.diagram.visualizer import local_meshcat
    from iras_drake.experiments.session import SessionConfig, run_session
    from iras_drake.scenario import scenarios_dir

    tmp = tmp_path_factory.mktemp("view_session")
    yaml = YAML(typ="safe")
    doc = yaml.load((scenarios_dir() / "training_session.yaml").read_text())
    doc["laparoscope"] = {"video": {"enabled": True, "rate_hz": RATE_HZ, "width": 320, "height": 240}}
    scen = tmp / "scenario.yaml"
    with scen.open("w") as f:
        yaml.dump(doc, f)
    cfg = SessionConfig(out=str(tmp / "s"), skill_model=str(models_dir() / "skills" / "cholecystectomy"),
                        familiarisation=0, cycles=1, tests=0, report=False, max_trial_s=TRIAL_S,
                        meshcat=True, scenario=str(scen))
    res = run_session(cfg, progress=lambda m: None, meshcat=local_meshcat(port=None))
    return {"res": res, "tmp": tmp, "scenario": scen}


@pytest.fixture(scope="module")
def shots(session):
    from pydrake.geometry import Meshcat

    from iras_drake.diagram.visualizer import local_meshcat

    tmp, figs = session["tmp"], session["res"].figures
    out = {"scope": _shot(Path(figs["replay_html"]).as_uri(), tmp / "scope.png",
                          lambda img: organ_mask(img).mean() > 0.01),
           "outside": _shot(Path(figs["replay_outside_html"]).as_uri(), tmp / "outside.png",
                            lambda img: colour_mask(img, LEFT_RGB).sum() > 0)}
    empty = local_meshcat(port=None)
    empty.SetCamera(Meshcat.PerspectiveCamera(fov=70.0, aspect=1.6, near=0.005, far=0.5))
    out["blank"] = _shot(empty.web_url(), tmp / "blank.png")
    return out


def test_replay_opens_on_the_operative_field(shots):
    img = shots["scope"]
    frac = organ_mask(img).mean()
    assert frac >= 0.25, f"organ colours fill {frac:.1%} of the laparoscope view"
    for rgb in (LEFT_RGB, RIGHT_RGB):
        n = colour_mask(img, rgb).sum()
        assert n > 300, f"instrument colour {rgb}: {n} px"
    assert organ_mask(shots["blank"]).mean() < 0.01  # the control: an empty page has none


def test_outside_view_shows_the_whole_scene(shots):
    img = shots["outside"]
    h, w = img.shape[:2]
    masks = {"left": colour_mask(img, LEFT_RGB), "right": colour_mask(img, RIGHT_RGB),
             "liver": colour_mask(img, TISSUE_COLORS["liver"][:3], 10.0, 0.3)}
    for name, m in masks.items():
        assert m.sum() > 200, f"{name}: {m.sum()} px"
    every = np.logical_or.reduce(list(masks.values()))
    rows, cols = np.nonzero(every)
    margin = 10
    inside = (margin < rows.min() and rows.max() < h - margin
              and margin < cols.min() and cols.max() < w - margin)
    assert inside, "the scene is cut off at the frame's edge"
    # the instruments' handles (far above the ports) are in the frame: each colour spans a long way up
    for name in ("left", "right"):
        r = np.nonzero(masks[name])[0]
        assert r.max() - r.min() > 0.25 * h, name
    # the outside view frames everything, not the laparoscope's close-up
    assert organ_mask(img).mean() < 0.2


def test_every_trial_has_its_video_in_time_with_the_kinematics(session):
    from iras_drake.data.format import load_trial
    from iras_drake.view.video import VideoReader, find_video

    res = session["res"]
    assert len(res.trials) == 2
    for fig in res.trials:
        video = find_video(fig["file"])
        assert video is not None and video.parent == Path(fig["file"]).parent
        r = VideoReader(video)
        assert r.n_frames == int(round(fig["duration_s"] * RATE_HZ)), (r.n_frames, fig["duration_s"])
        np.testing.assert_allclose(r.times, np.arange(r.n_frames) / RATE_HZ, atol=1e-9)
        assert (r.height, r.width) == (240, 320)
    # in time: frames of the guided trial against fresh renders of its recorded kinematics
    fig = res.trials[0]
    trial, r = load_trial(fig["file"]), VideoReader(find_video(fig["file"]))
    renders = _renders(session["scenario"], trial, [0.0, 0.9, 1.9])
    for i, t in enumerate([0.0, 0.9, 1.9]):
        frame = r.frame_at(t).astype(float)
        err = [np.abs(frame - x).mean() for x in renders]
        assert int(np.argmin(err)) == i, (t, err)
        assert err[i] < 6.0, err


def _renders(scenario_path: Path, trial, times) -> list[np.ndarray]:
    """RgbdSensor frames (320 x 240, the session's laparoscope) at the trial's recorded positions."""
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.conventions import TROCAR_POSITIONS
    from iras_drake.patient.anatomy import build_anatomy
    from iras_drake.patient.volume import scene_for
    from iras_drake.scenario import load_scenario
    from iras_drake.systems.laparoscope import add_laparoscope, image_array
    from iras_drake.systems.trainer_plant import add_trainer_plant

    sc = load_scenario(scenario_path)
    cfg = dataclasses.replace(sc.laparoscope, video=dataclasses.replace(sc.laparoscope.video, process=False))
    b = DiagramBuilder()
    trainer = add_trainer_plant(b, sc.plant, n_force_inputs=0)
    anatomy = build_anatomy(scene_for(sc.patient), np.array(list(TROCAR_POSITIONS.values()) + [cfg.port]))
    lap = add_laparoscope(b, trainer.scene_graph, cfg, anatomy)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    t_rec = trial.time - trial.time[0]
    out = []
    for t in times:
        k = int(np.argmin(np.abs(t_rec - t)))
        trainer.plant.SetPositions(trainer.plant.GetMyMutableContextFromRoot(ctx),
                                   trainer.permutation.T @ trial.measured_js[k])
        out.append(image_array(lap.color_image.Eval(lap.sensor.GetMyContextFromRoot(ctx))).astype(float))
    return out


def test_jigsaws_export_writes_the_video_beside_the_kinematics(session, tmp_path, capsys):
    from iras_drake.cli import main
    from iras_drake.view.video import VideoReader

    files = [fig["file"] for fig in session["res"].trials]
    assert main(["export", *files, "--format", "jigsaws", "--out", str(tmp_path), "--json"]) == 0
    written = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["written"]
    videos = sorted(p for p in written if p.endswith("_capture1.mp4"))
    assert len(videos) == 2
    kin = sorted((Path(written[0]) / "kinematics" / "AllGestures").glob("*.txt"))
    assert [Path(v).name.replace("_capture1.mp4", ".txt") for v in videos] == [k.name for k in kin]
    r = VideoReader(videos[0])
    assert r.rate_hz == pytest.approx(30.0) and r.n_frames == int(round(TRIAL_S * 30.0))


class _Videos:
    """The ``src`` of every ``<video>`` of a page (the standard library's HTML parser)."""

    def __init__(self, html: str) -> None:
        from html.parser import HTMLParser

        self.srcs: list[str] = []
        outer = self

        class P(HTMLParser):
            def handle_starttag(self, tag, attrs):
                if tag == "video":
                    outer.srcs.append(dict(attrs)["src"])

        P().feed(html)


def test_report_and_replay_embed_each_trials_video(session):
    """A real report (a small simulated study's evaluation, the session's trials' videos) embeds
    each video as an HTML5 <video> whose relative path reaches the file, which PyAV reads; the
    replay page embeds the guided trial's video the same way."""
    import sys
    from urllib.parse import unquote

    from iras_drake.evaluation.report import write_report
    from iras_drake.evaluation.study import run_study
    from iras_drake.view.replay import trial_videos
    from iras_drake.view.video import VideoReader, find_video

    sys.path.insert(0, str(Path(__file__).parent))
    from test_evaluation_study import small_config

    res = session["res"]
    _, ev = run_study(small_config(), progress=None)
    page = write_report(ev, res.out / "report", videos=trial_videos(res.trials))
    srcs = _Videos(page.read_text()).srcs
    assert len(srcs) == len(res.trials) == 2
    for src, fig in zip(srcs, res.trials, strict=True):
        assert not Path(src).is_absolute()
        target = (page.parent / unquote(src)).resolve()
        assert target == find_video(fig["file"]).resolve()
        r = VideoReader(target)
        assert r.n_frames == int(round(fig["duration_s"] * RATE_HZ)) and r.frame(0).mean() > 20
    replay = Path(res.figures["replay_html"])
    srcs = _Videos(replay.read_text()).srcs
    guided = [f for f in res.trials if f["phase"] == "guided"][0]
    assert len(srcs) == 1
    target = (replay.parent / unquote(srcs[0])).resolve()
    assert target == find_video(guided["file"]).resolve()
    assert VideoReader(target).n_frames == int(round(guided["duration_s"] * RATE_HZ))
