"""What ``iras evaluate`` does, without the argument parsing: sources of trials, experts, the run.

:func:`load_source` reads the trials (a dataset folder, a JIGSAWS task folder, the built-in
cohorts or the simulated study of 6.1.2) and picks the expert subjects and explicit groups;
:func:`run_evaluation` evaluates (:func:`iras_drake.evaluation.skill.evaluate_skill`), saves the
expert models and writes the report. Bad input raises :class:`iras_drake.errors.IrasError` kinds
before any fitting.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from iras_drake.data.trial import Trial
from iras_drake.errors import ConfigError, DatasetError
from iras_drake.evaluation.expert_model import ExpertModelConfig
from iras_drake.evaluation.groups import trial_level
from iras_drake.evaluation.skill import SkillConfig, SkillEvaluation, evaluate_skill


@dataclass
class Source:
    """Trials to evaluate, with the expert subjects, explicit groups, a title and report notes."""

    trials: list[Trial]
    experts: list[str]
    groups: dict[str, str] = field(default_factory=dict)
    title: str = "IRAS skill evaluation"
    notes: list[str] = field(default_factory=list)
    model: ExpertModelConfig = field(default_factory=ExpertModelConfig)


def parse_subjects(text: str | None) -> list[str]:
    """``"D,E"`` -> ``["D", "E"]`` (None -> [])."""
    if text is None:
        return []
    out = [s.strip() for s in text.split(",") if s.strip()]
    if not out:
        raise ConfigError("names no subject", field="--expert-subjects", value=text)
    return out


def read_trials(path: str | Path) -> tuple[list[Trial], str]:
    """Trials of a dataset folder (``index.json``) or a JIGSAWS task folder; and what it was."""
    path = Path(path)
    if (path / "kinematics").is_dir():
        from iras_drake.data.cohorts import skill_decoupled

        if (path / skill_decoupled.TRUTH_FILE).is_file():
            return skill_decoupled.load(path), "JIGSAWS task folder with ground truth"
        from iras_drake.data.jigsaws import import_jigsaws

        return import_jigsaws(path), "JIGSAWS task folder"
    from iras_drake.data.dataset import Dataset

    if not path.is_dir():
        raise DatasetError("dataset folder does not exist", file=path)
    return list(Dataset(path)), "dataset"


def choose_experts(trials: list[Trial], expert: str | None, expert_subjects: list[str]) -> list[str]:
    """``--expert-subjects``, else ``--expert``, else a subject named ``expert``, else every subject
    whose trials declare the expert level. Subjects not in the data are a :class:`DatasetError`."""
    subjects = sorted({t.meta.subject for t in trials})
    if expert and expert_subjects:
        raise ConfigError("give --expert or --expert-subjects, not both", field="--expert", value=expert)
    chosen = expert_subjects or ([expert] if expert else [])
    flag = "--expert-subjects" if expert_subjects else "--expert"
    if not chosen:
        if "expert" in subjects:
            chosen = ["expert"]
        else:
            chosen = sorted({t.meta.subject for t in trials if trial_level(t) == "expert"})
        if not chosen:
            raise DatasetError(
                f"no subject declares the expert level; name them (subjects: {subjects})",
                field="--expert-subjects",
                value=None,
            )
    missing = [s for s in chosen if s not in subjects]
    if missing:
        raise DatasetError(
            f"no trials of that subject; subjects: {subjects}",
            field=flag,
            value=",".join(missing) if len(missing) > 1 else missing[0],
        )
    return chosen


def load_source(
    dataset: str | None = None,
    builtin: bool = False,
    study: bool = False,
    study_config: str | None = None,
    record: str | None = None,
    groups_file: str | None = None,
    expert: str | None = None,
    expert_subjects: list[str] | None = None,
    all_sessions: bool = False,
    seed: int = 0,
    model_overrides: dict | None = None,
) -> Source:
    """The trials to evaluate (see the module docstring).

    ``model_overrides``: fields of :class:`ExpertModelConfig` set from the command line (over the
    study configuration's ``expert_model`` with ``study``).
    """
    over = dict(model_overrides or {})
    if sum(bool(x) for x in (dataset, builtin, study)) != 1:
        raise ConfigError("give exactly one of DATASET, --builtin or --study", field="source", value=None)
    if study:
        from iras_drake.config import load_yaml
        from iras_drake.evaluation.study import StudyConfig, describe_model, simulate_recordings

        cfg = load_yaml(StudyConfig, study_config) if study_config else StudyConfig(seed=seed)
        if over:
            cfg.expert_model = ExpertModelConfig(**{**vars(cfg.expert_model), **over})
        data = simulate_recordings(cfg, None)
        if record:
            from iras_drake.data.dataset import Dataset

            ds = Dataset(record, create=True)
            for t in data.expert + data.practice + data.tests:
                ds.add(t, overwrite=True)
        return Source(
            data.expert + data.tests,
            ["expert"],
            dict(data.groups),
            "IRAS technical evaluation (simulated study, thesis 6.1.2)",
            [describe_model(cfg)],
            cfg.expert_model,
        )
    notes: list[str] = []
    if builtin:
        import numpy as np

        from iras_drake.data.synthetic import cohort

        trials = cohort("cholecystectomy_expert") + cohort("cholecystectomy_trainees")
        trainees = sorted({t.meta.subject for t in trials} - {"expert"})
        order = np.random.default_rng(seed).permutation(len(trainees))
        groups = {trainees[j]: ("A" if r < len(trainees) // 2 else "B") for r, j in enumerate(order)}
        notes.append(
            "Built-in synthetic cohorts (iras_drake.data.synthetic); groups A/B are a random split "
            f"of the twelve trainees (seed {seed})."
        )
        title = "IRAS skill evaluation (built-in synthetic cohorts)"
    else:
        trials, kind = read_trials(dataset)
        groups = {}
        title = f"IRAS skill evaluation: {dataset} ({kind})"
    experts = choose_experts(trials, expert, list(expert_subjects or []))
    if groups_file:
        from iras_drake.evaluation.rating import load_groups

        groups = load_groups(groups_file)
        lacking = sorted({t.meta.subject for t in trials if t.meta.subject not in experts} - set(groups))
        if lacking:
            raise DatasetError(f"subject(s) {lacking} have no group", file=groups_file, field="groups")
    kinds = {(t.meta.extra or {}).get("session_kind") for t in trials if t.meta.subject not in experts}
    if "test" in kinds and not all_sessions:
        trials = [
            t
            for t in trials
            if t.meta.subject in experts or (t.meta.extra or {}).get("session_kind") == "test"
        ]
        notes.append(
            "Only the trials recorded as test sessions are scored (as in thesis 6.1.3); "
            "--all-sessions scores practice trials too."
        )
    return Source(trials, experts, groups, title, notes, ExpertModelConfig(seed=seed, **over))


def run_evaluation(
    source: Source, config: SkillConfig, out_dir: str | Path, progress=None
) -> tuple[SkillEvaluation, Path]:
    """Evaluate ``source``, write the report into ``out_dir``; returns ``(evaluation, index.html)``."""
    from iras_drake.evaluation.skill_report import write_skill_report

    ev = evaluate_skill(source.trials, config, source.groups or None, progress)
    path = write_skill_report(ev, out_dir, source.title, source.notes)
    for fs, model in ev.models.items():
        if model is not None:
            model.save(Path(out_dir) / f"expert_model_{fs}.npz")
    return ev, path


def summary_lines(ev: SkillEvaluation) -> list[str]:
    """A few lines for the terminal: the statement, the primary comparison's AUCs, the power plan."""
    lines = [ev.statement["text"]]
    for r in ev.statement.get("rows", []):
        lo, hi = r["auc_ci95"]
        ci = f"[{lo:.2f}, {hi:.2f}]" if lo is not None else "[-]"
        d = r["minus_duration"]
        lines.append(
            f"  {r['score']:20s} AUC {r['auc']:.2f} {ci}  minus duration "
            f"{'-' if d is None else f'{d:+.2f}'}: {r['verdict']}"
        )
    for p in ev.power:
        if not p["possible"]:
            lines.append(f"power, {p['comparison']}: {p['why']}")
            continue
        for r in p["rows"]:
            if r["kind"] == "score":
                n = r["n_per_group"]
                lines.append(
                    f"power {p['power']}, alpha {p['alpha']}, {p['comparison']}, {r['name']}: "
                    + (f"{n} trainees per group" if n else r["why"])
                )
    lines += [f"note: {n}" for n in ev.notes]
    return lines
