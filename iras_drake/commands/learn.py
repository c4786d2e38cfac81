"""``iras learn``: learn a skill model from demonstrations (thesis chapter 4, Fig 4-1)."""

from __future__ import annotations

import argparse

from iras_drake.errors import ConfigError, DatasetError

NAME = "learn"
HELP = "learn a skill model (DTW, PCA, adaptive mean shift, GMM, GMR) from demonstrations"
DESCRIPTION = (
    "Learn a generic model of one task from its demonstrations (thesis chapter 4): multi-dimensional "
    "DTW per subtask onto the longest trial, PCA keeping 95% of the variance, adaptive mean shift "
    "(Comaniciu, normal-reference pilot bandwidth) to count the motion primitives, a GMM on [time, "
    "latent] by EM projected back to the joints (eq 4.9), and GMR (eq 4.10-4.13). One model per arm "
    "(and per subtask when the task has several). The model is a folder of arrays + JSON (no pickle). "
    "Prints the primitives per arm, the RMS of eq 4.14 per arm (deg over the rotational joints, mm for "
    "translation) and the time per stage (s)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``iras learn``."""
    p.add_argument("dataset", nargs="?", default=None,
                   help="dataset folder (index.json + trial files); omit with --builtin")
    p.add_argument("--builtin", metavar="COHORT", default=None,
                   help="use a built-in synthetic cohort instead of files "
                        "(e.g. tissue_division, clip_deployment)")
    p.add_argument("--task", default=None, help="task name to learn (default: the cohort's / the only task)")
    p.add_argument("--subject", default=None, help="only this subject's demonstrations")
    p.add_argument("--out", required=True, metavar="MODEL", help="output model folder")
    p.add_argument("--clustering", choices=["adaptive", "fixed", "kmeans"], default="adaptive",
                   help="primitive identification (default adaptive mean shift)")
    p.add_argument("--bandwidth", default="normal_reference",
                   help="pilot bandwidth: normal_reference (default), sheather_jones or a number "
                        "(latent units: deg / mm)")
    p.add_argument("--split-in-time", action="store_true",
                   help="split clusters that occupy separate stretches of the aligned time (off: thesis)")
    p.add_argument("--cluster-features", choices=["latent", "time_latent"], default="latent",
                   help="cluster the latent axes only (thesis) or time + latent")
    p.add_argument("--no-pca", action="store_true", help="cluster the scaled axes without PCA (Table 4-2)")
    p.add_argument("--mixture-covariance", choices=["total", "thesis"], default="total",
                   help="GMR covariance: law of total covariance (default) or the thesis' beta^2 form")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--quiet", action="store_true", help="no progress display")


def load_demonstrations(dataset: str | None, builtin: str | None, task: str | None, subject: str | None):
    """Trials from a dataset folder or a built-in cohort, filtered by task and subject."""
    if (dataset is None) == (builtin is None):
        raise ConfigError("give either DATASET (a folder) or --builtin COHORT, not both / neither")
    if builtin is not None:
        from iras_drake.data.synthetic import cohort

        trials = cohort(builtin)
    else:
        from iras_drake.data.dataset import Dataset

        ds = Dataset(dataset)
        where = {}
        if task:
            where["task"] = task
        if subject:
            where["subject"] = subject
        trials = list(ds.trials(**where))
    if task:
        trials = [t for t in trials if t.meta.task == task]
    if subject:
        trials = [t for t in trials if t.meta.subject == subject]
    if not trials:
        raise DatasetError(f"no demonstrations found (dataset={dataset!r}, builtin={builtin!r}, "
                           f"task={task!r}, subject={subject!r})")
    return trials


def summary(model, timings: dict) -> dict:
    """The JSON summary of a learned model."""
    out = {"task": model.task, "n_demos": model.meta.get("n_demos"), "duration_s": model.duration_s,
           "primitives": model.n_primitives(),
           "rms": {a: {"rotational_deg": m.info["rms_deg"], "translation_mm": m.info["rms_mm"]}
                   for a, m in model.arms.items()},
           "h0": {a: m.info["h0"] for a, m in model.arms.items()},
           "subtasks": {k: {a: m.n_primitives for a, m in v.items()} for k, v in model.subtasks.items()},
           "timings_s": timings}
    out["timings_s"]["total"] = float(sum(timings.values()))
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``iras learn``."""
    import json

    from iras_drake.learning.pipeline import LearningConfig, SkillLearner
    from iras_drake.progress import stages

    try:
        bw = float(args.bandwidth)
    except ValueError:
        bw = args.bandwidth
    cfg = LearningConfig(clustering=args.clustering, bandwidth=bw, cluster_features=args.cluster_features,
                         use_pca=not args.no_pca, mixture_covariance=args.mixture_covariance,
                         split_in_time=args.split_in_time)
    trials = load_demonstrations(args.dataset, args.builtin, args.task, args.subject)
    prog = stages("learn", enabled=False if args.quiet else None)
    learner = SkillLearner(cfg, progress=prog).fit(trials)
    model = learner.model_
    path = model.save(args.out)
    s = summary(model, dict(learner.timings_))
    s["model"] = str(path)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"task {s['task']}: {s['n_demos']} demonstrations, model span {s['duration_s']:.2f} s -> {path}")
    for a, k in s["primitives"].items():
        r = s["rms"][a]
        print(f"  {a:5s}: {k:2d} primitives, RMS (eq 4.14) {r['rotational_deg']:.3f} deg rotational, "
              f"{r['translation_mm']:.3f} mm translation, h_o = {s['h0'][a]:.3f}")
    for k, v in s["subtasks"].items():
        print(f"  subtask {k}: primitives {v}")
    print("  time per stage (s): " + ", ".join(f"{k} {v:.3f}" for k, v in s["timings_s"].items()))
    return 0
