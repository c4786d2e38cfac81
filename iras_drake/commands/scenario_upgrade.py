"""``iras scenario-upgrade``: rewrite scenario files of the old form (``mode: <name>`` with top-level
``trajectory`` / ``training`` / ``friction_id`` / ``acquisition`` sections) in the new one
(``mode: {kind: <name>, ...the mode's own sections}``), keeping comments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "scenario-upgrade"
HELP = "rewrite old-form scenario YAML files in the new form (mode: {kind: ..., ...})"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", type=Path, help="scenario YAML files (rewritten in place)")
    p.add_argument("--check", action="store_true", help="only report which files are in the old form")


def upgrade_text(text: str) -> str | None:
    """The upgraded YAML text, or None when ``text`` is in the new form already."""
    import io

    from ruamel.yaml import YAML
    from ruamel.yaml.comments import CommentedMap

    from iras_drake.scenario import OLD_MODE_SECTIONS, upgrade_scenario_dict

    yaml = YAML()  # round trip: comments and key order kept
    yaml.indent(mapping=2, sequence=4, offset=2)
    yaml.width = 4096
    data = yaml.load(text) or CommentedMap()
    if isinstance(data.get("mode"), dict) and not any(k in data for k in OLD_MODE_SECTIONS):
        return None
    new = upgrade_scenario_dict(dict(data))
    mode = CommentedMap(new["mode"])
    pos = list(data).index("mode") if "mode" in data else min(2, len(data))
    for k in ("mode", *OLD_MODE_SECTIONS):
        data.pop(k, None)
    data.insert(pos, "mode", mode)
    out = io.StringIO()
    yaml.dump(data, out)
    return out.getvalue()


def run(args: argparse.Namespace) -> int:
    stale = 0
    for path in args.files:
        new = upgrade_text(path.read_text())
        if new is None:
            continue
        stale += 1
        if args.check:
            print(f"{path}: old form")
        else:
            path.write_text(new)
            print(f"{path}: upgraded", file=sys.stderr)
    return 1 if args.check and stale else 0
