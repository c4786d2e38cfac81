"""``iras import``: read JIGSAWS or CSV demonstrations into a dataset, faithfully, with a summary."""

from __future__ import annotations

import argparse
import json

NAME = "import"
HELP = "import JIGSAWS task folders or CSV trials into a dataset"
DESCRIPTION = (
    "Read demonstrations recorded elsewhere into a dataset folder (HDF5 trials + index.json). "
    "--format jigsaws: SOURCE is a JIGSAWS task folder, or the release's top folder with one per "
    "task (kinematics/AllGestures/*.txt with 76 columns at 30 Hz, transcriptions/*.txt, "
    "meta_file_<Task>.txt). What was recorded is stored: the patient- and master-side blocks with "
    "their source column names, the gripper angle in its own range, roll about the shaft unwrapped "
    "(never clipped), shaft direction and roll from the recorded rotation; the trainer's joints "
    "follow from them without limiting to its travel (positions recentred into the trainer's "
    "workspace unless --no-recentre); gestures become one primitive label per frame; the meta "
    "file gives skill level and GRS. A file that cannot be read is reported and skipped; the "
    "import ends with a summary (trials written, files skipped and why, trials without skill level "
    "or labels). --strict stops at the first problem instead. Existing trial files are refused "
    "unless --overwrite. --format csv: SOURCE is a CSV file or a folder of them, SI units, header "
    "row with time and the ten joints (see iras_drake.data.csv_io)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument("source", metavar="SOURCE", help="JIGSAWS task folder, or CSV file / folder")
    parser.add_argument("--format", required=True, choices=["jigsaws", "csv"], help="input format")
    parser.add_argument("--out", required=True, help="dataset folder to write (created)")
    parser.add_argument("--no-recentre", action="store_true",
                        help="JIGSAWS: keep the recorded coordinates as world coordinates (files written "
                             "by iras export)")
    parser.add_argument("--strict", action="store_true",
                        help="fail on the first unreadable file, missing meta row or transcription")
    parser.add_argument("--overwrite", action="store_true", help="replace existing trial files")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Import, check the targets, write, summarise."""
    from pathlib import Path

    from iras_drake.data.dataset import Dataset
    from iras_drake.data.jigsaws import ImportReport, import_jigsaws_report
    from iras_drake.errors import DatasetError
    from iras_drake.progress import bar

    src = Path(args.source)
    if not src.exists():
        raise DatasetError("no such file or folder", file=src)
    if args.format == "jigsaws":
        rep = ImportReport()
        if (src / "kinematics").is_dir():
            tasks = [src]
        else:  # the top folder of the JIGSAWS release: one subfolder per task
            tasks = sorted(d for d in src.iterdir() if (d / "kinematics").is_dir())
            if not tasks:
                raise DatasetError("no JIGSAWS task folder (with kinematics/) found", file=src)
        for d in tasks:
            rep.extend(import_jigsaws_report(d, recentre=not args.no_recentre, strict=args.strict))
    else:
        from iras_drake.data.csv_io import read_csv

        files = sorted(src.glob("*.csv")) if src.is_dir() else [src]
        if not files:
            raise DatasetError("no .csv files", file=src)
        rep = ImportReport(trials=[read_csv(f) for f in files])
    if not rep.trials:
        why = "; ".join(f"{Path(f).name}: {w}" for f, w in rep.skipped[:5]) or "no trial files"
        raise DatasetError(f"no readable trial ({why})", file=src)
    ds = Dataset(args.out, create=True)
    targets = [ds.path_for(t.meta) for t in rep.trials]
    existing = [p for p in targets if p.exists()]
    if existing and not args.overwrite:
        raise DatasetError(f"{len(existing)} of the {len(targets)} trial files exist already (first "
                           f"{existing[0].name}); pass --overwrite to replace them", file=args.out)
    progress = bar(len(rep.trials), "import")
    for t in rep.trials:
        ds.add(t, overwrite=args.overwrite)
        progress.update(1)
    progress.close()
    summary = rep.to_dict()
    if args.json:
        print(json.dumps({"dataset": str(args.out), **summary,
                          "subjects": sorted({t.meta.subject for t in rep.trials})}))
    else:
        print(f"imported {summary['trials']} trials ({summary['frames']} frames) into {args.out}")
        for line in rep.summary()[1:]:
            print(line)
    return 0
