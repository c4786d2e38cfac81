"""``iras trainee add|list|show|export|erase`` (docs/architecture.md, "Trainee records")."""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

NAME = "trainee"
HELP = "trainee records: add, list, show, export (CSV or JSON), erase"
DESCRIPTION = """\
Trainees are known by a pseudonym (letters, digits, '_', '.', '-'), with an optional group and
cohort. The records database is --db URL, else $IRAS_DB, else iras_out/records.sqlite (created
on first use). `show` prints a trainee's proficiency per exercise and sessions; `export` writes
every trial with its metrics and scores (one row per trial, exercise and figure) as CSV or JSON;
`erase` deletes every record of a trainee (the trial files on disk are left)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--db", help="records database URL (default: $IRAS_DB or iras_out/records.sqlite)")
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    a = sub.add_parser("add", help="add a trainee")
    a.add_argument("name")
    a.add_argument("--group", help="group label (e.g. A, B)")
    a.add_argument("--cohort", help="cohort label (e.g. 2026-autumn)")
    sub.add_parser("list", help="every trainee with their status")
    s = sub.add_parser("show", help="one trainee: proficiency, sessions")
    s.add_argument("name")
    s.add_argument("--json", action="store_true", help="print JSON")
    e = sub.add_parser("export", help="a trainee's trials with metrics and scores")
    e.add_argument("name")
    e.add_argument("--format", choices=("csv", "json"), default="csv", help="default: %(default)s")
    e.add_argument("--out", type=Path, help="file to write (default: stdout)")
    r = sub.add_parser("erase", help="delete every record of a trainee")
    r.add_argument("name")
    r.add_argument("--yes", action="store_true", help="do it (without: say what would be erased)")


def export_rows(store, name: str) -> list[dict]:
    """One row per trial, exercise and figure (metrics and scores)."""
    t = store.trainee(name)
    trials = {x["id"]: x for x in store.trials(t["id"])}
    rows = []
    for trial_id, ex, fig, val, unit in sorted(store.values(t["id"]), key=lambda r: (r[0], r[1], r[2])):
        tr = trials[trial_id]
        rows.append(
            {
                "trainee": name,
                "session": tr["session_id"],
                "trial": tr["number"],
                "phase": tr["phase"],
                "file": tr["file"],
                "checksum": tr["checksum"],
                "exercise": ex,
                "name": fig,
                "value": val,
                "unit": unit,
                "kind": "metric" if unit else "score",
            }
        )
    return rows


def run(args: argparse.Namespace) -> int:
    from iras_drake.records import load_rules, open_store
    from iras_drake.records.store import check_name

    store = open_store(args.db)
    try:
        if args.action == "add":
            t = store.add_trainee(check_name(args.name), args.group, args.cohort)
            print(
                f"added trainee {t['pseudonym']} (group {t['group'] or '-'}, cohort {t['cohort'] or '-'}) "
                f"to {store.redacted}"
            )
        elif args.action == "list":
            rows = store.trainees()
            exercises = load_rules(None).exercises
            print(f"{'trainee':<20}{'group':<8}{'cohort':<12}{'sessions':>9}{'trials':>8}  proficient")
            for r in rows:
                prof = [e for e in exercises if r["proficiency"].get(e, {}).get("status") == "proficient"]
                print(
                    f"{r['pseudonym']:<20}{r['group'] or '-':<8}{r['cohort'] or '-':<12}{r['sessions']:>9}"
                    f"{r['trials']:>8}  {len(prof)}/{len(exercises)} {' '.join(prof)}"
                )
            print(f"{len(rows)} trainees in {store.redacted}", file=sys.stderr)
        elif args.action == "show":
            t = store.trainee(args.name)
            doc = dict(t, proficiency=store.proficiency(t["id"]), sessions=store.sessions(t["id"]))
            if args.json:
                print(json.dumps(doc, default=str))
                return 0
            print(
                f"{t['pseudonym']}: group {t['group'] or '-'}, cohort {t['cohort'] or '-'}"
                f", since {t['created_at']}"
            )
            order = list(load_rules(None).exercises)
            for e, p in sorted(
                doc["proficiency"].items(),
                key=lambda kv: (kv[0] not in order, order.index(kv[0]) if kv[0] in order else 0, kv[0]),
            ):
                print(
                    f"  {e:<16} {p['status']:<12} level {p['level']:<18} "
                    f"{p['consecutive_passes']} consecutive "
                    f"passed of {p['tests']} tests"
                )
            for s in doc["sessions"]:
                print(
                    f"  session {s['id']}: {s['exercise'] or '-'} {s['level'] or '-'} {s['status']}, "
                    f"{s['trials']} trials, {s['out_dir']}"
                )
        elif args.action == "export":
            rows = export_rows(store, args.name)
            if args.format == "json":
                text = json.dumps({"trainee": store.trainee(args.name), "rows": rows}, indent=1, default=str)
            else:
                buf = io.StringIO()
                w = csv.DictWriter(
                    buf,
                    fieldnames=[
                        "trainee",
                        "session",
                        "trial",
                        "phase",
                        "file",
                        "checksum",
                        "exercise",
                        "name",
                        "value",
                        "unit",
                        "kind",
                    ],
                )
                w.writeheader()
                w.writerows(rows)
                text = buf.getvalue()
            if args.out:
                args.out.write_text(text)
                print(f"wrote {len(rows)} rows to {args.out}", file=sys.stderr)
            else:
                sys.stdout.write(text)
        elif args.action == "erase":
            t = store.trainee(args.name)
            if not args.yes:
                n = len(store.trials(t["id"]))
                print(f"would erase {args.name} with {n} trials; run again with --yes")
                return 0
            print(f"erased {args.name}: {store.erase_trainee(args.name)}")
    finally:
        store.close()
    return 0
