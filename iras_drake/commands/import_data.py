"""``iras import``: read JIGSAWS or CSV demonstrations into a dataset."""

from __future__ import annotations

import argparse
import json

NAME = "import"
HELP = "import JIGSAWS task folders or CSV trials into a dataset"
DESCRIPTION = (
    "Read demonstrations recorded elsewhere into a dataset folder (HDF5 trials + index.json). "
    "--format jigsaws: SOURCE is a JIGSAWS task folder, or the release's top folder with one per "
    "task (kinematics/AllGestures/*.txt with 76 "
    "columns at 30 Hz, transcriptions/*.txt, meta_file_<Task>.txt); the PSM tool-tip positions, "
    "rotations and gripper angles of both arms become the trainer's joints through its trocar "
    "kinematics (positions recentred into the trainer's workspace unless --no-recentre), the "
    "gestures become primitive labels, the meta file gives skill level and GRS. --format csv: "
    "SOURCE is a CSV file or a folder of them, SI units, header row with time and the ten joints "
    "(see iras_drake.data.csv_io). A file with a wrong column count is refused, naming file and line."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument("source", metavar="SOURCE", help="JIGSAWS task folder, or CSV file / folder")
    parser.add_argument("--format", required=True, choices=["jigsaws", "csv"], help="input format")
    parser.add_argument("--out", required=True, help="dataset folder to write (created)")
    parser.add_argument("--no-recentre", action="store_true",
                        help="JIGSAWS: keep the PSM coordinates as world coordinates (files written by "
                             "iras export)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing trial files")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Import and write."""
    from pathlib import Path

    from iras_drake.data.dataset import Dataset
    from iras_drake.data.progress import Counter

    src = Path(args.source)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such file or folder")
    if args.format == "jigsaws":
        from iras_drake.data.jigsaws import import_jigsaws

        if (src / "kinematics").is_dir():
            trials = import_jigsaws(src, recentre=not args.no_recentre)
        else:  # the top folder of the JIGSAWS release: one subfolder per task
            tasks = sorted(d for d in src.iterdir() if (d / "kinematics").is_dir())
            if not tasks:
                raise FileNotFoundError(f"{src}: no JIGSAWS task folder (with kinematics/) found")
            trials = [t for d in tasks for t in import_jigsaws(d, recentre=not args.no_recentre)]
    else:
        from iras_drake.data.csv_io import read_csv

        files = sorted(src.glob("*.csv")) if src.is_dir() else [src]
        if not files:
            raise FileNotFoundError(f"{src}: no .csv files")
        trials = [read_csv(f) for f in files]
    ds = Dataset(args.out, create=True)
    bar = Counter("import", len(trials))
    for t in trials:
        ds.add(t, overwrite=args.overwrite)
        bar.step()
    frames = sum(t.n_frames for t in trials)
    if args.json:
        print(json.dumps({"dataset": str(args.out), "trials": len(trials), "frames": frames,
                          "subjects": sorted({t.meta.subject for t in trials})}))
    else:
        print(f"imported {len(trials)} trials ({frames} frames) into {args.out}")
    return 0
