"""``iras learning-study``: the experiments of thesis chapter 4, one command each."""

from __future__ import annotations

import argparse

from iras_drake.errors import ConfigError

NAME = "learning-study"
HELP = "chapter 4 experiments: table4-1, table4-2 (RMS, deg / mm), fig4-3, fig4-5, fig4-6 (PNG)"
DESCRIPTION = (
    "Reproduce one experiment of thesis chapter 4 on the synthetic demonstrations (default: the built-in "
    "tissue_division cohort, 22 demos of S1 at 8.3 Hz). table4-1: RMS of eq 4.14 (deg over the rotational "
    "joints, mm for translation) and primitives per arm for adaptive mean shift, fixed-bandwidth mean "
    "shift (same pilot bandwidth) and K-means (the adaptive count). table4-2: the same with and without "
    "PCA. fig4-3: raw vs DTW-aligned demonstrations. fig4-5: GMM encoding and GMR with its +-1 sd band "
    "per axis. fig4-6: 3D tool-tip paths (mm) of the demos and the reconstruction. Whatever the "
    "comparison shows is printed; nothing is tuned per method."
)

EXPERIMENTS = ("table4-1", "table4-2", "fig4-3", "fig4-5", "fig4-6")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``iras learning-study``."""
    p.add_argument("experiment", choices=EXPERIMENTS, help="which table or figure")
    p.add_argument("--builtin", default="tissue_division", metavar="COHORT",
                   help="built-in cohort (default tissue_division; clip_deployment with --subject S2/S3)")
    p.add_argument("--dataset", default=None, help="a dataset folder instead of the built-in cohort")
    p.add_argument("--task", default=None, help="task to select from the dataset")
    p.add_argument("--subject", default=None, help="only this subject's demonstrations")
    p.add_argument("--max-demos", type=int, default=None, metavar="N",
                   help="use only the first N demonstrations (quick runs)")
    p.add_argument("--split-in-time", action="store_true",
                   help="split clusters that occupy separate stretches of the aligned time (off: thesis)")
    p.add_argument("--cluster-features", choices=["latent", "time_latent"], default="latent",
                   help="cluster the latent axes only (thesis, default) or time + latent")
    p.add_argument("--out", default=None,
                   help="PNG path for figures (default iras_out/learning_study/<experiment>.png)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _print_table(title: str, rows: dict) -> None:
    print(title)
    print(f"  {'method':22s} {'arm':6s} {'K':>3s} {'RMS rot (deg)':>14s} {'RMS trans (mm)':>15s}")
    for method, arms in rows.items():
        for a, r in arms.items():
            print(f"  {method:22s} {a:6s} {r['n_primitives']:3d} {r['rotational_deg']:14.3f} "
                  f"{r['translation_mm']:15.3f}")


def run(args: argparse.Namespace) -> int:
    """Run one chapter-4 experiment."""
    import json

    from iras_drake.commands.learn import load_demonstrations
    from iras_drake.experiments import learning as ex
    from iras_drake.learning.pipeline import LearningConfig
    from iras_drake.progress import stages

    builtin = None if args.dataset else args.builtin
    trials = load_demonstrations(args.dataset, builtin, args.task, args.subject)
    if args.max_demos is not None:
        if args.max_demos < 2:
            raise ConfigError(f"--max-demos = {args.max_demos}: need at least 2")
        trials = trials[:args.max_demos]
    cfg = LearningConfig(cluster_features=args.cluster_features, split_in_time=args.split_in_time)
    if args.experiment == "table4-1":
        res = ex.table_4_1(trials, cfg, progress=None if args.json else stages("table 4-1"))
        if args.json:
            print(json.dumps(res))
        else:
            rows = {k: res[k] for k in ("adaptive_mean_shift", "fixed_mean_shift", "kmeans")}
            _print_table("Table 4-1: RMS of eq 4.14 after DTW", rows)
            print(f"  generator truth (primitives per arm): {res['primitives_true']}")
        return 0
    if args.experiment == "table4-2":
        res = ex.table_4_2(trials, cfg)
        if args.json:
            print(json.dumps(res))
        else:
            _print_table("Table 4-2: effect of PCA on the RMS of eq 4.14",
                         {"with_pca": res["with_pca"], "without_pca": res["without_pca"]})
            print(f"  latent dimensions kept (95% of variance): {res['n_latent']}")
        return 0
    fn = {"fig4-3": ex.figure_4_3, "fig4-5": ex.figure_4_5, "fig4-6": ex.figure_4_6}[args.experiment]
    from iras_drake.conventions import output_dir

    if args.out is None:
        output_dir("learning_study").mkdir(parents=True, exist_ok=True)
    out = fn(args.out or str(output_dir("learning_study") / f"{args.experiment}.png"), trials, cfg)
    if args.json:
        print(json.dumps({"figure": str(out)}))
    else:
        print(f"wrote {out}")
    return 0
