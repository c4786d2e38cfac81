"""Groups and named comparisons of a skill evaluation.

A trial's *level* is the declared one (``meta.skill_level``: expert / intermediate / novice, or the
JIGSAWS codes E / I / N); anything else is ``unknown``. A subject's level is the level of its
trials; a subject whose trials declare different levels is *mixed*: reported, never guessed, and
its trials are left out of the level comparisons like those of unknown level. A *group* is the
level unless explicit groups are given (``--groups`` or ``meta.extra["group"]``, e.g. the thesis'
training groups A and B); then comparisons between those groups are added to the level ones.

Comparisons are named pairs (:data:`LEVEL_COMPARISONS`): expert vs novice, expert vs intermediate,
intermediate vs novice. A comparison whose group is empty is kept and reported as not possible.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

from iras_drake.data.trial import Trial

LEVELS: tuple[str, ...] = ("expert", "intermediate", "novice")
UNKNOWN, MIXED = "unknown", "mixed"
LEVEL_COMPARISONS: tuple[tuple[str, str], ...] = (
    ("expert", "novice"),
    ("expert", "intermediate"),
    ("intermediate", "novice"),
)
_CODES = {"e": "expert", "i": "intermediate", "n": "novice"}


def trial_level(trial: Trial) -> str:
    """The declared level of a trial: one of :data:`LEVELS` or ``"unknown"``."""
    v = str(trial.meta.skill_level or "").strip().lower()
    v = _CODES.get(v, v)
    return v if v in LEVELS else UNKNOWN


@dataclass
class Groups:
    """Levels per subject, explicit groups, and what was left out and why."""

    subject_level: dict[str, str]  # subject -> level, "mixed" or "unknown"
    mixed: dict[str, list[str]] = field(default_factory=dict)  # subject -> the levels its trials declare
    unknown_trials: int = 0
    explicit: dict[str, str] = field(default_factory=dict)  # subject -> explicit group (may be empty)

    def level_of(self, subject: str) -> str:
        """Level of a subject (``mixed`` / ``unknown`` when it has none)."""
        return self.subject_level.get(subject, UNKNOWN)

    def group_of(self, subject: str) -> str:
        """Explicit group of a subject, else its level."""
        return self.explicit.get(subject, self.level_of(subject))

    def comparisons(self) -> list[tuple[str, str, str]]:
        """``(kind, a, b)`` of every named comparison: the level pairs, then explicit-group pairs."""
        out = [("level", a, b) for a, b in LEVEL_COMPARISONS]
        names = sorted(set(self.explicit.values()) - set(LEVELS))
        out += [("group", a, b) for a, b in combinations(names, 2)]
        return out

    def members(self, kind: str, name: str, subjects: list[str]) -> list[str]:
        """The subjects among ``subjects`` in level / explicit group ``name``."""
        if kind == "level":
            return [s for s in subjects if self.level_of(s) == name]
        return [s for s in subjects if self.explicit.get(s) == name]

    def to_json(self) -> dict:
        """Plain data."""
        return {
            "subject_level": self.subject_level,
            "mixed": self.mixed,
            "unknown_trials": self.unknown_trials,
            "explicit": self.explicit,
        }


def assign_groups(trials: list[Trial], explicit: dict[str, str] | None = None) -> Groups:
    """Levels from the trials' declared levels; ``explicit`` (or ``meta.extra["group"]``) groups."""
    seen: dict[str, set[str]] = {}
    unknown = 0
    for t in trials:
        lv = trial_level(t)
        unknown += lv == UNKNOWN
        if lv != UNKNOWN:
            seen.setdefault(t.meta.subject, set()).add(lv)
        else:
            seen.setdefault(t.meta.subject, set())
    level, mixed = {}, {}
    for s, lv in seen.items():
        if len(lv) == 1:
            level[s] = next(iter(lv))
        elif len(lv) > 1:
            level[s] = MIXED
            mixed[s] = sorted(lv)
        else:
            level[s] = UNKNOWN
    grp = dict(explicit or {})
    if not grp:
        for t in trials:
            g = (t.meta.extra or {}).get("group")
            if g is not None:
                grp.setdefault(t.meta.subject, str(g))
    return Groups(level, mixed, unknown, grp)
