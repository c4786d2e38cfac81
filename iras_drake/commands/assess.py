"""``iras assess TRIAL``: the basic assessment of a recorded (or simulated) operation."""

from __future__ import annotations

import argparse
import json

NAME = "assess"
HELP = "print the basic assessment of a trial: time, tool-tip velocity and path per tool, bleeding"
DESCRIPTION = (
    "Basic assessment after a simulated operation (thesis 3.1): time spent (s), per instrument "
    "the time held (s), path length (mm) and mean tool-tip speed (mm/s), the same per arm, the "
    "number of bleeding sites and of perfusions, clips deployed, whether the cystic duct was "
    "divided between clips, and cautery in/outside the dissection zone. TRIAL is a trial file "
    "(HDF5, as recorded by the project). With --json: one JSON object in SI units (s, m, m/s)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument("trial", metavar="TRIAL", help="trial file (.h5)")
    parser.add_argument("--json", action="store_true", help="print one JSON object (SI units)")


def run(args: argparse.Namespace) -> int:
    """Load the trial, assess it, print."""
    import sys

    from iras_drake.data.format import load_trial
    from iras_drake.evaluation.assessment import assess, format_assessment

    trial = load_trial(args.trial)
    complete = bool(trial.meta.extra.get("complete", True))
    a = assess(trial)
    if args.json:
        a = {"trial": str(args.trial), "subject": trial.meta.subject,
             "trial_number": trial.meta.trial_number, "complete": complete, **a}
        print(json.dumps(a))
    else:
        m = trial.meta
        print(format_assessment(a, f"{args.trial} ({m.subject}, {m.task} #{m.trial_number})"))
    if not complete:  # a recording that was never closed (killed): say so, on stderr
        print(f"warning: {args.trial}: the recording is incomplete (never closed); "
              f"{trial.n_frames} flushed frames assessed", file=sys.stderr)
    return 0
