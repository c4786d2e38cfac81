"""``iras evaluate``: score trainees against an expert's HMMs and write the evaluation report."""

from __future__ import annotations

import argparse

NAME = "evaluate"
HELP = "score trainees against the expert's subtask HMMs (thesis ch. 6) and write an HTML report"
DESCRIPTION = """\
Objective skill evaluation of thesis 6.1. One Gaussian HMM per subtask (full transition, K-means
initialisation, EM, number of states by cross-validation unless --states) is trained on the expert
subject's trials; every other subject's trials are scored by log P(O | lambda) per subtask (raw, per
frame, and Megali-normalised, eq 2.24-2.26) with the observation features of eq 6.1, both with all
features and with the identity-bearing (orientation) features removed. Trial duration alone is
reported beside every score as a baseline. Motion metrics (task time s, path length mm, tip speed
mm/s, economy of motion mm, idle time s, jerk, bleeding events) per group with Welch t-tests.

Sources of trials: a DATASET folder (iras_drake.data.dataset), --builtin (the synthetic expert and
twelve trainees, split at random into groups A and B), or --study (simulate the technical-evaluation
study of 6.1.2: the training effect is a documented MODEL, see iras_drake/evaluation/study.py).

Writes DIR/index.html, DIR/evaluation.json, PNG plots and DIR/expert_model_*.json (JSON, no pickle).
--json prints the figures as one JSON object on stdout; progress goes to stderr.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument(
        "dataset", nargs="?", help="dataset folder of trial files (omit with --builtin/--study)"
    )
    parser.add_argument(
        "--expert", default="expert", help="subject whose trials train the expert model (default: expert)"
    )
    parser.add_argument(
        "--out", default="evaluation_report", help="output folder (default: evaluation_report)"
    )
    parser.add_argument("--builtin", action="store_true", help="use the built-in synthetic cohorts, no files")
    parser.add_argument(
        "--study",
        action="store_true",
        help="simulate the technical-evaluation study (6.1.2) and evaluate its tests",
    )
    parser.add_argument("--study-config", help="YAML StudyConfig for --study (strict keys)")
    parser.add_argument(
        "--record", help="with --study: also record the simulated trials into this dataset folder"
    )
    parser.add_argument(
        "--groups", help="YAML mapping subject -> group (default: meta.extra['group'], else the skill level)"
    )
    parser.add_argument(
        "--states",
        type=int,
        default=None,
        help="HMM states per subtask (default: chosen by cross-validation among 2-4)",
    )
    parser.add_argument(
        "--decimate", type=int, default=None, help="keep every k-th frame for the HMMs (default 4)"
    )
    parser.add_argument(
        "--megali-samples",
        type=int,
        default=None,
        help="sequences drawn from each expert HMM for eq 2.25-2.26 (default 5; 0 = off)",
    )
    parser.add_argument(
        "--features",
        choices=["both", "eq6.1", "no_identity"],
        default="both",
        help="HMM feature sets to score with (default both)",
    )
    parser.add_argument(
        "--all-sessions",
        action="store_true",
        help="score practice trials too (default: only trials marked as tests, when marked)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (group split, sampling)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def _groups_for(trials, args) -> dict[str, str]:
    import numpy as np

    from iras_drake.evaluation.rating import load_groups

    subjects = sorted({t.meta.subject for t in trials})
    if args.groups:
        g = load_groups(args.groups)
        missing = [s for s in subjects if s not in g]
        if missing:
            raise ValueError(f"--groups {args.groups}: subject(s) {missing} have no group")
        return g
    out = {}
    for t in trials:
        grp = (t.meta.extra or {}).get("group")
        out.setdefault(t.meta.subject, str(grp) if grp is not None else None)
    if all(v is not None for v in out.values()):
        return out
    if args.builtin:
        rng = np.random.default_rng(args.seed)
        order = rng.permutation(len(subjects))
        return {subjects[j]: ("A" if r < len(subjects) // 2 else "B") for r, j in enumerate(order)}
    return {t.meta.subject: str(t.meta.skill_level) for t in trials}


def run(args: argparse.Namespace) -> int:
    """Run the evaluation; returns the exit code."""
    import json
    import sys
    from pathlib import Path

    from iras_drake.config import load_yaml
    from iras_drake.evaluation.expert_model import ExpertModelConfig
    from iras_drake.evaluation.pipeline import FULL, NO_IDENTITY, _progress, evaluate
    from iras_drake.evaluation.report import write_report

    sources = sum(bool(x) for x in (args.dataset, args.builtin, args.study))
    if sources != 1:
        raise ValueError("give exactly one of DATASET, --builtin or --study")
    if args.states is not None and args.states < 1:
        raise ValueError(f"--states = {args.states}: must be >= 1")
    feature_sets = (FULL, NO_IDENTITY) if args.features == "both" else (args.features,)
    overrides = {}
    if args.states is not None:
        overrides["n_states"] = args.states
    if args.decimate is not None:
        overrides["decimate"] = args.decimate
    if args.megali_samples is not None:
        overrides["megali_samples"] = args.megali_samples
    notes = []
    if args.study:
        from iras_drake.evaluation.study import StudyConfig, describe_model, simulate_recordings

        cfg = load_yaml(StudyConfig, args.study_config) if args.study_config else StudyConfig(seed=args.seed)
        if overrides:
            cfg.expert_model = ExpertModelConfig(**{**vars(cfg.expert_model), **overrides})
        data = simulate_recordings(cfg, _progress)
        if args.record:
            from iras_drake.data.dataset import Dataset

            ds = Dataset(args.record, create=True)
            for t in data.expert + data.practice + data.tests:
                ds.add(t, overwrite=True)
            _progress(f"recorded {len(ds)} trials into {args.record}")
        expert, trainees, groups, mcfg = data.expert, data.tests, data.groups, cfg.expert_model
        notes.append(describe_model(cfg))
        title = "IRAS technical evaluation (simulated study, thesis 6.1.2)"
    else:
        if args.builtin:
            from iras_drake.data.synthetic import cohort

            trials = cohort("cholecystectomy_expert") + cohort("cholecystectomy_trainees")
            notes.append(
                "Built-in synthetic cohorts (iras_drake.data.synthetic); groups A/B are a random split "
                f"of the twelve trainees (seed {args.seed})."
            )
            title = "IRAS skill evaluation (built-in synthetic cohorts)"
        else:
            from iras_drake.data.dataset import Dataset

            trials = list(Dataset(args.dataset))
            title = f"IRAS skill evaluation: {args.dataset}"
        expert = [t for t in trials if t.meta.subject == args.expert]
        if not expert:
            known = sorted({t.meta.subject for t in trials})
            raise ValueError(f"--expert = {args.expert!r}: no trials of that subject; subjects: {known}")
        trainees = [t for t in trials if t.meta.subject != args.expert]
        kinds = {(t.meta.extra or {}).get("session_kind") for t in trainees}
        if "test" in kinds and not args.all_sessions:
            trainees = [t for t in trainees if (t.meta.extra or {}).get("session_kind") == "test"]
            notes.append(
                "Only the trials recorded as test sessions are scored (as in thesis 6.1.3); "
                "--all-sessions scores practice trials too."
            )
        groups = _groups_for(trainees, args)
        mcfg = ExpertModelConfig(seed=args.seed, **overrides)
    ev = evaluate(expert, trainees, groups, mcfg, feature_sets, progress=_progress, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for fs, m in ev.models.items():
        m.save(out / f"expert_model_{fs}.json")
    path = write_report(ev, out, title, notes)
    _progress(f"report written to {path}")
    if args.json:
        print(json.dumps(ev.to_json(), default=float))
    else:
        sv = ev.skill_validity()
        print(f"report: {path}")
        units = {"loglik_per_frame": "nats/frame", "megali": "S_m, -", "duration_s": "s"}
        for k, row in ev.score_table().items():
            t = row.get("test")
            cells = "  ".join(f"{g}: {row[g][0]:.3f} +- {row[g][1]:.3f}" for g in ev.groups)
            label = f"{k} ({units[k.split(':')[1]]})"
            print(f"{label:40s} {cells}" + (f"  Welch p = {t['p']:.3g}" if t else ""))
        mt = ev.metric_table()
        for m in ("task_time", "path_length_left", "path_length_right"):
            scale, unit = (1.0, "s") if m == "task_time" else (1e3, "mm")
            cells = "  ".join(
                f"{g}: {mt[m][g][0] * scale:.1f} +- {mt[m][g][1] * scale:.1f}" for g in ev.groups)
            t = mt[m].get("test")
            print(f"{m + ' (' + unit + ')':40s} {cells}" + (f"  Welch p = {t['p']:.3g}" if t else ""))
        for k, v in sv.items():
            print(f"{k:28s} Spearman with true skill {v['spearman']:.3f}")
    sys.stdout.flush()
    return 0
