"""The evaluation of thesis 6.1 end to end: expert HMMs, scores, ranking, metrics, statistics.

:func:`evaluate` takes the expert's trials and the trainees' trials (with a group per subject) and
returns an :class:`Evaluation` holding every table the report shows. Two guards are built in
(docs/architecture.md, Evaluation): the expert's own subject is never scored by a model it
trained (trials of that subject among the trainees are refused), and trial duration alone is
reported as a baseline score beside every skill score. The HMM score is computed twice: with all
features of eq 6.1 and with the identity-bearing (orientation) groups removed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from iras_drake.data.trial import Trial
from iras_drake.evaluation.expert_model import ExpertModel, ExpertModelConfig, TrialScore, top_n_shares
from iras_drake.evaluation.features import IDENTITY_BEARING
from iras_drake.evaluation.metrics import METRIC_UNITS, trial_metrics
from iras_drake.evaluation.stats import auc, group_table, mean_sd, spearman, t_test

#: Names of the two HMM feature sets.
FULL, NO_IDENTITY = "eq6.1", "no_identity"


def _progress(msg: str) -> None:
    import sys

    print(f"[evaluate] {msg}", file=sys.stderr, flush=True)


@dataclass
class Evaluation:
    """Everything the report shows; see :func:`evaluate`."""

    expert_subject: str
    groups: list[str]
    trainee_trials: list[dict]  # per trial: subject, group, trial_number, session, skill, duration...
    scores: dict[str, list[TrialScore]]  # feature set -> score per trainee trial
    subtask_names: list[str]
    n_states: dict[str, dict[str, int]]
    cv_tables: dict[str, dict[str, dict[int, float]]]
    metrics: list[dict[str, float]]  # per trainee trial, whole trial
    expert_metrics: list[dict[str, float]]
    subtask_metrics: dict[str, list[dict[str, float]]]  # subtask name -> per trainee trial
    models: dict[str, ExpertModel] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)

    # -- derived tables ------------------------------------------------------------------------

    def score_matrix(self, feature_set: str = FULL, kind: str = "loglik_per_frame") -> np.ndarray:
        """``(n_trials, n_subtasks)`` subtask scores (``loglik``, ``loglik_per_frame`` or ``megali``)."""
        return np.array([[getattr(s, kind) for s in ts.subtasks] for ts in self.scores[feature_set]])

    def group_of_trials(self) -> list[str]:
        """Group label per trainee trial."""
        return [t["group"] for t in self.trainee_trials]

    def top_n(self, feature_set: str = FULL, group: str | None = None) -> dict[str, dict[int, float]]:
        """Table 6-1: share of ``group`` (default: the first) in the top N per subtask (raw log-lik).

        N = 1/6, 1/3 and 1/2 of the trials (20, 40, 60 of the thesis' 120).
        """
        group = group or self.groups[0]
        n = len(self.trainee_trials)
        ns = tuple(sorted({max(1, round(n * f)) for f in (1 / 6, 1 / 3, 1 / 2)}))
        raw = self.score_matrix(feature_set, "loglik")
        g = self.group_of_trials()
        return {name: top_n_shares(raw[:, j], g, group, ns) for j, name in enumerate(self.subtask_names)}

    def top_n_duration(self, group: str | None = None) -> dict[str, dict[int, float]]:
        """The duration baseline of Table 6-1: share of ``group`` among the N shortest subtasks."""
        group = group or self.groups[0]
        n = len(self.trainee_trials)
        ns = tuple(sorted({max(1, round(n * f)) for f in (1 / 6, 1 / 3, 1 / 2)}))
        fs = next(iter(self.scores))
        dur = np.array([[s.duration_s for s in ts.subtasks] for ts in self.scores[fs]])
        g = self.group_of_trials()
        return {name: top_n_shares(dur[:, j], g, group, ns, higher_is_better=False)
                for j, name in enumerate(self.subtask_names)}

    def session_curves(self, feature_set: str = FULL) -> dict[str, dict[str, list[tuple[int, float, float]]]]:
        """Fig 6-4: per subtask and group, (test session, mean, sd) of the raw log-likelihood."""
        raw = self.score_matrix(feature_set, "loglik")
        out: dict[str, dict[str, list]] = {}
        sessions = np.array([t["session"] for t in self.trainee_trials])
        groups = np.array(self.group_of_trials())
        for j, name in enumerate(self.subtask_names):
            out[name] = {}
            for g in self.groups:
                rows = []
                for k in sorted(set(sessions[groups == g].tolist())):
                    m, sd = mean_sd(raw[(groups == g) & (sessions == k), j])
                    rows.append((int(k), m, sd))
                out[name][g] = rows
        return out

    def _tables(self, per_trial: dict[str, list[float]]) -> dict:
        """Per quantity: mean/sd per group over trials, Welch's t-test over trials (as the thesis),
        and Welch's t-test over the per-subject means (``test_subject_means``: the trials of one
        subject are not independent, so this is the more cautious p-value)."""
        g = self.group_of_trials()
        subj = [t["subject"] for t in self.trainee_trials]
        a, b = self.groups[0], self.groups[-1]
        vals = {
            k: {gr: [x for x, gg in zip(v, g, strict=True) if gg == gr] for gr in self.groups}
            for k, v in per_trial.items()
        }
        table = group_table(vals, a, b)
        for k, v in per_trial.items():
            means: dict[str, list[float]] = {gr: [] for gr in self.groups}
            for s in sorted(set(subj)):
                idx = [i for i, ss in enumerate(subj) if ss == s]
                means[g[idx[0]]].append(float(np.mean([v[i] for i in idx])))
            if a != b and len(means[a]) >= 2 and len(means[b]) >= 2:
                table[k]["test_subject_means"] = t_test(means[a], means[b]).to_json()
        return table

    def metric_table(self) -> dict:
        """Tables 6-2/6-3: per metric, mean/sd per group (and the expert) and Welch's t-tests A vs B."""
        table = self._tables({m: [r[m] for r in self.metrics] for m in METRIC_UNITS})
        for m in METRIC_UNITS:
            table[m]["expert"] = mean_sd([r[m] for r in self.expert_metrics])
        return table

    def score_table(self) -> dict:
        """Per score (HMM feature sets, Megali, duration baseline): mean/sd per group and the t-tests."""
        per_trial = {}
        for fs in self.scores:
            for kind in ("loglik_per_frame", "megali"):
                v = [getattr(s, kind) for s in self.scores[fs]]
                if np.all(np.isfinite(v)):  # Megali is NaN when megali_samples = 0
                    per_trial[f"{fs}:{kind}"] = v
        per_trial["baseline:duration_s"] = [t["duration_s"] for t in self.trainee_trials]
        return self._tables(per_trial)

    def skill_validity(self) -> dict[str, dict[str, float]]:
        """Spearman rho of each score with the true skill (synthetic data only), duration beside it.

        Every score is oriented so that higher = more skilled. Also the AUC of the most vs the
        least skilled third of the trials. Empty when the trials carry no true skill.
        """
        skill = np.array([t["skill"] for t in self.trainee_trials], dtype=float)
        if not np.all(np.isfinite(skill)) or np.ptp(skill) == 0:
            return {}
        cands = {"baseline:-duration_s": -np.array([t["duration_s"] for t in self.trainee_trials])}
        for fs in self.scores:
            cands[f"{fs}:loglik_per_frame"] = np.array([s.loglik_per_frame for s in self.scores[fs]])
            cands[f"{fs}:-megali"] = -np.array([s.megali for s in self.scores[fs]])
        lo, hi = np.quantile(skill, [1 / 3, 2 / 3])
        out = {}
        for k, v in cands.items():
            ok = np.isfinite(v)
            if ok.sum() < 3:  # e.g. Megali switched off
                continue
            out[k] = {"spearman": spearman(v[ok], skill[ok])}
            top, bottom = v[ok & (skill >= hi)], v[ok & (skill <= lo)]
            out[k]["auc_top_vs_bottom_third"] = auc(top, bottom) if len(top) and len(bottom) else math.nan
        return out

    def to_json(self) -> dict:
        """The figures as plain data (what ``iras evaluate --json`` prints)."""

        def table(d):
            return {
                k: {kk: (list(vv) if isinstance(vv, tuple) else vv) for kk, vv in row.items()}
                for k, row in d.items()
            }

        return {
            "expert_subject": self.expert_subject,
            "groups": self.groups,
            "n_trainee_trials": len(self.trainee_trials),
            "subtasks": self.subtask_names,
            "n_states": self.n_states,
            "cross_validation_loglik_per_frame": {
                fs: {st: {str(k): v for k, v in t.items()} for st, t in d.items()}
                for fs, d in self.cv_tables.items()
            },
            "top_n_share_of_first_group": {fs: self.top_n(fs) for fs in self.scores}
            | {"baseline_duration": self.top_n_duration()},
            "session_curves": {fs: self.session_curves(fs) for fs in self.scores},
            "metrics": {"units": METRIC_UNITS, "table": table(self.metric_table())},
            "scores": table(self.score_table()),
            "skill_validity": self.skill_validity(),
            "trials": [
                dict(
                    t,
                    **{f"{fs}_loglik_per_frame": self.scores[fs][i].loglik_per_frame for fs in self.scores},
                    **{f"{fs}_megali": self.scores[fs][i].megali for fs in self.scores},
                )
                for i, t in enumerate(self.trainee_trials)
            ],
            "timings_s": self.timings_s,
        }


def trial_info(trial: Trial, group: str) -> dict:
    """The per-trial facts the tables need (subject, group, recorded test session or None, true skill)."""
    ex = trial.meta.extra or {}
    return {
        "subject": trial.meta.subject,
        "group": group,
        "trial_number": int(trial.meta.trial_number),
        "session": int(ex["test_session"]) if "test_session" in ex else None,
        "skill_level": str(trial.meta.skill_level),
        "skill": float(ex.get("skill", math.nan)),
        "duration_s": float(trial.duration_s),
    }


def evaluate(
    expert_trials: list[Trial],
    trainee_trials: list[Trial],
    groups: dict[str, str],
    config: ExpertModelConfig | None = None,
    feature_sets: tuple[str, ...] = (FULL, NO_IDENTITY),
    progress=_progress,
    seed: int = 0,
    shipped: bool = False,
) -> Evaluation:
    """Train the expert HMMs, score every trainee trial, compute metrics and statistics.

    ``groups`` maps each trainee subject to a group label (e.g. ``"A"``/``"B"``); a trainee
    subject without a group, or a trainee trial by the expert's own subject, is an error. Every
    fit and score runs with one BLAS thread (:func:`iras_drake.threads.pinned`). ``shipped``:
    use the expert HMMs shipped for exactly these expert trials and settings where there are
    some (:mod:`iras_drake.evaluation.shipped`; the same model as the fit), fit the others.
    """
    from iras_drake.threads import pinned

    with pinned():
        return _evaluate(expert_trials, trainee_trials, groups, config, feature_sets, progress, seed, shipped)


def feature_set_config(config: ExpertModelConfig, feature_set: str) -> ExpertModelConfig:
    """``config`` with the features of ``feature_set`` (``FULL`` or ``NO_IDENTITY``)."""
    if feature_set not in (FULL, NO_IDENTITY):
        raise ValueError(f"feature_sets: {feature_set!r} unknown; known: {[FULL, NO_IDENTITY]}")
    fcfg = config.features if feature_set == FULL else config.features.without(IDENTITY_BEARING)
    return ExpertModelConfig(**{**vars(config), "features": fcfg})


def ship_builtin_expert(store=None) -> list:
    """Fit and ship the built-in synthetic expert's HMMs (both feature sets, the default
    configuration; :mod:`iras_drake.evaluation.shipped`): ``python -c "from
    iras_drake.evaluation.pipeline import ship_builtin_expert; ship_builtin_expert()"`` after a
    change to the generator, the features or the fit (about 10 s). Returns the files written."""
    from iras_drake.data.synthetic import cohort
    from iras_drake.evaluation.shipped import ship
    from iras_drake.threads import pinned

    trials = cohort("cholecystectomy_expert")
    out = []
    with pinned():
        for fs in (FULL, NO_IDENTITY):
            c = feature_set_config(ExpertModelConfig(), fs)
            out.append(ship(trials, c, fs, ExpertModel.fit(trials, c), store))
    return out


def _evaluate(expert_trials, trainee_trials, groups, config, feature_sets, progress, seed,
              shipped=False) -> Evaluation:
    """:func:`evaluate`'s body (its BLAS pinned)."""
    import time

    if not expert_trials:
        raise ValueError("expert trials = []: the expert subject has no trials in the dataset")
    if not trainee_trials:
        raise ValueError("trainee trials = []: nothing to evaluate")
    experts = sorted({t.meta.subject for t in expert_trials})
    for t in trainee_trials:
        if t.meta.subject in experts:
            raise ValueError(
                f"trainee trial {t.meta.subject!r} #{t.meta.trial_number}: the subject trained "
                "the expert model (leave the scored subject out of the expert model)"
            )
        if t.meta.subject not in groups:
            raise ValueError(f"groups: subject {t.meta.subject!r} has no group")
    cfg = config or ExpertModelConfig()
    timings: dict[str, float] = {}
    scores: dict[str, list[TrialScore]] = {}
    models: dict[str, ExpertModel] = {}
    n_states: dict[str, dict[str, int]] = {}
    cv: dict[str, dict[str, dict[int, float]]] = {}
    for fs in feature_sets:
        c = feature_set_config(cfg, fs)
        t0 = time.perf_counter()
        model = None
        if shipped:
            from iras_drake.evaluation.shipped import load_shipped

            model = load_shipped(expert_trials, c, fs)
            if model is not None:
                progress(f"{fs}: the expert HMMs shipped for these {len(expert_trials)} trials of {experts}")
        if model is None:
            progress(f"{fs}: training the expert HMMs on {len(expert_trials)} trials of {experts}")
            model = ExpertModel.fit(expert_trials, c, progress=lambda m, fs=fs: progress(f"{fs}: {m}"))
        timings[f"fit_{fs}"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        rng = np.random.default_rng(seed)
        out = []
        for i, t in enumerate(trainee_trials):
            out.append(model.score_trial(t, rng))
            if progress and ((i + 1) % 10 == 0 or i + 1 == len(trainee_trials)):
                progress(f"{fs}: scored {i + 1}/{len(trainee_trials)} trials")
        timings[f"score_{fs}"] = time.perf_counter() - t0
        scores[fs], models[fs] = out, model
        n_states[fs] = {m.name: m.n_states for m in model.models.values()}
        cv[fs] = {m.name: m.cv_table for m in model.models.values()}
    names = [m.name for m in next(iter(models.values())).models.values()]
    idx = list(next(iter(models.values())).models)
    t0 = time.perf_counter()
    metrics = [trial_metrics(t) for t in trainee_trials]
    expert_metrics = [trial_metrics(t) for t in expert_trials]
    sub_metrics = {
        name: [trial_metrics(t, st) for t in trainee_trials] for st, name in zip(idx, names, strict=True)
    }
    timings["metrics"] = time.perf_counter() - t0
    info = [trial_info(t, groups[t.meta.subject]) for t in trainee_trials]
    for r in info:  # no recorded test session: the order of the subject's trial numbers
        if r["session"] is None:
            mine = sorted(x["trial_number"] for x in info if x["subject"] == r["subject"])
            r["session"] = mine.index(r["trial_number"]) + 1
    gl = sorted(set(groups[t.meta.subject] for t in trainee_trials))
    return Evaluation(
        experts[0] if len(experts) == 1 else ",".join(experts),
        gl,
        info,
        scores,
        names,
        n_states,
        cv,
        metrics,
        expert_metrics,
        sub_metrics,
        models,
        timings,
    )
