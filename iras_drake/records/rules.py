"""The curriculum's proficiency rules (pure: no database, no Drake).

A trainee works through ``exercises`` in order (by default the four subtasks of the
cholecystectomy the session trains, thesis 5.3.1); on each exercise at one of three guidance
levels (thesis 6.1.2): ``complete_guidance`` (the robot moves the trainee's hands along the
expert's model), ``cued_practice`` (the trainee operates with intention-aware haptic cues),
``unguided_test`` (no guidance). Every session trial covers the whole task, so every test
trial gives a value of ``metric`` for every exercise. The default rules (all configurable in a
YAML file of :class:`ProficiencyRules` fields, ``iras session --rules FILE``):

1. A **test passes** an exercise when its ``metric`` on that exercise is at least the expert
   cohort's mean minus ``band_sd`` standard deviations (higher is better), or at most the mean
   plus ``band_sd`` standard deviations for time-like and other lower-is-better metrics
   (``direction``; ``auto`` decides by the metric's name). A test whose trial lacks the exercise
   (e.g. cut short) does not pass.
2. An exercise is **proficient** once ``consecutive_tests`` (2) consecutive tests pass it
   (FLS-style); proficiency is kept.
3. The **level**: an exercise starts at complete guidance; after ``guided_sessions`` (1)
   sessions there it moves to cued practice; a cued-practice session whose test passes moves it
   to unguided tests; ``fail_back_after`` (2) consecutive failed tests at the unguided level send
   it back to cued practice (0: never).
4. The **next session** trains the first exercise (in order) that is not proficient, at its
   level; what a session of each level runs (familiarisation, guided replay + cued practice
   cycles, tests) is ``complete_guidance`` / ``cued_practice`` / ``unguided_test``. When every
   exercise is proficient the curriculum is complete and further sessions are unguided tests.

The default metric is the composite skill score (``composite``, higher is better): the
composite of :mod:`iras_drake.evaluation.composite` at its equal-weight prior, on its motion
features (task time, path length, smoothness, economy, bimanual coordination, gripper and roll
travel, each with its fixed direction), standardised on the expert cohort per exercise; the
expert cohort's own mean and sd of it come from leave-one-trial-out scoring
(:func:`iras_drake.records.training.expert_references`; docs/architecture.md, "Trainee
records"). Any metric or score name in the record can be chosen instead (``metric``), e.g.
``task_time`` (s, lower is better).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from iras_drake.errors import ConfigError, RecordsError

LEVELS = ("complete_guidance", "cued_practice", "unguided_test")
#: The guidance level a trial of each session phase was recorded at.
PHASE_LEVEL = {
    "familiarisation": "familiarisation",
    "guided": "complete_guidance",
    "practice": "cued_practice",
    "test": "unguided_test",
}
DEFAULT_EXERCISES = ("dissection", "clearance_check", "clipping", "division")
#: Metric and score names for which lower is better (``direction: auto``).
LOWER_IS_BETTER = (
    "task_time",
    "idle_time",
    "path_length_left",
    "path_length_right",
    "economy_of_motion",
    "rms_jerk_left",
    "rms_jerk_right",
    "dimensionless_jerk_left",
    "dimensionless_jerk_right",
    "bleeding_events",
    "duration_s",
    "eq6.1:megali",
    "no_identity:megali",
)


@dataclass
class LevelSession:
    """What one session at a guidance level runs: trial counts of its phases."""

    familiarisation: int = 0
    cycles: int = 1
    tests: int = 0

    def __post_init__(self) -> None:
        for name in ("familiarisation", "cycles", "tests"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 <= v <= 50):
                raise ConfigError("must be an integer in [0, 50]", field=name, value=v)
        if self.familiarisation + self.cycles + self.tests == 0:
            raise ConfigError("a session needs at least one trial", field="cycles", value=self.cycles)


@dataclass
class ProficiencyRules:
    """The documented, configurable rules of the module docstring."""

    exercises: tuple[str, ...] = DEFAULT_EXERCISES
    metric: str = "composite"
    direction: Literal["auto", "higher", "lower"] = "auto"
    band_sd: float = 1.0
    consecutive_tests: int = 2
    guided_sessions: int = 1
    fail_back_after: int = 2
    complete_guidance: LevelSession = field(default_factory=lambda: LevelSession(cycles=1, tests=0))
    cued_practice: LevelSession = field(default_factory=lambda: LevelSession(cycles=1, tests=1))
    unguided_test: LevelSession = field(default_factory=lambda: LevelSession(cycles=0, tests=2))

    def __post_init__(self) -> None:
        if not self.exercises or len(set(self.exercises)) != len(self.exercises):
            raise ConfigError(
                "must be a non-empty list of distinct names", field="exercises", value=list(self.exercises)
            )
        if not (math.isfinite(self.band_sd) and self.band_sd >= 0):
            raise ConfigError("must be a finite number >= 0", field="band_sd", value=self.band_sd)
        for name in ("consecutive_tests", "guided_sessions"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 1 <= v <= 100):
                raise ConfigError("must be an integer in [1, 100]", field=name, value=v)
        if not (isinstance(self.fail_back_after, int) and 0 <= self.fail_back_after <= 100):
            raise ConfigError(
                "must be an integer in [0, 100]", field="fail_back_after", value=self.fail_back_after
            )
        self.lower_is_better()  # refuse an undecidable direction now
        if self.cued_practice.tests == 0:
            raise ConfigError(
                "a cued-practice session needs a test to move on", field="cued_practice.tests", value=0
            )
        if self.unguided_test.tests == 0:
            raise ConfigError("must be >= 1", field="unguided_test.tests", value=0)

    def lower_is_better(self) -> bool:
        """Whether lower values of ``metric`` are better (time-like metrics)."""
        if self.direction != "auto":
            return self.direction == "lower"
        m = self.metric
        if m in LOWER_IS_BETTER or m.endswith(("time", "_s", "megali")):
            return True
        if "loglik" in m or "composite" in m:
            return False
        raise ConfigError(
            "direction: auto cannot tell whether higher or lower is better; set direction to higher or lower",
            field="metric",
            value=m,
        )

    def session_of(self, level: str) -> LevelSession:
        """The trials of a session at ``level``."""
        if level not in LEVELS:
            raise ConfigError(f"must be one of {list(LEVELS)}", field="level", value=level)
        return getattr(self, level)


@dataclass
class Reference:
    """The expert cohort's mean and standard deviation of the metric on one exercise."""

    mean: float
    sd: float
    n: int = 0


@dataclass
class TrialRecord:
    """One recorded trial as the curriculum sees it: its phase and the metric per exercise."""

    phase: str
    values: dict[str, float]


@dataclass
class SessionRecord:
    """One finished session: the exercise and level it trained, and its trials in order."""

    exercise: str | None
    level: str | None
    trials: list[TrialRecord]


@dataclass
class ExerciseStatus:
    """Where a trainee stands on one exercise."""

    exercise: str
    status: Literal["not_started", "in_training", "proficient"]
    level: str
    consecutive_passes: int
    tests: int


@dataclass
class Plan:
    """The next session: exercise, level, what it runs and why (one sentence)."""

    exercise: str
    level: str
    session: LevelSession
    reason: str
    complete: bool = False


def threshold(ref: Reference, rules: ProficiencyRules) -> float:
    """The criterion value: mean - band_sd * sd (higher is better) or mean + band_sd * sd."""
    k = rules.band_sd * ref.sd
    return ref.mean + k if rules.lower_is_better() else ref.mean - k


def passes(value: float | None, ref: Reference, rules: ProficiencyRules) -> bool:
    """Whether ``value`` meets the criterion of ``ref`` (a missing or NaN value does not)."""
    if value is None or not math.isfinite(value):
        return False
    lim = threshold(ref, rules)
    return value <= lim if rules.lower_is_better() else value >= lim


def _refs_for(exercise: str, refs: dict[str, Reference], rules: ProficiencyRules) -> Reference:
    if exercise not in refs:
        raise RecordsError(
            f"no expert reference of metric {rules.metric!r} for this exercise (known: {sorted(refs)})",
            field="exercise",
            value=exercise,
        )
    return refs[exercise]


def exercise_status(
    exercise: str, sessions: list[SessionRecord], refs: dict[str, Reference], rules: ProficiencyRules
) -> ExerciseStatus:
    """Rules 1-3 of the module docstring applied to the finished ``sessions`` in order."""
    ref = _refs_for(exercise, refs, rules)
    level, guided, run, fails, tests, proficient, touched = LEVELS[0], 0, 0, 0, 0, False, False
    for s in sessions:
        focus = s.exercise == exercise
        touched = touched or focus
        if focus and s.level == "complete_guidance" and level == "complete_guidance":
            guided += 1
            if guided >= rules.guided_sessions:
                level = "cued_practice"
        for t in s.trials:
            if t.phase != "test":
                continue
            tests += 1
            touched = True
            ok = passes(t.values.get(exercise), ref, rules)
            run = run + 1 if ok else 0
            if run >= rules.consecutive_tests:
                proficient = True
            if not focus:
                continue
            if s.level == "cued_practice" and level == "cued_practice" and ok:
                level, fails = "unguided_test", 0
            elif s.level == "unguided_test" and level == "unguided_test":
                fails = 0 if ok else fails + 1
                if rules.fail_back_after and fails >= rules.fail_back_after:
                    level, fails = "cued_practice", 0
    status = "proficient" if proficient else ("in_training" if touched else "not_started")
    return ExerciseStatus(exercise, status, level, run, tests)


def statuses(
    sessions: list[SessionRecord], refs: dict[str, Reference], rules: ProficiencyRules
) -> list[ExerciseStatus]:
    """:func:`exercise_status` of every exercise, in curriculum order."""
    return [exercise_status(e, sessions, refs, rules) for e in rules.exercises]


def plan_next(sessions: list[SessionRecord], refs: dict[str, Reference], rules: ProficiencyRules) -> Plan:
    """Rule 4: the next session from the trainee's finished sessions."""
    st = statuses(sessions, refs, rules)
    for s in st:
        if s.status != "proficient":
            why = {
                "complete_guidance": "starts with complete guidance",
                "cued_practice": "moves on to tests once a cued-practice test meets the criterion",
                "unguided_test": f"needs {rules.consecutive_tests} consecutive tests at the criterion "
                f"({s.consecutive_passes} so far)",
            }[s.level]
            return Plan(s.exercise, s.level, rules.session_of(s.level), f"{s.exercise}: {why}")
    last = rules.exercises[-1]
    return Plan(
        last,
        "unguided_test",
        rules.unguided_test,
        "every exercise is proficient: the curriculum is complete (maintenance tests)",
        complete=True,
    )
