"""``iras recognition-study``: the configuration studies of thesis 5.3.2, one per invocation."""

from __future__ import annotations

import argparse

from iras_drake.conventions import output_dir
from iras_drake.errors import ConfigError

NAME = "recognition-study"
HELP = "run one intention-recognition study of thesis 5.3.2 (table + plot)"
DESCRIPTION = (
    "Run one configuration study of the stacked HMM (thesis chapter 5) on the synthetic "
    "twelve-subject cholecystectomy cohort (120 trials; --train of them for training, the rest for "
    "testing, drawn at random with --seed). Studies: n_hmms (Fig 5-6), components (Tables 5-1, 5-2), "
    "states (Tables 5-3, 5-4), subtask_grid (Figs 5-9, 5-10, 5-13, 5-14: states 3-17 x components "
    "3-9), window (Figs 5-11, 5-15: 100-600 frames). Rates are mean +- std over test trials, in %. "
    "Configurations run in parallel with joblib (--n-jobs) or on a Dask cluster (--scheduler "
    "tcp://host:port). Writes <out>/<study>_<domain>[_k<n>].csv, .json and .png; progress on stderr. "
    "--dataset DIR runs the study on that dataset's trials instead (an iras dataset or a JIGSAWS-layout "
    "folder; the split is of whole trials); the subtask studies need subtask labels in it."
)


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options."""
    p.add_argument("study", choices=["n_hmms", "components", "states", "subtask_grid", "window"],
                   help="which study to run")
    p.add_argument("--domain", choices=["spatial", "frequency"], default="spatial",
                   help="observation features: spatial (eq 5.4) or PSD (eq 5.5) (default spatial)")
    p.add_argument("--n-hmms", type=int, default=8,
                   help="primitive HMMs per arm feeding the subtask layer (subtask_grid, window; default 8)")
    p.add_argument("--train", type=int, default=60, help="training trials (default 60 of 120)")
    p.add_argument("--max-trials", type=int, default=0,
                   help="use only the first N trials (0: all; for quick runs)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and the fits (default 0)")
    p.add_argument("--values", type=_ints, default=[], help="swept values, e.g. 2,4,8 (default: the thesis')")
    p.add_argument("--states", type=_ints, default=[], help="subtask_grid states (default 3..17)")
    p.add_argument("--mix", type=_ints, default=[], help="subtask_grid Gaussian components (default 3..9)")
    p.add_argument("--subtask-states", type=int, default=7,
                   help="subtask HMM states (window study; default 7)")
    p.add_argument("--subtask-mix", type=int, default=3,
                   help="subtask HMM components (window study; default 3)")
    p.add_argument("--stride", type=int, default=12, help="frames between subtask-layer samples (default 12)")
    p.add_argument("--n-iter", type=int, default=10, help="EM iterations cap per HMM (default 10)")
    p.add_argument("--n-jobs", type=int, default=2, help="local parallel workers (joblib; default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address: run the sweep on that cluster")
    p.add_argument("--out", default=str(output_dir("recognition_study")),
                   help="output folder (default %(default)s)")
    p.add_argument("--dataset", default=None,
                   help="dataset or JIGSAWS-layout folder to study instead of the built-in cohort")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def run(args: argparse.Namespace) -> int:
    """Run the study, write table + plot, print the table (rates in %)."""
    import csv
    import json
    from dataclasses import replace
    from pathlib import Path

    from iras_drake.data.synthetic import cohort
    from iras_drake.recognition.stacked import RecognitionConfig, StackedHMM
    from iras_drake.recognition.study import plot_study, run_study, split_trials

    if args.n_jobs < 1:
        raise ConfigError(f"--n-jobs = {args.n_jobs}: must be >= 1")
    base = RecognitionConfig(domain=args.domain, n_primitives=args.n_hmms, subtask_stride=args.stride,
                             subtask_states=args.subtask_states, subtask_mix=args.subtask_mix,
                             n_iter=args.n_iter, seed=args.seed)
    if args.dataset is not None:
        from iras_drake.errors import DatasetError
        from iras_drake.recognition.protocol import load_source

        trials, _ = load_source(args.dataset)
        if args.study in ("subtask_grid", "window"):
            lacking = [t for t in trials if t.subtask is None]
            if lacking:
                raise DatasetError(f"the {args.study} study needs subtask labels; {len(lacking)} of "
                                   f"{len(trials)} trials have none", file=args.dataset,
                                   field="--labels", value="subtask")
        if len(trials) <= args.train:
            args.train = max(1, len(trials) // 2)
    else:
        trials = cohort("cholecystectomy_trainees")
    if args.max_trials:
        trials = trials[: args.max_trials]
    train, test = split_trials(trials, args.train, args.seed)
    prep = StackedHMM(base)
    train, test = prep.prepare(train), prep.prepare(test)
    rows = run_study(args.study, train, test, base if args.study != "n_hmms" else replace(base),
                     n_jobs=args.n_jobs, scheduler=args.scheduler, grid_states=args.states,
                     grid_mix=args.mix, values=args.values)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{args.study}_{args.domain}"
    if args.study in ("subtask_grid", "window"):
        stem += f"_k{args.n_hmms}"
    keys = list(rows[0])
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    meta = {"study": args.study, "domain": args.domain, "n_hmms": args.n_hmms, "n_train": len(train),
            "n_test": len(test), "seed": args.seed, "units": "rates are fractions (0-1)", "rows": rows}
    (out / f"{stem}.json").write_text(json.dumps(meta, indent=1))
    plot_study(args.study, rows, out / f"{stem}.png", title=f"{args.study} ({args.domain})")
    if args.json:
        print(json.dumps(meta))
        return 0
    print(f"{args.study} ({args.domain}), {len(train)} train / {len(test)} test trials; rates in %")
    for r in rows:
        cells = []
        for k, v in r.items():
            if k.endswith("_mean") or k == "mean":
                sk = k[:-5] + "_std" if k != "mean" else "std"
                cells.append(f"{k[:-5] or 'rate'} {100 * v:.1f} +- {100 * r[sk]:.1f}")
            elif not (k.endswith("_std") or k == "std"):
                cells.append(f"{k}={v}")
        print("  " + ", ".join(cells))
    print(f"wrote {out / (stem + '.csv')}, .json, .png")
    return 0
