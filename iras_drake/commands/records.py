"""``iras records import DIR`` and ``iras records backup``: the records database as a whole."""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime
from pathlib import Path

NAME = "records"
HELP = "trainee records: import session folders recorded before, back the database up, show its state"
DESCRIPTION = """\
`import DIR` finds every session folder (session.json) under DIR, adds its trainee if new and
records its trials (file path and SHA-256, metrics per exercise, the report's scores); a
session already in the record is skipped. `backup [--to FILE]` writes a consistent copy of the
whole database as one SQLite file (usable as --db). `info` prints the URL (password hidden),
the schema revision and the rows per table."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--db", help="records database URL (default: $IRAS_DB or iras_out/records.sqlite)")
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    i = sub.add_parser("import", help="record session folders made without --trainee")
    i.add_argument("dir", type=Path)
    b = sub.add_parser("backup", help="a consistent copy of the database as a SQLite file")
    b.add_argument("--to", type=Path, help="file (default: iras_out/backups/records-<UTC time>.sqlite)")
    sub.add_parser("info", help="URL, schema revision, rows per table")


def run(args: argparse.Namespace) -> int:
    from iras_drake.records import open_store

    store = open_store(args.db)
    try:
        if args.action == "import":
            from iras_drake.records.importer import import_sessions

            res = import_sessions(store, args.dir, log=lambda m: print(m, file=sys.stderr))
            print(
                f"imported {res['sessions']} sessions ({res['trials']} trials, {res['new_trainees']} new "
                f"trainees); skipped {res['skipped']} already recorded"
            )
        elif args.action == "backup":
            stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
            dest = args.to or Path("iras_out") / "backups" / f"records-{stamp}.sqlite"
            print(f"backup of {store.redacted}: {store.backup(dest)}")
        else:
            print(f"{store.redacted}: schema {store.revision}")
            for k, v in store.counts().items():
                print(f"  {k:<18} {v}")
    finally:
        store.close()
    return 0
