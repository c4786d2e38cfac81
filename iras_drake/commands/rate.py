"""``iras rate``: rating sheets (GOALS + cholecystectomy checklist) and their aggregation."""

from __future__ import annotations

import argparse

from iras_drake.errors import ConfigError

NAME = "rate"
HELP = "rating sheets: GOALS 5 items (1-5), the 10-item checklist (0/1); aggregate as Tables 6-5/6-6"
DESCRIPTION = """\
Manual evaluation of thesis 2.5 / 6.2. A reviewer fills in one YAML sheet per subject (or trial):
the five GOALS items of Table 2-1 (depth perception, bimanual dexterity, efficiency, tissue handling,
autonomy; each 1 = worst .. 5 = best) and the ten checklist items of Table 2-2 (1 = done, 0 = not done).

  iras rate template --reviewer R1 --subject T03 --out T03_R1.yaml   blank sheet with every item explained
  iras rate check SHEET...                                           validate sheets (names any bad item)
  iras rate aggregate SHEET... [--groups groups.yaml] [--json]       mean +- sd per item, reviewer and group

Blind reviewers leave out 'group'; give a groups file (subject: group) when aggregating.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the sub-actions."""
    sub = parser.add_subparsers(dest="action", metavar="ACTION")
    t = sub.add_parser("template", help="write a blank rating sheet")
    t.add_argument("--reviewer", default="", help="reviewer name")
    t.add_argument("--subject", default="", help="subject rated")
    t.add_argument("--trial", type=int, default=None, help="trial number (optional)")
    t.add_argument("--out", help="file to write (default: print)")
    c = sub.add_parser("check", help="validate rating sheets")
    c.add_argument("sheets", nargs="+", help="YAML rating sheets")
    a = sub.add_parser("aggregate", help="Tables 6-5/6-6: mean +- sd per item, reviewer and group")
    a.add_argument("sheets", nargs="+", help="YAML rating sheets")
    a.add_argument("--groups", help="YAML mapping subject -> group (overrides the sheets' group)")
    a.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run the chosen action; returns the exit code."""
    import json
    from pathlib import Path

    from iras_drake.evaluation.rating import (
        aggregate,
        aggregate_to_json,
        format_aggregate,
        load_groups,
        load_sheet,
        template_yaml,
    )

    if args.action == "template":
        text = template_yaml(args.reviewer, args.subject, args.trial)
        if args.out:
            Path(args.out).write_text(text)
            print(f"wrote {args.out}")
        else:
            print(text, end="")
        return 0
    if args.action == "check":
        for p in args.sheets:
            s = load_sheet(p)
            print(
                f"{p}: ok (reviewer {s.reviewer}, subject {s.subject}, GOALS {s.goals_total}/25, "
                f"checklist {s.checklist_total}/10)"
            )
        return 0
    if args.action == "aggregate":
        sheets = [load_sheet(p) for p in args.sheets]
        groups = load_groups(args.groups) if args.groups else None
        agg = aggregate(sheets, groups)
        if args.json:
            print(json.dumps(aggregate_to_json(agg)))
        else:
            print(format_aggregate(agg), end="")
        return 0
    raise ConfigError("action: give one of template, check, aggregate (see iras rate --help)")
