"""``iras recognize``: recognition on any dataset (honest protocol), or the built-in cohort's stacked HMM."""

from __future__ import annotations

import argparse

from iras_drake.conventions import output_dir

NAME = "recognize"
HELP = "train the stacked-HMM intention recogniser (thesis ch. 5), save it, print test rates"
DESCRIPTION = (
    "Train the two-layer stacked HMM (primitive layer per arm, subtask layer on O_sub = {P_L, -P_R}, "
    "eq 5.6) on --train trials of the synthetic twelve-subject cholecystectomy cohort (random split "
    "with --seed), save it as <out>.json + <out>.npz (arrays + JSON, versioned, no pickle), and "
    "print the recognition rates on the other trials (mean +- std over test trials, %) and any "
    "fit problems (non-converged HMMs, floored covariances). Progress on stderr. "
    "With --dataset DIR (an iras dataset, or a folder in the JIGSAWS layout read in memory): train "
    "and test the segmental recogniser (window posteriors + gesture grammar + duration model, "
    "iras_drake.recognition.segmental) on that dataset's own --labels with --split louo (leave one "
    "user out), loso (one supertrial out), kfold:K or random (whole trials, never frames); the "
    "configuration is chosen by cross-validation inside the training users only. Printed per fold "
    "and pooled: frame-wise accuracy over every labelled frame, segmental edit score, F1@10/25/50 "
    "(means over test trials), and the window-purity rate named as such. One decision per frame "
    "where labels are per frame, per arm where they are per arm; several tasks are reported per "
    "task. --out also saves a model trained on all the data (<out>.npz, arrays + JSON header) with "
    "the confusion matrix beside it (<out>.confusion.json); --online uses the causal variant."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options."""
    p.add_argument("--out", default=str(output_dir("recognize") / "model"),
                   help="model path stem (default %(default)s)")
    p.add_argument("--domain", choices=["spatial", "frequency"], default="spatial",
                   help="observation features (default spatial)")
    p.add_argument("--n-hmms", type=int, default=8, help="primitive HMMs per arm (default 8)")
    p.add_argument("--subtask-states", type=int, default=7, help="states per subtask HMM (default 7)")
    p.add_argument("--subtask-mix", type=int, default=3, help="Gaussian components per state (default 3)")
    p.add_argument("--window", type=int, default=600, help="subtask window, frames (default 600)")
    p.add_argument("--train", type=int, default=60, help="training trials (default 60 of 120)")
    p.add_argument("--max-trials", type=int, default=0, help="use only the first N trials (0: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and the fits (default 0)")
    p.add_argument("--dataset", default=None,
                   help="dataset folder or JIGSAWS-layout folder: recognise on its own labels")
    p.add_argument("--labels", default="primitive", choices=["primitive", "subtask"],
                   help="with --dataset: which label layer (default primitive)")
    p.add_argument("--split", default="louo",
                   help="with --dataset: louo, loso, kfold:K or random (default louo)")
    p.add_argument("--online", action="store_true", help="with --dataset: the causal (online) variant")
    p.add_argument("--n-jobs", type=int, default=1, help="with --dataset: folds in N worker processes")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Fit, save, score."""
    import json

    if args.dataset is not None:
        return _run_dataset(args)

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
           "frame_accuracy": s["frame_accuracy"], "primitive_rate": s["primitive_rate"],
           "subtask_rate": s.get("subtask_rate"), "untrained_labels": s["untrained_labels"],
           "fit_problems": model.fit_problems()}
    if args.json:
        print(json.dumps(out))
        return 0
    pr = s["primitive_rate"]
    fa = s["frame_accuracy"]
    print(f"saved {path} (+ .npz); {len(train)} train / {len(test)} test trials")
    print(f"primitive accuracy over every labelled frame: left {100 * fa['left']['mean']:.1f} +- "
          f"{100 * fa['left']['std']:.1f} %, right {100 * fa['right']['mean']:.1f} +- "
          f"{100 * fa['right']['std']:.1f} %")
    print(f"primitive window-purity rate: left {100 * pr['left']['mean']:.1f} +- "
          f"{100 * pr['left']['std']:.1f} %, "
          f"right {100 * pr['right']['mean']:.1f} +- {100 * pr['right']['std']:.1f} %")
    if "subtask_rate" in s:
        st = s["subtask_rate"]
        print(f"subtask rate ({args.window}-frame window): {100 * st['mean']:.1f} +- {100 * st['std']:.1f} %")
    for p in out["fit_problems"]:
        print(f"  note: {p}")
    return 0


def _run_dataset(args: argparse.Namespace) -> int:
    """``--dataset``: the protocol of iras_drake.recognition.protocol, then an all-data model."""
    import json
    from pathlib import Path

    from iras_drake.errors import ConfigError
    from iras_drake.progress import bar
    from iras_drake.recognition.protocol import (
        label_streams,
        load_source,
        make_folds,
        parse_split,
        run_stream,
    )
    from iras_drake.recognition.segmental import SegmentalConfig, SegmentalRecognizer

    parse_split(args.split)
    if args.n_jobs < 1:
        raise ConfigError("must be >= 1", field="--n-jobs", value=args.n_jobs)
    if args.out == "results/recognition/model":
        args.out = None  # the built-in cohort's default path is not a --dataset output
    trials, notes = load_source(args.dataset)
    cfg = SegmentalConfig(causal=args.online, seed=args.seed)
    by_task: dict[str, list] = {}
    for t in trials:
        by_task.setdefault(str(t.meta.task), []).append(t)
    plan = {}
    for task, ts in sorted(by_task.items()):  # every input check before any fitting
        streams, names, n = label_streams(ts, args.labels)
        notes += [f"{task}: {x}" for x in n]
        for rt in streams.values():
            make_folds(rt, args.split, args.seed)
        plan[task] = (streams, names)
    total = sum(len(make_folds(rt, args.split, args.seed)) for st, _ in plan.values() for rt in st.values())
    progress = bar(total, "folds")
    result: dict = {"dataset": str(args.dataset), "labels": args.labels, "split": args.split,
                    "variant": "causal" if args.online else "offline", "tasks": {}, "notes": notes,
                    "models": []}
    for task, (streams, names) in plan.items():
        result["tasks"][task] = {}
        for s, rt in streams.items():
            r = run_stream(rt, names, args.split, cfg, args.seed, progress.update, n_jobs=args.n_jobs)
            for f in r["folds"]:
                f.pop("train_trials", None)
                f.pop("selection_trials", None)
                f.pop("inner_folds", None)
            r.pop("trials", None)
            result["tasks"][task][s] = r
            if args.out:
                stem = Path(args.out)
                if len(plan) > 1 or len(streams) > 1:
                    stem = stem.with_name(f"{stem.name}_{task}_{s}")
                model = SegmentalRecognizer(cfg, names).fit(rt)
                path = model.save(stem, info={"task": task, "stream": s, "labels": args.labels})
                cpath = stem.with_name(stem.name + ".confusion.json")
                cpath.write_text(json.dumps({"labels": list(names), "columns": [*names, "unrecognised"],
                                             "rows": "truth", "counts": r["confusion"],
                                             "split": args.split}, indent=1))
                result["models"].append({"task": task, "stream": s, "model": str(path),
                                         "confusion": str(cpath),
                                         "emission_weight": model.notes.emission_weight,
                                         "backed_off": model.notes.backed_off})
    progress.close()
    if args.json:
        print(json.dumps(result))
        return 0
    for n in notes:
        print(f"note: {n}")
    for task, streams in result["tasks"].items():
        for s, r in streams.items():
            print(f"{task} [{s}] {args.labels} labels, split {args.split} ({result['variant']}); "
                  "accuracy over every labelled frame, edit and F1 in %:")
            for f in r["folds"]:
                extra = f"; backed off {f['backed_off']}" if f["backed_off"] else ""
                if f["untrained_label_frames"]:
                    extra += f"; {f['untrained_label_frames']} frames of untrained labels (counted wrong)"
                print(f"  {f['fold']:>16}: accuracy {100 * f['frame_accuracy']:5.1f}  edit {f['edit']:5.1f}  "
                      f"F1@10/25/50 {f['f1_10']:5.1f} {f['f1_25']:5.1f} {f['f1_50']:5.1f}{extra}")
            p = r["pooled"]
            print(f"  {'pooled':>16}: accuracy {100 * p['frame_accuracy']:5.1f}  edit {p['edit']:5.1f}  "
                  f"F1@10/25/50 {p['f1_10']:5.1f} {p['f1_25']:5.1f} {p['f1_50']:5.1f}  "
                  f"({p['labelled_frames']} labelled frames; window-purity rate "
                  f"{100 * p['window_purity_rate']:.1f})")
    for m in result["models"]:
        print(f"saved {m['model']} (all data) and {m['confusion']}")
    return 0
