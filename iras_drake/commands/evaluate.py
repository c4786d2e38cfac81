"""``iras evaluate``: score trials against expert HMMs, beside duration, and write the report."""

from __future__ import annotations

import argparse

from iras_drake.conventions import output_dir

NAME = "evaluate"
HELP = "score trials against expert HMMs and a composite skill score, beside duration; HTML report"
DESCRIPTION = """\
Objective skill evaluation (thesis 6.1; docs/architecture.md, Evaluation). Expert HMMs from one or
several expert subjects, one model per subtask, per gesture or for the whole trial (--labels);
every scored user is left out of every model it is scored with (--symmetric: every trial meets a
model of the same number of experts). Scores: eq 6.1 per-frame log-likelihood (with and without
orientation), Megali's S_m (eq 2.26), a composite of motion metrics and the expert likelihood
(directions fixed from the literature, weights shrunk towards equal, leave-one-user-out), and the
baselines duration and path length alone. Named comparisons (expert vs novice, expert vs
intermediate, intermediate vs novice, and explicit groups) with AUCs and bootstrap intervals by
subject, Welch tests, effect sizes; --plan-power P adds the trainees per group needed.

Sources: a DATASET folder (index.json) or a JIGSAWS task folder, --builtin (synthetic expert and
twelve trainees in random groups A/B), or --study (simulated study of 6.1.2; its training effect is
a documented MODEL). Writes DIR/index.html, DIR/evaluation.json, a PNG and the expert models.
--json prints the figures as one JSON object on stdout.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument(
        "dataset", nargs="?", help="dataset or JIGSAWS task folder (omit with --builtin/--study)"
    )
    parser.add_argument(
        "--expert",
        default=None,
        help="the one expert subject (default: a subject named 'expert', else every subject declared expert)",
    )
    parser.add_argument("--expert-subjects", default=None, help="comma-separated expert subjects, e.g. D,E")
    parser.add_argument(
        "--labels",
        choices=["auto", "subtask", "primitive", "none"],
        default="auto",
        help="label layer of the expert models (default: subtasks, else gestures, else none)",
    )
    parser.add_argument(
        "--symmetric",
        action="store_true",
        help="score every trial against models of the same number of experts",
    )
    parser.add_argument(
        "--out", default=str(output_dir("evaluate")), help="output folder (default: %(default)s)"
    )
    parser.add_argument("--builtin", action="store_true", help="use the built-in synthetic cohorts, no files")
    parser.add_argument(
        "--study", action="store_true", help="simulate the technical-evaluation study (6.1.2)"
    )
    parser.add_argument("--study-config", help="YAML StudyConfig for --study (strict keys)")
    parser.add_argument(
        "--record", help="with --study: also record the simulated trials into this dataset folder"
    )
    parser.add_argument("--groups", help="YAML mapping subject -> group (default: meta.extra['group'])")
    parser.add_argument(
        "--states",
        type=int,
        default=None,
        help="HMM states per unit (default: chosen by cross-validation among 2-4)",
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
        help="no_identity: skip the score with absolute orientation (default: both)",
    )
    parser.add_argument(
        "--all-sessions",
        action="store_true",
        help="score practice trials too (default: only trials marked as tests, when marked)",
    )
    parser.add_argument(
        "--plan-power",
        type=float,
        default=None,
        help="report the trainees per group needed for this power (e.g. 0.8; --study: 0.8 by default)",
    )
    parser.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    parser.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (group split, sampling, bootstrap)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run the evaluation; returns the exit code."""
    import json
    import sys
    from pathlib import Path

    from iras_drake.errors import ConfigError
    from iras_drake.evaluation.run import load_source, parse_subjects, run_evaluation, summary_lines
    from iras_drake.evaluation.skill import SkillConfig
    from iras_drake.evaluation.skill_report import _jsonable
    from iras_drake.progress import stages

    if args.states is not None and args.states < 1:
        raise ConfigError("must be >= 1", field="--states", value=args.states)
    overrides = {
        k: v
        for k, v in (
            ("n_states", args.states),
            ("decimate", args.decimate),
            ("megali_samples", args.megali_samples),
        )
        if v is not None
    }
    source = load_source(
        args.dataset,
        args.builtin,
        args.study,
        args.study_config,
        args.record,
        args.groups,
        args.expert,
        parse_subjects(args.expert_subjects),
        args.all_sessions,
        args.seed,
        overrides,
    )
    cfg = SkillConfig(
        tuple(source.experts),
        args.labels,
        args.symmetric,
        source.model,
        args.features != "no_identity",
        args.bootstrap,
        plan_power=args.plan_power if args.plan_power is not None else (0.8 if args.study else None),
        alpha=args.alpha,
        seed=args.seed,
    )
    ev, path = run_evaluation(source, cfg, Path(args.out), stages("evaluate"))
    if args.json:
        print(json.dumps(_jsonable(ev.to_json())))
    else:
        print(f"report: {path}")
        print("\n".join(summary_lines(ev)))
    sys.stdout.flush()
    return 0
