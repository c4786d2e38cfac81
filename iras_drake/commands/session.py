"""``iras session``: one trainee's training session (thesis 6.1.2) on the training Diagram."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "session"
HELP = "run (or resume) a training session: familiarisation, guided replay, cued practice, tests, report"
DESCRIPTION = """\
The curriculum of thesis 6.1.2 for one trainee, on one Drake Diagram with both controllers:
familiarisation (the trainee operates the trainer freely on the virtual patient), then CYCLES times
a guided replay of the expert's learned model (complete guidance: the robot moves the trainee's
hands) and a practice run with intention-aware haptic cues (the online stacked-HMM estimator picks
the subtask whose model gives the cue), then TESTS runs without guidance, then the evaluation
report of the tests against the expert (HTML). Every trial is recorded (HDF5) to OUT/trials; the
progress is saved after each trial in OUT/session.json, so a stopped session (Ctrl-C or
--stop-after) resumes where it stopped when run again with the same settings.

With no files, the expert is the built-in synthetic expert and the trainee a synthetic surgeon of
--trainee-skill (0 novice .. 1 expert); the models are learned from the expert first. Replace any
default with your own: --expert-dataset, --trainee-dataset, --skill-model, --recognizer,
--scenario. The thesis used 5 cycles and 10 tests; the defaults are shorter."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--out", default="iras_out/session", help="session folder (default: %(default)s)")
    p.add_argument("--config", type=Path, help="a session YAML (SessionConfig fields); flags override it")
    p.add_argument("--trainee", help="trainee's subject name (default: trainee)")
    p.add_argument("--trainee-skill", type=float, help="simulated trainee's skill, 0..1 (default: 0.5)")
    p.add_argument("--seed", type=int, help="seed of the simulated trainee (default: 7)")
    p.add_argument("--familiarisation", type=int, help="familiarisation trials (default: 1)")
    p.add_argument("--cycles", type=int, help="guided replay + practice cycles (default: 1; thesis 5)")
    p.add_argument("--tests", type=int, help="tests without guidance (default: 1; thesis 10)")
    p.add_argument("--expert-dataset", help="dataset folder with the expert's recorded trials")
    p.add_argument("--expert-subject", help="the expert's subject name in that dataset (default: expert)")
    p.add_argument("--trainee-dataset", help="dataset folder with the trainee's own recordings as plans")
    p.add_argument("--skill-model", help="a skill model folder (iras learn) instead of learning one")
    p.add_argument("--recognizer", help="a stacked-HMM folder instead of training one")
    p.add_argument("--scenario", help="a training scenario YAML (default: diagrams/training_session.yaml)")
    p.add_argument("--meshcat", action="store_true", help="show the trials in Meshcat and write replay.html")
    p.add_argument("--stop-after", type=int, default=None, help="stop after this many trials (resume later)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from iras_drake.config import from_dict, to_dict
    from iras_drake.session import SessionConfig, load_session_config, run_session

    base = load_session_config(args.config) if args.config else SessionConfig()
    over = {f.name: getattr(args, f.name) for f in dataclasses.fields(SessionConfig)
            if getattr(args, f.name, None) not in (None, False)}
    over["out"] = args.out
    cfg = from_dict(SessionConfig, {**to_dict(base), **over})
    result = run_session(cfg, stop_after=args.stop_after)
    if args.stop_after is not None and len(result.trials) < len(cfg.curriculum()):
        print(f"stopped after {len(result.trials)} of {len(cfg.curriculum())} trials; run the same "
              f"command without --stop-after to resume ({Path(cfg.out) / 'session.json'})")
        return 0
    figs = result.figures
    if args.json:
        print(json.dumps(figs))
        return 0
    print(f"session of {cfg.trainee} (skill {cfg.trainee_skill}): {figs['trials']} trials in "
          f"{figs['session_s']:.0f} s")
    for phase, dev in figs["deviation_mm"].items():
        print(f"  mean tip deviation from the expert model, {phase}: {dev:.1f} mm")
    print(f"  largest cue force: {figs['max_cue_force_n']:.2f} N")
    print(f"report: {figs['report']}")
    print(f"trials: {Path(cfg.out) / 'trials'}", file=sys.stderr)
    return 0
