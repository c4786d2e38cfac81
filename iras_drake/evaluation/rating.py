"""Rating scales a reviewer fills in (thesis 2.5, Tables 2-1/2-2) and their aggregation (Tables 6-5/6-6).

* GOALS, the five-item global rating scale of Vassiliou et al.: each item scored 1 (worst) to 5
  (best): depth perception, bimanual dexterity, efficiency, tissue handling, autonomy.
* The ten-item task-specific checklist for dissection of the gallbladder from the liver bed:
  each item 1 (done) or 0 (not done).

A rating sheet is a YAML file (schema :data:`SCHEMA`)::

    schema: iras-rating/1
    reviewer: R1
    subject: T03
    trial: 4              # optional
    group: A              # optional; blind reviewers leave it out and a groups file supplies it
    goals: {depth_perception: 3, bimanual_dexterity: 2, efficiency: 3, tissue_handling: 2, autonomy: 3}
    checklist: {1: 1, 2: 0, 3: 1, 4: 1, 5: 1, 6: 0, 7: 1, 8: 1, 9: 0, 10: 1}

:func:`template_yaml` writes a blank sheet with the item texts as comments; :func:`load_sheet`
refuses an unknown key, a missing item or a score out of range, naming it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from iras_drake.errors import FileFormatError
from iras_drake.evaluation.stats import mean_sd

SCHEMA = "iras-rating/1"

#: GOALS items (Table 2-1): key -> (title, what the reviewer looks at).
GOALS_ITEMS: dict[str, tuple[str, str]] = {
    "depth_perception": ("Depth perception", "overshooting, wide swings, time to correct"),
    "bimanual_dexterity": (
        "Bimanual dexterity",
        "use of both hands, distance to the expert's liver fixation point",
    ),
    "efficiency": ("Efficiency", "time to fix the liver, expose the ducts, complete clipping and cutting"),
    "tissue_handling": ("Tissue handling", "tissue tearing, trauma / bleeding, grasper slip, force"),
    "autonomy": ("Autonomy", "completeness without guidance"),
}

#: Checklist items (Table 2-2), numbered 1-10.
CHECKLIST_ITEMS: tuple[str, ...] = (
    "Uses cautery only when all conducting areas are in field of view",
    "Has good control of the instrument, minimizes recoil",
    "Grasps gallbladder near clips to begin dissection",
    "Readjusts tension on gallbladder to optimize exposure",
    "Avoids dissecting into liver causing undue bleeding",
    "Avoids perforation of the gallbladder",
    "Avoids spillage of gallstones",
    "Maximizes useful dissection in 1 area before changing approach",
    "Performs dissection in appropriate plane the majority of the time",
    "Obviates the need for surgeon takeover",
)

_KEYS = {"schema", "reviewer", "subject", "trial", "group", "goals", "checklist", "notes"}


@dataclass
class RatingSheet:
    """One reviewer's ratings of one subject (or one trial): GOALS 1-5 and checklist 0/1."""

    reviewer: str
    subject: str
    goals: dict[str, int]
    checklist: dict[int, int]
    trial: int | None = None
    group: str | None = None
    notes: str = ""

    def __post_init__(self) -> None:
        validate(self)

    @property
    def goals_total(self) -> int:
        """Sum of the five GOALS items (5-25)."""
        return int(sum(self.goals.values()))

    @property
    def checklist_total(self) -> int:
        """Number of checklist items done (0-10)."""
        return int(sum(self.checklist.values()))

    def to_dict(self) -> dict:
        """Plain data in the file layout."""
        d = {"schema": SCHEMA, "reviewer": self.reviewer, "subject": self.subject}
        if self.trial is not None:
            d["trial"] = self.trial
        if self.group is not None:
            d["group"] = self.group
        d["goals"] = dict(self.goals)
        d["checklist"] = {int(k): int(v) for k, v in sorted(self.checklist.items())}
        if self.notes:
            d["notes"] = self.notes
        return d


def validate(sheet: RatingSheet, where: str = "") -> None:
    """Raise ValueError naming the item when a score is missing, unknown or out of range."""
    pre = f"{where}: " if where else ""
    for name, v in (("reviewer", sheet.reviewer), ("subject", sheet.subject)):
        if not isinstance(v, str) or not v:
            raise FileFormatError(f"{pre}{name} = {v!r}: must be a non-empty string")
    if not isinstance(sheet.goals, dict):
        raise FileFormatError(f"{pre}goals = {sheet.goals!r}: must be a mapping of the five GOALS items")
    for k in sheet.goals:
        if k not in GOALS_ITEMS:
            raise FileFormatError(f"{pre}goals.{k}: unknown GOALS item; known: {list(GOALS_ITEMS)}")
    for k in GOALS_ITEMS:
        if k not in sheet.goals or sheet.goals[k] is None:
            raise FileFormatError(f"{pre}goals.{k}: missing (score 1-5)")
        v = sheet.goals[k]
        if not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 5):
            raise FileFormatError(f"{pre}goals.{k} = {v!r}: must be an integer 1-5")
    if not isinstance(sheet.checklist, dict):
        raise FileFormatError(f"{pre}checklist = {sheet.checklist!r}: must map items 1-10 to 0 or 1")
    items = {}
    for k, v in sheet.checklist.items():
        try:
            i = int(k)
        except (TypeError, ValueError):
            raise FileFormatError(f"{pre}checklist.{k}: unknown item; items are 1-10") from None
        if not 1 <= i <= len(CHECKLIST_ITEMS):
            raise FileFormatError(f"{pre}checklist.{k}: unknown item; items are 1-10")
        items[i] = v
    for i in range(1, len(CHECKLIST_ITEMS) + 1):
        if i not in items or items[i] is None:
            raise FileFormatError(
                f"{pre}checklist.{i}: missing (1 = done, 0 = not done: {CHECKLIST_ITEMS[i - 1]})"
            )
        v = items[i]
        if not (isinstance(v, int) and not isinstance(v, bool) and v in (0, 1)):
            raise FileFormatError(f"{pre}checklist.{i} = {v!r}: must be 0 (not done) or 1 (done)")
    sheet.checklist = items


def sheet_from_dict(d: dict, where: str = "") -> RatingSheet:
    """A sheet from file data; unknown keys, a wrong schema or bad scores are errors naming them."""
    pre = f"{where}: " if where else ""
    if not isinstance(d, dict):
        raise FileFormatError(f"{pre}not a mapping")
    for k in d:
        if k not in _KEYS:
            raise FileFormatError(f"{pre}{k}: unknown key (known: {sorted(_KEYS)})")
    if d.get("schema") != SCHEMA:
        raise FileFormatError(f"{pre}schema = {d.get('schema')!r}: expected {SCHEMA!r}")
    for k in ("reviewer", "subject", "goals", "checklist"):
        if k not in d:
            raise FileFormatError(f"{pre}{k}: missing")
    sheet = RatingSheet.__new__(RatingSheet)
    sheet.reviewer, sheet.subject = d["reviewer"], str(d["subject"])
    sheet.goals, sheet.checklist = d["goals"], d["checklist"]
    sheet.trial, sheet.group, sheet.notes = d.get("trial"), d.get("group"), d.get("notes", "") or ""
    if sheet.group is not None:
        sheet.group = str(sheet.group)
    validate(sheet, where)
    return sheet


def load_sheet(path: str | Path) -> RatingSheet:
    """Read one rating sheet (YAML)."""
    from iras_drake.config import read_yaml

    path = Path(path)
    return sheet_from_dict(read_yaml(path, FileFormatError), str(path))


def save_sheet(sheet: RatingSheet, path: str | Path) -> Path:
    """Write a sheet as YAML."""
    path = Path(path)
    path.write_text(yaml.safe_dump(sheet.to_dict(), sort_keys=False))
    return path


def template_yaml(reviewer: str = "", subject: str = "", trial: int | None = None) -> str:
    """A blank rating sheet with every item listed and explained (fill in and save)."""
    lines = [f"schema: {SCHEMA}", f"reviewer: {reviewer or 'REVIEWER'}", f"subject: {subject or 'SUBJECT'}"]
    if trial is not None:
        lines.append(f"trial: {trial}")
    lines += [
        "# group: A        # leave out when rating blind; a groups file assigns it",
        "goals:            # GOALS (Table 2-1): 1 = worst .. 5 = best",
    ]
    for k, (title, hint) in GOALS_ITEMS.items():
        lines.append(f"  {k}:      # {title}: {hint}")
    lines.append("checklist:        # Table 2-2: 1 = done, 0 = not done")
    for i, text in enumerate(CHECKLIST_ITEMS, 1):
        lines.append(f"  {i}:      # {text}")
    return "\n".join(lines) + "\n"


def load_groups(path: str | Path) -> dict[str, str]:
    """A YAML mapping subject -> group (e.g. ``T01: A``)."""
    from iras_drake.config import read_yaml

    path = Path(path)
    d = read_yaml(path, FileFormatError)
    if not isinstance(d, dict):
        raise FileFormatError(f"{path}: must map subject -> group")
    return {str(k): str(v) for k, v in d.items()}


def aggregate(sheets: list[RatingSheet], groups: dict[str, str] | None = None) -> dict:
    """Tables 6-5 and 6-6: mean +- sd per item for each reviewer x group and averaged over reviewers.

    ``groups`` (subject -> group) overrides the sheets' own ``group``; a sheet without a group is
    an error naming it. The "average" column pools every sheet of the group (all reviewers), as the
    thesis' Average columns do. Returns ``{"goals": rows, "checklist": rows, "reviewers": [...],
    "groups": [...]}`` with ``rows[item][reviewer or "average"][group] = (mean, sd, n)``.
    """
    if not sheets:
        raise FileFormatError("sheets = []: nothing to aggregate")
    groups = groups or {}
    tagged = []
    for s in sheets:
        g = groups.get(s.subject, s.group)
        if g is None:
            raise FileFormatError(
                f"sheet of reviewer {s.reviewer!r}, subject {s.subject!r}: no group (give a "
                "groups file or a 'group' key)"
            )
        tagged.append((s, g))
    reviewers = sorted({s.reviewer for s in sheets})
    gnames = sorted({g for _, g in tagged})

    def rows(items: list, value) -> dict:
        out = {}
        for it in items:
            row = {}
            for who in reviewers + ["average"]:
                row[who] = {}
                for g in gnames:
                    v = [
                        value(s, it)
                        for s, gg in tagged
                        if gg == g and (who == "average" or s.reviewer == who)
                    ]
                    m, sd = mean_sd(v) if v else (float("nan"), float("nan"))
                    row[who][g] = (m, sd, len(v))
            out[it] = row
        return out

    goals_items = list(GOALS_ITEMS) + ["total"]
    chk_items = [str(i) for i in range(1, len(CHECKLIST_ITEMS) + 1)] + ["total"]
    return {
        "reviewers": reviewers,
        "groups": gnames,
        "goals": rows(goals_items, lambda s, it: s.goals_total if it == "total" else s.goals[it]),
        "checklist": rows(
            chk_items, lambda s, it: s.checklist_total if it == "total" else s.checklist[int(it)]
        ),
    }


def format_aggregate(agg: dict) -> str:
    """Plain-text Tables 6-5 and 6-6 (mean +- sd per reviewer and group, then the average)."""
    cols = agg["reviewers"] + ["average"]
    out = []
    for title, key, labels in (
        (
            "Table 6-5 style: GOALS (1-5 per item, total 5-25)",
            "goals",
            {k: v[0] for k, v in GOALS_ITEMS.items()} | {"total": "Total (25)"},
        ),
        (
            "Table 6-6 style: checklist (1 done / 0 not done, total 0-10)",
            "checklist",
            {str(i): f"Item {i}" for i in range(1, 11)} | {"total": "Total (10)"},
        ),
    ):
        out.append(title)
        head = f"{'':22s}" + "".join(f"{c + ' ' + g:>16s}" for c in cols for g in agg["groups"])
        out.append(head)
        for it, row in agg[key].items():
            cells = "".join(
                f"{(f'{row[c][g][0]:.2f}+-{row[c][g][1]:.2f}' if row[c][g][2] else '-'):>16s}"
                for c in cols
                for g in agg["groups"]
            )
            out.append(f"{labels[it]:22s}{cells}")
        out.append("")
    return "\n".join(out)


def aggregate_to_json(agg: dict) -> dict:
    """The aggregate with (mean, sd, n) tuples as objects."""

    def conv(rows):
        return {
            it: {
                who: {g: {"mean": v[0], "sd": v[1], "n": v[2]} for g, v in r.items()}
                for who, r in row.items()
            }
            for it, row in rows.items()
        }

    return {
        "reviewers": agg["reviewers"],
        "groups": agg["groups"],
        "goals": conv(agg["goals"]),
        "checklist": conv(agg["checklist"]),
    }


def simulated_sheets(
    subjects: dict[str, float],
    groups: dict[str, str],
    reviewers: dict[str, float],
    rng: np.random.Generator | int,
) -> list[RatingSheet]:
    """Sheets from a documented MODEL of reviewers (for demonstrations and tests, not data).

    A subject of skill s (0..1) gets GOALS item = round(1 + 4 s + bias + N(0, 0.6)) clipped to 1-5
    and checklist item i done with probability 0.3 + 0.65 s; each reviewer has a leniency ``bias``.
    """
    rng = np.random.default_rng(rng)
    out = []
    for who, bias in reviewers.items():
        for subj, s in subjects.items():
            goals = {k: int(np.clip(round(1 + 4 * s + bias + rng.normal(0, 0.6)), 1, 5)) for k in GOALS_ITEMS}
            chk = {i: int(rng.random() < 0.3 + 0.65 * s) for i in range(1, 11)}
            out.append(RatingSheet(who, subj, goals, chk, group=groups.get(subj)))
    return out
