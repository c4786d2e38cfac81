"""``iras recognize``: train the stacked HMM on the synthetic cohort, save it, report the rates."""

from __future__ import annotations

import argparse

NAME = "recognize"
HELP = "train the stacked-HMM intention recogniser (thesis ch. 5), save it, print test rates"
DESCRIPTION = (
    "Train the two-layer stacked HMM (primitive layer per arm, subtask layer on O_sub = {P_L, -P_R}, "
    "eq 5.6) on --train trials of the synthetic twelve-subject cholecystectomy cohort (random split "
    "with --seed), save it as <out>.json + <out>.npz (arrays + JSON, versioned, no pickle), and "
    "print the recognition rates on the other trials (mean +- std over test trials, %) and any "
    "fit problems (non-converged HMMs, floored covariances). Progress on stderr."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options."""
    p.add_argument("--out", default="results/recognition/model", help="model path stem (default %(default)s)")
    p.add_argument("--domain", choices=["spatial", "frequency"], default="spatial",
                   help="observation features (default spatial)")
    p.add_argument("--n-hmms", type=int, default=8, help="primitive HMMs per arm (default 8)")
    p.add_argument("--subtask-states", type=int, default=7, help="states per subtask HMM (default 7)")
    p.add_argument("--subtask-mix", type=int, default=3, help="Gaussian components per state (default 3)")
    p.add_argument("--window", type=int, default=600, help="subtask window, frames (default 600)")
    p.add_argument("--train", type=int, default=60, help="training trials (default 60 of 120)")
    p.add_argument("--max-trials", type=int, default=0, help="use only the first N trials (0: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and the fits (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Fit, save, score."""
    import json

    from iras_drake.data.synthetic import cohort
    from iras_drake.recognition.stacked import RecognitionConfig, StackedHMM
    from iras_drake.recognition.study import Progress, split_trials

    cfg = RecognitionConfig(domain=args.domain, n_primitives=args.n_hmms, subtask_states=args.subtask_states,
                            subtask_mix=args.subtask_mix, subtask_window=args.window, seed=args.seed)
    trials = cohort("cholecystectomy_trainees")
    if args.max_trials:
        trials = trials[: args.max_trials]
    train, test = split_trials(trials, args.train, args.seed)
    model = StackedHMM(cfg)
    bar = Progress(2 * args.n_hmms + len(trials[0].meta.subtask_names), "fitting HMMs")
    model.fit(train, progress=bar)
    path = model.save(args.out)
    s = model.score(test)
    out = {"model": str(path), "n_train": len(train), "n_test": len(test),
           "primitive_rate": s["primitive_rate"], "subtask_rate": s.get("subtask_rate"),
           "fit_problems": model.fit_problems()}
    if args.json:
        print(json.dumps(out))
        return 0
    pr = s["primitive_rate"]
    print(f"saved {path} (+ .npz); {len(train)} train / {len(test)} test trials")
    print(f"primitive rate: left {100 * pr['left']['mean']:.1f} +- {100 * pr['left']['std']:.1f} %, "
          f"right {100 * pr['right']['mean']:.1f} +- {100 * pr['right']['std']:.1f} %")
    if "subtask_rate" in s:
        st = s["subtask_rate"]
        print(f"subtask rate ({args.window}-frame window): {100 * st['mean']:.1f} +- {100 * st['std']:.1f} %")
    for p in out["fit_problems"]:
        print(f"  note: {p}")
    return 0
