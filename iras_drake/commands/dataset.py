"""``iras dataset``: verify a dataset folder or rebuild its index."""

from __future__ import annotations

import argparse
import json

NAME = "dataset"
HELP = "verify a dataset (incomplete, missing, duplicated, unindexed trials) or rebuild its index"
DESCRIPTION = (
    "verify DIR: list the trials of a dataset folder that are incomplete (a recording never closed, "
    "for instance killed), missing (indexed, no file), duplicated (indexed twice), unindexed (on "
    "disk, not in index.json), unreadable or stale (the index disagrees with the file), without "
    "changing anything; exit 0 when none, 3 when some. reindex DIR: rescan the folder and rewrite "
    "index.json (incomplete trials listed with complete = false; unreadable files reported and "
    "left out)."
)

#: Exit status of ``verify`` when it found problems (2 is bad input, 1 a bug).
EXIT_PROBLEMS = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument("action", choices=["verify", "reindex"], help="what to do")
    parser.add_argument("folder", metavar="DIR", help="dataset folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Verify or reindex."""
    from iras_drake.data.dataset import Dataset

    if args.action == "reindex":
        ds = Dataset.unchecked(args.folder)  # a damaged index must not stop its own rebuild
        bad = ds.rebuild_index()
        res = {"dataset": str(args.folder), "trials": len(ds.entries),
               "incomplete": [e["file"] for e in ds.entries if not e["complete"]], "unreadable": bad}
        if args.json:
            print(json.dumps(res))
        else:
            print(f"{args.folder}: index rebuilt with {res['trials']} trials "
                  f"({len(res['incomplete'])} incomplete, {len(bad)} unreadable left out)")
            for b in bad:
                print(f"  unreadable: {b}")
        return 0
    ds = Dataset.unchecked(args.folder)  # duplicates are reported, not refused
    report = ds.verify()
    indexed = len(ds._raw_entries())
    problems = sum(len(v) for v in report.values())
    if args.json:
        print(json.dumps({"dataset": str(args.folder), "indexed": indexed, **report}))
    else:
        print(f"{args.folder}: {indexed} indexed trials, {problems} problem(s)")
        for kind, items in report.items():
            for it in items:
                print(f"  {kind}: {it if isinstance(it, str) else ' -- '.join(it)}")
    return EXIT_PROBLEMS if problems else 0
