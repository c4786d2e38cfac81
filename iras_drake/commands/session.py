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
--scenario. The thesis used 5 cycles and 10 tests; the defaults are shorter.

With --trainee NAME the session is part of that trainee's record (--db URL, $IRAS_DB, or
OUT/records.sqlite with OUT = --out or iras_out): a new name is added, the recorded trial files
are checked against their checksums, the proficiency rules (--rules YAML; docs/architecture.md,
"Trainee records") choose the exercise and guidance level -- and with it the phases -- and the
trials, metrics and scores are recorded; an unfinished session of the trainee is resumed."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--out", default=None, help="session folder (default: iras_out/session; with --trainee "
                   "the output root, default iras_out)")
    p.add_argument("--config", type=Path, help="a session YAML (SessionConfig fields); flags override it")
    p.add_argument("--trainee", help="trainee's pseudonym: continue their record (default: a standalone "
                   "session of 'trainee')")
    p.add_argument("--db", help="records database URL for --trainee (default: $IRAS_DB or "
                   "OUT/records.sqlite)")
    p.add_argument("--rules", help="proficiency rules YAML for --trainee (default: the documented rules)")
    p.add_argument("--trainee-skill", type=float, help="simulated trainee's skill, 0..1 (default: 0.5)")
    p.add_argument("--seed", type=int, help="seed of the simulated trainee (default: 7)")
    p.add_argument("--familiarisation", type=int, help="familiarisation trials (default: 1)")
    p.add_argument("--cycles", type=int, help="guided replay + practice cycles (default: 1; thesis 5)")
    p.add_argument("--tests", type=int, help="tests without guidance (default: 1; thesis 10)")
    p.add_argument("--expert-dataset", help="dataset folder with the expert's recorded trials")
    p.add_argument("--expert-subject", help="the expert's subject name in that dataset (default: expert)")
    p.add_argument("--trainee-dataset", help="dataset folder with the trainee's own recordings as plans")
    p.add_argument("--skill-model", help="a skill model folder (iras learn) instead of learning one")
    p.add_argument("--recognizer", help="a saved recogniser instead of training one: a stacked-HMM "
                   "folder, or a causal segmental model (.npz) with mode.estimator.kind segmental")
    p.add_argument("--scenario", help="a training scenario YAML (default: diagrams/training_session.yaml)")
    p.add_argument("--meshcat", action="store_true", help="show the trials in Meshcat and write replay.html")
    p.add_argument("--video", action="store_true",
                   help="record the laparoscope's video beside every trial (<trial>.mp4, 10 Hz, 640 x 480)")
    p.add_argument("--host", default=None,
                   help="Meshcat host (default 127.0.0.1; another host is reachable from other machines)")
    p.add_argument("--stop-after", type=int, default=None, help="stop after this many trials (resume later)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def session_config(args: argparse.Namespace):
    """The session's config: the ``--config`` file (or the defaults) with every option given on
    the command line on top. ``0`` is a value (``--familiarisation 0``); only an absent option
    (None) or an unset flag (False) leaves the file's value."""
    import dataclasses

    from iras_drake.config import from_dict, to_dict
    from iras_drake.experiments.session import SessionConfig, load_session_config

    base = load_session_config(args.config) if args.config else SessionConfig()
    over = {f.name: v for f in dataclasses.fields(SessionConfig)
            if (v := getattr(args, f.name, None)) is not None and v is not False}
    over["out"] = args.out or "iras_out/session"
    over.pop("trainee", None)
    return from_dict(SessionConfig, {**to_dict(base), **over})


def run(args: argparse.Namespace) -> int:
    from iras_drake.experiments.session import run_session

    cfg = session_config(args)
    if args.trainee:
        return _run_trainee(args, cfg)
    meshcat = None
    if cfg.meshcat:
        from iras_drake.diagram.visualizer import local_meshcat

        meshcat = local_meshcat(host=args.host)
    result = run_session(cfg, stop_after=args.stop_after, meshcat=meshcat)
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
    for phase, dev in figs.get("deviation_mm", {}).items():
        print(f"  mean tip deviation from the expert model, {phase}: {dev:.1f} mm")
    if "max_cue_force_n" in figs:
        print(f"  largest cue force: {figs['max_cue_force_n']:.2f} N")
    if figs.get("report"):
        print(f"report: {figs['report']}")
    print(f"trials: {Path(cfg.out) / 'trials'}", file=sys.stderr)
    return 0


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _run_trainee(args: argparse.Namespace, cfg) -> int:
    """``--trainee NAME``: the session the trainee's record calls for (iras_drake.records.training)."""
    from iras_drake.experiments.session import expert_trials, run_session
    from iras_drake.records import load_rules, open_store
    from iras_drake.records.training import run_for_trainee

    fixed = [f"--{n.replace('_', '-')}" for n in ("familiarisation", "cycles", "tests")
             if getattr(args, n, None) is not None]
    if fixed:
        from iras_drake.errors import ConfigError

        raise ConfigError("with --trainee the proficiency rules choose the phases; set them in --rules",
                          field=fixed[0], value=getattr(args, fixed[0][2:].replace("-", "_")))
    rules = load_rules(args.rules)
    root = args.out or "iras_out"
    store = open_store(args.db, root=root)
    try:
        ts, cfg, result, st = run_for_trainee(cfg, args.trainee, store, rules,
                                              lambda c, n: run_session(c, stop_after=n), expert_trials, root,
                                              stop_after=args.stop_after, log=_say)
    finally:
        store.close()
    if st is None:
        print(f"stopped after {len(result.trials)} of {len(cfg.curriculum())} trials; run the same command "
              f"again to resume ({cfg.out})")
        return 0
    figs = dict(result.figures, trainee=args.trainee, exercise=ts.plan.exercise, level=ts.plan.level,
                proficiency={s.exercise: s.status for s in st})
    if args.json:
        print(json.dumps(figs, default=str))
        return 0
    print(f"session of {args.trainee}: {ts.plan.level.replace('_', ' ')} on {ts.plan.exercise}, "
          f"{figs.get('trials', 0)} trials")
    for s in st:
        print(f"  {s.exercise:<16} {s.status:<12} next level {s.level.replace('_', ' ')} "
              f"({s.consecutive_passes} consecutive passed tests of {s.tests})")
    if figs.get("report"):
        print(f"report: {figs['report']}")
    return 0
