"""Benchmark of the laparoscope view (docs/architecture.md, "The laparoscope view").

- ``render_ms_per_frame``: wall time of one RgbdSensor colour frame (VTK, headless, CPU) of the
  default laparoscope view of the whole patient with both instruments, at 320 x 240 and
  640 x 480 (median of ``--frames`` frames, instruments moving between frames).
- ``rtf_session_with_video`` / ``rtf_session_without_video``: real-time factor of the training
  loop (the training Diagram of ``diagrams/training_session.yaml``, practice phase, one
  simulated trainee's plan, ``--trial-s`` s) recording the laparoscope's video at 10 Hz,
  640 x 480 (rendered in its niced process), and the same trial on the same scenario without
  the laparoscope, in the same run: ``--pairs`` alternating (without, with) pairs on two Diagrams
  built once, the medians. Timed: ``run_trial``'s wall time, from ``Simulator.Initialize`` to the
  trial's end and the trial recorder's close; not the render process's start (before the trial)
  nor its finishing the video file (after). Per-pair figures, the loop's own ms per video frame,
  the wait for the file and the load average go to stderr.
- ``organ_pixel_fraction``: share of the pixels of a headless-Chromium screenshot (1280 x 800) of
  the session replay (``replay.html``, which opens on the laparoscope view) that show an organ's
  tissue colour.
- ``video_frames_expected`` / ``video_frames_read``: duration x rate of the recorded trial, and
  the frames read back from its video file.

Last line: one JSON object. Usage: python benchmarks/view.py [--trial-s S] [--frames N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def render_ms(width: int, height: int, frames: int) -> float:
    """Median ms per colour frame of the default view at ``width`` x ``height``."""
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.conventions import TROCAR_POSITIONS
    from iras_drake.patient.anatomy import build_anatomy
    from iras_drake.patient.scene import load_scene
    from iras_drake.systems.laparoscope import add_laparoscope
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import PlantConfig
    from iras_drake.view.scope import LaparoscopeConfig, VideoConfig

    cfg = LaparoscopeConfig(width=width, height=height, video=VideoConfig(False, 10.0, width, height))
    b = DiagramBuilder()
    trainer = add_trainer_plant(b, PlantConfig(), n_force_inputs=0)
    anatomy = build_anatomy(load_scene(), np.array(list(TROCAR_POSITIONS.values()) + [cfg.port]))
    lap = add_laparoscope(b, trainer.scene_graph, cfg, anatomy)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    pctx = trainer.plant.GetMyMutableContextFromRoot(ctx)
    sctx = lap.sensor.GetMyContextFromRoot(ctx)
    lap.color_image.Eval(sctx)  # the first frame sets the renderer up
    costs = []
    for k in range(frames):
        q = np.zeros(10)
        q[[1, 6]] = [0.25 + 0.01 * k, -0.25]
        q[[3, 8]] = 0.17
        trainer.plant.SetPositions(pctx, trainer.permutation.T @ q)
        t0 = time.perf_counter()
        lap.color_image.Eval(sctx)
        costs.append(time.perf_counter() - t0)
    return float(np.median(costs) * 1e3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trial-s", type=float, default=20.0, help="simulated seconds of each timed trial")
    ap.add_argument("--frames", type=int, default=30, help="frames timed per image size")
    ap.add_argument("--pairs", type=int, default=3,
                    help="alternating (without, with video) trial pairs; the medians are reported")
    args = ap.parse_args()

    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.session import (
        SUBTASKS,
        TASK,
        SessionConfig,
        expert_trials,
        run_session,
        run_trial,
        trainee_plan,
        training_scenario,
    )
    from iras_drake.view.scope import LaparoscopeConfig, VideoConfig
    from iras_drake.view.video import VideoReader, find_video

    load0 = os.getloadavg()
    out: dict = {"render_ms_per_frame": {}}
    for w, h in ((320, 240), (640, 480)):
        print(f"rendering {w} x {h} ...", file=sys.stderr, flush=True)
        out["render_ms_per_frame"][f"{w}x{h}"] = round(render_ms(w, h, args.frames), 2)

    tmp = Path(tempfile.mkdtemp(prefix="iras-view-bench-"))
    from iras_drake.conventions import models_dir

    skill = str(models_dir() / "skills" / "cholecystectomy")
    cfg = SessionConfig(out=str(tmp / "s"), skill_model=skill, report=False)
    from iras_drake.experiments.session import learn_models

    skill, rec = learn_models(cfg, expert_trials(cfg), tmp / "s")
    plan = trainee_plan(cfg, 3)
    ref = max(expert_trials(cfg), key=lambda t: t.n_frames)
    quiet = lambda m: None  # noqa: E731
    built = {}
    for label, video in (("without", False), ("with", True)):
        sc = training_scenario(cfg, skill, rec)
        sc.laparoscope = (LaparoscopeConfig(video=VideoConfig(True, 10.0, 640, 480)) if video else None)
        built[label] = build_diagram(sc)
    rtf: dict[str, list[float]] = {"without": [], "with": []}
    video_file, dur, extra = None, 0.0, []
    for k in range(args.pairs):  # alternating, so both share the machine's load of the moment
        for label in ("without", "with"):
            print(f"pair {k + 1}/{args.pairs}: training loop {label} video, {args.trial_s:.0f} s ...",
                  file=sys.stderr, flush=True)
            meta = TrialMeta(subject=cfg.trainee, skill_level="trainee", task=TASK, trial_number=3,
                             rate_hz=42.0, subtask_names=SUBTASKS, extra={"phase": "practice"})
            path = tmp / f"practice_{label}_{k}.h5"
            fig = run_trial(built[label], "practice", plan, path, meta, ref, quiet, args.trial_s)
            rtf[label].append(fig["rtf"])
            if label == "with":
                video_file, dur = find_video(path), fig["duration_s"]
                extra.append({"loop_ms_per_frame": round(fig.get("video_frame_ms", float("nan")), 3),
                              "finish_wait_s": round(fig.get("video_finish_s", float("nan")), 2),
                              "render_ms_per_frame": round(1e3 * built[label].parts.laparoscope.video
                                                           .render_cost_s, 1),
                              "load": [round(x, 2) for x in os.getloadavg()]})
    built["with"].parts.laparoscope.video.close()
    out["rtf_session_with_video"] = round(float(np.median(rtf["with"])), 3)
    out["rtf_session_without_video"] = round(float(np.median(rtf["without"])), 3)
    print(json.dumps({"timed": "run_trial's wall: Simulator.Initialize to AdvanceTo(trial end) and the trial "
                               "recorder's close; not the render process's start (before) nor its "
                               "finishing the video file (after)",
                      "rtf_with": [round(x, 3) for x in rtf["with"]],
                      "rtf_without": [round(x, 3) for x in rtf["without"]],
                      "ratio_with_over_without_by_pair": [round(a / b, 3) for a, b in
                                                          zip(rtf["with"], rtf["without"], strict=True)],
                      "video": extra}), file=sys.stderr, flush=True)

    # the session replay from the default camera, in headless Chromium
    print("short session with Meshcat for the replay ...", file=sys.stderr, flush=True)
    scen = tmp / "scenario.yaml"
    from iras_drake.scenario import scenarios_dir

    scen.write_text((scenarios_dir() / "training_session.yaml").read_text())
    rcfg = dataclasses.replace(cfg, out=str(tmp / "replay"), familiarisation=0, cycles=1, tests=0,
                               max_trial_s=3.0, meshcat=True, scenario=str(scen))
    from iras_drake.diagram.visualizer import local_meshcat

    res = run_session(rcfg, progress=quiet, meshcat=local_meshcat())
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_view_replay import organ_fraction_of_screenshot

    out["organ_pixel_fraction"] = round(organ_fraction_of_screenshot(Path(res.figures["replay_html"]),
                                                                     tmp / "shot.png"), 4)
    r = VideoReader(video_file)
    out["video_frames_expected"] = int(round(dur * 10.0))
    out["video_frames_read"] = r.n_frames
    print(json.dumps({"loadavg_before": load0, "loadavg_after": os.getloadavg()}), file=sys.stderr)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
