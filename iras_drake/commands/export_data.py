"""``iras export``: write trials as CSV or in the JIGSAWS text layout."""

from __future__ import annotations

import argparse
import json

NAME = "export"
HELP = "export a dataset or trial files to CSV or to the JIGSAWS text layout"
DESCRIPTION = (
    "SOURCE is a dataset folder (with index.json) or one or more trial files (.h5). --format csv "
    "writes one <name>.csv per trial (SI units, header row) with a <name>.json sidecar of metadata "
    "and events. --format jigsaws writes <out>/<Task>/kinematics/AllGestures/*.txt (76 columns at "
    "30 Hz: tool-tip position m, rotation matrix, velocities m/s and rad/s, gripper angle rad, the "
    "trainer's handle serving as master and slave), transcriptions/*.txt from the right arm's "
    "primitive labels, and meta_file_<Task>.txt (skill code; GRS when known, else NA); a trial "
    "with a laparoscope video beside its file gets video/<Task>_<Subject><NNN>_capture1.mp4 at 30 Hz."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument("source", metavar="SOURCE", nargs="+", help="dataset folder or trial files")
    parser.add_argument("--format", required=True, choices=["csv", "jigsaws"], help="output format")
    parser.add_argument("--out", required=True, help="output folder (created)")
    parser.add_argument("--task-name", default=None,
                        help="JIGSAWS task folder name (default: from the trials)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Load and write."""
    from pathlib import Path

    from iras_drake.data.dataset import Dataset
    from iras_drake.data.format import load_trial, trial_filename
    from iras_drake.errors import DatasetError
    from iras_drake.progress import bar as progress_bar

    trials, paths = [], []
    for s in args.source:
        p = Path(s)
        if p.is_dir():
            ds = Dataset(p)
            for e in ds.entries:
                trials.append(ds.load(e))
                paths.append(ds.root / e["file"])
        elif p.is_file():
            trials.append(load_trial(p))
            paths.append(p)
        else:
            raise DatasetError("no such dataset folder or trial file", file=p)
    if not trials:
        raise DatasetError("no trials found", field="source", value=args.source)
    for t in trials:
        if t.n_frames < 2:
            raise DatasetError(f"has {t.n_frames} frame(s); an exported trial needs at least 2",
                               file=f"trial {t.meta.subject!r} #{t.meta.trial_number}", field="n_frames")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if args.format == "csv":
        from iras_drake.data.csv_io import write_csv

        bar = progress_bar(len(trials), "export", unit="trial")
        for t in trials:
            written.append(str(write_csv(t, out / Path(trial_filename(t.meta)).with_suffix(".csv"))))
            bar.update()
    else:
        from iras_drake.data.jigsaws import export_jigsaws

        tasks = sorted({t.meta.task for t in trials})
        for task in tasks:
            group = [t for t in trials if t.meta.task == task]
            name = args.task_name if len(tasks) == 1 else None
            root = export_jigsaws(group, out, name)
            written.append(str(root))
            # the laparoscope's video beside the kinematics, where the trial has one
            from iras_drake.view.video import export_trial_videos

            pairs = [(t, src) for t, src in zip(trials, paths, strict=True) if t.meta.task == task]
            written += [str(v) for v in export_trial_videos(pairs, root)]
    if args.json:
        print(json.dumps({"format": args.format, "trials": len(trials), "written": written}))
    else:
        print(f"exported {len(trials)} trials as {args.format} into {out}")
    return 0
