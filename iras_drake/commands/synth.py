"""``iras synth``: write the thesis' cohorts of synthetic demonstrations as datasets."""

from __future__ import annotations

import argparse
import json

from iras_drake.errors import ConfigError

NAME = "synth"
HELP = "write the thesis' synthetic cohorts (tissue division, clip deployment, cholecystectomy)"
DESCRIPTION = (
    "Generate synthetic surgeons' demonstrations (iras_drake.data.synthetic) and write them as a "
    "dataset folder (one HDF5 file per trial plus index.json). Cohorts: tissue_division (22 trials "
    "of subject S1, 8.3 Hz, thesis 4.2.1), clip_deployment (22 of S2 + 24 of S3, 8.3 Hz), "
    "cholecystectomy_expert (10 trials of one expert, 42 Hz, thesis 5.3.1) and "
    "cholecystectomy_trainees (12 subjects T01..T12 x 10 trials, 42 Hz, skills spread from novice "
    "to intermediate); 'all' writes every one into its own subfolder. By default the trials are "
    "the surgeon's planned motion (kinematics only, seconds for all cohorts). With --acquire each "
    "trial is acquired in simulation: the synthetic hand drives the passive trainer plant (its "
    "dynamics and friction) and the recorder records the plant -- about real time per trial, so "
    "use --limit for a quick run. Printed figures: trials, frames, total duration (s). "
    "--cohort jigsaws_like writes source recordings instead of a dataset: da Vinci-like Suturing "
    "in the JIGSAWS text layout under OUT/Suturing (30 Hz, 76 columns, 8 subjects x 5 trials, about "
    "120k frames, with the release's gaps: an empty file, a trial missing from the meta file, one "
    "without transcription; iras_drake.data.cohorts.jigsaws_like, frozen, version printed); "
    "--scale and --trials-per-subject make a smaller copy for tests; read it with iras import."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    from iras_drake.data.cohorts import LAYOUT_COHORTS
    from iras_drake.data.synthetic import COHORTS

    parser.add_argument("--cohort", default="all",
                        choices=[*COHORTS, *LAYOUT_COHORTS, "all"],
                        help="cohort to write (default all; jigsaws_like and skill_decoupled: JIGSAWS "
                             "layout, iras_drake.data.cohorts)")
    parser.add_argument("--out", required=True,
                        help="dataset folder (created; 'all' adds one subfolder per cohort)")
    parser.add_argument("--rate", type=float, default=None,
                        help="sampling rate, Hz (default: 8.3 for the learning tasks, 42 for "
                             "cholecystectomy)")
    parser.add_argument("--acquire", action="store_true",
                        help="acquire each trial through the trainer plant in simulation (slow)")
    parser.add_argument("--via", choices=["fast", "diagram"], default="fast",
                        help="with --acquire: 'fast' (plant, hand, recorder; gravity held perfectly) or "
                             "'diagram' (the project's Diagram in its passive mode; slower)")
    parser.add_argument("--limit", type=int, default=None, help="at most this many trials per cohort")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="layout cohorts: fraction of every trial's target duration (default 1)")
    parser.add_argument("--trials-per-subject", type=int, default=None,
                        help="layout cohorts: first N trials of every subject (default all)")
    parser.add_argument("--seed", type=int, default=0, help="layout cohorts: generator seed (default 0)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing trial files")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Generate and write."""
    from pathlib import Path

    from iras_drake.data.dataset import Dataset
    from iras_drake.data.synthetic import COHORTS, cohort_profiles, generate_trial
    from iras_drake.progress import bar as progress_bar

    if args.rate is not None and not args.rate > 0:
        raise ConfigError(f"--rate = {args.rate!r}: must be > 0 Hz")
    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit = {args.limit!r}: must be >= 1")
    from iras_drake.data.cohorts import LAYOUT_COHORTS

    if args.cohort in LAYOUT_COHORTS:
        return _write_layout(args)
    names = list(COHORTS) if args.cohort == "all" else [args.cohort]
    out = Path(args.out)
    summary = {}
    for name in names:
        root = out / name if args.cohort == "all" else out
        ds = Dataset(root, create=True)
        jobs = [(prof, i, task) for prof, n, task in cohort_profiles(name) for i in range(n)]
        if args.limit:
            jobs = jobs[: args.limit]
        bar = progress_bar(len(jobs), f"synth {name}", unit="trial")
        frames = 0
        dur = 0.0
        acqs: dict = {}  # one acquisition Diagram per task and hold, a fresh context per trial
        for prof, i, task in jobs:
            if args.acquire:
                path = _acquire_one(ds, task, prof, i, args.rate, args.overwrite, args.via, acqs)
                entry = ds.register(path)
                frames += entry["n_frames"]
                dur += entry["duration_s"]
            else:
                trial = generate_trial(task, prof, i, args.rate)
                ds.add(trial, overwrite=args.overwrite)
                frames += trial.n_frames
                dur += trial.duration_s
            bar.update()
        summary[name] = {"folder": str(root), "trials": len(jobs), "frames": frames, "duration_s": dur}
    if args.json:
        print(json.dumps({"cohorts": summary, "acquired": bool(args.acquire)}))
    else:
        for name, s in summary.items():
            print(f"{name}: {s['trials']} trials, {s['frames']} frames, {s['duration_s']:.1f} s "
                  f"-> {s['folder']}")
    return 0


def _write_layout(args: argparse.Namespace) -> int:
    """Write a source-layout cohort (JIGSAWS text files) and print its summary."""
    import shutil
    from pathlib import Path

    from iras_drake.data.cohorts import LAYOUT_COHORTS
    from iras_drake.errors import ConfigError

    if not 0 < args.scale <= 1:
        raise ConfigError("must be in (0, 1]", field="--scale", value=args.scale)
    if args.acquire or args.limit or args.rate:
        raise ConfigError("--acquire, --limit and --rate apply to dataset cohorts only",
                          field="--cohort", value=args.cohort)
    out = Path(args.out)
    kw = {"scale": args.scale, "seed": args.seed}
    if args.trials_per_subject is not None:
        kw["trials_per_subject"] = args.trials_per_subject
    task_dirs = [d.parent for d in out.glob("*/kinematics")] if out.is_dir() else []
    if task_dirs and not args.overwrite:
        raise ConfigError("already holds a recording layout; pass --overwrite to replace it",
                          field="--out", value=str(out))
    for d in task_dirs:  # --overwrite: no stale trial of an earlier, larger run stays behind
        shutil.rmtree(d)
    try:
        summary = LAYOUT_COHORTS[args.cohort](out, **kw)
    except ValueError as exc:
        raise ConfigError(str(exc), field="--cohort", value=args.cohort) from None
    if args.json:
        print(json.dumps({"cohorts": {args.cohort: summary}}))
    else:
        print(f"{args.cohort} ({summary['version']}): {summary['trials']} trials, {summary['frames']} "
              f"frames, {summary['duration_s']:.1f} s -> {summary['folder']}")
    return 0


def _acquire_one(ds, task, prof, i, rate, overwrite, via="fast", acqs=None):
    """One trial acquired through the plant; the plan is sampled at 100 Hz for a smooth intent."""
    from iras_drake.data.synthetic import TASKS, generate_trial
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.acquisition import acquire, acquisition_scenario
    from iras_drake.progress import stages

    plan = generate_trial(task, prof, i, 100.0)
    rate = rate or TASKS[task].rate_hz
    key = (task, via)
    built = None if acqs is None else acqs.get(key)
    if built is None:
        hold = "passive_mode" if via == "diagram" else "gravity_off"
        built = build_diagram(acquisition_scenario(rate, hold))
        if acqs is not None:
            acqs[key] = built
    path = ds.path_for(plan.meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and overwrite:
        path.unlink()
    shown = stages(f"{plan.meta.subject} #{i}")
    p = acquire(built, plan, path,
                progress=lambda t, total: shown(f"{t:.0f}/{total:.0f} s simulated", t / total))
    return p
