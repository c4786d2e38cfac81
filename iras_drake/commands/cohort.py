"""``iras cohort``: whole training sessions of N simulated trainees, in parallel on Dask."""

from __future__ import annotations

import argparse
import json

NAME = "cohort"
HELP = "run the training sessions of N simulated trainees in parallel (Dask): one dataset, one report"
DESCRIPTION = """\
Runs the training session of thesis 6.1.2 (see `iras session`) for N synthetic trainees of skills
drawn from [--skill-min, --skill-max] by --seed, one Dask task per trainee. By default a Dask
LocalCluster of --workers processes (one thread each) on loopback (127.0.0.1), its dashboard off
(--dashboard: on, on loopback); --scheduler tcp://HOST:PORT uses a running cluster instead (its
workers need this package); --workers 0 runs every session in this process. Each worker builds
its own Diagram once and runs all its sessions on it (a fresh Context per trial); only this
process writes: OUT/dataset (every trial), OUT/cohort.json (the
sessions done) and OUT/report (the tests of all trainees against the expert). A worker that dies
has its session rerun elsewhere; nothing is recorded twice. Run the same command again to resume
a stopped cohort."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--trainees", type=int, required=True, help="number of simulated trainees (sessions)")
    p.add_argument("--out", default="iras_out/cohort", help="cohort folder (default: %(default)s)")
    p.add_argument("--workers", type=int, default=2,
                   help="LocalCluster worker processes; 0 = in this process (default: %(default)s)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--dashboard", action="store_true", help="serve the LocalCluster's dashboard on loopback")
    p.add_argument("--seed", type=int, default=0, help="seed of the trainees' skills and plans (default: 0)")
    p.add_argument("--skill-min", type=float, default=0.1, help="lowest trainee skill, 0..1 (default: 0.1)")
    p.add_argument("--skill-max", type=float, default=0.9, help="highest trainee skill, 0..1 (default: 0.9)")
    p.add_argument("--familiarisation", type=int, default=0, help="familiarisation trials (default 0)")
    p.add_argument("--cycles", type=int, default=1, help="guided + practice cycles per session (default 1)")
    p.add_argument("--tests", type=int, default=1, help="tests per session (default 1)")
    p.add_argument("--max-trial-s", type=float, default=0.0,
                   help="cut every trial to this many seconds (0: whole trials; use --no-report with it)")
    p.add_argument("--skill-model", default="", help="skill model folder (default: the shipped expert model)")
    p.add_argument("--recognizer", default="", help="stacked-HMM recogniser (default: the shipped one)")
    p.add_argument("--no-report", action="store_true", help="skip the evaluation report")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def run(args: argparse.Namespace) -> int:
    from iras_drake.errors import ConfigError
    from iras_drake.experiments.cohort import CohortConfig, run_cohort

    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise ConfigError("not a Dask scheduler address (tcp://HOST:PORT)", field="--scheduler",
                          value=args.scheduler)
    cfg = CohortConfig(out=args.out, trainees=args.trainees, seed=args.seed, skill_min=args.skill_min,
                       skill_max=args.skill_max, familiarisation=args.familiarisation, cycles=args.cycles,
                       tests=args.tests, max_trial_s=args.max_trial_s, skill_model=args.skill_model,
                       recognizer=args.recognizer, report=not args.no_report)
    result = run_cohort(cfg, workers=args.workers, scheduler=args.scheduler, dashboard=args.dashboard)
    figs = result.figures
    if args.json:
        print(json.dumps(figs))
        return 0
    rate = (f" ({figs['sessions_per_hour']:.0f} sessions/h once the workers were up)"
            if figs["sessions_per_hour"] else "")
    print(f"cohort of {cfg.trainees} trainees: {figs['sessions_run']} sessions in {figs['wall_s']:.0f} s"
          f"{rate}, {figs['trials']} trials in {result.dataset}")
    if result.report is not None:
        print(f"report: {result.report}")
    return 0
