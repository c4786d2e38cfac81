"""Benchmark of the whole training loop (6.1.2).

- ``rtf_full_loop``: real-time factor of the training Diagram (plant, friction, sensors, both
  controllers behind the phase switch, supervisors, online intention estimator, intention-aware
  cue, patient with tissue forces and events, recorder; no visualizer) in the practice phase.
- ``guided_deviation_mm`` / ``unguided_deviation_mm``: mean tip deviation from the expert model's
  mean path of the same simulated trainee's plan practised with the intention-aware cues (practice
  phase) and without them (test phase), on the same Diagram.
- ``session_s``: wall time of ``iras session`` with its embedded defaults (a real process).

Last line: one JSON object (with ``load_average_1min``, the mean 1-minute load read around the
runs).  Usage: python benchmarks/session.py [--trial-s S] [--no-session] [--scenario YAML]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trial-s", type=float, default=60.0,
                    help="simulated seconds of each cue / no-cue practice run (default 60)")
    ap.add_argument("--trainee-skill", type=float, default=0.3, help="simulated trainee's skill (0..1)")
    ap.add_argument("--no-session", action="store_true", help="skip timing `iras session`")
    ap.add_argument("--scenario", default=None,
                    help="a training scenario YAML instead of diagrams/training_session.yaml (other rates)")
    args = ap.parse_args()

    from iras_drake.data.format import load_trial
    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.session import (
        SUBTASKS,
        TASK,
        SessionConfig,
        deviation_from_model,
        expert_trials,
        learn_models,
        run_trial,
        trainee_plan,
        training_scenario,
    )
    from iras_drake.learning.pipeline import SkillModel

    tmp = Path(tempfile.mkdtemp(prefix="iras-session-bench-"))
    cfg = SessionConfig(out=str(tmp / "s"), trainee_skill=args.trainee_skill, scenario=args.scenario or "")
    load = [os.getloadavg()[0]]
    experts = expert_trials(cfg)
    skill, rec = learn_models(cfg, experts, tmp / "s")
    built = build_diagram(training_scenario(cfg, skill, rec))
    model = SkillModel.load(skill)
    plan = trainee_plan(cfg, 3)
    dev, rtf = {}, {}
    for label, phase in (("guided", "practice"), ("unguided", "test")):
        print(f"{label}: {phase} phase, {args.trial_s:.0f} s ...", file=sys.stderr, flush=True)
        meta = TrialMeta(subject=cfg.trainee, skill_level="trainee", task=TASK, trial_number=3,
                         rate_hz=42.0, subtask_names=SUBTASKS, extra={"phase": phase})
        fig = run_trial(built, phase, plan, tmp / f"{label}.h5", meta, None,
                        lambda m: print(m, file=sys.stderr), args.trial_s)
        dev[label] = deviation_from_model(load_trial(tmp / f"{label}.h5"), model) * 1e3
        rtf[label] = fig["rtf"]
        load.append(os.getloadavg()[0])
    out = {
        "rtf_full_loop": rtf["guided"],
        "rtf_full_loop_no_cue": rtf["unguided"],
        "guided_deviation_mm": dev["guided"],
        "unguided_deviation_mm": dev["unguided"],
        "guided_below_unguided": bool(dev["guided"] < dev["unguided"]),
        "trial_s": args.trial_s,
        "trainee_skill": args.trainee_skill,
        "load_average_1min": float(np.mean(load)),
    }
    if not args.no_session:
        print("timing `iras session` (embedded defaults) ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "iras_drake.cli", "session", "--out",
                               str(tmp / "cli_session"), "--json"], stdin=subprocess.DEVNULL,
                              capture_output=True, text=True)
        out["session_s"] = time.perf_counter() - t0
        out["session_ok"] = proc.returncode == 0
        if proc.returncode == 0:
            out["session_figures"] = json.loads(proc.stdout.strip().splitlines()[-1])
        else:
            print(proc.stderr[-3000:], file=sys.stderr)
    print(json.dumps(out, default=float))


if __name__ == "__main__":
    main()
